//! Training data from the simulated arm: seeded excitation episodes tracked by
//! PD + nominal rigid-body feedforward, simulated at the scenario's rate and
//! recorded (q, qd, qdd, torque) at the recording rate, the torque being
//! the command or the joint-torque sensor's reading (`[data] target`).
//!
//! Row k of an episode holds the state before control tick 10·k (at 1 kHz /
//! 100 Hz) as the sensors measure it (`data::sensors`), and the command. With
//! `acceleration = "exact"` and no noise, qdd is the acceleration MuJoCo
//! computed from that state for that command and the row is an exact sample
//! of the plant's inverse dynamics. Otherwise it is not: q and qd carry
//! sensor noise, a differentiated qdd lags the state by the low-pass filter's
//! group delay (~11 ms at 20 Hz), and with an actuator lag the command acts on
//! the joints only some 10 ms later — every shipped scenario records data so.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::data::motion::{figure8_path, Figure8, PathShape, Sampled};
use crate::data::sensors::{Measurement, NoiseSection, SensorsSection, Target};
use crate::data::{rng_for, stream, Dataset};
use crate::sim::arm::NJ;
use crate::sim::plant::{Plant, PlantError};
use serde::Deserialize;

use crate::data::excitation::{draw_episode, ExcitationSection, JointBounds, Reference};
use crate::sim::settings::{invalid, joints, positive, range, steps_per_period, whole_steps, Checked, PerJoint};

/// `[data]`: training data generation.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataSection {
    /// Rows to record.
    pub rows: usize,
    /// Recording rate, Hz (SARCOS: 100).
    pub record_rate_hz: f64,
    /// Controller rate, Hz.
    pub control_rate_hz: f64,
    /// Length of one episode, s.
    pub episode_s: f64,
    /// Proportional gains of the data-collection controller, N m/rad.
    pub kp: PerJoint,
    /// Derivative gains of the data-collection controller, N m s/rad.
    pub kd: PerJoint,
    pub excitation: ExcitationSection,
    pub noise: NoiseSection,
    pub sensors: SensorsSection,
    /// What the rows' torque columns hold: "command" (u) or "joint_torque"
    /// (the torque sensor's reading, `[actuator.torque_sensor]`).
    pub target: String,
}
impl Default for DataSection {
    fn default() -> Self {
        DataSection {
            rows: 12_000,
            record_rate_hz: 100.0,
            control_rate_hz: 1000.0,
            episode_s: 10.0,
            kp: PerJoint([400.0, 400.0, 200.0, 200.0, 40.0, 40.0, 40.0]),
            kd: PerJoint([30.0, 30.0, 15.0, 15.0, 1.5, 1.5, 1.5]),
            excitation: ExcitationSection::default(),
            noise: NoiseSection::default(),
            sensors: SensorsSection::default(),
            target: "command".into(),
        }
    }
}

impl DataSection {
    /// Range checks, keys under `data.`; `timestep` is the simulation step.
    pub fn check(&self, timestep: f64) -> Checked {
        let d = self;
        if d.rows < 10 || d.rows > 10_000_000 {
            return Err(invalid("data.rows", format!("expected 10 to 10000000 rows, got {}", d.rows)));
        }
        whole_steps("data.control_rate_hz", d.control_rate_hz, timestep)?;
        positive("data.record_rate_hz", d.record_rate_hz)?;
        let dec = d.control_rate_hz / d.record_rate_hz;
        if (dec - dec.round()).abs() > 1e-6 || dec.round() < 1.0 {
            return Err(invalid(
                "data.record_rate_hz",
                format!("must divide data.control_rate_hz = {} evenly, got ratio {dec}", d.control_rate_hz),
            ));
        }
        let e = &d.excitation;
        e.check()?;
        range("data.episode_s", d.episode_s, 0.1, 3600.0)?;
        if d.episode_s <= e.ramp_s {
            return Err(invalid(
                "data.episode_s",
                format!("must be longer than data.excitation.ramp_s = {}", e.ramp_s),
            ));
        }
        joints("data.kp", &d.kp, 0.0, 1e5)?;
        joints("data.kd", &d.kd, 0.0, 1e4)?;
        d.sensors.check(d.control_rate_hz)?;
        let n = &d.noise;
        range("data.noise.q", n.q, 0.0, 1.0)?;
        range("data.noise.qd", n.qd, 0.0, 10.0)?;
        range("data.noise.qdd", n.qdd, 0.0, 100.0)?;
        range("data.noise.tau", n.tau, 0.0, 100.0)?;
        range("data.noise.joint_torque", n.joint_torque, 0.0, 100.0)?;
        if Target::parse(&d.target).is_none() {
            return Err(invalid("data.target", format!("expected command or joint_torque, got '{}'", d.target)));
        }
        Ok(())
    }

