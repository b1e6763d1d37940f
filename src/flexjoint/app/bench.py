"""The design bench behind ``flexjoint app``, without any web framework (docs/app.md).

Everything the page shows is computed here, from validated numbers and names only:

* :func:`controller_controls` — one control per parameter a controller uses, built from
  its family's declared ``param_names``: slider range from the controller's default
  tuning box (:func:`flexjoint.tuning.default_space`), start value from the published
  gains (:func:`flexjoint.controllers.paper_preset`) or the family's ``default_spec``;
* :data:`FIELDS` and :func:`parse_form` — the reference, disturbance, integrator and
  real-machine fields, each validated on its own so that an error is reported next to
  the field it belongs to (:class:`FormResult`);
* :func:`run_bench` — one redraw: the episode (:func:`flexjoint.simulate_batch` with a
  :class:`~flexjoint.scenarios.Scenario`) and the stability verdict of the sampled-data
  loop (:func:`stability_verdict`: spectral radius of the linearized one-period map under
  the simulator's map and the exact zero-order hold);
* :func:`certificate_verdict` — the stability certificate, where this flexjoint has
  ``flexjoint.analysis.certify``;
* :func:`gains_toml`, :func:`file_name`, :func:`write_new_file` — the gains file of the
  ``Export gains`` button, written atomically and never over an existing file unless asked.
"""

from __future__ import annotations

import inspect
import math
import os
import re
import secrets
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..disturbances import DISTURBANCES, Disturbance
from ..errors import ConfigError, FlexjointError, ParameterError
from ..families import controller_family, controller_names
from ..integrators import INTEGRATORS
from ..plant import PlantParams
from ..references import Reference
from ..scenarios import RANDOMIZABLE, Randomization, Scenario, scenario_table
from ..simulate import MAX_SEED, SimConfig, Trajectory, simulate_batch

__all__ = [
    "CHOICES",
    "FIELDS",
    "MODEL_FACTORS",
    "NOISE_FIELDS",
    "REFERENCE_KINDS",
    "BenchRun",
    "BenchSettings",
    "CertificateVerdict",
    "ControllerControls",
    "Field",
    "FormResult",
    "ParameterControl",
    "StabilityVerdict",
    "certificate_available",
    "certificate_verdict",
    "controller_controls",
    "controller_object",
    "file_name",
    "free_name",
    "gains_toml",
    "packed_row",
    "parse_form",
    "parse_integer",
    "parse_real",
    "preset_fields",
    "run_bench",
    "stability_verdict",
    "write_new_file",
]

#: The references the bench offers.
REFERENCE_KINDS: tuple[str, ...] = ("step", "sine", "square")
#: Longest episode the bench simulates, s (the page redraws it on every change).
MAX_DURATION = 60.0
#: Slider positions per tuning box (the step is the power of ten just below range / this).
SLIDER_POSITIONS = 1000


# --------------------------------------------------------------------------- numbers from the page



def bench_controllers() -> tuple[str, ...]:
    """The controllers the bench offers: every registered one with named parameters (sliders).

    A family whose parameters are not a list of named numbers (the ``learned`` policy's
    packed network) has nothing to put on a slider and is left out.
    """
    return tuple(n for n in controller_names() if controller_family(n).param_names)

def parse_real(
    label: str, value: Any, *, lower: float | None = None, upper: float | None = None,
    lower_open: bool = False, blank: float | None = None, allow_inf: bool = False,
) -> float:
    """A finite number from a text box or a slider, or a :class:`ParameterError` saying why not.

    Parameters
    ----------
    label : str
        What the number is, for the message (``"kp1"``, ``"torque limit"``).
    value : str, int or float
        What the page sent: text as typed, or a slider's number.
    lower, upper : float, optional
        Allowed range (inclusive, unless ``lower_open``).
    lower_open : bool
        The lower bound itself is not allowed (``> lower``).
    blank : float, optional
        The value of an empty box; ``None``: an empty box is an error.
    allow_inf : bool
        Accept ``inf`` (e.g. a step that never switches back).

    Raises
    ------
    ParameterError
        Not a number, NaN, infinite (unless allowed) or out of range.
    """
    if isinstance(value, bool):
        raise ParameterError(f"{label}: give a number, not {value!r}")
    if value is None or (isinstance(value, str) and not value.strip()):
        if blank is None:
            raise ParameterError(f"{label}: give a number")
        return blank
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        text = value.strip()
        if len(text) > 64:
            raise ParameterError(f"{label}: {text[:20]!r}… is not a number")
        try:
            out = float(text)
        except ValueError:
            raise ParameterError(f"{label}: {text!r} is not a number") from None
    else:
        raise ParameterError(f"{label}: give a number, not {type(value).__name__}")
    if math.isnan(out):
        raise ParameterError(f"{label}: NaN is not a value; give a finite number")
    if math.isinf(out) and not (allow_inf and out > 0):
        raise ParameterError(f"{label} must be finite" + (" (or inf)" if allow_inf else "") + f", got {out}")
    if lower is not None and (out < lower or (lower_open and out == lower)):
        raise ParameterError(_range_message(label, out, lower, upper, lower_open))
    if upper is not None and out > upper:
        raise ParameterError(_range_message(label, out, lower, upper, lower_open))
    return out


