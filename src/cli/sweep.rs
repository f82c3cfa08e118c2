//! `harness sweep`, `harness merge`, `harness compare`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Result};

use crate::sweep::exec::{self, Status};
use crate::sweep::Sweep;

pub(super) struct SweepArgs {
    pub out: Option<PathBuf>,
    pub jobs: Option<usize>,
    pub cell: Option<String>,
    pub array_index: Option<String>,
    pub slurm: bool,
    pub no_wait: bool,
    pub sarcos: Option<PathBuf>,
    pub list: bool,
    pub quiet: bool,
}

/// Exit 0 when every cell is complete, 1 when some failed or are missing.
fn verdict(dir: &Path, sw: &Sweep) -> ExitCode {
    let bad: Vec<String> = sw
        .cells
        .iter()
        .filter_map(|c| match exec::status(dir, c) {
            Status::Complete => None,
            Status::Failed(e) => Some(format!("  FAILED {}: {e}", c.id)),
            Status::Missing => Some(format!("  missing {}", c.id)),
        })
        .collect();
    if bad.is_empty() {
        println!("all {} cells complete in {}", sw.cells.len(), dir.display());
        ExitCode::SUCCESS
    } else {
        println!("{} of {} cells not complete:\n{}", bad.len(), sw.cells.len(), bad.join("\n"));
        ExitCode::from(1)
    }
}

pub(super) fn cmd_sweep(file: &Path, a: &SweepArgs) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let sw = Sweep::from_path(file)?;
    let dir = a.out.clone().unwrap_or_else(|| PathBuf::from("sweeps").join(&sw.name));
    // a child (--cell, --array-index) finds the directory written by its parent;
    // a parent always writes it: that checks every complete cell against the
    // scenario the sweep gives now (the base scenario may have changed since)
    let child = a.cell.is_some() || a.array_index.is_some();
    if !child || Sweep::from_dir(&dir).ok().as_ref() != Some(&sw) {
        sw.write(&dir)?;
        if !a.quiet {
            eprintln!(
                "sweep {}: {} cells expanded, checked and written to {} in {:.0} ms",
                sw.name,
                sw.cells.len(),
                dir.display(),
                1e3 * t.elapsed().as_secs_f64()
            );
        }
    }
    if a.list {
        for c in &sw.cells {
            let st = match exec::status(&dir, c) {
                Status::Complete => "complete".to_string(),
                Status::Failed(e) => format!("failed: {e}"),
                Status::Missing => "not run".into(),
            };
            println!("{:>4}  {:<40} {st}", c.index, c.id);
        }
        return Ok(ExitCode::SUCCESS);
    }
    let one = match (&a.cell, &a.array_index) {
        (Some(id), _) => Some(sw.cells.iter().find(|c| &c.id == id).ok_or_else(|| {
            anyhow::anyhow!(
                "--cell {id}: no such cell in {} (cells: {})",
                file.display(),
                sw.cells.iter().map(|c| c.id.as_str()).collect::<Vec<_>>().join(", ")
            )
        })?),
        (None, Some(k)) => {
            let k = if k.is_empty() {
                exec::index_from_env()?
            } else {
                k.parse().map_err(|_| anyhow::anyhow!("--array-index {k}: expected a cell index (0, 1, …)"))?
            };
            Some(exec::cell_at(&sw, k)?)
        }
        (None, None) => None,
    };
    if let Some(c) = one {
        let t = std::time::Instant::now();
        let ran = exec::run_cell(&dir, &sw, c, a.sarcos.as_deref())?;
        println!(
            "cell {} ({}/{}): {} in {:.1} s",
            c.id,
            c.index + 1,
            sw.cells.len(),
            if ran { "complete" } else { "already complete, skipped" },
            t.elapsed().as_secs_f64()
        );
        return Ok(ExitCode::SUCCESS);
    }
    if a.slurm {
        match exec::submit_slurm(&dir, &sw, !a.no_wait, a.sarcos.as_deref())? {
            None => println!("every cell is already complete: nothing to submit"),
            Some(id) if a.no_wait => {
                println!("submitted Slurm job array {id}; `harness merge {}` when it is done", dir.display());
                return Ok(ExitCode::SUCCESS);
            }
            Some(id) => println!("Slurm job array {id} finished"),
        }
        return Ok(verdict(&dir, &sw));
    }
    let jobs = a.jobs.unwrap_or_else(crate::learn::default_threads);
    if jobs == 0 {
        bail!("--jobs: expected at least 1");
    }
    let sum = exec::run_local(&dir, &sw, jobs, a.sarcos.as_deref(), a.quiet)?;
    println!("{}", sum.line(&sw.name));
    Ok(verdict(&dir, &sw))
}

pub(super) fn cmd_merge(dir: &Path, metrics: &[String], plot: &[String]) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let sw = Sweep::from_dir(dir)?;
    let m = crate::sweep::merge::merge(dir, metrics, plot)?;
    let write = |name: &str, bytes: &[u8]| -> Result<()> {
        crate::data::write_atomic(&dir.join(name), bytes)
            .map_err(|e| anyhow::anyhow!("{e}: {}", dir.join(name).display()))
    };
    write("merged.csv", m.csv.as_bytes())?;
    write("merged.json", serde_json::to_string_pretty(&m.json)?.as_bytes())?;
    write("merged.md", m.markdown.as_bytes())?;
    for (f, png) in &m.plots {
        write(f, png)?;
    }
    print!("{}", m.markdown.split("\n## Cells").next().unwrap_or(""));
    println!(
        "\nwrote merged.csv, merged.json, merged.md and {} plot(s) in {} ({:.0} ms)",
        m.plots.len(),
        dir.display(),
        1e3 * t.elapsed().as_secs_f64()
    );
    Ok(verdict(dir, &sw))
}

pub(super) fn cmd_compare(base: &Path, new: &Path, metrics: &[String], bound: &str) -> Result<ExitCode> {
    let bound = crate::sweep::compare::parse_bound(bound)?;
    let read = |p: &Path| -> Result<serde_json::Value> {
        let t = std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("cannot read report ({e}): {}", p.display()))?;
        serde_json::from_str(&t).map_err(|e| anyhow::anyhow!("not a report.json ({e}): {}", p.display()))
    };
    let (b, n) = (read(base)?, read(new)?);
    let rows = crate::sweep::compare::compare(&b, &n, metrics, bound)?;
    print!("{}", crate::sweep::compare::table(&rows, metrics, bound));
    Ok(if rows.iter().any(|r| r.regressed) { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
