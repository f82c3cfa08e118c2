//! Hyperparameters of every model, with the paper's values as defaults where
//! it gives them. Settable from a scenario (`[models.<kind>]`) and the CLI.

use serde::{Deserialize, Serialize};

use super::id::ModelKind;
pub use super::id::ModelParams;
pub use super::kernel_shape::KernelShape;
use super::FitError;
use crate::data::NIN;

/// How the kernel metrics D = L·Lᵀ start.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum WidthInit {
    /// D = I (the paper).
    Identity,
    /// D = I / s² (L = I / s) with s² the mean squared distance of a mode's points
    /// to their nearest centre (an extension: kernels start as wide as the clusters).
    Spread,
}

/// Functional Tucker / PARAFAC (per-joint or shared-basis).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TensorParams {
    /// Rank R of every mode, or "auto" (the default when neither `rank` nor
    /// `ranks` is given): ranks and, unless `core_l2` is set, the core penalty are
    /// picked on the validation rows from [`TensorParams::candidates`].
    #[serde(deserialize_with = "rank_or_auto")]
    pub rank: Option<usize>,
    /// Ranks per mode [positions, velocities, accelerations] (Tucker only; overrides `rank`).
    pub ranks: Option<[usize; 3]>,
    /// Adam step size.
    pub learning_rate: f64,
    /// Rows per mini-batch.
    pub batch_size: usize,
    /// Upper bound on training epochs.
    pub max_epochs: usize,
    /// Stop after this many epochs without a better validation error.
    pub patience: usize,
    /// Step-size drops: when the validation error has not improved for `patience`
    /// epochs, training continues from the best parameters with the Adam step
    /// halved, at most this many times, before it stops (0 = plain early
    /// stopping, the paper; default 2).
    pub lr_drops: usize,
    /// Members of an ensemble: models fitted with different seeds (k-means starts,
    /// core initialisation, batch order), predictions averaged (1 = one model, the paper).
    pub ensemble: usize,
    /// With `auto` ranks: average the `blend` best candidates of the search
    /// (by validation nMSE) instead of keeping the best alone. They are fitted
    /// anyway, so this costs no fit time, only prediction time (one model per
    /// member). With `ensemble` K the members are the K seeds of the best
    /// candidate and the next blend − 1 candidates, all weighted alike
    /// (1 = the best candidate alone). A fitted model stores the number of
    /// candidates it averaged.
    pub blend: usize,
    /// Std of the Gaussian initialisation of the core (paper: 0.05).
    pub core_init_std: f64,
    /// Lloyd iterations of each k-means clustering.
    pub kmeans_iterations: usize,
    /// Start of the kernel metrics (paper: identity).
    pub width_init: WidthInit,
    /// What each kernel sees: "mode" (all 7 inputs of its mode, the paper) or
    /// "joint" (one joint's input) or "mixed" (half of each; see [`KernelShape`]).
    pub kernels: KernelShape,
    /// Per mode [positions, velocities, accelerations]: add the affine functions
    /// [1, x_m] to that mode's basis (Tucker only; an extension: with the
    /// accelerations affine, Φ = M(q, qd)·qdd + h(q, qd) like rigid-body dynamics).
    /// A mode with affine terms may have rank 0 (no kernels).
    /// Default: all off; `tucker_affine`: [false, false, true].
    pub linear_terms: Option<[bool; 3]>,
    /// L2 penalty on the core per sample (0 = none, the paper).
    /// Default with fixed ranks: 0 (the paper), `tucker_affine` 1e-3; with
    /// `auto` ranks: picked with them.
    pub core_l2: Option<f64>,
    /// Worker threads (0 = all cores).
    pub threads: usize,
}

impl Default for TensorParams {
    fn default() -> Self {
        TensorParams {
            rank: None,
            ranks: None,
            learning_rate: 3e-3,
            batch_size: 64,
            max_epochs: 300,
            patience: 25,
            lr_drops: 2,
            ensemble: 1,
            blend: 1,
            core_init_std: 0.05,
            kmeans_iterations: 50,
            width_init: WidthInit::Identity,
            kernels: KernelShape::Mode,
            linear_terms: None,
            core_l2: None,
            threads: 0,
        }
    }
}

