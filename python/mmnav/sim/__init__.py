"""MuJoCo simulation harness: scenes, simulated LiDAR, robot models, closed loop.

Needs the optional ``mujoco`` package (``pip install mmnav[sim]``).
"""

from __future__ import annotations
