//! How the model-based baselines are identified, as a practitioner would:
//! least squares on the training episodes, every choice made on the
//! held-out validation episodes, the result physical, and never worse than
//! the description it started from.
//!
//! Both baselines fit one linear model, u_j = Y_j(q, qd, qdd) φ + a_j qdd_j +
//! τ_f,j(qd_j) ([`crate::control::identified`], [`crate::control::friction`]):
//! `rigid_body_friction` with φ and a held at the description's values (the
//! friction terms alone), `rigid_body_identified` with every parameter free.
//! Per baseline:
//!
//! 1. **Grid, on validation**: for each ridge λ (towards the description,
//!    relative to each column's energy; friction towards 0), friction form
//!    (viscous + Coulomb, ± Stribeck, ± offset) and Stribeck velocity of
//!    `[controller.identification]`, the parameters are fitted on the
//!    training rows and scored on the validation episodes (torque nMSE, mean
//!    over joints); the best is kept.
//! 2. **Physical**: each candidate is constrained to realisable links and
//!    non-negative armature and friction coefficients
//!    ([`crate::control::physical`]); the report says how far that moved the
//!    unconstrained solution (its training and validation nMSE).
//! 3. **Never worse than its start**: where the identified rigid body scores
//!    worse on the validation episodes than the description with its
//!    identified friction, `rigid_body_identified` is that description with
//!    that friction, and the report says so and why.
//!
//! The normal equations of every candidate come from one pass over the rows
//! (per-joint Gram matrices of all columns), so the grid costs solves, not passes.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::control::friction::{FrictionForm, FrictionTerms};
pub use crate::control::gram::{Gram, Layout};
use crate::control::identified::{link_parameters, IdentifiedModel, IdentifiedSource, Kinematics, NPHI, NPL};
use crate::control::physical::{constrained_minimum, Bound, Projection};
use crate::data::{Dataset, NJ};
use crate::sim::arm::SerialArm;
use crate::sim::settings::{invalid, range, Checked};

/// `[controller.identification]`: the grid the model-based baselines are picked from.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentificationSection {
    /// Ridge λ towards the description, relative to each column's energy [-].
    pub ridge: Vec<f64>,
    /// Friction forms: viscous_coulomb, viscous_coulomb_offset, stribeck, stribeck_offset.
    pub friction: Vec<FrictionForm>,
    /// Stribeck velocities v_s tried by the Stribeck forms [rad/s].
    pub stribeck_velocity: Vec<f64>,
    /// Constrain to realisable links and non-negative coefficients.
    pub physical: bool,
    /// `rigid_body_identified` falls back to the description with identified
    /// friction where that scores better on the validation episodes.
    pub fallback: bool,
}

impl Default for IdentificationSection {
    fn default() -> Self {
        IdentificationSection {
            ridge: vec![1e-5, 1e-4, 1e-3, 1e-2, 1e-1],
            friction: FrictionForm::ALL.to_vec(),
            stribeck_velocity: vec![0.05, 0.1, 0.2, 0.4],
            physical: true,
            fallback: true,
        }
    }
}

impl IdentificationSection {
    pub fn check(&self) -> Checked {
        let k = "controller.identification";
        if self.ridge.is_empty() || self.friction.is_empty() {
            return Err(invalid(&format!("{k}.ridge"), "expected at least one ridge and one friction form"));
        }
        for &r in &self.ridge {
            range(&format!("{k}.ridge"), r, 0.0, 1e3)?;
        }
        if self.friction.iter().any(|f| f.stribeck()) && self.stribeck_velocity.is_empty() {
            return Err(invalid(&format!("{k}.stribeck_velocity"), "a Stribeck form needs at least one velocity"));
        }
        for &v in &self.stribeck_velocity {
            range(&format!("{k}.stribeck_velocity"), v, 1e-4, 10.0)?;
        }
        Ok(())
    }
}

/// One candidate of the grid.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Candidate {
    pub ridge: f64,
    pub friction: FrictionForm,
    /// Stribeck velocity, rad/s (None unless the form has it).
    pub stribeck_velocity: Option<f64>,
}

