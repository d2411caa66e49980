//! What machine a computation ran on, as far as its numbers depend on it: libtorch picks its
//! CPU kernels (MKL's GEMM, oneDNN's convolutions) by the processor, so the same binary, seed
//! and data give other last bits — and, through a chaotic training or rollout, other results —
//! on another CPU model (docs/results/cpu-protocol/README.md, amendment 6's finding).

use serde::{Deserialize, Serialize};

/// The processor's model name (`/proc/cpuinfo`'s first `model name`), or `unknown` where the
/// file does not say.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| model_name(&t))
        .unwrap_or_else(|| "unknown".into())
}

/// The first `model name` of a `/proc/cpuinfo` text.
fn model_name(cpuinfo: &str) -> Option<String> {
    cpuinfo
        .lines()
        .find_map(|l| {
            l.strip_prefix("model name")?.trim_start().strip_prefix(':').map(|m| m.trim().to_string())
        })
        .filter(|m| !m.is_empty())
}

/// From which step a training ran on which CPU model: a run resumed on another machine has one
/// segment per change.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CpuSegment {
    /// The first step trained on it (0, or the step a resumption started from).
    pub from_step: u64,
    /// [`cpu_model`] of the machine.
    pub cpu: String,
}

/// `segments` with the current machine added from `step` on, unless the last one is it.
pub fn with_segment(mut segments: Vec<CpuSegment>, step: u64, cpu: String) -> Vec<CpuSegment> {
    if segments.last().is_none_or(|s| s.cpu != cpu) {
        segments.push(CpuSegment { from_step: step, cpu });
    }
    segments
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_name_is_read_from_cpuinfo() {
        let text = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 7B13\nprocessor\t: 1\nmodel name\t: AMD EPYC 7B13\n";
        assert_eq!(model_name(text).as_deref(), Some("AMD EPYC 7B13"));
        assert_eq!(model_name("processor\t: 0\nmodel name\t:   \n"), None);
        assert_eq!(model_name("Processor : ARMv8\n"), None);
        assert!(!cpu_model().is_empty());
    }

    #[test]
    fn a_segment_starts_where_the_machine_changes() {
        let one = with_segment(vec![], 0, "A".into());
        let same = with_segment(one.clone(), 1000, "A".into());
        assert_eq!(same, one, "a resumption on the same model adds nothing");
        let two = with_segment(same, 20000, "B".into());
        assert_eq!(
            two,
            vec![
                CpuSegment { from_step: 0, cpu: "A".into() },
                CpuSegment { from_step: 20000, cpu: "B".into() }
            ]
        );
    }
}
