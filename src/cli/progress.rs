//! Progress output on stderr: generation rows and training epochs.
use std::io::IsTerminal as _;
use std::time::Instant;

/// Progress output: a rewritten line on a terminal, plain lines otherwise.
pub struct Progress {
    quiet: bool,
    tty: bool,
    last_line: Instant,
}

impl Progress {
    pub fn new(quiet: bool) -> Progress {
        Progress { quiet, tty: std::io::stderr().is_terminal(), last_line: Instant::now() }
    }
    pub fn update(&mut self, what: &str, done: usize, total: usize) {
        if self.quiet {
            return;
        }
        let pct = 100.0 * done as f64 / total.max(1) as f64;
        if self.tty {
            eprint!("\r{what}: {done}/{total} ({pct:.0}%)   ");
            if done >= total {
                eprintln!();
            }
        } else if done >= total || self.last_line.elapsed().as_secs_f64() > 5.0 {
            eprintln!("{what}: {done}/{total} ({pct:.0}%)");
            self.last_line = Instant::now();
        }
    }
}

/// Training progress on stderr: one rewritten line on a terminal (with a bar),
/// plain lines every few seconds otherwise.
pub struct TrainProgress {
    quiet: bool,
    tty: bool,
    last: std::sync::Mutex<Instant>,
}

impl TrainProgress {
    pub fn new(quiet: bool) -> TrainProgress {
        TrainProgress { quiet, tty: std::io::stderr().is_terminal(), last: std::sync::Mutex::new(Instant::now()) }
    }
    pub fn report(&self, p: &crate::learn::Progress) {
        if self.quiet {
            return;
        }
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let every = if self.tty { 0.1 } else { 5.0 };
        if last.elapsed().as_secs_f64() < every {
            return;
        }
        *last = Instant::now();
        let who = match p.joint {
            Some(j) => format!("{} joint {}", p.model, j + 1),
            None => p.model.to_string(),
        };
        let frac = p.epoch as f64 / p.max_epochs.max(1) as f64;
        if self.tty {
            let n = (frac * 20.0).round() as usize;
            eprint!(
                "\r{who:<20} [{}{}] epoch {:>4}/{:<4} loss {:.4}  val nMSE {:.2} %   ",
                "#".repeat(n.min(20)),
                " ".repeat(20 - n.min(20)),
                p.epoch,
                p.max_epochs,
                p.loss,
                p.val_nmse
            );
        } else {
            eprintln!("{who}: epoch {}/{} loss {:.4} val nMSE {:.2} %", p.epoch, p.max_epochs, p.loss, p.val_nmse);
        }
    }
    pub fn line(&self, msg: &str) {
        if self.quiet {
            return;
        }
        if self.tty {
            eprint!("\r\x1b[K");
        }
        eprintln!("{msg}");
    }
}
