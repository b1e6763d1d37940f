"""The arm's side of the command line (internal): ``simulate``/``analyze --plant two-link|ARM.toml``.

``flexjoint simulate`` and ``flexjoint analyze`` hand a run here when ``--plant`` names an
arm preset (:data:`~flexjoint.arm.params.ARM_PRESETS`) or a TOML file with an ``[arm]``
table (any ``n``). The options are those of the single link, read per joint:

* ``--gains``: ``paper`` (the default) means the preset's documented default gains
  (``docs/arm.md``, "Default gains"); an arm file needs an arm gains file (arrays of one
  value per joint) or ``--gains two-link`` for a two-link arm;
* ``--targets Q1 … Qn``: per-joint amplitude of the reference (step height, sine or
  square amplitude, quintic target) and the set point of ``analyze``; default 1.0 rad for
  joint 1 and 0.5 rad for the others, so the default two-link run steps to (1.0, 0.5) rad;
  ``--ref-amplitude A`` gives every joint ``A``; the other ``--ref-*`` options act on every
  joint;
* ``--x0``: ``4 n`` numbers ``q (n), q̇ (n), θ (n), θ̇ (n)``.

``simulate --json`` prints ``cost`` (the sum over joints), ``cost_per_joint``,
``diverged``, ``peak_torque`` (the maximum over joints) and ``peak_torque_per_joint``, and
every other metric of the single link both for the whole arm (sums for ``iae``, ``ise``,
``itae``; maxima for the others) and per joint (``<metric>_per_joint``).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from .._validate import as_real, read_toml_file
from ..errors import ConfigError, FlexjointError, ParameterError
from .control import ArmGains, load_arm_gains
from .params import ARM_PRESETS, ArmParams, load_arm

__all__ = [
    "METRIC_KEYS",
    "arm_gains_from_args",
    "arm_references_from_args",
    "arm_scenario_from_args",
    "arm_tune_inputs",
    "is_arm_plant",
    "run_arm_analyze",
    "run_arm_simulate",
    "x0_from_args",
]

#: Metrics reported for the whole arm and per joint (``<key>_per_joint``) by ``simulate --json``.
METRIC_KEYS: tuple[str, ...] = (
    "cost", "overshoot_pct", "settling_time_s", "final_error", "peak_torque", "iae", "ise", "itae",
)


def is_arm_plant(source: Any) -> bool:
    """Whether ``--plant`` names an arm: a preset name or a TOML file with an ``[arm]`` table.

    A file that cannot be read is not an arm here (the single-link loader reports the error).
    """
    if source is None:
        return False
    if str(source) in ARM_PRESETS:
        return True
    if str(source) == "paper":
        return False
    try:
        data = read_toml_file(Path(source), "plant file")
    except FlexjointError:
        return False
    return "arm" in data


def arm_gains_from_args(gains: Any, controller: str, plant: Any, n: int) -> ArmGains:
    """The arm gains ``--gains`` names for ``controller`` on an ``n``-joint arm from ``--plant``."""
    source = str(gains)
    if source == "paper":
        if str(plant) in ARM_PRESETS:
            return ArmGains.preset(controller, str(plant))
        raise ConfigError(
            f"the arm of {str(plant)!r} has no default gains; give --gains FILE.toml (arrays kp1, kd1, kp2, kd2 "
            f"with one value per joint, and [flr1]/[flr2] tables for the fuzzy variants)"
            + (" or --gains two-link (the two-link preset's)" if n == 2 else "")
        )
    out = load_arm_gains(source, controller)
    if out.n != n:
        raise ParameterError(f"the gains of {source!r} are for {out.n} joints, the arm of {str(plant)!r} has {n}")
    return out


def _targets(args: argparse.Namespace, n: int) -> tuple[float, ...] | None:
    values = getattr(args, "targets", None)
    if values is None:
        return None
    if len(values) != n:
        raise ConfigError(f"--targets takes one value per joint: the arm has {n} joints, got {len(values)}")
    return tuple(as_real("--targets", v) for v in values)


def arm_references_from_args(args: argparse.Namespace, n: int, duration: float) -> tuple[Any, ...]:
    """Per-joint references from ``--reference``, ``--ref-*`` and ``--targets`` (see the module docstring)."""
    from .._cliargs import reference_from_args
    from .simulate import arm_default_targets

    base = reference_from_args(args, duration=duration)
    targets = _targets(args, n)
    if targets is not None and args.ref_amplitude is not None:
        raise ConfigError("give either --targets (one amplitude per joint) or --ref-amplitude (every joint), not both")
    if args.ref_amplitude is not None:
        return (base,) * n
    amps = targets if targets is not None else arm_default_targets(n)
    return tuple(dataclasses.replace(base, amplitude=a) for a in amps)


def x0_from_args(values: Any, size: int, what: str) -> Any:
    """``--x0`` as ``size`` floats (None when not given)."""
    if values is None:
        return None
    if len(values) != size:
        raise ConfigError(f"argument --x0: expected {size} arguments ({what})")
    return [float(v) for v in values]


def _per_joint(traj: Any) -> dict[str, Any]:
    whole = traj.metrics.to_dict()
    joints = [m.to_dict() for m in traj.joint_metrics]
    out: dict[str, Any] = {}
    for key in METRIC_KEYS:
        out[key] = whole[key]
        out[f"{key}_per_joint"] = [j[key] for j in joints]
        if key == "cost":
            out["diverged"] = whole["diverged"]
    return out


def arm_scenario_from_args(args: argparse.Namespace, config: Any, n: int) -> Any:
    """The real-machine scenario of an arm run (``--model-plant`` an arm of ``n`` links)."""
    from .._cliargs import scenario_from_args

    def load_model(source: Any) -> ArmParams:
        if str(source) == "paper":
            raise ConfigError("'paper' is the single link's plant; the model of an arm is 'two-link' or a file "
                              "with an [arm] table")
        return load_arm(source)

    scenario = scenario_from_args(args, config, model_loader=load_model)
    model = scenario.model_plant
    if model is not None and model.n != n:
        raise ParameterError(f"--model-plant {str(args.model_plant)!r} has {model.n} links, the arm of "
                             f"{str(args.plant)!r} has {n}")
    return scenario


def arm_tune_inputs(args: argparse.Namespace) -> tuple[Any, ArmParams, tuple[Any, ...], Any]:
    """``(search space, arm, per-joint references, scenario)`` of ``flexjoint tune --plant ARM``.

    The space is :func:`~flexjoint.arm.tuning.arm_default_space` (or ``--space FILE.toml`` with
    per-joint names, the other gains in their default box); ``--fix-gains`` fixes every joint's
    ``kp1, kd1, kp2, kd2`` from an arm gains file (``paper``: the preset's default gains), the
    FLR bounds of a fuzzy controller stay free (16-D for fuzzy-fuzzy on two links).
    """
    from ..simulate import SimConfig
    from ..tuning.space import STAGE1_GAINS
    from .tuning import ArmSearchSpace, arm_default_space, arm_parameters

    arm = load_arm(args.plant)
    n = arm.n
    controller = args.controller
    arm_parameters(controller, n)  # an arm controller, else one clear line
    space = (ArmSearchSpace.from_toml(args.space, controller, n) if args.space
             else arm_default_space(controller, n))
    if args.fix_gains is not None:
        fixed = arm_gains_from_args(args.fix_gains, "pd-pd", args.plant, n).flat()
        stage1 = {k: v for k, v in fixed.items() if k.rsplit("_j", 1)[0] in STAGE1_GAINS}
        space = space.fix(stage1)
    cfg = SimConfig(integrator=args.integrator)
    return space, arm, arm_references_from_args(args, n, cfg.duration), arm_scenario_from_args(args, cfg, n)


def run_arm_simulate(args: argparse.Namespace) -> int:
    """``flexjoint simulate`` for an arm (``--plant`` an arm preset or ``[arm]`` file)."""
    from .._cliargs import disturbance_from_args
    from .._output import MANIFEST, OutputSet
    from ..cli import SIMULATE_FILES, strict_json
    from ..simulate import SimConfig
    from .simulate import simulate_arm

    arm = load_arm(args.plant)
    n = arm.n
    gains = arm_gains_from_args(args.gains, args.controller, args.plant, n)
    cfg = SimConfig(dt=args.dt, control_period=args.control_period, duration=args.duration,
                    integrator=args.integrator)
    scenario = arm_scenario_from_args(args, cfg, n)
    dist = disturbance_from_args(args, scenario)
    refs = arm_references_from_args(args, n, cfg.duration)
    x0 = x0_from_args(args.x0, 4 * n, f"q, qdot, theta, thetadot of each of the {n} joints")
    traj = simulate_arm(gains, plant=arm, reference=refs, disturbance=dist, seed=args.seed, x0=x0, config=cfg,
                        scenario=scenario)
    out = OutputSet(args.output, SIMULATE_FILES, info={"command": "simulate"}).prepare() if args.output else None
    result: dict[str, Any] = _per_joint(traj)
    result.update({
        "controller": gains.name, "plant": str(args.plant), "n_joints": n, "reference": args.reference,
        "targets": [r.amplitude for r in refs], "disturbance": dist.kind, "seed": args.seed,
        "scenario": scenario.to_dict(),
    })
    if out is not None:
        from ..plots import write_figure

        with out:
            traj.to_csv(out.path("trajectory.csv"))
            traj.states_to_csv(out.path("states.csv"))
            traj.to_json(out.path("run.json"))
            out.path("gains.toml").write_text(gains.to_toml(), encoding="utf-8")
            fig = traj.plot()
            write_figure(fig, out.path("trajectory.png"), "png")
            write_figure(fig, out.path("trajectory.svg"), "svg")
        result["output"] = str(out.directory)
    if args.json:
        print(strict_json(result))
    else:
        print(traj.summary())
        if out is not None:
            print(f"  wrote {out.directory}/{', '.join(SIMULATE_FILES)}, {MANIFEST}")
    return 0


def run_arm_analyze(args: argparse.Namespace) -> int:
    """``flexjoint analyze`` for an arm: linearization, sampled-data spectral radii, fast check."""
    import numpy as np

    from ..analysis.linear import DISCRETIZATIONS
    from ..cli import strict_json
    from ..simulate import SimConfig
    from .analysis import arm_discretize, arm_linearize, arm_spectral_radius_batch
    from .simulate import arm_default_targets

    if any(float(v) != 0.0 for v in args.bounds):
        raise ConfigError("--bounds (Theorem 1's disturbance bounds) applies to the single link, not to an arm")
    arm = load_arm(args.plant)
    n = arm.n
    if args.set_point is not None:
        raise ConfigError("--set-point is the single link's; give an arm's set point as --targets Q1 … Qn")
    gains = arm_gains_from_args(args.gains, args.controller, args.plant, n)
    targets = _targets(args, n)
    sp = np.array(targets if targets is not None else arm_default_targets(n))
    cfg = SimConfig()
    lin = arm_linearize(gains, arm, sp)
    maps = {m: arm_discretize(lin, m, cfg.control_period, cfg.dt) for m in DISCRETIZATIONS}
    fast = float(arm_spectral_radius_batch(gains.name, gains.to_array(), arm, sp, "euler",
                                           control_period=cfg.control_period, dt=cfg.dt)[0])
    eq = lin.equilibrium
    report: dict[str, Any] = {
        "controller": gains.name, "plant": str(args.plant), "n_joints": n, "set_point": sp.tolist(),
        "equilibrium": {"q": eq.x[:n].tolist(), "theta": eq.x[2 * n:3 * n].tolist(), "u": eq.u.tolist()},
        "gains_at_zero_error": np.asarray(lin.gains).tolist(),
        "max_real_eig": lin.max_real_eig, "continuous_stable": lin.max_real_eig < 0,
        "spectral_radius": {m: d.spectral_radius for m, d in maps.items()},
        "sampled_data_stable": {m: d.spectral_radius < 1.0 for m, d in maps.items()},
        "fast_check": {"method": "euler", "spectral_radius": fast, "stable": fast < 1.0},
        "fd_error": dict(lin.fd_error),
    }
    if args.json:
        print(strict_json(report))
        return 0
    lines = [
        f"{gains.name} on the {n}-link arm {str(args.plant)!r} at q_d = {sp.tolist()} rad",
        f"  equilibrium theta = {np.round(eq.x[2 * n:3 * n], 6).tolist()} rad, u = {np.round(eq.u, 6).tolist()} N·m",
        f"  continuous closed loop: max Re(eig) = {lin.max_real_eig:.6g} 1/s "
        f"({'stable' if lin.max_real_eig < 0 else 'UNSTABLE'})",
    ]
    for m, d in maps.items():
        lines.append(f"  sampled-data map ({m}, Tc = {cfg.control_period:g} s): spectral radius "
                     f"{d.spectral_radius:.6g} ({'stable' if d.spectral_radius < 1 else 'UNSTABLE'})")
    lines.append(f"  fast batch check (euler): spectral radius {fast:.6g}")
    print("\n".join(lines))
    return 0

