"""The filter's numeric kernel: one sensor's measurement update, in place, and the LU solve it rests on.

Predict/update are written in numpy for speed (no per-call allocation; products with an H of identity and
zero blocks and a diagonal R are selections, see :class:`SensorWork`): ``x = F x``, ``P = F P F' + Q`` (the
estimator's own predict); ``S = H P H' + R``, ``K = P H' S^-1`` by one LU solve of
``S [K' | S^-1 y] = [H P | y]`` (LAPACK ``dgesv``, the gufunc of ``np.linalg.solve`` called without that
function's argument handling, :func:`lu_solve`; no explicit inverse. scipy's ``lapack.dgesv`` would cost its
import, scipy.linalg, 0.17 s before a run's first step; it returns the same bits here, checked on 18,000
random systems and by ``make same``) and the Joseph form ``P = (I-KH) P (I-KH)' + K R K'`` (the form
filterpy uses; it keeps P symmetric PSD with the 1e3 contrast between R_enc and P). The tests compare it
with filterpy's ``KalmanFilter`` on the same data to 1e-12. (A Cholesky solve, ``dposv``, is slightly faster
but rounds K differently; in a constant-velocity model with P0 = 1 and R = 1e-9 the first update cancels
nine orders of magnitude and that rounding shows up as a 3e-12 relative difference in the velocity variance
-- both answers are equally right, LU simply agrees with filterpy.)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from igps_cli.estimation.kf_model import SensorModel

__all__ = ["SensorWork", "lu_solve"]


class SensorWork:
    """One sensor's measurement update: its constants (H, H', R, gate^2), scratch buffers and their views.

    The estimator's state ``x``, ``P`` and its shared scratch are bound with :meth:`bind`; :meth:`update`
    changes them in place.

    The views (``rhs_hp``, ``rhs_y``, ``Si_y``, ``KT``, ``K``) are taken once: slicing is a Python call per
    update, and each view has the strides the fresh arrays of the straightforward code had, so every BLAS
    call sees the same operands.

    Every shipped model's H is a row of m x m blocks, each the identity or zero, at most two of them the
    identity (encoder [I 0], iGPS [I I], thesis I, ...), and its R is diagonal. Then the products with H
    and R only select, add two numbers or multiply two: ``H x`` is ``x_a`` or ``x_a + x_b`` rounded once
    whatever order BLAS sums the zeros in, ``I - K H`` is ``I - K`` on the selected columns and I elsewhere,
    ``K R`` is ``K_ij R_jj``. So :meth:`update` takes those blocks (``blocks``) instead of the
    products: the same numbers; only an exact zero may come out with the other sign, and a signed zero
    only ever meets +, -, x and LAPACK's pivoting by magnitude, so no other number can change (the run's
    log, which records the estimate, is bit-identical: ``make same``). Any other H or R: the products.
    """

    __slots__ = (
        "model",
        "H",
        "HT",
        "R",
        "m",
        "gate2",
        "hx",
        "y",
        "PHT",
        "PHT_T",
        "S",
        "rhs",
        "rhs_hp",
        "rhs_y",
        "sol",
        "Si_y",
        "KT",
        "K",
        "KR",
        "counts",
        "blocks",
        "r_diag",
        "IKH",
        "IKH_T",
        "xs",
        "P_cols",
        "PHT_rows",
        "IKH_cols",
        "x",
        "P",
        "eye",
        "tmp_n",
        "tmp_nn",
        "KH",
    )

    def __init__(self, model: SensorModel, n: int) -> None:
        m = model.H.shape[0]
        self.model = model
        self.H = np.ascontiguousarray(model.H)
        self.HT = np.ascontiguousarray(model.H.T)
        self.R = np.ascontiguousarray(model.R)
        self.m = m
        self.gate2 = None if model.gate is None else model.gate**2
        self.hx = np.empty(m)
        self.y = np.empty(m)
        self.PHT = np.empty((n, m))
        self.S = np.empty((m, m))
        self.rhs = np.empty((m, n + 1))  # [H P | y]: one solve gives K' and S^-1 y
        self.sol = np.empty((m, n + 1))  # [K' | S^-1 y]
        self.KR = np.empty((n, m))
        self.counts: dict[str, int] = {}  # the estimator's counts of this sensor (set by the estimator)
        self.blocks = _identity_blocks(self.H)
        R = self.R
        self.r_diag = np.diag(R).copy() if np.array_equal(R, np.diag(np.diag(R))) else None
        self.IKH = np.eye(n)  # I - K H; with blocks, only the selected columns ever change
        self._views()

    def _views(self) -> None:
        """The views of the buffers above (again after a copy: a copied view no longer aliases them)."""
        n = self.PHT.shape[0]
        self.PHT_T = self.PHT.T  # H P (P symmetric)
        self.rhs_hp, self.rhs_y = self.rhs[:, :n], self.rhs[:, n]
        self.Si_y, self.KT = self.sol[:, n], self.sol[:, :n]
        self.K = self.KT.T  # K = P H' S^-1
        self.IKH_T = self.IKH.T
        self.xs: list[np.ndarray] = []
        self.P_cols: list[np.ndarray] = []
        self.PHT_rows: list[np.ndarray] = []
        self.IKH_cols: list[tuple[np.ndarray, np.ndarray]] = []

    def __getstate__(self) -> dict[str, object]:
        """What a copy or a pickle keeps: the buffers, not their views (see :meth:`_views`)."""
        return {name: getattr(self, name) for name in _SENSOR_WORK_STATE}

    def __setstate__(self, state: dict[str, object]) -> None:
        for name, value in state.items():
            setattr(self, name, value)
        self._views()

    def bind(
        self,
        x: np.ndarray,
        P: np.ndarray,
        eye: np.ndarray,
        tmp_n: np.ndarray,
        tmp_nn: np.ndarray,
        KH: np.ndarray,
    ) -> None:
        """The estimator's state (``x``, ``P``: updated in place, never replaced), its identity and scratch.

        Also the views of the state on H's blocks. Not kept by a copy or a pickle (the estimator binds its
        copy's arrays again).
        """
        self.x, self.P, self.eye = x, P, eye
        self.tmp_n, self.tmp_nn, self.KH = tmp_n, tmp_nn, KH
        if self.blocks is None:
            return
        self.xs = [x[b] for b in self.blocks]
        self.P_cols = [P[:, b] for b in self.blocks]
        self.PHT_rows = [self.PHT[b, :] for b in self.blocks]
        self.IKH_cols = [(eye[:, b], self.IKH[:, b]) for b in self.blocks]

    def update(self, z: np.ndarray) -> bool:
        """Measurement update of the bound state in place; False (state untouched) if the reading is gated."""
        x, P = self.x, self.P
        matmul = np.matmul
        if self.blocks is None:
            matmul(self.H, x, out=self.hx)
            np.subtract(z, self.hx, out=self.y)  # y = z - H x
            matmul(P, self.HT, out=self.PHT)  # P H'
            matmul(self.H, self.PHT, out=self.S)
            self.S += self.R  # S = H P H' + R
        elif len(self.xs) == 1:  # H selects one block (see the class): H x = x_a, P H' = P_:a, H P H' = P_aa
            np.subtract(z, self.xs[0], out=self.y)
            np.copyto(self.PHT, self.P_cols[0])
            np.add(self.PHT_rows[0], self.R, out=self.S)
        else:  # two blocks: H x = x_a + x_b, P H' = P_:a + P_:b, H (P H') = its rows a + rows b
            np.add(self.xs[0], self.xs[1], out=self.hx)
            np.subtract(z, self.hx, out=self.y)
            np.add(self.P_cols[0], self.P_cols[1], out=self.PHT)
            np.add(self.PHT_rows[0], self.PHT_rows[1], out=self.S)
            self.S += self.R
        np.copyto(self.rhs_hp, self.PHT_T)  # H P (P symmetric)
        np.copyto(self.rhs_y, self.y)
        try:
            lu_solve(self.S, self.rhs, self.sol)  # S [K' | S^-1 y] = [H P | y] (LU)
        except np.linalg.LinAlgError:
            raise np.linalg.LinAlgError(
                f"sensor {self.model.name!r}: innovation covariance S = H P H' + R is singular "
                "(R and P both degenerate)"
            ) from None
        if self.gate2 is not None and float(self.y @ self.Si_y) > self.gate2:  # d^2 = y' S^-1 y > gate^2
            return False
        tmp_nn = self.tmp_nn
        matmul(self.PHT, self.Si_y, out=self.tmp_n)
        x += self.tmp_n  # x = x + K y
        if self.blocks is None:
            matmul(self.K, self.H, out=self.KH)  # K H
            np.subtract(self.eye, self.KH, out=self.IKH)  # I - K H
        else:
            for eye_cols, IKH_cols in self.IKH_cols:
                np.subtract(eye_cols, self.K, out=IKH_cols)  # I - K H: K on each selected block
        matmul(self.IKH, P, out=tmp_nn)  # (I-KH) P
        matmul(tmp_nn, self.IKH_T, out=P)  # (I-KH) P (I-KH)'
        if self.r_diag is None:
            matmul(self.K, self.R, out=self.KR)  # K R
        else:
            np.multiply(self.K, self.r_diag, out=self.KR)  # K R = K_ij R_jj
        matmul(self.KR, self.KT, out=tmp_nn)  # K R K'
        P += tmp_nn  # P = (I-KH) P (I-KH)' + K R K'  (Joseph form)
        return True


#: the attributes of a SensorWork that a copy keeps: neither views nor the estimator's bound arrays
_SENSOR_WORK_STATE = (
    "model", "H", "HT", "R", "m", "gate2", "hx", "y", "PHT", "S", "rhs", "sol", "KR", "counts", "blocks",
    "r_diag", "IKH",
)  # fmt: skip


def _identity_blocks(H: np.ndarray) -> tuple[slice, ...] | None:
    """The state slices H selects if H is a row of m x m identity or zero blocks, one or two identities."""
    m, n = H.shape
    if n % m:
        return None
    eye, blocks = np.eye(m), []
    for start in range(0, n, m):
        block = H[:, start : start + m]
        if np.array_equal(block, eye):
            blocks.append(slice(start, start + m))
        elif np.any(block):
            return None
    return tuple(blocks) if 1 <= len(blocks) <= 2 else None


def lu_solve(S: np.ndarray, rhs: np.ndarray, out: np.ndarray) -> None:
    """``S X = rhs`` into ``out`` by LAPACK ``dgesv``: ``np.linalg.solve``'s own routine, without its wrapper.

    ``np.linalg.solve`` is this gufunc under this ``np.errstate`` (LAPACK's "singular" becomes LinAlgError)
    plus 2-3 us of argument conversion the filter does not need (it solves 1,500 times a run, on float64
    arrays it owns). The gufunc is numpy's private ``numpy.linalg._umath_linalg.solve``; without it, the
    public function. ``tests/test_estimator.py`` checks that both give the same bits and the same error.
    """
    if _GESV is None:
        np.copyto(out, np.linalg.solve(S, rhs))
        return
    with np.errstate(call=_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        _GESV(S, rhs, out, signature="dd->d")


def _singular(err: str, flag: int) -> None:
    raise np.linalg.LinAlgError("Singular matrix")


def _private_gesv() -> Any:
    """The private solve gufunc of numpy if it is there and answers as ``np.linalg.solve`` does, else None.

    numpy is not pinned: a release that renames it or changes its call falls back to the public function
    instead of failing a run.
    """
    try:
        from numpy.linalg import _umath_linalg

        gesv = _umath_linalg.solve
        S, rhs = np.array([[4.0, 1.0], [1.0, 3.0]]), np.array([[1.0, 0.5], [2.0, -1.0]])
        out = np.empty((2, 2))
        gesv(S, rhs, out, signature="dd->d")
    except Exception:  # pragma: no cover - another numpy
        return None
    return gesv if out.tobytes() == np.linalg.solve(S, rhs).tobytes() else None


_GESV = _private_gesv()
