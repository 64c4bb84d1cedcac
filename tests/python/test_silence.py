"""The library prints nothing on any input: PCL's console output is silenced
inside the core, and degenerate input is caught before RANSAC sees it.  The
checks capture file descriptors 1 and 2 (not just sys.stdout), so output
written by C++ code is seen too."""

from __future__ import annotations

import numpy as np
import pytest

import mmnav

ROBOT = mmnav.RobotProfile.builtin("artaban")


def _line(direction: tuple[float, float, float], n: int = 2000, length: float = 5.0) -> np.ndarray:
    t = np.linspace(0.0, length, n)[:, None]
    return t * np.asarray(direction, float)[None, :]


def _degenerate_clouds() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    return {
        "collinear_horizontal": _line((1.0, 0.5, 0.0)),
        "vertical_line": _line((0.0, 0.0, 1.0)),
        "coincident": np.tile([[1.0, 2.0, 3.0]], (500, 1)),
        "two_points": np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        "plane_on_edge": np.c_[rng.uniform(0, 5, 3000), np.zeros(3000), rng.uniform(0, 2, 3000)],
        "far_utm_line": _line((1.0, 1.0, 0.0)) + np.array([5.0e5, 5.4e6, 100.0]),
    }


@pytest.mark.parametrize("name", sorted(_degenerate_clouds()))
def test_build_map_prints_nothing_on_degenerate_clouds(name: str, capfd) -> None:
    points = _degenerate_clouds()[name]
    capfd.readouterr()
    try:
        tmap = mmnav.build_map(points, ROBOT)
    except ValueError as exc:
        assert "points" in str(exc) or "config" in str(exc), str(exc)
    else:
        assert len(tmap.labels) == len(tmap.points)
    out, err = capfd.readouterr()
    assert out == "" and err == "", f"{name}: printed {len(out.splitlines()) + len(err.splitlines())} lines: {(out + err)[:300]!r}"


def test_collinear_cloud_has_no_ground_plane(capfd) -> None:
    """A line has no plane: RANSAC is skipped and the map says so."""
    tmap = mmnav.build_map(_degenerate_clouds()["collinear_horizontal"], ROBOT)
    assert tmap.ground_plane is None
    assert capfd.readouterr() == ("", "")


def test_plane_is_still_found_on_a_floor(capfd) -> None:
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(0, 4, 20000), rng.uniform(0, 4, 20000), rng.normal(0.2, 0.005, 20000)]
    tmap = mmnav.build_map(pts, ROBOT)
    a, b, c, d = tmap.ground_plane
    assert abs(c) > 0.999 and abs(-d / c - 0.2) < 0.01
    assert capfd.readouterr() == ("", "")


@pytest.mark.parametrize("body", [b"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\n", b"ply\nformat ascii 1.0\n"])
def test_loaders_print_nothing_on_bad_files(tmp_path, body: bytes, capfd) -> None:
    path = tmp_path / ("bad.pcd" if body.startswith(b"#") else "bad.ply")
    path.write_bytes(body)
    capfd.readouterr()
    with pytest.raises(ValueError, match="bad"):
        mmnav.load_cloud(path)
    assert capfd.readouterr() == ("", "")
