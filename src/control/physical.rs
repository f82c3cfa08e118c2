//! Physically consistent parameters for `rigid_body_identified` and
//! `rigid_body_friction`: a least-squares solution constrained to bodies
//! that can exist and friction that dissipates.
//!
//! A link's ten inertial parameters φ = (m, m c, I about the link's origin)
//! are realisable by a rigid body with non-negative density exactly when its
//! pseudo-inertia
//!
//! ```text
//! J = [ Σ   m c ]      Σ = ½ tr(I) 1₃ − I   (the second moment of the mass)
//!     [ m cᵀ  m ]
//! ```
//!
//! is positive semi-definite (Wensing, Kim & Slotine, RA-L 2017); that
//! implies positive mass, a positive-definite inertia and its triangle
//! inequalities. Inside the set J ≻ 0 every link is written in the
//! log-Cholesky coordinates of Rucker & Wensing (RA-L 2022),
//!
//! ```text
//! J = U Uᵀ,  U = e^α [ e^d1  s12  s13  t1 ]
//!                    [  0   e^d2  s23  t2 ]
//!                    [  0    0   e^d3  t3 ]
//!                    [  0    0    0    1  ]
//! ```
//!
//! ten unconstrained numbers, and every non-negative coefficient (armature,
//! viscous, Coulomb, Stribeck level) as e^s. So that the solution is a body
//! strictly inside the set, not one degenerated onto a plane (where the
//! unconstrained solution lies outside, the constrained optimum is on the
//! boundary), each link keeps a floor: J = J_floor + U Uᵀ with J_floor =
//! [`LINK_FLOOR`] × the description's pseudo-inertia (at least 1 % of the
//! described link's mass, distributed as described). The least-squares objective,
//! a quadratic θᵀHθ − 2rᵀθ in the physical parameters, is then minimised over
//! those coordinates by Levenberg–Marquardt, starting from the unconstrained
//! solution projected onto the set (eigenvalues of J and negative coefficients
//! clipped). Where the unconstrained solution is already physical it is
//! returned unchanged.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, SymmetricEigen};

/// Share of the description's pseudo-inertia every identified link keeps.
pub const LINK_FLOOR: f64 = 0.01;

/// The pseudo-inertia of one link's parameters (m, m c, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz).
pub fn pseudo_inertia(phi: &[f64]) -> Matrix4<f64> {
    let i = Matrix3::new(phi[4], phi[5], phi[6], phi[5], phi[7], phi[8], phi[6], phi[8], phi[9]);
    let sigma = Matrix3::identity() * (0.5 * i.trace()) - i;
    let mut j = Matrix4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
    for r in 0..3 {
        j[(r, 3)] = phi[1 + r];
        j[(3, r)] = phi[1 + r];
    }
    j[(3, 3)] = phi[0];
    j
}

/// The ten parameters of a pseudo-inertia (the inverse of [`pseudo_inertia`]).
pub fn from_pseudo_inertia(j: &Matrix4<f64>) -> [f64; 10] {
    let sigma = j.fixed_view::<3, 3>(0, 0).into_owned();
    let i = Matrix3::identity() * sigma.trace() - sigma;
    [j[(3, 3)], j[(0, 3)], j[(1, 3)], j[(2, 3)], i[(0, 0)], i[(0, 1)], i[(0, 2)], i[(1, 1)], i[(1, 2)], i[(2, 2)]]
}

/// The smallest eigenvalue of a link's pseudo-inertia over its largest
/// (negative: no rigid body has these parameters).
pub fn consistency(phi: &[f64]) -> f64 {
    let e = SymmetricEigen::new(pseudo_inertia(phi)).eigenvalues;
    let (lo, hi) = (e.min(), e.abs().max().max(1e-300));
    lo / hi
}

/// U of the log-Cholesky coordinates s = (α, d1, d2, d3, s12, s23, s13, t1, t2, t3).
fn upper(s: &[f64]) -> Matrix4<f64> {
    let e = s[0].exp();
    Matrix4::new(
        s[1].exp(),
        s[4],
        s[6],
        s[7],
        0.0,
        s[2].exp(),
        s[5],
        s[8],
        0.0,
        0.0,
        s[3].exp(),
        s[9],
        0.0,
        0.0,
        0.0,
        1.0,
    ) * e
}

