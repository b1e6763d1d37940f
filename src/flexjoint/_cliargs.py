"""Command-line pieces shared by ``simulate`` and ``tune`` (internal).

* :class:`DefaultsHelpFormatter` — ``--help`` shows every default as ``(default: …)``.
* :func:`add_reference_arguments` / :func:`reference_from_args` — ``--reference`` and its
  parameters ``--ref-amplitude``, ``--ref-frequency``, ``--ref-phase``,
  ``--ref-switch-time``, ``--ref-period``.
* :func:`add_disturbance_arguments` / :func:`disturbance_from_args` — ``--disturbance``,
  ``--amplitude`` (the disturbance's), ``--redraw``.
* :func:`add_scenario_arguments` / :func:`scenario_from_args` — the real-machine options
  ``--scenario``, ``--torque-limit``, ``--slew-limit``, ``--sensor-noise``,
  ``--quantization``, ``--delay``, ``--model-plant``, ``--randomize`` (docs/scenarios.md),
  shared by ``simulate``, ``tune`` and ``benchmark``.

Options that do not apply to the chosen reference or disturbance are refused rather than
silently ignored.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import fields
from typing import Any

from ._validate import path_arg
from .errors import ConfigError

__all__ = [
    "FLR_TYPE_OPTIONS",
    "SCENARIO_OPTIONS",
    "DefaultsHelpFormatter",
    "add_disturbance_arguments",
    "add_flr_type_arguments",
    "add_reference_arguments",
    "add_scenario_arguments",
    "apply_flr_type",
    "disturbance_from_args",
    "flr_type_from_args",
    "reference_from_args",
    "scenario_from_args",
]


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Append ``(default: …)`` to every option's help, argparse's usual form.

    Unlike :class:`argparse.ArgumentDefaultsHelpFormatter` it leaves out flags (whose
    default is "off") and options whose help already states the default (those whose
    stored default is ``None`` say in words what happens when they are not given).
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "(default:" in text or "%(default)" in text:
            return text
        default_value = action.default
        if default_value is None or default_value is argparse.SUPPRESS or not action.option_strings:
            return text
        if isinstance(action, (argparse._StoreTrueAction, argparse._VersionAction, argparse._HelpAction)):
            return text
        if isinstance(default_value, (list, tuple)):
            default = " ".join(map(str, default_value)) or "none"
        else:
            default = "%(default)s"
        return f"{text} (default: {default})" if text else f"(default: {default})"


def _reference_defaults() -> dict[str, Any]:
    from .references import Reference

    return {f.name: f.default for f in fields(Reference)}


#: ``--ref-*`` option → (Reference field, the kinds it applies to, metavar, help text).
_REF_OPTIONS: dict[str, tuple[str, tuple[str, ...], str, str]] = {
    "--ref-amplitude": ("amplitude", ("step", "sine", "square", "quintic"), "A",
                        "reference amplitude A, rad (quintic: the target angle)"),
    "--ref-frequency": ("omega", ("sine",), "OMEGA",
                        "sine: angular frequency ω of x1d = A sin(ω t + φ), rad/s (not Hz)"),
    "--ref-phase": ("phase", ("sine",), "PHI", "sine: phase φ, rad"),
    "--ref-switch-time": ("switch_time", ("step",), "T",
                          "step: time at which x1d returns to 0, s; 'inf' for never"),
    "--ref-period": ("period", ("square",), "T", "square: period, s"),
    "--ref-start": ("start", ("quintic",), "RAD", "quintic: angle the move starts from, rad"),
    "--ref-start-time": ("t_start", ("quintic",), "T", "quintic: time the move starts, s"),
    "--ref-move-time": ("move_time", ("quintic",), "T", "quintic: duration of the move, s"),
}


def _dest(option: str) -> str:
    return option.lstrip("-").replace("-", "_")


def add_reference_arguments(p: argparse.ArgumentParser, *, switch_follows_duration: bool) -> None:
    """Add ``--reference`` and the ``--ref-*`` parameters to ``p``.

    ``switch_follows_duration``: the step's switch time defaults to the episode length
    (``--duration``), so the step stays on for the whole episode however long it is.
    """
    from .references import REFERENCES

    defaults = _reference_defaults()
    p.add_argument("--reference", default="step", choices=REFERENCES,
                   help="link-angle reference: step (the paper's), sine, square wave or quintic "
                        "point-to-point move")
    for option, (name, _kinds, metavar, text) in _REF_OPTIONS.items():
        if name == "switch_time" and switch_follows_duration:
            shown = "the --duration, so the step lasts the whole episode"
        else:
            shown = f"{defaults[name]:g}"
        p.add_argument(option, type=float, default=None, metavar=metavar, help=f"{text} (default: {shown})")


def reference_from_args(args: argparse.Namespace, *, duration: float | None = None) -> Any:
    """The :class:`~flexjoint.references.Reference` the options describe.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed ``--reference`` and ``--ref-*`` options.
    duration : float, optional
        Episode length, s: the default switch time of a step (else the dataclass default).

    Raises
    ------
    ConfigError
        An option given for a reference it does not apply to (``--ref-period`` with a
        step), naming the fix; ParameterError for bad values.
    """
    from .references import Reference

    kind = args.reference
    values: dict[str, Any] = {"kind": kind}
    for option, (name, kinds, _metavar, _text) in _REF_OPTIONS.items():
        value = getattr(args, _dest(option), None)
        if value is None:
            continue
        if kind not in kinds:
            need = " or ".join(kinds)
            raise ConfigError(
                f"{option} applies to --reference {need}, not {kind}; drop it or choose --reference {need}"
            )
        values[name] = value
    if kind == "step" and "switch_time" not in values and duration is not None:
        values["switch_time"] = float(duration)
    if values.get("switch_time") is not None and math.isnan(values["switch_time"]):
        raise ConfigError("--ref-switch-time must be a time in s or 'inf', got nan")
    return Reference(**values)


def add_disturbance_arguments(p: argparse.ArgumentParser, *, what: str = "") -> None:
    """Add ``--disturbance``, ``--amplitude`` and ``--redraw`` to ``p``.

    Their stored defaults are ``None`` so that a ``--scenario`` tier's disturbance applies
    when they are not given (:func:`disturbance_from_args`).
    """
    from .disturbances import DISTURBANCES, Disturbance

    amp = next(f.default for f in fields(Disturbance) if f.name == "amplitude")
    p.add_argument("--disturbance", default=None, choices=DISTURBANCES,
                   help=f"disturbance{what} (the paper's: uniform) (default: none, or the --scenario's)")
    p.add_argument("--amplitude", type=float, default=None, metavar="A",
                   help=f"disturbance amplitude A, rad/s² (default: {amp:g}, or the --scenario's); needs a "
                        "--disturbance other than none (the reference's is --ref-amplitude)")
    p.add_argument("--redraw", default=None, choices=("euler", "control"),
                   help="uniform disturbance: redraw every Euler step or every control step "
                        "(default: euler, or the --scenario's)")


def disturbance_from_args(args: argparse.Namespace, scenario: Any = None) -> Any:
    """The :class:`~flexjoint.disturbances.Disturbance` the options describe.

    With ``--disturbance`` the disturbance is built from the options alone. Without it, it
    is the ``scenario``'s (a tier brings the paper's uniform disturbance; none otherwise),
    with ``--amplitude`` and ``--redraw`` replacing its values.

    Raises
    ------
    ConfigError
        ``--amplitude`` with no disturbance (it would be ignored).
    """
    from dataclasses import replace

    from .disturbances import Disturbance

    base = getattr(scenario, "disturbance", None)
    if args.disturbance is not None or base is None:
        base = Disturbance(kind=args.disturbance or "none")
    changes: dict[str, Any] = {}
    if args.redraw is not None:
        changes["redraw"] = args.redraw
    if args.amplitude is not None:
        if base.kind == "none":
            raise ConfigError(
                "--amplitude sets the disturbance amplitude, but --disturbance is none; add "
                "--disturbance uniform (or step, sine, pulse), or drop --amplitude "
                "(the reference amplitude is --ref-amplitude)"
            )
        changes["amplitude"] = args.amplitude
    return replace(base, **changes) if changes else base


#: The real-machine options of :func:`add_scenario_arguments`, in ``--help`` order.
SCENARIO_OPTIONS: tuple[str, ...] = (
    "--scenario", "--torque-limit", "--slew-limit", "--sensor-noise", "--quantization", "--delay",
    "--model-plant", "--randomize",
)


def add_scenario_arguments(p: argparse.ArgumentParser, *, what: str = "", randomize: bool = True) -> None:
    """Add the real-machine options (docs/scenarios.md) to ``p`` as one option group.

    ``--scenario NAME`` starts from a named scenario (:func:`flexjoint.scenarios.scenario_table`);
    every other option given replaces that one value of it (the rule is stated in ``--help``).
    ``what`` ends the group's description (e.g. where the scenario applies). Without
    ``randomize`` the group leaves ``--randomize`` to the command (``sweep`` has its own).
    """
    from .scenarios import SCENARIOS

    g = p.add_argument_group(
        "real-machine scenario (docs/scenarios.md)",
        "Effects of a real machine, all off by default. --scenario starts from a named scenario; each "
        "option below that is given replaces that one value of it (e.g. --scenario hard --torque-limit inf "
        f"is the hard tier without its torque limit).{what}",
    )
    g.add_argument("--scenario", default=None, choices=SCENARIOS, metavar="NAME",
                   help=f"named scenario: {', '.join(SCENARIOS)} (default: nominal, the ideal machine)")
    g.add_argument("--torque-limit", type=float, default=None, metavar="NM",
                   help="actuator saturation |u| <= NM of the applied torque, N·m, > 0; 'inf' for none "
                        "(default: the scenario's, none)")
    g.add_argument("--slew-limit", type=float, default=None, metavar="NMS",
                   help="slew-rate limit |du/dt| <= NMS of the applied torque, N·m/s, > 0; 'inf' for none "
                        "(default: the scenario's, none)")
    g.add_argument("--sensor-noise", type=float, nargs=4, default=None, metavar=("S1", "S2", "S3", "S4"),
                   help="standard deviations of the Gaussian noise on the measured x1, x2, x3, x4 "
                        "(rad, rad/s, rad, rad/s), >= 0, from the episode's own noise stream "
                        "(default: the scenario's, 0 0 0 0)")
    g.add_argument("--quantization", type=float, default=None, metavar="RAD",
                   help="encoder resolution of the measured angles x1, x3, rad, >= 0; 0 for none "
                        "(default: the scenario's, 0)")
    g.add_argument("--delay", type=int, default=None, metavar="N",
                   help="input delay, whole control periods >= 0, shorter than the episode "
                        "(default: the scenario's, 0)")
    g.add_argument("--model-plant", type=path_arg, default=None, metavar="paper|FILE.toml",
                   help="the controller's own plant model (model mismatch): 'paper' or a TOML file in the "
                        "--plant layout (any of g, m, l, I_l, I_m, k, mu; missing keys take the paper's "
                        "values, unknown keys are an error); for an arm 'two-link' or a file with an [arm] "
                        "table (default: the scenario's, the simulated plant's nominal parameters)")
    if randomize:
        g.add_argument("--randomize", default=None, metavar="PCT|FILE.toml",
                       help="draw each episode's true plant around the nominal one: uniform ±PCT %% on m, l, "
                            "I_l, I_m, k, mu, or per-parameter distributions in a TOML file; the controller "
                            "keeps the nominal model; an arm draws every link's value, percentages only "
                            "(docs/arm.md) (default: the scenario's, none)")


def _naming(option: str, call: Any, *args: Any) -> Any:
    """``call(*args)``, with a flexjoint error's message prefixed by ``option`` unless it names it."""
    from .errors import FlexjointError

    try:
        return call(*args)
    except FlexjointError as exc:
        text = " ".join(str(exc).split())
        if option in text:
            raise
        raise type(exc)(f"{option}: {text}") from None


