//! External ONNX models: the fixture networks against an independent Rust
//! computation, scikit-learn pipelines as skl2onnx writes them against
//! scikit-learn's own predictions, standardisation, shape and file errors, a non-finite output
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

/// The recurrent network of `make_fixtures.py` (`lstm.onnx`), computed here
/// in f64 from the same formulas: one LSTM step (ONNX's gate order i, o, f,
/// c) from the state (h, c), then tau = h W2 + b2.
pub struct FixtureLstm {
    pub h: [f64; 8],
    pub c: [f64; 8],
}

impl FixtureLstm {
    pub fn new() -> FixtureLstm {
        FixtureLstm { h: [0.0; 8], c: [0.0; 8] }
    }

    /// The torques for `x`; the state takes the step's result when `advance`.
    pub fn step(&mut self, x: &[f64; NIN], advance: bool) -> [f64; NJ] {
        const H: usize = 8;
        let sig = |z: f64| 1.0 / (1.0 + (-z).exp());
        let gate = |g: usize, h: usize| {
            let mut z = 0.1 * ((h + g) as f64).sin() + 0.05 * ((2 * h) as f64 - g as f64).cos();
            for (i, xi) in x.iter().enumerate() {
                z += xi * 0.3 * (0.5 * i as f64 + 0.9 * h as f64 + 1.7 * g as f64 + 0.1).sin();
            }
            for (k, hk) in self.h.iter().enumerate() {
                z += hk * 0.25 * (0.6 * k as f64 - 0.8 * h as f64 + 1.1 * g as f64).cos();
            }
            z
        };
        let (mut h_next, mut c_next) = ([0.0; H], [0.0; H]);
        for h in 0..H {
            let (i, o, f, c) = (sig(gate(0, h)), sig(gate(1, h)), sig(gate(2, h)), gate(3, h).tanh());
            c_next[h] = f * self.c[h] + i * c;
            h_next[h] = o * c_next[h].tanh();
        }
        let tau = std::array::from_fn(|j| {
            let mut s = 0.2 * j as f64 - 0.5;
            for (h, hh) in h_next.iter().enumerate() {
                s += hh * 0.6 * (0.3 * h as f64 + 0.9 * j as f64).cos();
            }
            s
        });
        if advance {
            (self.h, self.c) = (h_next, c_next);
        }
        tau
    }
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
    // (torch_mlp*.onnx: nn.Sequential(Linear, Tanh, Linear) exported by PyTorch, make_torch_fixtures.py)
    for file in ["mlp.onnx", "mlp_f64.onnx", "mlp_batch1.onnx"].into_iter().chain(TORCH_MLP) {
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

/// A fixture of `make_sklearn_fixtures.py`: its probe rows and scikit-learn's
/// own predictions on them.
fn sklearn_probe(name: &str) -> Vec<([f64; NIN], Vec<f64>)> {
    let text = std::fs::read_to_string(fixture(&format!("sklearn_{name}.csv"))).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|c| c.parse().unwrap()).collect();
            (std::array::from_fn(|i| v[i]), v[NIN..].to_vec())
        })
        .collect()
}

#[test]
fn scikit_learn_pipelines_as_skl2onnx_writes_them_predict_what_scikit_learn_predicts() {
    // StandardScaler + MLPRegressor: an ai.onnx.ml Scaler (harness's) before
    // the network; MinMaxScaler + Ridge: an ai.onnx.ml LinearRegressor (tract's)
    for name in ["scaler_mlp", "minmax_ridge"] {
        let m =
            OnnxModel::load(name, &fixture(&format!("sklearn_{name}.onnx")), None).unwrap_or_else(|e| panic!("{e}"));
        let probe = sklearn_probe(name);
        assert_eq!(probe.len(), 64);
        let ds = dataset(&probe.iter().map(|(x, _)| *x).collect::<Vec<_>>());
        let batch = m.try_predict_dataset(&ds).unwrap();
        let (mut worst, mut size): (f64, f64) = (0.0, 0.0);
        for (k, (x, want)) in probe.iter().enumerate() {
            let mut y = [0.0; NJ];
            m.try_predict(x, &mut y).unwrap();
            for j in 0..NJ {
                // float32 arithmetic against scikit-learn's float64, relative to the torque's size
                let tol = 1e-4 * (1.0 + want[j].abs());
                worst = worst.max((y[j] - want[j]).abs() / tol).max((batch[k * NJ + j] - want[j]).abs() / tol);
                size = size.max(want[j].abs());
            }
        }
        assert!(worst <= 1.0, "{name}: largest deviation {worst} of the tolerance");
        assert!(size > 1.0, "{name}: predictions of size {size}");
    }
}

