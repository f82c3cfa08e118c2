//! `harness calibrate --fit`: a scenario's physical parameters fitted to a
//! robot's log (docs/logs.md) with the MuJoCo plant itself.
//!
//! From a log with the joint torque (like the real SARCOS sample): the
//! joint-torque sensor reads τ = ID(q, qd, qdd) + τ_f(qd) wherever a joint
//! moves (`[actuator.torque_sensor] site = "actuator_output"`), ID the true
//! arm's inverse dynamics (MuJoCo's `mj_inverse`) and τ_f the plant's
//! friction. ID is linear in each link's inertial parameters, so with link
//! i's mass and inertia scaled by s_i it is ID₀ + Σ (s_i/s⁰_i − 1)·C_i, C_i
//! = ID(link i doubled) − ID₀, each evaluated by MuJoCo on the logged
//! motion; the armature adds Δa_j·qdd_j, and the friction is
//! b_j qd + (F_c (1 − e) + F_s e)·σ(qd), e = exp(−(qd/v_s)²), σ the plant's
//! sign (stick-slip) or tanh(qd/ε) (smooth). For a fixed v_s every
//! parameter enters linearly: one least-squares problem over all joints'
//! equations (each joint's rows weighted by 1/std of its torque), v_s picked
//! per joint from a grid. Rows where a joint is near rest (|qd| below
//! [`REST_SPEED`]: a stuck joint's friction is whatever holds it) do not
//! enter that joint's equation.
//!
//! Uncertainty: the fit repeated on block-bootstrap resamples of the log
//! (its segments, or blocks of [`BLOCK_ROWS`] rows), each parameter's
//! spread over them. A parameter is fitted when its spread is under
//! [`MAX_SPREAD`] of its size (or of the group's scale) and its value is
//! physical; otherwise it is left at the scenario's value with the reason.

use nalgebra::{DMatrix, DVector};
use rand::Rng;

use crate::data::log::Log;
use crate::sim::arm::{SerialArm, NJ};
use crate::sim::config::PlantConfig;
use crate::sim::plant::Plant;

/// A joint slower than this (rad/s) in a row is at rest there: its row does not enter its equation.
pub const REST_SPEED: f64 = 0.02;
/// Time either side of a row in which a joint's velocity must keep its sign for the row to enter its equation, s.
pub const REVERSAL_S: f64 = 0.03;
/// Rows of a bootstrap block when the log has fewer than 8 segments.
pub const BLOCK_ROWS: usize = 100;
/// Largest bootstrap spread (std) of a fitted parameter, as a share of its size.
pub const MAX_SPREAD: f64 = 0.05;
/// The Stribeck velocities v_s tried per joint, rad/s.
pub const STRIBECK_GRID: [f64; 6] = [0.02, 0.05, 0.1, 0.15, 0.3, 0.6];

/// An eigenvalue of the scaled normal matrix under this share of the largest is a direction the log does not determine.
pub const NULL_RATIO: f64 = 1e-9;
/// The ridge towards the scenario's values, relative to each column's energy.
const RIDGE: f64 = 1e-10;

/// A v_s whose grid moves the weighted SSE by less than this share is not identified.
pub const VS_FLAT: f64 = 0.005;

/// The parameter groups `--params` names, in the overlay's order.
pub const GROUPS: [&str; 6] = [
    "robot.mass_scale",
    "robot.armature",
    "friction.viscous",
    "friction.coulomb",
    "friction.stribeck",
    "friction.stribeck_velocity",
];

/// What the log and the scenario allow, and the fit's settings.
pub struct FitOptions {
    /// The groups to fit (of [`GROUPS`]).
    pub groups: Vec<String>,
    /// The block-bootstrap resamples the spreads come from ([`resamples`]).
    pub resamples: Vec<Vec<usize>>,
}

/// One parameter: the scenario's value, the fit, and whether it was kept.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Param {
    pub group: String,
    pub joint: usize,
    pub scenario: f64,
    pub value: f64,
    pub spread: f64,
    pub fitted: bool,
    pub reason: String,
}

/// The fit of a log.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PlantFit {
    pub rows: usize,
    /// Rows per joint's equation (the joint moving).
    pub moving_rows: [usize; NJ],
    /// The log's joint torque against the plant's prediction, nMSE %, per
    /// joint: with the scenario's values and with the fitted ones.
    pub nmse_scenario: [f64; NJ],
    pub nmse_fitted: [f64; NJ],
    /// Condition number of the (column-scaled) least-squares problem.
    pub condition: f64,
    pub params: Vec<Param>,
    /// What the log cannot show, and why.
    pub notes: Vec<String>,
}

