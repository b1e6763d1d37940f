from __future__ import annotations

import io
import json
import math
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexjoint import ConfigError, StudyError
from flexjoint.tuning import Objective, Study, default_space, export_csv, load_study, run_study
from flexjoint.tuning.cli import main as tune_main

SPACE = default_space("pd-pd")
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _record(res):
    return (res.params, res.cost.tolist(), res.objective.tolist(), res.diverged.tolist(),
            res.seeds.tolist())


def test_same_seed_same_study_and_different_seed_differs():
    a = run_study(SPACE, tuner="random", seed=4, budget=15, disturbance="uniform")
    b = run_study(SPACE, tuner="random", seed=4, budget=15, disturbance="uniform")
    c = run_study(SPACE, tuner="random", seed=5, budget=15, disturbance="uniform")
    assert _record(a) == _record(b)
    assert _record(a) != _record(c)
    assert a.episodes == 15 and not a.interrupted


def test_result_fields_and_strict_json():
    r = run_study(SPACE, tuner="random", seed=0, budget=20)
    d = r.to_dict(history=True)
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text)["episodes"] == 20
    for key in ("best_cost", "best_params", "episodes", "unstable_episodes", "wall_time_s"):
        assert key in d
    assert r.best_cost == np.min(r.cost[~r.diverged])
    assert set(r.best_params) == {"kp1", "kd1", "kp2", "kd2"}
    assert r.best_spec is not None and r.best_spec.name == "pd-pd"
    bsf = r.best_so_far
    assert np.all(np.diff(bsf[np.isfinite(bsf)]) <= 0) and bsf[-1] == r.best_cost
    # diverged episodes: raw cost inf, penalty told, counted unstable
    assert r.diverged.any()
    assert np.all(r.objective[r.diverged] == 1e4) and np.all(np.isinf(r.cost[r.diverged]))
    assert r.stable is not None
    assert r.unstable_episodes == int((r.diverged | ~r.stable).sum()) >= int(r.diverged.sum())
    assert r.wall_time_s >= r.sim_time_s + r.tuner_time_s - 1e-9
    assert "best single episode J" in r.summary() and "recommended (best episode)" in r.summary()
    # a tuner without a recommendation: the study recommends the best episode
    rec = r.recommendation
    assert rec is not None and rec.source == "best episode" and rec.episodes == (r.best_index,)
    assert r.best_cost_estimate == r.best_cost and r.best_cost_stderr == 0.0  # deterministic objective
    assert d["best_cost_estimate"] == r.best_cost and d["best_cost_stderr"] == 0.0
    assert d["best_episode_params"] == r.best_params and d["recommendation_source"] == "best episode"


def test_unstable_count_uses_the_spectral_radius():
    from flexjoint.analysis import spectral_radius_batch

    r = run_study(SPACE, tuner="random", seed=2, budget=25)
    rho = spectral_radius_batch("pd-pd", r.gains())
    assert r.stable is not None
    np.testing.assert_array_equal(r.stable, rho < 1.0)
    assert r.unstable_episodes == int(np.sum(r.diverged | (rho >= 1.0)))


def test_file_study_resumes_to_a_larger_budget(tmp_path):
    path = tmp_path / "s.sqlite"
    first = run_study(SPACE, path, tuner="paper", seed=1, budget=7)
    assert first.episodes == 7
    more = run_study(SPACE, path, tuner="paper", seed=1, budget=11)
    straight = run_study(SPACE, tuner="paper", seed=1, budget=11)
    assert _record(more) == _record(straight)
    assert more.params[:7] == first.params
    # a smaller budget reports the prefix, running nothing
    prefix = run_study(SPACE, path, tuner="paper", seed=1, budget=5)
    assert _record(prefix) == tuple(x[:5] for x in _record(straight))
    loaded = load_study(path)
    assert loaded.episodes == 11  # the stored budget is the last one run to: nothing hidden


def test_budget_is_written_only_when_episodes_are_run_under_it(tmp_path, monkeypatch):
    """Opening with another budget, or a resume refused before any episode, changes nothing."""
    from flexjoint.tuning.tuners import PaperTuner

    path = tmp_path / "s.sqlite"
    run_study(SPACE, path, tuner="paper", seed=1, budget=4)
    with Study(path, SPACE, tuner="paper", seed=1, budget=9) as st:
        assert st.result().budget == 9  # this handle's view
    assert load_study(path).budget == 4

    def refuse(self, history, state):
        raise StudyError("replayed history does not match")

    monkeypatch.setattr(PaperTuner, "restore", refuse)
    with pytest.raises(StudyError, match="does not match"), Study(path, SPACE, tuner="paper", seed=1, budget=9) as st:
        st.run(progress=False)
    assert load_study(path).budget == 4
    monkeypatch.undo()
    assert run_study(SPACE, path, tuner="paper", seed=1, budget=6).episodes == 6
    assert load_study(path).budget == 6


