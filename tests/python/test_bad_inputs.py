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


# ---------------------------------------------------------------- probe regressions (found by hand-written probes)


def test_regression_nul_in_cloud_path_is_value_error(tmp_path: Path) -> None:
    # The C++ writer took the name up to the NUL: save_cloud("a\0.pcd") silently
    # wrote a file called "a" and returned as if it had written "a\0.pcd".
    pts = np.zeros((3, 3))
    with pytest.raises(ValueError, match="NUL byte"):
        mmnav.save_cloud(str(tmp_path / "a\0.pcd"), pts)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="NUL byte"):
        mmnav.load_cloud(str(tmp_path / "a\0.pcd"))


def test_regression_robot_yaml_directory_binary_and_bad_base(tmp_path: Path) -> None:
    # These escaped from_yaml as IsADirectoryError, a path-less UnicodeDecodeError
    # and a pybind11 TypeError.
    with pytest.raises(ValueError, match="must be a regular file"):
        mmnav.RobotProfile.from_yaml(tmp_path)
    (tmp_path / "b.yaml").write_bytes(b"\xff\xfe\x00width: 1\n")
    with pytest.raises(ValueError, match=r"b\.yaml: not UTF-8 text"):
        mmnav.RobotProfile.from_yaml(tmp_path / "b.yaml")
    (tmp_path / "base.yaml").write_text("base: 3\n")
    with pytest.raises(ValueError, match=r"base must be a built-in profile name .*got 3"):
        mmnav.RobotProfile.from_yaml(tmp_path / "base.yaml")


def test_regression_rollout_with_a_tiny_dt_is_refused_not_run_out_of_memory() -> None:
    # dt = 1e-300 s made rollout loop ~1e301 times, logging every step, until memory ran out.
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    robot = mmnav.RobotProfile.builtin("artaban")
    with pytest.raises(ValueError, match=r"max_time / dt must be <= 2000000 steps"):
        mmnav.rollout(path, robot, dt=1e-300)
    with pytest.raises(ValueError, match=r"max_time / dt must be <= 2000000 steps"):
        mmnav.rollout(path, robot, max_time=1e300)
    assert mmnav.rollout(path, robot, dt=0.02).reached  # the ordinary case still runs


def test_regression_controller_config_of_the_wrong_type_is_value_error() -> None:
    # A dict as config raised AttributeError ('dict' object has no attribute 'validate').
    with pytest.raises(ValueError, match="config must be an mmnav.ControllerConfig, got dict"):
        mmnav.MultiModelPurePursuit(mmnav.RobotProfile.builtin("artaban"), {"lookahead_distance": 0.5})
