"""The C++ per-step kernels of the controller and the rollout (``mmnav._core.PathProjector``,
``mmnav._core.TerrainGround``) against the Python reference implementations they replaced,
kept here only: the forward projection of ``MultiModelPurePursuit`` and the ground query of
``TerrainSurface`` (docs/controller.md, "Speed").  Every result must agree to 1e-12."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mmnav
from mmnav import _core
from mmnav.controller import ReferencePath
from mmnav.trajectory import TerrainSurface

ARTABAN = mmnav.RobotProfile.builtin("artaban")


# --------------------------------------------------------------------------- Python references
def project_forward_reference(path: ReferencePath, segment: int, progress: float, window: float,
                              x: float, y: float, z: float) -> tuple[int, float]:
    """The monotone forward projection as the controller computed it in Python."""
    n = path.segment_count
    if n == 0:
        return segment, progress
    S, px, py, pz = path.merged_arc_length, path.merged_x, path.merged_y, path.merged_z
    ux, uy, uz, L = path.direction_x, path.direction_y, path.direction_z, path.segment_length
    s_lim = progress + window
    best, bj, bs = math.inf, segment, progress
    j = segment
    while j < n and S[j] <= s_lim:
        dx, dy, dz = x - px[j], y - py[j], z - pz[j]
        tau = dx * ux[j] + dy * uy[j] + dz * uz[j]
        tau = max(tau, max(progress - S[j], 0.0))
        tau = min(tau, min(s_lim - S[j], L[j]))
        rx, ry, rz = dx - tau * ux[j], dy - tau * uy[j], dz - tau * uz[j]
        dd = rx * rx + ry * ry + rz * rz
        if dd < best:
            best, bj, bs = dd, j, S[j] + tau
        j += 1
    return bj, bs if bs > progress else progress


class GroundReference:
    """TerrainSurface's query as it was computed in Python: nearest vertex (3x3 cells, rings up
    to 4, then all), its tangent plane's height, and the blend of the level's planes."""

    def __init__(self, positions: np.ndarray, normals: np.ndarray, cell: float, level_gap: float = 0.25,
                 blend_cells: int = 2) -> None:
        n = normals / np.linalg.norm(normals, axis=1)[:, None]
        self.n = np.where(n[:, 2:3] < 0, -n, n)
        self.p = positions
        self.cell, self.gap, self.ring = cell, level_gap, blend_cells
        self.x0, self.y0 = float(positions[:, 0].min()), float(positions[:, 1].min())
        self.buckets: dict[tuple[int, int], list[int]] = {}
        for k, (px, py) in enumerate(positions[:, :2].tolist()):
            key = (math.floor((px - self.x0) / cell), math.floor((py - self.y0) / cell))
            self.buckets.setdefault(key, []).append(k)

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor((x - self.x0) / self.cell), math.floor((y - self.y0) / self.cell)

    def _scan(self, cells, x, y, z, best, bk):
        p = self.p
        for c in cells:
            for k in self.buckets.get(c, ()):
                dx, dy, dz = p[k, 0] - x, p[k, 1] - y, p[k, 2] - z
                dd = dx * dx + dy * dy + dz * dz
                if dd < best:
                    best, bk = dd, k
        return best, bk

    def nearest(self, x: float, y: float, z: float) -> int:
        ci, cj = self._cell(x, y)
        c = self.cell
        best, bk = self._scan([(i, j) for i in (ci - 1, ci, ci + 1) for j in (cj - 1, cj, cj + 1)], x, y, z,
                              math.inf, -1)
        if bk >= 0 and best <= c * c:
            return bk
        for ring in range(2, 5):
            cells = [(i, j) for i in range(ci - ring, ci + ring + 1) for j in range(cj - ring, cj + ring + 1)
                     if i in (ci - ring, ci + ring) or j in (cj - ring, cj + ring)]
            best, bk = self._scan(cells, x, y, z, best, bk)
            if bk >= 0 and best <= (ring * c) * (ring * c):
                return bk
        return int(np.argmin(((self.p - np.array([x, y, z])) ** 2).sum(axis=1)))

    def ground(self, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        k = self.nearest(x, y, z)
        p, n = self.p, self.n
        z_level = p[k, 2] - (n[k, 0] * (x - p[k, 0]) + n[k, 1] * (y - p[k, 1])) / max(n[k, 2], 1e-3)
        ci, cj = self._cell(x, y)
        m = self.ring
        radius = m * self.cell
        r2 = radius * radius
        sw = sz = sx = sy = snz = 0.0
        for i in range(ci - m, ci + m + 1):
            for j in range(cj - m, cj + m + 1):
                for v in self.buckets.get((i, j), ()):
                    dx, dy = x - p[v, 0], y - p[v, 1]
                    dd = dx * dx + dy * dy
                    if dd >= r2:
                        continue
                    h = p[v, 2] - (n[v, 0] * dx + n[v, 1] * dy) * (1.0 / max(n[v, 2], 1e-3))
                    if abs(h - z_level) > self.gap:
                        continue
                    w = 1.0 - dd / r2
                    w *= w
                    sw, sz, sx, sy, snz = sw + w, sz + w * h, sx + w * n[v, 0], sy + w * n[v, 1], snz + w * n[v, 2]
        if sw <= 0.0:
            return z_level, n[k, 0], n[k, 1], n[k, 2]
        norm = math.sqrt(sx * sx + sy * sy + snz * snz)
        return sz / sw, sx / norm, sy / norm, snz / norm


# --------------------------------------------------------------------------- projection
def _random_path(rng: np.random.Generator, k: int) -> ReferencePath:
    steps = rng.normal(0.0, 0.3, (k - 1, 3)) * [1.0, 1.0, 0.2]
    steps[rng.random(k - 1) < 0.1] = 0.0  # duplicate points, merged away
    return ReferencePath(np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 40))
def test_projection_kernel_matches_the_python_reference(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    path = _random_path(rng, k)
    n = path.segment_count
    for _ in range(40):
        segment = int(rng.integers(0, max(n, 1)))
        progress = path.merged_arc_length[segment] + (float(rng.random()) * path.segment_length[segment] if n else 0.0)
        window = float(rng.uniform(0.05, 2.0))
        x, y, z = (rng.normal(0.0, 1.0, 3) + (path.points[min(segment, len(path.points) - 1)])).tolist()
        want = project_forward_reference(path, segment, progress, window, x, y, z)
        got = path._projector.project_forward(segment, progress, window, x, y, z)
        assert got[0] == want[0]
        assert got[1] == pytest.approx(want[1], abs=1e-12)
        assert got[1] >= progress  # monotone


def test_controller_progress_matches_the_python_projection_along_a_rollout() -> None:
    """Every step of a rollout on a curved path: the controller's (segment, progress) is the
    reference projection from the previous step's."""
    t = np.linspace(0.0, 3 * math.pi, 120)
    path = np.column_stack([2.0 * t, np.sin(t), 0.05 * t])
    tr = mmnav.rollout(path, ARTABAN)
    ref = ReferencePath(path)
    ctrl = mmnav.MultiModelPurePursuit(ARTABAN)
    ctrl.set_path(ref)
    seg, prog = None, None
    for k in range(len(tr.t)):
        p = tr.position[k]
        if seg is not None:
            want = project_forward_reference(ref, seg, prog, ctrl.search_window, *p.tolist())
        ctrl.command_fields(*p.tolist(), tr.roll[k], tr.pitch[k], tr.yaw[k], tr.t[k])
        if seg is not None and not tr.goal_phase[k]:
            assert ctrl.segment == want[0] or ctrl.progress > want[1]  # the fold rule may raise the progress
            assert ctrl.progress >= want[1] - 1e-12
        seg, prog = ctrl.segment, ctrl.progress
    assert tr.status == "goal_reached"


