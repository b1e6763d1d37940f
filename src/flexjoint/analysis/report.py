"""The stability report: every stability analysis of one controller (``flexjoint analyze``).

:func:`analyze` runs the transfer function, the paper's Jacobian argument (with
and without the FLR worst case), Theorem 1, the true-loop linearization in
continuous time, the zero-order-hold and Euler sampled-data maps, and the
frozen-gain FLR corners, and returns a frozen :class:`StabilityReport`.
:func:`analyze_to_json` gives the command-line contract's JSON object
(docs/method.md §8).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers import USES_FLR, ControllerSpec
from ..errors import ConfigError, ParameterError
from ..families import ControllerObject
from ..plant import PlantParams
from .baselines import BaselineReport, LoopMargins, margins_of
from .linear import (
    CornerResult,
    DiscreteMap,
    Linearization,
    PaperJacobian,
    TransferFunctionResult,
    _check_L,
    _plant,
    _spec,
    _worst_adjustments,
    discretize,
    fuzzy_corners,
    linearize,
    paper_jacobian,
    transfer_function,
)

__all__ = ["JSON_KEYS", "StabilityReport", "analyze", "analyze_to_json", "jsonable"]

#: Keys of :func:`analyze_to_json` (the ``flexjoint analyze --json`` contract).
JSON_KEYS: tuple[str, ...] = (
    "tf_num", "tf_den", "poles", "paper_jacobian_eigs", "paper_jacobian_eigs_fuzzy_worst",
    "theorem1_conditions", "closed_loop_eigs_continuous", "spectral_radius_zoh",
    "spectral_radius_euler",
)

ASSUMPTION_NOTE = (
    "The paper's argument takes e3' = e4, i.e. x3d' = 0. The real loop computes "
    "x3d = uPD1 I_l/k + x1 + m g l cos(x1)/k from the link state at every control step, "
    "so e3' = x3d' + e4 with x3d' = (I_l/k)(kp1 e2 + kd1 e2') + x2 (1 - (m g l/k) sin x1) != 0: "
    "the link errors feed the motor-error dynamics, the Jacobian is not block-triangular, and "
    "its eigenvalues are not those of the two PD blocks."
)


def _float(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _pair(z: complex) -> list[float | None]:
    return [_float(z.real), _float(z.imag)]


def jsonable(obj: Any) -> Any:
    """Convert results to strict-JSON-safe Python objects.

    Complex numbers become ``[re, im]``; non-finite floats become ``None``;
    arrays become nested lists; dataclasses become dicts; python-control
    transfer functions become ``{"num": [...], "den": [...]}``.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float(float(obj))
    if isinstance(obj, (complex, np.complexfloating)):
        return _pair(complex(obj))
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()] if obj.ndim else jsonable(obj.item())
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, PlantParams):
        return jsonable(obj.to_dict())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if hasattr(obj, "num") and hasattr(obj, "den"):  # control.TransferFunction
        return {"num": jsonable(np.ravel(obj.num[0][0])), "den": jsonable(np.ravel(obj.den[0][0]))}
    raise TypeError(f"cannot convert {type(obj).__name__} to JSON")


