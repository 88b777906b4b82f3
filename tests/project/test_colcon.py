"""The README's colcon block ("The ROS way"), run as written in a fresh workspace.

The workspace is ``ws/src/flexride_ros`` (a copy of this repo) plus ``ws/src/some_other_pkg``
(a minimal ament_python package), so that ``--packages-select`` has something to leave out.
The block is taken from README.md, not copied here, and run by bash from ``ws``: ``colcon
build --packages-select flexride_ros``, ``source install/setup.bash``, ``ros2 run flexride_ros
sim ...``.  Where no ``ros2`` command exists (the PyPI ROS install has none) a shell function
stands in for ``ros2 run PKG EXE ARGS``: it runs ``<ament prefix of PKG>/lib/PKG/EXE ARGS``,
the lookup ``ros2 run`` does, so the installed ``lib/flexride_ros/sim`` is what runs.

``colcon`` is the one next to this test's Python (the venv's, or the system's on a Jazzy
machine); nothing here names a Python version (Jazzy on Ubuntu has 3.12, this machine 3.11).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rosutil import REPO, domain_id, have_rclpy, ros_env

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"),
]

# what the README block must contain (the test runs whatever else it holds, too)
BUILD_LINE = "colcon build --packages-select flexride_ros"
SOURCE_LINE = "source install/setup.bash"
RUN_PREFIX = "ros2 run flexride_ros sim --ros-args --params-file src/flexride_ros/config/sim.yaml"

# the stand-in for `ros2 run` where the ros2 CLI is missing; prints what it resolved
ROS2_SHIM = (
    r'''
if ! command -v ros2 >/dev/null 2>&1; then
ros2() {
    if [ "$1" != run ] || [ $# -lt 3 ]; then
        echo "ros2 stand-in: only 'ros2 run PKG EXE [ARGS]' is provided" >&2; return 2
    fi
    local pkg="$2" exe="$3" prefix
    shift 3
    prefix="$(python3 -c 'import sys, ament_index_python as a; '''
    r'''print(a.get_package_prefix(sys.argv[1]))' "$pkg")" || return 1
    echo "ros2 run -> $prefix/lib/$pkg/$exe" >&2
    "$prefix/lib/$pkg/$exe" "$@"
}
fi
'''
)

# probes run in the same shell after the block: where things resolve once setup.bash is sourced
PROBES = (
    r'''
echo "PROBE prefix=$(python3 -c 'import ament_index_python as a; '''
    r'''print(a.get_package_prefix("flexride_ros"))')"
echo "PROBE module=$(python3 -c 'import flexride_ros; print(flexride_ros.__file__)')"
'''
)

_COPY_IGNORE = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "install",
    "log",
    "runs",
    "report",
    "__pycache__",
    "*.egg-info",
    ".hypothesis",
    ".pytest_cache",
)

OTHER_PKG = {
    "package.xml": """<?xml version="1.0"?>
<package format="3">
  <name>some_other_pkg</name>
  <version>0.0.1</version>
  <description>A second package for the --packages-select test.</description>
  <maintainer email="test@example.com">test</maintainer>
  <license>Apache-2.0</license>
  <export><build_type>ament_python</build_type></export>
</package>
""",
    "setup.py": """from setuptools import setup
setup(name="some_other_pkg", version="0.0.1", packages=["some_other_pkg"],
      data_files=[("share/ament_index/resource_index/packages", ["resource/some_other_pkg"]),
                  ("share/some_other_pkg", ["package.xml"])])
""",
    "resource/some_other_pkg": "",
    "some_other_pkg/__init__.py": "",
}


def readme_colcon_block() -> str:
    """The first ``sh`` block of the README's "The ROS way" section."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## The ROS way\n", 1)[1].split("\n## ", 1)[0]
    m = re.search(r"^```sh\n(.*?)^```$", section, re.S | re.M)
    assert m, "no ```sh block in the README's 'The ROS way' section"
    return m.group(1)


def _have_colcon() -> bool:
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            "import colcon_core, colcon_ros, colcon_bash, colcon_package_selection",
        ],
        capture_output=True,
    )
    return r.returncode == 0


def _make_workspace(root: Path) -> Path:
    src = root / "src"
    shutil.copytree(REPO, src / "flexride_ros", ignore=_COPY_IGNORE, symlinks=True)
    for rel, content in OTHER_PKG.items():
        path = src / "some_other_pkg" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(content, encoding="utf-8")
    return root


