"""Noise-aware pieces of ``safe-bo``: a GP with learned noise and the knowledge gradient.

The Gaussian process has a learned (optionally heteroscedastic) noise level; around it
sit its posterior and the knowledge-gradient acquisition.

Everything here works on the GP's normalized targets (``y`` standardized by the fit, as
scikit-learn's ``normalize_y=True`` does) and inputs scaled to the unit cube.

* :func:`fit_noisy_gp` fits ``constant × Matérn-5/2 (one length scale per input) + white
  noise`` by maximum marginal likelihood (scikit-learn, L-BFGS-B from the previous
  hyperparameters and from a default start; the better one wins). Then it asks the data
  whether the noise is heteroscedastic: the noise variance ``τ² exp(β z)``, with ``z`` the
  standardized posterior mean of ``log J`` at each point, is fitted with the signal kernel
  fixed, and kept only if the likelihood-ratio test rejects ``β = 0`` at the 1 % level
  (twice the log-likelihood gain above 6.63, the χ²₁ quantile).
* :class:`Posterior` holds the Cholesky factor and answers means, latent variances, noise
  variances and cross-covariances; :meth:`Posterior.mean_cost` is the estimated
  ``log E[J]`` (normalized), the lognormal correction ``μ + σ_n² / 2`` included, which
  ranks the evaluated points for the recommendation.
* :func:`knowledge_gradient` is the discrete knowledge gradient (Frazier, Powell and
  Dayanik 2009) over the incumbent set: the expected decrease of the smallest
  estimated mean cost among the incumbents (and the candidate itself) after one more
  noisy observation at the candidate. After the observation every mean moves along a
  line ``m + s Z`` in the standardized outcome ``Z ~ N(0, 1)``; the expectation of the
  lowest line is computed exactly from the lines' lower envelope
  (:func:`expected_min_of_lines`, compiled). It values new points and re-evaluations of
  evaluated ones on one scale, so re-sampling happens exactly when it is expected to
  sharpen the recommendation more than exploring does.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "HETERO_LR_THRESHOLD", "NoiseModel", "Posterior", "expected_min_of_lines", "fit_noisy_gp",
    "knowledge_gradient",
]

#: Twice the log-likelihood gain the heteroscedastic noise model must bring (χ²₁, 99 %).
HETERO_LR_THRESHOLD = 6.63


def _expected_min_rows(a: NDArray[np.float64], b: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """``out[i] = E[min_j (a[i, j] + b[i, j] Z)]``, ``Z ~ N(0, 1)`` (compiled by Numba)."""
    k, m = a.shape
    inv_sqrt2 = 1.0 / math.sqrt(2.0)
    inv_sqrt2pi = 1.0 / math.sqrt(2.0 * math.pi)
    ia = np.empty(m)
    ib = np.empty(m)
    lo = np.empty(m + 1)
    for i in range(k):
        order = np.argsort(-b[i])  # slope descending: the minimum for z -> -inf first
        n = 0
        for jj in range(m):
            j = order[jj]
            aj, bj = a[i, j], b[i, j]
            if not math.isfinite(aj):
                continue
            if n > 0 and bj == ib[n - 1]:
                if aj >= ia[n - 1]:
                    continue
                n -= 1  # same slope, lower line: replaces the previous one
            while n > 0:
                z = (aj - ia[n - 1]) / (ib[n - 1] - bj)  # where line j goes below the top of the stack
                if z <= lo[n - 1]:
                    n -= 1
                else:
                    break
            ia[n] = aj
            ib[n] = bj
            lo[n] = -math.inf if n == 0 else (aj - ia[n - 1]) / (ib[n - 1] - bj)
            n += 1
        total = 0.0
        for t in range(n):
            z0 = lo[t]
            z1 = math.inf if t == n - 1 else lo[t + 1]
            cdf0 = 0.0 if z0 == -math.inf else 0.5 * (1.0 + math.erf(z0 * inv_sqrt2))
            cdf1 = 1.0 if z1 == math.inf else 0.5 * (1.0 + math.erf(z1 * inv_sqrt2))
            pdf0 = 0.0 if z0 == -math.inf else inv_sqrt2pi * math.exp(-0.5 * z0 * z0)
            pdf1 = 0.0 if z1 == math.inf else inv_sqrt2pi * math.exp(-0.5 * z1 * z1)
            total += ia[t] * (cdf1 - cdf0) + ib[t] * (pdf0 - pdf1)
        out[i] = total


_COMPILED: list[Any] = []


def expected_min_of_lines(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``E[min_j (a[i, j] + b[i, j] Z)]`` for every row ``i``, ``Z`` standard normal, exactly.

    The lower envelope of the lines is built with slopes in decreasing order (a convex
    hull); each piece contributes ``a (Φ(z1) − Φ(z0)) + b (φ(z0) − φ(z1))`` over its
    interval ``[z0, z1]``. Lines with a non-finite intercept are ignored.

    Parameters
    ----------
    a, b : ndarray, shape (k, m)
        Intercepts and slopes.
    """
    if not _COMPILED:
        import numba

        _COMPILED.append(numba.njit(cache=True, nogil=True)(_expected_min_rows))
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    out = np.empty(a.shape[0])
    _COMPILED[0](a, b, out)
    return out


