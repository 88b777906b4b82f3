"""The benchmark tools' tests share the ROS test helpers of tests/ (``rosutil``)."""

import sys
from pathlib import Path

_TESTS = str(Path(__file__).resolve().parents[2] / "tests")
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)
