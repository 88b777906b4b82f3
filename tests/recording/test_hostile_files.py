"""Files and peers that would lose data or hang: output files are created new (an existing
file is refused unless the user asks to replace it: ``--replace`` in the CLI, ``-p
replace:=true`` in the node; a symbolic link, FIFO or device at an output name is never
written through nor turned into a regular file), a FIFO input is refused at once, and a
viewer that never answers holds the node's exit for a bounded time.

Real CLI runs (in-process and as a subprocess), real sim node processes, files hashed before
and after.
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from support import assert_one_line_error, run_cli

from flexride_ros.recording.paths import claim_new_file, not_replaceable, output_path
from flexride_ros.recording.table_stream import open_table_writer

REPO = Path(__file__).resolve().parents[2]

#: the CLI's commands that write one output file, and a quick way to run each
CLI_WRITERS = {
    "road": ["road", "--class", "C", "--length", "20", "--seed", "1"],
    "simulate": [
        "simulate",
        "--road-kind",
        "sine",
        "--road-opt",
        "wavelength=5,speed=10",
        "--duration",
        "0.2",
    ],
    "ss": ["ss", "--preset", "paper"],
    "frf": ["frf", "--frequencies-hz", "1,2"],
}
SUFFIX = {"road": ".csv", "simulate": ".csv", "ss": ".npz", "frf": ".csv"}


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.parametrize("command", sorted(CLI_WRITERS))
def test_cli_refuses_an_existing_output_and_replaces_it_when_asked(tmp_path, command):
    out = tmp_path / f"earlier{SUFFIX[command]}"
    out.write_text("the user's earlier result\n")
    rc, so, err = run_cli(*CLI_WRITERS[command], "--out", out.name, cwd=tmp_path)
    assert_one_line_error(
        rc, so, err, rf"--out = '{out.name}' exists; give a new name, or --replace"
    )
    assert out.read_text() == "the user's earlier result\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # nothing beside it
    rc, so, err = run_cli(*CLI_WRITERS[command], "--out", out.name, "--replace", cwd=tmp_path)
    assert rc == 0, err
    assert out.read_bytes() != b"the user's earlier result\n" and not out.is_symlink()


@pytest.mark.parametrize("command", sorted(CLI_WRITERS))
@pytest.mark.parametrize("replace", [False, True])
def test_cli_never_writes_through_a_link(tmp_path, command, replace):
    """A link at --out, to a file or dangling: refused with or without --replace; the target
    unchanged (or still absent), the link still a link."""
    target = tmp_path / "notes.txt"
    target.write_text("keep\n")
    for name, to in (
        (f"to_file{SUFFIX[command]}", target),
        (f"dangling{SUFFIX[command]}", tmp_path / "absent"),
    ):
        link = tmp_path / name
        link.symlink_to(to)
        rc, so, err = run_cli(
            *CLI_WRITERS[command], "--out", name, *(["--replace"] if replace else []), cwd=tmp_path
        )
        assert_one_line_error(
            rc, so, err, rf"--out = '{name}' is a symbolic link \(not followed\)"
        )
        assert link.is_symlink() and os.readlink(link) == str(to)
    assert target.read_text() == "keep\n" and not (tmp_path / "absent").exists()


def test_cli_fifo_output_refused_at_once_and_kept(tmp_path):
    """A FIFO at --out: one line, exit 2, at once (no reader is waited for), the FIFO kept."""
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexride_ros.cli",
            *CLI_WRITERS["simulate"],
            "--out",
            fifo.name,
            "--replace",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert_one_line_error(res.returncode, res.stdout, res.stderr, r"--out = 'pipe.csv' is a FIFO")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_claim_new_file_is_exclusive_and_never_follows(tmp_path):
    p = tmp_path / "a.mcap"
    claim_new_file(p, "record.path")
    assert p.is_file() and p.stat().st_size == 0
    with pytest.raises(
        ValueError,
        match=r"^record.path = '.*a.mcap' exists; give a new name, or "
        r"-p replace:=true to replace it$",
    ):
        claim_new_file(p, "record.path")
    p.write_text("old")
    claim_new_file(p, "record.path", replace=True)
    assert p.read_text() == ""
    link = tmp_path / "l.mcap"
    link.symlink_to(tmp_path / "elsewhere.mcap")
    for replace in (False, True):
        with pytest.raises(ValueError, match="is a symbolic link"):
            claim_new_file(link, "record.path", replace=replace)
    assert not (tmp_path / "elsewhere.mcap").exists() and link.is_symlink()
    assert not_replaceable(tmp_path) == "is a directory"
    assert not_replaceable("/dev/null") == "is a device"
    assert not_replaceable(tmp_path / "none") is None and not_replaceable(p) is None
    with pytest.raises(ValueError, match="exists; give a new name, or --replace"):
        output_path(str(p), "--out", hint="--replace")
    assert output_path(str(p), "--out", replace=True) == str(p)


def test_table_writer_never_follows_a_link_planted_at_its_partial_name(tmp_path):
    """The partial file's name is predictable (it carries the pid, so that a killed writer's
    leftovers can be removed): a link planted there is removed, never written through."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    out = tmp_path / "r.csv"
    (tmp_path / f".r.csv.partial-{os.getpid()}").symlink_to(victim)
    with open_table_writer(out, ["time", "x"], ["s", "m"]) as w:
        w.write([[0.0, 1.0], [1.0, 2.0]])
    assert victim.read_text() == "keep\n"
    assert out.read_text().splitlines()[0].startswith("time")