/// Linear regression with bias (least squares).
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LinearParams {
    /// Ridge penalty on the standardised weights (0 = ordinary least squares).
    pub ridge: f64,
}

/// RBF network y = Σ w_i exp(−β_i |x − c_i|²) + b on the 21 standardised inputs.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RbfParams {
    /// Number of centres (paper: 1000), used when `centres_grid` is empty.
    pub centres: usize,
    /// Numbers of centres tried: each network is fitted on every training
    /// row (k-means centres, then centres, widths and weights by Adam) and
    /// scored on the validation episodes (mean nMSE over the joints); the
    /// best is kept. Default 250, 500, 1000; `harness sarcos` and `harness
    /// fit` without a scenario fit the paper's 1000 alone.
    pub centres_grid: Vec<usize>,
    pub learning_rate: f64,
    pub batch_size: usize,
    pub max_epochs: usize,
    pub patience: usize,
    pub kmeans_iterations: usize,
    pub threads: usize,
}

impl Default for RbfParams {
    fn default() -> Self {
        RbfParams {
            centres: 1000,
            centres_grid: vec![250, 500, 1000],
            learning_rate: 2e-3,
            batch_size: 64,
            max_epochs: 300,
            patience: 25,
            kmeans_iterations: 30,
            threads: 0,
        }
    }
}

impl RbfParams {
    /// The paper's RBF network: 1000 centres, no search.
    pub fn paper() -> RbfParams {
        RbfParams { centres_grid: Vec::new(), ..RbfParams::default() }
    }
}

/// ε-SVR with a Gaussian kernel (libsvm), one per joint, on standardised inputs and targets.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SvrParams {
    /// Penalty C (paper: 600), used when `c_grid` is empty.
    pub c: f64,
    /// Tube width ε in standardised target units (paper: 0.1), used when `epsilon_grid` is empty.
    pub epsilon: f64,
    /// Kernel exp(−γ|x − x'|²); default 1/21 (scikit-learn's 'scale' on
    /// standardised inputs), used when `gamma_grid` is empty.
    pub gamma: Option<f64>,
    /// The values of C, ε and γ searched: every combination is fitted on
    /// `search_rows` training rows and scored on the validation episodes
    /// (mean nMSE over the joints); the best one is the model, fitted on
    /// those same rows (the values chosen are the ones for that many rows).
    /// An empty grid keeps that parameter at its fixed value, fitted on
    /// every training row.
    /// Default: C 1, 10, 100, 1000; ε 0.02, 0.1; γ 1/16, ¼, 1, 4 × 1/21.
    /// `harness sarcos` fits the paper's C = 600, ε = 0.1, γ = 1/21.
    pub c_grid: Vec<f64>,
    pub epsilon_grid: Vec<f64>,
    pub gamma_grid: Vec<f64>,
    /// Training rows (a seeded random subset) each candidate is fitted on.
    pub search_rows: usize,
    /// The rows the SVRs are fitted on: None every training row, Some(k)
    /// the seeded random k of them (what a search leaves in the model file:
    /// the rows its C, ε and γ were chosen on).
    pub fit_rows: Option<usize>,
    /// libsvm stopping tolerance.
    pub tolerance: f64,
    /// libsvm kernel cache, MB per joint.
    pub cache_mb: f64,
    pub threads: usize,
}

impl Default for SvrParams {
    fn default() -> Self {
        let g = 1.0 / NIN as f64;
        SvrParams {
            c: 600.0,
            epsilon: 0.1,
            gamma: None,
            c_grid: vec![1.0, 10.0, 100.0, 1000.0],
            epsilon_grid: vec![0.02, 0.1],
            gamma_grid: vec![g / 16.0, 0.25 * g, g, 4.0 * g],
            search_rows: 2000,
            fit_rows: None,
            tolerance: 1e-3,
            cache_mb: 200.0,
            threads: 0,
        }
    }
}

impl SvrParams {
    /// The paper's SVR: C = 600, ε = 0.1, γ = 1/21, no search.
    pub fn paper() -> SvrParams {
        SvrParams { c_grid: Vec::new(), epsilon_grid: Vec::new(), gamma_grid: Vec::new(), ..SvrParams::default() }
    }
    /// Whether C, ε or γ is chosen on the validation episodes.
    pub fn searches(&self) -> bool {
        self.c_grid.len() + self.epsilon_grid.len() + self.gamma_grid.len() > 0
    }
}

