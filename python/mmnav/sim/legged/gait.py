"""Trot gait scheduling with stand <-> walk transitions.

A trot moves the diagonal pairs (FL, RR) and (FR, RL) half a cycle apart.
The scheduler keeps a phase in [0, 1) that advances at 1 / period while it
walks.  Leg i is in swing while its phase (phase + offset_i) mod 1 is below
the swing fraction.  Standing is all four feet in stance with the phase held.
Walking starts from a stand at phase 0 (the (FL, RR) pair lifts first); a
stop request is honoured at the next instant when no leg is in swing (the
end of a half cycle), so the robot stops in place on four feet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TROT_OFFSETS = np.array([0.0, 0.5, 0.5, 0.0])  # FL, FR, RL, RR
_OFFSETS = TROT_OFFSETS.tolist()


@dataclass
class GaitConfig:
    period: float = 0.4  # [s] one trot cycle
    swing_fraction: float = 0.5  # of the cycle each foot spends in the air
    early_touchdown: float = 0.6  # a swinging foot that touches ground beyond this swing phase enters stance

    def validate(self) -> None:
        if not self.period > 0:
            raise ValueError(f"gait.period must be > 0 [s], got {self.period}")
        if not 0 < self.swing_fraction <= 0.5:
            raise ValueError(f"gait.swing_fraction must be in (0, 0.5], got {self.swing_fraction}")
        if not 0 < self.early_touchdown < 1:
            raise ValueError(f"gait.early_touchdown must be in (0, 1), got {self.early_touchdown}")


class TrotGait:
    """Phase bookkeeping of the trot.  ``swing_phase`` (4,) in [0, 1] for legs
    in swing (nan otherwise); ``stance`` (4,) bool, which legs carry load."""

    def __init__(self, config: GaitConfig | None = None) -> None:
        self.cfg = config or GaitConfig()
        self.cfg.validate()
        self.phase = 0.0
        self.walking = False
        self.touched = np.zeros(4, dtype=bool)  # early touchdown latched for the current swing
        self.swing_phase = np.full(4, np.nan)
        self.stance = np.ones(4, dtype=bool)

    @property
    def swing_time(self) -> float:
        """[s] duration of one foot's swing."""
        return self.cfg.period * self.cfg.swing_fraction

    @property
    def stance_time(self) -> float:
        """[s] duration of one foot's stance."""
        return self.cfg.period * (1.0 - self.cfg.swing_fraction)

    def update(self, dt: float, want_walk: bool, foot_contact: np.ndarray) -> None:
        """Advance by ``dt`` [s].  ``want_walk``: the command asks to move;
        ``foot_contact`` (4,) bool, feet touching the ground now."""
        if not self.walking:
            if not want_walk:
                self._set_stand()
                return
            self.walking, self.phase = True, 0.0
        else:
            prev = self.phase
            advanced = prev + dt / self.cfg.period
            self.phase = advanced % 1.0
            ends = (self.cfg.swing_fraction, 0.5 + self.cfg.swing_fraction, 1.0 + self.cfg.swing_fraction)
            crossed = any(prev < e <= advanced for e in ends)  # a swing just ended: no foot is in the air
            if not want_walk and crossed:
                self.walking = False
                self._set_stand()
                return
        sf, early = self.cfg.swing_fraction, self.cfg.early_touchdown
        touched, swing_phase, stance = [], [], []
        for offset, was_touched, contact in zip(_OFFSETS, self.touched.tolist(), np.asarray(foot_contact).tolist()):
            leg_phase = (self.phase + offset) % 1.0
            in_swing = leg_phase < sf
            s = leg_phase / sf
            now = in_swing and (was_touched or (bool(contact) and s > early))  # early touchdown, latched
            touched.append(now)
            swing_phase.append(s if in_swing and not now else math.nan)
            stance.append(not in_swing or now)
        # new arrays every update: a caller may keep the previous ones
        self.touched = np.array(touched)
        self.swing_phase = np.array(swing_phase)
        self.stance = np.array(stance)

    def _set_stand(self) -> None:
        self.touched = np.zeros(4, dtype=bool)
        self.swing_phase = np.full(4, np.nan)
        self.stance = np.ones(4, dtype=bool)