@dataclass(frozen=True)
class NoiseModel:
    """Noise variance of one observation (normalized units): ``tau2 * exp(beta * z)``.

    ``z = (μ - z_mean) / z_scale`` is the standardized posterior mean at the point;
    ``beta = 0`` is homoscedastic noise.
    """

    tau2: float
    beta: float = 0.0
    z_mean: float = 0.0
    z_scale: float = 1.0
    #: Twice the log-likelihood gain of the heteroscedastic fit (0 when not tested).
    lr_statistic: float = 0.0

    @property
    def heteroscedastic(self) -> bool:
        """Whether the noise level varies with the point."""
        return self.beta != 0.0

    def variance(self, mu: NDArray[np.float64]) -> NDArray[np.float64]:
        """Noise variance at points with normalized posterior mean ``mu``."""
        if self.beta == 0.0:
            return np.full(np.shape(mu), self.tau2)
        z = np.clip((np.asarray(mu) - self.z_mean) / self.z_scale, -4.0, 4.0)
        return np.asarray(self.tau2 * np.exp(self.beta * z))


def _lbfgs(obj: Any, theta: NDArray[np.float64], bounds: NDArray[np.float64]) -> tuple[Any, float]:
    import scipy.optimize

    res = scipy.optimize.minimize(obj, theta, jac=True, method="L-BFGS-B", bounds=bounds,
                                  options={"maxiter": 80})
    return res.x, float(res.fun)


def _default_kernel(d: int) -> Any:
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    return ConstantKernel(1.0, (1e-2, 1e2)) * Matern(
        length_scale=np.full(d, 0.3), length_scale_bounds=(0.02, 10.0), nu=2.5
    ) + WhiteKernel(0.1, (1e-4, 1.0))


def _sk_fit(u: NDArray[np.float64], y: NDArray[np.float64], kernel: Any, optimize: bool) -> Any:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp = GaussianProcessRegressor(kernel=kernel, normalize_y=True, optimizer=_lbfgs if optimize else None)
        gp.fit(u, y)
    return gp


