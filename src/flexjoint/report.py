"""The readable report of ``flexjoint reproduce`` (``report.md``), generated from ``results.json``.

Every number in the report comes from the results dictionary; the commentary is
generated from those numbers (which controller wins where, by how much).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .controllers import CONTROLLERS

__all__ = ["write_report"]

SETS = ("published", "paper_protocol", "flexjoint")
TITLES = {
    "published": "paper, published values",
    "paper_protocol": "paper protocol, reproduced",
    "flexjoint": "flexjoint tuning",
}
PAPER_NAMES = {"fuzzy-fuzzy": "fuzzyPD (fuzzy-fuzzy)", "pd-pd": "PD (pd-pd)", "fuzzy-pd": "fuzzy-pd",
               "pd-fuzzy": "pd-fuzzy", "single-pd": "single PD"}


def _f(v: Any, digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        v = float(v)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "diverged"
        return f"{v:.{digits}g}"
    return str(v)


def _table(header: list[str], rows: list[list[Any]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_f(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _pct_lower(a: float | None, b: float | None) -> str:
    """How much lower ``a`` is than ``b``, in words."""
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return "n/a"
    d = (b - a) / b * 100.0
    return f"{abs(d):.1f} % {'lower' if d > 0 else 'higher'}"


def _eigs(pairs: list[list[float]] | None) -> str:
    if not pairs:
        return "—"
    return ", ".join(f"{re:.4g}{'+' if im >= 0 else '−'}{abs(im):.4g}j" if im else f"{re:.4g}"
                     for re, im in pairs)


def _poly(coeffs: list[float] | None) -> str:
    if not coeffs:
        return "—"
    n = len(coeffs) - 1
    terms = []
    for i, c in enumerate(coeffs):
        p = n - i
        s = f"{c:.6g}" + (f" s^{p}" if p > 1 else (" s" if p == 1 else ""))
        terms.append(s)
    return " + ".join(terms)


def _img(name: str, alt: str) -> str:
    return f"![{alt}]({name})"


def _rho(v: float | None) -> str:
    """A spectral radius with enough digits to tell it from 1."""
    if v is None or not math.isfinite(v):
        return _f(v)
    return f"{v:.6f}"


def _episode(e: dict[str, Any] | None) -> str:
    if not e:
        return "—"
    if e["diverged"]:
        return f"diverges at t = {_f(e['diverged_at_s'], 3)} s"
    return f"J = {_f(e['cost'])} rad"


def _single_pd_machine(add: Any, r: dict[str, Any]) -> None:
    """The single PD under the simulator's Euler map and under the exact zero-order hold."""
    ex = r.get("single_pd_exact")
    if not ex:
        return
    sp = r["single_pd"]
    box = ex["box"]
    not_tuned = r.get("flexjoint_not_tuned", {})
    rows = []
    for s in SETS:
        info = sp[s]
        label = TITLES[s] + (" (not tuned: safe-bo refused, column repeats the paper protocol)"
                             if s == "flexjoint" and "single-pd" in not_tuned else "")
        rows.append([label, info.get("kp"), info.get("kd"), _rho(info.get("spectral_radius_euler")),
                     _rho(info.get("spectral_radius_zoh")), _episode(info.get("euler")), _episode(info.get("exact"))])
    row = ex.get("row")
    if row is not None:
        rows.append(["flexjoint on the exact ZOH map (exact integrator)", row["kp"], row["kd"],
                     _rho(row["spectral_radius_euler"]), _rho(row["spectral_radius_zoh"]), _episode(row["euler"]),
                     _episode(row["exact"])])
    add("**The single PD on the machine.** The simulator's map (10 Euler steps per control period) and "
        "the exact zero-order-hold map of the continuous plant (the real machine's sampled-data loop) "
        "disagree near the stability edge. On a "
        f"{box['grid'][0]} × {box['grid'][1]} grid of the single-PD box, the Euler map is stable for "
        f"{100 * box['euler']['stable_fraction']:.2f} % of the gain pairs (smallest spectral radius "
        f"{box['euler']['min_spectral_radius']:.4f} at kp = {_f(box['euler']['argmin']['kp'])}, "
        f"kd = {_f(box['euler']['argmin']['kd'])}), the exact ZOH map for "
        f"{100 * box['zoh']['stable_fraction']:.2f} % (smallest {box['zoh']['min_spectral_radius']:.4f} at "
        f"kp = {_f(box['zoh']['argmin']['kp'])}, kd = {_f(box['zoh']['argmin']['kd'])}).\n")
    add(_table(["single PD", "kp", "kd", "ρ (Euler)", "ρ (exact ZOH)", "Euler episode",
                "exact-integrator episode"], rows) + "\n")
    if row is not None:
        st = ex["study"]
        euler_ok = box["euler"]["stable_fraction"] > 0
        add(("Because no single-PD pair of the box is locally stable under the Euler map, "
             if not euler_ok else "")
            + "the paper's conclusion that a single PD cannot stabilize the plant is "
            + ("partly an artefact of its Euler simulation" if not euler_ok else "not supported here")
            + f": tuned with the exact integrator ({st['episodes']} episodes, safe-bo certifying on the exact "
            f"ZOH map with margin {ex['options']['margin']:g}, {st['unstable_episodes']} unstable episodes), "
            f"the single PD kp = {_f(row['kp'])}, kd = {_f(row['kd'])} has ZOH spectral radius "
            f"{_rho(row['spectral_radius_zoh'])} (Euler map: {_rho(row['spectral_radius_euler'])}); its "
            f"exact-integrator episode gives {_episode(row['exact'])}, its Euler episode "
            f"{_episode(row['euler'])}. Local stability "
            "is not performance: with ρ this close to 1 a small error needs "
            f"{_f(-1.0 / math.log(row['spectral_radius_zoh']), 3)} control periods to shrink by a factor e "
            "(and grows on the way), so the single PD stays far behind the cascades.\n")
    else:
        add(f"flexjoint did not tune a single PD on the exact ZOH map: {ex.get('reason', 'not run')}.\n")


