"""biped_nmpc.Ocp against `cargo xtask ocp` and `cargo xtask solve --json`
(their own process): the same instance text, the same solve reports
(wall-clock times excluded)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import biped_nmpc as bn
from conftest import ROOT, xtask
from test_simulate import short_scenario

FIXTURES = ROOT / "crates" / "nmpc-core" / "tests" / "fixtures"
# the instance × backend pairs of xtask's golden solve test
CASES = [
    ("tick_0500_ssp_mid", "sqp"),
    ("tick_0500_tau_limit", "sqp"),
    ("tick_0900_touchdown_in_horizon", "riccati"),
    ("tick_0050_knee_limit", "riccati-rti"),
    ("tick_1108_dsp_liftoff_in_horizon", "sqp-rti"),
    ("tick_1018_after_impact", "riccati"),
]
TIMING = {"solve_time_ms", "times_ms"}


def as_json_values(report: dict) -> dict:
    """A Python report with its numpy arrays as nested lists (as JSON has them)."""
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in report.items()}


def xtask_solve(path, backend: str, *extra: str) -> dict:
    p = xtask(["solve", "--json", "--backend", backend, "--ocp", path, *extra])
    return json.loads(p.stdout)


@pytest.mark.parametrize("instance, backend", CASES)
def test_solve_equals_xtask_solve_json(instance, backend):
    path = FIXTURES / f"{instance}.json"
    rust = xtask_solve(path, backend)
    py = bn.Ocp.load(path).solve(backend)
    assert py["tau"].shape == (py["nc"], 5) and py["x"].shape == (py["np"], 10)
    assert py["tau"].dtype == np.float64
    py = as_json_values(py)
    assert set(py) == set(rust)
    differ = [k for k in set(rust) - TIMING if py[k] != rust[k]]
    assert not differ, {k: (py[k], rust[k]) for k in differ}
    assert py["status"] in ("converged", "rti")


def test_export_equals_xtask_ocp_and_round_trips(tmp_path):
    scenario = short_scenario(tmp_path, steps=2)
    out = tmp_path / "ocp-0.5.json"
    xtask(["ocp", "--scenario", scenario, "--at", "0.5", "--out", out])
    ocp = bn.Ocp.from_scenario(bn.Scenario.load(scenario), t=0.5)
    assert ocp.to_json() + "\n" == out.read_text()
    assert 0.5 <= ocp.t0 < 0.51 and (ocp.np, ocp.nc) == (20, 10)
    assert len(ocp.phases) == ocp.np and set(ocp.phases) <= set("SD|")
    np.testing.assert_array_equal(ocp.x0, json.loads(out.read_text())["x0"])
    saved = tmp_path / "saved.json"
    ocp.save(saved)
    assert saved.read_text() == out.read_text()
    assert bn.Ocp.load(saved) == ocp
    assert bn.Ocp.from_dict(ocp.to_dict()) == ocp
    assert bn.Ocp.from_json(ocp.to_json()) == ocp
    # another horizon: the same tick and state, a shorter problem
    short = bn.Ocp.from_scenario(bn.Scenario.load(scenario), t=0.5, horizon=(8, 4))
    assert (short.np, short.nc) == (8, 4) and short.t0 == ocp.t0
    np.testing.assert_array_equal(short.x0, ocp.x0)


def test_initial_guess_and_evaluate_equal_xtask(tmp_path):
    ocp = bn.Ocp.load(FIXTURES / "tick_0500_ssp_mid.json")
    cold = ocp.solve("sqp")
    guess = ocp.with_initial_guess(cold["tau"])
    assert guess != ocp and guess.to_dict()["initial_guess"] == cold["tau"].tolist()
    path = tmp_path / "guess.json"
    guess.save(path)
    ev_rust = xtask_solve(path, "sqp", "--evaluate")
    ev = as_json_values(guess.evaluate())
    assert ev["status"] == ev_rust["status"] == "evaluated"
    assert {k: ev[k] for k in ev_rust if k not in TIMING} == {k: ev_rust[k] for k in ev_rust if k not in TIMING}
    # the optimum's rollout costs what the solve reported for it
    assert ev["cost"] == cold["rollout_cost"]
    warm_rust = xtask_solve(path, "sqp")
    warm = as_json_values(guess.solve("sqp"))
    assert warm["start"] == warm_rust["start"] == "initial_guess"
    assert {k: warm[k] for k in warm_rust if k not in TIMING} == {k: warm_rust[k] for k in warm_rust if k not in TIMING}
    assert guess.solve("sqp", cold=True)["start"] == "cold"


def test_bad_instances_and_arguments_raise_naming_the_field(tmp_path):
    with pytest.raises(FileNotFoundError, match="path: cannot read OCP instance .*nope.json"):
        bn.Ocp.load(tmp_path / "nope.json")
    d = bn.Ocp.load(FIXTURES / "tick_0500_ssp_mid.json").to_dict()
    bad = dict(d, dt=-0.01)
    with pytest.raises(bn.OcpError, match="dt"):
        bn.Ocp.from_dict(bad)
    with pytest.raises(bn.OcpError, match="unknown field `dtt`"):
        bn.Ocp.from_json(json.dumps(dict(d, dtt=0.01)), "x.json")
    with pytest.raises(bn.OcpError, match=r"x\.json: not a valid OCP instance"):
        bn.Ocp.from_json("{", "x.json")
    assert issubclass(bn.OcpError, bn.BipedError)
    ocp = bn.Ocp.from_dict(d)
    with pytest.raises(ValueError, match='backend: unknown backend "ipopt"'):
        ocp.solve("ipopt")
    with pytest.raises(ValueError, match=r"tau: expected 10 rows"):
        ocp.evaluate(np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"tau\[2\]: expected 5 numbers"):
        ocp.with_initial_guess([[0.0] * 5] * 2 + [[0.0] * 4] + [[0.0] * 5] * 7)
    nan = np.zeros((10, 5))
    nan[4, 1] = math.nan
    with pytest.raises(ValueError, match=r"tau\[4\]\[1\] is not a finite number"):
        ocp.evaluate(nan)
    with pytest.raises(ValueError, match="tau: give the Nc torques"):
        ocp.evaluate()
    sc = bn.Scenario.load(ROOT / "scenarios" / "paper.ron")
    with pytest.raises(ValueError, match="t: 99 s is beyond the run"):
        bn.Ocp.from_scenario(sc, t=99.0)
    with pytest.raises(ValueError, match="t: must be a finite time"):
        bn.Ocp.from_scenario(sc, t=math.nan)
    with pytest.raises(ValueError, match=r"horizon: .*\(3, 5\)"):
        bn.Ocp.from_scenario(sc, t=0.1, horizon=(3, 5))


def test_the_gil_is_released_while_exporting(tmp_path):
    import threading
    import time

    sc = bn.Scenario.load(short_scenario(tmp_path, steps=2))
    ticks, stop = 0, threading.Event()

    def count():
        nonlocal ticks
        while not stop.is_set():
            ticks += 1
            time.sleep(0.001)

    th = threading.Thread(target=count)
    th.start()
    t0 = time.perf_counter()
    ocp = bn.Ocp.from_scenario(sc, t=1.5)  # 150 closed-loop ticks
    dt = time.perf_counter() - t0
    stop.set()
    th.join()
    assert ocp.t0 >= 1.5
    # held, the other thread could not count during the run at all
    assert dt > 0.1 and ticks > 0.2 * dt / 0.001, f"{ticks} counts in {dt:.2f} s"
