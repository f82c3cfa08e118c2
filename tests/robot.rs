//! URDF → SerialArm checks and a second, different arm.

use harness::sim::arm::{SerialArm, NJ};
use harness::sim::plant::Plant;

use crate::common::*;

#[test]
fn sarcos7_has_the_sarcos_joint_order() {
    let a = arm();
    assert_eq!(a.joint_names(), harness::sim::arm::SARCOS_JOINTS);
    let total: f64 = a.links.iter().map(|l| l.mass).sum();
    assert!(total > 5.0 && total < 20.0, "arm mass {total} kg is not human scale");
    assert!(a.joints.iter().all(|j| j.lower < j.upper && j.effort > 0.0 && j.velocity > 0.0));
}

#[test]
fn a_second_different_arm_loads_and_simulates() {
    let path = root().join("tests/data/alt7.urdf");
    let a = SerialArm::from_path(&path).expect("alt7 loads");
    assert_eq!(a.joints.len(), NJ);
    assert_eq!(a.joints[0].name, "a1");
    assert!((a.tool.rpy[2] - 1.57).abs() < 1e-12 && (a.tool.xyz[2] - 0.05).abs() < 1e-12);
    let sc = scenario();
    let mut cfg = sc.plant_config(&a);
    // alt7's own description, without the shipped scenario's nominal error
    cfg.nominal_error = None;
    let mut p = Plant::new(&a, cfg).expect("plant of alt7");
    let q0 = [0.1, 0.5, -0.2, -0.8, 0.3, 0.4, 0.0];
    p.reset(&q0, &[0.0; NJ]);
    // gravity compensation by the nominal model holds it (friction and deadzone aside)
    let mut g = [0.0; NJ];
    for _ in 0..500 {
        let (q, qd) = (p.q(), p.qd());
        p.rigid_body_inverse(&q, &qd, &[0.0; NJ], &mut g);
        let u: [f64; NJ] = std::array::from_fn(|j| {
            let (uo, _) = p.nonlinearity().invert(j, g[j] + p.nonlinearity().friction(j, qd[j]), q[j], qd[j]);
            uo + 50.0 * (q0[j] - q[j]) - 5.0 * qd[j]
        });
        p.step(&u).unwrap();
    }
    let err = p.q().iter().zip(&q0).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(err < 1e-2, "alt7 drifted {err} rad under gravity compensation");
    // its end effector is where its own geometry says: up the z axis at q = 0
    p.reset(&[0.0; NJ], &[0.0; NJ]);
    let (pos, _) = p.ee_pose();
    assert!(pos[2] > 1.0, "{pos:?}");
}

/// Writes `text` as a URDF into `dir` and loads it.
fn load_text(dir: &std::path::Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    let e = SerialArm::from_path(&p).expect_err("must be rejected");
    let msg = e.to_string();
    assert!(msg.contains(&p.display().to_string()), "error must name the file: {msg}");
    msg
}

fn sarcos_text() -> String {
    std::fs::read_to_string(sarcos7()).unwrap()
}

