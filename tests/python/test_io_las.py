"""load_cloud on LAS and LAZ files written here with laspy: coordinates are
the scaled integers X * scale + offset in float64, exact at UTM offsets.
Last, edge cases of the other formats: a PCD/PLY header with non-UTF-8 bytes (a ValueError,
not UnicodeDecodeError) and float32 signalling NaNs in .npy (NaN, without a RuntimeWarning)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import mmnav

try:
    import laspy
except ImportError:
    laspy = None
needs_laspy = pytest.mark.skipif(laspy is None, reason="laspy is not installed")

SCALES = np.array([0.001, 0.001, 0.001])
OFFSETS = np.array([500000.0, 5000000.0, 100.0])


def _write_las(path: Path, n: int = 2000, point_format: int = 1, version: str = "1.2", seed: int = 0) -> np.ndarray:
    """Random integer coordinates around the UTM offset; returns X*scale+offset (N, 3) float64 [m]."""
    rng = np.random.default_rng(seed)
    ints = rng.integers(-2_000_000_000, 2_000_000_000, size=(n, 3), dtype=np.int64).astype(np.int32)
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = SCALES
    header.offsets = OFFSETS
    las = laspy.LasData(header)
    las.X, las.Y, las.Z = ints[:, 0], ints[:, 1], ints[:, 2]
    las.intensity = rng.integers(0, 65535, n).astype(np.uint16)
    las.write(str(path))
    return ints.astype(np.float64) * SCALES + OFFSETS


@needs_laspy
@pytest.mark.parametrize(("ext", "point_format", "version"),
                         [(".las", 0, "1.2"), (".las", 1, "1.2"), (".laz", 1, "1.2"), (".laz", 0, "1.2"),
                          (".las", 6, "1.4"), (".laz", 6, "1.4"), (".laz", 7, "1.4")])
def test_round_trip_is_exact_in_float64(tmp_path: Path, ext: str, point_format: int, version: str) -> None:
    p = tmp_path / f"cloud{ext}"
    want = _write_las(p, point_format=point_format, version=version)
    got = mmnav.load_cloud(p)
    assert got.dtype == np.float64 and got.flags.c_contiguous and got.shape == want.shape
    np.testing.assert_array_equal(got, want)
    ref = laspy.read(str(p))
    np.testing.assert_array_equal(got, np.column_stack([np.asarray(ref.x), np.asarray(ref.y), np.asarray(ref.z)]))
    # millimetres survive at UTM size: float32 could not hold these
    assert np.abs(got[:, 1] - 5.0e6).max() > 1.0e6 and not np.array_equal(got, got.astype(np.float32))


@needs_laspy
def test_upper_case_extension_and_empty_cloud(tmp_path: Path) -> None:
    p = tmp_path / "CLOUD.LAZ"
    _write_las(p, n=0)
    got = mmnav.load_cloud(p)
    assert got.shape == (0, 3) and got.dtype == np.float64


@needs_laspy
@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_truncated_files_are_refused_silently(tmp_path: Path, ext: str, capfd) -> None:
    p = tmp_path / f"t{ext}"
    _write_las(p, n=5000)
    raw = p.read_bytes()
    capfd.readouterr()
    for cut in (len(raw) // 2, len(raw) - 1, 300, 100, 4):
        p.write_bytes(raw[:cut])
        with pytest.raises(ValueError, match=rf"cloud file '{p}': "):
            mmnav.load_cloud(p)
    assert capfd.readouterr() == ("", "")


@needs_laspy
def test_truncated_las_names_the_sizes(tmp_path: Path) -> None:
    p = tmp_path / "t.las"
    _write_las(p, n=100, point_format=1)  # 28-byte records
    raw = p.read_bytes()
    p.write_bytes(raw[:-28])
    with pytest.raises(ValueError, match=rf"t\.las': is truncated: 100 points of 28 bytes from byte \d+ "
                                         rf"need {len(raw)} bytes, the file has {len(raw) - 28}"):
        mmnav.load_cloud(p)


@needs_laspy
def test_bad_headers(tmp_path: Path, capfd) -> None:
    good = tmp_path / "g.las"
    _write_las(good, n=10)
    raw = bytearray(good.read_bytes())
    capfd.readouterr()
    cases = {
        "magic.las": b"LASX" + bytes(raw[4:]),
        "text.las": b"x y z\n1 2 3\n" * 40,
        "format.las": bytes(raw[:104]) + b"\x63" + bytes(raw[105:]),  # point data format 99
        "version.las": bytes(raw[:24]) + b"\x07\x09" + bytes(raw[26:]),  # LAS 7.9
        "lazmagic.laz": b"LASF" + b"\xff" * 400,
    }
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(ValueError, match=rf"cloud file '{p}': "):
            mmnav.load_cloud(p)
    assert capfd.readouterr() == ("", "")


@needs_laspy
def test_missing_file_and_missing_laspy(tmp_path: Path, monkeypatch) -> None:
    with pytest.raises(FileNotFoundError, match="not found"):
        mmnav.load_cloud(tmp_path / "none.laz")
    p = tmp_path / "c.las"
    _write_las(p, n=5)
    monkeypatch.setitem(sys.modules, "laspy", None)
    with pytest.raises(ValueError, match=r"c\.las': reading LAS/LAZ needs the 'laspy' package .*pip install"):
        mmnav.load_cloud(p)


@needs_laspy
@pytest.mark.parametrize(("ext", "point_format", "version"),
                         [(".las", 1, "1.2"), (".laz", 1, "1.2"), (".laz", 6, "1.4")])
def test_header_point_count_beyond_the_data(tmp_path: Path, ext: str, point_format: int, version: str) -> None:
    """A count of 2^32 - 1 (2^62 in LAS 1.4) must be refused quickly, without allocating for it."""
    p = tmp_path / f"big{ext}"
    _write_las(p, n=3000, point_format=point_format, version=version)
    raw = bytearray(p.read_bytes())
    if version == "1.2":
        raw[107:111] = (2**32 - 1).to_bytes(4, "little")
    else:
        raw[247:255] = (2**62).to_bytes(8, "little")
    p.write_bytes(bytes(raw))
    match = r"is truncated: \d+ points of \d+ bytes" if ext == ".las" else r"is not a readable LAS/LAZ file"
    with pytest.raises(ValueError, match=rf"big{ext}': {match}"):
        mmnav.load_cloud(p)


@needs_laspy
def test_vlr_count_beyond_the_header_is_refused(tmp_path: Path) -> None:
    """laspy loops over the header's VLR count: 2^32 - 1 of them must be caught before it reads."""
    p = tmp_path / "v.las"
    _write_las(p, n=10)
    raw = bytearray(p.read_bytes())
    raw[100:104] = (2**32 - 1).to_bytes(4, "little")
    p.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"v\.las': header is corrupt: 4294967295 VLRs do not fit in the 0 bytes"):
        mmnav.load_cloud(p)


