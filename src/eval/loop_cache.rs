//! Loop records: what the report keeps of one closed-loop rollout (its
//! tracking figures, or where and why it diverged; ILC's learning curve) and
//! of a feedforward along a reference (its nMSE against the oracle's,
//! `offline.reference`), stored in the fit cache's directory so that a run
//! whose inputs are those of an earlier one reads the figures instead of
//! simulating or predicting again.
//!
//! A rollout is a function of the plant, the reference, the loop's settings,
//! the feedforward and the code (`run_closed_loop` resets the plant first;
//! the feedback noise is seeded by the settings). A record's address is the
//! SHA-256 of all of them, each by content: the executable's own SHA-256
//! with the compiler, C library, CPU path and MuJoCo version (any rebuild
//! that changes a byte of it simulates anew); the arm and the plant's whole
//! configuration (physics, nominal description and its error draw) as Rust
//! writes them with `{:?}`, which spells every number so that it reads back
//! bit for bit; the loop settings likewise; every sample of the reference,
//! bit for bit; the controller's name and its feedforward: a fitted model by
//! the bytes of its model file, an identified model or friction compensation
//! by `{:?}`, ILC by its settings, lead and identified model. An external
//! model (ONNX) has no such identity here and always runs.
//!
//! The record holds its figures as the bits of each number and the SHA-256
//! of those, so a damaged record is caught; one that does not read, has
//! another address or fails its checksum is said and simulated anew, and
//! the record replaced. A changed learned-model setting thus reruns only that
//! model's loops; a changed gain, plant or reference reruns every loop it touches.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::control::ilc::IlcSection;
use crate::control::{tracking, Feedforward, LoopSettings, Rollout, Tracking};
use crate::data::motion::Sampled;
use crate::eval::records::{self, executable_sha256, hex};
use crate::eval::results::Nmse;
use crate::learn::cache::FitCache;
use crate::learn::FittedModel;
use crate::sim::arm::NJ;
use crate::sim::plant::Plant;

const FORMAT: u32 = 1;
const KIND: &str = "loops";

/// Where a rollout diverged: the time, MuJoCo's or the loop's message and the ticks it completed.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    pub at_s: f64,
    pub message: String,
    pub ticks: usize,
}

/// What the report keeps of one rollout.
#[derive(Clone, Debug)]
pub struct Reduced {
    pub outcome: Result<Tracking, Divergence>,
    /// ILC: the RMSE after each trial and the trial that diverged.
    pub curve: Option<(Vec<f64>, Option<usize>)>,
}

impl Reduced {
    /// A rollout along `r` reduced to its figures.
    pub fn of(ro: &Rollout, r: &Sampled, curve: Option<(Vec<f64>, Option<usize>)>) -> Reduced {
        let outcome = match &ro.diverged {
            Some((at, msg)) => Err(Divergence { at_s: *at, message: msg.clone(), ticks: ro.len() }),
            None => Ok(tracking(ro, r)),
        };
        Reduced { outcome, curve }
    }
}

/// The bits of a tracking's numbers, in field order, then its ticks.
fn tracking_bits(t: &Tracking) -> Vec<u64> {
    let mut v = vec![t.rmse_rad];
    v.extend(t.rmse_rad_per_joint);
    v.extend([t.max_abs_rad, t.ee_rmse_mm, t.ee_max_mm, t.rms_command_nm]);
    v.extend(t.rms_command_nm_per_joint);
    v.extend([t.feedforward_share, t.saturated_fraction]);
    let mut b: Vec<u64> = v.into_iter().map(f64::to_bits).collect();
    b.push(t.ticks as u64);
    b
}

/// 2 NJ + 7 numbers and the ticks.
const TRACKING_WORDS: usize = 2 * NJ + 8;

fn tracking_of(b: &[u64]) -> Option<Tracking> {
    if b.len() != TRACKING_WORDS {
        return None;
    }
    let f = |i: usize| f64::from_bits(b[i]);
    let joints = |at: usize| -> [f64; NJ] { std::array::from_fn(|j| f(at + j)) };
    Some(Tracking {
        rmse_rad: f(0),
        rmse_rad_per_joint: joints(1),
        max_abs_rad: f(NJ + 1),
        ee_rmse_mm: f(NJ + 2),
        ee_max_mm: f(NJ + 3),
        rms_command_nm: f(NJ + 4),
        rms_command_nm_per_joint: joints(NJ + 5),
        feedforward_share: f(2 * NJ + 5),
        saturated_fraction: f(2 * NJ + 6),
        ticks: usize::try_from(b[TRACKING_WORDS - 1]).ok()?,
    })
}

