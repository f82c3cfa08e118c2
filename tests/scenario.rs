//! Scenario parsing and validation errors.

use harness::scenario::Scenario;

use crate::common::*;

fn parse(text: &str) -> Result<Scenario, String> {
    // resolve relative paths as if the file sat in scenarios/
    Scenario::from_str_at(text, &root().join("scenarios/test.toml")).map_err(|e| e.to_string())
}

#[test]
fn shipped_scenario_and_defaults() {
    let sc = scenario();
    assert_eq!(sc.name, "figure8");
    assert_eq!(sc.file.seed, 301);
    assert!(sc.urdf.ends_with("models/sarcos7_calibrated.urdf"));
    sc.check_against(&arm()).unwrap();
    // an empty file is a valid scenario made of defaults: figure8.toml's
    let d = parse("").unwrap();
    assert_eq!(d.name, "test");
    assert_eq!(d.file.data.rows, 14_000);
    assert!(d.file.nominal.error.enabled && d.file.actuator.lag.enabled);
    assert_eq!(d.file.models.residual_base, "identified");
    assert_eq!((d.file.evaluation.drawn.count, d.file.evaluation.shifted.count), (6, 6));
    assert_eq!(d.file.evaluation.references.len(), 4);
    assert_eq!(std::fs::canonicalize(&d.urdf).unwrap(), std::fs::canonicalize(sarcos7_calibrated()).unwrap());
    assert_eq!(d.substeps(), 1);
    assert_eq!(d.decimation(), 10);
}

/// Every setting of `sc` but what only a verdict's own file holds: its name,
/// gates, tuning declarations, SARCOS path and how its URDF path is spelled.
fn settings_but_the_files_own(sc: &Scenario) -> toml::Table {
    let mut t = sc.settings_table().unwrap();
    for k in ["name", "thresholds", "sarcos"] {
        t.remove(k);
    }
    t["evaluation"].as_table_mut().unwrap().remove("tuning");
    t["robot"].as_table_mut().unwrap().remove("urdf");
    t
}

/// The keys whose values differ between two settings tables, dotted.
fn differing(a: &toml::Table, b: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for k in a.keys().chain(b.keys().filter(|k| !a.contains_key(*k))) {
        let key = format!("{prefix}{k}");
        match (a.get(k), b.get(k)) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => differing(x, y, &format!("{key}."), out),
            (x, y) if x != y => out.push(format!("{key}: {x:?} against {y:?}")),
            _ => {}
        }
    }
}

/// harness's defaults are the fair fight figure8.toml runs: a scenario that
/// sets only its name and seeds, written anywhere, resolves to every setting
/// figure8.toml resolves to, the arm included.
#[test]
fn a_scenario_of_name_and_seeds_alone_runs_what_figure8_runs() {
    let d = tempdir();
    let path = d.path().join("mine.toml");
    std::fs::write(&path, "name = \"mine\"\nseed = 301\n[evaluation]\nseeds = 5\n").unwrap();
    let (f8, mine) = (scenario(), Scenario::from_path(&path).unwrap());
    let mut diff = Vec::new();
    differing(&settings_but_the_files_own(&f8), &settings_but_the_files_own(&mine), "", &mut diff);
    assert!(diff.is_empty(), "figure8.toml and a file of name and seeds differ in:\n{}", diff.join("\n"));
    let canon = |p: &std::path::Path| std::fs::canonicalize(p).unwrap();
    assert_eq!(canon(&f8.urdf), canon(&mine.urdf));
    // the defaults say where their values were chosen, as figure8.toml does
    assert_eq!(mine.file.evaluation.tuning[0].keys, f8.file.evaluation.tuning[0].keys);
    assert_eq!(mine.file.evaluation.tuning[0].seeds, f8.file.evaluation.tuning[0].seeds);
    // a table the file sets in part keeps the defaults of its other keys; a
    // default the file overrides is no longer declared chosen on 7-11
    std::fs::write(&path, "[models.gp]\ninducing = 300\n").unwrap();
    let own = Scenario::from_path(&path).unwrap();
    let keys = &own.file.evaluation.tuning[0].keys;
    assert!(!keys.contains(&"models.gp.inducing".to_string()) && keys.contains(&"models.gp.hyper_rows".to_string()));
    std::fs::write(&path, "[evaluation.shifted]\nspread = 0.5\n[data.noise]\ntau = 0.1\n").unwrap();
    let part = Scenario::from_path(&path).unwrap();
    assert_eq!((part.file.evaluation.shifted.count, part.file.evaluation.shifted.period_s), (6, [0.8, 3.0]));
    assert_eq!((part.file.data.noise.q, part.file.data.noise.tau), (2e-4, 0.1));
}

