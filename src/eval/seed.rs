//! One seed of `harness run`: training data from the seed, an episode-wise
//! split, the model-based baselines identified and the learned models (plain
//! and residual) fitted on the training episodes, offline scores, coverage of
//! every evaluation reference, and the closed loop of every controller on every
//! reference. Returns plain JSON values; `aggregate` combines the seeds.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::Context as _;
use serde_json::{json, Value};

use crate::control::baselines::FrictionCompensation;
use crate::control::{run_closed_loop, tracking, Feedforward, Rollout, Tracking};
use crate::data::generate::{generate, rigid_body_rows, GenerateOptions};
use crate::data::metrics::{mean, nmse_percent, variance_per_joint};
use crate::data::motion::Sampled;
use crate::data::{self, split_episodes, Dataset, SplitKind, NIN, NJ};
use crate::eval::coverage::{coverage, TrainingCloud};
use crate::eval::run::RunPlan;
use crate::learn::{FitData, FittedModel, ModelKind, ProgressFn};
use crate::report::record::Recorder;
use crate::sim::arm::SerialArm;
use crate::sim::plant::Plant;
use crate::sim::settings::steps_per_period;

/// A learned controller: the kind and whether it learns the residual over the rigid-body model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Learned {
    pub kind: ModelKind,
    pub residual: bool,
}

impl Learned {
    pub fn name(&self) -> String {
        if self.residual {
            format!("{}_residual", self.kind.name())
        } else {
            self.kind.name().to_string()
        }
    }
}

/// The learned controllers of a plan, in report order (plain kinds, then residuals).
pub fn learned(plan: &RunPlan) -> Vec<Learned> {
    learned_of(&plan.models.fit, plan.models.residual)
}

/// The learned controllers of `fit` (plain, then residual when `residual`).
pub fn learned_of(fit: &[ModelKind], residual: bool) -> Vec<Learned> {
    let mut v: Vec<Learned> = fit.iter().map(|&kind| Learned { kind, residual: false }).collect();
    if residual {
        v.extend(fit.iter().map(|&kind| Learned { kind, residual: true }));
    }
    v
}

/// Every controller of a plan, by role: pd, gravity, rigid_body,
/// rigid_body_friction (those configured), the learned ones, oracle.
pub fn controller_names(baselines: &[String], learned: &[Learned]) -> Vec<String> {
    let mut v: Vec<String> = crate::control::BASELINES
        .iter()
        .filter(|b| **b != "oracle" && baselines.iter().any(|x| x == *b))
        .map(|b| b.to_string())
        .collect();
    v.extend(learned.iter().map(Learned::name));
    if baselines.iter().any(|x| x == "oracle") {
        v.push("oracle".into());
    }
    v
}

/// What one seed produced.
pub struct SeedOutcome {
    pub seed: u64,
    /// Per-seed report values (no wall times: the same seed gives the same values).
    pub values: Value,
    /// Wall times per stage, s.
    pub timing: BTreeMap<String, f64>,
    /// Closed-loop cost per controller (first reference).
    pub loop_timing: serde_json::Map<String, Value>,
    /// The training data and fitted models (saved for the first seed).
    pub data: Dataset,
    pub models: Vec<(String, FittedModel)>,
    /// Rollouts on the first reference, one per controller.
    pub rollouts: Vec<Rollout>,
}

fn nmse_json(pred: &[f64], target: &[f64], var: &[f64; NJ]) -> Value {
    let n = nmse_percent(pred, target, var);
    json!({"nmse_mean": mean(&n), "nmse_per_joint": n})
}

/// Raw inputs of a reference, every `every`-th sample.
fn reference_inputs(r: &Sampled, every: usize) -> Vec<[f64; NIN]> {
    (0..r.len())
        .step_by(every.max(1))
        .map(|k| {
            let mut x = [0.0; NIN];
            x[..NJ].copy_from_slice(&r.q[k]);
            x[NJ..2 * NJ].copy_from_slice(&r.qd[k]);
            x[2 * NJ..].copy_from_slice(&r.qdd[k]);
            x
        })
        .collect()
}

