"""biped_nmpc.BipedController and the frame conversions: the Rust
BipedController (biped-control) behind numpy arrays, checked against the
project's own closed loop and the spec's labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

import biped_nmpc as bn
from conftest import SCENARIOS
from test_simulate import short_scenario

RNG = np.random.default_rng(1407)


def test_frame_conversions_are_exact_and_follow_the_spec():
    for _ in range(20):
        theta = RNG.uniform(-1, 1, 5)
        for stance in ("left", "right"):
            a = bn.labels_to_links(theta, stance)
            np.testing.assert_array_equal(bn.links_to_labels(a, stance), theta)
            # θ = (a_shank,S, a_thigh,S, a_trunk, −a_thigh,W, −a_shank,W)
            assert a[0] == theta[2]
            assert (a[2], a[1]) == ((theta[0], theta[1]) if stance == "left" else (-theta[4], -theta[3]))
            assert (a[4], a[3]) == ((-theta[4], -theta[3]) if stance == "left" else (theta[0], theta[1]))
        j = bn.links_to_joints(a)
        np.testing.assert_allclose(bn.joints_to_links(j), a, rtol=0, atol=1e-15)
        assert j[1] == a[0] - a[1] and j[2] == a[2] - a[1]  # hip (flexion +), knee
        tau = RNG.uniform(-50, 50, 5)
        for stance in ("left", "right"):
            tq = bn.labels_to_torques(tau, stance)
            np.testing.assert_array_equal(bn.torques_to_labels(tq, stance), tau)
            st = 0 if stance == "left" else 3
            sw = 3 - st
            # ankle_S = τ0, knee_S = τ1, hip_S = −τ2, hip_W = τ3, knee_W = τ4, ankle_W = 0
            assert list(tq[st:st + 3]) == [-tau[2], tau[1], tau[0]]
            assert list(tq[sw:sw + 3]) == [tau[3], tau[4], 0.0]


def test_torques_in_the_frame_do_the_spec_work():
    # power: Σ joint torque × joint rate = τ · q̇ with q̇ = R θ̇ (both frames)
    R = bn.r_matrix()
    for _ in range(10):
        thetadot, tau = RNG.uniform(-3, 3, 5), RNG.uniform(-50, 50, 5)
        for stance in ("left", "right"):
            rates = bn.links_to_joints(bn.labels_to_links(thetadot, stance))
            tq = bn.labels_to_torques(tau, stance)
            # foot flat on the ground: ankle rate = a_shank rate
            a = bn.labels_to_links(thetadot, stance)
            joint_rates = [rates[1], rates[2], a[2], rates[3], rates[4], a[4]]
            assert np.dot(tq, joint_rates) == pytest.approx(tau @ (R @ thetadot), rel=1e-12)


def first_sample(ctrl: bn.BipedController):
    theta, thetadot = ctrl.initial_state()
    return bn.labels_to_links(theta, "left"), bn.labels_to_links(thetadot, "left")


def test_first_tick_equals_the_closed_loop_of_simulate(tmp_path):
    sc = bn.Scenario.load(short_scenario(tmp_path, steps=1))
    run = bn.simulate(sc, as_frame=False)
    ctrl = bn.BipedController(sc)
    assert (ctrl.sample_period, ctrl.samples_per_tick, ctrl.steps) == (0.001, 10, 1)
    # the state the simulation's law saw at its first tick (the plant's start)
    theta = np.array([run.log[f"theta{k + 1}"][0] for k in range(5)])
    thetadot = np.array([run.log[f"thetadot{k + 1}"][0] for k in range(5)])
    q, qd = bn.labels_to_links(theta, "left"), bn.labels_to_links(thetadot, "left")
    torques, diag = ctrl.step(0.0, q, qd, (True, True))
    assert diag["ticked"] and diag["phase"] == "dsp" and diag["stance"] == "left"
    assert diag["status"] == run.log["status"][0] == "converged"
    for k in range(5):
        assert diag["tau_nmpc"][k] == run.log[f"tau_nmpc{k + 1}"][0], k
        assert diag["tau"][k] == run.log[f"tau{k + 1}"][0], k
        assert diag["theta"][k] == theta[k] and diag["thetadot"][k] == thetadot[k], k
    np.testing.assert_array_equal(torques, bn.labels_to_torques(diag["tau"], "left"))
    assert torques[5] == 0.0  # the rear (non-stance) ankle of a point foot
    np.testing.assert_array_equal(ctrl.reference(0.0), [run.log[f"theta_ref{k + 1}"][0] for k in range(5)])
    # joint-angle input gives the same command
    ctrl_j = bn.BipedController(sc, angles="joints")
    torques_j, diag_j = ctrl_j.step(0.0, bn.links_to_joints(q), bn.links_to_joints(qd), {"left": True, "right": True})
    np.testing.assert_allclose(torques_j, torques, rtol=1e-9, atol=1e-9)
    assert diag_j["status"] == "converged"


def test_phase_machine_from_the_contact_flags(tmp_path):
    sc = bn.Scenario.load(short_scenario(tmp_path, steps=2))
    ctrl = bn.BipedController(sc, backend="sqp-rti")
    q, qd = first_sample(ctrl)
    kinds, ticks = [], 0
    flags = [(True, True)] * 3 + [(True, False)] * 12 + [(True, True)] * 2
    for i, c in enumerate(flags):
        torques, diag = ctrl.step(i * 0.001, q, qd, c)
        kinds += [e["kind"] for e in diag["events"]]
        ticks += diag["ticked"]
        assert torques.shape == (6,) and np.all(np.isfinite(torques))
    # lift-off of the right (rear) foot, then its touchdown: right stands, step 1
    # (the re-phasing from this made-up landing state may fail: reported, not raised)
    assert kinds[:2] == ["liftoff", "touchdown"] and kinds[2] in ("rephase", "rephase_failed"), kinds
    assert (ctrl.stance, ctrl.step_index, ctrl.phase) == ("right", 1, "dsp")
    assert diag["stance"] == "right" and diag["step"] == 1
    # ticks: the first sample, every 10 samples, and at once at the touchdown
    assert ticks == 3
    assert torques[2] == 0.0 and diag["compensation"].shape == (6,)


def test_observer_off_feeds_nothing_back(tmp_path):
    sc = bn.Scenario.load(short_scenario(tmp_path, steps=1))
    ctrl = bn.BipedController(sc, ndo=False)
    assert not ctrl.observer_feedback
    q, qd = first_sample(ctrl)
    for i in range(5):
        _, diag = ctrl.step(i * 0.001, q + 0.01 * i, qd, (True, True))
    np.testing.assert_array_equal(diag["tau"], np.clip(diag["tau_nmpc"], -100, 100))


def test_bad_calls_raise_naming_the_argument(tmp_path):
    sc = bn.Scenario.load(SCENARIOS / "paper.ron")
    ctrl = bn.BipedController(sc)
    q, qd = first_sample(ctrl)
    cases = [
        (lambda: ctrl.step(0.0, q[:4], qd, (True, True)), ValueError, "q: expected 5 numbers, got 4"),
        (lambda: ctrl.step(0.0, q, [0, 0, math.nan, 0, 0], (True, True)), ValueError, r"qdot\[2\] is not a finite"),
        (lambda: ctrl.step(0.0, q, qd, True), TypeError, "contacts"),
        (lambda: ctrl.step(0.0, q, qd, {"left": True}), TypeError, "contacts"),
        (lambda: ctrl.step(math.inf, q, qd, (True, True)), ValueError, "t: expected a finite time"),
        (lambda: ctrl.step(0.0, q, qd, (True, True), applied=np.zeros(5)), ValueError, "applied: expected 6"),
        (lambda: ctrl.step(0.0, q, qd, (True, True), phase="air"), ValueError, "phase"),
        (lambda: ctrl.step(0.0, "abcde", qd, (True, True)), TypeError, "q: expected a 1-D array"),
    ]
    for call, exc, msg in cases:
        with pytest.raises(exc, match=msg):
            call()
    ctrl.step(0.0, q, qd, (True, True))
    with pytest.raises(ValueError, match=r"t: expected a finite time after the last sample's \(0 s\), got 0"):
        ctrl.step(0.0, q, qd, (True, True))
    with pytest.raises(ValueError, match="sample_period"):
        bn.BipedController(sc, sample_period=0.003)
    with pytest.raises(ValueError, match="angles"):
        bn.BipedController(sc, angles="degrees")
    with pytest.raises(ValueError, match="initial_stance"):
        bn.BipedController(sc, initial_stance="middle")
    with pytest.raises(ValueError, match="backend"):
        bn.BipedController(sc, backend="fast")
    with pytest.raises(ValueError, match="stance"):
        bn.labels_to_links(np.zeros(5), "up")


def test_a_nan_measurement_can_be_passed_to_the_fallback(tmp_path):
    sc = bn.Scenario.load(short_scenario(tmp_path, steps=1))
    ctrl = bn.BipedController(sc, allow_nonfinite=True)
    q, qd = first_sample(ctrl)
    t0, d0 = ctrl.step(0.0, q, qd, (True, True))
    bad = q.copy()
    bad[1] = math.nan
    for i in range(1, 11):  # the tick at sample 10 sees the NaN
        t1, d1 = ctrl.step(i * 0.001, bad, qd, (True, True))
        assert np.all(np.isfinite(t1))
    assert d1["ticked"] and d1["fallback"] and d1["status"] == "numerical_failure"
    assert "bad_measurement" in [e["kind"] for e in d1["events"]]
    np.testing.assert_array_equal(d1["tau_nmpc"], d0["tau_nmpc"])  # the last torque held