def _shell_env(domain: int) -> dict[str, str]:
    """The environment a user's shell has: this Python's bin directory (the venv, or the
    system's) first on PATH, an isolated DDS domain, no workspace of ours sourced yet."""
    env = ros_env(domain)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def _bash(script: str, ws: Path, env: dict[str, str], timeout: float = 300):
    return subprocess.run(
        ["bash", "-e", "-c", script],
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _require_colcon() -> None:
    # requirements-ros.txt installs it: missing is a broken setup, not a reason to skip
    assert _have_colcon(), (
        "colcon-common-extensions (colcon-core, -ros, -bash, "
        "-package-selection) is not installed: pip install -r requirements-ros.txt"
    )


@pytest.fixture(scope="module")
def readme_run(tmp_path_factory):
    _require_colcon()
    ws = _make_workspace(tmp_path_factory.mktemp("ws"))
    block = readme_colcon_block()
    r = _bash(ROS2_SHIM + block + PROBES, ws, _shell_env(domain_id()))
    return ws, block, r


def test_readme_block_holds_the_documented_steps():
    lines = [ln.strip() for ln in readme_colcon_block().splitlines()]
    assert lines[0] == BUILD_LINE and lines[1] == SOURCE_LINE
    assert any(ln.startswith(RUN_PREFIX) for ln in lines), lines


def test_readme_block_runs_as_written(readme_run):
    ws, block, r = readme_run
    out = r.stdout + r.stderr
    assert r.returncode == 0, block + "\n----\n" + out
    assert "Finished <<< flexride_ros" in out, out
    assert "some_other_pkg" not in out, out  # --packages-select left it out
    assert not (ws / "install" / "some_other_pkg").exists()
    assert not (ws / "build" / "some_other_pkg").exists()
    # `ros2 run` ran the installed executable of this workspace
    if "ros2 run -> " in out:
        exe = out.split("ros2 run -> ", 1)[1].splitlines()[0]
        assert (
            Path(exe).resolve()
            == (ws / "install" / "flexride_ros" / "lib" / "flexride_ros" / "sim").resolve()
        ), exe
    m = re.search(r"-p duration:=([0-9.]+)", block)
    assert m, block
    steps = int(round(float(m.group(1)) * 1000))  # config/sim.yaml: rate_hz 1000
    assert f"flexride_sim: {steps} steps" in out, out


def test_setup_bash_puts_this_install_first(readme_run):
    """After ``source install/setup.bash`` the package and its Python code resolve in this
    workspace's install space (not the source tree, not the venv's editable install)."""
    ws, _block, r = readme_run
    assert r.returncode == 0, r.stdout + r.stderr
    probes = dict(
        ln[len("PROBE ") :].split("=", 1)
        for ln in r.stdout.splitlines()
        if ln.startswith("PROBE ")
    )
    install = (ws / "install").resolve()
    assert Path(probes["prefix"]).resolve() == install / "flexride_ros", probes
    assert Path(probes["module"]).resolve().is_relative_to(install / "flexride_ros"), probes


def test_install_layout(readme_run):
    ws, _block, r = readme_run
    assert r.returncode == 0, r.stdout + r.stderr
    prefix = ws / "install" / "flexride_ros"
    assert (
        prefix / "share" / "ament_index" / "resource_index" / "packages" / "flexride_ros"
    ).is_file()
    assert (prefix / "share" / "flexride_ros" / "package.xml").is_file()
    assert (prefix / "share" / "flexride_ros" / "config" / "sim.yaml").is_file()
    assert (prefix / "share" / "flexride_ros" / "config" / "fastdds_localhost.xml").is_file()
    for exe in ("sim", "road"):
        assert os.access(prefix / "lib" / "flexride_ros" / exe, os.X_OK), exe
    for script in ("setup.bash", "setup.sh", "local_setup.bash"):
        assert (ws / "install" / script).is_file(), script


@pytest.mark.parametrize(
    "selected, built", [("some_other_pkg", ["some_other_pkg"]), ("no_such_pkg", [])]
)
def test_packages_select_another_package_builds_nothing_of_flexride_ros(tmp_path, selected, built):
    _require_colcon()
    ws = _make_workspace(tmp_path)
    r = _bash(f"colcon build --packages-select {selected}", ws, _shell_env(domain_id()))
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "flexride_ros" not in out, out
    assert (
        not (ws / "install" / "flexride_ros").exists()
        and not (ws / "build" / "flexride_ros").exists()
    )
    assert f"Summary: {len(built)} package{'' if len(built) == 1 else 's'} finished" in out, out
    for pkg in built:
        assert f"Finished <<< {pkg}" in out and (ws / "install" / pkg).is_dir(), out
    if not built:
        assert f"ignoring unknown package '{selected}'" in out, out
