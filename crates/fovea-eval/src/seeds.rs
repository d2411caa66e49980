//! The published evaluation seeds (SPEC §6: fixed lists, so that results are comparable across
//! runs, machines and papers). Seed `i` of task variant `v` is `BASE[v] + i`; the bases are far
//! from the collection seeds (`fovea collect` starts at 0), so no evaluation layout is a
//! training layout. docs/eval.md prints the first ones.

use fovea_sim::TaskVariant;

/// First seed of each task variant's list.
pub fn base(variant: TaskVariant) -> u64 {
    match variant {
        TaskVariant::InDistribution => 1_000_000,
        TaskVariant::Distractors => 2_000_000,
        TaskVariant::Adverse => 3_000_000,
        TaskVariant::Lighting => 4_000_000,
    }
}

/// The first `n` evaluation seeds of `variant`.
pub fn seeds(variant: TaskVariant, n: usize) -> Vec<u64> {
    (0..n as u64).map(|i| base(variant) + i).collect()
}

/// Parses an inclusive seed range `START..END` (`START..=END` too; a single seed `N`).
pub fn parse_range(text: &str) -> Result<(u64, u64), SpecError> {
    let bad = || {
        SpecError(format!(
            "--seeds '{text}': write an inclusive range START..END of seeds, e.g. 500000..500099"
        ))
    };
    let (a, b) = match text.split_once("..") {
        Some((a, b)) => (a.trim(), b.trim().trim_start_matches('=')),
        None => (text.trim(), text.trim()),
    };
    let (start, end): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
    if end < start {
        return Err(SpecError(format!("--seeds {start}..{end}: the end comes before the start")));
    }
    Ok((start, end))
}

/// The first task variant whose published list (its first 100 000 seeds) overlaps
/// `start..=end`: tuning on those seeds would leak the test set.
pub fn overlaps_published((start, end): (u64, u64)) -> Option<TaskVariant> {
    TaskVariant::ALL.into_iter().find(|&v| start < base(v) + 100_000 && end >= base(v))
}

/// Part K of N of every seed list (`--shard K/N`); the type lives with the data crate,
/// which shards collection too.
pub use fovea_data::shard::{Shard, SpecError};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_parse_inclusively_and_published_overlaps_are_found() {
        assert_eq!(parse_range("500000..500099"), Ok((500_000, 500_099)));
        assert_eq!(parse_range("7..=9"), Ok((7, 9)));
        assert_eq!(parse_range("12"), Ok((12, 12)));
        assert!(parse_range("9..7").unwrap_err().0.contains("before"));
        assert!(parse_range("a..b").unwrap_err().0.contains("START..END"));
        assert_eq!(overlaps_published((500_000, 500_199)), None);
        assert_eq!(overlaps_published((999_990, 1_000_000)), Some(TaskVariant::InDistribution));
        assert_eq!(overlaps_published((2_050_000, 2_050_001)), Some(TaskVariant::Distractors));
    }

    #[test]
    fn lists_are_fixed_and_disjoint() {
        assert_eq!(seeds(TaskVariant::InDistribution, 3), vec![1_000_000, 1_000_001, 1_000_002]);
        assert_eq!(seeds(TaskVariant::Adverse, 1), vec![3_000_000]);
        let all: std::collections::BTreeSet<u64> =
            TaskVariant::ALL.iter().flat_map(|&v| seeds(v, 100_000)).collect();
        assert_eq!(all.len(), 4 * 100_000);
    }
}