/// The columns of the linear problem on one log, for fixed v_s.
struct Problem {
    /// Per row: ID₀ (n × 7) and the link columns C_i (7 × n × 7).
    id0: Vec<[f64; NJ]>,
    links: Vec<Vec<[f64; NJ]>>,
    qd: Vec<[f64; NJ]>,
    qdd: Vec<[f64; NJ]>,
    tau: Vec<[f64; NJ]>,
    /// Per joint: 1 / std of its torque.
    weight: [f64; NJ],
    /// Friction's σ(qd): `Some(ε)` tanh(qd/ε), None sign(qd).
    smoothing: Option<f64>,
    /// Per row and joint: whether the row enters the joint's equation.
    used: Vec<[bool; NJ]>,
}

/// Index of a parameter: group g (of [`GROUPS`], stribeck_velocity excluded), joint j.
fn col(g: usize, j: usize) -> usize {
    g * NJ + j
}
const NLIN: usize = 5 * NJ;

impl Problem {
    fn sigma(&self, v: f64) -> f64 {
        match self.smoothing {
            Some(eps) => (v / eps).tanh(),
            None => v.signum(),
        }
    }

    /// The coefficients of joint j's equation at row r (the 5·7 linear parameters) and its target.
    fn equation(&self, r: usize, j: usize, vs: &[f64; NJ], coef: &mut [(usize, f64); NJ + 4]) -> f64 {
        for (i, c) in coef.iter_mut().take(NJ).enumerate() {
            *c = (col(0, i), self.links[i][r][j]);
        }
        let v = self.qd[r][j];
        let e = (-(v / vs[j]) * (v / vs[j])).exp();
        let s = self.sigma(v);
        coef[NJ] = (col(1, j), self.qdd[r][j]);
        coef[NJ + 1] = (col(2, j), v);
        coef[NJ + 2] = (col(3, j), s * (1.0 - e));
        coef[NJ + 3] = (col(4, j), s * e);
        self.tau[r][j] - self.id0[r][j]
    }

    fn moving(&self, r: usize, j: usize) -> bool {
        self.used[r][j]
    }

    /// Least squares over `rows` (a row may repeat: a resample): the linear
    /// parameters, `fixed` ones held at `x0`, and the weighted SSE.
    fn solve(&self, rows: &[usize], vs: &[f64; NJ], free: &[bool; NLIN], x0: &[f64; NLIN]) -> ([f64; NLIN], f64) {
        let mut ata = DMatrix::<f64>::zeros(NLIN, NLIN);
        let mut aty = DVector::<f64>::zeros(NLIN);
        let mut coef = [(0usize, 0.0f64); NJ + 4];
        for &r in rows {
            for j in 0..NJ {
                if !self.moving(r, j) {
                    continue;
                }
                let w = self.weight[j];
                let mut y = self.equation(r, j, vs, &mut coef) * w;
                for &(k, c) in &coef {
                    if !free[k] {
                        y -= c * w * x0[k];
                    }
                }
                for &(a, ca) in &coef {
                    if !free[a] {
                        continue;
                    }
                    aty[a] += ca * w * y;
                    for &(b, cb) in &coef {
                        if free[b] {
                            ata[(a, b)] += ca * cb * w * w;
                        }
                    }
                }
            }
        }
        // column scaling
        let d: Vec<f64> = (0..NLIN).map(|k| if free[k] { ata[(k, k)].max(1e-300).sqrt() } else { 1.0 }).collect();
        let mut m = DMatrix::<f64>::identity(NLIN, NLIN);
        let mut b = DVector::<f64>::zeros(NLIN);
        for a in (0..NLIN).filter(|&a| free[a]) {
            // a tiny ridge towards the scenario's value, for a direction the rows never excite
            b[a] = aty[a] / d[a] + RIDGE * d[a] * x0[a];
            for c in (0..NLIN).filter(|&c| free[c]) {
                m[(a, c)] = ata[(a, c)] / (d[a] * d[c]) + if a == c { RIDGE } else { 0.0 };
            }
        }
        let z = m.clone().cholesky().map(|ch| ch.solve(&b)).unwrap_or_else(|| DVector::zeros(NLIN));
        let mut x = *x0;
        for k in (0..NLIN).filter(|&k| free[k]) {
            x[k] = z[k] / d[k];
        }
        (x, self.sse(rows, vs, &x))
    }

