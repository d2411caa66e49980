//! Time a process spent stopped by job control, so that a training run can record its training
//! time without the pauses a shared machine imposes on it (a build beside a CPU training slows
//! libtorch 3–9×, so the CPU protocol stops its runs during builds: docs/results/cpu-protocol/
//! hold.sh).
//!
//! `SIGSTOP` cannot be observed, but `SIGTSTP` (Ctrl-Z, `kill -TSTP`) can: once
//! [`count_stops`] has run, a `SIGTSTP` records the time, stops the process with `SIGSTOP` and,
//! when a `SIGCONT` lets it go on, adds the time it stood still to [`stopped_s`]. The process
//! stops as it would have without the handler, and also where the default action would have
//! ignored the signal (a process group orphaned by its shell, as a `nohup`'ed run is).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

static STOPPED_NS: AtomicU64 = AtomicU64::new(0);
static INSTALLED: AtomicBool = AtomicBool::new(false);

fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec it is given; it is async-signal-safe.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

extern "C" fn on_tstp(_: libc::c_int) {
    let from = monotonic_ns();
    // SAFETY: raise is async-signal-safe; SIGSTOP stops the process until SIGCONT.
    unsafe { libc::raise(libc::SIGSTOP) };
    STOPPED_NS.fetch_add(monotonic_ns().saturating_sub(from), Ordering::Relaxed);
}

/// Installs the `SIGTSTP` handler (once per process; later calls do nothing). Returns whether
/// stops are counted.
pub fn count_stops() -> bool {
    if INSTALLED.swap(true, Ordering::SeqCst) {
        return true;
    }
    // SAFETY: a zeroed sigaction with a handler and an empty mask is a valid argument; the
    // handler only calls async-signal-safe functions and touches an atomic.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_tstp as *const () as libc::sighandler_t;
        action.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGTSTP, &action, std::ptr::null_mut()) == 0
    }
}

/// Seconds this process has stood stopped by `SIGTSTP` since [`count_stops`].
pub fn stopped_s() -> f64 {
    STOPPED_NS.load(Ordering::Relaxed) as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_by_sigtstp_is_counted_from_stop_to_continue() {
        assert!(count_stops());
        let before = stopped_s();
        let me = std::process::id() as libc::pid_t;
        // A helper process continues this one 0.3 s after it stopped.
        let waker = std::process::Command::new("sh")
            .args(["-c", &format!("sleep 0.3; kill -CONT {me}")])
            .spawn()
            .expect("sh");
        // SAFETY: signals this process; the handler stops it until the helper continues it.
        unsafe { libc::kill(me, libc::SIGTSTP) };
        let mut waker = waker;
        waker.wait().expect("the helper ends");
        // The handler may run on another thread, which adds its time just after the process
        // goes on.
        let waited = std::time::Instant::now();
        while stopped_s() == before && waited.elapsed().as_secs_f64() < 5.0 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let stood = stopped_s() - before;
        assert!((0.2..5.0).contains(&stood), "stood still {stood} s");
    }
}
