"""Writes the fixtures exported by PyTorch (run from this directory:
python3 make_torch_fixtures.py; needs `torch`, `onnx` and, for the
exporter torch calls by default from 2.9 on, `onnxscript`). The tests read
the files only; they need no Python.

What a PyTorch user writes, with the networks of make_fixtures.py (the same
weights, by the same formulas, so tests/onnx.rs checks them against the same
Rust recomputations):

torch_mlp.onnx: nn.Sequential(Linear(21, 16), Tanh(), Linear(16, 7)), float32,
    exported by torch.onnx.export with a dynamic batch axis
    (dynamic_axes={"x": {0: "N"}, "tau": {0: "N"}}), input "x" [N, 21],
    output "tau" [N, 7]: mlp.onnx's network.
torch_lstm.onnx: nn.LSTM(21, 8) then nn.Linear(8, 7) on its output, the
    recurrent state as explicit inputs and outputs: forward(x, h, c) with x
    [1, 1, 21] (one tick: sequence length 1, batch 1), h and c [1, 1, 8],
    returning tau [1, 7], h_next and c_next [1, 1, 8] (input_names=["x", "h",
    "c"], output_names=["tau", "h_next", "c_next"]): lstm.onnx's network.
    PyTorch orders an LSTM's gates i, f, g, o and ONNX i, o, f, c; the
    exporter reorders them, so the weights set below are lstm.onnx's gates
    taken in PyTorch's order.

Both are written by the exporter torch.onnx.export uses by default in the
installed version (`dynamo` = True from torch 2.9 on, the TorchScript-based
one before), and as torch_*_script.onnx by the TorchScript-based exporter
(`dynamo=False`) when the installed torch still has it. The default
exporter stores the weights in a file beside the graph (torch_mlp.onnx.data,
torch_lstm.onnx.data), as a user's file comes. Written here with torch 2.16.0
(CPU), onnx 1.24, onnxscript 0.7.2; the producer and its version are in each
file. With onnxruntime installed, the script checks every file against
PyTorch to 1e-5.
"""
import inspect

import numpy as np
import torch
from torch import nn

H = 16
HL = 8


def mlp():
    i = np.arange(21)[:, None]
    h = np.arange(H)[None, :]
    w1 = 0.2 * np.sin(0.7 * i + 1.3 * h + 0.5)
    b1 = 0.1 * np.cos(0.9 * np.arange(H))
    hh = np.arange(H)[:, None]
    j = np.arange(7)[None, :]
    w2 = 0.5 * np.cos(0.4 * hh - 1.1 * j + 0.2)
    b2 = 0.3 * np.arange(7) - 1.0
    net = nn.Sequential(nn.Linear(21, H), nn.Tanh(), nn.Linear(H, 7))
    with torch.no_grad():
        net[0].weight.copy_(torch.tensor(w1.T))
        net[0].bias.copy_(torch.tensor(b1))
        net[2].weight.copy_(torch.tensor(w2.T))
        net[2].bias.copy_(torch.tensor(b2))
    return net.eval()


class Lstm(nn.Module):
    def __init__(self):
        super().__init__()
        self.lstm = nn.LSTM(21, HL)
        self.out = nn.Linear(HL, 7)
        # lstm.onnx's weights, gate g in ONNX's order (i, o, f, c)
        g = np.arange(4)[:, None, None]
        h = np.arange(HL)[None, :, None]
        i = np.arange(21)[None, None, :]
        k = np.arange(HL)[None, None, :]
        w = 0.3 * np.sin(0.5 * i + 0.9 * h + 1.7 * g + 0.1)
        r = 0.25 * np.cos(0.6 * k - 0.8 * h + 1.1 * g)
        gg, hh = np.meshgrid(np.arange(4), np.arange(HL), indexing="ij")
        wb = 0.1 * np.sin(hh + gg)
        rb = 0.05 * np.cos(2 * hh - gg)
        # PyTorch's gates i, f, g, o are ONNX's gates 0, 2, 3, 1
        order = [0, 2, 3, 1]
        h2, j2 = np.meshgrid(np.arange(HL), np.arange(7), indexing="ij")
        w2 = 0.6 * np.cos(0.3 * h2 + 0.9 * j2)
        b2 = 0.2 * np.arange(7) - 0.5
        with torch.no_grad():
            self.lstm.weight_ih_l0.copy_(torch.tensor(w[order].reshape(4 * HL, 21)))
            self.lstm.weight_hh_l0.copy_(torch.tensor(r[order].reshape(4 * HL, HL)))
            self.lstm.bias_ih_l0.copy_(torch.tensor(wb[order].reshape(4 * HL)))
            self.lstm.bias_hh_l0.copy_(torch.tensor(rb[order].reshape(4 * HL)))
            self.out.weight.copy_(torch.tensor(w2.T))
            self.out.bias.copy_(torch.tensor(b2))

    def forward(self, x, h, c):
        y, (h_next, c_next) = self.lstm(x, (h, c))
        return self.out(y[0]), h_next, c_next


