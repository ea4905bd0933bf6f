"""The MuJoCo closed loop of examples/mujoco_walk.py: MuJoCo at 1 kHz, the
controller at 100 Hz through biped_nmpc.BipedController, contact flags from
MuJoCo's contacts, the paper gait from the seed's initial condition."""

from __future__ import annotations

import csv
import importlib.util
import json

import numpy as np
import pytest

import biped_nmpc as bn
from conftest import ROOT, SCENARIOS, xtask

mujoco = pytest.importorskip("mujoco")


def example():
    spec = importlib.util.spec_from_file_location("mujoco_walk", ROOT / "examples" / "mujoco_walk.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def walked(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mujoco")
    mw = example()
    heel, toe = mw.FEET
    xml = tmp / "biped.xml"
    xtask(["mjcf", "--scenario", SCENARIOS / "paper.ron", "--out", xml, "--foot-heel", heel, "--foot-toe", toe])
    summary = mw.walk(SCENARIOS / "paper.ron", ndo=True, xml=xml, steps=4, out=tmp / "ndo", quiet=True)
    return mw, xml, tmp / "ndo", summary


def test_the_mujoco_closed_loop_walks_four_steps_with_the_observer(walked):
    _, _, out, s = walked
    assert s["status"] == "completed", s
    assert s["steps_completed"] == s["steps_planned"] == 4
    assert s["touchdowns"] == 4
    # the reference is tracked (re-phased at each touchdown), if less
    # closely than on the project's own plant (0.07 deg): soft contacts,
    # flat feet, impacts that are not plastic
    assert s["rms_tracking_error_deg_all"] < 5.0, s
    # steps 1.2 s each, the first touchdown at about 1.0 s (the seed's
    # initial condition lies 0.22 s into the first double support)
    assert 4.0 < s["sim_time_s"] < 5.0, s
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(s))


def test_the_log_has_walks_columns(walked, tmp_path):
    mw, _, out, s = walked
    with open(out / "log.csv", newline="") as f:
        rows = list(csv.reader(f))
    # the header of `cargo xtask walk`'s log.csv (no sensors section), in order
    d = bn.Scenario.load(SCENARIOS / "paper.ron").to_dict()
    d["gait"]["steps"] = 1
    ref = bn.simulate(bn.Scenario.from_dict(d), as_frame=False)
    assert rows[0] == list(ref.log.keys()) == mw.LOG_HEADER
    body = rows[1:]
    assert len(body) == s["ticks"] > 400
    t = np.array([float(r[0]) for r in body])
    assert np.all(np.diff(t) > 0) and {r[1] for r in body} == {"ssp", "dsp"}
    steps = [int(r[2]) for r in body]
    assert steps[0] == 0 and steps[-1] == s["steps_completed"] and np.all(np.diff(steps) >= 0)
    with open(out / "events.csv", newline="") as f:
        ev = list(csv.reader(f))
    assert ev[0] == ["t", "step", "kind", "detail"]
    kinds = [e[2] for e in ev[1:]]
    assert kinds.count("touchdown") == 4 and kinds.count("liftoff") >= 4


def test_the_default_feet_tip_over(walked, tmp_path):
    """The gap the walk closes with long feet: with the default 0.2 m feet
    the stance foot rolls onto its heel at the first lift-off (the paper
    gait's implied centre of pressure reaches 0.20 m behind the ankle)."""
    mw, _, _, _ = walked
    xml = tmp_path / "short-feet.xml"
    xtask(["mjcf", "--scenario", SCENARIOS / "paper.ron", "--out", xml])
    s = mw.walk(SCENARIOS / "paper.ron", ndo=True, xml=xml, steps=4, quiet=True)
    assert s["status"] == "fell" and s["steps_completed"] == 0 and s["sim_time_s"] < 0.5, s
