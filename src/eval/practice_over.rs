//! The practice section over seeds (`practice` of report.json): per learner,
//! each point of the curve and each summary as [`Agg`] — mean, `_std` and
//! `_worst` over seeds (the largest error or change, the smallest
//! improvement) — by the rules of [`crate::eval::over_seeds`]: a point or
//! a summary some seed lacks (its practice stopped, its loop diverged) is
//! [`Agg::Differ`] naming the field and the seeds, never the others' mean,
//! and a gate over it fails saying so. `runs_to_beat_best_model_based` is
//! the worst seed's count (null when some seed never beat the baseline),
//! each seed's beside it; `stopped` lists why each seed that stopped did.

use std::collections::BTreeMap;

use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;

use crate::eval::over_seeds::{over_maps, same_list, seeds_at, Agg, At, Cell, Differ, Keyed, ToCell, Worse};
use crate::eval::results::{PracticePoint, PracticeResult, Practised};

/// One point of the curve over seeds.
#[derive(Clone, Debug)]
pub struct PointOver {
    pub after_runs: usize,
    pub rows_added: Agg,
    pub refit_s: Agg,
    pub rmse_rad: BTreeMap<String, Agg>,
    pub practised_rmse_rad: Agg,
    pub held_out_rmse_rad: Agg,
}

impl PointOver {
    /// Point `k` of every seed's curve (`None`: that seed's curve ended before it).
    fn of(k: usize, seeds: &[Option<&PracticePoint>], at: At) -> PointOver {
        let cells = |f: &dyn Fn(&PracticePoint) -> Cell| -> Vec<Cell> {
            seeds.iter().map(|p| p.map_or(Cell::Absent, f)).collect()
        };
        let mut refs: Vec<&String> = seeds.iter().flatten().flat_map(|p| p.rmse_rad.keys()).collect();
        refs.sort();
        refs.dedup();
        let field = format!("{}.rmse_rad", at.field);
        PointOver {
            after_runs: k,
            rows_added: at.agg("rows_added", cells(&|p| p.rows_added.cell())),
            refit_s: at.agg("refit_s", cells(&|p| p.refit_s.cell())),
            rmse_rad: refs
                .into_iter()
                .map(|r| {
                    let c = cells(&|p| p.rmse_rad.get(r).map_or(Cell::Absent, ToCell::cell));
                    (r.clone(), At { field: &field, ..at }.agg(r, c))
                })
                .collect(),
            practised_rmse_rad: at.agg("practised_rmse_rad", cells(&|p| p.practised_rmse_rad.cell())),
            held_out_rmse_rad: at.agg("held_out_rmse_rad", cells(&|p| p.held_out_rmse_rad.cell())),
        }
    }
}

impl Serialize for PointOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct Refs<'a>(&'a BTreeMap<String, Agg>);
        impl Serialize for Refs<'_> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut m = s.serialize_map(None)?;
                for (r, a) in self.0 {
                    a.write(r, &mut m)?;
                }
                m.end()
            }
        }
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("after_runs", &self.after_runs)?;
        self.rows_added.write("rows_added", &mut m)?;
        self.refit_s.write("refit_s", &mut m)?;
        m.serialize_entry("rmse_rad", &Refs(&self.rmse_rad))?;
        self.practised_rmse_rad.write("practised_rmse_rad", &mut m)?;
        self.held_out_rmse_rad.write("held_out_rmse_rad", &mut m)?;
        m.end()
    }
}

/// One learner's practice over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct PractisedOver {
    /// As long as the longest seed's curve.
    pub curve: Vec<PointOver>,
    /// The worst seed's count (None: some seed never beat the baseline).
    pub runs_to_beat_best_model_based: Option<usize>,
    pub runs_to_beat_best_model_based_per_seed: Vec<Option<usize>>,
    #[serde(flatten)]
    pub summaries: Summaries,
    /// "seed N: why" for each seed whose practice stopped early.
    pub stopped: Vec<String>,
}

/// The summaries of [`Practised`] over seeds.
#[derive(Clone, Debug)]
pub struct Summaries {
    pub improvement_over_best_model_based: Agg,
    pub practised_change: Agg,
    pub held_out_change: Agg,
}

