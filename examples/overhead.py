"""Measure the Python overhead of biped_nmpc calls (docs/python.md).

    .venv/bin/python examples/overhead.py

Each figure is the best of 7 repeats of N calls, per call; compare with the
Rust times of docs/benchmarks.md (model/compute_terms 105 ns,
model/forward_dynamics_dsp 301 ns on this machine).
"""

import timeit

import numpy as np

import biped_nmpc as bn

model = bn.Model()
theta, thetadot = bn.seed_initial_state()
tau = np.zeros(5)
theta_list = [float(x) for x in theta]
N = 20000
cases = {
    "Model.G(theta ndarray)": lambda: model.G(theta),
    "Model.G(theta list)": lambda: model.G(theta_list),
    "Model.D(theta)": lambda: model.D(theta),
    "Model.forward_dynamics(..., 'ssp')": lambda: model.forward_dynamics(theta, thetadot, tau),
    "Model.forward_dynamics(..., 'dsp')": lambda: model.forward_dynamics(theta, thetadot, tau, "dsp"),
    "relative_angles(theta)": lambda: bn.relative_angles(theta),
    "numpy reference: theta.copy()": lambda: theta.copy(),
}
for name, f in cases.items():
    best = min(timeit.repeat(f, number=N, repeat=7)) / N
    print(f"{name:40s} {best * 1e6:7.2f} us per call")
