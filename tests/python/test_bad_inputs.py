"""The bad-input catalogue (docs/errors.md): every public entry point, fed
malformed input, answers with a documented exception (ValueError,
FileNotFoundError) whose message names the input, or with a status; never a
crash, a hang, another exception type or a silently wrong result.

Cases already covered by the owners' tests (test_io.py, test_map_core.py,
test_robot.py, test_controller.py, test_trajectory.py, ...) are listed in
docs/errors.md with those tests; this file adds the missing ones and the
regression tests of the crashes the fuzzers found (``test_regression_*``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mmnav

FUZZ_CORPUS = Path(__file__).resolve().parents[2] / "fuzz" / "corpus"


# ---------------------------------------------------------------- fuzzer regressions


def test_regression_npy_garbled_header_is_value_error(tmp_path: Path) -> None:
    # Found by fuzz/fuzz_load_cloud.py (atheris): a .npy header dict cut
    # mid-tuple made numpy's header parser raise tokenize.TokenError, which
    # escaped load_cloud as an undocumented exception type.
    header = b"{'descr': '<f7', 'for3, 3), }"
    header = header + b" " * (117 - len(header)) + b"\n"
    data = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + b"\x00" * 72
    path = tmp_path / "garbled.npy"
    path.write_bytes(data)
    with pytest.raises(ValueError, match=r"garbled\.npy.*not a readable \.npy file"):
        mmnav.load_cloud(path)
