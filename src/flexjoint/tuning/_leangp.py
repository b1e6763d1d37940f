"""A scikit-learn GP regressor whose ``predict`` skips input validation, nothing else.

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
stock ``bayes_opt`` optimizer beside it); suggestions are about 2× faster.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from scipy.linalg import solve_triangular
from sklearn.gaussian_process import GaussianProcessRegressor

__all__ = ["LeanGPR", "lean_copy"]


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
