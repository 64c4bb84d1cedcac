"""atheris target for :func:`mmnav.load_cloud` (all formats, Python side).

The .npy and text (.xyz/.txt/.csv) loaders are Python (mmnav.io on top of
numpy), so they are fuzzed here with coverage of ``mmnav.io`` and numpy's
``.npy`` format parser; .pcd and .ply go through the same entry point into
the C++ readers (whose own coverage-guided target is fuzz_cloud_io.cpp);
.las/.laz (laspy, lazrs) and .bag/.mcap (rosbags) go through mmnav.io's
header checks into those libraries.

The first input byte picks the extension, the rest is the file's content.
Contract: ``load_cloud`` returns a C-contiguous float64 (N, 3) array or
raises ValueError / FileNotFoundError.  Any other exception, a crash or a
hang is a finding.

Usage (tests/fuzz.sh runs it): ``python fuzz/fuzz_load_cloud.py CORPUS_DIR
-max_total_time=60``.
"""

from __future__ import annotations

import os
import sys
import tempfile

import atheris

with atheris.instrument_imports(include=["mmnav.io", "numpy.lib.format", "numpy.lib._format_impl"]):
    import numpy as np

    import mmnav
    import mmnav.io

EXTENSIONS = (".npy", ".xyz", ".txt", ".csv", ".pcd", ".ply", ".las", ".laz", ".bag", ".mcap")
_DIR = tempfile.mkdtemp(prefix="mmnav_atheris_")
_PATHS = [os.path.join(_DIR, "input" + ext) for ext in EXTENSIONS]


def test_one_input(data: bytes) -> None:
    if not data:
        return
    path = _PATHS[data[0] % len(EXTENSIONS)]
    with open(path, "wb") as f:
        f.write(data[1:])
    try:
        arr = mmnav.load_cloud(path)
    except (ValueError, FileNotFoundError):
        return
    if not (isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.ndim == 2 and arr.shape[1] == 3
            and arr.flags.c_contiguous):
        raise AssertionError(f"load_cloud returned {type(arr).__name__} {getattr(arr, 'dtype', None)} "
                             f"{getattr(arr, 'shape', None)} for {path}")


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