/// A record's figures, every number as its bits: a tracking's (none where
/// the rollout diverged) or an nMSE's numbers, where it diverged, ILC's curve.
#[derive(Debug, Serialize, Deserialize, PartialEq)]
pub struct Figures {
    numbers: Vec<u64>,
    diverged: Option<(u64, String, usize)>,
    curve: Option<(Vec<u64>, Option<usize>)>,
}

impl Figures {
    /// Figures of numbers alone (no divergence, no curve).
    pub(crate) fn of_numbers(numbers: Vec<u64>) -> Figures {
        Figures { numbers, diverged: None, curve: None }
    }

    /// The numbers of figures that hold numbers alone.
    pub(crate) fn numbers_only(&self) -> Option<&[u64]> {
        (self.diverged.is_none() && self.curve.is_none()).then_some(&self.numbers[..])
    }

    fn sha256(&self) -> String {
        hex(&Sha256::digest(serde_json::to_vec(self).expect("figures serialise")))
    }
}

/// What a record keeps, written as [`Figures`] and read back bit for bit.
pub trait Recorded: Sized {
    fn figures(&self) -> Figures;
    /// None: figures of another shape.
    fn of_figures(f: &Figures) -> Option<Self>;
}

impl Recorded for Reduced {
    fn figures(&self) -> Figures {
        let (numbers, diverged) = match &self.outcome {
            Ok(t) => (tracking_bits(t), None),
            Err(d) => (Vec::new(), Some((d.at_s.to_bits(), d.message.clone(), d.ticks))),
        };
        let curve = self.curve.as_ref().map(|(c, d)| (c.iter().map(|x| x.to_bits()).collect(), *d));
        Figures { numbers, diverged, curve }
    }

    fn of_figures(f: &Figures) -> Option<Reduced> {
        let outcome = match &f.diverged {
            None => Ok(tracking_of(&f.numbers)?),
            Some((at, message, ticks)) if f.numbers.is_empty() => {
                Err(Divergence { at_s: f64::from_bits(*at), message: message.clone(), ticks: *ticks })
            }
            Some(_) => return None,
        };
        let curve = f.curve.as_ref().map(|(c, d)| (c.iter().map(|x| f64::from_bits(*x)).collect(), *d));
        Some(Reduced { outcome, curve })
    }
}

impl Recorded for Nmse {
    fn figures(&self) -> Figures {
        let numbers = std::iter::once(self.nmse_mean).chain(self.nmse_per_joint).map(f64::to_bits).collect();
        Figures { numbers, diverged: None, curve: None }
    }

    fn of_figures(f: &Figures) -> Option<Nmse> {
        let ok = f.numbers.len() == NJ + 1 && f.diverged.is_none() && f.curve.is_none();
        ok.then(|| Nmse {
            nmse_mean: f64::from_bits(f.numbers[0]),
            nmse_per_joint: std::array::from_fn(|j| f64::from_bits(f.numbers[1 + j])),
        })
    }
}

#[derive(Serialize, Deserialize)]
struct Entry {
    format: u32,
    address: String,
    /// SHA-256 of the executable that wrote it (what `harness cache prune` keeps).
    executable: String,
    figures: Figures,
    figures_sha256: String,
}

/// Where a rollout's figures came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// No record can be kept (no cache, an external model).
    Uncached,
    /// Read from its record.
    Cached,
    /// Simulated now; `stored` says whether the record was written, and if not why.
    Run { stored: Result<(), String> },
    /// The record was unusable (why); simulated now and the record replaced.
    Rerun { why: String, stored: Result<(), String> },
}

/// The loop records of one plant and loop: the address's common part.
pub struct Records<'a> {
    cache: &'a FitCache,
    exe: &'static str,
    head: Sha256,
    /// The records' directory under the cache ([`records::KINDS`]).
    kind: &'static str,
}

