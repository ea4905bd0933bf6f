"""Type stubs of the native module ``biped_nmpc._biped_nmpc`` (PyO3)."""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Vec = Union[npt.ArrayLike, Sequence[float]]
_F64 = npt.NDArray[np.float64]

__version__: str

class BipedError(Exception):
    """Base class of the errors raised by biped_nmpc (the message is the Rust one)."""

class ScenarioError(BipedError):
    """A scenario does not parse or is invalid; the message names the file and the field."""

class DynamicsError(BipedError):
    """The dynamics cannot be evaluated at this state (a singular matrix)."""

class SimulationError(BipedError):
    """A simulation could not be set up or stopped on an internal error."""

class OcpError(BipedError):
    """An OCP instance does not parse or is invalid; the message names the file and the field."""

class Model:
    """The rigid-body model of the planar five-link biped (spec Sections 1-10).

    ``Model()``: the spec's parameters; ``Model(scenario)``: the scenario's
    nominal ones; ``Model(scenario, plant=True)``: its plant ones;
    ``Model(params_dict)``. θ, θ̇: 5-vectors (rad, rad/s, convention B).
    Bad arguments raise ValueError/TypeError naming the argument.
    """

    def __init__(
        self, source: Union[None, Scenario, Dict[str, Any]] = None, *, plant: bool = False
    ) -> None: ...
    @property
    def params(self) -> Dict[str, Any]: ...
    @property
    def total_mass(self) -> float: ...
    @property
    def a(self) -> _F64: ...
    @property
    def b(self) -> _F64: ...
    def D(self, theta: _Vec) -> _F64:
        """Inertia matrix D(θ), 5×5 [kg m²]."""
    def C(self, theta: _Vec, thetadot: _Vec) -> _F64:
        """Coriolis matrix C(θ, θ̇), 5×5, H = C θ̇."""
    def H(self, theta: _Vec, thetadot: _Vec) -> _F64:
        """Coriolis/centrifugal vector H(θ, θ̇), 5 [N m]."""
    def G(self, theta: _Vec) -> _F64:
        """Gravity vector G(θ), 5 [N m]."""
    def J(self, theta: _Vec) -> _F64:
        """Swing-tip Jacobian J(θ), 2×5 [m]."""
    def Jdot_thetadot(self, theta: _Vec, thetadot: _Vec) -> _F64:
        """J̇θ̇ of the swing tip, 2 [m/s²]."""
    def hip_jacobian(self, theta: _Vec) -> _F64: ...
    def points(self, theta: _Vec) -> Dict[str, _F64]:
        """knee1, hip, top, knee2, tip in the stance-foot frame (x forward, y up) [m]."""
    def com(self, theta: _Vec) -> _F64: ...
    def energy(self, theta: _Vec, thetadot: _Vec) -> float: ...
    def forward_dynamics(
        self,
        theta: _Vec,
        thetadot: _Vec,
        tau: Optional[_Vec] = None,
        phase: str = "ssp",
        *,
        T: Optional[_Vec] = None,
    ) -> Tuple[_F64, _F64]:
        """(θ̈, λ): SSP (λ = 0) or DSP (λ = ground force on the swing tip) for τ or T."""
    def inverse_dynamics(
        self, theta: _Vec, thetadot: _Vec, thetaddot: _Vec, phase: str = "ssp"
    ) -> Tuple[_F64, _F64]:
        """SSP: (T, 0) generalized; DSP: (τ, λ), the minimum-norm actuator torque."""
    def impact(self, theta: _Vec, thetadot_minus: _Vec) -> Tuple[_F64, _F64]:
        """(θ̇⁺, Λ): plastic impact of the swing tip, old labels."""
    def ssp_ground_reaction(self, theta: _Vec, thetadot: _Vec, thetaddot: _Vec) -> _F64: ...

