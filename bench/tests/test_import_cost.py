"""bench.import_cost prints one line per module and per command and tree (no timing asserted)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _run(*args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "bench.import_cost", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_import_cost_prints_a_figure_per_module_and_per_command():
    r = _run("--runs", "1", "--modules", "json", "yaml", "--trees", str(REPO))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    modules = [ln for ln in lines if ln.startswith("module ")]
    commands = [ln for ln in lines if ln.startswith("command ")]
    assert [ln.split()[1] for ln in modules] == ["json", "yaml"], r.stdout
    assert len(commands) == 6 and all(ln.endswith(" ms") for ln in lines), r.stdout
    assert float(modules[1].split()[-2]) > 0, r.stdout


def test_import_cost_refuses_a_tree_that_is_not_ours(tmp_path):
    r = _run("--trees", str(tmp_path), timeout=60)
    assert r.returncode == 2 and "not a flexride_ros source tree" in r.stderr, r.stderr
