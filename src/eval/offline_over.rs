//! The offline scores of [`crate::eval::results::OfflineResult`] over seeds,
//! by the rules of [`crate::eval::over_seeds`]: every nMSE is an [`Agg`]
//! (mean, `_std`, `_worst`: the largest), per-joint arrays their
//! element-wise means, and where the seeds differ — a model one seed lacks,
//! a SARCOS entry scored on some seeds and not on others — a
//! [`Differ`] naming the field and the seeds. What validation picked stays
//! seed by seed (a mean of labels means nothing).

use std::collections::BTreeMap;

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;

use crate::data::NJ;
use crate::eval::over_seeds::{json_of, mean_arrays, over_maps, seeds_at, Agg, At, Differ, Keyed, ToCell};
use crate::eval::results::{Nmse, OfflineResult, SarcosScore, SimScore};

/// [`Nmse`] over seeds.
#[derive(Clone, Debug)]
pub struct NmseOver {
    pub nmse_mean: Agg,
    pub nmse_per_joint: [f64; NJ],
}

impl NmseOver {
    pub fn of(xs: &[&Nmse], at: At) -> NmseOver {
        NmseOver {
            nmse_mean: at.agg("nmse_mean", xs.iter().map(|x| x.nmse_mean.cell()).collect()),
            nmse_per_joint: mean_arrays(&xs.iter().map(|x| &x.nmse_per_joint).collect::<Vec<_>>()),
        }
    }

    fn write<M: SerializeMap>(&self, m: &mut M) -> Result<(), M::Error> {
        self.nmse_mean.write("nmse_mean", m)?;
        m.serialize_entry("nmse_per_joint", &self.nmse_per_joint)
    }
}

impl Serialize for NmseOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        self.write(&mut m)?;
        m.end()
    }
}

/// Per-joint arrays that some seeds may lack: None where every seed lacks
/// it, their mean where every seed has it, else a [`Differ`].
fn joint_arrays(xs: &[Option<&[f64; NJ]>], at: At, name: &str) -> Option<Keyed<[f64; NJ]>> {
    if xs.iter().all(Option::is_none) {
        return None;
    }
    if xs.iter().all(Option::is_some) {
        return Some(Keyed::Over(mean_arrays(&xs.iter().flatten().copied().collect::<Vec<_>>())));
    }
    Some(Keyed::Differ(Differ {
        why: format!("missing on {}", seeds_at(at.seeds, |i| xs[i].is_none())),
        field: format!("{}.{name}", at.field),
        per_seed: xs.iter().map(json_of).collect(),
    }))
}

/// [`SimScore`] over seeds.
#[derive(Clone, Debug)]
pub struct SimScoreOver {
    pub nmse: NmseOver,
    pub residual_nmse_mean: Agg,
    pub residual_nmse_per_joint: Option<Keyed<[f64; NJ]>>,
    /// Each seed's pick, when any seed picked (None where one did not).
    pub picked: Option<Vec<Option<String>>>,
}

impl SimScoreOver {
    pub fn of(xs: &[&SimScore], at: At) -> SimScoreOver {
        let picks: Vec<Option<String>> = xs.iter().map(|x| x.picked.clone()).collect();
        SimScoreOver {
            nmse: NmseOver::of(&xs.iter().map(|x| &x.nmse).collect::<Vec<_>>(), at),
            residual_nmse_mean: at.agg("residual_nmse_mean", xs.iter().map(|x| x.residual_nmse_mean.cell()).collect()),
            residual_nmse_per_joint: joint_arrays(
                &xs.iter().map(|x| x.residual_nmse_per_joint.as_ref()).collect::<Vec<_>>(),
                at,
                "residual_nmse_per_joint",
            ),
            picked: picks.iter().any(Option::is_some).then_some(picks),
        }
    }
}

impl Serialize for SimScoreOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        self.nmse.write(&mut m)?;
        self.residual_nmse_mean.write("residual_nmse_mean", &mut m)?;
        if let Some(r) = &self.residual_nmse_per_joint {
            m.serialize_entry("residual_nmse_per_joint", r)?;
        }
        if let Some(p) = &self.picked {
            m.serialize_entry("picked", p)?;
        }
        m.end()
    }
}