/// GP regression with an ARD squared-exponential kernel, one per joint:
/// exact, or on `inducing` k-means centres of the training rows.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GpParams {
    /// Training rows (seeded random subset) on which the marginal likelihood is
    /// maximised; its gradient costs O(rows³) per iteration.
    pub hyper_rows: usize,
    /// iRprop⁻ iterations of the hyperparameter search on a quarter of
    /// `hyper_rows`; a quarter as many follow on half and on all of them.
    pub iterations: usize,
    /// Most training rows the posterior uses (a seeded random subset beyond it):
    /// the kernel matrix takes 8·rows² bytes per joint being fitted.
    pub max_rows: usize,
    /// 0: the exact posterior (on up to `max_rows` rows). m > 0: the
    /// posterior mean on m inducing inputs, k-means centres of every
    /// training row (subset of regressors, Quiñonero-Candela & Rasmussen
    /// 2005): a prediction costs m kernel evaluations, the fit O(n m²).
    pub inducing: usize,
    /// The residual twin (`gp_residual`) also sees the residual base's
    /// torque τ_base(q, qd, qdd): 7 more inputs with length scales of their
    /// own. The plain `gp` has no base and fits on the 21 inputs.
    pub base_feature: bool,
    /// Factors on the marginal likelihood's length scales tried per joint
    /// (the posterior refitted with each, scored on the validation
    /// episodes), the best kept: the likelihood of 1,600 rows can pick
    /// length scales that do not carry to other episodes. Empty: the
    /// likelihood's alone.
    pub scale_factors: Vec<f64>,
    /// Per joint, the training mean (for `gp_residual`: the base alone, plus
    /// the mean residual) competes with the GP on the validation episodes and
    /// replaces it where it scores better: a joint whose effects the GP
    /// cannot learn from these rows then adds nothing rather than noise.
    pub mean_candidate: bool,
    pub threads: usize,
}

impl Default for GpParams {
    fn default() -> Self {
        GpParams {
            hyper_rows: 1600,
            iterations: 80,
            max_rows: 6000,
            inducing: 0,
            base_feature: false,
            scale_factors: Vec::new(),
            mean_candidate: false,
            threads: 0,
        }
    }
}

pub(crate) fn bad(model: &'static str, key: &'static str, msg: String) -> FitError {
    FitError::Param { model, key, msg }
}

/// `rank`: a whole number, or "auto" (None).
fn rank_or_auto<'de, De: serde::Deserializer<'de>>(d: De) -> Result<Option<usize>, De::Error> {
    struct V;
    impl<'de> serde::de::Visitor<'de> for V {
        type Value = Option<usize>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a rank (a whole number) or \"auto\"")
        }
        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Self::Value, E> {
            Ok(Some(v as usize))
        }
        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Self::Value, E> {
            usize::try_from(v).map(Some).map_err(|_| E::custom(format!("expected a rank ≥ 0 or \"auto\", got {v}")))
        }
        fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
            match v {
                "auto" => Ok(None),
                _ => Err(E::custom(format!("expected a rank or \"auto\", got \"{v}\""))),
            }
        }
        fn visit_unit<E: serde::de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_none<E: serde::de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_some<D2: serde::Deserializer<'de>>(self, d: D2) -> Result<Self::Value, D2::Error> {
            d.deserialize_any(V)
        }
    }
    d.deserialize_any(V)
}

/// Core penalties an `auto` tensor model tries.
pub const AUTO_CORE_L2: [f64; 2] = [1e-4, 1e-3];

/// Largest rank per mode a tensor model accepts.
pub const MAX_RANK: usize = 128;

impl TensorParams {
    /// Resolved ranks per mode for `kind`.
    pub fn mode_ranks(&self, kind: ModelKind) -> [usize; 3] {
        let r = self.rank.unwrap_or(if kind == ModelKind::Parafac { 40 } else { 30 });
        match (kind, self.ranks) {
            (ModelKind::Parafac, _) => [r; 3],
            (_, Some(rs)) => rs,
            (ModelKind::TuckerAffine, None) => [r, r, r / 3],
            _ => [r; 3],
        }
    }

