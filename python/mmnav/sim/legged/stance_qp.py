"""Stance foot forces: a small QP with friction cones (the balance controller).

Given the stance feet's positions relative to the centre of mass and a
desired body wrench w = (m (a_des + g), I alpha_des) in the world frame, find
ground reaction forces f_i (world frame, N, acting on the robot) that

    minimise  || A f - w ||_S^2 + alpha ||f||^2 + beta ||f - f_prev||^2
    subject   to  f_min <= n_i . f_i <= f_max                (unilateral contact)
                  |t_ik . f_i| <= mu n_i . f_i, k = 1, 2      (friction pyramid)

with A = [I ... I; [r_1]x ... [r_n]x].  The pyramid's faces lie inside the
Coulomb cone of coefficient mu.  Solved with DAQP (a dual active-set solver;
chosen by measurement over quadprog and OSQP, docs/legged.md).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from types import ModuleType

import numpy as np


def _require_daqp() -> ModuleType:
    try:
        return importlib.import_module("daqp")
    except ImportError as exc:
        raise ImportError("the Go2 stance controller needs the QP solver package 'daqp'; "
                          "install it with: pip install mmnav[sim]") from exc


@dataclass
class StanceQPConfig:
    """Weights and limits of the stance QP (SI units)."""

    mu: float = 0.5  # friction coefficient used by the controller (the feet have 0.8 in the model)
    f_min: float = 3.0  # [N] least normal force of a stance foot
    f_max: float = 180.0  # [N] largest normal force of a stance foot
    weights: tuple[float, float, float, float, float, float] = (5.0, 5.0, 10.0, 20.0, 20.0, 5.0)  # S: fx fy fz tx ty tz
    alpha: float = 1e-4  # force magnitude regulariser [1/N^2 relative to S]
    beta: float = 1e-3  # smoothness towards the previous solution

    def validate(self) -> None:
        if not self.mu > 0:
            raise ValueError(f"stance_qp.mu must be > 0, got {self.mu}")
        if not 0 <= self.f_min < self.f_max:
            raise ValueError(f"stance_qp.f_min must be in [0, f_max), got f_min={self.f_min}, f_max={self.f_max}")
        if len(self.weights) != 6 or min(self.weights) <= 0:
            raise ValueError(f"stance_qp.weights must be 6 positive numbers, got {self.weights}")


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x, the cross-product matrix of a 3-vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def wrench_matrix(r: np.ndarray) -> np.ndarray:
    """A (6, 3n): the wrench about the CoM of forces at offsets r (n, 3) [m]."""
    n = len(r)
    a = np.zeros((6, 3 * n))
    for i in range(n):
        a[0:3, 3 * i:3 * i + 3] = np.eye(3)
        a[3:6, 3 * i:3 * i + 3] = skew(r[i])
    return a


def tangents(nrm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents orthogonal to the unit normal ``nrm`` (and to each other)."""
    ref = np.array([0.0, 1.0, 0.0]) if abs(nrm[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    t1 = np.array([nrm[1] * ref[2] - nrm[2] * ref[1], nrm[2] * ref[0] - nrm[0] * ref[2],
                   nrm[0] * ref[1] - nrm[1] * ref[0]])
    t1 /= math.sqrt(float(t1 @ t1))
    t2 = np.array([nrm[1] * t1[2] - nrm[2] * t1[1], nrm[2] * t1[0] - nrm[0] * t1[2], nrm[0] * t1[1] - nrm[1] * t1[0]])
    return t1, t2


def cone_block(nrm: np.ndarray, mu: float) -> np.ndarray:
    """(5, 3) rows of one foot's constraints: the normal force n.f, then the
    four pyramid faces (mu n -+ t_k).f, each of which must be >= 0."""
    t1, t2 = tangents(np.asarray(nrm, dtype=np.float64))
    return np.array([nrm, mu * nrm - t1, mu * nrm + t1, mu * nrm - t2, mu * nrm + t2])


def cone_constraints(normals: np.ndarray, mu: float, f_min: float, f_max: float) -> tuple[np.ndarray, np.ndarray,
                                                                                          np.ndarray]:
    """(C, lower, upper) with lower <= C f <= upper for feet with unit normals
    (n, 3): per foot f_min <= n.f <= f_max and the four pyramid faces >= 0."""
    n = len(normals)
    cm = np.zeros((5 * n, 3 * n))
    for i, nrm in enumerate(normals):
        cm[5 * i:5 * i + 5, 3 * i:3 * i + 3] = cone_block(nrm, mu)
    lo = np.tile([f_min, 0.0, 0.0, 0.0, 0.0], n)
    hi = np.tile([f_max, np.inf, np.inf, np.inf, np.inf], n)
    return cm, lo, hi


#: The entries of [r]x in A's rows 3-5 and a foot's 3 columns: [r]x[row, col] = sign * r[component].
_SKEW_ROWS = np.array([3, 3, 4, 4, 5, 5])
_SKEW_COLS = np.array([1, 2, 0, 2, 0, 1])
_SKEW_COMPONENTS = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGNS = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


class StanceQP:
    """Solves the stance-force QP; one instance per robot (keeps f_prev)."""

    def __init__(self, config: StanceQPConfig | None = None) -> None:
        self.cfg = config or StanceQPConfig()
        self.cfg.validate()
        self._daqp = _require_daqp()
        self._w = np.asarray(self.cfg.weights, dtype=np.float64)[:, None]  # S's diagonal, as a column
        self._a = {n: wrench_matrix(np.zeros((n, 3))) for n in range(1, 5)}  # A per stance count, r filled per solve
        self._skew_index = {n: (np.tile(_SKEW_ROWS, n), (3 * np.arange(n)[:, None] + _SKEW_COLS).ravel())
                            for n in range(1, 5)}
        self._cones: dict[bytes, np.ndarray] = {}  # the constraint matrix per set of ground normals
        self._lo = np.tile([self.cfg.f_min, 0.0, 0.0, 0.0, 0.0], 4)
        self._hi = np.tile([self.cfg.f_max, 1e30, 1e30, 1e30, 1e30], 4)
        self._sense = np.zeros(20, dtype=np.int32)
        self._eye = (self.cfg.alpha + self.cfg.beta) * np.eye(12)
        self._per_count = {n: (self._eye[:3 * n, :3 * n].copy(), self._hi[:5 * n].copy(), self._lo[:5 * n].copy(),
                               self._sense[:5 * n].copy()) for n in range(1, 5)}  # slices per stance count
        self.failures = 0  # solves that did not return an optimum (the fallback was used)

    def solve(self, r: np.ndarray, normals: np.ndarray, wrench: np.ndarray,
              f_prev: np.ndarray | None = None) -> np.ndarray:
        """Forces (n, 3) [N, world] for stance feet at CoM offsets ``r`` (n, 3)
        with unit ground normals ``normals`` (n, 3), towards ``wrench`` (6,)."""
        n = len(r)
        if n == 0:
            return np.zeros((0, 3))
        c = self.cfg
        a = self._wrench_matrix(r)
        sa = self._w * a
        eye, hi, lo, sense = self._per_count[n]
        h = a.T @ sa + eye
        g = -(sa.T @ wrench)
        if f_prev is not None and f_prev.shape == (n, 3):
            g -= c.beta * f_prev.ravel()
        x, _, flag, _ = self._daqp.solve(h, g, self._cone_matrix(normals), hi, lo, sense)
        if flag < 1:
            self.failures += 1
            share = max(wrench[2], n * c.f_min) / n  # fallback: the weight shared along the normals
            fallback: np.ndarray = normals * float(np.clip(share, c.f_min, c.f_max))
            return fallback
        forces: np.ndarray = np.asarray(x, dtype=np.float64).reshape(n, 3)
        return forces

    def _wrench_matrix(self, r: np.ndarray) -> np.ndarray:
        """:func:`wrench_matrix` of ``r`` (n, 3), written into this solver's A for n feet (reused)."""
        n = len(r)
        if n not in self._a:
            return wrench_matrix(r)
        a = self._a[n]
        rows, cols = self._skew_index[n]
        a[rows, cols] = (r[:, _SKEW_COMPONENTS] * _SKEW_SIGNS).ravel()
        return a

    def _cone_matrix(self, normals: np.ndarray) -> np.ndarray:
        """C (5n, 3n) of :func:`cone_constraints` for unit ``normals`` (n, 3), cached per set of normals."""
        normals = np.ascontiguousarray(normals, dtype=np.float64)
        key = normals.tobytes()
        cm = self._cones.get(key)
        if cm is None:
            cm = cone_constraints(normals, self.cfg.mu, self.cfg.f_min, self.cfg.f_max)[0]
            if len(self._cones) < 4096:
                self._cones[key] = cm
        return cm