/// One SARCOS entry over seeds: scored on every seed, not scored for the
/// same reason on every seed, or neither.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum SarcosScoreOver {
    Scored(NmseOver),
    NotScored(String),
    Differ(Differ),
}

impl SarcosScoreOver {
    pub fn of(xs: &[&SarcosScore], at: At) -> SarcosScoreOver {
        let scored: Vec<&Nmse> =
            xs.iter().filter_map(|x| if let SarcosScore::Scored(n) = x { Some(n) } else { None }).collect();
        if scored.len() == xs.len() {
            return SarcosScoreOver::Scored(NmseOver::of(&scored, at));
        }
        if let Some(SarcosScore::NotScored(why)) = xs.first() {
            if xs.iter().all(|x| matches!(x, SarcosScore::NotScored(w) if w == why)) {
                return SarcosScoreOver::NotScored(why.clone());
            }
        }
        SarcosScoreOver::Differ(Differ {
            why: format!(
                "scored on {}, not on the others",
                seeds_at(at.seeds, |i| matches!(xs[i], SarcosScore::Scored(_)))
            ),
            field: at.field.to_string(),
            per_seed: xs.iter().map(json_of).collect(),
        })
    }
}

/// `offline.sarcos` of the report: why it was skipped, or each model's
/// score over seeds and the file they came from.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum SarcosOver {
    Skipped(String),
    Scored {
        #[serde(skip_serializing_if = "Option::is_none")]
        file: Option<String>,
        #[serde(flatten)]
        models: BTreeMap<String, Keyed<SarcosScoreOver>>,
    },
    Differ(Differ),
}

/// `offline` of the report.
#[derive(Clone, Debug, Serialize)]
pub struct OfflineOver {
    pub sim: BTreeMap<String, Keyed<SimScoreOver>>,
    pub sarcos: SarcosOver,
    pub reference: BTreeMap<String, Keyed<BTreeMap<String, Keyed<NmseOver>>>>,
}

