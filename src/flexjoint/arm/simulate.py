"""Simulation of the n-link arm: batches and single episodes in the one batch kernel.

:func:`flexjoint.simulate.simulate_batch` and :func:`flexjoint.simulate.simulate` hand a
run to this module when the plant is an :class:`~flexjoint.arm.ArmParams` (or the
controller an :class:`~flexjoint.arm.ArmGains`). The conventions are the single link's
(``docs/conventions.md``): forward Euler ``dt``, zero-order hold over ``Tc``, the cost
``J = Σ_n Σ_joints |e1_i(t_n)|`` of the true state, divergence when a state component
exceeds the limit; the kernel is the same compiled loop, specialized for the arm at
compile time (:mod:`flexjoint.arm.kernel`).

**Names.** Every per-joint signal is named ``<name>_<i>`` (joint ``i = 1 … n``):

==============================================  ===========  =====================================
signals                                         time base    meaning (unit)
==============================================  ===========  =====================================
``q_i, qdot_i, theta_i, thetadot_i`` (states)   ``t``        link angle (rad), link velocity
                                                             (rad/s), motor angle (rad), motor
                                                             velocity (rad/s)
``d_l_i, d_m_i`` (disturbance_values)           ``t[:-1]``   link / motor disturbance (rad/s²)
``q_d_i, q_d_dot_i``                            t_control    reference and its rate (rad, rad/s)
``e1_i``                                        t_control    link error ``q_d − q`` (rad)
``u_i``, ``u_cmd_i``                            t_control    applied / commanded torque (N·m)
``theta_d_i``                                   t_control    motor-angle reference (rad)
``dkp1_i, dkd1_i, dkp2_i, dkd2_i``              t_control    FLR adjustments (0 when unused)
==============================================  ===========  =====================================

**References.** ``reference`` is one reference per joint: a sequence of ``n``
:class:`~flexjoint.references.Reference` objects (or kind names, or mappings), one
:class:`Reference` for every joint, or a kind name, which gives every joint that kind with
the amplitude of :func:`arm_default_targets` (joint 1: 1.0 rad, every further joint:
0.5 rad): ``"step"`` is the documented step of a two-link run, to ``(1.0, 0.5)`` rad.

**Real-machine effects** (:class:`flexjoint.scenarios.Scenario`) act per joint: the torque
and slew-rate limits on every motor, the four sensor-noise levels on every joint's
``q, q̇, θ, θ̇`` (``effects`` row :func:`flexjoint.kernel.effect_names` of
:func:`arm_state_names`), quantization on every measured ``q_i`` and ``θ_i``, the input delay
on every torque. The controller's model is ``model_plant`` (an :class:`ArmParams` of ``n``
links) or the nominal arm scaled by ``model_scale``; ``randomize`` draws each episode's true
arm from its seed (:func:`arm_randomize`, percentages only). Their single-link names stand for
every link's value (:data:`ARM_SCENARIO_FIELDS`: ``m → m_i``, ``l → l_i`` and ``lc_i``,
``I_l → I_i``, ``I_m → J_i``, ``k → K_i``, ``mu → B_i``, ``g → g``). Per-episode arms may
also be given as a sequence of :class:`ArmParams`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers import ControllerSpec, fuzzy_domain_array
from ..disturbances import Disturbance
from ..errors import ConfigError, ParameterError
from ..integrators import INTEGRATORS
from ..kernel import BatchSettings, EpisodeInputs, EpisodeOutputs, compiled_kernel
from ..metrics import Metrics, compute_metrics
from ..references import Reference
from ..simulate import (
    BatchResult,
    SimConfig,
    Trajectory,
    _as_float_array,
    _batch_size,
    _initial_states,
    _rows,
    _run_threaded,
    _seed_rows,
)
from .control import ARM_SIGNALS, N_JOINT_GAINS, ArmGains, arm_controller_mode
from .kernel import arm_controller_family, arm_plant_family
from .params import ARM_FIELDS, ArmParams

__all__ = [
    "ARM_DISTURBANCE_BASES",
    "ARM_PLANT_SIGNALS",
    "ARM_SCENARIO_FIELDS",
    "ARM_STATE_BASES",
    "ArmBatchResult",
    "ArmTrajectory",
    "arm_control_signal_names",
    "arm_default_targets",
    "arm_disturbance_names",
    "arm_model_scale",
    "arm_randomize",
    "arm_references",
    "arm_state_names",
    "combine_joint_metrics",
    "is_arm_request",
    "simulate_arm",
    "simulate_arm_batch",
]

#: Per-joint state signals, in ``states`` block order (each block holds the ``n`` joints).
ARM_STATE_BASES: tuple[str, ...] = ("q", "qdot", "theta", "thetadot")
#: Per-joint disturbance signals, in ``disturbance_values`` block order.
ARM_DISTURBANCE_BASES: tuple[str, ...] = ("d_l", "d_m")
#: Per-joint columns the kernel records for an arm before the law's signals (one block of
#: ``n`` each): reference, its rate, link error, applied torque, commanded torque.
ARM_PLANT_SIGNALS: tuple[str, ...] = ("q_d", "q_d_dot", "e1", "u", "u_cmd")
#: Unit of every per-joint base name.
ARM_UNITS: dict[str, str] = {
    "q": "rad", "qdot": "rad/s", "theta": "rad", "thetadot": "rad/s", "d_l": "rad/s²", "d_m": "rad/s²",
    "q_d": "rad", "q_d_dot": "rad/s", "e1": "rad", "u": "N·m", "u_cmd": "N·m", "theta_d": "rad",
    "dkp1": "1", "dkd1": "1", "dkp2": "1", "dkd2": "1",
}
#: Default amplitudes of a reference given by kind name: joint 1, then every further joint (rad).
_FIRST_TARGET, _OTHER_TARGET = 1.0, 0.5


def _joint_names(bases: Sequence[str], n: int) -> tuple[str, ...]:
    return tuple(f"{b}_{i + 1}" for b in bases for i in range(n))


def arm_state_names(n: int) -> tuple[str, ...]:
    """State column names of an ``n``-link arm: ``q_1 … q_n, qdot_1 …, theta_1 …, thetadot_1 …``."""
    return _joint_names(ARM_STATE_BASES, n)


def arm_disturbance_names(n: int) -> tuple[str, ...]:
    """Disturbance column names: ``d_l_1 … d_l_n, d_m_1 … d_m_n``."""
    return _joint_names(ARM_DISTURBANCE_BASES, n)


def arm_control_signal_names(n: int) -> tuple[str, ...]:
    """Per-control-step signal names, grouped by signal: ``q_d_1 … q_d_n, q_d_dot_1, …, dkd2_n``."""
    return _joint_names(ARM_PLANT_SIGNALS + ARM_SIGNALS, n)


def _kernel_columns(n: int) -> tuple[str, ...]:
    """Names of the kernel's recorded control columns (plant blocks, then the law's signals joint-major)."""
    return _joint_names(ARM_PLANT_SIGNALS, n) + tuple(f"{s}_{i + 1}" for i in range(n) for s in ARM_SIGNALS)


def arm_default_targets(n: int) -> tuple[float, ...]:
    """Amplitudes of a reference given by kind name: 1.0 rad for joint 1, 0.5 rad for every further joint.

    The default two-link run steps to ``(1.0, 0.5)`` rad (``docs/arm.md``).
    """
    return (_FIRST_TARGET,) + (_OTHER_TARGET,) * (n - 1)


def arm_references(reference: Any, n: int) -> tuple[Reference, ...]:
    """One :class:`Reference` per joint from the ``reference`` argument (see the module docstring).

    Raises
    ------
    ConfigError
        A sequence of the wrong length or an unknown kind.
    """
    if isinstance(reference, str):
        return tuple(Reference(kind=reference, amplitude=a) for a in arm_default_targets(n))
    if isinstance(reference, (Reference, Mapping)):
        one = Reference.from_name(reference)
        return (one,) * n
    if isinstance(reference, Sequence):
        items = list(reference)
        if len(items) != n:
            raise ConfigError(f"give one reference per joint: the arm has {n} joints, got {len(items)} references")
        return tuple(
            Reference(kind=r, amplitude=a) if isinstance(r, str) else Reference.from_name(r)
            for r, a in zip(items, arm_default_targets(n), strict=True)
        )
    raise ConfigError(
        f"an arm's reference must be a kind name, a Reference or one per joint, got {type(reference).__name__}"
    )


def is_arm_request(controller: Any, plant: Any) -> bool:
    """Whether a simulation request is for the arm: an :class:`ArmParams` plant or :class:`ArmGains` controller."""
    def arm_like(v: Any, kind: type) -> bool:
        if isinstance(v, kind):
            return True
        return (isinstance(v, Sequence) and not isinstance(v, (str, bytes)) and len(v) > 0
                and isinstance(v[0], kind))
    return arm_like(plant, ArmParams) or arm_like(controller, ArmGains)


# ------------------------------------------------------------------------- metrics

def combine_joint_metrics(cost: float, diverged: bool, joints: Sequence[Metrics]) -> Metrics:
    """The arm's episode metrics from the per-joint ones.

    ``cost`` (the kernel's ``Σ_joints Σ_n |e1|``), ``iae``, ``ise``, ``itae``: sums over the
    joints; ``overshoot_pct``, ``settling_time_s`` (``None`` if any joint does not settle),
    ``final_error``, ``peak_torque``: the maximum over the joints (``None`` when a joint's is).
    """
    if diverged:
        peaks = [m.peak_torque for m in joints if m.peak_torque is not None]
        return Metrics(math.inf, True, math.inf, math.inf, math.inf, None, None, None,
                       max(peaks) if peaks else None)

    def worst(values: list[float | None]) -> float | None:
        return None if not values or any(v is None for v in values) else max(v for v in values if v is not None)

    return Metrics(
        cost=float(cost), diverged=False,
        iae=float(sum(m.iae for m in joints)), ise=float(sum(m.ise for m in joints)),
        itae=float(sum(m.itae for m in joints)),
        overshoot_pct=worst([m.overshoot_pct for m in joints]),
        settling_time_s=worst([m.settling_time_s for m in joints]),
        final_error=worst([m.final_error for m in joints]),
        peak_torque=worst([m.peak_torque for m in joints]),
    )


# ------------------------------------------------------------------------- results

def _reference_dict(ref: Reference) -> dict[str, Any]:
    out = ref.to_dict()
    if not math.isfinite(out["switch_time"]):
        out["switch_time"] = None
    return out


@dataclass(frozen=True, eq=False)
class ArmTrajectory(Trajectory):
    """One simulated episode of an n-link arm (a :class:`~flexjoint.simulate.Trajectory`).

    Signals are named per joint (``q_1``, ``e1_2``, ``u_1``, …; table in
    :mod:`flexjoint.arm.simulate`) and reached as attributes (``traj.q_2``), through
    :attr:`signals`, or by name and joint with :meth:`joint` / :meth:`per_joint`.

    Attributes
    ----------
    controller : ArmGains
    reference : tuple of Reference
        One per joint.
    plant : ArmParams
    x0 : tuple of float
        Initial state ``[q, q̇, θ, θ̇]`` (4n).
    states : ndarray, shape (S, 4n)
        :meth:`state_names` columns on the integration grid.
    disturbance_values : ndarray, shape (S - 1, 2n)
        ``[d_l, d_m]`` applied over each integration step, rad/s².
    metrics : Metrics
        Of the whole arm (:func:`combine_joint_metrics`): ``cost`` is the kernel's sum over
        joints and samples.
    joint_metrics : tuple of Metrics
        Per joint (``cost`` of joint ``i`` is ``Σ_n |e1_i(t_n)|``; the joints' costs add up
        to ``metrics.cost`` up to rounding).
    """

    joint_metrics: tuple[Metrics, ...] = ()

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.states.shape[1] // 4)

    @property
    def state_names(self) -> tuple[str, ...]:
        """``q_1 … q_n, qdot_1 …, theta_1 …, thetadot_1 …``."""
        return arm_state_names(self.n_joints)

    @property
    def disturbance_names(self) -> tuple[str, ...]:
        """``d_l_1 … d_l_n, d_m_1 … d_m_n``."""
        return arm_disturbance_names(self.n_joints)

    @property
    def time_bases(self) -> dict[str, str]:
        """``"t"`` for states and disturbances, ``"t_control"`` for the control signals."""
        n = self.n_joints
        return {**dict.fromkeys(arm_state_names(n), "t"), **dict.fromkeys(arm_disturbance_names(n), "t"),
                **dict.fromkeys(arm_control_signal_names(n), "t_control")}

    @property
    def signal_units(self) -> dict[str, str]:
        """Unit of every named signal."""
        return {name: ARM_UNITS[name.rsplit("_", 1)[0]] for name in self.time_bases}

    @property
    def cost_per_joint(self) -> tuple[float, ...]:
        """``Σ_n |e1_i(t_n)|`` of every joint (rad); ``inf`` if the episode diverged."""
        return tuple(m.cost for m in self.joint_metrics)

    def joint(self, name: str, i: int) -> NDArray[np.float64]:
        """Signal ``name`` (a base name such as ``"q"``, ``"e1"``, ``"u"``) of joint ``i`` (1-based)."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 1 <= i <= self.n_joints:
            raise ParameterError(f"joint index must be an integer in 1..{self.n_joints}, got {i!r}")
        key = f"{name}_{int(i)}"
        if key not in self.time_bases:
            raise ConfigError(f"unknown per-joint signal {name!r}; choose one of {', '.join(ARM_UNITS)}")
        return getattr(self, key)

    def per_joint(self, name: str) -> NDArray[np.float64]:
        """Signal ``name`` of every joint as columns: shape ``(len(time_of), n)``."""
        return np.column_stack([self.joint(name, i + 1) for i in range(self.n_joints)])

    def to_response(self) -> Any:
        """The episode as python-control's :class:`control.TimeResponseData`.

        Inputs ``q_d_i`` (held over each control period) and ``d_l_i, d_m_i`` (applied over
        each integration step), states and outputs :attr:`state_names` plus the held torques
        ``u_i``; everything on the integration grid (the last point repeats the previous
        inputs).
        """
        import control

        n = self.n_joints
        held = self._held_control()
        size = self.t.size
        qd = self.per_joint("q_d")[held].T
        u = self.per_joint("u")[held].T
        d = self.disturbance_values
        d_full = (np.vstack([d, d[-1:]]) if d.shape[0] else np.zeros((size, 2 * n)))[:size]
        return control.TimeResponseData(
            self.t, np.vstack([self.states.T, u]), states=self.states.T, inputs=np.vstack([qd, d_full.T]),
            output_labels=[*self.state_names, *(f"u_{i + 1}" for i in range(n))],
            state_labels=list(self.state_names),
            input_labels=[*(f"q_d_{i + 1}" for i in range(n)), *self.disturbance_names], issiso=False,
            title=f"flexjoint {self.controller.name} on a {n}-link arm: {self.disturbance.kind} disturbance "
                  f"(seed {self.seed})",
            sysname=f"flexjoint {self.controller.name} arm",
            success=not self.diverged, message="diverged" if self.diverged else None,
        )

    def plot(self, axes: Sequence[Any] | None = None) -> Any:
        """One column per joint: link angle and reference, motor angle and ``θ_d``, torque, FLR outputs.

        Returns the stand-alone Matplotlib figure (:func:`flexjoint.arm.plots.arm_trajectory_figure`).
        """
        from .plots import arm_trajectory_figure

        return arm_trajectory_figure(self, axes)

    def to_dict(self) -> dict[str, Any]:
        """Configuration and metrics (whole arm and per joint) as a strict-JSON-safe dictionary."""
        return {
            "controller": self.controller.name,
            "gains": self.controller.to_mapping(),
            "reference": [_reference_dict(r) for r in self.reference],  # type: ignore[attr-defined]
            "disturbance": self.disturbance.to_dict(),
            "seed": self.seed,
            "plant": {"arm": self.plant.to_dict()},
            "config": self.config.to_dict(),
            "x0": list(self.x0),
            "metrics": self.metrics.to_dict(),
            "metrics_per_joint": [m.to_dict() for m in self.joint_metrics],
        }

    def summary(self) -> str:
        """A short readable description (whole arm, then one line per joint)."""
        def fmt(v: float | None, unit: str = "") -> str:
            return "n/a" if v is None or not math.isfinite(v) else f"{v:.4g}{unit}"

        m = self.metrics
        lines = [
            f"controller {self.controller.name} on a {self.n_joints}-link arm, disturbance "
            f"{self.disturbance.kind} (seed {self.seed})",
            f"  cost J = {fmt(m.cost, ' rad')} (sum over joints)" + ("  (DIVERGED)" if m.diverged else ""),
        ]
        for i, (jm, ref) in enumerate(zip(self.joint_metrics, self.reference, strict=True)):  # type: ignore[call-overload]
            lines.append(
                f"  joint {i + 1} ({ref.kind} {ref.amplitude:g} rad): J {fmt(jm.cost, ' rad')}, overshoot "
                f"{fmt(jm.overshoot_pct, ' %')}, settling (2 %) {fmt(jm.settling_time_s, ' s')}, final |e1| "
                f"{fmt(jm.final_error, ' rad')}, peak |u| {fmt(jm.peak_torque, ' N·m')}"
            )
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class ArmBatchResult(BatchResult):
    """Result of :func:`flexjoint.simulate.simulate_batch` for an n-link arm.

    As :class:`~flexjoint.simulate.BatchResult`, with ``gains`` of shape ``(B, 12 n)``
    (:meth:`ArmGains.to_array`), ``plants``/``model_plants`` of shape ``(B, 2 + 7 n)``
    (:meth:`ArmParams.to_array`), ``x0``/``final_state`` of shape ``(B, 4 n)``,
    ``reference`` one :class:`Reference` per joint, and items that are
    :class:`ArmTrajectory` objects (``record=True``).
    """

    n_joints: int = 1

    def _spec(self, b: int) -> Any:
        return ArmGains.from_packed(self.controllers[b], self.gains[b])

    def _plant(self, b: int) -> Any:
        return ArmParams.from_array(self.plants[b])

    def trajectory(self, b: int = 0) -> ArmTrajectory:
        """Episode ``b`` as an :class:`ArmTrajectory` (requires ``record=True``)."""
        if self.states is None or self.signals is None or self.disturbance_values is None:
            raise ConfigError("trajectories were not recorded; call simulate_batch(..., record=True)")
        b = self._index(b)
        n = self.n_joints
        ns = int(self.n_states[b])
        nc = int(self.n_control_done[b])
        cfg = self.config
        refs: tuple[Reference, ...] = self.reference  # type: ignore[assignment]
        columns = _kernel_columns(n)
        raw = {c: self.signals[b, :nc, i].copy() for i, c in enumerate(columns)}
        sig = {name: raw[name] for name in arm_control_signal_names(n)}
        t: NDArray[np.float64] = np.arange(ns, dtype=np.float64) * cfg.dt
        t_control: NDArray[np.float64] = np.arange(nc, dtype=np.float64) * cfg.control_period
        states = self.states[b, :ns].copy()
        diverged = bool(self.diverged[b])
        joints = []
        for i in range(n):
            e1 = sig[f"e1_{i + 1}"]
            step = None
            horizon = cfg.duration
            if refs[i].kind == "step":
                step = (refs[i].amplitude, float(self.x0[b, i]))
                horizon = min(cfg.duration, refs[i].switch_time)
            joints.append(compute_metrics(
                cost=math.inf if diverged else float(np.sum(np.abs(e1))), diverged=diverged,
                control_period=cfg.control_period, t_control=t_control, e1=e1, u=sig[f"u_{i + 1}"], t=t,
                x1=states[:, i], step=step, duration=horizon,
            ))
        return ArmTrajectory(
            controller=self._spec(b), reference=refs, disturbance=self.disturbance,  # type: ignore[arg-type]
            seed=int(self.seeds[b]), plant=self._plant(b), config=cfg,
            x0=tuple(float(v) for v in self.x0[b]),  # type: ignore[arg-type]
            t=t, states=states, t_control=t_control, signals=sig,
            disturbance_values=self.disturbance_values[b, : ns - 1].copy(),
            metrics=combine_joint_metrics(float(self.cost[b]), diverged, joints), joint_metrics=tuple(joints),
        )


# ------------------------------------------------------------------------- inputs

def _arm_plants(plant: Any) -> tuple[NDArray[np.float64], int]:
    """Packed plant rows (1 or B) and the number of links."""
    if isinstance(plant, ArmParams):
        return plant.to_array()[None, :], plant.n
    if isinstance(plant, Sequence) and not isinstance(plant, (str, bytes)) and plant:
        if not all(isinstance(p, ArmParams) for p in plant):
            raise ConfigError("an arm batch takes ArmParams plants (one, or one per episode)")
        ns = {p.n for p in plant}
        if len(ns) != 1:
            raise ParameterError(f"the plants of one batch must have the same number of links, got {sorted(ns)}")
        return np.stack([p.to_array() for p in plant]), ns.pop()
    raise ConfigError(f"an arm batch needs an ArmParams plant (or one per episode), got {type(plant).__name__}")


def _arm_gains(controller: Any, gains: ArrayLike | None, n: int) -> tuple[list[str], NDArray[np.float64]]:
    """Controller names and packed gain rows (1 or B), checked against ``n`` joints."""
    width = N_JOINT_GAINS * n
    if isinstance(controller, str):
        arm_controller_mode(controller)
        if gains is None:
            raise ConfigError(f"controller {controller!r} given by name needs a gains array of shape (B, {width})")
        g = np.atleast_2d(_as_float_array("gains", gains))
        names = [controller]
    else:
        if gains is not None:
            raise ConfigError("give either ArmGains or a controller name with gains, not both")
        specs = list(controller) if isinstance(controller, Sequence) else [controller]
        if isinstance(controller, ControllerSpec) or any(isinstance(s, ControllerSpec) for s in specs):
            raise ConfigError(
                "an arm needs per-joint gains (ArmGains); build them with ArmGains(...), "
                "ArmGains.preset(name) or load_arm_gains(...)"
            )
        if not specs or not all(isinstance(s, ArmGains) for s in specs):
            raise ConfigError("controller must be an arm controller name, ArmGains or a sequence of them")
        bad = [s.n for s in specs if s.n != n]
        if bad:
            raise ParameterError(f"the gains are for {bad[0]} joints, the arm has {n}")
        names = [s.name for s in specs]
        g = np.stack([s.to_array() for s in specs])
    if g.ndim != 2 or g.shape[1] != width:
        raise ParameterError(f"gains must have shape (B, {width}) for a {n}-link arm, got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ParameterError("gains must be finite")
    return names, g


def _arm_effects(scen: Any, n: int) -> NDArray[np.float64]:
    row = np.asarray(scen.effects_row(), dtype=np.float64)
    fixed, noise = row[: row.size - 4], row[row.size - 4:]
    return np.concatenate([fixed, np.repeat(noise, n)])[None, :]


#: The arm fields a single-link parameter name stands for in a scenario's ``model_scale`` and
#: ``randomize`` (every link's value; ``l`` scales a link's length and its centre-of-mass distance).
ARM_SCENARIO_FIELDS: dict[str, tuple[str, ...]] = {
    "g": ("g",), "m": ("m",), "l": ("l", "lc"), "I_l": ("I",), "I_m": ("J",), "k": ("K",), "mu": ("B",),
}


def _columns(name: str, n: int) -> list[list[int]]:
    """Packed columns of ``name`` (a single-link parameter name): one list per drawn value."""
    if name == "g":
        return [[1]]
    blocks = [ARM_FIELDS.index(f) for f in ARM_SCENARIO_FIELDS[name]]
    return [[2 + f * n + i for f in blocks] for i in range(n)]


def arm_model_scale(plants: NDArray[np.float64], scale: Mapping[str, float], n: int) -> NDArray[np.float64]:
    """The controller's model of a ``model_scale`` scenario: the nominal arms with every link's value scaled.

    ``scale`` maps single-link names (``m``, ``l``, ``I_l``, ``I_m``, ``k``, ``mu``, ``g``) to
    factors; :data:`ARM_SCENARIO_FIELDS` says which arm fields each one scales.
    """
    model = np.array(plants, dtype=np.float64, copy=True)
    for name, factor in scale.items():
        for cols in _columns(name, n):
            model[:, cols] *= factor
    return model


def arm_randomize(
    plants: NDArray[np.float64], randomize: Any, seeds: NDArray[np.int64], n: int,
) -> NDArray[np.float64]:
    """Each episode's true arm drawn around the nominal arm (``Scenario.randomize`` for an arm).

    Every link's value of a randomized parameter gets its own factor ``c = 1 + f (2 r − 1)``,
    uniform in ``[1 − f, 1 + f]`` for ``±100 f`` %, with ``r`` the next double of episode
    ``b``'s stream ``Generator(PCG64(SeedSequence(seeds[b], spawn_key=(2,))))`` (the single
    link's plant stream): parameter by parameter in ``g, m, l, I_l, I_m, k, mu`` order, link
    by link; ``l`` scales a link's length and centre-of-mass distance by one factor (so
    ``lc ≤ l`` holds). Only percentages apply to an arm: absolute bounds (``uniform``,
    ``normal``) name one link's value.

    Returns
    -------
    ndarray, shape (B, 2 + 7 n)
        One packed arm per seed.
    """
    from ..plant import PLANT_FIELDS
    from ..scenarios import draw_plants

    absolute = [k for k, v in randomize.spec.items() if v[0] != "pct"]
    if absolute:
        raise ConfigError(
            f"an arm's plant randomization takes percentages (--randomize PCT, or 'pct = P' tables); "
            f"{', '.join(absolute)} {'has' if len(absolute) == 1 else 'have'} absolute bounds, which name one "
            "link's value"
        )
    sd = np.atleast_1d(np.asarray(seeds, dtype=np.int64))
    B = sd.shape[0]
    nominal = np.ascontiguousarray(np.broadcast_to(plants, (B, plants.shape[1])), dtype=np.float64)
    groups: list[list[int]] = []
    spread: list[float] = []
    for name in PLANT_FIELDS:
        entry = randomize.spec.get(name)
        if entry is None:
            continue
        for cols in _columns(name, n):
            groups.append(cols)
            spread.append(entry[1] / 100.0)
    out = nominal.copy()
    if not groups:
        return out
    f = np.array(spread)
    rows = np.zeros((B, f.size, 3))
    rows[:, :, 0] = 1.0  # uniform (scenarios._UNIFORM) on [0, 1]: r itself
    rows[:, :, 2] = 1.0
    r = draw_plants(np.zeros((B, f.size)), rows, sd.astype(np.uint64))
    factors = 1.0 + f[None, :] * (2.0 * r - 1.0)
    for j, cols in enumerate(groups):
        out[:, cols] *= factors[:, j:j + 1]
    return out


def _arm_scenario(scen: Any, plants: NDArray[np.float64], n: int, cfg: SimConfig, seeds: NDArray[np.int64]) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(true plants, controller models, effects)`` of a scenario for an ``n``-link arm (module docstring)."""
    if scen.delay >= cfg.n_control:
        raise ParameterError(f"--delay {scen.delay} is not shorter than the episode ({cfg.n_control} control periods)")
    if scen.model_plant is not None:
        if not isinstance(scen.model_plant, ArmParams):
            raise ConfigError("the controller's model of an arm must be ArmParams, got PlantParams")
        if scen.model_plant.n != n:
            raise ParameterError(f"the controller's model has {scen.model_plant.n} links, the arm {n}")
        model = scen.model_plant.to_array()[None, :]
    elif scen.model_scale:
        model = arm_model_scale(plants, scen.model_scale, n)
    else:
        model = plants
    true = plants if scen.randomize is None else arm_randomize(plants, scen.randomize, seeds, n)
    return true, model, _arm_effects(scen, n)


def simulate_arm_batch(
    controller: Any,
    gains: ArrayLike | None = None,
    *,
    plant: Any,
    x0: ArrayLike | None = None,
    seeds: ArrayLike = 0,
    reference: Any = "step",
    disturbance: Any = None,
    config: SimConfig | None = None,
    record: bool = False,
    parallel: bool = True,
    scenario: Any = None,
) -> ArmBatchResult:
    """Run a batch of arm episodes (the arm branch of :func:`flexjoint.simulate.simulate_batch`).

    Parameters
    ----------
    controller : str, ArmGains or sequence of ArmGains
        An arm controller name (then ``gains``, shape ``(B, 12 n)``, is required), one
        :class:`ArmGains`, or one per episode.
    gains : array_like, optional
        Packed gains (:meth:`ArmGains.to_array`) with a controller name.
    plant : ArmParams or sequence of ArmParams
        The simulated arm (one, or one per episode; all with the same ``n``).
    x0 : array_like, shape (4n,) or (B, 4n), optional
        Initial states ``[q, q̇, θ, θ̇]``; zero by default.
    seeds, disturbance, config, record, parallel, scenario
        As for :func:`~flexjoint.simulate.simulate_batch`.
    reference : str, Reference, mapping or sequence of them
        Per-joint references (see the module docstring).

    Returns
    -------
    ArmBatchResult
    """
    from ..scenarios import Scenario

    cfg = config or SimConfig()
    scen = Scenario.from_name(scenario)
    if disturbance is None:
        disturbance = scen.disturbance if scen.disturbance is not None else "none"
    dist = Disturbance.from_name(disturbance)
    plants, n = _arm_plants(plant)
    names, g = _arm_gains(controller, gains, n)
    refs = arm_references(reference, n)
    nx = 4 * n
    x0a = _initial_states(x0, nx, f"x0 of a {n}-link arm")
    seed_arr = _seed_rows(seeds)
    B = _batch_size(len(names), g.shape[0], plants.shape[0], x0a.shape[0], seed_arr.shape[0])
    seed_b = np.array(np.broadcast_to(seed_arr, (B,)), dtype=np.int64, order="C")
    plants, model_plants, effects = _arm_scenario(scen, plants, n, cfg, seed_b)
    variants = np.array([arm_controller_mode(c) for c in names], dtype=np.int64)
    names_b = tuple(names) if len(names) == B else tuple(names * B)
    inp = EpisodeInputs(
        variant=_rows(variants, B, np.int64),
        params=_rows(g, B, np.float64),
        plant=_rows(plants, B, np.float64),
        model=_rows(model_plants, B, np.float64),
        x0=_rows(x0a, B, np.float64),
        seed=_rows(seed_b, B, np.uint64),
        ref=np.ascontiguousarray(np.stack([r.to_array() for r in refs])[None, :, :]),
        effects=_rows(effects, B, np.float64),
    )
    n_control, spc, n_steps = cfg.n_control, cfg.steps_per_control, cfg.n_steps
    n_cols = len(ARM_PLANT_SIGNALS) * n + len(ARM_SIGNALS) * n
    rb = B if record else 1
    out = EpisodeOutputs(
        cost=np.empty(B), diverged=np.zeros(B, dtype=np.bool_), n_control_done=np.zeros(B, dtype=np.int64),
        n_states=np.zeros(B, dtype=np.int64), final_state=np.empty((B, nx)), peak_torque=np.zeros(B),
        effort=np.zeros(B), energy=np.zeros(B),
        rec_x=np.zeros((rb, n_steps + 1 if record else 1, nx)),
        rec_c=np.zeros((rb, n_control if record else 1, n_cols)),
        rec_d=np.zeros((rb, n_steps if record else 1, 2 * n)),
    )
    settings = BatchSettings(
        dist=dist.to_array(), aux=fuzzy_domain_array(cfg.e_domain, cfg.de_domain), dt=float(cfg.dt),
        spc=int(spc), n_control=int(n_control), integrator=int(INTEGRATORS.index(cfg.integrator)),
        limit=float(cfg.divergence_limit), record=bool(record),
    )
    family = arm_controller_family(n)
    run = compiled_kernel(arm_plant_family(n), family, cfg.integrator)
    _run_threaded(run, inp, settings, out, numba.get_num_threads() if parallel else 1)
    return ArmBatchResult(
        cost=out.cost, diverged=out.diverged, n_control_done=out.n_control_done, n_states=out.n_states,
        final_state=out.final_state, states=out.rec_x if record else None,
        signals=out.rec_c if record else None, disturbance_values=out.rec_d if record else None,
        controllers=names_b, gains=np.array(np.broadcast_to(g, (B, g.shape[1])), order="C"),
        plants=np.array(np.broadcast_to(plants, (B, plants.shape[1])), order="C"),
        x0=np.array(np.broadcast_to(x0a, (B, nx)), order="C"), seeds=seed_b,
        reference=refs, disturbance=dist, config=cfg,  # type: ignore[arg-type]
        peak_torque=out.peak_torque, effort=out.effort, energy=out.energy,
        model_plants=np.array(np.broadcast_to(model_plants, (B, model_plants.shape[1])), order="C"),
        scenario=scen, family=family.name, n_joints=n,
    )


def simulate_arm(
    gains: ArmGains,
    *,
    plant: ArmParams | None = None,
    reference: Any = "step",
    disturbance: Any = "none",
    seed: int = 0,
    x0: ArrayLike | None = None,
    config: SimConfig | None = None,
    scenario: Any = None,
) -> ArmTrajectory:
    """Simulate one arm episode and return its :class:`ArmTrajectory`.

    Parameters
    ----------
    gains : ArmGains
        Controller and per-joint gains.
    plant : ArmParams, optional
        The arm; the ``two-link`` preset by default (which needs two-joint gains).
    reference : str, Reference, mapping or sequence of them
        Per joint (module docstring); ``"step"`` steps joint 1 to 1.0 rad and the others to
        0.5 rad.
    disturbance, seed, config, scenario
        As for :func:`flexjoint.simulate.simulate`.
    x0 : array_like, shape (4n,), optional
        Initial state; zero by default.

    Raises
    ------
    ConfigError, ParameterError
        For bad or batch-shaped input.
    """
    if not isinstance(gains, ArmGains):
        raise ConfigError(f"an arm episode needs ArmGains, got {type(gains).__name__}")
    arm = ArmParams.preset("two-link") if plant is None else plant
    if not isinstance(arm, ArmParams):
        raise ConfigError(
            f"simulate runs one episode: plant must be one ArmParams, got {type(arm).__name__}; "
            "use simulate_batch for several"
        )
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"seed must be an integer, got {seed!r}")
    if x0 is not None:
        shape = np.shape(_as_float_array("x0", x0))
        if shape != (4 * arm.n,):
            raise ParameterError(f"x0 of one {arm.n}-link episode must have shape ({4 * arm.n},), got {shape}")
    res = simulate_arm_batch(gains, plant=arm, x0=x0, seeds=seed, reference=reference, disturbance=disturbance,
                             config=config, record=True, parallel=False, scenario=scenario)
    return res.trajectory(0)

