"""Writes the ONNX fixtures of the tests (run from this directory:
python3 make_fixtures.py; needs the `onnx` and `numpy` packages).

mlp.onnx: tau = tanh(x W1 + b1) W2 + b2, float32, input x [N, 21] (q, qd, qdd),
output tau [N, 7], with weights given by formulas so that the Rust test
computes the same network independently (tests/onnx.rs, `fixture_mlp`):
    W1[i, h] = 0.2 sin(0.7 i + 1.3 h + 0.5)     i < 21, h < 16
    b1[h]    = 0.1 cos(0.9 h)
    W2[h, j] = 0.5 cos(0.4 h - 1.1 j + 0.2)     j < 7
    b2[j]    = 0.3 j - 1.0
mlp_batch1.onnx: the same network declared for one row, [1, 21].
mlp_f64.onnx: the same network in float64.
wrong_inputs.onnx: input [N, 20].   wrong_outputs.onnx: output [N, 6].
nan_above.onnx: the network times sqrt(0.5 - q1) / sqrt(0.5 - q1): the same
while q1 < 0.5 rad, NaN beyond (a model that fails mid-run; a product with
zero would be folded away by the optimiser).
two_outputs.onnx: the network with its hidden layer as a second output.
flat_rows.onnx: the output flattened row by row, [N*7, 1] (as skl2onnx writes
a multi-output MLPRegressor).
flat_joints.onnx: the output flattened joint by joint, [7*N, 1]: the same as
flat_rows for one row, a different order for a batch.
declared.onnx: mlp.onnx declaring its input columns in harness's order
(metadata harness_inputs); declared_other.onnx: declaring qd before q.

lstm.onnx: a model with memory, its recurrent state as explicit inputs and
outputs: inputs x [1, 1, 21] (one tick: sequence length 1, batch 1), h
[1, 1, 8], c [1, 1, 8]; outputs tau [1, 7], h_next, c_next [1, 1, 8]. One
ONNX LSTM node (hidden size 8, gates in ONNX's order i, o, f, c; sigmoid,
tanh, tanh), then tau = h_next W2 + b2, float32, weights by formulas
(tests/onnx.rs, `fixture_lstm`, computes the same in f64):
    W[g*8 + h, i] = 0.3 sin(0.5 i + 0.9 h + 1.7 g + 0.1)     g < 4, h < 8, i < 21
    R[g*8 + h, k] = 0.25 cos(0.6 k - 0.8 h + 1.1 g)          k < 8
    Wb[g*8 + h]   = 0.1 sin(h + g)      Rb[g*8 + h] = 0.05 cos(2 h - g)
    W2[h, j]      = 0.6 cos(0.3 h + 0.9 j)     b2[j] = 0.2 j - 0.5
lstm_no_next_c.onnx: the same with c_next not returned (3 inputs, 2 outputs).

window.onnx: a window model, input x [N, 3, 21] (the rows before, at and
after the one it is for), tau = tanh(x' W1 + b1) W2 + b2 with x' the window
flattened row by row ([N, 63]), float32:
    W1[i, h] = 0.15 sin(0.3 i + 1.1 h + 0.2)     i < 63, h < 16
    b1, W2, b2 as mlp.onnx's
window_flat.onnx: the same network taking the window flattened, [N, 63].
window_history.onnx: the same formulas on rows of 42 values (a window with
`measured` and `commands`: q, qd, qdd desired, q, qd measured, the command),
input x [N, 3, 42], W1 with i < 126.
"""
import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

H = 16


def weights(nin=21, nout=7):
    i = np.arange(nin)[:, None]
    h = np.arange(H)[None, :]
    w1 = 0.2 * np.sin(0.7 * i + 1.3 * h + 0.5)
    b1 = 0.1 * np.cos(0.9 * np.arange(H))
    hh = np.arange(H)[:, None]
    j = np.arange(nout)[None, :]
    w2 = 0.5 * np.cos(0.4 * hh - 1.1 * j + 0.2)
    b2 = 0.3 * np.arange(nout) - 1.0
    return w1, b1, w2, b2


