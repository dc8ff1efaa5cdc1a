"""Identification: which parameters the data can tell apart, and their least-squares values.

The identification Jacobian is taken by finite differences of the measurement model (cheap: the model is
a vectorised FK). Redundant parameters are removed before fitting by column selection on the Jacobian with
unit columns: columns are taken in :data:`model.PREFERENCE` order and kept only if they add a direction
(Gram-Schmidt, i.e. QR without pivoting, with a drop rule); the rest are reported as dropped. The fit is
scipy's ``least_squares`` on residuals weighted by the sensor's own noise, so the reduced chi-square is
about 1 when the model explains the data and the parameter covariance is s^2 (J^T J)^-1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from igps_cli.calibration.model import (
    COMPLIANCE,
    N_PARAMS,
    PARAMETER_NAMES,
    PREFERENCE,
    pose_residuals,
    predict,
)
from igps_cli.kinematics import Chain

#: A column is redundant when less than this fraction of its (unit) length lies outside the span of the
#: columns kept before it. Structural redundancies leave ~1e-10; a column kept at 1e-4 would amplify the
#: noise by 1e4, so anything weaker than this is not identifiable from the pose set either.
REDUNDANCY_TOL = 1e-4

#: Finite-difference steps: 1e-7 m or rad moves the tool by ~1e-7 m (far above float64 rounding of the
#: FK, far below its curvature); compliance is ~1e-5 rad/N m times torques of ~10 N m, hence 1e-9.
_STEP = np.where(np.arange(N_PARAMS) >= COMPLIANCE.start, 1e-9, 1e-7)


@dataclass(frozen=True)
class Data:
    """Static measurements: motor angles, gravity torques and measured base-frame tool poses."""

    q_motor: np.ndarray  # (N, 6) rad
    tau_g: np.ndarray  # (N, 6) N m, what the drives hold against gravity with the known payload
    T_meas: np.ndarray  # (N, 4, 4)

    @property
    def n(self) -> int:
        """Number of poses."""
        return len(self.q_motor)


@dataclass(frozen=True)
class Weights:
    """Per-axis standard deviation of one averaged measurement: position (m), orientation (rad)."""

    position_m: float
    orientation_rad: float

    def vector(self) -> np.ndarray:
        """The six weights (1 / sigma) of a pose residual."""
        return np.array([1.0 / self.position_m] * 3 + [1.0 / self.orientation_rad] * 3)


def weighted_residuals(chain: Chain, theta: np.ndarray, data: Data, w: Weights) -> np.ndarray:
    """Residuals (measured minus modelled) divided by their sigma, flattened: (6 N,)."""
    r = pose_residuals(data.T_meas, predict(chain, theta, data.q_motor, data.tau_g))
    return (r * w.vector()).ravel()


def model_jacobian(
    chain: Chain, theta: np.ndarray, q_motor: np.ndarray, tau_g: np.ndarray, w: Weights, columns: np.ndarray
) -> np.ndarray:
    """d(weighted modelled pose)/d(theta[columns]) at theta, (6 N, len(columns)); central differences.

    Independent of the measurements: this is the identification Jacobian a pose set is chosen by.
    """
    wv = w.vector()
    T0 = predict(chain, theta, q_motor, tau_g)
    J = np.empty((6 * len(q_motor), len(columns)))
    for k, c in enumerate(columns):
        h = _STEP[c]
        tp, tm = theta.copy(), theta.copy()
        tp[c] += h
        tm[c] -= h
        dp = pose_residuals(predict(chain, tp, q_motor, tau_g), T0)
        dm = pose_residuals(predict(chain, tm, q_motor, tau_g), T0)
        J[:, k] = ((dp - dm) / (2 * h) * wv).ravel()
    return J


def select_columns(J: np.ndarray, order: tuple[int, ...] | np.ndarray) -> tuple[list[int], list[int]]:
    """Kept and dropped column indices (into J), columns visited in ``order``; see REDUNDANCY_TOL."""
    norms = np.linalg.norm(J, axis=0)
    basis = np.zeros((J.shape[0], 0))
    kept, dropped = [], []
    for c in order:
        if norms[c] == 0.0:
            dropped.append(int(c))
            continue
        v = J[:, c] / norms[c]
        for _ in range(2):  # re-orthogonalise once: classical Gram-Schmidt loses orthogonality otherwise
            v = v - basis @ (basis.T @ v)
        r = float(np.linalg.norm(v))
        if r > REDUNDANCY_TOL:
            basis = np.hstack([basis, (v / r)[:, None]])
            kept.append(int(c))
        else:
            dropped.append(int(c))
    return kept, dropped


@dataclass(frozen=True)
class Observability:
    """How well a pose set determines the kept parameters (Jacobian with unit columns)."""

    condition_number: float  # sigma_max / sigma_min
    #: Borm and Menq's O1 = (sigma_1 ... sigma_p)^(1/p) / sqrt(m): larger is better, comparable across sets
    observability_index: float
    min_singular_value: float


def observability(J: np.ndarray) -> Observability:
    """Condition number and observability index of an identification Jacobian (columns normalised)."""
    Jn = J / np.linalg.norm(J, axis=0)
    s = np.linalg.svd(Jn, compute_uv=False)
    p = len(s)
    o1 = float(np.exp(np.mean(np.log(np.maximum(s, 1e-300))))) / np.sqrt(J.shape[0])
    return Observability(float(s[0] / s[-1]) if s[-1] > 0 else float("inf"), o1 if p else 0.0, float(s[-1]))


def greedy_d_optimal(blocks: np.ndarray, n: int) -> list[int]:
    """Indices of ``n`` candidate poses chosen one by one to maximise det(J^T J) (D-optimal design).

    ``blocks`` (M, 6, p): each candidate's rows of the identification Jacobian. By the determinant lemma
    the gain of adding candidate i is det(I + J_i A^-1 J_i^T), so each step costs one batched product.
    """
    M, _, p = blocks.shape
    scale = float(np.mean(np.einsum("mij,mij->j", blocks, blocks))) / M
    A = np.eye(p) * max(scale, 1e-300) * 1e-6  # a faint prior, so the first picks are defined
    chosen: list[int] = []
    free = np.ones(M, dtype=bool)
    for _ in range(n):
        Ainv = np.linalg.inv(A)
        S = np.eye(6) + blocks @ Ainv @ blocks.transpose(0, 2, 1)
        gain = np.linalg.slogdet(S)[1]
        gain[~free] = -np.inf
        i = int(np.argmax(gain))
        chosen.append(i)
        free[i] = False
        A = A + blocks[i].T @ blocks[i]
    return chosen


@dataclass(frozen=True)
class Fit:
    """The identified parameters (full vector: dropped ones stay 0), their sigmas, and how the fit went."""

    theta: np.ndarray  # (N_PARAMS,)
    std: np.ndarray  # (N_PARAMS,), NaN for dropped parameters
    kept: tuple[int, ...]
    dropped: tuple[int, ...]
    reduced_chi2: float
    iterations: int
    message: str
    converged: bool = True  # False: the optimiser stopped on its evaluation budget or bad input


def identify(chain: Chain, data: Data, w: Weights, kept: list[int]) -> Fit:
    """Least squares over the kept parameters, from the nominal model (all zeros)."""
    from scipy.optimize import least_squares

    kept_a = np.array(kept)

    def full(x: np.ndarray) -> np.ndarray:
        theta = np.zeros(N_PARAMS)
        theta[kept_a] = x
        return theta

    def fun(x: np.ndarray) -> np.ndarray:
        return weighted_residuals(chain, full(x), data, w)

    def jac(x: np.ndarray) -> np.ndarray:
        # residual = measured - modelled: its Jacobian is minus the model's
        return -model_jacobian(chain, full(x), data.q_motor, data.tau_g, w, kept_a)

    res = least_squares(fun, np.zeros(len(kept)), jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    dof = max(1, res.fun.size - len(kept))
    chi2 = float(res.fun @ res.fun) / dof
    std = np.full(N_PARAMS, np.nan)
    J = res.jac
    cov = np.linalg.pinv(J.T @ J) * chi2
    std[kept_a] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    dropped = tuple(i for i in range(N_PARAMS) if i not in set(kept))
    return Fit(full(res.x), std, tuple(kept), dropped, chi2, int(res.nfev), str(res.message), res.status > 0)


def parameter_names(indices: tuple[int, ...] | list[int]) -> list[str]:
    """The names of parameters by index."""
    return [PARAMETER_NAMES[i] for i in indices]


__all__ = [
    "PREFERENCE",
    "Data",
    "Fit",
    "Observability",
    "Weights",
    "greedy_d_optimal",
    "identify",
    "model_jacobian",
    "observability",
    "parameter_names",
    "select_columns",
    "weighted_residuals",
]
