//! The published evaluation seeds (SPEC §6: fixed lists, so that results are comparable across
//! runs, machines and papers). Seed `i` of task variant `v` is `BASE[v] + i`; the bases are far
//! from the collection seeds (`fovea collect` starts at 0), so no evaluation layout is a
//! training layout. docs/eval.md prints the first ones.

use fovea_sim::Variant;

/// First seed of each task variant's list.
pub fn base(variant: Variant) -> u64 {
    match variant {
        Variant::InDistribution => 1_000_000,
        Variant::Distractors => 2_000_000,
        Variant::Adverse => 3_000_000,
        Variant::Lighting => 4_000_000,
    }
}

/// The first `n` evaluation seeds of `variant`.
pub fn seeds(variant: Variant, n: usize) -> Vec<u64> {
    (0..n as u64).map(|i| base(variant) + i).collect()
}

/// Parses an inclusive seed range `START..END` (`START..=END` too; a single seed `N`).
pub fn parse_range(text: &str) -> Result<(u64, u64), String> {
    let bad =
        || format!("--seeds '{text}': write an inclusive range START..END of seeds, e.g. 500000..500099");
    let (a, b) = match text.split_once("..") {
        Some((a, b)) => (a.trim(), b.trim().trim_start_matches('=')),
        None => (text.trim(), text.trim()),
    };
    let (start, end): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
    if end < start {
        return Err(format!("--seeds {start}..{end}: the end comes before the start"));
    }
    Ok((start, end))
}

/// The first task variant whose published list (its first 100 000 seeds) overlaps
/// `start..=end`: tuning on those seeds would leak the test set.
pub fn overlaps_published((start, end): (u64, u64)) -> Option<Variant> {
    Variant::ALL.into_iter().find(|&v| start < base(v) + 100_000 && end >= base(v))
}

/// One of `count` disjoint parts of every seed list, `index` in 1..=count (`--shard K/N`: what
/// one element of a SLURM or Kubernetes job array runs). Part K takes the seeds at positions
/// K−1, K−1+N, K−1+2N, … of each list: interleaved, so that every part meets the same mix of
/// layouts and the parts finish together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based part.
    pub index: usize,
    /// Parts in all.
    pub count: usize,
}

impl Shard {
    /// Parses `K/N` with 1 ≤ K ≤ N.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad =
            || format!("--shard '{text}': write K/N with 1 ≤ K ≤ N, e.g. 1/4 (the first of four parts)");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) =
            (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// This part's seeds of `list`, in list order.
    pub fn select(&self, list: &[u64]) -> Vec<u64> {
        list.iter().skip(self.index - 1).step_by(self.count).copied().collect()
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
    fn shards_partition_a_list_by_position() {
        assert_eq!(Shard::parse("2/3"), Ok(Shard { index: 2, count: 3 }));
        for bad in ["0/3", "4/3", "1/0", "a/b", "3"] {
            assert!(Shard::parse(bad).unwrap_err().contains("K/N"), "{bad}");
        }
        let list: Vec<u64> = (10..17).collect();
        let parts: Vec<Vec<u64>> = (1..=3).map(|k| Shard { index: k, count: 3 }.select(&list)).collect();
        assert_eq!(parts, vec![vec![10, 13, 16], vec![11, 14], vec![12, 15]]);
        assert_eq!(Shard { index: 1, count: 1 }.select(&list), list);
        assert_eq!(Shard { index: 2, count: 3 }.to_string(), "2/3");
    }

    #[test]
    fn seed_ranges_parse_inclusively_and_published_overlaps_are_found() {
        assert_eq!(parse_range("500000..500099"), Ok((500_000, 500_099)));
        assert_eq!(parse_range("7..=9"), Ok((7, 9)));
        assert_eq!(parse_range("12"), Ok((12, 12)));
        assert!(parse_range("9..7").unwrap_err().contains("before"));
        assert!(parse_range("a..b").unwrap_err().contains("START..END"));
        assert_eq!(overlaps_published((500_000, 500_199)), None);
        assert_eq!(overlaps_published((999_990, 1_000_000)), Some(Variant::InDistribution));
        assert_eq!(overlaps_published((2_050_000, 2_050_001)), Some(Variant::Distractors));
    }

    #[test]
    fn lists_are_fixed_and_disjoint() {
        assert_eq!(seeds(Variant::InDistribution, 3), vec![1_000_000, 1_000_001, 1_000_002]);
        assert_eq!(seeds(Variant::Adverse, 1), vec![3_000_000]);
        let all: std::collections::BTreeSet<u64> =
            Variant::ALL.iter().flat_map(|&v| seeds(v, 100_000)).collect();
        assert_eq!(all.len(), 4 * 100_000);
    }
}
