"""Raibert-style foot placement with velocity feedback, and the swing-foot
trajectory with clearance.  World frame ENU, metres, seconds; arrays hold
the four legs FL, FR, RL, RR."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

GRAVITY = 9.81  # [m/s^2]


def rot_z3(yaw: float) -> np.ndarray:
    """(3, 3) rotation about z by ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def raibert_foothold(base_xy: np.ndarray, yaw: float, v: np.ndarray, v_des: np.ndarray | Sequence[float],
                     yaw_rate_des: float, hip_offsets: np.ndarray, time_to_touchdown: np.ndarray, stance_time: float,
                     height: float, gain: float, max_reach: float) -> np.ndarray:
    """Touchdown points (n, 2) [m] of the feet.

    The hip is carried to where it will be at touchdown by the desired motion
    (``v_des`` (2,) [m/s, world], ``yaw_rate_des`` [rad/s]) over
    ``time_to_touchdown`` (n,) [s]; the foot lands ahead of it by half a
    stance of the measured velocity ``v`` (2,) (the neutral point), plus the
    velocity feedback ``gain * (v - v_des)`` [s] and the centrifugal term
    ``height / (2 g) * v x omega_des``.  The offset from the hip is clipped to
    ``max_reach`` [m].  ``hip_offsets`` (n, 2) [m] body frame.
    """
    bx, by = float(base_xy[0]), float(base_xy[1])
    vx, vy = float(v[0]), float(v[1])
    dx, dy = float(v_des[0]), float(v_des[1])
    k = 0.5 * height / GRAVITY
    ox = 0.5 * stance_time * vx + gain * (vx - dx) + k * (vy * yaw_rate_des)
    oy = 0.5 * stance_time * vy + gain * (vy - dy) + k * -(vx * yaw_rate_des)
    norm = float(np.hypot(ox, oy))
    if norm > max_reach:
        ox, oy = ox * (max_reach / norm), oy * (max_reach / norm)
    rows = []
    for (hx, hy), t in zip(np.asarray(hip_offsets, dtype=np.float64).tolist(),
                           np.asarray(time_to_touchdown, dtype=np.float64).tolist()):
        yaw_td = yaw + yaw_rate_des * t
        c, s = math.cos(yaw_td), math.sin(yaw_td)
        rows.append((bx + dx * t + (c * hx - s * hy) + ox, by + dy * t + (s * hx + c * hy) + oy))
    return np.array(rows, dtype=np.float64).reshape(-1, 2)


def swing_reference(p0: np.ndarray, p1: np.ndarray, s: np.ndarray, swing_time: float, clearance: float,
                    apex_phase: float = 0.4, xy_window: tuple[float, float] = (0.2, 0.9),
                    top: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (n, 3) of swinging feet at swing phase ``s`` (n,)
    in [0, 1], from lift-off ``p0`` (n, 3) to touchdown ``p1`` (n, 3) [m].

    z rises by a smoothstep to the apex max(p0_z, p1_z, top) + ``clearance`` [m] at
    ``apex_phase`` and falls by one to p1_z, so the foot clears a step on
    either side, and anything up to ``top`` (n,) [m] (the highest foot-centre
    height on the way; default none) by ``clearance``; x, y follow a smoothstep from p0 to p1 within
    ``xy_window`` of the swing, so a foot lifts before it moves (it does not
    push into a riser or an edge it stands against) and is down before it stops.
    """
    w0, w1 = xy_window
    pos, vel = [], []
    tops = [-math.inf] * len(np.atleast_1d(s)) if top is None else [float(t) for t in top]
    for a, b, si, t in zip(np.asarray(p0, dtype=np.float64).tolist(), np.asarray(p1, dtype=np.float64).tolist(),
                           np.asarray(s, dtype=np.float64).tolist(), tops):
        si = min(max(si, 0.0), 1.0)
        sxy = min(max((si - w0) / (w1 - w0), 0.0), 1.0)
        bxy = sxy * sxy * (3.0 - 2.0 * sxy)
        rate = 6.0 * sxy * (1.0 - sxy) / ((w1 - w0) * swing_time) if w0 < si < w1 else 0.0
        apex = max(a[2], b[2], t) + clearance
        if si < apex_phase:
            u, span, z_from, z_to = si / apex_phase, apex_phase, a[2], apex
        else:
            u, span, z_from, z_to = (si - apex_phase) / (1.0 - apex_phase), 1.0 - apex_phase, apex, b[2]
        bu, dbu = u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)
        pos.append((a[0] + (b[0] - a[0]) * bxy, a[1] + (b[1] - a[1]) * bxy, z_from + (z_to - z_from) * bu))
        vel.append(((b[0] - a[0]) * rate, (b[1] - a[1]) * rate, (z_to - z_from) * dbu / (span * swing_time)))
    return np.array(pos, dtype=np.float64).reshape(-1, 3), np.array(vel, dtype=np.float64).reshape(-1, 3)
