"""``flexjoint reproduce --quick``: every promised file, and numbers that agree with direct calls."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from flexjoint import ControllerSpec, Disturbance, paper_preset, simulate
from flexjoint.analysis import analyze, analyze_to_json
from flexjoint.cli import main
from flexjoint.controllers import CONTROLLERS

FIGURES = [
    "convergence_stage1", "convergence_stage2",
    *(f"{kind}_{sig}" for kind in ("step", "sine") for sig in ("x1", "e1", "x3", "x3d", "u", "flr")),
    "single_pd", "ablation_x1", "better_tuning_x1",
    "membership_e", "membership_de", "rules_kp", "rules_kd", "membership_it2",
    "conventions", "integrator_free_oscillation", "roa_x1_x2",
]
TABLES = ["tuned_values", "ablation_costs", "step_metrics", "stability", "paper_comparison", "conventions",
          "integrators", "integrator_costs", "it2_ablation"]


def test_every_promised_file(quick_run: Path) -> None:
    for name in FIGURES:
        for ext in ("png", "svg"):
            f = quick_run / f"{name}.{ext}"
            assert f.stat().st_size > 1000, f
    for name in TABLES:
        lines = (quick_run / f"{name}.csv").read_text().splitlines()
        assert len(lines) > 1, name
    report = (quick_run / "report.md").read_text()
    for name in FIGURES:
        assert f"({name}.png)" in report, name
    assert "### Stability certificate of the fuzzy loop" in report
    assert (quick_run / "studies" / "paper" / "stage1_pd-pd.sqlite").exists()


def test_results_agree_with_direct_calls(quick_run: Path) -> None:
    res = json.loads((quick_run / "results.json").read_text())
    ev = res["evaluation"]
    for name in CONTROLLERS:
        spec = paper_preset(name)
        direct = simulate(spec)
        got = ev["published"][name]["cost_step"]
        assert (got is None and direct.diverged) or got == direct.cost, name
    # The interval type-2 ablation rows: the published bounds with the default footprint.
    from flexjoint.fuzzy_it2 import Footprint

    assert len(res["it2_ablation"]) == 6
    for row, e in res["it2_ablation"].items():
        name, kind = row.split("/")
        spec = paper_preset(name).with_footprint(Footprint(type_reduction=kind.removeprefix("it2-")))
        assert simulate(spec).cost == e["cost_step"], row
        assert e["gains"] == spec.to_mapping()
    # Tuned values in results.json re-simulate to the reported costs.
    for key in ("paper_protocol", "flexjoint"):
        for name in ("pd-pd", "fuzzy-fuzzy"):
            spec = ControllerSpec.from_mapping(name, res["tuned_values"][key][name])
            assert simulate(spec).cost == ev[key][name]["cost_step"]
    # The stability table equals `analyze` on the same gains.
    direct = analyze_to_json(analyze(paper_preset("fuzzy-fuzzy")))
    assert res["stability"]["published"]["fuzzy-fuzzy"] == json.loads(json.dumps(direct))
    # The certificate section equals `certify` on the same gains.
    from flexjoint.analysis import certify

    cert = certify(paper_preset("fuzzy-fuzzy"), parameter_dependent="auto")
    got = res["certificate"]["sets"]["published"]["fuzzy-fuzzy"]["certificate"]
    for disc, r in cert.results.items():
        assert got[disc]["certified"] == r.certified and got[disc]["decay_rate"] == r.decay_rate
    # The figure episode is seeded: the step figure's disturbance seed reproduces.
    seed = res["options"]["figure_seed"]
    traj = simulate(paper_preset("pd-pd"), disturbance=Disturbance("uniform"), seed=seed)
    assert traj.cost > 0


def test_rerun_resumes_and_gives_the_same_numbers(quick_run: Path) -> None:
    before = json.loads((quick_run / "results.json").read_text())
    assert main(["reproduce", "--quick", "--output", str(quick_run), "--no-progress"]) == 0
    after = json.loads((quick_run / "results.json").read_text())
    for key in ("tuned_values", "evaluation", "stability", "certificate"):
        assert after[key] == before[key], key
    cons = [{k: v for k, v in r["certificate_conservatism"].items() if k != "timing_s"} for r in (before, after)]
    assert cons[0] == cons[1]
    # Resumed, not recomputed: the studies kept their episodes.
    for tuner, study in after["studies"].items():
        for stage, d in study["stages"].items():
            assert d["episodes"] == before["studies"][tuner]["stages"][stage]["episodes"], (tuner, stage)


def test_single_pd_on_the_exact_zoh_map(quick_run: Path) -> None:
    from flexjoint import SimConfig
    from flexjoint.analysis import discretize, linearize

    res = json.loads((quick_run / "results.json").read_text())
    ex = res["single_pd_exact"]
    assert ex["tuned"] and ex["study"]["unstable_episodes"] == 0 and ex["options"] == {"margin": 0.0}
    row = ex["row"]
    spec = ControllerSpec("single-pd", kp=row["kp"], kd=row["kd"])
    lin = linearize(spec)
    assert discretize(lin, "zoh").spectral_radius == pytest.approx(row["spectral_radius_zoh"], abs=1e-12)
    assert row["spectral_radius_zoh"] < 1 < row["spectral_radius_euler"]
    exact = simulate(spec, config=SimConfig(integrator="exact"))
    assert not exact.diverged and exact.cost == row["exact"]["cost"]
    box = ex["box"]
    assert box["euler"]["stable_fraction"] == 0 < box["zoh"]["stable_fraction"]
    assert box["zoh"]["min_spectral_radius"] < 1 < box["euler"]["min_spectral_radius"]
    report = (quick_run / "report.md").read_text()
    assert "**The single PD on the machine.**" in report
    assert "flexjoint on the exact ZOH map (exact integrator)" in report
    assert f"{row['spectral_radius_zoh']:.6f}" in report
    # stability verdicts use both maps
    st = res["stability"]["published"]["pd-pd"]
    assert st["locally_stable"] == (st["spectral_radius_zoh"] < 1 and st["spectral_radius_euler"] < 1)
    assert "locally stable (both maps)" in report


def test_every_fuzzy_set_against_its_own_pd(quick_run: Path) -> None:
    import numpy as np

    from flexjoint import simulate_batch

    res = json.loads((quick_run / "results.json").read_text())
    seeds = np.array(res["options"]["eval_seeds"])
    report = (quick_run / "report.md").read_text()
    assert "**Does each fuzzy set beat its own PD?**" in report
    for key in ("published", "paper_protocol", "flexjoint"):
        pd = ControllerSpec.from_mapping("pd-pd", res["tuned_values"][key]["pd-pd"])
        j_pd = simulate_batch(pd, seeds=seeds, disturbance="uniform").cost
        for name in ("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"):
            c = res["fuzzy_vs_pd"][key][name]
            spec = ControllerSpec.from_mapping(name, res["tuned_values"][key][name])
            d = simulate_batch(spec, seeds=seeds, disturbance="uniform").cost - j_pd  # paired, common seeds
            assert c["mean_difference"] == pytest.approx(d.mean(), rel=1e-12)
            assert c["stderr"] == pytest.approx(d.std(ddof=1) / np.sqrt(d.size), rel=1e-12)
            expect = ("beats" if d.mean() < -2 * c["stderr"] else "worse" if d.mean() > 2 * c["stderr"]
                      else "no detectable difference")
            assert c["verdict"] == expect
            assert (c["verdict"] == "beats") == (not c["why"])  # every non-win is explained
            from flexjoint.report import PAPER_NAMES, TITLES

            line = f"- {TITLES[key]}, {PAPER_NAMES[name]}: " + ("beats its PD" if expect == "beats" else expect)
            assert line in report
    # the reproduced studies use the recommendation: the tuned values are the studies' best_params
    from flexjoint.tuning import load_study

    stage2 = load_study(quick_run / "studies" / "safe-bo" / "stage2_fuzzy-fuzzy.sqlite")
    flat = ControllerSpec.from_mapping("fuzzy-fuzzy", res["tuned_values"]["flexjoint"]["fuzzy-fuzzy"]).flat()
    assert {k: flat[k] for k in stage2.best_params} == stage2.best_params


def test_certificate_conservatism_study(quick_run: Path) -> None:
    """The report's reduced conservatism study: documented fields, computed live from --seed, in the report."""
    from flexjoint.analysis.conservatism import CERTIFICATE_KEYS, conservatism_section
    from flexjoint.experiments import QUICK_CONSERVATISM_SETS

    res = json.loads((quick_run / "results.json").read_text())
    data = res["certificate_conservatism"]
    assert data["available"] is True and data["sets"] == QUICK_CONSERVATISM_SETS
    assert data["seed"][0] == res["options"]["seed"]
    pd = paper_preset("pd-pd")
    assert data["pd_gains"] == {g: getattr(pd, g) for g in ("kp1", "kd1", "kp2", "kd2")}
    for key in ("bound_box", "x0_per_set", "x0_half_widths", "rows", "diverged_sets",
                "certificates_accepting_diverged", "captured_of_exact_local", "lmi_solves", "timing_s"):
        assert key in data, key
    assert data["parameter_dependent"] is False  # --quick leaves them out
    certs = [k for k in CERTIFICATE_KEYS if "parameter_dependent" not in k]
    assert [k for k in data["rows"] if k in CERTIFICATE_KEYS] == certs
    for key in ("theorem1", "zero_error_stable_euler", "sim_stable_none", "sim_diverged_none", *certs):
        row = data["rows"][key]
        lo, hi = row["wilson95"]
        assert lo <= row["fraction"] <= hi and row["fraction"] == row["count"] / data["sets"]
    assert data["certificates_accepting_diverged"] == sum(data["rows"][k]["accepted_diverged"] for k in certs)
    # the same call outside reproduce gives the same study (the timings aside)
    direct = json.loads(json.dumps(conservatism_section(data["pd_gains"], data["sets"], data["seed"],
                                                        source=data["source"], parameter_dependent=False)))
    assert {k: v for k, v in direct.items() if k != "timing_s"} == {k: v for k, v in data.items() if k != "timing_s"}
    report = (quick_run / "report.md").read_text()
    assert "#### Conservatism of the certificates" in report
    assert f"| {data['rows']['certified_flr_aware_euler']['count']} / {data['sets']} |" in report
    statement = "No certificate accepted a diverging set" if data["certificates_accepting_diverged"] == 0 else \
        f"Certificates accepted diverging sets {data['certificates_accepting_diverged']} times"
    assert statement in report and "docs/certificate.md §7" in report
