"""Trains a scikit-learn model of a window of rows on a `harness export`
and writes it as ONNX: the worked example of a window model.

    python3 examples/train_window.py EXPORT_DIR OUT_DIR [PAST]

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


def main(export_dir, out_dir, past):
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = sorted(pathlib.Path(export_dir).glob("seed-*"))
    if not seeds:
        sys.exit(f"no seed-<N> directories in {export_dir}: run `harness export SCENARIO --out {export_dir}` first")
    for d in seeds:
        manifest = json.loads((d / "manifest.json").read_text())

        def load(split):
            s = manifest["splits"][split]
            x = np.loadtxt(d / s["file"], delimiter=",")[:, :21]
            y = np.loadtxt(d / s["residual_file"], delimiter=",")
            return windows(x, s["rows_per_episode"], past), y

        x, y = load("train")
        xv, yv = load("val")
        best, best_val = None, np.inf
        for alpha in ALPHAS:
            model = make_pipeline(StandardScaler(), Ridge(alpha=alpha)).fit(x, y)
            val = np.mean((model.predict(xv) - yv) ** 2 / yv.var(axis=0))
            if val < best_val:
                best, best_val, best_alpha = model, val, alpha
        onx = to_onnx(best, x[:1].astype(np.float32), target_opset={"": 13, "ai.onnx.ml": 3})
        name = f"my_window_seed{manifest['seed']}"
        (out / f"{name}.onnx").write_bytes(onx.SerializeToString())
        print(f"seed {manifest['seed']}: {len(x)} training windows of {past + 1} rows, alpha {best_alpha}, "
              f"validation nMSE {100 * best_val:.1f} % (residual) -> {out / name}.onnx")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) == 4 else 10)
