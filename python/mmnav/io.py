"""Point cloud files in and out: ``load_cloud`` and ``save_cloud``.

Formats, chosen by the (case-insensitive) extension:

- ``.pcd`` (ascii, binary, binary_compressed) and ``.ply`` (ascii, binary):
  through PCL in the C++ core, which checks the header and body size first.
- ``.npy``: a numeric array of shape (N, 3) or (N, >=3), or a structured
  array with fields ``x``, ``y``, ``z``; object arrays are refused
  (``allow_pickle=False``).
- ``.xyz``, ``.txt``, ``.csv``: text with x y z in the first three columns,
  separated by whitespace or commas; ``#`` starts a comment; one header line
  (e.g. ``x,y,z``) may come first; further columns are ignored.

Coordinates come back exactly as stored (the file's frame, metres by
convention), as a C-contiguous float64 array of shape (N, 3).  Rows holding
NaN or Inf are kept; :func:`mmnav.build_map` drops and counts them.

Errors: a missing file raises ``FileNotFoundError``; anything else wrong
(a directory, an empty or truncated file, a malformed header, missing x/y/z,
too few columns, non-numeric text, an unsupported extension) raises
``ValueError`` whose message names the file and the problem.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Union

import numpy as np

from . import _core

PathLike = Union[str, "os.PathLike[str]"]

#: Extensions load_cloud understands.
CLOUD_EXTENSIONS = (".pcd", ".ply", ".npy", ".xyz", ".txt", ".csv")
_TEXT_EXTENSIONS = (".xyz", ".txt", ".csv")
_PCD_ENCODINGS = ("ascii", "binary", "binary_compressed")
_PRECISIONS = ("float32", "float64")
_SPLIT = re.compile(r"[,\s]+")


def _fail(path: str, what: str) -> ValueError:
    return ValueError(f"cloud file '{path}': {what}")


def _fspath(path: PathLike) -> str:
    """``os.fspath(path)``, refusing an embedded NUL (C++ would silently cut the name there)."""
    p = os.fspath(path)
    if isinstance(p, bytes):
        p = os.fsdecode(p)
    if "\0" in p:
        raise ValueError(f"cloud file path must not contain a NUL byte, got {p!r}")
    return p


def _check_input_file(path: str) -> str:
    """Existence and kind checks shared by every format; returns the extension."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"cloud file not found: '{path}'")
    if os.path.isdir(path):
        raise _fail(path, "is a directory, not a file")
    if not os.path.isfile(path):
        raise _fail(path, "is not a regular file")
    ext = Path(path).suffix.lower()
    if ext not in CLOUD_EXTENSIONS:
        raise _fail(path, f"unsupported extension '{ext}' (supported: {', '.join(CLOUD_EXTENSIONS)})")
    if os.path.getsize(path) == 0:
        raise _fail(path, "file is empty (0 bytes)")
    return ext


def load_cloud(path: PathLike) -> np.ndarray:
    """Load a point cloud file as a float64 array of shape (N, 3) [m].

    See the module docstring for the formats and errors.  A well-formed file
    holding zero points gives an array of shape (0, 3).
    """
    p = _fspath(path)
    ext = _check_input_file(p)
    if ext in (".pcd", ".ply"):
        return np.ascontiguousarray(_core.read_cloud(p), dtype=np.float64)
    if ext == ".npy":
        return _load_npy(p)
    return _load_text(p)


