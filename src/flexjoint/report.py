"""The readable report of ``flexjoint reproduce`` (``report.md``), generated from ``results.json``.

Every number in the report comes from the results dictionary; the commentary is
generated from those numbers (which controller wins where, by how much). The method
and conventions it refers to are described in ``docs/method.md``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .controllers import CONTROLLERS

__all__ = ["single_pd_words", "write_report"]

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
        "for every parameter set (common random numbers). Every number below is in `results.json`.\n")
    add(_timing_line(r["timing_s"]) + "\n")
    if o["quick"]:
        add("> **Quick mode**: small budgets; the tuned values are not converged.\n")
    add("Conventions (docs/method.md §2, docs/conventions.md): forward Euler, dt = 5 ms, control period 50 ms "
        "with zero-order hold, 10 s episodes, cost J = Σ|e1(t_n)| over the 200 control instants (rad, lower "
        "is better; the paper prints −J).\n")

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
    words = [f"{TITLES[s]}: {single_pd_words(sp[s])}" for s in SETS]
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
    if "it2_ablation" in r:
        _it2_ablation(add, r)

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
    if "roa" in fig and "region_of_attraction" in r:
        roa = r["region_of_attraction"]
        add(_img(fig["roa"], "regions of attraction") + "\n")
        add("Regions of attraction of the published values (the paper leaves this to numerical experiment): "
            "initial link angle × link velocity, motor at its equilibrium, reference at 1 rad, no disturbance, "
            "one 10 s episode per grid point; green converges to within 1e-3 of the equilibrium. "
            + "; ".join(f"{PAPER_NAMES[c]}: {100 * d['fraction']:.1f} % of the {d['grid'][0]} × {d['grid'][1]} grid "
                        f"converges, {100 * d['diverged_fraction']:.1f} % diverges" for c, d in roa.items()) + ".\n")
    if "certificate" in r:
        from .analysis.certificate import certificate_markdown

        add(certificate_markdown(r["certificate"]))
    if "certificate_conservatism" in r:
        from .analysis.conservatism import conservatism_markdown

        add(conservatism_markdown(r["certificate_conservatism"]))

    # ------------------------------------------------------------------ fuzzy
    add("## 7. Fuzzy regulators\n")
    ff = fig["fuzzy"]
    add(_img(ff["membership_e"], "membership e") + "\n")
    add(_img(ff["membership_de"], "membership de") + "\n")
    add(_img(ff["rules_kp"], "rules kp") + " " + _img(ff["rules_kd"], "rules kd") + "\n")
    if "membership_it2" in ff:
        add(_img(ff["membership_it2"], "interval type-2 membership functions") + "\n")
        add("Interval type-2 terms (docs/type2.md) with the default footprint (blur β = 0.25, lower height "
            "h = 0.75): upper (solid) and lower (dashed) memberships, the footprint of uncertainty shaded, "
            "the type-1 triangles dotted. The ablation (§5) evaluates the IT2 regulators with them.\n")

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
    _paper_sections(add, r)
    from .benchmark.report import reproduce_section

    add(reproduce_section(out))
    add("## Reproducing\n")
    add(f"`flexjoint reproduce --seed {o['seed']}{' --quick' if o['quick'] else ''} --output DIR` regenerates every "
        "number; studies in `DIR/studies` are resumed, not recomputed. Tables are also written as CSV: "
        "`tuned_values.csv`, `ablation_costs.csv`, `step_metrics.csv`, `stability.csv`, `paper_comparison.csv`, "
        "`conventions.csv`, `integrators.csv`, `integrator_costs.csv`. The method, conventions and command-line "
        "contract are described in the project's docs: docs/method.md.\n")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _it2_ablation(add: Any, r: dict[str, Any]) -> None:
    """The interval type-2 rows of the ablation: the paper's FLR bounds with the default footprint."""
    it2 = r["it2_ablation"]
    pub = r["evaluation"]["published"]
    rows = []
    for row, e in it2.items():
        base = pub[row.split("/")[0]]
        rows.append([row, e["cost_step"], base["cost_step"], e["cost_step_uniform_mean"],
                     e["cost_step_uniform_std"], base["cost_step_uniform_mean"],
                     _pct_lower(e["cost_step_uniform_mean"], base["cost_step_uniform_mean"])])
    add("Interval type-2 regulators (docs/type2.md), evaluated with the published FLR bounds and the default "
        "footprint (β = 0.25, h = 0.75), not tuned; the same seeds as above:\n")
    add(_table(["row", "J", "type-1 J", "mean J, uniform", "std", "type-1 mean J, uniform", "IT2 vs type-1"],
               rows) + "\n")
    finite = {k: v["cost_step_uniform_mean"] for k, v in it2.items() if v["cost_step_uniform_mean"] is not None}
    if finite:
        better = [k for k, v in finite.items() if pub[k.split("/")[0]]["cost_step_uniform_mean"] is not None
                  and v < pub[k.split("/")[0]]["cost_step_uniform_mean"]]
        gaps = [abs(v - pub[k.split("/")[0]]["cost_step_uniform_mean"]) / pub[k.split("/")[0]]["cost_step_uniform_mean"]
                for k, v in finite.items() if pub[k.split("/")[0]]["cost_step_uniform_mean"]]
        add(f"With untuned footprints, {len(better)} of the {len(finite)} IT2 rows have a lower mean cost under "
            f"disturbance than their type-1 row, all within {100 * max(gaps, default=0.0):.1f} % of it. "
            "`benchmarks/compare_it2.py` compares type-1 and IT2 each tuned with the same tuner and budget "
            "(docs/type2.md).\n")