INPUTS = ",".join(f"{v}{j}" for v in ("q", "qd", "qdd") for j in range(1, 8))
OTHER = ",".join(f"{v}{j}" for v in ("qd", "q", "qdd") for j in range(1, 8))


def mlp(path, nin=21, nout=7, batch="N", dtype=np.float32, nan_above=False, extra=None, inputs=None):
    elem = TensorProto.FLOAT if dtype == np.float32 else TensorProto.DOUBLE
    w1, b1, w2, b2 = (a.astype(dtype) for a in weights(nin, nout))
    inits = [
        numpy_helper.from_array(w1, "W1"),
        numpy_helper.from_array(b1, "b1"),
        numpy_helper.from_array(w2, "W2"),
        numpy_helper.from_array(b2, "b2"),
    ]
    nodes = [
        helper.make_node("Gemm", ["x", "W1", "b1"], ["h1"]),
        helper.make_node("Tanh", ["h1"], ["a1"]),
    ]
    out = "tau"
    if nan_above:
        out = "y"
        inits += [
            numpy_helper.from_array(np.array([0.5], dtype=dtype), "c"),
            numpy_helper.from_array(np.array([0], dtype=np.int64), "s0"),
            numpy_helper.from_array(np.array([1], dtype=np.int64), "s1"),
            numpy_helper.from_array(np.array([1], dtype=np.int64), "axis"),
        ]
        nodes += [
            helper.make_node("Slice", ["x", "s0", "s1", "axis"], ["q1"]),
            helper.make_node("Sub", ["c", "q1"], ["d"]),
            helper.make_node("Sqrt", ["d"], ["r"]),
            helper.make_node("Div", ["r", "r"], ["z"]),
        ]
    nodes.append(helper.make_node("Gemm", ["a1", "W2", "b2"], [out]))
    if nan_above:
        nodes.append(helper.make_node("Mul", ["y", "z"], ["tau"]))
    outputs = [helper.make_tensor_value_info("tau", elem, [batch, nout])]
    if extra == "two_outputs":
        outputs.append(helper.make_tensor_value_info("a1", elem, [batch, H]))
    if extra in ("flat_rows", "flat_joints"):
        nodes[-1].output[0] = "t"
        inits.append(numpy_helper.from_array(np.array([-1, 1], dtype=np.int64), "flat"))
        src = "t"
        if extra == "flat_joints":
            nodes.append(helper.make_node("Transpose", ["t"], ["tt"], perm=[1, 0]))
            src = "tt"
        nodes.append(helper.make_node("Reshape", [src, "flat"], ["tau"]))
        outputs = [helper.make_tensor_value_info("tau", elem, [None, 1])]
    graph = helper.make_graph(nodes, "mlp", [helper.make_tensor_value_info("x", elem, [batch, nin])], outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="harness-fixture")
    model.ir_version = 8
    if inputs is not None:
        helper.set_model_props(model, {"harness_inputs": inputs})
    onnx.checker.check_model(model)
    onnx.save(model, path)


mlp("mlp.onnx")
mlp("mlp_batch1.onnx", batch=1)
mlp("mlp_f64.onnx", dtype=np.float64)
mlp("wrong_inputs.onnx", nin=20)
mlp("wrong_outputs.onnx", nout=6)
mlp("nan_above.onnx", nan_above=True)
mlp("two_outputs.onnx", extra="two_outputs")
mlp("flat_rows.onnx", extra="flat_rows")
mlp("flat_joints.onnx", extra="flat_joints")
mlp("declared.onnx", inputs=INPUTS)
mlp("declared_other.onnx", inputs=OTHER)


HL = 8


