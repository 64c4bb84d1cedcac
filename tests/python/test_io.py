"""Cloud loaders and writers: round trips for every format and a catalogue of bad input.

Real files: ``grid_map/input_cloud.pcd`` (ANYbotics grid_map, BSD-3; binary PCD
with a 4-byte ``_`` padding field) and ``isprs_terrain/samp11-utm.pcd``
(PointCloudLibrary/data, ISPRS filter test, BSD-3; binary_compressed PCD).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest

import mmnav
from mmnav import io as mio

DATA = Path(__file__).resolve().parents[1] / "data"


def _cloud(n: int = 257, seed: int = 0, offset: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(scale=20.0, size=(n, 3)) + offset


def _as_f32(a: np.ndarray) -> np.ndarray:
    return a.astype(np.float32).astype(np.float64)


# ---------------------------------------------------------------- round trips


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_pcd_round_trip_all_encodings(tmp_path: Path, encoding: str, precision: str) -> None:
    # UTM-sized coordinates: float64 must come back bit-exact, float32 as float32 rounds them.
    pts = _cloud(offset=5.4e6)
    path = tmp_path / f"c_{encoding}_{precision}.pcd"
    mmnav.save_cloud(path, pts, encoding=encoding, precision=precision)
    header = path.read_bytes()[:400]
    assert f"DATA {encoding}\n".encode() in header
    assert (b"SIZE 8 8 8" if precision == "float64" else b"SIZE 4 4 4") in header
    back = mmnav.load_cloud(path)
    assert back.dtype == np.float64 and back.shape == pts.shape and back.flags.c_contiguous
    expected = pts if precision == "float64" else _as_f32(pts)
    np.testing.assert_array_equal(back, expected)


@pytest.mark.parametrize("encoding", ["ascii", "binary"])
@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_ply_round_trip(tmp_path: Path, encoding: str, precision: str) -> None:
    pts = _cloud(seed=1)
    path = tmp_path / "c.ply"
    mmnav.save_cloud(path, pts, encoding=encoding, precision=precision)
    back = mmnav.load_cloud(path)
    np.testing.assert_array_equal(back, pts if precision == "float64" else _as_f32(pts))


@pytest.mark.parametrize("ext", [".npy", ".xyz", ".txt", ".csv", ".PCD", ".Ply"])
def test_other_formats_round_trip_exactly(tmp_path: Path, ext: str) -> None:
    pts = _cloud(seed=2, offset=4.9e5)
    path = tmp_path / f"c{ext}"
    mmnav.save_cloud(path, pts)
    np.testing.assert_array_equal(mmnav.load_cloud(path), pts)


def test_empty_cloud_round_trips(tmp_path: Path) -> None:
    for name in ("e.pcd", "e.ply", "e.npy"):
        mmnav.save_cloud(tmp_path / name, np.zeros((0, 3)))
        assert mmnav.load_cloud(tmp_path / name).shape == (0, 3)


def test_nan_rows_are_kept_in_every_format(tmp_path: Path) -> None:
    pts = _cloud(n=20, seed=3)
    pts[4] = np.nan
    pts[7, 2] = np.inf
    for name, kw in [
        ("n.pcd", {"encoding": "ascii"}),
        ("n2.pcd", {"encoding": "binary"}),
        ("n3.pcd", {"encoding": "binary_compressed"}),
        ("n.ply", {"encoding": "ascii"}),
        ("n2.ply", {"encoding": "binary"}),
        ("n.npy", {}),
        ("n.xyz", {}),
        ("n.csv", {}),
    ]:
        mmnav.save_cloud(tmp_path / name, pts, **kw)
        back = mmnav.load_cloud(tmp_path / name)
        np.testing.assert_array_equal(back, pts, err_msg=name)


def test_reads_real_pcd_files() -> None:
    # ANYbotics grid_map: binary PCD, fields "x y z _" (a 4-byte padding field).
    grid = mmnav.load_cloud(DATA / "grid_map" / "input_cloud.pcd")
    assert grid.shape == (56423, 3) and np.isfinite(grid).all()
    assert grid[:, 2].std() < 0.5  # nearly flat ground, as the data README says
    # ISPRS samp11 (PCL data): binary_compressed float32 UTM coordinates; the
    # reference ground is a subset of the full cloud.
    full = mmnav.load_cloud(DATA / "isprs_terrain" / "samp11-utm.pcd")
    ground = mmnav.load_cloud(DATA / "isprs_terrain" / "samp11-utm-ground.pcd")
    assert full.shape == (38010, 3) and ground.shape == (21786, 3)
    assert 4e5 < full[:, 0].min() and full[:, 1].max() < 6e6
    rows = {tuple(r) for r in full}
    assert all(tuple(r) in rows for r in ground[::97])


def test_hand_written_pcd_variants(tmp_path: Path) -> None:
    """Fields in any order with extra fields, integer x/y/z, an organised
    cloud (HEIGHT 2), comments, CRLF line ends, no COUNT/VIEWPOINT lines."""
    p = tmp_path / "v.pcd"
    p.write_text(
        "# hand written\r\nVERSION .7\r\nFIELDS intensity z y x\r\nSIZE 4 4 4 4\r\nTYPE U F F F\r\n"
        "WIDTH 2\r\nHEIGHT 2\r\nPOINTS 4\r\nDATA ascii\r\n"
        "7 3 2 1\r\n8 6 5 4\r\n9 nan 8 7\r\n10 12 11 10\r\n"
    )
    np.testing.assert_array_equal(
        mmnav.load_cloud(p), [[1, 2, 3], [4, 5, 6], [7, 8, np.nan], [10, 11, 12]]
    )
    q = tmp_path / "i.pcd"
    body = struct.pack("<3h", -1, 2, 300) + struct.pack("<3h", 4, -5, 6)
    q.write_bytes(b"FIELDS x y z\nSIZE 2 2 2\nTYPE I I I\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n" + body)
    np.testing.assert_array_equal(mmnav.load_cloud(q), [[-1, 2, 300], [4, -5, 6]])


def test_ply_with_faces_and_extra_properties(tmp_path: Path) -> None:
    p = tmp_path / "mesh.ply"
    p.write_text(
        "ply\nformat ascii 1.0\ncomment a triangle\nelement vertex 3\n"
        "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0 255\n1 0 0 10\n0 1 0.5 0\n3 0 1 2\n"
    )
    np.testing.assert_array_equal(mmnav.load_cloud(p), [[0, 0, 0], [1, 0, 0], [0, 1, 0.5]])


def test_text_formats_comments_header_and_extra_columns(tmp_path: Path) -> None:
    p = tmp_path / "pts.csv"
    p.write_text("# exported\nx, y, z, label\n1, 2, 3, ground\n\n4,5,6,tree # a comment\n")
    np.testing.assert_array_equal(mmnav.load_cloud(p), [[1, 2, 3], [4, 5, 6]])
    q = tmp_path / "pts.xyz"
    q.write_text("1 2 3 0.5\n4\t5  6 0.7\n")
    np.testing.assert_array_equal(mmnav.load_cloud(q), [[1, 2, 3], [4, 5, 6]])


def test_npy_accepts_wider_and_structured_arrays(tmp_path: Path) -> None:
    wide = np.arange(20, dtype=np.float32).reshape(5, 4)
    np.save(tmp_path / "w.npy", wide)
    np.testing.assert_array_equal(mmnav.load_cloud(tmp_path / "w.npy"), wide[:, :3])
    rec = np.zeros(3, dtype=[("i", "u1"), ("x", "f4"), ("y", "f8"), ("z", "i4")])
    rec["x"], rec["y"], rec["z"] = [1, 2, 3], [4, 5, 6], [7, 8, 9]
    np.save(tmp_path / "r.npy", rec)
    np.testing.assert_array_equal(mmnav.load_cloud(tmp_path / "r.npy"), [[1, 4, 7], [2, 5, 8], [3, 6, 9]])


# ---------------------------------------------------------------- bad input


def test_missing_file_is_file_not_found(tmp_path: Path) -> None:
    for ext in mio.CLOUD_EXTENSIONS:
        with pytest.raises(FileNotFoundError, match="not found"):
            mmnav.load_cloud(tmp_path / f"nothing{ext}")
    with pytest.raises(FileNotFoundError):
        mmnav._core.read_pcd(str(tmp_path / "nothing.pcd"))


def test_directory_instead_of_file(tmp_path: Path) -> None:
    d = tmp_path / "cloud.pcd"
    d.mkdir()
    with pytest.raises(ValueError, match="cloud.pcd.*is a directory"):
        mmnav.load_cloud(d)
    with pytest.raises(ValueError, match="is a directory"):
        mmnav._core.read_pcd(str(d))


@pytest.mark.parametrize("ext", mio.CLOUD_EXTENSIONS)
def test_empty_file(tmp_path: Path, ext: str) -> None:
    p = tmp_path / f"empty{ext}"
    p.write_bytes(b"")
    with pytest.raises(ValueError, match=f"empty{ext}.*empty"):
        mmnav.load_cloud(p)


def test_unsupported_extension(tmp_path: Path) -> None:
    p = tmp_path / "cloud.e57"
    p.write_bytes(b"ASTM-E57")
    with pytest.raises(ValueError, match=r"cloud\.e57.*unsupported extension '\.e57'"):
        mmnav.load_cloud(p)
    with pytest.raises(ValueError, match="unsupported extension"):
        mmnav.save_cloud(tmp_path / "out.obj", np.zeros((1, 3)))


def _data_end(raw: bytes, n: int, record: int) -> int:
    return raw.index(b"\n", raw.index(b"DATA ")) + 1 + n * record


@pytest.mark.parametrize("encoding", ["binary", "binary_compressed"])
def test_truncated_binary_pcd_always_refused(tmp_path: Path, encoding: str) -> None:
    pts = _cloud(n=40, seed=4)
    src = tmp_path / "src.pcd"
    mmnav.save_cloud(src, pts, encoding=encoding)
    raw = src.read_bytes()
    # PCL pads its binary files to a page; only the real data matters.
    start = raw.index(b"\n", raw.index(b"DATA ")) + 1
    if encoding == "binary":
        end = start + pts.size * 8
    else:
        end = start + 8 + struct.unpack("<I", raw[start : start + 4])[0]
    cut = tmp_path / "cut.pcd"
    for length in range(1, end, 3):
        cut.write_bytes(raw[:length])
        with pytest.raises(ValueError, match="cut.pcd"):
            mmnav.load_cloud(cut)
    cut.write_bytes(raw[:end])
    np.testing.assert_array_equal(mmnav.load_cloud(cut), pts)


def test_truncated_binary_ply_always_refused(tmp_path: Path) -> None:
    pts = _cloud(n=40, seed=5)
    src = tmp_path / "src.ply"
    mmnav.save_cloud(src, pts, encoding="binary")
    raw = src.read_bytes()
    cut = tmp_path / "cut.ply"
    for length in range(1, len(raw), 3):
        cut.write_bytes(raw[:length])
        with pytest.raises(ValueError, match="cut.ply"):
            mmnav.load_cloud(cut)


def test_truncated_ascii_pcd_refused(tmp_path: Path) -> None:
    p = tmp_path / "a.pcd"
    mmnav.save_cloud(p, _cloud(n=10, seed=6), encoding="ascii")
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:-3]))
    with pytest.raises(ValueError, match=r"7 lines, the header declares POINTS 10"):
        mmnav.load_cloud(p)


def test_corrupt_bytes_never_crash(tmp_path: Path) -> None:
    """Random byte corruption of binary/compressed PCD and binary PLY: each
    load either raises ValueError or returns an (N, 3) float64 array (a
    flipped mantissa bit is undetectable), and never crashes the process."""
    rng = np.random.default_rng(7)
    pts = _cloud(n=64, seed=7)
    for name, kw in [("b.pcd", {"encoding": "binary"}), ("c.pcd", {"encoding": "binary_compressed"}), ("b.ply", {})]:
        src = tmp_path / name
        mmnav.save_cloud(src, pts, **kw)
        raw = src.read_bytes()
        bad = tmp_path / f"bad_{name}"
        for _ in range(150):
            b = bytearray(raw)
            for i in rng.integers(0, len(b), size=rng.integers(1, 5)):
                b[i] = rng.integers(0, 256)
            bad.write_bytes(bytes(b))
            try:
                out = mmnav.load_cloud(bad)
            except ValueError as exc:
                assert f"bad_{name}" in str(exc)
            else:
                assert out.dtype == np.float64 and out.ndim == 2 and out.shape[1] == 3


HEADER = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n"
BODY = "1 2 3\n4 5 6\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("hello world\n", "unknown PCD header keyword 'hello'.*is this a PCD file"),
        (HEADER.replace("DATA ascii\n", ""), "no DATA line"),
        (HEADER.replace("SIZE 4 4 4", "SIZE 4 4") + BODY, "SIZE has 2 entries but FIELDS has 3"),
        (HEADER.replace("SIZE 4 4 4", "SIZE 4 4 3") + BODY, "SIZE of field 'z' must be 1, 2, 4 or 8"),
        (HEADER.replace("TYPE F F F", "TYPE F F Q") + BODY, "TYPE of field 'z' must be F, I or U"),
        (HEADER.replace("SIZE 4 4 4", "SIZE 4 4 2") + BODY, "'z' has TYPE F but SIZE 2"),
        (HEADER.replace("POINTS 2", "POINTS 3") + BODY, r"WIDTH\*HEIGHT = 2\*1 does not equal POINTS = 3"),
        (HEADER.replace("WIDTH 2", "WIDTH -2") + BODY, "WIDTH must be one non-negative integer"),
        (HEADER.replace("ascii", "zip") + BODY, "DATA must be ascii, binary or binary_compressed, got 'zip'"),
        (HEADER.replace("FIELDS x y z", "FIELDS x y q") + BODY, r"no 'z' field \(FIELDS x y q\)"),
        (HEADER.replace("FIELDS x y z", "FIELDS x y y") + BODY, "field 'y' appears twice"),
        (HEADER.replace("COUNT 1 1 1", "COUNT 1 1 2") + BODY, "'z' must have COUNT 1"),
        (HEADER + "1 2\n4 5 6\n", "data line 1 has 2 values, the header declares 3"),
        (HEADER + "1 2 three\n4 5 6\n", "data line 1: z value 'three' is not a number"),
        (HEADER + BODY + "7 8 9\n", "more lines than the declared POINTS 2"),
        (HEADER.replace("DATA ascii", "DATA binary") + "\x00" * 10, "binary data is truncated: 2 points of 12 bytes"),
        (HEADER.replace("DATA ascii", "DATA binary_compressed") + "\x05\x00", "no room for its 8-byte size block"),
    ],
)
def test_bad_pcd_catalogue(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.pcd"
    p.write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError, match="cloud file '.*bad.pcd': .*" + match):
        mmnav.load_cloud(p)


def test_binary_compressed_size_block_mismatch(tmp_path: Path) -> None:
    p = tmp_path / "c.pcd"
    header = HEADER.replace("DATA ascii", "DATA binary_compressed").encode()
    p.write_bytes(header + struct.pack("<II", 10, 99) + b"\x00" * 10)
    with pytest.raises(ValueError, match="says 99 uncompressed bytes, but POINTS and the fields need 24"):
        mmnav.load_cloud(p)
    p.write_bytes(header + struct.pack("<II", 5000, 24) + b"\x00" * 10)
    with pytest.raises(ValueError, match="block says 5000 compressed bytes, the file has 10"):
        mmnav.load_cloud(p)


PLY = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("plx\n" + PLY[4:] + "1 2 3\n4 5 6\n", "starts with 'ply'"),
        (PLY.replace("ascii", "utf8") + "1 2 3\n4 5 6\n", "format must be ascii"),
        (PLY.replace("end_header\n", ""), "no end_header"),
        (PLY.replace("property float y\n", "") + "1 3\n4 6\n", "vertex element has no 'y' property"),
        (PLY.replace("property float x", "property quad x") + "1 2 3\n4 5 6\n", "unknown property type 'quad'"),
        (PLY.replace("vertex", "point") + "1 2 3\n4 5 6\n", "no 'vertex' element"),
        (PLY + "1 2 3\n", "1 vertex lines, the header declares 2"),
        (PLY + "1 2 3\n4 five 6\n", "vertex 1: y value 'five' is not a number"),
        (PLY + "1 2 3\n4 5\n", "vertex 1 has 2 values, the header declares 3"),
        (PLY.replace("ascii", "binary_little_endian") + "\x00" * 20, "binary data is truncated: 2 vertices need 24"),
    ],
)
def test_bad_ply_catalogue(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.ply"
    p.write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError, match="cloud file '.*bad.ply': .*" + match):
        mmnav.load_cloud(p)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("1 2\n3 4\n", "line 1 has 2 column"),
        ("1 2 3\n4 5\n", "line 2 has 2 column"),
        ("x y z\n1 2 3\n4 five 6\n", "line 3: x y z must be numbers, got '4 five 6'"),
        ("a b c\nd e f\n", "line 2: x y z must be numbers"),
        ("1,2,3\n4;5;6\n", "line 2 has 1 column"),
    ],
)
def test_bad_text_catalogue(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.xyz"
    p.write_text(text)
    with pytest.raises(ValueError, match="bad.xyz.*" + match):
        mmnav.load_cloud(p)


def test_binary_file_with_text_extension(tmp_path: Path) -> None:
    p = tmp_path / "bin.txt"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ValueError, match=r"bin\.txt"):
        mmnav.load_cloud(p)


@pytest.mark.parametrize(
    ("array", "match"),
    [
        (np.array([[1, "a", None]], dtype=object), "not a readable numeric .npy array"),
        (np.zeros((4, 2)), r"shape must be \(N, 3\) or \(N, >=3\), got \(4, 2\)"),
        (np.zeros(6), r"got \(6,\)"),
        (np.zeros((2, 3), dtype=complex), "dtype must be integer or float, got complex128"),
        (np.zeros((2, 3), dtype=bool), "dtype must be integer or float, got bool"),
        (np.zeros(2, dtype=[("x", "f4"), ("y", "f4")]), r"no field\(s\) \['z'\]"),
    ],
)
def test_bad_npy_catalogue(tmp_path: Path, array: np.ndarray, match: str) -> None:
    p = tmp_path / "bad.npy"
    np.save(p, array, allow_pickle=True)
    with pytest.raises(ValueError, match="bad.npy.*" + match):
        mmnav.load_cloud(p)


def test_truncated_npy(tmp_path: Path) -> None:
    p = tmp_path / "t.npy"
    np.save(p, np.zeros((100, 3)))
    p.write_bytes(p.read_bytes()[:300])
    with pytest.raises(ValueError, match=r"t\.npy"):
        mmnav.load_cloud(p)
    p.write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(ValueError, match=r"t\.npy"):
        mmnav.load_cloud(p)


def test_save_cloud_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"shape \(N, 3\), got float64 \(3, 2\)"):
        mmnav.save_cloud(tmp_path / "a.pcd", np.zeros((3, 2)))
    with pytest.raises(ValueError, match="PCD encoding must be one of"):
        mmnav.save_cloud(tmp_path / "a.pcd", np.zeros((3, 3)), encoding="zip")
    with pytest.raises(ValueError, match="precision must be one of"):
        mmnav.save_cloud(tmp_path / "a.pcd", np.zeros((3, 3)), precision="half")
    for name in ("a.pcd", "a.ply", "a.xyz"):
        with pytest.raises(ValueError, match="directory .* does not exist"):
            mmnav.save_cloud(tmp_path / "no_such_dir" / name, np.zeros((3, 3)))
    assert not os.path.exists(tmp_path / "no_such_dir")


# ---------------------------------------------------------------- property: any float64 survives a round trip

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

_LOSSLESS = [
    ("c.pcd", {"encoding": "ascii"}),
    ("c.pcd", {"encoding": "binary"}),
    ("c.pcd", {"encoding": "binary_compressed"}),
    ("c.ply", {"encoding": "ascii"}),
    ("c.ply", {"encoding": "binary"}),
    ("c.npy", {}),
    ("c.xyz", {}),
    ("c.csv", {}),
]


@settings(max_examples=80, deadline=None)
@given(
    pts=arrays(np.float64, st.tuples(st.integers(0, 40), st.just(3)),
               elements=st.floats(allow_nan=True, allow_infinity=True, width=64)),
    which=st.integers(0, len(_LOSSLESS) - 1),
)
def test_float64_round_trip_is_exact(tmp_path_factory: pytest.TempPathFactory, pts: np.ndarray, which: int) -> None:
    """NaN, +-inf, subnormals, +-1e308: float64 storage gives every value back bit for bit
    (up to the sign of zero and NaN payloads)."""
    name, kw = _LOSSLESS[which]
    path = tmp_path_factory.mktemp("rt") / name
    mmnav.save_cloud(path, pts, **kw)
    back = mmnav.load_cloud(path)
    assert back.shape == pts.shape
    np.testing.assert_array_equal(back, pts, err_msg=f"{name} {kw}")