/// Pools per-reference tracking figures (weighted by ticks).
pub fn pool(ts: &[&Tracking]) -> Tracking {
    let n: f64 = ts.iter().map(|t| t.ticks as f64).sum::<f64>().max(1.0);
    let ms = |f: &dyn Fn(&Tracking) -> f64| (ts.iter().map(|t| t.ticks as f64 * f(t).powi(2)).sum::<f64>() / n).sqrt();
    Tracking {
        rmse_rad: ms(&|t| t.rmse_rad),
        rmse_rad_per_joint: std::array::from_fn(|j| ms(&|t| t.rmse_rad_per_joint[j])),
        max_abs_rad: ts.iter().map(|t| t.max_abs_rad).fold(0.0, f64::max),
        ee_rmse_mm: ms(&|t| t.ee_rmse_mm),
        ee_max_mm: ts.iter().map(|t| t.ee_max_mm).fold(0.0, f64::max),
        rms_command_nm: ms(&|t| t.rms_command_nm),
        rms_command_nm_per_joint: std::array::from_fn(|j| ms(&|t| t.rms_command_nm_per_joint[j])),
        feedforward_share: ts.iter().map(|t| t.ticks as f64 * t.feedforward_share).sum::<f64>() / n,
        saturated_fraction: ts.iter().map(|t| t.ticks as f64 * t.saturated_fraction).sum::<f64>() / n,
        ticks: ts.iter().map(|t| t.ticks).sum(),
    }
}

fn stage(quiet: bool, seed: u64, msg: &str) {
    if !quiet {
        eprintln!("[seed {seed}] {msg}");
    }
}

