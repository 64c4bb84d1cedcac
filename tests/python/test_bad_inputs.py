"""The bad-input catalogue (docs/errors.md): every public entry point, fed
malformed input, answers with a documented exception (ValueError,
FileNotFoundError) whose message names the input, or with a status; never a
crash, a hang, another exception type or a silently wrong result.

Cases already covered by the owners' tests (test_io.py, test_map_core.py,
test_robot.py, test_controller.py, test_trajectory.py, ...) are listed in
docs/errors.md with those tests; this file adds the missing ones and the
regression tests of the crashes the fuzzers found (``test_regression_*``).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mmnav

FUZZ_CORPUS = Path(__file__).resolve().parents[2] / "fuzz" / "corpus"


# ---------------------------------------------------------------- fuzzer regressions


def test_regression_npy_garbled_header_is_value_error(tmp_path: Path) -> None:
    # Found by fuzz/fuzz_load_cloud.py (atheris): a .npy header dict cut
    # mid-tuple made numpy's header parser raise tokenize.TokenError, which
    # escaped load_cloud as an undocumented exception type.
    header = b"{'descr': '<f7', 'for3, 3), }"
    header = header + b" " * (117 - len(header)) + b"\n"
    data = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + b"\x00" * 72
    path = tmp_path / "garbled.npy"
    path.write_bytes(data)
    with pytest.raises(ValueError, match=r"garbled\.npy.*not a readable \.npy file"):
        mmnav.load_cloud(path)


@pytest.mark.parametrize("blank", [b" ", b"\t", b"\r", b" \r"])
@pytest.mark.parametrize("seed", ["binary_float64.pcd", "binary_compressed_float32.pcd", "ascii_float64.pcd"])
def test_regression_whitespace_only_pcd_header_line_is_value_error_not_a_crash(
        tmp_path: Path, seed: str, blank: bytes) -> None:
    # Found by fuzz_pcd (libFuzzer): a header line of only whitespace (e.g. the
    # "\r" of a CRLF blank line) ends PCL's header parser early; PCL then read
    # the body with no POINTS and crashed the interpreter (SIGSEGV).  Run in a
    # child process so that a regression fails this test instead of killing pytest.
    good = (FUZZ_CORPUS / "pcd" / seed).read_bytes()
    path = tmp_path / "blank.pcd"
    path.write_bytes(good.replace(b"VERSION 0.7\n", b"VERSION 0.7\n" + blank + b"\n", 1))
    code = ("import sys, mmnav\n"
            "try:\n    mmnav.load_cloud(sys.argv[1])\n"
            "except ValueError as e:\n    print(e)\n    sys.exit(0)\n"
            "sys.exit(3)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr[-500:]}"
    assert "blank.pcd': PCD header line 3: holds only whitespace" in proc.stdout
    # An empty line (no whitespace) stays accepted, as PCL accepts it.
    path.write_bytes(good.replace(b"VERSION 0.7\n", b"VERSION 0.7\n\n", 1))
    assert mmnav.load_cloud(path).shape == (3, 3)

# ---------------------------------------------------------------- probe regressions (found by hand-written probes)


def test_regression_nul_in_cloud_path_is_value_error(tmp_path: Path) -> None:
    # The C++ writer took the name up to the NUL: save_cloud("a\0.pcd") silently
    # wrote a file called "a" and returned as if it had written "a\0.pcd".
    pts = np.zeros((3, 3))
    with pytest.raises(ValueError, match="NUL byte"):
        mmnav.save_cloud(str(tmp_path / "a\0.pcd"), pts)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="NUL byte"):
        mmnav.load_cloud(str(tmp_path / "a\0.pcd"))


def test_regression_robot_yaml_directory_binary_and_bad_base(tmp_path: Path) -> None:
    # These escaped from_yaml as IsADirectoryError, a path-less UnicodeDecodeError
    # and a pybind11 TypeError.
    with pytest.raises(ValueError, match="must be a regular file"):
        mmnav.RobotProfile.from_yaml(tmp_path)
    (tmp_path / "b.yaml").write_bytes(b"\xff\xfe\x00width: 1\n")
    with pytest.raises(ValueError, match=r"b\.yaml'?: not UTF-8 text"):
        mmnav.RobotProfile.from_yaml(tmp_path / "b.yaml")
    (tmp_path / "base.yaml").write_text("base: 3\n")
    with pytest.raises(ValueError, match=r"base must be a built-in profile name .*got 3"):
        mmnav.RobotProfile.from_yaml(tmp_path / "base.yaml")


def test_regression_rollout_with_a_tiny_dt_is_refused_not_run_out_of_memory() -> None:
    # dt = 1e-300 s made rollout loop ~1e301 times, logging every step, until memory ran out.
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    robot = mmnav.RobotProfile.builtin("artaban")
    with pytest.raises(ValueError, match=r"max_time / dt must be <= 2000000 steps"):
        mmnav.rollout(path, robot, dt=1e-300)
    with pytest.raises(ValueError, match=r"max_time / dt must be <= 2000000 steps"):
        mmnav.rollout(path, robot, max_time=1e300)
    assert mmnav.rollout(path, robot, dt=0.02).reached  # the ordinary case still runs


def test_regression_controller_config_of_the_wrong_type_is_value_error() -> None:
    # A dict as config raised AttributeError ('dict' object has no attribute 'validate').
    with pytest.raises(ValueError, match="config must be an mmnav.ControllerConfig, got dict"):
        mmnav.MultiModelPurePursuit(mmnav.RobotProfile.builtin("artaban"), {"lookahead_distance": 0.5})


def test_regression_graph_file_nul_path_and_directory(tmp_path: Path) -> None:
    # save("g\0.graph") silently wrote a file named "g"; load(<a directory>)
    # said "graph file not found" for a path that exists.
    planning = pytest.importorskip("mmnav.planning")
    m = mmnav.build_map(np.column_stack([np.tile(np.arange(0, 1, 0.05), 20), np.repeat(np.arange(0, 1, 0.05), 20),
                                         np.zeros(400)]), mmnav.RobotProfile.builtin("artaban"))
    g = planning.build_graph(m, mmnav.RobotProfile.builtin("artaban"))
    with pytest.raises(ValueError, match="NUL byte"):
        g.save(str(tmp_path / "g\0.graph"))
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="NUL byte"):
        planning.TraversabilityGraph.load(str(tmp_path / "g\0.graph"))
    with pytest.raises(ValueError, match=r"is a directory, not a file"):
        planning.TraversabilityGraph.load(tmp_path)

# ---------------------------------------------------------------- the catalogue's own cases
# Each row: an id (named in docs/errors.md), a call, and what it must give:
# an exception type with a message pattern, or a plan status.

ARTABAN = mmnav.RobotProfile.builtin("artaban")
X3 = mmnav.RobotProfile.builtin("x3")


def _flat(size: float = 2.0) -> np.ndarray:
    xs = np.arange(0.0, size, 0.05)
    gx, gy = np.meshgrid(xs, xs)
    return np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])


@pytest.fixture(scope="module")
def flat_graph():
    planning = pytest.importorskip("mmnav.planning")
    m = mmnav.build_map(_flat(), ARTABAN)
    return m, planning.build_graph(m, ARTABAN)


def _npy_header(shape: str) -> bytes:
    d = ("{'descr': '<f8', 'fortran_order': False, 'shape': " + shape + ", }").encode()
    d = d + b" " * (127 - 10 - len(d)) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(d).to_bytes(2, "little") + d


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


CLOUD_CASES = [
    ("load_fifo", lambda t: (os.mkfifo(t / "f.pcd"), mmnav.load_cloud(t / "f.pcd")),
     ValueError, r"f\.pcd': is not a regular file"),
    ("load_symlink_to_device", lambda t: (os.symlink("/dev/null", t / "n.pcd"), mmnav.load_cloud(t / "n.pcd")),
     ValueError, r"n\.pcd': is not a regular file"),
    ("load_dangling_symlink", lambda t: (os.symlink(t / "nowhere", t / "d.ply"), mmnav.load_cloud(t / "d.ply")),
     FileNotFoundError, r"cloud file not found: '.*d\.ply'"),
    ("load_latin1_text", lambda t: mmnav.load_cloud(_write(t / "l.xyz", b"1 2 3\n\xff\xfe 1 1\n")),
     ValueError, r"l\.xyz': is not UTF-8 text"),
    ("load_npz_named_npy", lambda t: (np.savez(t / "z.npz", a=np.zeros((3, 3))), os.replace(t / "z.npz", t / "z.npy"),
                                      mmnav.load_cloud(t / "z.npy")),
     ValueError, r"z\.npy': holds several arrays"),
    ("load_npy_header_claims_1e11_rows", lambda t: mmnav.load_cloud(_write(t / "h.npy", _npy_header("(100000000000, 3)") + b"\0" * 64)),
     ValueError, r"h\.npy': not a readable"),
    ("load_path_not_a_string", lambda t: mmnav.load_cloud(3), TypeError, r"expected str, bytes or os\.PathLike"),
    ("save_unwritable_place", lambda t: mmnav.save_cloud("/proc/mmnav_x.pcd", np.zeros((2, 3))),
     ValueError, r"mmnav_x\.pcd': PCL's PCD writer failed"),
    ("save_object_array", lambda t: mmnav.save_cloud(t / "o.pcd", np.array([[1, 2, "a"]], dtype=object)),
     ValueError, r"points must be a numeric array of shape \(N, 3\), got object"),
]


@pytest.mark.parametrize(("case", "call", "exc", "match"), CLOUD_CASES, ids=[c[0] for c in CLOUD_CASES])
def test_cloud_file_catalogue(tmp_path: Path, case: str, call, exc: type, match: str) -> None:
    with pytest.raises(exc, match=match):
        call(tmp_path)


MAP_CASES = [
    ("map_unknown_robot_name", lambda: mmnav.build_map(_flat(), "spot"), r"unknown built-in robot profile 'spot'"),
    ("map_robot_wrong_type", lambda: mmnav.build_map(_flat(), 3), r"robot must be an mmnav.RobotProfile, a built-in name"),
    ("map_all_points_at_1e300", lambda: mmnav.build_map(_flat() * 1e300, ARTABAN),
     r"only 1 point\(s\) lie within float range \(3.4e38 m\) of the cloud's median"),
    ("map_all_points_at_1e-300", lambda: mmnav.build_map(_flat() * 1e-300, ARTABAN), r"only 1 voxel\(s\) remain"),
    ("map_config_nan", lambda: mmnav.build_map(_flat(), ARTABAN, mmnav.TraversabilityConfig(voxel_size=math.nan)),
     r"config\.voxel_size must be >= 0 \[m\], got nan"),
    ("map_config_int_overflow", lambda: mmnav.build_map(
        _flat(), ARTABAN, mmnav.TraversabilityConfig(ransac_max_iterations=2**40)), r"ransac_max_iterations"),
    ("map_config_grid_finer_than_voxel", lambda: mmnav.build_map(
        _flat(), ARTABAN, mmnav.TraversabilityConfig(grid_resolution=1e-9)), r"config\.voxel_size must be <= config\.grid_resolution"),
    ("robot_width_nan", lambda: mmnav.RobotProfile(width=math.nan), r"robot\.width must be > 0 \[m\], got nan"),
    ("robot_builtin_unknown", lambda: mmnav.RobotProfile.builtin("spot"), r"unknown built-in robot profile 'spot'"),
]


@pytest.mark.parametrize(("case", "call", "match"), MAP_CASES, ids=[c[0] for c in MAP_CASES])
def test_map_and_robot_catalogue(case: str, call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


def test_map_of_far_away_cloud_is_built_in_its_own_frame() -> None:
    """A 1e15 m offset (beyond UTM) still maps; the result stays in the input frame."""
    m = mmnav.build_map(_flat() + 1e15, ARTABAN)
    assert np.isfinite(m.points).all() and m.points[:, 0].min() >= 1e15 - 1.0


def _graph_cases():
    planning = pytest.importorskip("mmnav.planning")
    G = planning.GraphConfig
    return planning, [
        ("graph_of_a_string", lambda m: planning.build_graph("map", ARTABAN), r"tmap must be a TraversabilityMap, got str"),
        ("graph_config_nan", lambda m: planning.build_graph(m, ARTABAN, G(collision_decay=math.nan)),
         r"graph\.collision_decay must be > 0 \[m\], got nan"),
        ("graph_aerial_lattice_too_fine", lambda m: planning.build_graph(m, X3, G(aerial_resolution=1e-6)),
         r"aerial lattice would have .* voxels"),
        ("graph_aerial_band_inverted", lambda m: planning.build_graph(m, X3, G(aerial_min_altitude=3, aerial_max_altitude=1)),
         r"graph\.aerial_max_altitude must be > graph\.aerial_min_altitude"),
        ("graph_clearance_radius_huge", lambda m: planning.build_graph(m, ARTABAN, G(clearance_search_radius=1e12)),
         r"graph\.clearance_search_radius must be in \[0, 100\]"),
    ]


def test_graph_catalogue(flat_graph) -> None:
    m, _ = flat_graph
    _, cases = _graph_cases()
    for case, call, match in cases:
        with pytest.raises(ValueError, match=match):
            call(m)


def test_graph_file_catalogue(tmp_path: Path, flat_graph) -> None:
    planning = pytest.importorskip("mmnav.planning")
    _, g = flat_graph
    ok = tmp_path / "ok.graph"
    g.save(ok)
    data = ok.read_bytes()
    load = planning.TraversabilityGraph.load
    with pytest.raises(ValueError, match=r"is not an mmnav graph \(bad magic\)"):
        load(_write(tmp_path / "empty.graph", b""))
    with pytest.raises(ValueError, match=r"corrupt: checksum mismatch"):
        load(_write(tmp_path / "half.graph", data[: len(data) // 2]))
    with pytest.raises(ValueError, match=r"corrupt: checksum mismatch"):
        load(_write(tmp_path / "tail.graph", data + b"xx"))
    with pytest.raises(ValueError, match=r"cannot open graph file '.*' for writing"):
        g.save(tmp_path / "no_dir" / "g.graph")
    with pytest.raises(ValueError, match=r"cannot open graph file '.*' for writing"):
        g.save(tmp_path)
    assert load(ok).num_vertices == g.num_vertices


def test_plan_catalogue(flat_graph) -> None:
    planning = pytest.importorskip("mmnav.planning")
    _, g = flat_graph
    P = planning.PlannerConfig
    a, b = [0.05, 0.05, 0.0], [1.9, 1.9, 0.0]
    for call, match in [
        (lambda: planning.plan("g", a, b), r"graph must be a TraversabilityGraph, got str"),
        (lambda: planning.plan(g, "abc", b), r"start must be 3 numbers"),
        (lambda: planning.plan(g, a, b, start_heading="n"), r"start_heading must be a number \[rad\] or None"),
        (lambda: planning.plan(g, a, b, config=P(time_limit=math.nan)), r"planner\.time_limit must be > 0 \[s\], got nan"),
        (lambda: planning.plan(g, a, b, config=P(time_limit=math.inf)), r"planner\.time_limit must be > 0 \[s\], got inf"),
        (lambda: planning.plan(g, a, b, config=P(snap_tolerance=math.inf)), r"planner\.snap_tolerance must be >= 0"),
        (lambda: planning.plan(g, a, b, config=P(max_expansions=2**70)), r"max_expansions"),
        (lambda: planning.plan(g, a, b, config=P(heuristic_inflation=math.inf)), r"planner\.heuristic_inflation must be finite"),
        (lambda: planning.plan(g, a, b, config=P(heading_weight=math.inf)), r"planner\.heading_weight must be >= 0"),
        (lambda: planning.plan(g, a, b, goal_heading=0.0, config=P(goal_heading_mode="hard", goal_heading_tolerance=-1)),
         r"planner\.goal_heading_tolerance must be in \[0, 3\.14"),
    ]:
        with pytest.raises(ValueError, match=match):
            call()
    # Expected outcomes are statuses.
    assert planning.plan(g, [1e308, 0, 0], b).status == "start_invalid"
    assert planning.plan(g, a, [-1e308, 0, 0]).status == "goal_invalid"
    r = planning.plan(g, a, b, algorithm="dijkstra", config=P(time_limit=1e-12))
    assert r.status == "limit" and "time_limit" in r.message
    assert planning.plan(g, a, b, start_heading=1e300).found  # any finite heading is wrapped


def test_controller_catalogue() -> None:
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    c = mmnav.MultiModelPurePursuit(ARTABAN)
    S = mmnav.RobotState
    for call, match in [
        (lambda: c.step(S("abc"), path), r"could not convert string to float"),
        (lambda: c.step(S(np.zeros(3), yaw=math.inf), path), r"state\.yaw must be finite, got inf"),
        (lambda: c.step(S(np.zeros(3), yaw="a"), path), r"state\.yaw must be a number"),
        (lambda: c.step((0, 0, 0), path), r"state must be an mmnav\.RobotState, got tuple"),
        (lambda: c.step(S(np.zeros(3)), path[:1]), r"path must have at least 2 points, got 1"),
        (lambda: mmnav.MultiModelPurePursuit(ARTABAN).step(S(np.zeros(3)), None), r"no path set"),
        (lambda: mmnav.MultiModelPurePursuit("artaban"), r"robot must be an mmnav\.RobotProfile, got str"),
        (lambda: mmnav.rollout(path, ARTABAN, dt=math.nan), r"dt must be finite, got nan"),
        (lambda: mmnav.rollout(path, ARTABAN, terrain="x"), r"terrain must have \.positions"),
    ]:
        with pytest.raises(ValueError, match=match):
            call()
    # Far from the path and on a degenerate path the controller still answers with a command.
    assert np.isfinite(c.step(S(np.array([1e9, 1e9, 0.0])), path).v)
    assert np.isfinite(mmnav.MultiModelPurePursuit(ARTABAN).step(S(np.zeros(3)), np.zeros((5, 3))).v)


# ---------------------------------------------------------------- limits


@pytest.fixture(scope="module")
def walled_goal_graph():
    """A 400 x 400 flat grid (0.1 m) with a walled-in pocket: no path between the pocket and the rest,
    a search ends at its limits or after exhausting one side (forward: the start's, backward: the goal's)."""
    planning = pytest.importorskip("mmnav.planning")
    z = np.zeros((400, 400))
    obstacle = np.zeros_like(z, dtype=bool)
    obstacle[380:, 380:] = True
    obstacle[385:395, 385:395] = False
    m = planning.heightmap_to_map(z, resolution=0.1, obstacle=obstacle)
    return planning.build_graph(m, ARTABAN, planning.GraphConfig(clearance_search_radius=0.3))


def test_every_search_honours_its_time_and_expansion_limits(walled_goal_graph) -> None:
    planning = pytest.importorskip("mmnav.planning")
    g = walled_goal_graph
    big, pocket = [0.55, 0.55, 0.0], [39.0, 39.0, 0.0]
    algorithms = list(mmnav._core.planner_algorithms())
    assert {"heading_astar", "astar", "dijkstra"} <= set(algorithms)
    budget = 0.005  # [s]
    for algorithm in algorithms:
        queries = [(big, pocket), (pocket, big)]  # forward searches exhaust the start side, backward ones the goal side
        if algorithm in ("heading_astar", "astar", "dijkstra"):
            full = [planning.plan(g, s, t, algorithm=algorithm) for s, t in queries]
            assert all(r.status == "no_path" for r in full), (algorithm, [r.status for r in full])
            longest = max(range(2), key=lambda i: full[i].time_s)
            s, t = queries[longest]
            assert full[longest].expansions > 1000, (algorithm, full[longest].expansions)
            r = planning.plan(g, s, t, algorithm=algorithm, config=planning.PlannerConfig(max_expansions=500))
            assert r.status == "limit" and r.expansions == 500, (algorithm, r.status, r.expansions)
            if full[longest].time_s < 4 * budget:
                continue  # this machine searches the whole grid within the budget: no time limit to test
        else:
            s, t = queries[0]
        # A time limit far below what the exhaustive search needs: status "limit", on time
        # (a generous 0.5 s slack for a loaded machine; the searches check the clock every
        # 4096 expansions, the OMPL planners take it as their budget).
        r = planning.plan(g, s, t, algorithm=algorithm, config=planning.PlannerConfig(time_limit=budget))
        assert r.status == "limit", (algorithm, r.status, r.message)
        assert r.time_s < budget + 0.5, (algorithm, r.time_s)
