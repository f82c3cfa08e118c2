//! Training data from the simulated arm: seeded excitation episodes tracked by
//! PD + nominal rigid-body feedforward, simulated at the scenario's rate and
//! recorded (q, qd, qdd, commanded torque) at the recording rate.
//!
//! Row k of an episode holds the measured state before control tick 10·k (at
//! 1 kHz / 100 Hz), the acceleration MuJoCo computed from that state for the
//! command, and the command itself: an exact sample of the plant's inverse
//! dynamics (plus optional sensor noise).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::data::Dataset;
use crate::sim::plant::{Plant, PlantError};
use crate::sim::arm::NJ;
use crate::scenario::Scenario;
use crate::data::excitation::{draw_episode, JointBounds, Reference};

/// Independent random streams derived from the scenario seed.
pub mod stream {
    pub const EXCITATION: u64 = 1;
    pub const NOISE: u64 = 2;
    pub const FIGURE8: u64 = 3;
}

/// A figure-eight episode randomised around `base`, or None when the draw
/// leaves the workspace or the joint bounds (then a multi-sine episode runs).
fn random_figure8(
    base: &crate::control::reference::Figure8,
    rng: &mut ChaCha8Rng,
    plant: &mut Plant,
    arm: &crate::sim::arm::SerialArm,
    bounds: &[JointBounds; NJ],
    dt: f64,
    episode_s: f64,
) -> Option<crate::control::reference::Sampled> {
    let mut f = base.clone();
    f.width *= rng.random_range(0.5..1.5);
    f.height *= rng.random_range(0.5..1.5);
    f.period_s *= rng.random_range(0.5..1.5);
    for c in &mut f.centre {
        *c += rng.random_range(-0.06..0.06);
    }
    for a in &mut f.plane_rpy {
        *a += rng.random_range(-0.4..0.4);
    }
    f.phase_duration_s = episode_s + f.period_s;
    let s = crate::control::reference::figure8_path(&f, plant, dt, Some(episode_s)).ok()?;
    for (q, qd) in s.q.iter().zip(&s.qd) {
        for (j, jt) in arm.joints.iter().enumerate() {
            if q[j] < jt.lower + 0.02 || q[j] > jt.upper - 0.02 || qd[j].abs() > bounds[j].velocity {
                return None;
            }
        }
    }
    Some(s)
}

/// A seeded RNG for one purpose: the same seed and stream give the same numbers.
pub fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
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
    sc: &Scenario,
    plant: &mut Plant,
    opt: &GenerateOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Dataset, GenerateError> {
    let d = &sc.file.data;
    let ex = &d.excitation;
    let substeps = sc.substeps();
    let decimation = sc.decimation();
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
    let mut noise_rng = rng_for(opt.seed, stream::NOISE);
    let n = &d.noise;
    let noise = [n.q, n.qd, n.qdd, n.tau].map(|s| Normal::new(0.0, s).expect("std checked non-negative"));
    let noisy = [n.q, n.qd, n.qdd, n.tau].map(|s| s > 0.0);

    let mut out = Dataset::with_capacity(opt.rows);
    let (mut qr, mut qdr, mut qddr) = ([0.0; NJ], [0.0; NJ], [0.0; NJ]);
    let mut ff = [0.0; NJ];
    let mut u = [0.0; NJ];
    let mut episode = 0u32;
    let base_f8 = if ex.figure8_fraction > 0.0 {
        Some(
            crate::control::reference::Figure8::from_scenario(sc, plant)
                .map_err(|source| GenerateError { episode: 0, source })?,
        )
    } else {
        None
    };
    let mut f8_rng = rng_for(opt.seed, stream::FIGURE8);
    while out.len() < opt.rows {
        let sines = draw_episode(&mut rng, ex, &bounds, d.episode_s);
        // with probability figure8_fraction, a randomised task-space figure-eight replaces it
        let sampled = match &base_f8 {
            Some(b) if f8_rng.random::<f64>() < ex.figure8_fraction => {
                random_figure8(b, &mut f8_rng, plant, &arm, &bounds, dt, d.episode_s)
            }
            _ => None,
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
        let rows_here = rows_per_episode.min(opt.rows - out.len());
        for tick in 0..rows_here * decimation {
            at(tick, &mut qr, &mut qdr, &mut qddr);
            let q = plant.q();
            let qd = plant.qd();
            plant.rigid_body_inverse(&qr, &qdr, &qddr, &mut ff);
            for j in 0..NJ {
                u[j] = ff[j] + kp[j] * (qr[j] - q[j]) + kd[j] * (qdr[j] - qd[j]);
            }
            for s in 0..substeps {
                plant.step(&u).map_err(|source| GenerateError { episode, source })?;
                if s == 0 && tick % decimation == 0 {
                    let mut vals = [q, qd, plant.qdd(), u];
                    for (k, v) in vals.iter_mut().enumerate() {
                        if noisy[k] {
                            for x in v.iter_mut() {
                                *x += noise[k].sample(&mut noise_rng);
                            }
                        }
                    }
                    out.push(&vals[0], &vals[1], &vals[2], &vals[3], episode);
                }
            }
        }
        episode += 1;
        progress(out.len(), opt.rows);
    }
    Ok(out)
}
