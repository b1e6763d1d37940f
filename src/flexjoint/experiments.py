"""``flexjoint reproduce``: every figure and table of the paper, and better tuning.

What it computes is described in ``docs/method.md`` (§7). The pipeline:

1. tunes every controller with the paper's protocol (``--tuner paper``: stage 1 pd-pd,
   stage 2 FLR bounds, ablations fuzzy-pd / pd-fuzzy, single-pd) and again with
   flexjoint's default tuner; studies are SQLite files under ``DIR/studies`` so a
   rerun resumes instead of recomputing. The tuning runs in worker processes driven
   from a background thread, and everything that needs only the published values —
   their evaluation, analysis, figures, the side-by-side comparison with the paper's
   printed numbers, the sensitivity to conventions, the integrator artefact and the
   regions of attraction — is computed meanwhile, so the run ends shortly after the
   paper tuner's stage 1 → stage 2 chain;
2. evaluates three parameter sets side by side — the paper's published values, the
   paper's protocol as reproduced here, and flexjoint's tuning — without disturbance
   and under the paper's uniform disturbance (common random numbers: every set sees
   the same seeds);
3. writes the figures (PNG and SVG), the tables (CSV, and Markdown in the report),
   ``report.md`` and ``results.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from ._validate import check_count, path_arg
from .controllers import CONTROLLERS, ControllerSpec, paper_preset
from .disturbances import Disturbance
from .errors import ConfigError
from .plant import PlantParams
from .simulate import MAX_SEED, Trajectory, simulate, simulate_batch

__all__ = ["ReproduceOptions", "add_reproduce_arguments", "reproduce", "run_reproduce"]

#: Parameter-set keys, in report order.
SETS: tuple[str, ...] = ("published", "paper_protocol", "flexjoint")
SET_TITLES = {
    "published": "paper (published values)",
    "paper_protocol": "paper protocol (reproduced here)",
    "flexjoint": "flexjoint tuning",
}
VARIANTS: tuple[str, ...] = ("pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")


@dataclass(frozen=True)
class ReproduceOptions:
    """Options of :func:`reproduce`.

    Parameters
    ----------
    output : Path
        Output directory.
    quick : bool
        Small budgets (CI and smoke tests).
    seed : int
        Master seed: tuning studies and evaluation disturbances derive from it.
    budget : int, optional
        Episodes per tuning stage (default 150, or 30 with ``quick``).
    eval_seeds : int, optional
        Disturbance seeds per evaluation (default 20, or 4 with ``quick``).
    tuning_disturbance : str
        Disturbance during tuning: ``uniform`` (the paper's, default) or ``none``.
    progress : bool
        Show progress on standard error.
    """

    output: Path = Path("flexjoint-results")
    quick: bool = False
    seed: int = 0
    budget: int | None = None
    eval_seeds: int | None = None
    tuning_disturbance: str = "uniform"
    progress: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ConfigError(f"--seed must be an integer in [0, 2**63 - 1], got {self.seed!r}")
        from .tuning.objective import MAX_BUDGET

        for name in ("budget", "eval_seeds"):
            v = getattr(self, name)
            if v is not None:
                check_count(name, v, MAX_BUDGET, ConfigError)
        if self.tuning_disturbance not in ("none", "uniform"):
            raise ConfigError("tuning disturbance must be 'none' or 'uniform'")

    @property
    def stage_budget(self) -> int:
        """Episodes per tuning stage."""
        return self.budget or (30 if self.quick else 150)

    @property
    def n_eval_seeds(self) -> int:
        """Disturbance seeds per evaluation."""
        return self.eval_seeds or (4 if self.quick else 20)


@dataclass
class _Run:
    """Mutable collector of what a reproduce run writes."""

    out: Path
    files: list[Path] = field(default_factory=list)
    results: dict[str, Any] = field(default_factory=dict)
    log: Callable[[str], None] = print

    def fig(self, paths: Sequence[Path]) -> str:
        self.files.extend(paths)
        return paths[0].name

    def table(self, name: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> Path:
        path = self.out / f"{name}.csv"
        with path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for row in rows:
                w.writerow([_csv_cell(v) for v in row])
        self.files.append(path)
        return path


def _csv_cell(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else ("-inf" if v < 0 else "nan"))
    return v


def _eval_seeds(seed: int, n: int) -> list[int]:
    """Evaluation disturbance seeds, derived from the master seed (disjoint from tuning's)."""
    ss = np.random.SeedSequence([seed, 0x45564C])  # "EVL"
    return [int(s) & MAX_SEED for s in ss.generate_state(n, dtype=np.uint64)]


# --------------------------------------------------------------------------- tuning


class _TuningJob:
    """:func:`flexjoint.tuning.pipelines.tune_protocols` running in a background thread.

    The thread only drives the worker processes (it waits on them), so this process
    stays free for the work that needs no tuned values. :meth:`result` joins it and
    re-raises whatever it raised; a Ctrl-C reaches the workers as well (they save
    their studies) and, once they have stopped, comes out of :meth:`result`.
    """

    def __init__(self, target: Callable[[], dict[str, Any]]) -> None:
        self._target = target
        self._value: dict[str, Any] | None = None
        self._error: BaseException | None = None
        self.wall_time_s = math.nan  # of the tuning itself
        self._thread = threading.Thread(target=self._run, name="flexjoint-reproduce-tuning", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0 = time.perf_counter()
        try:
            self._value = self._target()
        except BaseException as exc:  # handed to the main thread by result()/check()
            self._error = exc
        finally:
            self.wall_time_s = time.perf_counter() - t0

    def check(self) -> None:
        """Raise the tuning's error now if it has already failed."""
        if not self._thread.is_alive() and self._error is not None:
            raise self._error

    def wait(self) -> None:
        """Wait for the thread, even across a Ctrl-C (the workers are stopping too)."""
        interrupted = False
        while self._thread.is_alive():
            try:
                self._thread.join(0.2)
            except KeyboardInterrupt:
                interrupted = True
        if interrupted:
            raise KeyboardInterrupt

    def result(self) -> dict[str, Any]:
        """The tuners' protocol results (joins the thread; re-raises its error)."""
        self.wait()
        if self._error is not None:
            raise self._error
        return cast(dict[str, Any], self._value)  # the thread ended without error: it set the value


def _tune(opts: ReproduceOptions, run: _Run) -> _TuningJob:
    """Start the paper protocol with each tuner, all studies in one pool; return the running job."""
    from .tuning import DEFAULT_TUNER
    from .tuning.pipelines import default_workers, tune_protocols

    tuners = ["paper"] + ([DEFAULT_TUNER] if DEFAULT_TUNER != "paper" else [])
    workers = default_workers()
    run.log(f"[reproduce] tuning with {' and '.join(repr(t) for t in tuners)} "
            f"({opts.stage_budget} episodes per stage, {workers} worker processes) in the background …")

    def target() -> dict[str, Any]:
        out = tune_protocols(
            tuners, seed=opts.seed, budget=opts.stage_budget, disturbance=opts.tuning_disturbance,
            study_dirs={t: run.out / "studies" / t for t in tuners}, progress=opts.progress,
            parallel=True, workers=workers, elsewhere="another --output directory",
        )
        if any(res.interrupted for res in out.values()):
            raise KeyboardInterrupt
        for tuner, res in out.items():
            run.log(f"[reproduce]   {tuner}: last study done after {res.wall_time_s:.1f} s "
                    f"(simulation {res.sim_time_s:.1f} s, tuner {res.tuner_time_s:.1f} s, summed over studies)")
        return dict(out)

    return _TuningJob(target)


# --------------------------------------------------------------------------- evaluation


def _evaluate(specs: dict[str, ControllerSpec], seeds: list[int],
              names: Sequence[str] = CONTROLLERS) -> dict[str, dict[str, Any]]:
    """Costs and step metrics of each controller of one parameter set (rows ``names`` of ``specs``)."""
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        spec = specs[name]
        step = simulate(spec)
        sine = simulate(spec, reference="sine")
        noisy = simulate_batch(spec, seeds=np.array(seeds), disturbance="uniform", parallel=False)
        noisy_sine = simulate_batch(spec, seeds=np.array(seeds), disturbance="uniform", reference="sine",
                                    parallel=False)
        finite = noisy.cost[np.isfinite(noisy.cost)]
        finite_sine = noisy_sine.cost[np.isfinite(noisy_sine.cost)]
        out[name] = {
            "cost_step": step.cost,
            "cost_sine": sine.cost,
            "cost_step_uniform_mean": float(noisy.cost.mean()),
            "cost_step_uniform": [float(c) for c in noisy.cost],
            "cost_step_uniform_std": float(finite.std()) if finite.size else math.nan,
            "cost_sine_uniform_mean": float(noisy_sine.cost.mean()),
            "cost_sine_uniform_std": float(finite_sine.std()) if finite_sine.size else math.nan,
            "diverged_uniform": int(noisy.diverged.sum()),
            **{f"step_{k}": v for k, v in step.metrics.to_dict().items() if k not in ("cost", "diverged")},
            "diverged": step.diverged,
            "gains": spec.to_mapping(),
        }
    return out


def _all_specs_published() -> dict[str, ControllerSpec]:
    return {name: paper_preset(name) for name in CONTROLLERS}


#: Interval type-2 rows of the ablation (docs/type2.md): the fuzzy variants with the paper's FLR
#: bounds and the default footprint, Karnik–Mendel and Nie–Tan; evaluated, not tuned.
IT2_ROWS: tuple[str, ...] = tuple(f"{n}/it2-{tr}" for n in ("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")
                                  for tr in ("km", "nt"))


def _it2_specs_published() -> dict[str, ControllerSpec]:
    from .fuzzy_it2 import Footprint

    out = {}
    for row in IT2_ROWS:
        name, kind = row.split("/")
        out[row] = paper_preset(name).with_footprint(Footprint(type_reduction=kind.split("-")[1]))
    return out


# --------------------------------------------------------------------------- figures


_SIGNALS = (
    ("x1", "link angle $x_1$ (rad)", "x1 and reference", True),
    ("e1", "link-angle error $e_1$ (rad)", "x1 error", False),
    ("x3", "motor angle $x_3$ (rad)", "x3 (motor angle)", False),
    ("x3d", "motor-angle reference $x_{3d}$ (rad)", "x3 reference (x3d)", False),
    ("u", "torque u (N·m)", "torque", False),
)


def _tracking_figures(run: _Run, kind: str, specs: dict[str, ControllerSpec], seed: int) -> dict[str, str]:
    """The six tracking plots of one reference, fuzzyPD vs PD (``docs/method.md`` §7)."""
    from .plots import plot_comparison, pyplot, save_figure

    dist = Disturbance("uniform")
    trajs = [simulate(specs[n], reference=kind, disturbance=dist, seed=seed) for n in ("fuzzy-fuzzy", "pd-pd")]
    names = {}
    ref_title = "step (the paper's square wave)" if kind == "step" else "sine"
    for sig, ylabel, title, with_ref in _SIGNALS:
        names[sig] = run.fig(plot_comparison(
            trajs, sig, run.out / f"{kind}_{sig}", ylabel=ylabel, reference=with_ref,
            title=f"{ref_title}: {title}, uniform disturbance (seed {seed})",
            formats=("png", "svg"),
        ))
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    tr = trajs[0]
    for key, lab in (("dkp1", r"$\Delta k_{p1}$"), ("dkd1", r"$\Delta k_{d1}$"),
                     ("dkp2", r"$\Delta k_{p2}$"), ("dkd2", r"$\Delta k_{d2}$")):
        ax.step(tr.t_control, tr.signals[key], where="post", label=lab)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("FLR output (gain adjustment)")
    ax.set_title(f"{ref_title}: fuzzyPD regulator outputs")
    ax.grid(alpha=0.3)
    ax.legend(ncol=4, fontsize="small")
    names["flr"] = run.fig(save_figure(fig, run.out / f"{kind}_flr", ("png", "svg")))
    return names


#: The single-PD study on the machine's map: exact zero-order-hold integrator, so safe-bo
#: certifies on the exact ZOH map; margin 0 because no single-PD pair of the box has a
#: ZOH spectral radius below 0.95 (docs/stability.md §3).
SINGLE_PD_EXACT_OPTIONS: dict[str, Any] = {"margin": 0.0}


def _single_pd_exact(opts: ReproduceOptions, run: _Run) -> dict[str, Any]:
    """Tune the single PD with the exact integrator (safe-bo certifying on the exact ZOH map)."""
    from .simulate import SimConfig
    from .tuning import Study, default_space
    from .tuning.safe import NoCertifiedGainsError

    path = run.out / "studies" / "safe-bo" / "single-pd_exact.sqlite"
    path.parent.mkdir(parents=True, exist_ok=True)
    run.log("[reproduce] single PD on the exact zero-order-hold loop (safe-bo, exact integrator) …")
    try:
        with Study(path, default_space("single-pd"), tuner="safe-bo", seed=opts.seed,
                   budget=opts.stage_budget, disturbance=opts.tuning_disturbance,
                   config=SimConfig(integrator="exact"), tuner_options=SINGLE_PD_EXACT_OPTIONS,
                   elsewhere="another --output directory") as st:
            res = st.run(progress=False)
    except NoCertifiedGainsError as exc:
        return {"tuned": False, "reason": str(exc), "options": dict(SINGLE_PD_EXACT_OPTIONS)}
    if res.interrupted:
        raise KeyboardInterrupt
    out: dict[str, Any] = {"tuned": res.best_spec is not None, "options": dict(SINGLE_PD_EXACT_OPTIONS),
                           "study": _stage_summary(res)}
    if res.best_spec is None:
        out["reason"] = f"all {res.episodes} episodes diverged"
    else:
        out["spec"] = res.best_spec
    return out


def _single_pd_box(n_kp: int = 151, n_kd: int = 61) -> dict[str, Any]:
    """Spectral radii of the single-PD loop on a grid of the paper's box, both maps."""
    from .analysis import spectral_radius_batch
    from .controllers import GAIN_FIELDS
    from .tuning import default_space

    space = default_space("single-pd")
    (kp_lo, kd_lo), (kp_hi, kd_hi) = space.lower, space.upper
    kp, kd = np.meshgrid(np.linspace(kp_lo, kp_hi, n_kp), np.linspace(kd_lo, kd_hi, n_kd), indexing="ij")
    g = np.zeros((kp.size, len(GAIN_FIELDS)))
    g[:, GAIN_FIELDS.index("kp")], g[:, GAIN_FIELDS.index("kd")] = kp.ravel(), kd.ravel()
    out: dict[str, Any] = {"grid": [n_kp, n_kd]}
    for method in ("euler", "zoh"):
        rho = spectral_radius_batch("single-pd", g, method=method)
        i = int(np.argmin(rho))
        out[method] = {"stable_fraction": float(np.mean(rho < 1.0)), "min_spectral_radius": float(rho[i]),
                       "argmin": {"kp": float(kp.ravel()[i]), "kd": float(kd.ravel()[i])}}
    return out


def _single_pd_row(spec: ControllerSpec) -> dict[str, Any]:
    """One single-PD gain pair: spectral radii of both maps, an Euler and an exact episode."""
    from .analysis import spectral_radius_batch
    from .simulate import SimConfig

    g = spec.to_array()
    row: dict[str, Any] = {"kp": spec.kp, "kd": spec.kd,
                           "spectral_radius_euler": float(spectral_radius_batch("single-pd", g, method="euler")[0]),
                           "spectral_radius_zoh": float(spectral_radius_batch("single-pd", g, method="zoh")[0])}
    for key, cfg in (("euler", None), ("exact", SimConfig(integrator="exact"))):
        tr = simulate(spec, config=cfg)
        row[key] = {"diverged": tr.diverged, "cost": tr.cost,
                    "diverged_at_s": float(tr.t[-1]) if tr.diverged else None}
    return row


def _single_pd_figure(
    run: _Run, specs: dict[str, dict[str, ControllerSpec]], exact: ControllerSpec | None = None,
) -> tuple[str, dict[str, Any]]:
    from .plots import pyplot, save_figure
    from .simulate import SimConfig

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    info: dict[str, Any] = {}
    for i, (key, group) in enumerate(specs.items()):
        tr = simulate(group["single-pd"])
        lab = f"{SET_TITLES[key]} (kp={tr.controller.kp:.4g}, kd={tr.controller.kd:.4g})"
        if tr.diverged:
            lab += f", diverged at t = {tr.t[-1]:.2f} s"
        ax.plot(tr.t, np.clip(tr.states[:, 0], -3, 3), color=f"C{i}", label=lab)
        info[key] = {"diverged": tr.diverged, "cost": tr.cost,
                     "diverged_at_s": float(tr.t[-1]) if tr.diverged else None,
                     "settling_time_s": tr.metrics.settling_time_s, "final_error": tr.metrics.final_error,
                     **_single_pd_row(group["single-pd"])}
    if exact is not None:
        tr = simulate(exact, config=SimConfig(integrator="exact"))
        lab = (f"flexjoint, exact ZOH (kp={tr.controller.kp:.4g}, kd={tr.controller.kd:.4g}), "
               "exact integrator" + (f", diverged at t = {tr.t[-1]:.2f} s" if tr.diverged else ""))
        ax.plot(tr.t, np.clip(tr.states[:, 0], -3, 3), color=f"C{len(specs)}", ls="-.", label=lab)
    ax.axhline(1.0, color="k", ls="--", lw=1, label="reference")
    ax.set_ylim(-3.2, 3.2)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("link angle $x_1$ (rad), clipped to ±3")
    ax.set_title("single PD (ablation baseline), step reference, no disturbance"
                 + ("; Euler unless marked exact" if exact is not None else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return run.fig(save_figure(fig, run.out / "single_pd", ("png", "svg"))), info


def _ablation_figure(run: _Run, specs: dict[str, ControllerSpec], seed: int) -> str:
    from .plots import plot_comparison

    trajs = [simulate(specs[n], disturbance="uniform", seed=seed) for n in VARIANTS]
    return run.fig(plot_comparison(
        trajs, "x1", run.out / "ablation_x1", ylabel="link angle $x_1$ (rad)", reference=True,
        title=f"ablation: the four cascaded variants, uniform disturbance (seed {seed})",
        formats=("png", "svg"),
    ))


def _better_tuning_figure(run: _Run, specs: dict[str, dict[str, ControllerSpec]]) -> str:
    from .plots import plot_comparison

    trajs: list[Trajectory] = []
    labels = []
    for key, group in specs.items():
        for n in ("pd-pd", "fuzzy-fuzzy"):
            trajs.append(simulate(group[n]))
            labels.append(f"{'fuzzyPD' if n == 'fuzzy-fuzzy' else 'PD'} — {SET_TITLES[key]}")
    return run.fig(plot_comparison(
        trajs, "x1", run.out / "better_tuning_x1", ylabel="link angle $x_1$ (rad)", reference=True,
        labels=labels,
        title="step response without disturbance (first 2 s of 10): published vs reproduced vs flexjoint",
        formats=("png", "svg"), xlim=(0.0, 2.0),
    ))


def _fuzzy_figures(run: _Run) -> dict[str, str]:
    from .fuzzy import DE_DOMAIN, E_DOMAIN, KD_RULES, KP_RULES
    from .plots import plot_membership, plot_membership_it2, plot_rule_table

    return {
        "membership_it2": run.fig(plot_membership_it2(run.out / "membership_it2", formats=("png", "svg"))),
        "membership_e": run.fig(plot_membership(
            E_DOMAIN, run.out / "membership_e", xlabel="angle error e (rad)",
            title="membership functions of e1, e3", formats=("png", "svg"))),
        "membership_de": run.fig(plot_membership(
            DE_DOMAIN, run.out / "membership_de", xlabel="velocity error de (rad/s)",
            title="membership functions of e2, e4", formats=("png", "svg"))),
        "rules_kp": run.fig(plot_rule_table(KP_RULES, run.out / "rules_kp", title="rule table for Δkp",
                                            formats=("png", "svg"))),
        "rules_kd": run.fig(plot_rule_table(KD_RULES, run.out / "rules_kd", title="rule table for Δkd",
                                            formats=("png", "svg"))),
    }


# --------------------------------------------------------------------------- analysis


def _stability(specs: dict[str, dict[str, ControllerSpec]]) -> dict[str, Any]:
    from .analysis import analyze, analyze_to_json

    out: dict[str, Any] = {}
    for key, group in specs.items():
        out[key] = {n: analyze_to_json(analyze(group[n])) for n in ("pd-pd", "fuzzy-fuzzy")}
    return out


# --------------------------------------------------------------------------- main


def reproduce(opts: ReproduceOptions, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the whole reproduction; return the ``results.json`` content.

    Writes every figure and table into ``opts.output`` with ``report.md`` and
    ``results.json``. The tuning runs in worker processes while this process computes
    everything that depends only on the published values; what needs the tuned values
    comes after the tuning.
    """
    from .cli import prepare_output_dir

    # Everything reproduce writes in DIR: a symbolic link there is replaced, not followed.
    out = prepare_output_dir(opts.output, ("*.csv", "*.png", "*.svg", "report.md", "results.json", "studies/"))
    run = _Run(out=out, log=log or (lambda s: print(s, file=sys.stderr)))
    t_start = time.perf_counter()
    seeds = _eval_seeds(opts.seed, opts.n_eval_seeds)
    fig_seed = seeds[0]

    job = _tune(opts, run)
    try:
        published = _all_specs_published()
        run.log("[reproduce] published values: evaluation, analysis, figures, comparison with the paper …")
        ev_published = _evaluate(published, seeds)
        ev_it2 = _evaluate(_it2_specs_published(), seeds, IT2_ROWS)
        job.check()
        stab_published = _stability({"published": published})["published"]
        figures: dict[str, Any] = {}
        figures["step"] = _tracking_figures(run, "step", published, fig_seed)
        figures["sine"] = _tracking_figures(run, "sine", published, fig_seed)
        figures["ablation"] = _ablation_figure(run, published, fig_seed)
        figures["fuzzy"] = _fuzzy_figures(run)
        job.check()
        paper_part = _paper_sections(run, opts, seeds)
        figures.update(paper_part.pop("figures"))
        job.check()
        conservatism = _certificate_conservatism(run, opts, published)
        t_overlap = time.perf_counter() - t_start
        run.log(f"[reproduce]   published-value work done after {t_overlap:.1f} s; waiting for the tuning …")
        protocol = job.result()
    except BaseException:
        job.wait()  # let the workers save their studies before the error or Ctrl-C goes up
        raise
    from .tuning import DEFAULT_TUNER

    t_tuned = time.perf_counter()
    t_tune = job.wall_time_s
    run.log(f"[reproduce]   tuning done in {t_tune:.1f} s")
    specs: dict[str, dict[str, ControllerSpec]] = {
        "published": published,
        "paper_protocol": dict(protocol["paper"].specs),
        "flexjoint": dict(protocol[DEFAULT_TUNER].specs),
    }
    # A safe tuner refuses a box without certified-stable gains (single PD: none exists in
    # the simulated loop); that column then shows the paper protocol's gains, flagged.
    not_tuned = {}
    for name in CONTROLLERS:
        if name not in specs["flexjoint"]:
            specs["flexjoint"][name] = specs["paper_protocol"][name]
            not_tuned[name] = next(iter(protocol[DEFAULT_TUNER].skipped.values()), "not tuned")
    run.log("[reproduce] tuned values: evaluation, analysis, figures …")
    evaluation = {"published": ev_published,
                  **{key: _evaluate(specs[key], seeds) for key in ("paper_protocol", "flexjoint")}}
    stability = {"published": stab_published,
                 **_stability({key: specs[key] for key in ("paper_protocol", "flexjoint")})}
    single_exact = _single_pd_exact(opts, run)
    run.log("[reproduce] stability certificate …")
    from .analysis.certificate import certificate_section

    certificate = certificate_section(specs, quick=opts.quick).data
    figures["convergence"] = _convergence_figures(run, protocol)
    figures["single_pd"], single_info = _single_pd_figure(run, specs, single_exact.get("spec"))
    figures["better_tuning"] = _better_tuning_figure(run, specs)
    studies = {t: _study_summary(r) for t, r in protocol.items()}
    from .paper import tuning_comparison

    tuning_rows = tuning_comparison(studies.get("paper"), evaluation["paper_protocol"])
    rows = paper_part.pop("rows") + tuning_rows
    chain = [studies.get("paper", {}).get("stages", {}).get(s, {}).get("wall_time_s") for s in ("stage1", "stage2")]
    results: dict[str, Any] = {
        "options": {
            "quick": opts.quick, "seed": opts.seed, "budget": opts.stage_budget,
            "eval_seeds": seeds, "figure_seed": fig_seed,
            "tuning_disturbance": opts.tuning_disturbance,
            "tuners": {"paper_protocol": "paper", "flexjoint": DEFAULT_TUNER},
        },
        "tuned_values": {key: {n: group[n].to_mapping() for n in CONTROLLERS} for key, group in specs.items()},
        "studies": studies,
        "evaluation": evaluation,
        "it2_ablation": ev_it2,
        "stability": stability,
        "certificate": certificate,
        "certificate_conservatism": conservatism,
        "fuzzy_vs_pd": _fuzzy_vs_pd(evaluation, specs, protocol, opts),
        "single_pd": single_info,
        "single_pd_exact": {
            **{k: v for k, v in single_exact.items() if k != "spec"},
            **({"row": _single_pd_row(single_exact["spec"])} if "spec" in single_exact else {}),
            "box": _single_pd_box(),
        },
        "flexjoint_not_tuned": not_tuned,
        "paper_comparison": [r.to_dict() for r in rows],
        "paper_comparison_trace": [r.trace() for r in rows],
        **paper_part,
        "figures": figures,
        "timing_s": {
            "tuning": t_tune, "published_work": t_overlap,
            "paper_chain": sum(c for c in chain if c is not None) if all(c is not None for c in chain) else None,
        },
    }
    _write_tables(run, results)
    from .report import write_report

    results["timing_s"]["after_tuning"] = time.perf_counter() - t_tuned
    results["timing_s"]["total"] = time.perf_counter() - t_start
    report_path = write_report(run.out, results)
    run.files.append(report_path)
    results_path = run.out / "results.json"
    from .cli import strict_json

    results_path.write_text(json.dumps(json.loads(strict_json(results)), indent=2) + "\n", encoding="utf-8")
    run.log(f"[reproduce] done in {results['timing_s']['total']:.1f} s; report: {report_path}")
    return results


CONSERVATISM_SETS = 200
"""Random FLR bound sets of the report's conservatism study (``QUICK_CONSERVATISM_SETS`` with ``--quick``)."""
QUICK_CONSERVATISM_SETS = 20


def _certificate_conservatism(
    run: _Run, opts: ReproduceOptions, published: dict[str, ControllerSpec],
) -> dict[str, Any]:
    """The reduced conservatism study of the certificates around the published PD gains (published values only)."""
    from .analysis.conservatism import conservatism_section

    n = QUICK_CONSERVATISM_SETS if opts.quick else CONSERVATISM_SETS
    run.log(f"[reproduce] conservatism of the stability certificates ({n} random bound sets) …")
    pd = published["pd-pd"]
    return conservatism_section({g: getattr(pd, g) for g in ("kp1", "kd1", "kp2", "kd2")}, n,
                                [opts.seed, 0x434552],  # "CER"
                                source="the paper's published cascaded-PD gains",
                                parameter_dependent=not opts.quick)  # --quick: its first LMI build is ~4 s of CPU


def _paper_sections(run: _Run, opts: ReproduceOptions, seeds: list[int]) -> dict[str, Any]:
    """The sections about the paper's own numbers, from the published values only.

    Sensitivity of the four costs to the conventions, the Euler artefact (free
    oscillation and closed-loop costs per integrator), the regions of attraction, and
    the side-by-side rows (all but the tuning claims). Returns the ``results.json``
    entries, with ``"rows"`` (:class:`flexjoint.paper.ComparisonRow`) and ``"figures"``.
    """
    from .artefact import INTEGRATORS_SHOWN, free_oscillation, integrator_costs, plot_free_oscillation
    from .paper import ComparisonInputs, paper_comparison
    from .sensitivity import convention_sensitivity, plot_sensitivity

    sens = convention_sensitivity(seeds)
    figures = {"conventions": run.fig(plot_sensitivity(sens, run.out / "conventions"))}
    free = [free_oscillation(i) for i in INTEGRATORS_SHOWN]
    damped = [free_oscillation(i, mu=PlantParams().mu) for i in INTEGRATORS_SHOWN]
    figures["integrators"] = run.fig(plot_free_oscillation(free, run.out / "integrator_free_oscillation"))
    roa, figures["roa"] = _roa_figure(run, 60 if opts.quick else 200)
    rows = paper_comparison(ComparisonInputs(eval_seeds=seeds, sensitivity=sens))
    return {
        "rows": rows,
        "figures": figures,
        "conventions": sens.to_dict(),
        "integrators": {
            "free_oscillation": [r.to_dict() for r in free],
            "free_oscillation_with_friction": [r.to_dict() for r in damped],
            "closed_loop_costs": integrator_costs(),
        },
        "region_of_attraction": roa,
    }


def _roa_figure(run: _Run, n: int) -> tuple[dict[str, Any], str]:
    """Regions of attraction (link angle × link velocity) of the published pd-pd and fuzzy-fuzzy."""
    from .analysis import plot_regions, region_of_attraction
    from .sensitivity import save_figure

    regions = [region_of_attraction(paper_preset(name), axes=("x1", "x2"), n=n, parallel=False)
               for name in ("pd-pd", "fuzzy-fuzzy")]
    fig = plot_regions(regions)
    name = run.fig(save_figure(fig, run.out / "roa_x1_x2"))
    summary = {r.controller: {"fraction": r.fraction, "grid": [n, n], "axes": list(r.axes),
                              "ranges": [[float(v[0]), float(v[-1])] for v in r.values],
                              "diverged_fraction": float(np.mean(r.diverged))} for r in regions}
    return summary, name


def _stage_summary(st: Any) -> dict[str, Any]:
    """What the report needs of one study."""
    return {
        "controller": st.controller,
        "best_cost": st.best_cost,
        "best_params": st.best_params,
        "best_cost_estimate": st.best_cost_estimate,
        "best_cost_stderr": st.best_cost_stderr,
        "episodes": st.episodes,
        "unstable_episodes": st.unstable_episodes,
        "wall_time_s": st.wall_time_s,
        "sim_time_s": st.sim_time_s,
        "tuner_time_s": st.tuner_time_s,
        "best_so_far": st.best_so_far.tolist(),
    }


def _study_summary(res: Any) -> dict[str, Any]:
    """What the report needs of one protocol run (every study's outcome and timing)."""
    return {
        "wall_time_s": res.wall_time_s,
        "sim_time_s": res.sim_time_s,
        "tuner_time_s": res.tuner_time_s,
        "skipped": dict(res.skipped),
        "stages": {name: _stage_summary(st) for name, st in res.studies.items()},
    }


#: Fuzzy variants compared with the pd-pd of their own parameter set.
FUZZY_VARIANTS: tuple[str, ...] = ("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")
#: Study of the protocol that tuned each fuzzy variant's bounds.
_FUZZY_STUDY = {"fuzzy-fuzzy": "stage2", "fuzzy-pd": "fuzzy-pd", "pd-fuzzy": "pd-fuzzy"}
#: A fuzzy set beats its PD when the mean paired difference is below this many standard errors.
BEATS_SE = 2.0


def _largest_adjustment(spec: ControllerSpec) -> float:
    """Largest |FLR bound| relative to the gain it adjusts (0 if the controller uses no FLR)."""
    from .controllers import USES_FLR

    use1, use2 = USES_FLR[spec.name]
    rel = [0.0]
    for use, flr, kp, kd in ((use1, spec.flr1, spec.kp1, spec.kd1), (use2, spec.flr2, spec.kp2, spec.kd2)):
        if use and flr is not None:
            for pair, gain in ((flr.kp, kp), (flr.kd, kd)):
                rel.append(max(abs(pair[0]), abs(pair[1])) / max(abs(float(gain or 0.0)), 1e-12))
    return max(rel)


def _fuzzy_vs_pd(
    evaluation: dict[str, dict[str, Any]], specs: dict[str, dict[str, ControllerSpec]],
    protocol: dict[str, Any], opts: ReproduceOptions,
) -> dict[str, dict[str, Any]]:
    """Each fuzzy variant against the pd-pd of its own parameter set, on the common seeds.

    The comparison is paired (common random numbers): ``d_s = J_fuzzy(s) - J_pd(s)`` for
    every evaluation seed ``s``; its mean and standard error ``sd(d)/sqrt(n)``. The fuzzy
    set *beats* its PD when the mean is below ``-BEATS_SE`` standard errors. When it does
    not, the reasons found in the numbers are listed.
    """
    from .tuning import DEFAULT_TUNER

    tuner_of = {"paper_protocol": "paper", "flexjoint": DEFAULT_TUNER}
    out: dict[str, dict[str, Any]] = {}
    for key, group in evaluation.items():
        pd = np.array(group["pd-pd"]["cost_step_uniform"])
        out[key] = {}
        for name in FUZZY_VARIANTS:
            fz = np.array(group[name]["cost_step_uniform"])
            ok = np.isfinite(fz) & np.isfinite(pd)
            d = fz[ok] - pd[ok]
            mean = float(d.mean()) if d.size else math.nan
            se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size >= 2 else math.nan
            if not (math.isfinite(mean) and math.isfinite(se)):
                verdict = "undetermined"
            elif mean < -BEATS_SE * se:
                verdict = "beats"
            elif mean > BEATS_SE * se:
                verdict = "worse"
            else:
                verdict = "no detectable difference"
            why: list[str] = []
            if verdict != "beats":
                if int((~ok).sum()):
                    why.append(f"{int((~ok).sum())} of {ok.size} evaluation episodes diverged")
                if verdict == "no detectable difference":
                    why.append(f"the paired difference ({mean:+.4g} rad) is within {BEATS_SE:g} standard errors "
                               f"({se:.3g} rad) over {d.size} seeds: more evaluation seeds would be needed to "
                               "tell them apart")
                nd_f, nd_p = group[name]["cost_step"], group["pd-pd"]["cost_step"]
                if math.isfinite(nd_f) and math.isfinite(nd_p):
                    if nd_f < nd_p:
                        why.append(f"without disturbance it does beat its PD (J {nd_f:.4g} vs {nd_p:.4g} rad): its "
                                   "advantage does not survive the disturbance")
                    else:
                        why.append(f"it is not better without disturbance either (J {nd_f:.4g} vs {nd_p:.4g} rad)")
                adj = _largest_adjustment(specs[key][name])
                if adj < 0.05:
                    why.append(f"its bounds are nearly neutral (largest adjustment {100 * adj:.2g} % of its gain), "
                               "so it acts almost like the PD")
                tuner = tuner_of.get(key)
                run_of = protocol.get(tuner) if tuner is not None else None
                st = None if run_of is None else run_of.studies.get(_FUZZY_STUDY[name])
                if st is not None:
                    rec = st.recommendation
                    if rec is not None and rec.source == "best episode" and opts.tuning_disturbance != "none":
                        why.append(f"its bounds are the best single noisy episode of a {st.episodes}-episode study "
                                   f"(tuner '{tuner}' keeps the luckiest episode), not the best estimated mean")
                    elif rec is not None and rec.cost_stderr is not None:
                        why.append(f"the tuning study's own estimate for these bounds is {rec.cost_estimate:.4g} "
                                   f"± {rec.cost_stderr:.2g} rad after {st.episodes} episodes")
                if key == "published":
                    why.append("these are the paper's published bounds, evaluated as published")
                if opts.quick:
                    why.append(f"quick mode: only {opts.stage_budget} tuning episodes per stage")
            out[key][name] = {
                "mean_difference": mean, "stderr": se, "seeds": int(d.size), "verdict": verdict,
                "relative_difference": mean / float(pd[ok].mean()) if d.size else math.nan,
                "cost_uniform_mean": float(fz.mean()), "pd_cost_uniform_mean": float(pd.mean()),
                "cost_step": group[name]["cost_step"], "pd_cost_step": group["pd-pd"]["cost_step"],
                "why": why,
            }
    return out


def _convergence_figures(run: _Run, protocol: dict[str, Any]) -> dict[str, str]:
    from .plots import plot_convergence_curves

    names = {}
    for stage, title in (("stage1", "stage 1: cascaded PD gains (pd-pd)"),
                         ("stage2", "stage 2: FLR bounds (fuzzy-fuzzy)")):
        curves = {f"tuner '{t}'": np.asarray(r.studies[stage].best_so_far)
                  for t, r in protocol.items() if stage in r.studies}
        names[stage] = run.fig(plot_convergence_curves(
            curves, run.out / f"convergence_{stage}", title=f"convergence, {title}",
            formats=("png", "svg")))
    return names


def _write_tables(run: _Run, results: dict[str, Any]) -> None:
    tv = results["tuned_values"]
    rows = []
    for label, getter in _TUNED_ROWS:
        rows.append([label, *(getter(tv[k]) for k in SETS)])
    run.table("tuned_values", ["parameter", *SETS], rows)
    ev = results["evaluation"]
    run.table("ablation_costs", ["controller", *(f"{k}_{m}" for k in SETS for m in ("step", "step_uniform_mean"))],
              [[n, *(ev[k][n][m] for k in SETS for m in ("cost_step", "cost_step_uniform_mean"))]
               for n in CONTROLLERS])
    it2 = results["it2_ablation"]
    run.table("it2_ablation", ["controller", "published_step", "published_step_uniform_mean",
                               "published_step_uniform_std", "type1_step", "type1_step_uniform_mean"],
              [[row, it2[row]["cost_step"], it2[row]["cost_step_uniform_mean"], it2[row]["cost_step_uniform_std"],
                ev["published"][row.split("/")[0]]["cost_step"],
                ev["published"][row.split("/")[0]]["cost_step_uniform_mean"]] for row in IT2_ROWS])
    run.table("step_metrics", ["set", "controller", "cost", "overshoot_pct", "settling_time_s",
                               "final_error", "peak_torque"],
              [[k, n, ev[k][n]["cost_step"], ev[k][n]["step_overshoot_pct"], ev[k][n]["step_settling_time_s"],
                ev[k][n]["step_final_error"], ev[k][n]["step_peak_torque"]] for k in SETS for n in CONTROLLERS])
    st = results["stability"]
    run.table("stability", ["set", "controller", "spectral_radius_zoh", "spectral_radius_euler",
                            "locally_stable", "theorem1_all", "tf_num", "tf_den"],
              [[k, n, st[k][n]["spectral_radius_zoh"], st[k][n]["spectral_radius_euler"],
                st[k][n]["locally_stable"], all(st[k][n]["theorem1_conditions"].values()),
                " ".join(f"{c:.6g}" for c in st[k][n]["tf_num"]),
                " ".join(f"{c:.6g}" for c in st[k][n]["tf_den"])] for k in SETS for n in ("pd-pd", "fuzzy-fuzzy")])
    run.table("paper_comparison", ["quantity", "paper", "reproduced", "difference", "explanation", "computed_by"],
              [[r["quantity"], _cell_json(r["paper"]), _cell_json(r["reproduced"]), _cell_json(r["difference"]),
                r["explanation"], t["computed_by"]]
               for r, t in zip(results["paper_comparison"], results["paper_comparison_trace"], strict=True)])
    conv = results["conventions"]
    names = ("fuzzy-fuzzy", "pd-pd", "fuzzy-pd", "pd-fuzzy")
    run.table("conventions", ["variant", "group", "description", *(f"J_{n}" for n in names),
                              "overshoot_fuzzy-fuzzy_pct", "distance", "closest", "reproduces"],
              [[v["key"], v["group"], v["label"], *(v["costs"][n] for n in names), v["overshoot"]["fuzzy-fuzzy"],
                v["distance"], v["key"] in conv["closest"], v["reproduces"]] for v in conv["variants"]]
              + [["printed", "paper", "the paper's table", *(conv["printed"][n] for n in names), "", "", "", ""]])
    it = results["integrators"]
    run.table("integrators", ["case", "integrator", "mu", "step_factor", "predicted_rate_per_s",
                              "period_map_rate_per_s", "measured_rate_per_s", "amplitude_ratio_10s"],
              [[case, r["integrator"], r["mu"], r["step_factor"], r["predicted_rate"], r["period_rate"],
                r["measured_rate"], r["amplitude_ratio"]]
               for case in ("free_oscillation", "free_oscillation_with_friction") for r in it[case]])
    run.table("integrator_costs", ["controller", "euler", "rk4", "exact"],
              [[n, *(c[i] for i in ("euler", "rk4", "exact"))] for n, c in it["closed_loop_costs"].items()])


def _cell_json(v: Any) -> str:
    """A table cell holding a number, text or nested list (strict JSON for the latter)."""
    if isinstance(v, str):
        return v
    from .cli import strict_json

    return strict_json(v)


def _pair(group: dict[str, Any], flr: str, key: str) -> str:
    pair = group["fuzzy-fuzzy"].get(flr, {}).get(key)
    return "—" if pair is None else f"({pair[0]:.4g}, {pair[1]:.4g})"


_TUNED_ROWS: tuple[tuple[str, Callable[[dict[str, Any]], Any]], ...] = (
    ("kp1", lambda g: g["pd-pd"]["kp1"]),
    ("kd1", lambda g: g["pd-pd"]["kd1"]),
    ("kp2", lambda g: g["pd-pd"]["kp2"]),
    ("kd2", lambda g: g["pd-pd"]["kd2"]),
    ("Δkp1 bounds (l, u)", lambda g: _pair(g, "flr1", "kp")),
    ("Δkd1 bounds (l, u)", lambda g: _pair(g, "flr1", "kd")),
    ("Δkp2 bounds (l, u)", lambda g: _pair(g, "flr2", "kp")),
    ("Δkd2 bounds (l, u)", lambda g: _pair(g, "flr2", "kd")),
    ("single PD kp", lambda g: g["single-pd"]["kp"]),
    ("single PD kd", lambda g: g["single-pd"]["kd"]),
)


def add_reproduce_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``flexjoint reproduce``."""
    p.add_argument("--output", type=path_arg, default="flexjoint-results", metavar="DIR",
                   help="output directory: tables (CSV), figures (PNG and SVG), report.md, results.json "
                        "and the tuning studies")
    p.add_argument("--quick", action="store_true", help="small budgets (smoke test, < 60 s)")
    p.add_argument("--seed", type=int, default=0, help="master seed, 0 … 2**63-1")
    p.add_argument("--budget", type=int, default=None,
                   help="episodes per tuning stage (default: 150, 30 with --quick)")
    p.add_argument("--eval-seeds", type=int, default=None,
                   help="disturbance seeds per evaluation (default: 20, 4 with --quick)")
    p.add_argument("--tuning-disturbance", default="uniform", choices=("none", "uniform"),
                   help="disturbance during the tuning studies: uniform (the paper's, ±10 rad/s² "
                        "redrawn every Euler step) or none")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run_reproduce(args: argparse.Namespace) -> int:
    """Entry point of ``flexjoint reproduce``."""
    opts = ReproduceOptions(
        output=Path(args.output), quick=args.quick, seed=args.seed, budget=args.budget,
        eval_seeds=args.eval_seeds, tuning_disturbance=args.tuning_disturbance,
        progress=not args.no_progress,
    )
    reproduce(opts)
    print(f"report: {opts.output / 'report.md'}")
    return 0