    fn sse(&self, rows: &[usize], vs: &[f64; NJ], x: &[f64; NLIN]) -> f64 {
        let mut coef = [(0usize, 0.0f64); NJ + 4];
        let mut s = 0.0;
        for &r in rows {
            for j in (0..NJ).filter(|&j| self.moving(r, j)) {
                let y = self.equation(r, j, vs, &mut coef);
                let pred: f64 = coef.iter().map(|&(k, c)| c * x[k]).sum();
                s += ((y - pred) * self.weight[j]).powi(2);
            }
        }
        s
    }

    /// The condition number of the column-scaled normal matrix of the free
    /// parameters, and the sets of them the rows cannot tell apart: each
    /// direction whose eigenvalue is under [`NULL_RATIO`] of the largest,
    /// its members weighing over 0.3 in it.
    fn null_sets(&self, rows: &[usize], vs: &[f64; NJ], free: &[bool; NLIN]) -> (f64, Vec<Vec<usize>>) {
        let idx: Vec<usize> = (0..NLIN).filter(|&k| free[k]).collect();
        if idx.is_empty() {
            return (1.0, Vec::new());
        }
        let mut pos = [usize::MAX; NLIN];
        for (i, &k) in idx.iter().enumerate() {
            pos[k] = i;
        }
        let mut ata = DMatrix::<f64>::zeros(idx.len(), idx.len());
        let mut coef = [(0usize, 0.0f64); NJ + 4];
        for &r in rows {
            for j in (0..NJ).filter(|&j| self.moving(r, j)) {
                let _ = self.equation(r, j, vs, &mut coef);
                let w2 = self.weight[j] * self.weight[j];
                for &(a, ca) in coef.iter().filter(|(a, _)| pos[*a] != usize::MAX) {
                    for &(b, cb) in coef.iter().filter(|(b, _)| pos[*b] != usize::MAX) {
                        ata[(pos[a], pos[b])] += ca * cb * w2;
                    }
                }
            }
        }
        let d: Vec<f64> = (0..idx.len()).map(|k| ata[(k, k)].max(1e-300).sqrt()).collect();
        let m = DMatrix::from_fn(idx.len(), idx.len(), |a, b| ata[(a, b)] / (d[a] * d[b]));
        let eig = nalgebra::SymmetricEigen::new(m);
        let hi = eig.eigenvalues.iter().copied().fold(0.0f64, f64::max);
        let lo = eig.eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
        let mut sets = Vec::new();
        for (e, &lambda) in eig.eigenvalues.iter().enumerate() {
            if lambda < NULL_RATIO * hi {
                let v = eig.eigenvectors.column(e);
                let set: Vec<usize> = (0..idx.len()).filter(|&i| v[i].abs() > 0.3).map(|i| idx[i]).collect();
                if !set.is_empty() {
                    sets.push(set);
                }
            }
        }
        ((hi / lo.max(1e-300)).sqrt(), sets)
    }
}

/// The accelerations of a log: its `qdd` columns, or central differences of
/// its velocities within each segment (one-sided at a segment's ends).
pub fn accelerations(log: &Log) -> Vec<[f64; NJ]> {
    if let Some(a) = &log.qdd {
        return a.clone();
    }
    let n = log.len();
    (0..n)
        .map(|k| {
            let same = |i: usize| log.segment[i] == log.segment[k];
            let a = if k > 0 && same(k - 1) { k - 1 } else { k };
            let b = if k + 1 < n && same(k + 1) { k + 1 } else { k };
            let dt = log.t[b] - log.t[a];
            std::array::from_fn(|j| if dt > 0.0 { (log.qd[b][j] - log.qd[a][j]) / dt } else { 0.0 })
        })
        .collect()
}

/// The scenario's values of the linear parameters and of v_s.
fn scenario_values(cfg: &PlantConfig) -> ([f64; NLIN], [f64; NJ]) {
    let mut x = [0.0; NLIN];
    let f = cfg.nonlinearity.friction.as_ref();
    for j in 0..NJ {
        // the link scales and the armature are fitted as changes (s_j / s0_j - 1, Δa_j): 0
        x[col(2, j)] = f.map_or(0.0, |f| f.viscous[j]);
        x[col(3, j)] = f.map_or(0.0, |f| f.coulomb[j]);
        x[col(4, j)] = f.map_or(0.0, |f| f.stribeck[j]);
    }
    (x, f.map_or([0.15; NJ], |f| f.stribeck_velocity))
}

