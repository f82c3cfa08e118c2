//! The typed results of [`crate::eval::results`] aggregated over seeds:
//! every number becomes [`Agg`] — its mean over seeds with the population
//! standard deviation and the worst seed (written `<key>`, `<key>_std`,
//! `<key>_worst`; the largest value for errors, the smallest for
//! improvements) — and per-joint arrays their element-wise means. A
//! controller that diverged on any seed stays diverged, with the number of
//! seeds it diverged on. Nothing is substituted: where seeds differ in shape
//! (a number on some seeds and not on others, a controller or reference one
//! seed lacks, lists that differ) the value is [`Agg::Differ`], naming the
//! field and the seeds, which a gate reads as no number and names.

use std::collections::BTreeMap;

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;
use serde_json::Value;

use crate::control::Tracking;
use crate::data::NJ;
use crate::eval::coverage::Coverage;
use crate::eval::results::{ByController, Diverged, Improvement, Pooled, RefScore};

/// Which end of a number is the worst seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Worse {
    /// Errors: the largest value.
    Larger,
    /// Improvements: the smallest.
    Smaller,
}

/// One field over the seeds.
#[derive(Clone, Debug, PartialEq)]
pub enum Agg {
    /// A number on every seed.
    Stat { mean: f64, std: f64, worst: f64 },
    /// Present on every seed without a number (none left to compute it from).
    Null,
    /// Absent on every seed (the controller's role does not give it).
    Absent,
    /// The seeds differ: `field` (its path in the report), why, and each
    /// seed's value (null where it has none).
    Differ(Differ),
}

/// Where seeds' values differ in shape: the error a gate reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Differ {
    #[serde(rename = "seeds_differ")]
    pub why: String,
    pub field: String,
    pub per_seed: Vec<Value>,
}

/// A value as report.json writes it (null where it cannot be written):
/// what a [`Differ`] keeps of each seed.
pub(crate) fn json_of<T: Serialize + ?Sized>(x: &T) -> Value {
    serde_json::to_value(x).unwrap_or(Value::Null)
}

/// A field's value on one seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    Num(f64),
    Null,
    Absent,
}

/// A field that aggregates as one number.
pub trait ToCell {
    fn cell(&self) -> Cell;
}
impl ToCell for f64 {
    fn cell(&self) -> Cell {
        if self.is_finite() {
            Cell::Num(*self)
        } else {
            Cell::Null
        }
    }
}
impl ToCell for usize {
    fn cell(&self) -> Cell {
        Cell::Num(*self as f64)
    }
}
impl ToCell for u8 {
    fn cell(&self) -> Cell {
        Cell::Num(*self as f64)
    }
}
/// An optional ratio: None is absent (not given).
impl ToCell for Option<f64> {
    fn cell(&self) -> Cell {
        self.as_ref().map_or(Cell::Absent, ToCell::cell)
    }
}

/// The seeds (their numbers) at which `keep` holds.
pub(crate) fn seeds_at(seeds: &[u64], keep: impl Fn(usize) -> bool) -> String {
    let at: Vec<String> = seeds.iter().enumerate().filter(|(i, _)| keep(*i)).map(|(_, s)| s.to_string()).collect();
    format!("seed(s) {} (of {} seeds)", at.join(", "), seeds.len())
}

impl Agg {
    /// One field over the seeds (`seeds` names them, in the same order).
    pub fn of(cells: &[Cell], worse: Worse, field: &str, seeds: &[u64]) -> Agg {
        let nums: Vec<f64> = cells.iter().filter_map(|c| if let Cell::Num(x) = c { Some(*x) } else { None }).collect();
        if cells.is_empty() {
            return Agg::Absent;
        }
        if nums.len() == cells.len() {
            let m = nums.iter().sum::<f64>() / nums.len() as f64;
            let std = (nums.iter().map(|x| (x - m).powi(2)).sum::<f64>() / nums.len() as f64).sqrt();
            let worst = match worse {
                Worse::Smaller => nums.iter().copied().fold(f64::INFINITY, f64::min),
                Worse::Larger => nums.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            };
            return Agg::Stat { mean: m, std, worst };
        }
        if cells.iter().all(|c| *c == Cell::Absent) {
            return Agg::Absent;
        }
        if cells.iter().all(|c| *c == Cell::Null) {
            return Agg::Null;
        }
        let why = if cells.contains(&Cell::Absent) {
            format!("missing on {}", seeds_at(seeds, |i| cells[i] == Cell::Absent))
        } else {
            format!("not a number on {}", seeds_at(seeds, |i| !matches!(cells[i], Cell::Num(_))))
        };
        let per_seed = cells
            .iter()
            .map(|c| match c {
                Cell::Num(x) => serde_json::json!(x),
                _ => Value::Null,
            })
            .collect();
        Agg::Differ(Differ { why, field: field.to_string(), per_seed })
    }