def test_resume_after_keyboard_interrupt_never_reruns(tmp_path, monkeypatch):
    path = tmp_path / "s.sqlite"
    calls = {"n": 0}
    real = Objective.evaluate_many

    def flaky(self, params_list, seeds_list):
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt
        return real(self, params_list, seeds_list)

    monkeypatch.setattr(Objective, "evaluate_many", flaky)
    with Study(path, SPACE, tuner="tpe", seed=3, budget=12) as st:
        res = st.run(progress=False)
    assert res.interrupted and res.episodes == 5
    calls["n"] = 100
    with Study(path, SPACE, tuner="tpe", seed=3, budget=12) as st:
        assert st.n_done == 5
        res2 = st.run(progress=False)
    assert calls["n"] == 100 + 7  # only the 7 missing episodes were simulated
    monkeypatch.setattr(Objective, "evaluate_many", real)
    straight = run_study(SPACE, tuner="tpe", seed=3, budget=12)
    assert _record(res2) == _record(straight) and not res2.interrupted


def test_de_resume_mid_generation(tmp_path):
    path = tmp_path / "de.sqlite"
    run_study(SPACE, path, tuner="de", seed=0, budget=90)  # 60 members per generation
    res = run_study(SPACE, path, tuner="de", seed=0, budget=200)
    straight = run_study(SPACE, tuner="de", seed=0, budget=200)
    assert _record(res) == _record(straight)


@pytest.mark.parametrize(
    ("kwargs", "what"),
    [
        ({"tuner": "random"}, "tuner"),
        ({"seed": 9}, "seed"),
        ({"disturbance": "uniform"}, "objective settings"),
        ({"tuner_options": {"kappa": 1.0}}, "tuner options"),
        ({"repeats": 2}, "objective settings"),
    ],
)
def test_reopening_with_other_settings_is_a_study_error(tmp_path, kwargs, what):
    path = tmp_path / "s.sqlite"
    run_study(SPACE, path, tuner="paper", seed=1, budget=2)
    args = {"tuner": "paper", "seed": 1, "budget": 3, **kwargs}
    with pytest.raises(StudyError, match=what) as ei:
        Study(path, SPACE, **args)
    assert "\n" not in str(ei.value) and "another --study path" in str(ei.value)
    # front ends that pick the file themselves name their own fix
    with pytest.raises(StudyError, match="use another --output directory"):
        Study(path, SPACE, **args, elsewhere="another --output directory")


def test_other_controller_or_space_is_a_study_error(tmp_path):
    path = tmp_path / "s.sqlite"
    run_study(SPACE, path, tuner="random", budget=2)
    with pytest.raises(StudyError, match="controller"):
        Study(path, default_space("single-pd"), tuner="random", budget=2)
    with pytest.raises(StudyError, match="search space"):
        Study(path, SPACE.with_bounds({"kp1": (1.0, 2.0)}), tuner="random", budget=2)


def test_corrupt_and_foreign_files(tmp_path):
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database at all" * 100)
    with pytest.raises(StudyError, match="not a flexjoint study"):
        Study(junk, SPACE, tuner="random", budget=2)
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    with pytest.raises(StudyError, match="not a flexjoint study"):
        Study(other, SPACE, tuner="random", budget=2)
    with pytest.raises(StudyError, match="directory"):
        Study(tmp_path, SPACE, tuner="random", budget=2)
    with pytest.raises(StudyError, match="not found"):
        load_study(tmp_path / "missing.sqlite")


def test_second_opener_gets_a_study_error(tmp_path):
    path = tmp_path / "s.sqlite"
    with Study(path, SPACE, tuner="random", budget=2):
        with pytest.raises(StudyError, match="another process"):
            Study(path, SPACE, tuner="random", budget=2)
        code = (
            "from flexjoint.tuning import Study, default_space\n"
            "from flexjoint import StudyError\n"
            "try:\n"
            f"    Study({str(path)!r}, default_space('pd-pd'), tuner='random', budget=2)\n"
            "except StudyError as e:\n"
            "    print('LOCKED', e)\n"
        )
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env={"PYTHONPATH": SRC, "PATH": "/usr/bin:/bin"}, check=True)
        assert out.stdout.startswith("LOCKED") and "pid" in out.stdout
    # released on close: can reopen
    with Study(path, SPACE, tuner="random", budget=2) as st:
        assert st.n_done == 0