impl<'a> Records<'a> {
    /// Records for rollouts on `plant` with `settings` (None without a cache
    /// or when the executable cannot be read).
    pub fn new(cache: Option<&'a FitCache>, plant: &Plant, settings: &LoopSettings) -> Option<Records<'a>> {
        let (cache, exe) = (cache?, executable_sha256()?);
        let mut head = records::prelude(b"harness loop record\n", FORMAT, exe, cache);
        for part in [
            plant.model_sha256().to_string(),
            format!("{:?}", plant.arm()),
            format!("{:?}", plant.config()),
            format!("{settings:?}"),
        ] {
            head.update((part.len() as u64).to_le_bytes());
            head.update(part.as_bytes());
        }
        Some(Records { cache, exe, head, kind: KIND })
    }

    /// Records of `kind` whose addresses start with `what` and the code's
    /// identity alone (no plant or loop): the identification records.
    pub fn plain(cache: Option<&'a FitCache>, kind: &'static str, what: &[u8]) -> Option<Records<'a>> {
        let (cache, exe) = (cache?, executable_sha256()?);
        Some(Records { cache, exe, head: records::prelude(what, FORMAT, exe, cache), kind })
    }

    /// The address of a record keyed by `key` alone (after the common part).
    pub fn address_of(&self, key: &[u8]) -> String {
        let mut h = self.head.clone();
        h.update(key);
        hex(&h.finalize())
    }

    /// The figures at `addr`: None when there is no record, why when it cannot be used.
    pub fn read<T: Recorded>(&self, addr: &str) -> Result<Option<T>, String> {
        let path = records::path(&self.cache.dir, self.kind, addr);
        let why = match records::read::<Entry>(&path).map_err(|w| format!("{w}: {}", path.display()))? {
            Some(e) if e.format == FORMAT && e.address == addr => {
                match (e.figures.sha256() == e.figures_sha256, T::of_figures(&e.figures)) {
                    (true, Some(r)) => return Ok(Some(r)),
                    (false, _) => "checksum mismatch",
                    (true, None) => "figures of another shape",
                }
            }
            Some(_) => "another format or address",
            None => return Ok(None),
        };
        Err(format!("{why}: {}", path.display()))
    }

    /// Stores `value`'s figures at `addr`.
    pub fn write<T: Recorded>(&self, addr: &str, value: &T) -> Result<(), String> {
        let figures = value.figures();
        let entry = Entry {
            format: FORMAT,
            address: addr.to_string(),
            executable: self.exe.to_string(),
            figures_sha256: figures.sha256(),
            figures,
        };
        records::store(&records::path(&self.cache.dir, self.kind, addr), &entry)
    }

    /// The address of `what` (a rollout, a feedforward's nMSE along the
    /// reference) of `controller` (its [`identity`]) along `r`.
    pub fn address(&self, what: What, r: &Sampled, controller: &[u8; 32]) -> String {
        let mut h = self.head.clone();
        h.update(what.key());
        h.update(reference_sha256(r));
        h.update(controller);
        hex(&h.finalize())
    }

    /// The figures at `addr`, else `run`'s, stored under it.
    pub fn recorded<T: Recorded>(&self, addr: &str, run: impl FnOnce() -> T) -> (T, Source) {
        let unusable = match self.read::<T>(addr) {
            Ok(Some(r)) => return (r, Source::Cached),
            Ok(None) => None,
            Err(why) => Some(why),
        };
        let value = run();
        let stored = self.write(addr, &value);
        let source = match unusable {
            None => Source::Run { stored },
            Some(why) => Source::Rerun { why, stored },
        };
        (value, source)
    }
}

/// What a record holds the figures of.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum What {
    /// A closed-loop rollout's ([`Reduced`]).
    Rollout,
    /// A feedforward's nMSE against the oracle's along the reference, tracked exactly (`offline.reference`).
    FeedforwardNmse,
}

impl What {
    fn key(self) -> &'static [u8] {
        match self {
            What::Rollout => b"rollout\n",
            What::FeedforwardNmse => b"feedforward nmse\n",
        }
    }
}

/// SHA-256 of every sample of a reference, bit for bit.
fn reference_sha256(r: &Sampled) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(r.dt.to_bits().to_le_bytes());
    h.update((r.len() as u64).to_le_bytes());
    for k in 0..r.len() {
        for x in r.q[k].iter().chain(&r.qd[k]).chain(&r.qdd[k]) {
            h.update(x.to_bits().to_le_bytes());
        }
    }
    for e in &r.ee {
        for x in e {
            h.update(x.to_bits().to_le_bytes());
        }
    }
    h.finalize().into()
}