    /// The mean, when every seed has the number.
    pub fn mean(&self) -> Option<f64> {
        match self {
            Agg::Stat { mean, .. } => Some(*mean),
            _ => None,
        }
    }

    /// Writes `key` (the mean) and `key_worst` of a number, what it is where
    /// it is no number, nothing where it is absent (the verdict's entries).
    pub(crate) fn write_mean_worst<M: SerializeMap>(&self, key: &str, m: &mut M) -> Result<(), M::Error> {
        match self {
            Agg::Stat { mean, worst, .. } => {
                m.serialize_entry(key, mean)?;
                m.serialize_entry(&format!("{key}_worst"), worst)
            }
            Agg::Null => m.serialize_entry(key, &Value::Null),
            Agg::Absent => Ok(()),
            Agg::Differ(d) => m.serialize_entry(key, d),
        }
    }

    /// Writes `key` (and `key_std`, `key_worst` for a number) into a map.
    pub(crate) fn write<M: SerializeMap>(&self, key: &str, m: &mut M) -> Result<(), M::Error> {
        match self {
            Agg::Stat { mean, std, worst } => {
                m.serialize_entry(key, mean)?;
                m.serialize_entry(&format!("{key}_std"), std)?;
                m.serialize_entry(&format!("{key}_worst"), worst)
            }
            Agg::Null => m.serialize_entry(key, &Value::Null),
            Agg::Absent => Ok(()),
            Agg::Differ(d) => m.serialize_entry(key, d),
        }
    }
}

/// A number written as a value of its own (an array's element, a bound of
/// the verdict): its mean alone, null where it has none.
impl Serialize for Agg {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Agg::Stat { mean, .. } => s.serialize_f64(*mean),
            Agg::Null | Agg::Absent => s.serialize_none(),
            Agg::Differ(d) => d.serialize(s),
        }
    }
}

/// What the aggregation of one struct is told: its path and the seeds.
#[derive(Clone, Copy)]
pub struct At<'a> {
    pub field: &'a str,
    pub seeds: &'a [u64],
    pub worse: Worse,
}

impl At<'_> {
    pub(crate) fn agg(&self, name: &str, cells: Vec<Cell>) -> Agg {
        Agg::of(&cells, self.worse, &format!("{}.{name}", self.field), self.seeds)
    }
}

/// Element-wise mean of per-joint arrays.
pub(crate) fn mean_arrays(xs: &[&[f64; NJ]]) -> [f64; NJ] {
    std::array::from_fn(|j| xs.iter().map(|a| a[j]).sum::<f64>() / xs.len().max(1) as f64)
}

/// [`Tracking`] over seeds.
#[derive(Clone, Debug)]
pub struct TrackingOver {
    pub rmse_rad: Agg,
    pub rmse_rad_per_joint: [f64; NJ],
    pub max_abs_rad: Agg,
    pub ee_rmse_mm: Agg,
    pub ee_max_mm: Agg,
    pub rms_command_nm: Agg,
    pub rms_command_nm_per_joint: [f64; NJ],
    pub feedforward_share: Agg,
    pub ticks: Agg,
    pub saturated_fraction: Agg,
}