    /// True when ranks are picked by validation (neither `rank` nor `ranks` given).
    pub fn is_auto(&self) -> bool {
        self.rank.is_none() && self.ranks.is_none()
    }

    /// The ranks an `auto` model walks through, smallest first; with
    /// per-joint kernels whole multiples of the 7 joints (2 to 5 kernels per
    /// joint and mode; 1 or 2 in tucker_affine's acceleration mode), mixed
    /// ones as many kernels over the whole mode as of single joints.
    pub fn auto_ranks(&self, kind: ModelKind) -> &'static [[usize; 3]] {
        match (kind, self.kernels) {
            (ModelKind::Parafac, KernelShape::Mode) => &[[20; 3], [40; 3], [60; 3], [80; 3]],
            (ModelKind::TuckerAffine, KernelShape::Mode) => &[[10, 10, 4], [20, 20, 7], [30, 30, 10]],
            (_, KernelShape::Mode) => &[[10; 3], [15; 3], [20; 3], [30; 3]],
            (ModelKind::Parafac, KernelShape::Joint) => &[[21; 3], [42; 3], [63; 3], [84; 3]],
            (ModelKind::TuckerAffine, KernelShape::Joint) => &[[14, 14, 7], [21, 21, 7], [28, 28, 14]],
            (_, KernelShape::Joint) => &[[14; 3], [21; 3], [28; 3], [35; 3]],
            (ModelKind::Parafac, KernelShape::Mixed) => &[[28; 3], [42; 3], [56; 3], [84; 3]],
            (ModelKind::TuckerAffine, KernelShape::Mixed) => &[[14, 14, 14], [28, 28, 14], [42, 42, 14]],
            (_, KernelShape::Mixed) => &[[14; 3], [28; 3], [42; 3]],
        }
    }

    /// This model with fixed `ranks` and core penalty `l2`.
    pub fn with(&self, kind: ModelKind, ranks: [usize; 3], l2: f64) -> TensorParams {
        let mut p = self.clone();
        if kind == ModelKind::Parafac {
            p.rank = Some(ranks[0]);
        } else {
            p.ranks = Some(ranks);
        }
        p.core_l2 = Some(l2);
        p
    }

    /// Short text of the resolved ranks and penalty, e.g. "R 10·10·10, λ 1e-3".
    pub fn describe(&self, kind: ModelKind) -> String {
        let r = self.mode_ranks(kind);
        let rs = if kind == ModelKind::Parafac { r[0].to_string() } else { format!("{}·{}·{}", r[0], r[1], r[2]) };
        let shape = match self.kernels {
            KernelShape::Mode => "",
            KernelShape::Joint => ", per-joint kernels",
            KernelShape::Mixed => ", mixed kernels",
        };
        format!("R {rs}, λ {:e}{shape}", self.core_l2(kind))
    }

    /// Resolved affine-term flags for `kind`.
    pub fn linear_terms(&self, kind: ModelKind) -> [bool; 3] {
        self.linear_terms.unwrap_or(if kind == ModelKind::TuckerAffine { [false, false, true] } else { [false; 3] })
    }

    /// Resolved core L2 penalty for `kind`.
    pub fn core_l2(&self, kind: ModelKind) -> f64 {
        self.core_l2.unwrap_or(if kind == ModelKind::TuckerAffine { 1e-3 } else { 0.0 })
    }

    pub fn check(&self, kind: ModelKind) -> Result<(), FitError> {
        let m = kind.name();
        for (i, r) in self.mode_ranks(kind).into_iter().enumerate() {
            let lo = if self.linear_terms(kind)[i] { 0 } else { 1 };
            if r < lo || r > MAX_RANK {
                return Err(bad(m, "rank", format!("expected {lo} to {MAX_RANK} for mode {}, got {r}", i + 1)));
            }
        }
        if kind == ModelKind::Parafac && self.ranks.is_some() {
            return Err(bad(m, "ranks", "PARAFAC has one rank for all modes; use `rank`".into()));
        }
        if kind == ModelKind::Parafac && self.linear_terms(kind).iter().any(|&l| l) {
            return Err(bad(m, "linear_terms", "affine terms need the Tucker core (mode sizes differ)".into()));
        }
        check_training(m, self.learning_rate, self.batch_size, self.max_epochs)?;
        if self.ensemble == 0 || self.ensemble > 64 {
            return Err(bad(m, "ensemble", format!("expected 1 to 64 members, got {}", self.ensemble)));
        }
        if self.blend == 0 || self.blend > 8 {
            return Err(bad(m, "blend", format!("expected 1 to 8 candidates, got {}", self.blend)));
        }
        if self.lr_drops > 20 {
            return Err(bad(m, "lr_drops", format!("expected 0 to 20, got {}", self.lr_drops)));
        }
        if !(self.core_init_std.is_finite() && self.core_init_std > 0.0 && self.core_init_std < 10.0) {
            return Err(bad(m, "core_init_std", format!("expected a value in (0, 10), got {}", self.core_init_std)));
        }
        let l2 = self.core_l2(kind);
        if !(l2.is_finite() && l2 >= 0.0) {
            return Err(bad(m, "core_l2", format!("expected ≥ 0, got {l2}")));
        }
        Ok(())
    }
}

