//! Joint-space references: seeded excitation movements for training data.
//!
//! A [`SineSum`] is, per joint, q(t) = c + e(t)·Σ_k a_k sin(ω_k t + φ_k), where
//! e is a quintic ramp from 0 to 1 over the first `ramp` seconds (so every
//! episode starts at rest). q, qd and qdd are exact derivatives.
//! Two kinds are drawn: multi-sines (several random frequencies per joint) and
//! joint-space Lissajous figures (one frequency per joint, 1× or 2× a common
//! base frequency — figure-eight-like, never the scenario's evaluation reference).

use rand::Rng;

use serde::Deserialize;

use crate::sim::arm::{SerialArm, NJ};
use crate::sim::settings::{invalid, joints, range, Checked, PerJoint};

/// `[data.excitation]`: the seeded training movements.
#[derive(Clone, Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExcitationSection {
    /// Sines per joint in a multi-sine episode.
    pub sines: usize,
    /// Lowest sine frequency, Hz.
    pub freq_min_hz: f64,
    /// Highest sine frequency, Hz.
    pub freq_max_hz: f64,
    /// Per joint, a factor on every frequency drawn for that joint (1 = the
    /// band as given): joints that move faster or slower than the others.
    pub freq_scale: PerJoint,
    /// Centre of the movement per joint, rad.
    pub centre: PerJoint,
    /// Largest excursion from the centre per joint, rad.
    pub amplitude: PerJoint,
    /// Random spread of each episode's centre around `centre`, rad.
    pub centre_jitter: PerJoint,
    /// Peak velocity bound as a fraction of the URDF velocity limit.
    pub velocity_fraction: f64,
    /// Peak acceleration bound per joint, rad/s².
    pub acceleration_limit: PerJoint,
    /// Smooth start of each episode (quintic ramp), s.
    pub ramp_s: f64,
    /// Fraction of episodes that are joint-space Lissajous (figure-eight-like) movements.
    pub lissajous_fraction: f64,
    /// Fraction of episodes that are task-space figure-eights by IK, drawn
    /// across the workspace (see `data::generate`: centre at a random posture of
    /// the excitation box, plane uniform, width 0.08–0.30 m, height 0.05–0.20 m,
    /// period 2–6 s), never derived from an evaluation reference. Off (0) in
    /// the shipped scenarios.
    pub figure8_fraction: f64,
    /// Each multi-sine or Lissajous episode runs at a random speed factor in
    /// [speed_min, 1] (all its frequencies scaled), so slow movements near rest
    /// are in the data too.
    pub speed_min: f64,
}
impl Default for ExcitationSection {
    fn default() -> Self {
        ExcitationSection {
            sines: 4,
            freq_min_hz: 0.2,
            freq_max_hz: 1.5,
            freq_scale: PerJoint::all(1.0),
            centre: PerJoint([0.0, -0.4, 0.0, 1.4, 0.0, 0.0, 0.1]),
            amplitude: PerJoint([0.7, 0.45, 0.5, 0.6, 0.7, 0.5, 0.5]),
            centre_jitter: PerJoint([0.2, 0.1, 0.15, 0.2, 0.2, 0.1, 0.1]),
            velocity_fraction: 0.8,
            acceleration_limit: PerJoint([30.0, 25.0, 25.0, 40.0, 35.0, 25.0, 35.0]),
            ramp_s: 1.0,
            lissajous_fraction: 0.25,
            figure8_fraction: 0.0,
            speed_min: 1.0,
        }
    }
}

impl ExcitationSection {
    /// Range checks, keys under `data.excitation.`.
    pub fn check(&self) -> Checked {
        let e = self;
        range("data.excitation.ramp_s", e.ramp_s, 0.0, 60.0)?;
        if e.sines == 0 || e.sines > 32 {
            return Err(invalid("data.excitation.sines", format!("expected 1 to 32, got {}", e.sines)));
        }
        range("data.excitation.freq_min_hz", e.freq_min_hz, 1e-3, 20.0)?;
        range("data.excitation.freq_max_hz", e.freq_max_hz, e.freq_min_hz, 20.0)?;
        joints("data.excitation.freq_scale", &e.freq_scale, 0.01, 100.0)?;
        joints("data.excitation.centre", &e.centre, -100.0, 100.0)?;
        joints("data.excitation.amplitude", &e.amplitude, 0.0, 10.0)?;
        joints("data.excitation.centre_jitter", &e.centre_jitter, 0.0, 10.0)?;
        range("data.excitation.velocity_fraction", e.velocity_fraction, 1e-3, 1.0)?;
        joints("data.excitation.acceleration_limit", &e.acceleration_limit, 1e-3, 1e4)?;
        range("data.excitation.lissajous_fraction", e.lissajous_fraction, 0.0, 1.0)?;
        range("data.excitation.figure8_fraction", e.figure8_fraction, 0.0, 1.0)?;
        range("data.excitation.speed_min", e.speed_min, 0.01, 1.0)?;
        if e.lissajous_fraction + e.figure8_fraction > 1.0 + 1e-12 {
            return Err(invalid(
                "data.excitation.figure8_fraction",
                "lissajous_fraction + figure8_fraction must not exceed 1",
            ));
        }
        Ok(())
    }

