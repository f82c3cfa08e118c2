//! Joint-space references: seeded excitation movements for training data.
//!
//! A [`SineSum`] is, per joint, q(t) = c + e(t)·Σ_k a_k sin(ω_k t + φ_k), where
//! e is a quintic ramp from 0 to 1 over the first `ramp` seconds (so every
//! episode starts at rest). q, qd and qdd are exact derivatives.
//! Two kinds are drawn: multi-sines (several random frequencies per joint) and
//! joint-space Lissajous figures (one frequency per joint, 1× or 2× a common
//! base frequency — figure-eight-like, never the scenario's evaluation reference).

use rand::Rng;

use crate::sim::arm::NJ;
use crate::scenario::ExcitationSection;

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
            s.w *= speed;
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
