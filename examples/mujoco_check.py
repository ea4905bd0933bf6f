"""The MJCF export against the project's model, in MuJoCo (docs/python.md).

    cargo xtask mjcf --root stance-foot --out out/biped-stance.xml
    .venv/bin/python examples/mujoco_check.py out/biped-stance.xml

With the stance foot hinged to the world, MuJoCo's qpos is q = R θ, so its
mass matrix M and bias forces (Coriolis + gravity) must satisfy
D = Rᵀ M R and H + G = Rᵀ qfrc_bias at every state.
"""

import sys

import mujoco
import numpy as np

import biped_nmpc as bn

path = sys.argv[1] if len(sys.argv) > 1 else "out/biped-stance.xml"
scenario = sys.argv[2] if len(sys.argv) > 2 else "scenarios/paper.ron"
m = mujoco.MjModel.from_xml_path(path)
d = mujoco.MjData(m)
model = bn.Model(bn.Scenario.load(scenario), plant=True)  # the plant's parameters
R = bn.r_matrix()
rng = np.random.default_rng(0)
err_d = err_b = 0.0
for _ in range(100):
    theta, thetadot = rng.uniform(-1, 1, 5), rng.uniform(-4, 4, 5)
    d.qpos[:], d.qvel[:] = R @ theta, R @ thetadot
    mujoco.mj_forward(m, d)
    M = np.zeros((5, 5))
    mujoco.mj_fullM(m, d, M)
    D, hg = model.D(theta), model.H(theta, thetadot) + model.G(theta)
    err_d = max(err_d, np.abs(R.T @ M @ R - D).max() / np.abs(D).max())
    err_b = max(err_b, np.abs(R.T @ d.qfrc_bias - hg).max() / np.abs(hg).max())
print(f"100 random states: max relative error D {err_d:.2e}, H + G {err_b:.2e}")
