//! What a run cost the machine: wall time, the process's CPU time (user and
//! system, every thread) and its peak resident memory, from `getrusage`.

use serde_json::Value;

use crate::eval::report::Resources;

/// `struct rusage` of Linux on 64-bit targets: two `timeval`s, then 14 longs
/// (`ru_maxrss` first, in kilobytes).
#[repr(C)]
struct Rusage {
    utime: [i64; 2],
    stime: [i64; 2],
    rest: [i64; 14],
}

extern "C" {
    fn getrusage(who: i32, usage: *mut Rusage) -> i32;
}

/// (CPU seconds, peak resident MB) of this process so far; None where the
/// call fails.
pub fn usage() -> Option<(f64, f64)> {
    let mut u = Rusage { utime: [0; 2], stime: [0; 2], rest: [0; 14] };
    // SAFETY: RUSAGE_SELF (0) and a pointer to a struct of the kernel's layout for this target.
    if unsafe { getrusage(0, &mut u) } != 0 {
        return None;
    }
    let secs = |t: [i64; 2]| t[0] as f64 + 1e-6 * t[1] as f64;
    Some((secs(u.utime) + secs(u.stime), u.rest[0] as f64 / 1024.0))
}

/// `resources` of a report: `wall_s` since `started`, `cpu_s` and `peak_rss_mb`.
pub fn resources(started: std::time::Instant) -> Resources {
    let wall_s = started.elapsed().as_secs_f64();
    let u = usage();
    Resources { wall_s, cpu_s: u.map(|u| u.0), peak_rss_mb: u.map(|u| u.1) }
}

/// "CPU 210.3 s (1.8 cores), peak memory 812 MB" (empty without them).
pub fn line(r: &Value) -> String {
    let wall = r["wall_s"].as_f64().unwrap_or(0.0);
    match (r["cpu_s"].as_f64(), r["peak_rss_mb"].as_f64()) {
        (Some(cpu), Some(mb)) => {
            format!("CPU {cpu:.1} s ({:.1} cores), peak memory {mb:.0} MB", cpu / wall.max(1e-9))
        }
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_process_reports_its_cpu_time_and_memory() {
        let t = std::time::Instant::now();
        let (c0, m0) = usage().expect("getrusage works on Linux");
        // burn some CPU and hold 64 MB
        let v: Vec<u8> = vec![1; 64 << 20];
        let mut x = 0u64;
        for i in 0..50_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i ^ v[(i as usize) % v.len()] as u64);
        }
        assert_ne!(x, 1);
        let (c1, m1) = usage().unwrap();
        assert!(c1 > c0, "CPU time grows: {c0} -> {c1}");
        assert!(m1 >= m0 && m1 >= 64.0, "peak memory holds the 64 MB: {m1} MB");
        let r = serde_json::json!(resources(t));
        assert!(line(&r).starts_with("CPU ") && line(&r).contains("peak memory"), "{}", line(&r));
    }
}
