"""The arm on the command line: ``simulate``/``analyze --plant two-link|ARM.toml`` and ``flexjoint arm``.

The JSON is checked against the Python API (simulate_arm, arm_linearize + arm_discretize),
bad input against the one-line, exit-2 contract.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from flexjoint import Reference, simulate
from flexjoint.arm import ArmGains, ArmParams
from flexjoint.arm.analysis import arm_discretize, arm_linearize
from flexjoint.arm.cli import METRIC_KEYS
from flexjoint.cli import main

TWO = ArmParams.preset("two-link")
ARM3 = """
[arm]
g = 9.81
m = [1.0, 0.8, 0.5]
l = [0.8, 0.6, 0.4]
lc = [0.4, 0.3, 0.2]
I = [0.6, 0.4, 0.3]
J = [0.4, 0.3, 0.2]
K = [100.0, 80.0, 60.0]
B = [0.1, 0.0, 0.05]
"""
GAINS3 = "kp1 = [30.0, 30.0, 30.0]\nkd1 = [4.0, 4.0, 4.0]\nkp2 = [80.0, 80.0, 80.0]\nkd2 = [6.0, 6.0, 6.0]\n"


def run_json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def fail(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == "" and len(err.splitlines()) == 1 and err.startswith("flexjoint: error:"), err
    assert "Traceback" not in err
    return err


def test_two_link_pd_pd_runs_as_is_with_the_documented_keys(capsys):
    data = run_json(capsys, ["simulate", "--plant", "two-link", "--controller", "pd-pd", "--json"])
    for key in METRIC_KEYS:
        assert key in data and f"{key}_per_joint" in data and len(data[f"{key}_per_joint"]) == 2
    assert data["diverged"] is False and data["n_joints"] == 2 and data["targets"] == [1.0, 0.5]
    tr = simulate(ArmGains.preset("pd-pd"), plant=TWO)
    assert data["cost"] == tr.cost and data["cost_per_joint"] == list(tr.cost_per_joint)
    assert data["peak_torque"] == max(data["peak_torque_per_joint"]) == tr.metrics.peak_torque
    assert data["peak_torque_per_joint"] == [m.peak_torque for m in tr.joint_metrics]
    assert data["overshoot_pct_per_joint"] == [m.overshoot_pct for m in tr.joint_metrics]


def test_reference_options_per_joint(capsys):
    data = run_json(capsys, ["simulate", "--plant", "two-link", "--controller", "fuzzy-pd", "--reference", "sine",
                             "--ref-frequency", "2", "--targets", "0.3", "-0.2", "--disturbance", "uniform",
                             "--seed", "4", "--duration", "2", "--json"])
    from flexjoint import SimConfig

    tr = simulate(ArmGains.preset("fuzzy-pd"), plant=TWO, seed=4, disturbance="uniform",
                  reference=[Reference("sine", amplitude=0.3, omega=2.0), Reference("sine", amplitude=-0.2, omega=2.0)],
                  config=SimConfig(duration=2.0))
    assert data["cost"] == tr.cost and data["targets"] == [0.3, -0.2]
    both = run_json(capsys, ["simulate", "--plant", "two-link", "--ref-amplitude", "0.7", "--json"])
    assert both["targets"] == [0.7, 0.7]


def test_arm_file_of_three_links_with_a_gains_file(tmp_path, capsys):
    arm, gains = tmp_path / "arm.toml", tmp_path / "g.toml"
    arm.write_text(ARM3)
    gains.write_text(GAINS3)
    x0 = ["0.1"] + ["0"] * 11
    data = run_json(capsys, ["simulate", "--plant", str(arm), "--controller", "pd-pd", "--gains", str(gains),
                             "--x0", *x0, "--targets", "0.5", "0.3", "-0.2", "--json"])
    assert data["n_joints"] == 3 and len(data["cost_per_joint"]) == 3 and not data["diverged"]
    out = tmp_path / "run"
    written = run_json(capsys, ["simulate", "--plant", str(arm), "--controller", "pd-pd", "--gains", str(gains),
                                "--output", str(out), "--json"])
    assert written["cost"] != data["cost"]  # x0 differs
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "q_1", "q_2", "q_3"] and "e1_3" in header and "theta_d_2" in header
    assert (out / "trajectory.png").stat().st_size > 0 and (out / "manifest.json").exists()
    saved = json.loads((out / "run.json").read_text())
    assert len(saved["metrics_per_joint"]) == 3 and saved["plant"]["arm"]["K"] == [100.0, 80.0, 60.0]
    again = run_json(capsys, ["simulate", "--plant", str(arm), "--controller", "pd-pd", "--gains",
                              str(out / "gains.toml"), "--json"])
    assert again["cost"] == written["cost"]  # the saved gains file reads back


@pytest.mark.parametrize(("text", "needle"), [
    ("[arm]\nm = [1.0]\n", "missing l, lc, I, J, K, B"),
    ("[arm]\nm = [1.0, 1.0]\nl = [0.5]\nlc = [0.2]\nI = [0.1]\nJ = [0.1]\nK = [10.0]\nB = [0.0]\n", "lengths"),
    ("[arm]\nm = [1.0]\nl = [0.5]\nlc = [0.6]\nI = [0.1]\nJ = [0.1]\nK = [10.0]\nB = [0.0]\n", "exceeds l[1]"),
    ("[arm]\nm = [-1.0]\nl = [0.5]\nlc = [0.2]\nI = [0.1]\nJ = [0.1]\nK = [10.0]\nB = [0.0]\n", "m[1]"),
    ("[arm]\nm = [1.0]\nl = [0.5]\nlc = [0.2]\nI = [0.1]\nJ = [0.1]\nK = [10.0]\nB = [0.0]\nmass = 3\n",
     "unknown key"),
    ("[arm]\nm = 1.0\nl = [0.5]\nlc = [0.2]\nI = [0.1]\nJ = [0.1]\nK = [10.0]\nB = [0.0]\n", "sequence"),
    ("[arm]\nm = [1.0\n", "not valid TOML"),
])
def test_bad_arm_files_exit_2(tmp_path, capsys, text, needle):
    f = tmp_path / "arm.toml"
    f.write_text(text)
    assert needle in fail(capsys, ["simulate", "--plant", str(f)])


def test_bad_arm_arguments_exit_2(tmp_path, capsys):
    arm = tmp_path / "arm.toml"
    arm.write_text(ARM3)
    g2 = tmp_path / "g2.toml"
    g2.write_text("kp1 = [1.0, 1.0]\nkd1 = [1.0, 1.0]\nkp2 = [1.0, 1.0]\nkd2 = [1.0, 1.0]\n")
    assert "no default gains" in fail(capsys, ["simulate", "--plant", str(arm)])
    assert "for 2 joints" in fail(capsys, ["simulate", "--plant", str(arm), "--controller", "pd-pd",
                                           "--gains", str(g2)])
    assert "unknown arm controller" in fail(capsys, ["simulate", "--plant", "two-link", "--controller", "single-pd"])
    assert "expected 8 arguments" in fail(capsys, ["simulate", "--plant", "two-link", "--x0", "0", "0", "0", "0"])
    assert "expected 4 arguments" in fail(capsys, ["simulate", "--x0", "0", "0"])
    assert "one value per joint" in fail(capsys, ["simulate", "--plant", "two-link", "--targets", "1"])
    assert "--targets" in fail(capsys, ["simulate", "--targets", "1", "2"])
    assert "not both" in fail(capsys, ["simulate", "--plant", "two-link", "--targets", "1", "2",
                                       "--ref-amplitude", "1"])
    assert "--set-point" in fail(capsys, ["analyze", "--plant", "two-link", "--set-point", "1"])
    assert "single link" in fail(capsys, ["analyze", "--plant", "two-link", "--bounds", "1", "0", "0", "0"])


def test_analyze_two_link_matches_the_api(capsys):
    data = run_json(capsys, ["analyze", "--plant", "two-link", "--controller", "fuzzy-fuzzy", "--json"])
    lin = arm_linearize(ArmGains.preset("fuzzy-fuzzy"), TWO, [1.0, 0.5])
    assert data["max_real_eig"] == lin.max_real_eig and data["set_point"] == [1.0, 0.5]
    for m in ("zoh", "euler", "rk4"):
        assert data["spectral_radius"][m] == arm_discretize(lin, m).spectral_radius
    assert data["fast_check"]["spectral_radius"] == pytest.approx(data["spectral_radius"]["euler"], rel=1e-10)
    np.testing.assert_allclose(data["equilibrium"]["u"], lin.equilibrium.u)
    other = run_json(capsys, ["analyze", "--plant", "two-link", "--targets", "0.2", "-0.4", "--json"])
    assert other["set_point"] == [0.2, -0.4]
    assert main(["analyze", "--plant", "two-link"]) == 0
    assert "spectral radius" in capsys.readouterr().out


def test_arm_report_help(capsys):
    with pytest.raises(SystemExit):
        main(["arm", "--help"])
    assert "--quick" in capsys.readouterr().out
    assert "required" in fail(capsys, ["arm"])


@pytest.mark.slow
def test_arm_report_quick(tmp_path, capsys):
    from flexjoint._output import verify_manifest
    from flexjoint.arm.report import ARM_REPORT_FILES

    out = tmp_path / "rep"
    data = run_json(capsys, ["arm", "--output", str(out), "--quick", "--json"])
    assert set(verify_manifest(out)["files"]) == set(ARM_REPORT_FILES)
    t = data["tuning"]
    assert t["pd_pd"]["dim"] == 8 and t["flr_fuzzy_fuzzy"]["dim"] == 16
    assert t["pd_pd"]["unstable_episodes"] == 0 and t["flr_fuzzy_fuzzy"]["unstable_episodes"] == 0
    assert t["pd_pd"]["gap_to_de_pct"] == pytest.approx(100 * (t["pd_pd"]["best_cost"]
                                                               / t["de_reference"]["best_cost"] - 1))
    report = (out / "report.md").read_text()
    assert "Trajectory tracking" in report and f"{t['pd_pd']['best_cost']:.6g}" in report
    # the tuned gains file is an arm gains file simulate reads back to the same cost
    again = run_json(capsys, ["simulate", "--plant", "two-link", "--controller", "pd-pd", "--gains",
                              str(out / "tuned-pd-pd.toml"), "--json"])
    assert again["cost"] == data["step_tuned_gains"]["tuned pd-pd"]["cost"]