def lstm(path, drop_c=False):
    g = np.arange(4)[:, None, None]
    h = np.arange(HL)[None, :, None]
    i = np.arange(21)[None, None, :]
    k = np.arange(HL)[None, None, :]
    w = (0.3 * np.sin(0.5 * i + 0.9 * h + 1.7 * g + 0.1)).reshape(1, 4 * HL, 21)
    r = (0.25 * np.cos(0.6 * k - 0.8 * h + 1.1 * g)).reshape(1, 4 * HL, HL)
    gg, hh = np.meshgrid(np.arange(4), np.arange(HL), indexing="ij")
    wb = (0.1 * np.sin(hh + gg)).reshape(4 * HL)
    rb = (0.05 * np.cos(2 * hh - gg)).reshape(4 * HL)
    b = np.concatenate([wb, rb]).reshape(1, 8 * HL)
    h2, j2 = np.meshgrid(np.arange(HL), np.arange(7), indexing="ij")
    w2 = 0.6 * np.cos(0.3 * h2 + 0.9 * j2)
    b2 = 0.2 * np.arange(7) - 0.5
    f32 = np.float32
    inits = [
        numpy_helper.from_array(w.astype(f32), "W"),
        numpy_helper.from_array(r.astype(f32), "R"),
        numpy_helper.from_array(b.astype(f32), "B"),
        numpy_helper.from_array(w2.astype(f32), "W2"),
        numpy_helper.from_array(b2.astype(f32), "b2"),
        numpy_helper.from_array(np.array([1, HL], dtype=np.int64), "flat"),
    ]
    nodes = [
        helper.make_node("LSTM", ["x", "W", "R", "B", "", "h", "c"], ["", "h_next", "c_next"], hidden_size=HL),
        helper.make_node("Reshape", ["h_next", "flat"], ["h_flat"]),
        helper.make_node("Gemm", ["h_flat", "W2", "b2"], ["tau"]),
    ]
    fl = TensorProto.FLOAT
    inputs = [
        helper.make_tensor_value_info("x", fl, [1, 1, 21]),
        helper.make_tensor_value_info("h", fl, [1, 1, HL]),
        helper.make_tensor_value_info("c", fl, [1, 1, HL]),
    ]
    outputs = [helper.make_tensor_value_info("tau", fl, [1, 7]), helper.make_tensor_value_info("h_next", fl, [1, 1, HL])]
    if not drop_c:
        outputs.append(helper.make_tensor_value_info("c_next", fl, [1, 1, HL]))
    graph = helper.make_graph(nodes, "lstm", inputs, outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="harness-fixture")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, path)


lstm("lstm.onnx")
lstm("lstm_no_next_c.onnx", drop_c=True)


def window(path, flat=False, row=21):
    n = 3 * row
    i = np.arange(n)[:, None]
    h = np.arange(H)[None, :]
    w1 = 0.15 * np.sin(0.3 * i + 1.1 * h + 0.2)
    _, b1, w2, b2 = weights()
    f32 = np.float32
    inits = [
        numpy_helper.from_array(w1.astype(f32), "W1"),
        numpy_helper.from_array(b1.astype(f32), "b1"),
        numpy_helper.from_array(w2.astype(f32), "W2"),
        numpy_helper.from_array(b2.astype(f32), "b2"),
        numpy_helper.from_array(np.array([-1, n], dtype=np.int64), "flat"),
    ]
    nodes = [] if flat else [helper.make_node("Reshape", ["x", "flat"], ["xf"])]
    src = "x" if flat else "xf"
    nodes += [
        helper.make_node("Gemm", [src, "W1", "b1"], ["h1"]),
        helper.make_node("Tanh", ["h1"], ["a1"]),
        helper.make_node("Gemm", ["a1", "W2", "b2"], ["tau"]),
    ]
    shape = ["N", n] if flat else ["N", 3, row]
    graph = helper.make_graph(
        nodes,
        "window",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, shape)],
        [helper.make_tensor_value_info("tau", TensorProto.FLOAT, ["N", 7])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="harness-fixture")
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, path)


window("window.onnx")
window("window_flat.onnx", flat=True)
window("window_history.onnx", row=42)
