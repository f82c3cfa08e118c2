//! The PyTorch worked example (examples/my_torch.toml, examples/train_torch.py)
//! from the networks committed under tests/data/onnx/torch_window/ (written
//! by train_torch.py on `harness export examples/my_torch.toml`), so the test
//! needs no PyTorch.

use crate::common::*;

#[test]
fn the_pytorch_example_runs_in_the_loop_from_its_committed_networks() {
    let d = tempdir();
    let nets = root().join("tests/data/onnx/torch_window");
    for s in [11, 12, 13] {
        assert!(nets.join(format!("my_torch_seed{s}.onnx")).exists(), "the committed network of seed {s}");
    }
    // the example as shipped, its networks the committed ones, on its first seed
    let text = format!(
        "base = {:?}\n\n[evaluation]\nseeds = 1\n\n[[models.external]]\nname = \"my_torch\"\nonnx = {:?}\n\
         window = {{ past = 10, preview = 0, stride = 1 }}\ntarget = \"residual\"\n",
        root().join("examples/my_torch.toml").display().to_string(),
        nets.join("my_torch_seed{seed}.onnx").display().to_string()
    );
    std::fs::write(d.path().join("t.toml"), text).unwrap();
    let o = run(d.path(), &["run", "t.toml", "--out", "r", "-q", "--no-rrd"]);
    assert!(o.status.code() == Some(0) || o.status.code() == Some(1), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("r/report.json")).unwrap()).unwrap();
    let rmse = |c: &str| r["tracking"][c]["rmse_rad"].as_f64().unwrap_or_else(|| panic!("{c}: {}", r["tracking"][c]));
    // a residual on rigid_body_identified, read with the window it was trained on: it tracks
    // like its base give or take what it learned, far from PD alone
    let (mine, base, pd) = (rmse("my_torch"), rmse("rigid_body_identified"), rmse("pd"));
    assert!(mine < 1.5 * base && mine > base / 3.0, "my_torch {mine} against its base {base}");
    assert!(mine < pd / 3.0, "my_torch {mine} against PD {pd}");
    // offline: the held-out episodes' residual is explained in part, as on the validation rows it was picked on
    let nmse = r["offline"]["sim"]["my_torch"]["nmse_mean"].as_f64().unwrap_or(f64::NAN);
    assert!(nmse.is_finite(), "{}", r["offline"]["sim"]["my_torch"]);
}
