"""Where installed ROS interface files are: ``<prefix>/share/<pkg>/msg/<Type>.{msg,json}``
(no ROS import; the ros-jazzy wheels install them under this Python's prefix)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["share_dirs"]


def share_dirs() -> list[Path]:
    """Candidate ``<prefix>/share`` directories: AMENT_PREFIX_PATH, then this Python's prefix."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [Path(p) / "share" for p in prefixes]
