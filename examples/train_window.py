"""Trains a scikit-learn model of a window of rows on a `harness export`
and writes it as ONNX: the worked example of a window model.

    python3 examples/train_window.py EXPORT_DIR OUT_DIR [PAST] [--history | --measured] [--alpha A]

For every EXPORT_DIR/seed-<N>/ it builds, for each row of the training
and validation episodes, the window harness feeds a model declared with
`window = { past = PAST, preview = 0, stride = 1 }` (examples/my_window.toml):
the PAST rows before it and the row, oldest first, taken within the row's
episode, the episode's first row repeated before its start
(`rows_per_episode` in the manifest says where episodes end), flattened
to PAST + 1 rows of 21 columns. It fits make_pipeline(StandardScaler(),
Ridge(alpha)) to the residual targets (u minus the residual base, N m),
alpha picked on the validation episodes, and writes
OUT_DIR/my_window_seed<N>.onnx (skl2onnx: an ai.onnx.ml Scaler and a
LinearRegressor; input x [N, (PAST + 1) * 21] in physical units, output
[N, 7] N m). The held-out test episodes are not read. Needs numpy,
scikit-learn and skl2onnx.

With --history it builds the windows of `window = { past = PAST, preview =
0, stride = 1, measured = true, commands = true }` from the
`*_sequences.csv` files instead: each of the window's rows holds the row's
21 inputs, then the measured q, qd at its command's time (`qm_*`, `qdm_*`)
and the command sent one row before (`u_prev_*`), 42 columns, as the
manifest's `loop.window_history` says; it writes
OUT_DIR/my_window_history_seed<N>.onnx (input [N, (PAST + 1) * 42]).
With --measured, the same without the commands (`measured = true` alone,
35 columns a row): OUT_DIR/my_window_measured_seed<N>.onnx.

With --alpha A the penalty is A on every seed instead of the validation
episodes' pick (examples/select_window.py picks it on closed-loop runs).
"""
import json
import pathlib
import sys

import numpy as np
from skl2onnx import to_onnx
from sklearn.linear_model import Ridge
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

ALPHAS = [1e-2, 1e-1, 1.0, 10.0, 1e2, 1e3, 1e4]


def windows(x, rows_per_episode, past):
    """Each row's window within its episode, flattened, oldest row first."""
    out, start = [], 0
    for n in rows_per_episode:
        ep = x[start:start + n]
        idx = np.arange(n)[:, None] + np.arange(-past, 1)[None, :]
        out.append(ep[np.clip(idx, 0, n - 1)].reshape(n, -1))
        start += n
    return np.vstack(out)


def history_rows(d, split, groups):
    """The split's rows with their history: 21 inputs, then qm, qdm (and u_prev): 35 or 42 columns."""
    path = d / f"{split}_sequences.csv"
    header = path.open().readline().strip().split(",")
    seq = np.loadtxt(path, delimiter=",", skiprows=1)
    cols = [header.index(f"{g}_{j}") for g in ("q", "qd", "qdd") + groups for j in range(1, 8)]
    return seq[:, cols]


def main(export_dir, out_dir, past, history, alphas=ALPHAS):
    groups = {"history": ("qm", "qdm", "u_prev"), "measured": ("qm", "qdm")}.get(history)
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = sorted(pathlib.Path(export_dir).glob("seed-*"))
    if not seeds:
        sys.exit(f"no seed-<N> directories in {export_dir}: run `harness export SCENARIO --out {export_dir}` first")
    for d in seeds:
        manifest = json.loads((d / "manifest.json").read_text())

        def load(split):
            s = manifest["splits"][split]
            x = history_rows(d, split, groups) if history else np.loadtxt(d / s["file"], delimiter=",")[:, :21]
            y = np.loadtxt(d / s["residual_file"], delimiter=",")
            return windows(x, s["rows_per_episode"], past), y

        x, y = load("train")
        xv, yv = load("val")
        best, best_val = None, np.inf
        for alpha in alphas:
            model = make_pipeline(StandardScaler(), Ridge(alpha=alpha)).fit(x, y)
            val = np.mean((model.predict(xv) - yv) ** 2 / yv.var(axis=0))
            if val < best_val:
                best, best_val, best_alpha = model, val, alpha
        onx = to_onnx(best, x[:1].astype(np.float32), target_opset={"": 13, "ai.onnx.ml": 3})
        name = f"my_window{'_' + history if history else ''}_seed{manifest['seed']}"
        (out / f"{name}.onnx").write_bytes(onx.SerializeToString())
        print(f"seed {manifest['seed']}: {len(x)} training windows of {past + 1} rows, alpha {best_alpha}, "
              f"validation nMSE {100 * best_val:.1f} % (residual) -> {out / name}.onnx")


if __name__ == "__main__":
    argv = sys.argv[1:]
    alphas = ALPHAS
    if "--alpha" in argv:
        i = argv.index("--alpha")
        if i + 1 >= len(argv):
            sys.exit(__doc__)
        alphas = [float(argv[i + 1])]
        del argv[i:i + 2]
    flags = [a for a in argv if a in ("--history", "--measured")]
    args = [a for a in argv if a not in flags]
    if len(args) not in (2, 3) or len(flags) > 1:
        sys.exit(__doc__)
    main(args[0], args[1], int(args[2]) if len(args) == 3 else 10, flags[0][2:] if flags else None, alphas)
