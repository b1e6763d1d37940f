"""``flexjoint arm --output DIR [--quick]``: the two-link arm report.

What it computes, in order (every number in the report comes from these runs):

1. **Step** — the documented default step of the two-link preset, joint 1 to 1.0 rad and
   joint 2 to 0.5 rad from rest, with the default gains of all four cascades.
2. **Tuning** — the default tuner ``safe-bo`` on the 8-D pd-pd box
   (:func:`~flexjoint.arm.tuning.arm_default_space`) with the arm's stability check; a
   large-budget differential-evolution run (``de``) on the same box as the reference of
   what the box holds; then ``safe-bo`` on the 16-D FLR space of fuzzy-fuzzy
   (:func:`~flexjoint.arm.tuning.arm_flr_space`) with the PD gains fixed at the tuned
   pd-pd values — the paper's two stages, per joint.
3. **Trajectory tracking** — a joint-space quintic point-to-point move (joint 1 from 0 to
   1.2 rad, joint 2 from 0 to −0.8 rad in 1.5 s, starting at 0.5 s) under the paper's
   uniform ±10 rad/s² disturbance (seed 0), with the default and the tuned gains.
4. **Stability** — the spectral radius of the linearized sampled-data loop (the
   simulator's Euler map and the exact zero-order hold) of the default and tuned gains at
   the step's set point.

Files (written as one set, ``manifest.json`` last): :data:`ARM_REPORT_FILES`.
``--quick`` runs small budgets (a smoke run, about a minute).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from .control import ARM_CONTROLLERS, ArmGains
from .params import ArmParams

__all__ = [
    "ARM_REPORT_FILES",
    "TRACKING_MOVE",
    "ArmReport",
    "ArmReportBudgets",
    "add_arm_report_arguments",
    "arm_report",
    "run_arm_report",
]

#: Files of ``flexjoint arm --output DIR``.
ARM_REPORT_FILES: tuple[str, ...] = (
    "report.md", "arm.json", "step.png", "step.svg", "tracking.png", "tracking.svg", "tuning.png", "tuning.svg",
    "tuned-pd-pd.toml", "tuned-fuzzy-fuzzy.toml",
)
#: The trajectory-tracking move: per joint ``(start, target)`` rad, start time and duration, s.
TRACKING_MOVE: dict[str, Any] = {"joints": ((0.0, 1.2), (0.0, -0.8)), "t_start": 0.5, "move_time": 1.5}


@dataclass(frozen=True)
class ArmReportBudgets:
    """Episodes of the report's studies.

    Attributes
    ----------
    pd : int
        ``safe-bo`` on the 8-D pd-pd box (500: the space's ``safe_bo_horizon``, and the
        budget at which every seed ``docs/arm.md`` measures, 0 … 4, is within 5 % of the DE
        reference).
    de : int
        The differential-evolution reference on the same box.
    flr : int
        ``safe-bo`` on the 16-D FLR space of fuzzy-fuzzy (150, the single link's second
        stage; its search still narrows over the space's horizon of 500, which on seed 0
        gives a lower cost at 150 episodes than ``horizon=150``: 5.2387 against 5.3598 rad).
    """

    pd: int = 500
    de: int = 60_000
    flr: int = 150

    @classmethod
    def quick(cls) -> ArmReportBudgets:
        """Smoke-run budgets."""
        return cls(pd=40, de=3_000, flr=30)


@dataclass
class ArmReport:
    """What :func:`arm_report` computed.

    Attributes
    ----------
    data : dict
        Every number of the report (written as ``arm.json``).
    markdown : str
        ``report.md``.
    tuned : dict of str to ArmGains
        The tuned ``pd-pd`` and ``fuzzy-fuzzy`` gains.
    """

    data: dict[str, Any] = field(default_factory=dict)
    markdown: str = ""
    tuned: dict[str, ArmGains] = field(default_factory=dict)


def _metrics_row(tr: Any) -> dict[str, Any]:
    per = [m.to_dict() for m in tr.joint_metrics]
    return {
        "cost": tr.metrics.to_dict()["cost"], "cost_per_joint": [p["cost"] for p in per],
        "diverged": tr.diverged,
        "overshoot_pct_per_joint": [p["overshoot_pct"] for p in per],
        "settling_time_s_per_joint": [p["settling_time_s"] for p in per],
        "peak_torque_per_joint": [p["peak_torque"] for p in per],
    }


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x, digits) for x in v)
    return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


def _gains_table(gains: ArmGains) -> list[str]:
    rows = ["| gain | " + " | ".join(f"joint {i + 1}" for i in range(gains.n)) + " |",
            "|---|" + "---|" * gains.n]
    for f in ("kp1", "kd1", "kp2", "kd2"):
        rows.append(f"| `{f}` | " + " | ".join(f"{v:.5g}" for v in getattr(gains, f)) + " |")
    for f in ("flr1", "flr2"):
        b = getattr(gains, f)
        if b is not None:
            rows.append(f"| `{f}` Δkp (l, u) | " + " | ".join(f"{x.kp[0]:.4g}, {x.kp[1]:.4g}" for x in b) + " |")
            rows.append(f"| `{f}` Δkd (l, u) | " + " | ".join(f"{x.kd[0]:.4g}, {x.kd[1]:.4g}" for x in b) + " |")
    return rows


def arm_report(*, quick: bool = False, seed: int = 0, budgets: ArmReportBudgets | None = None) -> tuple[
        ArmReport, dict[str, Any]]:
    """Compute the report; return it and its figures (name stem → Matplotlib figure).

    Parameters
    ----------
    quick : bool
        Small budgets (:meth:`ArmReportBudgets.quick`).
    seed : int
        Study seed of the tuning runs.
    budgets : ArmReportBudgets, optional
        Overrides the budgets.
    """
    from ..disturbances import Disturbance
    from ..plots import new_figure
    from ..references import Reference
    from ..simulate import SimConfig
    from .analysis import arm_spectral_radius_batch
    from .plots import arm_tracking_figure
    from .simulate import arm_default_targets, simulate_arm
    from .tuning import arm_default_space, arm_flr_space, run_arm_study

    b = budgets or (ArmReportBudgets.quick() if quick else ArmReportBudgets())
    arm = ArmParams.preset("two-link")
    cfg = SimConfig()
    targets = arm_default_targets(arm.n)
    started = time.perf_counter()
    data: dict[str, Any] = {"plant": {"preset": "two-link", "arm": arm.to_dict()}, "step_targets": list(targets),
                            "budgets": {"pd": b.pd, "de": b.de, "flr": b.flr}, "seed": int(seed), "quick": quick}
    figures: dict[str, Any] = {}

    # 1. the documented step, default gains
    defaults = {name: ArmGains.preset(name) for name in ARM_CONTROLLERS}
    step = {name: simulate_arm(g, plant=arm, config=cfg) for name, g in defaults.items()}
    data["step_default_gains"] = {name: _metrics_row(tr) for name, tr in step.items()}

    # 2. tuning: safe-bo on the 8-D pd-pd box, the DE reference, safe-bo on the 16-D FLR space
    pd_space = arm_default_space("pd-pd", arm.n)
    pd = run_arm_study(pd_space, plant=arm, tuner="safe-bo", budget=b.pd, seed=seed)
    de = run_arm_study(pd_space, plant=arm, tuner="de", budget=b.de, seed=seed, batch=512)
    tuned_pd = pd.best_gains
    if tuned_pd is None:
        raise ConfigError("the pd-pd study found no episode that did not diverge; no gains to report")
    flr_space = arm_flr_space("fuzzy-fuzzy", tuned_pd)
    flr = run_arm_study(flr_space, plant=arm, tuner="safe-bo", budget=b.flr, seed=seed)
    tuned_ff = flr.best_gains
    if tuned_ff is None:
        raise ConfigError("the FLR study found no episode that did not diverge; no gains to report")
    gap = 100.0 * (pd.best_cost / de.best_cost - 1.0)
    data["tuning"] = {
        "pd_pd": {"tuner": "safe-bo", "dim": pd_space.dim, "budget": b.pd, "best_cost": pd.best_cost,
                  "unstable_episodes": pd.unstable_episodes, "diverged_episodes": int(pd.diverged.sum()),
                  "best_params": pd.best_params, "gap_to_de_pct": gap},
        "de_reference": {"tuner": "de", "dim": pd_space.dim, "budget": b.de, "best_cost": de.best_cost,
                         "unstable_episodes": de.unstable_episodes, "best_params": de.best_params},
        "flr_fuzzy_fuzzy": {"tuner": "safe-bo", "dim": flr_space.dim, "budget": b.flr, "best_cost": flr.best_cost,
                            "unstable_episodes": flr.unstable_episodes, "best_params": flr.best_params},
    }
    fig, ax = new_figure(figsize=(7.5, 4.0), layout="constrained")
    curves = ((f"safe-bo pd-pd ({pd_space.dim}-D)", pd), (f"safe-bo FLR fuzzy-fuzzy ({flr_space.dim}-D)", flr))
    for label, res in curves:
        ax.plot(np.arange(1, res.episodes + 1), res.best_so_far, label=label)
    ax.axhline(de.best_cost, color="k", ls=":", label=f"DE reference, {b.de} episodes: {de.best_cost:.4g} rad")
    ax.set_yscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel("best cost so far J (rad)")
    ax.set_title("Tuning the two-link arm (step to (1.0, 0.5) rad)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    figures["tuning"] = fig

    tuned = {"default pd-pd": defaults["pd-pd"], "default fuzzy-fuzzy": defaults["fuzzy-fuzzy"],
             "tuned pd-pd": tuned_pd, "tuned fuzzy-fuzzy": tuned_ff}
    step_all = {"default pd-pd": step["pd-pd"], "default fuzzy-fuzzy": step["fuzzy-fuzzy"],
                "tuned pd-pd": simulate_arm(tuned_pd, plant=arm, config=cfg),
                "tuned fuzzy-fuzzy": simulate_arm(tuned_ff, plant=arm, config=cfg)}
    data["step_tuned_gains"] = {k: _metrics_row(step_all[k]) for k in ("tuned pd-pd", "tuned fuzzy-fuzzy")}
    figures["step"] = arm_tracking_figure(step_all, title="Step of each joint to (1.0, 0.5) rad")

    # 3. trajectory tracking: quintic move under the uniform disturbance
    move = [Reference("quintic", start=a, amplitude=z, t_start=TRACKING_MOVE["t_start"],
                      move_time=TRACKING_MOVE["move_time"]) for a, z in TRACKING_MOVE["joints"]]
    track = {k: simulate_arm(g, plant=arm, reference=move, disturbance=Disturbance("uniform"), seed=0, config=cfg)
             for k, g in tuned.items()}
    data["tracking"] = {"move": {"joints": [list(j) for j in TRACKING_MOVE["joints"]],
                                 "t_start": TRACKING_MOVE["t_start"], "move_time": TRACKING_MOVE["move_time"]},
                        "disturbance": Disturbance("uniform").to_dict(), "seed": 0,
                        "runs": {k: _metrics_row(tr) for k, tr in track.items()}}
    figures["tracking"] = arm_tracking_figure(track, title="Joint-space quintic move under the uniform disturbance")

    # 4. stability at the set point
    stab: dict[str, Any] = {}
    for k, g in tuned.items():
        stab[k] = {m: float(arm_spectral_radius_batch(g.name, g.to_array(), arm, targets, m)[0])
                   for m in ("euler", "zoh")}
    data["spectral_radius"] = stab
    data["tuned_gains"] = {"pd-pd": tuned_pd.to_mapping(), "fuzzy-fuzzy": tuned_ff.to_mapping()}
    data["elapsed_s"] = time.perf_counter() - started

    report = ArmReport(data=data, markdown=_markdown(data, tuned_pd, tuned_ff),
                       tuned={"pd-pd": tuned_pd, "fuzzy-fuzzy": tuned_ff})
    return report, figures


def _markdown(d: dict[str, Any], tuned_pd: ArmGains, tuned_ff: ArmGains) -> str:
    t = d["tuning"]
    b = d["budgets"]
    quick = " (quick run: small budgets)" if d["quick"] else ""
    lines = [
        f"# flexjoint: the two-link flexible-joint arm{quick}",
        "",
        "The `two-link` preset (two of the paper's joints in series, docs/arm.md), the cascaded (fuzzy) PD on "
        "each joint, simulated by the batch kernel (Euler dt = 5 ms, zero-order hold Tc = 50 ms, 10 s, cost "
        "J = Σ over joints and samples of |e1|).",
        "",
        "## Step of each joint to (1.0, 0.5) rad, default gains",
        "",
        "| controller | J (rad) | J per joint | overshoot % | settling (2 %) s | peak torque N·m |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in d["step_default_gains"].items():
        lines.append(f"| {name} | {_fmt(r['cost'])} | {_fmt(r['cost_per_joint'])} | "
                     f"{_fmt(r['overshoot_pct_per_joint'], 3)} | {_fmt(r['settling_time_s_per_joint'], 3)} | "
                     f"{_fmt(r['peak_torque_per_joint'])} |")
    lines += [
        "",
        "![step](step.png)",
        "",
        "## Tuning",
        "",
        "| study | tuner | dimensions | episodes | best J (rad) | unstable episodes |",
        "|---|---|---|---|---|---|",
        f"| pd-pd box | safe-bo (default) | {t['pd_pd']['dim']} | {b['pd']} | {_fmt(t['pd_pd']['best_cost'], 6)} | "
        f"{t['pd_pd']['unstable_episodes']} |",
        f"| pd-pd box, reference | de | {t['de_reference']['dim']} | {b['de']} | "
        f"{_fmt(t['de_reference']['best_cost'], 6)} | {t['de_reference']['unstable_episodes']} |",
        f"| FLR of fuzzy-fuzzy (PD fixed) | safe-bo (default) | {t['flr_fuzzy_fuzzy']['dim']} | {b['flr']} | "
        f"{_fmt(t['flr_fuzzy_fuzzy']['best_cost'], 6)} | {t['flr_fuzzy_fuzzy']['unstable_episodes']} |",
        "",
        f"safe-bo's best pd-pd cost is {t['pd_pd']['gap_to_de_pct']:+.2f} % from the DE reference of the same box. "
        "An unstable episode is one that diverged or whose linearized sampled-data loop has spectral radius ≥ 1.",
        "",
        "![tuning](tuning.png)",
        "",
        "Tuned pd-pd gains (`tuned-pd-pd.toml`):",
        "",
        *_gains_table(tuned_pd),
        "",
        "Tuned fuzzy-fuzzy gains (`tuned-fuzzy-fuzzy.toml`):",
        "",
        *_gains_table(tuned_ff),
        "",
        _flr_note(t),
        "",
        "Step with the tuned gains:",
        "",
        "| controller | J (rad) | J per joint | overshoot % | settling (2 %) s | peak torque N·m |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in d["step_tuned_gains"].items():
        lines.append(f"| {name} | {_fmt(r['cost'])} | {_fmt(r['cost_per_joint'])} | "
                     f"{_fmt(r['overshoot_pct_per_joint'], 3)} | {_fmt(r['settling_time_s_per_joint'], 3)} | "
                     f"{_fmt(r['peak_torque_per_joint'])} |")
    mv = d["tracking"]["move"]
    lines += [
        "",
        "## Trajectory tracking",
        "",
        f"Quintic moves of joint 1 from {mv['joints'][0][0]:g} to {mv['joints'][0][1]:g} rad and joint 2 from "
        f"{mv['joints'][1][0]:g} to {mv['joints'][1][1]:g} rad in {mv['move_time']:g} s from t = {mv['t_start']:g} s, "
        f"under the uniform ±{d['tracking']['disturbance']['amplitude']:g} rad/s² disturbance (seed "
        f"{d['tracking']['seed']}).",
        "",
        "| gains | J (rad) | J per joint | peak torque N·m |",
        "|---|---|---|---|",
    ]
    for name, r in d["tracking"]["runs"].items():
        lines.append(f"| {name} | {_fmt(r['cost'])} | {_fmt(r['cost_per_joint'])} | "
                     f"{_fmt(r['peak_torque_per_joint'])} |")
    lines += [
        "",
        "![tracking](tracking.png)",
        "",
        "## Stability at the set point (1.0, 0.5) rad",
        "",
        "| gains | ρ (Euler map) | ρ (exact ZOH) |",
        "|---|---|---|",
    ]
    for name, r in d["spectral_radius"].items():
        lines.append(f"| {name} | {r['euler']:.4f} | {r['zoh']:.4f} |")
    lines += ["", f"Computed by `flexjoint arm{' --quick' if d['quick'] else ''} --seed {d['seed']}` in "
                  f"{d['elapsed_s']:.0f} s.", ""]
    return "\n".join(lines)


def _flr_note(t: dict[str, Any]) -> str:
    """One sentence comparing the FLR stage with the pd-pd gains it starts from."""
    pd, ff = t["pd_pd"]["best_cost"], t["flr_fuzzy_fuzzy"]["best_cost"]
    change = 100.0 * (ff / pd - 1.0)
    if ff < pd:
        return f"The FLR stage lowers the step's cost by {-change:.2f} % below the tuned pd-pd gains it starts from."
    return (f"The FLR stage's best step cost is {change:+.2f} % from the tuned pd-pd gains it starts from: the "
            "FLR boxes exclude zero adjustments (every bound at least 0.1 in magnitude), so fuzzy-fuzzy cannot "
            "reproduce pd-pd; the tracking run below compares them away from the tuned step.")


def add_arm_report_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``flexjoint arm``."""
    from .._validate import path_arg

    p.add_argument("--output", type=path_arg, required=True, metavar="DIR",
                   help=f"write {', '.join(ARM_REPORT_FILES)} into DIR, then manifest.json (written last)")
    p.add_argument("--quick", action="store_true",
                   help="small budgets (safe-bo 40 + 30 episodes, DE 3000): a smoke run")
    p.add_argument("--seed", type=int, default=0, help="study seed of the tuning runs, 0 … 2**63-1")
    p.add_argument("--json", action="store_true", help="print the report's numbers as one JSON object")


