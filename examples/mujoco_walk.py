"""The paper gait in MuJoCo, walked by the project's controller through
biped_nmpc.BipedController (docs/python.md, "MuJoCo closed loop").

    .venv/bin/python examples/mujoco_walk.py                   # with and without the observer
    .venv/bin/python examples/mujoco_walk.py --ndo on --steps 4 --out out/mujoco

MuJoCo integrates the floating biped of `cargo xtask mjcf --scenario F
--out biped.xml` (trunk on slide-x, slide-z and a pitch hinge; hips, knees,
ankles; flat box feet) at the scenario's 1 kHz; the controller samples every
MuJoCo step and solves its NMPC every 10 samples (100 Hz) and at each
touchdown. What goes in: the trunk pitch and the hinge angles and rates
(the MJCF's hinges are the controller's joint angles, positive in
flexion: hip and ankle axes −y, knee +y) and
the contact flags of the two feet from MuJoCo's contact list. What comes
out: the six joint torques, applied as the motor controls; the point-foot
controller leaves the non-stance ankle at zero torque, so the swing foot is
held flat here by a small PD on its world pitch while it is in the air.

Feet: the paper gait was planned for the seed's point foot, and its
implied centre of pressure (|τ_ankle / F_y|, README) reaches 0.20 m; the
default MJCF feet (0.07 m heel, 0.13 m toe) tip over at the first lift-off,
so this walk exports 0.30 m + 0.30 m feet (`--foot-heel`, `--foot-toe`).
Contacts are the MJCF's stiff ones (solref time constant 2 dt).

Start: the keyframe `initial`, the seed's initial condition (left leg
stance, both feet flat on the floor, rates projected onto the rear-foot
constraint, as the project's simulator starts). It prints the steps walked,
the RMS tracking error (measured θ against the re-phased reference, every
control tick, as `cargo xtask walk`'s summary) and the contact events, and
writes DIR/log.csv (the columns of walk's log.csv, one row per control
tick; td_true, theta_ref_nominal and the phase times that MuJoCo or the
interface do not give are NaN), DIR/events.csv and DIR/summary.json.
Plot them as `walk` does: `cargo xtask plot --run OUT/ndo [--compare OUT/no-ndo]`.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional

import mujoco
import numpy as np

import biped_nmpc as bn

ROOT = Path(__file__).resolve().parents[1]
LEGS = ("left", "right")
FOOT_THICKNESS = 0.01  # the ankle's height above the sole (xtask/src/mjcf_cmd.rs)
#: walk's log.csv columns (xtask/src/output.rs), in order
LOG_HEADER = (
    ["t", "phase", "step"]
    + [f"{b}{k}" for b in ("theta", "thetadot", "theta_ref", "theta_ref_nominal", "tau", "tau_nmpc", "td_true", "td_hat") for k in range(1, 6)]
    + ["hip_x", "hip_y", "tip_x", "tip_y", "stance_foot_x", "solve_ms", "prep_ms", "linearize_ms", "qp_ms",
       "line_search_ms", "observer_ms", "max_slack", "status", "iterations", "warm", "fallback"]
)


#: Feet of the walk (heel, toe reach from the ankle) [m]: the paper gait's
#: centre of pressure needs them (see the module docstring)
FEET = (0.30, 0.30)


def export_model(scenario: Path, out: Path, feet=FEET) -> Path:
    """`cargo xtask mjcf --scenario SCENARIO --out OUT --foot-heel H --foot-toe T`
    ($BIPED_XTASK: an xtask binary, else `cargo xtask`)."""
    exe = os.environ.get("BIPED_XTASK")
    cmd = [exe] if exe else ["cargo", "xtask"]
    out.parent.mkdir(parents=True, exist_ok=True)
    args = ["mjcf", "--scenario", str(scenario), "--out", str(out), "--foot-heel", str(feet[0]), "--foot-toe", str(feet[1])]
    subprocess.run(cmd + args, cwd=ROOT, check=True, capture_output=True, text=True)
    return out


class MujocoBiped:
    """The floating MJCF biped: state in the controller's frame, contact flags, motors."""

    def __init__(self, xml: Path, contact_force: float = 1.0, release: int = 5, arm_height: float = 0.01):
        self.m = mujoco.MjModel.from_xml_path(str(xml))
        self.d = mujoco.MjData(self.m)
        jnt = lambda n: self.m.joint(n)
        self.qadr = {n: int(jnt(n).qposadr[0]) for n in
                     ["root_x", "root_z", "root_pitch"] + [f"{l}_{j}" for l in LEGS for j in ("hip", "knee", "ankle")]}
        self.vadr = {n: int(jnt(n).dofadr[0]) for n in self.qadr}
        self.floor = self.m.geom("floor").id
        self.feet = {self.m.geom(f"{l}_foot").id: l for l in LEGS}
        self.motor = {self.m.actuator(f"{l}_{j}").id: (l, j) for l in LEGS for j in ("hip", "knee", "ankle")}
        self.contact_force = contact_force
        self.release = release
        self.down = [True, True]
        self.off_count = [0, 0]
        # a lifted foot's contact counts again only once it has risen
        # `arm_height` above the floor (walker-sim's touchdown_arm_height):
        # a scuff right after the lift-off is not a touchdown
        self.arm_height = arm_height
        self.flat_height = 0.005
        self.armed = [False, False]
        mujoco.mj_resetDataKeyframe(self.m, self.d, self.m.key("initial").id)
        mujoco.mj_forward(self.m, self.d)

    def joints(self):
        """(q, qdot) = [trunk pitch, left_hip, left_knee, right_hip, right_knee] and rates."""
        names = ["root_pitch", "left_hip", "left_knee", "right_hip", "right_knee"]
        q = np.array([self.d.qpos[self.qadr[n]] for n in names])
        qd = np.array([self.d.qvel[self.vadr[n]] for n in names])
        return q, qd

    def foot_pitch(self, leg: str):
        """World pitch of a foot and its rate (0: flat): a_foot = a_trunk − hip + knee − ankle
        (hip and ankle hinges about −y, the knee about +y)."""
        signs = {"root_pitch": 1.0, f"{leg}_hip": -1.0, f"{leg}_knee": 1.0, f"{leg}_ankle": -1.0}
        return (sum(s * self.d.qpos[self.qadr[n]] for n, s in signs.items()),
                sum(s * self.d.qvel[self.vadr[n]] for n, s in signs.items()))

    def raw_contacts(self):
        """(left, right): a foot-floor contact whose normal force exceeds `contact_force` [N] now."""
        down = {l: False for l in LEGS}
        f6 = np.zeros(6)
        for i in range(self.d.ncon):
            c = self.d.contact[i]
            pair = {int(c.geom1), int(c.geom2)}
            if self.floor not in pair:
                continue
            for g in pair - {self.floor}:
                if g in self.feet:
                    mujoco.mj_contactForce(self.m, self.d, i, f6)
                    if f6[0] > self.contact_force:
                        down[self.feet[g]] = True
        return down["left"], down["right"]

    def contacts(self, stance: str = "left"):
        """(left_down, right_down), debounced: a foot is down as soon as it
        presses on the floor and up only after `release` samples without
        contact (a soft contact chatters for a few ms at an impact and
        while a foot rolls; the controller counts every rising edge of a
        swing foot as a touchdown); a lifted non-stance foot counts as down
        again only once it has risen `arm_height` (a scuff right after the
        lift-off is not a touchdown) and when its ankle is back within 5 mm
        of its standing height (a heel or toe grazing the floor in the swing
        is not a landing). Both start down: the keyframe has both
        feet on the floor, where MuJoCo finds no contact until they sink."""
        raw = self.raw_contacts()
        for i, r in enumerate(raw):
            self.off_count[i] = 0 if r else self.off_count[i] + 1
            lifted = not self.down[i]
            if lifted and self.d.site(f"{LEGS[i]}_ankle").xpos[2] > FOOT_THICKNESS + self.arm_height:
                self.armed[i] = True
            # a landing counts once the sole is on the floor (the ankle within
            # `flat_height` of its standing height), not when a heel or toe
            # of the long foot grazes it
            low = self.d.site(f"{LEGS[i]}_ankle").xpos[2] < FOOT_THICKNESS + self.flat_height
            if r and (not lifted or (self.armed[i] and low) or LEGS[i] == stance):
                self.down[i] = True
            elif not r and self.off_count[i] >= self.release and self.down[i]:
                self.down[i] = False
                self.armed[i] = False
        return tuple(self.down)

    def ankle_x(self, leg: str) -> float:
        return float(self.d.site(f"{leg}_ankle").xpos[0])

    def hip(self):
        return float(self.d.qpos[self.qadr["root_x"]]), float(self.d.qpos[self.qadr["root_z"]])

    def apply(self, torques: np.ndarray, feet_kp: float, feet_kd: float, stance: str, down) -> None:
        """Motor controls: the controller's torques; a swing foot in the air is held flat by PD."""
        order = {("left", "hip"): 0, ("left", "knee"): 1, ("left", "ankle"): 2,
                 ("right", "hip"): 3, ("right", "knee"): 4, ("right", "ankle"): 5}
        for aid, (leg, j) in self.motor.items():
            u = torques[order[(leg, j)]]
            airborne = not down[LEGS.index(leg)]
            if j == "ankle" and leg != stance and airborne:
                pitch, rate = self.foot_pitch(leg)
                u = -feet_kp * pitch - feet_kd * rate
            self.d.ctrl[aid] = u


