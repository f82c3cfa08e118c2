//! The report's `ilc`: the learning curves of the learning-control bound
//! per reference and pooled, and `[controller.ilc] effects_off`, what stops it.
//! For each effect named, `ilc` and the `oracle` run again on the named
//! references on the seed's plant with that one effect switched off — the
//! same identified model, preview, lead, gains and noise draws — so the
//! report shows how close ILC comes to the oracle with and without it.

use std::collections::BTreeMap;
use std::time::Instant;

use crate::control::identified::IdentifiedModel;
use crate::control::ilc::{run_ilc, IlcSection};
use crate::control::{run_closed_loop, Feedforward, LoopSettings};
use crate::data::motion::Sampled;
use crate::eval::context::SeedContext;
use crate::eval::loop_cache::{identity, ilc_identity, through, Records, Reduced, Source, What};
use crate::eval::results::{EffectOff, EffectOffScore, IlcCurve, IlcResult};
use crate::learn::cache::FitCache;
use crate::sim::arm::SerialArm;
use crate::sim::plant::{Plant, PlantConfig};

/// The plant and loop with `effect` (one of [`crate::control::ilc::EFFECTS_OFF`]) off.
fn without(effect: &str, cfg: &PlantConfig, ls: &LoopSettings) -> (PlantConfig, LoopSettings) {
    let (mut cfg, mut ls) = (cfg.clone(), ls.clone());
    let n = &mut cfg.nonlinearity;
    match effect {
        "sticking" => n.friction.iter_mut().for_each(|f| f.stick_velocity = None),
        "stribeck" => n.friction.iter_mut().for_each(|f| f.stribeck = f.coulomb),
        "deadzone" => n.deadzone = None,
        "derating" => n.derating = None,
        "ripple" => n.ripple = None,
        "lag" => n.lag = None,
        "sensor_noise" => (ls.noise_q, ls.noise_qd) = (0.0, 0.0),
        other => unreachable!("checked effect {other}"),
    }
    (cfg, ls)
}

/// `ilc.effects_off.<effect>.by_reference.<reference>`: the ILC curve, the
/// oracle's RMSE and their ratio after the last trial, on each named
/// reference; each rollout through its loop record when there are `records`
/// (a fit cache), where it came from in `sources`.
#[allow(clippy::too_many_arguments)]
pub fn effects_off(
    arm: &SerialArm,
    cfg: &PlantConfig,
    references: &[(String, Sampled)],
    ls: &LoopSettings,
    model: &IdentifiedModel,
    s: &IlcSection,
    lead: usize,
    (cache, sources): (Option<&FitCache>, &mut Vec<Source>),
) -> anyhow::Result<BTreeMap<String, EffectOff>> {
    let mut out = BTreeMap::new();
    let ids = (ilc_identity("ilc", model, s, lead), identity("oracle", &Feedforward::Oracle, &[]).expect("a bound"));
    for effect in &s.effects_off {
        let (c, l) = without(effect, cfg, ls);
        let mut plant = Plant::new(arm, c)?;
        let records = Records::new(cache, &plant, &l);
        let mut by = BTreeMap::new();
        for (name, r) in references {
            let o = through(records.as_ref(), (What::Rollout, r, Some(&ids.0)), sources, || {
                let o = run_ilc(&mut plant, r, &l, model, s, lead, "ilc");
                Reduced::of(&o.last, r, Some((o.rmse_by_trial, o.diverged_trial)))
            });
            let oracle = through(records.as_ref(), (What::Rollout, r, Some(&ids.1)), sources, || {
                Reduced::of(&run_closed_loop(&mut plant, r, &l, &Feedforward::Oracle, "oracle"), r, None)
            });
            let diverged_trial = o.curve.as_ref().and_then(|c| c.1);
            let v = match (&o.outcome, &o.curve, &oracle.outcome) {
                (Ok(last), Some((curve, None)), Ok(best)) => EffectOffScore::Tracked {
                    rmse_rad_by_trial: curve.clone(),
                    oracle_rmse_rad: best.rmse_rad,
                    over_oracle: last.rmse_rad / best.rmse_rad.max(1e-12),
                },
                _ => EffectOffScore::Diverged { diverged_trial, oracle_diverged: oracle.outcome.is_err() },
            };
            by.insert(name.clone(), v);
        }
        out.insert(effect.clone(), EffectOff { by_reference: by });
    }
    Ok(out)
}

/// `ilc` of a seed: its learning curves and, with `[controller.ilc]
/// effects_off`, ILC and the oracle again on the `named` references with each effect off.
pub(crate) fn ilc_value(
    cx: &SeedContext,
    cfg: &PlantConfig,
    named: &[(String, Sampled)],
    settings: &LoopSettings,
    model: &IdentifiedModel,
    (curves, lead): (&[Curve], usize),
    timing: &mut BTreeMap<String, f64>,
) -> anyhow::Result<IlcResult> {
    let ilc = &cx.plan.controller.ilc;
    let mut v = ilc_curves(curves, named.len(), ilc, lead as f64 / cx.plan.controller.control_rate_hz);
    if !ilc.effects_off.is_empty() {
        let t = Instant::now();
        let mut sources = Vec::new();
        let cache = (cx.plan.cache.as_ref(), &mut sources);
        v.effects_off = Some(effects_off(cx.arm, cfg, named, settings, model, ilc, lead, cache)?);
        crate::eval::loop_cache::say(cx, "ilc effects_off", sources.iter());
        timing.insert("rollout.ilc_effects_off".into(), t.elapsed().as_secs_f64());
    }
    Ok(v)
}

/// One reference's ILC learning curve: (reference, ticks, RMSE per trial, the trial that diverged).
pub(crate) type Curve = (String, usize, Vec<f64>, Option<usize>);

/// `ilc` of a seed: RMSE after each trial per reference (trial 0 is
/// `rigid_body_identified` alone) and pooled like the tracking figures
/// (weighted by ticks) over the verdict's references (the drawn ones when
/// there are any, else the named ones, which are the first `named`) and
/// over the named ones; null where a trial diverged.
fn ilc_curves(curves: &[Curve], named: usize, s: &IlcSection, lead_s: f64) -> IlcResult {
    let by = curves
        .iter()
        .map(|(name, _, c, div)| (name.clone(), IlcCurve { rmse_rad_by_trial: c.clone(), diverged_trial: *div }))
        .collect();
    let pooled = |cs: &[Curve]| -> Option<Vec<f64>> {
        if cs.is_empty() || cs.iter().any(|(_, _, c, _)| c.len() != s.trials + 1) {
            return None;
        }
        let w: f64 = cs.iter().map(|c| c.1 as f64).sum::<f64>().max(1.0);
        Some(
            (0..=s.trials)
                .map(|t| (cs.iter().map(|(_, n, c, _)| *n as f64 * c[t] * c[t]).sum::<f64>() / w).sqrt())
                .collect(),
        )
    };
    let (first, rest) = curves.split_at(named.min(curves.len()));
    IlcResult {
        trials: s.trials,
        gain: s.gain,
        lead_s,
        cutoff_hz: s.cutoff_hz,
        rmse_rad_by_trial: pooled(if rest.is_empty() { first } else { rest }),
        named_rmse_rad_by_trial: pooled(first),
        by_reference: by,
        effects_off: None,
    }
}