#[test]
fn bad_urdfs_give_errors_naming_file_and_part() {
    let d = tempdir();
    let base = sarcos_text();

    // 6 DoF: make the last revolute joint fixed (and move the hand mass... it has mass, so that is the error)
    let six = base.replace(
        "<joint name=\"wrist_abduction\" type=\"revolute\">",
        "<joint name=\"wrist_abduction\" type=\"fixed\">",
    );
    let m = load_text(d.path(), "six.urdf", &six);
    assert!(m.contains("hand") && m.contains("massless"), "{m}");

    // drop the last joint and its links entirely: a 6-DoF serial arm
    let start = base.find("  <joint name=\"wrist_abduction\"").unwrap();
    let end = base[start..].find("</joint>").unwrap() + start + "</joint>".len();
    let mut six2 = base.clone();
    six2.replace_range(start..end, "");
    let six2 = six2
        .replace("<parent link=\"hand\"/>", "<parent link=\"wrist_pitch_link\"/>")
        .replace("<link name=\"hand\">", "<link name=\"unused_hand\">");
    // unused_hand is now a second root
    let m = load_text(d.path(), "six2.urdf", &six2);
    assert!(m.contains("root") && m.contains("unused_hand"), "{m}");
    // and without that link it is a clean 6-DoF serial arm: the wrong DoF count
    let hs = six2.find("  <link name=\"unused_hand\">").unwrap();
    let he = six2[hs..].find("</link>").unwrap() + hs + "</link>".len();
    let mut six3 = six2.clone();
    six3.replace_range(hs..he, "");
    let m = load_text(d.path(), "six3.urdf", &six3);
    assert!(m.contains("6 revolute joints") && m.contains("7-DoF"), "{m}");

    let prismatic =
        base.replace("<joint name=\"elbow\" type=\"revolute\">", "<joint name=\"elbow\" type=\"prismatic\">");
    let m = load_text(d.path(), "prismatic.urdf", &prismatic);
    assert!(m.contains("elbow") && m.contains("Prismatic"), "{m}");

    let neg_mass = base.replacen("<mass value=\"5.0\"/>", "<mass value=\"-5.0\"/>", 1);
    let m = load_text(d.path(), "negmass.urdf", &neg_mass);
    assert!(m.contains("upper_arm") && m.contains("mass"), "{m}");

    let bad_inertia = base.replacen("izz=\"0.00625\"", "izz=\"0.5\"", 1);
    assert_ne!(bad_inertia, base, "fixture: upper arm izz must be in the URDF");
    let m = load_text(d.path(), "inertia.urdf", &bad_inertia);
    assert!(m.contains("upper_arm") && m.contains("triangle"), "{m}");

    let dup = base.replace("name=\"wrist_flexion\"", "name=\"elbow\"");
    let m = load_text(d.path(), "dup.urdf", &dup);
    assert!(m.contains("elbow") && m.contains("twice"), "{m}");

    let branch = base.replace("<parent link=\"forearm\"/>", "<parent link=\"upper_arm\"/>");
    let m = load_text(d.path(), "branch.urdf", &branch);
    assert!(m.contains("branches") && m.contains("upper_arm"), "{m}");

    let limits = base.replace("lower=\"0.0\" upper=\"2.6\"", "lower=\"2.6\" upper=\"0.0\"");
    let m = load_text(d.path(), "limits.urdf", &limits);
    assert!(m.contains("elbow") && m.contains("lower < upper"), "{m}");

    let m = load_text(d.path(), "garbage.urdf", "<robot name=\"x\"><link name=");
    assert!(m.contains("not valid"), "{m}");

    let missing = d.path().join("nope.urdf");
    let m = SerialArm::from_path(&missing).unwrap_err().to_string();
    assert!(m.contains("nope.urdf"), "{m}");
}

#[test]
fn mjcf_is_generated_from_the_urdf() {
    let a = arm();
    let sc = scenario();
    let xml = a.to_mjcf(&harness::sim::arm::MjcfOptions {
        timestep: 0.001,
        gravity: [0.0, 0.0, -9.81],
        armature: sc.file.robot.armature.0,
        mass_scale: [1.0; NJ],
        joint_limits: true,
        payload: None,
        extra_bodies: Vec::new(),
    });
    assert!(xml.contains("timestep=\"0.001\""));
    assert_eq!(xml.matches("<motor ").count(), NJ);
    assert_eq!(xml.matches("type=\"hinge\"").count(), NJ);
    assert!(xml.contains("site name=\"end_effector\""));
    // nothing to collide or place: no geoms, contacts off (MuJoCo would otherwise
    // run its broad phase and place every geom at each step)
    assert!(!xml.contains("<geom"), "{xml}");
    assert!(xml.contains("contact=\"disable\""), "{xml}");
    let m = harness::sim::mujoco::Model::from_xml_str(&xml).expect("MuJoCo compiles it");
    assert_eq!((m.nq(), m.nv(), m.nu()), (NJ, NJ, NJ));
    assert!((m.timestep() - 0.001).abs() < 1e-15);
    // masses arrive in MuJoCo as written in the URDF
    let total: f64 = m.body_mass().iter().sum();
    // the base (torso) is fixed to the world: only the moving links carry mass
    let urdf_total: f64 = a.links.iter().map(|l| l.mass).sum::<f64>();
    assert!((total - urdf_total).abs() < 1e-9, "{total} vs {urdf_total}");
    for (j, &arm) in m.dof_armature().iter().enumerate() {
        assert_eq!(arm, sc.file.robot.armature.0[j]);
    }
}

