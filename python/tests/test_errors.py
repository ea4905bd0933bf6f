"""Bad calls raise Python exceptions naming the argument (never a crash)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import biped_nmpc as bn
from conftest import SCENARIOS, xtask

TH, THD = bn.seed_initial_state()


@pytest.mark.parametrize(
    "call, exc, words",
    [
        (lambda m: m.D([1.0, 2.0, 3.0]), ValueError, ["theta", "5", "3"]),
        (lambda m: m.D(np.zeros(6)), ValueError, ["theta", "6"]),
        (lambda m: m.G([0, 0, math.nan, 0, 0]), ValueError, ["theta[2]", "finite"]),
        (lambda m: m.H(TH, [0, 0, 0, math.inf, 0]), ValueError, ["thetadot[3]", "finite"]),
        (lambda m: m.J("abcde"), TypeError, ["theta", "string"]),
        (lambda m: m.J(np.zeros((5, 5))), TypeError, ["theta", "(5, 5)"]),
        (lambda m: m.D(None), TypeError, ["theta"]),
        (lambda m: m.forward_dynamics(TH, THD, [1, 2]), ValueError, ["tau", "2"]),
        (lambda m: m.forward_dynamics(TH, THD, T=[1, 2, 3, 4, math.nan]), ValueError, ["T[4]"]),
        (lambda m: m.forward_dynamics(TH, THD, np.zeros(5), T=np.zeros(5)), ValueError, ["tau", "T", "both"]),
        (lambda m: m.forward_dynamics(TH, THD, phase="flight"), ValueError, ["phase", "flight"]),
        (lambda m: m.impact(TH, [0.0] * 4), ValueError, ["thetadot_minus"]),
        (lambda m: m.inverse_dynamics(TH, THD, [1.0] * 7), ValueError, ["thetaddot", "7"]),
    ],
)
def test_model_arguments(call, exc, words):
    with pytest.raises(exc) as e:
        call(bn.Model())
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_singular_state_is_a_dynamics_error_not_a_crash():
    # all links vertical: J D⁻¹ Jᵀ is singular
    with pytest.raises(bn.DynamicsError, match="forward_dynamics: singular"):
        bn.Model().forward_dynamics(np.zeros(5), np.zeros(5), phase="dsp")
    with pytest.raises(bn.DynamicsError, match="impact"):
        bn.Model().impact(np.zeros(5), np.ones(5))
    assert issubclass(bn.DynamicsError, bn.BipedError)


def test_model_sources():
    with pytest.raises(ValueError, match="source: invalid parameter: `trunk.mass`"):
        p = bn.Model().params
        p["trunk"]["mass"] = -1.0
        bn.Model(p)
    with pytest.raises(ValueError, match="source: model parameters: .*missing field `gravity`"):
        p = bn.Model().params
        del p["gravity"]
        bn.Model(p)
    with pytest.raises(TypeError, match="source"):
        bn.Model(42)
    with pytest.raises(ValueError, match="plant"):
        bn.Model(plant=True)


def test_missing_and_invalid_scenario_files(tmp_path):
    missing = tmp_path / "nope.ron"
    with pytest.raises(FileNotFoundError, match="path: cannot read scenario .*nope.ron"):
        bn.Scenario.load(missing)
    with pytest.raises(FileNotFoundError, match="nope.ron"):
        bn.simulate(str(missing))
    bad = tmp_path / "bad.ron"
    bad.write_text((SCENARIOS / "paper.ron").read_text().replace("dt: 0.001", "dt: -0.001"))
    with pytest.raises(bn.ScenarioError, match=r"bad\.ron: `simulation\.dt`: must be a finite number > 0"):
        bn.Scenario.load(bad)
    typo = tmp_path / "typo.ron"
    typo.write_text((SCENARIOS / "paper.ron").read_text().replace("seed: 0,", 'seed: "zero",'))
    with pytest.raises(bn.ScenarioError, match=r"typo\.ron: .*field `seed`"):
        bn.Scenario.load(typo)
    js = tmp_path / "bad.json"
    js.write_text("{not json")
    with pytest.raises(bn.ScenarioError, match=r"bad\.json: not valid JSON"):
        bn.Scenario.load(js)
    d = bn.Scenario.load(SCENARIOS / "paper.ron").to_dict()
    d["gait"]["stepz"] = 3
    with pytest.raises(bn.ScenarioError, match="unknown field `stepz`"):
        bn.Scenario.from_dict(d)
    with pytest.raises(KeyError, match="key"):
        bn.Scenario.load(SCENARIOS / "paper.ron")["nope"]


def test_scenario_json_round_trip_is_exact(tmp_path):
    sc = bn.Scenario.load(SCENARIOS / "paper-push.ron")
    f = tmp_path / "paper-push.json"
    f.write_text(sc.to_json())
    back = bn.Scenario.load(f)
    assert back == sc
    assert back.to_ron() == sc.to_ron()
    d = sc.to_dict()
    d["gait"]["steps"] = 3
    changed = bn.Scenario.from_dict(d)
    assert changed["gait"]["steps"] == 3 and changed != sc


def test_simulate_arguments():
    sc = bn.Scenario.load(SCENARIOS / "paper.ron")
    with pytest.raises(ValueError, match='backend: unknown backend "fast"'):
        bn.simulate(sc, backend="fast")
    with pytest.raises(ValueError, match=r"horizon: .*\(5, 10\)"):
        bn.simulate(sc, horizon=(5, 10))
    with pytest.raises(TypeError, match="scenario"):
        bn._biped_nmpc.simulate("paper.ron")


def test_xtask_mjcf_rejects_bad_input_with_exit_2(tmp_path):
    p = xtask(["mjcf", "--scenario", tmp_path / "nope.ron"], check=False)
    assert p.returncode == 2 and "nope.ron" in p.stderr
    p = xtask(["mjcf", "--foot-mass", "-1"], check=False)
    assert p.returncode == 2 and "--foot-mass" in p.stderr
    p = xtask(["mjcf", "--root", "hip"], check=False)
    assert p.returncode == 2 and "--root" in p.stderr
    bad = tmp_path / "bad.ron"
    bad.write_text((SCENARIOS / "paper.ron").read_text().replace("ground_friction: 0.8", "ground_friction: 0.0"))
    p = xtask(["mjcf", "--scenario", bad], check=False)
    assert p.returncode == 2 and "bad.ron" in p.stderr and "plant.ground_friction" in p.stderr
