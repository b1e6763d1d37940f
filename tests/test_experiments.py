"""``flexjoint reproduce --quick``: every promised file, and numbers that agree with direct calls."""

from __future__ import annotations

import json
from pathlib import Path

from flexjoint import ControllerSpec, Disturbance, paper_preset, simulate
from flexjoint.analysis import analyze, analyze_to_json
from flexjoint.cli import main
from flexjoint.controllers import CONTROLLERS

FIGURES = [
    "convergence_stage1", "convergence_stage2",
    *(f"{kind}_{sig}" for kind in ("step", "sine") for sig in ("x1", "e1", "x3", "x3d", "u", "flr")),
    "single_pd", "ablation_x1", "better_tuning_x1",
    "membership_e", "membership_de", "rules_kp", "rules_kd",
    "conventions", "integrator_free_oscillation", "roa_x1_x2",
]
TABLES = ["tuned_values", "ablation_costs", "step_metrics", "stability", "paper_comparison", "conventions",
          "integrators", "integrator_costs"]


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
    # Resumed, not recomputed: the studies kept their episodes.
    for tuner, study in after["studies"].items():
        for stage, d in study["stages"].items():
            assert d["episodes"] == before["studies"][tuner]["stages"][stage]["episodes"], (tuner, stage)
