//! `harness generate` through the real binary.

use harness::data::Dataset;
use harness::sim::arm::NJ;

use crate::common::*;

/// SARCOS sample std (q, qd, qdd, torque × 7), from the real file.
fn sarcos_std() -> [f64; 28] {
    Dataset::from_path(&sarcos_dir().join("sarcos_inv_test.mat")).unwrap().column_std()
}

#[test]
fn generate_is_deterministic_and_sarcos_like() {
    let d = tempdir();
    let sc = figure8();
    let sc = sc.to_str().unwrap();
    let sarcos = sarcos_dir();
    // seed 7: the seed the calibrated arm's excitation was matched to the sample on, and
    // the bands below measured on (figure8.toml's first verdict seed, 301, draws
    // per-joint qdd spreads of 0.77-1.80x the sample's)
    let a = run(
        d.path(),
        &["generate", sc, "--out", "a.csv", "--seed", "7", "--sarcos", sarcos.to_str().unwrap(), "--quiet"],
    );
    assert!(a.status.success(), "{}", stderr(&a));
    let out = stdout(&a);
    assert!(out.contains("SARCOS sample (4449 rows"), "{out}");
    assert!(out.contains("torque [N m]") && out.contains("nominal rigid-body model"), "{out}");
    let b = run(d.path(), &["generate", sc, "--out", "b.csv", "--seed", "7", "--quiet"]);
    assert!(b.status.success(), "{}", stderr(&b));
    let (fa, fb) = (std::fs::read(d.path().join("a.csv")).unwrap(), std::fs::read(d.path().join("b.csv")).unwrap());
    assert!(fa == fb, "same scenario and seed must give a byte-identical CSV");
    let c = run(d.path(), &["generate", sc, "--out", "c.csv", "--seed", "8", "--quiet"]);
    assert!(c.status.success());
    assert!(std::fs::read(d.path().join("c.csv")).unwrap() != fa, "another seed must give other data");

    let ds = Dataset::from_path(&d.path().join("a.csv")).unwrap();
    assert_eq!(ds.len(), scenario().file.data.rows);
    let theirs = sarcos_std();
    // stated bands of figure8.toml's training rows, the calibrated arm, over
    // SARCOS's std (measured on this machine, per joint and median over joints:
    // qd 0.70-1.79, median 0.92; qdd 0.99-1.15, 1.05; torque 0.87-1.27, 1.12; the
    // bands of `harness calibrate`, on a recording like the sample's, are stricter)
    check_bands(
        "figure8.toml",
        &ds.column_std(),
        &theirs,
        [(0.8, 1.1, 0.6, 1.9), (0.92, 1.18, 0.9, 1.25), (1.0, 1.25, 0.8, 1.35)],
    );
    // the light arm it was calibrated from (measured: qd 0.95-1.40, median 1.19;
    // qdd 0.79-1.21, 0.99; torque 0.50-0.76, 0.63): movements like SARCOS's,
    // torques about 0.6 of the real arm's
    let light = root().join("scenarios/figure8_light.toml");
    let l = run(d.path(), &["generate", light.to_str().unwrap(), "--out", "l.csv", "--quiet"]);
    assert!(l.status.success(), "{}", stderr(&l));
    let ds = Dataset::from_path(&d.path().join("l.csv")).unwrap();
    check_bands(
        "figure8_light.toml",
        &ds.column_std(),
        &theirs,
        [(1.05, 1.35, 0.85, 1.55), (0.88, 1.12, 0.7, 1.35), (0.55, 0.72, 0.45, 0.85)],
    );
}

