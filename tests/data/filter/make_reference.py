"""Writes zero_phase_reference.csv, the independent reference of the
zero-phase differentiation test (tests/protocol.rs): a velocity-like signal
sampled at 1 kHz, and its derivative by numpy.gradient (central differences,
one-sided at the two ends) low-passed forward and backward by
scipy.signal.filtfilt with a second-order Butterworth at 20 Hz
(scipy.signal.butter), odd padding of 100 samples at both ends (padtype="odd",
the initial state at steady state with the first padded value, as
scipy.signal.lfilter_zi gives). Run from this directory: python3
make_reference.py (needs numpy and scipy).
"""
import numpy as np
from scipy import signal

FS, FC, PAD, N = 1000.0, 20.0, 100, 600
k = np.arange(N)
# a slow sine, a faster one near the cutoff, a ramp and a step in slope near
# the end, so both ends and the padding matter
v = np.sin(0.011 * k) + 0.3 * np.cos(0.09 * k + 0.4) + 2e-4 * k + 0.5 * np.maximum(k - 560, 0) / 40.0
d = np.gradient(v, 1.0 / FS)
b, a = signal.butter(2, FC / (FS / 2))
ref = signal.filtfilt(b, a, d, padtype="odd", padlen=PAD)
with open("zero_phase_reference.csv", "w") as f:
    f.write("# v, filtfilt(butter(2, 20 Hz at 1 kHz), gradient(v)), odd padding of 100\n")
    for x, y in zip(v, ref):
        f.write(f"{float(x)!r},{float(y)!r}\n")