def test_table_writer_refuses_a_link_planted_after_its_cleanup(tmp_path, monkeypatch):
    """A link that appears at the partial name between the cleanup of stale partials and the
    writer's open (a race by someone who guessed the random part) is refused by the exclusive
    create, never written through."""
    import flexride_ros.recording.paths as P
    import flexride_ros.recording.table_stream as T

    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    partial = tmp_path / f".r.csv.partial-{os.getpid()}-0123456789ab"
    monkeypatch.setattr(P.secrets, "token_hex", lambda n: "0123456789ab")
    monkeypatch.setattr(T, "remove_stale_partials", lambda path: partial.symlink_to(victim))
    with pytest.raises(
        ValueError, match=r"its partial file = .* is a symbolic link \(not followed\)"
    ):
        open_table_writer(tmp_path / "r.csv", ["time", "x"], ["s", "m"])
    assert victim.read_text() == "keep\n" and partial.is_symlink()


def test_table_writer_refuses_a_fifo_that_appeared_at_its_name(tmp_path):
    out = tmp_path / "r.csv"
    w = open_table_writer(out, ["time", "x"], ["s", "m"])
    w.write([[0.0, 1.0]])
    os.mkfifo(out)
    with pytest.raises(ValueError, match=r"r.csv is a FIFO; not replaced"):
        w.close()
    assert stat.S_ISFIFO(os.lstat(out).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv"]  # the partial removed


# ------------------------------------------------------------------------------ the node

ros = pytest.mark.ros


def _node(params: dict, cwd: Path) -> tuple[int, str]:
    from rosutil import NodeProcess, domain_id, have_rclpy

    if not have_rclpy():
        pytest.skip("rclpy (ROS 2 Jazzy wheels) not installed")
    proc = NodeProcess(
        "flexride_ros.ros.sim_node", {"duration": 0.3, **params}, domain_id(), cwd=cwd
    )
    rc = proc.wait(timeout=90)
    return rc, proc.text()


@ros
@pytest.mark.parametrize(
    "key,extra", [("record.path", {}), ("rerun.path", {"rerun.mode": "save"})]
)
def test_node_refuses_existing_files_and_links_at_its_outputs(tmp_path, key, extra):
    suffix = ".mcap" if key == "record.path" else ".rrd"
    notes = tmp_path / "notes.txt"
    notes.write_text("the user's notes\n")
    earlier = tmp_path / f"earlier{suffix}"
    earlier.write_bytes(b"a previous run")
    (tmp_path / f"to_notes{suffix}").symlink_to(notes)
    (tmp_path / f"dangling{suffix}").symlink_to(tmp_path / f"created{suffix}")
    cases = [
        ("notes.txt", False, "exists; give a new name, or -p replace:=true to replace it"),
        (earlier.name, False, "exists; give a new name, or -p replace:=true to replace it"),
        (f"to_notes{suffix}", True, r"is a symbolic link \(not followed\)"),
        (f"dangling{suffix}", True, r"is a symbolic link \(not followed\)"),
    ]
    for name, replace, why in cases:
        rc, out = _node({key: str(tmp_path / name), "replace": replace, **extra}, tmp_path)
        assert rc == 2, out
        lines = [ln for ln in out.splitlines() if ln.strip()]
        assert len(lines) == 1 and f"{key} = '{tmp_path / name}' " in lines[0], out
        assert re.search(why, lines[0]), out
    assert notes.read_text() == "the user's notes\n" and earlier.read_bytes() == b"a previous run"
    assert not (tmp_path / f"created{suffix}").exists()
    assert (tmp_path / f"to_notes{suffix}").is_symlink() and (
        tmp_path / f"dangling{suffix}"
    ).is_symlink()


@ros
def test_node_replaces_a_regular_file_when_asked(tmp_path):
    """replace:=true: the earlier .mcap becomes this run's recording, read back by rosbags."""
    from rosbags.highlevel import AnyReader

    path = tmp_path / "run.mcap"
    path.write_bytes(b"a previous run")
    rc, out = _node({"record.path": str(path), "replace": True}, tmp_path)
    assert rc == 0, out
    bag = tmp_path / "bag"
    bag.mkdir()
    os.link(path, bag / "run.mcap")
    with AnyReader([bag / "run.mcap"]) as r:  # one MCAP file, read without metadata.yaml
        n = sum(1 for c in r.connections if c.topic.endswith("bounce") for _ in r.messages([c]))
    assert n == 301, out


# ------------------------------------------------------------------------------ FIFO inputs


def _fifo_bag(d: Path) -> Path:
    bag = d / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"
        "  relative_file_paths: [bag_0.mcap]\n"
    )
    os.mkfifo(bag / "bag_0.mcap")
    return bag


