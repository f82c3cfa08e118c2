//! `harness sarcos`: the paper's Table 1 (and Figure 2) on SARCOS data.
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};

use super::{parse_kinds, HyperArgs, TrainProgress};
use crate::data::{self, Dataset, SplitKind};
use crate::eval::offline::{evaluate, EvalConfig};
use crate::learn::ModelKind;

#[allow(clippy::too_many_arguments)]
pub(super) fn cmd_sarcos(
    data_arg: Option<&Path>,
    splits: usize,
    split: &str,
    models: &[String],
    ranks: &[usize],
    out: &Path,
    seed: u64,
    hyper: &HyperArgs,
    force: bool,
    rrd: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let recorder = rrd.map(crate::report::record::Recorder::create).transpose()?;
    let split = match split {
        "random" => SplitKind::Random,
        "contiguous" => SplitKind::Contiguous,
        other => bail!("--split: expected random or contiguous, got '{other}'"),
    };
    if splits == 0 || splits > 1000 {
        bail!("--splits: expected 1 to 1000, got {splits}");
    }
    let (list, rank_list) = model_lists(models, ranks, hyper)?;
    let path = data::locate_sarcos(data_arg, None)?
        .ok_or_else(|| anyhow::anyhow!("no SARCOS data: {}", data::SARCOS_HOWTO))?;
    let ds = Dataset::from_path(&path)?;
    let files = output_files(out, !ranks.is_empty(), force)?;
    let prog = TrainProgress::new(quiet);
    let t0 = Instant::now();
    let cfg = EvalConfig { models: &list, splits, split, seed };
    let mut rec_err = None;
    let results = evaluate(
        &ds,
        &cfg,
        &mut |m, s| prog.line(&format!("split {}/{splits}: {m}", s + 1)),
        Some(&|p| prog.report(p)),
        &mut |m, s, test, pred| {
            if let (Some(r), 0) = (&recorder, s) {
                if let Err(e) = r.offline("sarcos", m, &crate::sim::arm::SARCOS_JOINTS, &test.targets, pred) {
                    rec_err.get_or_insert(e);
                }
            }
        },
    )?;
    if let Some(e) = rec_err {
        return Err(e.into());
    }
    if let Some(r) = recorder {
        r.blueprint(crate::report::blueprint::sarcos(&list.iter().map(|(name, _)| name.clone()).collect::<Vec<_>>()))?;
        r.finish()?;
    }
    prog.line("");
    println!(
        "SARCOS {} ({} rows), {} split, {splits} repeats, seed {seed}: nMSE in % of the training-target variance",
        path.display(),
        ds.len(),
        split.name()
    );
    print!("{}", crate::eval::offline::table(&results));
    let mut json = serde_json::json!({
        "data": path.display().to_string(),
        "rows": ds.len(),
        "split": split.name(),
        "splits": splits,
        "seed": seed,
        "harness": crate::VERSION,
        "models": results.iter().map(|r| (r.model.clone(), serde_json::to_value(r).expect("serialises"))).collect::<serde_json::Map<_, _>>(),
    });
    data::write_atomic(&files[0], crate::eval::offline::table_csv(&results).as_bytes())
        .map_err(|m| anyhow::anyhow!("{m}: {}", files[0].display()))?;
    if !rank_list.is_empty() {
        let cfg = EvalConfig { models: &rank_list, splits, split, seed };
        json["ranks"] = rank_figure(&ds, &cfg, ranks, &prog, &files[2..4])?;
    }
    data::write_atomic(&files[1], serde_json::to_string_pretty(&json).expect("json").as_bytes())
        .map_err(|m| anyhow::anyhow!("{m}: {}", files[1].display()))?;
    println!(
        "total {:.1} s; wrote {}",
        t0.elapsed().as_secs_f64(),
        files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}

/// The models of Table 1 and, for `--ranks`, Tucker and PARAFAC at each rank (Figure 2).
type Models = Vec<(String, crate::learn::ModelParams)>;
fn model_lists(models: &[String], ranks: &[usize], hyper: &HyperArgs) -> Result<(Models, Models)> {
    let mut list = Vec::new();
    for k in &parse_kinds(models)? {
        let p = hyper.params(*k)?;
        list.push((k.label_for(&p), p));
    }
    let mut rank_list = Vec::new();
    for &r in ranks {
        for k in [ModelKind::Tucker, ModelKind::Parafac] {
            let mut h = hyper.clone();
            h.rank = Some(super::args::RankArg::Fixed(r));
            h.mode_ranks = None;
            rank_list.push((format!("{} rank {r}", k.label()), h.params(k)?));
        }
    }
    Ok((list, rank_list))
}

/// sarcos.csv, sarcos.json (and rank.csv, rank.png), none of which may exist without `--force`.
fn output_files(out: &Path, ranks: bool, force: bool) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create output directory {}", out.display()))?;
    let mut files = vec![out.join("sarcos.csv"), out.join("sarcos.json")];
    if ranks {
        files.push(out.join("rank.csv"));
        files.push(out.join("rank.png"));
    }
    for f in &files {
        if f.exists() && !force {
            bail!("output exists (pass --force to replace it): {}", f.display());
        }
    }
    Ok(files)
}

/// Figure 2: nMSE against rank for Tucker and PARAFAC, as a table, rank.csv
/// and rank.png (`files`); returns the results for sarcos.json.
fn rank_figure(
    ds: &Dataset,
    cfg: &EvalConfig,
    ranks: &[usize],
    prog: &TrainProgress,
    files: &[std::path::PathBuf],
) -> Result<serde_json::Value> {
    let splits = cfg.splits;
    let rr = evaluate(
        ds,
        cfg,
        &mut |m, s| prog.line(&format!("split {}/{splits}: {m}", s + 1)),
        Some(&|p| prog.report(p)),
        &mut |_, _, _, _| {},
    )?;
    prog.line("");
    println!("nMSE against rank:");
    print!("{}", crate::eval::offline::table(&rr));
    let mut csv = String::from("rank,tucker_nmse_mean,tucker_nmse_std,parafac_nmse_mean,parafac_nmse_std\n");
    let mut tucker = Vec::new();
    let mut parafac = Vec::new();
    for (i, &r) in ranks.iter().enumerate() {
        let (t, p) = (&rr[2 * i], &rr[2 * i + 1]);
        csv.push_str(&format!("{r},{},{},{},{}\n", t.nmse_mean, t.nmse_mean_std, p.nmse_mean, p.nmse_mean_std));
        tucker.push((r as f64, t.nmse_mean));
        parafac.push((r as f64, p.nmse_mean));
    }
    data::write_atomic(&files[0], csv.as_bytes()).map_err(|m| anyhow::anyhow!("{m}: {}", files[0].display()))?;
    let png = crate::report::plot::line_plot(
        &[
            ("Tucker", crate::report::style::palette().controller("tucker"), &tucker),
            ("PARAFAC", crate::report::style::palette().controller("parafac"), &parafac),
        ],
        "SARCOS: nMSE against rank (Figure 2 of the paper)",
        "rank",
        "mean nMSE [%]",
    )
    .map_err(|m| anyhow::anyhow!("{m}: {}", files[1].display()))?;
    data::write_atomic(&files[1], &png).map_err(|m| anyhow::anyhow!("{m}: {}", files[1].display()))?;
    Ok(serde_json::to_value(&rr).expect("serialises"))
}