    /// `target` parsed (checked by [`DataSection::check`]).
    pub fn target(&self) -> Target {
        Target::parse(&self.target).unwrap_or(Target::Command)
    }

    /// Control ticks per recorded row.
    pub fn decimation(&self) -> usize {
        (self.control_rate_hz / self.record_rate_hz).round() as usize
    }
}

/// A task-space figure-eight episode drawn across the workspace from the
/// seed and the `[data.excitation]` box (no evaluation reference enters: not
/// its centre, size, plane or period): its centre is the end
/// effector at a random posture of the excitation box, its plane orientation
/// uniform, width 0.08–0.30 m, height 0.05–0.20 m, period 2–6 s. None when the
/// draw leaves the workspace or the joint bounds (then a multi-sine episode runs).
fn workspace_figure8(
    ex: &ExcitationSection,
    rng: &mut ChaCha8Rng,
    plant: &mut Plant,
    bounds: &[JointBounds; NJ],
    dt: f64,
    episode_s: f64,
) -> Option<Sampled> {
    let arm = plant.arm().clone();
    let posture: [f64; NJ] = std::array::from_fn(|j| {
        let half = ex.amplitude.0[j] + ex.centre_jitter.0[j];
        let v = ex.centre.0[j] + if half > 0.0 { rng.random_range(-half..=half) } else { 0.0 };
        v.clamp(arm.joints[j].lower + 0.05, arm.joints[j].upper - 0.05)
    });
    let (mut p, mut jac) = ([0.0; 3], [0.0; 3 * NJ]);
    plant.fk_jacobian(&posture, &mut p, &mut jac).ok()?;
    let pi = std::f64::consts::PI;
    let period_s = rng.random_range(2.0..6.0);
    let f = Figure8 {
        shape: PathShape::Figure8,
        centre: p,
        width: rng.random_range(0.08..0.30),
        height: rng.random_range(0.05..0.20),
        plane_rpy: [rng.random_range(-pi..pi), rng.random_range(-pi / 2.0..pi / 2.0), rng.random_range(-pi..pi)],
        period_s,
        phase_duration_s: episode_s + period_s,
        ramp_s: ex.ramp_s,
        posture,
        ik_damping: 1e-3,
    };
    let s = figure8_path(&f, plant, dt, Some(episode_s)).ok()?;
    for (q, qd) in s.q.iter().zip(&s.qd) {
        for (j, jt) in arm.joints.iter().enumerate() {
            if q[j] < jt.lower + 0.02 || q[j] > jt.upper - 0.02 || qd[j].abs() > bounds[j].velocity {
                return None;
            }
        }
    }
    Some(s)
}

#[derive(Debug, thiserror::Error)]
#[error("episode {episode}: {source}")]
pub struct GenerateError {
    pub episode: u32,
    #[source]
    pub source: PlantError,
}

/// Options of one generation run.
#[derive(Clone, Debug)]
pub struct GenerateOptions {
    pub rows: usize,
    pub seed: u64,
}

