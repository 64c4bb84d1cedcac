"""Regenerates the committed seed corpus under fuzz/corpus/ (run from the repo root).

Each seed is a tiny *valid* file, so the fuzzers start from inputs that pass
every header and body check and mutate from there:

* ``corpus/pcd/``: ascii, binary and binary_compressed, float32 and float64,
  written by mmnav.save_cloud; plus hand-written headers exercising what the
  writers never emit (extra fields, COUNT > 1, integer types, an organised
  cloud, a padding field, NaN rows).
* ``corpus/ply/``: ascii and binary little endian (mmnav.save_cloud), a big
  endian file, and one with extra elements/properties.
* ``corpus/npy/``, ``corpus/xyz/``: the Python loaders (atheris target).
* ``corpus/las/``: LAS and LAZ (laspy, lazrs) at UTM offsets;
  ``corpus/bag/``: a ROS 1 ``.bag`` and a ``.mcap`` file holding one
  PointCloud2 each (rosbags); also atheris.

Usage: ``python fuzz/make_seeds.py``.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

import mmnav

ROOT = Path(__file__).resolve().parent / "corpus"
PTS = np.array([[0.0, 0.0, 0.0], [1.5, -2.25, 0.125], [-3.0, 4.0, 10.0]])


def _pcd_header(fields: str, size: str, type_: str, count: str, width: int, height: int, data: str) -> bytes:
    return (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {fields}\nSIZE {size}\nTYPE {type_}\nCOUNT {count}\n"
        f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {width * height}\nDATA {data}\n"
    ).encode()


def main() -> None:
    for sub in ("pcd", "ply", "npy", "xyz", "las", "bag"):
        (ROOT / sub).mkdir(parents=True, exist_ok=True)
    for enc in ("ascii", "binary", "binary_compressed"):
        for prec in ("float32", "float64"):
            mmnav.save_cloud(ROOT / "pcd" / f"{enc}_{prec}.pcd", PTS, encoding=enc, precision=prec)
    # Hand-written PCD variants.
    pcd = ROOT / "pcd"
    (pcd / "ascii_rgb_nan.pcd").write_bytes(
        _pcd_header("x y z rgb", "4 4 4 4", "F F F U", "1 1 1 1", 3, 1, "ascii")
        + b"1 2 3 4278190080\nnan nan nan 0\n-1.5 0.25 7 16777215\n"
    )
    (pcd / "ascii_count_int.pcd").write_bytes(
        _pcd_header("x y z normal", "2 2 2 4", "I I I F", "1 1 1 3", 2, 1, "ascii")
        + b"1 -2 3 0 0 1\n100 200 -300 0 1 0\n"
    )
    rec = b"".join(struct.pack("<fffxxxx", *p) for p in PTS[:2]) * 2
    (pcd / "binary_padding_organised.pcd").write_bytes(
        _pcd_header("x y z _", "4 4 4 1", "F F F U", "1 1 1 4", 2, 2, "binary") + rec
    )
    rec = b"".join(struct.pack("<ddd", *p) for p in PTS)
    (pcd / "binary_f8_empty_comment.pcd").write_bytes(
        b"#\n" + _pcd_header("x y z", "8 8 8", "F F F", "1 1 1", 3, 1, "binary") + rec
    )
    mmnav.save_cloud(pcd / "empty.pcd", np.zeros((0, 3)), encoding="binary_compressed")
    # PLY.
    ply = ROOT / "ply"
    for enc in ("ascii", "binary"):
        for prec in ("float32", "float64"):
            mmnav.save_cloud(ply / f"{enc}_{prec}.ply", PTS, encoding=enc, precision=prec)
    body = b"".join(struct.pack(">fff", *p) for p in PTS)
    (ply / "big_endian.ply").write_bytes(
        b"ply\nformat binary_big_endian 1.0\nelement vertex 3\n"
        b"property float x\nproperty float y\nproperty float z\nend_header\n" + body
    )
    (ply / "ascii_extra.ply").write_bytes(
        b"ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 2\nproperty double x\n"
        b"property double y\nproperty double z\nproperty uchar red\nelement face 1\n"
        b"property list uchar int vertex_indices\nend_header\n0 0 0 255\n1 1 1 0\n2 0 1\n"
    )
    # npy and text (the Python loaders).
    np.save(ROOT / "npy" / "f8.npy", PTS)
    np.save(ROOT / "npy" / "f4_extra_cols.npy", np.hstack([PTS, PTS]).astype(np.float32))
    np.save(ROOT / "npy" / "structured.npy", np.array([(1.0, 2.0, 3.0, 7)], dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("i", "i4")]))
    mmnav.save_cloud(ROOT / "xyz" / "plain.xyz", PTS)
    mmnav.save_cloud(ROOT / "xyz" / "header.csv", PTS)
    (ROOT / "xyz" / "comments.txt").write_text("# x y z intensity\n1 2 3 0.5\n\n4,5,6 # trailing\n")
    _las_seeds(ROOT / "las")
    _bag_seeds(ROOT / "bag")


def _las_seeds(folder: Path) -> None:
    import laspy

    for fmt, name in ((0, "f0.las"), (1, "f1.laz"), (6, "f6.las")):
        header = laspy.LasHeader(point_format=fmt, version="1.4" if fmt >= 6 else "1.2")
        header.scales = [0.001, 0.001, 0.001]
        header.offsets = [500000.0, 5000000.0, 100.0]
        las = laspy.LasData(header)
        las.x, las.y, las.z = PTS[:, 0] + 500000.0, PTS[:, 1] + 5000000.0, PTS[:, 2] + 100.0
        las.write(folder / name)


def _bag_seeds(folder: Path) -> None:
    import shutil
    import tempfile

    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    for store_name, path in ((Stores.ROS1_NOETIC, folder / "cloud.bag"), (Stores.ROS2_HUMBLE, folder / "cloud.mcap")):
        store = get_typestore(store_name)
        msg = _pointcloud2(store)
        if path.suffix == ".bag":
            path.unlink(missing_ok=True)
            with Writer1(path) as w:
                conn = w.add_connection("/points", msg.__msgtype__, typestore=store)
                w.write(conn, 1, store.serialize_ros1(msg, msg.__msgtype__))
            continue
        tmp = Path(tempfile.mkdtemp()) / "b"
        with Writer2(tmp, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            conn = w.add_connection("/points", msg.__msgtype__, typestore=store)
            w.write(conn, 1, store.serialize_cdr(msg, msg.__msgtype__))
        shutil.move(str(tmp / "b.mcap"), path)
        shutil.rmtree(tmp.parent)


def _pointcloud2(store: object) -> object:
    """PTS as a float32 PointCloud2 (x, y, z, 4 bytes of padding) in frame 'lidar'."""
    t = store.types  # type: ignore[attr-defined]
    header = {"stamp": t["builtin_interfaces/msg/Time"](sec=1, nanosec=0), "frame_id": "lidar"}
    if any(n == "seq" for n, _ in store.fielddefs["std_msgs/msg/Header"][1]):  # type: ignore[attr-defined]
        header = {"seq": 0, **header}
    data = np.zeros((len(PTS), 4), dtype="<f4")
    data[:, :3] = PTS
    fields = [t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    return t["sensor_msgs/msg/PointCloud2"](
        header=t["std_msgs/msg/Header"](**header), height=1, width=len(PTS), fields=fields, is_bigendian=False,
        point_step=16, row_step=16 * len(PTS), data=data.view(np.uint8).reshape(-1), is_dense=True)


if __name__ == "__main__":
    main()