def export(model, args, path, names, dynamic, dynamo):
    kw = dict(input_names=names[0], output_names=names[1])
    if dynamo is not None:
        kw["dynamo"] = dynamo
    if dynamic:
        if dynamo:
            kw["dynamic_shapes"] = ({0: torch.export.Dim("N")},)
        else:
            kw["dynamic_axes"] = {"x": {0: "N"}, "tau": {0: "N"}}
    torch.onnx.export(model, args, path, **kw)
    print("wrote", path)


def main():
    has_dynamo = "dynamo" in inspect.signature(torch.onnx.export).parameters
    default_dynamo = has_dynamo and inspect.signature(torch.onnx.export).parameters["dynamo"].default is True
    x = torch.zeros(2, 21)
    seq = (torch.zeros(1, 1, 21), torch.zeros(1, 1, HL), torch.zeros(1, 1, HL))
    names_mlp = (["x"], ["tau"])
    names_lstm = (["x", "h", "c"], ["tau", "h_next", "c_next"])
    # the default exporter of the installed torch
    export(mlp(), (x,), "torch_mlp.onnx", names_mlp, True, True if default_dynamo else None)
    export(Lstm().eval(), seq, "torch_lstm.onnx", names_lstm, False, True if default_dynamo else None)
    if default_dynamo:
        export(mlp(), (x,), "torch_mlp_script.onnx", names_mlp, True, False)
        export(Lstm().eval(), seq, "torch_lstm_script.onnx", names_lstm, False, False)
    check_with_onnxruntime(default_dynamo)


def check_with_onnxruntime(default_dynamo):
    """Each file predicts what PyTorch does (when onnxruntime is installed)."""
    try:
        import onnxruntime as ort
    except ImportError:
        print("onnxruntime not installed: the files are not checked against PyTorch")
        return
    rng = np.random.default_rng(0)
    xs = rng.standard_normal((5, 21)).astype(np.float32)
    suffixes = ["", "_script"] if default_dynamo else [""]
    with torch.no_grad():
        want_mlp = mlp()(torch.tensor(xs)).numpy()
        lstm = Lstm().eval()
        h = torch.zeros(1, 1, HL)
        c = torch.zeros(1, 1, HL)
        want_lstm = []
        for x in xs:
            tau, h, c = lstm(torch.tensor(x).reshape(1, 1, 21), h, c)
            want_lstm.append(tau.numpy()[0])
    for sfx in suffixes:
        got = ort.InferenceSession(f"torch_mlp{sfx}.onnx").run(None, {"x": xs})[0]
        s = ort.InferenceSession(f"torch_lstm{sfx}.onnx")
        h = np.zeros((1, 1, HL), np.float32)
        c = np.zeros((1, 1, HL), np.float32)
        worst = 0.0
        for x, w in zip(xs, want_lstm):
            tau, h, c = s.run(None, {"x": x.reshape(1, 1, 21), "h": h, "c": c})
            worst = max(worst, float(np.abs(tau[0] - w).max()))
        print(f"onnxruntime against PyTorch: torch_mlp{sfx} {np.abs(got - want_mlp).max():.1e}, torch_lstm{sfx} {worst:.1e}")
        assert np.abs(got - want_mlp).max() < 1e-5 and worst < 1e-5


if __name__ == "__main__":
    main()