/// Generates `opt.rows` rows. `progress(rows_done, rows_total)` is called after each episode.
pub fn generate(
    d: &DataSection,
    plant: &mut Plant,
    opt: &GenerateOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Dataset, GenerateError> {
    generate_recorded(d, plant, opt, progress).map(|g| g.ds)
}

/// Like [`generate`], also returning MuJoCo's exact acceleration of every
/// row (n × 7), to compare with the measured one.
pub fn generate_with_exact(
    d: &DataSection,
    plant: &mut Plant,
    opt: &GenerateOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(Dataset, Vec<f64>), GenerateError> {
    generate_recorded(d, plant, opt, progress).map(|g| (g.ds, g.exact))
}

/// What [`generate_recorded`] returns beside the rows.
pub struct Generated {
    pub ds: Dataset,
    /// MuJoCo's exact acceleration of every row (n × 7).
    pub exact: Vec<f64>,
    /// The desired state the excitation controller tracked at every row
    /// (n × 21: q, qd, qdd of the reference).
    pub desired: Vec<f64>,
    /// The command the excitation controller sent at every row, without
    /// the recorded torque's noise (n × 7).
    pub command: Vec<f64>,
}

/// Like [`generate`], also returning the exact accelerations and the desired states.
pub fn generate_recorded(
    d: &DataSection,
    plant: &mut Plant,
    opt: &GenerateOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Generated, GenerateError> {
    let ex = &d.excitation;
    let substeps = steps_per_period(d.control_rate_hz, plant.timestep());
    let decimation = d.decimation();
    let dt = 1.0 / d.control_rate_hz;
    let ticks_per_episode = (d.episode_s * d.control_rate_hz).round() as usize;
    let rows_per_episode = ticks_per_episode.div_ceil(decimation);
    let arm = plant.arm().clone();
    let vlim = arm.velocity_limit();
    let bounds: [JointBounds; NJ] = std::array::from_fn(|j| JointBounds {
        position: ex.amplitude.0[j],
        velocity: ex.velocity_fraction * vlim[j],
        acceleration: ex.acceleration_limit.0[j],
    });
    let kp = d.kp.0;
    let kd = d.kd.0;
    let mut rng = rng_for(opt.seed, stream::EXCITATION);
    let target = d.target();
    let mut meas = Measurement::new(&d.noise, &d.sensors, target, d.control_rate_hz, rng_for(opt.seed, stream::NOISE));

    let mut out = Dataset::with_capacity(opt.rows);
    let (mut qr, mut qdr, mut qddr) = ([0.0; NJ], [0.0; NJ], [0.0; NJ]);
    let mut ff = [0.0; NJ];
    let mut u = [0.0; NJ];
    let mut episode = 0u32;
    let mut f8_rng = rng_for(opt.seed, stream::FIGURE8);
    let mut exact = Vec::with_capacity(opt.rows * NJ);
    let mut desired = Vec::with_capacity(opt.rows * 3 * NJ);
    let mut command = Vec::with_capacity(opt.rows * NJ);
    while out.len() < opt.rows {
        let sines = draw_episode(&mut rng, ex, &bounds, d.episode_s);
        // with probability figure8_fraction, a task-space figure-eight drawn across the workspace replaces it
        let sampled = if ex.figure8_fraction > 0.0 && f8_rng.random::<f64>() < ex.figure8_fraction {
            workspace_figure8(ex, &mut f8_rng, plant, &bounds, dt, d.episode_s)
        } else {
            None
        };
        let at = |tick: usize, q: &mut [f64; NJ], qd: &mut [f64; NJ], qdd: &mut [f64; NJ]| match &sampled {
            Some(s) => {
                let k = tick.min(s.len() - 1);
                *q = s.q[k];
                *qd = s.qd[k];
                *qdd = s.qdd[k];
            }
            None => sines.sample(tick as f64 * dt, q, qd, qdd),
        };
        at(0, &mut qr, &mut qdr, &mut qddr);
        plant.reset(&qr, &qdr);
        meas.start(&qdr);
        let rows_here = rows_per_episode.min(opt.rows - out.len());
        for tick in 0..rows_here * decimation {
            at(tick, &mut qr, &mut qdr, &mut qddr);
            let q = plant.q();
            let qd = plant.qd();
            meas.tick(&qd);
            plant.rigid_body_inverse(&qr, &qdr, &qddr, &mut ff);
            for j in 0..NJ {
                u[j] = ff[j] + kp[j] * (qr[j] - q[j]) + kd[j] * (qdr[j] - qd[j]);
            }
            for s in 0..substeps {
                plant.step(&u).map_err(|source| GenerateError { episode, source })?;
                if s == 0 && tick % decimation == 0 {
                    let qdd = plant.qdd();
                    exact.extend_from_slice(&qdd);
                    desired.extend(qr.iter().chain(&qdr).chain(&qddr));
                    command.extend_from_slice(&u);
                    let tau = match target {
                        Target::Command => u,
                        Target::JointTorque => plant.joint_torque(),
                    };
                    let vals = meas.record(&q, &qd, &qdd, &tau);
                    out.push(&vals[0], &vals[1], &vals[2], &vals[3], episode);
                }
            }
        }
        meas.finish(&mut out);
        episode += 1;
        progress(out.len(), opt.rows);
    }
    Ok(Generated { ds: out, exact, desired, command })
}

/// The nominal rigid-body torque of every row of `ds` (n × 7, row-major).
pub fn rigid_body_rows(plant: &mut Plant, ds: &Dataset) -> Vec<f64> {
    let mut out = Vec::with_capacity(ds.targets.len());
    let mut tau = [0.0; NJ];
    for i in 0..ds.len() {
        let (q, qd, qdd) = ds.state(i);
        plant.rigid_body_inverse(&q, &qd, &qdd, &mut tau);
        out.extend_from_slice(&tau);
    }
    out
}

/// Torque nMSE (%) of the nominal rigid-body model on a dataset, per joint
/// (relative to the variance of the dataset's torques).
pub fn rigid_body_nmse(plant: &mut Plant, ds: &Dataset) -> [f64; NJ] {
    let pred = rigid_body_rows(plant, ds);
    let var = crate::data::metrics::variance_per_joint(&ds.targets);
    crate::data::metrics::nmse_percent(&pred, &ds.targets, &var)
}
