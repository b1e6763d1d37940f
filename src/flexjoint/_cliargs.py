"""Command-line pieces shared by ``simulate`` and ``tune`` (internal).

* :class:`DefaultsHelpFormatter` — ``--help`` shows every default as ``(default: …)``.
* :func:`add_reference_arguments` / :func:`reference_from_args` — ``--reference`` and its
  parameters ``--ref-amplitude``, ``--ref-frequency``, ``--ref-phase``,
  ``--ref-switch-time``, ``--ref-period``.
* :func:`add_disturbance_arguments` / :func:`disturbance_from_args` — ``--disturbance``,
  ``--amplitude`` (the disturbance's), ``--redraw``.

Options that do not apply to the chosen reference or disturbance are refused rather than
silently ignored.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import fields
from typing import Any

from .errors import ConfigError

__all__ = [
    "DefaultsHelpFormatter",
    "add_disturbance_arguments",
    "add_reference_arguments",
    "disturbance_from_args",
    "reference_from_args",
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
    "--ref-amplitude": ("amplitude", ("step", "sine", "square"), "A", "reference amplitude A, rad"),
    "--ref-frequency": ("omega", ("sine",), "OMEGA",
                        "sine: angular frequency ω of x1d = A sin(ω t + φ), rad/s (not Hz)"),
    "--ref-phase": ("phase", ("sine",), "PHI", "sine: phase φ, rad"),
    "--ref-switch-time": ("switch_time", ("step",), "T",
                          "step: time at which x1d returns to 0, s; 'inf' for never"),
    "--ref-period": ("period", ("square",), "T", "square: period, s"),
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
                   help="link-angle reference: step (the paper's), sine or square wave")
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
    """Add ``--disturbance``, ``--amplitude`` and ``--redraw`` to ``p``."""
    from .disturbances import DISTURBANCES, Disturbance

    amp = next(f.default for f in fields(Disturbance) if f.name == "amplitude")
    p.add_argument("--disturbance", default="none", choices=DISTURBANCES,
                   help=f"disturbance{what} (the paper's: uniform)")
    p.add_argument("--amplitude", type=float, default=None, metavar="A",
                   help=f"disturbance amplitude A, rad/s² (default: {amp:g}); needs a --disturbance other "
                        "than none (the reference's is --ref-amplitude)")
    p.add_argument("--redraw", default="euler", choices=("euler", "control"),
                   help="uniform disturbance: redraw every Euler step or every control step")


def disturbance_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~flexjoint.disturbances.Disturbance` the options describe.

    Raises
    ------
    ConfigError
        ``--amplitude`` with ``--disturbance none`` (it would be ignored).
    """
    from .disturbances import Disturbance

    kwargs: dict[str, Any] = {"kind": args.disturbance, "redraw": args.redraw}
    if args.amplitude is not None:
        if args.disturbance == "none":
            raise ConfigError(
                "--amplitude sets the disturbance amplitude, but --disturbance is none; add "
                "--disturbance uniform (or step, sine, pulse), or drop --amplitude "
                "(the reference amplitude is --ref-amplitude)"
            )
        kwargs["amplitude"] = args.amplitude
    return Disturbance(**kwargs)
