//! The simulated arm on real MuJoCo: physics sanity, the nonlinearities, the
//! three inverse-dynamics references, divergence.

use harness::data::excitation::{Reference, Sine, SineSum};
use harness::sim::arm::NJ;
use harness::sim::effects::Nonlinearity;
use harness::sim::plant::PlantError;

use crate::common::*;

#[test]
fn mujoco_is_2_2_2() {
    harness::sim::mujoco::init().expect("MuJoCo 2.2.2 (apt-get install -y libmujoco-dev)");
    assert_eq!(harness::sim::mujoco::version(), 222);
    assert_eq!(harness::sim::mujoco::version_string(), "2.2.2");
}

fn within_limits(p: &harness::sim::plant::Plant, q: &[f64; NJ]) -> bool {
    p.arm().joints.iter().zip(q).all(|(j, &v)| v > j.lower + 0.01 && v < j.upper - 0.01)
}

/// Peak-to-peak variation of total energy over a free swing, relative to the
/// peak kinetic energy.
fn free_swing_energy_drift(
    p: &mut harness::sim::plant::Plant,
    q0: [f64; NJ],
    qd0: [f64; NJ],
    steps: usize,
) -> (f64, f64) {
    p.reset(&q0, &qd0);
    let e0: f64 = p.energy().iter().sum();
    let (mut emin, mut emax) = (e0, e0);
    let mut kinetic_max: f64 = 0.0;
    for _ in 0..steps {
        p.step(&[0.0; NJ]).unwrap();
        let e = p.energy();
        kinetic_max = kinetic_max.max(e[1]);
        emin = emin.min(e[0] + e[1]);
        emax = emax.max(e[0] + e[1]);
    }
    ((emax - emin) / kinetic_max, kinetic_max)
}

#[test]
fn free_swing_without_friction_conserves_energy() {
    // Under gravity the free arm swings through its elbow limit (the elbow
    // hangs straight at its lower limit), so this swing runs without limits.
    // Semi-implicit Euler does not conserve energy exactly: the error must be
    // small at 1 ms and shrink (first order) with the step.
    // (On the light arm, where the bound was measured; the calibrated arm's
    // heavier hand and armature swing with 4.1 % at 1 ms, and converge alike.)
    let start = [0.9, -0.4, 0.3, 1.2, 0.4, 0.5, 0.3];
    let mut p = light_plant_cfg(Nonlinearity::none(), G, false);
    let (drift, kmax) = free_swing_energy_drift(&mut p, start, [0.0; NJ], 3000);
    assert!(kmax > 1.0, "the arm must actually swing (peak kinetic energy {kmax} J)");
    assert!(drift < 0.03, "total energy varied by {:.3}% of the peak kinetic energy", 100.0 * drift);
    let sc = light_scenario();
    let a = light_arm();
    let mut cfg = sc.plant_config(&a);
    cfg.nonlinearity = Nonlinearity::none();
    cfg.joint_limits = false;
    cfg.timestep = 0.00025;
    let mut fine = harness::sim::plant::Plant::new(&a, cfg).unwrap();
    let (drift_fine, _) = free_swing_energy_drift(&mut fine, start, [0.0; NJ], 12_000);
    assert!(drift_fine < drift / 3.0, "energy error {drift_fine} at 0.25 ms vs {drift} at 1 ms: not converging");
    // without gravity, spinning from an initial velocity, limits on and never reached
    let mut p = light_plant_cfg(Nonlinearity::none(), [0.0; 3], true);
    let (drift, kmax) = free_swing_energy_drift(&mut p, Q0, [0.2, 0.1, -0.1, 0.2, 0.3, -0.2, 0.2], 2000);
    assert!(kmax > 0.01, "{kmax}");
    assert!(drift < 0.01, "kinetic energy varied by {:.3}%", 100.0 * drift);
}

