//! Rerun recordings: decode the written file and compare it with the run.

use std::collections::BTreeMap;

use harness::eval::record::{
    offline_path, series_path, trail_path, DOC_REPORT, DOC_SCENARIO, EVENTS, REFERENCE_PATH, SIGNALS,
};
use harness::sim::arm::NJ;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

use crate::common::*;

/// Every chunk of the file, grouped by entity path (in file order).
fn decode(path: &std::path::Path) -> BTreeMap<String, Vec<Chunk>> {
    let file = std::io::BufReader::new(std::fs::File::open(path).expect("recording exists"));
    let mut out: BTreeMap<String, Vec<Chunk>> = BTreeMap::new();
    for msg in DecoderApp::decode_eager(file).expect("an .rrd file") {
        if let LogMsg::ArrowMsg(_, arrow) = msg.expect("decodes") {
            let c = Chunk::from_arrow_msg(&arrow).expect("a chunk");
            out.entry(c.entity_path().to_string().trim_start_matches('/').to_string()).or_default().push(c);
        }
    }
    out
}

/// The scalar rows of an entity (7 values each).
fn scalar_rows(chunks: &[Chunk]) -> Vec<Vec<f64>> {
    let comp = rerun::Scalars::descriptor_scalars().component;
    chunks.iter().flat_map(|c| c.iter_slices::<f64>(comp).map(|s| s.to_vec()).collect::<Vec<_>>()).collect()
}

#[test]
fn the_recording_holds_the_run() {
    let d = tempdir();
    let sc = harness::scenario::Scenario::from_path(&root().join("scenarios/ci.toml")).unwrap();
    let arm = harness::sim::arm::SerialArm::from_path(&sc.urdf).unwrap();
    let opt = harness::eval::run::RunOptions {
        out: Some(d.path().join("r")),
        rrd: None,
        no_rrd: false,
        force: false,
        sarcos: Some(sarcos_dir()),
        require_sarcos: true,
        quiet: true,
    };
    let mut plan = sc.run_plan(&arm);
    plan.seeds.truncate(1);
    let o = harness::eval::run::run(&plan, &arm, &opt, None).unwrap();
    let path = d.path().join("r/recording.rrd");
    let bytes = std::fs::metadata(&path).unwrap().len();
    assert!(bytes > 10_000, "{bytes} bytes");
    assert_eq!(o.report["recording"]["rerun"], "0.36.3");
    assert_eq!(o.report["versions"]["rerun"], "0.36.3");
    let chunks = decode(&path);
    for e in [REFERENCE_PATH, DOC_SCENARIO, DOC_REPORT, EVENTS] {
        assert!(chunks.contains_key(e), "{e} missing; have {:?}", chunks.keys().collect::<Vec<_>>());
    }
    for ro in &o.rollouts {
        let c = &ro.controller;
        assert!(chunks.contains_key(&trail_path(c)), "{c} trail");
        for i in 0..NJ {
            let p = harness::eval::record::link_path(c, &arm, i);
            assert!(chunks.contains_key(&p), "{p}");
            assert_eq!(p.matches('/').count(), 2 + i, "{p}: nested under its parent link");
        }
        // the first link's transform is its world pose (the base is the world frame)
        let comp = rerun::Transform3D::descriptor_translation().component;
        let tr: Vec<[f32; 3]> = chunks[&harness::eval::record::link_path(c, &arm, 0)]
            .iter()
            .flat_map(|ch| ch.iter_slices::<[f32; 3]>(comp).flat_map(|s| s.to_vec()).collect::<Vec<_>>())
            .collect();
        assert_eq!(tr.len(), ro.len().div_ceil(harness::eval::record::POSE_DECIMATION));
        for (m, t) in tr.iter().enumerate().step_by(50) {
            let k = m * harness::eval::record::POSE_DECIMATION;
            assert_eq!(*t, ro.links[k][0].0.map(|v| v as f32), "{c} link 1 at tick {k}");
        }
        let rows: BTreeMap<&str, Vec<Vec<f64>>> =
            SIGNALS.iter().map(|s| (*s, scalar_rows(&chunks[&series_path(c, s)]))).collect();
        for (s, r) in &rows {
            assert_eq!(r.len(), ro.len(), "{c}/{s}: one row per control tick");
            assert!(r.iter().all(|v| v.len() == NJ), "{c}/{s}: 7 joints per row");
        }
        // values equal the rollout's
        for k in (0..ro.len()).step_by(97) {
            for j in 0..NJ {
                assert_eq!(rows["q"][k][j], ro.q[k][j], "{c} q tick {k} joint {j}");
                assert_eq!(rows["u"][k][j], ro.u[k][j], "{c} u tick {k} joint {j}");
                assert_eq!(rows["u_ff"][k][j], ro.u_ff[k][j]);
                assert_eq!(rows["u_fb"][k][j], ro.u_fb[k][j]);
                assert_eq!(rows["error"][k][j], rows["q_des"][k][j] - ro.q[k][j]);
            }
        }
    }
    for m in ["linear", "tucker"] {
        for source in ["sim", "sarcos"] {
            let t = scalar_rows(&chunks[&offline_path(source, m, "true")]);
            let p = scalar_rows(&chunks[&offline_path(source, m, "predicted")]);
            assert_eq!(t.len(), p.len());
            assert!(!t.is_empty() && t[0].len() == NJ, "{source}/{m}");
        }
    }
}

#[test]
fn an_unwritable_recording_path_fails_before_the_simulation() {
    let d = tempdir();
    let sc = root().join("scenarios/ci.toml");
    let t = std::time::Instant::now();
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r", "--rrd", "/proc/harness/x.rrd", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("recording") && e.contains("/proc/harness/x.rrd"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 2.0, "must fail before the work starts");
    assert!(!d.path().join("r").exists());
    // --no-rrd writes none
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r", "--no-rrd", "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!d.path().join("r/recording.rrd").exists());
}

#[test]
fn generate_and_sarcos_write_recordings_too() {
    let d = tempdir();
    let sc = root().join("scenarios/ci.toml");
    let o =
        run(d.path(), &["generate", sc.to_str().unwrap(), "--out", "g.csv", "--rows", "300", "--rrd", "g.rrd", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let chunks = decode(&d.path().join("g.rrd"));
    let ds = harness::data::Dataset::from_path(&d.path().join("g.csv")).unwrap();
    for (k, name) in ["q", "qd", "qdd", "tau"].iter().enumerate() {
        let rows = scalar_rows(&chunks[&format!("data/{name}")]);
        assert_eq!(rows.len(), 300, "{name}");
        assert_eq!(rows[17][3], ds.column_value(17, k * NJ + 3), "{name}");
    }
    let o = run(
        d.path(),
        &[
            "sarcos",
            "--data",
            sarcos_dir().to_str().unwrap(),
            "--splits",
            "1",
            "--models",
            "linear",
            "--out",
            "s",
            "--rrd",
            "s.rrd",
            "-q",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let chunks = decode(&d.path().join("s.rrd"));
    assert_eq!(scalar_rows(&chunks[&offline_path("sarcos", "linear", "predicted")]).len(), 445);
}