def _fuzzy_vs_pd_section(add: Any, r: dict[str, Any]) -> None:
    """For every fuzzy set: does it beat its own PD on the common evaluation seeds, and if not, why."""
    fv = r.get("fuzzy_vs_pd")
    if not fv:
        return
    n = len(r["options"]["eval_seeds"])
    add(f"**Does each fuzzy set beat its own PD?** Paired on the {n} common evaluation seeds (uniform "
        "disturbance): the difference J(fuzzy) − J(PD of the same set) per seed, its mean and standard error. "
        "A set *beats* its PD when the mean difference is below −2 standard errors.\n")
    rows = []
    for s in SETS:
        for name, c in fv.get(s, {}).items():
            rows.append([TITLES[s], PAPER_NAMES[name], c["cost_uniform_mean"], c["pd_cost_uniform_mean"],
                         f"{_f(c['mean_difference'])} ± {_f(c['stderr'], 2)}",
                         f"{100 * c['relative_difference']:+.1f} %" if math.isfinite(c["relative_difference"]) else "—",
                         c["verdict"]])
    add(_table(["set", "fuzzy controller", "mean J (fuzzy)", "mean J (its PD)", "difference (rad) ± SE",
                "relative", "verdict"], rows) + "\n")
    for s in SETS:
        for name, c in fv.get(s, {}).items():
            if c["verdict"] == "beats":
                add(f"- {TITLES[s]}, {PAPER_NAMES[name]}: beats its PD by {-c['mean_difference']:.3g} rad "
                    f"({-100 * c['relative_difference']:.1f} %, {-c['mean_difference'] / c['stderr']:.1f} standard "
                    "errors).")
            else:
                add(f"- {TITLES[s]}, {PAPER_NAMES[name]}: {c['verdict']}; why: " + "; ".join(c["why"]) + ".")
    add("")