/// The link parameters of log-Cholesky coordinates.
pub fn from_log_cholesky(s: &[f64]) -> [f64; 10] {
    let u = upper(s);
    from_pseudo_inertia(&(u * u.transpose()))
}

/// The log-Cholesky coordinates of a positive-definite pseudo-inertia.
pub fn to_log_cholesky(j: &Matrix4<f64>) -> Option<[f64; 10]> {
    // J = U Uᵀ with U upper triangular: the Cholesky factor of J with rows
    // and columns reversed, reversed back
    let p = Matrix4::from_fn(|r, c| if r + c == 3 { 1.0 } else { 0.0 });
    let l = (p * j * p).cholesky()?.l();
    let u = p * l * p;
    let e = u[(3, 3)];
    // also refuses NaN
    if e.is_nan() || e <= 0.0 {
        return None;
    }
    let v = u / e;
    Some([
        e.ln(),
        v[(0, 0)].ln(),
        v[(1, 1)].ln(),
        v[(2, 2)].ln(),
        v[(0, 1)],
        v[(1, 2)],
        v[(0, 2)],
        v[(0, 3)],
        v[(1, 3)],
        v[(2, 3)],
    ])
}

/// ∂φ/∂s of the log-Cholesky map at `s` (10 × 10, column k: ∂φ/∂s_k).
fn log_cholesky_jacobian(s: &[f64]) -> [[f64; 10]; 10] {
    let u = upper(s);
    let e = s[0].exp();
    let mut out = [[0.0; 10]; 10];
    for k in 0..10 {
        let mut du = Matrix4::zeros();
        match k {
            0 => du = u,
            1..=3 => du[(k - 1, k - 1)] = e * s[k].exp(),
            4 => du[(0, 1)] = e,
            5 => du[(1, 2)] = e,
            6 => du[(0, 2)] = e,
            _ => du[(k - 7, 3)] = e,
        }
        let dj = du * u.transpose() + u * du.transpose();
        let d = from_pseudo_inertia(&dj);
        for (r, v) in d.iter().enumerate() {
            out[r][k] = *v;
        }
    }
    out
}

/// How a free parameter is kept physical.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bound {
    /// Any value (an offset).
    Free,
    /// Non-negative (armature, viscous, Coulomb and Stribeck levels).
    NonNegative,
    /// The first of a link's ten inertial parameters: these ten stay a
    /// realisable body.
    Link,
}

/// What the constraint changed.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Projection {
    /// Links whose unconstrained parameters were not a realisable body (1-based).
    pub links_not_physical: Vec<usize>,
    /// Coefficients that came out negative unconstrained.
    pub negative_coefficients: usize,
    /// Levenberg–Marquardt iterations (0: the unconstrained solution was physical).
    pub iterations: usize,
}