impl Serialize for Summaries {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        self.improvement_over_best_model_based.write("improvement_over_best_model_based", &mut m)?;
        self.practised_change.write("practised_change", &mut m)?;
        self.held_out_change.write("held_out_change", &mut m)?;
        m.end()
    }
}

impl PractisedOver {
    pub fn of(seeds: &[&Practised], at: At) -> PractisedOver {
        let n = seeds.iter().map(|s| s.curve.len()).max().unwrap_or(0);
        let curve = (0..n)
            .map(|k| {
                let field = format!("{}.curve[{k}]", at.field);
                PointOver::of(k, &seeds.iter().map(|s| s.curve.get(k)).collect::<Vec<_>>(), At { field: &field, ..at })
            })
            .collect();
        let beats: Vec<Option<usize>> = seeds.iter().map(|s| s.runs_to_beat_best_model_based).collect();
        let larger = At { worse: Worse::Larger, ..at };
        PractisedOver {
            curve,
            runs_to_beat_best_model_based: beats
                .iter()
                .copied()
                .collect::<Option<Vec<_>>>()
                .and_then(|b| b.into_iter().max()),
            runs_to_beat_best_model_based_per_seed: beats,
            summaries: Summaries {
                improvement_over_best_model_based: At { worse: Worse::Smaller, ..at }.agg(
                    "improvement_over_best_model_based",
                    seeds.iter().map(|s| s.improvement_over_best_model_based.cell()).collect(),
                ),
                practised_change: larger
                    .agg("practised_change", seeds.iter().map(|s| s.practised_change.cell()).collect()),
                held_out_change: larger
                    .agg("held_out_change", seeds.iter().map(|s| s.held_out_change.cell()).collect()),
            },
            stopped: seeds
                .iter()
                .zip(at.seeds)
                .filter_map(|(s, id)| s.stopped.as_ref().map(|why| format!("seed {id}: {why}")))
                .collect(),
        }
    }
}

/// The practice section over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct PracticeOver {
    pub runs: usize,
    /// The practised and the held-out references (Differ: the seeds practised different ones).
    pub references: Keyed<Vec<String>>,
    pub held_out_references: Keyed<Vec<String>>,
    #[serde(flatten)]
    pub best_model_based: BestOver,
    #[serde(flatten)]
    pub learners: BTreeMap<String, Keyed<PractisedOver>>,
}

/// The best model-based RMSE on the practised references over seeds.
#[derive(Clone, Debug)]
pub struct BestOver(pub Agg);

impl Serialize for BestOver {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(None)?;
        self.0.write("best_model_based_rmse_rad", &mut m)?;
        m.end()
    }
}

