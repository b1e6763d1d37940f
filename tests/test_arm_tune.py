"""``flexjoint tune --plant two-link|ARM.toml``: arm studies in the resumable SQLite study.

Checked against independent computations: an uninterrupted study (a resumed or extended
one must give the same bytes), the arm's simulator for the stored costs and the written
gains, and the seed rule of :mod:`flexjoint.tuning.objective` for the episode seeds. The
arm kernels compile once per process; the studies are short (a few episodes).
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from flexjoint import simulate, simulate_batch
from flexjoint.arm import ArmGains, ArmParams
from flexjoint.arm.tuning import ArmSearchSpace, arm_default_space
from flexjoint.cli import main
from flexjoint.scenarios import Scenario
from flexjoint.tuning import load_study
from flexjoint.tuning.objective import Objective, episode_seeds

TWO = ArmParams.preset("two-link")
TUNE = ["tune", "--plant", "two-link", "--no-progress"]
OTHER_ARM = """
[arm]
m = [1.0, 1.0]
l = [0.8, 0.8]
lc = [0.4, 0.4]
I = [0.8, 0.8]
J = [0.3, 0.3]
K = [100.0, 100.0]
B = [0.1, 0.1]
"""


def run_json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def fail(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == "" and len(err.splitlines()) == 1 and err.startswith("flexjoint: error:"), err
    return err


@pytest.fixture(scope="module")
def safe_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """An uninterrupted 6-episode safe-bo study of the two-link pd-pd box and its CSV."""
    d = tmp_path_factory.mktemp("safe")
    study, csv = d / "s.db", d / "s.csv"
    assert main([*TUNE, "--controller", "pd-pd", "--study", str(study), "--budget", "6", "--seed", "3",
                 "--export", str(csv)]) == 0
    return study, csv


def test_an_interrupted_arm_study_resumes_to_the_uninterrupted_one(tmp_path, monkeypatch, capsys, safe_study):
    calls = {"n": 0}
    evaluate = Objective.evaluate_many

    def stop_after_three(self, params, seeds):  # Ctrl-C while the fourth episode runs
        if calls["n"] == 3:
            raise KeyboardInterrupt
        calls["n"] += 1
        return evaluate(self, params, seeds)

    study, csv = tmp_path / "s.db", tmp_path / "s.csv"
    argv = [*TUNE, "--controller", "pd-pd", "--study", str(study), "--budget", "6", "--seed", "3",
            "--export", str(csv)]
    with monkeypatch.context() as m:
        m.setattr(Objective, "evaluate_many", stop_after_three)
        assert main(argv) == 130
    assert "rerun the same command to resume" in capsys.readouterr().err
    assert load_study(study).episodes == 3
    assert main(argv) == 0  # resumes: three stored episodes kept, three run
    assert csv.read_bytes() == safe_study[1].read_bytes()
    res = load_study(study)
    assert res.episodes == 6 and res.space.dim == 8 and isinstance(res.space, ArmSearchSpace)
    assert res.unstable_episodes == 0 and res.stable is not None and res.stable.all()
    assert res.config["plant"] == {"arm": TWO.to_dict()}
    # every stored cost is the arm's simulated cost of its gains, with the seed rule's seeds
    for i in (0, 5):
        assert res.seeds[i] == episode_seeds(3, i)[0]
        assert res.cost[i] == simulate(res.space.spec(res.params[i]), plant=TWO, seed=int(res.seeds[i])).cost


@pytest.mark.parametrize("tuner", ["random", "de"])
def test_extending_the_budget_equals_the_longer_study(tmp_path, capsys, tuner):
    def run(name: str, budgets: tuple[int, ...]) -> tuple[dict, bytes]:
        out = {}
        for b in budgets:
            out = run_json(capsys, [*TUNE, "--controller", "pd-pd", "--tuner", tuner, "--study",
                                    str(tmp_path / f"{name}.db"), "--budget", str(b), "--json",
                                    "--disturbance", "uniform", "--export", str(tmp_path / f"{name}.csv")])
        return out, (tmp_path / f"{name}.csv").read_bytes()

    a, csv_a = run("split", (10, 25))
    b, csv_b = run("straight", (25,))
    assert csv_a == csv_b and a["episodes"] == b["episodes"] == 25
    assert a["diverged_episodes"] == b["diverged_episodes"] and a["best_cost"] == b["best_cost"]
    assert len(csv_a.decode().splitlines()) == 26 and "kp1_j1" in csv_a.decode().splitlines()[0]


def _stored_tuner_options(study: Path) -> dict:
    with sqlite3.connect(study) as conn:  # the study row (flexjoint.tuning.study's file layout)
        return json.loads(conn.execute("SELECT tuner_options FROM study").fetchone()[0])


def test_the_arm_spaces_safe_bo_horizon_is_stored_and_an_explicit_one_wins(tmp_path, capsys, safe_study):
    study, _ = safe_study
    assert _stored_tuner_options(study)["horizon"] == 500  # the 8-D arm box's, not the default 150
    args = ["--controller", "pd-pd", "--study", str(study), "--budget", "6", "--seed", "3"]
    err = fail(capsys, [*TUNE, *args, "--tuner-option", "horizon=150"])
    assert "another tuner options (different horizon)" in err
    assert main([*TUNE, *args, "--tuner-option", "horizon=500"]) == 0  # the same study: nothing to run
    capsys.readouterr()
    short = tmp_path / "h150.db"
    assert main([*TUNE, "--controller", "pd-pd", "--study", str(short), "--budget", "1", "--tuner-option",
                 "horizon=150"]) == 0
    assert _stored_tuner_options(short)["horizon"] == 150
    single = tmp_path / "single.db"
    assert main(["tune", "--controller", "pd-pd", "--study", str(single), "--budget", "1", "--no-progress"]) == 0
    assert _stored_tuner_options(single)["horizon"] == 150


def test_gains_out_is_an_arm_gains_file_that_simulate_reads(tmp_path, capsys, safe_study):
    study, _ = safe_study
    gains = tmp_path / "best.toml"
    out = run_json(capsys, [*TUNE, "--controller", "pd-pd", "--study", str(study), "--budget", "6", "--seed",
                            "3", "--gains-out", str(gains), "--json"])
    assert out["episodes"] == 6 and out["gains"]["kp1"] == [out["best_params"]["kp1_j1"],
                                                            out["best_params"]["kp1_j2"]]
    back = ArmGains.from_mapping("pd-pd", out["gains"])
    assert back.flat() == out["best_params"]
    sim = run_json(capsys, ["simulate", "--plant", "two-link", "--controller", "pd-pd", "--gains", str(gains),
                            "--json"])
    assert sim["cost"] == out["best_cost_estimate"] == simulate(back, plant=TWO).cost  # deterministic episodes


def test_the_study_records_its_plant(tmp_path, capsys, safe_study):
    study, _ = safe_study
    args = ["--controller", "pd-pd", "--study", str(study), "--budget", "6", "--seed", "3"]
    err = fail(capsys, ["tune", "--plant", "paper", "--no-progress", *args])
    assert "was made for a 2-link arm, not the single link" in err
    other = tmp_path / "other.toml"
    other.write_text(OTHER_ARM, encoding="utf-8")
    err = fail(capsys, ["tune", "--plant", str(other), "--no-progress", *args])
    assert "another objective settings" in err and "plant" in err
    single = tmp_path / "single.db"
    assert main(["tune", "--controller", "pd-pd", "--tuner", "random", "--budget", "1", "--study", str(single),
                 "--no-progress"]) == 0
    capsys.readouterr()
    err = fail(capsys, [*TUNE, "--controller", "pd-pd", "--tuner", "random", "--budget", "1", "--study",
                        str(single)])
    assert "was made for the single link, not a 2-link arm" in err


def test_fuzzy_fuzzy_with_fixed_pd_gains_tunes_the_16_flr_bounds(tmp_path, capsys):
    preset = {k: v for k, v in ArmGains.preset("pd-pd").flat().items() if k.rsplit("_j", 1)[0] in
              ("kp1", "kd1", "kp2", "kd2")}
    fixed = tmp_path / "stage1.toml"
    fixed.write_text(ArmGains.preset("pd-pd").to_toml(), encoding="utf-8")
    for source in ("paper", str(fixed)):
        study = tmp_path / f"ff{len(source)}.db"
        out = run_json(capsys, [*TUNE, "--controller", "fuzzy-fuzzy", "--fix-gains", source, "--tuner", "random",
                                "--budget", "2", "--study", str(study), "--json"])
        space = out["space"]
        assert len(space["bounds"]) == 16 and space["fixed"] == preset and space["n"] == 2
        res = load_study(study)
        spec = res.space.spec(res.params[1])
        assert isinstance(spec, ArmGains) and spec.kp1 == ArmGains.preset("pd-pd").kp1
        assert res.cost[1] == simulate(spec, plant=TWO, seed=int(res.seeds[1])).cost or res.diverged[1]


def test_robust_arm_tuning_draws_each_repeats_arm(tmp_path, capsys):
    """--randomize with --repeats: every repeat simulates its own drawn arm (common seeds by default)."""
    study = tmp_path / "r.db"
    out = run_json(capsys, [*TUNE, "--controller", "pd-pd", "--tuner", "random", "--budget", "2", "--repeats", "2",
                            "--randomize", "20", "--torque-limit", "200", "--study", str(study), "--json"])
    assert out["config"]["noise"] == "common" and out["config"]["scenario"]["randomize"]["m"] == ["pct", 20.0]
    res = load_study(study)
    space = arm_default_space("pd-pd", 2)
    seeds = episode_seeds(0, 1, 2, "common")
    scen = Scenario(randomize=20, torque_limit=200.0)
    ref = simulate_batch("pd-pd", space.gains_array([res.params[1]] * 2), plant=TWO, seeds=seeds, scenario=scen)
    assert res.repeat_seeds[1] == tuple(seeds)
    np.testing.assert_array_equal(np.array(res.repeat_costs[1]), ref.cost)
    assert len(set(map(tuple, ref.plants))) == 2  # two different arms


def test_arm_simulate_honours_the_real_machine_options(tmp_path, capsys):
    base = ["simulate", "--plant", "two-link", "--controller", "pd-pd", "--json", "--duration", "3"]
    from flexjoint import SimConfig

    cfg = SimConfig(duration=3.0)
    g = ArmGains.preset("pd-pd")

    def api(scenario: Scenario, seed: int = 0) -> float:
        return float(simulate_batch(g, plant=TWO, seeds=seed, config=cfg, scenario=scenario).cost[0])

    out = run_json(capsys, [*base, "--torque-limit", "20"])
    assert out["peak_torque"] == 20.0 and out["cost"] == api(Scenario(torque_limit=20.0))
    assert out["scenario"]["torque_limit"] == 20.0
    out = run_json(capsys, [*base, "--randomize", "20", "--seed", "5"])
    assert out["cost"] == api(Scenario(randomize=20), 5) != api(Scenario())
    model = tmp_path / "model.toml"
    model.write_text(OTHER_ARM, encoding="utf-8")
    out = run_json(capsys, [*base, "--model-plant", str(model)])
    from flexjoint.arm.params import load_arm

    assert out["cost"] == api(Scenario(model_plant=load_arm(model)))
    out = run_json(capsys, [*base, "--scenario", "mismatch"])
    assert out["cost"] == api(Scenario.preset("mismatch"))


@pytest.mark.parametrize(("extra", "needle"), [
    (["--controller", "lqr"], "unknown arm controller 'lqr'"),
    (["--controller", "pd-pd", "--targets", "1", "2", "3"], "one value per joint"),
    (["--controller", "pd-pd", "--model-plant", "paper"], "the model of an arm is 'two-link'"),
    (["--controller", "pd-pd", "--model-plant", "ARM3"], "has 3 links"),
    (["--controller", "fuzzy-fuzzy", "--fix-gains", "GAINS3"], "for 3 joints"),
    (["--controller", "pd-pd", "--space", "SPACE1"], "unknown parameter(s) 'kp1'"),
    (["--controller", "pd-pd", "--randomize", "RAND"], "percentages"),
    (["--controller", "pd-pd", "--fix-gains", "paper"], "no free parameter"),
])
def test_bad_arm_tune_input_exits_2(tmp_path, capsys, extra, needle):
    files = {
        "GAINS3": ("g3.toml", "kp1 = [1.0, 1.0, 1.0]\nkd1 = [1.0, 1.0, 1.0]\nkp2 = [1.0, 1.0, 1.0]\n"
                              "kd2 = [1.0, 1.0, 1.0]\n"),
        "SPACE1": ("space.toml", "[bounds]\nkp1 = [0.0, 10.0]\n"),
        "ARM3": ("arm3.toml", "[arm]\nm = [1.0, 1.0, 1.0]\nl = [0.8, 0.8, 0.8]\nlc = [0.4, 0.4, 0.4]\n"
                              "I = [0.8, 0.8, 0.8]\nJ = [0.3, 0.3, 0.3]\nK = [100.0, 100.0, 100.0]\n"
                              "B = [0.1, 0.1, 0.1]\n"),
        "RAND": ("rand.toml", "[k]\nlow = 90.0\nhigh = 110.0\n"),
    }
    argv = []
    for a in extra:
        if a in files:
            name, text = files[a]
            (tmp_path / name).write_text(text, encoding="utf-8")
            a = str(tmp_path / name)
        argv.append(a)
    study = tmp_path / "bad.db"
    err = fail(capsys, [*TUNE, "--tuner", "random", "--budget", "2", "--study", str(study), *argv])
    assert needle in err, err
    assert not study.exists()


def test_tune_help_names_the_arm(capsys):
    with pytest.raises(SystemExit):
        main(["tune", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "two-link" in text and "[arm]" in text and "docs/arm.md" in text and "--targets" in text