impl TrackingOver {
    pub fn of(ts: &[&Tracking], at: At) -> TrackingOver {
        let c = |f: &dyn Fn(&Tracking) -> Cell, name: &str| at.agg(name, ts.iter().map(|t| f(t)).collect());
        TrackingOver {
            rmse_rad: c(&|t| t.rmse_rad.cell(), "rmse_rad"),
            rmse_rad_per_joint: mean_arrays(&ts.iter().map(|t| &t.rmse_rad_per_joint).collect::<Vec<_>>()),
            max_abs_rad: c(&|t| t.max_abs_rad.cell(), "max_abs_rad"),
            ee_rmse_mm: c(&|t| t.ee_rmse_mm.cell(), "ee_rmse_mm"),
            ee_max_mm: c(&|t| t.ee_max_mm.cell(), "ee_max_mm"),
            rms_command_nm: c(&|t| t.rms_command_nm.cell(), "rms_command_nm"),
            rms_command_nm_per_joint: mean_arrays(&ts.iter().map(|t| &t.rms_command_nm_per_joint).collect::<Vec<_>>()),
            feedforward_share: c(&|t| t.feedforward_share.cell(), "feedforward_share"),
            ticks: c(&|t| t.ticks.cell(), "ticks"),
            saturated_fraction: c(&|t| t.saturated_fraction.cell(), "saturated_fraction"),
        }
    }

    fn write<M: SerializeMap>(&self, m: &mut M) -> Result<(), M::Error> {
        self.rmse_rad.write("rmse_rad", m)?;
        m.serialize_entry("rmse_rad_per_joint", &self.rmse_rad_per_joint)?;
        self.max_abs_rad.write("max_abs_rad", m)?;
        self.ee_rmse_mm.write("ee_rmse_mm", m)?;
        self.ee_max_mm.write("ee_max_mm", m)?;
        self.rms_command_nm.write("rms_command_nm", m)?;
        m.serialize_entry("rms_command_nm_per_joint", &self.rms_command_nm_per_joint)?;
        self.feedforward_share.write("feedforward_share", m)?;
        self.ticks.write("ticks", m)?;
        self.saturated_fraction.write("saturated_fraction", m)
    }
}

/// A closed loop (per reference or pooled) over seeds.
#[derive(Clone, Debug)]
pub enum LoopOver {
    Tracked {
        tracking: Box<TrackingOver>,
        lost: Agg,
        /// Pooled only: the lost references (one list when every seed lost
        /// the same, else Differ with each seed's) and the RMSE without them.
        lost_references: Option<Keyed<Vec<String>>>,
        rmse_rad_kept: Option<Agg>,
    },
    /// Diverged on the seeds `on` (their numbers): the first such seed's divergence.
    Diverged { first: Diverged, on: Vec<u64> },
}

impl LoopOver {
    pub fn rmse_rad(&self) -> Option<f64> {
        match self {
            LoopOver::Tracked { tracking, .. } => tracking.rmse_rad.mean(),
            LoopOver::Diverged { .. } => None,
        }
    }
    pub fn is_diverged(&self) -> bool {
        matches!(self, LoopOver::Diverged { .. })
    }

    /// Diverged, when any seed (of `seeds`, in order) diverged: the first one's divergence and which.
    fn diverged_on<'a>(per_seed: impl Iterator<Item = Option<&'a Diverged>>, seeds: &[u64]) -> Option<LoopOver> {
        let on: Vec<(&Diverged, u64)> = per_seed.zip(seeds).filter_map(|(d, id)| Some((d?, *id))).collect();
        let (first, _) = on.first()?;
        Some(LoopOver::Diverged { first: (*first).clone(), on: on.iter().map(|d| d.1).collect() })
    }

    pub fn of_refs(seeds: &[&RefScore], at: At) -> LoopOver {
        if let Some(d) = LoopOver::diverged_on(seeds.iter().map(|s| s.diverged()), at.seeds) {
            return d;
        }
        let (ts, lost): (Vec<&Tracking>, Vec<Cell>) = seeds
            .iter()
            .filter_map(
                |s| if let RefScore::Tracked { tracking, lost } = s { Some((tracking, lost.cell())) } else { None },
            )
            .unzip();
        LoopOver::Tracked {
            tracking: Box::new(TrackingOver::of(&ts, at)),
            lost: at.agg("lost", lost),
            lost_references: None,
            rmse_rad_kept: None,
        }
    }

    pub fn of_pooled(seeds: &[&Pooled], at: At) -> LoopOver {
        if let Some(d) = LoopOver::diverged_on(seeds.iter().map(|s| s.diverged()), at.seeds) {
            return d;
        }
        let tracked: Vec<(&Tracking, usize, &Vec<String>, Option<f64>)> = seeds
            .iter()
            .filter_map(|s| match s {
                Pooled::Tracked { tracking, lost, lost_references, rmse_rad_kept } => {
                    Some((tracking, *lost, lost_references, *rmse_rad_kept))
                }
                Pooled::Diverged(_) => None,
            })
            .collect();
        let lists: Vec<&Vec<String>> = tracked.iter().map(|t| t.2).collect();
        let lost_references = same_list(&lists, &format!("{}.lost_references", at.field), at.seeds);
        let kept: Vec<Cell> = tracked.iter().map(|t| t.3.map_or(Cell::Null, Cell::Num)).collect();
        LoopOver::Tracked {
            tracking: Box::new(TrackingOver::of(&tracked.iter().map(|t| t.0).collect::<Vec<_>>(), at)),
            lost: at.agg("lost", tracked.iter().map(|t| t.1.cell()).collect()),
            lost_references: Some(lost_references),
            rmse_rad_kept: Some(at.agg("rmse_rad_kept", kept)),
        }
    }
}