    /// The movement stays inside the arm's joint limits.
    pub fn check_against(&self, arm: &SerialArm) -> Checked {
        let e = self;
        for (i, j) in arm.joints.iter().enumerate() {
            let lo = e.centre.0[i] - e.centre_jitter.0[i] - e.amplitude.0[i];
            let hi = e.centre.0[i] + e.centre_jitter.0[i] + e.amplitude.0[i];
            if lo < j.lower || hi > j.upper {
                return Err(invalid(
                    "data.excitation.amplitude",
                    format!(
                        "joint {} ({}): centre ± centre_jitter ± amplitude spans [{lo:.3}, {hi:.3}] rad, outside the joint limits [{}, {}] of {}",
                        i + 1,
                        j.name,
                        j.lower,
                        j.upper,
                        arm.source.display()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Something that gives desired q, qd, qdd at time t.
pub trait Reference {
    /// Length, s.
    fn duration(&self) -> f64;
    fn sample(&self, t: f64, q: &mut [f64; NJ], qd: &mut [f64; NJ], qdd: &mut [f64; NJ]);
}

/// One sine component: amplitude (rad), angular frequency (rad/s), phase (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sine {
    pub a: f64,
    pub w: f64,
    pub phi: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SineSum {
    pub centre: [f64; NJ],
    pub sines: [Vec<Sine>; NJ],
    pub ramp: f64,
    pub duration: f64,
}

/// Quintic smoothstep e(t) and its first two derivatives.
fn ramp(t: f64, len: f64) -> (f64, f64, f64) {
    if len <= 0.0 || t >= len {
        return (1.0, 0.0, 0.0);
    }
    let s = (t / len).max(0.0);
    let e = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
    let de = 30.0 * s * s * (1.0 - s) * (1.0 - s) / len;
    let dde = 60.0 * s * (1.0 - 3.0 * s + 2.0 * s * s) / (len * len);
    (e, de, dde)
}

/// Peaks of |e'| and |e''| of the quintic ramp, times len and len².
const RAMP_D1: f64 = 1.875;
const RAMP_D2: f64 = 5.773_502_691_896_258;

impl Reference for SineSum {
    fn duration(&self) -> f64 {
        self.duration
    }
    fn sample(&self, t: f64, q: &mut [f64; NJ], qd: &mut [f64; NJ], qdd: &mut [f64; NJ]) {
        let (e, de, dde) = ramp(t, self.ramp);
        for j in 0..NJ {
            let (mut s, mut ds, mut dds) = (0.0, 0.0, 0.0);
            for c in &self.sines[j] {
                let (sn, cs) = (c.w * t + c.phi).sin_cos();
                s += c.a * sn;
                ds += c.a * c.w * cs;
                dds -= c.a * c.w * c.w * sn;
            }
            q[j] = self.centre[j] + e * s;
            qd[j] = de * s + e * ds;
            qdd[j] = dde * s + 2.0 * de * ds + e * dds;
        }
    }
}

/// Bounds one joint's movement must respect.
#[derive(Clone, Copy, Debug)]
pub struct JointBounds {
    /// Largest excursion from the centre, rad.
    pub position: f64,
    /// Peak velocity, rad/s.
    pub velocity: f64,
    /// Peak acceleration, rad/s².
    pub acceleration: f64,
}

/// Scales the amplitudes so that the worst case (all sines in phase, ramp
/// included) stays inside the bounds.
fn fit_to_bounds(sines: &mut [Sine], b: &JointBounds, ramp_len: f64) {
    let sa: f64 = sines.iter().map(|c| c.a).sum();
    let saw: f64 = sines.iter().map(|c| c.a * c.w).sum();
    let saww: f64 = sines.iter().map(|c| c.a * c.w * c.w).sum();
    if sa <= 0.0 {
        return;
    }
    let (d1, d2) = if ramp_len > 0.0 { (RAMP_D1 / ramp_len, RAMP_D2 / (ramp_len * ramp_len)) } else { (0.0, 0.0) };
    let peak_v = sa * d1 + saw;
    let peak_a = sa * d2 + 2.0 * d1 * saw + saww;
    let k = (b.position / sa).min(b.velocity / peak_v).min(b.acceleration / peak_a);
    for c in sines {
        c.a *= k;
    }
}

/// Draws one excitation episode.
pub fn draw_episode<R: Rng>(rng: &mut R, ex: &ExcitationSection, bounds: &[JointBounds; NJ], duration: f64) -> SineSum {
    let lissajous = rng.random::<f64>() < ex.lissajous_fraction;
    let fmin = ex.freq_min_hz;
    let fmax = ex.freq_max_hz;
    let base_w = std::f64::consts::TAU * rng.random_range(fmin..=fmax.max(fmin)) / if lissajous { 2.0 } else { 1.0 };
    let speed = if ex.speed_min < 1.0 { rng.random_range(ex.speed_min..=1.0) } else { 1.0 };
    let mut centre = [0.0; NJ];
    let sines: [Vec<Sine>; NJ] = std::array::from_fn(|j| {
        let jit = ex.centre_jitter.0[j];
        centre[j] = ex.centre.0[j] + if jit > 0.0 { rng.random_range(-jit..=jit) } else { 0.0 };
        let mut v: Vec<Sine> = if lissajous {
            let mult = if rng.random::<bool>() { 1.0 } else { 2.0 };
            vec![Sine {
                a: rng.random_range(0.5..=1.0),
                w: base_w * mult,
                phi: rng.random_range(0.0..std::f64::consts::TAU),
            }]
        } else {
            (0..ex.sines)
                .map(|_| Sine {
                    a: rng.random_range(0.2..=1.0),
                    w: std::f64::consts::TAU * rng.random_range(fmin..=fmax.max(fmin)),
                    phi: rng.random_range(0.0..std::f64::consts::TAU),
                })
                .collect()
        };
        for s in &mut v {
            s.w *= speed * ex.freq_scale.0[j];
        }
        fit_to_bounds(&mut v, &bounds[j], ex.ramp_s);
        v
    });
    SineSum { centre, sines, ramp: ex.ramp_s, duration }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn freq_scale_speeds_up_one_joint_and_leaves_the_draws_alone() {
        use rand::SeedableRng;
        let ex = ExcitationSection { lissajous_fraction: 0.0, ..Default::default() };
        let bounds = [JointBounds { position: 10.0, velocity: 1e3, acceleration: 1e6 }; NJ];
        let mut scaled = ex.clone();
        scaled.freq_scale.0[2] = 2.0;
        let a = draw_episode(&mut rand_chacha::ChaCha8Rng::seed_from_u64(5), &ex, &bounds, 5.0);
        let b = draw_episode(&mut rand_chacha::ChaCha8Rng::seed_from_u64(5), &scaled, &bounds, 5.0);
        for j in 0..NJ {
            for (x, y) in a.sines[j].iter().zip(&b.sines[j]) {
                let k = if j == 2 { 2.0 } else { 1.0 };
                assert_eq!(y.w, k * x.w, "joint {j}");
                assert_eq!(y.phi, x.phi, "joint {j}");
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let r = SineSum {
            centre: [0.1; NJ],
            sines: std::array::from_fn(|j| {
                vec![Sine { a: 0.3, w: 2.0 + j as f64, phi: 0.4 }, Sine { a: 0.1, w: 7.0, phi: 1.0 }]
            }),
            ramp: 1.0,
            duration: 5.0,
        };
        let h = 1e-5;
        for &t in &[0.3, 0.9, 2.5] {
            let (mut q0, mut q1, mut qd, mut qdd, mut d0, mut d1, mut x) =
                ([0.0; NJ], [0.0; NJ], [0.0; NJ], [0.0; NJ], [0.0; NJ], [0.0; NJ], [0.0; NJ]);
            r.sample(t - h, &mut q0, &mut d0, &mut x);
            r.sample(t + h, &mut q1, &mut d1, &mut x);
            r.sample(t, &mut x, &mut qd, &mut qdd);
            for j in 0..NJ {
                assert!(((q1[j] - q0[j]) / (2.0 * h) - qd[j]).abs() < 1e-6);
                assert!(((d1[j] - d0[j]) / (2.0 * h) - qdd[j]).abs() < 1e-5);
            }
        }
        // starts at rest
        let (mut q, mut qd, mut qdd) = ([0.0; NJ], [0.0; NJ], [0.0; NJ]);
        r.sample(0.0, &mut q, &mut qd, &mut qdd);
        assert_eq!(q, [0.1; NJ]);
        assert!(qd.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn episodes_respect_bounds() {
        use rand::SeedableRng;
        let ex = ExcitationSection::default();
        let b = [JointBounds { position: 0.5, velocity: 2.0, acceleration: 20.0 }; NJ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let e = draw_episode(&mut rng, &ex, &b, 10.0);
            let (mut q, mut qd, mut qdd) = ([0.0; NJ], [0.0; NJ], [0.0; NJ]);
            let mut t = 0.0;
            while t < 10.0 {
                e.sample(t, &mut q, &mut qd, &mut qdd);
                for j in 0..NJ {
                    assert!((q[j] - e.centre[j]).abs() <= 0.5 + 1e-9);
                    assert!(qd[j].abs() <= 2.0 + 1e-9);
                    assert!(qdd[j].abs() <= 20.0 + 1e-9);
                }
                t += 0.01;
            }
        }
    }
}