@pytest.mark.parametrize(
    "argv,what",
    [
        (["simulate", "--road", "{fifo}", "--out", "o.csv"], "--road"),
        (["simulate", "--road", "{bag}", "--out", "o.csv"], "bag_0.mcap"),
        (["comfort", "--in", "{fifo}", "--column", "front"], "--in"),
        (["modes", "--params", "{fifo}"], "--params"),
        (["sweep", "{fifo}", "--out", "r.parquet", "--workers", "0"], "SPEC"),
    ],
)
def test_cli_fifo_inputs_refused_at_once(tmp_path, argv, what):
    """A FIFO (or a bag whose storage file is one) as an input: one line naming it, exit 2, in
    a subprocess that would otherwise wait for a writer for ever."""
    os.mkfifo(tmp_path / "in.csv")
    bag = _fifo_bag(tmp_path)
    args = [a.format(fifo="in.csv", bag=str(bag)) for a in argv]
    res = subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert_one_line_error(
        res.returncode,
        res.stdout,
        res.stderr,
        rf"{re.escape(what)}.* is a FIFO, not a regular file",
    )


@ros
@pytest.mark.parametrize(
    "module,params",
    [
        ("flexride_ros.ros.sim_node", {"road.source": "csv", "road.file": "in.csv"}),
        ("flexride_ros.ros.road_node", {"road.source": "mcap", "road.file": "bag"}),
        ("flexride_ros.ros.road_node", {"road.source": "mcap", "road.file": "bag/bag_0.mcap"}),
    ],
)
def test_node_fifo_road_file_refused_at_once(tmp_path, module, params):
    from rosutil import NodeProcess, domain_id

    os.mkfifo(tmp_path / "in.csv")
    _fifo_bag(tmp_path)
    proc = NodeProcess(module, {"duration": 0.3, **params}, domain_id(), cwd=tmp_path)
    rc = proc.wait(timeout=60)
    out = proc.text()
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "is a FIFO, not a regular file" in lines[0], out


# ------------------------------------------------------------------------------ bounded waits


