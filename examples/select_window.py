"""Picks the ridge penalty of examples/train_window.py's windows in closed
loop, per seed, on movements the evaluation does not run.

    python3 examples/select_window.py HARNESS EXPORT_DIR MODELS_DIR

(MODELS_DIR: examples/models, where both scenarios look.)

For every penalty of train_window.ALPHAS it trains the three windows of
examples/reversals_windows.toml (the desired state; with the measured q, qd;
with the command a row before too) on EXPORT_DIR's training episodes with
that penalty on every seed, copies them to MODELS_DIR/select/current/ and
runs HARNESS on examples/reversals_windows_select.toml: the same arm and
seeds tracking three movements drawn per seed (none of the evaluation's
named references). Per seed and window it keeps the penalty whose drawn
references track best (pooled RMSE; a diverged run counts as worst) and
writes it as MODELS_DIR/my_window{,_measured,_history}_cl_seed<N>.onnx, the
`*_cl` entries of examples/reversals_windows.toml. Needs what
train_window.py needs.
"""
import json
import math
import pathlib
import shutil
import subprocess
import sys

import train_window

HERE = pathlib.Path(__file__).resolve().parent
WINDOWS = {"win_desired": None, "win_measured": "measured", "win_history": "history"}


def stem(kind):
    return f"my_window{'_' + kind if kind else ''}"


def main(harness, export_dir, models_dir):
    models = pathlib.Path(models_dir).resolve()
    select = models / "select"
    current = select / "current"
    scores = {}  # (window, seed) -> [(rmse, alpha)]
    for alpha in train_window.ALPHAS:
        cand = select / f"alpha_{alpha:g}"
        for kind in WINDOWS.values():
            train_window.main(export_dir, cand, 10, kind, [alpha])
        if current.exists():
            shutil.rmtree(current)
        shutil.copytree(cand, current)
        out = select / f"run_alpha_{alpha:g}"
        subprocess.run([harness, "run", str(HERE / "reversals_windows_select.toml"), "--out", str(out),
                        "--force", "--no-rrd", "-q"], check=True)
        report = json.loads((out / "report.json").read_text())
        for run in report["seeds"]["runs"]:
            for name in WINDOWS:
                t = run["tracking"].get(name, {}).get("rmse_rad")
                ok = t is not None and math.isfinite(t)
                scores.setdefault((name, run["seed"]), []).append((t if ok else math.inf, alpha))
                print(f"alpha {alpha:g} seed {run['seed']} {name}: drawn RMSE "
                      f"{1e3 * t:.1f} mrad" if ok else f"alpha {alpha:g} seed {run['seed']} {name}: diverged")
    for (name, seed), s in sorted(scores.items()):
        rmse, alpha = min(s)
        src = select / f"alpha_{alpha:g}" / f"{stem(WINDOWS[name])}_seed{seed}.onnx"
        dst = models / f"{stem(WINDOWS[name])}_cl_seed{seed}.onnx"
        shutil.copyfile(src, dst)
        print(f"seed {seed} {name}: alpha {alpha:g} (drawn RMSE {1e3 * rmse:.1f} mrad) -> {dst}")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
