"""The README runs top to bottom: its ``sh`` and ``python`` blocks, in order, in a fresh copy.

The copy holds the files git knows (tracked, plus untracked ones not ignored), as they are
in the working tree, with ``.venv`` a link to this repository's venv: what a fresh clone has
after ``make setup``. Each block runs in its own ``bash -e -o pipefail`` from the copy's root
(files carry over from block to block, shell variables do not), with:

* the venv's ``bin`` first on PATH (``flexride``, ``python``, ``rerun``), as the README says
  (``source .venv/bin/activate``);
* ``ros2 run flexride_ros EXE`` replaced by the in-venv equivalent the README's table documents
  (``flexride sim|skyhook``, ``python -m flexride_ros.ros.road_node``; :data:`ROS2_RUN`), and any
  other ``ros2`` command failing;
* ``make`` run with ``-o .venv/.setup-stamp``: the venv is this repository's and is never
  re-installed from the copy (``make setup`` would ``pip install -e`` the copy into it);
* ``DURATION=2`` (the README documents ``DURATION=... make run``), a fresh ``ROS_DOMAIN_ID``
  and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (tests/rosutil.py), ``MPLBACKEND=Agg``.

Asserted: every block exits 0, and every file a command names as its output (``--out``,
``--plot FILE.png``, ``record.path:=``, ``rerun.path:=``, ``cat > FILE``; ``make run``: a bag
``runs/<stamp>/`` and ``runs/<stamp>.rrd``) exists afterwards. Blocks the README marks as not
runnable here (a visible "Not run by the README test: why" line just before the block) are
skipped, and the set of them is pinned below (:data:`SKIPPED`) so it cannot grow silently.
One cross-check the README states: the comfort read from the passive run's bag equals the
comfort of its offline replay (the bag's ``body_acceleration`` against the solver's
``accel_cg`` on the recorded road).
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from rosutil import REPO, domain_id, have_rclpy, ros_env

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"),
]

README = REPO / "README.md"
MARKER = "Not run by the README test"
#: first line of every block the README marks as not runnable here -> why (the README says it too)
SKIPPED = {
    "make test": "the whole suite, this test included",
    "colcon build --packages-select flexride_ros": (
        "run as written by tests/project/test_colcon.py"
    ),
    "rerun --serve-web --bind 127.0.0.1 --web-viewer-port 9090 runs/*.rrd": (
        "the viewers serve until Ctrl-C"
    ),
    "flexride report --preset paper --out report --quick": (
        "15-30 s; tests/studies/test_studies.py runs it"
    ),
}
BLOCK_TIMEOUT_S = 240

#: the in-venv equivalents of ``ros2 run`` the README's table documents (substituted in the text,
#: so that ``$!`` is the node's own process, as it is with the venv command)
ROS2_RUN = {
    "sim": "flexride sim",
    "skyhook": "flexride skyhook",
    "road": "python -m flexride_ros.ros.road_node",
}
# anything else of ros2 is not available here: a block using it fails, naming it
PRELUDE = (
    r'''
ros2() { echo "ros2 $*: not available here '''
    r'''(the README test has only the 'ros2 run flexride_ros' equivalents)" >&2; return 2; }
make() { command make -o .venv/.setup-stamp "$@"; }
'''
)


def in_venv(block: str) -> str:
    """``block`` with ``ros2 run flexride_ros EXE`` replaced by its in-venv equivalent."""
    return re.sub(
        r"\bros2 run flexride_ros (\w+)\b", lambda m: ROS2_RUN.get(m.group(1), m.group(0)), block
    )


@dataclass
class Block:
    index: int
    lang: str
    text: str
    line: int  # line of the opening fence in README.md
    skipped: bool

    @property
    def first(self) -> str:
        """The block's first command, comments left out."""
        return _command_lines(self.text)[0]


@dataclass
class Ran:
    block: Block
    returncode: int
    output: str
    seconds: float
    outputs: list[str] = field(default_factory=list)


def readme_blocks(text: str | None = None) -> list[Block]:
    """The ``sh`` and ``python`` blocks of the README in order, each marked skipped when the
    paragraph just before its fence holds :data:`MARKER`."""
    text = README.read_text(encoding="utf-8") if text is None else text
    blocks, last_end = [], 0
    for i, m in enumerate(re.finditer(r"^```(sh|python)\n(.*?)^```$", text, flags=re.S | re.M)):
        before = text[last_end : m.start()].strip()
        paragraph = before.split("\n\n")[-1] if before else ""
        blocks.append(
            Block(
                i, m.group(1), m.group(2), text.count("\n", 0, m.start()) + 1, MARKER in paragraph
            )
        )
        last_end = m.end()
    return blocks