@dataclass(frozen=True, eq=False)
class StabilityReport:
    """Every stability analysis of one controller at one set point.

    Attributes
    ----------
    controller : str
    gains : dict of str to float
        The spec's gains by :data:`~flexjoint.controllers.GAIN_FIELDS` name.
    plant : PlantParams
    set_point : float
        ``x1d``, rad.
    L : tuple of float
        ``(L11, L12, L21, L22)`` used for Theorem 1.
    control_period, dt : float
        ``Tc`` and the Euler step, s.
    transfer_function : TransferFunctionResult
        ``X1/X1d`` of the linear nominal loop (cascade with base gains; single PD
        for ``single-pd``).
    paper : PaperJacobian or None
        The paper's Jacobian with the base gains (``None`` for ``single-pd``).
    paper_fuzzy_worst : PaperJacobian or None
        The same with each gain at ``gain + min(Δk^l, Δk^u)`` (``None`` for
        ``single-pd`` or when no FLR bounds apply).
    fuzzy_worst_applied : (bool, bool)
        Whether FLR1 / FLR2 bounds entered the worst case.
    linearization : Linearization
        The true closed loop about its equilibrium, continuous time.
    zoh, euler : DiscreteMap
        One-control-period sampled-data maps (exact ZOH; the simulator's Euler steps).
    corners : tuple of CornerResult
        Frozen-gain FLR-box corners (empty without FLRs).
    notes : tuple of str
        Explanations (the violated assumption, what applies to this controller).
    margins : LoopMargins or None
        Gain and phase margins of the linearized loop broken at the plant input, on the
        zero-order-hold model (:func:`flexjoint.analysis.loop_margins`).
    simulator_method : {"euler", "rk4", "zoh"}
        The map of the simulator's integrator (``config.discretization``): Euler by
        default, ``zoh`` for the exact integrator.
    rk4 : DiscreteMap or None
        The RK4 map, computed only when the simulator uses RK4.

    The stability verdict (:attr:`locally_stable`) takes both the simulator's map and
    the exact ZOH map: the loop is called locally stable only when both spectral radii
    are below 1 (stable in the simulated episodes and in the machine's sampled-data loop).
    """

    controller: str
    gains: dict[str, float]
    plant: PlantParams
    set_point: float
    L: tuple[float, float, float, float]
    control_period: float
    dt: float
    transfer_function: TransferFunctionResult
    paper: PaperJacobian | None
    paper_fuzzy_worst: PaperJacobian | None
    fuzzy_worst_applied: tuple[bool, bool]
    linearization: Linearization
    zoh: DiscreteMap
    euler: DiscreteMap
    corners: tuple[CornerResult, ...]
    notes: tuple[str, ...]
    margins: LoopMargins | None = None
    simulator_method: str = "euler"
    rk4: DiscreteMap | None = None

    # -- the command-line contract's quantities
    @property
    def tf_num(self) -> tuple[float, ...]:
        """Numerator of ``X1/X1d``, highest power first (monic denominator)."""
        return self.transfer_function.num

    @property
    def tf_den(self) -> tuple[float, ...]:
        """Denominator of ``X1/X1d``, highest power first, monic."""
        return self.transfer_function.den

    @property
    def poles(self) -> tuple[complex, ...]:
        """Poles of ``X1/X1d``, 1/s."""
        return self.transfer_function.poles

    @property
    def paper_jacobian_eigs(self) -> tuple[complex, ...] | None:
        """Eigenvalues of the paper's Jacobian (base gains), 1/s."""
        return None if self.paper is None else self.paper.eigs

    @property
    def paper_jacobian_eigs_fuzzy_worst(self) -> tuple[complex, ...] | None:
        """Eigenvalues of the paper's Jacobian at the FLR worst case, 1/s."""
        return None if self.paper_fuzzy_worst is None else self.paper_fuzzy_worst.eigs

    @property
    def theorem1_conditions(self) -> dict[str, bool] | None:
        """Theorem 1's conditions with the base gains."""
        return None if self.paper is None else dict(self.paper.theorem1)

    @property
    def closed_loop_eigs_continuous(self) -> tuple[complex, ...]:
        """Eigenvalues of the true continuous closed loop ``A + B K``, 1/s."""
        return self.linearization.eigs

    @property
    def spectral_radius_zoh(self) -> float:
        """Spectral radius of the exact zero-order-hold map of one control period."""
        return self.zoh.spectral_radius

    @property
    def spectral_radius_euler(self) -> float:
        """Spectral radius of the simulator's one-period Euler map."""
        return self.euler.spectral_radius

    @property
    def simulator_map(self) -> DiscreteMap:
        """The one-period map of the simulator's integrator (:attr:`simulator_method`)."""
        if self.simulator_method == "zoh":
            return self.zoh
        if self.simulator_method == "rk4" and self.rk4 is not None:
            return self.rk4
        return self.euler

    @property
    def spectral_radius_simulator(self) -> float:
        """Spectral radius of the simulator's own one-period map."""
        return self.simulator_map.spectral_radius

    @property
    def locally_stable_simulator(self) -> bool:
        """The simulated loop (the simulator's map) is locally asymptotically stable."""
        return self.simulator_map.spectral_radius < 1.0

    @property
    def locally_stable_zoh(self) -> bool:
        """The exact zero-order-hold loop of the continuous plant (the machine's) is locally stable."""
        return self.zoh.spectral_radius < 1.0

    @property
    def locally_stable(self) -> bool:
        """Locally asymptotically stable in the simulator *and* under the exact zero-order hold.

        The larger spectral radius of the two one-period maps is below 1 (the rule of
        :func:`flexjoint.analysis.is_stable_batch` with margin 0).
        """
        return self.locally_stable_simulator and self.locally_stable_zoh

    @property
    def stability_verdict(self) -> str:
        """One sentence: is the loop locally stable, and on which map it fails if not."""
        sim = self.simulator_map
        label = _map_label(self.simulator_method, self.control_period, self.dt)
        both = f"{label} ρ {sim.spectral_radius:.6f}" + (
            "" if self.simulator_method == "zoh" else f", exact ZOH ρ {self.zoh.spectral_radius:.6f}")
        if self.locally_stable:
            return f"locally stable in the simulator and on the machine ({both})"
        if self.locally_stable_simulator:
            return (f"NOT stable: the simulated loop is stable but the exact zero-order-hold loop of the "
                    f"continuous plant (the machine's) is not ({both})")
        if self.locally_stable_zoh:
            return (f"NOT stable in the simulation, although the exact zero-order-hold loop of the "
                    f"continuous plant is ({both})")
        return f"NOT stable: unstable in the simulator and on the machine ({both})"

    def to_dict(self) -> dict[str, Any]:
        """Everything as strict-JSON-safe data (complex as ``[re, im]``, no NaN/inf)."""
        out: dict[str, Any] = jsonable({
            f.name: getattr(self, f.name) for f in dataclasses.fields(self)
        })
        out.update(analyze_to_json(self))
        return out

    def summary(self) -> str:
        """A readable multi-line account of the results."""
        return _summary(self)


