"""Writes the fixtures of scikit-learn pipelines as skl2onnx converts them
(run from this directory: python3 make_sklearn_fixtures.py; needs
scikit-learn, skl2onnx, onnxruntime and numpy; the tests need no Python).
Written with scikit-learn 1.9.1, skl2onnx 1.20.0, onnxruntime 1.32.0.

The training rows are given by formulas: 400 rows of 21 columns at the
scales of q (rad), qd (rad/s) and qdd (rad/s^2), and 7 targets of them
(torque-like, N m). Each pipeline is fitted on them, converted with
skl2onnx (input "x" float32 [N, 21]) and written with its predictions on 64
other rows, in sklearn_<name>.csv: 21 input columns then 7 columns that
scikit-learn's own predict() gives (float64). tests/onnx.rs runs the ONNX
file with harness and compares.

sklearn_scaler_mlp.onnx:    make_pipeline(StandardScaler(), MLPRegressor)
                            (ai.onnx.ml Scaler, then MatMul/Add/Relu)
sklearn_minmax_ridge.onnx:  make_pipeline(MinMaxScaler(), Ridge)
                            (ai.onnx.ml Scaler and LinearRegressor)
sklearn_scaler_svr.onnx:    make_pipeline(StandardScaler(), SVR) on the first
                            target (ai.onnx.ml SVMRegressor, which harness
                            refuses by name)
"""
import warnings

import numpy as np
import onnxruntime
import skl2onnx
import sklearn
from skl2onnx import convert_sklearn
from skl2onnx.common.data_types import FloatTensorType
from sklearn.linear_model import Ridge
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import MinMaxScaler, StandardScaler
from sklearn.svm import SVR

warnings.filterwarnings("ignore", category=UserWarning)  # the MLP's ConvergenceWarning
SCALE = np.array([1.0] * 7 + [2.0] * 7 + [15.0] * 7)


def rows(n, phase):
    k = np.arange(n)[:, None]
    i = np.arange(21)[None, :]
    return SCALE * np.sin(0.37 * k + 1.1 * i + phase) * np.cos(0.011 * k * (i + 1) + 0.3)


def targets(x):
    q, qd, qdd = x[:, :7], x[:, 7:14], x[:, 14:]
    j = np.arange(7)
    return 5.0 * np.sin(q + 0.2 * j) + 0.8 * np.tanh(qd) + 0.05 * (j + 1) * qdd


def write(name, pipe, y_cols=7):
    x = rows(400, 0.0)
    y = targets(x)
    pipe.fit(x, y if y_cols == 7 else y[:, 0])
    onx = convert_sklearn(
        pipe,
        initial_types=[("x", FloatTensorType([None, 21]))],
        target_opset={"": 17, "ai.onnx.ml": 3},
    )
    onx.producer_name = f"skl2onnx {skl2onnx.__version__} (scikit-learn {sklearn.__version__})"
    with open(f"sklearn_{name}.onnx", "wb") as f:
        f.write(onx.SerializeToString())
    probe = rows(64, 0.5)
    pred = pipe.predict(probe).reshape(64, -1)
    header = ",".join([f"x{i}" for i in range(21)] + [f"y{j}" for j in range(pred.shape[1])])
    np.savetxt(f"sklearn_{name}.csv", np.hstack([probe, pred]), delimiter=",", header=header, comments="", fmt="%.9g")
    ops = sorted({(n.domain or "ai.onnx", n.op_type) for n in onx.graph.node})
    # the converted file against scikit-learn, as onnxruntime runs it
    sess = onnxruntime.InferenceSession(onx.SerializeToString(), providers=["CPUExecutionProvider"])
    ort = sess.run(None, {"x": probe.astype(np.float32)})[0].reshape(64, -1)
    print(name, ops, "onnxruntime vs scikit-learn: largest deviation %.2e" % np.abs(ort - pred).max())


write("scaler_mlp", make_pipeline(StandardScaler(), MLPRegressor(hidden_layer_sizes=(32,), max_iter=300, random_state=0)))
write("minmax_ridge", make_pipeline(MinMaxScaler(), Ridge(alpha=0.1)))
write("scaler_svr", make_pipeline(StandardScaler(), SVR(C=10.0)), y_cols=1)