/// Minimises θᵀHθ − 2rᵀθ over physical θ (see the module docs); `bounds[k]`
/// says how parameter k is kept physical (a `Link` starts ten parameters),
/// `floors` the ten parameters of each link's floor in the order of the
/// `Link` bounds, `unconstrained` the minimiser without constraints.
pub fn constrained_minimum(
    h: &DMatrix<f64>,
    r: &DVector<f64>,
    bounds: &[Bound],
    floors: &[[f64; 10]],
    unconstrained: &DVector<f64>,
) -> (DVector<f64>, Projection) {
    let n = bounds.len();
    let mut proj = Projection::default();
    let mut inside = true;
    let mut k = 0;
    while k < n {
        match bounds[k] {
            Bound::Link => {
                let phi = &unconstrained.as_slice()[k..k + 10];
                let l = proj_link_index(bounds, k);
                if consistency(phi) <= 0.0 {
                    proj.links_not_physical.push(l);
                }
                let above: Vec<f64> = phi.iter().zip(&floors[l - 1]).map(|(a, b)| a - b).collect();
                inside &= consistency(&above) > 1e-9;
                k += 10;
            }
            Bound::NonNegative => {
                if unconstrained[k] < 0.0 {
                    proj.negative_coefficients += 1;
                }
                k += 1;
            }
            Bound::Free => k += 1,
        }
    }
    if inside && proj.negative_coefficients == 0 {
        return (unconstrained.clone(), proj);
    }
    // coordinates s of the projected start
    let mut s = DVector::<f64>::zeros(n);
    let mut k = 0;
    while k < n {
        match bounds[k] {
            Bound::Link => {
                let fl = &floors[proj_link_index(bounds, k) - 1];
                let above: Vec<f64> = unconstrained.as_slice()[k..k + 10].iter().zip(fl).map(|(a, b)| a - b).collect();
                let j = pseudo_inertia(&above);
                let eig = SymmetricEigen::new(j);
                let floor = 1e-4 * eig.eigenvalues.abs().max().max(1e-9);
                let clipped = eig.eigenvalues.map(|v| v.max(floor));
                let jc = eig.eigenvectors * Matrix4::from_diagonal(&clipped) * eig.eigenvectors.transpose();
                let lc = to_log_cholesky(&(0.5 * (jc + jc.transpose()))).expect("a clipped pseudo-inertia is definite");
                s.as_mut_slice()[k..k + 10].copy_from_slice(&lc);
                k += 10;
            }
            Bound::NonNegative => {
                s[k] = unconstrained[k].max(1e-6).ln();
                k += 1;
            }
            Bound::Free => {
                s[k] = unconstrained[k];
                k += 1;
            }
        }
    }
    let objective = |t: &DVector<f64>| (t.transpose() * h * t)[(0, 0)] - 2.0 * t.dot(r);
    let scale = objective(unconstrained).abs().max(1e-300);
    let mut theta = physical_of(&s, bounds, floors);
    let mut f = objective(&theta);
    let mut mu = 1e-3;
    for it in 0..500 {
        proj.iterations = it + 1;
        let jac = jacobian(&s, bounds);
        let g = jac.transpose() * (h * &theta - r);
        let a = jac.transpose() * h * &jac;
        let diag: Vec<f64> = (0..n).map(|i| a[(i, i)].max(1e-12)).collect();
        let mut improved = false;
        for _ in 0..30 {
            let mut lhs = a.clone();
            for (i, d) in diag.iter().enumerate() {
                lhs[(i, i)] += mu * d;
            }
            let Some(ch) = lhs.cholesky() else {
                mu *= 4.0;
                continue;
            };
            let step = ch.solve(&(-&g));
            let s2 = &s + &step;
            let t2 = physical_of(&s2, bounds, floors);
            let f2 = objective(&t2);
            if f2.is_finite() && f2 < f {
                let gain = f - f2;
                (s, theta, f) = (s2, t2, f2);
                mu = (mu / 3.0).max(1e-12);
                improved = gain > 1e-12 * scale;
                break;
            }
            mu *= 4.0;
        }
        if !improved {
            break;
        }
    }
    (theta, proj)
}

/// 1-based link number of the `Link` bound starting at parameter `k`.
fn proj_link_index(bounds: &[Bound], k: usize) -> usize {
    bounds[..k].iter().filter(|b| **b == Bound::Link).count() + 1
}

/// The physical parameters of coordinates `s`.
fn physical_of(s: &DVector<f64>, bounds: &[Bound], floors: &[[f64; 10]]) -> DVector<f64> {
    let n = bounds.len();
    let mut t = DVector::<f64>::zeros(n);
    let mut k = 0;
    while k < n {
        match bounds[k] {
            Bound::Link => {
                let fl = &floors[proj_link_index(bounds, k) - 1];
                let lc = from_log_cholesky(&s.as_slice()[k..k + 10]);
                for c in 0..10 {
                    t[k + c] = fl[c] + lc[c];
                }
                k += 10;
            }
            Bound::NonNegative => {
                t[k] = s[k].exp();
                k += 1;
            }
            Bound::Free => {
                t[k] = s[k];
                k += 1;
            }
        }
    }
    t
}