pub(crate) fn check_training(m: &'static str, lr: f64, batch: usize, epochs: usize) -> Result<(), FitError> {
    if !(lr.is_finite() && lr > 0.0 && lr <= 1.0) {
        return Err(bad(m, "learning_rate", format!("expected a value in (0, 1], got {lr}")));
    }
    if batch == 0 || batch > 1 << 20 {
        return Err(bad(m, "batch_size", format!("expected 1 to 1048576, got {batch}")));
    }
    if epochs == 0 || epochs > 1_000_000 {
        return Err(bad(m, "max_epochs", format!("expected 1 to 1000000, got {epochs}")));
    }
    Ok(())
}

/// `[models.window_ridge]` (the model: `src/learn/window.rs`).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WindowRidgeParams {
    /// The rows it sees, in rows of the data (10 ms apart at 100 Hz).
    pub window: crate::learn::onnx::Window,
    /// Ridge penalties to choose from on the validation episodes (per
    /// training row, on standardised features); one value fixes it.
    pub ridges: Vec<f64>,
    /// Scales s of the saturated velocities tanh(qd_j / s), in units of the
    /// joint velocity's standard deviation on the training rows.
    pub velocity_scales: Vec<f64>,
    /// Worker threads for the joints (0 = all cores).
    pub threads: usize,
}

impl Default for WindowRidgeParams {
    fn default() -> Self {
        WindowRidgeParams {
            window: crate::learn::onnx::Window::desired(10, 2, 1),
            ridges: vec![1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0],
            velocity_scales: vec![0.02, 0.1, 0.5],
            threads: 0,
        }
    }
}

/// `[models]` of a scenario: the hyperparameters of every kind.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelsSection {
    /// The model kinds `harness run` fits and puts into the loop.
    pub fit: Vec<ModelKind>,
    /// Also fit each kind as a residual over the nominal rigid-body model
    /// (`<kind>_residual`: learns u − τ_RB, feedforward τ_RB + model).
    pub residual: bool,
    /// What the residual twins learn on top of: "nominal" (the nominal
    /// rigid-body model τ_RB) or "identified" (`rigid_body_identified`).
    pub residual_base: String,
    /// What the learned kinds learn from: "measured" (the state the arm
    /// reached, as sensed and processed: inverse dynamics) or "desired" (the
    /// reference the data's controller tracked, which is what the loop
    /// feeds: feedback-error learning). Residual twins then learn u − base
    /// at that state.
    pub inputs: String,
    pub linear: LinearParams,
    pub rbf: RbfParams,
    pub svr: SvrParams,
    pub gp: GpParams,
    pub tucker: TensorParams,
    pub parafac: TensorParams,
    pub tucker_shared: TensorParams,
    pub tucker_affine: TensorParams,
    pub window_ridge: WindowRidgeParams,
    /// `[[models.external]]`: ONNX models trained elsewhere, evaluated like the fitted kinds.
    pub external: Vec<ExternalSpec>,
}

