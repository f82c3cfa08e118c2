//! What a feedforward with memory carries from tick to tick of one rollout:
//! a recurrent model's state, a window model's window, and for a window
//! with the measured state or past commands the ticks it reads back.

use crate::data::motion::Sampled;
use crate::learn::Memory;
use crate::sim::arm::NJ;

/// What a feedforward with a model that has memory carries through one
/// rollout (or one pass along a reference): the model's memory, fresh at the
/// start, and how many control ticks lie between the model's steps (the
/// control rate over the rate of the rows it learned from). Static models
/// carry nothing.
pub struct TickMemory {
    pub mem: Option<Memory>,
    pub every: usize,
    /// A window model's window (W × C values), filled every tick.
    pub window: Vec<f64>,
    /// A window with the measured state or past commands: what it reads.
    pub history: Option<TickHistory>,
}

/// The measured q, qd of the last ticks and the commands sent at them, as
/// far back as a window reads (a ring of `cap` ticks).
pub struct TickHistory {
    cap: usize,
    measured: Vec<[f64; 2 * NJ]>,
    command: Vec<[f64; NJ]>,
    /// Ticks measured and commands sent so far.
    seen: usize,
    sent: usize,
}

impl TickHistory {
    /// A ring for a window reaching `rows` rows back, `every` ticks to a row.
    pub fn new(rows: usize, every: usize) -> TickHistory {
        let cap = (rows + 1) * every + 1;
        TickHistory { cap, measured: vec![[0.0; 2 * NJ]; cap], command: vec![[0.0; NJ]; cap], seen: 0, sent: 0 }
    }

    /// The tick's measured position and velocity (before its feedforward).
    #[inline]
    pub fn observe(&mut self, q: &[f64; NJ], qd: &[f64; NJ]) {
        let m = &mut self.measured[self.seen % self.cap];
        m[..NJ].copy_from_slice(q);
        m[NJ..].copy_from_slice(qd);
        self.seen += 1;
    }

    /// The command the tick sent (after its feedforward).
    #[inline]
    pub fn send(&mut self, u: &[f64; NJ]) {
        self.command[self.sent % self.cap] = *u;
        self.sent += 1;
    }

    /// The measured q, qd at tick `t` (the first tick's before it, the newest's
    /// after it; zeros while no tick has been observed).
    #[inline]
    fn measured_at(&self, t: isize) -> &[f64; 2 * NJ] {
        let t = t.clamp(0, (self.seen as isize - 1).max(0)) as usize;
        &self.measured[t % self.cap]
    }

    /// The command sent at tick `t` (zero before the first tick).
    #[inline]
    fn command_at(&self, t: isize) -> [f64; NJ] {
        if t < 0 || t as usize >= self.sent {
            return [0.0; NJ];
        }
        self.command[t as usize % self.cap]
    }
}

impl TickMemory {
    /// The tick's measured state, for a window that reads it.
    #[inline]
    pub fn observe(&mut self, q: &[f64; NJ], qd: &[f64; NJ]) {
        if let Some(h) = &mut self.history {
            h.observe(q, qd);
        }
    }

    /// The command the tick sent, for a window that reads past commands.
    #[inline]
    pub fn send(&mut self, u: &[f64; NJ]) {
        if let Some(h) = &mut self.history {
            h.send(u);
        }
    }
}

/// A window model's input at tick `k` of `r`, previewed to `kp` (not
/// clamped: a row whose tick lies beyond the reference's end takes its
/// last sample, as the manifest says): the desired state at the window's
/// rows, `every` control ticks to a row, the reference's first or last
/// sample beyond its ends; with `measured` and
/// `commands`, the measured state at tick k + min(o, 0) · every and the
/// command sent a row before that (as [`crate::learn::onnx::Window`] says),
/// into `mem.window`.
#[inline]
pub(super) fn window_of(r: &Sampled, k: usize, kp: usize, w: &crate::learn::onnx::Window, mem: &mut TickMemory) {
    let last = r.len() as isize - 1;
    let (c, e) = (w.row_len(), mem.every as isize);
    for (s, off) in w.offsets().enumerate() {
        let t = (kp as isize + off * e).clamp(0, last) as usize;
        let row = &mut mem.window[s * c..(s + 1) * c];
        row[..NJ].copy_from_slice(&r.q[t]);
        row[NJ..2 * NJ].copy_from_slice(&r.qd[t]);
        row[2 * NJ..3 * NJ].copy_from_slice(&r.qdd[t]);
        if let Some(h) = &mem.history {
            let tm = k as isize + off.min(0) * e;
            let mut at = 3 * NJ;
            if w.measured {
                row[at..at + 2 * NJ].copy_from_slice(h.measured_at(tm));
                at += 2 * NJ;
            }
            if w.commands {
                row[at..at + NJ].copy_from_slice(&h.command_at(tm - e));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_history_reads_zeros_before_the_first_tick_and_clamps_to_the_ticks_seen() {
        let mut h = TickHistory::new(3, 2);
        // nothing observed yet: no panic, zeros (a window read before the loop's first tick)
        assert_eq!(h.measured_at(0), &[0.0; 2 * NJ]);
        assert_eq!(h.measured_at(-5), &[0.0; 2 * NJ]);
        assert_eq!(h.command_at(0), [0.0; NJ]);
        h.observe(&[1.0; NJ], &[2.0; NJ]);
        h.observe(&[3.0; NJ], &[4.0; NJ]);
        assert_eq!(h.measured_at(-1)[0], 1.0, "before the first tick: the first tick's");
        assert_eq!(h.measured_at(1)[NJ], 4.0);
        assert_eq!(h.measured_at(9)[0], 3.0, "after the newest: the newest's");
    }
}
