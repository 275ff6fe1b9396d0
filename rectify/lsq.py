"""Levenberg-Marquardt for the small weighted least-squares problems of rectify: the
homography's 8 parameters (:mod:`rectify.homography`) and a resection's 6 (:mod:`rectify.spatial.pose`).

One loop, so both adjustments damp, accept and stop the same way: Marquardt's scaled damping
(diag of JᵀJ), a step accepted only when the cost does not rise, the damping raised tenfold until
it does and lowered tenfold after; no descent direction left (damping above 1e12) means the
minimum. When a step counts as converged is the caller's rule (``converged``), because it
depends on the parameters' units.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rectify.errors import DegenerateError


def levenberg_marquardt(
    x0: np.ndarray,
    residuals: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray],
    converged: Callable[[np.ndarray, np.ndarray, float, float, float], bool],
    *,
    max_iter: int,
    failure: str,
) -> np.ndarray:
    """Minimise ``sum(residuals(x)**2)`` from ``x0`` (k,).

    residuals : x -> (m,) weighted residuals; jacobian : x -> (m, k) their derivatives
    converged : (x, step, damping, cost drop, cost) -> bool, asked after each accepted step
    failure : the DegenerateError message when ``max_iter`` steps do not converge
    """

    def cost_of(x):
        r = residuals(x)
        c = float(r @ r)
        return r, (c if np.isfinite(c) else np.inf)

    x = np.array(x0, np.float64)
    r, cost = cost_of(x)
    lam, k = 1e-3, len(x)
    for _ in range(max_iter):
        J = jacobian(x)
        A, g = J.T @ J, J.T @ r
        damp = np.diag(np.diag(A)) + 1e-30 * np.eye(k)
        while True:
            try:
                step = np.linalg.solve(A + lam * damp, -g)
            except np.linalg.LinAlgError:
                step = None
            if step is not None:
                r_new, cost_new = cost_of(x + step)
                if cost_new <= cost:
                    break
            lam *= 10.0
            if lam > 1e12:  # no descent direction left: at the minimum
                return x
        drop = cost - cost_new
        x, r, cost = x + step, r_new, cost_new
        if converged(x, step, lam, drop, cost):
            return x
        lam = max(lam / 10.0, 1e-12)
    raise DegenerateError(failure)