/// One `[[models.external]]` entry: an ONNX model in the loop, offline and in every table.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExternalSpec {
    /// Controller name in every table (not a built-in kind's or a baseline's name).
    pub name: String,
    /// The ONNX file, relative to the scenario's directory; `{seed}` is replaced
    /// by the seed (one model per seed's training data).
    pub onnx: String,
    /// "command" (the model predicts the whole command u) or "residual" (it
    /// predicts u minus the `residual_base`, which the loop adds).
    #[serde(default = "command")]
    pub target: String,
    /// Optional standardisation JSON (x_mean, x_std, y_mean, y_std) the
    /// network's inputs and outputs are scaled by; without it both are in
    /// physical units. Relative to the scenario's directory; `{seed}` as above.
    pub standardisation: Option<String>,
    /// Optional second ONNX file trained on the SARCOS training data, scored
    /// in the SARCOS column (else "not given"). A command model.
    pub sarcos_onnx: Option<String>,
    /// Its standardisation, as `standardisation`.
    pub sarcos_standardisation: Option<String>,
    /// A model of a window of rows (`{ past, preview, stride }`, in rows of
    /// the data, and optionally `measured`, `commands`): input [N, W, C] or
    /// [N, W·C] (C = 21, more with the two keys); without it one row, [N, 21].
    pub window: Option<crate::learn::onnx::Window>,
}

fn command() -> String {
    "command".into()
}

impl ExternalSpec {
    pub fn residual(&self) -> bool {
        self.target == "residual"
    }
}

impl Default for ModelsSection {
    fn default() -> Self {
        ModelsSection {
            fit: vec![ModelKind::Linear, ModelKind::Tucker, ModelKind::Parafac],
            residual: true,
            residual_base: "nominal".into(),
            inputs: "measured".into(),
            linear: LinearParams::default(),
            rbf: RbfParams::default(),
            svr: SvrParams::default(),
            gp: GpParams::default(),
            tucker: TensorParams::default(),
            parafac: TensorParams::default(),
            tucker_shared: TensorParams::default(),
            tucker_affine: TensorParams::default(),
            window_ridge: Default::default(),
            external: Vec::new(),
        }
    }
}

impl ModelsSection {
    /// Whether the learned kinds learn from the desired state (`inputs = "desired"`).
    pub fn desired_inputs(&self) -> bool {
        self.inputs == "desired"
    }
    /// The hyperparameters of `kind` (its `[models.<kind>]` table, or the defaults).
    pub fn params(&self, kind: ModelKind) -> ModelParams {
        kind.spec().params_in(kind, self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank_is_a_number_or_auto() {
        let p: TensorParams = toml::from_str("rank = \"auto\"").unwrap();
        assert!(p.is_auto());
        let p: TensorParams = toml::from_str("rank = 12").unwrap();
        assert_eq!(p.mode_ranks(ModelKind::Tucker), [12; 3]);
        assert!(!p.is_auto());
        assert!(TensorParams::default().is_auto(), "no rank given: auto");
        let e = toml::from_str::<TensorParams>("rank = \"big\"").unwrap_err().to_string();
        assert!(e.contains("auto") && e.contains("big"), "{e}");
        // the model file's JSON of a picked model reads back fixed
        let picked = TensorParams::default().with(ModelKind::Tucker, [15; 3], 1e-4);
        let back: TensorParams = serde_json::from_str(&serde_json::to_string(&picked).unwrap()).unwrap();
        assert_eq!(back, picked);
        let auto: TensorParams =
            serde_json::from_str(&serde_json::to_string(&TensorParams::default()).unwrap()).unwrap();
        assert!(auto.is_auto());
    }

    #[test]
    fn the_auto_walk_starts_small_and_every_candidate_is_valid() {
        for kind in [ModelKind::Tucker, ModelKind::Parafac, ModelKind::TuckerShared, ModelKind::TuckerAffine] {
            for kernels in [KernelShape::Mode, KernelShape::Joint, KernelShape::Mixed] {
                let p = TensorParams { kernels, ..TensorParams::default() };
                let rs = p.auto_ranks(kind);
                assert!(rs.windows(2).all(|w| w[0][0] < w[1][0]), "{kind}: ascending");
                for &r in rs {
                    // per-joint kernels: every joint has as many kernels as the others
                    let per_joint = |k: usize| (0..k).filter(|&i| kernels.joint_of(i, k).is_some()).count();
                    assert!(r.iter().all(|&k| per_joint(k) % crate::data::NJ == 0), "{r:?}");
                    for l in AUTO_CORE_L2 {
                        p.with(kind, r, l).check(kind).unwrap();
                    }
                }
            }
        }
    }
}
