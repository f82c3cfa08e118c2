//! `[evaluation.drawn]`: references nobody picked. Per seed, `count`
//! references drawn from a stated distribution over the workspace, from a
//! random stream of their own (never from the training data's generator, nor
//! from its episodes):
//!
//! ```text
//! kind        kinds[i mod len]                      (figure8, circle, point_to_point in turn)
//! posture     U(centre_j − spread_j, centre_j + spread_j) per joint, 0.05 rad inside the limits
//! plane       roll, pitch ~ U(−π/2, π/2), yaw ~ U(−π, π)
//! figure8     width ~ U(size), height = width · U(0.4, 1); circle: diameter ~ U(size)
//! period      ~ U(period_s), `cycles` cycles, a 1 s ramp
//! point moves `moves` minimum-jerk moves of U(move_s) each between postures
//!             drawn like the posture, `rest_s` rests
//! ```
//!
//! A draw is kept when it is reachable: inverse kinematics converges along
//! the whole path, every joint stays inside its position limits, below
//! `velocity_fraction` of its velocity limit and below `max_acceleration`;
//! else it is drawn again (at most `attempts` times per reference).
//!
//! `[evaluation.shifted]` is a second distribution of the same form, drawn
//! away from the training excitation: by default centred on the middle of
//! each joint's range (`centre_at = "mid_range"`) and kept only when its
//! fastest joint is faster than that joint ever moved in the training data
//! (`min_speed_ratio = 1`), from a random stream of its own.

use rand::Rng as _;
use serde::Deserialize;

use crate::control::reference::{build_within, figure8_of, ReferenceSection};
use crate::data::motion::{figure8_path_within, Bounds, Sampled};
use crate::sim::arm::NJ;
use crate::sim::plant::Plant;
use crate::sim::settings::{invalid, joints, range, Checked, PerJoint};

/// `[evaluation.drawn]`
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DrawnSection {
    /// References drawn per seed (0: off; the verdict is then over the named ones).
    pub count: usize,
    /// The kinds, taken in turn.
    pub kinds: Vec<String>,
    /// Centre of the posture draw, rad.
    pub centre: PerJoint,
    /// Half-width of the posture draw per joint, rad.
    pub spread: PerJoint,
    /// figure8 width / circle diameter range [min, max], m.
    pub size_m: [f64; 2],
    /// Period range [min, max], s.
    pub period_s: [f64; 2],
    /// Cycles of a figure-eight or circle.
    pub cycles: f64,
    /// point_to_point: moves per reference.
    pub moves: usize,
    /// point_to_point: duration range of one move [min, max], s.
    pub move_s: [f64; 2],
    /// point_to_point: rest before each move and at the end, s.
    pub rest_s: f64,
    /// Largest joint speed, fraction of the URDF velocity limit.
    pub velocity_fraction: f64,
    /// Largest joint acceleration, rad/s².
    pub max_acceleration: PerJoint,
    /// Draws per reference before giving up.
    pub attempts: usize,
    /// Where the posture draw is centred: "given" (`centre`) or "mid_range"
    /// (the middle of each joint's URDF range). Unset: "given" for
    /// `[evaluation.drawn]`, "mid_range" for `[evaluation.shifted]`.
    pub centre_at: Option<String>,
    /// Keep a draw only when some joint's peak speed is at least this many
    /// times that joint's peak speed in the training rows (0: any). Unset: 0
    /// for `[evaluation.drawn]`, 1 for `[evaluation.shifted]`.
    pub min_speed_ratio: Option<f64>,
}

/// Which distribution a [`DrawnSection`] is: near the training data
/// (`[evaluation.drawn]`) or shifted away from it (`[evaluation.shifted]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Near,
    Shifted,
}

impl Role {
    /// The scenario table.
    pub fn key(self) -> &'static str {
        match self {
            Role::Near => "evaluation.drawn",
            Role::Shifted => "evaluation.shifted",
        }
    }
    /// Its random stream.
    pub fn stream(self) -> u64 {
        match self {
            Role::Near => crate::data::stream::DRAWN_REFERENCES,
            Role::Shifted => crate::data::stream::SHIFTED_REFERENCES,
        }
    }
    /// The prefix of its references' names.
    pub fn prefix(self) -> &'static str {
        match self {
            Role::Near => "drawn",
            Role::Shifted => "shifted",
        }
    }
}

