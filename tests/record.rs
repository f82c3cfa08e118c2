//! Rerun recordings: decode the written file and compare it with the run.

use std::collections::BTreeMap;

use harness::report::record::{
    ee_marker_path, error_path, feedforward_path, offline_path, scatter_path, series_path, trail_path, DOC_REPORT,
    DOC_SCENARIO, EE_MM, EVENTS, POSE_DECIMATION, Q_DES, REFERENCE_PATH, SERIES_DECIMATION, SIGNALS,
};
use harness::report::rr::{
    self,
    log::{Chunk, LogMsg},
};
use harness::sim::arm::NJ;
use re_log_encoding::DecoderApp;

use crate::common::*;

type Chunks = BTreeMap<String, Vec<Chunk>>;

/// The file's chunks by entity path (in file order): the recording's and the
/// blueprint's, and the blueprint activations `(make_active, make_default)`.
fn decode_all(path: &std::path::Path) -> (Chunks, Chunks, Vec<(bool, bool)>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).expect("recording exists"));
    let (mut rec, mut bp, mut act): (Chunks, Chunks, Vec<(bool, bool)>) = Default::default();
    let mut bp_ids = std::collections::BTreeSet::new();
    for msg in DecoderApp::decode_eager(file).expect("an .rrd file") {
        match msg.expect("decodes") {
            LogMsg::ArrowMsg(id, arrow) => {
                let c = Chunk::from_arrow_msg(&arrow).expect("a chunk");
                let into = if id.is_blueprint() {
                    bp_ids.insert(format!("{id:?}"));
                    &mut bp
                } else {
                    &mut rec
                };
                into.entry(c.entity_path().to_string().trim_start_matches('/').to_string()).or_default().push(c);
            }
            LogMsg::BlueprintActivationCommand(a) => {
                assert!(bp_ids.contains(&format!("{:?}", a.blueprint_id)), "activation after its blueprint");
                act.push((a.make_active, a.make_default));
            }
            LogMsg::SetStoreInfo(_) => {}
        }
    }
    assert!(bp_ids.len() <= 1, "one blueprint store: {bp_ids:?}");
    (rec, bp, act)
}

/// The recording's chunks by entity path.
fn decode(path: &std::path::Path) -> Chunks {
    decode_all(path).0
}

/// The scalar rows of an entity (7 values each).
fn scalar_rows(chunks: &[Chunk]) -> Vec<Vec<f64>> {
    let comp = rr::Scalars::descriptor_scalars().component;
    chunks.iter().flat_map(|c| c.iter_slices::<f64>(comp).map(|s| s.to_vec()).collect::<Vec<_>>()).collect()
}

/// `scenarios/ci.toml` with its first seed, SARCOS included, recorded.
fn recorded_ci_run(d: &std::path::Path) -> (harness::sim::arm::SerialArm, harness::report::run::RunOutcome) {
    recorded_run(d, &root().join("scenarios/ci.toml"))
}

/// A scenario's first seed, SARCOS included, recorded into `d/r`.
fn recorded_run(
    d: &std::path::Path,
    scenario: &std::path::Path,
) -> (harness::sim::arm::SerialArm, harness::report::run::RunOutcome) {
    let sc = harness::scenario::Scenario::from_path(scenario).unwrap();
    let arm = harness::sim::arm::SerialArm::from_path(&sc.urdf).unwrap();
    let opt = harness::report::run::RunOptions {
        out: Some(d.join("r")),
        rrd: None,
        no_rrd: false,
        force: false,
        sarcos: Some(sarcos_dir()),
        require_sarcos: true,
        quiet: true,
    };
    let mut plan = sc.run_plan(&arm);
    plan.seeds.truncate(1);
    let o = harness::report::run::run(&plan, &sc.file.output, &arm, &opt, None).unwrap();
    (arm, o)
}