#[test]
fn an_ai_onnx_ml_operator_harness_does_not_run_is_refused_by_name() {
    // StandardScaler + SVR: a Scaler (run) and an SVMRegressor (not)
    let e = OnnxModel::load("svr", &fixture("sklearn_scaler_svr.onnx"), None).unwrap_err().to_string();
    assert!(e.contains("'svr'") && e.contains("sklearn_scaler_svr.onnx"), "{e}");
    assert!(e.contains("`SVMRegressor`") && !e.contains("`Scaler`"), "{e}");
    assert!(e.contains("it runs Scaler, Normalizer, LinearRegressor"), "{e}");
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
    // a graph whose weights are in a file beside it (torch's default export), moved without that file
    let moved = d.path().join("torch_mlp.onnx");
    std::fs::copy(fixture("torch_mlp.onnx"), &moved).unwrap();
    let e = OnnxModel::load("mine", &moved, None).unwrap_err().to_string();
    assert!(e.contains("'mine'") && e.contains("torch_mlp.onnx") && e.contains("torch_mlp.onnx.data"), "{e}");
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
fn a_recurrent_fixture_carries_its_state_as_a_recomputation_does_per_tick_and_through_episodes() {
    carries_its_state_like_the_recomputation("lstm.onnx");
}

#[test]
fn what_torch_onnx_export_writes_for_an_lstm_with_its_state_as_inputs_runs_like_the_recomputation() {
    // nn.LSTM(21, 8) + nn.Linear(8, 7) with lstm.onnx's weights, exported by
    // PyTorch 2.16 (make_torch_fixtures.py): by its default exporter (opset
    // 20, the weights in torch_lstm.onnx.data beside it; Slice, LSTM,
    // Transpose, Reshape, Gather, Gemm) and by the TorchScript one (LSTM,
    // Squeeze, Gather, Gemm), the gates reordered by the exporter
    for file in TORCH_LSTM {
        carries_its_state_like_the_recomputation(file);
    }
}

/// The files PyTorch's exporters wrote (make_torch_fixtures.py).
const TORCH_MLP: [&str; 2] = ["torch_mlp.onnx", "torch_mlp_script.onnx"];
const TORCH_LSTM: [&str; 2] = ["torch_lstm.onnx", "torch_lstm_script.onnx"];

fn carries_its_state_like_the_recomputation(file: &str) {
    let m = OnnxModel::load("lstm", &fixture(file), None).unwrap_or_else(|e| panic!("{file}: {e}"));
    assert!(m.has_memory() && !m.batched(), "{file}: a model with memory, scored row by row");
    let xs = inputs(80);
    // per tick, the state advanced every tick
    let mut s = m.fresh_state().unwrap();
    let mut want = FixtureLstm::new();
    let (mut worst, mut moved): (f64, f64) = (0.0, 0.0);
    let first = FixtureLstm::new().step(&xs[0], false);
    for x in &xs {
        let mut y = [0.0; NJ];
        m.try_step(x, &mut s, true, &mut y).unwrap();
        let w = want.step(x, true);
        for j in 0..NJ {
            worst = worst.max((y[j] - w[j]).abs());
            moved = moved.max((w[j] - first[j]).abs());
        }
    }
    assert!(worst < 1e-5, "{file} per tick: largest deviation {worst:e}");
    // the state matters: the same input gives other torques later in the sequence
    assert!(moved > 0.05, "{file}: the state changes the output by {moved}");
    // a step that does not advance leaves the state as it was
    let (mut a, mut b) = ([0.0; NJ], [0.0; NJ]);
    m.try_step(&xs[3], &mut s, false, &mut a).unwrap();
    m.try_step(&xs[3], &mut s, false, &mut b).unwrap();
    assert_eq!(a, b, "{file}");
    let w = want.step(&xs[3], false);
    assert!((0..NJ).all(|j| (a[j] - w[j]).abs() < 1e-5), "{file}");
    // offline: two episodes in time order, the state fresh at the second's first row
    let mut ds = dataset(&xs);
    for e in ds.episode.iter_mut().skip(50) {
        *e = 1;
    }
    let pred = m.try_predict_dataset(&ds).unwrap();
    let mut want = FixtureLstm::new();
    let mut worst: f64 = 0.0;
    for (k, x) in xs.iter().enumerate() {
        if k == 50 {
            want = FixtureLstm::new();
        }
        let w = want.step(x, true);
        for j in 0..NJ {
            worst = worst.max((pred[k * NJ + j] - w[j]).abs());
        }
    }
    assert!(worst < 1e-5, "{file} through two episodes: largest deviation {worst:e}");
}

#[test]
fn in_the_closed_loop_a_recurrent_model_steps_at_the_rows_rate_and_starts_fresh_each_rollout() {
    let m = OnnxModel::load("lstm", &fixture("lstm.onnx"), None).unwrap();
    let mut plant = static_plant();
    let dt = 1e-3;
    let mut r = Sampled { dt, ..Default::default() };
    for k in 0..300 {
        let t = k as f64 * dt;
        let w = 2.0 * std::f64::consts::PI;
        let q: [f64; NJ] = std::array::from_fn(|j| Q0[j] + 0.1 * (w * t + j as f64).sin());
        let qd: [f64; NJ] = std::array::from_fn(|j| 0.1 * w * (w * t + j as f64).cos());
        let qdd: [f64; NJ] = std::array::from_fn(|j| -0.1 * w * w * (w * t + j as f64).sin());
        r.q.push(q);
        r.qd.push(qd);
        r.qdd.push(qdd);
        r.ee.push([0.0; 3]);
    }
    // a 1 kHz loop over rows of 100 Hz: the state advances every 10th tick
    let ls = LoopSettings { memory_every: 10, ..LoopSettings::exact([60.0; NJ], [6.0; NJ], 1) };
    let ro = run_closed_loop(&mut plant, &r, &ls, &Feedforward::Model(&m), "lstm");
    assert!(ro.diverged.is_none() && ro.len() == 300);
    let mut want = FixtureLstm::new();
    let mut worst: f64 = 0.0;
    for k in 0..300 {
        let x: [f64; NIN] = std::array::from_fn(|i| [r.q[k], r.qd[k], r.qdd[k]][i / NJ][i % NJ]);
        let w = want.step(&x, k.is_multiple_of(10));
        for j in 0..NJ {
            worst = worst.max((ro.u_ff[k][j] - w[j]).abs());
        }
    }
    assert!(worst < 1e-5, "feedforward against the recomputation: largest deviation {worst:e}");
    // a second rollout starts from the fresh state: the same feedforward
    let again = run_closed_loop(&mut plant, &r, &ls, &Feedforward::Model(&m), "lstm");
    assert_eq!(again.u_ff, ro.u_ff);
    // stepped every tick instead, the feedforward differs
    let every_tick = run_closed_loop(
        &mut plant,
        &r,
        &LoopSettings { memory_every: 1, ..ls.clone() },
        &Feedforward::Model(&m),
        "lstm",
    );
    assert_ne!(every_tick.u_ff, ro.u_ff);
}

#[test]
fn a_recurrent_model_that_does_not_return_its_next_state_is_refused_naming_the_states() {
    let e = OnnxModel::load("mine", &fixture("lstm_no_next_c.onnx"), None).unwrap_err().to_string();
    assert!(e.contains("'mine'") && e.contains("lstm_no_next_c.onnx"), "{e}");
    assert!(e.contains("`h`, `c`") && e.contains("expected 3 outputs, the graph has 2"), "{e}");
}

/// The window network of `make_fixtures.py` (`window.onnx`) on a raw
/// sample of 3 rows (63 values), in f64.
fn fixture_window(x: &[f64]) -> [f64; NJ] {
    const H: usize = 16;
    let mut a = [0.0; H];
    for (h, a) in a.iter_mut().enumerate() {
        let mut s = 0.1 * (0.9 * h as f64).cos();
        for (i, xi) in x.iter().enumerate() {
            s += xi * 0.15 * (0.3 * i as f64 + 1.1 * h as f64 + 0.2).sin();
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

#[test]
fn a_window_model_sees_the_rows_around_each_row_within_its_episode_and_the_reference_around_each_tick() {
    use harness::learn::onnx::Window;
    let w = Window::desired(1, 1, 2);
    let xs = inputs(40);
    let mut ds = dataset(&xs);
    for e in ds.episode.iter_mut().skip(25) {
        *e = 1;
    }
    // rows 2 apart within each episode, its first or last row beyond its ends
    let sample = |i: usize| -> Vec<f64> {
        let (lo, hi) = if i < 25 { (0, 24) } else { (25, 39) };
        [i as isize - 2, i as isize, i as isize + 2].iter().flat_map(|&j| xs[j.clamp(lo, hi) as usize]).collect()
    };
    for file in ["window.onnx", "window_flat.onnx"] {
        let m = OnnxModel::load_with("win", &fixture(file), None, Some(w)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(m.batched(), "{file}");
        let pred = m.try_predict_dataset(&ds).unwrap();
        let mut worst: f64 = 0.0;
        for i in 0..xs.len() {
            let want = fixture_window(&sample(i));
            for j in 0..NJ {
                worst = worst.max((pred[i * NJ + j] - want[j]).abs());
            }
        }
        assert!(worst < 1e-5, "{file} offline: largest deviation {worst:e}");
    }
    // in a 1 kHz loop over 100 Hz rows: the reference 20 ticks before and after the tick
    let m = OnnxModel::load_with("win", &fixture("window.onnx"), None, Some(w)).unwrap();
    let mut plant = static_plant();
    let r = sines_200();
    let ls = LoopSettings { memory_every: 10, ..LoopSettings::exact([60.0; NJ], [6.0; NJ], 1) };
    let ro = run_closed_loop(&mut plant, &r, &ls, &Feedforward::Model(&m), "win");
    assert!(ro.diverged.is_none() && ro.len() == 200);
    let row = |t: isize| -> [f64; NIN] {
        let t = t.clamp(0, 199) as usize;
        std::array::from_fn(|i| [r.q[t], r.qd[t], r.qdd[t]][i / NJ][i % NJ])
    };
    let mut worst: f64 = 0.0;
    for k in 0..200isize {
        let s: Vec<f64> = [k - 20, k, k + 20].iter().flat_map(|&t| row(t)).collect();
        let want = fixture_window(&s);
        for j in 0..NJ {
            worst = worst.max((ro.u_ff[k as usize][j] - want[j]).abs());
        }
    }
    assert!(worst < 1e-5, "closed loop: largest deviation {worst:e}");
}

#[test]
fn a_window_that_does_not_match_the_declared_input_is_refused_naming_both_shapes() {
    use harness::learn::onnx::Window;
    // a [N, 3, 21] graph for a window of 5 rows; a [N, 21] graph for any window
    let e = OnnxModel::load_with("win", &fixture("window.onnx"), None, Some(Window::desired(2, 2, 1)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("'win'") && e.contains("window.onnx") && e.contains("[N, 5, 21] or [N, 105]"), "{e}");
    assert!(e.contains("N,3,21"), "{e}");
    let e = OnnxModel::load_with("win", &fixture("mlp.onnx"), None, Some(Window::desired(1, 1, 1)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("mlp.onnx") && e.contains("[N, 3, 21] or [N, 63]") && e.contains("N,21"), "{e}");
}

/// 200 ticks at 1 kHz of a sine per joint around `Q0`.
fn sines_200() -> Sampled {
    let dt = 1e-3;
    let mut r = Sampled { dt, ..Default::default() };
    for k in 0..200 {
        let t = k as f64 * dt;
        r.q.push(std::array::from_fn(|j| Q0[j] + 0.2 * (3.0 * t + j as f64).sin()));
        r.qd.push(std::array::from_fn(|j| 0.6 * (3.0 * t + j as f64).cos()));
        r.qdd.push(std::array::from_fn(|j| -1.8 * (3.0 * t + j as f64).sin()));
        r.ee.push([0.0; 3]);
    }
    r
}

/// A window with the measured state and past commands, [N, 3, 42].
fn history_window() -> harness::learn::onnx::Window {
    harness::learn::onnx::Window { measured: true, commands: true, ..harness::learn::onnx::Window::desired(1, 1, 2) }
}

#[test]
fn a_window_with_the_measured_state_and_past_commands_reads_them_on_the_commands_timeline() {
    use harness::data::HIST;
    let w = history_window();
    let m = OnnxModel::load_with("hist", &fixture("window_history.onnx"), None, Some(w)).unwrap();
    // offline: each row's history is its own (measured at its command's time, the command a row before)
    let xs = inputs(40);
    let mut ds = dataset(&xs);
    for e in ds.episode.iter_mut().skip(25) {
        *e = 1;
    }
    let hist = |i: usize| -> [f64; HIST] { std::array::from_fn(|c| 0.3 * (0.7 * i as f64 + 0.45 * c as f64).cos()) };
    ds.history = (0..40).flat_map(hist).collect();
    let sample = |i: usize| -> Vec<f64> {
        let lo = if i < 25 { 0 } else { 25 };
        let hi = if i < 25 { 24 } else { 39 };
        let mut s = Vec::new();
        for o in [-2isize, 0, 2] {
            s.extend(xs[(i as isize + o).clamp(lo, hi) as usize]);
            // rows ahead read the newest history, rows before the start the first
            s.extend(hist((i as isize + o.min(0)).max(lo) as usize));
        }
        s
    };
    let pred = m.try_predict_dataset(&ds).unwrap();
    let mut worst: f64 = 0.0;
    for i in 0..40 {
        let want = fixture_window(&sample(i));
        for j in 0..NJ {
            worst = worst.max((pred[i * NJ + j] - want[j]).abs());
        }
    }
    assert!(worst < 1e-5, "offline: largest deviation {worst:e}");
    // rows without a history (a CSV file, the SARCOS data) are refused, not padded
    ds.history.clear();
    let e = m.try_predict_dataset(&ds).unwrap_err().to_string();
    assert!(e.contains("'hist'") && e.contains("carry none"), "{e}");

    // in a 1 kHz loop over 100 Hz rows, with noisy feedback and a preview of 5 ticks: the
    // measured state 20 ticks back and now, each with the command sent 10 ticks before it
    let mut plant = static_plant();
    let r = sines_200();
    let ls = LoopSettings {
        memory_every: 10,
        preview: 5,
        noise_q: 1e-3,
        noise_qd: 1e-2,
        noise_seed: 3,
        ..LoopSettings::exact([60.0; NJ], [6.0; NJ], 1)
    };
    let ro = run_closed_loop(&mut plant, &r, &ls, &Feedforward::Model(&m), "hist");
    assert!(ro.diverged.is_none() && ro.len() == 200);
    assert_ne!(ro.q_meas[50], ro.q[50], "the feedback is noisy");
    let mut worst: f64 = 0.0;
    for k in 0..200isize {
        let mut s = Vec::new();
        for o in [-2isize, 0, 2] {
            let t = (k + 5 + 10 * o).clamp(0, 199) as usize;
            s.extend(r.q[t].iter().chain(&r.qd[t]).chain(&r.qdd[t]));
            let tm = k + 10 * o.min(0);
            let tq = tm.max(0) as usize;
            s.extend(ro.q_meas[tq].iter().chain(&ro.qd_meas[tq]));
            s.extend(if tm - 10 < 0 { [0.0; NJ] } else { ro.u[(tm - 10) as usize] });
        }
        let want = fixture_window(&s);
        for j in 0..NJ {
            worst = worst.max((ro.u_ff[k as usize][j] - want[j]).abs());
        }
    }
    assert!(worst < 1e-5, "closed loop: largest deviation {worst:e}");
}

#[test]
fn a_window_with_a_history_is_checked_against_the_file_and_takes_no_standardisation() {
    let w = history_window();
    // a graph of 21-value rows for a window of 42-value rows, and the other way round
    let e = OnnxModel::load_with("hist", &fixture("window.onnx"), None, Some(w)).unwrap_err().to_string();
    assert!(e.contains("'hist'") && e.contains("window.onnx") && e.contains("[N, 3, 42] or [N, 126]"), "{e}");
    assert!(e.contains("N,3,21") && e.contains("measured q, qd") && e.contains("command one row before"), "{e}");
    let plain = harness::learn::onnx::Window::desired(1, 1, 2);
    let e = OnnxModel::load_with("hist", &fixture("window_history.onnx"), None, Some(plain)).unwrap_err().to_string();
    assert!(e.contains("[N, 3, 21] or [N, 63]") && e.contains("N,3,42"), "{e}");
    let only_measured = harness::learn::onnx::Window { commands: false, ..w };
    let e = OnnxModel::load_with("hist", &fixture("window_history.onnx"), None, Some(only_measured))
        .unwrap_err()
        .to_string();
    assert!(e.contains("[N, 3, 35]"), "{e}");
    let d = tempdir();
    let std = d.path().join("std.json");
    std::fs::write(&std, "{}").unwrap();
    let e = OnnxModel::load_with("hist", &fixture("window_history.onnx"), Some(&std), Some(w)).unwrap_err().to_string();
    assert!(e.contains("std.json") && e.contains("takes no standardisation file"), "{e}");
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
    OnnxModel::from_bytes("fuzz", Path::new("fuzz.onnx"), b, None, None).is_ok()
}
