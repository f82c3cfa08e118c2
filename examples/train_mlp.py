"""Trains a scikit-learn MLP on a `harness export` and writes it as ONNX.

    python3 examples/train_mlp.py EXPORT_DIR OUT_DIR

For every EXPORT_DIR/seed-<N>/ it fits an MLPRegressor (2 x 64 tanh units)
to the residual targets (u minus the scenario's residual base, N m) of the
training episodes, in the standardised units of the export's manifest,
keeps the epoch with the lowest error on the validation episodes (whole
episodes, as the built-in models do; no row-wise split of a time series),
and writes OUT_DIR/my_mlp_seed<N>.onnx (input x [N, 21] standardised,
output [N, 7] standardised) with OUT_DIR/my_mlp_seed<N>.std.json, the
standardisation harness applies around it. The held-out test episodes are
not read. Needs numpy, scikit-learn and skl2onnx (in a virtual environment:
python3 -m venv .venv && .venv/bin/pip install scikit-learn skl2onnx).
"""
import copy
import json
import pathlib
import sys

import numpy as np
from onnx import numpy_helper
from skl2onnx import to_onnx
from sklearn.neural_network import MLPRegressor

EPOCHS = 150


def main(export_dir, out_dir):
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = sorted(pathlib.Path(export_dir).glob("seed-*"))
    if not seeds:
        sys.exit(f"no seed-<N> directories in {export_dir}: run `harness export SCENARIO --out {export_dir}` first")
    for d in seeds:
        manifest = json.loads((d / "manifest.json").read_text())
        std = manifest["standardisation_residual"]
        xm, xs = np.array(std["x_mean"]), np.array(std["x_std"])
        ym, ys = np.array(std["y_mean"]), np.array(std["y_std"])

        def load(split):
            x = np.loadtxt(d / manifest["splits"][split]["file"], delimiter=",")[:, :21]
            y = np.loadtxt(d / manifest["splits"][split]["residual_file"], delimiter=",")
            return (x - xm) / xs, (y - ym) / ys

        x, y = load("train")
        xv, yv = load("val")
        net = MLPRegressor(hidden_layer_sizes=(64, 64), activation="tanh", learning_rate_init=1e-3,
                           batch_size=64, alpha=1e-4, random_state=manifest["seed"])
        best, best_val = None, np.inf
        for _ in range(EPOCHS):
            net.partial_fit(x, y)
            val = np.mean((net.predict(xv) - yv) ** 2)
            if val < best_val:
                best, best_val = copy.deepcopy(net), val
        onx = to_onnx(best, x[:1].astype(np.float32), target_opset=13)
        # skl2onnx flattens a multi-output regressor to [N * 7, 1]; declare [N, 7]
        for init in onx.graph.initializer:
            if init.name == "shape_tensor":
                init.CopyFrom(numpy_helper.from_array(np.array([-1, 7], dtype=np.int64), "shape_tensor"))
        onx.graph.output[0].type.tensor_type.shape.dim[1].dim_value = 7
        # declare the input columns' order as the export names it (harness refuses another)
        for key, value in manifest["columns"].get("onnx_metadata", {}).items():
            entry = onx.metadata_props.add()
            entry.key, entry.value = key, value
        name = f"my_mlp_seed{manifest['seed']}"
        (out / f"{name}.onnx").write_bytes(onx.SerializeToString())
        (out / f"{name}.std.json").write_text(json.dumps(std, indent=1) + "\n")
        print(f"seed {manifest['seed']}: {len(x)} training rows, validation nMSE {100 * best_val:.1f} % "
              f"(standardised residual) -> {out / name}.onnx")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
