"""Record ``controller_doorway.npz``: the doorway reference path and the rollout of the default
multi-model controller on it (see ``test_controller.py::test_rollout_reproduces_the_recorded_doorway_commands``).

The path is the guarded plan of ``mmnav.sim.harness`` for the doorway scene, seed 0 (heading-aware
A*, artaban): points, planned headings, graph clearance, footprint-guard intervals and the scene's
goal heading.  The rollout runs on it without terrain (z from the path), so the recording depends
on the controller and the rollout only.  Rerun this script only when the control law changes on
purpose, and say so in the commit message:

    python tests/python/data/record_controller_doorway.py
"""

from __future__ import annotations

import os

import numpy as np

import mmnav
from mmnav import switching
from mmnav.sim import harness

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> None:
    prep = harness.prepare("doorway", "artaban", seed=0)
    scene, profile, graph = prep.scene, prep.profile, prep.graph
    plan = mmnav.plan(graph, np.asarray(scene.start, dtype=np.float64), np.asarray(scene.goal, dtype=np.float64),
                      start_heading=scene.start_heading, goal_heading=scene.goal_heading)
    cfg = mmnav.ControllerConfig()
    ref = switching.guarded_path(plan, profile, graph, cfg, dt=0.02, terrain=graph)
    tr = mmnav.rollout(ref, profile, config=cfg, dt=0.02, goal_heading=scene.goal_heading)
    np.savez_compressed(
        os.path.join(HERE, "controller_doorway.npz"),
        points=ref.points, headings=ref.headings, clearance=ref.clearance, guard=np.array(ref.guard).reshape(-1, 2),
        exact_turns=np.array(ref.exact_turns or ()).reshape(-1, 2),
        goal_heading=np.array([scene.goal_heading]),
        t=tr.t, position=tr.position, yaw=tr.yaw, body_velocity=tr.body_velocity, yaw_rate=tr.yaw_rate,
        model=tr.model, progress=tr.progress, lookahead=tr.lookahead, error=tr.error, status=np.array([tr.status]))
    print(f"{len(tr.t)} steps, status {tr.status}, models {sorted(set(tr.model.tolist()))}, guard {ref.guard}, "
          f"exact turns {ref.exact_turns}")


if __name__ == "__main__":
    main()