def test_projection_kernel_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="entries"):
        _core.PathProjector([0.0], [0.0], [0.0], [0.0], [1.0], [0.0], [0.0], [])
    p = ReferencePath(np.array([[0.0, 0, 0], [1.0, 0, 0]]))
    with pytest.raises(ValueError, match="segment"):
        p._projector.project_forward(3, 0.0, 0.5, 0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- terrain
def _terrain(rng: np.random.Generator, res: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    gx, gy = np.meshgrid(np.arange(-1, 4, res), np.arange(-2, 2, res), indexing="ij")
    x, y = gx.ravel(), gy.ravel()
    keep = rng.random(len(x)) > 0.15  # holes, so that the ring search and the fallback run
    x, y = x[keep], y[keep]
    z = 0.3 * np.sin(x) + 0.2 * np.cos(0.7 * y) + rng.normal(0, 0.01, len(x))
    n = np.column_stack([-0.3 * np.cos(x), 0.14 * np.sin(0.7 * y), np.ones(len(x))])
    deck = np.column_stack([x[::3], y[::3], z[::3] + 1.2])  # a second level over part of it
    pos = np.vstack([np.column_stack([x, y, z]), deck])
    nrm = np.vstack([n, np.tile([0.05, -0.02, -1.0], (len(deck), 1))])  # downward normals get flipped
    return pos, nrm


@pytest.mark.parametrize("blend_cells", [1, 2, 4])
def test_terrain_kernel_matches_the_python_reference(blend_cells: int) -> None:
    rng = np.random.default_rng(blend_cells)
    pos, nrm = _terrain(rng)
    surf = TerrainSurface(pos, nrm, cell_size=0.1, blend_cells=blend_cells)
    ref = GroundReference(pos, nrm, 0.1, blend_cells=blend_cells)
    q = np.column_stack([rng.uniform(-2.0, 5.0, 1500), rng.uniform(-3.0, 3.0, 1500), rng.uniform(-0.5, 1.8, 1500)])
    for x, y, z in q.tolist():
        assert surf.nearest(x, y, z) == ref.nearest(x, y, z)
        np.testing.assert_allclose(surf.ground(x, y, z), ref.ground(x, y, z), rtol=0.0, atol=1e-12)


def test_terrain_kernel_on_a_graph_along_a_rollout() -> None:
    """The doorway graph and a terrain-following rollout's poses: the same ground everywhere."""
    sc = mmnav.scenes.doorway()
    graph = mmnav.build_graph(mmnav.build_map(sc.points, ARTABAN), ARTABAN)
    plan = mmnav.plan(graph, sc.start, sc.goal)
    surf = TerrainSurface.from_any(graph)
    ref = GroundReference(np.asarray(graph.positions), np.asarray(graph.normals), surf.cell)
    tr = mmnav.rollout(plan, ARTABAN, terrain=surf)
    assert tr.status == "goal_reached"
    for x, y, z in tr.position[::3].tolist():
        np.testing.assert_allclose(surf.ground(x, y, z + 0.01), ref.ground(x, y, z + 0.01), rtol=0.0, atol=1e-12)


def test_terrain_kernel_rejects_bad_input() -> None:
    pos = np.zeros((2, 3))
    nrm = np.tile([0.0, 0.0, 1.0], (2, 1))
    for kwargs, match in ((dict(cell=0.0), "cell"), (dict(level_gap=-1.0), "level_gap"),
                          (dict(blend_cells=5), "blend_cells")):
        args = dict(cell=0.1, level_gap=0.25, blend_cells=2) | kwargs
        with pytest.raises(ValueError, match=match):
            _core.TerrainGround(pos, nrm, args["cell"], args["level_gap"], args["blend_cells"])
    with pytest.raises(ValueError, match="rows"):
        _core.TerrainGround(pos, nrm[:1], 0.1, 0.25, 2)
