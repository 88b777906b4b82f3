"""Bad values of the benchmark commands' options: one line (no usage block), exit 2, no
traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["bench.node", "--rate", "0"], "--rate: must be >= 1"),
        (["bench.node", "--duration", "nan"], "--duration: must be a finite number > 0"),
        (["bench.solver", "--modes", "0"], "--modes: must be >= 1"),
        (["bench.solver", "--steps", "abc"], "--steps: expected an integer >= 1"),
        (
            ["bench.recording", "--bogus"],
            "python -m bench.recording: error: unrecognized arguments: --bogus",
        ),
        (
            ["bench.soak", "--bogus"],
            "python -m bench.soak: error: unrecognized arguments: --bogus",
        ),
    ],
)
def test_bad_option_is_one_line_exit_2(argv, needle):
    p = subprocess.run(
        [sys.executable, "-m", *argv], cwd=str(REPO), capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr  # no usage block: one line


def test_bench_node_out_that_is_not_a_writable_directory_is_one_line_exit_2(tmp_path):
    """``--out`` naming an existing file (os.makedirs raised FileExistsError: a traceback) or a
    directory below a file: one line naming --out, exit 2, the file untouched."""
    f = tmp_path / "taken"
    f.write_text("mine\n")
    for out in (f, f / "sub"):
        p = subprocess.run(
            [sys.executable, "-m", "bench.node", "--duration", "1", "--out", str(out)],
            cwd=str(REPO),
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == 2, (p.stdout, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"bench-node: --out {out}:"), p.stderr
    assert f.read_text() == "mine\n"