/// Fits the groups of `opt` to `log` on the plant `cfg` of `arm` describes.
pub fn fit(arm: &SerialArm, cfg: &PlantConfig, log: &Log, opt: &FitOptions) -> Result<PlantFit, String> {
    let mut notes = Vec::new();
    if cfg.nonlinearity.sensor_after_friction {
        notes.push("[actuator.torque_sensor] site = \"link\": the sensor reads after the friction, so the friction is not identifiable from the joint torque".to_string());
    }
    let pb = problem(arm, cfg, log)?;
    let n = log.len();
    let (x0, vs0) = scenario_values(cfg);
    let want = |g: &str| opt.groups.iter().any(|x| x == g);
    let friction_ok = !cfg.nonlinearity.sensor_after_friction;
    let mut free = [false; NLIN];
    for j in 0..NJ {
        for (g, name) in GROUPS.iter().take(5).enumerate() {
            free[col(g, j)] = want(name) && (g < 2 || friction_ok);
        }
    }
    let all: Vec<usize> = (0..n).collect();
    // what the log cannot tell apart: per set, the lowest parameter (a mass
    // scale before an armature before friction) stays at the scenario's value
    let mut tied: Vec<(usize, Vec<usize>)> = Vec::new();
    for _ in 0..NLIN {
        let sets = pb.null_sets(&all, &vs0, &free).1;
        let Some(set) = sets.into_iter().next() else { break };
        let k = *set.iter().min().expect("a member");
        free[k] = false;
        tied.push((k, set.into_iter().filter(|&o| o != k).collect()));
    }
    let fit_vs = want("friction.stribeck_velocity") && friction_ok;
    let (vs, vs_range) = if fit_vs { pb.pick_vs(&all, &free, &x0, &vs0) } else { (vs0, [0.0; NJ]) };
    let (x, _) = pb.solve(&all, &vs, &free, &x0);
    let condition = pb.null_sets(&all, &vs, &free).0;
    let spreads = pb.bootstrap(&opt.resamples, &vs, &free, &x0);
    let mut params = decide(cfg, &x, &x0, &free, &|k| spreads[k], (&vs, &vs0, fit_vs.then_some(&vs_range)));
    mark_ties(&mut params, &tied);
    // the nMSE with the values kept: a parameter left at the scenario's is the scenario's
    let mut kept = x0;
    for p in params.iter().filter(|p| p.fitted && p.group != "friction.stribeck_velocity") {
        let g = GROUPS.iter().position(|g| *g == p.group).expect("a group");
        kept[col(g, p.joint)] = x[col(g, p.joint)];
    }
    let vs_kept: [f64; NJ] = std::array::from_fn(|j| {
        params
            .iter()
            .find(|p| p.group == "friction.stribeck_velocity" && p.joint == j && p.fitted)
            .map_or(vs0[j], |p| p.value)
    });
    Ok(PlantFit {
        rows: n,
        moving_rows: std::array::from_fn(|j| (0..n).filter(|&r| pb.moving(r, j)).count()),
        nmse_scenario: pb.nmse(&x0, &vs0),
        nmse_fitted: pb.nmse(&kept, &vs_kept),
        condition,
        params,
        notes,
    })
}

/// The linear problem of `log` on the plant `cfg` of `arm` describes: MuJoCo's
/// inverse dynamics on the logged motion, as it is and with each link doubled.
fn problem(arm: &SerialArm, cfg: &PlantConfig, log: &Log) -> Result<Problem, String> {
    let tau = log
        .tau
        .clone()
        .ok_or("the log has no joint torque (tau1-tau7): nothing to fit the link and friction parameters to")?;
    let qdd = accelerations(log);
    let n = log.len();
    let inverse = |c: &PlantConfig| -> Result<Vec<[f64; NJ]>, String> {
        let mut p = Plant::new(arm, c.clone()).map_err(|e| e.to_string())?;
        Ok((0..n)
            .map(|r| {
                let mut t = [0.0; NJ];
                p.true_inverse(&log.q[r], &log.qd[r], &qdd[r], &mut t);
                t
            })
            .collect())
    };
    let id0 = inverse(cfg)?;
    let mut links = Vec::with_capacity(NJ);
    for i in 0..NJ {
        let mut c = cfg.clone();
        c.mass_scale[i] *= 2.0;
        let idi = inverse(&c)?;
        links.push((0..n).map(|r| std::array::from_fn(|j| idi[r][j] - id0[r][j])).collect());
    }
    let weight: [f64; NJ] = std::array::from_fn(|j| {
        let m = tau.iter().map(|t| t[j]).sum::<f64>() / n as f64;
        let var = tau.iter().map(|t| (t[j] - m).powi(2)).sum::<f64>() / n as f64;
        1.0 / var.sqrt().max(1e-9)
    });
    let smoothing =
        cfg.nonlinearity.friction.as_ref().and_then(|f| f.stick_velocity.is_none().then_some(f.smoothing_velocity));
    Ok(Problem { id0, links, qd: log.qd.clone(), qdd, tau, weight, smoothing, used: used_rows(log) })
}

