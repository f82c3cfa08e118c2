//! Scenarios that inherit (`base = "..."`) and `harness scenario show`.

use std::path::Path;

use harness::scenario::Scenario;

use crate::common::*;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    if let Some(d) = p.parent() {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

/// A base in one directory with relative paths, and an overlay in another.
fn base_and_overlay(dir: &Path, overlay: &str) -> std::path::PathBuf {
    let urdf = sarcos7();
    std::fs::create_dir_all(dir.join("arm")).unwrap();
    std::fs::copy(&urdf, dir.join("arm/a.urdf")).unwrap();
    write(
        dir,
        "scen/base.toml",
        "seed = 3\n\n[robot]\nurdf = \"../arm/a.urdf\"\n\n[data]\nrows = 4000\n\n[models.tucker]\nrank = 12\nmax_epochs = 7\n\n\
         [[thresholds]]\nmetric = \"improvement.linear.over_pd\"\nmin = 1.5\n",
    );
    write(dir, "mine/over.toml", overlay)
}

#[test]
fn an_overlay_merges_tables_key_by_key_and_replaces_arrays() {
    let d = tempdir();
    let over = base_and_overlay(
        d.path(),
        "base = \"../scen/base.toml\"\nname = \"mine\"\n\n[models.tucker]\nrank = 20\n\n\
         [[thresholds]]\nmetric = \"improvement.tucker.over_pd\"\nmin = 2.0\n",
    );
    let sc = Scenario::from_path(&over).unwrap();
    assert_eq!(sc.name, "mine");
    assert_eq!(sc.file.seed, 3, "a key only the base sets comes from the base");
    assert_eq!(sc.file.data.rows, 4000);
    let t = &sc.file.models.tucker;
    assert_eq!((t.rank, t.max_epochs), (Some(20), 7), "tables merge key by key");
    assert_eq!(sc.file.thresholds.len(), 1, "an array of tables is replaced, not appended to");
    assert_eq!(sc.file.thresholds[0].metric, "improvement.tucker.over_pd");
    // the base's relative URDF path holds from the base's directory, not the overlay's
    assert_eq!(std::fs::canonicalize(&sc.urdf).unwrap(), std::fs::canonicalize(d.path().join("arm/a.urdf")).unwrap());
    assert!(sc.arm().is_ok());
    // what runs is recorded whole: the resolved text parses to the same settings
    let again = Scenario::from_str_at(&sc.text, &over).unwrap();
    assert_eq!(again.file.data.rows, 4000);
    assert_eq!(again.file.models.tucker.rank, Some(20));
}

#[test]
fn a_missing_base_a_cycle_and_a_wrong_type_name_the_file_and_key() {
    let d = tempdir();
    let p = write(d.path(), "a.toml", "base = \"nowhere.toml\"\n");
    let e = Scenario::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("`base`") && e.contains("nowhere.toml") && e.contains("a.toml") && e.contains("line 1"), "{e}");
    write(d.path(), "b.toml", "seed = 1\nbase = \"c.toml\"\n");
    write(d.path(), "c.toml", "base = \"b.toml\"\n");
    let e = Scenario::from_path(&d.path().join("b.toml")).unwrap_err().to_string();
    assert!(e.contains("cycle") && e.contains("b.toml") && e.contains("c.toml"), "{e}");
    let p = write(d.path(), "t.toml", "name = \"x\"\nbase = 3\n");
    let e = Scenario::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("`base`") && e.contains("line 2") && e.contains("string"), "{e}");
    // a wrong key or type in a base is named in the base, at its line
    write(d.path(), "bad_base.toml", "seed = 1\n\n[data]\nrows = \"many\"\n");
    let p = write(d.path(), "o.toml", "base = \"bad_base.toml\"\n");
    let e = Scenario::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("bad_base.toml") && e.contains("data.rows") && e.contains("line 4"), "{e}");
    // an out-of-range value is named in the file that set it
    write(d.path(), "range_base.toml", "[robot]\ntimestep = 0.001\n");
    let p = write(d.path(), "r.toml", "base = \"range_base.toml\"\n\n[robot]\ntimestep = 5.0\n");
    let e = Scenario::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("robot.timestep") && e.contains("r.toml") && e.contains("line 4"), "{e}");
    // the command line exits 2 on each
    for f in ["a.toml", "b.toml", "t.toml"] {
        let o = run(d.path(), &["scenario", "show", f]);
        assert_eq!(o.status.code(), Some(2), "{f}: {}", stderr(&o));
        assert!(stderr(&o).contains("`base`"), "{f}: {}", stderr(&o));
    }
}