def _range_message(label: str, value: float, lower: float | None, upper: float | None, lower_open: bool) -> str:
    if lower is not None and upper is not None:
        return f"{label} = {value:g} is outside [{lower:g}, {upper:g}]"
    if lower is not None:
        return f"{label} must be {'>' if lower_open else '>='} {lower:g}, got {value:g}"
    return f"{label} must be <= {upper:g}, got {value:g}"


def parse_integer(label: str, value: Any, *, lower: int = 0, upper: int = MAX_SEED) -> int:
    """A whole number in ``[lower, upper]`` from a text box (``"12"``, ``"1e3"`` is refused)."""
    if isinstance(value, bool):
        raise ParameterError(f"{label}: give a whole number, not {value!r}")
    integral_float = isinstance(value, float) and value.is_integer()
    if isinstance(value, int) or integral_float or (
            isinstance(value, str) and re.fullmatch(r"\s*[+-]?\d{1,19}\s*", value)):
        out = int(value)
    elif value is None or (isinstance(value, str) and not value.strip()):
        raise ParameterError(f"{label}: give a whole number")
    else:
        shown = value.strip()[:20] if isinstance(value, str) else value
        raise ParameterError(f"{label}: {shown!r} is not a whole number")
    if not lower <= out <= upper:
        raise ParameterError(f"{label} = {out} is outside [{lower}, {upper}]")
    return out


# --------------------------------------------------------------------------- controller controls


@dataclass(frozen=True)
class ParameterControl:
    """One controller parameter on the bench.

    Attributes
    ----------
    name : str
        The family's packed parameter name (``kp1``, ``flr1_kp_l``, …).
    default : float
        Start value (published gains or the family's defaults).
    lower, upper : float or None
        Slider range: the controller's default tuning box, widened to hold ``default``;
        ``None`` when the tuning space has no box for it (a text box only).
    step : float or None
        Slider step: the power of ten just below ``(upper - lower) / 1000``.
    fixed : bool
        The default tuning space holds this parameter fixed.
    """

    name: str
    default: float
    lower: float | None = None
    upper: float | None = None
    step: float | None = None
    fixed: bool = False

    @property
    def has_slider(self) -> bool:
        """Whether the parameter has a range (a slider)."""
        return self.lower is not None and self.upper is not None

    @property
    def decimals(self) -> int:
        """Decimal places of a slider position (0 without a slider)."""
        if self.step is None:
            return 0
        return max(0, -math.floor(math.log10(self.step) + 1e-9))

    def parse(self, value: Any) -> float:
        """Validate a value for this parameter (range included); :class:`ParameterError` if bad."""
        return parse_real(self.name, value, lower=self.lower, upper=self.upper)

    def from_slider(self, value: Any) -> float:
        """A slider position as the value it stands for (rounded to the slider's grid)."""
        v = self.parse(value)
        return round(v, self.decimals) if self.step is not None else v


