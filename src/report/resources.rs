//! What a run cost the machine: wall time, the process's CPU time (user and
//! system, every thread) and its peak resident memory, from `getrusage`;
//! and which machine that was (the same code's times differ by host).

use serde_json::Value;

use crate::eval::report::{Host, Resources};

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
    Resources { wall_s, cpu_s: u.map(|u| u.0), peak_rss_mb: u.map(|u| u.1), host: host() }
}

/// The machine this process runs on: the CPU as Linux names it, the
/// threads it may use, the widest vector unit the kernels dispatch to and
/// the cache sizes (what decides how fast a fit or a tick is).
pub fn host() -> Host {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |key: &str| {
        info.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == key))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let name = field("model name").unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cpu = match (field("cpu family"), field("model")) {
        (Some(f), Some(m)) => format!("{name} (family {f}, model {m})"),
        _ => name,
    };
    Host {
        cpu,
        threads: crate::learn::default_threads(),
        simd: simd().to_string(),
        l2_kb_per_core: cache_kb(2),
        l3_kb: cache_kb(3),
    }
}

/// The widest of the vector units the `multiversion` kernels and
/// matrixmultiply pick at run time, from the fit cache's probe of the
/// features they dispatch on ([`crate::learn::cache::cpu_path`]).
fn simd() -> &'static str {
    let path = crate::learn::cache::cpu_path();
    let has = |f: &str| path.split('+').any(|x| x == f);
    if has("avx512f") && has("avx512vl") && has("avx512dq") {
        "AVX-512"
    } else if has("avx2") && has("fma") {
        "AVX2+FMA"
    } else if has("sse4.2") {
        "SSE4.2"
    } else {
        "none of the probed features"
    }
}

/// The size in KB of CPU 0's unified or data cache of `level`, from sysfs.
fn cache_kb(level: u32) -> Option<u64> {
    let dir = std::fs::read_dir("/sys/devices/system/cpu/cpu0/cache").ok()?;
    let read = |p: &std::path::Path, f: &str| std::fs::read_to_string(p.join(f)).ok().map(|s| s.trim().to_string());
    dir.flatten().map(|e| e.path()).find_map(|p| {
        let kind = read(&p, "type")?;
        if read(&p, "level")? != level.to_string() || kind == "Instruction" {
            return None;
        }
        let size = read(&p, "size")?;
        let (digits, unit) = size.split_at(size.find(|c: char| !c.is_ascii_digit()).unwrap_or(size.len()));
        let n: u64 = digits.parse().ok()?;
        Some(match unit {
            "M" => n * 1024,
            "G" => n * 1024 * 1024,
            _ => n,
        })
    })
}

/// "AMD EPYC (family 26, model 2), 2 threads, AVX-512, L2 1024 KB per core, L3 32 MB".
pub fn host_line(h: &Value) -> String {
    let mut s = format!(
        "{}, {} threads, {}",
        h["cpu"].as_str().unwrap_or("?"),
        h["threads"].as_u64().unwrap_or(0),
        h["simd"].as_str().unwrap_or("?")
    );
    if let Some(kb) = h["l2_kb_per_core"].as_u64() {
        s.push_str(&format!(", L2 {kb} KB per core"));
    }
    if let Some(kb) = h["l3_kb"].as_u64() {
        s.push_str(&format!(", L3 {} MB", kb / 1024));
    }
    s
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

    #[test]
    fn the_host_is_named_with_its_threads_vector_unit_and_caches() {
        let h = serde_json::json!(host());
        let l = host_line(&h);
        assert!(!h["cpu"].as_str().unwrap().is_empty(), "{h}");
        assert_eq!(h["threads"].as_u64(), Some(crate::learn::default_threads() as u64));
        assert!(l.contains(&format!("{} threads", crate::learn::default_threads())), "{l}");
        // Linux on x86-64 names a level-2 cache of some hundreds of KB
        let l2 = h["l2_kb_per_core"].as_u64().expect("sysfs names CPU 0's L2 cache");
        assert!((64..=16_384).contains(&l2), "{l}");
        assert!(l.contains(&format!("L2 {l2} KB per core")), "{l}");
    }
}
