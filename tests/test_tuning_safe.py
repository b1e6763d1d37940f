"""flexjoint's default tuner ``safe-bo``: certified, deterministic, resumable."""

from __future__ import annotations

import numpy as np
import pytest

from flexjoint.analysis import is_stable_batch, spectral_radius_batch
from flexjoint.cli import main
from flexjoint.errors import ConfigError, StudyError
from flexjoint.tuning import DEFAULT_TUNER, Study, default_space, make_tuner
from flexjoint.tuning.safe import NoCertifiedGainsError

SPACE = default_space("pd-pd")


def run(budget: int, seed: int = 0, path=None, **kw):
    with Study(path, SPACE, tuner="safe-bo", seed=seed, budget=budget, **kw) as st:
        return st.run(progress=False)


def test_is_the_default():
    assert DEFAULT_TUNER == "safe-bo"


def test_never_runs_an_uncertified_gain_set():
    res = run(30)
    assert res.unstable_episodes == 0
    assert not res.diverged.any()
    rho = spectral_radius_batch("pd-pd", res.gains())
    assert np.all(rho < 1 - 0.05), rho.max()  # the default margin


def test_margin_is_honoured():
    with Study(None, SPACE, tuner="safe-bo", seed=1, budget=14, tuner_options={"margin": 0.3}) as st:
        res = st.run(progress=False)
    assert np.all(spectral_radius_batch("pd-pd", res.gains()) < 0.7)


def test_finds_low_cost_quickly():
    # The paper's published pd-pd gains cost 5.275 rad; the box optimum is about 3.231.
    res = run(40)
    assert res.best_cost < 3.6


def test_same_seed_same_study_different_seed_differs():
    a, b, c = run(16, seed=3), run(16, seed=3), run(16, seed=4)
    np.testing.assert_array_equal(a.gains(), b.gains())
    np.testing.assert_array_equal(a.cost, b.cost)
    assert not np.array_equal(a.gains(), c.gains())


def test_resume_and_extension_equal_uninterrupted(tmp_path):
    # A study stopped after 12 episodes, reopened with a larger budget, replays its history
    # and continues exactly as one uninterrupted 20-episode study.
    path = tmp_path / "s.sqlite"
    run(12, path=path)
    resumed = run(20, path=path)
    whole = run(20)
    np.testing.assert_array_equal(resumed.gains(), whole.gains())
    np.testing.assert_array_equal(resumed.cost, whole.cost)


def test_fuzzy_space_certified():
    from flexjoint import paper_preset
    from flexjoint.tuning import flr_space

    space = flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))
    with Study(None, space, tuner="safe-bo", seed=0, budget=18) as st:
        res = st.run(progress=False)
    assert res.unstable_episodes == 0
    assert np.all(is_stable_batch("fuzzy-fuzzy", res.gains(), margin=0.05))


def test_no_certified_gains_runs_nothing(tmp_path):
    # No single-PD gain of the paper's box gives a stable simulated (Euler) loop.
    space = default_space("single-pd")
    with Study(None, space, tuner="safe-bo", budget=5) as st, pytest.raises(NoCertifiedGainsError):
        st.run(progress=False)
    assert issubclass(NoCertifiedGainsError, StudyError)


def test_cli_single_pd_exit_2(tmp_path, capsys):
    rc = main(["tune", "--controller", "single-pd", "--study", str(tmp_path / "x.sqlite"), "--budget", "4",
               "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "passes the stability check" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("options", [{"margin": 1.5}, {"margin": -0.1}, {"n_init": 0}, {"n_candidates": 2},
                                     {"horizon": 0}, {"bogus": 1}])
def test_bad_options(options):
    with pytest.raises(ConfigError):
        make_tuner("safe-bo", SPACE, 0, 10, options)