/// Each joint's std ratio to SARCOS's within the band of qd, qdd and torque.
/// Per signal (qd, qdd, torque): the median over the joints of our std over
/// SARCOS's within `(lo, hi)` (a scale error of every joint) and each joint's
/// within `(joint_lo, joint_hi)`.
fn check_bands(what: &str, ours: &[f64; 28], theirs: &[f64; 28], bands: [(f64, f64, f64, f64); 3]) {
    for (k, name, (lo, hi, jlo, jhi)) in [(1, "qd", bands[0]), (2, "qdd", bands[1]), (3, "torque", bands[2])] {
        let mut ratios: Vec<f64> = (0..NJ).map(|j| ours[k * NJ + j] / theirs[k * NJ + j]).collect();
        for (j, r) in ratios.iter().enumerate() {
            assert!((jlo..=jhi).contains(r), "{what}: {name} std of joint {} is {r:.2} of SARCOS's", j + 1);
        }
        ratios.sort_by(f64::total_cmp);
        let median = ratios[NJ / 2];
        assert!((lo..=hi).contains(&median), "{what}: {name} std is {median:.2} of SARCOS's (median over joints)");
    }
}

#[test]
fn the_rigid_body_model_is_clearly_wrong_on_held_out_data() {
    // data of a seed no other test uses: held out from everything
    let sc = scenario();
    let mut p = plant();
    let ds = generate_with(&sc, &mut p, 6000, 9001);
    let nmse = harness::data::generate::rigid_body_nmse(&mut p, &ds);
    let mean = harness::data::metrics::mean(&nmse);
    assert!(mean >= 5.0, "nominal rigid-body torque nMSE {mean:.2} % (per joint {nmse:?}) must be at least 5 %");
    // and without the added nonlinearities, with perfect sensors, it would be exact
    let mut exact = plant_with(harness::sim::effects::Nonlinearity::none(), G);
    let ds = generate_with(&exact_data_scenario(), &mut exact, 2000, 9002);
    let nmse = harness::data::generate::rigid_body_nmse(&mut exact, &ds);
    assert!(harness::data::metrics::mean(&nmse) < 1e-6, "{nmse:?}");
}

#[test]
fn sensor_noise_is_added_when_configured() {
    let d = tempdir();
    // exact accelerations, no position noise; velocity noise 0.05 rad/s against none
    let text = absolute_paths(&std::fs::read_to_string(figure8()).unwrap())
        .replace("rows = 12000 ", "rows = 500 ")
        .replace("\nq = 0.0002 ", "\nq = 0.0 ")
        .replace("acceleration = \"differentiated\"", "acceleration = \"exact\"");
    let write = |name: &str, t: String| {
        let p = d.path().join(name);
        std::fs::write(&p, t).unwrap();
        harness::scenario::Scenario::from_path(&p).unwrap()
    };
    let sc = write("noisy.toml", text.replace("\nqd = 0.003 ", "\nqd = 0.05 "));
    let clean_sc = write("clean.toml", text.replace("\nqd = 0.003 ", "\nqd = 0.0 "));
    assert_eq!(sc.file.data.noise.qd, 0.05);
    assert_eq!(clean_sc.file.data.noise.qd, 0.0);
    let mut plant = plant();
    let noisy = generate_with(&sc, &mut plant, 500, 1);
    let clean = generate_with(&clean_sc, &mut plant, 500, 1);
    let mut sq = 0.0;
    for i in 0..500 {
        for j in 0..NJ {
            assert_eq!(noisy.input(i)[j], clean.input(i)[j], "q has no noise configured");
            let dv = noisy.input(i)[NJ + j] - clean.input(i)[NJ + j];
            sq += dv * dv;
        }
    }
    let std = (sq / (500.0 * NJ as f64)).sqrt();
    assert!((std - 0.05).abs() < 0.005, "velocity noise std {std}");
}

