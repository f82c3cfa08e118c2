//! Phase 5 of a seed, along the evaluation references before any loop
//! runs: how far each reference lies from the training rows (`coverage`) and
//! each feedforward's accuracy along the named ones against the oracle's
//! command (`offline.reference`), each figure through its loop record
//! ([`crate::eval::loop_cache`]) when there is a cache.

use std::collections::BTreeMap;

use crate::control::{Feedforward, Posture};
use crate::data::metrics::variance_per_joint;
use crate::data::motion::Sampled;
use crate::data::{NIN, NJ};
use crate::eval::context::{Baselines, Fits, SeedContext, SeedData};
use crate::eval::coverage::{coverage, Coverage, TrainingCloud};
use crate::eval::loop_cache::{identity, through, Records, Source, What};
use crate::eval::loops::{controllers, loop_settings};
use crate::eval::results::Nmse;
use crate::eval::scores::nmse;
use crate::sim::plant::Plant;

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

/// Phase 5: how far each reference lies from the training rows, and each
/// feedforward's nMSE against the oracle's along the first `named` of them
/// (the named ones; drawn references get their coverage only).
pub struct Along {
    /// `coverage.<reference>`.
    pub coverage: BTreeMap<String, Coverage>,
    /// `offline.reference.<reference>.<model>`.
    pub feedforward: BTreeMap<String, BTreeMap<String, Nmse>>,
}

pub fn along_references(
    cx: &SeedContext,
    plant: &mut Plant,
    references: &[(String, Sampled)],
    named: usize,
    d: &SeedData,
    base: &Baselines,
    fits: &Fits,
) -> anyhow::Result<Along> {
    let ls = loop_settings(cx, d);
    let controllers = controllers(cx, base, fits);
    let records = Records::new(cx.plan.cache.as_ref(), plant, &ls);
    let ids: Vec<Option<[u8; 32]>> = controllers.iter().map(|(n, ff)| identity(n, ff, &fits.models)).collect();
    let mut sources = Vec::new();
    let cloud = TrainingCloud::new(&d.ds, d.train());
    // every other held-out row; their distances are the same for every reference
    let held: Vec<[f64; NIN]> =
        d.episodes.split.test.iter().step_by(2).map(|&i| d.ds.input(i).try_into().expect("21 inputs")).collect();
    let held_d = cloud.distances(&held);
    let mut cov = BTreeMap::new();
    let mut along = BTreeMap::new();
    for (i, (name, r)) in references.iter().enumerate() {
        let every = ((0.01 / r.dt).round() as usize).max(1); // 100 Hz, like the data
        cov.insert(name.clone(), coverage(&cloud, &reference_inputs(r, every), &held_d));
        if i < named {
            let by = (&controllers[..], &ids[..], records.as_ref(), &mut sources);
            along.insert(name.clone(), feedforward_accuracy(plant, r, by, ls.preview, ls.memory_every));
        }
    }
    crate::eval::loop_cache::say(cx, "offline.reference", sources.iter());
    Ok(Along { coverage: cov, feedforward: along })
}

/// The controllers with their identities, the loop records and where each figure came from.
type WithRecords<'c, 'a> =
    (&'c [(String, Feedforward<'a>)], &'c [Option<[u8; 32]>], Option<&'c Records<'c>>, &'c mut Vec<Source>);

/// Every feedforward but PD's, gravity's, ILC's and the oracle's along one
/// reference (with the loop's preview), against the oracle's command: what
/// each would command on a robot that tracked the reference exactly; each
/// through its loop record when there are records.
fn feedforward_accuracy(
    plant: &mut Plant,
    r: &Sampled,
    (controllers, ids, records, sources): WithRecords,
    preview: usize,
    memory_every: usize,
) -> BTreeMap<String, Nmse> {
    // the oracle's command and its variance, when a figure is not in its record
    let mut oracle: Option<(Vec<f64>, [f64; NJ])> = None;
    let (mut u, mut x, mut res) = ([0.0; NJ], [0.0; NIN], [0.0; NJ]);
    let mut a = BTreeMap::new();
    for ((name, ff), id) in controllers.iter().zip(ids) {
        if matches!(name.as_str(), "pd" | "gravity" | "oracle" | "ilc") {
            continue;
        }
        let score = through(records, (What::FeedforwardNmse, r, id.as_ref()), sources, || {
            let (oracle_ff, ovar) = oracle.get_or_insert_with(|| {
                let mut o = Vec::with_capacity(r.len() * NJ);
                let mut none = Feedforward::Oracle.fresh_memory(1);
                for k in 0..r.len() {
                    Feedforward::Oracle.at(plant, r, k, 0, Posture::Desired, None, &mut x, &mut res, &mut none, &mut u);
                    o.extend_from_slice(&u);
                }
                let v = variance_per_joint(&o);
                (o, v)
            });
            // the nominal model is the same with and without drift
            let mut pred = Vec::with_capacity(oracle_ff.len());
            let mut mem = ff.fresh_memory(memory_every);
            for k in 0..r.len() {
                // tracking exactly: the reference measured, the feedforward the whole command
                mem.observe(&r.q[k], &r.qd[k]);
                ff.at(plant, r, k, preview, Posture::Desired, None, &mut x, &mut res, &mut mem, &mut u);
                mem.send(&u);
                pred.extend_from_slice(&u);
            }
            nmse(&pred, oracle_ff, ovar)
        });
        a.insert(name.clone(), score);
    }
    a
}