def _fmt_c(z: complex) -> str:
    if abs(z.imag) < 1e-12 * max(1.0, abs(z.real)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.6g}j"


def _fmt_eigs(zs: Sequence[complex]) -> str:
    return ", ".join(_fmt_c(z) for z in zs)


def _poly(coeffs: Sequence[float]) -> str:
    n = len(coeffs) - 1
    terms = []
    for i, c in enumerate(coeffs):
        pw = n - i
        s = "" if pw == 0 else ("s" if pw == 1 else f"s^{pw}")
        terms.append(f"{c:.10g}" + (f" {s}" if s else ""))
    return " + ".join(terms)


def _map_label(method: str, control_period: float, dt: float) -> str:
    steps = round(control_period / dt)
    return {"euler": f"Euler ({steps} steps)", "rk4": f"RK4 ({steps} steps)", "zoh": "ZOH"}[method]


def _summary(r: StabilityReport) -> str:
    tf = r.transfer_function
    lines = [
        f"Stability analysis: controller {r.controller}, set point x1d = {r.set_point:g} rad",
        "",
        "1. Transfer function X1/X1d ("
        + ("single PD" if tf.controller == "single-pd" else "cascaded PD, base gains")
        + ", linear nominal model: g = 0, no disturbance"
        + ("" if tf.controller == "single-pd" else ", x3d' = 0") + ")",
        f"   num: {_poly(tf.num)}",
        f"   den: {_poly(tf.den)}",
        f"   (step reference with x1d' = 0: num = {_poly(tf.num_step)})",
        f"   DC gain {tf.dc_gain:.6g}",
    ]
    for z, zeta, wn in zip(tf.poles, tf.damping, tf.natural_frequencies, strict=True):
        lines.append(f"   pole {_fmt_c(z):>28}   zeta {zeta:7.4f}   wn {wn:8.4f} rad/s")
    lines.append("")
    if r.paper is None:
        lines.append("2. Paper's Jacobian / Theorem 1: not applicable to single-pd")
    else:
        pj = r.paper
        lines += [
            "2. Paper's Jacobian (error dynamics with e3' = e4, block-triangular: "
            f"{pj.block_triangular})",
            f"   gains kp1, kd1, kp2, kd2 = {', '.join(f'{g:.6g}' for g in pj.gains)}",
            f"   eigenvalues: {_fmt_eigs(pj.eigs)}",
            "   Theorem 1 (L11, L12, L21, L22 = " + ", ".join(f"{v:g}" for v in pj.L) + "): "
            + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in pj.theorem1.items()),
        ]
        if r.paper_fuzzy_worst is not None:
            pw = r.paper_fuzzy_worst
            lines += [
                f"   FLR worst case gains = {', '.join(f'{g:.6g}' for g in pw.gains)}",
                f"   eigenvalues: {_fmt_eigs(pw.eigs)}",
                "   Theorem 1 at worst case: "
                + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in pw.theorem1.items()),
            ]
        lines += [
            "   Violated assumption: e3' = e4 (x3d' = 0). True row of e3': "
            + "[" + ", ".join(f"{v:.6g}" for v in pj.true_matrix[2]) + "]",
            f"   true error-Jacobian eigenvalues (same gains): {_fmt_eigs(pj.true_eigs)}",
        ]
    lin = r.linearization
    eq = lin.equilibrium
    lines += [
        "",
        "3. True closed loop about the equilibrium x* = ["
        + ", ".join(f"{v:.6g}" for v in eq.x) + f"], u* = {eq.u:.6g} N·m",
        "   gains in use at zero error: " + ", ".join(f"{g:.6g}" for g in lin.gains),
        f"   continuous eigenvalues: {_fmt_eigs(lin.eigs)}",
        "   exact vs finite-difference Jacobians, max |diff|: "
        + ", ".join(f"{k} {v:.2e}" for k, v in lin.fd_error.items()),
    ]
    maps = [(r.zoh, "ZOH"), (r.euler, _map_label("euler", r.control_period, r.dt))]
    if r.simulator_method == "rk4" and r.rk4 is not None:
        maps.append((r.rk4, _map_label("rk4", r.control_period, r.dt)))
    for dm, label in maps:
        lines += [
            f"   {label} map over Tc = {r.control_period:g} s: spectral radius "
            f"{dm.spectral_radius:.6f} ({'stable' if dm.spectral_radius < 1 else 'UNSTABLE'})",
            f"      z: {_fmt_eigs(dm.eigs)}",
            f"      log(z)/Tc: {_fmt_eigs(dm.continuous_equivalent)}",
        ]
    lines.append(f"   verdict: {r.stability_verdict}")
    if r.corners:
        worst = max(r.corners, key=lambda c: c.spectral_radius_euler)
        lines += [
            "",
            f"4. FLR output-box corners (frozen gains, {len(r.corners)} corners): "
            f"max spectral radius ZOH {max(c.spectral_radius_zoh for c in r.corners):.6f}, "
            f"Euler {worst.spectral_radius_euler:.6f} at corner {worst.corner}",
        ]
        for c in r.corners:
            if c.paper_worst:
                lines.append(
                    f"   paper's worst corner {c.corner}: ZOH {c.spectral_radius_zoh:.6f}, "
                    f"Euler {c.spectral_radius_euler:.6f}, continuous max Re "
                    f"{max(z.real for z in c.eigs):.6g}"
                )
    if r.margins is not None:
        m = r.margins
        lines += [
            "",
            "5. Margins, loop broken at the plant input (ZOH model, gains at zero error): "
            f"gain margin {m.gain_margin:.4g} ({m.gain_margin_db:.3g} dB; upper {m.upper_gain_margin:.4g}, "
            f"lower {m.lower_gain_margin:.4g}), phase margin {m.phase_margin_deg:.4g} deg "
            f"at {m.gain_crossover:.4g} rad/s, stability margin {m.stability_margin:.4g}",
        ]
    if r.notes:
        lines += ["", "Notes:"] + [f" - {n}" for n in r.notes]
    return "\n".join(lines)