def sc_arm_height(scenario) -> float:
    return float(scenario["simulation"]["touchdown_arm_height"])


def walk(
    scenario_path: Path,
    *,
    ndo: bool = True,
    xml: Optional[Path] = None,
    steps: Optional[int] = None,
    out: Optional[Path] = None,
    feet_kp: float = 4.0,
    feet_kd: float = 0.2,
    contact_force: float = 1.0,
    release: int = 5,
    quiet: bool = False,
) -> Dict:
    """One MuJoCo closed loop; returns the summary dict (also DIR/summary.json)."""
    scenario = bn.Scenario.load(scenario_path)
    if steps is not None:
        d = scenario.to_dict()
        d["gait"]["steps"] = steps
        scenario = bn.Scenario.from_dict(d, origin=f"{scenario_path} (steps={steps})")
    if xml is None:
        xml = export_model(scenario_path, ROOT / "out" / "mujoco" / "biped.xml")
    sim = MujocoBiped(xml, contact_force, release, sc_arm_height(scenario))
    dt = float(sim.m.opt.timestep)
    ctrl = bn.BipedController(scenario, ndo=ndo, sample_period=dt, angles="joints", liftoff="rear_flag")
    sc = scenario.to_dict()
    fall = sc["simulation"]["fall"]
    step_period = sc["gait"]["step_period"]
    t_end = (ctrl.steps + 0.5) * step_period
    rows: List[list] = []
    events: List[list] = []
    sq, n_ticks, status = np.zeros(5), 0, "completed"
    stance_x = sim.ankle_x("left")
    prev_down = (True, True)
    wall0 = time.perf_counter()
    k = 0
    while True:
        t = k * dt
        q, qd = sim.joints()
        down = sim.contacts(ctrl.stance)
        torques, diag = ctrl.step(t, q, qd, down)
        for e in diag["events"]:
            events.append([t, diag["step"], e["kind"], e["text"]])
            if e["kind"] == "touchdown":
                stance_x = sim.ankle_x(diag["stance"])
            if not quiet and e["kind"] in ("touchdown", "liftoff"):
                print(f"  {e['text']}")
        for leg, was, now in zip(LEGS, prev_down, down):
            if was != now:
                events.append([t, diag["step"], "contact", f"{leg} foot {'down' if now else 'up'}"])
        prev_down = down
        if diag["ticked"]:
            ref = ctrl.reference(t)
            err = diag["theta"] - ref
            sq += err * err
            n_ticks += 1
            rows.append(log_row(t, diag, ref, sim, stance_x))
        sim.apply(torques, feet_kp, feet_kd, diag["stance"], down)
        mujoco.mj_step(sim.m, sim.d)
        k += 1
        hip_x, hip_z = sim.hip()
        trunk = sim.d.qpos[sim.qadr["root_pitch"]]
        if hip_z - 0.01 < fall["min_hip_height"] or abs(trunk) > fall["max_trunk_angle"]:
            status = "fell"
            events.append([k * dt, ctrl.step_index, "fell", f"hip height {hip_z - 0.01:.3f} m, trunk {trunk:.3f} rad"])
            break
        if ctrl.step_index >= ctrl.steps:
            break
        if k * dt > t_end:
            status = "time_out"
            break
    rms = np.degrees(np.sqrt(sq / max(n_ticks, 1)))
    summary = {
        "simulator": f"mujoco {mujoco.__version__}",
        "scenario": scenario.name,
        "ndo": ndo,
        "status": status,
        "steps_completed": int(ctrl.step_index),
        "steps_planned": int(ctrl.steps),
        "sim_time_s": k * dt,
        "rms_tracking_error_deg": rms.tolist(),
        "rms_tracking_error_deg_all": float(np.degrees(np.sqrt(sq.sum() / (5 * max(n_ticks, 1))))),
        "ticks": n_ticks,
        "touchdowns": sum(e[2] == "touchdown" for e in events),
        "wall_time_s": time.perf_counter() - wall0,
        "feet": {"kp": feet_kp, "kd": feet_kd, "contact_force_n": contact_force, "release_samples": release},
    }
    if out is not None:
        write_outputs(Path(out), rows, events, summary)
    if not quiet:
        print(f"{'with' if ndo else 'without'} observer: {status}, {summary['steps_completed']}/{ctrl.steps} steps "
              f"in {summary['sim_time_s']:.3f} s, RMS tracking error {summary['rms_tracking_error_deg_all']:.3f} deg "
              f"(per joint {np.round(rms, 3).tolist()}), {summary['touchdowns']} touchdowns, "
              f"{sum(e[2] == 'contact' for e in events)} contact changes")
    return summary


