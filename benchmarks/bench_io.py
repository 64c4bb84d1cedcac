"""Time ``mmnav.load_cloud`` on a ROS 2 bag, a LAS file and a LAZ file against a binary PCD.

Workload: N points (default 1,000,000) uniform in a 100 m x 100 m x 10 m
box at UTM-sized offsets (500000, 5000000, 100) m, written once before the
clock runs, in these files:

- ``ros2_bag``: a ROS 2 bag folder (sqlite3 storage, as ``ros2 bag record``
  writes by default) holding one ``sensor_msgs/msg/PointCloud2`` message in
  the Velodyne driver's layout: x, y, z, intensity FLOAT32, ring UINT16,
  time FLOAT32, point_step 22 bytes (x/y/z relative to the box's centre, as
  a sensor frame would hold them).
- ``las``: LAS 1.2, point format 1 (28 bytes), scales 0.001 m.
- ``laz``: the same points, LAZ-compressed (lazrs); for information, no target.
- ``pcd``: the peer, a binary PCD with fields x y z as ``F 4``
  (``save_cloud(..., encoding="binary", precision="float32")``), read by PCL.

Each load runs once untimed (warm-up: the lazy imports of rosbags and
laspy, the page cache), then ``--repeats`` times in this process; the
report gives the median, min and max wall time (``time.perf_counter``) and
the ratio of each median to the PCD median.  The cold cost of the first
bag load (importing rosbags and building its ROS 2 type store) is timed
once in a fresh interpreter and reported apart.

Targets: ROS 2 bag <= 1.0 s, LAS <= 0.5 s for 1M points.

Usage: ``python benchmarks/bench_io.py [--points N] [--repeats R] [--out DIR]``;
writes ``DIR/io.md`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import mmnav

HERE = Path(__file__).resolve().parent
OFFSET = np.array([500000.0, 5000000.0, 100.0])  # [m]
TARGETS = {"ros2_bag": 1.0, "las": 0.5}  # [s] for 1M points
VELODYNE_FIELDS = (("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7), ("ring", 16, 4), ("time", 18, 7))
VELODYNE_STEP = 22  # [bytes]


def make_points(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) float64 [m] uniform in a 100 x 100 x 10 m box at OFFSET, on a 1 mm grid."""
    rng = np.random.default_rng(seed)
    mm = rng.integers(0, [100_000, 100_000, 10_000], size=(n, 3))
    return mm * 0.001 + OFFSET


def velodyne_bytes(xyz: np.ndarray) -> np.ndarray:
    """PointCloud2 data in the Velodyne layout, little endian; xyz (n, 3) float32 [m]."""
    dt = np.dtype({"names": ["x", "y", "z", "intensity", "ring", "time"],
                   "formats": ["<f4", "<f4", "<f4", "<f4", "<u2", "<f4"],
                   "offsets": [0, 4, 8, 12, 16, 18], "itemsize": VELODYNE_STEP})
    rec = np.zeros(len(xyz), dtype=dt)
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rec["intensity"] = 100.0
    rec["ring"] = np.arange(len(xyz)) % 32
    rec["time"] = np.linspace(0.0, 0.1, len(xyz), dtype=np.float32)
    return rec.view(np.uint8)


def write_ros2_bag(path: Path, xyz: np.ndarray) -> None:
    """One PointCloud2 message (frame 'velodyne') on /points in a sqlite3 bag folder."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    msg = t["sensor_msgs/msg/PointCloud2"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=0),
                                        frame_id="velodyne"),
        height=1, width=len(xyz),
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=1) for n, o, d in VELODYNE_FIELDS],
        is_bigendian=False, point_step=VELODYNE_STEP, row_step=VELODYNE_STEP * len(xyz),
        data=velodyne_bytes(xyz), is_dense=True)
    with Writer(path, version=8) as w:
        conn = w.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=ts)
        w.write(conn, 1_000_000_000, ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))


def write_las(path: Path, points: np.ndarray) -> None:
    """LAS 1.2 point format 1 with scales 0.001 m and offsets OFFSET; LAZ by the suffix."""
    import laspy

    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = OFFSET
    las = laspy.LasData(header)
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    las.write(str(path))


def write_files(folder: Path, n: int) -> dict[str, Path]:
    """The benchmark's files, keyed by format name."""
    pts = make_points(n)
    files = {"pcd": folder / "cloud.pcd", "ros2_bag": folder / "bag", "las": folder / "cloud.las",
             "laz": folder / "cloud.laz"}
    mmnav.save_cloud(files["pcd"], pts - pts.mean(axis=0), encoding="binary", precision="float32")
    write_ros2_bag(files["ros2_bag"], (pts - pts.mean(axis=0)).astype(np.float32))
    write_las(files["las"], pts)
    write_las(files["laz"], pts)
    return files