impl Serialize for LoopOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        match self {
            LoopOver::Diverged { first, on } => {
                m.serialize_entry("diverged", &first.diverged)?;
                m.serialize_entry("message", &first.message)?;
                if let Some(at) = first.diverged_at_s {
                    m.serialize_entry("diverged_at_s", &at)?;
                }
                if let Some(n) = first.ticks_completed {
                    m.serialize_entry("ticks_completed", &n)?;
                }
                m.serialize_entry("seeds_diverged", &on.len())?;
                m.serialize_entry("diverged_on_seeds", on)?;
            }
            LoopOver::Tracked { tracking, lost, lost_references, rmse_rad_kept } => {
                tracking.write(&mut m)?;
                lost.write("lost", &mut m)?;
                if let Some(l) = lost_references {
                    m.serialize_entry("lost_references", l)?;
                }
                if let Some(k) = rmse_rad_kept {
                    k.write("rmse_rad_kept", &mut m)?;
                }
            }
        }
        m.end()
    }
}

/// Declares the aggregate of a struct whose every field is a [`ToCell`]
/// number: one [`Agg`] per field, written under the field's name.
macro_rules! numbers_over {
    ($(#[$doc:meta])* $seed:ident => $over:ident { $($f:ident),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Debug)]
        pub struct $over { $(pub $f: Agg,)* }

        impl $over {
            pub fn of(seeds: &[&$seed], at: At) -> $over {
                $over { $($f: at.agg(stringify!($f), seeds.iter().map(|s| s.$f.cell()).collect()),)* }
            }
        }

        impl Serialize for $over {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut m = s.serialize_map(None)?;
                $(self.$f.write(stringify!($f), &mut m)?;)*
                m.end()
            }
        }
    };
}

/// A kept ratio: None (not given), Some(None) (none left), Some(Some(x)).
impl ToCell for Option<Option<f64>> {
    fn cell(&self) -> Cell {
        match self {
            None => Cell::Absent,
            Some(None) => Cell::Null,
            Some(Some(x)) => x.cell(),
        }
    }
}

numbers_over! {
    /// [`Improvement`] over seeds (the smallest ratio is the worst seed).
    Improvement => ImprovementOver {
        over_pd, over_gravity, over_rigid_body, over_rigid_body_friction, over_rigid_body_identified,
        over_best_model_based, over_base, oracle_ratio, static_headroom_share,
        over_best_model_based_median, over_best_model_based_geomean, over_best_model_based_kept,
        over_rigid_body_identified_median, over_rigid_body_identified_geomean, over_rigid_body_identified_kept,
    }
}

numbers_over! {
    /// [`Coverage`] over seeds.
    Coverage => CoverageOver {
        nn_distance_median, nn_distance_p95, held_out_median, held_out_p95, speed_ratio, acceleration_ratio, samples,
    }
}

/// A keyed entry over seeds: the aggregate, or where some seed lacks the key.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum Keyed<A> {
    Over(A),
    Differ(Differ),
}