impl Problem {
    /// v_s per joint from [`STRIBECK_GRID`] (and the scenario's), two passes of
    /// coordinate descent; per joint, how much the SSE moves over the grid in
    /// the last pass (relative).
    fn pick_vs(&self, all: &[usize], free: &[bool; NLIN], x0: &[f64; NLIN], vs0: &[f64; NJ]) -> ([f64; NJ], [f64; NJ]) {
        let (mut vs, mut range) = (*vs0, [0.0; NJ]);
        for _ in 0..2 {
            for j in 0..NJ {
                let (mut best, mut worst) = ((f64::INFINITY, vs[j]), 0.0f64);
                for &v in STRIBECK_GRID.iter().chain(std::iter::once(&vs0[j])) {
                    let mut t = vs;
                    t[j] = v;
                    let sse = self.solve(all, &t, free, x0).1;
                    worst = worst.max(sse);
                    if sse < best.0 {
                        best = (sse, v);
                    }
                }
                vs[j] = best.1;
                range[j] = (worst - best.0) / best.0.max(1e-300);
            }
        }
        (vs, range)
    }

    /// Each linear parameter's spread (std) over block-bootstrap resamples:
    /// the log's segments, or blocks of [`BLOCK_ROWS`] rows.
    fn bootstrap(&self, resamples: &[Vec<usize>], vs: &[f64; NJ], free: &[bool; NLIN], x0: &[f64; NLIN]) -> Vec<f64> {
        let draws: Vec<[f64; NLIN]> = resamples.iter().map(|rows| self.solve(rows, vs, free, x0).0).collect();
        (0..NLIN)
            .map(|k| {
                let m = draws.iter().map(|d| d[k]).sum::<f64>() / draws.len().max(1) as f64;
                (draws.iter().map(|d| (d[k] - m).powi(2)).sum::<f64>() / (draws.len().max(2) - 1) as f64).sqrt()
            })
            .collect()
    }

    /// The log's joint torque against the prediction with `x` and `vs`, nMSE %
    /// per joint over the rows its equation uses.
    fn nmse(&self, x: &[f64; NLIN], vs: &[f64; NJ]) -> [f64; NJ] {
        let mut coef = [(0usize, 0.0f64); NJ + 4];
        std::array::from_fn(|j| {
            let (mut se, mut cnt) = (0.0, 0usize);
            for r in (0..self.qd.len()).filter(|&r| self.moving(r, j)) {
                let y = self.equation(r, j, vs, &mut coef);
                let pred: f64 = coef.iter().map(|&(k, c)| c * x[k]).sum();
                se += ((y - pred) * self.weight[j]).powi(2);
                cnt += 1;
            }
            100.0 * se / cnt.max(1) as f64
        })
    }
}

/// Says, for each set the log cannot tell apart, which parameter stayed at
/// the scenario's value and which carry it.
fn mark_ties(params: &mut [Param], tied: &[(usize, Vec<usize>)]) {
    for (k, others) in tied {
        let name = |k: usize| format!("{} of joint {}", GROUPS[k / NJ], k % NJ + 1);
        let list = others.iter().map(|&o| name(o)).collect::<Vec<_>>().join(", ");
        params[*k].reason = format!("not separable from {list} in this log: kept at the scenario's value");
        for &o in others {
            if params[o].fitted {
                let note = format!("with {} at the scenario's value (not separable in this log)", name(*k));
                params[o].reason =
                    if params[o].reason.is_empty() { note } else { format!("{}; {note}", params[o].reason) };
            }
        }
    }
}