impl Default for DrawnSection {
    fn default() -> Self {
        DrawnSection {
            count: 0,
            kinds: vec!["figure8".into(), "circle".into(), "point_to_point".into()],
            centre: PerJoint([0.3, -0.5, 0.0, 1.3, 0.0, 0.0, 0.1]),
            spread: PerJoint([0.6, 0.3, 0.5, 0.5, 0.6, 0.4, 0.4]),
            size_m: [0.08, 0.30],
            period_s: [1.0, 5.0],
            cycles: 2.0,
            moves: 4,
            move_s: [0.5, 1.5],
            rest_s: 0.4,
            velocity_fraction: 0.8,
            max_acceleration: PerJoint::all(60.0),
            attempts: 500,
            centre_at: None,
            min_speed_ratio: None,
        }
    }
}

fn pair(key: &str, v: [f64; 2], lo: f64, hi: f64) -> Checked {
    range(key, v[0], lo, hi)?;
    range(key, v[1], lo, hi)?;
    if v[0] > v[1] {
        return Err(invalid(key, format!("expected [min, max] with min ≤ max, got [{}, {}]", v[0], v[1])));
    }
    Ok(())
}

impl DrawnSection {
    /// Where the posture draw is centred, with the role's default.
    pub fn centre_at(&self, role: Role) -> &str {
        self.centre_at.as_deref().unwrap_or(if role == Role::Near { "given" } else { "mid_range" })
    }

    /// The speed a draw must reach, with the role's default.
    pub fn min_speed_ratio(&self, role: Role) -> f64 {
        self.min_speed_ratio.unwrap_or(if role == Role::Near { 0.0 } else { 1.0 })
    }

    /// Range checks, keys under the role's table.
    pub fn check(&self, role: Role) -> Checked {
        let k = |name: &str| format!("{}.{name}", role.key());
        if self.count > 200 {
            return Err(invalid(&k("count"), format!("expected 0 to 200, got {}", self.count)));
        }
        if self.kinds.is_empty() {
            return Err(invalid(&k("kinds"), "expected at least one kind"));
        }
        for kind in &self.kinds {
            if !["figure8", "circle", "point_to_point"].contains(&kind.as_str()) {
                return Err(invalid(&k("kinds"), format!("expected figure8, circle or point_to_point, got '{kind}'")));
            }
        }
        if !matches!(self.centre_at(role), "given" | "mid_range") {
            return Err(invalid(
                &k("centre_at"),
                format!("expected given or mid_range, got '{}'", self.centre_at(role)),
            ));
        }
        range(&k("min_speed_ratio"), self.min_speed_ratio(role), 0.0, 10.0)?;
        joints(&k("centre"), &self.centre, -10.0, 10.0)?;
        joints(&k("spread"), &self.spread, 0.0, 10.0)?;
        pair(&k("size_m"), self.size_m, 0.01, 2.0)?;
        pair(&k("period_s"), self.period_s, 0.2, 100.0)?;
        range(&k("cycles"), self.cycles, 0.5, 100.0)?;
        if self.moves == 0 || self.moves > 100 {
            return Err(invalid(&k("moves"), format!("expected 1 to 100, got {}", self.moves)));
        }
        pair(&k("move_s"), self.move_s, 0.1, 100.0)?;
        range(&k("rest_s"), self.rest_s, 0.0, 100.0)?;
        range(&k("velocity_fraction"), self.velocity_fraction, 0.05, 1.0)?;
        joints(&k("max_acceleration"), &self.max_acceleration, 0.1, 1e4)?;
        if self.attempts == 0 || self.attempts > 10_000 {
            return Err(invalid(&k("attempts"), format!("expected 1 to 10000, got {}", self.attempts)));
        }
        Ok(())
    }

    /// The centre of the posture draw on `arm`.
    pub fn centre_on(&self, role: Role, arm: &crate::sim::arm::SerialArm) -> [f64; NJ] {
        match self.centre_at(role) {
            "mid_range" => std::array::from_fn(|j| 0.5 * (arm.joints[j].lower + arm.joints[j].upper)),
            _ => self.centre.0,
        }
    }
}

/// One drawn reference: its name (`drawn_00`, …), what was drawn, the samples.
pub struct Drawn {
    pub name: String,
    pub section: ReferenceSection,
    pub sampled: Sampled,
    /// Draws rejected before this one.
    pub rejected: usize,
    /// Where in the draw's random stream its candidate began (word position).
    pub stream_pos: u128,
}

