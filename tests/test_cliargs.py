"""The real-machine command-line contract of ``simulate``, ``tune`` and ``benchmark``.

``--torque-limit``, ``--slew-limit``, ``--sensor-noise``, ``--quantization``, ``--delay``,
``--model-plant``, ``--randomize``, ``--scenario``: the run they describe equals the API
run with the same :class:`~flexjoint.scenarios.Scenario`; a tier's values are replaced one
by one by explicit options; every bad value is exit status 2 with one line naming the
option, before anything is written.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from flexjoint import Disturbance, PlantParams, paper_preset, simulate_batch
from flexjoint.cli import main
from flexjoint.scenarios import Randomization, Scenario

SIMULATE_KEYS = {"cost", "diverged", "overshoot_pct", "settling_time_s", "final_error", "peak_torque", "iae",
                 "ise", "itae", "controller", "reference", "disturbance", "seed"}


def run_json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def test_simulate_json_keeps_its_keys_and_adds_the_scenario(capsys):
    plain = run_json(capsys, ["simulate", "--controller", "pd-pd", "--json"])
    assert set(plain) == SIMULATE_KEYS | {"scenario", "flr_type", "footprint"}
    assert plain["scenario"] == Scenario.preset("nominal").to_dict()
    argv = ["simulate", "--controller", "fuzzy-fuzzy", "--torque-limit", "60", "--sensor-noise", "0.001", "0.01",
            "0.001", "0.01", "--quantization", "0.001", "--delay", "0", "--seed", "3", "--json"]
    data = run_json(capsys, argv)
    sc = Scenario(torque_limit=60.0, sensor_noise=(0.001, 0.01, 0.001, 0.01), quantization=0.001)
    tr = simulate_batch(paper_preset("fuzzy-fuzzy"), seeds=3, scenario=sc, record=True).trajectory(0)
    assert data["cost"] == tr.cost
    assert data["scenario"] == {**sc.to_dict(), "name": "custom"}
    # peak_torque is the torque applied after saturation (the command peaks at 129 N·m)
    assert data["peak_torque"] == 60.0 == float(np.max(np.abs(tr.signals["u"])))
    assert np.max(np.abs(tr.signals["u_cmd"])) > 60.0


def test_a_tier_is_overridden_option_by_option(capsys):
    data = run_json(capsys, ["simulate", "--scenario", "medium", "--torque-limit", "inf", "--seed", "2", "--json"])
    sc = Scenario.preset("medium")
    expected = sc.replace(torque_limit=math.inf, name="medium+custom")
    assert data["scenario"] == expected.to_dict()
    assert data["disturbance"] == "uniform"  # the tier's disturbance applies without --disturbance
    res = simulate_batch(paper_preset("fuzzy-fuzzy"), seeds=2, scenario=expected)
    assert data["cost"] == res.cost[0]
    # an explicit --disturbance replaces the tier's
    none = run_json(capsys, ["simulate", "--scenario", "medium", "--disturbance", "none", "--seed", "2", "--json"])
    assert none["disturbance"] == "none"
    assert none["cost"] == simulate_batch(paper_preset("fuzzy-fuzzy"), seeds=2, scenario=sc,
                                          disturbance="none").cost[0]
    # --amplitude replaces the tier disturbance's amplitude
    amp = run_json(capsys, ["simulate", "--scenario", "uniform", "--amplitude", "4", "--json"])
    assert amp["cost"] == simulate_batch(paper_preset("fuzzy-fuzzy"), disturbance=Disturbance("uniform", 4.0)).cost[0]


def test_randomize_and_model_plant(tmp_path: Path, capsys):
    out = tmp_path / "run"
    run_json(capsys, ["simulate", "--controller", "pd-pd", "--randomize", "20", "--seed", "11", "--output", str(out),
                      "--json"])
    run = json.loads((out / "run.json").read_text(encoding="utf-8"))
    drawn = Randomization.percent(20).draw(PlantParams().to_array(), [11])[0]
    assert list(run["plant"].values()) == pytest.approx(drawn.tolist(), rel=1e-15)
    assert run["scenario"]["randomize"] == Randomization.percent(20).to_dict()
    spread = tmp_path / "spread.toml"
    spread.write_text("[k]\nlow = 80.0\nhigh = 90.0\n", encoding="utf-8")
    run_json(capsys, ["simulate", "--randomize", str(spread), "--seed", "1", "--output", str(out), "--json"])
    run = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert 80.0 <= run["plant"]["k"] <= 90.0 and run["plant"]["m"] == PlantParams().m
    model = tmp_path / "model.toml"
    model.write_text("m = 1.5\nk = 90.0\n", encoding="utf-8")
    data = run_json(capsys, ["simulate", "--controller", "pd-pd", "--model-plant", str(model), "--json"])
    assert data["scenario"]["model_plant"] == PlantParams(m=1.5, k=90.0).to_dict()  # missing keys: the paper's
    mism = Scenario(model_plant=PlantParams(m=1.5, k=90.0))
    assert data["cost"] == simulate_batch(paper_preset("pd-pd"), scenario=mism).cost[0]
    assert run_json(capsys, ["simulate", "--controller", "pd-pd", "--model-plant", "paper", "--json"])["cost"] == \
        simulate_batch(paper_preset("pd-pd")).cost[0]


def _bad_files(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "unknown.toml").write_text("m = 1.2\nmass = 3.0\n", encoding="utf-8")
    (tmp_path / "negative.toml").write_text("k = -5.0\n", encoding="utf-8")
    (tmp_path / "spread.toml").write_text("[k]\npct = 120\n", encoding="utf-8")
    (tmp_path / "spreadkey.toml").write_text("[kk]\npct = 10\n", encoding="utf-8")
    return {n: str(tmp_path / n) for n in ("unknown.toml", "negative.toml", "spread.toml", "spreadkey.toml")}


#: (option values, option named in the message)
BAD = [
    (["--torque-limit", "-1"], "--torque-limit"),
    (["--torque-limit", "0"], "--torque-limit"),
    (["--torque-limit", "nan"], "--torque-limit"),
    (["--torque-limit", "many"], "--torque-limit"),
    (["--slew-limit", "-5"], "--slew-limit"),
    (["--slew-limit", "nan"], "--slew-limit"),
    (["--sensor-noise", "-1", "0", "0", "0"], "--sensor-noise"),
    (["--sensor-noise", "nan", "0", "0", "0"], "--sensor-noise"),
    (["--sensor-noise", "0", "0", "inf", "0"], "--sensor-noise"),
    (["--sensor-noise", "0.1", "0.1", "0.1"], "--sensor-noise"),
    (["--quantization", "-0.01"], "--quantization"),
    (["--quantization", "nan"], "--quantization"),
    (["--quantization", "inf"], "--quantization"),
    (["--delay", "-1"], "--delay"),
    (["--delay", "1.5"], "--delay"),
    (["--delay", "200"], "--delay"),  # the episode has 200 control periods
    (["--randomize", "-5"], "--randomize"),
    (["--randomize", "100"], "--randomize"),
    (["--randomize", "nan"], "--randomize"),
    (["--randomize", "no-such-file.toml"], "--randomize"),
    (["--randomize", "@spread.toml"], "--randomize"),
    (["--randomize", "@spreadkey.toml"], "--randomize"),
    (["--model-plant", "no-such-file.toml"], "--model-plant"),
    (["--model-plant", "@unknown.toml"], "--model-plant"),
    (["--model-plant", "@negative.toml"], "--model-plant"),
    (["--model-plant", ""], "--model-plant"),
    (["--scenario", "impossible"], "--scenario"),
]


@pytest.mark.parametrize("command", ["simulate", "tune", "benchmark"])
@pytest.mark.parametrize(("values", "option"), BAD, ids=lambda v: " ".join(v) if isinstance(v, list) else v)
def test_bad_values_exit_2_naming_the_option(command, values, option, tmp_path: Path, capsys):
    files = _bad_files(tmp_path)
    values = [files[v[1:]] if v.startswith("@") else v for v in values]
    extra = {"simulate": [], "benchmark": ["--output", str(tmp_path / "bench")],
             "tune": ["--controller", "pd-pd", "--study", str(tmp_path / "s.db"), "--budget", "2", "--no-progress"]}
    assert main([command, *extra[command], *values]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("flexjoint: error:") and option in err, err
    assert not (tmp_path / "bench").exists() and not (tmp_path / "s.db").exists()


def test_tune_randomize_is_robust_tuning_with_common_random_numbers(tmp_path: Path, capsys):
    from flexjoint.tuning import load_study

    argv = ["tune", "--controller", "pd-pd", "--tuner", "random", "--budget", "3", "--repeats", "3",
            "--randomize", "20", "--no-progress", "--json", "--study", str(tmp_path / "r.db")]
    data = run_json(capsys, argv)
    assert data["config"]["noise"] == "common" and data["config"]["repeats"] == 3
    assert data["config"]["scenario"]["randomize"] == Randomization.percent(20).to_dict()
    res = load_study(tmp_path / "r.db", stability=False)
    assert len(set(res.seeds.tolist())) == 1  # every candidate on the same seeds, hence the same plants
    again = run_json(capsys, argv)  # resumes: the stored settings match
    assert again["best_cost"] == data["best_cost"] and again["episodes"] == 3
    # another spread is another study
    assert main([*argv, "--randomize", "10"]) == 2  # the last --randomize counts
    assert "another objective settings" in capsys.readouterr().err
    # CVaR scoring and its level
    cv = run_json(capsys, [*argv[:-1], str(tmp_path / "c.db"), "--statistic", "cvar", "--cvar-level", "0.5"])
    assert cv["config"]["statistic"] == "cvar" and cv["config"]["cvar_level"] == 0.5
    assert main([*argv[:-1], str(tmp_path / "d.db"), "--cvar-level", "0.5"]) == 2
    assert "--cvar-level" in capsys.readouterr().err
    # --noise fresh overrides the default
    fresh = run_json(capsys, [*argv[:-1], str(tmp_path / "f.db"), "--noise", "fresh"])
    assert fresh["config"]["noise"] == "fresh"
    assert len(set(load_study(tmp_path / "f.db", stability=False).seeds.tolist())) == 3