def _command_lines(block: str) -> list[str]:
    """The block's commands: continuation lines joined, here-document bodies and comments left
    out."""
    lines, heredoc, joined = [], None, ""
    for raw in block.splitlines():
        if heredoc is not None:
            if raw.strip() == heredoc:
                heredoc = None
            continue
        joined += raw[:-1] + " " if raw.endswith("\\") else raw
        if raw.endswith("\\"):
            continue
        line, joined = joined, ""
        m = re.search(r"<<-?\s*'?\"?(\w+)'?\"?", line)
        if m:
            heredoc = m.group(1)
        try:
            words = shlex.split(line, comments=True)
        except ValueError:
            words = line.split("#", 1)[0].split()
        if words:
            lines.append(" ".join(words))
    return lines


_OUTPUT_PATTERNS = (
    r"--out (\S+)",
    r"--plot (\S+\.png)",
    r"record\.path:=(\S+)",
    r"rerun\.path:=(\S+)",
    r"^cat > (\S+)",
)


def written_files(block: str) -> list[str]:
    """Paths the block's commands name as their outputs (see the module docstring)."""
    out = []
    for line in _command_lines(block):
        for pat in _OUTPUT_PATTERNS:
            out += [p for p in re.findall(pat, line) if "$" not in p and "<" not in p]
        if re.match(r"^(\S+=\S+ )*make run\b", line) or line.startswith("flexride run"):
            out.append("runs/<stamp>")
    return out


def _exists(work: Path, path: str) -> bool:
    if path == "runs/<stamp>":
        bags = [p for p in (work / "runs").glob("*-*") if (p / "metadata.yaml").is_file()]
        return any(p.with_suffix(".rrd").is_file() for p in bags)
    return (work / path).exists()


def _copy_checkout(dest: Path) -> None:
    files = (
        subprocess.run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            cwd=REPO,
            capture_output=True,
            check=True,
        )
        .stdout.decode()
        .split("\0")
    )
    for rel in filter(None, files):
        src = REPO / rel
        if not src.is_file():  # deleted in the working tree, not yet committed
            continue
        dst = dest / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_bytes(src.read_bytes())
        dst.chmod(src.stat().st_mode)
    (dest / ".venv").symlink_to(REPO / ".venv", target_is_directory=True)


def _environment(work: Path) -> dict[str, str]:
    env = ros_env(domain_id(), {"DURATION": "2", "MPLBACKEND": "Agg"})
    venv_bin = REPO / ".venv" / "bin"
    bindir = venv_bin if (venv_bin / "flexride").exists() else Path(sys.executable).parent
    env["PATH"] = os.pathsep.join([str(bindir), env.get("PATH", "")])
    env["VIRTUAL_ENV"] = str(bindir.parent)
    env.pop("PYTHONPATH", None)
    return env


