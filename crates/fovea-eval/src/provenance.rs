//! What produced an evaluation: the binary (fovea's version and the source commit it was built
//! from), the device, the CPU model and torch's thread count. Recorded in eval.json (`produced_by`), so that
//! two evaluations that should agree can be checked to (docs/eval.md § Reproducibility).

use serde::{Deserialize, Serialize};

/// One producer of an evaluation folder's rollouts. A folder resumed or merged from parts run
/// by different producers lists each once.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance {
    /// fovea's version (the workspace's).
    pub fovea_version: String,
    /// `git rev-parse HEAD` of the source the library was built from, `-dirty` when tracked
    /// files differed from it, `unknown` outside a git checkout.
    pub commit: String,
    /// The policy's device (`cpu`, `cuda:0`), or `-` for the scripted expert.
    pub device: String,
    /// torch's intra-op threads (`--threads`).
    pub torch_threads: i32,
    /// The CPU's model ([`fovea_policy::machine::cpu_model`]): libtorch's CPU kernels, so a
    /// rollout's last bits, depend on it.
    #[serde(default)]
    pub cpu: String,
    /// The instruction set libtorch's kernels dispatch on
    /// ([`fovea_policy::machine::kernel_isa`]; empty in records that predate it): one model
    /// name can hide two.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub isa: String,
}

impl Provenance {
    /// This binary on `device` (`None`: no network runs, the expert), with torch's current
    /// thread count.
    pub fn current(device: Option<tch::Device>) -> Provenance {
        Provenance {
            fovea_version: env!("CARGO_PKG_VERSION").to_string(),
            commit: env!("FOVEA_SOURCE_COMMIT").to_string(),
            device: device.map_or_else(|| "-".to_string(), device_name),
            torch_threads: tch::get_num_threads(),
            cpu: fovea_policy::machine::cpu_model(),
            isa: fovea_policy::machine::kernel_isa(),
        }
    }

    /// Whether the commit is a clean one (not `-dirty`, not `unknown`).
    pub fn is_clean(&self) -> bool {
        self.commit != "unknown" && !self.commit.ends_with("-dirty")
    }
}

/// `cpu`, `cuda:N`, … as in PyTorch.
pub fn device_name(device: tch::Device) -> String {
    match device {
        tch::Device::Cpu => "cpu".to_string(),
        tch::Device::Cuda(i) => format!("cuda:{i}"),
        tch::Device::Mps => "mps".to_string(),
        tch::Device::Vulkan => "vulkan".to_string(),
    }
}

/// `producers` with `p` added unless it is there already (order kept: the first producer first).
pub fn with_producer(mut producers: Vec<Provenance>, p: Provenance) -> Vec<Provenance> {
    if !producers.contains(&p) {
        producers.push(p);
    }
    producers
}

/// Why two evaluations' numbers may differ although they evaluate the same thing the same way:
/// `None` when both were produced by one and the same clean commit on one kind of device and
/// CPU model.
pub fn producers_differ(a: &[Provenance], b: &[Provenance]) -> Option<String> {
    let key = |p: &Provenance| {
        let isa = if p.isa.is_empty() { String::new() } else { format!(", {}", p.isa) };
        (p.commit.clone(), format!("{} ({}{isa})", p.device, p.cpu))
    };
    let mut keys: Vec<(String, String)> = a.iter().chain(b).map(key).collect();
    keys.sort();
    keys.dedup();
    let unclean = a.iter().chain(b).find(|p| !p.is_clean());
    match (keys.len(), unclean) {
        (0, _) => {
            Some("neither records the binary that produced it (written before fovea recorded it)".into())
        }
        _ if a.is_empty() || b.is_empty() => {
            Some("one of them records no binary (written before fovea recorded it)".into())
        }
        (1, None) => None,
        (1, Some(p)) => Some(format!("produced from source {} (not a clean commit)", p.commit)),
        _ => Some(format!(
            "produced by {} binaries/devices: {}",
            keys.len(),
            keys.iter().map(|(c, d)| format!("{c} on {d}")).collect::<Vec<_>>().join(", ")
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(commit: &str, device: &str) -> Provenance {
        Provenance {
            fovea_version: "0.1.0".into(),
            commit: commit.into(),
            device: device.into(),
            torch_threads: 2,
            cpu: "AMD EPYC".into(),
            isa: String::new(),
        }
    }

    #[test]
    fn one_clean_commit_on_one_device_agrees_and_anything_else_is_named() {
        assert_eq!(producers_differ(&[p("abc", "cpu")], &[p("abc", "cpu")]), None);
        let two = producers_differ(&[p("abc", "cpu")], &[p("def", "cpu")]).expect("two commits");
        assert!(two.contains("abc on cpu (AMD EPYC)") && two.contains("def on cpu (AMD EPYC)"), "{two}");
        assert!(producers_differ(&[p("abc", "cpu")], &[p("abc", "cuda:0")]).is_some());
        let other_cpu = Provenance { cpu: "Intel Xeon".into(), ..p("abc", "cpu") };
        let cpus = producers_differ(&[p("abc", "cpu")], &[other_cpu]).expect("two CPU models");
        assert!(cpus.contains("cpu (Intel Xeon)"), "{cpus}");
        // One model name, two kernel instruction sets: another machine.
        let isa = |i: &str| Provenance { isa: i.into(), ..p("abc", "cpu") };
        let kernels = producers_differ(&[isa("avx2")], &[isa("avx512")]).expect("two instruction sets");
        assert!(kernels.contains("cpu (AMD EPYC, avx512)"), "{kernels}");
        assert!(producers_differ(&[p("abc-dirty", "cpu")], &[p("abc-dirty", "cpu")])
            .expect("dirty")
            .contains("not a clean commit"));
        assert!(producers_differ(&[], &[p("abc", "cpu")]).expect("unrecorded").contains("records no binary"));
    }

    #[test]
    fn a_producer_is_listed_once() {
        let list = with_producer(vec![p("abc", "cpu")], p("abc", "cpu"));
        assert_eq!(list.len(), 1);
        let list = with_producer(list, p("def", "cpu"));
        assert_eq!(list, vec![p("abc", "cpu"), p("def", "cpu")]);
    }

    #[test]
    fn this_binary_names_its_commit() {
        let me = Provenance::current(Some(tch::Device::Cpu));
        assert_eq!(me.device, "cpu");
        assert!(!me.commit.is_empty() && me.torch_threads >= 1 && !me.cpu.is_empty(), "{me:?}");
    }
}