#[derive(Debug, thiserror::Error)]
#[error(
    "{table}: no reachable {kind} reference for drawn reference {index} of seed {seed} in {attempts} draws (last: {last}); widen the limits, narrow the distribution or raise attempts"
)]
pub struct DrawError {
    pub table: &'static str,
    pub kind: String,
    pub index: usize,
    pub seed: u64,
    pub attempts: usize,
    pub last: String,
}

/// What one draw is of: the distribution and its role, the seed, the
/// control rate the references are sampled at, and each joint's peak |qd|
/// in the training rows (what `min_speed_ratio` compares with).
#[derive(Clone, Copy, Debug)]
pub struct DrawOf<'a> {
    pub s: &'a DrawnSection,
    pub role: Role,
    pub seed: u64,
    pub control_rate_hz: f64,
    pub train_peak_qd: &'a [f64; NJ],
}

impl DrawOf<'_> {
    /// What `too_fast` rejects, checked while a path is built.
    fn bounds(&self, arm: &crate::sim::arm::SerialArm) -> Bounds {
        Bounds {
            speed: std::array::from_fn(|j| self.s.velocity_fraction * arm.joints[j].velocity),
            acceleration: self.s.max_acceleration.0,
        }
    }
}

/// The `count` references of the seed, drawn from the role's own random stream.
pub fn draw(of: &DrawOf, plant: &mut Plant) -> Result<Vec<Drawn>, DrawError> {
    draw_with(of, plant, true)
}

/// [`draw`]; `early` false builds every candidate whole before checking it
/// (the same draws, slower: what `harness bench draw` compares with).
pub fn draw_with(of: &DrawOf, plant: &mut Plant, early: bool) -> Result<Vec<Drawn>, DrawError> {
    let DrawOf { s, role, seed, control_rate_hz, train_peak_qd } = *of;
    let mut rng = crate::data::rng_for(seed, role.stream());
    let arm = plant.arm().clone();
    let centre = s.centre_on(role, &arm);
    let min_ratio = s.min_speed_ratio(role);
    let bounds = of.bounds(&arm);
    let mut out = Vec::with_capacity(s.count);
    for i in 0..s.count {
        let kind = s.kinds[i % s.kinds.len()].clone();
        let mut last = String::new();
        let mut found = None;
        for rejected in 0..s.attempts {
            let stream_pos = rng.get_word_pos();
            let (name, rf) = candidate(&mut rng, s, role, i, &centre, &arm);
            if early {
                if let Some(why) = clearly_too_slow(&rf, plant, &bounds, min_ratio, train_peak_qd) {
                    last = why;
                    continue;
                }
            }
            match build_within(&rf, control_rate_hz, plant, early.then_some(&bounds)) {
                Err(e) => last = e.to_string(),
                Ok(r) => match too_fast(&r, s, &arm).or_else(|| too_slow(&r, min_ratio, train_peak_qd)) {
                    Some(why) => last = why,
                    None => {
                        found = Some(Drawn { name, section: rf, sampled: r, rejected, stream_pos });
                        break;
                    }
                },
            }
        }
        match found {
            Some(d) => out.push(d),
            None => return Err(DrawError { table: role.key(), kind, index: i, seed, attempts: s.attempts, last }),
        }
    }
    Ok(out)
}

/// The `i`-th reference's candidate drawn from `rng` where it stands: its
/// name and section (the build and the checks come after).
fn candidate(
    rng: &mut rand_chacha::ChaCha8Rng,
    s: &DrawnSection,
    role: Role,
    i: usize,
    centre: &[f64; NJ],
    arm: &crate::sim::arm::SerialArm,
) -> (String, ReferenceSection) {
    let kind = s.kinds[i % s.kinds.len()].clone();
    // drawn for every kind (a point-to-point reference draws its own
    // postures from its seed), so each kind takes the same draws from the stream
    let p0: [f64; NJ] = std::array::from_fn(|j| {
        let (lo, hi) = (arm.joints[j].lower + 0.05, arm.joints[j].upper - 0.05);
        let (c, w) = (centre[j], s.spread.0[j]);
        let v = if w > 0.0 { rng.random_range(c - w..=c + w) } else { c };
        v.clamp(lo.min(hi), hi.max(lo))
    });
    let name = format!("{}_{i:02}", role.prefix());
    let mut rf = ReferenceSection {
        name: Some(name.clone()),
        kind: kind.clone(),
        posture: PerJoint(p0),
        ..ReferenceSection::default()
    };
    let u = |rng: &mut rand_chacha::ChaCha8Rng, r: [f64; 2]| {
        if r[1] > r[0] {
            rng.random_range(r[0]..=r[1])
        } else {
            r[0]
        }
    };
    if kind == "point_to_point" {
        rf.moves = s.moves;
        rf.move_s = u(rng, s.move_s);
        rf.rest_s = s.rest_s;
        rf.spread = s.spread;
        rf.posture = PerJoint(*centre);
        rf.seed = rng.random();
    } else {
        let h = std::f64::consts::FRAC_PI_2;
        rf.plane_rpy = [rng.random_range(-h..=h), rng.random_range(-h..=h), rng.random_range(-2.0 * h..=2.0 * h)];
        rf.width = u(rng, s.size_m);
        rf.height = if kind == "circle" { rf.width } else { rf.width * rng.random_range(0.4..=1.0) };
        rf.period_s = u(rng, s.period_s);
        rf.cycles = s.cycles;
        rf.ramp_s = 1.0;
    }
    (name, rf)
}

