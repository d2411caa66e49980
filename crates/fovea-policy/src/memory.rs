//! Memory figures for run summaries and benchmarks: the process's resident set on the CPU,
//! its device memory (as `nvidia-smi` reports it, the figure the paper's Table 1 gives) on a
//! GPU. tch exposes no CUDA allocator statistics, so the GPU figure includes the CUDA context.

use tch::Device;

fn status_field_kib(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The process's current resident set, bytes (0 where /proc is unavailable).
pub fn current_rss_bytes() -> u64 {
    status_field_kib("VmRSS:").unwrap_or(0) * 1024
}

/// The process's peak resident set since it started, bytes.
pub fn peak_rss_bytes() -> u64 {
    status_field_kib("VmHWM:").unwrap_or(0) * 1024
}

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
