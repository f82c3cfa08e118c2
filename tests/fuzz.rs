//! Fuzzed loaders: everything harness reads from a user — scenario TOML, URDF,
//! model files, `.mat` and CSV data — mutated from real files (truncation,
//! bit flips, byte replacements, huge, negative or NaN numbers spliced into
//! text, wrong shapes) must give an error or a value, never a panic, a hang
//! or an allocation of absurd size. The regular suite runs a short seeded
//! slice; `HARNESS_FUZZ_CASES=100000 cargo test --release fuzz -- --nocapture`
//! runs 100,000 cases per loader and prints the counts.

use std::path::Path;
use std::time::Instant;

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

use crate::alloc_count::take_largest_allocation;
use crate::common::*;

/// Cases per loader: `HARNESS_FUZZ_CASES`, else a short slice.
fn cases() -> u32 {
    std::env::var("HARNESS_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(300)
}

/// A mutation of a file's bytes.
#[derive(Clone, Debug)]
enum Mutation {
    Truncate(usize),
    Flip(usize, u8),
    Replace(usize, u8),
    Splice(usize, &'static str),
    Repeat(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let tokens = prop::sample::select(vec![
        "1e308",
        "-1e308",
        "NaN",
        "nan",
        "inf",
        "-inf",
        "99999999999999999999",
        "-1",
        "0",
        "\"",
        "]",
        "[",
        "=",
        ",",
        "\n",
        "<",
        "/>",
        "\u{0}",
        "4294967295",
        "1e-400",
    ]);
    prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Flip(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Replace(i, b)),
        (any::<usize>(), tokens).prop_map(|(i, t)| Mutation::Splice(i, t)),
        (any::<usize>(), 1usize..64).prop_map(|(i, n)| Mutation::Repeat(i, n)),
    ]
}

fn apply(base: &[u8], ms: &[Mutation]) -> Vec<u8> {
    let mut b = base.to_vec();
    for m in ms {
        let n = b.len().max(1);
        match *m {
            Mutation::Truncate(i) => b.truncate(i % n),
            Mutation::Flip(i, x) if !b.is_empty() => b[i % n] ^= x.max(1),
            Mutation::Replace(i, x) if !b.is_empty() => b[i % n] = x,
            Mutation::Splice(i, t) => {
                let at = i % (b.len() + 1);
                b.splice(at..at, t.bytes());
            }
            Mutation::Repeat(i, k) if !b.is_empty() => {
                let at = i % b.len();
                let end = (at + 64).min(b.len());
                let chunk = b[at..end].to_vec();
                for _ in 0..k {
                    b.splice(at..at, chunk.iter().copied());
                }
            }
            _ => {}
        }
    }
    b
}

/// Runs `load` on mutations of `base` for `cases()` cases: any result is
/// fine, a panic fails (proptest reports it), and so do a case slower than
/// 5 s or one allocation over 1 GiB.
fn fuzz(what: &str, base: &[u8], seed: u8, load: &dyn Fn(&[u8]) -> bool) {
    let n = cases();
    let config = Config { cases: n, failure_persistence: None, ..Config::default() };
    let mut runner = TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]));
    let counts = std::cell::Cell::new((0u64, 0u64));
    runner
        .run(&prop::collection::vec(mutation(), 1..6), |ms| {
            let bytes = apply(base, &ms);
            take_largest_allocation();
            let t0 = Instant::now();
            let accepted = load(&bytes);
            let secs = t0.elapsed().as_secs_f64();
            let largest = take_largest_allocation();
            prop_assert!(secs < 5.0, "{what}: one case took {secs:.1} s");
            prop_assert!(largest < 1 << 30, "{what}: allocated {largest} bytes at once");
            let (a, e) = counts.get();
            counts.set(if accepted { (a + 1, e) } else { (a, e + 1) });
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    let (ok, err) = counts.get();
    eprintln!("fuzzed {what}: {} cases ({ok} loaded, {err} errors), no panic, hang or absurd allocation", ok + err);
    assert_eq!(ok + err, n as u64);
}

#[test]
fn fuzz_scenario_toml() {
    let base = std::fs::read(figure8()).unwrap();
    let at = root().join("scenarios/fuzz.toml");
    fuzz("scenario TOML", &base, 1, &|b| {
        let text = String::from_utf8_lossy(b);
        harness::scenario::Scenario::from_str_at(&text, &at).is_ok()
    });
}

#[test]
fn fuzz_urdf() {
    let base = std::fs::read(sarcos7()).unwrap();
    fuzz("URDF", &base, 2, &|b| {
        let text = String::from_utf8_lossy(b);
        harness::sim::arm::SerialArm::from_urdf_str(&text, Path::new("fuzz.urdf")).is_ok()
    });
}

#[test]
fn fuzz_model_file() {
    // a small fitted Tucker model's file
    let ds = harness::data::Dataset::from_path(&sarcos_dir().join("sarcos_inv_test.mat")).unwrap();
    let rows: Vec<usize> = (0..400).collect();
    let fd = harness::learn::FitData::new(&ds, &rows[..350], &rows[350..]);
    let mut p = harness::learn::ModelParams::default_for(harness::learn::ModelKind::Tucker);
    if let Some(tp) = p.get_mut::<harness::learn::params::TensorParams>() {
        tp.rank = Some(3);
        tp.max_epochs = 1;
    }
    let m = harness::learn::FittedModel::fit(&p, &fd, 0, None).unwrap();
    let base = harness::learn::file::to_bytes(&m);
    fuzz("model file", &base, 3, &|b| harness::learn::file::from_bytes(b, Path::new("fuzz.model")).is_ok());
    // past the checksum: mutate the body and refresh the FNV-1a-64 sum, so the parser itself is fuzzed
    let body = &base[..base.len() - 8];
    fuzz("model file, checksum refreshed", body, 6, &|b| {
        let mut f = b.to_vec();
        f.extend_from_slice(&harness::learn::file::fnv1a(b).to_le_bytes());
        harness::learn::file::from_bytes(&f, Path::new("fuzz.model")).is_ok()
    });
}

#[test]
fn fuzz_mat_and_csv_data() {
    let d = tempdir();
    let mat = std::fs::read(sarcos_dir().join("sarcos_inv_test.mat")).unwrap();
    // the first 200 rows of the CSV keep each case fast
    let csv: String = std::fs::read_to_string(sarcos_dir().join("sarcos_inv_test.csv"))
        .unwrap()
        .lines()
        .take(200)
        .map(|l| format!("{l}\n"))
        .collect();
    // parsed from memory (the same code `from_mat`/`from_csv` run after reading the file)
    let pm = d.path().join("sarcos_inv_test.mat");
    fuzz(".mat data", &mat, 4, &|b| harness::data::Dataset::from_mat_bytes(b, &pm).is_ok());
    let pc = d.path().join("fuzz.csv");
    fuzz("CSV data", csv.as_bytes(), 5, &|b| harness::data::Dataset::from_csv_reader(b, &pc).is_ok());
}

#[test]
fn fuzz_onnx_model() {
    // several valid graphs: float32 and float64, an output flattened row by row, Slice/Sqrt/Div nodes
    for (k, file) in ["mlp.onnx", "mlp_f64.onnx", "flat_rows.onnx", "nan_above.onnx"].iter().enumerate() {
        let base = std::fs::read(crate::onnx::fixture(file)).unwrap();
        fuzz(&format!("ONNX model {file}"), &base, 7 + 10 * k as u8, &|b| crate::onnx::load_bytes(b));
    }
}

#[test]
fn fuzz_urdf_chain_selection() {
    // a tree with a hand and fingers, the chain chosen by base_link / tip_link
    let base = crate::robot::panda_like().into_bytes();
    let sel =
        harness::sim::arm::ChainSelect { base_link: Some("panda_link0".into()), tip_link: Some("panda_link8".into()) };
    fuzz("URDF with base_link/tip_link", &base, 8, &|b| {
        let text = String::from_utf8_lossy(b);
        harness::sim::arm::SerialArm::from_urdf_chain(&text, Path::new("fuzz.urdf"), &sel).is_ok()
    });
}
