"""Command-line interface (SPEC.md §8).

``flexjoint simulate | analyze | tune | reproduce``. ``--json`` prints one strict JSON
object on standard output and nothing else there. Every deliberate error
(:class:`flexjoint.errors.FlexjointError`) and every usage error prints one line
``flexjoint: error: …`` on standard error and exits with status 2.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from ._validate import path_arg
from .errors import ConfigError, FlexjointError

__all__ = ["main", "prepare_output_dir", "strict_json"]

#: Files ``flexjoint simulate --output DIR`` writes.
SIMULATE_FILES = ("trajectory.csv", "states.csv", "run.json", "gains.toml", "trajectory.png", "trajectory.svg")


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line and exit status 2."""

    def error(self, message: str) -> NoReturn:
        raise ConfigError(f"{message} (see '{self.prog} --help')")


def strict_json(obj: Any) -> str:
    """Serialize ``obj`` as strict JSON: non-finite floats become ``null``."""

    def clean(v: Any) -> Any:
        if isinstance(v, float):
            return v if math.isfinite(v) else None
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if hasattr(v, "item") and callable(v.item):  # numpy scalar
            return clean(v.item())
        return v

    return json.dumps(clean(obj), allow_nan=False, sort_keys=False)


def prepare_output_dir(path: str | Path, files: Sequence[str] = ()) -> Path:
    """Create ``path`` as a directory (parents included) or raise :class:`ConfigError`.

    ``files`` names the entries of the directory the command is about to write: plain
    names (``"run.json"``), glob patterns (``"*.csv"``) or sub-directories (ending in
    ``/``, such as ``"studies/"``). A symbolic link among them is removed first (the
    link, never what it points to), and so is every symbolic link inside a named
    sub-directory (walked without following links), so writing them never reaches
    outside the directory: the files are then written afresh inside it. ``path`` itself
    may be a symbolic link to a directory (the user named it).
    """
    out = Path(path)
    fix = "choose another --output directory"
    try:
        if out.exists() and not out.is_dir():
            raise ConfigError(f"output path {str(out)!r} exists and is not a directory; {fix}")
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".flexjoint-write-test"
        probe.write_bytes(b"")
        probe.unlink()
        for entry in sorted(os.listdir(out)):
            target = out / entry
            for pattern in files:
                subdir = pattern.endswith("/")
                if not fnmatch.fnmatchcase(entry, pattern.rstrip("/")):
                    continue
                if target.is_symlink():
                    target.unlink()
                elif subdir and target.is_dir():
                    for root, dirs, names in os.walk(target):  # does not descend into links
                        for name in [*dirs, *names]:
                            inner = Path(root) / name
                            if inner.is_symlink():
                                inner.unlink()
                break
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ConfigError(f"cannot write to output directory {str(out)!r}: {reason}; {fix}") from None
    return out


def _add_simulate(sub: Any) -> None:
    from .controllers import CONTROLLERS
    from .disturbances import DISTURBANCES
    from .kernel import INTEGRATORS
    from .references import REFERENCES

    p = sub.add_parser("simulate", help="simulate one episode", description="Simulate one episode.")
    p.add_argument("--controller", default="fuzzy-fuzzy", choices=CONTROLLERS)
    p.add_argument("--gains", type=path_arg, default="paper", help="'paper' or a TOML gains file")
    p.add_argument("--plant", type=path_arg, default="paper", metavar="paper|FILE.toml",
                   help="plant parameters: 'paper' or a TOML file of g, m, l, I_l, I_m, k, mu")
    p.add_argument("--reference", default="step", choices=REFERENCES)
    p.add_argument("--disturbance", default="none", choices=DISTURBANCES)
    p.add_argument("--amplitude", type=float, default=None,
                   help="disturbance amplitude, rad/s² (default 10)")
    p.add_argument("--redraw", default="euler", choices=("euler", "control"),
                   help="uniform disturbance: redraw every Euler step or every control step")
    p.add_argument("--seed", type=int, default=0, help="disturbance seed, 0 … 2**63-1")
    p.add_argument("--integrator", default="euler", choices=INTEGRATORS)
    p.add_argument("--dt", type=float, default=0.005, help="Euler step, s")
    p.add_argument("--control-period", type=float, default=0.05, help="control period Tc, s")
    p.add_argument("--duration", type=float, default=10.0, help="episode length, s")
    p.add_argument("--x0", type=float, nargs=4, default=None, metavar=("X1", "X2", "X3", "X4"),
                   help="initial state (rad, rad/s, rad, rad/s)")
    p.add_argument("--output", type=path_arg, default=None, help="directory for CSV, figure and configuration")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run_simulate)


