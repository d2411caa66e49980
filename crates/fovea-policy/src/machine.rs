//! What machine a computation ran on, as far as its numbers depend on it: libtorch picks its
//! CPU kernels (MKL's GEMM, oneDNN's convolutions) by the processor, so the same binary, seed
//! and data give other last bits — and, through a chaotic training or rollout, other results —
//! on another CPU model (docs/results/cpu-protocol/README.md, amendment 6's finding).

use serde::{Deserialize, Serialize};

use crate::PolicyError;

/// The processor's model name (`/proc/cpuinfo`'s first `model name`), or `unknown` where the
/// file does not say.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| model_name(&t))
        .unwrap_or_else(|| "unknown".into())
}

/// The instruction set libtorch dispatches its CPU kernels on, as ATen chooses it: `avx512`
/// where the processor has AVX-512 F, BW, VL and DQ (and FMA), `avx2` where it has AVX2 and
/// FMA, `default` otherwise, capped by the `ATEN_CPU_CAPABILITY` environment variable as ATen
/// caps it. Two machines that report the same model name can differ here (amendment 6a of
/// docs/results/cpu-protocol/README.md), and with it the last bits of every result.
pub fn kernel_isa() -> String {
    isa_of(&host_flags(), std::env::var("ATEN_CPU_CAPABILITY").ok().as_deref()).to_string()
}

/// The environment variable that caps the instruction set of the process's CPU kernels:
/// `avx2` or `avx512` (or `native`, the processor's own choice, as when it is unset).
pub const CPU_KERNELS_VAR: &str = "FOVEA_CPU_KERNELS";

/// The instruction set ATen would choose on this processor by itself ([`kernel_isa`] without
/// `ATEN_CPU_CAPABILITY`'s cap).
pub fn host_isa() -> String {
    isa_of(&host_flags(), None).to_string()
}

/// This processor's CPU flags (none where `/proc/cpuinfo` does not say).
fn host_flags() -> Vec<String> {
    std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|t| cpu_flags(&t)).unwrap_or_default()
}

/// The variables with which ATen, oneDNN and MKL dispatch at most `level` (`avx2`, `avx512`)
/// on a processor whose own level ([`host_isa`]) is `host`: none for `native`, and none where
/// the host's own is not above `level` — there its kernels already are the level's, and
/// setting the caps would only move MKL onto its reproducibility path (`MKL_CBWR`), which on an
/// AVX2 host rolls a policy out otherwise than MKL's own kernels (amendment 6c of
/// docs/results/cpu-protocol/README.md). On an AVX-512 host capped at `avx2` all four are set:
/// ATen's cap alone or oneDNN's alone still gives other last bits than an AVX2 host's
/// training; with the four, the host trains an AVX2 host's run bit for bit (amendment 6b).
pub fn kernel_caps(level: &str, host: &str) -> Result<&'static [(&'static str, &'static str)], PolicyError> {
    const AVX2: &[(&str, &str)] = &[
        ("ATEN_CPU_CAPABILITY", "avx2"),
        ("ONEDNN_MAX_CPU_ISA", "AVX2"),
        ("MKL_ENABLE_INSTRUCTIONS", "AVX2"),
        ("MKL_CBWR", "AVX2"),
    ];
    match level.trim().to_lowercase().as_str() {
        "" | "native" => Ok(&[]),
        "avx2" if host == "avx512" => Ok(AVX2),
        // AVX-512 is ATen's highest x86 level: no host fovea knows dispatches above it.
        "avx2" | "avx512" => Ok(&[]),
        other => Err(PolicyError::config(format!(
            "{CPU_KERNELS_VAR}={other}: expected avx2, avx512 or native (unset: the processor's own kernels)"
        ))),
    }
}

/// Caps the process's CPU kernels as `level` (the value of [`CPU_KERNELS_VAR`]) says on this
/// processor, by setting [`kernel_caps`]' variables, which the libraries read when first used:
/// call it first thing in `main`, before any thread or tensor exists. Returns the variables it
/// set.
pub fn cap_kernels(level: Option<&str>) -> Result<&'static [(&'static str, &'static str)], PolicyError> {
    let caps = kernel_caps(level.unwrap_or(""), &host_isa())?;
    for (name, value) in caps {
        std::env::set_var(name, value);
    }
    Ok(caps)
}

/// The first `flags` line of a `/proc/cpuinfo` text.
fn cpu_flags(cpuinfo: &str) -> Option<Vec<String>> {
    cpuinfo.lines().find_map(|l| {
        let rest = l.strip_prefix("flags")?.trim_start().strip_prefix(':')?;
        Some(rest.split_whitespace().map(str::to_string).collect())
    })
}