#[test]
fn mujoco_reports_a_bad_model_as_an_error() {
    let e = harness::sim::mujoco::Model::from_xml_str(
        "<mujoco><worldbody><body><joint type=\"hinge\"/></body></worldbody></mujoco>",
    );
    let msg = e.err().expect("a massless moving body is rejected").to_string();
    assert!(msg.contains("MuJoCo rejected the model"), "{msg}");
}

/// A URDF shaped like the Panda of pybullet_data: 7 revolute joints, a fixed
/// flange, a hand with two prismatic fingers and a fixed grasp target.
pub fn panda_like() -> String {
    let link = |name: &str, m: f64, com: &str, i: f64| {
        format!(
            r#"<link name="{name}"><inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{m}"/><inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial></link>"#
        )
    };
    let mut s = String::from(r#"<?xml version="1.0"?><robot name="panda_like">"#);
    s += &link("panda_link0", 2.0, "0 0 0.05", 0.01);
    let axes = ["0 0 1", "0 1 0", "0 0 1", "0 -1 0", "0 0 1", "0 -1 0", "0 0 1"];
    for k in 1..=7 {
        s += &link(&format!("panda_link{k}"), 2.5 - 0.2 * k as f64, "0 0 0.08", 0.02);
        s += &format!(
            r#"<joint name="panda_joint{k}" type="revolute"><parent link="panda_link{}"/><child link="panda_link{k}"/><origin xyz="0 0 {}" rpy="0 0 0"/><axis xyz="{}"/><limit lower="-2.8" upper="2.8" effort="80" velocity="2.5"/></joint>"#,
            k - 1,
            if k == 1 { 0.333 } else { 0.15 },
            axes[k - 1]
        );
    }
    s += &link("panda_link8", 0.0, "0 0 0", 0.0);
    s += r#"<joint name="panda_joint8" type="fixed"><parent link="panda_link7"/><child link="panda_link8"/><origin xyz="0 0 0.107" rpy="0 0 0"/></joint>"#;
    s += &link("panda_hand", 0.7, "0 0 0.03", 0.002);
    s += r#"<joint name="panda_hand_joint" type="fixed"><parent link="panda_link8"/><child link="panda_hand"/><origin xyz="0 0 0" rpy="0 0 -0.785"/></joint>"#;
    for f in [1, 2] {
        s += &link(&format!("panda_leftfinger{f}"), 0.1, "0 0.01 0.02", 0.0001);
        s += &format!(
            r#"<joint name="panda_finger_joint{f}" type="prismatic"><parent link="panda_hand"/><child link="panda_leftfinger{f}"/><origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 {} 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>"#,
            if f == 1 { 1 } else { -1 }
        );
    }
    s += &link("panda_grasptarget", 0.0, "0 0 0", 0.0);
    s += r#"<joint name="panda_grasptarget_hand" type="fixed"><parent link="panda_hand"/><child link="panda_grasptarget"/><origin xyz="0 0 0.105" rpy="0 0 0"/></joint>"#;
    s += "</robot>";
    s
}

#[test]
fn a_panda_like_urdf_needs_its_chain_chosen_and_then_welds_the_hand_on() {
    use harness::sim::arm::ChainSelect;
    let d = tempdir();
    let p = d.path().join("panda_like.urdf");
    std::fs::write(&p, panda_like()).unwrap();
    // refused as a whole, naming the branching link and the links to choose from
    let e = SerialArm::from_path(&p).unwrap_err().to_string();
    assert!(e.contains("panda_hand") && e.contains("branches") && e.contains("tip_link"), "{e}");
    assert!(e.contains("panda_link8") && e.contains("panda_grasptarget"), "links to choose from: {e}");
    // a tip that is not a link, or a chain without 7 revolute joints, is refused naming the links
    let sel = |b: Option<&str>, t: &str| ChainSelect { base_link: b.map(String::from), tip_link: Some(t.into()) };
    let e = SerialArm::from_path_chain(&p, &sel(None, "panda_palm")).unwrap_err().to_string();
    assert!(e.contains("panda_palm") && e.contains("panda_link0"), "{e}");
    let e = SerialArm::from_path_chain(&p, &sel(Some("panda_link1"), "panda_link8")).unwrap_err().to_string();
    assert!(e.contains("6 revolute joints") && e.contains("links:"), "{e}");
    let e = SerialArm::from_path_chain(&p, &sel(None, "panda_leftfinger1")).unwrap_err().to_string();
    assert!(e.contains("panda_finger_joint1") && e.contains("Prismatic"), "{e}");
    // the 7-joint chain to the flange: the hand and fingers welded to link 7
    let a = SerialArm::from_path_chain(&p, &sel(None, "panda_link8")).expect("the chain loads");
    assert_eq!(a.joints.len(), NJ);
    assert_eq!(a.joints[6].name, "panda_joint7");
    assert!((a.tool.xyz[2] - 0.107).abs() < 1e-12, "tool at the flange: {:?}", a.tool);
    let own = a.last_unwelded.clone().expect("link 7 carries welded parts");
    let hand = 0.7 + 2.0 * 0.1;
    assert!((own.mass - 1.1).abs() < 1e-12);
    assert!((a.links[6].mass - (1.1 + hand)).abs() < 1e-12, "{}", a.links[6].mass);
    // the combined centre of mass, worked out by hand along z
    let z = (1.1 * 0.08 + 0.7 * (0.107 + 0.03) + 2.0 * 0.1 * (0.107 + 0.0584 + 0.02)) / (1.1 + hand);
    assert!((a.links[6].com.xyz[2] - z).abs() < 1e-9, "{} vs {z}", a.links[6].com.xyz[2]);
    let mut welded: Vec<&str> = a.welded.iter().map(|(n, _)| n.as_str()).collect();
    welded.sort();
    assert_eq!(welded, ["panda_grasptarget", "panda_hand", "panda_leftfinger1", "panda_leftfinger2", "panda_link8"]);
    // the same tip with the hand as the tool point
    let b = SerialArm::from_path_chain(&p, &sel(Some("panda_link0"), "panda_grasptarget")).unwrap();
    assert!((b.tool.xyz[2] - (0.107 + 0.105)).abs() < 1e-9, "{:?}", b.tool);
    assert!((b.links[6].mass - a.links[6].mass).abs() < 1e-12);

    // the welded mass is in the plant; the nominal model knows it or not, as set
    let sc = scenario();
    let q = [0.3, 0.6, -0.2, -1.2, 0.3, 0.9, 0.0];
    let gravity = |welded_in_nominal: bool| {
        let mut cfg = sc.plant_config(&a);
        cfg.nominal_error = None;
        cfg.welded_in_nominal = welded_in_nominal;
        let mut pl = Plant::new(&a, cfg).unwrap();
        let mut nominal = [0.0; NJ];
        pl.rigid_body_inverse(&q, &[0.0; NJ], &[0.0; NJ], &mut nominal);
        let mut truth = [0.0; NJ];
        pl.true_inverse(&q, &[0.0; NJ], &[0.0; NJ], &mut truth);
        (nominal, truth)
    };
    let (with, truth) = gravity(true);
    let (without, truth2) = gravity(false);
    for j in 0..NJ {
        assert!((with[j] - truth[j]).abs() < 1e-6, "joint {j}: nominal {} vs true {}", with[j], truth[j]);
        assert!((truth[j] - truth2[j]).abs() < 1e-9, "the plant is the same");
    }
    let gap = (0..NJ).map(|j| (without[j] - truth[j]).abs()).fold(0.0, f64::max);
    assert!(gap > 0.5, "the nominal model without the hand misses its weight: {gap} N m");

    // the whole lump against a hand computation: every part's centre of mass in link 7's
    // frame (the hand turned by -0.785 rad about z, the fingers with it), their combined
    // centre, and the inertia about it by the parallel-axis theorem
    let th: f64 = -0.785;
    let finger = [-th.sin() * 0.01, th.cos() * 0.01, 0.107 + 0.0584 + 0.02];
    let parts =
        [(1.1, [0.0, 0.0, 0.08], 0.02), (0.7, [0.0, 0.0, 0.137], 0.002), (0.1, finger, 0.0001), (0.1, finger, 0.0001)];
    let total: f64 = parts.iter().map(|p| p.0).sum();
    let c: [f64; 3] = std::array::from_fn(|k| parts.iter().map(|p| p.0 * p.1[k]).sum::<f64>() / total);
    let mut inertia = [[0.0; 3]; 3];
    for (m, pc, i) in parts {
        let d: [f64; 3] = std::array::from_fn(|k| pc[k] - c[k]);
        let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        for r in 0..3 {
            for k in 0..3 {
                inertia[r][k] += if r == k { i + m * dd } else { 0.0 } - m * d[r] * d[k];
            }
        }
    }
    let l7 = &a.links[6];
    for k in 0..3 {
        assert!((l7.com.xyz[k] - c[k]).abs() < 1e-12, "com {k}: {:?} vs {c:?}", l7.com.xyz);
    }
    let want = [inertia[0][0], inertia[1][1], inertia[2][2], inertia[0][1], inertia[0][2], inertia[1][2]];
    for k in 0..6 {
        assert!((l7.inertia[k] - want[k]).abs() < 1e-12, "inertia {k}: {:?} vs {want:?}", l7.inertia);
    }
    assert!(want[3].abs() > 1e-6, "the fingers' offset gives a product of inertia to check");
    // and in the dynamics: the welded arm moves like an arm whose link 7 is that lump,
    // written by hand into a URDF of its own and simulated on its own
    let arm7 = panda_like().split("<link name=\"panda_link8\">").next().unwrap().to_string();
    let at = arm7.find("<link name=\"panda_link7\">").unwrap();
    let end = at + arm7[at..].find("</link>").unwrap() + "</link>".len();
    let lumped = format!(
        r#"{}<link name="panda_link7"><inertial><origin xyz="{} {} {}" rpy="0 0 0"/><mass value="{total}"/><inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/></inertial></link>{}</robot>"#,
        &arm7[..at],
        c[0],
        c[1],
        c[2],
        want[0],
        want[3],
        want[4],
        want[1],
        want[5],
        want[2],
        &arm7[end..]
    );
    let lp = d.path().join("lumped.urdf");
    std::fs::write(&lp, &lumped).unwrap();
    let lump = SerialArm::from_path(&lp).expect("the lumped arm loads");
    assert!(lump.welded.is_empty() && (lump.links[6].mass - total).abs() < 1e-12, "the lump is link 7 itself");
    let (qd, qdd) = ([0.4, -0.3, 0.5, 0.2, -0.6, 0.7, 1.1], [1.0, -2.0, 1.5, 3.0, -2.5, 2.0, 4.0]);
    let inverse = |arm: &SerialArm| {
        let mut cfg = sc.plant_config(arm);
        cfg.nominal_error = None;
        let mut pl = Plant::new(arm, cfg).unwrap();
        let mut t = [0.0; NJ];
        pl.true_inverse(&q, &qd, &qdd, &mut t);
        t
    };
    let (welded_t, lump_t) = (inverse(&a), inverse(&lump));
    for j in 0..NJ {
        assert!(
            (welded_t[j] - lump_t[j]).abs() < 1e-9 * (1.0 + lump_t[j].abs()),
            "joint {j}: {welded_t:?} vs {lump_t:?}"
        );
    }
}

#[test]
fn a_scenario_selects_the_panda_like_chain_with_robot_tip_link() {
    let d = tempdir();
    std::fs::write(d.path().join("panda_like.urdf"), panda_like()).unwrap();
    let ci = std::fs::read_to_string(root().join("scenarios/ci.toml")).unwrap();
    let write = |name: &str, robot: &str| {
        let p = d.path().join(name);
        std::fs::write(&p, ci.replace("urdf = \"../models/sarcos7.urdf\"", robot)).unwrap();
        p
    };
    let whole = write("whole.toml", "urdf = \"panda_like.urdf\"");
    let o = run(d.path(), &["generate", whole.to_str().unwrap(), "--out", "w.csv", "--rows", "300", "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("tip_link") && stderr(&o).contains("panda_grasptarget"), "{}", stderr(&o));
    let chain =
        write("chain.toml", "urdf = \"panda_like.urdf\"\ntip_link = \"panda_link8\"\nwelded_in_nominal = false");
    let o = run(d.path(), &["generate", chain.to_str().unwrap(), "--out", "c.csv", "--rows", "300", "-q"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = std::fs::read_to_string(d.path().join("c.csv")).unwrap().lines().count();
    assert_eq!(rows, 300);
}
