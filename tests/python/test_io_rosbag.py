"""load_cloud on ROS bags (ROS 1 .bag, ROS 2 sqlite3 and mcap folders, a
single .mcap file) and Trajectory.to_rosbag.  The bags are written here
with rosbags, holding PointCloud2 messages laid out by hand."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mmnav

rosbags = pytest.importorskip("rosbags")
import rosbags.highlevel  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

ROS1 = get_typestore(Stores.ROS1_NOETIC)
ROS2 = get_typestore(Stores.ROS2_HUMBLE)
PC2 = "sensor_msgs/msg/PointCloud2"
STORAGES = ("ros1", "sqlite3", "mcap_folder", "mcap_file")
FLOAT32, FLOAT64, UINT16 = 7, 8, 4


def _layout(xyz_type: int, offsets: tuple[int, int, int], point_step: int,
            extra: tuple[tuple[str, int, int], ...] = ()) -> list[tuple[str, int, int]]:
    return [("x", offsets[0], xyz_type), ("y", offsets[1], xyz_type), ("z", offsets[2], xyz_type), *extra]


def _cloud_bytes(points: np.ndarray, fields: list[tuple[str, int, int]], point_step: int, row_step: int,
                 bigendian: bool) -> np.ndarray:
    """points (height, width, 3) packed at the field offsets; extra fields get 0xAB filler."""
    height, width = points.shape[:2]
    buf = np.full((height, row_step), 0xAB, dtype=np.uint8)
    order = ">" if bigendian else "<"
    codes = {FLOAT32: "f4", FLOAT64: "f8", UINT16: "u2"}
    xyz = [f for f in fields if f[0] in "xyz"]
    dt = np.dtype({"names": [f[0] for f in xyz], "formats": [order + codes[f[2]] for f in xyz],
                   "offsets": [f[1] for f in xyz], "itemsize": point_step})
    rec = buf[:, :width * point_step].view(dt)  # rows of the bytes as structured points
    for j, c in enumerate("xyz"):
        rec[c] = points[:, :, j]
    return buf.reshape(-1)


def _pointcloud2(store: Any, points: np.ndarray, *, fields: list[tuple[str, int, int]] | None = None,
                 point_step: int = 16, row_pad: int = 0, bigendian: bool = False, frame: str = "lidar",
                 dense: bool = True) -> Any:
    """A PointCloud2 message object; ``points`` (N, 3) or organised (height, width, 3)."""
    if points.ndim == 2:
        points = points[None]
    fields = fields or _layout(FLOAT32, (0, 4, 8), point_step)
    height, width = points.shape[:2]
    row_step = width * point_step + row_pad
    t = store.types
    header = {"stamp": t["builtin_interfaces/msg/Time"](sec=1, nanosec=2), "frame_id": frame}
    if any(name == "seq" for name, _ in store.fielddefs["std_msgs/msg/Header"][1]):
        header = {"seq": 0, **header}
    return t[PC2](
        header=t["std_msgs/msg/Header"](**header), height=height, width=width,
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=1) for n, o, d in fields],
        is_bigendian=bigendian, point_step=point_step, row_step=row_step,
        data=_cloud_bytes(points, fields, point_step, row_step, bigendian), is_dense=dense)


def _write_bag(tmp: Path, storage: str, topics: dict[str, tuple[str, list[Any]]]) -> Path:
    """A bag of ``storage`` kind; topics: name -> (msgtype, message objects of the ROS 2 store,
    or of the ROS 1 store for "ros1")."""
    if storage == "ros1":
        path = tmp / "run.bag"
        with Writer1(path) as w:
            for name, (msgtype, msgs) in topics.items():
                conn = w.add_connection(name, msgtype, typestore=ROS1)
                for k, m in enumerate(msgs):
                    w.write(conn, 1000 + k, ROS1.serialize_ros1(m, msgtype))
        return path
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    folder = tmp / "run"
    with Writer2(folder, version=8, storage_plugin=plugin) as w:
        for name, (msgtype, msgs) in topics.items():
            conn = w.add_connection(name, msgtype, typestore=ROS2)
            for k, m in enumerate(msgs):
                w.write(conn, 1000 + k, ROS2.serialize_cdr(m, msgtype))
    if storage != "mcap_file":
        return folder
    single = tmp / "run.mcap"
    shutil.move(str(folder / "run.mcap"), single)
    shutil.rmtree(folder)
    return single


def _store(storage: str) -> Any:
    return ROS1 if storage == "ros1" else ROS2


def _points(n: int, seed: int, scale: float = 50.0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-scale, scale, (n, 3))


def _as32(points: np.ndarray) -> np.ndarray:
    return points.astype(np.float32).astype(np.float64).reshape(-1, 3)


# ---------------------------------------------------------------- layouts


@pytest.mark.parametrize("storage", STORAGES)
def test_float32_with_extra_fields_and_padding_in_every_storage(tmp_path: Path, storage: str) -> None:
    pts = _points(300, 1)
    fields = _layout(FLOAT32, (2, 10, 18), 27, (("intensity", 6, FLOAT32), ("ring", 25, UINT16)))
    msg = _pointcloud2(_store(storage), pts, fields=fields, point_step=27)
    bag = _write_bag(tmp_path, storage, {"/points": (PC2, [msg])})
    got = mmnav.load_cloud(bag)
    assert got.dtype == np.float64 and got.flags.c_contiguous and got.shape == (300, 3)
    np.testing.assert_array_equal(got, _as32(pts))


@pytest.mark.parametrize("bigendian", [False, True])
def test_float64_both_byte_orders_exact(tmp_path: Path, bigendian: bool) -> None:
    pts = _points(200, 2) + [5.0e5, 5.4e6, 100.0]
    fields = _layout(FLOAT64, (16, 0, 8), 32, (("intensity", 24, FLOAT32),))
    msg = _pointcloud2(ROS2, pts, fields=fields, point_step=32, bigendian=bigendian)
    got = mmnav.load_cloud(_write_bag(tmp_path, "mcap_file", {"/p": (PC2, [msg])}))
    np.testing.assert_array_equal(got, pts)


def test_big_endian_float32_in_ros1(tmp_path: Path) -> None:
    pts = _points(100, 3)
    msg = _pointcloud2(ROS1, pts, bigendian=True)
    got = mmnav.load_cloud(_write_bag(tmp_path, "ros1", {"/p": (PC2, [msg])}))
    np.testing.assert_array_equal(got, _as32(pts))


def test_organised_cloud_with_row_padding_and_nans(tmp_path: Path) -> None:
    grid = _points(4 * 7, 4).reshape(4, 7, 3)
    grid[1, 2] = np.nan
    grid[3, :, 2] = np.nan
    msg = _pointcloud2(ROS2, grid, point_step=20, row_pad=13, dense=False)
    got = mmnav.load_cloud(_write_bag(tmp_path, "mcap_folder", {"/p": (PC2, [msg])}))
    assert got.shape == (28, 3)
    want = _as32(grid)
    np.testing.assert_array_equal(got, want)  # NaN compares equal in the same places
    assert np.isnan(got).any(axis=1).sum() == 1 + 7


def test_float32_signalling_nan_becomes_nan_silently(tmp_path: Path, capfd) -> None:
    msg = _pointcloud2(ROS2, _points(3, 9))
    data = msg.data.copy()
    data[16 + 4:16 + 8] = np.frombuffer((0x7F800001).to_bytes(4, "little"), np.uint8)  # point 1's y
    msg.data = data
    bag = _write_bag(tmp_path, "mcap_file", {"/p": (PC2, [msg])})
    capfd.readouterr()
    got = mmnav.load_cloud(bag)  # filterwarnings=error: a RuntimeWarning would fail here
    assert np.isnan(got[1, 1]) and np.isfinite(np.delete(got.reshape(-1), 4)).all()
    assert capfd.readouterr() == ("", "")


def test_empty_message_gives_no_points(tmp_path: Path) -> None:
    msg = _pointcloud2(ROS2, np.empty((0, 3)))
    got = mmnav.load_cloud(_write_bag(tmp_path, "mcap_file", {"/p": (PC2, [msg])}))
    assert got.shape == (0, 3) and got.dtype == np.float64


# ---------------------------------------------------------------- messages and topics


def _three_scans(store: Any, frames: tuple[str, str, str] = ("lidar",) * 3) -> tuple[list[np.ndarray], list[Any]]:
    scans = [_points(50 + 10 * k, 10 + k) for k in range(3)]
    return scans, [_pointcloud2(store, s, frame=f) for s, f in zip(scans, frames)]


@pytest.mark.parametrize("storage", ["ros1", "mcap_folder"])
def test_messages_merge_in_time_order_and_index_picks_one(tmp_path: Path, storage: str) -> None:
    scans, msgs = _three_scans(_store(storage))
    bag = _write_bag(tmp_path, storage, {"/p": (PC2, msgs)})
    np.testing.assert_array_equal(mmnav.load_cloud(bag), _as32(np.concatenate(scans)))
    for index, k in ((0, 0), (1, 1), (2, 2), (-1, 2), (-3, 0)):
        np.testing.assert_array_equal(mmnav.load_cloud(bag, index=index), _as32(scans[k]))
    for bad in (3, -4, 100):
        with pytest.raises(ValueError, match=rf"run(\.bag)?': index {bad} is out of range: topic '/p' holds 3 message"):
            mmnav.load_cloud(bag, index=bad)
    with pytest.raises(ValueError, match=r"index must be an int or None, got 1\.0"):
        mmnav.load_cloud(bag, index=1.0)


def test_merging_refuses_different_frames_but_index_reads_one(tmp_path: Path) -> None:
    scans, msgs = _three_scans(ROS2, ("lidar", "lidar", "base_link"))
    bag = _write_bag(tmp_path, "mcap_file", {"/p": (PC2, msgs)})
    with pytest.raises(ValueError, match=r"3 messages on topic '/p' are in different frames "
                                         r"\['base_link', 'lidar'\]; pick one with index="):
        mmnav.load_cloud(bag)
    np.testing.assert_array_equal(mmnav.load_cloud(bag, index=2), _as32(scans[2]))


def test_topic_choice(tmp_path: Path) -> None:
    a, b = _points(30, 5), _points(40, 6)
    string = ROS2.types["std_msgs/msg/String"](data="hello")
    bag = _write_bag(tmp_path, "mcap_folder", {"/front": (PC2, [_pointcloud2(ROS2, a)]),
                                           "/rear": (PC2, [_pointcloud2(ROS2, b)]),
                                           "/chatter": ("std_msgs/msg/String", [string])})
    with pytest.raises(ValueError, match=r"has 2 sensor_msgs/msg/PointCloud2 topics \['/front', '/rear'\]; "
                                         r"choose one with topic="):
        mmnav.load_cloud(bag)
    np.testing.assert_array_equal(mmnav.load_cloud(bag, topic="/rear"), _as32(b))
    with pytest.raises(ValueError, match=r"has no topic '/points' \(topics: /chatter \(std_msgs/msg/String\), "
                                         r"/front \(sensor_msgs/msg/PointCloud2\), "
                                         r"/rear \(sensor_msgs/msg/PointCloud2\)\)"):
        mmnav.load_cloud(bag, topic="/points")
    with pytest.raises(ValueError, match=r"topic '/chatter' holds std_msgs/msg/String, "
                                         r"not sensor_msgs/msg/PointCloud2"):
        mmnav.load_cloud(bag, topic="/chatter")


def test_bag_without_a_cloud_topic(tmp_path: Path) -> None:
    string = ROS1.types["std_msgs/msg/String"](data="hi")
    bag = _write_bag(tmp_path, "ros1", {"/chatter": ("std_msgs/msg/String", [string])})
    with pytest.raises(ValueError, match=r"run\.bag': has no sensor_msgs/msg/PointCloud2 topic "
                                         r"\(topics: /chatter \(std_msgs/msg/String\)\)"):
        mmnav.load_cloud(bag)
    empty = _write_bag(tmp_path, "sqlite3", {})
    with pytest.raises(ValueError, match=r"run': has no .*PointCloud2 topic \(the bag holds no topics\)"):
        mmnav.load_cloud(empty)


# ---------------------------------------------------------------- bad messages


def _one_message_bag(tmp: Path, msg: Any) -> Path:
    return _write_bag(tmp, "mcap_file", {"/p": (PC2, [msg])})


def test_missing_z_field_names_the_fields(tmp_path: Path) -> None:
    fields = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("zz", 8, FLOAT32), ("intensity", 12, FLOAT32)]
    msg = _pointcloud2(ROS2, _points(5, 7), fields=_layout(FLOAT32, (0, 4, 8), 16))
    msg.fields = [ROS2.types["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=1)
                  for n, o, d in fields]
    with pytest.raises(ValueError, match=r"run\.mcap': message 0 on '/p': PointCloud2 has no field\(s\) \['z'\] "
                                         r"\(fields: \['x', 'y', 'zz', 'intensity'\]\)"):
        mmnav.load_cloud(_one_message_bag(tmp_path, msg))


def test_inconsistent_layouts_are_refused(tmp_path: Path) -> None:
    short = _pointcloud2(ROS2, _points(10, 8))
    short.data = short.data[:-1]
    outside = _pointcloud2(ROS2, _points(10, 8))
    outside.point_step = 10
    rows = _pointcloud2(ROS2, _points(12, 8).reshape(3, 4, 3))
    rows.row_step = 40
    odd = _pointcloud2(ROS2, _points(10, 8))
    odd.fields[1].datatype = 9
    cases = {
        "/short": (short, r"data holds 159 bytes, 1 x 10 points \(point_step 16, row_step 160\) need 160"),
        "/outside": (outside, r"field 'z' \(4 bytes at offset 8\) does not fit in point_step 10"),
        "/rows": (rows, r"row_step 40 is less than width 4 x point_step 16"),
        "/odd": (odd, r"field 'y' has datatype 9, not a PointField type"),
    }
    bag = _write_bag(tmp_path, "mcap_file", {t: (PC2, [m]) for t, (m, _) in cases.items()})
    for topic, (_, match) in cases.items():
        with pytest.raises(ValueError, match=rf"run\.mcap': message 0 on '{topic}': {match}"):
            mmnav.load_cloud(bag, topic=topic)


# ---------------------------------------------------------------- bad files


@pytest.mark.parametrize("storage", STORAGES)
def test_truncated_bag_is_a_value_error_naming_it_and_silent(tmp_path: Path, storage: str, capfd) -> None:
    msgs = _three_scans(_store(storage))[1]
    bag = _write_bag(tmp_path, storage, {"/p": (PC2, msgs)})
    data_file = bag if bag.is_file() else next(f for f in bag.iterdir() if f.name != "metadata.yaml")
    raw = data_file.read_bytes()
    capfd.readouterr()
    # sqlite reads a last page cut short as zeros, which may still be the whole bag
    cuts = (len(raw) // 2, 100) if storage == "sqlite3" else (len(raw) // 2, 100, len(raw) - 1)
    for cut in cuts:
        data_file.write_bytes(raw[:cut])
        with pytest.raises(ValueError, match=rf"cloud file '{bag}': is not a readable ROS bag \(.+\)"):
            mmnav.load_cloud(bag)
    assert capfd.readouterr() == ("", "")


def test_garbage_files_and_folders(tmp_path: Path, capfd) -> None:
    capfd.readouterr()
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\0" * 64)
    bad_meta = tmp_path / "badmeta"
    bad_meta.mkdir()
    (bad_meta / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 8}\n")
    no_db = tmp_path / "nodb"
    no_db.mkdir()
    (no_db / "metadata.yaml").write_text(": : not yaml [\n")
    for p in ("junk.bag", "junk.mcap", "badmeta", "nodb"):
        with pytest.raises(ValueError, match=rf"'{tmp_path / p}': is not a readable ROS bag"):
            mmnav.load_cloud(tmp_path / p)
    assert capfd.readouterr() == ("", "")


def test_missing_paths_and_plain_directories(tmp_path: Path) -> None:
    for name in ("none.bag", "none.mcap", "no_folder"):
        with pytest.raises(FileNotFoundError, match=r"cloud file not found"):
            mmnav.load_cloud(tmp_path / name)
    (tmp_path / "plain").mkdir()
    with pytest.raises(ValueError, match=r"plain': is a directory, not a file"):
        mmnav.load_cloud(tmp_path / "plain")


def test_bag_names_rosbags_cannot_tell_apart(tmp_path: Path) -> None:
    bag = _write_bag(tmp_path, "ros1", {"/p": (PC2, _three_scans(ROS1)[1])})
    upper = bag.rename(tmp_path / "RUN.BAG")
    with pytest.raises(ValueError, match=r"RUN\.BAG': rosbags reads a '\.bag' file only with the suffix in lower case"):
        mmnav.load_cloud(upper)
    folder = _write_bag(tmp_path, "sqlite3", {"/p": (PC2, _three_scans(ROS2)[1])})
    named = folder.rename(tmp_path / "folder.bag")
    with pytest.raises(ValueError, match=r"folder\.bag': is a ROS 2 bag folder named '\.bag'"):
        mmnav.load_cloud(named)


def test_topic_and_index_refused_for_other_formats(tmp_path: Path) -> None:
    p = tmp_path / "c.npy"
    np.save(p, np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"c\.npy': topic= and index= apply to ROS bags"):
        mmnav.load_cloud(p, topic="/p")
    with pytest.raises(ValueError, match=r"c\.npy': topic= and index= apply to ROS bags"):
        mmnav.load_cloud(p, index=0)


def test_good_and_bad_reads_print_nothing(tmp_path: Path, capfd) -> None:
    scans, msgs = _three_scans(ROS2)
    capfd.readouterr()
    bag = _write_bag(tmp_path, "mcap_file", {"/p": (PC2, msgs)})
    assert mmnav.load_cloud(bag).shape == (sum(len(s) for s in scans), 3)
    for kw in ({"topic": "/nope"}, {"index": 9}):
        with pytest.raises(ValueError):
            mmnav.load_cloud(bag, **kw)
    assert capfd.readouterr() == ("", "")


def test_memory_error_from_rosbags_is_a_value_error(tmp_path: Path, monkeypatch) -> None:
    """A corrupt record length makes rosbags ask for terabytes: a MemoryError, reported as a bad file."""
    bag = _write_bag(tmp_path, "mcap_file", {"/p": (PC2, _three_scans(ROS2)[1])})

    def boom(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(rosbags.highlevel, "AnyReader", boom)
    with pytest.raises(ValueError, match=r"run\.mcap': is not a readable ROS bag \(MemoryError: a length in it"):
        mmnav.load_cloud(bag)


def test_without_rosbags_installed_says_what_to_install(tmp_path: Path, monkeypatch) -> None:
    bag = _write_bag(tmp_path, "ros1", {"/p": (PC2, _three_scans(ROS1)[1])})
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(ValueError, match=r"run\.bag': reading ROS bags needs the 'rosbags' package: "
                                         r"pip install rosbags"):
        mmnav.load_cloud(bag)


# ---------------------------------------------------------------- Trajectory.to_rosbag


@pytest.fixture(scope="module")
def trajectory() -> mmnav.Trajectory:
    path = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 1.5, 0.2]])
    return mmnav.rollout(path, mmnav.RobotProfile.builtin("artaban"))


def _read_back(path: Path) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([path]) as r:
        for conn, t, raw in r.messages(connections=r.connections):
            out.setdefault(conn.topic, []).append((t, r.deserialize(raw, conn.msgtype)))
    return out


def _sec(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


@pytest.mark.parametrize("name", ["traj", "traj.mcap"])
def test_to_rosbag_round_trip(tmp_path: Path, trajectory: mmnav.Trajectory, name: str) -> None:
    out = tmp_path / name
    trajectory.to_rosbag(out, frame_id="odom", base_frame_id="base", stamp=12.25)
    assert out.is_file() == name.endswith(".mcap")
    assert [p.name for p in tmp_path.iterdir()] == [name]  # nothing left behind
    got = _read_back(out)
    assert sorted(got) == ["/mmnav/cmd_vel", "/mmnav/path"]
    (t_path, path_msg), = got["/mmnav/path"]
    assert t_path == 12_250_000_000 and path_msg.header.frame_id == "odom"
    poses = path_msg.poses
    assert len(poses) == len(trajectory)
    pos = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in poses])
    quat = np.array([[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w]
                     for p in poses])
    np.testing.assert_array_equal(pos, trajectory.position)
    np.testing.assert_array_equal(quat, trajectory.orientation)
    stamps = np.array([_sec(p.header.stamp) for p in poses])
    np.testing.assert_allclose(stamps, 12.25 + trajectory.t, atol=1e-9)
    cmds = got["/mmnav/cmd_vel"]
    assert len(cmds) == len(trajectory)
    assert {m.header.frame_id for _, m in cmds} == {"base"}
    lin = np.array([[m.twist.linear.x, m.twist.linear.y, m.twist.linear.z] for _, m in cmds])
    ang = np.array([[m.twist.angular.x, m.twist.angular.y, m.twist.angular.z] for _, m in cmds])
    np.testing.assert_array_equal(lin, trajectory.body_velocity)
    np.testing.assert_array_equal(ang[:, 2], trajectory.yaw_rate)
    assert not ang[:, :2].any()
    rec = np.array([t for t, _ in cmds]) * 1e-9
    np.testing.assert_allclose(rec, 12.25 + trajectory.t, atol=1e-9)
    np.testing.assert_allclose([_sec(m.header.stamp) for _, m in cmds], rec, atol=1e-9)


def test_to_rosbag_refuses_existing_and_bad_paths(tmp_path: Path, trajectory: mmnav.Trajectory) -> None:
    (tmp_path / "there").mkdir()
    (tmp_path / "there.mcap").write_bytes(b"keep")
    for name in ("there", "there.mcap"):
        with pytest.raises(ValueError, match=rf"rosbag '.*{name}' exists already"):
            trajectory.to_rosbag(tmp_path / name)
    assert (tmp_path / "there.mcap").read_bytes() == b"keep"
    with pytest.raises(ValueError, match=r"directory '.*no_dir' does not exist"):
        trajectory.to_rosbag(tmp_path / "no_dir" / "b")
    with pytest.raises(ValueError, match=r"stamp must be >= 0"):
        trajectory.to_rosbag(tmp_path / "neg", stamp=-1.0)