@needs_laspy
def test_corrupt_laz_chunk_table_is_refused_before_lazrs_reads_it(tmp_path: Path, capfd) -> None:
    """lazrs reserves the chunk table's chunk count up front and aborts the process when that fails."""
    p = tmp_path / "c.laz"
    _write_las(p, n=3000)
    raw = bytearray(p.read_bytes())
    data = int.from_bytes(raw[96:100], "little")
    table = int.from_bytes(raw[data:data + 8], "little")
    capfd.readouterr()
    huge = bytearray(raw)
    huge[table + 4:table + 8] = (2**32 - 1).to_bytes(4, "little")
    p.write_bytes(bytes(huge))
    with pytest.raises(ValueError, match=r"c\.laz': LAZ chunk table is corrupt: 4294967295 chunks cannot fit"):
        mmnav.load_cloud(p)
    beyond = bytearray(raw)
    beyond[data:data + 8] = (len(raw) + 100).to_bytes(8, "little")
    p.write_bytes(bytes(beyond))
    with pytest.raises(ValueError, match=rf"c\.laz': is truncated: the LAZ chunk table at byte {len(raw) + 100}"):
        mmnav.load_cloud(p)
    assert capfd.readouterr() == ("", "")


@needs_laspy
def test_library_exceptions_become_value_errors(tmp_path: Path, monkeypatch) -> None:
    """A MemoryError (a corrupt length) and a Rust panic in lazrs (pyo3's PanicException, a
    BaseException) come back as the ValueError naming the file."""
    p = tmp_path / "m.laz"
    _write_las(p, n=10)
    panic = type("PanicException", (BaseException,), {})
    for exc, match in ((MemoryError(), r"MemoryError: a length in it asks for more memory"),
                       (panic("capacity overflow"), r"PanicException: capacity overflow")):
        def boom(*args, exc=exc, **kwargs):
            raise exc
        monkeypatch.setattr(laspy, "open", boom)
        with pytest.raises(ValueError, match=rf"m\.laz': is not a readable LAS/LAZ file \({match}"):
            mmnav.load_cloud(p)


# ---------------------------------------------------------------- other formats: edge cases found here


def test_non_utf8_header_bytes_give_a_value_error(tmp_path: Path) -> None:
    """The core's message quotes the header's bytes; they come back escaped, not as UnicodeDecodeError."""
    head = (b"VERSION 0.7\nFIELDS x y %s\nSIZE 4 4 4\nTYPE F F %s\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
            b"DATA ascii\n1 2 3\n")
    ply = (b"ply\nformat ascii 1.0\ncomment \xff\xfe\nelement vertex 1\nproperty float x\nproperty float y\n"
           b"property float \xff\nend_header\n1 2 3\n")
    cases = {"f.pcd": (head % (b"\xff", b"F"), r"PCD has no 'z' field \(FIELDS x y \\xff\)"),
             "t.pcd": (head % (b"z\xc0", b"F\xfe"), r"PCD header line 4: TYPE of field 'z\\xc0' must be F, I or U"),
             "p.ply": (ply, r"PLY vertex element has no 'z' property")}
    for name, (data, match) in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(ValueError, match=rf"^cloud file '{p}': {match}"):
            mmnav.load_cloud(p)


def test_float32_signalling_nan_in_npy_loads_as_nan_silently(tmp_path: Path, capfd) -> None:
    pts = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], dtype=np.float32)
    pts.view(np.uint32)[1, 2] = 0x7F800001  # signalling NaN
    p = tmp_path / "s.npy"
    np.save(p, pts)
    got = mmnav.load_cloud(p)  # filterwarnings=error: a RuntimeWarning would fail here
    assert got[0].tolist() == [1.0, 2.0, 3.0] and got[1, :2].tolist() == [4.0, 5.0] and np.isnan(got[1, 2])
    rec = np.zeros(2, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    rec["z"].view(np.uint32)[0] = 0x7F800001
    np.save(p, rec)
    assert np.isnan(mmnav.load_cloud(p)[0, 2])
    assert capfd.readouterr() == ("", "")