def _load_npy(path: str) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:  # object arrays, corrupt header
        raise _fail(path, f"not a readable numeric .npy array ({exc})") from None
    except (OSError, EOFError) as exc:  # truncated data, bad magic
        raise _fail(path, f"not a readable .npy file ({exc})") from None
    except Exception as exc:  # numpy's header parser also raises tokenize/syntax errors on a garbled header
        raise _fail(path, f"not a readable .npy file ({type(exc).__name__}: {exc})") from None
    if not isinstance(arr, np.ndarray):
        raise _fail(path, "holds several arrays (.npz?); save one (N, 3) array")
    if arr.dtype.names is not None:
        missing = [n for n in ("x", "y", "z") if n not in arr.dtype.names]
        if missing:
            raise _fail(path, f"structured array has no field(s) {missing} (fields: {list(arr.dtype.names)})")
        cols = [arr[n] for n in ("x", "y", "z")]
        if arr.ndim != 1 or any(c.ndim != 1 or c.dtype.kind not in "iuf" for c in cols):
            raise _fail(path, "structured array fields x, y, z must be numeric scalars in a 1-D array")
        return np.ascontiguousarray(np.stack(cols, axis=1), dtype=np.float64)
    if arr.dtype.kind not in "iuf":
        raise _fail(path, f"array dtype must be integer or float, got {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise _fail(path, f"array shape must be (N, 3) or (N, >=3), got {arr.shape}")
    return np.ascontiguousarray(arr[:, :3], dtype=np.float64)


def _parse_row(tokens: list[str]) -> list[float] | None:
    try:
        return [float(t) for t in tokens[:3]]
    except ValueError:
        return None


def _parse_table_fast(text: str) -> np.ndarray | None:
    """The common case in one vectorised conversion: no comments, the same
    number (>= 3) of numeric columns on every line, an optional header line.
    Returns None when the text is anything else (the caller then parses line
    by line and reports the first bad line)."""
    if "#" in text:
        return None
    lines = [ln for ln in text.replace(",", " ").splitlines() if ln.strip()]
    if not lines:
        return None
    counts = {len(ln.split()) for ln in lines[1:]} or {len(lines[0].split())}
    if len(counts) != 1:
        return None
    ncols = counts.pop()
    if ncols < 3:
        return None
    first = lines[0].split()
    if len(first) == ncols and _parse_row(first) is not None:
        body = lines
    elif len(lines) > 1 and _parse_row(first) is None and len(first) >= 3:
        body = lines[1:]  # a header line
    else:
        return None
    try:
        values = np.array(" ".join(body).split(), dtype=np.float64)
    except ValueError:  # a non-numeric value somewhere (perhaps in an extra column)
        return None
    return np.ascontiguousarray(values.reshape(len(body), ncols)[:, :3])


def _load_text(path: str) -> np.ndarray:
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError:
        raise _fail(path, "is not UTF-8 text (a binary file with a text extension?)") from None
    fast = _parse_table_fast(text)
    if fast is not None:
        return fast
    # Line by line: slower, but names the first bad line.
    rows: list[list[float]] = []
    first = True
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tokens = [t for t in _SPLIT.split(line) if t]
        if len(tokens) < 3:
            raise _fail(path, f"line {line_no} has {len(tokens)} column(s), x y z need 3: '{line[:60]}'")
        values = _parse_row(tokens)
        if values is None:
            if first:  # one header line of column names is allowed
                first = False
                continue
            raise _fail(path, f"line {line_no}: x y z must be numbers, got '{' '.join(tokens[:3])[:60]}'")
        first = False
        rows.append(values)
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def save_cloud(
    path: PathLike,
    points: np.ndarray,
    *,
    encoding: str = "binary_compressed",
    precision: str = "float64",
) -> None:
    """Write points, a numeric array of shape (N, 3) [m], by the extension.

    ``.pcd``: PCL's PCDWriter, ``encoding`` one of ascii, binary,
    binary_compressed.  ``.ply``: ``encoding`` ascii or binary (little endian).
    ``precision`` float64 (lossless, PCD ``F 8`` / PLY ``double``) or float32
    (the common PCL convention, ~7 significant digits: it loses millimetres
    at UTM-sized coordinates).  ``.npy``: float64.  ``.xyz``/``.txt``: space
    separated, ``.csv``: comma separated with an ``x,y,z`` header; both with
    17 significant digits, so they reload exactly.

    Raises ``ValueError`` for a bad array, option or extension, or a path
    that cannot be written.
    """
    p = _fspath(path)
    arr = np.asarray(points)
    if arr.dtype.kind not in "iuf" or arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must be a numeric array of shape (N, 3), got {arr.dtype} {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    ext = Path(p).suffix.lower()
    if ext not in CLOUD_EXTENSIONS:
        raise _fail(p, f"unsupported extension '{ext}' (supported: {', '.join(CLOUD_EXTENSIONS)})")
    if precision not in _PRECISIONS:
        raise ValueError(f"precision must be one of {_PRECISIONS}, got {precision!r}")
    prec = getattr(_core.CloudPrecision, precision)
    if ext == ".pcd":
        if encoding not in _PCD_ENCODINGS:
            raise ValueError(f"PCD encoding must be one of {_PCD_ENCODINGS}, got {encoding!r}")
        _core.write_pcd(p, arr, getattr(_core.PcdEncoding, encoding), prec)
        return
    if ext == ".ply":
        ply_encoding = "binary" if encoding == "binary_compressed" else encoding
        if ply_encoding not in ("ascii", "binary"):
            raise ValueError(f"PLY encoding must be 'ascii' or 'binary', got {encoding!r}")
        _core.write_ply(p, arr, ply_encoding == "binary", prec)
        return
    parent = os.path.dirname(p) or "."
    if not os.path.isdir(parent):
        raise _fail(p, f"cannot be written: directory '{parent}' does not exist")
    if os.path.isdir(p):
        raise _fail(p, "is a directory, not a file")
    if ext == ".npy":
        np.save(p, arr, allow_pickle=False)
    elif ext == ".csv":
        np.savetxt(p, arr, fmt="%.17g", delimiter=",", header="x,y,z", comments="")
    else:  # the comment line keeps an empty cloud's file non-empty, so it loads back
        np.savetxt(p, arr, fmt="%.17g", delimiter=" ", header="x y z [m]", comments="# ")