def scenario_from_args(args: argparse.Namespace, config: Any = None, *, model_loader: Any = None) -> Any:
    """The :class:`~flexjoint.scenarios.Scenario` the real-machine options describe.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options of :func:`add_scenario_arguments`.
    config : SimConfig, optional
        The episode's time grid: a ``--delay`` must be shorter than the episode.
    model_loader : callable, optional
        Reads ``--model-plant`` (default :func:`flexjoint.plant.load_plant`; an n-link arm's
        run passes :func:`flexjoint.arm.params.load_arm`).

    Returns
    -------
    Scenario
        The ``--scenario`` preset (the ideal machine without one) with every given option
        replacing its value; named ``custom`` (or ``<preset>+custom``) when an option changed it.

    Raises
    ------
    ConfigError, ParameterError
        For a bad value, with one message naming the option.
    """
    from .plant import load_plant
    from .scenarios import IDEAL, Randomization, Scenario

    base = IDEAL if args.scenario is None else _naming("--scenario", Scenario.preset, args.scenario)
    changes: dict[str, Any] = {}
    for option in ("--torque-limit", "--slew-limit", "--quantization", "--delay"):
        value = getattr(args, _dest(option))
        if value is not None:
            changes[_dest(option)] = value
    if args.sensor_noise is not None:
        changes["sensor_noise"] = tuple(args.sensor_noise)
    if args.model_plant is not None:
        changes["model_plant"] = _naming("--model-plant", model_loader or load_plant, args.model_plant)
        changes["model_scale"] = None
    if isinstance(getattr(args, "randomize", None), str):  # the group's --randomize (sweep has its own)
        changes["randomize"] = _naming("--randomize", Randomization.from_name, args.randomize)
    scen = base
    for field_name, value in changes.items():  # one at a time, so a bad value names its own option
        option = "--model-plant" if field_name == "model_scale" else "--" + field_name.replace("_", "-")
        scen = _naming(option, lambda s=scen, f=field_name, v=value: s.replace(**{f: v}))
    if changes:
        scen = scen.replace(name="custom" if base.name == "nominal" else f"{base.name}+custom")
    if config is not None and scen.delay >= config.n_control:
        raise ConfigError(
            f"--delay {scen.delay} is not shorter than the episode ({config.n_control} control periods of "
            f"{config.control_period:g} s); give a smaller --delay or a longer --duration"
        )
    return scen


