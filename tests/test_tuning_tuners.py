from __future__ import annotations

import builtins
from typing import Any, ClassVar

import numpy as np
import pytest

from flexjoint import ConfigError, paper_preset
from flexjoint.tuning import (
    DEFAULT_TUNER,
    TUNERS,
    Objective,
    Tuner,
    available_tuners,
    default_space,
    flr_space,
    make_tuner,
    register_tuner,
    tuner_seed,
)

SPACE = default_space("pd-pd")
ALL = ("paper", "random", "tpe", "cmaes", "de")


def _drive(tuner: Tuner, obj: Objective, n: int) -> list[tuple[dict[str, float], float]]:
    hist = []
    for _ in range(n):
        p = tuner.ask()
        c = obj(p)
        tuner.tell(p, c)
        hist.append((p, c))
    return hist


def test_registry_and_default():
    assert DEFAULT_TUNER == "safe-bo"  # flexjoint's default; "paper" stays the faithful reproduction
    assert "paper" in available_tuners()
    assert set(ALL) <= set(available_tuners())
    with pytest.raises(ConfigError, match="unknown tuner"):
        make_tuner("bogus", SPACE, 0, 10)
    with pytest.raises(ConfigError, match="unknown option"):
        make_tuner("paper", SPACE, 0, 10, {"kapa": 1.0})


def test_registry_is_extensible():
    class Fixed(Tuner):
        name = "fixed-test"
        defaults: ClassVar[dict[str, Any]] = {}

        def ask(self) -> dict[str, float]:
            return dict.fromkeys(self.space.names, 1.0)

        def _tell(self, params: dict[str, float], cost: float) -> None:
            pass

    register_tuner(Fixed)
    try:
        t = make_tuner("fixed-test", SPACE, 0, 3)
        assert t.ask() == {"kp1": 1.0, "kd1": 1.0, "kp2": 1.0, "kd2": 1.0}
        with pytest.raises(ConfigError, match="already registered"):
            register_tuner(Fixed)
    finally:
        del TUNERS["fixed-test"]


@pytest.mark.parametrize("name", ALL)
def test_asks_are_in_bounds_and_deterministic(name):
    obj = Objective(SPACE)
    a = _drive(make_tuner(name, SPACE, 5, 12), obj, 12)
    b = _drive(make_tuner(name, SPACE, 5, 12), obj, 12)
    assert a == b
    for p, _ in a:
        assert SPACE.contains(p)
    c = _drive(make_tuner(name, SPACE, 6, 12), obj, 12)
    assert c != a


@pytest.mark.parametrize("name", ALL)
def test_restore_reaches_the_same_state(name):
    obj = Objective(SPACE)
    ref = make_tuner(name, SPACE, 3, 14)
    hist = _drive(ref, obj, 10)
    nxt = [ref.ask() for _ in range(1)]
    fresh = make_tuner(name, SPACE, 3, 14)
    fresh.restore(hist, ref_snapshot := None)  # replay path
    assert [fresh.ask()] == nxt
    # snapshot path (where the tuner has one)
    ref2 = make_tuner(name, SPACE, 3, 14)
    hist2 = _drive(ref2, obj, 10)
    snap = ref2.snapshot()
    nxt2 = ref2.ask()
    fresh2 = make_tuner(name, SPACE, 3, 14)
    fresh2.restore(hist2, snap)
    assert fresh2.ask() == nxt2
    for t in (ref, fresh, ref2, fresh2):
        t.close()
    assert ref_snapshot is None


def test_replay_detects_a_foreign_history():
    from flexjoint import StudyError

    t = make_tuner("random", SPACE, 0, 5)
    with pytest.raises(StudyError, match="replay differs"):
        t.restore([({"kp1": 1.0, "kd1": 1.0, "kp2": 1.0, "kd2": 1.0}, 3.0)], None)


def test_paper_tuner_equals_bayes_opt_maximize():
    """ask/tell reproduces bayes_opt's own maximize(init_points=5) point for point."""
    from bayes_opt import BayesianOptimization, acquisition
    from threadpoolctl import threadpool_limits

    obj = Objective(SPACE)
    mine = _drive(make_tuner("paper", SPACE, tuner_seed(3), 8), obj, 8)
    with threadpool_limits(1):
        opt = BayesianOptimization(
            f=lambda **p: -obj(p), pbounds=dict(SPACE.bounds),
            acquisition_function=acquisition.UpperConfidenceBound(kappa=2.576),
            random_state=tuner_seed(3), verbose=0, allow_duplicate_points=True)
        opt.maximize(init_points=5, n_iter=3)
    theirs = [{k: float(v) for k, v in r["params"].items()} for r in opt.res]
    assert [p for p, _ in mine] == theirs
    assert [-c for _, c in mine] == [r["target"] for r in opt.res]


