"""The benchmark's report: ``report.md``, the figures, ``results.csv`` and ``results.json``.

Everything is generated from the results dictionary of
:func:`flexjoint.benchmark.run_benchmark`; the commentary (:func:`commentary`) is derived
from the numbers: where the paper's controller wins, where it loses, and by how much.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["commentary", "reproduce_section", "summary_table", "write_outputs"]

#: The paper's controller, whose wins and losses the commentary states.
PAPER_CONTROLLER = "fuzzy-fuzzy"
#: Its own cascaded PD (the paper's comparison).
PAPER_BASELINE = "pd-pd"


# --------------------------------------------------------------------------- formatting

def _num(v: Any, digits: int = 4) -> str:
    if v is None:
        return "—"
    v = float(v)
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "∞"
    return f"{v:.{digits}g}"


def _pct(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return f"{100.0 * float(v):.1f} %"


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _label(row: Mapping[str, Any]) -> str:
    return f"{row['controller']} ({row['gains']})"


def _finite(v: Any) -> bool:
    """Whether ``v`` is a finite number (``None``: JSON's null for a non-finite one)."""
    return v is not None and math.isfinite(float(v))


def _mean(v: Any) -> float:
    """Mean cost as a sortable number (all-failed: +inf)."""
    return math.inf if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def _rank_key(row: Mapping[str, Any]) -> tuple[float, float]:
    """Fewest failures first, then the lowest mean cost."""
    return (float(row["failure_rate"]), _mean(row["mean_cost"]))


def _lower(a: float, b: float) -> str:
    """``a`` against ``b`` in words (``12.3 % lower``)."""
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return "n/a"
    d = (b - a) / b * 100.0
    return f"{abs(d):.1f} % {'lower' if d >= 0 else 'higher'}"


def _outcome(row: Mapping[str, Any]) -> str:
    fail = float(row["failure_rate"])
    if fail >= 1.0:
        return "fails every episode"
    text = f"mean J {_num(row['mean_cost'])} rad"
    if fail > 0:
        text += f", {_pct(fail)} failures"
    return text


# --------------------------------------------------------------------------- commentary

def _by(results: Sequence[Mapping[str, Any]], gains: str | None = None) -> dict[str, dict[str, Mapping[str, Any]]]:
    """``{scenario: {label: row}}`` of the result rows (optionally only one kind of gains)."""
    out: dict[str, dict[str, Mapping[str, Any]]] = {}
    for r in results:
        if gains is None or r["gains"] == gains:
            out.setdefault(r["scenario"], {})[_label(r)] = r
    return out


def commentary(r: Mapping[str, Any]) -> list[str]:
    """Plain statements generated from the numbers: where the paper's controller wins and loses."""
    results = r["results"]
    lines: list[str] = []
    tuned = _by(results, "tuned")
    scenarios = list(r["scenarios"])
    me = f"{PAPER_CONTROLLER} (tuned)"
    wins, losses = [], []
    for sc in scenarios:
        rows = tuned.get(sc, {})
        if me not in rows or len(rows) < 2:
            continue
        ranked = sorted(rows.values(), key=_rank_key)
        best = ranked[0]
        mine = rows[me]
        if float(best["failure_rate"]) >= 1.0:
            continue  # every tuned set fails: no winner (said below)
        if _label(best) == me or _rank_key(best) == _rank_key(mine):
            second = next((x for x in ranked if _label(x) != me), None)
            if second is None:
                margin = ""
            elif float(second["failure_rate"]) >= 1.0:
                margin = "; every other tuned controller fails every episode"
            else:
                margin = f"; next {_label(second)}: {_outcome(second)}"
            wins.append(f"**{sc}** ({_outcome(mine)}{margin})")
        else:
            losses.append(f"**{sc}** to {_label(best)} ({_outcome(best)}; {PAPER_CONTROLLER}: {_outcome(mine)})")
    n = len(wins) + len(losses)
    if n:
        lines.append(f"The paper's controller, {PAPER_CONTROLLER} with tuned gains, is the best tuned controller "
                     f"(fewest failures, then lowest mean cost) on {len(wins)} of {n} scenarios"
                     + (": " + "; ".join(wins) + "." if wins else "."))
        if losses:
            lines.append(f"It loses on {len(losses)} of {n}: " + "; ".join(losses) + ".")
    # against its own cascaded PD
    pd = f"{PAPER_BASELINE} (tuned)"
    better, worse = [], []
    for sc in scenarios:
        rows = tuned.get(sc, {})
        if me in rows and pd in rows:
            a, b = rows[me], rows[pd]
            if _rank_key(a) < _rank_key(b):
                better.append(sc)
            elif _rank_key(a) > _rank_key(b):
                worse.append(sc)
    if better or worse:
        lines.append(f"Against its own cascaded PD ({PAPER_BASELINE}, tuned with the same tuner): {PAPER_CONTROLLER} "
                     f"is better on {len(better)} scenarios ({', '.join(better) or 'none'}) and worse on "
                     f"{len(worse)} ({', '.join(worse) or 'none'}).")
    # published against tuned gains
    pub = _by(results, "published")
    for name in (PAPER_CONTROLLER, PAPER_BASELINE):
        t_, p_ = f"{name} (tuned)", f"{name} (published)"
        both = [sc for sc in scenarios if t_ in tuned.get(sc, {}) and p_ in pub.get(sc, {})]
        if not both:
            continue
        tuned_better = [sc for sc in both if _rank_key(tuned[sc][t_]) < _rank_key(pub[sc][p_])]
        pub_better = [sc for sc in both if _rank_key(pub[sc][p_]) < _rank_key(tuned[sc][t_])]
        text = (f"{name}: the tuned gains beat the paper's published gains on {len(tuned_better)} of "
                f"{len(both)} scenarios")
        if pub_better:
            text += "; the published gains are better on " + "; ".join(
                f"{sc} ({_outcome(pub[sc][p_])} against {_outcome(tuned[sc][t_])} tuned)" for sc in pub_better)
        lines.append(text + ".")
    # scenarios nobody survives
    everyone = _by(results)
    for sc in scenarios:
        all_rows = list(everyone.get(sc, {}).values())
        if all_rows and min(float(x["failure_rate"]) for x in all_rows) >= 1.0:
            lines.append(f"No gain set survives **{sc}**: every one fails every episode.")
        elif all_rows and min(float(x["failure_rate"]) for x in all_rows) >= 0.5:
            best = min(all_rows, key=_rank_key)
            lines.append(f"No gain set survives **{sc}** reliably: the most reliable, {_label(best)}, fails "
                         f"{_pct(best['failure_rate'])} of its episodes.")
    # torque on the ideal machine
    nominal = tuned.get("nominal", {})
    if me in nominal and pd in nominal:
        a, b = nominal[me], nominal[pd]
        if _finite(a["peak_torque"]) and _finite(b["peak_torque"]):
            lines.append(f"On the ideal machine {PAPER_CONTROLLER} (tuned) needs a peak torque of "
                         f"{_num(a['peak_torque'])} N·m against {_num(b['peak_torque'])} N·m for {PAPER_BASELINE} "
                         f"(tuned), for a cost {_lower(_mean(a['mean_cost']), _mean(b['mean_cost']))}.")
    lines += _robust_lines(r)
    lines += _stability_lines(r)
    return lines


def _robust_lines(r: Mapping[str, Any]) -> list[str]:
    rob = r.get("robust_tuning") or {}
    rows = rob.get("rows") or []
    held = rob.get("held_out")
    if not rows or held is None:
        return []
    by = _by(rows)
    out = []
    for name in sorted({x["controller"] for x in rows if x["gains"] == "robust"}):
        rh, nh = by.get(held, {}).get(f"{name} (robust)"), by.get(held, {}).get(f"{name} (tuned)")
        rn, nn = by.get("nominal", {}).get(f"{name} (robust)"), by.get("nominal", {}).get(f"{name} (tuned)")
        if rh is None or nh is None:
            continue
        verdict = "beat" if _rank_key(rh) < _rank_key(nh) else ("match" if _rank_key(rh) == _rank_key(nh)
                                                                  else "do not beat")
        cv = (f"95 % CVaR {_num(rh['cvar95_cost'])} against {_num(nh['cvar95_cost'])} rad"
              if _finite(rh["cvar95_cost"]) or _finite(nh["cvar95_cost"])
              else "the 95 % CVaR of both is infinite (failures in the worst 5 %)")
        text = (f"Robust tuning of {name}: on held-out plants ({held}) the robust-tuned gains {verdict} the "
                f"nominal-tuned ones — {_outcome(rh)} against {_outcome(nh)}; {cv}")
        if rn is not None and nn is not None:
            diff = _mean(rn["mean_cost"]) - _mean(nn["mean_cost"])
            both = f"({_num(rn['mean_cost'])} against {_num(nn['mean_cost'])} rad)"
            if not math.isfinite(diff):
                text += f"; on the nominal plant: {_outcome(rn)} against {_outcome(nn)}"
            elif diff > 0:
                text += f"; on the nominal plant they give up {_num(diff)} rad of cost {both}"
            else:
                text += f"; on the nominal plant they give up nothing: {_num(-diff)} rad lower cost {both}"
        out.append(text + ".")
    return out


def _stability_lines(r: Mapping[str, Any]) -> list[str]:
    rows = [x for x in r.get("stability", []) if x["p_stable"] is not None]
    if not rows:
        return []
    off = [x for x in rows if abs((1.0 - x["p_stable"]) - x["failure_rate_same_plants"]) > 0.05]
    text = (f"The fast local stability check predicts the simulated failure rate on the same drawn plants within "
            f"5 points for {len(rows) - len(off)} of {len(rows)} gain sets")
    if off:
        text += "; it does not for " + "; ".join(
            f"{_label(x)} (P(stable) {_pct(x['p_stable'])}, failures {_pct(x['failure_rate_same_plants'])})"
            for x in off)
    return [text + "."]


# --------------------------------------------------------------------------- figures

def _grid(r: Mapping[str, Any], key: str) -> tuple[list[str], list[str], np.ndarray]:
    labels: list[str] = []
    for x in r["results"]:
        if _label(x) not in labels:
            labels.append(_label(x))
    scenarios = list(r["scenarios"])
    grid = np.full((len(labels), len(scenarios)), np.nan)
    for x in r["results"]:
        v = x[key]
        grid[labels.index(_label(x)), scenarios.index(x["scenario"])] = np.nan if v is None else float(v)
    return labels, scenarios, grid


def heatmap_figure(r: Mapping[str, Any]) -> Any:
    """Controllers × scenarios: mean cost (log colour) and failure rate, side by side."""
    from matplotlib.colors import LogNorm

    from ..plots import new_figure

    labels, scenarios, mean = _grid(r, "mean_cost")
    _, _, fail = _grid(r, "failure_rate")
    h = 1.0 + 0.42 * len(labels)
    fig, (a1, a2) = new_figure(1, 2, figsize=(4.0 + 1.3 * len(scenarios), h), layout="constrained")
    finite = mean[np.isfinite(mean) & (mean > 0)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (1.0, 10.0)
    saturated = hi > 5.0 * lo
    hi = min(hi, 5.0 * lo)  # the colour resolves the working controllers; larger values saturate
    cmap = _cmap("viridis").with_extremes(bad="#bbbbbb")
    im1 = a1.imshow(np.ma.masked_invalid(mean), aspect="auto", cmap=cmap,
                    norm=LogNorm(vmin=lo, vmax=max(hi, lo * 1.0001)))
    im2 = a2.imshow(fail, aspect="auto", cmap=_cmap("Reds"), vmin=0.0, vmax=1.0)
    for i in range(len(labels)):
        for j in range(len(scenarios)):
            m, f = mean[i, j], fail[i, j]
            txt = "fails" if not np.isfinite(m) else f"{m:.3g}"
            if np.isfinite(m) and f > 0:
                txt += f"\n{_short_pct(f)} fail"
            a1.text(j, i, txt, ha="center", va="center", fontsize=6.5,
                    color="black" if not np.isfinite(m) or m > math.sqrt(lo * hi) else "white")
            a2.text(j, i, _short_pct(f), ha="center", va="center", fontsize=7,
                    color="white" if f > 0.6 else "black")
    for ax, title in ((a1, "mean cost J of the episodes that did not fail (rad"
                           + (f"; colour saturates above {hi:.3g})" if saturated else ")")),
                      (a2, "failure rate (diverged, spinning, or not at the set point at the end)")):
        ax.set_xticks(range(len(scenarios)), scenarios, rotation=40, ha="right", fontsize=8)
        ax.set_yticks(range(len(labels)), labels if ax is a1 else [""] * len(labels), fontsize=8)
        ax.set_title(title, fontsize=9)
    fig.colorbar(im1, ax=a1, shrink=0.8)
    fig.colorbar(im2, ax=a2, shrink=0.8, format=lambda v, _p: f"{100 * v:.0f} %")
    return fig


def _short_pct(f: float) -> str:
    return f"{100 * f:.1f} %" if 0 < f < 0.01 or 0.99 < f < 1 else f"{100 * f:.0f} %"


def _cmap(name: str) -> Any:
    import matplotlib

    return matplotlib.colormaps[name].copy()


def bars_figure(r: Mapping[str, Any]) -> Any:
    """Per scenario, one bar per gain set: mean cost, whisker up to the 95 % CVaR (one axis, log scale)."""
    from matplotlib.patches import Patch

    from ..plots import new_figure

    labels, scenarios, mean = _grid(r, "mean_cost")
    _, _, cv = _grid(r, "cvar95_cost")
    rows = {_label(x): x for x in r["results"]}
    names = list(dict.fromkeys(rows[lb]["controller"] for lb in labels))
    color = {n: f"C{i % 10}" for i, n in enumerate(names)}
    n_sets = len(labels)
    width = 0.8 / max(n_sets, 1)
    fig, ax = new_figure(figsize=(max(8.0, 1.25 * len(scenarios) * max(n_sets, 6) / 8), 4.8))
    finite = mean[np.isfinite(mean)]
    lo = float(finite.min()) if finite.size else 1.0
    cfin = np.concatenate([finite, cv[np.isfinite(cv)]])
    top = float(cfin.max()) if cfin.size else 10.0
    for i, lb in enumerate(labels):
        row = rows[lb]
        tuned = row["gains"] == "tuned"
        xs = np.arange(len(scenarios)) - 0.4 + (i + 0.5) * width
        m, c = mean[i], cv[i]
        ok = np.isfinite(m)
        ax.bar(xs[ok], m[ok], width=width, color=color[row["controller"]], alpha=1.0 if tuned else 0.55,
               hatch=None if tuned else "//", edgecolor="black", linewidth=0.3)
        fin = ok & np.isfinite(c)
        ax.vlines(xs[fin], m[fin], np.maximum(c[fin], m[fin]), color="black", lw=0.8)
        ax.hlines(c[fin], xs[fin] - width / 3, xs[fin] + width / 3, color="black", lw=0.8)
        inf = ok & ~np.isfinite(c)
        ax.plot(xs[inf], np.full(int(inf.sum()), top * 2.5), linestyle="none", marker="^", markersize=3.5,
                color="black")
        ax.vlines(xs[inf], m[inf], np.full(int(inf.sum()), top * 2.5), color="black", lw=0.5, linestyles=":")
        ax.plot(xs[~ok], np.full(int((~ok).sum()), lo / 1.6), linestyle="none", marker="x", markersize=4,
                color="red")
    ax.set_yscale("log")
    ax.set_ylim(lo / 2.2, top * 5)
    ax.set_xticks(np.arange(len(scenarios)), scenarios, fontsize=9)
    for k in range(1, len(scenarios)):
        ax.axvline(k - 0.5, color="0.85", lw=0.8)
    ax.set_xlim(-0.5, len(scenarios) - 0.5)
    ax.set_ylabel("cost J (rad)")
    ax.grid(axis="y", alpha=0.3)
    handles = [Patch(facecolor=color[n], edgecolor="black", linewidth=0.3, label=n) for n in names]
    handles += [Patch(facecolor="white", edgecolor="black", hatch="//", label="published gains")]
    ax.legend(handles=handles, fontsize=7, ncol=min(len(handles), 7), loc="upper left")
    ax.set_title("mean cost of the episodes that did not fail (bars), 95 % CVaR (whiskers; ▲: failures in the "
                 "worst 5 %, CVaR infinite; ×: every episode failed)", fontsize=9)
    return fig


# --------------------------------------------------------------------------- Markdown

def summary_table(r: Mapping[str, Any], gains: str | None = "tuned") -> str:
    """Markdown table: one row per gain set, one column per scenario, ``mean (failures)``."""
    by = _by(r["results"], gains)
    scenarios = list(r["scenarios"])
    labels: list[str] = []
    for x in r["results"]:
        if (gains is None or x["gains"] == gains) and _label(x) not in labels:
            labels.append(_label(x))
    rows = []
    for lb in labels:
        cells = [lb]
        for sc in scenarios:
            x = by.get(sc, {}).get(lb)
            if x is None:
                cells.append("")
            elif float(x["failure_rate"]) >= 1.0:
                cells.append("fails")
            else:
                cells.append(_num(x["mean_cost"]) + (f" ({_pct(x['failure_rate'])})" if x["failure_rate"] else ""))
        rows.append(cells)
    return _table(["gain set", *scenarios], rows)


def _markdown(r: Mapping[str, Any]) -> str:
    from ..scenarios import SCENARIOS

    o = r["options"]
    lines: list[str] = []
    add = lines.append
    add("# flexjoint benchmark: the paper's fuzzy cascaded PD against its ablations and baselines\n")
    add(f"flexjoint {r['flexjoint_version']}, seed {o['seed']}{', quick run' if o['quick'] else ''}: every "
        f"gain set on every scenario, on the same episodes (common random numbers). Total time "
        f"{r['timing_s']['total']:.1f} s.\n")
    add("## 1. What the numbers say\n")
    for line in r["commentary"]:
        add(f"- {line}")
    add("")
    add("## 2. Controllers and how they were tuned\n")
    trows = []
    for name, info in r["tuning"].items():
        tuners = "; ".join(
            f"{t}: " + (f"refused ({v['refused'][:90]}…)" if "refused" in v else
                        f"{v['episodes']} episodes, best J {_num(v['best_cost'])} rad")
            for t, v in info.get("tuners", {}).items()) or "—"
        trows.append([name, info.get("note", "—"), info.get("source", "—"), tuners])
    add(_table(["controller", "tuning", "gains evaluated as 'tuned'", "studies"], trows) + "\n")
    add(f"Tuning conditions: the paper's (step reference, uniform ±10 rad/s² disturbance, nominal plant), "
        f"{o['budget']} episodes per stage; the fuzzy controllers' FLR bounds are tuned after pd-pd's gains "
        f"(stage 2), so they get two stages in total, as does every controller tuned in one study. Studies are "
        f"in `studies/` and resume on a rerun.\n")
    pub = {n: c["published"] for n, c in r["controllers"].items() if c["published"] is not None}
    if pub:
        add(f"Published gains (the paper's) are evaluated too for: {', '.join(pub)}.\n")
    if r.get("skipped"):
        add("Not benchmarked here: " + "; ".join(f"{n} ({why})" for n, why in r["skipped"].items()) + ".\n")
    add("## 3. Scenarios\n")
    srows = []
    for name, sc in r["scenarios"].items():
        effects = []
        if sc.get("randomize"):
            spec = sc["randomize"]
            pcts = {v[1] for v in spec.values() if v[0] == "pct"}
            effects.append(f"plant ±{_num(next(iter(pcts)))} %" if len(pcts) == 1 and len(spec) == 6
                           else "plant randomized")
        if any(sc["sensor_noise"]):
            effects.append("noise " + "/".join(_num(v, 2) for v in sc["sensor_noise"]))
        if sc["quantization"]:
            effects.append(f"encoder {sc['quantization']:.3g} rad")
        if sc["torque_limit"] is not None:
            effects.append(f"torque limit {_num(sc['torque_limit'])} N·m")
        if sc["slew_limit"] is not None:
            effects.append(f"slew-rate limit {_num(sc['slew_limit'])} N·m/s")
        if sc["delay"]:
            effects.append(f"input delay {sc['delay']} control period{'s' if sc['delay'] > 1 else ''}")
        if sc.get("model_scale") or sc.get("model_plant"):
            scale = sc.get("model_scale") or {}
            effects.append("model mismatch " + ", ".join(f"{k} ×{v:g}" for k, v in scale.items()))
        dist = (sc.get("disturbance") or {}).get("kind", "none")
        if dist != "none":
            effects.append(f"{dist} disturbance")
        srows.append([name, ", ".join(effects) or "ideal machine, no disturbance"])
    add(_table(["scenario", "effects"], srows) + "\n")
    names = [n for n in r["scenarios"] if n in SCENARIOS]
    add(f"Every value is in docs/scenarios.md ({', '.join(names)}). A scenario with randomness runs "
        f"{o['episodes']} episodes per gain set, the others one. An episode **fails** when it diverges, "
        f"costs more than leaving the plant uncontrolled (J₀ = {_num(o['failure_threshold'])} rad) or ends "
        f"more than {_num(o['failure_band'])} rad from the reference; the mean "
        f"cost is over the episodes that did not fail, the 95 % CVaR (mean of the worst 5 %) and the worst case "
        f"over all of them, a failure counting as infinite.\n")
    add("## 4. Heat map\n")
    add(f"![heat map]({r['figures']['heatmap']})\n")
    add("Mean cost J (rad) of the tuned gains, failure rate in parentheses:\n")
    add(summary_table(r, "tuned") + "\n")
    if any(x["gains"] == "published" for x in r["results"]):
        add("The paper's published gains:\n")
        add(summary_table(r, "published") + "\n")
    add("## 5. Per scenario: cost, risk, torque and energy\n")
    add(f"![bars]({r['figures']['bars']})\n")
    details = {(d["controller"], d["gains"], d["scenario"]): d for d in r["details"]}
    for sc in r["scenarios"]:
        add(f"### {sc}\n")
        rows = []
        for x in sorted((x for x in r["results"] if x["scenario"] == sc), key=_rank_key):
            d = details[(x["controller"], x["gains"], sc)]
            rows.append([_label(x), _num(x["mean_cost"]), _num(x["cvar95_cost"]), _num(x["worst_cost"]),
                         _pct(x["failure_rate"]), _num(x["peak_torque"]), _num(d["mean_effort"]),
                         _num(d["mean_energy"]), str(x["episodes"])])
        add(_table(["gain set", "mean J (rad)", "CVaR95 J", "worst J", "failures", "peak torque (N·m)",
                    "∫u² dt (N²m²s)", "energy (J)", "episodes"], rows) + "\n")
    add("## 6. Monte Carlo over randomized plants and local stability\n")
    add(f"On the `randomized` scenario ({o['episodes']} plants drawn ±20 %, the controller keeping the nominal "
        f"model) the fast sampled-data stability check (the spectral radius of the linearized one-period map, "
        f"flexjoint.analysis.spectral_radius_batch for the paper's controllers; \"n/a\" for a family without a "
        f"check) is run on the first {o['stability_plants']} plants, with the controller knowing each plant. "
        f"P(stable) beside the simulated failure rate on the same plants:\n")
    rows = []
    for x in r["stability"]:
        ci = x["p_stable_interval"]
        rows.append([_label(x), "n/a" if x["p_stable"] is None else
                     f"{_pct(x['p_stable'])} [{_pct(ci[0])}, {_pct(ci[1])}]",
                     _pct(x["failure_rate_same_plants"]), _pct(x["failure_rate"]),
                     str(x.get("stable_but_failed", "n/a")), str(x.get("unstable_but_ok", "n/a"))])
    add(_table(["gain set", "P(locally stable) [95 % CI]", "failures, same plants", f"failures, all {o['episodes']}",
                "stable but failed", "unstable but did not fail"], rows) + "\n")
    per = r["timing_s"]["evaluation_per_scenario"].get("randomized")
    if per is not None:
        n_sets = len({_label(x) for x in r["results"]})
        add(f"The Monte Carlo of the randomized scenario ran {n_sets} × {o['episodes']} episodes in {per:.2f} s "
            f"({per / max(n_sets, 1):.2f} s per gain set).\n")
    rob = r.get("robust_tuning") or {}
    if rob.get("rows"):
        add("## 7. Robust against nominal tuning\n")
        add(f"Robust tuning scores each candidate by its mean cost over {rob['repeats']} plants drawn ±20 % "
            f"(with the uniform disturbance), the same plants for every candidate (common random numbers); "
            f"nominal tuning uses the nominal plant. Both are evaluated on held-out plants "
            f"(`{rob['held_out']}`: evaluation seeds independent of the tuning seeds) and on the nominal plant.\n")
        for line in _robust_lines(r):
            add(f"- {line}")
        add("")
        rows = []
        for x in rob["rows"]:
            rows.append([_label(x).replace("(tuned)", "(nominal-tuned)").replace("(robust)", "(robust-tuned)"),
                         x["scenario"], _num(x["mean_cost"]), _num(x["cvar95_cost"]), _num(x["worst_cost"]),
                         _pct(x["failure_rate"]), str(x["episodes"])])
        add(_table(["gain set", "scenario", "mean J", "CVaR95 J", "worst J", "failures", "episodes"], rows) + "\n")
    add("## Reproducing\n")
    t = r["timing_s"]
    add(f"`flexjoint benchmark --seed {o['seed']}{' --quick' if o['quick'] else ''} --output DIR` regenerates "
        f"every number (tuning {t['tuning']:.1f} s, evaluation {t['evaluation']:.1f} s, stability "
        f"{t['stability']:.1f} s here). `results.json` holds every number of this report; `results.csv` the "
        f"per-scenario table.\n")
    return "\n".join(lines) + "\n"


def reproduce_section(directory: Path, name: str = "benchmark") -> str:
    """The ``reproduce`` report's benchmark section (Markdown).

    With ``directory/name/results.json`` present (``flexjoint benchmark --output
    DIR/benchmark``), its summary table of tuned gains and a link to its report; otherwise
    how to make one.
    """
    path = Path(directory) / name / "results.json"
    head = "## Benchmark: classical baselines and real-machine effects\n\n"
    try:
        r = json.loads(path.read_text(encoding="utf-8"))
        table = summary_table(r, "tuned")
    except (OSError, ValueError, KeyError, TypeError):
        return (head + f"`flexjoint benchmark --output {name}` (run inside this folder's parent: "
                f"`--output DIR/{name}`) tunes every controller with the same tuner and budget and compares "
                "them on every real-machine scenario (docs/benchmark.md); rerun reproduce afterwards and its "
                "summary table appears here.\n")
    lines = [head, f"From [{name}/report.md]({name}/report.md) (flexjoint {r.get('flexjoint_version', '?')}, seed "
             f"{r.get('options', {}).get('seed', '?')}): mean cost J (rad) of the tuned gains per scenario, "
             "failure rate in parentheses.\n", table, ""]
    lines += [f"- {line}" for line in r.get("commentary", [])[:2]]
    return "\n".join(lines) + "\n"


def _write_csv(path: Path, r: Mapping[str, Any]) -> None:
    details = {(d["controller"], d["gains"], d["scenario"]): d for d in r["details"]}
    extra = ("divergence_rate", "max_peak_torque", "mean_effort", "mean_energy")
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        keys = list(r["results"][0]) if r["results"] else []
        w.writerow([*keys, *extra])
        for x in r["results"]:
            d = details[(x["controller"], x["gains"], x["scenario"])]
            w.writerow([_cell(x[k]) for k in keys] + [_cell(d[k]) for k in extra])


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else ("-inf" if v < 0 else "nan"))
    return v


def write_outputs(out: Any, r: dict[str, Any], t_start: float) -> None:
    """Write the output set (report, figures, CSV, JSON) into ``out`` (an open OutputSet)."""
    from ..cli import strict_json
    from ..plots import write_figure

    r["commentary"] = commentary(r)
    r["figures"] = {"heatmap": "heatmap.png", "bars": "bars.png"}
    t0 = time.perf_counter()
    with out:
        hm = heatmap_figure(r)
        write_figure(hm, out.path("heatmap.png"), "png")
        write_figure(hm, out.path("heatmap.svg"), "svg")
        bars = bars_figure(r)
        write_figure(bars, out.path("bars.png"), "png")
        write_figure(bars, out.path("bars.svg"), "svg")
        _write_csv(out.path("results.csv"), r)
        r["timing_s"]["figures"] = time.perf_counter() - t0
        r["timing_s"]["total"] = time.perf_counter() - t_start
        out.path("report.md").write_text(_markdown(r), encoding="utf-8")
        out.path("results.json").write_text(json.dumps(json.loads(strict_json(r)), indent=2) + "\n",
                                            encoding="utf-8")
