//! Sweeps: a 4-cell sweep of `scenarios/ci.toml` on a real single-node Slurm
//! cluster (munged, slurmctld, slurmd started here as plain daemons and
//! stopped by PID), merged and checked against the same sweep run locally;
//! resuming, failed cells, `--array-index`, and `harness compare`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;

const INSTALL: &str = "apt-get install -y slurmctld slurmd slurm-client munge";

fn need(bin: &str) -> PathBuf {
    for dir in ["/usr/sbin", "/usr/bin", "/sbin", "/bin"] {
        let p = Path::new(dir).join(bin);
        if p.is_file() {
            return p;
        }
    }
    panic!(
        "`{bin}` is not installed: the sweep tests run a real single-node Slurm cluster; install it with `{INSTALL}`"
    );
}

/// A single-node cluster in a temporary directory; its daemons stop on drop.
struct Cluster {
    dir: tempfile::TempDir,
    daemons: Vec<(String, Child)>,
}

impl Cluster {
    fn conf(&self) -> PathBuf {
        self.dir.path().join("slurm.conf")
    }

    fn start() -> Cluster {
        let (munged, mungekey, ctld, slurmd) = (need("munged"), need("mungekey"), need("slurmctld"), need("slurmd"));
        need("sbatch");
        let dir = tempdir();
        let d = dir.path().to_path_buf();
        // the munge socket's directory must be reachable by every user
        std::fs::set_permissions(&d, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
        let key = d.join("munge.key");
        let st = Command::new(mungekey).arg("--create").arg(format!("--keyfile={}", key.display())).status().unwrap();
        assert!(st.success(), "mungekey failed");
        let mut c = Cluster { dir, daemons: Vec::new() };
        let log = |name: &str| std::fs::File::create(d.join(format!("{name}.out"))).unwrap();
        let spawn = |cmd: &mut Command, name: &str| -> Child {
            let l = log(name);
            cmd.stdin(Stdio::null())
                .stdout(l.try_clone().unwrap())
                .stderr(l)
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start {name}: {e}"))
        };
        let socket = d.join("munge.socket");
        let m = spawn(
            Command::new(munged)
                .arg("--foreground")
                .arg("--force")
                .arg(format!("--socket={}", socket.display()))
                .arg(format!("--key-file={}", key.display()))
                .arg(format!("--log-file={}", d.join("munged.log").display()))
                .arg(format!("--pid-file={}", d.join("munged.pid").display()))
                .arg(format!("--seed-file={}", d.join("munged.seed").display())),
            "munged",
        );
        c.daemons.push(("munged".into(), m));
        wait_for(|| socket.exists(), "the munge socket", &d);
        // the node as slurmd sees it, named localhost
        let hw = String::from_utf8(Command::new(&slurmd).arg("-C").output().unwrap().stdout).unwrap();
        let node = hw.lines().next().unwrap_or("").split_whitespace().skip(1).collect::<Vec<_>>().join(" ");
        let port = 20000 + (std::process::id() % 20000) as u16;
        for sub in ["state", "spool"] {
            std::fs::create_dir_all(d.join(sub)).unwrap();
        }
        let p = |f: &str| d.join(f).display().to_string();
        let conf = format!(
            "ClusterName=harnesstest\nSlurmctldHost=localhost\nSlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             StateSaveLocation={}\nSlurmdSpoolDir={}\nSlurmctldPidFile={}\nSlurmdPidFile={}\n\
             SlurmctldLogFile={}\nSlurmdLogFile={}\nSlurmctldPort={port}\nSlurmdPort={}\n\
             SchedulerType=sched/builtin\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
             ReturnToService=2\nMpiDefault=none\nJobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             NodeName=localhost {node} State=UNKNOWN\n\
             PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n",
            socket.display(),
            p("state"),
            p("spool"),
            p("slurmctld.pid"),
            p("slurmd.pid"),
            p("slurmctld.log"),
            p("slurmd.log"),
            port + 1
        );
        std::fs::write(c.conf(), conf).unwrap();
        let ctl = spawn(
            Command::new(ctld).arg("-D").arg("-i").arg("-f").arg(c.conf()).env("SLURM_CONF", c.conf()),
            "slurmctld",
        );
        c.daemons.push(("slurmctld".into(), ctl));
        let sd = spawn(
            Command::new(slurmd)
                .arg("-D")
                .arg("-f")
                .arg(c.conf())
                .arg("-N")
                .arg("localhost")
                .env("SLURM_CONF", c.conf()),
            "slurmd",
        );
        c.daemons.push(("slurmd".into(), sd));
        let conf = c.conf();
        wait_for(
            || {
                Command::new("sinfo")
                    .args(["-h", "-o", "%T"])
                    .env("SLURM_CONF", &conf)
                    .output()
                    .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
                    .unwrap_or(false)
            },
            "the Slurm node to be idle",
            &d,
        );
        c
    }
}

fn wait_for(ok: impl Fn() -> bool, what: &str, logs: &Path) {
    let t = Instant::now();
    while !ok() {
        if t.elapsed() > Duration::from_secs(60) {
            let tail: String = ["munged.out", "slurmctld.out", "slurmd.out", "slurmctld.log", "slurmd.log"]
                .iter()
                .map(|f| format!("--- {f}\n{}", std::fs::read_to_string(logs.join(f)).unwrap_or_default()))
                .collect();
            panic!("timed out waiting for {what}\n{tail}");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // stop by PID, slurmd first, munged last
        for (name, child) in self.daemons.iter_mut().rev() {
            let _ = Command::new("kill").arg(child.id().to_string()).status();
            let t = Instant::now();
            while child.try_wait().ok().flatten().is_none() {
                if t.elapsed() > Duration::from_secs(10) {
                    eprintln!("{name} did not stop on SIGTERM; killing it");
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

fn sweep_file(d: &Path) -> PathBuf {
    let f = d.join("grid.toml");
    std::fs::write(
        &f,
        format!(
            "scenario = {:?}\nname = \"grid\"\n[axes]\nseed = [1, 2]\n\"models.tucker.rank\" = [4, 8]\n\
             [set]\n\"output.recording\" = false\n[slurm]\ncpus_per_task = 1\ntime = \"00:10:00\"\n",
            root().join("scenarios/ci.toml").display().to_string()
        ),
    )
    .unwrap();
    f
}

fn harness(cwd: &Path, args: &[&str], slurm_conf: Option<&Path>) -> std::process::Output {
    let mut c = Command::new(bin());
    c.args(args)
        .current_dir(cwd)
        .env("XDG_CACHE_HOME", fresh_cache(cwd))
        .env_remove("HARNESS_SARCOS")
        .stdin(Stdio::null());
    if let Some(conf) = slurm_conf {
        c.env("SLURM_CONF", conf);
    }
    c.output().expect("run harness")
}

#[test]
fn a_sweep_on_slurm_merges_to_the_same_table_as_the_local_run() {
    let cluster = Cluster::start();
    let d = tempdir();
    let f = sweep_file(d.path());
    let sarcos = sarcos_dir();
    let s = sarcos.to_str().unwrap();
    let t = Instant::now();
    let o = harness(
        d.path(),
        &["sweep", f.to_str().unwrap(), "--out", "slurm", "--slurm", "--sarcos", s],
        Some(&cluster.conf()),
    );
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    eprintln!("slurm sweep: {:.1} s", t.elapsed().as_secs_f64());
    assert!(stdout(&o).contains("all 4 cells complete"), "{}", stdout(&o));
    let script = std::fs::read_to_string(d.path().join("slurm/slurm/array.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0,1,2,3") && script.contains("--cpus-per-task=1"), "{script}");
    // every task wrote its log, and ran the cell its index names
    let logs: Vec<String> = std::fs::read_dir(d.path().join("slurm/slurm"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".out"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap())
        .collect();
    assert_eq!(logs.len(), 4, "{logs:?}");
    assert!(logs.iter().any(|l| l.contains("cell seed=2,rank=4 (3/4): complete")), "{logs:?}");
    // a second submission finds nothing to do
    let o = harness(
        d.path(),
        &["sweep", f.to_str().unwrap(), "--out", "slurm", "--slurm", "--sarcos", s],
        Some(&cluster.conf()),
    );
    assert!(stdout(&o).contains("nothing to submit"), "{}", stdout(&o));
    drop(cluster);

    let o =
        harness(d.path(), &["sweep", f.to_str().unwrap(), "--out", "local", "--jobs", "2", "--sarcos", s, "-q"], None);
    assert!(o.status.success(), "{}", stderr(&o));
    for dir in ["slurm", "local"] {
        let o = harness(d.path(), &["merge", dir], None);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let table = |dir: &str| std::fs::read_to_string(d.path().join(dir).join("merged.csv")).unwrap();
    assert_eq!(table("slurm"), table("local"), "the same numbers under Slurm and --jobs");
    let csv = table("local");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5);
    assert!(lines[0].starts_with("id,status,seed,rank,tracking.pd.rmse_rad"), "{}", lines[0]);
    assert!(lines[1].starts_with("seed=1,rank=4,complete,1,4,"), "{}", lines[1]);
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("local/merged.json")).unwrap()).unwrap();
    assert_eq!(j["groups"].as_array().unwrap().len(), 2, "grouped over seeds by rank");
    assert_eq!(j["groups"][0]["complete"], 2);
    assert!(d.path().join("local/plot_rank.png").is_file());
    // the report of a cell is the report of its scenario run by hand
    let cell = d.path().join("local/cells/seed=2,rank=8");
    let o = harness(
        d.path(),
        &["run", cell.join("scenario.toml").to_str().unwrap(), "--out", "by_hand", "--sarcos", s, "-q"],
        None,
    );
    assert!(o.status.code() == Some(0) || o.status.code() == Some(1), "{}", stderr(&o));
    let rep = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p.join("report.json")).unwrap()).unwrap()
    };
    let (a, b) = (rep(&cell.join("run")), rep(&d.path().join("by_hand")));
    for k in ["tracking", "offline", "improvement"] {
        assert_eq!(a[k], b[k], "{k}");
    }
}

#[test]
fn failed_cells_are_reported_and_the_rest_runs_and_resumes() {
    let d = tempdir();
    let f = d.path().join("cells.toml");
    std::fs::write(
        &f,
        format!(
            "scenario = {:?}\n[set]\n\"output.recording\" = false\n\"evaluation.seeds\" = 1\n\
             [[cells]]\n\"sarcos.path\" = {:?}\n\"sarcos.required\" = true\n\
             [[cells]]\n\"sarcos.path\" = \"/nonexistent/sarcos.mat\"\n\"sarcos.required\" = true\n",
            root().join("scenarios/ci.toml").display().to_string(),
            sarcos_dir().join("sarcos_inv_test.mat").display().to_string()
        ),
    )
    .unwrap();
    let o = harness(d.path(), &["sweep", f.to_str().unwrap(), "--out", "s", "--jobs", "2", "-q"], None);
    assert_eq!(o.status.code(), Some(1), "{}\n{}", stdout(&o), stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("1 ran") && out.contains("1 failed"), "{out}");
    assert!(out.contains("FAILED path=_nonexistent_sarcos.mat,required=true") && out.contains("nonexistent"), "{out}");
    let failed = d.path().join("s/cells/path=_nonexistent_sarcos.mat,required=true");
    assert!(std::fs::read_to_string(failed.join("error.txt")).unwrap().contains("SARCOS"));
    assert!(!failed.join("run").exists(), "nothing half-written");
    // merge lists the failed cell and exits 1
    let o = harness(d.path(), &["merge", "s"], None);
    assert_eq!(o.status.code(), Some(1));
    let md = std::fs::read_to_string(d.path().join("s/merged.md")).unwrap();
    assert!(md.contains("FAILED `path=_nonexistent_sarcos.mat,required=true`"), "{md}");
    // resuming skips the complete cell and retries the failed one
    let o = harness(d.path(), &["sweep", f.to_str().unwrap(), "--out", "s", "-q"], None);
    assert!(stdout(&o).contains("0 ran, 1 skipped (already complete), 1 failed"), "{}", stdout(&o));
    // --array-index counts from 0 in the listed order; without a value it reads the environment
    let o = harness(d.path(), &["sweep", f.to_str().unwrap(), "--out", "s", "--array-index", "0"], None);
    assert!(stdout(&o).contains("already complete, skipped"), "{}", stdout(&o));
    let o = Command::new(bin())
        .args(["sweep", f.to_str().unwrap(), "--out", "s", "--array-index"])
        .current_dir(d.path())
        .env("XDG_CACHE_HOME", fresh_cache(d.path()))
        .env("JOB_COMPLETION_INDEX", "7")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("array index 7 is out of range"), "{}", stderr(&o));
    // the same sweep file after its base scenario changed: the complete cell is not silently
    // reused (its numbers are of the old scenario), the sweep says which cell and what to do
    let base = d.path().join("base.toml");
    let text = std::fs::read_to_string(root().join("scenarios/ci.toml"))
        .unwrap()
        .replace("urdf = \"../models/sarcos7.urdf\"", &format!("urdf = {:?}", sarcos7().display().to_string()));
    let text = text[..text.find("# Gates").unwrap()].to_string();
    std::fs::write(&base, &text).unwrap();
    let f2 = d.path().join("stale.toml");
    std::fs::write(
        &f2,
        format!(
            "scenario = {:?}\n[set]\n\"output.recording\" = false\n\"evaluation.seeds\" = 1\n\
             \"models.fit\" = [\"linear\"]\n[axes]\nseed = [1]\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    let sarcos = sarcos_dir();
    let args = ["sweep", f2.to_str().unwrap(), "--out", "st", "-q", "--sarcos", sarcos.to_str().unwrap()];
    let o = harness(d.path(), &args, None);
    assert_eq!(o.status.code(), Some(0), "{}\n{}", stdout(&o), stderr(&o));
    std::fs::write(&base, text.replace("rows = 6000 ", "rows = 5000 ")).unwrap();
    let o = harness(d.path(), &args, None);
    assert_eq!(o.status.code(), Some(2), "{}\n{}", stdout(&o), stderr(&o));
    assert!(stderr(&o).contains("was run with another scenario than the sweep now gives"), "{}", stderr(&o));
}

#[test]
fn compare_gates_a_regression_and_exits_by_the_bound() {
    let d = tempdir();
    let base = serde_json::json!({
        "tracking": {"tucker": {"rmse_rad": 0.020, "rmse_rad_std": 0.001}},
        "improvement": {"tucker": {"over_best_model_based": 1.2}},
        "offline": {"sim": {"tucker": {"nmse_mean": 10.0}}}
    });
    let mut new = base.clone();
    new["tracking"]["tucker"]["rmse_rad"] = serde_json::json!(0.0232);
    std::fs::write(d.path().join("base.json"), base.to_string()).unwrap();
    std::fs::write(d.path().join("new.json"), new.to_string()).unwrap();
    let cmp = |extra: &[&str]| {
        let mut a = vec!["compare", "base.json", "new.json"];
        a.extend_from_slice(extra);
        harness(d.path(), &a, None)
    };
    let o = cmp(&["--metric", "tracking.tucker.rmse_rad", "--max-regression", "10%"]);
    assert_eq!(o.status.code(), Some(1), "16 % worse than 10 %: {}", stdout(&o));
    assert!(stdout(&o).contains("REGRESSED") && stdout(&o).contains("+16.0%"), "{}", stdout(&o));
    let o = cmp(&["--metric", "tracking.tucker.rmse_rad", "--max-regression", "20%"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let o = cmp(&[]);
    assert_eq!(o.status.code(), Some(0), "nothing gated");
    assert!(stdout(&o).contains("offline.sim.tucker.nmse_mean"));
    let o = cmp(&["--metric", "tracking.svr.rmse_rad"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("tracking.svr.rmse_rad"), "{}", stderr(&o));
    std::fs::write(d.path().join("new.json"), "{ not json").unwrap();
    let o = cmp(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("new.json"), "{}", stderr(&o));
}

/// Processes whose command line mentions `needle`.
fn processes_with(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        if let Ok(c) = std::fs::read(e.path().join("cmdline")) {
            if String::from_utf8_lossy(&c).contains(needle) && pid != std::process::id() {
                out.push(pid);
            }
        }
    }
    out
}

#[test]
fn a_terminated_sweep_stops_its_cells_and_leaves_nothing_half_written() {
    let d = tempdir();
    let f = sweep_file(d.path());
    let sarcos = sarcos_dir();
    let mut parent = Command::new(bin())
        .args(["sweep", f.to_str().unwrap(), "--out", "s", "--jobs", "2", "--sarcos", sarcos.to_str().unwrap(), "-q"])
        .current_dir(d.path())
        .env("XDG_CACHE_HOME", fresh_cache(d.path()))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let cells = d.path().join("s/cells");
    let started = || {
        std::fs::read_dir(&cells)
            .map(|r| r.flatten().filter(|e| e.path().join("log.txt").exists()).count())
            .unwrap_or(0)
    };
    let t = Instant::now();
    while started() < 2 {
        assert!(t.elapsed() < Duration::from_secs(30), "the cells did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    // inside the cells' runs
    std::thread::sleep(Duration::from_millis(700));
    // the sweep file's path (unique to this test) is on the command line of the sweep and of its cells
    let needle = f.display().to_string();
    assert_eq!(processes_with(&needle).len(), 3, "the sweep and its two cells run");
    Command::new("kill").arg("-TERM").arg(parent.id().to_string()).status().unwrap();
    let st = parent.wait().unwrap();
    assert_eq!(st.code(), Some(143), "SIGTERM's exit code");
    let t = Instant::now();
    while !processes_with(&needle).is_empty() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "cell processes survived the sweep: {:?}",
            processes_with(&needle)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    for e in std::fs::read_dir(&cells).unwrap().flatten() {
        let names: Vec<String> = std::fs::read_dir(e.path())
            .unwrap()
            .flatten()
            .map(|x| x.file_name().to_string_lossy().into_owned())
            .collect();
        // an interrupted cell leaves no run directory, temporary or final (a cell that had finished keeps its complete one)
        assert!(!names.iter().any(|n| n.starts_with(".harness-")), "{}: {names:?}", e.path().display());
        if names.iter().any(|n| n == "run") {
            assert!(e.path().join("run/report.json").is_file(), "{}", e.path().display());
        }
    }
}

#[test]
fn merge_draws_the_crossover_of_a_two_axis_sweep() {
    // a small crossover sweep: error level x rows, one seed a cell, linear models only
    let d = tempdir();
    let f = d.path().join("cross.toml");
    std::fs::write(
        &f,
        format!(
            "scenario = {:?}\nname = \"cross\"\n[axes]\n\"nominal.error.scale\" = [0.0, 2.0]\n\"data.rows\" = [2000, 3000]\n\
             [set]\n\"output.recording\" = false\n\"evaluation.sarcos\" = false\n\"evaluation.seeds\" = 1\n\
             \"models.fit\" = [\"linear\"]\nthresholds = []\n\
             [[marks]]\nlabel = \"between\"\nnote = \"a test point\"\nat = {{ \"nominal.error.scale\" = 1.0, \"data.rows\" = 2500 }}\n\
             [[marks]]\nlabel = \"beyond\"\nat = {{ \"nominal.error.scale\" = 1.0, \"data.rows\" = 9000 }}\n",
            root().join("scenarios/ci.toml").display().to_string()
        ),
    )
    .unwrap();
    let o = harness(d.path(), &["sweep", f.to_str().unwrap(), "--out", "cross", "--jobs", "2", "-q"], None);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let o = harness(d.path(), &["merge", "cross"], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = d.path().join("cross");
    for png in ["crossover.png", "crossover_scale.png", "crossover_rows.png"] {
        let b = std::fs::read(dir.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert!(b.starts_with(b"\x89PNG"), "{png}");
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("merged.json")).unwrap()).unwrap();
    let c = &j["crossover"];
    assert_eq!(c["y_axis"], "nominal.error.scale");
    assert_eq!(c["x_axis"], "data.rows");
    let values = c["panels"][0]["values"].as_array().unwrap();
    assert_eq!(values.len(), 2);
    // each heat-map cell is its cell's best learned RMSE over best model-based RMSE
    for (yi, scale) in ["0.0", "2.0"].iter().enumerate() {
        for (xi, rows) in ["2000", "3000"].iter().enumerate() {
            let r: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(dir.join(format!("cells/scale={scale},rows={rows}/run/report.json"))).unwrap(),
            )
            .unwrap();
            let v = &r["verdict"];
            let (bl, mb) =
                (v["best_learned"]["name"].as_str().unwrap(), v["best_model_based"]["name"].as_str().unwrap());
            assert!(["linear", "linear_residual"].contains(&bl), "{bl}");
            let ratio =
                r["tracking"][bl]["rmse_rad"].as_f64().unwrap() / r["tracking"][mb]["rmse_rad"].as_f64().unwrap();
            let got = values[yi][xi].as_f64().unwrap();
            assert!((got - ratio).abs() < 1e-12, "scale {scale}, rows {rows}: {got} vs {ratio}");
        }
    }
    let md = std::fs::read_to_string(dir.join("merged.md")).unwrap();
    assert!(md.contains("## Crossover") && md.contains("| nominal.error.scale \\ data.rows | 2000 | 3000 |"), "{md}");
    assert!(md.contains("![crossover.png](crossover.png)"), "{md}");
    assert!(md.contains("Marked ○ between: nominal.error.scale = 1.0, data.rows = 2500 (a test point)"), "{md}");
    assert!(md.contains("Not marked: beyond (nominal.error.scale = 1.0, data.rows = 9000)"), "{md}");
}

#[test]
fn the_shipped_crossover_sweep_spans_the_effects_levels_and_marks_the_calibrated_arm_where_it_is() {
    let sw = harness::sweep::Sweep::from_path(&root().join("scenarios/sweeps/crossover.toml")).unwrap();
    let arm = arm();
    let mut levels = std::collections::BTreeSet::new();
    for c in &sw.cells {
        let sc = harness::scenario::Scenario::from_str_at(&sw.cell_text(c).unwrap(), &sw.scenario).unwrap();
        let level = sc.file.effects.level;
        levels.insert((level * 10.0) as i64);
        let nl = sc.plant_config(&arm).nonlinearity;
        assert_eq!(nl.lag.is_none() && nl.deadzone.is_none() && nl.stiction().is_none(), level == 0.0, "{}", c.id);
        if level == 2.0 {
            // ci.toml leaves the deadzone at its default width
            let d = harness::sim::effects::DeadzoneSection::default().width.0;
            assert_eq!(nl.deadzone.unwrap(), d.map(|w| 2.0 * w), "{}", c.id);
        }
    }
    assert_eq!(levels.into_iter().collect::<Vec<_>>(), [0, 10, 20]);
    // the mark of the calibrated arm holds that scenario's values of the axes
    let m = sw.marks.iter().find(|m| m.label == "figure8.toml").expect("the calibrated arm is marked");
    let cal = harness::scenario::Scenario::from_path(&root().join("scenarios/figure8.toml")).unwrap().file;
    let at = |k: &str| m.at.iter().find(|(a, _)| a == k).map(|(_, v)| v.clone()).unwrap();
    assert_eq!(at("nominal.error.scale").parse::<f64>().unwrap(), cal.nominal.error.scale);
    assert_eq!(at("data.rows").parse::<usize>().unwrap(), cal.data.rows);
    assert_eq!(at("effects.level").parse::<f64>().unwrap(), cal.effects.level);
    assert_eq!(at("controller.preview_s") == "\"auto\"", cal.controller.preview_s.is_auto());
}

#[test]
fn the_shipped_effects_sweep_switches_one_effect_off_per_cell() {
    let sw = harness::sweep::Sweep::from_path(&root().join("scenarios/sweeps/effects.toml")).unwrap();
    let ids: Vec<&str> = sw.cells.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids.len(), 11, "{ids:?}");
    assert!(ids[0].ends_with("none") && ids[1].ends_with("lag") && ids[10].ends_with("all"), "{ids:?}");
    let arm = arm();
    for (i, c) in sw.cells.iter().enumerate() {
        let text = sw.cell_text(c).unwrap();
        let sc = harness::scenario::Scenario::from_str_at(&text, &sw.scenario).unwrap();
        let nl = sc.plant_config(&arm).nonlinearity;
        // the lag is on in figure8.toml, off in the cells that switch it off
        assert_eq!(nl.lag.is_none(), i == 1 || i == 10, "{}", c.id);
        assert_eq!(nl.stiction().is_none(), i == 2 || i == 10, "{}", c.id);
        assert_eq!(sc.file.evaluation.seeds, 3);
    }
}