def log_row(t: float, diag: Dict, ref: np.ndarray, sim: MujocoBiped, stance_x: float) -> list:
    """One row of walk's log.csv from a control tick."""
    nan5 = [math.nan] * 5
    hip_x, hip_z = sim.hip()
    swing = "right" if diag["stance"] == "left" else "left"
    tip = sim.d.site(f"{swing}_ankle").xpos
    return ([t, diag["phase"], diag["step"]] + list(diag["theta"]) + list(diag["thetadot"]) + list(ref) + nan5
            + list(diag["tau"]) + list(diag["tau_nmpc"]) + nan5 + list(diag["td_hat"])
            + [hip_x, hip_z - 0.01, float(tip[0]), float(tip[2]) - 0.01, stance_x,
               diag["solve_time_s"] * 1e3, diag["preparation_time_s"] * 1e3, math.nan, math.nan, math.nan,
               math.nan, math.nan, diag["status"], diag["iterations"], False, diag["fallback"]])


def cell(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, float) and math.isnan(v):
        return "NaN"
    return repr(float(v)) if isinstance(v, (float, np.floating)) else str(v)


def write_outputs(out: Path, rows, events, summary) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "log.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(LOG_HEADER)
        w.writerows([[cell(v) for v in r] for r in rows])
    with open(out / "events.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "step", "kind", "detail"])
        w.writerows([[cell(e[0]), e[1], e[2], e[3]] for e in events])
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper.ron"))
    p.add_argument("--model", help="MJCF file (default: exported with cargo xtask mjcf)")
    p.add_argument("--ndo", choices=["on", "off", "both"], default="both")
    p.add_argument("--steps", type=int, help="steps of the gait (default: the scenario's)")
    p.add_argument("--out", default=str(ROOT / "out" / "mujoco"))
    p.add_argument("--feet-kp", type=float, default=4.0, help="swing-foot pitch PD [N m/rad]")
    p.add_argument("--feet-kd", type=float, default=0.2, help="swing-foot pitch PD [N m s/rad]")
    p.add_argument("--foot-heel", type=float, default=FEET[0], help="foot reach behind the ankle [m]")
    p.add_argument("--foot-toe", type=float, default=FEET[1], help="foot reach ahead of the ankle [m]")
    a = p.parse_args(argv)
    feet = (a.foot_heel, a.foot_toe)
    xml = Path(a.model) if a.model else export_model(Path(a.scenario), Path(a.out) / "biped.xml", feet)
    modes = {"on": [True], "off": [False], "both": [True, False]}[a.ndo]
    for ndo in modes:
        walk(Path(a.scenario), ndo=ndo, xml=xml, steps=a.steps, out=Path(a.out) / ("ndo" if ndo else "no-ndo"),
             feet_kp=a.feet_kp, feet_kd=a.feet_kd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
