"""The nodes' ROS-free modules import with every ROS module blocked, as in a Python without ROS,
and so do their test files (so those tests run without rclpy)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

#: the ROS-free modules of the node side
MODULES = (
    "flexride_ros.config.node_params",
    "flexride_ros.recording.paths",
    "flexride_ros.recording.output_worker",
)
#: their test files (tests/<layer>/<name>.py)
TEST_FILES = (
    "test_road_feed",
    "test_step_timing",
    "test_deadline_loop",
    "test_realtime",
    "test_health",
    "test_paths",
    "test_output_worker",
    "test_sim_config",
)

SCRIPT = (
    textwrap.dedent("""
    import importlib, pkgutil, sys
    BLOCKED = ("rclpy", "rosidl", "rmw", "rcl", "rcl_interfaces", "std_msgs", "sensor_msgs",
               "geometry_msgs", "visualization_msgs", "diagnostic_msgs", "rosgraph_msgs", \
"std_srvs",
               "builtin_interfaces", "ament_index_python")
    class NoRos:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED or name.startswith(("rcl", "rosidl", "rmw")):
                raise ImportError(f"blocked for this test: {name}")
            return None
    sys.meta_path.insert(0, NoRos())
    PRELUDE
    import flexride_ros.runtime as runtime
    names = [m.name for m in pkgutil.iter_modules(runtime.__path__, "flexride_ros.runtime.")]
    names += MODULES
    for name in names:
        importlib.import_module(name)
    sys.path[:0] = ["tests", "tests/runtime", "tests/recording"]
    for name in TEST_FILES:
        importlib.import_module(name)
    # and they work: one road step, one loop run
    from flexride_ros.runtime.loop import DeadlineLoop
    from flexride_ros.runtime.timing import StepTiming
    import time
    t = StepTiming(1_000_000, 16)
    DeadlineLoop(1_000_000, time.monotonic_ns(), lambda k: None, timing=t, n_end=5).run_waker()
    assert t.count == 5
    bad = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
    assert not bad, bad
    print("ok", len(names))
""")
    .replace("MODULES", repr(list(MODULES)))
    .replace("TEST_FILES", repr(list(TEST_FILES)))
)


def _run(prelude: str = "") -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", SCRIPT.replace("PRELUDE", prelude)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_runtime_modules_and_their_tests_import_with_ros_blocked():
    res = _run()
    assert res.returncode == 0, res.stderr[-3000:]
    assert int(res.stdout.split()[-1]) >= 8  # runtime has its 8 modules + the 3 others


def test_the_blocker_really_blocks():
    res = _run("import rclpy")
    assert res.returncode != 0 and "blocked for this test: rclpy" in res.stderr