@ros
def test_a_silent_rerun_viewer_holds_the_exit_a_bounded_time(tmp_path):
    """rerun.mode connect to a TCP listener that accepts and never answers: the node ends
    within 30 s (it took ~60 s, then killed its output child), with one line naming the URL."""
    import socket
    import time

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    url = f"rerun+http://127.0.0.1:{srv.getsockname()[1]}/proxy"
    t0 = time.monotonic()
    try:
        rc, out = _node({"duration": 1.0, "rerun.mode": "connect", "rerun.url": url}, tmp_path)
    finally:
        srv.close()
    assert time.monotonic() - t0 < 30, out
    assert rc == 1 and f"the viewer at '{url}' did not take the last data within 5 s" in out, out
    assert "did not finish within" not in out and "Traceback" not in out, out


# ------------------------------------------------------------------------------ bag metadata


@pytest.fixture(scope="module")
def recorded_bag(tmp_path_factory):
    """One real bag of the sim node (0.3 s, bump road), copied by each case."""
    from rosutil import NodeProcess, domain_id, have_rclpy

    if not have_rclpy():
        pytest.skip("rclpy (ROS 2 Jazzy wheels) not installed")
    d = tmp_path_factory.mktemp("bag")
    proc = NodeProcess(
        "flexride_ros.ros.sim_node",
        {"duration": 0.3, "road.source": "bump", "record.path": str(d / "run")},
        domain_id(),
    )
    assert proc.wait(timeout=90) == 0, proc.text()
    return d / "run"