/// Per row and joint, whether the row enters the joint's equation: the
/// joint moves (|qd| ≥ [`REST_SPEED`]) and its velocity keeps its sign over
/// [`REVERSAL_S`] either side in the segment (at a reversal the friction
/// jumps, and a filtered acceleration smears the jump), at least one row.
fn used_rows(log: &Log) -> Vec<[bool; NJ]> {
    let n = log.len();
    let mut steps: Vec<f64> = log.t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let dt = steps.get(steps.len() / 2).copied().unwrap_or(0.01);
    let reach = ((REVERSAL_S / dt).round() as usize).max(1);
    (0..n)
        .map(|r| {
            std::array::from_fn(|j| {
                let v = log.qd[r][j];
                let lo = r.saturating_sub(reach);
                let hi = (r + reach).min(n - 1);
                v.abs() >= REST_SPEED
                    && (lo..=hi).all(|k| log.segment[k] != log.segment[r] || log.qd[k][j].signum() == v.signum())
            })
        })
        .collect()
}

/// The log's block-bootstrap resamples: per resample, its rows (a row may
/// repeat), blocks of the log's segments, or of [`BLOCK_ROWS`] rows when it
/// has fewer than 8, drawn with replacement.
pub fn resamples(log: &Log, count: usize, seed: u64) -> Vec<Vec<usize>> {
    let by_segment = segments(log) >= 8;
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    for r in 0..log.len() {
        if r == 0 || if by_segment { log.segment[r] != log.segment[r - 1] } else { r % BLOCK_ROWS == 0 } {
            blocks.push(Vec::new());
        }
        blocks.last_mut().expect("a block").push(r);
    }
    let mut rng = crate::data::rng_for(seed, crate::data::stream::PLANT_FIT);
    (0..count)
        .map(|_| (0..blocks.len()).flat_map(|_| blocks[rng.random_range(0..blocks.len())].iter().copied()).collect())
        .collect()
}

fn segments(log: &Log) -> usize {
    1 + log.segment.windows(2).filter(|w| w[0] != w[1]).count()
}

/// Each parameter's fit, scenario value, spread and whether it is kept.
fn decide(
    cfg: &PlantConfig,
    x: &[f64; NLIN],
    x0: &[f64; NLIN],
    free: &[bool; NLIN],
    spread: &dyn Fn(usize) -> f64,
    (vs, vs0, vs_range): (&[f64; NJ], &[f64; NJ], Option<&[f64; NJ]>),
) -> Vec<Param> {
    let mut out = Vec::new();
    for (g, name) in GROUPS.iter().take(5).enumerate() {
        for j in 0..NJ {
            let k = col(g, j);
            // mass scales and armature are fitted as changes: report the values
            let (scenario, value, sd) = match g {
                0 => (cfg.mass_scale[j], cfg.mass_scale[j] * (1.0 + x[k]), cfg.mass_scale[j] * spread(k)),
                1 => (cfg.armature[j], cfg.armature[j] + x[k], spread(k)),
                _ => (x0[k], x[k], spread(k)),
            };
            // the scale a spread is judged against: the value, at least the group's floor
            let floor = [0.1, 0.01, 0.01, 0.01, 0.01][g];
            let size = value.abs().max(floor);
            let (fitted, reason) = if !free[k] {
                (false, "not asked for (--params) or not identifiable from the joint torque".to_string())
            } else if !value.is_finite() || value < if g == 0 { 0.01 } else { 0.0 } || (g == 0 && value > 10.0) {
                (false, format!("fitted {value:.4}: not physical"))
            } else if sd > MAX_SPREAD * size {
                (
                    false,
                    format!("spread ±{sd:.3} over bootstrap resamples, over {:.0} % of {size:.3}", 100.0 * MAX_SPREAD),
                )
            } else {
                (true, String::new())
            };
            out.push(Param { group: name.to_string(), joint: j, scenario, value, spread: sd, fitted, reason });
        }
    }
    for j in 0..NJ {
        let (fitted, reason) = match vs_range {
            None => (false, "not asked for (--params) or not identifiable from the joint torque".to_string()),
            Some(r) if r[j] < VS_FLAT => {
                (false, format!("the fit changes by {:.2} % over the grid {STRIBECK_GRID:?} rad/s", 100.0 * r[j]))
            }
            Some(_) => (true, String::new()),
        };
        out.push(Param {
            group: "friction.stribeck_velocity".into(),
            joint: j,
            scenario: vs0[j],
            value: vs[j],
            spread: f64::NAN,
            fitted,
            reason,
        });
    }
    out
}