@dataclass(frozen=True)
class ControllerControls:
    """The bench's controls of one controller.

    Attributes
    ----------
    controller : str
        Controller name.
    family : str
        Its controller family.
    parameters : tuple of ParameterControl
        In the family's packed order.
    defaults_label : str
        Where the start values come from (``"published gains"``, …).
    tunable : bool
        The controller has a default tuning space (the ``Tune`` button works).
    note : str
        Why something is missing (no tuning box, no defaults), empty otherwise.
    """

    controller: str
    family: str
    parameters: tuple[ParameterControl, ...]
    defaults_label: str
    tunable: bool
    note: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, in order."""
        return tuple(p.name for p in self.parameters)

    def defaults(self) -> dict[str, float]:
        """Start values by name."""
        return {p.name: p.default for p in self.parameters}

    def parameter(self, name: str) -> ParameterControl:
        """The control of parameter ``name``."""
        for p in self.parameters:
            if p.name == name:
                return p
        raise ConfigError(f"controller {self.controller!r} has no parameter {name!r}; "
                          f"its parameters are {', '.join(self.names)}")


def _slider_step(lower: float, upper: float) -> float:
    return float(10.0 ** math.floor(math.log10((upper - lower) / SLIDER_POSITIONS)))


def _published(controller: str) -> tuple[dict[str, float] | None, str]:
    """Start values of a controller by packed name, and what they are."""
    from ..controllers import CASCADE, paper_preset

    family = controller_family(controller)
    if family is CASCADE:
        return paper_preset(controller).flat(), "published gains"
    make = getattr(family, "default_spec", None)
    if callable(make) and family.pack is not None:
        row = np.asarray(family.pack(make(controller)), dtype=np.float64).reshape(-1)
        return dict(zip(family.param_names, row.tolist(), strict=True)), "default parameters"
    return None, ""


def controller_controls(controller: str) -> ControllerControls:
    """The bench's controls of ``controller``, from its family's declared parameters.

    The parameters are those the controller uses (:func:`flexjoint.tuning.controller_parameters`;
    every ``param_names`` entry of a family without a tuning space); the slider ranges are
    its default tuning box (:func:`flexjoint.tuning.default_space`); the start values
    are its published gains, else the family's default parameters, else the middle of the
    box (or 0 without one).

    Raises
    ------
    ConfigError
        If ``controller`` is not registered.
    """
    family = controller_family(controller)
    bounds: Mapping[str, tuple[float, float]] = {}
    fixed: Mapping[str, float] = {}
    notes: list[str] = []
    tunable = True
    try:
        from ..tuning import controller_parameters, default_space

        used = tuple(controller_parameters(controller))
        space = default_space(controller)
        bounds, fixed = space.bounds, space.fixed
    except (FlexjointError, KeyError) as exc:
        used = tuple(family.param_names)
        tunable = False
        notes.append(f"no tuning box ({' '.join(str(exc).split())})")
    published, label = _published(controller)
    if published is None:
        label = "the middle of the tuning box" if bounds else "zeros"
        notes.append(f"no published or default parameters: starting from {label}")
    params = []
    for name in used:
        box = bounds.get(name)
        if published is not None and name in published:
            start = float(published[name])
        elif name in fixed:
            start = float(fixed[name])
        elif box is not None:
            start = 0.5 * (box[0] + box[1])
        else:
            start = 0.0
        if box is None:
            params.append(ParameterControl(name, start, fixed=name in fixed))
            continue
        lo, hi = min(box[0], start), max(box[1], start)
        params.append(ParameterControl(name, start, lo, hi, _slider_step(lo, hi)))
    return ControllerControls(controller, family.name, tuple(params), label, tunable, "; ".join(notes))


def packed_row(controller: str, values: Mapping[str, float]) -> NDArray[np.float64]:
    """The family's packed parameter row for ``values`` (parameters not given are 0)."""
    family = controller_family(controller)
    unknown = sorted(set(values) - set(family.param_names))
    if unknown:
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)} for controller {controller!r}")
    return np.array([float(values.get(n, 0.0)) for n in family.param_names], dtype=np.float64)


def controller_object(controller: str, values: Mapping[str, float]) -> Any:
    """The controller object (a :class:`~flexjoint.controllers.ControllerSpec` for the paper's)."""
    from ..controllers import CASCADE, ControllerSpec

    family = controller_family(controller)
    if family is CASCADE:
        return ControllerSpec.from_flat(controller, dict(values))
    if family.unpack is None:
        raise ConfigError(f"controller family {family.name!r} cannot build its controller objects")
    return family.unpack(controller, packed_row(controller, values))


def gains_toml(controller: str, values: Mapping[str, float]) -> str:
    """The gains file of these values, in the layout ``flexjoint simulate --gains`` reads."""
    obj = controller_object(controller, values)
    to_toml = getattr(obj, "to_toml", None)
    if not callable(to_toml):
        raise ConfigError(f"controller {controller!r} has no gains-file format to export")
    return str(to_toml())


# --------------------------------------------------------------------------- the other fields


@dataclass(frozen=True)
class Field:
    """One text field of the bench besides the gains.

    Attributes
    ----------
    key : str
        Identifier (what :func:`parse_form` reads).
    label : str
        What the page shows.
    unit : str
        Unit shown next to it.
    default : str
        Initial text.
    group : str
        ``reference``, ``disturbance``, ``simulation`` or ``effects``.
    kinds : tuple of str
        The reference or disturbance kinds the field applies to (empty: always shown).
    hint : str
        What a blank or special value means.
    """

    key: str
    label: str
    unit: str
    default: str
    group: str
    kinds: tuple[str, ...] = ()
    hint: str = ""