/// Runs the pipeline for `seed`. `references` are built once for all seeds;
/// `recorder` (first seed only) receives the rollouts of the first reference.
#[allow(clippy::too_many_arguments)]
pub fn run_seed(
    plan: &RunPlan,
    arm: &SerialArm,
    seed: u64,
    references: &[(String, Sampled)],
    sarcos: Option<&Dataset>,
    recorder: Option<&Recorder>,
    quiet: bool,
    progress: Option<ProgressFn>,
) -> anyhow::Result<SeedOutcome> {
    let mut timing = BTreeMap::new();
    let mut plant = Plant::new(arm, plan.plant.clone())?;

    // 1. training data from this seed
    let t = Instant::now();
    stage(quiet, seed, &format!("generating {} rows of training data", plan.data.rows));
    let ds = generate(plan.data, &mut plant, &GenerateOptions { rows: plan.data.rows, seed }, &mut |_, _| {})
        .with_context(|| format!("generating data for {} (seed {seed})", plan.source.display()))?;
    timing.insert("generate".into(), t.elapsed().as_secs_f64());

    // 2. whole episodes for test and validation
    let es = split_episodes(&ds.episode, seed, plan.evaluation.sim_test_fraction)
        .with_context(|| format!("splitting the training data of {}", plan.source.display()))?;
    let sp = &es.split;
    let test = ds.subset(&sp.test);
    let train_y: Vec<f64> = sp.train.iter().flat_map(|&i| ds.target(i).to_vec()).collect();
    let var = variance_per_joint(&train_y);
    let rb_all = rigid_body_rows(&mut plant, &ds);
    let rb_test: Vec<f64> = sp.test.iter().flat_map(|&i| rb_all[i * NJ..(i + 1) * NJ].to_vec()).collect();
    let mut residual_ds = ds.clone();
    for (t, r) in residual_ds.targets.iter_mut().zip(&rb_all) {
        *t -= r;
    }
    let fd = FitData::new(&ds, &sp.train, &sp.val);
    let fd_res = FitData::new(&residual_ds, &sp.train, &sp.val);

    // 3. model-based baselines: friction and deadzone identified on the training rows
    let fc = FrictionCompensation::identify(&mut plant, &ds, &sp.train, plan.controller.friction_smoothing_velocity)
        .context("identifying friction for rigid_body_friction")?;
    let mut sim = serde_json::Map::new();
    sim.insert("rigid_body".into(), nmse_json(&rb_test, &test.targets, &var));
    let mut rbf_test = rb_test.clone();
    for (k, &i) in sp.test.iter().enumerate() {
        let qd: [f64; NJ] = std::array::from_fn(|j| ds.input(i)[NJ + j]);
        let mut tau: [f64; NJ] = std::array::from_fn(|j| rb_test[k * NJ + j]);
        fc.add_to(&qd, &mut tau);
        rbf_test[k * NJ..(k + 1) * NJ].copy_from_slice(&tau);
    }
    sim.insert("rigid_body_friction".into(), nmse_json(&rbf_test, &test.targets, &var));

    // 4. learned models, plain and residual, on the same episodes
    let list = learned(plan);
    let mut models: Vec<(String, FittedModel)> = Vec::new();
    for (i, l) in list.iter().enumerate() {
        let name = l.name();
        stage(quiet, seed, &format!("fitting {name} on {} rows ({}/{})", fd.n(), i + 1, list.len()));
        let t = Instant::now();
        let m = FittedModel::fit(&plan.models.params(l.kind), if l.residual { &fd_res } else { &fd }, seed, progress)
            .with_context(|| format!("fitting {name} (seed {seed})"))?;
        timing.insert(format!("fit.{name}"), t.elapsed().as_secs_f64());
        if let Some(p) = m.picked() {
            stage(quiet, seed, &format!("{name}: picked by validation {p}"));
        }
        let mut pred = m.predict_dataset(&test);
        if l.residual {
            for (p, r) in pred.iter_mut().zip(&rb_test) {
                *p += r;
            }
        }
        if let Some(r) = recorder {
            r.offline("sim", &name, &arm.joint_names(), &test.targets, &pred)?;
        }
        sim.insert(name.clone(), nmse_json(&pred, &test.targets, &var));
        models.push((name, m));
    }

    // 5. SARCOS: one paper-protocol random split per seed (plain kinds: no rigid-body model of the real arm)
    let sarcos_v = match sarcos {
        Some(sds) => {
            let sp = data::split(sds.len(), SplitKind::Random, seed, 0).context("splitting the SARCOS data")?;
            let sfd = FitData::new(sds, &sp.train, &sp.val);
            let stest = sds.subset(&sp.test);
            let ty: Vec<f64> = sp.train.iter().flat_map(|&i| sds.target(i).to_vec()).collect();
            let svar = variance_per_joint(&ty);
            let mut m = serde_json::Map::new();
            for &k in &plan.models.fit {
                stage(quiet, seed, &format!("fitting {k} on {} SARCOS rows", sfd.n()));
                let t = Instant::now();
                let fm = FittedModel::fit(&plan.models.params(k), &sfd, seed, progress)
                    .with_context(|| format!("fitting {k} on SARCOS (seed {seed})"))?;
                timing.insert(format!("sarcos.{k}"), t.elapsed().as_secs_f64());
                let pred = fm.predict_dataset(&stest);
                if let Some(r) = recorder {
                    r.offline("sarcos", k.name(), &crate::sim::arm::SARCOS_JOINTS, &stest.targets, &pred)?;
                }
                m.insert(k.name().into(), nmse_json(&pred, &stest.targets, &svar));
            }
            Some(Value::Object(m))
        }
        None => None,
    };

    // the closed loop runs on the plant after `[evaluation.drift]` (the same plant without drift)
    let mut loop_plant = if plan.evaluation.drift.enabled { Plant::new(arm, plan.loop_plant.clone())? } else { plant };

    // 6. coverage and feedforward accuracy along each reference
    let cloud = TrainingCloud::new(&ds, &sp.train);
    // every other held-out row; their distances are the same for every reference
    let held: Vec<[f64; NIN]> =
        sp.test.iter().step_by(2).map(|&i| ds.input(i).try_into().expect("21 inputs")).collect();
    let held_d = cloud.distances(&held);
    let mut cov = serde_json::Map::new();
    let mut along = serde_json::Map::new();
    for (name, r) in references {
        let every = ((0.01 / r.dt).round() as usize).max(1); // 100 Hz, like the data
        cov.insert(name.clone(), serde_json::to_value(coverage(&cloud, &reference_inputs(r, every), &held_d))?);
        let mut oracle_ff = Vec::with_capacity(r.len() * NJ);
        let mut rb_ff = Vec::with_capacity(r.len() * NJ);
        let mut rbf_ff = Vec::with_capacity(r.len() * NJ);
        let mut u = [0.0; NJ];
        for k in 0..r.len() {
            let k0 = k.saturating_sub(1);
            crate::control::oracle::command(
                &mut loop_plant,
                (&r.q[k0], &r.qd[k0], &r.qdd[k0]),
                (&r.q[k], &r.qd[k], &r.qdd[k]),
                r.dt,
                &mut u,
            );
            oracle_ff.extend_from_slice(&u);
            // the nominal model is the same with and without drift
            loop_plant.rigid_body_inverse(&r.q[k], &r.qd[k], &r.qdd[k], &mut u);
            rb_ff.extend_from_slice(&u);
            fc.add_to(&r.qd[k], &mut u);
            rbf_ff.extend_from_slice(&u);
        }
        let ovar = variance_per_joint(&oracle_ff);
        let mut a = serde_json::Map::new();
        a.insert("rigid_body".into(), nmse_json(&rb_ff, &oracle_ff, &ovar));
        a.insert("rigid_body_friction".into(), nmse_json(&rbf_ff, &oracle_ff, &ovar));
        let inputs = reference_inputs(r, 1);
        for ((name, m), l) in models.iter().zip(&list) {
            let mut pred = Vec::with_capacity(oracle_ff.len());
            for (k, x) in inputs.iter().enumerate() {
                m.predict_to(x, &mut u);
                if l.residual {
                    for j in 0..NJ {
                        u[j] += rb_ff[k * NJ + j];
                    }
                }
                pred.extend_from_slice(&u);
            }
            a.insert(name.clone(), nmse_json(&pred, &oracle_ff, &ovar));
        }
        along.insert(name.clone(), Value::Object(a));
    }

    // 7. closed loop: every controller on every reference
    let kp = plan.controller.kp.0;
    let kd = plan.controller.kd.0;
    let substeps = steps_per_period(plan.controller.control_rate_hz, plan.plant.timestep);
    let mut controllers: Vec<(String, Feedforward)> = Vec::new();
    for b in crate::control::BASELINES {
        if !plan.controller.baselines.iter().any(|x| x == b) || b == "oracle" {
            continue;
        }
        let ff = match b {
            "pd" => Feedforward::None,
            "gravity" => Feedforward::Gravity,
            "rigid_body" => Feedforward::RigidBody,
            _ => Feedforward::RigidBodyFriction(&fc),
        };
        controllers.push((b.to_string(), ff));
    }
    for ((name, m), l) in models.iter().zip(&list) {
        controllers.push((name.clone(), if l.residual { Feedforward::Residual(m) } else { Feedforward::Model(m) }));
    }
    if plan.controller.baselines.iter().any(|x| x == "oracle") {
        controllers.push(("oracle".into(), Feedforward::Oracle));
    }
    let mut by_ref = serde_json::Map::new();
    let mut per_controller: BTreeMap<String, Vec<Result<Tracking, String>>> = BTreeMap::new();
    let mut loop_timing = serde_json::Map::new();
    let mut first_rollouts = Vec::new();
    for (ri, (rname, r)) in references.iter().enumerate() {
        let mut track = serde_json::Map::new();
        for (name, ff) in &controllers {
            let t = Instant::now();
            let ro: Rollout = run_closed_loop(&mut loop_plant, r, &kp, &kd, ff, substeps, name);
            *timing.entry(format!("rollout.{name}")).or_insert(0.0) += t.elapsed().as_secs_f64();
            if let (Some(rec), 0) = (recorder, ri) {
                let t = Instant::now();
                rec.rollout(arm, &ro, r)?;
                *timing.entry("recording".into()).or_insert(0.0) += t.elapsed().as_secs_f64();
            }
            let entry = per_controller.entry(name.clone()).or_default();
            let v = match &ro.diverged {
                Some((at, msg)) => {
                    entry.push(Err(format!("{rname}: diverged at t = {at:.3} s: {msg}")));
                    json!({"diverged": true, "diverged_at_s": at, "message": msg, "ticks_completed": ro.len()})
                }
                None => {
                    let tr = tracking(&ro, r);
                    let v = serde_json::to_value(&tr)?;
                    entry.push(Ok(tr));
                    v
                }
            };
            track.insert(name.clone(), v);
            if ri == 0 {
                first_rollouts.push(ro.clone());
                let sim_s = (ro.len().max(1) as f64) * r.dt;
                loop_timing.insert(
                    name.clone(),
                    json!({
                        "mujoco_s_per_sim_s": ro.mujoco_seconds / sim_s,
                        "feedforward_s_per_sim_s": ro.feedforward_seconds / sim_s,
                        "feedforward_us_per_tick": 1e6 * ro.feedforward_seconds / ro.len().max(1) as f64,
                    }),
                );
            }
        }
        by_ref.insert(rname.clone(), Value::Object(track));
    }
    // pooled over the references
    let mut pooled = serde_json::Map::new();
    let mut pooled_rmse: BTreeMap<String, Option<f64>> = BTreeMap::new();
    for (name, _) in &controllers {
        let rs = &per_controller[name];
        let v = if let Some(Err(msg)) = rs.iter().find(|r| r.is_err()) {
            pooled_rmse.insert(name.clone(), None);
            json!({"diverged": true, "message": msg})
        } else {
            let ts: Vec<&Tracking> = rs.iter().filter_map(|r| r.as_ref().ok()).collect();
            let p = pool(&ts);
            pooled_rmse.insert(name.clone(), Some(p.rmse_rad));
            serde_json::to_value(&p)?
        };
        pooled.insert(name.clone(), v);
    }
    let improvement = improvements(&pooled_rmse, &list.iter().map(|l| l.name()).collect::<Vec<_>>());

    // 8. practice: refit on the robot's own runs, track again
    let practice = if plan.practice.runs > 0 && !models.is_empty() {
        let t = Instant::now();
        let first: BTreeMap<String, BTreeMap<String, Tracking>> = per_controller
            .iter()
            .map(|(c, rs)| {
                let by: BTreeMap<String, Tracking> = references
                    .iter()
                    .zip(rs)
                    .filter_map(|((n, _), r)| r.as_ref().ok().map(|t| (n.clone(), t.clone())))
                    .collect();
                (c.clone(), by)
            })
            .collect();
        let learners: Vec<crate::eval::practice::Learner> = models
            .iter()
            .zip(&list)
            .map(|((name, m), l)| crate::eval::practice::Learner {
                name: name.clone(),
                residual: l.residual,
                params: plan.models.params(l.kind),
                model: m,
            })
            .collect();
        stage(quiet, seed, &format!("practice: {} run(s) per learned controller", plan.practice.runs));
        let mut lp = crate::eval::practice::Loop { plant: &mut loop_plant, kp, kd, substeps };
        let v = crate::eval::practice::practise(
            &plan.practice,
            &crate::eval::practice::Training {
                data: plan.data,
                plain: &ds,
                residual: &residual_ds,
                train: &sp.train,
                val: &sp.val,
            },
            references,
            &first,
            &learners,
            &mut lp,
            seed,
            &mut |model, k, rname, ro| {
                if let Some(rec) = recorder {
                    rec.practice_run(model, k, rname, ro)?;
                }
                Ok(())
            },
        )?;
        timing.insert("practice".into(), t.elapsed().as_secs_f64());
        v
    } else {
        Value::Null
    };

    let values = json!({
        "seed": seed,
        "data": {
            "rows": ds.len(),
            "episodes": es.episodes,
            "train_rows": fd.n(),
            "validation_rows": fd.nv(),
            "test_rows": test.len(),
            "validation_episodes": es.val_episodes,
            "test_episodes": es.test_episodes,
        },
        "tracking": pooled,
        "tracking_by_reference": by_ref,
        "improvement": improvement,
        "offline": {"sim": sim, "sarcos": sarcos_v, "reference": along},
        "coverage": cov,
        "practice": practice,
        "identified": {"rigid_body_friction": serde_json::to_value(&fc)?},
    });
    Ok(SeedOutcome { seed, values, timing, loop_timing, data: ds, models, rollouts: first_rollouts })
}