#[test]
fn with_friction_the_arm_comes_to_rest() {
    let sc = scenario();
    let a = arm();
    let mut nl = Nonlinearity::from_settings(&sc.file.friction, &sc.file.actuator, &a);
    // no actuator effects: zero command applies zero torque anyway
    nl.deadzone = None;
    let mut p = plant_with(nl, G);
    p.reset(&[0.9, -0.4, 0.3, 1.2, 0.4, 0.5, 0.3], &[0.0; NJ]);
    let mut peak: f64 = 0.0;
    for _ in 0..15_000 {
        p.step(&[0.0; NJ]).unwrap();
        peak = peak.max(p.qd().iter().fold(0.0, |m, v| m.max(v.abs())));
    }
    assert!(peak > 0.5, "the arm must first swing (peak {peak} rad/s)");
    let end = p.qd().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(end < 1e-2, "after 15 s the arm still moves at {end} rad/s");
    let e = p.energy();
    assert!(e[1] < 1e-5, "kinetic energy {} J", e[1]);
}

#[test]
fn command_inside_the_deadzone_moves_nothing() {
    let sc = scenario();
    let a = arm();
    let mut nl = Nonlinearity::from_settings(&sc.file.friction, &sc.file.actuator, &a);
    nl.friction = None;
    let d = nl.deadzone.expect("deadzone on by default");
    let mut p = plant_with(nl.clone(), [0.0; 3]);
    p.reset(&Q0, &[0.0; NJ]);
    let inside: [f64; NJ] = std::array::from_fn(|j| if j % 2 == 0 { 0.95 * d[j] } else { -0.95 * d[j] });
    for _ in 0..1000 {
        p.step(&inside).unwrap();
        assert_eq!(p.applied_torque(), [0.0; NJ]);
    }
    assert_eq!(p.q(), Q0, "a command inside the deadzone moved the arm");
    assert_eq!(p.qd(), [0.0; NJ]);
    // just outside it, every joint moves
    p.reset(&Q0, &[0.0; NJ]);
    let outside: [f64; NJ] = std::array::from_fn(|j| 1.05 * d[j]);
    for _ in 0..200 {
        p.step(&outside).unwrap();
    }
    for j in 0..NJ {
        assert!((p.q()[j] - Q0[j]).abs() > 1e-6, "joint {} did not move outside the deadzone", j + 1);
    }
}

#[test]
fn saturation_is_respected() {
    let sc = scenario();
    let a = arm();
    let nl = Nonlinearity::from_settings(&sc.file.friction, &sc.file.actuator, &a);
    let limit = nl.saturation.expect("saturation on by default");
    assert_eq!(limit, a.effort(), "default limit is the URDF effort");
    let mut p = plant_with(nl.clone(), G);
    let mut big = plant_with(nl, G);
    p.reset(&Q0, &[0.0; NJ]);
    big.reset(&Q0, &[0.0; NJ]);
    let sign = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0];
    for k in 0..300 {
        let u: [f64; NJ] = std::array::from_fn(|j| sign[j] * 10.0 * limit[j]);
        let u2: [f64; NJ] = std::array::from_fn(|j| sign[j] * 1000.0 * limit[j]);
        p.step(&u).unwrap();
        big.step(&u2).unwrap();
        for j in 0..NJ {
            assert!(p.applied_torque()[j].abs() <= limit[j], "step {k} joint {j}: {}", p.applied_torque()[j]);
        }
        assert_eq!(p.q(), big.q(), "a larger command beyond saturation changed the motion");
        if !within_limits(&p, &p.q()) {
            break;
        }
    }
}

#[test]
fn nominal_inverse_dynamics_reproduces_the_applied_torque() {
    let mut p = plant_with(Nonlinearity::none(), G);
    p.reset(&Q0, &[0.5, -0.3, 0.2, -0.4, 1.0, -0.5, 0.7]);
    let mut tau = [0.0; NJ];
    for k in 0..50 {
        let u: [f64; NJ] = std::array::from_fn(|j| 5.0 * ((k * 7 + j) as f64 * 0.37).sin());
        let (q, qd) = (p.q(), p.qd());
        p.step(&u).unwrap();
        p.rigid_body_inverse(&q, &qd, &p.qdd(), &mut tau);
        for j in 0..NJ {
            assert!((tau[j] - u[j]).abs() < 1e-8 * (1.0 + u[j].abs()), "step {k} joint {j}: {} vs {}", tau[j], u[j]);
        }
    }
}