def test_export_csv(tmp_path):
    path = tmp_path / "s.sqlite"
    res = run_study(SPACE, path, tuner="random", seed=0, budget=6)
    csv_path = export_csv(path, tmp_path / "s.csv")
    rows = csv_path.read_text("utf-8").splitlines()
    assert rows[0].startswith("episode,kp1,kd1,kp2,kd2,cost,objective,diverged")
    assert len(rows) == 7
    first = rows[1].split(",")
    assert float(first[1]) == res.params[0]["kp1"]


def test_bad_arguments():
    with pytest.raises(ConfigError):
        Study(None, SPACE, tuner="nope")
    with pytest.raises(ValueError, match="budget"):
        Study(None, SPACE, budget=0)
    with pytest.raises(ValueError, match="seed"):
        Study(None, SPACE, seed=-3)
    with pytest.raises(ConfigError, match="noise"):
        Study(None, SPACE, noise="loud")


# ----------------------------------------------------------------------- CLI
def test_cli_json_and_export(tmp_path, capsys):
    study = tmp_path / "c.sqlite"
    code = tune_main(["--controller", "pd-pd", "--study", str(study), "--budget", "6", "--seed", "2",
                      "--tuner", "random", "--json", "--export", str(tmp_path / "c.csv"),
                      "--gains-out", str(tmp_path / "g.toml"), "--no-progress"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("best_cost", "best_params", "episodes", "unstable_episodes", "wall_time_s"):
        assert key in out
    assert out["episodes"] == 6 and (tmp_path / "c.csv").exists()
    from flexjoint import load_gains

    spec = load_gains(tmp_path / "g.toml", "pd-pd")
    assert spec.kp1 == out["best_params"]["kp1"]
    # rerunning resumes (nothing left to run) and reports the same
    assert tune_main(["--controller", "pd-pd", "--study", str(study), "--budget", "6", "--seed", "2",
                      "--tuner", "random", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["best_params"] == out["best_params"]


def test_cli_errors_are_one_line(tmp_path, capsys):
    study = tmp_path / "c.sqlite"
    assert tune_main(["--controller", "pd-pd", "--study", str(study), "--tuner", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexjoint: error: unknown tuner") and err.count("\n") == 1
    assert tune_main(["--controller", "pd-pd"]) == 2  # --study missing
    assert "--study" in capsys.readouterr().err


def test_cli_fix_gains_runs_stage2(tmp_path, capsys):
    study = tmp_path / "s2.sqlite"
    assert tune_main(["--controller", "pd-fuzzy", "--study", str(study), "--budget", "3",
                      "--tuner", "random", "--fix-gains", "paper", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["space"]["fixed"] == {"kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636}
    assert len(out["space"]["bounds"]) == 4


def test_cli_interrupt_returns_130(tmp_path, capsys, monkeypatch):
    def boom(self, params_list, seeds_list):
        raise KeyboardInterrupt

    monkeypatch.setattr(Objective, "evaluate_many", boom)
    code = tune_main(["--controller", "pd-pd", "--study", str(tmp_path / "i.sqlite"),
                      "--tuner", "random", "--budget", "5", "--json"])
    cap = capsys.readouterr()
    assert code == 130
    assert "interrupted; rerun the same command to resume" in cap.err
    assert json.loads(cap.out)["interrupted"] is True


def test_lead_cli_dispatches_tune(tmp_path, capsys):
    from flexjoint.cli import main

    code = main(["tune", "--controller", "single-pd", "--study", str(tmp_path / "m.sqlite"),
                 "--budget", "3", "--tuner", "random", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 3 and (out["best_cost"] is None or math.isfinite(out["best_cost"]))


# ----------------------------------------------------------------------- audit
def test_csv_export_is_timing_free_unless_asked(tmp_path):
    res = run_study(SPACE, tmp_path / "s.db", tuner="random", seed=1, budget=4)
    plain = res.to_csv(tmp_path / "a.csv").read_text("utf-8").splitlines()
    assert plain[0] == ("episode,kp1,kd1,kp2,kd2,cost,objective,diverged,stable,unstable,seed,best_so_far")
    timed = res.to_csv(tmp_path / "b.csv", timing=True).read_text("utf-8").splitlines()
    assert timed[0].endswith(",seed,wall_time_s,sim_time_s,tuner_time_s,best_so_far")
    assert float(timed[1].split(",")[-4]) == res.wall_time[0]
    # the same study gives the same bytes, and reading it back gives the same file
    again = export_csv(tmp_path / "s.db", tmp_path / "c.csv")
    assert again.read_bytes() == (tmp_path / "a.csv").read_bytes()
    assert export_csv(res, tmp_path / "d.csv", timing=True).read_text("utf-8").splitlines()[0] == timed[0]


def test_cli_export_timing_adds_the_measured_columns(tmp_path, capsys):
    base = ["--controller", "pd-pd", "--study", str(tmp_path / "t.db"), "--budget", "3", "--tuner", "random",
            "--no-progress"]
    assert tune_main([*base, "--export", str(tmp_path / "plain.csv")]) == 0
    assert tune_main([*base, "--export", str(tmp_path / "timed.csv"), "--export-timing"]) == 0
    capsys.readouterr()
    plain = (tmp_path / "plain.csv").read_text("utf-8").splitlines()[0].split(",")
    timed = (tmp_path / "timed.csv").read_text("utf-8").splitlines()[0].split(",")
    assert not {"wall_time_s", "sim_time_s", "tuner_time_s"} & set(plain)
    assert [c for c in timed if c not in ("wall_time_s", "sim_time_s", "tuner_time_s")] == plain


class _Terminal(io.StringIO):
    """Standard error that says it is a terminal, so the study shows its tqdm bar."""

    def isatty(self):
        return True


def test_progress_bar_shows_episodes_best_cost_and_rate(tmp_path, monkeypatch):
    path = tmp_path / "p.db"
    with Study(path, SPACE, tuner="random", seed=3, budget=3) as st:
        st.run(progress=False)
    err = _Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    with Study(path, SPACE, tuner="random", seed=3, budget=8) as st:
        res = st.run(progress=True, batch=2)
    text = err.getvalue()
    assert "random pd-pd" in text  # default label: tuner and controller
    assert "3/8" in text and "8/8" in text  # starts at the resumed count, ends at the budget
    assert f"best J {res.best_cost:.5g} rad" in text
    assert re.search(r"\d\d:\d\d<\d\d:\d\d", text)  # elapsed < remaining (ETA)
    assert re.search(r"[\d.]+(ep/s|s/ep)", text)  # rate in episodes
    # no bar when standard error is not a terminal
    quiet = io.StringIO()
    monkeypatch.setattr(sys, "stderr", quiet)
    run_study(SPACE, tuner="random", budget=2, progress=True)
    assert quiet.getvalue() == ""


def test_a_new_study_file_appears_complete(tmp_path, monkeypatch):
    """The study file is created with its definition in one step: never empty, even if killed."""
    import flexjoint.tuning.study as study_mod

    path = tmp_path / "s.db"
    seen = []
    real_connect = study_mod._connect

    def connect(p, *args, **kwargs):
        if p is not None:
            check = sqlite3.connect(f"{Path(p).resolve().as_uri()}?immutable=1", uri=True)
            try:
                seen.append(check.execute("SELECT controller FROM study").fetchone())
            finally:
                check.close()
        return real_connect(p, *args, **kwargs)

    monkeypatch.setattr(study_mod, "_connect", connect)
    with Study(path, SPACE, tuner="random", budget=2) as st:
        st.run(progress=False)
    assert seen == [("pd-pd",)]
    monkeypatch.undo()

    # interrupted while the definition is written: no study, temporary or lock file is left
    other = tmp_path / "other"
    other.mkdir()
    real_create = Study._create

    def interrupted(self, mine, conn=None):
        if conn is not None:
            raise KeyboardInterrupt
        return real_create(self, mine, conn)

    monkeypatch.setattr(Study, "_create", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Study(other / "s.db", SPACE, tuner="random", budget=2)
    assert list(other.iterdir()) == []
    monkeypatch.undo()
    with Study(other / "s.db", SPACE, tuner="random", budget=2) as st:
        assert st.run(progress=False).episodes == 2


# ---- refused runs, 0-episode studies, other flexjoint versions, read-only folders -----------
import errno  # noqa: E402
import os  # noqa: E402
import warnings  # noqa: E402

from flexjoint.tuning import StudyVersionWarning  # noqa: E402
from flexjoint.tuning.safe import NoCertifiedGainsError  # noqa: E402


def _study_files(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def test_a_refused_tune_leaves_no_study_behind_and_the_suggested_fix_works(tmp_path, capsys):
    """safe-bo finds no certified single-PD gain: exit 2, no study file; --tuner random then runs."""
    study = tmp_path / "sp.db"
    argv = ["--controller", "single-pd", "--study", str(study), "--budget", "5", "--no-progress"]
    assert tune_main(argv) == 2
    err = capsys.readouterr().err
    assert "no gain set" in err and len(err.strip().splitlines()) == 1
    assert _study_files(tmp_path) == []
    assert tune_main([*argv, "--tuner", "random"]) == 0
    assert load_study(study).episodes == 5


def test_a_refused_run_keeps_a_study_it_did_not_create(tmp_path):
    path = tmp_path / "sp.db"
    with Study(path, default_space("single-pd"), tuner="random", budget=2):
        pass  # an existing (empty) study made earlier
    before = path.read_bytes()
    with pytest.raises(NoCertifiedGainsError), Study(path, default_space("single-pd"), budget=2) as st:
        st.run(progress=False)
    assert path.read_bytes() == before  # not deleted, and not changed: no episode was committed


def test_a_study_without_episodes_is_adopted_by_other_settings(tmp_path):
    path = tmp_path / "s.db"
    with Study(path, SPACE, tuner="random", seed=1, budget=3):
        pass  # killed or closed before any episode
    res = run_study(default_space("single-pd"), path, tuner="de", seed=2, budget=3)
    assert (res.controller, res.tuner, res.seed, res.episodes) == ("single-pd", "de", 2, 3)
    assert load_study(path).tuner == "de"
    with pytest.raises(StudyError, match="another tuner"):  # with episodes it is a study like any other
        Study(path, default_space("single-pd"), tuner="random", seed=2, budget=3)


def _set_definition(path: Path, **values: object) -> None:
    conn = sqlite3.connect(path)
    try:
        for key, value in values.items():
            conn.execute(f"UPDATE study SET {key} = ? WHERE id = 1", (value,))
        conn.commit()
    finally:
        conn.close()


def test_a_study_from_another_version_resumes_with_a_warning(tmp_path, capsys):
    path = tmp_path / "s.db"
    run_study(SPACE, path, tuner="random", budget=3)
    _set_definition(path, flexjoint_version="0.0.1")
    with pytest.warns(StudyVersionWarning, match="written by flexjoint 0.0.1") as record:
        st = Study(path, SPACE, tuner="random", budget=5)
    assert record[0].filename == __file__  # points at the caller
    with st:
        assert "0.0.1" in (st.version_note or "")
        assert st.run(progress=False).episodes == 5
    argv = ["--controller", "pd-pd", "--tuner", "random", "--study", str(path), "--budget", "6", "--no-progress"]
    assert tune_main(argv) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("flexjoint: warning: study") and "0.0.1" in err[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with Study(tmp_path / "fresh.db", SPACE, tuner="random", budget=1) as fresh:
            assert fresh.version_note is None


def test_another_study_schema_is_refused_with_the_fix(tmp_path, capsys):
    path = tmp_path / "s.db"
    run_study(SPACE, path, tuner="random", budget=2)
    _set_definition(path, flexjoint_version="9.1.0", schema_version=2)
    before = path.read_bytes()
    with pytest.raises(StudyError) as info:
        Study(path, SPACE, tuner="random", budget=2)
    msg = str(info.value)
    assert "schema 2" in msg and "pip install 'flexjoint==9.1.0'" in msg and "another --study path" in msg
    assert tune_main(["--controller", "pd-pd", "--tuner", "random", "--study", str(path), "--budget", "2",
                      "--no-progress"]) == 2
    assert "flexjoint==9.1.0" in capsys.readouterr().err
    assert path.read_bytes() == before


@pytest.mark.parametrize(("code", "needle"), [
    (errno.EROFS, "read-only file system"),
    (errno.EACCES, "no permission to create files"),
])
def test_lock_errors_say_what_is_really_wrong(tmp_path, monkeypatch, code, needle):
    """A read-only or unwritable folder: the message names that, not "remove it"."""
    real_open = os.open

    def refusing_open(path, flags, *args, **kwargs):
        if str(path).endswith(".lock"):
            raise OSError(code, os.strerror(code), str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", refusing_open)
    with pytest.raises(StudyError) as info:
        Study(tmp_path / "s.db", SPACE, tuner="random", budget=2)
    msg = str(info.value)
    assert needle in msg and "writable directory" in msg and "remove it" not in msg
    assert _study_files(tmp_path) == []


def test_lock_error_in_a_really_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        probe = ro / "probe"
        try:
            probe.write_text("x")
        except PermissionError:
            pass
        else:
            probe.unlink()
            pytest.skip("root writes into read-only folders")
        with pytest.raises(StudyError, match="no permission to create files") as info:
            Study(ro / "s.db", SPACE, tuner="random", budget=2)
        assert "remove it" not in str(info.value)
    finally:
        os.chmod(ro, 0o755)
