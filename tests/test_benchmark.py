"""``flexjoint benchmark``: the results.json schema, the outputs, resume, the registry, the commentary.

The statistics of a row are recomputed from ``simulate_batch`` and NumPy; resume is checked
against an uninterrupted run (a study killed after ``k`` episodes holds exactly its first
``k`` committed episodes, the state a run with a budget of ``k`` leaves).
"""

from __future__ import annotations

import json
import math
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from flexjoint import paper_preset, simulate_batch
from flexjoint._output import verify_manifest
from flexjoint.benchmark import (
    OUTPUT_FILES,
    RESULT_KEYS,
    BenchmarkEntry,
    StudyTuning,
    benchmark_entries,
    commentary,
    register_entry,
)
from flexjoint.benchmark import entries as entries_module
from flexjoint.benchmark.report import reproduce_section
from flexjoint.cli import main, strict_json
from flexjoint.errors import ConfigError
from flexjoint.robustness import FAIL_BAND, evaluation_seeds, uncontrolled_cost
from flexjoint.scenarios import SCENARIOS, Scenario

TINY = ["--quick", "--budget", "3", "--episodes", "16", "--repeats", "2", "--no-progress"]


def _run(capsys: pytest.CaptureFixture[str], out: Path, *extra: str) -> dict:
    assert main(["benchmark", *TINY, "--output", str(out), "--json", *extra]) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out)  # stdout holds the JSON object and nothing else


class _HandTuning:
    """A custom tuning (as a learned row would have): ``tune(context) -> spec`` in process."""

    def __init__(self) -> None:
        self.contexts: list = []

    def tune(self, ctx):
        self.contexts.append(ctx)
        return paper_preset("pd-pd").with_flat(kp1=40.0)


def test_quick_json_schema_outputs_and_numbers(tmp_path: Path, capsys, monkeypatch):
    soft = paper_preset("pd-pd").with_flat(kp2=80.0, kd2=5.0)
    hand = _HandTuning()
    monkeypatch.setitem(entries_module._REGISTERED, "pd-pd/soft",
                        BenchmarkEntry("pd-pd/soft", "pd-pd", published=lambda: soft))
    monkeypatch.setitem(entries_module._REGISTERED, "pd-pd/hand", BenchmarkEntry("pd-pd/hand", "pd-pd", tuning=hand))
    out = tmp_path / "bench"
    data = _run(capsys, out)
    assert [c.entry.name for c in hand.contexts] == ["pd-pd/hand"] and hand.contexts[0].budget == 3
    assert hand.contexts[0].directory.is_dir() and hand.contexts[0].directory.parent == out / "studies"
    assert data["tuning"]["pd-pd/hand"]["gains"]["kp1"] == 40.0
    assert data == json.loads((out / "results.json").read_text(encoding="utf-8"))
    # one object per (controller, gains, scenario), with exactly the documented keys
    assert all(tuple(r) == RESULT_KEYS for r in data["results"])
    combos = [(r["controller"], r["gains"], r["scenario"]) for r in data["results"]]
    assert len(combos) == len(set(combos))
    assert list(data["scenarios"]) == list(SCENARIOS)
    sets = {(c, g) for c, g, _ in combos}
    paper = ("single-pd", "pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")
    assert sets >= {(n, g) for n in paper for g in ("tuned", "published")} | {("pd-pd/soft", "published"),
                                                                             ("pd-pd/hand", "tuned")}
    assert {g for _, g in sets} == {"tuned", "published"}
    assert set(combos) == {(c, g, s) for c, g in sets for s in SCENARIOS}
    for r in data["results"]:
        random = r["scenario"] in ("uniform", "easy", "medium", "hard", "noise", "randomized")
        assert r["episodes"] == (16 if random else 1)
        assert 0.0 <= r["failure_rate"] <= 1.0
    # the single PD: the default tuner refuses it (no certified gain), the paper's tuner runs
    single = data["tuning"]["single-pd"]
    assert "refused" in single["tuners"]["safe-bo"] and "paper" in single["tuners"]
    assert data["tuning"]["fuzzy-fuzzy"]["tuner"] == "safe-bo"
    # a row recomputed from the kernel and NumPy (common random numbers: the benchmark's seeds)
    row = next(r for r in data["results"]
               if (r["controller"], r["gains"], r["scenario"]) == ("pd-pd/soft", "published", "hard"))
    res = simulate_batch(soft, seeds=evaluation_seeds(0, 16), scenario=Scenario.preset("hard"))
    fail = res.diverged | (res.cost >= uncontrolled_cost()) | (np.abs(1.0 - res.final_state[:, 0]) > FAIL_BAND)
    assert row["failure_rate"] == fail.mean()
    assert row["mean_cost"] == (None if fail.all() else pytest.approx(res.cost[~fail].mean(), rel=1e-12))
    worst = math.inf if fail.any() else res.cost.max()  # 16 episodes: the worst 5 % is the worst one
    assert row["worst_cost"] == (None if math.isinf(worst) else pytest.approx(worst))
    assert row["cvar95_cost"] == row["worst_cost"]
    assert row["peak_torque"] == (None if fail.all() else pytest.approx(res.peak_torque[~fail].mean()))
    # outputs: a complete, verified set; figures are PNG; the report says what the numbers say
    manifest = verify_manifest(out)
    assert manifest is not None and set(manifest["files"]) == set(OUTPUT_FILES)
    for name in ("heatmap.png", "bars.png"):
        head = (out / name).read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n" and (out / name).stat().st_size > 20_000
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "](heatmap.png)" in report and "](bars.png)" in report
    assert data["commentary"] and all(line in report for line in data["commentary"])
    assert "pd-pd/soft (published)" in report
    assert len((out / "results.csv").read_text(encoding="utf-8").splitlines()) == len(data["results"]) + 1
    assert data["stability"] and all(s["plants"] == 16 for s in data["stability"])
    rob = data["robust_tuning"]
    assert {r["gains"] for r in rob["rows"]} == {"tuned", "robust"} and rob["held_out"] == "randomized+uniform"
    assert (out / "studies" / "pd-pd.safe-bo.seed0.budget3.sqlite").is_file()


