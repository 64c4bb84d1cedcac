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
    for sub in ("pcd", "ply", "npy", "xyz"):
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


if __name__ == "__main__":
    main()