#: The interval type-2 options (docs/type2.md), shared by ``simulate``, ``tune`` and ``benchmark``.
FLR_TYPE_OPTIONS: tuple[str, ...] = ("--fou-blur", "--fou-height", "--type-reduction")


def add_flr_type_arguments(p: argparse.ArgumentParser, *, command: str) -> None:
    """Add ``--flr-type``, ``--fou-blur``, ``--fou-height`` and ``--type-reduction`` to ``p``.

    ``command`` (``simulate``, ``tune``, ``benchmark``) words the defaults: ``tune`` tunes
    the footprint unless it is given, ``benchmark`` adds interval type-2 rows.
    """
    from .fuzzy_it2 import DEFAULT_BLUR, DEFAULT_HEIGHT, DEFAULT_TYPE_REDUCTION

    if command == "simulate":
        what = "the fuzzy regulators: t1 (type-1) or it2 (interval type-2, docs/type2.md)"
        shown = "the gains' own: t1 for 'paper', it2 for a gains file with a [fou] table"
        blur = f"default: the gains file's, else {DEFAULT_BLUR:g}"
        height = f"default: the gains file's, else {DEFAULT_HEIGHT:g}"
    elif command == "tune":
        what = "tune type-1 (t1) or interval type-2 (it2, docs/type2.md) fuzzy regulators"
        shown = "t1"
        blur = "default: tuned with the FLR bounds, over [0, 0.6]"
        height = "default: tuned with the FLR bounds, over [0.4, 1]"
    else:
        what = ("it2 adds interval type-2 rows (fuzzy-fuzzy/it2-km, …, tuned like their type-1 rows with "
                "the footprint in the space) beside the type-1 rows")
        shown = "t1: no IT2 rows"
        blur = "default: tuned with the FLR bounds, over [0, 0.6]"
        height = "default: tuned with the FLR bounds, over [0.4, 1]"
    p.add_argument("--flr-type", default=None, choices=("t1", "it2"), help=f"{what} (default: {shown})")
    p.add_argument("--fou-blur", type=float, default=None, metavar="B",
                   help=f"it2: blur β in [0, 1) of every input's footprint of uncertainty ({blur})")
    p.add_argument("--fou-height", type=float, default=None, metavar="H",
                   help=f"it2: height h in (0, 1] of the lower memberships ({height})")
    tr_meta = "km|nt|km,nt" if command == "benchmark" else "km|nt"
    tr_default = f"the gains file's, else {DEFAULT_TYPE_REDUCTION}" if command == "simulate" else DEFAULT_TYPE_REDUCTION
    p.add_argument("--type-reduction", default=None, metavar=tr_meta,
                   help=f"it2: Karnik–Mendel (km) or Nie–Tan (nt) type reduction"
                        f"{'; km,nt gives rows of both' if command == 'benchmark' else ''} (default: {tr_default})")


