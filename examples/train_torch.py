"""Trains a small windowed MLP in PyTorch on a `harness export` and writes
it as ONNX: the PyTorch worked example (examples/my_torch.toml).

    python3 examples/train_torch.py EXPORT_DIR OUT_DIR [PAST]

For every EXPORT_DIR/seed-<N>/ it builds, for each row of the training and
validation episodes, the window harness feeds a model declared with
`window = { past = PAST, preview = 0, stride = 1 }`: the PAST rows before
it and the row, oldest first, within the row's episode (its first row
repeated before its start; `rows_per_episode` in the manifest says where
episodes end), flattened to (PAST + 1) * 21 columns. The target is the
residual (u minus the residual base, N m).

The network standardises its inputs and outputs with the training rows'
mean and std inside the graph, then Linear((PAST + 1) * 21, 64), Tanh,
Linear(64, 64), Tanh, Linear(64, 7), the last layer starting at zero (the
training mean). Adam (lr 1e-3), minibatches of 256,
at most 150 epochs; the epoch with the lowest validation nMSE is kept
(patience 15). torch.onnx.export writes OUT_DIR/my_torch_seed<N>.onnx
(input "x" [N, (PAST + 1) * 21] in physical units, output "tau" [N, 7],
a dynamic batch axis). The held-out test episodes are not read. Seeded and
single-threaded: the same export gives the same network. Needs torch,
onnx and numpy (and onnxscript for the exporter torch uses by default).
"""
import json
import pathlib
import sys

import numpy as np
import torch
from torch import nn


def windows(x, rows_per_episode, past):
    """Each row's window within its episode, flattened, oldest row first."""
    out, start = [], 0
    for n in rows_per_episode:
        ep = x[start:start + n]
        idx = np.arange(n)[:, None] + np.arange(-past, 1)[None, :]
        out.append(ep[np.clip(idx, 0, n - 1)].reshape(n, -1))
        start += n
    return np.vstack(out)


class WindowMlp(nn.Module):
    def __init__(self, x, y):
        super().__init__()
        self.register_buffer("x_mean", torch.tensor(x.mean(0), dtype=torch.float32))
        self.register_buffer("x_std", torch.tensor(x.std(0) + 1e-6, dtype=torch.float32))
        self.register_buffer("y_mean", torch.tensor(y.mean(0), dtype=torch.float32))
        self.register_buffer("y_std", torch.tensor(y.std(0) + 1e-6, dtype=torch.float32))
        self.net = nn.Sequential(nn.Linear(x.shape[1], 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 7))
        # it starts at the training mean: what it learns is measured against predicting that
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, x):
        return self.net((x - self.x_mean) / self.x_std) * self.y_std + self.y_mean


def nmse(model, x, y):
    with torch.no_grad():
        e = model(x) - y
    return float(((e ** 2).mean(0) / y.var(0)).mean())


def train(x, y, xv, yv, seed):
    torch.manual_seed(seed)
    model = WindowMlp(x, y)
    x, y, xv, yv = (torch.tensor(a, dtype=torch.float32) for a in (x, y, xv, yv))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    best, best_state, since = np.inf, None, 0
    g = torch.Generator().manual_seed(seed)
    for epoch in range(150):
        for idx in torch.randperm(len(x), generator=g).split(256):
            opt.zero_grad()
            loss = (((model(x[idx]) - y[idx]) / model.y_std) ** 2).mean()
            loss.backward()
            opt.step()
        val = nmse(model, xv, yv)
        if val < best:
            best, best_state, since = val, {k: v.clone() for k, v in model.state_dict().items()}, 0
        else:
            since += 1
            if since >= 15:
                break
    model.load_state_dict(best_state)
    return model, best, epoch + 1


def export(model, width, path):
    x0 = torch.zeros(1, width)
    kw = dict(input_names=["x"], output_names=["tau"], dynamic_axes={"x": {0: "N"}, "tau": {0: "N"}})
    # the TorchScript-based exporter writes one self-contained file; a torch
    # without the choice uses its only exporter
    try:
        torch.onnx.export(model, (x0,), str(path), dynamo=False, **kw)
    except TypeError:
        torch.onnx.export(model, (x0,), str(path), **kw)


def main(export_dir, out_dir, past):
    torch.set_num_threads(1)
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
        model, val, epochs = train(x, y, xv, yv, manifest["seed"])
        path = out / f"my_torch_seed{manifest['seed']}.onnx"
        export(model.eval(), x.shape[1], path)
        print(f"seed {manifest['seed']}: {len(x)} training windows of {past + 1} rows, {epochs} epochs, "
              f"validation nMSE {100 * val:.1f} % (residual) -> {path}")


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) not in (2, 3):
        sys.exit(__doc__)
    main(args[0], args[1], int(args[2]) if len(args) == 3 else 10)
