//! The least-squares identification's columns and normal equations: the
//! parameter layout (inertial, armature, per-joint friction blocks) and the
//! per-joint Gram matrices of the training or validation rows (one pass).

use nalgebra::{DMatrix, DVector};

use crate::control::friction::block_features;
use crate::control::identified::{Kinematics, NPHI};
use crate::data::{Dataset, NJ};

/// Column layout: 70 inertial, 7 armature, then per joint a friction block
/// [qd, tanh, one Stribeck column per velocity, 1].
#[derive(Clone, Debug)]
pub struct Layout {
    pub vs: Vec<f64>,
    pub eps: f64,
}

impl Layout {
    pub fn block(&self) -> usize {
        3 + self.vs.len()
    }
    pub fn cols(&self) -> usize {
        NPHI + NJ + NJ * self.block()
    }
    pub fn friction_start(&self, j: usize) -> usize {
        NPHI + NJ + j * self.block()
    }
}

/// Per-joint normal equations of every column over some rows.
pub struct Gram {
    pub a: Vec<DMatrix<f64>>,
    pub b: Vec<DVector<f64>>,
    pub c: [f64; NJ],
    pub rows: usize,
    /// Σ_j a_j and Σ_j b_j: the normal equations of every joint together.
    pub a_all: DMatrix<f64>,
    pub b_all: DVector<f64>,
}

impl Gram {
    /// One pass over `rows` of `ds`.
    pub fn of(kin: &Kinematics, layout: &Layout, ds: &Dataset, rows: &[usize]) -> Gram {
        let n = layout.cols();
        let mut g = Gram {
            a: vec![DMatrix::zeros(n, n); NJ],
            b: vec![DVector::zeros(n); NJ],
            c: [0.0; NJ],
            rows: rows.len(),
            a_all: DMatrix::zeros(n, n),
            b_all: DVector::zeros(n),
        };
        let mut y = vec![0.0; NJ * NPHI];
        let mut fb = vec![0.0; layout.block()];
        let mut idx: Vec<usize> = Vec::with_capacity(n);
        let mut val: Vec<f64> = Vec::with_capacity(n);
        for &i in rows {
            let (q, qd, qdd) = ds.state(i);
            kin.regressor(&q, &qd, &qdd, &mut y);
            for j in 0..NJ {
                idx.clear();
                val.clear();
                for (c, &v) in y[j * NPHI..(j + 1) * NPHI].iter().enumerate() {
                    if v != 0.0 {
                        idx.push(c);
                        val.push(v);
                    }
                }
                idx.push(NPHI + j);
                val.push(qdd[j]);
                block_features(qd[j], layout.eps, &layout.vs, &mut fb);
                let s = layout.friction_start(j);
                for (k, &v) in fb.iter().enumerate() {
                    idx.push(s + k);
                    val.push(v);
                }
                let u = ds.target(i)[j];
                let (a, b) = (g.a[j].as_mut_slice(), &mut g.b[j]);
                // the upper triangle only (column-major: row + n col), mirrored
                // below: the lower one would receive the same products
                for (p, &ca) in idx.iter().enumerate() {
                    let vp = val[p];
                    b[ca] += vp * u;
                    for (&cb, &vr) in idx[p..].iter().zip(&val[p..]) {
                        a[ca.min(cb) + n * ca.max(cb)] += vp * vr;
                    }
                }
                g.c[j] += u * u;
            }
        }
        for a in &mut g.a {
            a.fill_lower_triangle_with_upper_triangle();
        }
        for j in 0..NJ {
            g.a_all += &g.a[j];
            g.b_all += &g.b[j];
        }
        g
    }

    /// Per-joint sum of squared errors of parameters θ.
    pub fn sse(&self, theta: &DVector<f64>) -> [f64; NJ] {
        std::array::from_fn(|j| {
            (self.c[j] - 2.0 * self.b[j].dot(theta) + (theta.transpose() * &self.a[j] * theta)[(0, 0)]).max(0.0)
        })
    }

    /// nMSE %, mean over joints, against the per-joint variance `var`.
    pub fn nmse(&self, theta: &DVector<f64>, var: &[f64; NJ]) -> f64 {
        let s = self.sse(theta);
        let n = self.rows.max(1) as f64;
        (0..NJ).map(|j| 100.0 * s[j] / (n * var[j].max(1e-300))).sum::<f64>() / NJ as f64
    }
}
