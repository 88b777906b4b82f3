"""Bad values of the benchmark commands' options: argparse's one line, exit 2, no traceback."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv,needle", [
    (["bench.node", "--rate", "0"], "--rate: must be >= 1"),
    (["bench.node", "--duration", "nan"], "--duration: must be a finite number > 0"),
    (["bench.solver", "--modes", "0"], "--modes: must be >= 1"),
    (["bench.solver", "--steps", "abc"], "--steps: expected an integer >= 1"),
])
def test_bad_option_is_one_line_exit_2(argv, needle):
    p = subprocess.run([sys.executable, "-m", *argv], cwd=str(REPO), capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert needle in p.stderr.strip().splitlines()[-1]         # the error is the last line (after the usage)
