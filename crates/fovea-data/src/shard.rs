//! Splitting work into disjoint parts for job arrays: part K of N (`--shard K/N`) of an
//! evaluation's seed lists or of a collection's seeds.

/// One of `count` disjoint parts, `index` in 1..=count (`--shard K/N`: what one element of a
/// SLURM or Kubernetes job array runs). Of a list, part K takes the items at positions K−1,
/// K−1+N, K−1+2N, …: interleaved, so that every part meets the same mix and the parts finish
/// together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based part.
    pub index: usize,
    /// Parts in all.
    pub count: usize,
}

/// A `--shard` or `--seeds` text that does not parse; the message says how to write it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SpecError(pub String);

impl Shard {
    /// Parses `K/N` with 1 ≤ K ≤ N.
    pub fn parse(text: &str) -> Result<Shard, SpecError> {
        let bad = || {
            SpecError(format!(
                "--shard '{text}': write K/N with 1 ≤ K ≤ N, e.g. 1/4 (the first of four parts)"
            ))
        };
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) =
            (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// This part's items of `list`, in list order.
    pub fn select(&self, list: &[u64]) -> Vec<u64> {
        list.iter().skip(self.index - 1).step_by(self.count).copied().collect()
    }

    /// How many of the first `total` positions are this part's.
    pub fn share(&self, total: u64) -> u64 {
        let (k, n) = ((self.index - 1) as u64, self.count as u64);
        if total > k {
            (total - k).div_ceil(n)
        } else {
            0
        }
    }

    /// The first seed ≥ `from` of this part, when seeds are counted from `base`: the seeds
    /// `base + K−1 + i·N`.
    pub fn next_seed(&self, from: u64, base: u64) -> u64 {
        let (k, n) = ((self.index - 1) as u64, self.count as u64);
        let first = base + k;
        if from <= first {
            first
        } else {
            first + (from - first).div_ceil(n) * n
        }
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_by_position() {
        assert_eq!(Shard::parse("2/3"), Ok(Shard { index: 2, count: 3 }));
        for bad in ["0/3", "4/3", "1/0", "a/b", "3"] {
            assert!(Shard::parse(bad).unwrap_err().0.contains("K/N"), "{bad}");
        }
        let list: Vec<u64> = (10..17).collect();
        let parts: Vec<Vec<u64>> = (1..=3).map(|k| Shard { index: k, count: 3 }.select(&list)).collect();
        assert_eq!(parts, vec![vec![10, 13, 16], vec![11, 14], vec![12, 15]]);
        assert_eq!(Shard { index: 1, count: 1 }.select(&list), list);
        assert_eq!(Shard { index: 2, count: 3 }.to_string(), "2/3");
        // Shares of 7 positions: 3, 2, 2; of 1: 1, 0, 0.
        let shares: Vec<u64> = (1..=3).map(|k| Shard { index: k, count: 3 }.share(7)).collect();
        assert_eq!(shares, vec![3, 2, 2]);
        assert_eq!((1..=3).map(|k| Shard { index: k, count: 3 }.share(1)).sum::<u64>(), 1);
    }

    #[test]
    fn shard_seeds_by_hand() {
        // Part 2 of 3 counted from 100: seeds 101, 104, 107, …
        let s = Shard { index: 2, count: 3 };
        assert_eq!(s.next_seed(0, 100), 101);
        assert_eq!(s.next_seed(101, 100), 101);
        assert_eq!(s.next_seed(102, 100), 104);
        assert_eq!(s.next_seed(105, 100), 107);
        assert_eq!(Shard { index: 1, count: 1 }.next_seed(42, 0), 42);
    }
}