#[test]
fn the_recording_holds_the_run() {
    let d = tempdir();
    let (arm, o) = recorded_ci_run(d.path());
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
            let p = harness::report::record::link_path(c, &arm, i);
            assert!(chunks.contains_key(&p), "{p}");
            assert_eq!(p.matches('/').count(), 2 + i, "{p}: nested under its parent link");
        }
        // the first link's transform is its world pose (the base is the world frame)
        let comp = rr::Transform3D::descriptor_translation().component;
        let tr: Vec<[f32; 3]> = chunks[&harness::report::record::link_path(c, &arm, 0)]
            .iter()
            .flat_map(|ch| ch.iter_slices::<[f32; 3]>(comp).flat_map(|s| s.to_vec()).collect::<Vec<_>>())
            .collect();
        assert_eq!(tr.len(), ro.len().div_ceil(harness::report::record::POSE_DECIMATION));
        for (m, t) in tr.iter().enumerate().step_by(50) {
            let k = m * harness::report::record::POSE_DECIMATION;
            assert_eq!(*t, ro.links[k][0].0.map(|v| v as f32), "{c} link 1 at tick {k}");
        }
        let rows: BTreeMap<&str, Vec<Vec<f64>>> =
            SIGNALS.iter().map(|s| (*s, scalar_rows(&chunks[&series_path(c, s)]))).collect();
        let every = ro.len().div_ceil(SERIES_DECIMATION);
        for (s, r) in &rows {
            assert_eq!(r.len(), every, "{c}/{s}: one row per {SERIES_DECIMATION} control ticks");
            assert!(r.iter().all(|v| v.len() == NJ), "{c}/{s}: 7 joints per row");
        }
        let q_des = scalar_rows(&chunks[Q_DES]);
        assert_eq!(q_des.len(), every);
        let joints = arm.joint_names();
        let per_joint = |path: &str| -> Vec<f64> { scalar_rows(&chunks[path]).into_iter().flatten().collect() };
        let errors: Vec<Vec<f64>> = joints.iter().map(|j| per_joint(&error_path(j, c))).collect();
        let ff: Vec<Vec<f64>> = joints.iter().map(|j| per_joint(&feedforward_path(j, c))).collect();
        let ee_mm = per_joint(&error_path(EE_MM, c));
        assert_eq!(ee_mm.len(), every);
        // values equal the rollout's
        for m in (0..every).step_by(97) {
            let k = m * SERIES_DECIMATION;
            for j in 0..NJ {
                assert_eq!(rows["q"][m][j], ro.q[k][j], "{c} q tick {k} joint {j}");
                assert_eq!(rows["u"][m][j], ro.u[k][j], "{c} u tick {k} joint {j}");
                assert_eq!(rows["u_ff"][m][j], ro.u_ff[k][j]);
                assert_eq!(rows["u_fb"][m][j], ro.u_fb[k][j]);
                assert_eq!(errors[j][m], q_des[m][j] - ro.q[k][j], "{c} error tick {k} joint {j}");
                assert_eq!(ff[j][m], ro.u_ff[k][j]);
            }
            assert!(ee_mm[m] >= 0.0 && ee_mm[m].is_finite());
        }
        // the end-effector marker moves with the arm
        let comp = rr::Points3D::descriptor_positions().component;
        let at: Vec<[f32; 3]> = chunks[&ee_marker_path(c)]
            .iter()
            .flat_map(|ch| ch.iter_slices::<[f32; 3]>(comp).flat_map(|s| s.to_vec()).collect::<Vec<_>>())
            .collect();
        assert_eq!(at.len(), ro.len().div_ceil(POSE_DECIMATION), "{c} marker");
        assert_eq!(at[3], ro.ee[3 * POSE_DECIMATION].map(|v| v as f32));
    }
    // every threshold result is a row of the events log (each on sim_time, none replacing another)
    let comp = rr::TextLog::descriptor_text().component;
    let lines: Vec<String> = chunks[EVENTS]
        .iter()
        .flat_map(|c| c.iter_slices::<String>(comp).flatten().map(|s| s.to_string()).collect::<Vec<_>>())
        .collect();
    let n = o.report["thresholds"].as_array().unwrap().len();
    assert!(n >= 4);
    assert_eq!(lines.iter().filter(|l| l.starts_with("PASS ") || l.starts_with("FAIL ")).count(), n, "{lines:?}");
    assert!(chunks[EVENTS].iter().all(|c| c.timelines().keys().any(|t| t.as_str() == "sim_time")));
    for m in ["linear", "tucker"] {
        for source in ["sim", "sarcos"] {
            let t = scalar_rows(&chunks[&offline_path(source, m, "true")]);
            let p = scalar_rows(&chunks[&offline_path(source, m, "predicted")]);
            assert_eq!(t.len(), p.len());
            assert!(!t.is_empty() && t[0].len() == NJ, "{source}/{m}");
            let comp = rr::Points2D::descriptor_positions().component;
            let pts: usize = chunks[&scatter_path(source, m)]
                .iter()
                .flat_map(|c| c.iter_slices::<[f32; 2]>(comp).map(|s| s.len()).collect::<Vec<_>>())
                .sum();
            assert_eq!(
                pts,
                t.len().div_ceil(t.len().div_ceil(harness::report::record::SCATTER_ROWS)) * NJ,
                "{source}/{m}"
            );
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

/// A view of the blueprint as the viewer reads it.
#[derive(Debug)]
struct View {
    class: String,
    name: String,
    origin: String,
    visible: bool,
    queries: Vec<String>,
}

fn strings(chunks: &[Chunk], comp: rr::ComponentIdentifier) -> Vec<String> {
    chunks
        .iter()
        .flat_map(|c| c.iter_slices::<String>(comp).flatten().map(|s| s.to_string()).collect::<Vec<_>>())
        .collect()
}

fn views(bp: &Chunks) -> Vec<View> {
    use re_sdk_types::blueprint::archetypes::{ViewBlueprint, ViewContents};
    let mut out = Vec::new();
    for (path, chunks) in bp {
        let parts: Vec<&str> = path.split('/').collect();
        if parts.len() != 2 || parts[0] != "view" {
            continue;
        }
        let one = |d: rr::ComponentDescriptor| strings(chunks, d.component).into_iter().next().unwrap_or_default();
        let visible: Vec<bool> = chunks
            .iter()
            .flat_map(|c| {
                c.iter_slices::<bool>(ViewBlueprint::descriptor_visible().component)
                    .flat_map(|b| b.iter().collect::<Vec<bool>>())
                    .collect::<Vec<_>>()
            })
            .collect();
        let contents = bp.get(&format!("{path}/ViewContents")).map(|c| c.as_slice()).unwrap_or_default();
        out.push(View {
            class: one(ViewBlueprint::descriptor_class_identifier()),
            name: one(ViewBlueprint::descriptor_display_name()),
            origin: one(ViewBlueprint::descriptor_space_origin()).trim_start_matches('/').to_string(),
            visible: visible.first().copied().unwrap_or(true),
            queries: strings(contents, ViewContents::descriptor_query().component),
        });
    }
    out
}

/// The recording's entities a view's queries include (`+ path`, `+ path/**`, `$origin`).
fn included<'a>(v: &View, rec: &'a Chunks) -> Vec<&'a str> {
    let pats: Vec<String> = v
        .queries
        .iter()
        .map(|q| q.trim_start_matches('+').trim().replace("$origin", &v.origin).trim_start_matches('/').to_string())
        .collect();
    rec.keys()
        .map(|k| k.as_str())
        .filter(|k| {
            pats.iter().any(|p| match p.strip_suffix("/**") {
                Some(prefix) => *k == prefix || k.starts_with(&format!("{prefix}/")),
                None => k == p,
            })
        })
        .collect()
}

