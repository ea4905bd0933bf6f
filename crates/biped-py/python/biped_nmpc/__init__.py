"""biped_nmpc: NMPC of a planar five-link biped with a disturbance observer.

Python bindings of the Rust workspace biped-nmpc (PyO3 + numpy, built with
maturin). Everything follows the project's model spec (angle convention B:
links 1-3 measured from the upward vertical, 4-5 from the downward vertical,
positive when the distal end is ahead; SI units, radians).

- :class:`Model`: D, C, H, G, J, J̇θ̇, points, forward/inverse dynamics (SSP,
  DSP), impact map at given states.
- :class:`Scenario`: scenario files (RON, JSON), validated, readable as dicts.
- :func:`simulate`: one closed-loop run (NMPC + observer on the project's
  plant) returning the log (a pandas DataFrame when pandas is installed, else
  a dict of numpy arrays), the events, the summary and the failed ticks.
- :class:`BipedController`: the whole walking controller (NMPC, observer,
  saturation, phase machine from the contact flags, leg switch, re-phasing)
  for any simulator or robot: ``step(t, q, qdot, contacts)`` -> joint
  torques and diagnostics, in the robot's fixed left/right frame
  (:func:`links_to_labels` and friends convert to the spec's labels).
- :class:`Ocp`: one control tick's optimal control problem, exported from a
  run (``cargo xtask ocp``), read/written as JSON (docs/ocp-schema.md) and
  solved with any backend (the report of ``cargo xtask solve --json``).

Errors are Python exceptions with the Rust message: :class:`BipedError` and
its subclasses, ``ValueError``/``TypeError`` naming a bad argument,
``FileNotFoundError`` for a missing file. Reference: docs/python.md.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

from . import _biped_nmpc as _native
from ._biped_nmpc import (
    BipedController,
    BipedError,
    DynamicsError,
    Model,
    Ocp,
    OcpError,
    Scenario,
    ScenarioError,
    SimulationError,
    __version__,
    actuator_to_generalized,
    generalized_to_actuator,
    joints_to_links,
    labels_to_links,
    labels_to_torques,
    links_to_joints,
    links_to_labels,
    r_matrix,
    relative_angles,
    seed_initial_state,
    switch_vector,
    t_switch,
    torques_to_labels,
)

__all__ = [
    "BipedController",
    "BipedError",
    "DynamicsError",
    "Model",
    "Ocp",
    "OcpError",
    "Scenario",
    "ScenarioError",
    "SimResult",
    "SimulationError",
    "__version__",
    "actuator_to_generalized",
    "generalized_to_actuator",
    "joints_to_links",
    "labels_to_links",
    "labels_to_torques",
    "links_to_joints",
    "links_to_labels",
    "r_matrix",
    "relative_angles",
    "seed_initial_state",
    "simulate",
    "switch_vector",
    "t_switch",
    "torques_to_labels",
]

#: Columns of the log (and of log.csv) that are strings.
_STRING_COLUMNS = ("phase", "status", "kind", "detail")


def _pandas_available() -> bool:
    try:
        import pandas  # noqa: F401
    except ImportError:
        return False
    return True


def _columns(native: Dict[str, Any]) -> Dict[str, np.ndarray]:
    """Every column as a numpy array (string columns as arrays of str)."""
    return {
        k: (np.asarray(v, dtype=str) if k in _STRING_COLUMNS else v)
        for k, v in native.items()
    }


@dataclass
class SimResult:
    """The result of :func:`simulate`.

    ``log``: one row per control tick, columns named as in ``log.csv`` of
    ``cargo xtask walk`` (``t``, ``phase``, ``step``, ``theta1..5``, ...,
    ``status``, ``iterations``, ``warm``, ``fallback``); a
    ``pandas.DataFrame`` or a dict of numpy arrays. ``events``: as
    ``events.csv`` (``t``, ``step``, ``kind``, ``detail``). ``summary``: as
    ``summary.json``. ``failures``: the ticks whose solve failed, each with
    its exact problem as JSON (``ocp_json``, replayable with
    ``cargo xtask solve --ocp``).
    """

    log: Any
    events: Any
    summary: Dict[str, Any]
    failures: List[Dict[str, Any]] = field(default_factory=list)
    scenario: Optional[Scenario] = None


def simulate(
    scenario: Union[Scenario, str, "os.PathLike[str]"],
    *,
    backend: Optional[str] = None,
    ndo: Optional[bool] = None,
    horizon: Optional[Tuple[int, int]] = None,
    as_frame: Optional[bool] = None,
) -> SimResult:
    """Run a scenario in closed loop, as ``cargo xtask walk`` does (same log bit for bit).

    ``scenario``: a :class:`Scenario` or the path of a scenario file.
    ``backend`` (``"sqp"``, ``"sqp-rti"``, ``"riccati"``, ``"riccati-rti"``),
    ``ndo`` (observer feedback on/off) and ``horizon=(np, nc)`` override the
    scenario like ``walk``'s flags. ``as_frame``: return ``log`` and
    ``events`` as pandas DataFrames (default: when pandas is installed).
    The GIL is released while the simulation runs.
    """
    if isinstance(scenario, (str, os.PathLike)):
        scenario = Scenario.load(scenario)
    log, events, summary, failures = _native.simulate(
        scenario, backend=backend, ndo=ndo, horizon=horizon
    )
    log = _columns(log)
    events = _columns(events)
    if as_frame is None:
        as_frame = _pandas_available()
    if as_frame:
        import pandas as pd

        log = pd.DataFrame(log)
        events = pd.DataFrame(events)
    return SimResult(
        log=log, events=events, summary=summary, failures=failures, scenario=scenario
    )