#: Standard deviations of the sensor noise, one per measured state.
NOISE_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("noise_x1", "noise on x1", "rad"), ("noise_x2", "noise on x2", "rad/s"),
    ("noise_x3", "noise on x3", "rad"), ("noise_x4", "noise on x4", "rad/s"),
)
#: Plant parameters whose factor the controller's model may carry (model mismatch).
MODEL_FACTORS: tuple[str, ...] = ("m", "l", "I_l", "I_m", "k", "mu")

#: Every text field of the bench except the gains, in page order.
FIELDS: tuple[Field, ...] = (
    Field("ref_amplitude", "amplitude A", "rad", "1", "reference"),
    Field("ref_switch_time", "switch back at", "s", "", "reference", ("step",),
          "blank: at the end of the episode; inf: never"),
    Field("ref_omega", "frequency ω", "rad/s", "1", "reference", ("sine",)),
    Field("ref_phase", "phase φ", "rad", "0", "reference", ("sine",)),
    Field("ref_period", "period", "s", "4", "reference", ("square",)),
    Field("ref_low", "low value", "rad", "0", "reference", ("square",)),
    Field("dist_amplitude", "amplitude", "rad/s²", "10", "disturbance", ("uniform", "step", "sine", "pulse")),
    Field("dist_t0", "onset", "s", "0", "disturbance", ("step", "pulse")),
    Field("dist_width", "width", "s", "0.1", "disturbance", ("pulse",)),
    Field("dist_frequency", "frequency", "Hz", "1", "disturbance", ("sine",)),
    Field("seed", "seed", "", "0", "disturbance", (),
          "draws the uniform disturbance, the sensor noise and the plant spread"),
    Field("duration", "duration", "s", "10", "simulation", (), f"at most {MAX_DURATION:g} s"),
    Field("torque_limit", "torque limit", "N·m", "", "effects", (), "blank: none"),
    Field("slew_limit", "slew-rate limit", "N·m/s", "", "effects", (), "blank: none"),
    *(Field(k, label, unit, "0", "effects") for k, label, unit in NOISE_FIELDS),
    Field("quantization", "encoder resolution", "rad", "0", "effects"),
    Field("delay", "input delay", "control periods", "0", "effects"),
    Field("spread", "plant spread ±", "%", "0", "effects", (),
          f"each episode's {', '.join(RANDOMIZABLE)} drawn uniformly around the nominal plant"),
    *(Field(f"model_{p}", f"model {p} ×", "", "1", "effects") for p in MODEL_FACTORS),
)

#: The choices (radio buttons, drop-downs) and their options.
CHOICES: dict[str, tuple[str, ...]] = {
    "ref_kind": REFERENCE_KINDS,
    "dist_kind": DISTURBANCES,
    "dist_redraw": ("euler", "control"),
    "integrator": INTEGRATORS,
}

_FIELD_KEYS = {f.key for f in FIELDS}


@dataclass(frozen=True, eq=False)
class BenchSettings:
    """Everything one redraw simulates (validated).

    Attributes
    ----------
    controller : str
        A registered controller.
    values : mapping of str to float
        Its parameters by name (those :func:`controller_controls` lists).
    reference : Reference
    disturbance : Disturbance
    seed : int
        Episode seed (disturbance, sensor noise, plant spread).
    config : SimConfig
        Time grid and integrator.
    scenario : Scenario
        Real-machine effects.
    plant : PlantParams
        The nominal plant.
    """

    controller: str
    values: Mapping[str, float]
    reference: Reference = field(default_factory=Reference)
    disturbance: Disturbance = field(default_factory=Disturbance)
    seed: int = 0
    config: SimConfig = field(default_factory=SimConfig)
    scenario: Scenario = field(default_factory=lambda: Scenario.from_name(None))
    plant: PlantParams = field(default_factory=PlantParams)

    def __post_init__(self) -> None:
        if self.controller not in bench_controllers():
            raise ConfigError(f"unknown controller {self.controller!r}; choose one of "
                              f"{', '.join(bench_controllers())}")
        clean = {str(k): parse_real(str(k), v) for k, v in dict(self.values).items()}
        packed_row(self.controller, clean)  # names of the family
        object.__setattr__(self, "values", clean)
        parse_integer("seed", self.seed)

    def replace_values(self, controller: str, values: Mapping[str, float]) -> BenchSettings:
        """The same settings with another controller and parameters (e.g. the pinned response)."""
        return BenchSettings(controller, values, self.reference, self.disturbance, self.seed, self.config,
                             self.scenario, self.plant)

    @property
    def set_point(self) -> float:
        """The link angle the stability verdict linearizes about, rad.

        The step's and the square wave's amplitude ``A``; for a sine its centre, 0.
        """
        return 0.0 if self.reference.kind == "sine" else float(self.reference.amplitude)