/// ∂θ/∂s (block diagonal).
fn jacobian(s: &DVector<f64>, bounds: &[Bound]) -> DMatrix<f64> {
    let n = bounds.len();
    let mut jac = DMatrix::<f64>::zeros(n, n);
    let mut k = 0;
    while k < n {
        match bounds[k] {
            Bound::Link => {
                let b = log_cholesky_jacobian(&s.as_slice()[k..k + 10]);
                for (r, row) in b.iter().enumerate() {
                    for (c, v) in row.iter().enumerate() {
                        jac[(k + r, k + c)] = *v;
                    }
                }
                k += 10;
            }
            Bound::NonNegative => {
                jac[(k, k)] = s[k].exp();
                k += 1;
            }
            Bound::Free => {
                jac[(k, k)] = 1.0;
                k += 1;
            }
        }
    }
    jac
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_cholesky_round_trips_and_its_jacobian_is_the_derivative() {
        // a box of 2 kg, 0.1 x 0.2 x 0.3 m, its centre at (0.05, -0.02, 0.1)
        let (m, c) = (2.0, [0.05, -0.02, 0.1]);
        let (a, b, d) = (0.1f64, 0.2f64, 0.3f64);
        let ic = [m * (b * b + d * d) / 12.0, m * (a * a + d * d) / 12.0, m * (a * a + b * b) / 12.0];
        let cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
        let io = |r: usize, k: usize| (if r == k { ic[r] + m * cc } else { 0.0 }) - m * c[r] * c[k];
        let phi = [m, m * c[0], m * c[1], m * c[2], io(0, 0), io(0, 1), io(0, 2), io(1, 1), io(1, 2), io(2, 2)];
        assert!(consistency(&phi) > 0.0);
        let s = to_log_cholesky(&pseudo_inertia(&phi)).unwrap();
        let back = from_log_cholesky(&s);
        for k in 0..10 {
            assert!((back[k] - phi[k]).abs() < 1e-12, "parameter {k}: {} vs {}", back[k], phi[k]);
        }
        let jac = log_cholesky_jacobian(&s);
        for k in 0..10 {
            let h = 1e-6;
            let (mut sp, mut sm) = (s, s);
            sp[k] += h;
            sm[k] -= h;
            let (fp, fm) = (from_log_cholesky(&sp), from_log_cholesky(&sm));
            for r in 0..10 {
                let num = (fp[r] - fm[r]) / (2.0 * h);
                assert!(
                    (num - jac[r][k]).abs() < 1e-6 * (1.0 + num.abs()),
                    "d phi_{r} / d s_{k}: {num} vs {}",
                    jac[r][k]
                );
            }
        }
        // a body that cannot exist: an inertia that breaks the triangle inequality
        let mut bad = phi;
        bad[4] = 3.0 * (bad[7] + bad[9]);
        assert!(consistency(&bad) < 0.0);
    }

    #[test]
    fn the_constrained_minimum_keeps_coefficients_non_negative_and_is_exact_when_free() {
        // two parameters, the second bounded: the unconstrained minimum (1, -1) moves
        // to (0.5, 0) for H = [[2, 1], [1, 2]]: minimise over t1 with t2 = 0
        let h = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let un = DVector::from_row_slice(&[1.0, -1.0]);
        let r = &h * &un;
        let (t, p) = constrained_minimum(&h, &r, &[Bound::Free, Bound::NonNegative], &[], &un);
        assert_eq!(p.negative_coefficients, 1);
        assert!((t[0] - 0.5).abs() < 1e-3 && t[1] >= 0.0 && t[1] < 1e-3, "{t}");
        let ok = DVector::from_row_slice(&[1.0, 1.0]);
        let (t, p) = constrained_minimum(&h, &(&h * &ok), &[Bound::Free, Bound::NonNegative], &[], &ok);
        assert_eq!((t, p.iterations), (ok, 0));
    }
}
