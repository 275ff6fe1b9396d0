"""The shared Levenberg-Marquardt loop (rectify.lsq) on problems with a known answer."""

import numpy as np
import pytest

from rectify.errors import DegenerateError
from rectify.lsq import levenberg_marquardt


def _never(*_):
    return False


def test_exponential_fit_known_answer():
    t = np.linspace(0, 2, 30)
    y = 3.0 * np.exp(-1.3 * t)
    res = lambda x: x[0] * np.exp(x[1] * t) - y  # noqa: E731
    jac = lambda x: np.column_stack([np.exp(x[1] * t), x[0] * t * np.exp(x[1] * t)])  # noqa: E731
    x = levenberg_marquardt(
        np.array([1.0, 0.0]),
        res,
        jac,
        lambda x, step, lam, drop, cost: np.abs(step).max() < 1e-13,
        max_iter=200,
        failure="x",
    )
    # exact data: the minimum is the truth, to the conditioning of the problem (~1e3) times eps
    np.testing.assert_allclose(x, [3.0, -1.3], rtol=1e-9)


def test_no_convergence_names_the_failure():
    t = np.linspace(0, 1, 5)
    with pytest.raises(DegenerateError, match="did not converge"):
        levenberg_marquardt(
            np.array([0.0]),
            lambda x: np.sin(x[0] * t + 1) + t,
            lambda x: (t * np.cos(x[0] * t + 1))[:, None],
            _never,
            max_iter=3,
            failure="did not converge in 3 iterations",
        )
