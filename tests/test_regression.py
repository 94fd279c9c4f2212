"""A recorded depth frame (tests/fixtures, written by make_frame.py with pairgrasp's renderer) and
the grasps planned on it: any change of the plan shows here, and must be intended."""
import json
import sys
from pathlib import Path

import pytest

FIXTURES = Path(__file__).resolve().parent / "fixtures"
sys.path.insert(0, str(FIXTURES))
from make_frame import plan_frame  # noqa: E402


def _close(got, want, path=""):
    if isinstance(want, dict):
        assert got.keys() == want.keys(), path
        for k in want:
            _close(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), path
        for k, (a, b) in enumerate(zip(got, want)):
            _close(a, b, f"{path}[{k}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-9), path
    else:
        assert got == want, path


def test_recorded_frame_gives_the_recorded_grasps(tmp_path):
    want = json.loads((FIXTURES / "frame_expected.json").read_text())
    got = plan_frame(tmp_path / "plan.json")
    assert want["n_clusters"] == 3 and all(o["grasps"] for o in want["objects"])
    _close(got, want)