#[test]
fn the_recording_opens_in_the_default_layout() {
    let d = tempdir();
    let (arm, o) = recorded_ci_run(d.path());
    let (rec, bp, act) = decode_all(&d.path().join("r/recording.rrd"));
    assert_eq!(act, vec![(true, true)], "the blueprint is activated and the default");
    let views = views(&bp);
    let r = &o.report;
    let (mb, best) = harness::report::figures::bests(r);
    let (mb, best) = (mb.unwrap(), best.unwrap());
    let featured = [mb.as_str(), best.as_str(), "oracle"];
    let find =
        |class: &'static str, visible: bool| views.iter().filter(move |v| v.class == class && v.visible == visible);

    // the 3-D view: reference and the featured arms; every controller in a hidden one
    let v3: Vec<&View> = find("3D", true).collect();
    assert_eq!(v3.len(), 1, "{views:#?}");
    let inc = included(v3[0], &rec);
    assert!(inc.contains(&REFERENCE_PATH));
    for c in featured {
        assert!(v3[0].name.contains(c), "{} names {c}", v3[0].name);
        assert!(inc.contains(&trail_path(c).as_str()) && inc.contains(&ee_marker_path(c).as_str()), "{c}");
    }
    assert!(!inc.iter().any(|e| e.starts_with("world/pd/")), "pd is not featured");
    let all3: Vec<&View> = find("3D", false).collect();
    assert_eq!(all3.len(), 1);
    assert!(included(all3[0], &rec).contains(&trail_path("pd").as_str()), "the hidden view holds every controller");
    // its camera: a property the viewer reads from the view's path
    let eye = views.iter().position(|v| v.class == "3D" && v.visible).unwrap();
    let view_paths: Vec<&String> = bp.keys().filter(|k| k.split('/').count() == 2 && k.starts_with("view/")).collect();
    assert!(bp.contains_key(&format!("{}/EyeControls3D", view_paths[eye])), "{:?}", bp.keys().collect::<Vec<_>>());

    // a view per joint comparing the featured controllers, a feedforward view per joint
    for j in arm.joint_names() {
        let v: Vec<&View> = find("TimeSeries", true).filter(|v| v.origin == format!("tracking/{j}")).collect();
        assert_eq!(v.len(), 1, "error view of {j}");
        let inc = included(v[0], &rec);
        let want: Vec<String> = featured.iter().map(|c| error_path(j, c)).collect();
        assert_eq!(inc.len(), 3, "{inc:?}");
        assert!(want.iter().all(|w| inc.contains(&w.as_str())), "{inc:?}");
        let v: Vec<&View> = find("TimeSeries", true).filter(|v| v.origin == format!("feedforward/{j}")).collect();
        assert_eq!(v.len(), 1);
        let mut want = [feedforward_path(j, &best), feedforward_path(j, "oracle")];
        want.sort();
        assert_eq!(included(v[0], &rec), want.iter().map(|s| s.as_str()).collect::<Vec<_>>());
        assert!(v[0].name.contains(&best) && v[0].name.contains("oracle"), "{}", v[0].name);
    }
    // every visible plot has data on sim_time (none is empty on the default timeline), and
    // every visible view shows something
    for v in views.iter().filter(|v| v.visible) {
        let inc = included(v, &rec);
        assert!(!inc.is_empty(), "empty view {v:?}");
        if v.class == "TimeSeries" {
            for e in inc {
                let scalars = rec[e].iter().any(|c| {
                    c.component_descriptors().any(|d| d.component == rr::Scalars::descriptor_scalars().component)
                });
                if scalars {
                    assert!(
                        rec[e]
                            .iter()
                            .filter(|c| !c.is_static())
                            .all(|c| c.timelines().keys().any(|t| t.as_str() == "sim_time")),
                        "{e} in '{}' is not on sim_time",
                        v.name
                    );
                }
            }
        }
    }
    // the offline tab: a static scatter per data set, the best model's; others hidden
    for (source, label) in [("sim", "simulated"), ("sarcos", "SARCOS")] {
        let shown: Vec<&View> =
            find("2D", true).filter(|v| v.origin.starts_with(&format!("offline_scatter/{source}/"))).collect();
        assert_eq!(shown.len(), 1, "{source}");
        assert!(shown[0].name.starts_with(label) && shown[0].name.contains("best nMSE"), "{}", shown[0].name);
        assert!(included(shown[0], &rec).iter().all(|e| rec[*e].iter().all(|c| c.is_static())));
        assert!(find("2D", false).any(|v| v.origin.starts_with(&format!("offline_scatter/{source}/"))));
        assert!(find("TimeSeries", false)
            .any(|v| v.origin.starts_with(&format!("offline/{source}/")) && v.name.contains("'sample'")));
    }
    assert!(!find("TimeSeries", true).any(|v| v.origin.starts_with("offline/")), "no sample-timeline plot is visible");
    // report, scenario, events
    assert!(find("TextDocument", true).any(|v| v.origin == DOC_REPORT));
    assert!(find("TextDocument", true).any(|v| v.origin == DOC_SCENARIO));
    assert!(find("TextLog", true).any(|v| v.origin == EVENTS));
    // every controller has its own signals
    for c in o.report["controllers"].as_array().unwrap() {
        let c = c.as_str().unwrap();
        for s in SIGNALS {
            assert!(
                views.iter().any(|v| included(v, &rec).contains(&series_path(c, s).as_str())),
                "{c}/{s} in no view"
            );
        }
    }
    // the root is a tab container, the time panel on sim_time
    let tp = strings(
        bp.get("time_panel").map(|c| c.as_slice()).unwrap_or_default(),
        re_sdk_types::blueprint::archetypes::TimePanelBlueprint::descriptor_timeline().component,
    );
    assert_eq!(
        tp,
        vec!["sim_time".to_string()],
        "{:?}",
        bp.keys().filter(|k| !k.starts_with("view/")).collect::<Vec<_>>()
    );
    // the figures are in the run directory and the report
    for f in ["tracking.png", "improvement.png", "ilc.png"] {
        let b = std::fs::read(d.path().join("r").join(f)).unwrap();
        assert_eq!(&b[1..4], b"PNG", "{f}");
        assert!(std::fs::read_to_string(d.path().join("r/report.md")).unwrap().contains(&format!("]({f})")));
    }
    let html = std::fs::read_to_string(d.path().join("r/report.html")).unwrap();
    assert_eq!(html.matches("<img src=\"data:image/png;base64,").count(), 3);
    assert!(!html.contains("http://") && !html.contains("https://"), "self-contained");
    // every Markdown table of report.md is an HTML table, the verdict's words in it
    let md = std::fs::read_to_string(d.path().join("r/report.md")).unwrap();
    let tables = md.lines().filter(|l| l.starts_with("| ---")).count();
    assert!(tables >= 5, "{md}");
    assert_eq!(html.matches("<table>").count(), tables, "one HTML table per Markdown table");
    assert!(html.contains("last ÷ oracle</th>") && html.contains("best model-based"), "{html}");
}