/// A shipped file's comment "default X" on a key harness's defaults set
/// states the default's value.
#[test]
fn comments_that_name_a_default_state_harness_default() {
    let defaults = harness::scenario::defaults();
    let lookup = |key: &str| -> Option<&toml::Value> {
        let mut t = defaults;
        let parts: Vec<&str> = key.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            t = t.get(*p)?.as_table()?;
        }
        t.get(*parts.last()?)
    };
    let mut checked = 0;
    for dir in ["scenarios", "examples"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().and_then(|x| x.to_str()) != Some("toml") {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            let mut table = String::new();
            let mut in_array = false;
            for (n, line) in text.lines().enumerate() {
                let l = line.trim();
                if let Some(h) = l.strip_prefix("[[") {
                    (table, in_array) = (h.split("]]").next().unwrap().to_string(), true);
                    continue;
                }
                if let Some(h) = l.strip_prefix('[') {
                    (table, in_array) = (h.split(']').next().unwrap().to_string(), false);
                    continue;
                }
                let Some((code, comment)) = l.split_once('#') else { continue };
                let Some((k, _)) = code.split_once('=') else { continue };
                let key = if table.is_empty() { k.trim().to_string() } else { format!("{table}.{}", k.trim()) };
                let (Some(want), Some(at), false) = (lookup(&key), comment.rfind("default "), in_array) else {
                    continue;
                };
                let said = comment[at + "default ".len()..].trim();
                let got: toml::Table = format!("v = {said}").parse().unwrap_or_else(|e| {
                    panic!("{} line {}: `default {said}` is not the value of {key}: {e}", p.display(), n + 1)
                });
                let same = match (&got["v"], want) {
                    (toml::Value::Integer(a), toml::Value::Float(b))
                    | (toml::Value::Float(b), toml::Value::Integer(a)) => *a as f64 == *b,
                    (a, b) => a == b,
                };
                assert!(
                    same,
                    "{} line {}: the comment says default {said}, harness's default of {key} is {want}",
                    p.display(),
                    n + 1
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 40, "only {checked} comments checked");
}

#[test]
fn every_key_of_the_shipped_scenarios_is_commented_with_unit_or_default() {
    for f in ["figure8.toml", "figure8_light.toml", "ci.toml", "joint_sines.toml", "payload_drift.toml"] {
        let text = std::fs::read_to_string(root().join("scenarios").join(f)).unwrap();
        for (n, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.is_empty() || l.starts_with('#') || l.starts_with('[') {
                continue;
            }
            let comment = l
                .split_once('#')
                .map(|(_, c)| c)
                .unwrap_or_else(|| panic!("{f} line {}: key without a comment: {l}", n + 1));
            // a unit in brackets ([rad], [-], ...) or the default
            assert!(
                comment.contains('[') || comment.contains("default") || comment.contains("pass when"),
                "{f} line {}: the comment gives neither a unit nor a default: {l}",
                n + 1
            );
        }
    }
}

#[test]
fn unknown_keys_are_errors_naming_key_and_line() {
    let e = parse("seed = 1\n\n[data]\nrows = 100\nrowz = 5\n").unwrap_err();
    assert!(e.contains("rowz") && e.contains("line 5") && e.contains("test.toml"), "{e}");
    let e = parse("[friction]\nviscus = 1.0\n").unwrap_err();
    assert!(e.contains("viscus") && e.contains("line 2"), "{e}");
    let e = parse("[nonsense]\n").unwrap_err();
    assert!(e.contains("nonsense") && e.contains("line 1"), "{e}");
}

#[test]
fn out_of_range_values_are_errors_naming_key_and_line() {
    let e = parse("seed = 1\n[data]\nrows = 3\n").unwrap_err();
    assert!(e.contains("`data.rows`") && e.contains("line 3") && e.contains("got 3"), "{e}");
    let e = parse("[friction]\nviscous = [1, 1, 1, -1, 1, 1, 1]\n").unwrap_err();
    assert!(e.contains("`friction.viscous`") && e.contains("joint 4") && e.contains("line 2"), "{e}");
    let e = parse("[actuator.ripple]\namplitude = 0.9\n").unwrap_err();
    assert!(e.contains("`actuator.ripple.amplitude`") && e.contains("line 2"), "{e}");
    let e = parse("[data]\ncontrol_rate_hz = 300.0\n").unwrap_err();
    assert!(e.contains("`data.control_rate_hz`") && e.contains("whole number"), "{e}");
    let e = parse("[data.excitation]\nfreq_min_hz = 2.0\nfreq_max_hz = 1.0\n").unwrap_err();
    assert!(e.contains("`data.excitation.freq_max_hz`") && e.contains("line 3"), "{e}");
    let e = parse("[robot]\nmass_scale = [1, 1, 0, 1, 1, 1, 1]\n").unwrap_err();
    assert!(e.contains("`robot.mass_scale`") && e.contains("joint 3") && e.contains("line 2"), "{e}");
    let e = parse("[robot]\narmature = [0.1, 0.1]\n").unwrap_err();
    assert!(e.contains("line 2") && e.contains("7 numbers"), "{e}");
    let e = parse("seed = \"seven\"\n").unwrap_err();
    assert!(e.contains("line 1"), "{e}");
    let e = parse("[data\nrows = 1").unwrap_err();
    assert!(e.contains("not valid TOML") && e.contains("line 1"), "{e}");
}

#[test]
fn excitation_outside_the_joint_limits_is_an_error() {
    let sc = parse("[data.excitation]\ncentre = [0.0, -0.4, 0.0, 2.4, 0.0, 0.0, 0.1]\n").unwrap();
    let e = sc.check_against(&arm()).unwrap_err().to_string();
    assert!(e.contains("joint 4 (elbow)") && e.contains("sarcos7_calibrated.urdf"), "{e}");
}

#[test]
fn a_missing_scenario_names_the_file() {
    let e = Scenario::from_path(&root().join("scenarios/does-not-exist.toml")).unwrap_err().to_string();
    assert!(e.contains("does-not-exist.toml"), "{e}");
}

#[test]
fn a_bad_value_is_named_by_its_key() {
    use harness::scenario::key_at;
    let t = "seed = 1\n[models.tucker]\nrank = \"big\"\n[[evaluation.references]]\nname = 3\nx = { a = [1, \"q\"] }\n";
    assert_eq!(key_at(t, t.find("\"big").unwrap()).as_deref(), Some("models.tucker.rank"));
    assert_eq!(key_at(t, t.find("3\n").unwrap()).as_deref(), Some("evaluation.references[0].name"));
    assert_eq!(key_at(t, t.find("\"q").unwrap()).as_deref(), Some("evaluation.references[0].x.a"));
    assert_eq!(key_at(t, 0), None, "a key, not a value");
}

#[test]
fn the_fair_fight_settings_are_checked_by_key() {
    let e = parse("[controller]\npreview_s = \"soon\"\n").unwrap_err();
    assert!(e.contains("`controller.preview_s`") && e.contains("auto") && e.contains("line 2"), "{e}");
    let e = parse("[controller]\npreview_s = 0.5\n").unwrap_err();
    assert!(e.contains("`controller.preview_s`") && e.contains("got 0.5"), "{e}");
    assert!(parse("[controller]\npreview_s = \"auto\"\n").unwrap().file.controller.preview_s.is_auto());
    let e = parse("[data.sensors]\nfilter = \"acausal\"\n").unwrap_err();
    assert!(e.contains("`data.sensors.filter`") && e.contains("zero_phase") && e.contains("line 2"), "{e}");
    let e = parse("[models]\nresidual_base = \"oracle\"\n").unwrap_err();
    assert!(e.contains("`models.residual_base`") && e.contains("identified") && e.contains("line 2"), "{e}");
    let e = parse("[models]\ninputs = \"reference\"\n").unwrap_err();
    assert!(e.contains("`models.inputs`") && e.contains("measured or desired"), "{e}");
    let e = parse("[models]\ninputs = \"desired\"\n[practice]\nruns = 2\n").unwrap_err();
    assert!(e.contains("`models.inputs`") && e.contains("practice"), "{e}");
    assert!(parse("[models]\ninputs = \"desired\"\n").unwrap().file.models.desired_inputs());
    let e = parse("[nominal.error]\nmass = 2.0\n").unwrap_err();
    assert!(e.contains("`nominal.error.mass`") && e.contains("line 2"), "{e}");
    let e = parse("[nominal.error]\nunmodelled_mass = [0, 0, -1, 0, 0, 0, 0]\n").unwrap_err();
    assert!(e.contains("`nominal.error.unmodelled_mass`") && e.contains("joint 3"), "{e}");
    let e = parse("[evaluation.sensors]\nqd = -1.0\n").unwrap_err();
    assert!(e.contains("`evaluation.sensors.qd`") && e.contains("line 2"), "{e}");
    let e = parse("[controller]\nbaselines = [\"rigid_body_identified\", \"rigid_body_guessed\"]\n").unwrap_err();
    assert!(e.contains("`controller.baselines`") && e.contains("rigid_body_guessed"), "{e}");
}

#[test]
fn effects_off_switch_each_named_effect_off_and_nothing_else() {
    let all_on = parse("[actuator.lag]\nenabled = true\n[friction]\nmodel = \"stick_slip\"\n").unwrap();
    let arm = arm();
    let on = all_on.plant_config(&arm);
    assert!(on.nonlinearity.lag.is_some() && on.nonlinearity.stiction().is_some());
    let with = |off: &str| {
        parse(&format!(
            "[actuator.lag]\nenabled = true\n[friction]\nmodel = \"stick_slip\"\n[nominal.error]\nenabled = true\nunmodelled_mass = 0.2\n[data.noise]\nq = 0.0002\nqd = 0.003\n[effects]\noff = [{off}]\n"
        ))
        .unwrap()
    };
    let lag = with("\"lag\"").plant_config(&arm).nonlinearity;
    assert!(lag.lag.is_none() && lag.stiction().is_some() && lag.deadzone.is_some());
    let stick = with("\"sticking\"").plant_config(&arm).nonlinearity;
    assert!(stick.stiction().is_none() && stick.lag.is_some());
    let f = with("\"stribeck\"").file.friction;
    assert_eq!(f.stribeck, f.coulomb);
    for (name, off) in [("deadzone", 0), ("derating", 1), ("ripple", 2)] {
        let nl = with(&format!("\"{name}\"")).plant_config(&arm).nonlinearity;
        let gone = [nl.deadzone.is_none(), nl.derating.is_none(), nl.ripple.is_none()];
        assert_eq!(gone, std::array::from_fn(|k| k == off), "{name}");
    }
    let e = with("\"description_error\"").file.nominal.error;
    assert_eq!([e.mass, e.com, e.inertia, e.inertia_axes, e.armature], [0.0; 5]);
    assert_eq!(e.unmodelled_mass.0, [0.2; 7], "the unmodelled bodies stay");
    let u = with("\"unmodelled_bodies\"").file.nominal.error;
    assert_eq!(u.unmodelled_mass.0, [0.0; 7]);
    assert!(u.mass > 0.0, "the parameter errors stay");
    let n = with("\"sensor_noise\"").file;
    assert_eq!((n.data.noise.q, n.data.noise.qd), (0.0, 0.0));
    assert_eq!((n.evaluation.sensors.q, n.evaluation.sensors.qd), (Some(0.0), Some(0.0)));
    let all = with("\"all\"");
    let nl = all.plant_config(&arm).nonlinearity;
    assert!(nl.lag.is_none() && nl.stiction().is_none() && nl.deadzone.is_none() && nl.derating.is_none());
    assert!(nl.ripple.is_none() && nl.friction.is_some(), "friction itself is no listed effect");
    assert_eq!(all.file.nominal.error.unmodelled_mass.0, [0.0; 7]);
    // a name it does not know: the key, its line and the names it knows
    let e = parse("seed = 1\n[effects]\noff = [\"lag\", \"backlash\"]\n").unwrap_err();
    assert!(
        e.contains("effects.off") && e.contains("line 3") && e.contains("backlash") && e.contains("sticking"),
        "{e}"
    );
}

#[test]
fn the_effects_level_scales_what_a_rigid_body_with_textbook_friction_lacks() {
    let base = "[actuator.lag]\nenabled = true\n[friction]\nmodel = \"stick_slip\"\n[nominal.error]\nenabled = true\nunmodelled_mass = 0.2\n";
    let at = |level: &str| parse(&format!("{base}[effects]\nlevel = {level}\n"));
    let one = at("1").unwrap().file;
    let plain = parse(base).unwrap().file;
    assert_eq!(
        format!("{:?}{:?}{:?}", one.actuator, one.friction, one.nominal),
        format!("{:?}{:?}{:?}", plain.actuator, plain.friction, plain.nominal)
    );
    let arm = arm();
    // 0: every actuator effect and the unmodelled bodies off, friction viscous + Coulomb and smooth
    let zero = at("0").unwrap();
    let nl = zero.plant_config(&arm).nonlinearity;
    assert!(nl.lag.is_none() && nl.deadzone.is_none() && nl.derating.is_none() && nl.ripple.is_none());
    assert!(nl.stiction().is_none() && nl.friction.is_some());
    let f = &zero.file.friction;
    assert_eq!((f.viscous, f.coulomb, f.stribeck), (one.friction.viscous, one.friction.coulomb, one.friction.coulomb));
    assert_eq!(zero.file.nominal.error.unmodelled_mass.0, [0.0; 7]);
    assert_eq!(zero.file.nominal.error.mass, one.nominal.error.mass, "the description's error is its own axis");
    // 2: each amplitude doubled, the textbook part and the rest as written
    let two = at("2").unwrap().file;
    let twice = |a: &harness::sim::settings::PerJoint, b: &harness::sim::settings::PerJoint| {
        a.0.iter().zip(&b.0).all(|(x, y)| (x - 2.0 * y).abs() < 1e-12)
    };
    let (a2, a1) = (&two.actuator, &one.actuator);
    assert!(twice(&a2.deadzone.width, &a1.deadzone.width) && twice(&a2.lag.time_constant, &a1.lag.time_constant));
    assert!(twice(&a2.derating.fraction, &a1.derating.fraction) && twice(&a2.ripple.amplitude, &a1.ripple.amplitude));
    assert!(twice(&two.nominal.error.unmodelled_mass, &one.nominal.error.unmodelled_mass));
    for j in 0..7 {
        let (f2, f1) = (&two.friction, &one.friction);
        assert!((f2.stribeck.0[j] - f2.coulomb.0[j] - 2.0 * (f1.stribeck.0[j] - f1.coulomb.0[j])).abs() < 1e-12);
    }
    assert_eq!((two.friction.viscous, two.friction.coulomb), (one.friction.viscous, one.friction.coulomb));
    assert_eq!(two.friction.model, "stick_slip");
    assert_eq!(format!("{:?}", two.actuator.saturation), format!("{:?}", one.actuator.saturation));
    // out of range, or scaling an amplitude past its bound: errors naming effects.level and its line
    let e = at("3.5").unwrap_err();
    assert!(e.contains("effects.level") && e.contains("line 9") && e.contains("0 to 3"), "{e}");
    let e = parse(&format!("{base}[actuator.derating]\nfraction = 0.5\n[effects]\nlevel = 2\n")).unwrap_err();
    assert!(e.contains("effects.level") && e.contains("actuator.derating.fraction") && e.contains("0.9"), "{e}");
}

#[test]
fn the_bounds_and_the_drawn_references_are_checked_by_key() {
    for (text, key) in [
        ("[controller.ilc]\ntrials = 0\n", "controller.ilc.trials"),
        ("[controller.ilc]\ngain = 5.0\n", "controller.ilc.gain"),
        ("[controller.ilc]\nlead_s = \"soon\"\n", "controller.ilc.lead_s"),
        ("[controller.ilc]\ncutoff_hz = 900.0\n", "controller.ilc.cutoff_hz"),
        ("[evaluation.drawn]\ncount = 500\n", "evaluation.drawn.count"),
        ("[evaluation.drawn]\nkinds = [\"spiral\"]\n", "evaluation.drawn.kinds"),
        ("[evaluation.drawn]\nsize_m = [0.3, 0.1]\n", "evaluation.drawn.size_m"),
        ("[controller]\nbaselines = [\"pd\", \"static_oracl\"]\n", "controller.baselines"),
    ] {
        let e = parse(text).unwrap_err();
        assert!(e.contains(key) && e.contains("line"), "{text}: {e}");
    }
    let d = parse("").unwrap();
    assert_eq!(d.file.controller.baselines.len(), 8, "every baseline and bound by default");
    assert_eq!(d.file.evaluation.drawn.count, 6, "drawn references by default, as figure8.toml draws them");
}
