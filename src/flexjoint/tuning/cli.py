"""``flexjoint tune`` (docs/method.md §8): arguments and runner.

The main CLI (:mod:`flexjoint.cli`) calls :func:`add_tune_arguments` and
:func:`run_tune`; ``python -m flexjoint.tuning.cli ARGS`` runs the same command
stand-alone. ``--json`` prints one strict JSON object on standard output with
``best_cost`` (the best single episode), ``best_params`` (the recommendation: the best
estimated mean), ``best_cost_estimate`` and ``best_cost_stderr`` (its estimated mean cost
and standard error), ``episodes, unstable_episodes, wall_time_s`` (and more keys).
``--export`` CSV has no timing columns (the same bytes for the same command) unless
``--export-timing`` is given. Bad input raises :class:`~flexjoint.errors.FlexjointError`
(exit status 2 in the main CLI), including ``--export`` / ``--gains-out`` paths that are the
study file (or its companions), an input file or each other, refused before anything runs.
Ctrl-C saves everything, prints ``interrupted; rerun the same command to resume``
on standard error and returns 130. ``--plant two-link`` (or a file with an ``[arm]`` table)
tunes an n-link arm's per-joint gains in the same resumable study (docs/arm.md, "Tuning
from the command line"); ``--gains-out`` then writes an arm gains file.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from collections.abc import Sequence
from typing import Any, NoReturn

from .._validate import path_arg
from ..errors import ConfigError, FlexjointError

__all__ = ["add_tune_arguments", "main", "run_tune"]


def add_tune_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``tune`` options to ``parser``."""
    from .._cliargs import add_disturbance_arguments, add_reference_arguments, add_scenario_arguments
    from ..families import controller_names
    from ..kernel import INTEGRATORS
    from .objective import NOISE_MODES, STATISTICS
    from .tuners import DEFAULT_TUNER, available_tuners

    p = parser
    p.add_argument("--controller", required=True, choices=controller_names(), help="controller to tune")
    p.add_argument("--study", type=path_arg, required=True, metavar="PATH",
                   help="SQLite study file; an existing study there is resumed")
    p.add_argument("--budget", type=int, default=150, help="episodes in total")
    p.add_argument("--seed", type=int, default=0, help="study seed, 0 … 2**63-1")
    p.add_argument("--tuner", default=DEFAULT_TUNER, metavar="NAME",
                   help=f"one of {', '.join(available_tuners())}")
    p.add_argument("--tuner-option", action="append", default=[], metavar="KEY=VALUE",
                   help="tuner option (VALUE read as JSON, else as text); repeatable")
    add_disturbance_arguments(p, what=" during tuning")
    add_reference_arguments(p, switch_follows_duration=False)
    p.add_argument("--integrator", default="euler", choices=INTEGRATORS,
                   help="integrator of the episodes (the paper's: euler); with 'exact' a safe "
                        "tuner certifies on the exact zero-order-hold map")
    p.add_argument("--plant", type=path_arg, default="paper", metavar="paper|two-link|FILE.toml",
                   help="plant parameters: 'paper' or a TOML file of g, m, l, I_l, I_m, k, mu; or an n-link "
                        "arm: 'two-link' or a TOML file with an [arm] table, tuned over every joint's gains "
                        "(per-joint names kp1_j1 ...; pd-pd on two links is 8-D; docs/arm.md)")
    p.add_argument("--targets", type=float, nargs="+", default=None, metavar="Q",
                   help="arm: step height (or sine/square amplitude) of each joint, rad, and the set point "
                        "of the stability check (default: 1.0 for joint 1, 0.5 for the others)")
    p.add_argument("--repeats", type=int, default=1, metavar="R",
                   help="episodes averaged per parameter set")
    p.add_argument("--noise", default=None, choices=NOISE_MODES,
                   help="fresh episode seeds per parameter set, or common random numbers (every parameter set "
                        "sees the same R seeds, hence the same disturbances, sensor noise and --randomize "
                        "plants) (default: common with --randomize or --sensor-noise, else fresh)")
    p.add_argument("--statistic", default="mean", choices=STATISTICS,
                   help="how the R repeats of a parameter set are scored: their mean, or their conditional "
                        "value at risk at --cvar-level (the mean of the worst 1 - level of them)")
    p.add_argument("--cvar-level", type=float, default=None, metavar="LEVEL",
                   help="level of --statistic cvar, in [0, 1) (default: 0.95)")
    p.add_argument("--penalty", type=float, default=None,
                   help="cost told for a diverged episode, rad (default: 50 × control steps, 1e4)")
    p.add_argument("--space", type=path_arg, default=None, metavar="FILE.toml",
                   help="search-space file: [bounds] name = [lo, hi], [fixed] name = value "
                        "(default: the controller's box of docs/tuning.md)")
    p.add_argument("--fix-gains", type=path_arg, default=None, metavar="paper|FILE.toml",
                   help="fix kp1, kd1, kp2, kd2 from a gains file (stage 2 of the paper); for an arm every "
                        "joint's, from an arm gains file ('paper': the arm preset's default gains), so "
                        "fuzzy-fuzzy on two links tunes its 16 FLR bounds (default: none fixed)")
    p.add_argument("--export", type=path_arg, default=None, metavar="CSV",
                   help="write every episode to a CSV file (the same bytes for the same command) "
                        "(default: no file)")
    p.add_argument("--export-timing", action="store_true",
                   help="add the measured columns wall_time_s, sim_time_s, tuner_time_s to --export "
                        "(these differ from run to run)")
    p.add_argument("--gains-out", type=path_arg, default=None, metavar="FILE.toml",
                   help="write the recommended gains (best estimated mean) in the --gains TOML format "
                        "(default: no file)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    from .._cliargs import add_flr_type_arguments

    add_flr_type_arguments(p, command="tune")
    add_scenario_arguments(p, what=(
        " In tune every episode runs this machine; with --randomize each of the --repeats R episodes of a "
        "parameter set draws its own plant (robust tuning: --randomize 20 --repeats 8)."))


def _tuner_options(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--tuner-option needs KEY=VALUE, got {item!r}")
        try:
            value: Any = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out[key.strip()] = value
    return out


def _same_file(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` name one file (symbolic links resolved; hard links too)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


#: The study file and the companions SQLite and the lock keep next to it.
_STUDY_FILES = (("", "the study file"), ("-wal", "the study's -wal file"),
                ("-shm", "the study's -shm file"), (".lock", "the study's lock file"))


def _check_output_paths(args: argparse.Namespace) -> None:
    """Refuse ``--export`` / ``--gains-out`` paths that would overwrite an input or each other.

    Called before anything is read, run or written. An output may not be the study file
    (or its ``-wal``, ``-shm``, ``.lock`` companions, also those of the file behind a
    symbolic link), the ``--space``, ``--fix-gains`` or ``--plant`` file, or the other
    output. Paths are compared after resolving symbolic links, and by inode when both exist.
    """
    from ..arm.params import ARM_PRESETS

    outputs = [(f"--{n.replace('_', '-')}", getattr(args, n)) for n in ("export", "gains_out")
               if getattr(args, n, None) is not None]
    study = str(args.study)
    study_names = [(study + sfx, what) for sfx, what in _STUDY_FILES]
    study_names += [(os.path.realpath(study) + sfx, what) for sfx, what in _STUDY_FILES]
    inputs = [(flag, getattr(args, attr, None)) for flag, attr in
              (("--space", "space"), ("--fix-gains", "fix_gains"), ("--plant", "plant"))]
    presets = ("paper", *ARM_PRESETS)  # names, not files
    inputs = [(f, v) for f, v in inputs if v is not None and not (f != "--space" and v in presets)]
    for flag, target in outputs:
        for name, what in study_names:
            if _same_file(target, name):
                raise ConfigError(f"{flag} {target!r} is {what}; give another path")
        for iflag, source in inputs:
            if _same_file(target, str(source)):
                raise ConfigError(f"{flag} {target!r} is the {iflag} input file; give another path")
    if len(outputs) == 2 and _same_file(outputs[0][1], outputs[1][1]):
        raise ConfigError(f"--export and --gains-out are the same file {outputs[1][1]!r}; give two different paths")


def _base_space(args: argparse.Namespace, controller: str) -> Any:
    """The default space, with the interval type-2 footprint for ``--flr-type it2`` (docs/type2.md)."""
    from .._cliargs import flr_type_from_args
    from ..controllers import USES_FLR
    from .space import default_space, with_footprint

    kind, fou = flr_type_from_args(args)
    space = default_space(controller)
    if kind != "it2":
        return space
    if not any(USES_FLR.get(controller, (False, False))):
        raise ConfigError(f"--flr-type it2 needs a fuzzy controller (fuzzy-fuzzy, fuzzy-pd, pd-fuzzy), "
                          f"not {controller!r}")
    names = fou["type_reduction"] or ("km",)
    if len(names) > 1:
        raise ConfigError("--type-reduction takes one of km, nt here")
    return with_footprint(space, names[0], blur=fou["blur"], height=fou["height"])


def run_tune(args: argparse.Namespace) -> int:
    """Run ``flexjoint tune``; return the exit status (0, or 130 when interrupted)."""
    from .._cliargs import disturbance_from_args, flr_type_from_args, reference_from_args, scenario_from_args
    from .._output import OutputFiles
    from ..arm.cli import arm_tune_inputs, is_arm_plant
    from ..controllers import load_gains
    from ..plant import load_plant
    from ..simulate import SimConfig
    from .space import STAGE1_GAINS, SearchSpace, controller_parameters, space_from_toml
    from .study import Study, StudyVersionWarning

    if args.export_timing and args.export is None:
        raise ConfigError("--export-timing adds columns to the --export file; give --export CSV too")
    _check_output_paths(args)
    controller = args.controller
    plant: Any
    ref: Any
    if is_arm_plant(args.plant):  # an n-link arm: per-joint gains (flexjoint.arm.cli)
        if flr_type_from_args(args)[0] == "it2":
            raise ConfigError("--flr-type it2 applies to the single link; an arm's fuzzy regulators are type-1")
        space, plant, ref, scenario = arm_tune_inputs(args)
    else:
        if args.targets is not None:
            raise ConfigError("--targets sets the joints of an arm; give --plant two-link or an [arm] file, "
                              "or use --ref-amplitude for the single link")
        space = _base_space(args, controller)
        if args.space:
            space = (space_from_toml(args.space, space) if space.is_it2
                     else SearchSpace.from_toml(args.space, controller))
        if args.fix_gains is not None:
            if not set(STAGE1_GAINS) <= set(controller_parameters(controller)):
                raise ConfigError(f"--fix-gains fixes kp1, kd1, kp2, kd2; {controller} has none of them")
            spec = load_gains(args.fix_gains, "pd-pd")
            space = space.fix({n: v for n, v in spec.flat().items() if n in STAGE1_GAINS})
        plant = load_plant(args.plant)
        scenario = scenario_from_args(args, SimConfig())
        ref = reference_from_args(args)
    dist = disturbance_from_args(args, scenario)
    if args.statistic != "cvar" and args.cvar_level is not None:
        raise ConfigError("--cvar-level sets the level of --statistic cvar; add --statistic cvar or drop it")
    cvar_level = 0.95 if args.cvar_level is None else args.cvar_level
    noise = args.noise
    if noise is None:
        noise = "common" if (scenario.randomize is not None or any(scenario.sensor_noise)) else "fresh"
    for name in ("export", "gains_out"):  # before the work: a missing or read-only folder
        target = getattr(args, name)
        if target is not None:
            OutputFiles.check(target, f"--{name.replace('_', '-')}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StudyVersionWarning)
        study = Study(
            args.study, space, tuner=args.tuner, seed=args.seed, budget=args.budget,
            disturbance=dist, reference=ref, plant=plant, repeats=args.repeats, noise=noise,
            penalty=args.penalty, tuner_options=_tuner_options(args.tuner_option), scenario=scenario,
            statistic=args.statistic, cvar_level=cvar_level,
            config=SimConfig(integrator=args.integrator),
        )
    for w in caught:
        if issubclass(w.category, StudyVersionWarning):
            print(f"flexjoint: warning: {' '.join(str(w.message).split())}", file=sys.stderr)
        else:  # pragma: no cover - other warnings keep their usual route
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    with study:
        result = study.run(progress=not args.no_progress)
    saved = (f"the study {args.study!r} is saved, so rerunning with another path only writes the outputs "
             "(no episode is run again)")
    write_gains = bool(args.gains_out) and result.best_spec is not None
    with OutputFiles(note=saved) as files:  # all outputs or none; each replaced, never written through
        if args.export:
            result.to_csv(files.path(args.export, "--export"), timing=args.export_timing)
        if write_gains:
            files.path(args.gains_out, "--gains-out").write_text(result.to_toml(), encoding="utf-8")
    if args.gains_out and not write_gains:
        ran = f"all {result.episodes} episodes diverged" if result.episodes else "no episode has run"
        print(f"flexjoint: warning: --gains-out {args.gains_out!r} not written: no episode finished "
              f"without diverging ({ran}), so there are no best gains", file=sys.stderr)
    if args.json:
        out = result.to_dict()
        if result.best_spec is not None:
            out["gains"] = result.best_spec.to_mapping()
        print(json.dumps(out, allow_nan=False))
    else:
        print(result.summary())
        if args.export:
            print(f"  wrote {args.export}")
    if result.interrupted:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    return 0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise ConfigError(f"{message} (see '{self.prog} --help')")


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone ``tune`` command (``python -m flexjoint.tuning.cli``)."""
    try:
        from .._cliargs import DefaultsHelpFormatter
        from ..cli import DOCS

        parser = _Parser(prog="flexjoint tune", description="Tune a controller in a resumable study.",
                         formatter_class=DefaultsHelpFormatter, epilog=DOCS["tune"])
        add_tune_arguments(parser)
        return run_tune(parser.parse_args(argv))
    except FlexjointError as exc:
        print(f"flexjoint: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
