//! `harness run`: the main job through the binary, its report, the evaluation
//! protocol (suite, episode splits, baselines, seeds), thresholds and exit codes.

use crate::common::*;

fn ci_scenario() -> std::path::PathBuf {
    root().join("scenarios/ci.toml")
}

/// A copy of a shipped scenario with `edit` applied and its paths made absolute.
fn variant_of(
    src: &std::path::Path,
    dir: &std::path::Path,
    name: &str,
    edit: &dyn Fn(String) -> String,
) -> std::path::PathBuf {
    let text = absolute_paths(&std::fs::read_to_string(src).unwrap());
    let p = dir.join(name);
    std::fs::write(&p, edit(text)).unwrap();
    p
}

fn variant(dir: &std::path::Path, name: &str, edit: &dyn Fn(String) -> String) -> std::path::PathBuf {
    variant_of(&ci_scenario(), dir, name, edit)
}

fn report(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

const CONTROLLERS: [&str; 12] = [
    "pd",
    "gravity",
    "rigid_body",
    "rigid_body_friction",
    "rigid_body_identified",
    "linear",
    "tucker",
    "linear_residual",
    "tucker_residual",
    "static_oracle",
    "ilc",
    "oracle",
];

#[test]
fn the_ci_scenario_passes_and_writes_a_complete_report() {
    let d = tempdir();
    let sc = ci_scenario();
    let o =
        run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r", "--sarcos", sarcos_dir().to_str().unwrap(), "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}\n{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("PASS") && out.contains("closed-loop tracking") && out.contains("offline torque nMSE"),
        "{out}"
    );
    assert!(out.contains("ilc: RMSE [mrad] after each trial") && out.contains("static headroom"), "{out}");
    // where the time went, just above the last line: the closed loops' group and its largest stage
    let lines: Vec<&str> = out.lines().collect();
    let time = lines[lines.len() - 2];
    assert!(
        time.starts_with("time per stage") && time.contains("rollout ") && time.contains("(largest rollout."),
        "{time}"
    );
    assert!(d.path().join("r/ilc.png").exists(), "the learning curve of ilc is drawn");
    let r = report(&d.path().join("r"));
    assert_eq!(r["scenario"], "ci");
    assert_eq!(r["seed"], 11);
    assert_eq!(r["versions"]["mujoco"], "2.2.2");
    assert_eq!(r["split"]["kind"], "episodes");
    // controllers listed by role
    let listed: Vec<&str> = r["controllers"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(listed, CONTROLLERS);
    // seeds 11, 12, 13, each kept, the pooled numbers their mean with spread and worst
    assert_eq!(r["seeds"]["list"], serde_json::json!([11, 12, 13]));
    let runs = r["seeds"]["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    for c in CONTROLLERS {
        let t = &r["tracking"][c];
        assert_eq!(t["rmse_rad_per_joint"].as_array().map(|a| a.len()), Some(7), "{c}");
        let per: Vec<f64> = runs.iter().map(|s| s["tracking"][c]["rmse_rad"].as_f64().unwrap()).collect();
        let mean = per.iter().sum::<f64>() / 3.0;
        assert!((t["rmse_rad"].as_f64().unwrap() - mean).abs() < 1e-12, "{c}: mean over seeds");
        let worst = per.iter().copied().fold(0.0, f64::max);
        assert_eq!(t["rmse_rad_worst"].as_f64().unwrap(), worst, "{c}: worst seed");
        let std = (per.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 3.0).sqrt();
        assert!((t["rmse_rad_std"].as_f64().unwrap() - std).abs() < 1e-12, "{c}: population std over seeds");
        for s in runs {
            // the RMSE over all joints is the RMS of the per-joint RMSEs; the largest error bounds it
            let e = &s["tracking"][c];
            let pj: Vec<f64> =
                e["rmse_rad_per_joint"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let rms = (pj.iter().map(|x| x * x).sum::<f64>() / 7.0).sqrt();
            let v = e["rmse_rad"].as_f64().unwrap();
            assert!((v - rms).abs() < 1e-12 * rms.max(1e-300), "{c}: {v} vs RMS of the joints {rms}");
            assert!(e["max_abs_rad"].as_f64().unwrap() >= v && v > 0.0, "{c}: {e}");
        }
        for rf in ["figure8", "point_to_point"] {
            assert!(r["tracking_by_reference"][rf][c]["rmse_rad"].as_f64().unwrap().is_finite(), "{rf}.{c}");
        }
    }
    // pooled = RMS over the references' ticks
    let s0 = &runs[0];
    let (a, b) =
        (&s0["tracking_by_reference"]["figure8"]["tucker"], &s0["tracking_by_reference"]["point_to_point"]["tucker"]);
    let (na, nb) = (a["ticks"].as_f64().unwrap(), b["ticks"].as_f64().unwrap());
    let pooled = ((na * a["rmse_rad"].as_f64().unwrap().powi(2) + nb * b["rmse_rad"].as_f64().unwrap().powi(2))
        / (na + nb))
        .sqrt();
    assert!((s0["tracking"]["tucker"]["rmse_rad"].as_f64().unwrap() - pooled).abs() < 1e-12);
    // what the physics and the baselines demand
    let rmse = |c: &str| r["tracking"][c]["rmse_rad"].as_f64().unwrap();
    // the oracle is exact but for stick-slip at velocity reversals
    assert!(rmse("oracle") < 0.02 * rmse("pd"), "oracle {} vs pd {}", rmse("oracle"), rmse("pd"));
    // the plant's friction and deadzone are large: compensating them must help a lot
    assert!(
        rmse("rigid_body_friction") < 0.6 * rmse("rigid_body"),
        "rigid_body_friction {} vs rigid_body {}",
        rmse("rigid_body_friction"),
        rmse("rigid_body")
    );
    // the identified rigid body fixes most of what the erroneous description gets wrong
    assert!(
        rmse("rigid_body_identified") < 0.6 * rmse("rigid_body"),
        "rigid_body_identified {} vs rigid_body {}",
        rmse("rigid_body_identified"),
        rmse("rigid_body")
    );
    // the shoulder's single Coulomb level stands for Stribeck friction between F_c = 2 and
    // F_s = 3 N m, the deadzone (d = 1 N m) and the actuator's derating; both identifications
    // put it near there
    for b in ["rigid_body_friction", "rigid_body_identified"] {
        let id = &r["identified"][b];
        let fc = id["coulomb"][0].as_f64().unwrap();
        assert!((1.5..=3.5).contains(&fc), "{b}: shoulder Coulomb level {fc}: {id}");
    }
    // improvements: ratio of pooled RMSEs per seed, worst = smallest
    let imp = &r["improvement"]["tucker_residual"];
    let best_mb = |s: &serde_json::Value| {
        ["rigid_body", "rigid_body_friction", "rigid_body_identified"]
            .iter()
            .map(|c| s["tracking"][c]["rmse_rad"].as_f64().unwrap())
            .fold(f64::INFINITY, f64::min)
    };
    let per: Vec<f64> =
        runs.iter().map(|s| best_mb(s) / s["tracking"]["tucker_residual"]["rmse_rad"].as_f64().unwrap()).collect();
    assert!(
        (imp["over_best_model_based_worst"].as_f64().unwrap() - per.iter().copied().fold(f64::INFINITY, f64::min))
            .abs()
            < 1e-12
    );
    // every ratio is baseline RMSE over the controller's, per seed, then averaged
    for (k, b) in [
        ("over_pd", "pd"),
        ("over_gravity", "gravity"),
        ("over_rigid_body", "rigid_body"),
        ("over_rigid_body_friction", "rigid_body_friction"),
        ("over_rigid_body_identified", "rigid_body_identified"),
    ] {
        let per: Vec<f64> = runs
            .iter()
            .map(|s| {
                s["tracking"][b]["rmse_rad"].as_f64().unwrap()
                    / s["tracking"]["tucker_residual"]["rmse_rad"].as_f64().unwrap()
            })
            .collect();
        assert!((imp[k].as_f64().unwrap() - per.iter().sum::<f64>() / 3.0).abs() < 1e-12, "{k}");
    }
    // the bounds: the static oracle (no model of q, qd, qdd does better) between the
    // identified rigid body and the oracle, which inverts the lag too
    assert!(rmse("static_oracle") < 0.6 * rmse("rigid_body_identified"), "static_oracle {}", rmse("static_oracle"));
    assert!(
        rmse("oracle") < rmse("static_oracle"),
        "oracle {} vs static_oracle {}",
        rmse("oracle"),
        rmse("static_oracle")
    );
    // ilc: trial 0 is rigid_body_identified alone (the same sensor noise), the last is ilc's entry
    for s in runs {
        for rf in ["figure8", "point_to_point"] {
            let curve: Vec<f64> = s["ilc"]["by_reference"][rf]["rmse_rad_by_trial"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(curve.len(), 11, "{rf}: trial 0 and 10 learning trials");
            let by = &s["tracking_by_reference"][rf];
            assert_eq!(curve[0], by["rigid_body_identified"]["rmse_rad"].as_f64().unwrap(), "{rf}: trial 0");
            assert_eq!(curve[10], by["ilc"]["rmse_rad"].as_f64().unwrap(), "{rf}: the last trial");
            // practising the very motion pays: a bound well below its start
            assert!(curve[10] < 0.5 * curve[0], "{rf}: ilc {curve:?}");
        }
    }
    // the share of the static headroom, per seed, then averaged; worst = smallest
    let shares: Vec<f64> = runs
        .iter()
        .map(|s| {
            let t = |c: &str| s["tracking"][c]["rmse_rad"].as_f64().unwrap();
            (t("rigid_body_identified") - t("tucker_residual")) / (t("rigid_body_identified") - t("static_oracle"))
        })
        .collect();
    assert!((imp["static_headroom_share"].as_f64().unwrap() - shares.iter().sum::<f64>() / 3.0).abs() < 1e-12);
    let worst = shares.iter().copied().fold(f64::INFINITY, f64::min);
    assert!((imp["static_headroom_share_worst"].as_f64().unwrap() - worst).abs() < 1e-12);
    assert!(
        r["improvement"]["tucker"]["static_headroom_share"].is_number(),
        "plain models: over rigid_body_identified"
    );
    assert!(r["improvement"]["static_oracle"].get("static_headroom_share").is_none(), "a bound has no share");
    // a residual's gain over its own base (rigid_body_identified here); plain models have none
    assert_eq!(imp["over_base"], imp["over_rigid_body_identified"]);
    assert!(r["improvement"]["tucker"].get("over_base").is_none());
    // the verdict: the best of each kind by pooled mean RMSE, and their ratio
    let v = &r["verdict"];
    fn best_of<'a>(names: &[&'a str], rmse: &dyn Fn(&str) -> f64) -> &'a str {
        names.iter().copied().min_by(|a, b| rmse(a).total_cmp(&rmse(b))).unwrap()
    }
    let bl = best_of(&["linear", "tucker", "linear_residual", "tucker_residual"], &rmse);
    let mb = best_of(&["rigid_body", "rigid_body_friction", "rigid_body_identified"], &rmse);
    assert_eq!(v["best_learned"]["name"], bl);
    assert_eq!(v["best_residual"]["name"], best_of(&["linear_residual", "tucker_residual"], &rmse));
    assert_eq!(v["best_model_based"]["name"], mb);
    assert!((v["learned_over_model_based_rmse"].as_f64().unwrap() - rmse(bl) / rmse(mb)).abs() < 1e-12);
    // offline scores on whole held-out episodes, the baselines in the same column and the same way:
    // the mean is over the joints; SARCOS is scored for the plain kinds only
    for m in ["rigid_body", "rigid_body_friction", "linear", "tucker", "linear_residual", "tucker_residual"] {
        let e = &runs[0]["offline"]["sim"][m];
        let pj: Vec<f64> = e["nmse_per_joint"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(pj.len(), 7, "{m}");
        assert!((e["nmse_mean"].as_f64().unwrap() - pj.iter().sum::<f64>() / 7.0).abs() < 1e-9, "{m}");
    }
    // a residual twin is also scored on its own target, u - base (on ci.toml's 6,000 rows both
    // score near or above 100 %, what a residual of zero scores; see the scenario's comment)
    for m in ["linear", "tucker"] {
        assert!(runs[0]["offline"]["sim"][m].get("residual_nmse_mean").is_none(), "{m}");
        let e = &runs[0]["offline"]["sim"][&format!("{m}_residual")];
        let pj: Vec<f64> =
            e["residual_nmse_per_joint"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(pj.len(), 7, "{m}_residual");
        let mean = e["residual_nmse_mean"].as_f64().unwrap();
        assert!((mean - pj.iter().sum::<f64>() / 7.0).abs() < 1e-9 && mean > 1.0, "{m}_residual: {e}");
    }
    for m in ["linear", "tucker"] {
        assert_eq!(r["offline"]["sarcos"][m]["nmse_per_joint"].as_array().unwrap().len(), 7);
    }
    assert!(r["offline"]["sarcos"].get("linear_residual").is_none());
    // on the real SARCOS rows, linear regression lands near the paper's 11.03 % (its full data set)
    let lin = r["offline"]["sarcos"]["linear"]["nmse_mean"].as_f64().unwrap();
    assert!((8.0..15.0).contains(&lin), "linear on SARCOS: {lin} %");
    // every generated row is in exactly one of training, validation and test
    let dd = &runs[0]["data"];
    let n = |k: &str| dd[k].as_u64().unwrap();
    assert_eq!(n("train_rows") + n("validation_rows") + n("test_rows"), n("rows"), "{dd}");
    let test_eps = runs[0]["data"]["test_episodes"].as_array().unwrap();
    let val_eps = runs[0]["data"]["validation_episodes"].as_array().unwrap();
    assert!(!test_eps.is_empty() && !val_eps.is_empty() && test_eps.iter().all(|e| !val_eps.contains(e)));
    // coverage of every reference, next to a held-out episode's
    for rf in ["figure8", "point_to_point"] {
        let c = &r["coverage"][rf];
        for k in ["nn_distance_median", "nn_distance_p95", "held_out_median", "speed_ratio"] {
            assert!(c[k].as_f64().unwrap() > 0.0, "{rf}.{k}");
        }
        assert!(c["nn_distance_p95"].as_f64() >= c["nn_distance_median"].as_f64());
    }
    let th = r["thresholds"].as_array().unwrap();
    assert!(th.len() >= 3);
    for t in th {
        // each result carries the number the report holds at its path
        let mut v = &r;
        for part in t["metric"].as_str().unwrap().split('.') {
            v = &v[part];
        }
        assert_eq!(&t["value"], v, "{t}");
        assert_eq!(t["pass"], true, "{t}");
    }
    assert!(th.iter().any(|t| t["metric"].as_str().unwrap().contains("over_pd_worst")));
    assert_eq!(r["pass"], true);
    // report.md: the verdict first, then real Markdown tables (no preformatted block)
    let md = std::fs::read_to_string(d.path().join("r/report.md")).unwrap();
    let first = md.lines().next().unwrap();
    assert!(first.starts_with("# harness run: ci — PASS: all ") && first.ends_with(" gates hold"), "{first}");
    let best = md.lines().nth(2).unwrap();
    assert!(
        best.starts_with(&format!("Best learned {bl} ")) && best.contains(&format!("best model-based {mb} ")),
        "{best}"
    );
    assert!(md.contains("| controller | RMSE [rad] | worst | EE RMSE [mm] |") && md.contains("| --- | ---: |"), "{md}");
    assert!(md.contains("| `improvement.linear.over_pd_worst >= 3.48` | "), "{md}");
    assert!(!md.contains("```"), "{md}");
    for f in ["report.md", "scenario.toml", "train.csv", "models/tucker.model", "models/tucker_residual.model"] {
        assert!(d.path().join("r").join(f).is_file(), "{f} missing");
    }
    // a saved model loads and predicts
    harness::learn::file::load(&d.path().join("r/models/tucker.model")).unwrap();
    // an existing run directory is not overwritten
    let before = std::fs::read(d.path().join("r/report.json")).unwrap();
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(d.path().join("r/report.json")).unwrap(), before);
    // without SARCOS data the column says skipped, and the run still passes; one
    // seed alone gives the numbers it gave among three (seeds run in parallel)
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r2", "--seeds", "1", "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r2 = report(&d.path().join("r2"));
    assert!(r2["offline"]["sarcos"].as_str().unwrap().starts_with("skipped"), "{}", r2["offline"]["sarcos"]);
    let alone = &r2["seeds"]["runs"][0];
    for k in ["tracking", "tracking_by_reference", "improvement", "coverage", "identified"] {
        assert_eq!(alone[k], runs[0][k], "{k}");
    }
    assert_eq!(alone["offline"]["sim"], runs[0]["offline"]["sim"]);
}

#[test]
fn the_default_suite_runs_end_to_end() {
    // figure8.toml's own suite, models and thresholds, on less data, with 2 epochs per tensor
    // fit and the GP's likelihood on 200 rows
    let d = tempdir();
    let p = variant_of(&figure8(), d.path(), "suite.toml", &|t| {
        let v = t
            .replace("rows = 14000 ", "rows = 3000 ")
            .replace("max_epochs = 60 ", "max_epochs = 2 ")
            .replace("hyper_rows = 800 ", "hyper_rows = 200 ")
            .replace("seeds = 5 ", "seeds = 1 ");
        assert!(
            v.contains("rows = 3000 ") && v.contains("seeds = 1 ") && v.contains("hyper_rows = 200 "),
            "figure8.toml changed its keys"
        );
        v
    });
    let sc = harness::scenario::Scenario::from_path(&p).unwrap();
    let shipped = scenario();
    assert_eq!(sc.file.evaluation.references.len(), shipped.file.evaluation.references.len());
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q", "--no-rrd"]);
    let r = report(&d.path().join("r"));
    // the gates are for the full fits, so on a quarter of the data and 2 epochs this run may
    // fail them: the exit code is the verdict of the shipped gates, every one of them evaluated
    let th = r["thresholds"].as_array().unwrap();
    assert_eq!(
        th.len(),
        shipped.file.thresholds.iter().map(|t| t.max.is_some() as usize + t.min.is_some() as usize).sum::<usize>()
    );
    let pass = th.iter().all(|t| t["pass"] == true);
    assert_eq!(r["pass"], pass);
    assert_eq!(o.status.code(), Some(if pass { 0 } else { 1 }), "{}\n{}", stdout(&o), stderr(&o));
    let refs: Vec<&String> = r["references"].as_object().unwrap().keys().collect();
    assert_eq!(refs, ["circle", "fast_figure8", "figure8", "point_to_point"]);
    // the fast reference is faster than anything in the training data; the figure-eight is not
    assert!(r["coverage"]["fast_figure8"]["speed_ratio"].as_f64().unwrap() > 1.0, "{}", r["coverage"]);
    assert!(r["coverage"]["figure8"]["speed_ratio"].as_f64().unwrap() < 1.0, "{}", r["coverage"]);
    let rmse = |rf: &str, c: &str| {
        r["tracking_by_reference"][rf][c]["rmse_rad"]
            .as_f64()
            .unwrap_or_else(|| panic!("{rf}.{c}: {}", r["tracking_by_reference"][rf][c]))
    };
    for rf in refs {
        for c in ["tucker", "tucker_affine", "linear_residual", "tucker_affine_residual", "gp_residual"] {
            assert!(rmse(rf, c).is_finite(), "{rf}.{c}");
        }
        // what the model-based side must show on every reference, however little the
        // learned models trained: the oracle is the bound, the identified friction helps the
        // rigid body, the rigid body helps PD
        assert!(rmse(rf, "oracle") < rmse(rf, "rigid_body_friction"), "{rf}");
        assert!(rmse(rf, "oracle") < rmse(rf, "rigid_body_identified"), "{rf}");
        assert!(rmse(rf, "rigid_body_friction") < rmse(rf, "rigid_body"), "{rf}");
        assert!(rmse(rf, "rigid_body_identified") < rmse(rf, "rigid_body"), "{rf}");
        assert!(rmse(rf, "rigid_body") < rmse(rf, "pd") && rmse(rf, "gravity") < rmse(rf, "pd"), "{rf}");
    }
    // the shifted references: drawn away from the data (farther than the near ones, faster
    // than the training rows), scored beside the verdict
    let (near, shifted) = (&r["drawn"]["coverage"], &r["shifted"]["coverage"]);
    assert!(shifted["speed_ratio"].as_f64().unwrap() >= 1.0, "{shifted}");
    assert!(shifted["nn_distance_median"].as_f64().unwrap() > near["nn_distance_median"].as_f64().unwrap());
    assert!(r["verdict_shifted"]["best_learned"]["name"].is_string(), "{}", r["verdict_shifted"]);
    assert_eq!(r["seeds"]["runs"][0]["shifted"]["references"].as_object().unwrap().len(), 6);
    assert!(r["tracking_shifted"]["rigid_body_identified"]["rmse_rad"].as_f64().unwrap().is_finite());
}

#[test]
fn a_failing_threshold_exits_1_and_lists_value_and_limit() {
    let d = tempdir();
    let p = variant(d.path(), "strict.toml", &|t| {
        t.replace("seeds = 3 ", "seeds = 1 ")
            + "\n[[thresholds]]\nmetric = \"tracking.tucker.rmse_rad\"\nmax = 1e-9\n\n[[thresholds]]\nmetric = \"offline.sarcos.tucker.nmse_mean\"\nmax = 50.0\n"
    });
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("FAIL tracking.tucker.rmse_rad <= 0.000000001"), "{out}");
    assert!(
        out.contains("FAIL offline.sarcos.tucker.nmse_mean <= 50") && out.contains("SARCOS evaluation skipped"),
        "{out}"
    );
    assert!(out.contains("PASS tracking.oracle.rmse_rad"), "{out}");
}