def _run(block: Block, work: Path, env: dict[str, str]) -> Ran:
    if block.lang == "sh":
        argv = ["bash", "-e", "-o", "pipefail", "-c", PRELUDE + in_venv(block.text)]
    else:
        script = work / f".readme_block_{block.index}.py"
        script.write_text(block.text, encoding="utf-8")
        argv = [str(Path(env["VIRTUAL_ENV"]) / "bin" / "python"), str(script)]
    log = work / f".readme_block_{block.index}.log"
    t0 = time.monotonic()
    with open(log, "w") as f:
        proc = subprocess.Popen(
            argv,
            cwd=work,
            env=env,
            stdout=f,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        try:
            proc.wait(timeout=BLOCK_TIMEOUT_S)
            timed_out = False
        except subprocess.TimeoutExpired:
            timed_out = True
    seconds = time.monotonic() - t0
    # a process the block left running (a node started with & and never stopped) is an error too;
    # processes still exiting get a few seconds
    grace = time.monotonic() + 3.0
    while _group_alive(proc.pid) and time.monotonic() < grace:
        time.sleep(0.05)
    left = _group_alive(proc.pid)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if not _group_alive(proc.pid):
            break
        os.killpg(proc.pid, sig)
        deadline = time.monotonic() + 5
        while _group_alive(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
    proc.wait()
    out = log.read_text(errors="replace")
    rc = proc.returncode
    if timed_out:
        out += f"\n[timed out after {BLOCK_TIMEOUT_S} s]"
        rc = rc or 124
    elif left:
        out += "\n[the block left processes running]"
        rc = rc or 125
    return Ran(block, rc, out, seconds, written_files(block.text) if block.lang == "sh" else [])


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # members that are only zombies (the leader, not yet waited for) do not count
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


@pytest.fixture(scope="module")
def readme_run(tmp_path_factory):
    work = tmp_path_factory.mktemp("clone")
    _copy_checkout(work)
    env = _environment(work)
    ran = []
    for block in readme_blocks():
        if block.skipped:
            continue
        r = _run(block, work, env)
        ran.append(r)
        if r.returncode != 0:
            break
    print("\nREADME blocks: " + ", ".join(f"line {r.block.line} {r.seconds:.1f} s" for r in ran))
    return work, ran


def _show(r: Ran) -> str:
    return (
        f"README.md line {r.block.line} ({r.block.lang} block):\n{r.block.text}\n"
        f"---- exit {r.returncode}\n{r.output[-6000:]}"
    )


def test_skipped_blocks_are_exactly_the_pinned_set():
    skipped = [b.first for b in readme_blocks() if b.skipped]
    assert sorted(skipped) == sorted(SKIPPED), f"blocks marked '{MARKER}': {skipped}"


def test_output_parsing():
    block = (
        "flexride road --out road.csv   # writes road.csv\n"
        "ros2 run flexride_ros sim --ros-args -p a:=1 \\\n    -p record.path:=runs/x\n"
        "cat > spec.yaml <<'EOF'\nkey: --out not_a_file\nEOF\n"
        "flexride sweep spec.yaml --out s.parquet --plot s.png\n"
        "flexride frf --plot --out studies\n"
        "DURATION=2 make run\n"
    )
    assert written_files(block) == [
        "road.csv",
        "runs/x",
        "spec.yaml",
        "s.parquet",
        "s.png",
        "studies",
        "runs/<stamp>",
    ]


def test_every_block_runs(readme_run):
    _work, ran = readme_run
    runnable = [b for b in readme_blocks() if not b.skipped]
    for r in ran:
        assert r.returncode == 0, _show(r)
    assert len(ran) == len(runnable)


def test_every_named_output_is_written(readme_run):
    work, ran = readme_run
    missing = [(r.block.line, p) for r in ran for p in r.outputs if not _exists(work, p)]
    assert not missing, f"outputs named by README blocks but not written: {missing}"
    named = {p for r in ran for p in r.outputs}
    # the tour's chain: the road simulate reads, the bags comfort reads, the make-run bag
    assert {"road.csv", "result.csv", "runs/passive", "runs/skyhook", "runs/<stamp>"} <= named, (
        named
    )


def test_bag_comfort_equals_its_replay(readme_run):
    """`flexride comfort --in runs/passive` (the node's recorded accel_cg) and the comfort of
    `flexride simulate --road runs/passive` (the solver on the recorded road, with the recorded
    parameters; for runs/skyhook with the recorded forces too) agree: the node's acceleration is
    the model's, to the replay's rounding (relative 1e-7; the replay reproduces the recorded bounce
    to 1e-9 of its peak)."""
    from flexride_ros.studies.comfort_input import comfort_of_input

    work, ran = readme_run
    assert all(r.returncode == 0 for r in ran), "a README block failed"
    for name in ("passive", "skyhook"):  # the skyhook replay applies the recorded forces
        bag = comfort_of_input(work / "runs" / name, "accel_cg", "Wk", discard_s=1.0)
        replay = comfort_of_input(work / f"{name}_replay.parquet", "accel_cg", "Wk", discard_s=1.0)
        assert bag.fs_hz == pytest.approx(replay.fs_hz, rel=1e-9), name
        assert bag.duration_s == pytest.approx(replay.duration_s, abs=1.5 / bag.fs_hz), name
        for k in ("a_w", "vdv", "mtvv"):
            assert getattr(bag, k) == pytest.approx(getattr(replay, k), rel=1e-7), (name, k)


def test_node_comfort_topic_is_the_offline_meter(readme_run):
    """The README: the bag's ``comfort`` topic is the node's running a_w, MTVV, VDV of accel_cg
    since the start. Its last message equals the offline metrics of the recorded accel_cg over
    the first n samples, for the n the meter had reached (it lags the message stamp by the
    output process's latency: searched over the 0.5 s before it), to 1e-6 relative."""
    from flexride_ros.solver.comfort import comfort_metrics
    from flexride_ros.studies.comfort_input import read_signal, recorded_comfort

    work, ran = readme_run
    assert all(r.returncode == 0 for r in ran), "a README block failed"
    bag = work / "runs" / "passive"
    node = recorded_comfort(bag)
    assert node is not None and node.messages >= 2, node
    fs, y = read_signal(bag, "accel_cg")
    k = int(round(node.time_s * fs)) + 1
    errors = []
    for n in range(max(int(fs), k - int(0.5 * fs)), min(k, y.size) + 1):
        m = comfort_metrics(y[:n], fs, "Wk")
        errors.append((max(abs(m.a_w / node.a_w - 1), abs(m.vdv / node.vdv - 1)), n))
    best, n = min(errors)
    assert best < 1e-6, (best, n, k, node)
    mtvv = comfort_metrics(y[:n], fs, "Wk").mtvv
    assert mtvv == pytest.approx(node.mtvv, rel=1e-6)
