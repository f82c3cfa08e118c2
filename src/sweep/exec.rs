//! Running a sweep's cells: one in this process (`--cell`, `--array-index`),
//! N at a time as child processes (`--jobs`), or as one Slurm job array.
//! Every way runs a cell the same: `harness sweep … --cell ID` → the cell's
//! scenario through `report::run` into `cells/<id>/run`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use super::{Cell, Sweep};

/// The cells' child processes running now (the CLI's signal handler stops them).
static CHILDREN: std::sync::Mutex<Vec<u32>> = std::sync::Mutex::new(Vec::new());

/// Sends SIGTERM to every running cell process (each removes its unfinished run directory).
pub fn stop_children() {
    let pids = std::mem::take(&mut *CHILDREN.lock().unwrap_or_else(|e| e.into_inner()));
    for pid in pids {
        let _ = Command::new("kill").arg("-TERM").arg(pid.to_string()).status();
    }
}

/// What became of a cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Its run directory exists (complete).
    Complete,
    /// It failed: the first line of `error.txt`.
    Failed(String),
    /// Not run yet (or interrupted).
    Missing,
}

pub fn run_dir(dir: &Path, c: &Cell) -> PathBuf {
    Sweep::cell_dir(dir, c).join("run")
}

pub fn status(dir: &Path, c: &Cell) -> Status {
    if run_dir(dir, c).join("report.json").is_file() {
        return Status::Complete;
    }
    match std::fs::read_to_string(Sweep::cell_dir(dir, c).join("error.txt")) {
        Ok(t) => Status::Failed(t.lines().next().unwrap_or("").to_string()),
        Err(_) => Status::Missing,
    }
}

/// The cell of `--array-index K`: K counts from 0 in the sweep's order.
pub fn cell_at(sw: &Sweep, k: usize) -> Result<&Cell> {
    sw.cells.get(k).ok_or_else(|| {
        anyhow::anyhow!(
            "array index {k} is out of range: the sweep {} has {} cells (0 to {})",
            sw.name,
            sw.cells.len(),
            sw.cells.len().saturating_sub(1)
        )
    })
}

/// The array index from the environment: `$SLURM_ARRAY_TASK_ID`, else `$JOB_COMPLETION_INDEX`.
pub fn index_from_env() -> Result<usize> {
    for var in ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"] {
        if let Ok(v) = std::env::var(var) {
            return v.trim().parse().map_err(|_| anyhow::anyhow!("${var} = {v:?}: expected a cell index (0, 1, …)"));
        }
    }
    bail!("--array-index without a value needs $SLURM_ARRAY_TASK_ID or $JOB_COMPLETION_INDEX")
}

/// Runs one cell here. A complete cell is skipped (`Ok(false)`); a failure
/// is written to `error.txt` and returned.
pub fn run_cell(dir: &Path, sw: &Sweep, c: &Cell, sarcos: Option<&Path>) -> Result<bool> {
    if status(dir, c) == Status::Complete {
        return Ok(false);
    }
    let cd = Sweep::cell_dir(dir, c);
    let err_file = cd.join("error.txt");
    let result = (|| -> Result<()> {
        let scen = cd.join("scenario.toml");
        let sc = crate::scenario::Scenario::from_path(&scen)?;
        let arm = sc.arm()?;
        let mut plan = sc.run_plan(&arm);
        // the cell's [output] cache, else the default one: cells of a sweep share their fits
        plan.cache = crate::report::run::resolve_cache(None, false, &sc.file.output.cache);
        let opt = crate::report::run::RunOptions {
            out: Some(run_dir(dir, c)),
            rrd: None,
            no_rrd: false,
            force: true,
            sarcos: sarcos.map(Path::to_path_buf),
            require_sarcos: false,
            quiet: true,
        };
        crate::report::run::run(&plan, &sc.file.output, &arm, &opt, None)
            .with_context(|| format!("cell {} of sweep {}", c.id, sw.name))?;
        Ok(())
    })();
    match result {
        Ok(()) => {
            let _ = std::fs::remove_file(&err_file);
            Ok(true)
        }
        Err(e) => {
            let _ = crate::data::write_atomic(&err_file, format!("{e:#}\n").as_bytes());
            Err(e)
        }
    }
}

/// The outcome of running a set of cells.
#[derive(Debug, Default)]
pub struct Summary {
    pub ran: Vec<String>,
    pub skipped: Vec<String>,
    pub failed: Vec<(String, String)>,
    pub seconds: f64,
}

impl Summary {
    pub fn line(&self, name: &str) -> String {
        let mut s = format!(
            "sweep {name}: {} ran, {} skipped (already complete), {} failed, {:.1} s",
            self.ran.len(),
            self.skipped.len(),
            self.failed.len(),
            self.seconds
        );
        for (id, e) in &self.failed {
            s.push_str(&format!("\n  FAILED {id}: {e}"));
        }
        s
    }
}