impl<A> Keyed<A> {
    pub fn get(&self) -> Option<&A> {
        match self {
            Keyed::Over(a) => Some(a),
            Keyed::Differ(_) => None,
        }
    }
}

/// Maps over seeds, key by key: a key some seed lacks is [`Keyed::Differ`].
pub fn over_maps<T: Serialize, A>(
    maps: &[&BTreeMap<String, T>],
    at: At,
    f: impl Fn(&[&T], At) -> A,
) -> BTreeMap<String, Keyed<A>> {
    let mut keys: Vec<&String> = maps.iter().flat_map(|m| m.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .map(|k| {
            let field = format!("{}.{k}", at.field);
            let vs: Vec<Option<&T>> = maps.iter().map(|m| m.get(k)).collect();
            let entry = if vs.iter().all(Option::is_some) {
                Keyed::Over(f(&vs.iter().flatten().copied().collect::<Vec<_>>(), At { field: &field, ..at }))
            } else {
                let why = format!("missing on {}", seeds_at(at.seeds, |i| vs[i].is_none()));
                let per_seed = vs.iter().map(json_of).collect();
                Keyed::Differ(Differ { why, field, per_seed })
            };
            (k.clone(), entry)
        })
        .collect()
}

/// The same list on every seed, or where they differ (naming the seeds).
pub fn same_list(lists: &[&Vec<String>], field: &str, seeds: &[u64]) -> Keyed<Vec<String>> {
    let Some(first) = lists.first() else { return Keyed::Over(Vec::new()) };
    if lists.iter().all(|l| l == first) {
        return Keyed::Over((*first).clone());
    }
    Keyed::Differ(Differ {
        why: format!("differs from the first seed's on {}", seeds_at(seeds, |i| lists[i] != *first)),
        field: field.to_string(),
        per_seed: lists.iter().map(|l| serde_json::json!(l)).collect(),
    })
}

/// `tracking` (or `tracking_named`, `tracking_shifted`) over seeds.
pub fn pooled_over(seeds: &[&ByController<Pooled>], at: At) -> BTreeMap<String, Keyed<LoopOver>> {
    over_maps(seeds, at, LoopOver::of_pooled)
}

/// `improvement` (or `_named`, `_shifted`) over seeds.
pub fn improvement_over(seeds: &[&ByController<Improvement>], at: At) -> BTreeMap<String, Keyed<ImprovementOver>> {
    over_maps(seeds, At { worse: Worse::Smaller, ..at }, ImprovementOver::of)
}

/// `tracking_by_reference` over seeds.
pub fn by_reference_over(
    seeds: &[&crate::eval::results::ByReference],
    at: At,
) -> BTreeMap<String, Keyed<BTreeMap<String, Keyed<LoopOver>>>> {
    over_maps(seeds, at, |per_ref, at| over_maps(per_ref, at, LoopOver::of_refs))
}

/// `coverage` over seeds.
pub fn coverage_over(seeds: &[&BTreeMap<String, Coverage>], at: At) -> BTreeMap<String, Keyed<CoverageOver>> {
    over_maps(seeds, at, CoverageOver::of)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracking(rmse: f64) -> Tracking {
        Tracking {
            rmse_rad: rmse,
            rmse_rad_per_joint: [rmse; NJ],
            max_abs_rad: 2.0 * rmse,
            ee_rmse_mm: 1.0,
            ee_max_mm: 2.0,
            rms_command_nm: 3.0,
            rms_command_nm_per_joint: [3.0; NJ],
            feedforward_share: 0.5,
            ticks: 100,
            saturated_fraction: 0.0,
        }
    }

    fn pooled(rmse: f64, lost: &[&str], kept: Option<f64>) -> Pooled {
        Pooled::Tracked {
            tracking: tracking(rmse),
            lost: lost.len(),
            lost_references: lost.iter().map(|s| s.to_string()).collect(),
            rmse_rad_kept: kept,
        }
    }

    const SEEDS: [u64; 2] = [301, 302];

    fn at(field: &str) -> At<'_> {
        At { field, seeds: &SEEDS, worse: Worse::Larger }
    }

    #[test]
    fn numbers_get_mean_std_and_worst_by_direction() {
        let (a, b) = (pooled(1.0, &[], Some(1.0)), pooled(3.0, &[], Some(3.0)));
        let v = serde_json::to_value(LoopOver::of_pooled(&[&a, &b], at("tracking.gp"))).unwrap();
        assert_eq!(v["rmse_rad"], 2.0);
        assert_eq!(v["rmse_rad_std"], 1.0);
        assert_eq!(v["rmse_rad_worst"], 3.0);
        assert_eq!(v["rmse_rad_per_joint"][3], 2.0, "per-joint arrays element-wise");
        assert_eq!(v["lost_references"], serde_json::json!([]));
        let imp = |x: f64| Improvement { over_pd: Some(x), ..Improvement::default() };
        let i =
            serde_json::to_value(ImprovementOver::of(&[&imp(2.0), &imp(4.0)], At { worse: Worse::Smaller, ..at("i") }))
                .unwrap();
        assert_eq!(i["over_pd_worst"], 2.0, "the smallest ratio is the worst seed");
        assert!(i.get("over_base").is_none(), "a ratio no seed has stays absent");
    }

    #[test]
    fn a_divergence_on_any_seed_is_kept_with_its_count() {
        let d = Pooled::Diverged(Diverged {
            diverged: true,
            message: "m".into(),
            diverged_at_s: None,
            ticks_completed: None,
        });
        let v =
            serde_json::to_value(LoopOver::of_pooled(&[&pooled(1.0, &[], Some(1.0)), &d], at("tracking.gp"))).unwrap();
        assert_eq!(v["diverged"], true);
        assert_eq!(v["seeds_diverged"], 1);
        assert_eq!(v["diverged_on_seeds"], serde_json::json!([302]), "which seed, by number");
        assert!(v.get("rmse_rad").is_none(), "no mean of the seed that tracked");
        // a gate over it fails and says which seed
        let spec: crate::eval::thresholds::ThresholdSpec =
            toml::from_str("metric = \"tracking.gp.rmse_rad_worst\"\nmax = 1.0").unwrap();
        let (res, pass) =
            crate::eval::thresholds::check_thresholds(&[spec], &serde_json::json!({ "tracking": { "gp": v } }));
        assert!(!pass);
        assert_eq!(res[0].note, "controller diverged on seed(s) 302: m", "{res:?}");
    }

    #[test]
    fn seeds_that_differ_are_named_with_the_field_not_substituted() {
        // the same number of lost references, different ones: the old
        // aggregation kept the first seed's list
        let (a, b) = (pooled(1.0, &["circle"], Some(1.0)), pooled(1.0, &["figure8"], None));
        let v = serde_json::to_value(LoopOver::of_pooled(&[&a, &b], at("tracking.gp"))).unwrap();
        assert_eq!(v["lost_references"]["field"], "tracking.gp.lost_references");
        assert_eq!(v["lost_references"]["seeds_differ"], "differs from the first seed's on seed(s) 302 (of 2 seeds)");
        assert_eq!(v["lost_references"]["per_seed"], serde_json::json!([["circle"], ["figure8"]]));
        assert_eq!(v["rmse_rad_kept"]["seeds_differ"], "not a number on seed(s) 302 (of 2 seeds)");
        assert_eq!(v["rmse_rad_kept"]["field"], "tracking.gp.rmse_rad_kept");
        assert!(v.get("rmse_rad_kept_std").is_none());
        // a controller one seed lacks
        let m1: ByController<Pooled> = [("gp".to_string(), a.clone()), ("pd".to_string(), a.clone())].into();
        let m2: ByController<Pooled> = [("gp".to_string(), a)].into();
        let o = serde_json::to_value(pooled_over(&[&m1, &m2], at("tracking"))).unwrap();
        assert_eq!(o["pd"]["seeds_differ"], "missing on seed(s) 302 (of 2 seeds)");
        assert_eq!(o["pd"]["field"], "tracking.pd");
        assert_eq!(o["gp"]["rmse_rad"], 1.0);
        // a gate over such a metric finds no number
        assert!(crate::eval::thresholds::lookup(&o, "pd.rmse_rad").is_none());
    }
}
