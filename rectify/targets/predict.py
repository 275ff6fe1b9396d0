"""Where a target should be on the photo, and how sure the fit is of it.

The fit runs the other way from the solve: facade metres -> undistorted photo pixels, by
the project's own least squares (:meth:`ProjectiveTransform.from_estimate`), each measured
target weighted by 1 / sigma_px^2. A predicted pixel's covariance is the propagated
parameter covariance

    Sigma_p = s^2 B (A^T W A)^-1 B^T,    s^2 = max(1, chi^2 / r),

with A the (2N, 8) Jacobian of the measured targets, B that of the predicted one, W the
a-priori weights 1 / (sigma_px^2 + m^2) (m = :data:`MODEL_SIGMA_PX`, what the model
misses) and r = 2N - 8. The a-priori sigmas count even for an exact fit of four
points (r = 0), and an a-posteriori s > 1 (the targets fit worse than their sigmas say)
widens every prediction. Computed in Hartley-normalised units for conditioning. The lens
(undistorted -> photo pixels) is propagated with its numerical Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rectify.camera import BrownCamera
from rectify.errors import DegenerateError
from rectify.homography import ProjectiveTransform, apply_homography, hartley_normalisation

#: What a plane + lens model misses on a real photo, pixels (1 sigma, added to each target's
#: own precision in the prediction fit only): lens calibration residuals, a facade not quite
#: flat, a target not quite on it. On the OpenCV chessboard views a plane fitted through
#: all 54 corners after undistortion leaves 0.18 px RMS, ten times the corners' own sigma.
MODEL_SIGMA_PX = 0.3


@dataclass(frozen=True)
class Prediction:
    """The expected photo position of one target.

    uv : (2,) photo pixels (raw frame); cov : (2, 2) px^2; uu : (2,) undistorted pixels
    affine : (2, 2) d(photo px)/d(facade m) at the target: a facade disc of radius R images
        as the ellipse {uv + affine R x : |x| = 1}
    valid : False beyond the calibration's fold or behind the facade's horizon
    """

    uv: np.ndarray
    cov: np.ndarray
    uu: np.ndarray
    affine: np.ndarray
    valid: bool

    @property
    def sigma_major(self) -> float:
        """1-sigma along the worst direction, pixels."""
        return float(np.sqrt(max(np.linalg.eigvalsh(self.cov).max(), 0.0)))

    def axes_px(self, radius_m: float) -> tuple[float, float]:
        """(major, minor) semi-axes in pixels of a facade disc of this radius."""
        s = np.linalg.svd(self.affine, compute_uv=False)
        return float(s[0] * radius_m), float(s[1] * radius_m)

    def shape(self, radius_m: float) -> np.ndarray:
        """(2, 2) pixels: the image of a disc of this radius is {uv + shape x : |x| = 1}."""
        return self.affine * radius_m


def exact_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(3, 3) the homography through four (4, 2) point pairs: the 8 x 8 linear system
    u = (h1 x + h2 y + h3) / (h7 x + h8 y + 1), ... solved on Hartley-normalised points."""
    Ts, Td = hartley_normalisation(src), hartley_normalisation(dst)
    p, q = apply_homography(Ts, src)[0], apply_homography(Td, dst)[0]
    M = np.zeros((8, 8))
    for k, ((x, y), (u, v)) in enumerate(zip(p, q)):
        M[2 * k] = [x, y, 1, 0, 0, 0, -u * x, -u * y]
        M[2 * k + 1] = [0, 0, 0, x, y, 1, -v * x, -v * y]
    try:
        h = np.linalg.solve(M, q.ravel())
    except np.linalg.LinAlgError:
        raise DegenerateError(
            "the four seeds/markers do not determine a homography (three of them on a "
            "line?); mark four targets near the corners of the facade"
        ) from None
    return np.linalg.inv(Td) @ np.append(h, 1.0).reshape(3, 3) @ Ts