def _first_trials(study: Path) -> list[tuple]:
    conn = sqlite3.connect(f"{study.resolve().as_uri()}?mode=ro", uri=True)
    try:
        return conn.execute("SELECT idx, params, created FROM trials ORDER BY idx").fetchall()
    finally:
        conn.close()


def _kill_after_first_episode(source: Path, target: Path, names: list[str]) -> None:
    """Copy studies ``names`` of ``source`` into ``target`` keeping their first episode only.

    That is the state a run killed (SIGKILL) in the middle of those studies leaves: each
    finished episode is committed at once, nothing else is on disk.
    """
    (target / "studies").mkdir(parents=True)
    for name in names:
        dst = target / "studies" / name
        shutil.copyfile(source / "studies" / name, dst)
        conn = sqlite3.connect(dst)
        conn.execute("DELETE FROM trials WHERE idx >= 1")
        conn.commit()
        conn.close()


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_uninterrupted_numbers(tmp_path: Path, capsys):
    from flexjoint.benchmark import BenchmarkOptions, run_benchmark

    fresh_dir = tmp_path / "fresh"
    fresh = _run(capsys, fresh_dir)
    # the studies in two worker processes give the numbers of the in-process run
    parallel = run_benchmark(BenchmarkOptions(output=tmp_path / "parallel", quick=True, budget=3, episodes=16,
                                              repeats=2, workers=2, progress=False))
    assert json.loads(strict_json(parallel))["results"] == fresh["results"]  # NaN as null, as in results.json
    tail, rtail = ".seed0.budget3.sqlite", ".seed0.budget3.repeats2.sqlite"
    stage1 = ["pd-pd.safe-bo" + tail, "single-pd.paper" + tail, "robust__pd-pd.safe-bo" + rtail,
              *(f"{name}.safe-bo" + tail for name in ("lqr", "feedback-linearization", "composite"))]
    stage2 = ["fuzzy-fuzzy.safe-bo" + tail, "fuzzy-pd.safe-bo" + tail, "pd-fuzzy.safe-bo" + tail,
              "robust__fuzzy-fuzzy.safe-bo" + rtail]
    assert {p.name for p in (fresh_dir / "studies").glob("*.sqlite")} == {*stage1, *stage2}
    for what, truncated, complete in (("stage 1", stage1, []), ("stage 2", stage2, stage1)):
        killed = tmp_path / what.replace(" ", "")
        _kill_after_first_episode(fresh_dir, killed, truncated)
        for name in complete:
            shutil.copyfile(fresh_dir / "studies" / name, killed / "studies" / name)
        before = {n: _first_trials(killed / "studies" / n) for n in truncated}
        resumed = _run(capsys, killed)
        assert resumed["results"] == fresh["results"], what
        assert resumed["robust_tuning"]["rows"] == fresh["robust_tuning"]["rows"], what
        for name, trials in before.items():  # the committed episode was read back, not run again
            after = _first_trials(killed / "studies" / name)
            assert after[:1] == trials and len(after) == len(_first_trials(fresh_dir / "studies" / name))
        assert verify_manifest(killed) is not None


@pytest.mark.slow
def test_scenario_options_add_a_column(tmp_path: Path, capsys):
    out = tmp_path / "b"
    data = _run(capsys, out, "--scenario", "hard", "--torque-limit", "10", "--budget", "2", "--episodes", "4")
    assert list(data["scenarios"])[-1] == "hard+custom"
    assert data["scenarios"]["hard+custom"]["torque_limit"] == 10.0
    assert {r["scenario"] for r in data["results"]} == {*SCENARIOS, "hard+custom"}