/// What a draw kept of one reference: where in the draw's random stream
/// its candidate began (the candidate is drawn again from there, bit for
/// bit, by [`rebuild`]), how many draws were rejected before it, and the
/// SHA-256 of its samples' bits, to show the rebuild is the reference drawn.
#[derive(Clone, Debug, PartialEq, Deserialize, serde::Serialize)]
pub struct Kept {
    pub name: String,
    /// The stream's word position (a decimal u128).
    pub stream_pos: String,
    pub rejected: usize,
    pub samples_sha256: String,
}

impl Drawn {
    pub fn kept(&self) -> Kept {
        Kept {
            name: self.name.clone(),
            stream_pos: self.stream_pos.to_string(),
            rejected: self.rejected,
            samples_sha256: samples_digest(&self.sampled),
        }
    }
}

/// SHA-256 (hex) of a reference's sampling step and every sample's bits.
pub fn samples_digest(r: &Sampled) -> String {
    use sha2::Digest as _;
    let mut h = sha2::Sha256::new();
    h.update(r.dt.to_bits().to_le_bytes());
    h.update((r.len() as u64).to_le_bytes());
    for k in 0..r.len() {
        for x in r.q[k].iter().chain(&r.qd[k]).chain(&r.qdd[k]).chain(&r.ee[k]) {
            h.update(x.to_bits().to_le_bytes());
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The references a [`draw`] kept, drawn again from where their candidates
/// began in the stream, built as it built them and checked as it checked
/// them; Err says which one no longer is what was drawn (another name than
/// the draw's order gives, rejected now, other samples).
pub fn rebuild(of: &DrawOf, kept: &[Kept], plant: &mut Plant) -> Result<Vec<Drawn>, String> {
    let DrawOf { s, role, seed, control_rate_hz, train_peak_qd } = *of;
    if kept.len() != s.count {
        return Err(format!("{} references kept, {} drawn", kept.len(), s.count));
    }
    let arm = plant.arm().clone();
    let centre = s.centre_on(role, &arm);
    let bounds = of.bounds(&arm);
    let mut out = Vec::with_capacity(kept.len());
    for (i, k) in kept.iter().enumerate() {
        let stream_pos: u128 =
            k.stream_pos.parse().map_err(|_| format!("{}: stream position '{}'", k.name, k.stream_pos))?;
        let mut rng = crate::data::rng_for(seed, role.stream());
        rng.set_word_pos(stream_pos);
        let (name, rf) = candidate(&mut rng, s, role, i, &centre, &arm);
        if k.name != name {
            return Err(format!("reference {i} is {}, the draw's order gives {name}", k.name));
        }
        let r = build_within(&rf, control_rate_hz, plant, Some(&bounds)).map_err(|e| format!("{name}: {e}"))?;
        if let Some(why) = too_fast(&r, s, &arm).or_else(|| too_slow(&r, s.min_speed_ratio(role), train_peak_qd)) {
            return Err(format!("{name}: {why}"));
        }
        if samples_digest(&r) != k.samples_sha256 {
            return Err(format!("{name}: other samples than drawn"));
        }
        out.push(Drawn { name, section: rf, sampled: r, rejected: k.rejected, stream_pos });
    }
    Ok(out)
}

/// The rate of [`clearly_too_slow`]'s coarse path, Hz.
const COARSE_RATE_HZ: f64 = 100.0;
/// [`clearly_too_slow`] rejects under this share of the minimum speed ratio.
const COARSE_MARGIN: f64 = 0.9;

/// An end-effector path whose peak speed, sampled at [`COARSE_RATE_HZ`],
/// is under [`COARSE_MARGIN`] of what `min_ratio` asks for: too slow
/// however finely it is sampled (central differences 10 ms apart differ from
/// 1 ms ones by well under 1 % on these paths). Saves building it at the
/// control rate; None when it is not clearly too slow or its coarse path fails.
fn clearly_too_slow(
    rf: &ReferenceSection,
    plant: &mut Plant,
    bounds: &Bounds,
    min_ratio: f64,
    train_peak_qd: &[f64; NJ],
) -> Option<String> {
    if min_ratio <= 0.0 || rf.kind == "point_to_point" || rf.kind == "joint_sines" {
        return None;
    }
    let f = figure8_of(rf, plant).ok()?;
    let coarse = figure8_path_within(&f, plant, 1.0 / COARSE_RATE_HZ, None, Some(bounds)).ok()?;
    let ratio = speed_ratio(&coarse, train_peak_qd);
    (ratio < COARSE_MARGIN * min_ratio).then(|| {
        format!("its fastest joint at {ratio:.2} of the training peak speed at {COARSE_RATE_HZ} Hz, under {COARSE_MARGIN} of {min_ratio}")
    })
}

/// Why a reference is faster than the draw allows (None: it is not).
fn too_fast(r: &Sampled, s: &DrawnSection, arm: &crate::sim::arm::SerialArm) -> Option<String> {
    for j in 0..NJ {
        let vmax = s.velocity_fraction * arm.joints[j].velocity;
        let v = r.qd.iter().map(|x| x[j].abs()).fold(0.0, f64::max);
        if v > vmax {
            return Some(format!("joint {} speed {v:.2} rad/s over {vmax:.2}", j + 1));
        }
        let a = r.qdd.iter().map(|x| x[j].abs()).fold(0.0, f64::max);
        if a > s.max_acceleration.0[j] {
            return Some(format!("joint {} acceleration {a:.1} rad/s² over {:.1}", j + 1, s.max_acceleration.0[j]));
        }
    }
    None
}

/// The largest ratio over joints of a reference's peak |qd| to the training rows'.
pub fn speed_ratio(r: &Sampled, train_peak_qd: &[f64; NJ]) -> f64 {
    (0..NJ)
        .map(|j| r.qd.iter().map(|x| x[j].abs()).fold(0.0, f64::max) / train_peak_qd[j].max(1e-9))
        .fold(0.0, f64::max)
}

/// Why a reference is slower than `min_ratio` of the training data's peak speed (None: it is not).
fn too_slow(r: &Sampled, min_ratio: f64, train_peak_qd: &[f64; NJ]) -> Option<String> {
    let ratio = speed_ratio(r, train_peak_qd);
    (min_ratio > 0.0 && ratio < min_ratio)
        .then(|| format!("its fastest joint at {ratio:.2} of the training peak speed, under {min_ratio}"))
}

/// The report's description of a drawn reference (`drawn.references.<name>` of a seed).
#[derive(Clone, Debug, serde::Serialize, PartialEq)]
pub struct Described {
    pub kind: String,
    pub duration_s: f64,
    pub rejected_draws: usize,
    #[serde(flatten)]
    pub shape: Shape,
}

/// What was drawn: a point-to-point's moves, or a path's posture and plane.
#[derive(Clone, Debug, serde::Serialize, PartialEq)]
#[serde(untagged)]
pub enum Shape {
    Moves { moves: usize, move_s: f64, posture_seed: u64 },
    Path { posture: [f64; NJ], plane_rpy: [f64; 3], width: f64, height: f64, period_s: f64 },
}

pub fn describe(d: &Drawn) -> Described {
    let rf = &d.section;
    let shape = if rf.kind == "point_to_point" {
        Shape::Moves { moves: rf.moves, move_s: rf.move_s, posture_seed: rf.seed }
    } else {
        Shape::Path {
            posture: rf.posture.0,
            plane_rpy: rf.plane_rpy,
            width: rf.width,
            height: rf.height,
            period_s: rf.period_s,
        }
    };
    Described { kind: rf.kind.clone(), duration_s: d.sampled.duration(), rejected_draws: d.rejected, shape }
}