def flr_type_from_args(args: argparse.Namespace) -> tuple[str | None, dict[str, Any]]:
    """The validated ``--flr-type`` and, for ``it2``, ``{"blur", "height", "type_reduction"}``.

    Values not given are ``None``; ``type_reduction`` is a tuple of names (``km,nt`` gives
    two) or ``None``.

    Raises
    ------
    ConfigError
        A footprint option without ``--flr-type it2``, or an unknown type reduction.
    ParameterError
        ``--fou-blur`` outside ``[0, 1)`` or ``--fou-height`` outside ``(0, 1]``.
    """
    from .fuzzy_it2 import check_blur, check_height, check_type_reduction

    kind = getattr(args, "flr_type", None)
    given = [o for o in FLR_TYPE_OPTIONS if getattr(args, _dest(o), None) is not None]
    if kind != "it2":
        if given:
            was = "with --flr-type t1" if kind == "t1" else "without --flr-type it2"
            raise ConfigError(f"{given[0]} sets the interval type-2 footprint and does nothing {was}; "
                              "add --flr-type it2 or drop it")
        return kind, {}
    blur = None if args.fou_blur is None else check_blur("--fou-blur", args.fou_blur)
    height = None if args.fou_height is None else check_height("--fou-height", args.fou_height)
    names = None
    if args.type_reduction is not None:
        names = tuple(dict.fromkeys(n.strip() for n in str(args.type_reduction).split(",")))
        for n in names:
            check_type_reduction("--type-reduction", n)
    return kind, {"blur": blur, "height": height, "type_reduction": names}