/// Runs every incomplete cell, `jobs` at a time, each as `harness sweep FILE --out DIR --cell ID`
/// (its output in `cells/<id>/log.txt`). A failed cell does not stop the others.
pub fn run_local(dir: &Path, sw: &Sweep, jobs: usize, sarcos: Option<&Path>, quiet: bool) -> Result<Summary> {
    let exe = std::env::current_exe().context("cannot find the harness executable")?;
    let t0 = Instant::now();
    let mut sum = Summary::default();
    let mut todo: std::collections::VecDeque<&Cell> = std::collections::VecDeque::new();
    for c in &sw.cells {
        if status(dir, c) == Status::Complete {
            sum.skipped.push(c.id.clone());
        } else {
            todo.push_back(c);
        }
    }
    let mut running: Vec<(&Cell, Child, Instant)> = Vec::new();
    let jobs = jobs.max(1);
    while !todo.is_empty() || !running.is_empty() {
        while running.len() < jobs {
            let Some(c) = todo.pop_front() else { break };
            let cd = Sweep::cell_dir(dir, c);
            let log =
                std::fs::File::create(cd.join("log.txt")).with_context(|| format!("cannot write {}", cd.display()))?;
            let mut cmd = Command::new(&exe);
            cmd.arg("sweep").arg(&sw.file).arg("--out").arg(dir).arg("--cell").arg(&c.id);
            if let Some(s) = sarcos {
                cmd.arg("--sarcos").arg(s);
            }
            let child = cmd
                .stdin(Stdio::null())
                .stdout(log.try_clone()?)
                .stderr(log)
                .spawn()
                .with_context(|| format!("cannot start {}", exe.display()))?;
            if !quiet {
                eprintln!("cell {} ({}/{}) started", c.id, c.index + 1, sw.cells.len());
            }
            CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).push(child.id());
            running.push((c, child, Instant::now()));
        }
        std::thread::sleep(Duration::from_millis(50));
        let mut k = 0;
        while k < running.len() {
            if let Some(st) = running[k].1.try_wait()? {
                let (c, child, t) = running.remove(k);
                CHILDREN.lock().unwrap_or_else(|e| e.into_inner()).retain(|&p| p != child.id());
                match status(dir, c) {
                    Status::Complete if st.success() => {
                        if !quiet {
                            eprintln!("cell {} done in {:.1} s", c.id, t.elapsed().as_secs_f64());
                        }
                        sum.ran.push(c.id.clone())
                    }
                    s => {
                        let why = match s {
                            Status::Failed(e) => e,
                            _ => {
                                format!("exited with {st} (see {})", Sweep::cell_dir(dir, c).join("log.txt").display())
                            }
                        };
                        sum.failed.push((c.id.clone(), why));
                    }
                }
            } else {
                k += 1;
            }
        }
    }
    sum.seconds = t0.elapsed().as_secs_f64();
    Ok(sum)
}

/// The batch script of a sweep's Slurm job array over `indices`.
pub fn sbatch_script(dir: &Path, sw: &Sweep, indices: &[usize], exe: &Path, sarcos: Option<&Path>) -> String {
    let list: Vec<String> = indices.iter().map(|i| i.to_string()).collect();
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!("#SBATCH --job-name=harness-{}\n", sw.name));
    s.push_str(&format!("#SBATCH --array={}\n", list.join(",")));
    s.push_str(&format!("#SBATCH --output={}/slurm/%A_%a.out\n", dir.display()));
    if let Some(p) = &sw.slurm.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &sw.slurm.time {
        s.push_str(&format!("#SBATCH --time={t}\n"));
    }
    if let Some(c) = sw.slurm.cpus_per_task {
        s.push_str(&format!("#SBATCH --cpus-per-task={c}\n"));
    }
    for l in &sw.slurm.extra {
        s.push_str(l);
        s.push('\n');
    }
    let q = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let sarcos = sarcos.map(|p| format!(" --sarcos {}", q(p))).unwrap_or_default();
    s.push_str(&format!(
        "exec {} sweep {} --out {}{sarcos} --array-index \"$SLURM_ARRAY_TASK_ID\"\n",
        q(exe),
        q(&sw.file),
        q(dir)
    ));
    s
}

/// Submits the incomplete cells as one job array. Returns the job id (and,
/// when `wait`, after the array has finished).
pub fn submit_slurm(dir: &Path, sw: &Sweep, wait: bool, sarcos: Option<&Path>) -> Result<Option<String>> {
    let indices: Vec<usize> = sw.cells.iter().filter(|c| status(dir, c) != Status::Complete).map(|c| c.index).collect();
    if indices.is_empty() {
        return Ok(None);
    }
    let exe = std::env::current_exe().context("cannot find the harness executable")?;
    let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    let sarcos = sarcos.map(|p| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()));
    std::fs::create_dir_all(dir.join("slurm"))?;
    let script = dir.join("slurm/array.sbatch");
    crate::data::write_atomic(&script, sbatch_script(&dir, sw, &indices, &exe, sarcos.as_deref()).as_bytes())
        .map_err(|m| anyhow::anyhow!("{m}: {}", script.display()))?;
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable");
    if wait {
        cmd.arg("--wait");
    }
    let out = cmd.arg(&script).output().map_err(|e| {
        anyhow::anyhow!(
            "cannot run sbatch ({e}): is Slurm installed and configured? (Debian: apt-get install slurm-client; SLURM_CONF names the cluster's slurm.conf)"
        )
    })?;
    let text = String::from_utf8_lossy(&out.stdout);
    let id = text.lines().next().unwrap_or("").split(';').next().unwrap_or("").trim().to_string();
    if id.is_empty() {
        bail!("sbatch failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim());
    }
    // with --wait, a non-zero exit means some task failed: the cells say which
    Ok(Some(id))
}