def run_arm_report(args: argparse.Namespace) -> int:
    """Run ``flexjoint arm``."""
    from .._output import MANIFEST, OutputSet
    from ..cli import strict_json
    from ..plots import write_figure
    from ..tuning.objective import check_study_seed

    seed = check_study_seed(args.seed)
    out = OutputSet(args.output, ARM_REPORT_FILES, info={"command": "arm"}).prepare()
    report, figures = arm_report(quick=bool(args.quick), seed=seed)
    with out:
        out.path("report.md").write_text(report.markdown, encoding="utf-8")
        out.path("arm.json").write_text(strict_json(report.data) + "\n", encoding="utf-8")
        for stem, fig in figures.items():
            write_figure(fig, out.path(f"{stem}.png"), "png")
            write_figure(fig, out.path(f"{stem}.svg"), "svg")
        for name, gains in report.tuned.items():
            out.path(f"tuned-{name}.toml").write_text(gains.to_toml(), encoding="utf-8")
    if args.json:
        print(strict_json({**report.data, "output": str(out.directory)}))
    else:
        t = report.data["tuning"]
        print(f"two-link arm: safe-bo pd-pd J = {t['pd_pd']['best_cost']:.5g} rad "
              f"({t['pd_pd']['unstable_episodes']} unstable episodes), DE reference J = "
              f"{t['de_reference']['best_cost']:.5g} rad ({t['pd_pd']['gap_to_de_pct']:+.2f} %), "
              f"FLR fuzzy-fuzzy J = {t['flr_fuzzy_fuzzy']['best_cost']:.5g} rad")
        print(f"  wrote {out.directory}/{', '.join(ARM_REPORT_FILES)}, {MANIFEST}")
    return 0