def apply_flr_type(spec: Any, kind: str | None, fou: dict[str, Any]) -> Any:
    """``spec`` with the regulators ``--flr-type`` asks for (``simulate``).

    ``t1`` drops any footprint; ``it2`` gives every regulator the controller uses the
    footprint of the options, each value not given taken from the spec's own footprint or,
    failing that, the documented default.
    """
    from .controllers import USES_FLR, ControllerSpec
    from .fuzzy_it2 import Footprint

    if kind is None:
        return spec
    if not isinstance(spec, ControllerSpec) or not any(USES_FLR[spec.name]):
        if kind == "t1":
            return spec
        raise ConfigError(f"--flr-type it2 needs a fuzzy controller (fuzzy-fuzzy, fuzzy-pd, pd-fuzzy), "
                          f"not {spec.name!r}")
    if kind == "t1":
        return spec.with_footprint(None)
    names = fou.get("type_reduction")
    if names is not None and len(names) > 1:
        raise ConfigError("--type-reduction takes one of km, nt here")
    blur, height = fou.get("blur"), fou.get("height")
    for f, used in zip(("flr1", "flr2"), USES_FLR[spec.name], strict=True):
        if not used:
            continue
        old = getattr(spec, f).fou or Footprint()
        new = Footprint(
            old.blur_e if blur is None else blur, old.blur_de if blur is None else blur,
            old.height_e if height is None else height, old.height_de if height is None else height,
            old.type_reduction if names is None else names[0],
        )
        spec = spec.with_footprint(new, (f,))
    return spec