def _tampered(src: Path, dst: Path, parameters_text) -> Path:
    import shutil

    import yaml

    shutil.copytree(src, dst)
    meta = yaml.safe_load((dst / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"].setdefault("custom_data", {})["flexride.parameters"] = (
        parameters_text
    )
    (dst / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return dst


BAD_PARAMETERS = {
    "not JSON": ("{rate_hz: 1000", r"flexride.parameters is not valid JSON"),
    "a list": ("[1, 2]", r"flexride.parameters is a JSON list, not an object"),
    "deep": (
        "[" * 100_000 + "]" * 100_000,
        r"flexride.parameters is (nested too deeply to read|not valid JSON)",
    ),
    "5000 digits": ('{"rate_hz": 1' + "0" * 5000 + "}", r"flexride.parameters is not valid JSON"),
    "rate abc": ('{"rate_hz": "abc"}', r"flexride.parameters rate_hz = 'abc' is not a step rate"),
    "rate true": ('{"rate_hz": true}', r"flexride.parameters rate_hz = 'True' is not a step rate"),
    "rate 0": ('{"rate_hz": 0}', r"flexride.parameters rate_hz = '0' is not a step rate"),
    "rate -5": ('{"rate_hz": -5}', r"flexride.parameters rate_hz = '-5' is not a step rate"),
    "not text": (12, r"flexride.parameters is int, not JSON text"),
}


@ros
@pytest.mark.parametrize("case", sorted(BAD_PARAMETERS))
def test_bad_recorded_parameters_are_one_line_naming_the_record(tmp_path, recorded_bag, case):
    text, why = BAD_PARAMETERS[case]
    bag = _tampered(recorded_bag, tmp_path / "bag", text)
    rc, so, err = run_cli("simulate", "--road", str(bag), "--out", "o.csv", cwd=tmp_path)
    assert_one_line_error(rc, so, err, rf"metadata.yaml: custom_data: {why}")
    assert not (tmp_path / "o.csv").exists()


@ros
def test_only_the_listed_storage_files_are_read(tmp_path, recorded_bag):
    """An empty stray .mcap (or any file) beside the listed one is no part of the bag: the
    replay is the same as without it."""
    import shutil

    import numpy as np

    clean = tmp_path / "clean"
    shutil.copytree(recorded_bag, clean)
    stray = tmp_path / "stray"
    shutil.copytree(recorded_bag, stray)
    (stray / "aaa_0.mcap").write_bytes(b"")
    (stray / "zzz_9.mcap").write_bytes(b"\x89MCAP0\r\n")
    for bag in (clean, stray):
        rc, so, err = run_cli(
            "simulate", "--road", str(bag), "--out", f"{bag.name}.npz", cwd=tmp_path
        )
        assert rc == 0, err
    a, b = np.load(tmp_path / "clean.npz"), np.load(tmp_path / "stray.npz")
    assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)


def _two_topic_bag(path: Path, rear_offset_s: float, n: int = 200, rate_hz: float = 100.0) -> Path:
    """A rosbag2 bag (written by rosbags) of /road/front and /road/rear, Float64 at rate_hz,
    the rear one starting ``rear_offset_s`` later."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    F64 = ts.types["std_msgs/msg/Float64"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {
            side: w.add_connection(f"/road/{side}", "std_msgs/msg/Float64", typestore=ts)
            for side in ("front", "rear")
        }
        t0 = 1_700_000_000_000_000_000
        for k in range(n):
            for side, off in (("front", 0.0), ("rear", rear_offset_s)):
                w.write(
                    conns[side],
                    t0 + int((k / rate_hz + off) * 1e9),
                    ts.serialize_cdr(F64(data=0.001 * k), "std_msgs/msg/Float64"),
                )
    return path


def test_road_topics_far_apart_are_refused_not_extrapolated(tmp_path):
    """/road/rear starting 1e4 s after /road/front: the replay held one for the other's whole
    start (a 7.6 GB CSV); now one line naming both, nothing written. 0.5 s apart still replays."""
    far = _two_topic_bag(tmp_path / "far", 1e4)
    rc, so, err = run_cli("simulate", "--road", str(far), "--out", "o.csv", cwd=tmp_path)
    assert_one_line_error(rc, so, err, r"topic rear starts 10000 s after front")
    assert not (tmp_path / "o.csv").exists()
    near = _two_topic_bag(tmp_path / "near", 0.5)
    rc, so, err = run_cli(
        "simulate", "--road", str(near), "--out", "n.csv", "--rate", "100", cwd=tmp_path
    )
    assert rc == 0, err


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "s.yaml", "--out", "r\udcff.parquet", "--workers", "0"],
        [
            "simulate",
            "--road-kind",
            "sine",
            "--road-opt",
            "wavelength=5,speed=10",
            "--duration",
            "0.1",
            "--out",
            "o\udcff.parquet",
        ],
        ["comfort", "--in", "i\udcff.csv", "--column", "accel_cg"],
        ["frf", "--frequencies-hz", "1", "--out", "d\udcff"],
    ],
)
def test_names_that_are_not_utf8_are_one_line_and_create_nothing(tmp_path, argv):
    r"""A name with a byte that is not UTF-8 (b'\xff', as the shell passes it): Parquet and
    MCAP cannot take it (a UnicodeEncodeError and an empty ``.parts`` folder before)."""
    (tmp_path / "s.yaml").write_text(
        "method: spectral\nparameters:\n  suspension.front.damping: [1000, 2000]\n"
        "road: {classes: [C], speeds_mps: [20]}\nmetrics: [a_w]\n"
    )
    (tmp_path / os.fsdecode(b"i\xff.csv")).write_text("time,accel_cg\n0,0\n")
    before = sorted(os.listdir(tmp_path))
    rc, so, err = run_cli(*argv, cwd=tmp_path)
    assert_one_line_error(
        rc, so, err, r"'[a-z]\\xff[^']*': the name is not valid UTF-8; give a UTF-8 name"
    )
    assert sorted(os.listdir(tmp_path)) == before


def test_table_writer_partial_names_are_unpredictable(tmp_path):
    """Each writer's partial name carries a random part beside the pid: a name that cannot be
    guessed (and planted) in advance, different for two writers of one output."""
    import re

    a = open_table_writer(tmp_path / "out.csv", ["time", "bounce"])
    b = open_table_writer(tmp_path / "other.csv", ["time", "bounce"])
    for w in (a, b):
        assert re.fullmatch(r"\.(out|other)\.csv\.partial-\d+-[0-9a-f]{12}", w.partial.name), (
            w.partial
        )
    assert a.partial.name.split("-")[-1] != b.partial.name.split("-")[-1]
    for w in (a, b):
        w.__exit__(RuntimeError, RuntimeError("abandoned"), None)
    assert sorted(os.listdir(tmp_path)) == []
