"""biped_nmpc.Model against the Rust model, through an independent path:
`cargo xtask model --json` (its own process, JSON text), at seeded random
states, for the spec's parameters and for a scenario's plant parameters."""

from __future__ import annotations

import json

import numpy as np
import pytest

import biped_nmpc as bn
from conftest import SCENARIOS, xtask

RNG_SEED = 20250614


def states(n: int):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(n):
        theta = rng.uniform(-0.9, 0.9, 5)
        # keep both knees bent: the DSP and impact maps are singular with
        # the four leg links aligned
        theta[1] = theta[0] - rng.uniform(0.1, 1.0)
        theta[4] = theta[3] - rng.uniform(0.1, 1.0)
        yield theta, rng.uniform(-3.0, 3.0, 5), rng.uniform(-40.0, 40.0, 5)


def csv(v) -> str:
    return ",".join(repr(float(x)) for x in v)


def params_ron(p: dict) -> str:
    def link(k):
        d = p[k]
        return (
            f"{k}: (mass: {d['mass']!r}, length: {d['length']!r}, "
            f"com: {d['com']!r}, inertia: {d['inertia']!r})"
        )

    return "(" + ", ".join(link(k) for k in ("shank", "thigh", "trunk")) + f", gravity: {p['gravity']!r})\n"


def rust_model(theta, thetadot, tau, params_file=None) -> dict:
    args = ["model", "--theta", csv(theta), "--thetadot", csv(thetadot), "--tau", csv(tau), "--json"]
    if params_file is not None:
        args += ["--params", str(params_file)]
    return json.loads(xtask(args).stdout)


def compare(model: bn.Model, theta, thetadot, tau, r: dict) -> None:
    # the same Rust arithmetic on both sides and exact float text in between:
    # the values must be equal, not merely close
    np.testing.assert_array_equal(model.D(theta), np.array(r["D"]))
    np.testing.assert_array_equal(model.H(theta, thetadot), np.array(r["H"]))
    np.testing.assert_array_equal(model.G(theta), np.array(r["G"]))
    np.testing.assert_array_equal(model.J(theta), np.array(r["J"]))
    np.testing.assert_array_equal(model.Jdot_thetadot(theta, thetadot), np.array(r["Jdot_thetadot"]))
    for k, v in model.points(theta).items():
        np.testing.assert_array_equal(v, np.array(r["points"][k]), err_msg=k)
    acc, lam = model.forward_dynamics(theta, thetadot, tau, phase="ssp")
    np.testing.assert_array_equal(acc, np.array(r["ssp_thetaddot"]))
    np.testing.assert_array_equal(lam, np.zeros(2))
    acc, lam = model.forward_dynamics(theta, thetadot, tau, phase="dsp")
    np.testing.assert_array_equal(acc, np.array(r["dsp_thetaddot"]))
    np.testing.assert_array_equal(lam, np.array(r["dsp_lambda"]))
    # the generalized torque gives the same as the actuator torque
    acc_t, _ = model.forward_dynamics(theta, thetadot, T=bn.actuator_to_generalized(tau), phase="dsp")
    np.testing.assert_array_equal(acc_t, acc)
    vplus, impulse = model.impact(theta, thetadot)
    np.testing.assert_array_equal(vplus, np.array(r["impact_thetadot_plus"]))
    np.testing.assert_array_equal(impulse, np.array(r["impact_impulse"]))


@pytest.mark.parametrize("k", range(4))
def test_default_model_equals_rust_at_random_states(k):
    theta, thetadot, tau = list(states(4))[k]
    compare(bn.Model(), theta, thetadot, tau, rust_model(theta, thetadot, tau))


def test_plant_model_of_a_mismatched_scenario_equals_rust(tmp_path):
    sc = bn.Scenario.load(SCENARIOS / "paper-mismatch.ron")
    plant = bn.Model(sc, plant=True)
    nominal = bn.Model(sc)
    assert plant.total_mass != nominal.total_mass, "the scenario must have a mass mismatch"
    assert plant.params == sc.plant_params
    f = tmp_path / "plant.ron"
    f.write_text(params_ron(sc.plant_params))
    for theta, thetadot, tau in states(2):
        compare(plant, theta, thetadot, tau, rust_model(theta, thetadot, tau, f))


def test_golden_values_of_the_spec():
    # spec Section 15 at the seed's initial condition (6 decimals)
    m = bn.Model()
    th, thd = bn.seed_initial_state()
    np.testing.assert_allclose(
        m.G(th), [-1.934968, 40.661720, 0.0, -1.773593, -1.475398], atol=5e-7
    )
    np.testing.assert_allclose(
        m.H(th, thd), [0.100023, -1.265377, -0.011637, 0.061900, 0.017782], atol=5e-7
    )
    np.testing.assert_allclose(sorted(np.linalg.eigvalsh(m.D(th))),
                               [0.029409, 0.216326, 0.490650, 0.695832, 5.573001], atol=5e-7)
    acc, lam = m.forward_dynamics(th, thd, phase="dsp")
    np.testing.assert_allclose(lam, [44.435449, 77.811345], atol=5e-6)
    assert m.total_mass == pytest.approx(29.81)


def test_relative_angles_and_torque_maps_are_the_spec_matrices():
    R = bn.r_matrix()
    rng = np.random.default_rng(RNG_SEED + 1)
    th = rng.normal(size=5)
    tau = rng.normal(size=5)
    np.testing.assert_allclose(bn.relative_angles(th), R @ th, rtol=0, atol=1e-15)
    np.testing.assert_allclose(bn.actuator_to_generalized(tau), R.T @ tau, rtol=0, atol=1e-15)
    np.testing.assert_allclose(bn.generalized_to_actuator(R.T @ tau), tau, rtol=0, atol=1e-12)
    S = bn.t_switch()
    np.testing.assert_array_equal(S @ S, np.eye(5))
    np.testing.assert_array_equal(bn.switch_vector(th), S @ th)