def test_lean_gp_gives_the_stock_gp_numbers_on_the_8d_flr_space():
    """The validation-free GP predict changes no bit of a study (8-D, 7 suggestions)."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    from flexjoint import paper_preset
    from flexjoint.tuning._leangp import LeanGPR

    space = flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))
    obj = Objective(space)
    lean = make_tuner("paper", space, tuner_seed(5), 12)
    stock = make_tuner("paper", space, tuner_seed(5), 12)
    assert isinstance(lean.optimizer._gp, LeanGPR)  # type: ignore[attr-defined]
    stock.optimizer._gp = GaussianProcessRegressor(  # type: ignore[attr-defined]
        **stock.optimizer._gp.get_params(deep=False))  # type: ignore[attr-defined]
    assert _drive(lean, obj, 12) == _drive(stock, obj, 12)


def _fitted_paper_tuner(space: Any, n: int, seed: int) -> Tuner:
    obj = Objective(space)
    t = make_tuner("paper", space, tuner_seed(seed), n + 2)
    _drive(t, obj, n)
    opt = t.optimizer  # type: ignore[attr-defined]
    opt.acquisition_function._fit_gp(opt._gp, opt._space)
    return t


@pytest.mark.parametrize(("space", "n"), [(SPACE, 12), (flr_space("fuzzy-fuzzy", paper_preset("pd-pd")), 9),
                                          (default_space("single-pd"), 7)])
def test_lean_acquisition_equals_stock_point_for_point(space: Any, n: int) -> None:
    """LeanUCB's one-point evaluation gives the stock acquisition's bits (random points, box corners)."""
    from bayes_opt import acquisition

    from flexjoint.tuning._leangp import LeanUCB

    t = _fitted_paper_tuner(space, n, 4)
    opt = t.optimizer  # type: ignore[attr-defined]
    assert isinstance(opt.acquisition_function, LeanUCB)
    lean = opt.acquisition_function._get_acq(opt._gp)
    stock = acquisition.UpperConfidenceBound._get_acq(opt.acquisition_function, opt._gp)
    stock_class = acquisition.UpperConfidenceBound(kappa=2.576)._get_acq(opt._gp)
    lo, hi = space.lower, space.upper
    rng = np.random.default_rng(0)
    points = [rng.uniform(lo, hi) for _ in range(300)] + [lo.copy(), hi.copy(), (lo + hi) / 2]
    points += [np.array(opt._space.params[i]) for i in range(3)]  # at training points: variance ~ 0
    for x in points:
        x = np.ascontiguousarray(x, dtype=np.float64)
        a, b, c = lean(x), stock(x), stock_class(x)
        assert a.shape == b.shape == (1,)
        assert np.array_equal(a, b) and np.array_equal(a, c), (x, a, b)
    batch = np.array(points[:50])
    assert np.array_equal(lean(batch), stock(batch))  # batches take bayes_opt's own path


def test_lean_acquisition_falls_back_where_it_does_not_apply() -> None:
    from sklearn.gaussian_process import GaussianProcessRegressor

    from flexjoint.tuning._leangp import LeanGPR, _one_point_posterior

    t = _fitted_paper_tuner(SPACE, 8, 2)
    gp = t.optimizer._gp  # type: ignore[attr-defined]
    assert _one_point_posterior(gp) is not None
    stock = GaussianProcessRegressor(**gp.get_params(deep=False))
    stock.fit(np.array(gp.X_train_), np.array(gp.y_train_))
    assert _one_point_posterior(stock) is None  # not a LeanGPR
    unfitted = LeanGPR(**gp.get_params(deep=False))
    assert _one_point_posterior(unfitted) is None
    plain = LeanGPR().fit(np.array(gp.X_train_), np.array(gp.y_train_))  # default RBF-type kernel
    assert _one_point_posterior(plain) is None


def test_paper_tuner_equals_stock_bayes_opt_over_a_longer_study():
    """25 episodes of ``--tuner paper`` against bayes_opt with scikit-learn's GP and bayes_opt's UCB."""
    from bayes_opt import BayesianOptimization, acquisition
    from threadpoolctl import threadpool_limits

    obj = Objective(SPACE)
    mine = _drive(make_tuner("paper", SPACE, tuner_seed(9), 25), obj, 25)
    with threadpool_limits(1):
        opt = BayesianOptimization(
            f=lambda **p: -obj(p), pbounds=dict(SPACE.bounds),
            acquisition_function=acquisition.UpperConfidenceBound(kappa=2.576),
            random_state=tuner_seed(9), verbose=0, allow_duplicate_points=True)
        opt.maximize(init_points=5, n_iter=20)
    assert [p for p, _ in mine] == [{k: float(v) for k, v in r["params"].items()} for r in opt.res]


def test_lean_gp_predict_equals_sklearn_and_falls_back():
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import Matern

    from flexjoint.tuning._leangp import LeanGPR

    rng = np.random.default_rng(0)
    x, y = rng.uniform(size=(30, 3)), rng.normal(size=30)
    kw: dict[str, Any] = {"kernel": Matern(nu=2.5), "alpha": 1e-6, "normalize_y": True, "random_state": 1}
    ref, lean = GaussianProcessRegressor(**kw).fit(x, y), LeanGPR(**kw).fit(x, y)
    q = rng.uniform(size=(50, 3))
    for a, b in zip(ref.predict(q, return_std=True), lean.predict(q, return_std=True), strict=True):
        assert np.array_equal(a, b)
    # anything validation would change goes to scikit-learn: lists, other dtypes, no std
    assert np.array_equal(lean.predict(q.tolist(), return_std=True)[1], ref.predict(q, return_std=True)[1])
    assert np.array_equal(lean.predict(q.astype(np.float32)), ref.predict(q.astype(np.float32)))
    assert np.array_equal(lean.predict(q, return_cov=True)[1], ref.predict(q, return_cov=True)[1])
    with pytest.raises(ValueError):
        lean.predict([[1.0, 2.0]], return_std=True)  # wrong width: scikit-learn says so


def test_paper_tuner_first_points_are_random_samples():
    t = make_tuner("paper", SPACE, 11, 10)
    rs = np.random.RandomState(11)
    for _ in range(5):
        p = t.ask()
        expected = [rs.uniform(lo, hi) for lo, hi in SPACE.bounds.values()]
        assert list(p.values()) == expected
        t.tell(p, 1.0)


def test_de_batches_whole_generations_and_restarts():
    space = default_space("single-pd")
    obj = Objective(space)
    t = make_tuner("de", space, 0, 10_000, {"popsize": 5, "tol": 0.5})
    first = t.ask_batch(100)
    assert len(first) == 10  # popsize × dim
    with pytest.raises(ConfigError, match="current generation"):
        t.ask_batch(1)
    for p in first:
        t.tell(p, obj(p))
    n = len(first)
    while t.restarts == 0 and n < 3000:
        batch = t.ask_batch(100)
        for p in batch:
            t.tell(p, obj(p))
        n += len(batch)
    assert t.restarts >= 1
    t.close()


def test_de_must_be_told_in_order():
    t = make_tuner("de", SPACE, 0, 100)
    a, b = t.ask(), t.ask()
    with pytest.raises(ConfigError, match="in order"):
        t.tell(b, 1.0)
    t.tell(a, 1.0)
    t.close()


def test_optuna_missing_gives_install_hint(monkeypatch):
    real_import = builtins.__import__

    def fake(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "optuna" or name.startswith("optuna."):
            raise ImportError("no optuna")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(ConfigError, match=r"pip install 'flexjoint\[optuna\]'"):
        make_tuner("tpe", SPACE, 0, 10)


def test_tuners_work_on_the_8_bound_space():
    from flexjoint import paper_preset

    space = flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))
    obj = Objective(space)
    for name in ("random", "paper", "tpe"):
        hist = _drive(make_tuner(name, space, 0, 7), obj, 7)
        assert all(space.contains(p) for p, _ in hist)


@pytest.mark.parametrize("where", ["enter", "exit"])
def test_ctrl_c_inside_the_quiet_context_gives_stdout_back(monkeypatch, where):
    """A Ctrl-C that lands while bayes_opt's prints are silenced must not keep them silenced.

    Found by the SIGINT fault test: a KeyboardInterrupt inside ``__enter__`` (after
    stdout was swapped, before ``with`` could register ``__exit__``) swallowed the
    command's JSON output.
    """
    import sys
    from contextlib import contextmanager

    import sklearn

    from flexjoint.tuning import tuners as tuners_mod

    original = sys.stdout

    @contextmanager
    def interrupting_config(**_: Any):
        if where == "enter":
            raise KeyboardInterrupt
        yield
        raise KeyboardInterrupt

    monkeypatch.setattr(sklearn, "config_context", interrupting_config)
    q = tuners_mod._Quiet()
    with pytest.raises(KeyboardInterrupt), q:
        assert sys.stdout is not original  # silenced inside
        print("hidden")
    assert sys.stdout is original