def single_pd_words(info: dict[str, Any]) -> str:
    """What a single-PD run did, in words, from its numbers.

    ``diverges (at t = …)``; ``tracks`` when the step settles into the 2 % band; else
    ``bounded, does not track`` (the episode stays finite but never settles).
    """
    if info.get("diverged"):
        return f"diverges (at t = {_f(info.get('diverged_at_s'), 3)} s)"
    if info.get("settling_time_s") is not None:
        return f"stable and tracks, J = {_f(info.get('cost'))} rad"
    end = info.get("final_error")
    tail = f", |e1| = {_f(end, 3)} rad at the end" if end is not None else ""
    return f"bounded, does not track: J = {_f(info.get('cost'))} rad{tail}"


def _timing_line(t: dict[str, Any]) -> str:
    """The run's measured durations, in one line (the only line of the report that changes between reruns)."""
    line = f"This run took {_f(t.get('total'), 3)} s"
    chain = t.get("paper_chain")
    tuning = t.get("tuning") or 0.0
    if chain and tuning >= 0.9 * chain:
        line += (f"; the paper tuner's stage 1 → stage 2 chain took {_f(chain, 3)} s, so the whole run "
                 f"is {_f(t['total'] / chain, 3)}× that chain")
    elif chain:  # the studies were resumed: their stored times are those of the run that tuned them
        line += f"; its studies were resumed (the paper tuner's stage 1 → stage 2 chain took {_f(chain, 3)} s then)"
    line += (f" (tuning {_f(t.get('tuning'), 3)} s in worker processes; the work on the published values, "
             f"{_f(t.get('published_work'), 3)} s, ran beside it; {_f(t.get('after_tuning'), 3)} s after both).")
    return line