/// RMSE ratios (bigger is better) of every controller over the baselines; a
/// controller that diverged on any reference gets 0 (it did not track).
pub fn improvements(rmse: &BTreeMap<String, Option<f64>>, learned: &[String]) -> Value {
    let base = |n: &str| rmse.get(n).copied().flatten();
    let best_model_based = crate::control::MODEL_BASED
        .iter()
        .filter_map(|n| base(n))
        .fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.min(v))));
    let mut out = serde_json::Map::new();
    for (name, me) in rmse {
        if name == "pd" || name == "oracle" {
            continue;
        }
        let is_learned = learned.contains(name);
        let mut e = serde_json::Map::new();
        let mut ratio = |key: &str, b: Option<f64>| {
            if let Some(b) = b {
                e.insert(key.into(), json!(me.map_or(0.0, |m| b / m)));
            }
        };
        ratio("over_pd", base("pd"));
        ratio("over_gravity", base("gravity"));
        if is_learned || name == "rigid_body_friction" {
            ratio("over_rigid_body", base("rigid_body"));
        }
        if is_learned {
            ratio("over_rigid_body_friction", base("rigid_body_friction"));
            ratio("over_best_model_based", best_model_based);
            if let (Some(o), Some(m)) = (base("oracle"), me) {
                e.insert("oracle_ratio".into(), json!(m / o));
            }
        }
        out.insert(name.clone(), Value::Object(e));
    }
    Value::Object(out)
}
