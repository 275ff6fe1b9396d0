"""Quality figures without n x n matrices (large inputs).

The residual cofactor blocks Q_vv,ii, the local redundancy numbers and the linear
leave-one-out residuals that rectify computes point by point (h_ii = J_i (J'WJ)^-1 J_i')
are checked against the dense 2n x 2n computation, Q_vv = W^-1 - J (J'WJ)^-1 J', formed
here independently through a QR factorisation of the column-equilibrated, weighted
Jacobian (the projector J (J'WJ)^-1 J'W does not depend on how the 8 parameters are
scaled). The DLT's thin SVD is checked against the full one it replaced. Timing and
memory for 1e3..1e5 points: bench/bench_scale.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from rectify.homography import ProjectiveTransform, apply_homography, dlt, hartley_normalisation
from rectify.quality import adjust

H_TRUE = np.array([[2e-3, 1e-4, 0.5], [2e-5, -2.1e-3, 9.0], [1e-6, 2e-6, 1.0]])


def random_set(n: int, seed: int, noise_m: float = 0.003):
    rng = np.random.default_rng(seed)
    uv = np.column_stack([rng.uniform(0, 6000, n), rng.uniform(0, 4000, n)])
    w = uv @ H_TRUE[2, :2] + 1
    XY = np.column_stack([(uv @ H_TRUE[0, :2] + H_TRUE[0, 2]) / w, (uv @ H_TRUE[1, :2] + H_TRUE[1, 2]) / w])
    weights = rng.uniform(0.2, 5.0, (n, 2))
    return uv, XY + rng.normal(0, noise_m, (n, 2)), weights


def dense_cofactors(t: ProjectiveTransform, weights: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(2n, 2n) Q_vv = W^-1 - J (J'WJ)^-1 J' (rows X1, Y1, X2, ...), densely; weights (n, 2) of the fit."""
    W = weights.reshape(-1)
    J = t.jacobian_params(uv).reshape(-1, 8)
    Jw = J * np.sqrt(W)[:, None]
    Jw = Jw / np.linalg.norm(Jw, axis=0)  # equilibrate: same column space
    Q, _ = np.linalg.qr(Jw)  # (2n, 8)
    hat_w = Q @ Q.T  # the dense hat matrix of the weighted model
    s = 1.0 / np.sqrt(W)
    return np.diag(1.0 / W) - s[:, None] * hat_w * s[None, :]


@pytest.mark.parametrize("seed", range(30))
def test_blocks_equal_the_dense_computation(seed):
    n = 8 + 2 * seed  # 8 .. 66 points
    uv, XY, weights = random_set(n, seed)
    adj = adjust(uv, XY, weights=weights, loo="linear")
    t, W = adj.transform, adj.weights
    Qd = dense_cofactors(t, W, uv)
    blocks = np.stack([Qd[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] for i in range(n)])
    np.testing.assert_allclose(adj.cofactor_residuals, blocks, rtol=1e-9, atol=1e-9 * np.abs(blocks).max())
    r_dense = np.einsum("nii->n", blocks * W[:, None, :])
    np.testing.assert_allclose(adj.redundancy_numbers, r_dense, rtol=1e-9, atol=1e-12)
    assert adj.redundancy_numbers.sum() == pytest.approx(2 * n - 8, rel=1e-9)
    v = adj.residuals
    loo_dense = np.stack([np.linalg.solve(blocks[i], v[i]) / W[i] for i in range(n)])
    np.testing.assert_allclose(adj.loo_residuals, loo_dense, rtol=1e-9, atol=1e-9 * np.abs(loo_dense).max())


@pytest.mark.parametrize("seed", range(30))
def test_thin_svd_dlt_equals_the_full_svd(seed):
    uv, XY, weights = random_set(4 + seed, seed)  # 4 points: 8 equations for 9 unknowns
    Ts, Td = hartley_normalisation(uv), hartley_normalisation(XY)
    p, q = apply_homography(Ts, uv)[0], apply_homography(Td, XY)[0]
    sw = np.sqrt(weights)
    n = len(p)
    A = np.zeros((2 * n, 9))
    A[0::2, 0:2], A[0::2, 2] = p, 1.0
    A[0::2, 6:8], A[0::2, 8] = -q[:, :1] * p, -q[:, 0]
    A[1::2, 3:5], A[1::2, 5] = p, 1.0
    A[1::2, 6:8], A[1::2, 8] = -q[:, 1:] * p, -q[:, 1]
    A *= sw.reshape(-1, 1)
    # the design matrix of the DLT as it once was, solved as before: the full SVD
    full = np.linalg.svd(A)[2][-1].reshape(3, 3)  # builds the (2n, 2n) U
    np.testing.assert_allclose(dlt(p, q, sw), full / full[2, 2], rtol=1e-10, atol=1e-12)


def test_100000_points_adjust():
    """The 2n x 2n matrix of the old DLT would need 320 GB here; timing is in bench/bench_scale.py."""
    n = 100_000
    uv, XY, weights = random_set(n, 7)
    adj = adjust(uv, XY, [f"p{i}" for i in range(n)], weights=weights)
    assert adj.redundancy == 2 * n - 8
    assert adj.redundancy_numbers.sum() == pytest.approx(2 * n - 8, rel=1e-9)
    assert np.isfinite(adj.loo_residuals).all() and adj.covariance.shape == (8, 8)
    # weights normalised to mean 1, noise of 3 mm independent of them: E[w v^2] = (3 mm)^2
    assert adj.sigma0_m == pytest.approx(0.003, rel=0.02)
