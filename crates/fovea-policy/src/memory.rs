//! Memory: figures for run summaries and benchmarks — the process's resident set on the CPU,
//! its device memory (as `nvidia-smi` reports it, the figure the paper's Table 1 gives) on a
//! GPU. tch exposes no CUDA allocator statistics, so the GPU figure includes the CUDA context.
//! And the allocator setting that keeps libtorch's freed CPU memory for reuse
//! ([`keep_freed_memory`]).

use tch::Device;

pub use fovea_sim::bench::{current_rss_bytes, peak_rss_bytes};

/// Device memory this process holds on the GPU now, bytes (`nvidia-smi`; 0 if unavailable).
pub fn cuda_process_bytes() -> u64 {
    let Ok(out) = std::process::Command::new("nvidia-smi")
        .args(["--query-compute-apps=pid,used_memory", "--format=csv,noheader,nounits"])
        .output()
    else {
        return 0;
    };
    let me = std::process::id().to_string();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let mut parts = l.split(',').map(str::trim);
            (parts.next()? == me).then(|| parts.next()?.parse::<u64>().ok()).flatten()
        })
        .sum::<u64>()
        * 1024
        * 1024
}

/// The figure a summary records for `device`: GPU process memory now on CUDA (sampled
/// through training, the caller keeps the maximum), the peak resident set on the CPU.
pub fn peak_bytes(device: Device) -> u64 {
    if device.is_cuda() {
        cuda_process_bytes()
    } else {
        peak_rss_bytes()
    }
}

/// The environment variable that, set to `0`, leaves glibc's allocator at its defaults.
pub const KEEP_FREED_MEMORY_VAR: &str = "FOVEA_KEEP_FREED_MEMORY";

/// Has glibc's `malloc` keep the memory libtorch frees for its next allocations, unless
/// `setting` (the value of [`KEEP_FREED_MEMORY_VAR`]) is `0`; returns whether it did.
///
/// By default glibc serves every allocation above its mmap threshold (at most 32 MiB) with a
/// fresh `mmap` and unmaps it on free, so each training step faults in and zeroes the pages of
/// its large activations again: 11–12 % of a paper-size step in the kernel, on both fovea's
/// and PyTorch's side. With mmap off and trimming off, freed blocks return to the heap and the
/// next step reuses them (a paper 1obs step at batch 16: 0.89× the time, 1.07× the peak
/// resident set; docs/policy.md). Call it before the first large allocation.
pub fn keep_freed_memory(setting: Option<&str>) -> bool {
    if setting.is_some_and(|v| v.trim() == "0") {
        return false;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes glibc's allocator parameters; it is called before threads
    // that allocate exist, and both values are documented ones (mallopt(3)).
    let kept = unsafe {
        // Allocations no thread's heap can hold still get an mmap of their own (glibc falls
        // back to it for secondary arenas), so no request fails for this.
        libc::mallopt(libc::M_MMAP_MAX, 0) == 1 && libc::mallopt(libc::M_TRIM_THRESHOLD, -1) == 1
    };
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    let kept = false;
    KEEPS_FREED_MEMORY.store(kept, std::sync::atomic::Ordering::Relaxed);
    kept
}

static KEEPS_FREED_MEMORY: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether [`keep_freed_memory`] has set glibc up in this process (benchmarks record it).
pub fn keeps_freed_memory() -> bool {
    KEEPS_FREED_MEMORY.load(std::sync::atomic::Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn freed_memory_is_kept_unless_switched_off() {
        assert!(!keep_freed_memory(Some("0")), "FOVEA_KEEP_FREED_MEMORY=0 switches it off");
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        assert!(keep_freed_memory(None) && keeps_freed_memory(), "glibc accepts the settings");
        // Above any mmap threshold: served from the heap now, and still served.
        let big = vec![1u8; 64 << 20];
        assert_eq!(big.iter().map(|b| *b as u64).sum::<u64>(), 64 << 20);
    }
}
