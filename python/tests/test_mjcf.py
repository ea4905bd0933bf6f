"""The MJCF export (`cargo xtask mjcf`) against the project's model, through
an independent engine (the `mujoco` package).

Stance-foot root: qpos = R θ, qvel = R θ̇, so D = Rᵀ M R and
H + G = Rᵀ qfrc_bias (docs/python.md). Floating root: the map θ -> qpos
has the Jacobian A(θ) (hip Jacobian rows, then the joint rows), and with the
stance foot at rest and the swing foot translating with the tip,
Aᵀ M A = D + m_f JᵀJ and Aᵀ g_mj = G + m_f g J[1]ᵀ."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import biped_nmpc as bn
from conftest import SCENARIOS, xtask

mujoco = pytest.importorskip("mujoco")

RNG_SEED = 1406
REL_TOL = 1e-9
FOOT_MASS = 0.1
FOOT_THICKNESS = 0.01


def rel_err(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def full_m(m, d) -> np.ndarray:
    M = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, M)  # mujoco >= 3.4 / 4.x
    except TypeError:
        mujoco.mj_fullM(m, M, d.qM)  # older releases
    return M


def export(tmp: Path, scenario: str, *extra: str) -> Path:
    out = tmp / (Path(scenario).stem + "-" + "-".join(extra or ("floating",)) + ".xml")
    xtask(["mjcf", "--scenario", SCENARIOS / scenario, "--out", out, *extra])
    return out


def random_states(n: int):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(n):
        yield rng.uniform(-1.0, 1.0, 5), rng.uniform(-4.0, 4.0, 5)


def floating_map(model: bn.Model, theta):
    """qpos of the floating model and A = ∂qpos/∂θ, the stance (left) foot
    at the origin, both feet flat (docs/python.md)."""
    t1, t2, t3, t4, t5 = theta
    hip = model.points(theta)["hip"]
    q = np.array([hip[0], hip[1] + FOOT_THICKNESS, t3, t3 - t2, t1 - t2, t1, t3 + t4, t4 - t5, -t5])
    A = np.zeros((9, 5))
    A[0:2] = model.hip_jacobian(theta)
    A[2:] = [
        [0, 0, 1, 0, 0],
        [0, -1, 1, 0, 0],
        [1, -1, 0, 0, 0],
        [1, 0, 0, 0, 0],
        [0, 0, 1, 1, 0],
        [0, 0, 0, 1, -1],
        [0, 0, 0, 0, -1],
    ]
    return q, A


@pytest.mark.parametrize("scenario", ["paper.ron", "paper-mismatch.ron"])
def test_stance_foot_model_equals_D_and_H_plus_G(tmp_path, scenario):
    sc = bn.Scenario.load(SCENARIOS / scenario)
    model = bn.Model(sc, plant=True)
    m = mujoco.MjModel.from_xml_path(str(export(tmp_path, scenario, "--root", "stance-foot")))
    d = mujoco.MjData(m)
    assert (m.nq, m.nv, m.nu) == (5, 5, 5)
    R = bn.r_matrix()
    worst_d = worst_b = 0.0
    for theta, thetadot in random_states(20):
        d.qpos[:] = R @ theta
        d.qvel[:] = R @ thetadot
        mujoco.mj_forward(m, d)
        D = model.D(theta)
        hg = model.H(theta, thetadot) + model.G(theta)
        worst_d = max(worst_d, rel_err(R.T @ full_m(m, d) @ R, D))
        worst_b = max(worst_b, rel_err(R.T @ d.qfrc_bias, hg))
        # kinematics: the swing tip and the hip in the x-z plane
        p = model.points(theta)
        tip = d.site("swing_tip").xpos
        np.testing.assert_allclose([tip[0], tip[2]], p["tip"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(d.body("trunk").xpos[[0, 2]], p["hip"], rtol=0, atol=1e-12)
    print(f"\n{scenario}: max relative error  D vs Rᵀ M R {worst_d:.2e}   H+G vs Rᵀ qfrc_bias {worst_b:.2e}")
    assert worst_d < REL_TOL
    assert worst_b < REL_TOL
    # a nominal model must not pass for the mismatched plant
    if scenario == "paper-mismatch.ron":
        theta, _ = next(random_states(1))
        d.qpos[:] = R @ theta
        mujoco.mj_forward(m, d)
        assert rel_err(R.T @ full_m(m, d) @ R, bn.Model(sc).D(theta)) > 1e-3


def test_stance_foot_motors_apply_the_actuator_torques(tmp_path):
    sc = bn.Scenario.load(SCENARIOS / "paper.ron")
    m = mujoco.MjModel.from_xml_path(str(export(tmp_path, "paper.ron", "--root", "stance-foot")))
    d = mujoco.MjData(m)
    lim = sc["controller"]["limits"]
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.column_stack([lim["tau_min"], lim["tau_max"]]))
    np.testing.assert_array_equal(m.actuator_forcerange, m.actuator_ctrlrange)
    tau = np.array([10.0, -20.0, 30.0, -40.0, 50.0])
    d.ctrl[:] = tau
    mujoco.mj_forward(m, d)
    np.testing.assert_array_equal(d.qfrc_actuator, tau)  # conjugate to q: T = Rᵀ τ
    # the keyframe "initial" is the scenario's initial state
    mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
    theta0 = np.radians(sc["initial_state"]["theta_deg"])
    np.testing.assert_allclose(d.qpos, bn.r_matrix() @ theta0, rtol=0, atol=1e-15)


def test_floating_model_mass_height_and_friction(tmp_path):
    sc = bn.Scenario.load(SCENARIOS / "paper.ron")
    model = bn.Model(sc, plant=True)
    m = mujoco.MjModel.from_xml_path(str(export(tmp_path, "paper.ron")))
    d = mujoco.MjData(m)
    assert (m.nq, m.nv, m.nu) == (9, 9, 6)
    assert mujoco.mj_getTotalmass(m) == pytest.approx(model.total_mass + 2 * FOOT_MASS, rel=1e-12)
    p = sc.plant_params
    stand = p["shank"]["length"] + p["thigh"]["length"] + FOOT_THICKNESS
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    assert d.body("trunk").xpos[2] == pytest.approx(stand, abs=1e-12)
    for foot in ("left_foot", "right_foot"):
        g = d.geom(foot)
        bottom = g.xpos[2] - m.geom(foot).size[2]
        assert bottom == pytest.approx(0.0, abs=1e-12), foot
        assert m.geom(foot).friction[0] == sc["plant"]["ground_friction"]
    assert m.geom("floor").friction[0] == sc["plant"]["ground_friction"]
    # only the feet touch the floor, and standing (0.1 mm lower) they do
    d.qpos[1] -= 1e-4
    mujoco.mj_forward(m, d)
    assert d.ncon >= 2
    names = {m.geom(c.geom1).name for c in d.contact} | {m.geom(c.geom2).name for c in d.contact}
    assert names <= {"floor", "left_foot", "right_foot"}
    # the keyframe "initial": the seed posture, left foot at the origin
    mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
    mujoco.mj_forward(m, d)
    theta0 = np.radians(sc["initial_state"]["theta_deg"])
    q, _ = floating_map(model, theta0)
    np.testing.assert_allclose(d.qpos, q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(d.site("left_ankle").xpos[[0, 2]], [0.0, FOOT_THICKNESS], atol=1e-12)
    tip = model.points(theta0)["tip"]
    np.testing.assert_allclose(d.site("right_ankle").xpos[[0, 2]], tip + [0, FOOT_THICKNESS], atol=1e-12)
    # motors: ranges from the torque limits (both roles of each joint)
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.tile([-100.0, 100.0], (6, 1)))


def test_floating_model_inertia_and_gravity_in_the_spec_coordinates(tmp_path):
    sc = bn.Scenario.load(SCENARIOS / "paper-mismatch.ron")
    model = bn.Model(sc, plant=True)
    m = mujoco.MjModel.from_xml_path(str(export(tmp_path, "paper-mismatch.ron")))
    d = mujoco.MjData(m)
    g = sc.plant_params["gravity"]
    worst_m = worst_g = 0.0
    for theta, _ in random_states(20):
        q, A = floating_map(model, theta)
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        J = model.J(theta)
        worst_m = max(worst_m, rel_err(A.T @ full_m(m, d) @ A, model.D(theta) + FOOT_MASS * J.T @ J))
        worst_g = max(worst_g, rel_err(A.T @ d.qfrc_bias, model.G(theta) + FOOT_MASS * g * J[1]))
    print(f"\nfloating: max relative error  Aᵀ M A vs D + m_f JᵀJ {worst_m:.2e}   Aᵀ g vs G + m_f g J₂ᵀ {worst_g:.2e}")
    assert worst_m < REL_TOL
    assert worst_g < REL_TOL
