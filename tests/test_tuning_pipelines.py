from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flexjoint import ConfigError, load_gains
from flexjoint.tuning import (
    PROTOCOL_STUDIES,
    convergence_data,
    default_space,
    plot_convergence,
    run_study,
    tune_paper_protocol,
)


def test_protocol_serial_with_files(tmp_path):
    res = tune_paper_protocol(tuner="random", seed=0, budget=10, study_dir=tmp_path, parallel=False)
    assert list(res.studies) == list(PROTOCOL_STUDIES)
    stage1 = res.studies["stage1"]
    stage2 = res.studies["stage2"]
    assert stage2.space.fixed == dict(stage1.best_params)
    assert stage2.space.dim == 8
    assert res.studies["fuzzy-pd"].space.dim == 4 and res.studies["pd-fuzzy"].space.dim == 4
    assert res.studies["single-pd"].space.names == ("kp", "kd")
    # stage 1 is exactly `flexjoint tune --controller pd-pd --seed 0`
    alone = run_study(default_space("pd-pd"), tuner="random", seed=0, budget=10)
    assert alone.params == stage1.params
    written = res.write_gains(tmp_path / "gains")
    for name, path in written.items():
        spec = load_gains(path, name)
        assert spec == res.specs[name]
    assert res.specs["fuzzy-fuzzy"].kp1 == stage1.best_params["kp1"]
    json.dumps(res.to_dict(), allow_nan=False)
    assert "stage2" in res.summary()
    # rerun resumes every study from its file: identical result
    again = tune_paper_protocol(tuner="random", seed=0, budget=10, study_dir=tmp_path, parallel=False)
    assert {k: v.params for k, v in again.studies.items()} == {k: v.params for k, v in res.studies.items()}


def test_protocol_parallel_equals_serial():
    par = tune_paper_protocol(tuner="random", seed=1, budget=6, parallel=True)
    ser = tune_paper_protocol(tuner="random", seed=1, budget=6, parallel=False)
    assert {k: v.params for k, v in par.studies.items()} == {k: v.params for k, v in ser.studies.items()}
    assert par.specs == ser.specs


def test_protocols_in_one_pool_equal_separate_protocols(tmp_path):
    """tune_protocols: the studies of two tuners share workers, results as if run apart."""
    from flexjoint.tuning import tune_protocols

    both = tune_protocols(["random", "paper"], seed=2, budget=6, study_dirs={"random": tmp_path / "r"},
                          parallel=True, workers=3)
    assert list(both) == ["random", "paper"]
    for tuner, res in both.items():
        alone = tune_paper_protocol(tuner=tuner, seed=2, budget=6, parallel=False)
        assert {k: v.params for k, v in res.studies.items()} == {k: v.params for k, v in alone.studies.items()}
        assert res.specs == alone.specs
        assert res.settings["tuner"] == tuner
    assert sorted(p.name for p in (tmp_path / "r").iterdir() if p.suffix == ".sqlite") == sorted(
        ["stage1_pd-pd.sqlite", "ablation_single-pd.sqlite", "stage2_fuzzy-fuzzy.sqlite",
         "ablation_fuzzy-pd.sqlite", "ablation_pd-fuzzy.sqlite"])
    with pytest.raises(ConfigError, match="distinct"):
        tune_protocols(["random", "random"])
    with pytest.raises(ConfigError, match="not run"):
        tune_protocols(["random"], study_dirs={"paper": tmp_path})
    with pytest.raises(ConfigError, match="workers"):
        tune_protocols(["random"], workers=0)


def test_convergence_data_and_figure(tmp_path):
    runs = [run_study(default_space("pd-pd"), tuner="random", seed=s, budget=12) for s in range(3)]
    cd = convergence_data(runs)
    assert cd.curves.shape == (3, 12)
    assert np.all(cd.low <= cd.median + 1e-12) and np.all(cd.median <= cd.high + 1e-12)
    final = cd.at(12)
    assert final["min"] == min(r.best_cost for r in runs)
    json.dumps(cd.to_dict(), allow_nan=False)
    arr = convergence_data(np.array([[5.0, np.inf, 3.0, 4.0]]))
    assert math.isnan(convergence_data(np.array([[np.inf, 2.0]])).median[0])
    assert arr.median.tolist() == [5.0, 5.0, 3.0, 3.0]
    files = plot_convergence({"random": runs, "one": runs[0]}, tmp_path / "conv", formats=("png", "svg"))
    assert [f.suffix for f in files] == [".png", ".svg"] and all(f.stat().st_size > 0 for f in files)
    svg = files[1].read_text("utf-8")
    assert "episode" in svg and "best cost J (rad)" in svg
    with pytest.raises(ConfigError):
        plot_convergence([runs, runs], tmp_path / "x", labels=["a"])


class _DieOnUnpickle:
    """Unpickling this in a worker ends the worker at once (as a SIGKILL or OOM would)."""

    def __reduce__(self):
        import os

        return (os._exit, (3,))


def test_a_dead_worker_is_a_study_error_not_an_interruption():
    """A worker that dies without a Ctrl-C is reported as what it is, with the way to resume."""
    from flexjoint.errors import StudyError
    from flexjoint.tuning.pipelines import _run_dag

    space = default_space("pd-pd").to_dict()
    jobs = [{"name": name, "space": space, "path": None, "progress": _DieOnUnpickle(), "rank": (0, i),
             "kwargs": {"tuner": "random", "budget": 2}} for i, name in enumerate(("stage1", "single-pd"))]
    with pytest.raises(StudyError, match=r"died unexpectedly.*rerun to resume"):
        _run_dag(jobs, lambda job, res, refusal: [], True, 2)
