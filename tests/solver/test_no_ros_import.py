"""The solver imports and runs in a Python without ROS."""

import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# An import hook that makes every ROS module unimportable, as in a Python with no ROS.
SCRIPT = textwrap.dedent("""
    import importlib, pkgutil, sys
    BLOCKED = ("rclpy", "rosidl", "rmw", "rcl", "std_msgs", "sensor_msgs", "geometry_msgs",
               "visualization_msgs", "diagnostic_msgs", "rosgraph_msgs", "std_srvs",
               "builtin_interfaces", "ament_index_python", "rerun")
    class NoRos:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED or name.startswith(("rcl", "rosidl", "rmw")):
                raise ImportError(f"blocked for this test: {name}")
            return None
    sys.meta_path.insert(0, NoRos())
    import flexride_ros.solver as solver
    names = [m.name for m in pkgutil.iter_modules(solver.__path__, "flexride_ros.solver.")]
    for name in names:
        importlib.import_module(name)
    bad = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
    assert not bad, bad
    print("ok", len(names))
""")


def test_solver_imports_without_ros():
    res = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr[-3000:]
    n = int(res.stdout.split()[-1])
    assert n >= 2


def test_solver_does_not_pull_rclpy_into_a_normal_python():
    res = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, flexride_ros.solver, flexride_ros.solver.params, "
            "flexride_ros.solver.system;"
            "print('rclpy' in sys.modules)",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"


def test_the_blocker_really_blocks():
    # Guard against a test that cannot fail: importing rclpy under the hook must fail.
    script = SCRIPT.replace(
        "import flexride_ros.solver as solver",
        "import rclpy\nimport flexride_ros.solver as solver",
    )
    res = subprocess.run(
        [sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert res.returncode != 0 and "blocked for this test: rclpy" in res.stderr