@dataclass(frozen=True)
class FormResult:
    """What :func:`parse_form` made of the page.

    Attributes
    ----------
    settings : BenchSettings or None
        ``None`` when any field is invalid.
    errors : dict of str to str
        Message per field key (or choice name) with a problem.
    """

    settings: BenchSettings | None
    errors: dict[str, str]


def _choice(name: str, value: Any) -> str:
    options = CHOICES[name]
    if not isinstance(value, str) or value not in options:
        raise ConfigError(f"{name.replace('_', ' ')}: choose one of {', '.join(options)}")
    return value


def parse_form(
    controller: Any, values: Mapping[str, Any], fields: Mapping[str, Any], choices: Mapping[str, Any],
    plant: PlantParams | None = None,
) -> FormResult:
    """Validate what the page sent and build the :class:`BenchSettings`.

    Parameters
    ----------
    controller : str
        Controller name (must be registered).
    values : mapping of str to number or str
        Its parameters by name, as held by the page.
    fields : mapping of str to str
        Text of the :data:`FIELDS` by key (missing keys take their default text).
    choices : mapping of str to str
        The :data:`CHOICES` by name.
    plant : PlantParams, optional
        The nominal plant (the paper's by default).

    Returns
    -------
    FormResult
        One message per invalid field; fields that do not apply to the chosen reference
        or disturbance are not read.
    """
    errors: dict[str, str] = {}
    unknown = sorted(set(fields) - _FIELD_KEYS)
    if unknown:
        raise ConfigError(f"unknown field(s) {', '.join(unknown)}")
    text = {f.key: fields.get(f.key, f.default) for f in FIELDS}

    def real(key: str, label: str, **kw: Any) -> float:
        try:
            return parse_real(label, text[key], **kw)
        except ParameterError as exc:
            errors[key] = str(exc)
            return math.nan

    def integer(key: str, label: str, **kw: Any) -> int:
        try:
            return parse_integer(label, text[key], **kw)
        except ParameterError as exc:
            errors[key] = str(exc)
            return 0

    picked: dict[str, str] = {}
    for name in CHOICES:
        try:
            picked[name] = _choice(name, choices.get(name))
        except ConfigError as exc:
            errors[name] = str(exc)
    # The controller and its parameters.
    controls = None
    if not isinstance(controller, str) or controller not in bench_controllers():
        errors["controller"] = f"controller: choose one of {', '.join(bench_controllers())}"
    else:
        controls = controller_controls(controller)
        for p in controls.parameters:
            if p.name not in values:
                errors[p.name] = f"{p.name}: give a number"
                continue
            try:
                p.parse(values[p.name])
            except ParameterError as exc:
                errors[p.name] = str(exc)
        extra = sorted(set(values) - set(controls.names))
        if extra:
            errors["controller"] = f"parameters {', '.join(extra)} are not parameters of {controller}"
    # Time grid.
    duration = real("duration", "duration", lower=0.05, upper=MAX_DURATION)
    config = None
    if "duration" not in errors and "integrator" not in errors:
        try:
            config = SimConfig(duration=duration, integrator=picked["integrator"])
        except FlexjointError as exc:
            errors["duration"] = str(exc)
    # Reference.
    ref = None
    kind = picked.get("ref_kind")
    amp = real("ref_amplitude", "reference amplitude")
    ref_kw: dict[str, Any] = {}
    if kind == "step":
        st = real("ref_switch_time", "switch-back time", lower=0.0, lower_open=True, allow_inf=True,
                  blank=duration if math.isfinite(duration) else 10.0)
        ref_kw["switch_time"] = st
    elif kind == "sine":
        ref_kw["omega"] = real("ref_omega", "reference frequency ω")
        ref_kw["phase"] = real("ref_phase", "reference phase φ")
    elif kind == "square":
        ref_kw["period"] = real("ref_period", "reference period", lower=0.0, lower_open=True)
        ref_kw["low"] = real("ref_low", "reference low value")
    ref_keys = {"ref_amplitude", "ref_switch_time", "ref_omega", "ref_phase", "ref_period", "ref_low"}
    if kind is not None and not ref_keys & set(errors):
        try:
            ref = Reference(kind, amplitude=amp, **ref_kw)
        except FlexjointError as exc:
            errors["ref_amplitude"] = str(exc)
    # Disturbance.
    dist = None
    dkind = picked.get("dist_kind")
    dist_kw: dict[str, Any] = {}
    if dkind is not None and dkind != "none":
        dist_kw["amplitude"] = real("dist_amplitude", "disturbance amplitude",
                                    lower=0.0 if dkind == "uniform" else None)
        if dkind in ("step", "pulse"):
            dist_kw["t0"] = real("dist_t0", "disturbance onset")
        if dkind == "pulse":
            dist_kw["width"] = real("dist_width", "pulse width", lower=0.0, lower_open=True)
        if dkind == "sine":
            dist_kw["frequency"] = real("dist_frequency", "disturbance frequency")
    dist_keys = {"dist_amplitude", "dist_t0", "dist_width", "dist_frequency", "dist_redraw"}
    if dkind is not None and not dist_keys & set(errors):
        try:
            dist = Disturbance(dkind, redraw=picked.get("dist_redraw", "euler"), **dist_kw)
        except FlexjointError as exc:
            errors["dist_amplitude"] = str(exc)
    seed = integer("seed", "seed", lower=0, upper=MAX_SEED)
    # Real-machine effects.
    torque = real("torque_limit", "torque limit", lower=0.0, lower_open=True, blank=math.inf, allow_inf=True)
    slew = real("slew_limit", "slew-rate limit", lower=0.0, lower_open=True, blank=math.inf, allow_inf=True)
    noise = tuple(real(k, label, lower=0.0) for k, label, _unit in NOISE_FIELDS)
    quant = real("quantization", "encoder resolution", lower=0.0)
    n_control = config.n_control if config is not None else 200
    delay = integer("delay", "input delay", lower=0, upper=max(0, n_control - 1))
    spread = real("spread", "plant spread", lower=0.0, upper=99.0)
    factors = {p: real(f"model_{p}", f"model factor of {p}", lower=0.0, lower_open=True) for p in MODEL_FACTORS}
    scenario = None
    effect_keys = {"torque_limit", "slew_limit", "quantization", "delay", "spread",
                   *(k for k, _l, _u in NOISE_FIELDS), *(f"model_{p}" for p in MODEL_FACTORS)}
    if not effect_keys & set(errors):
        scale = {p: f for p, f in factors.items() if f != 1.0}
        try:
            scenario = Scenario(
                torque_limit=torque, slew_limit=slew, sensor_noise=noise, quantization=quant,  # type: ignore[arg-type]
                delay=delay, model_scale=scale or None,
                randomize=Randomization.percent(spread) if spread > 0 else None,
            )
            if scenario.is_ideal:
                scenario = Scenario.from_name(None)
        except FlexjointError as exc:
            errors["torque_limit"] = str(exc)
    if errors or controls is None or config is None or ref is None or dist is None or scenario is None:
        return FormResult(None, errors)
    vals = {p.name: p.parse(values[p.name]) for p in controls.parameters}
    settings = BenchSettings(str(controller), vals, ref, dist, seed, config, scenario, plant or PlantParams())
    return FormResult(settings, {})