def time_load(path: Path, repeats: int, n: int) -> dict[str, float]:
    """Median/min/max seconds of load_cloud(path) over ``repeats`` runs after one warm-up."""
    got = mmnav.load_cloud(path)
    if got.shape != (n, 3):
        raise RuntimeError(f"{path}: loaded {got.shape}, expected ({n}, 3)")
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        mmnav.load_cloud(path)
        times.append(time.perf_counter() - t0)
    return {"median": statistics.median(times), "min": min(times), "max": max(times)}


def cold_first_load(path: Path) -> float:
    """Seconds of the first load_cloud(path) in a fresh interpreter (mmnav already imported)."""
    code = ("import sys, time, mmnav\nt0 = time.perf_counter()\nmmnav.load_cloud(sys.argv[1])\n"
            "print(time.perf_counter() - t0)\n")
    out = subprocess.run([sys.executable, "-c", code, str(path)], check=True, capture_output=True, text=True)
    return float(out.stdout.strip())


def _versions() -> str:
    from importlib.metadata import version

    libs = ", ".join(f"{name} {version(name)}" for name in ("rosbags", "laspy", "lazrs"))
    return f"mmnav {mmnav.__version__}, numpy {np.__version__}, {libs}"


def write_report(res: dict[str, dict[str, float]], sizes: dict[str, int], cold: float, n: int, repeats: int,
                 out: Path, load: tuple[float, float, float]) -> Path:
    """benchmarks/results/io.md: the table, the targets, the machine."""
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    pcd = res["pcd"]["median"]
    lines = [
        "# Cloud loading benchmark: ROS 2 bag, LAS, LAZ vs binary PCD", "",
        f"`benchmarks/bench_io.py`, {now}: `mmnav.load_cloud` of {n} points, medians of {repeats} runs after one "
        f"warm-up, in one process. Machine: {os.cpu_count()} cores, {platform.machine()}, Python "
        f"{platform.python_version()}; load average before the run {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
        f"(1/5/15 min; the machine is shared). {_versions()}.", "",
        "| file | size [MiB] | median [ms] | min [ms] | max [ms] | median / PCD | target |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    labels = {"pcd": "binary PCD, x y z `F 4` (peer)", "ros2_bag": "ROS 2 bag (sqlite3), 1 PointCloud2, 22 B/point",
              "las": "LAS 1.2, point format 1", "laz": "LAZ (lazrs), point format 1"}
    for key in ("pcd", "ros2_bag", "las", "laz"):
        r = res[key]
        target = TARGETS.get(key)
        verdict = "" if target is None else (f"<= {target:.1f} s: {'met' if r['median'] <= target else 'MISSED'}")
        lines.append(f"| {labels[key]} | {sizes[key] / 2**20:.1f} | {r['median'] * 1e3:.1f} | {r['min'] * 1e3:.1f} | "
                     f"{r['max'] * 1e3:.1f} | {r['median'] / pcd:.2f} | {verdict} |")
    lines += [
        "",
        f"First bag load in a fresh interpreter (importing rosbags, building its ROS 2 type store, then the load): "
        f"{cold * 1e3:.0f} ms.",
        "",
        "The PCD and the bag hold float32 coordinates relative to the cloud's centre; the LAS/LAZ files hold the "
        "same points as 1 mm integers at the UTM offsets (500000, 5000000, 100) m, returned in float64.",
        "",
    ]
    out.mkdir(parents=True, exist_ok=True)
    path = out / "io.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=1_000_000, help="points per file (default 1e6)")
    ap.add_argument("--repeats", type=int, default=7, help="timed loads per file after one warm-up (default 7)")
    ap.add_argument("--out", default=str(HERE / "results"), help="output directory (default benchmarks/results)")
    args = ap.parse_args(argv)
    if args.repeats < 5:
        ap.error("--repeats must be >= 5")
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="mmnav-bench-io-") as tmp:
        files = write_files(Path(tmp), args.points)
        sizes = {k: (sum(f.stat().st_size for f in p.iterdir()) if p.is_dir() else p.stat().st_size)
                 for k, p in files.items()}
        cold = cold_first_load(files["ros2_bag"])
        res = {k: time_load(p, args.repeats, args.points) for k, p in files.items()}
    for k, r in res.items():
        print(f"{k:9s} median {r['median'] * 1e3:8.1f} ms  ({r['median'] / res['pcd']['median']:.2f} x PCD)")
    print(f"cold first bag load {cold * 1e3:.0f} ms")
    print(write_report(res, sizes, cold, args.points, args.repeats, Path(args.out), load))
    return 0


if __name__ == "__main__":
    sys.exit(main())
