"""Command-line interface (docs/method.md §8).

``flexjoint simulate | analyze | tune | reproduce | sweep | benchmark | arm | app``. ``--json`` prints one strict JSON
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

#: Where each command's ``--help`` sends the reader: the project's docs (in the source tree).
DOCS = {
    "flexjoint": "Method, conventions and command-line contract: docs/method.md; exact simulation "
                 "conventions and their tests: docs/conventions.md.",
    "simulate": "Model, time grid, integrators, disturbances and cost: docs/method.md §1–§3 and "
                "docs/conventions.md; JSON keys: docs/method.md §8.",
    "analyze": "The analyses and their derivation: docs/method.md §6 and docs/stability.md; JSON keys: "
               "docs/method.md §8.",
    "tune": "The paper's tuning protocol: docs/method.md §5; tuners, studies, seeds: docs/tuning.md; "
            "tuning an n-link arm (--plant two-link): docs/arm.md.",
    "app": "The bench, its controls and what each view shows: docs/app.md; simulation conventions: "
           "docs/method.md §2.",
    "reproduce": "What the run computes and writes (figures, tables, the paper's printed numbers side by "
                 "side, sensitivity to conventions, the integrator artefact): docs/method.md §7.",
}

#: Files ``flexjoint simulate --output DIR`` writes (as one set: ``manifest.json``, written
#: last, lists them; see :mod:`flexjoint._output`).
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


#: ``--gains`` help of ``simulate`` and ``analyze``.
GAINS_HELP = ("gains: 'paper' (the paper's tuned values; for a classical baseline its documented "
              "defaults, as 'default') or a TOML gains file")


def _add_simulate(sub: Any) -> None:
    from ._cliargs import (
        DefaultsHelpFormatter,
        add_disturbance_arguments,
        add_flr_type_arguments,
        add_reference_arguments,
        add_scenario_arguments,
    )
    from .families import controller_names
    from .kernel import INTEGRATORS

    p = sub.add_parser("simulate", help="simulate one episode", description="Simulate one episode.",
                       formatter_class=DefaultsHelpFormatter, epilog=DOCS["simulate"])
    p.add_argument("--controller", default="fuzzy-fuzzy", choices=controller_names(), help="controller")
    p.add_argument("--gains", type=path_arg, default="paper", metavar="paper|default|FILE.toml",
                   help=GAINS_HELP)
    p.add_argument("--plant", type=path_arg, default="paper", metavar="paper|two-link|FILE.toml",
                   help="plant parameters: 'paper' or a TOML file of g, m, l, I_l, I_m, k, mu; or an n-link "
                        "arm: 'two-link' or a TOML file with an [arm] table (docs/arm.md)")
    add_reference_arguments(p, switch_follows_duration=True)
    p.add_argument("--targets", type=float, nargs="+", default=None, metavar="Q",
                   help="arm: reference amplitude (step height, sine/square amplitude, quintic target) of each "
                        "joint, rad (default: 1.0 for joint 1, 0.5 for the others)")
    add_disturbance_arguments(p)
    p.add_argument("--seed", type=int, default=0,
                   help="episode seed, 0 … 2**63-1: the disturbance, the sensor noise and a --randomize plant "
                        "draw from it (each its own stream)")
    p.add_argument("--integrator", default="euler", choices=INTEGRATORS,
                   help="euler (the paper's forward Euler), rk4, or exact (exact zero-order hold)")
    p.add_argument("--dt", type=float, default=0.005, help="Euler (integration) step, s")
    p.add_argument("--control-period", type=float, default=0.05, help="control period Tc, s")
    p.add_argument("--duration", type=float, default=10.0, help="episode length, s")
    p.add_argument("--x0", type=float, nargs="+", default=None, metavar="X",
                   help="initial state: X1 X2 X3 X4 (rad, rad/s, rad, rad/s); for an n-link arm 4 n values "
                        "q, qdot, theta, thetadot of each joint (default: zero)")
    p.add_argument("--output", type=path_arg, default=None, metavar="DIR",
                   help="write trajectory.csv, states.csv, run.json, gains.toml and the figure as "
                        "trajectory.png and trajectory.svg into DIR, then manifest.json (written last: "
                        "the set is complete when it is there) (default: write no files)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_flr_type_arguments(p, command="simulate")
    add_scenario_arguments(p, what=" With --randomize the episode's plant is drawn from --seed.")
    p.set_defaults(func=_run_simulate)


def _run_simulate(args: argparse.Namespace) -> int:
    from ._cliargs import (
        apply_flr_type,
        disturbance_from_args,
        flr_type_from_args,
        reference_from_args,
        scenario_from_args,
    )
    from ._output import MANIFEST, OutputSet
    from .arm.cli import is_arm_plant, run_arm_simulate, x0_from_args
    from .controllers import ControllerSpec, load_gains
    from .plant import load_plant
    from .simulate import SimConfig, simulate_batch

    flr_kind, fou = flr_type_from_args(args)
    if is_arm_plant(args.plant):  # an n-link arm (flexjoint.arm.cli)
        if flr_kind is not None:
            raise ConfigError("--flr-type applies to the single link's regulators; drop it for an arm plant")
        return run_arm_simulate(args)
    if args.targets is not None:
        raise ConfigError("--targets sets the joints of an arm; give --plant two-link or an [arm] file, "
                          "or use --ref-amplitude for the single link")
    args.x0 = x0_from_args(args.x0, 4, "X1 X2 X3 X4")
    spec = apply_flr_type(load_gains(args.gains, args.controller), flr_kind, fou)
    plant = load_plant(args.plant)
    cfg = SimConfig(dt=args.dt, control_period=args.control_period, duration=args.duration,
                    integrator=args.integrator)
    scenario = scenario_from_args(args, cfg)
    dist = disturbance_from_args(args, scenario)
    ref = reference_from_args(args, duration=cfg.duration)
    # simulate() is exactly this call without a scenario
    traj = simulate_batch(spec, plant=plant, x0=args.x0, seeds=args.seed, reference=ref, disturbance=dist,
                          config=cfg, record=True, parallel=False, scenario=scenario).trajectory(0)
    # Prepared only now: a rejected run leaves no folder behind.
    footprints = spec.footprints() if isinstance(spec, ControllerSpec) else {}
    files = SIMULATE_FILES + tuple(f"footprint_{f}.{fmt}" for f in footprints for fmt in ("png", "svg"))
    out = OutputSet(args.output, files, info={"command": "simulate"}).prepare() if args.output else None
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
        **({"flr_type": spec.flr_type, "footprint": {f: fp.to_dict() for f, fp in spec.footprints().items()}}
           if isinstance(spec, ControllerSpec) else {}),
        "reference": args.reference,
        "disturbance": dist.kind,
        "seed": args.seed,
        "scenario": scenario.to_dict(),
    }
    if out is not None:
        from .plots import plot_membership_it2, trajectory_figure, write_figure

        with out:  # temporary names, then renamed into place with manifest.json last
            traj.to_csv(out.path("trajectory.csv"))
            traj.states_to_csv(out.path("states.csv"))
            run = {**traj.to_dict(), "scenario": scenario.to_dict()}
            out.path("run.json").write_text(json.dumps(run, indent=2, allow_nan=False) + "\n", encoding="utf-8")
            out.path("gains.toml").write_text(spec.to_toml(), encoding="utf-8")
            fig = trajectory_figure(traj)
            write_figure(fig, out.path("trajectory.png"), "png")
            write_figure(fig, out.path("trajectory.svg"), "svg")
            for f, fp in footprints.items():  # the footprint of uncertainty of each IT2 regulator
                for fmt in ("png", "svg"):
                    plot_membership_it2(out.path(f"footprint_{f}.{fmt}"), blur=(fp.blur_e, fp.blur_de),
                                        height=(fp.height_e, fp.height_de), e_domain=cfg.e_domain,
                                        de_domain=cfg.de_domain, formats=(fmt,))
        result["output"] = str(out.directory)
    if args.json:
        print(strict_json(result))
    else:
        print(traj.summary())
        if out is not None:
            print(f"  wrote {out.directory}/{', '.join(files)}, {MANIFEST}")
    return 0


def _add_analyze(sub: Any) -> None:
    from ._cliargs import DefaultsHelpFormatter
    from .families import controller_names

    p = sub.add_parser("analyze", help="stability analysis",
                       description="Transfer function, paper Jacobian, true sampled-data loop, margins.",
                       formatter_class=DefaultsHelpFormatter, epilog=DOCS["analyze"])
    p.add_argument("--controller", default="pd-pd", choices=controller_names(), help="controller")
    p.add_argument("--gains", type=path_arg, default="paper", metavar="paper|default|FILE.toml",
                   help=GAINS_HELP)
    p.add_argument("--plant", type=path_arg, default="paper", metavar="paper|two-link|FILE.toml",
                   help="plant parameters: 'paper' or a TOML file of g, m, l, I_l, I_m, k, mu; or an n-link "
                        "arm: 'two-link' or a TOML file with an [arm] table (docs/arm.md)")
    p.add_argument("--set-point", type=float, default=None, help="link-angle set point, rad (default: 1.0)")
    p.add_argument("--targets", type=float, nargs="+", default=None, metavar="Q",
                   help="arm: joint-space set point, one angle per joint, rad (default: 1.0 for joint 1, "
                        "0.5 for the others)")
    p.add_argument("--bounds", type=float, nargs=4, default=(0.0, 0.0, 0.0, 0.0),
                   metavar=("L11", "L12", "L21", "L22"),
                   help="Theorem 1's disturbance Lipschitz bounds")
    p.add_argument("--certify", action="store_true",
                   help="certify the FLR gain box with Lyapunov LMIs (needs flexjoint[certify]); "
                        "JSON key 'certificate'")
    p.add_argument("--discretization", default=None, choices=("continuous", "zoh", "euler", "rk4", "all"),
                   help="with --certify: the loop to certify (default: all = continuous, zoh, euler)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run_analyze)


def _run_analyze(args: argparse.Namespace) -> int:
    from ._validate import as_real
    from .analysis import analyze, analyze_to_json
    from .arm.cli import is_arm_plant, run_arm_analyze
    from .controllers import load_gains
    from .plant import load_plant

    if args.discretization is not None and not args.certify:
        raise ConfigError("--discretization selects what --certify certifies; add --certify")
    if is_arm_plant(args.plant):  # an n-link arm (flexjoint.arm.cli)
        return run_arm_analyze(args)
    if args.targets is not None:
        raise ConfigError("--targets is an arm's set point; give --plant two-link or an [arm] file, "
                          "or use --set-point for the single link")
    spec = load_gains(args.gains, args.controller)
    plant = load_plant(args.plant)
    set_point = 1.0 if args.set_point is None else args.set_point
    report = analyze(spec, plant=plant, set_point=as_real("--set-point", set_point),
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
    from ._cliargs import DefaultsHelpFormatter
    from .tuning.cli import add_tune_arguments, run_tune

    p = sub.add_parser("tune", help="tune a controller (resumable study)",
                       description="Tune a controller in a persistent, resumable study: the single link, or "
                                   "every joint of an n-link arm with --plant two-link or an [arm] file.",
                       formatter_class=DefaultsHelpFormatter, epilog=DOCS["tune"])
    add_tune_arguments(p)
    p.set_defaults(func=run_tune)


def _add_reproduce(sub: Any) -> None:
    from ._cliargs import DefaultsHelpFormatter
    from .experiments import add_reproduce_arguments, run_reproduce

    p = sub.add_parser("reproduce", help="reproduce every figure and table of the paper",
                       description="Reproduce the paper's figures and tables, compare them with the numbers "
                                   "the paper prints, and show what better tuning achieves.",
                       epilog=DOCS["reproduce"], formatter_class=DefaultsHelpFormatter)
    add_reproduce_arguments(p)
    p.set_defaults(func=run_reproduce)


def _add_sweep(sub: Any) -> None:
    from ._cliargs import DefaultsHelpFormatter
    from .sweep import add_sweep_arguments, run_sweep_command

    p = sub.add_parser("sweep", help="grid, random and Monte Carlo sweeps (in-process or on Dask)",
                       description="Sweep gains, plant parameters and real-machine settings over many episodes, "
                                   "one row per episode (docs/distributed.md). Rerun the same command to resume "
                                   "an interrupted sweep.",
                       formatter_class=DefaultsHelpFormatter)
    add_sweep_arguments(p)
    p.set_defaults(func=run_sweep_command)


def _add_benchmark(sub: Any) -> None:
    from ._cliargs import DefaultsHelpFormatter
    from .benchmark import add_benchmark_arguments, run_benchmark_cli

    p = sub.add_parser("benchmark", help="every controller × every real-machine scenario (resumable)",
                       description="Tune every controller with the same tuner and budget, evaluate it on every "
                                   "real-machine scenario on common random numbers, and write a report "
                                   "(docs/benchmark.md).",
                       formatter_class=DefaultsHelpFormatter)
    add_benchmark_arguments(p)
    p.set_defaults(func=run_benchmark_cli)


def _add_arm(sub: Any) -> None:
    from ._cliargs import DefaultsHelpFormatter
    from .arm.report import add_arm_report_arguments, run_arm_report

    p = sub.add_parser("arm", help="the two-link arm report: step, tuning, trajectory tracking",
                       description="The two-link flexible-joint arm: default-gain step, safe-bo tuning of the "
                                   "8-D pd-pd and 16-D FLR spaces against a DE reference, trajectory tracking, "
                                   "stability (docs/arm.md).",
                       formatter_class=DefaultsHelpFormatter)
    add_arm_report_arguments(p)
    p.set_defaults(func=run_arm_report)


def _add_app(sub: Any) -> None:
    from ._cliargs import DefaultsHelpFormatter
    from .app.server import add_app_arguments, run_app

    p = sub.add_parser("app", help="interactive design bench in the browser (pip install 'flexjoint[app]')",
                       description="Serve the interactive design bench: gains on sliders, the response, cost and "
                                   "stability verdict redrawn on every change, a background tuner and gains "
                                   "export. Stops on Ctrl-C or SIGTERM.",
                       formatter_class=DefaultsHelpFormatter, epilog=DOCS["app"])
    add_app_arguments(p)
    p.set_defaults(func=run_app)


def build_parser() -> argparse.ArgumentParser:
    """The ``flexjoint`` argument parser."""
    from . import __version__

    parser = _Parser(prog="flexjoint", description="Fuzzy cascaded PD control of under-actuated flexible-joint "
                     "manipulators: simulate, analyze, tune, reproduce the paper.", epilog=DOCS["flexjoint"])
    parser.add_argument("--version", action="version", version=f"flexjoint {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _add_simulate(sub)
    _add_analyze(sub)
    _add_tune(sub)
    _add_reproduce(sub)
    _add_sweep(sub)
    _add_benchmark(sub)
    _add_arm(sub)
    _add_app(sub)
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
        hint = "; rerun the same command to resume" if command in ("tune", "reproduce", "sweep", "benchmark") else ""
        print(f"flexjoint: interrupted{hint}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # pragma: no cover - e.g. `flexjoint ... | head`
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