/// A candidate and how it scored.
#[derive(Clone, Debug, Serialize)]
pub struct Scored {
    #[serde(flatten)]
    pub candidate: Candidate,
    /// Validation torque nMSE, % (mean over joints).
    pub validation_nmse: f64,
}

/// What the physical constraint did to the chosen candidate.
#[derive(Clone, Debug, Serialize)]
pub struct ConstraintEffect {
    #[serde(flatten)]
    pub projection: Projection,
    pub train_nmse_unconstrained: f64,
    pub train_nmse: f64,
    pub validation_nmse_unconstrained: f64,
    pub validation_nmse: f64,
}

/// How one baseline was identified (report.json `identified.<baseline>.selection`).
#[derive(Clone, Debug, Serialize)]
pub struct Selection {
    pub chosen: Candidate,
    pub train_nmse: f64,
    pub validation_nmse: f64,
    /// Every candidate, in grid order.
    pub grid: Vec<Scored>,
    /// Null when `physical` is off.
    pub constraint: Option<ConstraintEffect>,
    pub train_rows: usize,
    pub validation_rows: usize,
}

/// Errors of the identification.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error("identification needs at least {0} training rows, got {1}")]
    TooFewRows(usize, usize),
    #[error("identification needs validation rows to pick its settings on, got none")]
    NoValidation,
    #[error("identification: the normal equations are not positive definite (non-finite data, or no movement and no ridge?)")]
    NotDefinite,
    #[error("identification: a stored grid does not fit ({0}); `harness cache clear` removes the records")]
    Stored(String),
}

/// Which parameters a fit frees.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Freed {
    /// Friction only; the description's inertial parameters and armature held.
    Friction,
    /// Every parameter.
    All,
}

/// A solved candidate: the full parameter vector (layout columns) and, if
/// constrained, the unconstrained one and what the constraint did.
pub struct Solved {
    pub theta: DVector<f64>,
    pub unconstrained: DVector<f64>,
    pub projection: Option<Projection>,
}

/// Solves one candidate on the training Gram `g`, `prior` the description's
/// parameter vector (inertial, armature; friction 0).
pub fn solve(
    g: &Gram,
    layout: &Layout,
    prior: &DVector<f64>,
    cand: &Candidate,
    freed: Freed,
    physical: bool,
) -> Result<Solved, IdentifyError> {
    let n = layout.cols();
    let (a, b) = (&g.a_all, &g.b_all);
    let vs_index = cand.stribeck_velocity.and_then(|v| layout.vs.iter().position(|x| *x == v));
    let mut free: Vec<usize> = Vec::new();
    let mut bounds: Vec<Bound> = Vec::new();
    if freed == Freed::All {
        for c in 0..NPHI {
            free.push(c);
            bounds.push(if c % NPL == 0 { Bound::Link } else { Bound::Free });
        }
        for j in 0..NJ {
            free.push(NPHI + j);
            bounds.push(Bound::NonNegative);
        }
    }
    for j in 0..NJ {
        let s = layout.friction_start(j);
        free.extend([s, s + 1]);
        bounds.extend([Bound::NonNegative, Bound::NonNegative]);
        if let (true, Some(k)) = (cand.friction.stribeck(), vs_index) {
            free.push(s + 2 + k);
            bounds.push(Bound::NonNegative);
        }
        if cand.friction.offset() {
            free.push(s + 2 + layout.vs.len());
            bounds.push(Bound::Free);
        }
    }
    // fixed columns at the prior (the description, or 0 for friction)
    let mut fixed = prior.clone();
    for &c in &free {
        fixed[c] = 0.0;
    }
    let af = a.select_rows(&free).select_columns(&free);
    let bx = a * &fixed;
    let dmax = (0..n).map(|k| a[(k, k)]).fold(0.0, f64::max).max(1e-300);
    let m = free.len();
    let mut h = af;
    let mut r = DVector::from_fn(m, |k, _| b[free[k]] - bx[free[k]]);
    for k in 0..m {
        let d = a[(free[k], free[k])].max(1e-12 * dmax);
        h[(k, k)] += cand.ridge * d;
        r[k] += cand.ridge * d * prior[free[k]];
    }
    let s: Vec<f64> = (0..m).map(|k| 1.0 / h[(k, k)].sqrt().max(1e-300)).collect();
    let scaled = DMatrix::from_fn(m, m, |p, q| h[(p, q)] * s[p] * s[q]);
    let chol = scaled.cholesky().ok_or(IdentifyError::NotDefinite)?;
    let z = chol.solve(&DVector::from_fn(m, |k, _| r[k] * s[k]));
    let un = DVector::from_fn(m, |k, _| z[k] * s[k]);
    if un.iter().any(|v| !v.is_finite()) {
        return Err(IdentifyError::NotDefinite);
    }
    let full = |t: &DVector<f64>| {
        let mut th = fixed.clone();
        for (k, &c) in free.iter().enumerate() {
            th[c] = t[k];
        }
        th
    };
    let (t, projection) = if physical {
        let floors: Vec<[f64; 10]> = (0..NJ)
            .map(|i| std::array::from_fn(|c| crate::control::physical::LINK_FLOOR * prior[i * NPL + c]))
            .collect();
        let (t, p) = constrained_minimum(&h, &r, &bounds, &floors, &un);
        (t, Some(p))
    } else {
        (un.clone(), None)
    };
    Ok(Solved { theta: full(&t), unconstrained: full(&un), projection })
}

