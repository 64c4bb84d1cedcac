"""Robot profiles: built-ins, YAML loading and validation."""

from __future__ import annotations

import math

import pytest

import mmnav


def test_builtins_have_expected_capabilities() -> None:
    a = mmnav.RobotProfile.builtin("artaban")
    assert a.models == ("unicycle", "omni")
    assert 0.85 <= a.length <= 0.95
    assert a.circumscribed_radius == pytest.approx(math.hypot(a.length / 2, a.width / 2))
    x3 = mmnav.RobotProfile.builtin("x3")
    assert x3.models == ("omni",) and x3.aerial


def test_unknown_builtin_lists_choices() -> None:
    with pytest.raises(ValueError, match="artaban.*x3"):
        mmnav.RobotProfile.builtin("spot")


def test_from_yaml_roundtrip(tmp_path) -> None:
    p = tmp_path / "diffdrive.yaml"
    p.write_text("base: artaban\nwidth: 0.5\nmax_slope_deg: 20\nmodels: [unicycle]\n")
    r = mmnav.RobotProfile.from_yaml(p)
    assert r.name == "diffdrive"
    assert r.width == 0.5 and r.length == 0.9
    assert r.max_slope == pytest.approx(math.radians(20))
    assert r.models == ("unicycle",)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("width: -1\n", r"robot\.width must be > 0 \[m\], got -1"),
        ("wheels: 4\n", "unknown robot profile key.*wheels"),
        ("models: [tank]\n", "models must be a list"),
        ("- 1\n- 2\n", "YAML mapping"),
        ("length: [1\n", "not valid YAML"),
        ("length: fast\n", "robot.length must be a number"),
    ],
)
def test_from_yaml_bad_input(tmp_path, text: str, match: str) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        mmnav.RobotProfile.from_yaml(p)


def test_from_yaml_missing_file(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.yaml"):
        mmnav.RobotProfile.from_yaml(tmp_path / "nope.yaml")