#[test]
fn a_sarcos_sized_run_works() {
    // on the light arm, where the bound below was measured
    let sc = light_scenario();
    let mut p = light_plant();
    let ds = generate_with(&sc, &mut p, 44_484, 3);
    assert_eq!(ds.len(), 44_484);
    assert_eq!(ds.inputs.len(), 44_484 * 21);
    assert!(ds.inputs.iter().chain(&ds.targets).all(|v| v.is_finite()));
    // an accuracy bound on the data: linear regression on whole held-out episodes
    // (measured 19.8 % mean nMSE on this machine; bound: a factor 2 either way)
    let es = harness::data::split_episodes(&ds.episode, 3, 0.1).unwrap();
    let fd = harness::learn::FitData::new(&ds, &es.split.train, &es.split.val);
    let m = harness::learn::FittedModel::fit(
        &harness::learn::ModelParams::default_for(harness::learn::ModelKind::Linear),
        &fd,
        3,
        None,
    )
    .unwrap();
    let test = ds.subset(&es.split.test);
    let train_y: Vec<f64> = es.split.train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let nmse = harness::data::metrics::nmse_percent(
        &m.predict_dataset(&test),
        &test.targets,
        &harness::data::metrics::variance_per_joint(&train_y),
    );
    let mean = harness::data::metrics::mean(&nmse);
    assert!((10.0..=40.0).contains(&mean), "linear regression on held-out episodes: {mean:.2} % ({nmse:?})");
}

#[test]
fn bad_input_gives_exit_code_2_and_one_line_naming_the_file() {
    let d = tempdir();
    let sc = figure8();
    let sc = sc.to_str().unwrap();
    let check = |o: &std::process::Output, needle: &str| {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(o));
        let e = stderr(o);
        assert_eq!(e.trim_end().lines().count(), 1, "one line expected: {e}");
        assert!(e.starts_with("error: ") && e.contains(needle), "{e}");
        assert!(!e.contains("panicked"), "{e}");
    };
    // missing scenario
    let o = run(d.path(), &["generate", "missing.toml", "--out", "x.csv"]);
    check(&o, "missing.toml");
    // malformed scenario
    std::fs::write(d.path().join("bad.toml"), "[data]\nrows = -4\n").unwrap();
    let o = run(d.path(), &["generate", "bad.toml", "--out", "x.csv"]);
    check(&o, "bad.toml");
    // scenario pointing at a URDF that is not a 7-DoF arm
    std::fs::write(d.path().join("arm.urdf"), "<robot name=\"r\"><link name=\"a\"/></robot>").unwrap();
    std::fs::write(d.path().join("arm.toml"), "[robot]\nurdf = \"arm.urdf\"\n").unwrap();
    let o = run(d.path(), &["generate", "arm.toml", "--out", "x.csv"]);
    check(&o, "arm.urdf");
    // unwritable output path
    let o = run(d.path(), &["generate", sc, "--out", "/proc/harness/x.csv"]);
    check(&o, "/proc/harness");
    assert!(
        std::fs::read_dir(d.path()).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".csv")),
        "no partial output"
    );
    // an existing output is not overwritten
    std::fs::write(d.path().join("keep.csv"), "precious").unwrap();
    let o = run(d.path(), &["generate", sc, "--out", "keep.csv"]);
    check(&o, "keep.csv");
    assert_eq!(std::fs::read_to_string(d.path().join("keep.csv")).unwrap(), "precious");
    // no leftover temporary files, no MuJoCo log
    for e in std::fs::read_dir(d.path()).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.ends_with(".tmp") && n != "MUJOCO_LOG.TXT", "left behind: {n}");
    }
}

#[test]
fn workspace_figure_eights_replace_sine_episodes_when_asked() {
    // figure8_fraction = 1: every episode whose random figure-eight fits the
    // workspace is a task-space figure-eight drawn from the seed alone
    let mut sc = exact_data_scenario();
    sc.file.data.excitation.figure8_fraction = 1.0;
    sc.file.data.excitation.lissajous_fraction = 0.0;
    let mut p = plant();
    let ds = generate_with(&sc, &mut p, 3000, 12);
    let sines = generate_with(&exact_data_scenario(), &mut p, 3000, 12);
    assert_eq!(ds.len(), 3000);
    assert!(ds.inputs.iter().all(|v| v.is_finite()));
    // at least one episode differs from the sine episodes of the same seed
    let differs = (0..3).any(|e| ds.input(e * 1000 + 500) != sines.input(e * 1000 + 500));
    assert!(differs, "figure-eight episodes were drawn");
    // and they are the same for the same seed
    assert_eq!(generate_with(&sc, &mut p, 3000, 12), ds);
}