def analyze(
    spec: ControllerSpec | ControllerObject,
    plant: PlantParams | None = None,
    set_point: float = 1.0,
    L: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    *,
    config: Any = None,
    corners: bool = True,
) -> StabilityReport | BaselineReport:
    """Run every stability analysis for one controller.

    Parameters
    ----------
    spec : ControllerSpec
        Controller and gains (for ``pd-pd`` any FLR bounds carried by the spec are
        used for the paper's "with FLR worst case" Jacobian only).
    plant : PlantParams, optional
        Plant parameters (the paper's by default).
    set_point : float
        ``x1d``, rad.
    L : sequence of float
        ``(L11, L12, L21, L22)`` for Theorem 1 (0 for random disturbances).
    config : SimConfig, optional
        ``control_period``, ``dt`` and FLR domains (the paper's by default).
    corners : bool
        Also linearize at the FLR output-box corners.

    Returns
    -------
    StabilityReport or BaselineReport
        For ``single-pd`` the transfer function is the single PD loop's and the
        paper-Jacobian fields are ``None``. A classical baseline's spec (``LQRSpec`` …)
        gives :func:`flexjoint.analysis.analyze_baseline`'s report (Theorem 1's ``L``
        does not apply to it and must be zero).
    """
    from .baselines import analyze_baseline, is_baseline_spec

    if is_baseline_spec(spec):
        if any(float(v) != 0.0 for v in _check_L(L)):
            raise ConfigError(f"Theorem 1's bounds L apply to the cascaded controllers, not to {spec.name}; "
                              "drop --bounds")
        return analyze_baseline(spec, plant, set_point, config=config)
    try:
        return _analyze(_spec(spec), plant, set_point, L, config=config, corners=corners)
    except (OverflowError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise ParameterError(
            f"the stability analysis overflows for these gains ({exc}); they are outside its "
            "numerical range (use gains of a physically meaningful size)"
        ) from None


def _analyze(
    spec: ControllerSpec,
    plant: PlantParams | None,
    set_point: float,
    L: Sequence[float],
    *,
    config: Any,
    corners: bool,
) -> StabilityReport:
    """Body of :func:`analyze`."""
    from ..simulate import SimConfig

    spec = _spec(spec)
    p = _plant(plant)
    cfg = config or SimConfig()
    if not isinstance(cfg, SimConfig):
        raise ConfigError(f"config must be a SimConfig, got {type(cfg).__name__}")
    l_vals = _check_L(L)
    tf = transfer_function(spec, p)
    notes: list[str] = []
    paper = worst = None
    applied = (False, False)
    if spec.name != "single-pd":
        paper = paper_jacobian(spec, p, set_point, l_vals)
        _, applied = _worst_adjustments(spec)
        if any(applied):
            worst = paper_jacobian(spec, p, set_point, l_vals, fuzzy_worst=True)
        notes.append(ASSUMPTION_NOTE)
        if USES_FLR[spec.name] != (False, False):
            notes.append(
                "The transfer function and the paper's Jacobian use the base gains kp1..kd2; "
                "the true-loop linearization uses the gains in use at zero error "
                "(base + FLR output at e = 0: the ZE singletons (l+u)/2). The FLR slopes "
                "multiply a zero error and do not enter the linearization."
            )
        elif any(applied):
            notes.append("pd-pd uses no FLR; the fuzzy worst case applies the FLR bounds the "
                         "gains carry, as the paper does for its comparison.")
    else:
        notes.append("single-pd: the paper's Jacobian argument and Theorem 1 do not apply; "
                     "the equilibrium has a steady-state offset kp (x1d - x1*) = m g l cos x1*.")
    lin = linearize(spec, p, set_point, e_domain=cfg.e_domain, de_domain=cfg.de_domain)
    zoh = discretize(lin, "zoh", cfg.control_period, cfg.dt)
    eul = discretize(lin, "euler", cfg.control_period, cfg.dt)
    rk4 = discretize(lin, "rk4", cfg.control_period, cfg.dt) if cfg.discretization == "rk4" else None
    if eul.open_loop_spectral_radius > 1:
        x1e = lin.equilibrium.x[0]
        rigid = ("gravity makes the rigid mode unstable at this set point (sin x1* > 0)"
                 if math.sin(x1e) > 0 else "gravity does not destabilize the rigid mode here (sin x1* <= 0)")
        notes.append(
            "Open loop (torque held at equilibrium) the one-period map has spectral radius "
            f"{eul.open_loop_spectral_radius:.4f} (Euler) / {zoh.open_loop_spectral_radius:.4f} "
            f"(ZOH): {rigid}, and forward Euler adds growth to the lightly damped flexible mode."
        )
    crn = fuzzy_corners(spec, p, set_point, cfg.control_period, cfg.dt) if corners else ()
    margins: LoopMargins | None
    try:
        margins = margins_of(lin, "zoh", cfg.control_period, cfg.dt)
    except (ParameterError, ValueError) as exc:  # a degenerate loop python-control cannot take
        margins = None
        notes.append(f"Loop margins are not available for these gains ({' '.join(str(exc).split())}).")
    return StabilityReport(
        controller=spec.name, gains=spec.flat(), plant=p, set_point=float(set_point), L=l_vals,
        control_period=float(cfg.control_period), dt=float(cfg.dt), transfer_function=tf,
        paper=paper, paper_fuzzy_worst=worst, fuzzy_worst_applied=applied, linearization=lin,
        zoh=zoh, euler=eul, corners=crn, notes=tuple(notes), margins=margins,
        simulator_method=cfg.discretization, rk4=rk4,
    )


def analyze_to_json(report: StabilityReport | BaselineReport) -> dict[str, Any]:
    """The ``flexjoint analyze --json`` object (docs/method.md §8), strict-JSON-safe.

    Keys, exactly: ``tf_num``, ``tf_den`` (highest power first, monic
    denominator), ``poles`` (``[re, im]`` pairs), ``paper_jacobian_eigs``,
    ``paper_jacobian_eigs_fuzzy_worst`` (``[re, im]`` pairs or ``null``),
    ``theorem1_conditions`` (name -> bool, or ``null`` for single-pd),
    ``closed_loop_eigs_continuous`` (pairs), ``spectral_radius_zoh``,
    ``spectral_radius_euler`` (floats); then, beyond the contract:
    ``controller``, ``set_point``, ``L`` (Theorem 1's ``L11, L12, L21, L22``),
    ``theorem1_conditions_fuzzy_worst``, ``violated_assumption`` (the note on
    ``e3' = e4``), ``true_e3_row`` (the true ``e3'`` row of the error Jacobian),
    ``true_error_jacobian_eigs`` (its eigenvalues), ``continuous_equivalent_zoh`` and
    ``continuous_equivalent_euler`` (``log(z)/Tc`` of each map), ``simulator_map``
    (the simulator's discretization, ``euler`` by default), ``spectral_radius_simulator``,
    ``locally_stable`` (stable in the simulator *and* under the exact ZOH: both spectral
    radii < 1), ``locally_stable_simulator``, ``locally_stable_zoh``,
    ``stability_verdict`` (one sentence) and ``notes``. and ``margins_zoh`` (gain and phase margins of the
    loop broken at the plant input, :class:`~flexjoint.analysis.LoopMargins`).

    A :class:`~flexjoint.analysis.BaselineReport` gives its own object
    (:meth:`BaselineReport.to_json`: the same first nine keys, ``null`` where they do
    not apply).
    """
    if isinstance(report, BaselineReport):
        return report.to_json()
    if not isinstance(report, StabilityReport):
        raise ConfigError(f"expected a StabilityReport, got {type(report).__name__}")
    out = {
        "tf_num": jsonable(report.tf_num),
        "tf_den": jsonable(report.tf_den),
        "poles": jsonable(report.poles),
        "paper_jacobian_eigs": jsonable(report.paper_jacobian_eigs),
        "paper_jacobian_eigs_fuzzy_worst": jsonable(report.paper_jacobian_eigs_fuzzy_worst),
        "theorem1_conditions": jsonable(report.theorem1_conditions),
        "closed_loop_eigs_continuous": jsonable(report.closed_loop_eigs_continuous),
        "spectral_radius_zoh": jsonable(report.spectral_radius_zoh),
        "spectral_radius_euler": jsonable(report.spectral_radius_euler),
        "controller": report.controller,
        "set_point": report.set_point,
        "L": list(report.L),
        "theorem1_conditions_fuzzy_worst": jsonable(
            None if report.paper_fuzzy_worst is None else dict(report.paper_fuzzy_worst.theorem1)),
        "violated_assumption": None if report.paper is None else ASSUMPTION_NOTE,
        "true_e3_row": None if report.paper is None else jsonable(report.paper.true_matrix[2]),
        "true_error_jacobian_eigs": None if report.paper is None else jsonable(report.paper.true_eigs),
        "continuous_equivalent_zoh": jsonable(report.zoh.continuous_equivalent),
        "continuous_equivalent_euler": jsonable(report.euler.continuous_equivalent),
        "simulator_map": report.simulator_method,
        "spectral_radius_simulator": jsonable(report.spectral_radius_simulator),
        "locally_stable": report.locally_stable,
        "locally_stable_simulator": report.locally_stable_simulator,
        "locally_stable_zoh": report.locally_stable_zoh,
        "stability_verdict": report.stability_verdict,
        "notes": list(report.notes),
        "margins_zoh": None if report.margins is None else report.margins.to_dict(),
    }
    return out
