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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_are_fixed_and_disjoint() {
        assert_eq!(seeds(Variant::InDistribution, 3), vec![1_000_000, 1_000_001, 1_000_002]);
        assert_eq!(seeds(Variant::Adverse, 1), vec![3_000_000]);
        let all: std::collections::BTreeSet<u64> =
            Variant::ALL.iter().flat_map(|&v| seeds(v, 100_000)).collect();
        assert_eq!(all.len(), 4 * 100_000);
    }
}
