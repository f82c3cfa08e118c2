//! External ONNX models: the fixture networks against an independent Rust
//! computation, standardisation, shape and file errors, a non-finite output
//! in the closed loop, and the per-call allocations of tract.

use std::path::{Path, PathBuf};

use harness::control::{run_closed_loop, Feedforward, LoopSettings};
use harness::data::motion::Sampled;
use harness::data::{Dataset, NIN, NJ};
use harness::learn::onnx::OnnxModel;

use crate::common::*;

pub fn fixture(name: &str) -> PathBuf {
    root().join("tests/data/onnx").join(name)
}

/// The network of `make_fixtures.py`, computed here in f64 from the same formulas.
pub fn fixture_mlp(x: &[f64; NIN]) -> [f64; NJ] {
    const H: usize = 16;
    let mut a = [0.0; H];
    for (h, a) in a.iter_mut().enumerate() {
        let mut s = 0.1 * (0.9 * h as f64).cos();
        for (i, xi) in x.iter().enumerate() {
            s += xi * 0.2 * (0.7 * i as f64 + 1.3 * h as f64 + 0.5).sin();
        }
        *a = s.tanh();
    }
    std::array::from_fn(|j| {
        let mut s = 0.3 * j as f64 - 1.0;
        for (h, ah) in a.iter().enumerate() {
            s += ah * 0.5 * (0.4 * h as f64 - 1.1 * j as f64 + 0.2).cos();
        }
        s
    })
}

/// Deterministic inputs of SARCOS-like magnitude.
fn inputs(n: usize) -> Vec<[f64; NIN]> {
    (0..n).map(|k| std::array::from_fn(|i| 1.5 * ((k * 31 + i * 7) as f64 * 0.37).sin())).collect()
}

fn dataset(xs: &[[f64; NIN]]) -> Dataset {
    let mut d = Dataset::with_capacity(xs.len());
    for x in xs {
        let q: [f64; NJ] = std::array::from_fn(|j| x[j]);
        let qd: [f64; NJ] = std::array::from_fn(|j| x[NJ + j]);
        let qdd: [f64; NJ] = std::array::from_fn(|j| x[2 * NJ + j]);
        d.push(&q, &qd, &qdd, &[0.0; NJ], 0);
    }
    d
}

#[test]
fn the_fixture_networks_predict_what_an_independent_computation_gives() {
    // 300 rows: more than one [256, 21] batch, the last one padded
    let xs = inputs(300);
    let ds = dataset(&xs);
    // (a graph declared for one row is re-typed for the batch shape: its Gemm allows it)
    for file in ["mlp.onnx", "mlp_f64.onnx", "mlp_batch1.onnx"] {
        let m = OnnxModel::load("fixture", &fixture(file), None).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(m.batched(), "{file}");
        let batch = m.try_predict_dataset(&ds).unwrap();
        let mut worst: f64 = 0.0;
        for (k, x) in xs.iter().enumerate() {
            let want = fixture_mlp(x);
            let mut y = [0.0; NJ];
            m.try_predict(x, &mut y).unwrap();
            for j in 0..NJ {
                worst = worst.max((y[j] - want[j]).abs()).max((batch[k * NJ + j] - want[j]).abs());
            }
        }
        assert!(worst < 1e-5, "{file}: largest deviation {worst:e}");
        // not a trivially small network output
        let spread: f64 = xs.iter().map(|x| fixture_mlp(x)[0]).fold(0.0, |a, v| a.max(v.abs()));
        assert!(spread > 0.5, "{file}: outputs of size {spread}");
    }
}

#[test]
fn a_standardisation_file_scales_inputs_and_outputs() {
    let d = tempdir();
    let x_mean: Vec<f64> = (0..NIN).map(|i| 0.1 * i as f64).collect();
    let x_std: Vec<f64> = (0..NIN).map(|i| 1.0 + 0.05 * i as f64).collect();
    let y_mean: Vec<f64> = (0..NJ).map(|j| 2.0 - j as f64).collect();
    let y_std: Vec<f64> = (0..NJ).map(|j| 3.0 + j as f64).collect();
    let p = d.path().join("std.json");
    let j = serde_json::json!({"x_mean": x_mean, "x_std": x_std, "y_mean": y_mean, "y_std": y_std});
    std::fs::write(&p, j.to_string()).unwrap();
    let m = OnnxModel::load("scaled", &fixture("mlp.onnx"), Some(&p)).unwrap();
    for x in inputs(20) {
        let xs: [f64; NIN] = std::array::from_fn(|i| (x[i] - x_mean[i]) / x_std[i]);
        let z = fixture_mlp(&xs);
        let mut y = [0.0; NJ];
        m.try_predict(&x, &mut y).unwrap();
        for k in 0..NJ {
            let want = z[k] * y_std[k] + y_mean[k];
            assert!((y[k] - want).abs() < 1e-4, "joint {k}: {} vs {want}", y[k]);
        }
    }
    // a wrong-shaped or non-positive standardisation is refused, naming the key
    for (bad, key) in [
        (serde_json::json!({"x_mean": vec![0.0; 20], "x_std": x_std, "y_mean": y_mean, "y_std": y_std}), "x_mean"),
        (serde_json::json!({"x_mean": x_mean, "x_std": x_std, "y_mean": y_mean, "y_std": vec![0.0; 7]}), "y_std"),
    ] {
        std::fs::write(&p, bad.to_string()).unwrap();
        let e = OnnxModel::load("scaled", &fixture("mlp.onnx"), Some(&p)).unwrap_err().to_string();
        assert!(e.contains("scaled") && e.contains(key) && e.contains("std.json"), "{e}");
    }
}

