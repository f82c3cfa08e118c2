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

/// `harness run`'s progress: on a terminal one live line per seed (its
/// stage, the model being fitted with its epoch and validation score, the
/// seed's elapsed time) drawn with indicatif; otherwise plain lines, each
/// naming its seed (a fit's progress at most every 5 s per seed), as CI
/// logs want them. Nothing but warnings with `--quiet`.
pub struct SeedLines {
    quiet: bool,
    multi: Option<indicatif::MultiProgress>,
    seeds: std::sync::Mutex<std::collections::BTreeMap<u64, SeedLine>>,
}

struct SeedLine {
    bar: Option<indicatif::ProgressBar>,
    stage: String,
    started: Instant,
    last_plain: Instant,
}

impl SeedLines {
    pub fn new(quiet: bool) -> SeedLines {
        let multi = (!quiet && std::io::stderr().is_terminal()).then(indicatif::MultiProgress::new);
        SeedLines { quiet, multi, seeds: std::sync::Mutex::new(Default::default()) }
    }

    fn with<R>(&self, seed: u64, f: impl FnOnce(&mut SeedLine) -> R) -> R {
        let mut seeds = self.seeds.lock().unwrap_or_else(|e| e.into_inner());
        let line = seeds.entry(seed).or_insert_with(|| {
            let bar = self.multi.as_ref().map(|m| {
                let b = m.add(indicatif::ProgressBar::new_spinner());
                b.set_style(
                    indicatif::ProgressStyle::with_template("{prefix:.bold} {elapsed:>4} {spinner} {wide_msg}")
                        .expect("a valid template"),
                );
                b.set_prefix(format!("[seed {seed}]"));
                b.enable_steady_tick(std::time::Duration::from_millis(200));
                b
            });
            SeedLine { bar, stage: String::new(), started: Instant::now(), last_plain: Instant::now() }
        });
        f(line)
    }

    /// Removes the live lines (before the report is printed).
    pub fn clear(&self) {
        if let Some(m) = &self.multi {
            let _ = m.clear();
        }
    }
}

impl crate::eval::plan::SeedObserver for SeedLines {
    fn stage(&self, seed: u64, msg: &str) {
        if self.quiet {
            return;
        }
        self.with(seed, |l| {
            l.stage = msg.to_string();
            match &l.bar {
                Some(b) => b.set_message(msg.to_string()),
                None => eprintln!("[seed {seed}] {msg}"),
            }
        });
    }

    fn warn(&self, seed: u64, msg: &str) {
        let line = format!("[seed {seed}] warning: {msg}");
        match &self.multi {
            Some(m) => {
                let _ = m.println(line);
            }
            None => eprintln!("{line}"),
        }
    }

    fn fit(&self, seed: u64, p: &crate::learn::Progress) {
        if self.quiet {
            return;
        }
        let who = match p.joint {
            Some(j) => format!("{} joint {}", p.model, j + 1),
            None => p.model.to_string(),
        };
        let what = format!("{who}: epoch {}/{}, val nMSE {:.2} %", p.epoch, p.max_epochs, p.val_nmse);
        self.with(seed, |l| match &l.bar {
            Some(b) => b.set_message(format!("{} · {what}", l.stage)),
            None if l.last_plain.elapsed().as_secs_f64() >= 5.0 => {
                l.last_plain = Instant::now();
                eprintln!("[seed {seed}] {what} ({:.0} s)", l.started.elapsed().as_secs_f64());
            }
            None => {}
        });
    }

    fn done(&self, seed: u64, ok: bool) {
        if self.quiet {
            return;
        }
        self.with(seed, |l| {
            let msg = format!("{} in {:.1} s", if ok { "done" } else { "failed" }, l.started.elapsed().as_secs_f64());
            match &l.bar {
                Some(b) => b.finish_with_message(msg),
                None => eprintln!("[seed {seed}] {msg}"),
            }
        });
    }
}
