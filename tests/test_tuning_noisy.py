"""safe-bo's noise-aware pieces (``flexjoint.tuning._noisy``) against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

from flexjoint.tuning._noisy import (
    HETERO_LR_THRESHOLD,
    NoiseModel,
    Posterior,
    _lml,
    expected_min_of_lines,
    fit_noisy_gp,
    knowledge_gradient,
)


def _signal(d: int, ls: float = 0.3, amp: float = 1.5):
    return ConstantKernel(amp, "fixed") * Matern(length_scale=np.full(d, ls), length_scale_bounds="fixed", nu=2.5)


def test_expected_min_of_lines_matches_monte_carlo():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 5))
    b = rng.normal(size=(6, 5))
    b[0, 1] = b[0, 2]  # equal slopes
    a[1, 3] = np.inf  # an absent line
    z = rng.standard_normal(1_000_000)
    exact = expected_min_of_lines(a, b)
    for i in range(a.shape[0]):
        finite = np.isfinite(a[i])
        mc = np.min(a[i][finite][:, None] + b[i][finite][:, None] * z[None, :], axis=0)
        assert exact[i] == pytest.approx(mc.mean(), abs=4 * mc.std() / np.sqrt(z.size))
    # one line: E[a + b Z] = a; two parallel lines: the lower one
    np.testing.assert_allclose(expected_min_of_lines(np.array([[2.0]]), np.array([[3.0]])), [2.0])
    np.testing.assert_allclose(expected_min_of_lines(np.array([[2.0, 1.0]]), np.array([[0.5, 0.5]])), [1.0])


def _data(n: int, d: int, seed: int, noise_sd) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.random((n, d))
    f = np.sin(3 * u[:, 0]) + (u[:, 1:] ** 2).sum(axis=1)
    return u, f + rng.normal(size=n) * noise_sd(f)


def test_lml_and_posterior_match_scikit_learn():
    u, y = _data(40, 2, 1, lambda f: 0.1)
    signal = _signal(2)
    tau2 = 0.05
    sk = GaussianProcessRegressor(kernel=signal + WhiteKernel(tau2, "fixed"), normalize_y=True, optimizer=None)
    sk.fit(u, y)
    post = Posterior(u, y, signal, NoiseModel(tau2))
    assert _lml(signal(u), post.yn, np.full(u.shape[0], tau2))[0] == pytest.approx(sk.log_marginal_likelihood_value_,
                                                                                    rel=1e-9)
    x = np.random.default_rng(2).random((7, 2))
    mean, std = sk.predict(x, return_std=True)  # scikit-learn's std includes the white noise
    mu, var, _ = post.mean_var(x)
    np.testing.assert_allclose(post.to_log(mu), mean, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(var + tau2) * post.y_std, std, rtol=1e-7)
    # a heteroscedastic noise vector: the same as scikit-learn's per-sample alpha
    nv = np.linspace(0.02, 0.3, u.shape[0])
    sk2 = GaussianProcessRegressor(kernel=signal, alpha=nv, normalize_y=True, optimizer=None).fit(u, y)
    assert _lml(signal(u), post.yn, nv)[0] == pytest.approx(sk2.log_marginal_likelihood_value_, rel=1e-9)


def test_lml_gradient_is_the_finite_difference():
    u, y = _data(25, 2, 3, lambda f: 0.1)
    k = _signal(2)(u)
    yn = (y - y.mean()) / y.std()
    nv = np.linspace(0.05, 0.2, 25)
    _, grad = _lml(k, yn, nv)
    h = 1e-6
    fd = [(_lml(k, yn, nv + h * e)[0] - _lml(k, yn, nv - h * e)[0]) / (2 * h) for e in np.eye(25)[:6]]
    np.testing.assert_allclose(grad[:6], fd, rtol=1e-5, atol=1e-7)


def test_heteroscedastic_noise_is_detected_only_when_present():
    # the noise standard deviation grows tenfold with the level: the likelihood-ratio test finds it
    _, noise_h = fit_noisy_gp(*_data(120, 2, 4, lambda f: 0.02 + 0.2 * (f - f.min()) / np.ptp(f)))
    assert noise_h.heteroscedastic and noise_h.beta > 0 and noise_h.lr_statistic > HETERO_LR_THRESHOLD
    # constant noise: it does not
    _, noise_c = fit_noisy_gp(*_data(120, 2, 4, lambda f: 0.1))
    assert not noise_c.heteroscedastic and noise_c.lr_statistic <= HETERO_LR_THRESHOLD
    v = noise_h.variance(np.array([-2.0, 0.0, 2.0]))
    assert v[0] < v[1] < v[2]


@pytest.mark.parametrize("hetero", [False, True])
def test_knowledge_gradient_equals_brute_force_update(hetero: bool):
    """KG = E[best estimated mean now - best after one more observation], by refitting per outcome."""
    u, y = _data(12, 1, 5, lambda f: 0.15)
    signal = _signal(1, ls=0.25)
    noise = NoiseModel(0.08, 0.6, 0.0, 1.0) if hetero else NoiseModel(0.08)
    post = Posterior(u, y, signal, noise)
    incumbents = u[np.argsort(post.mean_cost(post.mean(u)))[:4]]
    candidates = np.vstack([np.array([[0.05], [0.5], [0.93]]), incumbents[:2]])
    where = np.array([-1, -1, -1, 0, 1])
    kg = knowledge_gradient(post, incumbents, candidates, where)
    nodes, weights = np.polynomial.hermite_e.hermegauss(80)
    weights = weights / weights.sum()
    best_now = float(np.min(post.mean_cost(post.mean(incumbents))))
    for c, w, value in zip(candidates, where, kg, strict=True):
        mu, var, _ = post.mean_var(c[None, :])
        tau2 = float(post.noise_var(mu)[0])
        pred_sd = np.sqrt(var[0] + tau2)
        pool = incumbents if w >= 0 else np.vstack([incumbents, c[None, :]])
        mu_pool = post.mean(pool)
        correction = post.mean_cost(mu_pool) - mu_pool  # the lognormal term, held at its current value
        expected = 0.0
        for z, wt in zip(nodes, weights, strict=True):
            # observe y_new at c (normalized units), update with the same hyperparameters and noise
            yn_new = mu[0] + pred_sd * z
            u2 = np.vstack([u, c[None, :]])
            k = signal(u2) + np.diag(np.append(post.row_noise, tau2))
            alpha = np.linalg.solve(k, np.append(post.yn, yn_new))
            m_new = signal(pool, u2) @ alpha
            expected += wt * float(np.min(m_new + correction))
        assert value == pytest.approx(max(best_now - expected, 0.0), abs=2e-4)
    assert np.all(kg >= 0) and kg.max() > 0


def test_doc_disturbance_realization_effect_is_common_near_the_optimum():
    """docs/tuning.md: near the optimum, most of the spread of log J is common to all gains."""
    import json
    from pathlib import Path

    from flexjoint import paper_preset, simulate_batch
    from flexjoint.analysis import is_stable_batch
    from flexjoint.tuning import default_space, flr_space

    root = Path(__file__).resolve().parents[1]
    ref = json.loads((root / "benchmarks" / "results" / "tuners.json").read_text())
    doc = " ".join((root / "docs" / "tuning.md").read_text(encoding="utf-8").split())
    share = {}
    for key, space in (("pd-pd", default_space("pd-pd")), ("flr", flr_space("fuzzy-fuzzy", paper_preset("pd-pd")))):
        rng = np.random.default_rng(0)
        opt = np.array([ref[f"{key}/uniform"]["de"]["params"][n] for n in space.names])
        x = np.clip(opt + 0.1 * (rng.random((600, len(opt))) - 0.5) * (space.upper - space.lower),
                    space.lower, space.upper)
        g = space.gains_array([dict(zip(space.names, r, strict=True)) for r in x])
        g = g[is_stable_batch(space.controller, g, margin=0.05)][:150]
        seeds = np.arange(30)
        c = simulate_batch(space.controller, np.repeat(g, seeds.size, axis=0), seeds=np.tile(seeds, len(g)),
                           disturbance="uniform").cost.reshape(len(g), seeds.size)
        resid = np.log(c) - np.log(c).mean(axis=1, keepdims=True)  # spread over realizations, per gain set
        share[key] = resid.mean(axis=0).var() / resid.var()  # the part common to all gain sets
    assert f"{100 * share['flr']:.0f} % of the variance of `log J` for the FLR stage, {100 * share['pd-pd']:.0f} % " \
           "for pd-pd" in doc