/// `practice` over seeds: None when no seed practised; an error naming the
/// seeds when some did and some did not.
pub fn practice_over(seeds: &[Option<&PracticeResult>], ids: &[u64]) -> Result<Option<PracticeOver>, Differ> {
    if seeds.iter().all(Option::is_none) {
        return Ok(None);
    }
    let Some(seeds) = seeds.iter().copied().collect::<Option<Vec<&PracticeResult>>>() else {
        return Err(Differ {
            why: format!("no practice on {}", seeds_at(ids, |i| seeds[i].is_none())),
            field: "practice".into(),
            per_seed: seeds.iter().map(|s| serde_json::json!(s.is_some())).collect(),
        });
    };
    let at = At { field: "practice", seeds: ids, worse: Worse::Larger };
    let learners: Vec<&BTreeMap<String, Practised>> = seeds.iter().map(|s| &s.learners).collect();
    Ok(Some(PracticeOver {
        runs: seeds[0].runs,
        references: same_list(&seeds.iter().map(|s| &s.references).collect::<Vec<_>>(), "practice.references", ids),
        held_out_references: same_list(
            &seeds.iter().map(|s| &s.held_out_references).collect::<Vec<_>>(),
            "practice.held_out_references",
            ids,
        ),
        best_model_based: BestOver(
            at.agg("best_model_based_rmse_rad", seeds.iter().map(|s| s.best_model_based_rmse_rad.cell()).collect()),
        ),
        learners: over_maps(&learners, at, PractisedOver::of),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(k: usize, practised: Option<f64>) -> PracticePoint {
        PracticePoint {
            after_runs: k,
            rows_added: 100 * k,
            refit_s: 1.0,
            rmse_rad: [("figure8".to_string(), practised.unwrap_or(0.5))].into(),
            practised_rmse_rad: practised,
            held_out_rmse_rad: None,
        }
    }

    fn seed(curve: Vec<PracticePoint>, improvement: Option<f64>, stopped: Option<&str>) -> PracticeResult {
        let learned = Practised {
            runs_to_beat_best_model_based: Some(curve.len() - 1),
            improvement_over_best_model_based: improvement,
            practised_change: Some(-0.2),
            held_out_change: None,
            stopped: stopped.map(str::to_string),
            curve,
        };
        PracticeResult {
            runs: 2,
            references: vec!["figure8".into()],
            held_out_references: vec![],
            best_model_based_rmse_rad: 0.02,
            learners: [("linear".to_string(), learned)].into(),
        }
    }

    #[test]
    fn a_seed_whose_practice_stopped_fails_the_gates_instead_of_dropping_out() {
        let a = seed(vec![point(0, Some(0.03)), point(1, Some(0.02)), point(2, Some(0.01))], Some(1.5), None);
        let b = seed(vec![point(0, Some(0.05)), point(1, Some(0.04))], None, Some("practice run 2 diverged"));
        let g = serde_json::to_value(practice_over(&[Some(&a), Some(&b)], &[7, 8]).unwrap().unwrap()).unwrap();
        let l = &g["linear"];
        // the old aggregation cut the curve to the shortest seed's and
        // averaged what the other seeds had
        assert_eq!(l["curve"].as_array().unwrap().len(), 3, "{g}");
        assert_eq!(l["curve"][1]["practised_rmse_rad"], 0.03);
        assert_eq!(l["curve"][1]["practised_rmse_rad_worst"], 0.04);
        assert_eq!(l["curve"][2]["practised_rmse_rad"]["seeds_differ"], "missing on seed(s) 8 (of 2 seeds)");
        assert_eq!(l["curve"][2]["practised_rmse_rad"]["field"], "practice.linear.curve[2].practised_rmse_rad");
        assert_eq!(
            l["improvement_over_best_model_based"]["field"],
            "practice.linear.improvement_over_best_model_based"
        );
        assert!(l.get("improvement_over_best_model_based_worst").is_none(), "not the other seed's 1.5: {g}");
        assert_eq!(l["practised_change"], -0.2, "what every seed has is summarised");
        assert_eq!(l["runs_to_beat_best_model_based"], 2, "the worst seed's count");
        assert_eq!(l["stopped"], serde_json::json!(["seed 8: practice run 2 diverged"]));
        assert!(l["held_out_change"].is_null(), "none on every seed: null");
        assert_eq!(g["references"], serde_json::json!(["figure8"]));
        let mut other = a.clone();
        other.references = vec!["circle".into()];
        let d = serde_json::to_value(practice_over(&[Some(&a), Some(&other)], &[7, 8]).unwrap().unwrap()).unwrap();
        assert_eq!(d["references"]["seeds_differ"], "differs from the first seed's on seed(s) 8 (of 2 seeds)");
        for metric in [
            "practice.linear.improvement_over_best_model_based",
            "practice.linear.improvement_over_best_model_based_worst",
        ] {
            let spec: crate::eval::thresholds::ThresholdSpec =
                toml::from_str(&format!("metric = \"{metric}\"\nmin = 1.1")).unwrap();
            let (res, pass) = crate::eval::thresholds::check_thresholds(&[spec], &serde_json::json!({ "practice": g }));
            assert!(!pass, "{metric}");
            assert!(res[0].note.contains("missing on seed(s) 8"), "{metric}: {res:?}");
        }
        // with both seeds there, the worst is the smaller
        let c = seed(vec![point(0, Some(0.03)), point(1, Some(0.02)), point(2, Some(0.015))], Some(1.2), None);
        let g = serde_json::to_value(practice_over(&[Some(&a), Some(&c)], &[7, 8]).unwrap().unwrap()).unwrap();
        assert_eq!(g["linear"]["improvement_over_best_model_based_worst"], 1.2);
        assert_eq!(g["linear"]["curve"][2]["rmse_rad"]["figure8_worst"], 0.015);
        // a seed that did not practise at all
        assert!(practice_over(&[Some(&a), None], &[7, 8]).unwrap_err().why.contains("seed(s) 8"));
        assert!(practice_over(&[None, None], &[7, 8]).unwrap().is_none());
    }
}