def preset_fields(name: str) -> dict[str, str]:
    """The effect fields (and disturbance kind) of a named scenario (:func:`~flexjoint.scenarios.scenario_table`).

    Returns text by field key, plus ``"dist_kind"`` when the scenario brings a
    disturbance.
    """
    table = scenario_table()
    if name not in table:
        raise ConfigError(f"unknown scenario {name!r}; choose one of {', '.join(table)}")
    s = table[name]

    def txt(v: float) -> str:
        return "" if v == math.inf else repr(float(v))

    out = {"torque_limit": txt(s.torque_limit), "slew_limit": txt(s.slew_limit),
           "quantization": txt(s.quantization), "delay": str(s.delay)}
    out.update({k: txt(v) for (k, _l, _u), v in zip(NOISE_FIELDS, s.sensor_noise, strict=True)})
    scale = dict(s.model_scale or {})
    out.update({f"model_{p}": txt(scale.get(p, 1.0)) for p in MODEL_FACTORS})
    spread = 0.0
    if s.randomize is not None:
        entries = set(s.randomize.spec.values())
        if len(entries) != 1 or set(s.randomize.spec) != set(RANDOMIZABLE) or next(iter(entries))[0] != "pct":
            raise ConfigError(f"scenario {name!r} spreads the plant in a way the bench cannot show")
        spread = float(next(iter(entries))[1])
    out["spread"] = txt(spread)
    if s.disturbance is not None:
        out["dist_kind"] = s.disturbance.kind
        out["dist_amplitude"] = txt(s.disturbance.amplitude)
    return out


# --------------------------------------------------------------------------- one redraw