#[test]
fn missing_foreign_and_wrong_shaped_files_are_refused_naming_the_model_and_the_expectation() {
    let d = tempdir();
    let missing = d.path().join("nope.onnx");
    let e = OnnxModel::load("mine", &missing, None).unwrap_err().to_string();
    assert!(e.contains("'mine'") && e.contains("nope.onnx") && e.contains("cannot read"), "{e}");
    let text = d.path().join("text.onnx");
    std::fs::write(&text, "this is not a protobuf\n").unwrap();
    let e = OnnxModel::load("mine", &text, None).unwrap_err().to_string();
    assert!(e.contains("'mine'") && e.contains("text.onnx") && e.contains("not a usable ONNX model"), "{e}");
    let e = OnnxModel::load("mine", &fixture("wrong_inputs.onnx"), None).unwrap_err().to_string();
    assert!(e.contains("'mine'") && e.contains("[N, 21]") && e.contains("20"), "{e}");
    let e = OnnxModel::load("mine", &fixture("wrong_outputs.onnx"), None).unwrap_err().to_string();
    assert!(e.contains("'mine'") && e.contains("[1, 7]") && e.contains("[1, 6]"), "{e}");
    // a declared input order: harness's is accepted, another refused
    assert!(OnnxModel::load("mine", &fixture("declared.onnx"), None).is_ok());
    let e = OnnxModel::load("mine", &fixture("declared_other.onnx"), None).unwrap_err().to_string();
    assert!(e.contains("declared_other.onnx") && e.contains("harness_inputs") && e.contains("\"qd1,qd2"), "{e}");
    // more than one output: refused, not the first one used
    let e = OnnxModel::load("mine", &fixture("two_outputs.onnx"), None).unwrap_err().to_string();
    assert!(e.contains("two_outputs.onnx") && e.contains("expected one output [N, 7]") && e.contains("has 2"), "{e}");
}

#[test]
fn a_flattened_output_is_batched_only_when_its_rows_come_out_row_by_row() {
    let xs = inputs(300);
    let ds = dataset(&xs);
    for (file, batched) in [("flat_rows.onnx", true), ("flat_joints.onnx", false)] {
        let m = OnnxModel::load("flat", &fixture(file), None).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(m.batched(), batched, "{file}: {:?}", m.batch_note());
        if !batched {
            let why = m.batch_note().unwrap();
            // row 0 of a joint-major flattening holds joint 1 of rows 0-6: right at joint 1, wrong from joint 2
            assert!(why.contains("not row by row") && why.contains("row 0 ") && why.contains("joint 2:"), "{why}");
        }
        // either way the offline score holds each row's own torques
        let got = m.try_predict_dataset(&ds).unwrap();
        let worst = xs
            .iter()
            .enumerate()
            .flat_map(|(k, x)| (0..NJ).map(move |j| (k, j, x)))
            .map(|(k, j, x)| (got[k * NJ + j] - fixture_mlp(x)[j]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "{file}: largest deviation {worst:e}");
    }
}

#[test]
fn a_non_finite_output_mid_run_stops_the_loop_as_diverged_with_the_time() {
    // finite while q1 <= 0.5 rad, NaN beyond: the reference crosses 0.5 rad at 1 s
    let m = OnnxModel::load("nan_above", &fixture("nan_above.onnx"), None).unwrap();
    let mut plant = static_plant();
    let dt = 1e-3;
    let n = 2000;
    let mut r = Sampled { dt, ..Default::default() };
    for k in 0..n {
        let t = k as f64 * dt;
        let mut q = Q0;
        q[0] = 0.3 + 0.2 * t;
        let mut qd = [0.0; NJ];
        qd[0] = 0.2;
        r.q.push(q);
        r.qd.push(qd);
        r.qdd.push([0.0; NJ]);
        r.ee.push([0.0; 3]);
    }
    let ls = LoopSettings::exact([60.0; NJ], [6.0; NJ], 1);
    let ro = run_closed_loop(&mut plant, &r, &ls, &Feedforward::Model(&m), "nan_above");
    let (at, msg) = ro.diverged.clone().expect("the NaN output stops the run");
    assert!((at - 1.0).abs() < 0.01, "stopped at {at} s");
    assert!(msg.contains("non-finite") && msg.contains("t = 1.0"), "{msg}");
    assert!(ro.len() >= 990 && ro.len() <= 1010, "{} ticks", ro.len());
}

#[test]
fn tract_allocates_a_bounded_number_of_times_per_tick() {
    // the cost is stated in docs/models.md; this shows it does not grow with the run
    let m = OnnxModel::load("fixture", &fixture("mlp.onnx"), None).unwrap();
    let xs = inputs(200);
    let mut y = [0.0; NJ];
    for x in &xs[..10] {
        m.try_predict(x, &mut y).unwrap();
    }
    let a0 = crate::alloc_count::allocations();
    for x in &xs[..100] {
        m.try_predict(x, &mut y).unwrap();
    }
    let first = crate::alloc_count::allocations() - a0;
    let a1 = crate::alloc_count::allocations();
    for x in &xs[100..200] {
        m.try_predict(x, &mut y).unwrap();
    }
    let second = crate::alloc_count::allocations() - a1;
    eprintln!("tract: {} allocations per [1, 21] call", first as f64 / 100.0);
    assert_eq!(first, second, "allocations per call are the same from call to call");
    assert!(first > 0, "the count works");
}

/// Bytes of a fixture, for the fuzzer.
pub fn load_bytes(b: &[u8]) -> bool {
    OnnxModel::from_bytes("fuzz", Path::new("fuzz.onnx"), b, None).is_ok()
}