class Matern52:
    """``amp · Matérn-5/2`` with one length scale per input: scikit-learn's signal kernel, faster.

    The same function as ``ConstantKernel(amp) * Matern(length_scale, nu=2.5)`` (tested),
    evaluated directly with NumPy: the acquisition evaluates it on thousands of candidate
    pairs per suggestion, where scikit-learn's general kernel machinery dominates.

    Parameters
    ----------
    kernel : sklearn kernel
        ``ConstantKernel * Matern(nu=2.5)`` with fitted hyperparameters.
    """

    def __init__(self, kernel: Any) -> None:
        self.kernel = kernel
        self.amp = float(kernel.k1.constant_value)
        self.inv_ls = 1.0 / np.atleast_1d(np.asarray(kernel.k2.length_scale, dtype=np.float64))

    def __call__(self, x: NDArray[np.float64], y: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Covariance matrix ``k(x, y)`` (``k(x, x)`` without ``y``)."""
        a = x * self.inv_ls
        b = a if y is None else y * self.inv_ls
        d2 = np.maximum((a * a).sum(axis=1)[:, None] + (b * b).sum(axis=1)[None, :] - 2.0 * a @ b.T, 0.0)
        r = np.sqrt(5.0 * d2)
        return np.asarray(self.amp * (1.0 + r + r * r / 3.0) * np.exp(-r))

    def diag(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``k(x_i, x_i)``."""
        return np.full(x.shape[0], self.amp)


class Posterior:
    """GP posterior on normalized ``log J`` with a given signal kernel and noise model.

    Parameters
    ----------
    u : ndarray, shape (n, d)
        Inputs in the unit cube (rows may repeat: re-evaluations).
    y : ndarray, shape (n,)
        Targets (``log J``), raw units.
    signal : sklearn kernel or Matern52
        The signal part (constant × Matérn), hyperparameters fixed; a scikit-learn
        ``ConstantKernel * Matern(nu=2.5)`` is evaluated through :class:`Matern52`.
    noise : NoiseModel
        Observation noise.
    """

    def __init__(self, u: NDArray[np.float64], y: NDArray[np.float64], signal: Any, noise: NoiseModel) -> None:
        import scipy.linalg

        if not isinstance(signal, Matern52) and getattr(getattr(signal, "k2", None), "nu", None) == 2.5:
            signal = Matern52(signal)
        self.u = u
        self.y_mean = float(np.mean(y))
        std = float(np.std(y))
        self.y_std = std if std > 0 else 1.0
        self.yn = (y - self.y_mean) / self.y_std
        self.signal = signal
        self.noise = noise
        kxx = signal(u)
        # noise per row from a homoscedastic pass when the model is heteroscedastic
        if noise.heteroscedastic:
            homo = Posterior(u, y, signal, NoiseModel(noise.tau2))
            self.row_noise = noise.variance(homo.mean(u))
        else:
            self.row_noise = np.full(u.shape[0], noise.tau2)
        self._chol = scipy.linalg.cho_factor(kxx + np.diag(self.row_noise + 1e-10), lower=True)
        self._alpha = scipy.linalg.cho_solve(self._chol, self.yn)

    def _v(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        import scipy.linalg

        k = self.signal(x, self.u)
        v = scipy.linalg.solve_triangular(self._chol[0], k.T, lower=True)
        return k, v

    def mean(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Normalized posterior mean of ``log J`` at ``x``."""
        return np.asarray(self.signal(x, self.u) @ self._alpha)

    def mean_var(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(mean, latent variance, V)`` at ``x`` (``V = L⁻¹ k(U, x)`` for cross-covariances)."""
        k, v = self._v(x)
        mu = k @ self._alpha
        var = np.maximum(self.signal.diag(x) - np.sum(v * v, axis=0), 1e-12)
        return mu, var, v

    def noise_var(self, mu: NDArray[np.float64]) -> NDArray[np.float64]:
        """Observation-noise variance at points with normalized mean ``mu``."""
        return self.noise.variance(mu)

    def mean_cost(self, mu: NDArray[np.float64]) -> NDArray[np.float64]:
        """Normalized ``log E[J]``: ``μ + σ_n² / 2`` in log units (lognormal noise)."""
        return np.asarray(mu + 0.5 * self.noise_var(mu) * self.y_std)

    def to_log(self, m: NDArray[np.float64] | float) -> NDArray[np.float64] | float:
        """Normalized units back to ``log J``."""
        return m * self.y_std + self.y_mean


def _lml(
    signal_k: NDArray[np.float64], yn: NDArray[np.float64], noise: NDArray[np.float64]
) -> tuple[float, NDArray[np.float64]]:
    """Log marginal likelihood and its gradient with respect to the per-row noise variances."""
    import scipy.linalg

    try:
        c = scipy.linalg.cho_factor(signal_k + np.diag(noise + 1e-10), lower=True)
    except np.linalg.LinAlgError:
        return -math.inf, np.zeros_like(noise)
    a = scipy.linalg.cho_solve(c, yn)
    inv, info = scipy.linalg.lapack.dpotri(c[0], lower=1)  # K⁻¹ from its Cholesky factor
    inv_diag = np.diag(inv) if info == 0 else np.full(yn.size, np.nan)
    value = float(-0.5 * yn @ a - np.sum(np.log(np.diag(c[0]))) - 0.5 * yn.size * math.log(2 * math.pi))
    return value, 0.5 * (a * a - inv_diag)


def fit_noisy_gp(
    u: NDArray[np.float64], y: NDArray[np.float64], previous: Any = None, *, hetero: bool = True,
    fresh_start: bool = True,
) -> tuple[Any, NoiseModel]:
    """Fit the signal kernel and the noise model (see the module docstring).

    Parameters
    ----------
    u, y
        Inputs (unit cube) and raw ``log J`` targets.
    previous : sklearn kernel, optional
        Last fitted full kernel (signal + white), an L-BFGS-B start.
    hetero : bool
        Test the heteroscedastic model (needs at least 20 observations).
    fresh_start : bool
        Also start from the default hyperparameters (the better fit wins); without a
        ``previous`` kernel that is the only start.

    Returns
    -------
    (full kernel: signal + white, NoiseModel)
    """
    starts = ([_default_kernel(u.shape[1])] if fresh_start or previous is None else []) + (
        [previous] if previous is not None else [])
    fits = [_sk_fit(u, y, kernel, optimize=True) for kernel in starts]
    best = max(fits, key=lambda gp: float(gp.log_marginal_likelihood_value_))  # at least one start
    signal, white = best.kernel_.k1, best.kernel_.k2
    noise = NoiseModel(float(white.noise_level))
    if not hetero or u.shape[0] < 20:
        return best.kernel_, noise
    post = Posterior(u, y, signal, noise)
    mu = post.mean(u)
    zm, zs = float(np.mean(mu)), float(np.std(mu)) or 1.0
    kxx = signal(u)
    z = np.clip((mu - zm) / zs, -4.0, 4.0)
    base = _lml(kxx, post.yn, np.full(u.shape[0], noise.tau2))[0]

    def neg(theta: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        nv = np.exp(theta[0] + theta[1] * z)  # noise variance per row
        value, grad_nv = _lml(kxx, post.yn, nv)
        g = grad_nv * nv
        return -value, -np.array([np.sum(g), np.sum(g * z)])

    import scipy.optimize

    res = scipy.optimize.minimize(neg, np.array([math.log(noise.tau2), 0.0]), jac=True, method="L-BFGS-B",
                                  bounds=[(math.log(1e-4), math.log(2.0)), (-3.0, 3.0)],
                                  options={"maxiter": 20})
    lr = 2.0 * (-float(res.fun) - base)
    if lr > HETERO_LR_THRESHOLD:
        noise = NoiseModel(math.exp(float(res.x[0])), float(res.x[1]), zm, zs, lr)
    else:
        noise = NoiseModel(noise.tau2, 0.0, zm, zs, max(lr, 0.0))
    return best.kernel_, noise


def knowledge_gradient(
    post: Posterior,
    incumbents: NDArray[np.float64],
    candidates: NDArray[np.float64],
    candidate_in: NDArray[np.int64],
) -> NDArray[np.float64]:
    """Discrete knowledge gradient of one more observation at each candidate.

    Parameters
    ----------
    post : Posterior
    incumbents : ndarray, shape (m, d)
        The evaluated points among which the recommendation is chosen (the best few).
    candidates : ndarray, shape (c, d)
        Points that could be evaluated next.
    candidate_in : ndarray of int, shape (c,)
        Index of the candidate in ``incumbents`` (a re-evaluation), or -1 (a new point).

    Returns
    -------
    ndarray, shape (c,)
        ``min_a m(a) - E[min over incumbents ∪ {x} of the updated m]`` (normalized units,
        ``≥ 0``), with ``m`` the estimated mean cost. The observation moves the posterior
        means; the lognormal noise term of ``m`` is held at its current value.
    """
    mu_a, _, v_a = post.mean_var(incumbents)
    m_a = post.mean_cost(mu_a)
    mu_c, var_c, v_c = post.mean_var(candidates)
    m_c = post.mean_cost(mu_c)
    cov = post.signal(incumbents, candidates) - v_a.T @ v_c  # (m, c)
    scale = 1.0 / np.sqrt(var_c + post.noise_var(mu_c))
    new = candidate_in < 0
    # lines m + s z for the set incumbents ∪ {x} (a re-evaluated incumbent is already in it);
    # s = change of each mean per unit standardized observation at x
    lines_m = np.hstack([np.repeat(m_a[None, :], candidates.shape[0], axis=0), np.where(new, m_c, np.inf)[:, None]])
    lines_s = np.hstack([(cov * scale[None, :]).T, (var_c * scale)[:, None]])
    return np.maximum(float(np.min(m_a)) - expected_min_of_lines(lines_m, lines_s), 0.0)