def write_report(out: Path, r: dict[str, Any]) -> Path:
    """Write ``out/report.md`` from the results dictionary; return its path."""
    o = r["options"]
    ev = r["evaluation"]
    tv = r["tuned_values"]
    st = r["stability"]
    fig = r["figures"]
    lines: list[str] = []
    add = lines.append
    add("# flexjoint — reproduction of the fuzzy cascaded PD paper\n")
    add(f"Generated by `flexjoint reproduce{' --quick' if o['quick'] else ''} --seed {o['seed']}`. "
        f"Tuning budget {o['budget']} episodes per stage, tuning disturbance `{o['tuning_disturbance']}`; "
        f"evaluation under the uniform ±10 rad/s² disturbance uses {len(o['eval_seeds'])} seeds, the same "
        f"for every parameter set (common random numbers). Tuning took {_f(r['timing_s']['tuning'], 3)} s; "
        f"the whole run {_f(r['timing_s'].get('total'), 3)} s. Every number below is in `results.json`.\n")
    if o["quick"]:
        add("> **Quick mode**: small budgets; the tuned values are not converged.\n")
    add("Conventions (SPEC.md): forward Euler, dt = 5 ms, control period 50 ms with zero-order hold, "
        "10 s episodes, cost J = Σ|e1(t_n)| over the 200 control instants (rad, lower is better; the "
        "paper plots −J).\n")

    # ------------------------------------------------------------------ tuned values
    add("## 1. Tuned values\n")
    add("Three parameter sets: the paper's published values (preset `paper`), the paper's protocol "
        f"(Bayesian optimization, GP-UCB κ = 2.576, tuner `{o['tuners']['paper_protocol']}`) rerun here, "
        f"and flexjoint's default tuner (`{o['tuners']['flexjoint']}`).\n")
    rows = []
    for label, key in (("kp1", "kp1"), ("kd1", "kd1"), ("kp2", "kp2"), ("kd2", "kd2")):
        rows.append([label, *(tv[s]["pd-pd"].get(key) for s in SETS)])
    for label, flr, key in (("Δkp1 (l, u)", "flr1", "kp"), ("Δkd1 (l, u)", "flr1", "kd"),
                            ("Δkp2 (l, u)", "flr2", "kp"), ("Δkd2 (l, u)", "flr2", "kd")):
        rows.append([label, *(
            "(" + ", ".join(_f(v) for v in tv[s]["fuzzy-fuzzy"][flr][key]) + ")" for s in SETS)])
    rows.append(["single PD kp, kd", *(
        f"{_f(tv[s]['single-pd']['kp'])}, {_f(tv[s]['single-pd']['kd'])}" for s in SETS)])
    add(_table(["parameter", *(TITLES[s] for s in SETS)], rows) + "\n")
    add("Note: the stage-2 bounds of the reproduced/flexjoint fuzzy controllers sit on top of *their own* "
        "stage-1 gains (the `fuzzy-fuzzy` gains equal the `pd-pd` row above).\n")
    for name, why in r.get("flexjoint_not_tuned", {}).items():
        add(f"flexjoint's tuner did not tune `{name}`: {why}. Its column repeats the paper protocol's "
            f"values for `{name}`.\n")

    # ------------------------------------------------------------------ convergence
    add("## 2. Bayesian-optimization convergence\n")
    add(_img(fig["convergence"]["stage1"], "convergence stage 1") + "\n")
    add(_img(fig["convergence"]["stage2"], "convergence stage 2") + "\n")
    srows = []
    for tuner, s in r["studies"].items():
        for stage in s.get("skipped", {}):
            srows.append([tuner, stage + " (not run)", None, None, 0, 0, None])
        for stage, d in s["stages"].items():
            est, se = d.get("best_cost_estimate"), d.get("best_cost_stderr")
            srows.append([tuner, stage, d.get("best_cost"),
                          None if est is None else (_f(est) + ("" if se is None else f" ± {_f(se, 2)}")),
                          d.get("episodes"), d.get("unstable_episodes"), d.get("wall_time_s")])
    add(_table(["tuner", "stage", "best single episode J (rad)", "recommendation: estimated mean J (rad)",
                "episodes", "unstable episodes", "wall time (s)"], srows) + "\n")
    add("Each stage's result is its recommendation, the parameter set with the best estimated mean cost "
        "(flexjoint's tuner: its model's estimate; the paper's tuner keeps its best episode). Under the tuning "
        "disturbance the best single episode is a lucky draw, not a measure of the gains; the tables below "
        "re-evaluate every set without disturbance and on common disturbance seeds.\n")

    # ------------------------------------------------------------------ tracking
    for kind, title in (("step", "Step (\"square-wave\") tracking"), ("sine", "Sine tracking")):
        n = 3 if kind == "step" else 4
        add(f"## {n}. {title}: fuzzyPD vs PD (published values)\n")
        add(f"Uniform disturbance, seed {o['figure_seed']}.\n")
        for sig in ("x1", "e1", "x3", "x3d", "u", "flr"):
            add(_img(fig[kind][sig], f"{kind} {sig}"))
        add("")
        if kind == "step":
            mrows = []
            for s in SETS:
                for c in ("fuzzy-fuzzy", "pd-pd"):
                    e = ev[s][c]
                    mrows.append([TITLES[s], PAPER_NAMES[c], e["cost_step"], e["step_overshoot_pct"],
                                  e["step_settling_time_s"], e["step_final_error"], e["step_peak_torque"]])
            add("Step metrics without disturbance (overshoot and 2 % settling on the link angle; final error "
                "at the last control instant t = 9.95 s):\n")
            add(_table(["set", "controller", "cost J (rad)", "overshoot (%)", "settling (s)",
                        "final |e1| (rad)", "peak |u| (N·m)"], mrows) + "\n")
        p = ev["published"]
        key = "cost_step" if kind == "step" else "cost_sine"
        add(f"With the published values and no disturbance, fuzzyPD's cost is {_f(p['fuzzy-fuzzy'][key])} rad "
            f"vs PD's {_f(p['pd-pd'][key])} rad ({_pct_lower(p['fuzzy-fuzzy'][key], p['pd-pd'][key])}); "
            f"under the uniform disturbance the means are {_f(p['fuzzy-fuzzy'][key + '_uniform_mean'])} vs "
            f"{_f(p['pd-pd'][key + '_uniform_mean'])} rad.\n")

    # ------------------------------------------------------------------ ablation
    add("## 5. Ablation\n")
    add(_img(fig["single_pd"], "single PD") + "\n")
    sp = r["single_pd"]
    words = []
    for s in SETS:
        info = sp[s]
        if info["diverged"]:
            words.append(f"{TITLES[s]}: diverges (at t = {_f(info['diverged_at_s'], 3)} s)")
        else:
            words.append(f"{TITLES[s]}: does not diverge, J = {_f(info['cost'])} rad")
    add("Single PD (torque straight from link errors): " + "; ".join(words) + ". The paper reports that its "
        "single PD oscillates; in this simulation (forward Euler, 50 ms hold) the published gains "
        + ("diverge." if sp["published"]["diverged"] else "do not diverge.") + "\n")
    _single_pd_machine(add, r)
    add(_img(fig["ablation"], "ablation") + "\n")
    arows = [[PAPER_NAMES[c], *(ev[s][c][m] for s in SETS for m in ("cost_step", "cost_step_uniform_mean"))]
             for c in CONTROLLERS]
    add(_table(["controller", *(f"{TITLES[s]}: {m}" for s in SETS for m in ("J", "mean J, uniform"))], arows)
        + "\n")
    best = min(("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy", "pd-pd"),
               key=lambda c: ev["published"][c]["cost_step_uniform_mean"])
    add(f"Among the four cascaded variants with the published values, the lowest mean cost under "
        f"disturbance is {PAPER_NAMES[best]} ({_f(ev['published'][best]['cost_step_uniform_mean'])} rad).\n")

    # ------------------------------------------------------------------ stability
    add("## 6. Stability analysis\n")
    add("Transfer function X1/X1d of the cascaded PD loop on the linear nominal model (g = 0, "
        "x3d' = 0), derived symbolically; the paper's block-triangular Jacobian (assumes e3' = e4) and "
        "Theorem 1; and the true loop linearized about the set point with gravity, as continuous time and "
        "as the sampled-data map of one 50 ms period (exact ZOH and the simulator's 10 Euler steps). "
        "A loop is called locally stable when both spectral radii are below 1: stable in the simulation "
        "and in the exact sampled-data loop of the continuous plant (the machine's). See docs/stability.md "
        "for the derivation.\n")
    rows = []
    for s in SETS:
        for c in ("pd-pd", "fuzzy-fuzzy"):
            a = st[s][c]
            rows.append([TITLES[s], PAPER_NAMES[c], _poly(a["tf_num"]), _poly(a["tf_den"]), _eigs(a["poles"]),
                         _eigs(a["paper_jacobian_eigs"]), _eigs(a["paper_jacobian_eigs_fuzzy_worst"]),
                         "all hold" if all(a["theorem1_conditions"].values()) else
                         "fails: " + ", ".join(k for k, v in a["theorem1_conditions"].items() if not v),
                         _eigs(a["closed_loop_eigs_continuous"]), a["spectral_radius_zoh"],
                         a["spectral_radius_euler"], a["locally_stable"]])
    add(_table(["set", "controller", "TF numerator", "TF denominator", "TF poles", "paper Jacobian eigs",
                "… FLR worst case", "Theorem 1", "true loop eigs (continuous)", "ρ (ZOH)", "ρ (Euler)",
                "locally stable (both maps)"], rows) + "\n")

    # ------------------------------------------------------------------ fuzzy
    add("## 7. Fuzzy regulators\n")
    ff = fig["fuzzy"]
    add(_img(ff["membership_e"], "membership e") + "\n")
    add(_img(ff["membership_de"], "membership de") + "\n")
    add(_img(ff["rules_kp"], "rules kp") + " " + _img(ff["rules_kd"], "rules kd") + "\n")

    # ------------------------------------------------------------------ better tuning
    add("## 8. What better tuning achieves\n")
    add(_img(fig["better_tuning"], "better tuning") + "\n")
    brows = []
    for c in ("pd-pd", "fuzzy-fuzzy"):
        brows.append([PAPER_NAMES[c], *(ev[s][c]["cost_step"] for s in SETS),
                      *(ev[s][c]["cost_step_uniform_mean"] for s in SETS)])
    add(_table(["controller", *(f"J: {TITLES[s]}" for s in SETS), *(f"mean J uniform: {TITLES[s]}" for s in SETS)],
               brows) + "\n")
    for c in ("pd-pd", "fuzzy-fuzzy"):
        add(f"- {PAPER_NAMES[c]}: flexjoint's tuning gives J = {_f(ev['flexjoint'][c]['cost_step'])} rad without "
            f"disturbance, {_pct_lower(ev['flexjoint'][c]['cost_step'], ev['published'][c]['cost_step'])} than the "
            f"published values and {_pct_lower(ev['flexjoint'][c]['cost_step'], ev['paper_protocol'][c]['cost_step'])} "
            f"than the paper protocol rerun here.")
    for s in SETS:
        f_, p_ = ev[s]["fuzzy-fuzzy"], ev[s]["pd-pd"]
        add(f"- Within {TITLES[s]}: fuzzyPD vs PD, J {_f(f_['cost_step'])} vs {_f(p_['cost_step'])} rad "
            f"({_pct_lower(f_['cost_step'], p_['cost_step'])}), mean J under disturbance "
            f"{_f(f_['cost_step_uniform_mean'])} vs {_f(p_['cost_step_uniform_mean'])} rad "
            f"({_pct_lower(f_['cost_step_uniform_mean'], p_['cost_step_uniform_mean'])}); peak torque "
            f"{_f(f_['step_peak_torque'])} vs {_f(p_['step_peak_torque'])} N·m.")
    add("")
    _fuzzy_vs_pd_section(add, r)
    add("Lower cost is bought with larger torque: compare the peak |u| column of the step-metrics table "
        "before reading a lower J as a better controller for a real machine.\n")
    add("## Reproducing\n")
    add(f"`flexjoint reproduce --seed {o['seed']}{' --quick' if o['quick'] else ''} --output DIR` regenerates every "
        "number; studies in `DIR/studies` are resumed, not recomputed. Tables are also written as CSV: "
        "`tuned_values.csv`, `ablation_costs.csv`, `step_metrics.csv`, `stability.csv`.\n")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