/// The identity of controller `name` with feedforward `ff` (None: it has
/// none here, an external model or ILC's per-tick correction). A fitted
/// model must be the one `models` (a seed's [`crate::eval::context::Fits::models`]) holds under that name.
pub fn identity(name: &str, ff: &Feedforward, models: &[(String, FittedModel)]) -> Option<[u8; 32]> {
    let model = |m: &dyn crate::learn::Predictor| -> Option<Vec<u8>> {
        let (_, fm) = models.iter().find(|(n, _)| n == name)?;
        std::ptr::addr_eq(m as *const dyn crate::learn::Predictor, fm as *const FittedModel)
            .then(|| crate::learn::file::to_bytes(fm))
    };
    let what: Vec<u8> = match ff {
        Feedforward::None => b"pd".to_vec(),
        Feedforward::Gravity => b"gravity".to_vec(),
        Feedforward::RigidBody => b"rigid_body".to_vec(),
        Feedforward::Oracle => b"oracle".to_vec(),
        Feedforward::StaticOracle => b"static_oracle".to_vec(),
        Feedforward::RigidBodyFriction(f) => format!("rigid_body_friction {f:?}").into_bytes(),
        Feedforward::RigidBodyIdentified(m) => format!("rigid_body_identified {m:?}").into_bytes(),
        Feedforward::Ilc(..) => return None,
        Feedforward::Model(m) => [&b"model "[..], &model(*m)?].concat(),
        Feedforward::Residual(m, base) => [format!("residual on {base:?} ").as_bytes(), &model(*m)?].concat(),
    };
    Some(named(name, &what))
}

/// The identity of ILC's run on `model` with settings `s` and `lead` ticks.
pub fn ilc_identity(
    name: &str,
    model: &crate::control::identified::IdentifiedModel,
    s: &IlcSection,
    lead: usize,
) -> [u8; 32] {
    named(name, format!("ilc {s:?} lead {lead} on {model:?}").as_bytes())
}

fn named(name: &str, what: &[u8]) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update((name.len() as u64).to_le_bytes());
    h.update(name.as_bytes());
    h.update((what.len() as u64).to_le_bytes());
    h.update(what);
    h.finalize().into()
}

/// `run`'s figures for `what` of `controller` (None: it has no identity)
/// along `r`, through its record when there are records; says where they
/// came from in `sources`.
pub fn through<T: Recorded>(
    records: Option<&Records>,
    (what, r, controller): (What, &Sampled, Option<&[u8; 32]>),
    sources: &mut Vec<Source>,
    run: impl FnOnce() -> T,
) -> T {
    let (Some(rec), Some(id)) = (records, controller) else {
        sources.push(Source::Uncached);
        return run();
    };
    let (value, source) = rec.recorded(&rec.address(what, r, id), run);
    sources.push(source);
    value
}

/// Says how many of a seed's rollouts in `what` came from their records, and
/// warns (even with `--quiet`) about records that could not be used or stored.
pub fn say<'s>(cx: &crate::eval::context::SeedContext, what: &str, sources: impl Iterator<Item = &'s Source>) {
    let (mut n, mut cached) = (0, 0);
    let (mut rerun, mut unstored): (Vec<&str>, Vec<&str>) = (Vec::new(), Vec::new());
    for s in sources {
        n += 1;
        let stored = match s {
            Source::Uncached => continue,
            Source::Cached => {
                cached += 1;
                continue;
            }
            Source::Run { stored } => stored,
            Source::Rerun { why, stored } => {
                rerun.push(why);
                stored
            }
        };
        if let Err(e) = stored {
            unstored.push(e);
        }
    }
    use std::sync::atomic::Ordering::Relaxed;
    cx.loop_records.figures.fetch_add(n, Relaxed);
    cx.loop_records.read.fetch_add(cached, Relaxed);
    if cached > 0 {
        cx.stage(&format!("{what}: {cached} of {n} from their loop records"));
    }
    if let Some(w) = rerun.first() {
        cx.warn(&format!("{what}: {} loop record(s) unusable ({w}); simulated anew", rerun.len()));
    }
    if let Some(e) = unstored.first() {
        cx.warn(&format!("{what}: {} loop record(s) not stored: {e}", unstored.len()));
    }
}
