"""Legged robots for the MuJoCo harness: the Unitree Go2 with a model-based trot.

Modules, one per stage of the locomotion controller: :mod:`.gait` (trot
scheduling), :mod:`.footstep` (Raibert footholds, swing curves),
:mod:`.stance_qp` (stance forces under friction cones), :mod:`.model` (the
vendored MJCF) and :mod:`.go2` (the :class:`Go2` SimRobot).  See docs/legged.md.
"""

from __future__ import annotations

from .gait import GaitConfig, TrotGait
from .go2 import GaitTrace, Go2, Go2Config
from .stance_qp import StanceQP, StanceQPConfig

__all__ = ["GaitConfig", "GaitTrace", "Go2", "Go2Config", "StanceQP", "StanceQPConfig", "TrotGait"]