def test_files_of_another_command_are_not_replaced(tmp_path: Path, capsys):
    out = tmp_path / "reproduced"
    out.mkdir()
    (out / "report.md").write_text("reproduce's report\n", encoding="utf-8")
    assert main(["benchmark", *TINY, "--output", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "report.md" in err and "another --output" in err
    assert (out / "report.md").read_text(encoding="utf-8") == "reproduce's report\n"
    assert sorted(p.name for p in out.iterdir()) == ["report.md"]


def test_registry_order_and_refusals(monkeypatch):
    names = [e.name for e in benchmark_entries()]
    assert names[:5] == ["single-pd", "pd-pd", "fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"]
    assert next(e for e in benchmark_entries() if e.name == "fuzzy-fuzzy").tuning.after == ("pd-pd",)
    assert {"lqr", "feedback-linearization", "composite"} <= set(names)  # the classical baselines
    learned = next(e for e in benchmark_entries() if e.name == "learned")  # the shipped PPO policy
    assert learned.controller == "learned" and learned.tuning.tune(None).name == "learned"
    monkeypatch.setattr(entries_module, "_REGISTERED", {})
    row = BenchmarkEntry("pd-pd/slow", "pd-pd", tuning=StudyTuning(lambda tuned: None))
    register_entry(row)
    assert benchmark_entries()[-1] is row
    with pytest.raises(ConfigError, match="exists"):
        register_entry(row)
    with pytest.raises(ConfigError, match="exists"):
        register_entry(BenchmarkEntry("pd-pd", "pd-pd", published=lambda: paper_preset("pd-pd")))
    with pytest.raises(ConfigError, match="neither"):
        BenchmarkEntry("x", "pd-pd")
    with pytest.raises(ConfigError, match="words"):
        BenchmarkEntry("a b", "pd-pd", published=lambda: None)
    with pytest.raises(ConfigError, match="budget"):
        StudyTuning(lambda t: None, budget=0)


def _row(controller: str, gains: str, scenario: str, mean: float | None, fail: float) -> dict:
    return {"controller": controller, "gains": gains, "scenario": scenario, "mean_cost": mean,
            "cvar95_cost": None, "worst_cost": None, "failure_rate": fail, "peak_torque": 100.0, "episodes": 10}


def test_commentary_says_where_the_paper_controller_wins_and_loses():
    results = [
        _row("fuzzy-fuzzy", "tuned", "nominal", 4.0, 0.0), _row("pd-pd", "tuned", "nominal", 5.0, 0.0),
        _row("fuzzy-fuzzy", "tuned", "hard", 3.0, 0.2), _row("pd-pd", "tuned", "hard", 9.0, 0.0),
        _row("fuzzy-fuzzy", "tuned", "delay", None, 1.0), _row("pd-pd", "tuned", "delay", None, 1.0),
        _row("fuzzy-fuzzy", "published", "nominal", 4.5, 0.0), _row("fuzzy-fuzzy", "published", "hard", 9.5, 0.0),
    ]
    lines = commentary({"results": results, "scenarios": {"nominal": {}, "hard": {}, "delay": {}}})
    text = "\n".join(lines)
    assert "best tuned controller (fewest failures, then lowest mean cost) on 1 of 2 scenarios: **nominal**" in text
    assert "It loses on 1 of 2: **hard** to pd-pd (tuned)" in text
    assert "20.0 % failures" in text
    assert "No gain set survives **delay**" in text
    assert "is better on 1 scenarios (nominal) and worse on 1 (hard)" in text
    assert ("fuzzy-fuzzy: the tuned gains beat the paper's published gains on 1 of 2 scenarios; the published gains "
            "are better on hard (mean J 9.5 rad against mean J 3 rad, 20.0 % failures tuned)") in text


def test_reproduce_report_links_or_summarizes_the_benchmark(tmp_path: Path):
    text = reproduce_section(tmp_path)
    assert "flexjoint benchmark --output" in text and "|" not in text
    (tmp_path / "benchmark").mkdir()
    r = {"flexjoint_version": "x", "options": {"seed": 4}, "scenarios": {"nominal": {}},
         "results": [_row("fuzzy-fuzzy", "tuned", "nominal", 4.25, 0.0)], "commentary": ["It wins."]}
    (tmp_path / "benchmark" / "results.json").write_text(json.dumps(r), encoding="utf-8")
    text = reproduce_section(tmp_path)
    assert "(benchmark/report.md)" in text and "| fuzzy-fuzzy (tuned) | 4.25 |" in text and "It wins." in text