#[test]
fn bad_run_inputs_are_clear_errors() {
    let d = tempdir();
    let check = |name: &str, edit: &dyn Fn(String) -> String, wants: &[&str]| {
        let p = variant(d.path(), name, edit);
        let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q"]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stdout(&o));
        let e = stderr(&o);
        for w in wants {
            assert!(e.contains(w), "{name}: wants {w:?} in: {e}");
        }
        assert!(!d.path().join("r").exists(), "nothing written for a failed run");
    };
    check(
        "far.toml",
        &|t| t.replace("kind = \"figure8\"            # [-]\nperiod_s", "kind = \"figure8\"\nwidth = 1.8\nperiod_s"),
        &["evaluation reference 'figure8'", "reference unreachable at t = ", "far.toml"],
    );
    check(
        "fastp2p.toml",
        &|t| t.replace("move_s = 0.8 ", "move_s = 0.1 "),
        &["'point_to_point'", "velocity limit", "t = "],
    );
    check("bad.toml", &|t| t.replace("kp = [60.0, 60.0, 30.0, 30.0, 6.0, 6.0, 6.0]", "kp = -1.0"), &["controller.kp"]);
    check("th.toml", &|t| t + "\n[[thresholds]]\nmetric = \"x\"\n", &["give max, min or both"]);
    check(
        "path.toml",
        &|t| t + "\n[[thresholds]]\nmetric = \"tracking.tuckr.rmse_rad\"\nmax = 1.0\n",
        &["thresholds[", ".metric", "no controller 'tuckr'", "line "],
    );
    check(
        "field.toml",
        &|t| t + "\n[[thresholds]]\nmetric = \"improvement.tucker.over_everything\"\nmin = 1.0\n",
        &["unknown field 'over_everything'"],
    );
    check("seeds.toml", &|t| t.replace("seeds = 3 ", "seeds = 0 "), &["`evaluation.seeds`", "line "]);
    check(
        "dup.toml",
        &|t| t.replace("name = \"point_to_point\" ", "name = \"figure8\" "),
        &["`evaluation.references[1].name`", "used twice", "line "],
    );
    check(
        "empty.toml",
        &|t| t.replace("name = \"point_to_point\" ", "name = \"\" "),
        &["references[1].name", "non-empty"],
    );
    check(
        "noname.toml",
        &|t| t.lines().filter(|l| !l.starts_with("name = \"point_to_point\"")).map(|l| format!("{l}\n")).collect(),
        &["`evaluation.references[1]`", "needs a `name`"],
    );
    check(
        "baseline.toml",
        &|t| t.replace("[controller]\n", "[controller]\nbaselines = [\"pd\", \"magic\"]\n"),
        &["`controller.baselines`", "magic", "line "],
    );
    let p = variant(d.path(), "ok.toml", &|t| t);
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "--seeds", "0", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--seeds"), "{}", stderr(&o));
}