/// The seeds' offline scores (`at.field` is `offline`); `skipped` says why
/// no seed scored on SARCOS, `file` names the SARCOS file they scored on.
pub fn offline_over(per_seed: &[&OfflineResult], at: At, skipped: Option<String>, file: Option<String>) -> OfflineOver {
    let sims: Vec<_> = per_seed.iter().map(|s| &s.sim).collect();
    let refs: Vec<_> = per_seed.iter().map(|s| &s.reference).collect();
    let field = format!("{}.sarcos", at.field);
    let sarcos_at = At { field: &field, ..at };
    let sarcos: Vec<_> = per_seed.iter().map(|s| s.sarcos.as_ref()).collect();
    let sarcos = match skipped {
        _ if sarcos.iter().all(Option::is_some) && !sarcos.is_empty() => SarcosOver::Scored {
            file,
            models: over_maps(&sarcos.iter().flatten().copied().collect::<Vec<_>>(), sarcos_at, |xs, at| {
                SarcosScoreOver::of(xs, at)
            }),
        },
        Some(why) if sarcos.iter().all(Option::is_none) => SarcosOver::Skipped(why),
        _ => SarcosOver::Differ(Differ {
            why: format!("scored on {} only", seeds_at(at.seeds, |i| sarcos[i].is_some())),
            field,
            per_seed: sarcos.iter().map(json_of).collect(),
        }),
    };
    OfflineOver {
        sim: over_maps(&sims, At { field: &format!("{}.sim", at.field), ..at }, SimScoreOver::of),
        sarcos,
        reference: over_maps(&refs, At { field: &format!("{}.reference", at.field), ..at }, |xs, at| {
            over_maps(xs, at, NmseOver::of)
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::over_seeds::Worse;
    use serde_json::json;

    const SEEDS: [u64; 2] = [7, 8];

    fn at() -> At<'static> {
        At { field: "offline", seeds: &SEEDS, worse: Worse::Larger }
    }

    fn nmse(x: f64) -> Nmse {
        Nmse { nmse_mean: x, nmse_per_joint: [x; NJ] }
    }

    fn seed(x: f64, picked: Option<&str>, sarcos: Option<SarcosScore>) -> OfflineResult {
        let mut sim = BTreeMap::new();
        sim.insert("gp".to_string(), SimScore { picked: picked.map(String::from), ..SimScore::plain(nmse(x)) });
        let mut reference = BTreeMap::new();
        reference.insert("circle".to_string(), BTreeMap::from([("gp".to_string(), nmse(2.0 * x))]));
        let sarcos = sarcos.map(|s| BTreeMap::from([("gp".to_string(), s)]));
        OfflineResult { sim, sarcos, reference }
    }

    #[test]
    fn scores_get_mean_std_and_worst_and_picks_stay_per_seed() {
        let (a, b) = (seed(1.0, Some("rbf"), None), seed(3.0, None, None));
        let v = json!(offline_over(&[&a, &b], at(), Some("skipped: none".into()), None));
        assert_eq!(v["sim"]["gp"]["nmse_mean"], 2.0);
        assert_eq!(v["sim"]["gp"]["nmse_mean_std"], 1.0);
        assert_eq!(v["sim"]["gp"]["nmse_mean_worst"], 3.0);
        assert_eq!(v["sim"]["gp"]["nmse_per_joint"][3], 2.0);
        assert!(v["sim"]["gp"].get("residual_nmse_mean").is_none(), "absent on every seed");
        assert_eq!(v["sim"]["gp"]["picked"], json!(["rbf", null]));
        assert_eq!(v["reference"]["circle"]["gp"]["nmse_mean_worst"], 6.0);
        assert_eq!(v["sarcos"], "skipped: none");
    }

    #[test]
    fn a_sarcos_entry_scored_on_some_seeds_only_is_named() {
        let a = seed(1.0, None, Some(SarcosScore::Scored(nmse(1.0))));
        let b = seed(1.0, None, Some(SarcosScore::NotScored("with memory".into())));
        let v = json!(offline_over(&[&a, &b], at(), None, Some("f.csv".into())));
        assert_eq!(v["sarcos"]["file"], "f.csv");
        assert_eq!(v["sarcos"]["gp"]["seeds_differ"], "scored on seed(s) 7 (of 2 seeds), not on the others");
        assert_eq!(v["sarcos"]["gp"]["field"], "offline.sarcos.gp");
        assert!(crate::eval::thresholds::lookup(&v, "sarcos.gp.nmse_mean").is_none());
        let c = seed(1.0, None, Some(SarcosScore::NotScored("with memory".into())));
        let v = json!(offline_over(&[&b, &c], at(), None, None));
        assert_eq!(v["sarcos"]["gp"], "with memory", "the same reason on every seed");
    }

    #[test]
    fn a_model_or_residual_score_one_seed_lacks_is_named() {
        let a = seed(1.0, None, None);
        let mut b = seed(1.0, None, None);
        b.sim.insert("tucker".into(), SimScore::plain(nmse(1.0)));
        let gp = b.sim.get_mut("gp").expect("gp");
        gp.residual_nmse_mean = Some(4.0);
        gp.residual_nmse_per_joint = Some([4.0; NJ]);
        let v = json!(offline_over(&[&a, &b], at(), Some("s".into()), None));
        assert_eq!(v["sim"]["tucker"]["seeds_differ"], "missing on seed(s) 7 (of 2 seeds)");
        assert_eq!(v["sim"]["gp"]["residual_nmse_mean"]["field"], "offline.sim.gp.residual_nmse_mean");
        assert_eq!(v["sim"]["gp"]["residual_nmse_per_joint"]["seeds_differ"], "missing on seed(s) 7 (of 2 seeds)");
        assert_eq!(v["sim"]["gp"]["nmse_mean"], 1.0);
    }
}