@dataclass(frozen=True)
class StabilityVerdict:
    """Local stability of the sampled-data loop about the set point.

    Attributes
    ----------
    status : {"stable", "unstable", "disagree", "unavailable"}
        ``stable``: spectral radius < 1 under every map; ``unstable``: >= 1 under every
        map; ``disagree``: the maps disagree (e.g. the simulator's Euler map is unstable
        while the exact zero-order hold is not).
    radius : dict of str to float
        Spectral radius of the linearized one-control-period map per map
        (``euler``/``rk4``: the simulator's, ``zoh``: the exact zero-order hold).
    set_point : float
        ``x1d`` linearized about, rad.
    note : str
        What the verdict leaves out (real-machine effects), or why it is unavailable.
    """

    status: str
    radius: dict[str, float]
    set_point: float
    note: str = ""

    @property
    def label(self) -> str:
        """Badge text."""
        return {"stable": "STABLE", "unstable": "UNSTABLE", "disagree": "MAPS DISAGREE",
                "unavailable": "NO VERDICT"}[self.status]


#: How the page names each map.
MAP_NAMES = {"euler": "simulator's Euler map", "rk4": "simulator's RK4 map", "zoh": "exact ZOH"}


def stability_verdict(settings: BenchSettings) -> StabilityVerdict:
    """Spectral radius of the linearized loop under the simulator's map and the exact ZOH.

    Calls :func:`flexjoint.analysis.spectral_radius_batch` with the nominal plant, the
    bench's time grid and the set point :attr:`BenchSettings.set_point`. The real-machine
    effects (saturation, noise, delay, model error, plant spread) are not part of the
    linearization: the note says so when any is on.
    """
    from ..analysis import spectral_radius_batch

    cfg = settings.config
    maps = tuple(dict.fromkeys((cfg.discretization, "zoh")))
    row = packed_row(settings.controller, settings.values)
    radius: dict[str, float] = {}
    try:
        for m in maps:
            rho = spectral_radius_batch(
                settings.controller, row, settings.plant, settings.set_point, m,
                control_period=cfg.control_period, dt=cfg.dt, e_domain=cfg.e_domain, de_domain=cfg.de_domain,
            )
            radius[m] = float(np.asarray(rho).reshape(-1)[0])
    except (FlexjointError, np.linalg.LinAlgError) as exc:
        return StabilityVerdict("unavailable", {}, settings.set_point, " ".join(str(exc).split()))
    stable = [math.isfinite(r) and r < 1.0 for r in radius.values()]
    status = "stable" if all(stable) else "unstable" if not any(stable) else "disagree"
    note = "" if settings.scenario.is_ideal else (
        "the linearization is of the ideal loop: saturation, noise, quantization, delay, model error "
        "and plant spread are not in it")
    return StabilityVerdict(status, radius, settings.set_point, note)


@dataclass(frozen=True, eq=False)
class BenchRun:
    """One redraw of the bench.

    Attributes
    ----------
    settings : BenchSettings
    trajectory : Trajectory
        The episode (states, signals, metrics).
    stability : StabilityVerdict
    elapsed_s : float
        Wall time of the simulation and the verdict, s.
    """

    settings: BenchSettings
    trajectory: Trajectory
    stability: StabilityVerdict
    elapsed_s: float


def run_bench(settings: BenchSettings, *, stability: bool = True) -> BenchRun:
    """Simulate the bench's episode and (unless ``stability=False``) its stability verdict.

    The episode is :func:`flexjoint.simulate_batch` of the packed parameters with the
    settings' plant, reference, disturbance, seed, time grid and scenario: for the same
    inputs, the numbers of ``flexjoint simulate``.
    """
    t0 = time.perf_counter()
    res = simulate_batch(
        settings.controller, packed_row(settings.controller, settings.values), plant=settings.plant,
        seeds=settings.seed, reference=settings.reference, disturbance=settings.disturbance,
        config=settings.config, record=True, parallel=False, scenario=settings.scenario,
    )
    traj = res.trajectory(0)
    verdict = (stability_verdict(settings) if stability
               else StabilityVerdict("unavailable", {}, settings.set_point, "not computed"))
    return BenchRun(settings, traj, verdict, time.perf_counter() - t0)


# --------------------------------------------------------------------------- certificate


@dataclass(frozen=True)
class CertificateVerdict:
    """The stability certificate of the current gains, where flexjoint can compute one.

    Attributes
    ----------
    status : {"certified", "not certified", "unavailable"}
    text : str
        One line for the page (decay rate or contraction, or the reason).
    """

    status: str
    text: str


def certificate_available() -> bool:
    """Whether this flexjoint has ``flexjoint.analysis.certify``."""
    from .. import analysis

    return callable(getattr(analysis, "certify", None))