/// The grid of a section, in order: ridge outermost, then form, then Stribeck velocity.
pub fn grid(s: &IdentificationSection) -> Vec<Candidate> {
    let mut v = Vec::new();
    for &ridge in &s.ridge {
        for &friction in &s.friction {
            if friction.stribeck() {
                for &vs in &s.stribeck_velocity {
                    v.push(Candidate { ridge, friction, stribeck_velocity: Some(vs) });
                }
            } else {
                v.push(Candidate { ridge, friction, stribeck_velocity: None });
            }
        }
    }
    v
}

/// The description's parameter vector in `layout` (friction 0).
pub fn prior_of(nominal: &SerialArm, armature: &[f64; NJ], layout: &Layout) -> DVector<f64> {
    let mut p = DVector::zeros(layout.cols());
    p.as_mut_slice()[..NPHI].copy_from_slice(&link_parameters(nominal));
    p.as_mut_slice()[NPHI..NPHI + NJ].copy_from_slice(armature);
    p
}

/// The friction terms of a parameter vector for candidate `cand`.
pub fn friction_terms(theta: &DVector<f64>, layout: &Layout, cand: &Candidate) -> FrictionTerms {
    let vs = cand.stribeck_velocity.unwrap_or(layout.vs.first().copied().unwrap_or(0.1));
    let k = cand.stribeck_velocity.and_then(|v| layout.vs.iter().position(|x| *x == v));
    let mut f = FrictionTerms::none(cand.friction, layout.eps, vs);
    for j in 0..NJ {
        let s = layout.friction_start(j);
        f.viscous[j] = theta[s];
        f.coulomb[j] = theta[s + 1];
        if let Some(k) = k {
            f.stribeck[j] = theta[s + 2 + k];
        }
        f.offset[j] = theta[s + 2 + layout.vs.len()];
    }
    f
}

/// Where a grid's solutions can come from besides solving them: a store
/// keyed by the SHA-256 of every input of the grid's solves ([`grid_key`];
/// the run's identification records, `eval::loop_cache`).
pub trait GridStore {
    /// The solutions under `key`, else `solve`'s.
    fn solutions(
        &self,
        key: &[u8; 32],
        solve: &mut dyn FnMut() -> Result<Vec<Solved>, IdentifyError>,
    ) -> Result<Vec<Solved>, IdentifyError>;
}

/// Solves every grid anew.
pub struct NoStore;

impl GridStore for NoStore {
    fn solutions(
        &self,
        _: &[u8; 32],
        solve: &mut dyn FnMut() -> Result<Vec<Solved>, IdentifyError>,
    ) -> Result<Vec<Solved>, IdentifyError> {
        solve()
    }
}

