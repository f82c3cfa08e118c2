//! `harness init`: a scenario for the user's own arm, through the real binary.

use harness::scenario::Scenario;

use crate::common::*;

#[test]
fn init_writes_a_scenario_for_another_arm_that_loads_and_generates() {
    let d = tempdir();
    std::fs::write(d.path().join("panda_like.urdf"), crate::robot::panda_like()).unwrap();
    let base = root().join("scenarios/figure8.toml");
    let base = base.to_str().unwrap();
    let args =
        ["init", "--urdf", "panda_like.urdf", "--tip-link", "panda_link8", "--out", "mine/panda.toml", "--base", base];
    let o = run(d.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("harness run mine/panda.toml") && out.contains("harness export mine/panda.toml"), "{out}");
    let p = d.path().join("mine/panda.toml");
    let sc = Scenario::from_path(&p).unwrap();
    let arm = sc.arm().unwrap();
    sc.check_against(&arm).unwrap();
    assert!(sc.layers.inherits(), "an overlay of figure8.toml");
    assert!(arm.name.starts_with("panda_like"), "{}", arm.name);
    assert_eq!(sc.file.robot.tip_link.as_deref(), Some("panda_link8"));
    // the excitation and the references inside the arm's ranges (the panda-like joints are ±2.8
    // rad): the middle of every range is the stretched arm, where no figure can be traced, so the
    // working posture moves off it, the same for the training data and the near references
    let c = sc.file.data.excitation.centre.0;
    assert!(c.iter().any(|x| x.abs() > 0.5), "off the singular middle: {c:?}");
    for j in 0..7 {
        let e = &sc.file.data.excitation;
        assert!(
            c[j] - e.amplitude.0[j] - e.centre_jitter.0[j] >= -2.8
                && c[j] + e.amplitude.0[j] + e.centre_jitter.0[j] <= 2.8
        );
        assert!(
            (sc.file.evaluation.drawn.centre.0[j] - c[j]).abs() < 1e-9,
            "joint {j}: near means near the excitation"
        );
        assert!((sc.file.evaluation.shifted.centre.0[j] - c[j]).abs() > 1.0, "joint {j}: shifted means away from it");
    }
    assert_eq!(sc.file.evaluation.references.len(), 4, "figure8.toml's named references, placed on this arm");
    assert!(sc.file.evaluation.references.iter().all(|r| r.posture.0 == c));
    assert!(sc.file.thresholds.is_empty(), "figure8.toml's gates were set on its arm, not this one");
    // the fair fight is inherited, not restated
    assert!(sc.file.nominal.error.enabled && sc.file.evaluation.drawn.count == 6);
    // it runs on the arm: training data in its ranges
    let g = run(d.path(), &["generate", "mine/panda.toml", "--rows", "300", "--out", "g.csv", "--quiet"]);
    assert!(g.status.success(), "{}", stderr(&g));
    // an existing file is kept unless --force
    let before = std::fs::read(&p).unwrap();
    let again = run(d.path(), &args);
    assert_eq!(again.status.code(), Some(2), "{}", stderr(&again));
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
    assert_eq!(std::fs::read(&p).unwrap(), before);
}

#[test]
fn init_refuses_an_arm_it_cannot_use_naming_the_joint_or_link() {
    let d = tempdir();
    let base = root().join("scenarios/figure8.toml");
    let base = base.to_str().unwrap();
    let arm7 = crate::robot::panda_like().split("<link name=\"panda_link8\">").next().unwrap().to_string() + "</robot>";
    let cases = [
        ("nolimit.urdf", arm7.replacen(r#"lower="-2.8" upper="2.8""#, r#"lower="0" upper="0""#, 1), "panda_joint1"),
        ("noeffort.urdf", arm7.replacen(r#"effort="80""#, r#"effort="0""#, 3), "panda_joint"),
        ("massless.urdf", arm7.replacen(r#"<mass value="2.3"/>"#, r#"<mass value="0"/>"#, 1), "panda_link1"),
    ];
    for (file, urdf, name) in cases {
        assert_ne!(urdf, arm7, "{file}: the variant changes the URDF");
        std::fs::write(d.path().join(file), &urdf).unwrap();
        let out = format!("{file}.toml");
        let o = run(d.path(), &["init", "--urdf", file, "--out", &out, "--base", base]);
        assert_eq!(o.status.code(), Some(2), "{file}: {}", stderr(&o));
        assert!(stderr(&o).contains(name) && stderr(&o).contains(file), "{file}: {}", stderr(&o));
        assert!(!d.path().join(&out).exists(), "{file}: nothing written");
    }
    // six joints: not a 7-DoF arm
    let six = arm7.split("<link name=\"panda_link7\">").next().unwrap().to_string() + "</robot>";
    std::fs::write(d.path().join("six.urdf"), six).unwrap();
    let o = run(d.path(), &["init", "--urdf", "six.urdf", "--out", "six.toml", "--base", base]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("7-DoF") || stderr(&o).contains("7 "), "{}", stderr(&o));
}
