"""Measure the Python overhead of biped_nmpc calls (docs/python.md).

    .venv/bin/python examples/overhead.py

Model calls: each figure is the best of 7 repeats of N calls, per call;
compare with the Rust times of docs/benchmarks.md (model/compute_terms
105 ns, model/forward_dynamics_dsp 301 ns on this machine).

BipedController.step: every call is timed in Python (perf_counter_ns
around the call) and the Rust work of the same call is its own
``diag["step_time_s"]`` (an Instant around `BipedController::step`); the
overhead of a call is the difference: reading q, qdot and the contact
flags, building the torque array and the diagnostics dict. Medians over
the calls of a 4 s run at the paper's initial state (40 ticks per second,
every tenth sample), split into ticks and plain samples.
"""

import statistics
import sys
import time
import timeit
from pathlib import Path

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

root = Path(__file__).resolve().parents[1]
path = sys.argv[1] if len(sys.argv) > 1 else root / "scenarios" / "paper.ron"
d = bn.Scenario.load(path).to_dict()
d["gait"]["steps"] = 3
scenario = bn.Scenario.from_dict(d)
# a realistic input: the project's own closed loop (3 steps), its logged
# state held over each control period, the contact flags from its phase
run = bn.simulate(scenario, as_frame=False)
log = run.log
ctrl = bn.BipedController(scenario)
dt = ctrl.sample_period
over = {True: [], False: []}
rust = {True: [], False: []}
n = len(log["t"])
for i in range(n):
    stance = "left" if log["step"][i] % 2 == 0 else "right"
    theta = np.array([log[f"theta{k}"][i] for k in range(1, 6)])
    thetadot = np.array([log[f"thetadot{k}"][i] for k in range(1, 6)])
    q, qd = bn.labels_to_links(theta, stance), bn.labels_to_links(thetadot, stance)
    both = log["phase"][i] == "dsp"
    contacts = (True, True) if both else (stance == "left", stance == "right")
    t_next = log["t"][i + 1] if i + 1 < n else log["t"][i] + 0.01
    k0 = round(log["t"][i] / dt)
    for k in range(k0, round(t_next / dt)):
        t0 = time.perf_counter_ns()
        torques, diag = ctrl.step(k * dt, q, qd, contacts)
        wall = (time.perf_counter_ns() - t0) * 1e-9
        over[diag["ticked"]].append(wall - diag["step_time_s"])
        rust[diag["ticked"]].append(diag["step_time_s"])
print(f"BipedController over {n} control ticks of a 3-step run ({ctrl.step_index} touchdowns seen):")
for ticked, name in [(False, "sample (sense + command)"), (True, "sample with an NMPC tick")]:
    o, r = statistics.median(over[ticked]), statistics.median(rust[ticked])
    q10, q90 = np.percentile(over[ticked], [10, 90])
    print(f"  step(), {name:26s} Rust {r * 1e6:9.2f} us, Python overhead {o * 1e6:6.2f} us "
          f"(10-90 %: {q10 * 1e6:.2f}-{q90 * 1e6:.2f} us; median of {len(over[ticked])} calls)")

# for scale: any call right after a solve pays for cold caches (the solve
# evicted the interpreter's working set), the binding or not
ocp = bn.Ocp.load(root / "crates" / "nmpc-core" / "tests" / "fixtures" / "tick_0500_ssp_mid.json")
after, warm = [], []
for _ in range(200):
    ocp.solve("sqp")
    t0 = time.perf_counter_ns()
    model.G(theta)
    after.append(time.perf_counter_ns() - t0)
    t0 = time.perf_counter_ns()
    model.G(theta)
    warm.append(time.perf_counter_ns() - t0)
print(f"Model.G(theta) right after an Ocp.solve: {statistics.median(after) / 1e3:.2f} us, "
      f"the call after it {statistics.median(warm) / 1e3:.2f} us (medians of 200)")