#[test]
fn nominal_parameter_error_changes_the_rigid_body_torque() {
    let sc = scenario();
    let a = arm();
    let mut cfg = sc.plant_config(&a);
    cfg.nominal_mass_scale = [1.2; NJ];
    let mut wrong = harness::sim::plant::Plant::new(&a, cfg).unwrap();
    let mut exact = plant();
    let (mut t1, mut t2) = ([0.0; NJ], [0.0; NJ]);
    let qd = [0.3; NJ];
    let qdd = [2.0; NJ];
    exact.rigid_body_inverse(&Q0, &qd, &qdd, &mut t1);
    wrong.rigid_body_inverse(&Q0, &qd, &qdd, &mut t2);
    // joint 1 carries the whole arm: 20 % more mass is clearly more torque
    assert!((t2[0] - t1[0]).abs() > 0.1 * t1[0].abs(), "{t1:?} vs {t2:?}");
}

#[test]
fn oracle_recovers_the_commands_of_a_recorded_run() {
    let mut p = static_plant();
    p.reset(&Q0, &[0.0; NJ]);
    let mut u_or = [0.0; NJ];
    for k in 0..500 {
        // commands well outside deadzone and saturation
        let u: [f64; NJ] = std::array::from_fn(|j| {
            let d = p.nonlinearity().deadzone.unwrap()[j];
            let g = [20.0, -25.0, 8.0, 10.0, 1.0, 1.0, 1.0][j];
            g + (2.0 * d + 1.0) * ((k as f64) * 0.01 + j as f64).sin().signum()
        });
        let (q, qd) = (p.q(), p.qd());
        p.step(&u).unwrap();
        let qdd = p.qdd();
        let sat = harness::control::oracle::inverse(&mut p, &q, &qd, &qdd, &mut u_or);
        assert_eq!(sat, [false; NJ]);
        for j in 0..NJ {
            assert!(
                (u_or[j] - u[j]).abs() < 1e-7 * (1.0 + u[j].abs()),
                "step {k} joint {j}: oracle {} vs applied {}",
                u_or[j],
                u[j]
            );
        }
    }
}

/// A smooth test movement around Q0.
fn movement() -> SineSum {
    SineSum {
        centre: Q0,
        sines: std::array::from_fn(|j| {
            vec![Sine { a: 0.3, w: 3.0 + 0.5 * j as f64, phi: 0.2 * j as f64 }, Sine { a: 0.1, w: 7.0, phi: 1.0 }]
        }),
        ramp: 0.5,
        duration: 3.0,
    }
}

/// Open-loop tracking of `movement()` as MuJoCo's semi-implicit Euler step
/// realises it (qd += dt·qdd, then q += dt·qd): max joint error when the
/// command is the oracle's (or the rigid-body model's) for the desired state.
fn open_loop_error(p: &mut harness::sim::plant::Plant, oracle: bool) -> f64 {
    let r = movement();
    let (mut q, mut qd, mut qdd) = ([0.0; NJ], [0.0; NJ], [0.0; NJ]);
    r.sample(0.0, &mut q, &mut qd, &mut qdd);
    p.reset(&q, &qd);
    let mut u = [0.0; NJ];
    let mut worst: f64 = 0.0;
    let dt = p.timestep();
    let n = (r.duration() / dt).round() as usize;
    let (mut x, mut dx, mut xx) = ([0.0; NJ], [0.0; NJ], [0.0; NJ]);
    for k in 0..n {
        r.sample(k as f64 * dt, &mut x, &mut dx, &mut qdd);
        if oracle {
            harness::control::oracle::inverse(p, &q, &qd, &qdd, &mut u);
        } else {
            p.rigid_body_inverse(&q, &qd, &qdd, &mut u);
        }
        if p.step(&u).is_err() {
            return f64::INFINITY;
        }
        for j in 0..NJ {
            qd[j] += dt * qdd[j];
            q[j] += dt * qd[j];
        }
        let e = p.q().iter().zip(&q).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        worst = worst.max(e);
    }
    // the discrete desired path stays close to the continuous reference
    r.sample(n as f64 * dt, &mut x, &mut dx, &mut xx);
    let gap = x.iter().zip(&q).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(gap < 0.05, "discretised reference drifted {gap} rad");
    worst
}

