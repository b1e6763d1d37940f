"""The paper tuner's GP and acquisition without per-call overhead, with the same numbers.

:class:`LeanGPR` is scikit-learn's GP regressor whose ``predict`` skips input validation;
:class:`LeanUCB` is bayes_opt's UCB acquisition whose one-point evaluations (the
L-BFGS-B search) skip bayes_opt's and scikit-learn's per-call layers.

The paper tuner (``bayes_opt`` GP-UCB) maximizes its acquisition with L-BFGS-B and
finite-difference gradients, so one ``suggest()`` calls
``GaussianProcessRegressor.predict`` on a single point thousands of times. More than
half of each such call is scikit-learn's input checking (``validate_data``: dtype,
shape, finiteness, dataframe detection), not arithmetic. :class:`LeanGPR` computes the
posterior mean and standard deviation with exactly the operations of
``GaussianProcessRegressor.predict`` (scikit-learn 1.x, Rasmussen & Williams Alg. 2.1,
lines 4–6), in the same order, for inputs that validation would pass through
unchanged — a C-contiguous float64 2-D array of the training dimension — and hands
every other call to scikit-learn. The numbers are therefore bit-identical
(``tests/test_tuning_tuners.py::test_paper_tuner_equals_bayes_opt_maximize`` runs the
stock ``bayes_opt`` optimizer beside it). :class:`LeanUCB` removes what remained of each
one-point evaluation's overhead (see its docstring); ``benchmarks/bench_paper_tuner.py``
measures both against stock bayes_opt.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from bayes_opt.acquisition import UpperConfidenceBound
from bayes_opt.parameter import FloatParameter
from scipy.linalg import get_lapack_funcs, solve_triangular
from scipy.spatial.distance import cdist
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import Matern

__all__ = ["LeanGPR", "LeanUCB", "lean_copy"]


class LeanGPR(GaussianProcessRegressor):
    """``GaussianProcessRegressor`` with a validation-free ``predict(X, return_std=True)``."""

    def predict(self, X: Any, return_std: bool = False, return_cov: bool = False) -> Any:
        """Posterior mean (and std) as scikit-learn computes them; see the module docstring."""
        fast = (
            return_std and not return_cov and hasattr(self, "X_train_")
            and type(X) is np.ndarray and X.dtype == np.float64 and X.ndim == 2
            and X.flags.c_contiguous and X.shape[0] > 0 and X.shape[1] == self.X_train_.shape[1]
        )
        if not fast:
            return super().predict(X, return_std=return_std, return_cov=return_cov)
        k_trans = self.kernel_(X, self.X_train_)
        y_mean = k_trans @ self.alpha_
        y_mean = self._y_train_std * y_mean + self._y_train_mean
        if y_mean.ndim > 1 and y_mean.shape[1] == 1:
            y_mean = np.squeeze(y_mean, axis=1)
        v = solve_triangular(self.L_, k_trans.T, lower=True, check_finite=False)
        y_var = self.kernel_.diag(X).copy()
        y_var -= np.einsum("ij,ji->i", v.T, v)
        negative = y_var < 0
        if np.any(negative):
            warnings.warn("Predicted variances smaller than 0. Setting those variances to 0.", stacklevel=2)
            y_var[negative] = 0.0
        y_var = np.outer(y_var, self._y_train_std**2).reshape(*y_var.shape, -1)
        if y_var.shape[1] == 1:
            y_var = np.squeeze(y_var, axis=1)
        return y_mean, np.sqrt(y_var)


def lean_copy(gp: GaussianProcessRegressor) -> LeanGPR:
    """An unfitted :class:`LeanGPR` with ``gp``'s constructor parameters."""
    return LeanGPR(**gp.get_params(deep=False))


class LeanUCB(UpperConfidenceBound):
    """bayes_opt's UCB acquisition with a lean one-point evaluation; the same numbers.

    bayes_opt maximizes the acquisition by L-BFGS-B from 10 starts with finite-difference
    gradients, so nearly every evaluation is of one point: ``acq(x)`` →
    ``gp.predict(x, return_std=True)`` → bayes_opt's wrapped kernel (``kernel_transform``,
    ``hstack``) → scikit-learn's ``Matern.__call__`` → ``cdist``, ``solve_triangular`` …,
    about 75 µs of Python around a few microseconds of arithmetic. For one point of a
    float-only space, :meth:`_get_acq` returns a function that performs the same
    floating-point operations in the same order (:class:`_OnePoint`); batches (the
    10 000 random candidates), other parameter types, kernels and constrained problems
    take bayes_opt's own path. The search itself — random candidates, L-BFGS-B starts,
    clipping, the random state — stays bayes_opt's code, so every suggestion is
    bit-identical to stock bayes_opt (``tests/test_tuning_tuners.py`` runs both).
    """

    def _get_acq(self, gp: GaussianProcessRegressor, constraint: Any = None) -> Any:
        stock = super()._get_acq(gp=gp, constraint=constraint)
        lean = _one_point_posterior(gp) if constraint is None else None
        if lean is None:
            return stock
        dim = lean.dim
        posterior = lean.posterior

        def acq(x: Any) -> Any:
            if type(x) is not np.ndarray or x.dtype != np.float64 or x.size != dim:
                return stock(x)
            mean, std = posterior(x.reshape(1, dim))
            # -1 * self.base_acq(mean, std), UCB's base_acq written out
            return -1 * (mean + self.kappa * std)

        return acq