def certificate_verdict(settings: BenchSettings) -> CertificateVerdict:
    """Certify the current gains with ``flexjoint.analysis.certify`` (for the simulator's map).

    The certificate proves local exponential stability for every gain the fuzzy
    regulators can produce (their whole output box), a stronger statement than the
    spectral radius at the set point. Only the quadratic certificate is asked for (no
    region of attraction, grid check or parameter-dependent search), to keep it quick.
    """
    from .. import analysis

    certify = getattr(analysis, "certify", None)
    if not callable(certify):
        return CertificateVerdict("unavailable", "this flexjoint has no stability certificate")
    disc = settings.config.discretization
    cheap = {"parameter_dependent": False, "region": False, "grid": False}
    try:
        accepted = inspect.signature(certify).parameters
        kwargs: dict[str, Any] = {k: v for k, v in cheap.items() if k in accepted}
        if "config" in accepted:
            kwargs["config"] = settings.config
        spec = controller_object(settings.controller, settings.values)
        cert = certify(spec, settings.plant, settings.set_point, disc, **kwargs)
        results = getattr(cert, "results", None)
        result = results[disc] if isinstance(results, Mapping) and disc in results else cert[disc]
    except FlexjointError as exc:
        return CertificateVerdict("unavailable", " ".join(str(exc).split()))
    if bool(getattr(result, "certified", False)):
        parts = []
        rate = getattr(result, "decay_rate", None)
        contraction = getattr(result, "contraction", None)
        if contraction is not None:
            parts.append(f"contraction {float(contraction):.4f} per control period")
        if rate is not None:
            parts.append(f"decay rate {float(rate):.3g} 1/s")
        return CertificateVerdict("certified", f"certified ({MAP_NAMES.get(disc, disc)}"
                                  + (": " + ", ".join(parts) if parts else "") + ")")
    reason = " ".join(str(getattr(result, "reason", "") or "no Lyapunov function found").split())
    return CertificateVerdict("not certified", f"not certified ({MAP_NAMES.get(disc, disc)}): {reason}")


# --------------------------------------------------------------------------- files

#: A file name the page may give: letters, digits, ``.``, ``_``, ``-`` (no folder, no hidden file).
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,119}")


def file_name(text: Any, suffix: str, what: str) -> str:
    """A plain file name from the page, with ``suffix`` added when missing.

    Raises
    ------
    ConfigError
        Empty, a path (``/``, ``..``), a hidden name, or characters other than letters,
        digits, ``.``, ``_`` and ``-``.
    """
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{what}: give a file name ending in {suffix}")
    name = text.strip()
    if not name.endswith(suffix):
        name += suffix
    if not _NAME.fullmatch(name) or ".." in name:
        raise ConfigError(f"{what}: {text.strip()[:40]!r} is not a plain file name; use letters, digits, "
                          f"'.', '_' and '-' (it is written in the app's folder)")
    return name


def free_name(directory: Path, stem: str, suffix: str, companions: Sequence[str] = ()) -> str:
    """The first of ``stem + suffix``, ``stem-2 + suffix``, … that names no file in ``directory``.

    ``companions`` are suffixes of files that belong to a name (a study's ``-wal``,
    ``-shm``, ``.lock``): the name is free only when none of them exists either.
    """
    for k in range(1, 10_000):
        name = f"{stem}{suffix}" if k == 1 else f"{stem}-{k}{suffix}"
        if not any(os.path.lexists(directory / (name + c)) for c in ("", *companions)):
            return name
    raise ConfigError(f"no free file name like {stem}{suffix} in {str(directory)!r}")


def write_new_file(directory: Path, name: str, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` to ``directory / name`` atomically.

    The text goes to a hidden temporary file in the same folder, is flushed to disk, and
    then appears under its name in one step: linked into place when ``overwrite`` is
    false (so an existing file is never replaced, even one created a moment ago), renamed
    over the old file when it is true. A failure leaves no partial file.

    Raises
    ------
    ConfigError
        The file exists and ``overwrite`` is false, or the folder cannot be written.
    """
    target = directory / name
    tmp = directory / f".~flexjoint-{os.getpid()}-{secrets.token_hex(4)}-{name}"
    try:
        with open(tmp, "x", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if overwrite:
            os.replace(tmp, target)
        else:
            try:
                os.link(tmp, target)
            except FileExistsError:
                raise ConfigError(f"{name} already exists in {str(directory)!r}; tick 'overwrite' to replace it "
                                  "or give another name") from None
    except OSError as exc:
        raise ConfigError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
    return target