/// SHA-256 of what [`solve`] reads for each candidate of a grid: the
/// training Gram's summed normal equations bit for bit, the layout, the
/// prior, the candidates, what is freed and whether θ is kept physical.
pub fn grid_key(
    g: &Gram,
    layout: &Layout,
    prior: &DVector<f64>,
    cands: &[Candidate],
    freed: Freed,
    physical: bool,
) -> [u8; 32] {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for v in [g.a_all.as_slice(), g.b_all.as_slice(), prior.as_slice()] {
        h.update((v.len() as u64).to_le_bytes());
        v.iter().for_each(|x| h.update(x.to_bits().to_le_bytes()));
    }
    let text = format!("{layout:?} {cands:?} {freed:?} {physical}");
    h.update((text.len() as u64).to_le_bytes());
    h.update(text.as_bytes());
    h.finalize().into()
}

/// Picks a baseline's candidate on the validation Gram (see the module docs),
/// the grid's solutions from `store` where it has them.
#[allow(clippy::too_many_arguments)]
pub fn select(
    train: &Gram,
    val: &Gram,
    var: &[f64; NJ],
    layout: &Layout,
    prior: &DVector<f64>,
    section: &IdentificationSection,
    freed: Freed,
    store: &dyn GridStore,
) -> Result<(Solved, Selection), IdentifyError> {
    if val.rows == 0 {
        return Err(IdentifyError::NoValidation);
    }
    let cands = grid(section);
    let key = grid_key(train, layout, prior, &cands, freed, section.physical);
    let solved = store.solutions(&key, &mut || {
        cands.iter().map(|c| solve(train, layout, prior, c, freed, section.physical)).collect()
    })?;
    if solved.len() != cands.len() {
        return Err(IdentifyError::Stored(format!("{} solutions for a grid of {}", solved.len(), cands.len())));
    }
    if let Some(s) = solved.iter().find(|s| s.theta.len() != layout.cols() || s.unconstrained.len() != layout.cols()) {
        return Err(IdentifyError::Stored(format!(
            "{} parameters where the layout has {}",
            s.theta.len(),
            layout.cols()
        )));
    }
    let mut best: Option<(Solved, Candidate, f64)> = None;
    let mut scored = Vec::new();
    for (cand, s) in cands.into_iter().zip(solved) {
        let v = val.nmse(&s.theta, var);
        scored.push(Scored { candidate: cand, validation_nmse: v });
        if best.as_ref().is_none_or(|b| v < b.2) {
            best = Some((s, cand, v));
        }
    }
    let (s, chosen, v) = best.expect("a non-empty grid");
    let constraint = s.projection.clone().map(|p| ConstraintEffect {
        projection: p,
        train_nmse_unconstrained: train.nmse(&s.unconstrained, var),
        train_nmse: train.nmse(&s.theta, var),
        validation_nmse_unconstrained: val.nmse(&s.unconstrained, var),
        validation_nmse: v,
    });
    let sel = Selection {
        chosen,
        train_nmse: train.nmse(&s.theta, var),
        validation_nmse: v,
        grid: scored,
        constraint,
        train_rows: train.rows,
        validation_rows: val.rows,
    };
    Ok((s, sel))
}

/// Why `rigid_body_identified` is what it is (report.json `identified.fallback`).
#[derive(Clone, Debug, Serialize)]
pub struct Fallback {
    /// Whether the description with identified friction replaced the least-squares fit.
    pub used: bool,
    /// Validation nMSE % of the least-squares fit and of the description with friction.
    pub least_squares_validation_nmse: f64,
    pub description_with_friction_validation_nmse: f64,
    pub reason: String,
}

/// Both model-based baselines of a seed, identified.
pub struct Identified {
    pub friction: crate::control::baselines::FrictionCompensation,
    pub identified: crate::control::identified::IdentifiedModel,
    pub friction_selection: Selection,
    pub identified_selection: Selection,
    pub fallback: Fallback,
}

/// Identifies `rigid_body_friction` and `rigid_body_identified` on the
/// training rows `train` of `ds`, picking their settings on `val` (see the
/// module docs); `nominal` and `armature` are the description, `eps` the
/// Coulomb term's smoothing.
#[allow(clippy::too_many_arguments)]
pub fn identify_baselines(
    nominal: &SerialArm,
    armature: &[f64; NJ],
    gravity: [f64; 3],
    ds: &Dataset,
    train: &[usize],
    val: &[usize],
    eps: f64,
    section: &IdentificationSection,
) -> Result<Identified, IdentifyError> {
    identify_baselines_with(nominal, armature, gravity, ds, train, val, eps, section, &NoStore)
}