class Scenario:
    """A validated scenario (walker-sim); RON or JSON."""

    @staticmethod
    def load(path: Union[str, os.PathLike[str]]) -> Scenario:
        """Read a .ron or .json (scenario object or run.json) file."""
    @staticmethod
    def from_ron(text: str, origin: str = "<string>") -> Scenario: ...
    @staticmethod
    def from_json(text: str, origin: str = "<string>") -> Scenario: ...
    @staticmethod
    def from_dict(d: Dict[str, Any], origin: str = "<dict>") -> Scenario: ...
    def to_dict(self) -> Dict[str, Any]: ...
    def to_ron(self) -> str: ...
    def to_json(self) -> str: ...
    @property
    def origin(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def model(self) -> Dict[str, Any]: ...
    @property
    def plant_params(self) -> Dict[str, Any]: ...
    def __getitem__(self, key: str) -> Any: ...
    def keys(self) -> Any: ...

class Ocp:
    """One control tick's optimal control problem (spec Section 11), the JSON
    instance of docs/ocp-schema.md (``biped-nmpc/ocp/1``).

    ``Ocp.from_scenario(sc, t)`` is ``cargo xtask ocp --at t``;
    ``solve(backend)`` is ``cargo xtask solve --json`` (the same keys and
    values, wall times aside); ``evaluate(tau)`` is ``--evaluate``.
    """

    @staticmethod
    def from_scenario(
        scenario: Scenario,
        t: float,
        *,
        backend: Optional[str] = None,
        horizon: Optional[Tuple[int, int]] = None,
    ) -> Ocp:
        """The problem of the first control tick at or after ``t`` [s] of the
        closed loop (GIL released while it runs); ``backend`` runs the loop
        with another backend, ``horizon=(np, nc)`` builds the tick's problem
        for another horizon."""
    @staticmethod
    def load(path: Union[str, os.PathLike[str]]) -> Ocp:
        """Read an instance file (JSON); FileNotFoundError, OcpError naming the field."""
    @staticmethod
    def from_json(text: str, origin: str = "<string>") -> Ocp: ...
    @staticmethod
    def from_dict(d: Dict[str, Any], origin: str = "<dict>") -> Ocp: ...
    def to_json(self) -> str:
        """Pretty JSON, exactly as ``cargo xtask ocp`` writes it."""
    def save(self, path: Union[str, os.PathLike[str]]) -> None:
        """Write ``to_json()`` and a newline to ``path``."""
    def to_dict(self) -> Dict[str, Any]: ...
    def with_initial_guess(self, tau: Optional[npt.ArrayLike]) -> Ocp:
        """A copy with ``initial_guess`` = ``tau`` (Nc×5 [N m]), or none."""
    def solve(self, backend: str = "sqp", *, cold: bool = False) -> Dict[str, Any]:
        """Solve (GIL released): the dict of ``cargo xtask solve --json``
        (``status``, ``cost``, ``iterations``, ``qp_iterations``,
        ``max_violation``, ``kkt_residual``, ``worst_violations``,
        ``rollout_cost``, ``solve_time_ms``, ``times_ms``, ...) with ``tau``
        (Nc×5) and ``x`` (Np×10) as numpy arrays. A solve that does not
        converge returns its status."""
    def evaluate(self, tau: Optional[npt.ArrayLike] = None) -> Dict[str, Any]:
        """Cost and limit violations of the rollout of ``tau`` (default: the
        ``initial_guess``), no solve; status ``evaluated`` or ``rollout_failed``."""
    @property
    def t0(self) -> float: ...
    @property
    def np(self) -> int: ...
    @property
    def nc(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def x0(self) -> _F64: ...
    @property
    def phases(self) -> str:
        """One character per stage: S (SSP), D (DSP), | (impact + leg switch at its start)."""

class BipedController:
    """The NMPC-NDO walking controller of a scenario behind a robot's interface.

    One ``step`` per sensor sample (period ``sample_period``): the phase
    machine from the contact flags, the observer, the NMPC tick every
    ``samples_per_tick`` samples and at each touchdown, the command
    ``τ = sat(τ_NMPC − R⁻ᵀ T̂d)``. Frame (docs/python.md): every angle a
    pitch about the robot's left axis, positive when a link's upper end is
    ahead; ``angles="links"``: ``q = [trunk, left_thigh, left_shank,
    right_thigh, right_shank]`` link pitches; ``angles="joints"``:
    ``[trunk, left_hip, left_knee, right_hip, right_knee]`` with
    ``hip = a_trunk − a_thigh``, ``knee = a_shank − a_thigh`` (positive in
    flexion: the hinge angles of the floating MJCF). Torques:
    ``[left_hip, left_knee, left_ankle, right_hip, right_knee, right_ankle]``
    [N m], each conjugate to its joint angle (the non-stance ankle 0).
    Use from the thread that made it; ``step`` releases the GIL while the
    controller runs.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        ndo: Optional[bool] = None,
        backend: Optional[str] = None,
        horizon: Optional[Tuple[int, int]] = None,
        sample_period: Optional[float] = None,
        angles: str = "links",
        initial_stance: str = "left",
        allow_nonfinite: bool = False,
        liftoff: str = "scheduled",
    ) -> None: ...
    def step(
        self,
        t: float,
        q: _Vec,
        qdot: _Vec,
        contacts: Union[Tuple[bool, bool], Dict[str, bool]],
        *,
        applied: Optional[_Vec] = None,
        phase: Optional[str] = None,
    ) -> Tuple[_F64, Dict[str, Any]]:
        """(torques (6), diag): diag has t, step, stance, phase, ticked,
        status, fallback, iterations, saturated, liftoff_at, solve_time_s,
        preparation_time_s, tick_time_s, step_time_s, tau, tau_nmpc, td_hat,
        compensation, theta, thetadot (spec labels) and events."""
    def reference(self, t: float) -> _F64:
        """θ_d of the current step at t, in its spec labels [rad]."""
    def initial_state(self) -> Tuple[_F64, _F64]:
        """(θ, θ̇) the reference starts from, labels of step 0."""
    @property
    def stance(self) -> str: ...
    @property
    def step_index(self) -> int: ...
    @property
    def phase(self) -> str: ...
    @property
    def steps(self) -> int: ...
    @property
    def liftoff_at(self) -> float: ...
    @property
    def sample_period(self) -> float: ...
    @property
    def samples_per_tick(self) -> int: ...
    @property
    def observer_feedback(self) -> bool: ...

def joints_to_links(joints: _Vec) -> _F64:
    """[trunk, left_hip, left_knee, right_hip, right_knee] -> link pitches."""
def links_to_joints(links: _Vec) -> _F64:
    """Link pitches -> [trunk, left_hip, left_knee, right_hip, right_knee]."""
def links_to_labels(links: _Vec, stance: str) -> _F64:
    """Link pitches -> the spec's θ (convention B) with ``stance`` the stance leg."""
def labels_to_links(theta: _Vec, stance: str) -> _F64:
    """The spec's θ -> link pitches."""
def labels_to_torques(tau: _Vec, stance: str) -> _F64:
    """The spec's actuator τ -> 6 joint torques (the other ankle 0)."""
def torques_to_labels(torques: _Vec, stance: str) -> _F64:
    """6 joint torques -> the spec's τ."""

def simulate(
    scenario: Scenario,
    *,
    backend: Optional[str] = None,
    ndo: Optional[bool] = None,
    horizon: Optional[Tuple[int, int]] = None,
) -> Tuple[Dict[str, Any], Dict[str, Any], Dict[str, Any], List[Dict[str, Any]]]:
    """(log columns, event columns, summary, failures); the GIL is released while it runs."""

def relative_angles(theta: _Vec) -> _F64: ...
def actuator_to_generalized(tau: _Vec) -> _F64: ...
def generalized_to_actuator(T: _Vec) -> _F64: ...
def switch_vector(v: _Vec) -> _F64: ...
def r_matrix() -> _F64: ...
def t_switch() -> _F64: ...
def seed_initial_state() -> Tuple[_F64, _F64]: ...
