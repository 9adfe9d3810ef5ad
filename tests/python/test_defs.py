"""The vendored standard definitions (src/msgs/ros_defs) are the real ROS ones.

Byte-identical to the Jazzy wheels' share/<pkg>/msg|srv files, equal to Kilted's after
stripping comments and blank lines. The venv dirs come from MAP_SCORER_VENV_JAZZY and
MAP_SCORER_VENV_KILTED (made by scripts/python-env.sh jazzy|kilted); unset: skipped.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import types_def  # noqa: E402

VENDORED = sorted(
    p.relative_to(types_def.ROS_DEFS)
    for p in types_def.ROS_DEFS.rglob("*")
    if p.is_file() and p.suffix in (".msg", ".srv")
)


def venv_share(var: str) -> Path:
    v = os.environ.get(var)
    if not v:
        pytest.skip(f"{var} is not set (point it at a venv made by scripts/python-env.sh)")
    share = Path(v) / "share"
    if not share.is_dir():
        pytest.fail(f"{var}={v}: no {share}")
    return share


def test_vendored_files_exist():
    assert len(VENDORED) >= 24
    pkgs = {t.split("/")[0] for t in types_def.ALL_TYPES} - {types_def.OUR_PKG}
    assert pkgs == {p.parts[0] for p in VENDORED}


@pytest.mark.parametrize("rel", VENDORED, ids=str)
def test_identical_to_jazzy(rel):
    share = venv_share("MAP_SCORER_VENV_JAZZY")
    theirs = share / rel
    assert theirs.is_file(), f"the Jazzy venv has no {theirs}"
    assert (types_def.ROS_DEFS / rel).read_bytes() == theirs.read_bytes(), f"{rel} differs from Jazzy's"


@pytest.mark.parametrize("rel", VENDORED, ids=str)
def test_equal_to_kilted_without_comments(rel):
    share = venv_share("MAP_SCORER_VENV_KILTED")
    theirs = share / rel
    assert theirs.is_file(), f"the Kilted venv has no {theirs}"
    ours = types_def.strip_comments((types_def.ROS_DEFS / rel).read_text())
    assert ours == types_def.strip_comments(theirs.read_text()), f"{rel} differs from Kilted's"


def test_strip_comments():
    text = "# head\n\nint32 a  # c\nstring S=a#b\n  \nfloat64 w 1 # d\n"
    assert types_def.strip_comments(text) == ["int32 a", "string S=a#b", "float64 w 1"]