#[test]
fn a_diverging_controller_is_reported_and_the_others_still_run() {
    // a derivative gain far too stiff for the 1 ms step (explicit damping unstable) with the actuator limits off
    let d = tempdir();
    let p = variant(d.path(), "stiff.toml", &|t| {
        let i = t.find("# Gates").unwrap_or(t.len());
        t[..i]
            .replace("kd = [6.0, 6.0, 3.0, 3.0, 0.3, 0.3, 0.3]", "kd = [6.0, 6.0, 3.0, 3.0, 0.3, 0.3, 500.0]")
            .replace("seeds = 3 ", "seeds = 1 ")
            // the actuator lag would low-pass the unstable loop; off, like the limits
            .replace("enabled = true              # actuator.lag on", "enabled = false             # actuator.lag on")
            + "\n[actuator.saturation]\nenabled = false\n"
    });
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q"]);
    // no thresholds are left in this variant: the run completes and passes, with every divergence reported
    assert_eq!(o.status.code(), Some(0), "{}\n{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    let r = report(&d.path().join("r"));
    // the unstable derivative gain is the same for every controller, so every one of
    // them diverges (the rule that a diverged controller improves on nothing is tested
    // in eval::scores); each is reported with its reference, time and cause, and the run
    // still tracks every controller on every reference
    assert_eq!(r["tracking"].as_object().unwrap().len(), CONTROLLERS.len(), "every controller has an entry");
    for c in CONTROLLERS {
        let t = &r["tracking"][c];
        assert_eq!(t["diverged"], true, "{c}: {t}");
        let msg = t["message"].as_str().unwrap_or_else(|| panic!("{c}: no message: {t}"));
        assert!(
            msg.starts_with("figure8: diverged at t = ") || msg.starts_with("point_to_point: diverged at t = "),
            "{c}: {msg}"
        );
        for rf in ["figure8", "point_to_point"] {
            let e = &r["tracking_by_reference"][rf][c];
            assert_eq!(e["diverged"], true, "{rf}.{c}: {e}");
            let at = e["diverged_at_s"].as_f64().unwrap();
            let dur = r["references"][rf]["duration_s"].as_f64().unwrap();
            assert!(at > 0.0 && at < dur, "{rf}.{c}: diverged at {at} s of {dur} s");
            assert!(e["ticks_completed"].as_u64().unwrap() > 0, "{rf}.{c}");
        }
        assert!(
            out.lines().any(|l| l.starts_with(&format!("{c} ")) && l.contains("diverged")),
            "{c} not shown as diverged in:\n{out}"
        );
    }
}

#[test]
fn outputs_follow_the_umask_and_an_interrupted_run_leaves_nothing() {
    use std::os::unix::fs::PermissionsExt;
    let d = tempdir();
    let p = variant(d.path(), "one.toml", &|t| t.replace("seeds = 3 ", "seeds = 1 "));
    let bin = bin();
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("umask 022; exec {:?} run {:?} --out r --no-rrd -q", bin, p))
        .current_dir(d.path())
        .env("XDG_CACHE_HOME", fresh_cache(d.path()))
        .env_remove("HARNESS_SARCOS")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // a skipped SARCOS column is said even with --quiet
    assert!(stderr(&o).contains("warning: the SARCOS scores are skipped"), "{}", stderr(&o));
    for f in ["r", "r/report.json", "r/report.md", "r/scenario.toml", "r/train.csv", "r/models/tucker.model"] {
        let mode = std::fs::metadata(d.path().join(f)).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode & 0o044, 0o044, "{f}: mode {mode:o} must be readable by group and others under umask 022");
    }
    // --require-sarcos turns the skip into an error before any work
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r3", "--require-sarcos", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("SARCOS data is required"), "{}", stderr(&o));
    assert!(!d.path().join("r3").exists());
    // SIGTERM while the run is working: exit 143, the temporary directory removed
    for (sig, code, name) in [("TERM", 143, "SIGTERM"), ("INT", 130, "SIGINT")] {
        let child = std::process::Command::new(&bin)
            .args(["run", p.to_str().unwrap(), "--out", "r2", "--no-rrd", "-q"])
            .current_dir(d.path())
            .env("XDG_CACHE_HOME", fresh_cache(d.path()))
            .env_remove("HARNESS_SARCOS")
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let leftovers = || {
            std::fs::read_dir(d.path())
                .unwrap()
                .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with(".harness-run-"))
                .count()
        };
        let t0 = std::time::Instant::now();
        while leftovers() == 0 && t0.elapsed().as_secs() < 30 {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        assert_eq!(leftovers(), 1, "the run directory is being written");
        std::thread::sleep(std::time::Duration::from_millis(300));
        let k = std::process::Command::new("kill").args([format!("-{sig}"), child.id().to_string()]).status().unwrap();
        assert!(k.success());
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(code), "{name}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains(&format!("interrupted by {name}")) && e.contains("removed the unfinished run directory"),
            "{e}"
        );
        assert_eq!(leftovers(), 0, "{name}: no hidden run directory left behind");
        assert!(!d.path().join("r2").exists());
    }
}