/// [`identify_baselines`], each grid's solutions from `store` where it has them.
#[allow(clippy::too_many_arguments)]
pub fn identify_baselines_with(
    nominal: &SerialArm,
    armature: &[f64; NJ],
    gravity: [f64; 3],
    ds: &Dataset,
    train: &[usize],
    val: &[usize],
    eps: f64,
    section: &IdentificationSection,
    store: &dyn GridStore,
) -> Result<Identified, IdentifyError> {
    let min_rows = (NPHI + NJ * 8).div_ceil(NJ);
    if train.len() < min_rows {
        return Err(IdentifyError::TooFewRows(min_rows, train.len()));
    }
    let kin = Kinematics::new(nominal, gravity);
    let layout = Layout { vs: section.stribeck_velocity.clone(), eps };
    let gt = Gram::of(&kin, &layout, ds, train);
    let gv = Gram::of(&kin, &layout, ds, val);
    let truth: Vec<f64> = train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let var = crate::data::metrics::variance_per_joint(&truth);
    let prior = prior_of(nominal, armature, &layout);
    let (fs, fsel) = select(&gt, &gv, &var, &layout, &prior, section, Freed::Friction, store)?;
    let (is, isel) = select(&gt, &gv, &var, &layout, &prior, section, Freed::All, store)?;
    let fterms = friction_terms(&fs.theta, &layout, &fsel.chosen);
    let friction = crate::control::baselines::FrictionCompensation { terms: fterms, rows: train.len() };
    let worse = isel.validation_nmse > fsel.validation_nmse;
    let used = section.fallback && worse;
    let reason = match (worse, section.fallback) {
        (false, _) => format!(
            "least squares scores {:.3} % on the validation episodes, the description with identified friction {:.3} %: kept",
            isel.validation_nmse, fsel.validation_nmse
        ),
        (true, true) => format!(
            "least squares scores {:.3} % on the validation episodes, worse than the description with identified friction ({:.3} %): the description is kept",
            isel.validation_nmse, fsel.validation_nmse
        ),
        (true, false) => format!(
            "least squares scores {:.3} % on the validation episodes, worse than the description with identified friction ({:.3} %), kept because fallback = false",
            isel.validation_nmse, fsel.validation_nmse
        ),
    };
    let identified = if used {
        IdentifiedModel::of_solution(
            nominal,
            gravity,
            IdentifiedSource::DescriptionWithFriction,
            &fs.theta,
            &layout,
            &fsel.chosen,
            train.len(),
            fsel.train_nmse,
        )
    } else {
        IdentifiedModel::of_solution(
            nominal,
            gravity,
            IdentifiedSource::LeastSquares,
            &is.theta,
            &layout,
            &isel.chosen,
            train.len(),
            isel.train_nmse,
        )
    };
    let fallback = Fallback {
        used,
        least_squares_validation_nmse: isel.validation_nmse,
        description_with_friction_validation_nmse: fsel.validation_nmse,
        reason,
    };
    Ok(Identified { friction, identified, friction_selection: fsel, identified_selection: isel, fallback })
}

impl IdentifiedModel {
    /// The model of a solved parameter vector in `layout`.
    #[allow(clippy::too_many_arguments)]
    pub fn of_solution(
        nominal: &SerialArm,
        gravity: [f64; 3],
        source: IdentifiedSource,
        theta: &nalgebra::DVector<f64>,
        layout: &Layout,
        cand: &Candidate,
        rows: usize,
        train_nmse: f64,
    ) -> IdentifiedModel {
        let t = theta.as_slice();
        Self::from_parts(
            nominal,
            gravity,
            source,
            &t[..NPHI],
            std::array::from_fn(|j| t[NPHI + j]),
            friction_terms(theta, layout, cand),
            rows,
            train_nmse,
        )
    }
}