/// The built-in model with memory goes everywhere a kind goes: the loop and
/// its timing, the offline tables, the gates and the recording; the SARCOS
/// column refuses it (no time order in the paper's random split).
#[test]
fn the_built_in_window_model_is_in_every_table_gate_and_the_recording() {
    let d = tempdir();
    let text = absolute_paths(&std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap())
        .replace("fit = [\"linear\", \"tucker\"]", "fit = [\"linear\", \"window_ridge\"]")
        + "\n[[thresholds]]\nmetric = \"tracking.window_ridge_residual.rmse_rad_worst\"\nmax = 1.0\n";
    let p = d.path().join("w.toml");
    std::fs::write(&p, &text).unwrap();
    let (_, o) = recorded_run(d.path(), &p);
    let r = &o.report;
    for c in ["window_ridge", "window_ridge_residual"] {
        assert!(r["tracking"][c]["rmse_rad"].as_f64().unwrap() > 0.0, "{c}");
        let lt = &r["loop_timing"][c];
        let (min, p99) = (lt["feedforward_us_min"].as_f64().unwrap(), lt["feedforward_us_p99"].as_f64().unwrap());
        assert!(0.0 < min && min <= p99, "{c}: {lt}");
        assert!(r["offline"]["sim"][c]["nmse_mean"].as_f64().unwrap() > 0.0, "{c}");
        assert!(r["offline"]["sarcos"][c].as_str().is_none_or(|s| s.starts_with("refused")), "{c}");
    }
    assert!(r["offline"]["sarcos"]["window_ridge"].as_str().unwrap().starts_with("refused"));
    assert!(r["offline"]["sim"]["window_ridge_residual"]["residual_nmse_mean"].is_number());
    assert!(r["improvement"]["window_ridge_residual"]["over_base"].is_number());
    let gate =
        r["thresholds"].as_array().unwrap().iter().find(|t| t["metric"].as_str().unwrap().contains("window_ridge"));
    assert!(gate.unwrap()["value"].is_number(), "{gate:?}");
    let picked = &r["offline"]["sim"]["window_ridge_residual"]["picked"];
    assert!(picked[0].as_str().unwrap().starts_with('λ'), "the penalty picked on validation, per seed: {picked}");
    let chunks = decode(&d.path().join("r/recording.rrd"));
    for c in ["window_ridge", "window_ridge_residual"] {
        assert!(chunks.contains_key(&trail_path(c)), "{c} trail");
        assert!(chunks.contains_key(&series_path(c, SIGNALS[0])), "{c} series");
    }
}