#[test]
fn driving_the_plant_with_oracle_commands_reproduces_a_trajectory() {
    let mut p = static_plant();
    let oracle = open_loop_error(&mut p, true);
    let rigid = open_loop_error(&mut p, false);
    assert!(oracle < 1e-6, "open-loop oracle tracking error {oracle} rad over 3 s");
    assert!(rigid > 1e-2, "rigid-body open loop {rigid} rad should be far worse than the oracle {oracle} rad");
}

#[test]
fn end_effector_pose_and_jacobian() {
    let mut p = plant();
    p.reset(&[0.0; NJ], &[0.0; NJ]);
    let (pos, rot) = p.ee_pose();
    // hanging straight down: shoulder → elbow 0.30, → wrist 0.32, → tool 0.12
    assert!((pos[0]).abs() < 1e-12 && pos[1].abs() < 1e-12, "{pos:?}");
    assert!((pos[2] + 0.74).abs() < 1e-12, "{pos:?}");
    assert!((rot[0] - 1.0).abs() < 1e-12 && (rot[4] - 1.0).abs() < 1e-12);
    // Jacobian against finite differences at a generic pose
    let q = [0.4, -0.5, 0.3, 1.2, -0.4, 0.3, 0.2];
    p.reset(&q, &[0.0; NJ]);
    let (mut jp, mut jr) = ([0.0; 3 * NJ], [0.0; 3 * NJ]);
    p.ee_jacobian(&mut jp, &mut jr).unwrap();
    let h = 1e-6;
    for j in 0..NJ {
        let mut a = q;
        let mut b = q;
        a[j] -= h;
        b[j] += h;
        p.reset(&a, &[0.0; NJ]);
        let (pa, _) = p.ee_pose();
        p.reset(&b, &[0.0; NJ]);
        let (pb, _) = p.ee_pose();
        for r in 0..3 {
            let fd = (pb[r] - pa[r]) / (2.0 * h);
            assert!((fd - jp[r * NJ + j]).abs() < 1e-6, "d x{r}/d q{j}: {fd} vs {}", jp[r * NJ + j]);
        }
    }
}

#[test]
fn a_diverging_simulation_is_an_error_naming_step_and_time() {
    // a PD law far too stiff for the 1 ms step: explicit integration blows up
    let mut p = plant_with(Nonlinearity::none(), G);
    let mut q0 = Q0;
    q0[3] += 0.01;
    p.reset(&q0, &[0.0; NJ]);
    let mut err = None;
    for _ in 0..10_000 {
        let q = p.q();
        let u: [f64; NJ] = std::array::from_fn(|j| -1e6 * (q[j] - Q0[j]));
        if let Err(e) = p.step(&u) {
            err = Some(e);
            break;
        }
    }
    let e = err.expect("the unstable loop must be reported as diverged");
    let msg = e.to_string();
    assert!(matches!(e, PlantError::Diverged { step, .. } if step > 0 && step < 10_000), "{msg}");
    assert!(msg.contains("diverged at step") && msg.contains("t = "), "{msg}");
}

#[test]
fn a_non_finite_command_is_rejected_before_stepping() {
    let mut p = plant();
    p.reset(&Q0, &[0.0; NJ]);
    for _ in 0..10 {
        p.step(&[0.0; NJ]).unwrap();
    }
    let before = p.q();
    let mut u = [0.0; NJ];
    u[3] = f64::INFINITY;
    let e = p.step(&u).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("joint 4") && msg.contains("step 10") && msg.contains("t = 0.010"), "{msg}");
    assert_eq!(p.q(), before);
}
