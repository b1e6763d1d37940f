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


# ---- worker processes are spawned: a script without a __main__ guard is refused up front -----
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import textwrap  # noqa: E402
from pathlib import Path  # noqa: E402

SRC = str(Path(__file__).resolve().parents[1] / "src")


def _run_script(path: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": SRC}
    return subprocess.run([sys.executable, *args] if args else [sys.executable, str(path)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)


def test_an_unguarded_script_is_refused_before_any_worker_starts(tmp_path):
    script = tmp_path / "tune_all.py"
    script.write_text(textwrap.dedent(f"""
        from flexjoint.tuning import tune_paper_protocol

        res = tune_paper_protocol(tuner="random", budget=2, study_dir={str(tmp_path / "studies")!r})
        print("finished")
    """), encoding="utf-8")
    proc = _run_script(script)
    assert proc.returncode == 1 and "finished" not in proc.stdout
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("flexjoint.errors.ConfigError: ") and "tune_all.py" in last
    assert "without an `if __name__ == \"__main__\":` guard" in last and "spawn" in last
    assert "died unexpectedly" not in proc.stderr
    assert not (tmp_path / "studies").exists()  # refused before anything was made


def test_guard_detection(tmp_path):
    probe = "from flexjoint.tuning.pipelines import _unguarded_main_call as probe"
    cases = {
        "top.py": f"{probe}\nprint(probe())\n",
        "guarded.py": f"{probe}\nif __name__ == '__main__':\n    print(probe())\n",
        "reversed.py": f"{probe}\nif '__main__' == __name__:\n    print(probe())\n",
        "in_function.py": f"{probe}\ndef main():\n    print(probe())\nif __name__ == '__main__':\n    main()\n",
        "function_unguarded.py": f"{probe}\ndef main():\n    print(probe())\nmain()\n",
        "else_branch.py": f"{probe}\nif __name__ == '__main__':\n    pass\nelse:\n    pass\nprint(probe())\n",
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
        out = _run_script(tmp_path / name).stdout.strip()
        guarded = name in ("guarded.py", "reversed.py", "in_function.py")
        assert out == ("None" if guarded else str(tmp_path / name)), (name, out)
    # python -c and python -m package: spawn does not import those again
    assert _run_script(tmp_path, "-c", f"{probe}; print(probe())").stdout.strip() == "None"
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "__main__.py").write_text(f"{probe}\nprint(probe())\n", encoding="utf-8")
    assert _run_script(tmp_path, "-m", "pkg", cwd=tmp_path).stdout.strip() == "None"