class Predictor:
    """A weighted fit of facade metres -> undistorted pixels through measured targets."""

    def __init__(self, XY, uv, sigma_px, camera: BrownCamera, ids=None, model_sigma_px: float = MODEL_SIGMA_PX):
        self.XY = np.asarray(XY, np.float64).reshape(-1, 2)
        self.uv = np.asarray(uv, np.float64).reshape(-1, 2)
        self.model_sigma_px = float(model_sigma_px)
        self.sigma = np.sqrt(np.asarray(sigma_px, np.float64).reshape(-1) ** 2 + model_sigma_px**2)
        self.camera = camera
        self.ids = list(ids) if ids is not None else [f"#{i + 1}" for i in range(len(self.XY))]
        self.uu = camera.undistort(self.uv, ids=self.ids) if camera.has_distortion else self.uv.copy()
        w = 1.0 / self.sigma**2
        if len(self.XY) == 4:
            # four points determine the homography exactly: no adjustment to iterate
            self.transform = ProjectiveTransform(exact_homography(self.XY, self.uu))
        else:
            self.transform = ProjectiveTransform.from_estimate(self.XY, self.uu, weights=w, ids=self.ids)
        self.residuals = self.transform(self.XY) - self.uu  # (N, 2) px
        self.redundancy = 2 * len(self.XY) - 8
        chi2 = float((self.residuals**2 * w[:, None]).sum())
        self.s2 = max(1.0, chi2 / self.redundancy) if self.redundancy > 0 else 1.0
        self.rms_px = float(np.sqrt(np.mean(self.residuals**2))) if len(self.XY) else 0.0
        # normalised units: p = Ts XY, q = Td uu
        self.Ts, self.Td = hartley_normalisation(self.XY), hartley_normalisation(self.uu)
        self._tn = self.transform.conjugate(self.Ts, self.Td)
        A = self._tn.jacobian_params(self._norm_xy(self.XY))  # (N, 2, 8)
        wn = w / self.Td[0, 0] ** 2
        self._A, self._wn = A, wn
        N = np.einsum("nik,n,nil->kl", A, wn, A)
        d = 1.0 / np.sqrt(np.diag(N))
        self._Qn = np.outer(d, d) * np.linalg.pinv(N * np.outer(d, d))

    def _norm_xy(self, XY) -> np.ndarray:
        P = np.column_stack([XY, np.ones(len(XY))]) @ self.Ts.T
        return P[:, :2] / P[:, 2:]

    @property
    def horizon(self) -> np.ndarray:
        """(3,) the facade's vanishing line in undistorted pixels: H^-T (0, 0, 1)."""
        line = self.transform.map_line(np.array([0.0, 0.0, 1.0]))
        return line / np.abs(line).max()

    def predict(self, XY, sigma_m=None) -> list[Prediction]:
        """Predictions for (M, 2) facade points; ``sigma_m`` (M,) their survey precision."""
        XY = np.asarray(XY, np.float64).reshape(-1, 2)
        if not len(XY):
            return []
        uu = self.transform(XY)
        B = self._tn.jacobian_params(self._norm_xy(XY))
        cov_u = self.s2 * np.einsum("mik,kl,mjl->mij", B, self._Qn, B) / self.Td[0, 0] ** 2
        Jm = self.transform.jacobian_points(XY)  # px per metre
        if sigma_m is not None:
            sm = np.nan_to_num(np.asarray(sigma_m, np.float64), nan=0.0)
            cov_u = cov_u + (sm**2)[:, None, None] * np.einsum("mik,mjk->mij", Jm, Jm)
        front = self.transform.in_front(XY)
        valid = front & (self.camera.valid_undistorted(uu) if self.camera.has_distortion else True)
        uv = self.camera.distort(uu)
        Jd = self._lens_jacobian(uu)
        out = []
        for k in range(len(XY)):
            cov = Jd[k] @ cov_u[k] @ Jd[k].T
            out.append(Prediction(uv[k], 0.5 * (cov + cov.T), uu[k], Jd[k] @ Jm[k], bool(valid[k])))
        return out

    def _lens_jacobian(self, uu: np.ndarray) -> np.ndarray:
        """(M, 2, 2) d(photo px)/d(undistorted px) by central differences."""
        if not self.camera.has_distortion:
            return np.repeat(np.eye(2)[None], len(uu), axis=0)
        h = 0.5
        J = np.empty((len(uu), 2, 2))
        for c in range(2):
            e = np.zeros(2)
            e[c] = h
            J[:, :, c] = (self.camera.distort(uu + e) - self.camera.distort(uu - e)) / (2 * h)
        return J

    def gate_cov(self, pred: Prediction, meas_cov: np.ndarray) -> np.ndarray:
        """(2, 2) px^2 expected scatter of a measurement about its prediction: the prediction's
        covariance plus the measurement's own and what the model misses, scaled by s^2."""
        return pred.cov + self.s2 * (meas_cov + self.model_sigma_px**2 * np.eye(2))

    def leave_one_out(self) -> tuple[np.ndarray, np.ndarray]:
        """((N,) test statistic, (N,) pixels): each target against the fit of all the others.

        Linearised, with C_i = sigma_i^2 I and S_ii = C_i - A_i Q A_i^T the covariance of its
        residual v_i, the left-out discrepancy is d_i = C_i S_ii^-1 v_i with covariance
        C_i S_ii^-1 C_i, so d^T Cov(d)^-1 d = v_i^T S_ii^-1 v_i (the 2-D normalised residual of
        Baarda and Pope), divided by the variance factor of the fit without i. The
        statistic is chi-square(2) distributed for a target without gross error.
        """
        n = len(self.XY)
        stat, dist = np.zeros(n), np.zeros(n)
        if self.redundancy <= 2:
            return stat, dist
        sd = self.Td[0, 0]
        v = -self.residuals * sd  # observed - fitted, normalised
        C = 1.0 / self._wn
        quad = np.zeros(n)
        for i in range(n):
            S = C[i] * np.eye(2) - self._A[i] @ self._Qn @ self._A[i].T
            try:
                Si = np.linalg.inv(S)
            except np.linalg.LinAlgError:
                continue
            quad[i] = float(v[i] @ Si @ v[i])
            dist[i] = float(np.hypot(*(C[i] * (Si @ v[i])))) / sd
        chi2 = float((v * v).sum(axis=1) @ self._wn)
        s2 = np.maximum(1.0, (chi2 - quad) / (self.redundancy - 2))
        return quad / s2, dist

    def normalised_residuals(self) -> np.ndarray:
        """(N,) |residual| / sigma of the measured targets in this fit."""
        return np.hypot(*self.residuals.T) / self.sigma