def _num(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return _f(v)
    if isinstance(v, (int, float)):
        return _f(v, 6)
    return str(v)


def _cell(v: Any) -> str:
    """A comparison value: number, text, list, [re, im] pairs, matrix, or {absolute, relative}."""
    if isinstance(v, dict) and set(v) == {"absolute", "relative"}:
        a, rel = v["absolute"], v["relative"]
        if isinstance(a, list):
            if a and isinstance(a[0], list):
                flat = [x for row in a for x in row]
                return f"max |Δ| {_f(max(abs(x) for x in flat), 3)}"
            rels = ", ".join("—" if x is None else f"{100 * x:+.3g} %" for x in (rel or [None] * len(a)))
            return ", ".join(_f(x, 4) for x in a) + f" ({rels})"
        return f"{_f(a, 4)}" + ("" if rel is None else f" ({100 * rel:+.3g} %)")
    if isinstance(v, list):
        if v and all(isinstance(x, list) and len(x) == 2 for x in v) and not (len(v) == 4 and len(v[0]) == 4):
            return ", ".join(f"{_f(a, 6)}{'+' if b >= 0 else '−'}{_f(abs(b), 6)}j" if b else _f(a, 6) for a, b in v)
        if v and all(isinstance(x, list) for x in v):
            return "; ".join("[" + ", ".join(_f(x, 6) for x in row) + "]" for row in v)
        return "[" + ", ".join(_num(x) for x in v) + "]"
    return _num(v)


def _md(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _paper_sections(add: Any, r: dict[str, Any]) -> None:
    """Sections 9–11: the printed numbers side by side, the conventions, the integrator artefact."""
    fig = r["figures"]
    rows = r.get("paper_comparison", [])
    trace = {t["quantity"]: t["computed_by"] for t in r.get("paper_comparison_trace", [])}
    add("## 9. The paper's numbers, side by side\n")
    add("Every value the paper prints (kept as package data, `flexjoint/data/paper_reported.toml`), the value "
        "flexjoint computes with the published gains (the function in the last column), the difference "
        "(reproduced − paper, and relative to |paper|) and what flexjoint's checks find. Costs are J > 0; the "
        "paper prints −J.\n")
    body = [[_md(x["quantity"]), _md(_cell(x["paper"])), _md(_cell(x["reproduced"])), _md(_cell(x["difference"])),
             _md(x["explanation"]), f"`{_md(trace.get(x['quantity'], ''))}`"] for x in rows]
    out = ["| quantity | paper | reproduced | difference | explanation | computed by |", "|---|---|---|---|---|---|"]
    out += ["| " + " | ".join(cells) + " |" for cells in body]
    add("\n".join(out) + "\n")
    conv = r.get("conventions")
    if conv:
        add("## 10. Sensitivity to the conventions the paper leaves open\n")
        add(_img(fig["conventions"], "costs under each convention") + "\n")
        names = ("fuzzy-fuzzy", "pd-pd", "fuzzy-pd", "pd-fuzzy")
        def variant_name(v: dict[str, Any]) -> str:
            text = f"{v['group']}: {v['label']}" if v["group"] != "defaults" else f"flexjoint's defaults ({v['label']})"
            return ("★ " if v["key"] in conv["closest"] else "") + _md(text)

        trows = [[variant_name(v),
                  *(v["costs"][n] for n in names), v["overshoot"]["fuzzy-fuzzy"], 100 * v["distance"],
                  "yes" if v["reproduces"] else "no"] for v in conv["variants"]]
        trows.append(["**printed by the paper**", *(conv["printed"][n] for n in names),
                      conv["printed_overshoot_fuzzy-fuzzy"], 0.0, "—"])
        add(_table(["variant (one change from the defaults)", "J fuzzy+fuzzy", "J PD+PD", "J fuzzy+PD", "J PD+fuzzy",
                    "fuzzyPD overshoot (%)", "distance (%)", "reproduces"], trows) + "\n")
        closest = [v for v in conv["variants"] if v["key"] in conv["closest"]]
        closest.sort(key=lambda v: v["distance"])
        add("Costs with the published gains, step reference (means over "
            f"{conv['n_seeds']} seeds for the disturbance rows). Distance: the larger relative gap of fuzzy+fuzzy "
            "and PD+PD to the printed costs (the two printed with the published gains; the paper re-tuned "
            "fuzzy+PD and PD+fuzzy with gains it does not publish). Closest (★): "
            + ", ".join(f"{v['group']} {v['label']} ({100 * v['distance']:.1f} %)" for v in closest) + ". "
            + ("**A single change of convention reproduces the printed costs**: "
               + ", ".join(v["label"] for v in conv["variants"] if v["reproduces"]) + "."
               if conv["any_reproduces"] else
               "**No single change of convention reproduces the printed costs** to their printed digits.")
            + f" With 200 control periods (a 200·Tc episode) instead of 10 s the control-period rows change by at "
              f"most {_f(conv['tc_200_steps_difference'], 2)} rad. flexjoint keeps its documented defaults "
              "(docs/method.md §2).\n")
    it = r.get("integrators")
    if it:
        add("## 11. The integrator artefact\n")
        add(_img(fig["integrators"], "free oscillation under each integrator") + "\n")
        frows = []
        for case, label in (("free_oscillation", "no friction"),
                            ("free_oscillation_with_friction", "paper's friction")):
            for x in it[case]:
                lam = x["flexible_eigenvalue"]
                re = 0.0 if abs(lam[0]) < 1e-9 * abs(lam[1]) else lam[0]  # rounding noise of an imaginary pair
                frows.append([label, x["integrator"], f"{re:.4g} ± {abs(lam[1]):.5g}j", f"{x['step_factor']:.7f}",
                              f"{x['predicted_rate']:+.5g}", f"{x['period_rate']:+.5g}", f"{x['measured_rate']:+.5g}",
                              x["amplitude_ratio"]])
        add(_table(["case", "integrator", "flexible-mode eigenvalue λ (1/s)", "per-step factor",
                    "predicted growth (1/s)", "from the 50 ms map (1/s)", "measured on the envelope (1/s)",
                    "amplitude ×, 10 s"], frows) + "\n")
        eu = next(x for x in it["free_oscillation"] if x["integrator"] == "euler")
        add("Open loop, no input, no gravity, released from a 0.1 rad spring deflection. Per-step factor: "
            "|1 + λ dt| (Euler), |R(λ dt)| (RK4's stability polynomial), |e^{λ dt}| (exact); predicted growth "
            "ln(factor)/dt; the same from the spectral radius of the analysis' one-control-period map; measured: "
            f"slope of the log envelope. Forward Euler at 5 ms makes the undamped flexible mode grow at "
            f"{eu['measured_rate']:.4f} 1/s (predicted {eu['predicted_rate']:.4f} 1/s), ×{eu['amplitude_ratio']:.4g} "
            "over 10 s; RK4 and the exact solution keep it.\n")
        costs = it["closed_loop_costs"]
        crows = [[PAPER_NAMES.get(n, n), *(c[i] for i in ("euler", "rk4", "exact"))] for n, c in costs.items()]
        add(_table(["published controller", "J Euler (rad)", "J RK4 (rad)", "J exact (rad)"], crows) + "\n")
        def finite(v: Any) -> bool:
            return v is not None and math.isfinite(v)

        changes = [abs(c["exact"] / c["euler"] - 1) for c in costs.values()
                   if finite(c["euler"]) and finite(c["exact"])]
        always = [PAPER_NAMES.get(n, n) for n, c in costs.items() if not any(finite(v) for v in c.values())]
        add("Closed loop, step reference, no disturbance. The controllers that damp the flexible mode are "
            f"barely affected: where the episode stays finite, the cost changes by at most "
            f"{100 * max(changes, default=0.0):.2g} % from Euler to the exact solution. "
            + (f"{', '.join(always)} diverges under every integrator: its loop is unstable in continuous time "
               "(section 9), not an integrator artefact." if always else "") + "\n")