class _OnePoint:
    """Posterior mean and std of one point, with ``GaussianProcessRegressor.predict``'s operations.

    Built for one fitted GP (one suggestion). Differences from the stock call chain are
    bookkeeping only: the training inputs are divided by the length scale once instead of
    on every call (the same array), the LAPACK routine ``solve_triangular`` would pick is
    looked up once, ``kernel.diag`` of a normalized kernel is ``ones``, and
    ``numpy.outer`` of two one-element arrays is their product.
    """

    def __init__(self, gp: GaussianProcessRegressor, length_scale: Any) -> None:
        self.dim = int(gp.X_train_.shape[1])
        self.length_scale = length_scale
        # Matern.__call__(X, Y) computes Y / length_scale on every call: the same array, once.
        self.y_scaled = gp.X_train_ / length_scale
        self.alpha = gp.alpha_
        self.y_std = gp._y_train_std
        self.y_mean = gp._y_train_mean
        self.y_std2 = gp._y_train_std**2
        L = gp.L_
        (self.trtrs,) = get_lapack_funcs(("trtrs",), (L, np.zeros((L.shape[0], 1))))
        # scipy.linalg.solve_triangular(L, b, lower=True) runs trtrs on L when it is
        # Fortran-ordered, else on L.T with the transposed system (scipy.linalg._basic).
        self.f_order = bool(L.flags.f_contiguous)
        self.L = L if self.f_order else L.T
        self.L_orig = L
        self.sqrt5 = math.sqrt(5)

    def posterior(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``gp.predict(X, return_std=True)`` for ``X`` of shape ``(1, dim)``."""
        # Matern(nu=2.5).__call__(X, X_train_); kernel_transform is the identity here
        dists = cdist(X / self.length_scale, self.y_scaled, metric="euclidean")
        K = dists * self.sqrt5
        k_trans = (1.0 + K + K**2 / 3.0) * np.exp(-K)
        # GaussianProcessRegressor.predict, return_std=True, normalize_y=True, 1-D targets
        y_mean = self.y_std * (k_trans @ self.alpha) + self.y_mean
        if self.f_order:
            v, info = self.trtrs(self.L, k_trans.T, overwrite_b=False, lower=True, trans=0, unitdiag=False)
        else:
            v, info = self.trtrs(self.L, k_trans.T, overwrite_b=False, lower=False, trans=1, unitdiag=False)
        if info != 0:  # pragma: no cover - a fitted Cholesky factor is not singular
            v = solve_triangular(self.L_orig, k_trans.T, lower=True, check_finite=False)
        y_var = np.ones(1)  # kernel_.diag(X) of a normalized kernel
        y_var -= np.einsum("ij,ji->i", v.T, v)
        if y_var[0] < 0:
            y_var[0] = 0.0
        return y_mean, np.sqrt(y_var * self.y_std2)


def _one_point_posterior(gp: GaussianProcessRegressor) -> _OnePoint | None:
    """A :class:`_OnePoint` for ``gp``, or ``None`` to take the stock path.

    Only for a fitted :class:`LeanGPR` with bayes_opt's wrapped Matern(ν = 2.5) kernel over
    float parameters and 1-D normalized targets.
    """
    from sklearn.gaussian_process.kernels import NormalizedKernelMixin, _check_length_scale

    kernel = getattr(gp, "kernel_", None)
    if not (type(gp) is LeanGPR and hasattr(gp, "X_train_") and isinstance(kernel, Matern)):
        return None
    if kernel.nu != 2.5 or np.ndim(kernel.length_scale) != 0 or type(kernel).diag is not NormalizedKernelMixin.diag:
        return None
    if not gp.normalize_y or np.ndim(gp.alpha_) != 1 or np.ndim(gp._y_train_std) != 0:
        return None
    # bayes_opt's wrap_kernel makes one class per call, closing over that call's transform,
    # and stores the transform as ``_transform`` on the instance it returns (gp.kernel); the
    # fitted clone gp.kernel_ is of that class but has no such attribute.
    if type(kernel) is not type(gp.kernel):
        return None
    transform = getattr(gp.kernel, "_transform", None)
    configs = getattr(getattr(transform, "__self__", None), "_params_config", None)
    if transform is None or configs is None or not all(type(c) is FloatParameter for c in configs.values()):
        return None
    X = gp.X_train_
    if type(X) is not np.ndarray or X.dtype != np.float64 or X.ndim != 2 or not X.flags.c_contiguous:
        return None
    if not np.array_equal(np.asarray(transform(X)), X):  # FloatParameter.kernel_transform: identity
        return None
    return _OnePoint(gp, _check_length_scale(X, kernel.length_scale))