#[test]
fn a_null_model_control_run_is_pd_alone_and_the_base_alone() {
    // ci.toml with --null-models: nothing is fitted, a plain model is PD alone and a
    // residual its base (rigid_body_identified here), to the last digit
    let d = tempdir();
    let p = variant(d.path(), "null.toml", &|t| t.replace("seeds = 3 ", "seeds = 1 "));
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q", "--no-rrd", "--null-models"]);
    assert!(o.status.code().is_some_and(|c| c == 0 || c == 1), "{}", stderr(&o));
    assert!(stdout(&o).contains("CONTROL RUN (--null-models=zero)"), "{}", stdout(&o));
    let r = report(&d.path().join("r"));
    assert_eq!(r["control"]["kind"], "null_models");
    assert_eq!(r["control"]["null_models"], "zero");
    for (m, b) in [
        ("linear", "pd"),
        ("tucker", "pd"),
        ("linear_residual", "rigid_body_identified"),
        ("tucker_residual", "rigid_body_identified"),
    ] {
        let (x, y) = (&r["tracking"][m]["rmse_rad"], &r["tracking"][b]["rmse_rad"]);
        assert!(x.is_number() && x == y, "{m} {x} vs {b} {y}");
    }
    assert_eq!(
        r["offline"]["sim"]["tucker_residual"]["nmse_mean"],
        r["offline"]["sim"]["rigid_body_identified"]["nmse_mean"]
    );
    assert!(r["timing_s"].as_object().unwrap().keys().all(|k| !k.starts_with("fit.")), "{}", r["timing_s"]);
    // a model that learned nothing tracks no better than PD: the gate over PD fails
    let th = r["thresholds"].as_array().unwrap();
    let over_pd = th.iter().find(|t| t["metric"] == "improvement.linear.over_pd_worst").unwrap();
    assert_eq!(over_pd["pass"], false, "{over_pd}");
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn the_mean_and_shuffled_controls_learn_nothing_from_the_rows() {
    // ci.toml, one seed. `mean`: every plain model is one constant (the
    // training mean of u), so they all track alike, and every residual the
    // same (its base plus the mean residual), each unlike the zero control;
    // no fit. `shuffled`: every kind fitted, on permuted targets: a residual
    // explains none of its own held-out target and a plain model none of u.
    let d = tempdir();
    let p = variant(d.path(), "null.toml", &|t| t.replace("seeds = 3 ", "seeds = 1 "));
    let go = |kind: &str, out: &str| {
        let flag = format!("--null-models={kind}");
        let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", out, "-q", "--no-rrd", &flag]);
        assert_eq!(o.status.code(), Some(1), "{kind}: {}", stderr(&o));
        assert!(stdout(&o).contains(&format!("CONTROL RUN ({flag})")), "{}", stdout(&o));
        let r = report(&d.path().join(out));
        assert_eq!(r["control"]["null_models"], kind);
        r
    };
    let (zero, mean, shuffled) = (go("zero", "z"), go("mean", "m"), go("shuffled", "s"));
    let rmse = |r: &serde_json::Value, m: &str| r["tracking"][m]["rmse_rad"].as_f64().unwrap();
    for group in [["linear", "tucker"], ["linear_residual", "tucker_residual"]] {
        assert_eq!(rmse(&mean, group[0]), rmse(&mean, group[1]), "{group:?}: one constant");
        assert_ne!(rmse(&mean, group[0]), rmse(&zero, group[0]), "{group:?}: the mean is not zero");
    }
    assert!(mean["timing_s"].as_object().unwrap().keys().all(|k| !k.starts_with("fit.")), "{}", mean["timing_s"]);
    let timing = shuffled["timing_s"].as_object().unwrap();
    // on its own held-out target a model fitted on shuffled targets does no
    // better than the training mean (which, on whole held-out episodes, need
    // not score 100 %)
    let own = |r: &serde_json::Value, m: &str| {
        let sim = &r["offline"]["sim"][m];
        let v = if m.ends_with("_residual") { &sim["residual_nmse_mean"] } else { &sim["nmse_mean"] };
        v["mean"].as_f64().or(v.as_f64()).unwrap()
    };
    for m in ["linear", "tucker", "linear_residual", "tucker_residual"] {
        assert!(timing.contains_key(&format!("fit.{m}")), "{m} is fitted in the shuffled control: {timing:?}");
        let (s, c) = (own(&shuffled, m), own(&mean, m));
        assert!(s > c - 1.0, "{m}: fitted on shuffled targets {s:.2} %, the training mean {c:.2} %");
    }
    // the same control, the same numbers
    assert_eq!(go("shuffled", "s2")["tracking"], shuffled["tracking"]);
}

#[test]
fn check_gates_warns_about_gates_the_null_model_passes() {
    // ci.toml's gates plus one a residual that learned nothing passes (its
    // base alone is 1.00x rigid_body_identified): --check-gates runs the three
    // controls and names that one gate in each, and only that one
    let d = tempdir();
    let p = variant(d.path(), "check.toml", &|t| {
        t.replace("seeds = 3 ", "seeds = 1 ")
            + "\n[[thresholds]]\nmetric = \"improvement.linear_residual.over_best_model_based_worst\"\nmin = 0.5\n"
    });
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q", "--no-rrd", "--check-gates"]);
    let err = stderr(&o);
    for kind in ["zero", "mean", "shuffled"] {
        assert!(
            err.contains(&format!("warning: gate `improvement.linear_residual.over_best_model_based_worst >= 0.5` also holds for the null-model control `{kind}`")),
            "{kind}: {err}"
        );
        let summary = err
            .lines()
            .find(|l| l.starts_with(&format!("check-gates ({kind}): ")))
            .expect("a summary line per control");
        let n: Vec<usize> = summary.split(' ').filter_map(|w| w.parse().ok()).collect();
        assert!(n.len() == 2 && n[0] + 1 == n[1] && n[1] >= 2, "{summary}");
    }
    assert_eq!(err.matches("warning: gate").count(), 3, "only the added gate passes for the null models: {err}");
    assert!(!err.contains("gate `tracking.oracle"), "the oracle's gate is not on a learned model: {err}");
    // the real run's verdict is unchanged and its directory the real run's
    assert_eq!(report(&d.path().join("r"))["control"], serde_json::Value::Null);
}

/// The learned controllers of a report (its controllers less the baselines).
fn learned_controllers(r: &serde_json::Value) -> Vec<String> {
    r["controllers"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c.as_str())
        .filter(|c| !harness::control::BASELINES.contains(c))
        .map(String::from)
        .collect()
}

/// Each shipped scenario's gates checked against its null-model control
/// `kind`: every gate naming a learned model must fail there, with a value
/// (a gate failing for a number the control lacks would tell nothing).
/// ci.toml runs in full; the others with one seed, which is enough: every
/// shipped gate on a learned model is on a value's worst over the seeds, and
/// the worst over more seeds is only worse, so more seeds cannot turn a
/// failing gate into a passing one. No SARCOS gates are on learned models
/// (and the SARCOS rows are not given here). A scenario may gate no learned
/// model, where none can be told from the controls.
fn every_shipped_gate_on_a_learned_model_fails_for(kind: &str) {
    let d = tempdir();
    let dir = ci_scenario().parent().unwrap().to_path_buf();
    let flag = format!("--null-models={kind}");
    let mut checked = 0;
    for name in ["ci", "figure8", "figure8_light", "joint_sines", "payload_drift", "practice"] {
        let p = variant_of(&dir.join(format!("{name}.toml")), d.path(), &format!("{name}.toml"), &|t| t);
        let out = format!("r_{name}");
        let mut args = vec!["run", p.to_str().unwrap(), "--out", &out, "-q", "--no-rrd", &flag];
        if name != "ci" {
            args.extend(["--seeds", "1"]);
        }
        let o = run(d.path(), &args);
        assert!(o.status.code().is_some_and(|c| c <= 1), "{name}: {}", stderr(&o));
        let r = report(&d.path().join(&out));
        assert_eq!(r["control"]["null_models"], kind);
        let learned = learned_controllers(&r);
        let gates: Vec<&serde_json::Value> = r["thresholds"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t["metric"].as_str().unwrap().split('.').any(|k| learned.iter().any(|l| l == k)))
            .collect();
        if !gates.is_empty() {
            assert_eq!(o.status.code(), Some(1), "{name}: the {kind} null models must fail the gates");
        }
        for g in gates {
            assert!(g["value"].is_number(), "{name} ({kind}): `{}` has no value in the control run: {g}", g["name"]);
            assert_eq!(
                g["pass"], false,
                "{name} ({kind}): `{}` holds for a model that learned nothing: {g}",
                g["name"]
            );
            checked += 1;
        }
    }
    // ci 1, figure8 2, figure8_light 1, joint_sines 3, practice 4;
    // payload_drift gates no learned model (its comment says why)
    assert!(checked >= 11, "{checked} gates checked");
}

#[test]
fn every_shipped_gate_on_a_learned_model_fails_for_the_zero_models() {
    every_shipped_gate_on_a_learned_model_fails_for("zero");
}

#[test]
fn every_shipped_gate_on_a_learned_model_fails_for_the_mean_models() {
    every_shipped_gate_on_a_learned_model_fails_for("mean");
}

#[test]
fn every_shipped_gate_on_a_learned_model_fails_for_models_fitted_on_shuffled_targets() {
    every_shipped_gate_on_a_learned_model_fails_for("shuffled");
}

/// `harness run SCENARIO --out OUT --no-rrd --force EXTRA...` in `dir`: it
/// must finish with a verdict (exit 0 or 1); its output and report.json.
fn run_into(
    dir: &std::path::Path,
    scenario: &std::path::Path,
    out: &str,
    extra: &[&str],
) -> (std::process::Output, serde_json::Value) {
    let mut args = vec!["run", scenario.to_str().unwrap(), "--out", out, "--no-rrd", "--force"];
    args.extend_from_slice(extra);
    let o = run(dir, &args);
    assert!(o.status.code().is_some_and(|c| c == 0 || c == 1), "{}", stderr(&o));
    (o, report(&dir.join(out)))
}

#[test]
fn the_fit_cache_refits_only_what_changed_and_never_uses_a_bad_entry() {
    let d = tempdir();
    let cache = d.path().join("cache");
    let c = cache.to_str().unwrap();
    let one = |t: String| t.replace("seeds = 3 ", "seeds = 1 ");
    let p = variant(d.path(), "a.toml", &one);
    let go = |p: &std::path::Path, out: &str, extra: &[&str]| run_into(d.path(), p, out, extra);
    let same = |a: &serde_json::Value, b: &serde_json::Value, what: &str| {
        for k in ["tracking", "improvement", "offline", "verdict", "identified"] {
            assert_eq!(a[k], b[k], "{what}: {k}");
        }
    };
    let (_, cold) = go(&p, "cold", &["--cache", c, "-q"]);
    let n = cold["fit_cache"]["fits"].as_u64().unwrap();
    assert!(n >= 4, "{}", cold["fit_cache"]);
    assert_eq!(cold["fit_cache"]["cached"], 0);
    assert_eq!(cold["fit_cache"]["dir"], c);
    // the same scenario again: every model from the cache, the same numbers as uncached
    let (o, warm) = go(&p, "warm", &["--cache", c]);
    assert_eq!(warm["fit_cache"]["cached"].as_u64(), Some(n), "{}", warm["fit_cache"]);
    assert!(stdout(&o).contains(&format!("fit cache ({c}): {n} of {n} fits cached")), "{}", stdout(&o));
    assert!(stderr(&o).contains("tucker_residual: from the fit cache"), "{}", stderr(&o));
    let (_, off) = go(&p, "off", &["--no-cache", "-q"]);
    assert_eq!(off["fit_cache"]["dir"], serde_json::Value::Null);
    same(&cold, &warm, "cached vs fitted");
    same(&cold, &off, "with a cache vs --no-cache");
    // a controller gain changes no fit; one hyperparameter refits that kind only
    let gains = variant(d.path(), "gains.toml", &|t| one(t).replace("kp = [60.0, 60.0,", "kp = [50.0, 60.0,"));
    let (_, g) = go(&gains, "gains", &["--cache", c, "-q"]);
    assert_eq!(g["fit_cache"]["cached"].as_u64(), Some(n));
    assert_ne!(g["tracking"], cold["tracking"], "the gain changed the loop");
    let epochs = variant(d.path(), "epochs.toml", &|t| one(t).replace("max_epochs = 40 ", "max_epochs = 39 "));
    let (_, e) = go(&epochs, "epochs", &["--cache", c, "-q"]);
    let fc = &e["seeds"]["runs"][0]["fit_cache"];
    for m in ["tucker", "tucker_residual"] {
        assert!(fc[m].as_str().unwrap().starts_with("fitted"), "{m}: {fc}");
    }
    for m in ["linear", "linear_residual"] {
        assert_eq!(fc[m], "cached", "{m}: {fc}");
    }
    // a damaged entry is reported, refitted and replaced; the numbers stay the same
    let entries: Vec<std::path::PathBuf> =
        walk(&cache).into_iter().filter(|p| p.extension().is_some_and(|x| x == "fit")).collect();
    assert!(entries.len() as u64 >= n + 2, "{entries:?}");
    for f in &entries {
        let mut b = std::fs::read(f).unwrap();
        let mid = b.len() / 2;
        b[mid] ^= 0x5a;
        std::fs::write(f, b).unwrap();
    }
    let (o, again) = go(&p, "again", &["--cache", c]);
    assert!(stderr(&o).contains("the fit-cache entry was unusable (checksum mismatch"), "{}", stderr(&o));
    assert_eq!(again["fit_cache"]["refitted"].as_u64(), Some(n), "{}", again["fit_cache"]);
    same(&cold, &again, "refitted after damage");
    let (_, fixed) = go(&p, "fixed", &["--cache", c, "-q"]);
    assert_eq!(fixed["fit_cache"]["cached"].as_u64(), Some(n), "the entries were replaced");
    // harness cache: size and identities; an entry of the format before identities is named and pruned
    let o = run(d.path(), &["cache", "--cache", c]);
    assert!(o.status.success() && stdout(&o).contains(&format!("{} entries", entries.len())), "{}", stdout(&o));
    let id = &cold["fit_cache"]["identity"];
    let line = format!("code {}", &id["sources"].as_str().unwrap()[..12]);
    assert!(stdout(&o).contains(&format!("this build: {line}")), "{}", stdout(&o));
    assert!(stdout(&o).contains("this build's: used") && !stdout(&o).contains("prune"), "{}", stdout(&o));
    let old = cache.join("fits/00").join(format!("{}.fit", "0".repeat(64)));
    std::fs::create_dir_all(old.parent().unwrap()).unwrap();
    std::fs::write(&old, [&b"HARNESS-FIT\n"[..], &1u32.to_le_bytes(), &[b'0'; 72]].concat()).unwrap();
    let o = run(d.path(), &["cache", "--cache", c]);
    assert!(stdout(&o).contains("no identity (an older entry format)"), "{}", stdout(&o));
    let o = run(d.path(), &["cache", "prune", "--cache", c]);
    assert!(stdout(&o).contains("removed 1 entries"), "{}", stdout(&o));
    assert!(!old.exists() && entries.iter().all(|e| e.exists()));
    let o = run(d.path(), &["cache", "clear", "--cache", c]);
    assert!(stdout(&o).contains(&format!("removed {} entries", entries.len())), "{}", stdout(&o));
    let o = run(d.path(), &["cache", "--cache", c]);
    assert!(stdout(&o).contains(": 0 entries"), "{}", stdout(&o));
    let o = run(d.path(), &["cache", "sweep", "--cache", c]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("expected `info`, `prune` or `clear`"), "{}", stderr(&o));
}

#[test]
fn drawn_references_come_back_from_their_record_bit_for_bit_and_a_bad_record_is_redrawn() {
    let d = tempdir();
    let cache = d.path().join("cache");
    let c = cache.to_str().unwrap();
    let drawn = |t: String| {
        t.replace("seeds = 3 ", "seeds = 1 ")
            .replace("[evaluation.drawn]\ncount = 0", "[evaluation.drawn]\ncount = 2")
            .replace("[evaluation.shifted]\ncount = 0", "[evaluation.shifted]\ncount = 1")
    };
    let p = variant(d.path(), "drawn.toml", &drawn);
    let go = |out: &str, extra: &[&str]| run_into(d.path(), &p, out, extra);
    let same = |a: &serde_json::Value, b: &serde_json::Value, what: &str| {
        assert_eq!(a["drawn"]["count_per_seed"], 2, "{}", a["drawn"]);
        for k in ["drawn", "shifted", "tracking", "tracking_shifted", "tracking_by_reference", "verdict"] {
            assert_eq!(a[k], b[k], "{what}: {k}");
        }
        let (ra, rb) = (&a["seeds"]["runs"][0], &b["seeds"]["runs"][0]);
        assert!(!ra["drawn"].is_null() && !ra["shifted"].is_null(), "{ra}");
        assert_eq!((&ra["drawn"], &ra["shifted"]), (&rb["drawn"], &rb["shifted"]), "{what}: the seed's draws");
    };
    let (_, off) = go("off", &["--no-cache", "-q"]);
    let (o, cold) = go("cold", &["--cache", c]);
    assert!(!stderr(&o).contains("draws from the cache"), "{}", stderr(&o));
    let records: Vec<std::path::PathBuf> = walk(&cache.join("draws"));
    assert_eq!(records.len(), 2, "one record for the near draw, one for the shifted: {records:?}");
    let (o, warm) = go("warm", &["--cache", c]);
    for t in ["evaluation.drawn", "evaluation.shifted"] {
        assert!(stderr(&o).contains(&format!("{t}: the kept draws from the cache, built again")), "{}", stderr(&o));
    }
    same(&off, &cold, "drawn with a cache vs without");
    same(&cold, &warm, "rebuilt from the record vs drawn");
    // a record whose samples no longer match is said, drawn anew and replaced
    for r in &records {
        let text = std::fs::read_to_string(r).unwrap();
        let at = text.find("\"samples_sha256\":\"").expect("a record holds its samples' hash") + 18;
        let bad = format!("{}{}{}", &text[..at], if &text[at..at + 1] == "0" { "1" } else { "0" }, &text[at + 1..]);
        std::fs::write(r, bad).unwrap();
    }
    let (o, again) = go("again", &["--cache", c]);
    assert!(stderr(&o).contains("the draw record was unusable (drawn_00: other samples than drawn"), "{}", stderr(&o));
    same(&cold, &again, "redrawn after damage");
    let (o, _) = go("fixed", &["--cache", c]);
    assert!(stderr(&o).contains("evaluation.drawn: the kept draws from the cache"), "{}", stderr(&o));
    let o = run(d.path(), &["cache", "--cache", c]);
    assert!(stdout(&o).contains("2 draw records") && stdout(&o).contains("2 of them this build's"), "{}", stdout(&o));
    let o = run(d.path(), &["cache", "clear", "--cache", c]);
    assert!(stdout(&o).contains(", 2 draw records and "), "{}", stdout(&o));
    assert!(!cache.join("draws").exists());
}

#[test]
fn closed_loops_come_back_from_their_loop_records_and_a_changed_model_reruns_only_its_own() {
    let d = tempdir();
    let cache = d.path().join("cache");
    let c = cache.to_str().unwrap();
    let one = |t: String| t.replace("seeds = 3 ", "seeds = 1 ");
    let p = variant(d.path(), "a.toml", &one);
    let go = |p: &std::path::Path, out: &str, extra: &[&str]| run_into(d.path(), p, out, extra);
    let same = |a: &serde_json::Value, b: &serde_json::Value, what: &str| {
        for k in ["tracking", "tracking_by_reference", "offline", "improvement", "ilc", "verdict"] {
            assert_eq!(a[k], b[k], "{what}: {k}");
        }
    };
    let (o, cold) = go(&p, "cold", &["--cache", c]);
    assert!(!stderr(&o).contains("from their loop records"), "{}", stderr(&o));
    // every controller on both references; the first reference's rollouts
    // always run (the recording and the loop timing keep them)
    let by = cold["tracking_by_reference"].as_object().unwrap();
    let loops: usize = by.values().map(|v| v.as_object().unwrap().len()).sum();
    let first = by["figure8"].as_object().unwrap().len();
    let along: usize =
        cold["offline"]["reference"].as_object().unwrap().values().map(|v| v.as_object().unwrap().len()).sum();
    assert!(loops >= 20 && first >= 10 && along >= 12, "{loops} {first} {along}");
    let (o, warm) = go(&p, "warm", &["--cache", c]);
    let e = stderr(&o);
    assert!(e.contains(&format!("closed loops: {} of {loops} from their loop records", loops - first)), "{e}");
    assert!(e.contains(&format!("offline.reference: {along} of {along} from their loop records")), "{e}");
    same(&cold, &warm, "read from the records vs simulated");
    let fc = |r: &serde_json::Value, k: &str| r["fit_cache"][k].as_u64().unwrap() as usize;
    assert_eq!((fc(&cold, "loop_figures"), fc(&cold, "loop_records_read")), (loops + along, 0));
    assert_eq!((fc(&warm, "loop_figures"), fc(&warm, "loop_records_read")), (loops + along, loops - first + along));
    let line = format!("{} of {} loop figures from their records", loops - first + along, loops + along);
    assert!(stdout(&o).contains(&line), "{}", stdout(&o));
    let (_, off) = go(&p, "off", &["--no-cache", "-q"]);
    same(&cold, &off, "with records vs --no-cache");
    // tucker refitted (and its residual twin): only their loops and nMSEs run again
    let epochs = variant(d.path(), "epochs.toml", &|t| one(t).replace("max_epochs = 40 ", "max_epochs = 39 "));
    let (o, ep) = go(&epochs, "epochs", &["--cache", c]);
    let e = stderr(&o);
    assert!(e.contains(&format!("closed loops: {} of {loops} from their loop records", loops - first - 2)), "{e}");
    assert!(e.contains(&format!("offline.reference: {} of {along} from their loop records", along - 4)), "{e}");
    assert_eq!(ep["tracking"]["rigid_body_identified"], cold["tracking"]["rigid_body_identified"]);
    // damaged records are said, simulated anew and replaced; the same numbers
    let records = walk(&cache.join("loops"));
    assert_eq!(records.len(), (loops - first + 2) + (along + 4), "{records:?}");
    for r in &records {
        let text = std::fs::read_to_string(r).unwrap();
        let at = text.find("\"numbers\":[").expect("a record holds its numbers") + 11;
        let digit = if &text[at..at + 1] == "1" { "2" } else { "1" };
        std::fs::write(r, format!("{}{digit}{}", &text[..at], &text[at + 1..])).unwrap();
    }
    let (o, again) = go(&p, "again", &["--cache", c]);
    assert!(stderr(&o).contains("loop record(s) unusable (checksum mismatch"), "{}", stderr(&o));
    same(&cold, &again, "simulated anew after damage");
    let (o, _) = go(&p, "fixed", &["--cache", c]);
    assert!(stderr(&o).contains(&format!("closed loops: {} of {loops}", loops - first)), "{}", stderr(&o));
    let o = run(d.path(), &["cache", "--cache", c]);
    let n = records.len();
    assert!(stdout(&o).contains(&format!("{n} loop records")), "{}", stdout(&o));
    let o = run(d.path(), &["cache", "clear", "--cache", c]);
    assert!(stdout(&o).contains(&format!("and {n} loop records")), "{}", stdout(&o));
    assert!(!cache.join("loops").exists());
}

/// Every file under `dir`.
fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn gains_at_equal_accuracy_name_the_smallest_scale_each_controller_still_reaches() {
    // ci.toml on one seed with the gains scaled to 0.5 and 0.25: the oracle, far better
    // than rigid_body_identified at full gains, still reaches its error at half the gains
    // (measured: 0.5, not 0.25); rigid_body_identified reaches its own error at full gains
    // exactly; the erroneous description, worse than it at full gains, reaches it at no scale
    let d = tempdir();
    let p = variant(d.path(), "gains.toml", &|t| {
        t.replace("seeds = 3 ", "seeds = 1 ").replace("[evaluation]\n", "[evaluation]\ngain_scales = [0.5, 0.25]\n")
    });
    let o = run(d.path(), &["run", p.to_str().unwrap(), "--out", "r", "-q", "--no-rrd"]);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", stderr(&o));
    let r = report(&d.path().join("r"));
    let g = &r["gains"];
    assert_eq!(g["scales"], serde_json::json!([1.0, 0.5, 0.25]), "{g}");
    let target = g["target_rmse_rad"].as_f64().unwrap();
    assert!((target - r["tracking"]["rigid_body_identified"]["rmse_rad"].as_f64().unwrap()).abs() < 1e-12);
    let by = &g["by_controller"];
    assert!(by["oracle"]["smallest_scale"].as_f64().is_some_and(|s| s <= 0.5), "{g}");
    assert!(by["rigid_body_identified"]["smallest_scale"].as_f64().is_some_and(|s| s <= 1.0), "{g}");
    assert_eq!(by["rigid_body"]["smallest_scale"], serde_json::Value::Null, "{g}");
    assert_eq!(by["rigid_body"]["seeds_not_reached"], 1, "{g}");
    assert!(by.get("pd").is_none() && by.get("ilc").is_none(), "{g}");
    // the curve per seed: RMSE at each scale, growing as the gains fall for the description
    let curve =
        r["seeds"]["runs"][0]["gains"]["by_controller"]["rigid_body"]["rmse_rad_by_scale"].as_array().unwrap().clone();
    let c: Vec<f64> = curve.iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(c[0] > target && c[2] > c[0], "{c:?}");
    assert!(stdout(&o).contains("gains at equal accuracy"), "{}", stdout(&o));
}

#[test]
fn ilc_runs_again_with_each_named_effect_off_beside_the_oracle() {
    let d = tempdir();
    let edit = |effects: &'static str| {
        move |t: String| {
            let t = t.split("[[thresholds]]").next().unwrap().to_string();
            let t = t
                .replace("fit = [\"linear\", \"tucker\"]", "fit = [\"linear\"]\nresidual = false")
                .replace(
                    "preview_s = \"auto\"",
                    "baselines = [\"rigid_body_identified\", \"ilc\", \"oracle\"]\npreview_s = \"auto\"",
                )
                .replace("seeds = 3 ", "sarcos = false\nseeds = 1 ");
            // ci.toml's own [controller.ilc] (effects_off = [], as it ran) takes the settings
            assert!(t.contains("[controller.ilc]\neffects_off = []"), "ci.toml's [controller.ilc] moved");
            t.replace(
                "[controller.ilc]\neffects_off = []",
                &format!("[controller.ilc]\ntrials = 3\neffects_off = {effects}"),
            )
        }
    };
    let sc = variant(d.path(), "ilc_off.toml", &edit("[\"sticking\", \"lag\"]"));
    let o = run(d.path(), &["run", sc.to_str().unwrap(), "--out", "r", "--no-rrd", "-q"]);
    assert_eq!(o.status.code(), Some(0), "{}\n{}", stdout(&o), stderr(&o));
    let r = report(&d.path().join("r"));
    let shipped = &r["tracking_by_reference"]["figure8"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("a number: {v}"));
    for effect in ["sticking", "lag"] {
        for rf in ["figure8", "point_to_point"] {
            let e = &r["ilc"]["effects_off"][effect]["by_reference"][rf];
            let curve: Vec<f64> = e["rmse_rad_by_trial"].as_array().unwrap().iter().map(num).collect();
            assert_eq!(curve.len(), 4, "{effect}, {rf}: trial 0 and three learning trials");
            assert!(curve[3] < curve[0], "{effect}, {rf}: practice pays with the effect off too: {curve:?}");
            let oracle = num(&e["oracle_rmse_rad"]);
            assert!((num(&e["over_oracle"]) - curve[3] / oracle).abs() < 1e-9 * curve[3] / oracle);
        }
    }
    // each run is on a plant of its own: the oracle without the lag and the
    // identified rigid body without sticking track otherwise than on the plant
    let off = |effect: &str, k: &str| num(&r["ilc"]["effects_off"][effect]["by_reference"]["figure8"][k]);
    assert_ne!(off("lag", "oracle_rmse_rad"), num(&shipped["oracle"]["rmse_rad"]));
    let trial0 = num(&r["ilc"]["effects_off"]["sticking"]["by_reference"]["figure8"]["rmse_rad_by_trial"][0]);
    assert_ne!(trial0, num(&shipped["rigid_body_identified"]["rmse_rad"]));
    let md = std::fs::read_to_string(d.path().join("r/report.md")).unwrap();
    assert!(md.contains("| figure8, lag off |") && md.contains("| point_to_point, sticking off |"), "{md}");
    // what the run cost, in the report and on the last line
    let res = &r["resources"];
    assert!(num(&res["cpu_s"]) > 0.0 && num(&res["peak_rss_mb"]) > 10.0 && num(&res["wall_s"]) > 0.0, "{res}");
    assert!(md.contains("## Resources\n\nwall "), "{md}");
    // and the machine those times are of
    let host = &res["host"];
    assert!(host["cpu"].as_str().is_some_and(|c| !c.is_empty()) && host["threads"].as_u64() >= Some(1), "{res}");
    let on = format!(
        "\non {}, {} threads, {}",
        host["cpu"].as_str().unwrap(),
        host["threads"],
        host["simd"].as_str().unwrap()
    );
    assert!(md.contains(&on), "{on} in {md}");
    assert!(stdout(&o).contains("), peak memory "), "{}", stdout(&o));
    // an effect it cannot switch off without identifying anew is refused, named
    let bad = variant(d.path(), "ilc_bad.toml", &edit("[\"description_error\"]"));
    let o = run(d.path(), &["run", bad.to_str().unwrap(), "--out", "r2", "--no-rrd", "-q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("controller.ilc.effects_off") && e.contains("description_error") && e.contains("sticking"),
        "{e}"
    );
    assert!(!d.path().join("r2").exists(), "nothing written");
}