def _run_simulate(args: argparse.Namespace) -> int:
    from .controllers import load_gains
    from .disturbances import Disturbance
    from .plant import load_plant
    from .simulate import SimConfig, simulate

    spec = load_gains(args.gains, args.controller)
    plant = load_plant(args.plant)
    kwargs: dict[str, Any] = {"kind": args.disturbance, "redraw": args.redraw}
    if args.amplitude is not None:
        kwargs["amplitude"] = args.amplitude
    dist = Disturbance(**kwargs)
    cfg = SimConfig(dt=args.dt, control_period=args.control_period, duration=args.duration,
                    integrator=args.integrator)
    traj = simulate(spec, plant=plant, reference=args.reference, disturbance=dist, seed=args.seed,
                    x0=args.x0, config=cfg)
    out = prepare_output_dir(args.output, SIMULATE_FILES) if args.output else None
    m = traj.metrics.to_dict()
    result = {
        "cost": m["cost"],
        "diverged": m["diverged"],
        "overshoot_pct": m["overshoot_pct"],
        "settling_time_s": m["settling_time_s"],
        "final_error": m["final_error"],
        "peak_torque": m["peak_torque"],
        "iae": m["iae"],
        "ise": m["ise"],
        "itae": m["itae"],
        "controller": spec.name,
        "reference": args.reference,
        "disturbance": args.disturbance,
        "seed": args.seed,
    }
    if out is not None:
        from .plots import plot_trajectory

        traj.to_csv(out / "trajectory.csv")
        traj.states_to_csv(out / "states.csv")
        traj.to_json(out / "run.json")
        (out / "gains.toml").write_text(spec.to_toml(), encoding="utf-8")
        plot_trajectory(traj, out / "trajectory", formats=("png", "svg"))
        result["output"] = str(out)
    if args.json:
        print(strict_json(result))
    else:
        print(traj.summary())
        if out is not None:
            print(f"  wrote {out}/trajectory.csv, states.csv, run.json, gains.toml, trajectory.png")
    return 0


def _add_analyze(sub: Any) -> None:
    from .controllers import CONTROLLERS

    p = sub.add_parser("analyze", help="stability analysis",
                       description="Transfer function, paper Jacobian, true sampled-data loop.")
    p.add_argument("--controller", default="pd-pd", choices=CONTROLLERS)
    p.add_argument("--gains", type=path_arg, default="paper", help="'paper' or a TOML gains file")
    p.add_argument("--plant", type=path_arg, default="paper", metavar="paper|FILE.toml",
                   help="plant parameters: 'paper' or a TOML file of g, m, l, I_l, I_m, k, mu")
    p.add_argument("--set-point", type=float, default=1.0, help="link-angle set point, rad")
    p.add_argument("--bounds", type=float, nargs=4, default=(0.0, 0.0, 0.0, 0.0),
                   metavar=("L11", "L12", "L21", "L22"),
                   help="Theorem 1's disturbance Lipschitz bounds (default 0 0 0 0)")
    p.add_argument("--certify", action="store_true",
                   help="certify the FLR gain box with Lyapunov LMIs (needs flexjoint[certify]); "
                        "JSON key 'certificate'")
    p.add_argument("--discretization", default=None, choices=("continuous", "zoh", "euler", "rk4", "all"),
                   help="with --certify: the loop to certify (default all = continuous, zoh, euler)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run_analyze)


def _run_analyze(args: argparse.Namespace) -> int:
    from ._validate import as_real
    from .analysis import analyze, analyze_to_json
    from .controllers import load_gains
    from .plant import load_plant

    if args.discretization is not None and not args.certify:
        raise ConfigError("--discretization selects what --certify certifies; add --certify")
    spec = load_gains(args.gains, args.controller)
    plant = load_plant(args.plant)
    report = analyze(spec, plant=plant, set_point=as_real("--set-point", args.set_point),
                     L=[as_real(f"--bounds {name}", v)
                        for name, v in zip(("L11", "L12", "L21", "L22"), args.bounds, strict=True)])
    cert = None
    if args.certify:
        from .analysis import certify

        cert = certify(spec, plant, report.set_point, args.discretization or "all")
    if args.json:
        out = analyze_to_json(report)
        if cert is not None:
            out["certificate"] = cert.to_json()
        print(strict_json(out))
    else:
        print(report.summary())
        if cert is not None:
            print()
            print(cert.summary())
    return 0


def _add_tune(sub: Any) -> None:
    from .tuning.cli import add_tune_arguments, run_tune

    p = sub.add_parser("tune", help="tune a controller (resumable study)",
                       description="Tune a controller in a persistent, resumable study.")
    add_tune_arguments(p)
    p.set_defaults(func=run_tune)


def _add_reproduce(sub: Any) -> None:
    from .experiments import add_reproduce_arguments, run_reproduce

    p = sub.add_parser("reproduce", help="reproduce every figure and table of the paper",
                       description="Reproduce the paper's figures and tables, and better tuning.")
    add_reproduce_arguments(p)
    p.set_defaults(func=run_reproduce)


def build_parser() -> argparse.ArgumentParser:
    """The ``flexjoint`` argument parser."""
    from . import __version__

    parser = _Parser(prog="flexjoint", description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--version", action="version", version=f"flexjoint {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _add_simulate(sub)
    _add_analyze(sub)
    _add_tune(sub)
    _add_reproduce(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    command = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        return int(args.func(args))
    except FlexjointError as exc:
        message = " ".join(str(exc).split())
        print(f"flexjoint: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Studies commit every finished episode, so a Ctrl-C while a study is being
        # opened or replayed (outside Study.run's own handler) loses nothing either.
        hint = "; rerun the same command to resume" if command in ("tune", "reproduce") else ""
        print(f"flexjoint: interrupted{hint}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # pragma: no cover - e.g. `flexjoint ... | head`
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