/// ATen's choice for these CPU flags and cap.
fn isa_of(flags: &[String], cap: Option<&str>) -> &'static str {
    let has = |f: &str| flags.iter().any(|g| g == f);
    let avx2 = has("avx2") && has("fma");
    let avx512 = avx2 && ["avx512f", "avx512bw", "avx512vl", "avx512dq"].into_iter().all(has);
    let found = if avx512 {
        "avx512"
    } else if avx2 {
        "avx2"
    } else {
        "default"
    };
    let rank = |isa: &str| ["default", "avx2", "avx512"].iter().position(|&i| i == isa);
    match cap.and_then(|c| rank(&c.to_lowercase()).map(|r| (r, c))) {
        Some((r, _)) if r < rank(found).expect("a known level") => ["default", "avx2", "avx512"][r],
        _ => found,
    }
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
    /// [`kernel_isa`] of the machine (absent in segments written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub isa: Option<String>,
}

/// `segments` with the current machine added from `step` on, unless the last one is it (an
/// earlier segment that did not record its instruction set matches any).
pub fn with_segment(mut segments: Vec<CpuSegment>, step: u64, cpu: String, isa: String) -> Vec<CpuSegment> {
    let same = |s: &CpuSegment| s.cpu == cpu && s.isa.as_ref().is_none_or(|i| *i == isa);
    if segments.last().is_none_or(|s| !same(s)) {
        segments.push(CpuSegment { from_step: step, cpu, isa: Some(isa) });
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
        let seg = |from_step, cpu: &str, isa: Option<&str>| CpuSegment {
            from_step,
            cpu: cpu.into(),
            isa: isa.map(str::to_string),
        };
        let one = with_segment(vec![], 0, "A".into(), "avx2".into());
        let same = with_segment(one.clone(), 1000, "A".into(), "avx2".into());
        assert_eq!(same, one, "a resumption on the same machine adds nothing");
        let two = with_segment(same, 20000, "B".into(), "avx2".into());
        assert_eq!(two, vec![seg(0, "A", Some("avx2")), seg(20000, "B", Some("avx2"))]);
        // The same model name with other kernels is another machine; a segment that predates
        // the field matches.
        let three = with_segment(two, 25000, "B".into(), "avx512".into());
        assert_eq!(three.last(), Some(&seg(25000, "B", Some("avx512"))));
        let old = vec![seg(0, "A", None)];
        assert_eq!(with_segment(old.clone(), 500, "A".into(), "avx2".into()), old);
    }

    #[test]
    fn kernel_caps_name_every_library_only_where_the_host_is_above_the_level() {
        let names =
            |level, host| kernel_caps(level, host).unwrap().iter().map(|(n, _)| *n).collect::<Vec<_>>();
        let all = ["ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_ENABLE_INSTRUCTIONS", "MKL_CBWR"];
        assert_eq!(names("avx2", "avx512"), all);
        assert_eq!(names(" AVX2 ", "avx512"), all, "case and spaces do not matter");
        assert_eq!(kernel_caps("avx2", "avx512").unwrap()[1], ("ONEDNN_MAX_CPU_ISA", "AVX2"));
        assert_eq!(kernel_caps("avx2", "avx512").unwrap()[3], ("MKL_CBWR", "AVX2"));
        // At or above the host's own level: nothing, so MKL keeps its own kernels.
        assert!(names("avx2", "avx2").is_empty(), "an AVX2 host already dispatches AVX2");
        assert!(names("avx2", "default").is_empty(), "a cap never raises the level");
        assert!(names("avx512", "avx512").is_empty());
        assert!(names("avx512", "avx2").is_empty());
        assert!(names("native", "avx512").is_empty());
        assert!(names("", "avx512").is_empty(), "unset or empty: the processor's own");
        let err = kernel_caps("sse", "avx2").unwrap_err().to_string();
        assert!(err.contains("FOVEA_CPU_KERNELS=sse") && err.contains("avx2, avx512 or native"), "{err}");
        // The level the caps give is the one recorded as the run's instruction set.
        let avx512 = ["avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512dq"].map(String::from);
        let aten = kernel_caps("avx2", isa_of(&avx512, None)).unwrap()[0].1;
        assert_eq!(isa_of(&avx512, Some(aten)), "avx2");
        assert_eq!(isa_of(&avx512, None), "avx512");
    }

    #[test]
    fn the_kernel_isa_is_atens_choice_by_hand() {
        let flags = |f: &str| f.split(' ').map(str::to_string).collect::<Vec<_>>();
        let avx512 = flags("fpu sse avx2 fma avx512f avx512bw avx512vl avx512dq");
        assert_eq!(isa_of(&avx512, None), "avx512");
        assert_eq!(isa_of(&avx512, Some("AVX2")), "avx2", "ATEN_CPU_CAPABILITY caps it");
        assert_eq!(isa_of(&flags("fpu avx2 fma avx512f"), None), "avx2", "AVX-512 F alone is not enough");
        assert_eq!(isa_of(&flags("fpu avx2"), None), "default", "AVX2 needs FMA");
        assert_eq!(isa_of(&flags("fpu avx2 fma"), Some("avx512")), "avx2", "a cap does not raise it");
        let text = "processor\t: 0\nflags\t\t: fpu avx2 fma\nprocessor\t: 1\n";
        assert_eq!(cpu_flags(text), Some(flags("fpu avx2 fma")));
        assert!(["default", "avx2", "avx512"].contains(&kernel_isa().as_str()));
    }
}
