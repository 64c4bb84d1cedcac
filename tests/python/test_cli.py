"""The mmnav command line: demo, map, errors and help (run in-process and as ``python -m mmnav``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mmnav
from mmnav import cli, scenes

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_demo_writes_png_and_report(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    assert cli.main(["demo", "--out", str(out)]) == 0
    w, h = _png_size(out / "map.png")
    assert w >= 600 and h >= 500
    report = (out / "report.md").read_text()
    assert "# mmnav demo" in report and "![map](map.png)" in report
    # The counts in the report are the map's: rebuild it independently and compare.
    m = mmnav.build_map(scenes.default_scene(seed=0).points, "artaban")
    n_free = int(np.count_nonzero(m.labels == mmnav.FREE))
    assert f"mapped points: {len(m.points)} ({n_free} free, {len(m.points) - n_free} obstacle)" in report
    for stage in m.timings:
        assert f"| {stage} |" in report


@pytest.mark.parametrize("color", ["slope", "elevation", "cost"])
def test_map_command_on_a_written_pcd(tmp_path: Path, color: str, capsys: pytest.CaptureFixture[str]) -> None:
    cloud = tmp_path / "ramp.pcd"
    mmnav.save_cloud(cloud, scenes.ramp(15.0, density=200).points, encoding="binary")
    png = tmp_path / f"map_{color}.png"
    assert cli.main(["map", str(cloud), "-o", str(png), "--color", color, "--robot", "artaban"]) == 0
    _png_size(png)
    assert "free" in capsys.readouterr().out


def test_map_command_with_yaml_robot_and_config(tmp_path: Path) -> None:
    cloud = tmp_path / "pts.xyz"
    mmnav.save_cloud(cloud, scenes.flat_boxes(density=150, n_boxes=2).points)
    robot = tmp_path / "small.yaml"
    robot.write_text("base: artaban\nlength: 0.6\nwidth: 0.4\n")
    config = tmp_path / "cfg.yaml"
    config.write_text("voxel_size: 0.08\ngrid_resolution: 0.15\nslope_fit_radius: 0.3\n")
    png = tmp_path / "m.png"
    assert cli.main(["map", str(cloud), "-o", str(png), "--robot", str(robot), "--config", str(config)]) == 0
    _png_size(png)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["map", "{tmp}/missing.pcd", "-o", "{tmp}/m.png"], "cloud file not found"),
        (["map", "{tmp}/bad.pcd", "-o", "{tmp}/m.png"], "bad.pcd': PCD header line 1"),
        (["map", "{tmp}/ok.npy", "-o", "{tmp}/m.png", "--robot", "spot"], "spot"),
        (["map", "{tmp}/ok.npy", "-o", "{tmp}/no_dir/m.png"], "does not exist"),
        (["map", "{tmp}/ok.npy", "--config", "{tmp}/cfg.yaml"], r"unknown TraversabilityConfig field\(s\) \['voxel'\]"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path: Path, argv: list[str], message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "bad.pcd").write_text("garbage\n")
    np.save(tmp_path / "ok.npy", scenes.flat_boxes(density=50, n_boxes=1).points)
    (tmp_path / "cfg.yaml").write_text("voxel: 0.1\n")
    args = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("mmnav map: error: ") and err.count("\n") == 1
    assert __import__("re").search(message, err), err
    assert "Traceback" not in err


def test_python_dash_m_missing_cloud_is_exit_2_without_traceback(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "mmnav", "map", str(tmp_path / "nope.ply")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "cloud file not found" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("command", [[], ["map"], ["demo"]])
def test_help_gives_units(command: list[str]) -> None:
    proc = subprocess.run([sys.executable, "-m", "mmnav", *command, "--help"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0
    assert "metres" in proc.stdout or "[m]" in proc.stdout or "[deg]" in proc.stdout


def test_unknown_command_is_a_usage_error() -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["fly"])
    assert exc.value.code == 2


def test_map_command_on_a_ros_bag_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("rosbags")
    from test_io_rosbag import ROS2, _pointcloud2, _write_bag

    pts = scenes.default_scene(seed=1).points
    bag = _write_bag(tmp_path, "mcap_file", {"/points": ("sensor_msgs/msg/PointCloud2", [_pointcloud2(ROS2, pts)]),
                                             "/far": ("sensor_msgs/msg/PointCloud2", [_pointcloud2(ROS2, pts[:5])])})
    out = tmp_path / "m.png"
    assert cli.main(["map", str(bag), "--topic", "/points", "-o", str(out)]) == 0
    assert f"{len(pts)} points" in capsys.readouterr().out and out.stat().st_size > 0
    assert cli.main(["map", str(bag), "-o", str(out)]) == 2  # two cloud topics: --topic is needed
    assert "/far" in capsys.readouterr().err