#[test]
fn scenario_show_names_where_each_value_comes_from() {
    let d = tempdir();
    base_and_overlay(d.path(), "base = \"../scen/base.toml\"\n\n[models.tucker]\nrank = 20\n");
    let o = run(d.path(), &["scenario", "show", "mine/over.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    let line = |k: &str| {
        out.lines().find(|l| l.starts_with(&format!("{k} = "))).unwrap_or_else(|| panic!("no {k}:\n{out}")).to_string()
    };
    assert!(line("models.tucker.rank").contains("= 20") && line("models.tucker.rank").contains("# this file"));
    assert!(line("models.tucker.max_epochs").contains("= 7") && line("models.tucker.max_epochs").contains("# base"));
    assert!(line("seed").contains("base") && line("seed").contains("base.toml"));
    assert!(line("data.record_rate_hz").ends_with("# default"), "{}", line("data.record_rate_hz"));
    assert!(line("thresholds[0].metric").contains("base"), "{}", line("thresholds[0].metric"));
}

#[test]
fn the_shipped_overlays_build_on_figure8_and_keep_their_arm() {
    let f8 = scenario();
    let light = light_scenario();
    assert!(light.layers.inherits() && light.layers.0[0].path.ends_with("figure8.toml"));
    assert!(light.urdf.ends_with("models/sarcos7.urdf"));
    assert_eq!(light.file.friction.viscous.0[0], 1.0);
    // what it does not set is figure8.toml's
    assert_eq!(light.file.data.rows, f8.file.data.rows);
    assert_eq!(light.file.evaluation.drawn.count, f8.file.evaluation.drawn.count);
    let rev = Scenario::from_path(&root().join("scenarios/reversals.toml")).unwrap();
    assert!(rev.layers.inherits());
    assert!(rev.urdf.ends_with("models/sarcos7_calibrated.urdf"));
    assert!(rev.file.thresholds.is_empty());
    assert_eq!(rev.file.evaluation.references.len(), 4);
}

#[test]
fn a_tuning_entry_names_settings_the_scenario_has() {
    let d = tempdir();
    let ok = "[[evaluation.tuning]]\nkeys = [\"models.gp.hyper_rows\", \"thresholds\"]\nseeds = [1, 2]\n";
    assert!(Scenario::from_path(&write(d.path(), "ok.toml", ok)).is_ok());
    let bad = "seed = 4\n\n[[evaluation.tuning]]\nkeys = [\"models.gp.hyperrows\"]\nseeds = [1]\n";
    let e = Scenario::from_path(&write(d.path(), "bad.toml", bad)).unwrap_err().to_string();
    assert!(
        e.contains("evaluation.tuning[0].keys") && e.contains("models.gp.hyperrows") && e.contains("line 4"),
        "{e}"
    );
    let empty = "[[evaluation.tuning]]\nkeys = [\"seed\"]\nseeds = []\n";
    let e = Scenario::from_path(&write(d.path(), "empty.toml", empty)).unwrap_err().to_string();
    assert!(e.contains("evaluation.tuning[0].seeds"), "{e}");
    // the shipped scenario's verdict seeds chose nothing
    let sc = scenario();
    let seeds: Vec<u64> = (0..sc.file.evaluation.seeds as u64).map(|k| sc.file.seed + k).collect();
    let s = harness::eval::tuning::summary(&sc.file.evaluation.tuning, &seeds);
    assert!(s.in_sample.is_empty(), "figure8.toml's verdict seeds chose a setting: {s:?}");
    assert!(sc.file.evaluation.tuning.iter().any(|t| t.keys.iter().any(|k| k == "thresholds")));
}

#[test]
fn the_shifted_distribution_is_checked_under_its_own_key() {
    let d = tempdir();
    let bad = "[evaluation.shifted]\ncount = 2\ncentre_at = \"elsewhere\"\n";
    let e = Scenario::from_path(&write(d.path(), "s.toml", bad)).unwrap_err().to_string();
    assert!(e.contains("evaluation.shifted.centre_at") && e.contains("line 3") && e.contains("mid_range"), "{e}");
    let bad = "[evaluation.shifted]\nperiod_s = [3.0, 1.0]\n";
    let e = Scenario::from_path(&write(d.path(), "p.toml", bad)).unwrap_err().to_string();
    assert!(e.contains("evaluation.shifted.period_s"), "{e}");
    // unset, each distribution takes its own role's defaults
    let sc = Scenario::from_path(&write(d.path(), "ok.toml", "[evaluation.shifted]\ncount = 2\n")).unwrap();
    use harness::control::drawn::Role;
    assert_eq!(sc.file.evaluation.shifted.centre_at(Role::Shifted), "mid_range");
    assert_eq!(sc.file.evaluation.drawn.centre_at(Role::Near), "given");
    assert_eq!(sc.file.evaluation.shifted.min_speed_ratio(Role::Shifted), 1.0);
    assert_eq!(sc.file.evaluation.drawn.min_speed_ratio(Role::Near), 0.0);
}

/// `harness scenario show F | head` ends quietly when the reader closes the
/// pipe (as other command-line tools do), not with a panic in println!, and
/// a base reached through `..` is shown by its plain path.
#[test]
fn scenario_show_into_a_closed_pipe_ends_without_a_panic_and_names_bases_plainly() {
    let tuning = root().join("scenarios/figure8_tuning.toml");
    let mut child = std::process::Command::new(bin())
        .args(["scenario", "show", tuning.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run harness");
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "a closed pipe made harness panic:\n{err}");
    let d = tempdir();
    let sub = d.path().join("a/b");
    std::fs::create_dir_all(&sub).unwrap();
    let base = d.path().join("base.toml");
    std::fs::write(&base, "name = \"base\"\n").unwrap();
    let top = write(&sub, "top.toml", "base = \"../../base.toml\"\n");
    let o = run(d.path(), &["scenario", "show", top.to_str().unwrap()]);
    let first = stdout(&o).lines().next().unwrap_or("").to_string();
    assert!(first.ends_with(&format!("on base {}", base.display())) && !first.contains(".."), "{first}");
}
