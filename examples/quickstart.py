"""Quick start of the biped_nmpc package (docs/python.md).

    scripts/python-env.sh && .venv/bin/python examples/quickstart.py
"""

import numpy as np

import biped_nmpc as bn

# the model at the seed's initial condition (spec Section 15)
model = bn.Model()
theta, thetadot = bn.seed_initial_state()
print("D =\n", model.D(theta).round(6))
print("G =", model.G(theta).round(6))
acc, lam = model.forward_dynamics(theta, thetadot, tau=np.zeros(5), phase="dsp")
print("DSP thetaddot =", acc.round(6), " rear-foot force =", lam.round(6))

# a short closed-loop run of the paper scenario (2 steps instead of 10)
sc = bn.Scenario.load("scenarios/paper.ron")
d = sc.to_dict()
d["gait"]["steps"] = 2
run = bn.simulate(bn.Scenario.from_dict(d))
print(run.summary["status"], run.summary["steps_completed"], "steps,",
      f"RMS tracking error {run.summary['rms_tracking_error_deg_all']:.3f} deg")
log = run.log  # pandas.DataFrame when pandas is installed, else dict of arrays
print("last hip height", float(np.asarray(log["hip_y"])[-1]), "m")

# one tick's OCP, as `cargo xtask ocp --at 0.5`, solved as `cargo xtask solve --json`
ocp = bn.Ocp.from_scenario(sc, t=0.5)
r = ocp.solve("riccati")
print(f"OCP at t0 = {ocp.t0:.3f} s ({ocp.phases}): {r['status']}, cost {r['cost']:.6f}, "
      f"{r['iterations']} iterations, tau_0 = {r['tau'][0].round(3)}")

# the walking controller for another simulator: link pitches and contacts in
ctrl = bn.BipedController(sc)
q, qd = bn.labels_to_links(theta, "left"), bn.labels_to_links(thetadot, "left")
torques, diag = ctrl.step(0.0, q, qd, (True, True))
print("joint torques [left hip, knee, ankle, right hip, knee, ankle] =", torques.round(3),
      diag["status"], diag["phase"])
