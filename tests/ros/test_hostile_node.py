"""Hostile inputs to the sim node (issue 13, node side): start-up parameters, params files,
output paths, and runtime parameter changes.

For each case: exit code 2 (start-up) or a rejected SetParameters with a reason naming the
parameter (runtime); one line naming what is wrong; no "Traceback" in the output; no file
changed that the user did not ask to write; nothing non-finite published or recorded.
The start-up failures are fast (the node stops before rclpy.init or before stepping); the
runtime cases share one node run.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess

import numpy as np
import pytest
from rosutil import PYTHON, REPO, NodeProcess, TestClient, domain_id, have_rclpy, ros_env

pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(not have_rclpy(), reason="rclpy (ROS 2 Jazzy wheels) not installed"),
]

NODE = "flexride_sim"
MODULE = "flexride_ros.ros.sim_node"


def _run(args: list[str], timeout: float = 60.0) -> tuple[int, str]:
    """The node with raw ``--ros-args`` ``args`` (as a user types them); (rc, stdout + stderr)."""
    p = subprocess.run(
        [PYTHON, "-m", MODULE, "--ros-args", *args],
        cwd=str(REPO),
        env=ros_env(domain_id()),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=timeout,
    )
    return p.returncode, p.stdout


def _assert_one_line_error(rc: int, out: str, *needles: str) -> str:
    assert rc == 2, out
    assert "Traceback" not in out and "Error:" not in out.replace("invalid parameters", ""), out
    lines = [ln for ln in out.splitlines() if "invalid" in ln]
    assert len(lines) == 1, out
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# ---- start-up: typed and ranged parameters --------------------------------------------
STARTUP = [
    # (-p value, what the one line must name)
    ("rate_hz:=1000.5", ("rate_hz", "integer", "-p rate_hz:=")),
    ("rate_hz:=abc", ("rate_hz", "integer", "'abc'")),
    ("rate_hz:=0", ("rate_hz", "must be >= 1 and <= 10000 Hz, got 0")),
    ("rate_hz:=-1", ("rate_hz", "must be >= 1 and <= 10000 Hz")),
    ("rate_hz:=10001", ("rate_hz", "must be >= 1 and <= 10000 Hz")),
    ("duration:=-1", ("duration", "must be >= 0")),
    ("duration:=nan", ("duration", "finite")),
    ("duration:=inf", ("duration", "finite")),
    ("duration:=1e308", ("duration", "1e+09")),
    ("duration:=abc", ("duration", "number")),
    ("vehicle.mass:=-1.0", ("vehicle.mass",)),
    ("vehicle.mass:=1.0e-300", ("vehicle.mass",)),
    ("suspension.front.damping:=1.0e300", ("suspension.front.damping",)),
    ("road.speed:=0.0", ("road.speed", "must be >= 0.1 and <= 100 m/s")),
    ("diagnostics.period:=0.0", ("diagnostics.period", "must be >= 0.05 and <= 3600 s")),
    ("output.stations:=[abc]", ("output.stations", "list of numbers")),
    ("output.stations:=abc", ("output.stations", "list of numbers")),
    ("record.path:=123", ("record.path", "string")),
    ("progress:=maybe", ("progress", "bool")),
    ("road.source:=nowhere", ("road.source",)),
    (
        "rerun.mode:=on",
        ("rerun.mode", "string", "-p rerun.mode:=\"'off'\""),
    ),  # YAML's true: no choice means it
    ("duration:=1e-9", ("duration", "shorter than one step")),  # rounded to 0 steps it ran forever
    ("vehicle.masss:=1.0", ("vehicle.masss", "did you mean vehicle.mass?")),  # a typo was ignored
]


#: run by ``make test-fast`` (each case is a node process, ~2-5 s); the rest are marked slow
FAST = ("rate_hz:=abc", "duration:=nan", "output.stations:=[abc]", "vehicle.mass:=-1.0")


@pytest.mark.parametrize(
    "arg,needles",
    [pytest.param(a, n, id=a, marks=() if a in FAST else pytest.mark.slow) for a, n in STARTUP],
)
def test_startup_parameter_mistake_is_one_line_exit_2(arg, needles):
    rc, out = _run(["-p", arg])
    _assert_one_line_error(rc, out, *needles)


def test_argument_mistakes_are_one_line_on_stderr_exit_2(tmp_path):
    """Unknown ROS arguments (rclpy's UnknownROSArgsError traceback before), a parameter given
    twice (rcl kept one silently), an existing bag directory or a params file as an output
    (the run went on without its recording, or overwrote the params file): one line on
    stderr, nothing on stdout, exit 2, the params file unchanged."""
    params = tmp_path / "p.yaml"
    params.write_text("flexride_sim:\n  ros__parameters:\n    duration: 0.5\n")
    before = params.read_bytes()
    (tmp_path / "old_bag").mkdir()
    cases = [
        (["--bogus"], ("unknown ROS arguments", "--bogus")),
        # what rcl refuses itself: its own "[ERROR] [rcl]: Failed to parse global arguments"
        # line is held back, and its C source locations cut from the reason
        (["-r", "foo"], ("invalid arguments", "Couldn't parse remap rule: '-r foo'")),
        (["--log-level", "bogus"], ("invalid arguments", "log level")),
        (["-p", "duration:=1.0", "-p", "duration:=abc"], ("-p duration: given twice",)),
        (
            ["--params-file", str(params), "-p", f"record.path:={params}"],
            ("record.path", "same file", "--params-file"),
        ),
        (
            [
                "--params-file",
                str(params),
                "-p",
                "rerun.mode:=save",
                "-p",
                f"rerun.path:={params}",
            ],
            ("rerun.path", "same file"),
        ),
        (
            ["-p", f"record.path:={tmp_path / 'old_bag'}"],
            ("record.path", "bag directory already exists"),
        ),
    ]
    for args, needles in cases:
        p = subprocess.run(
            [PYTHON, "-m", MODULE, "--ros-args", *args],
            cwd=str(REPO),
            env=ros_env(domain_id()),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert p.returncode == 2 and p.stdout == "", (args, p.returncode, p.stdout, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in p.stderr and ".c:" not in p.stderr, (
            args,
            p.stderr,
        )
        for n in needles:
            assert n in lines[0], (args, n, lines[0])
    assert params.read_bytes() == before
    assert list((tmp_path / "old_bag").iterdir()) == []


def test_rate_hz_typed_as_a_float_is_accepted():
    """``-p rate_hz:=1000.0`` (what ROS users type) runs at 1000 Hz; the parameter stays an
    integer."""
    rc, out = _run(["-p", "rate_hz:=500.0", "-p", "duration:=0.2"])
    assert rc == 0, out
    assert "500 Hz" in out and "flexride_sim: 100 steps" in out, out


def test_yaml_false_for_a_choice_is_the_choice_meant():
    """``-p rerun.mode:=off`` (rcl's YAML 1.1 reads off as false) selects the choice "off"."""
    rc, out = _run(["-p", "rerun.mode:=off", "-p", "duration:=0.1"])
    assert rc == 0, out
    assert "rerun off" in out and "flexride_sim: 100 steps" in out, out


# ---- start-up: params files --------------------------------------------------------------
def _params_files(tmp_path):
    d = tmp_path
    (d / "bad.yaml").write_text("/**:\n  ros__parameters:\n    rate_hz: [1\n")
    (d / "dir.yaml").mkdir()
    (d / "dup.yaml").write_text("/**:\n  ros__parameters:\n    rate_hz: 100\n    rate_hz: 200\n")
    (d / "wrong.yaml").write_text("wrong_node:\n  ros__parameters:\n    rate_hz: 100\n")
    (d / "latin1.yaml").write_bytes(b"/**:\n  ros__parameters:\n    marker.frame_id: '\xe9'\n")
    (d / "typed.yaml").write_text("/**:\n  ros__parameters:\n    rate_hz: fast\n")
    (d / "physics.yaml").write_text(
        "flexride_sim:\n  ros__parameters:\n    vehicle.mass: 1.0e-300\n"
    )
    return {
        "bad.yaml": ("bad.yaml:4", "YAML"),  # where YAML noticed: the stream end
        "dir.yaml": ("dir.yaml", "directory"),
        "missing.yaml": ("missing.yaml", "No such file"),
        "dup.yaml": ("dup.yaml:4", "duplicate", "rate_hz"),
        "wrong.yaml": ("wrong.yaml", "no section", "flexride_sim"),
        "latin1.yaml": ("latin1.yaml", "UTF-8"),
        "typed.yaml": ("rate_hz", "integer"),
        "physics.yaml": ("physics.yaml", "vehicle.mass"),
    }


def test_params_file_mistakes_are_one_line_exit_2(tmp_path):
    for name, needles in _params_files(tmp_path).items():
        rc, out = _run(["--params-file", str(tmp_path / name)])
        _assert_one_line_error(rc, out, *needles)
    rc, out = _run(["--params-file"])
    _assert_one_line_error(rc, out, "--params-file")


# ---- the same params file gives the CLI and the node the same parameters and errors ----------
SAME_PARAMS = {
    "rate_hz": 500,
    "duration": 0.2,
    "suspension.front.damping": 2500.0,
    "vehicle.mass": 1300.0,
    "marker.frame_id": "plain_frame",
    "output.stations": [0.5, 1.5],
}
PARAMS_FORMS = {
    # a plain mapping, nested and dotted keys mixed
    "plain.yaml": "rate_hz: 500\nduration: 0.2\nsuspension:\n  front:\n    damping: 2500.0\n"
    "vehicle.mass: 1300.0\n"
    "marker.frame_id: plain_frame\noutput.stations: [0.5, 1.5]\n",
    # the ROS 2 form, wildcard section and the node's own name
    "ros.yaml": "/**:\n  ros__parameters:\n    rate_hz: 500\n    duration: 0.2\n"
    "    suspension.front.damping: 2500.0\n"
    "    vehicle:\n      mass: 1300.0\n    marker.frame_id: plain_frame\n"
    "    output.stations: [0.5, 1.5]\n",
    "named.yaml": "flexride_sim:\n  ros__parameters:\n    rate_hz: 500\n    duration: 0.2\n"
    "    suspension:\n"
    "      front: {damping: 2500.0}\n    vehicle.mass: 1300.0\n    marker.frame_id: plain_frame\n"
    "    output.stations: [0.5, 1.5]\n",
}


def _recorded_parameters(mcap_path) -> dict:
    import json

    from mcap.reader import make_reader

    with open(mcap_path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}

    def value(v: str):  # non-string values are stored as JSON, strings as they are
        try:
            return json.loads(v)
        except ValueError:
            return v

    return {k: value(v) for k, v in meta["flexride.parameters"].items()}


def test_a_plain_mapping_reaches_rcl_as_the_same_values(tmp_path):
    """What the node hands rcl for a plain mapping (node_main.ros_params_text), parsed by rcl
    itself (rclpy.init), gives the same overrides as the ROS 2 form of the same values (cheap:
    no DDS traffic, no node run)."""
    import rclpy
    from rclpy.context import Context

    from flexride_ros.ros.node_main import check_params_files

    def overrides(path) -> dict:
        ctx = Context()
        rclpy.init(
            args=["--ros-args", "--params-file", str(path)], context=ctx, domain_id=domain_id()
        )
        try:
            node = rclpy.create_node(
                "flexride_sim", context=ctx, automatically_declare_parameters_from_overrides=True
            )
            try:
                return {
                    n: p.value
                    for n, p in node._parameters.items()
                    if n not in ("use_sim_time", "start_type_description_service")
                }
            finally:
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)

    for name in PARAMS_FORMS:
        (tmp_path / name).write_text(PARAMS_FORMS[name])
    ros = overrides(tmp_path / "ros.yaml")
    assert {k: (list(v) if k == "output.stations" else v) for k, v in ros.items()} == SAME_PARAMS
    ((path, section),) = check_params_files(
        ["--ros-args", "--params-file", str(tmp_path / "plain.yaml")], NODE
    )
    assert path == str(tmp_path / "plain.yaml")
    from flexride_ros.ros.node_main import ros_params_text

    (tmp_path / "translated.yaml").write_text(ros_params_text(section))
    assert overrides(tmp_path / "translated.yaml") == ros
    # a ROS 2 params file is re-emitted too (its section for this node), to the same overrides
    ((path, section),) = check_params_files(
        ["--ros-args", "--params-file", str(tmp_path / "named.yaml")], NODE
    )
    (tmp_path / "named_translated.yaml").write_text(ros_params_text(section))
    assert overrides(tmp_path / "named_translated.yaml") == ros
    # a list rcl refuses as written: [1, 2.5] ("Sequence should be of same type")
    f = tmp_path / "lists.yaml"
    f.write_text("flexride_sim:\n  ros__parameters:\n    output.stations: [1, 2.5]\n")
    ((_, section),) = check_params_files(["--ros-args", "--params-file", str(f)], NODE)
    (tmp_path / "lists_translated.yaml").write_text(ros_params_text(section))
    assert list(overrides(tmp_path / "lists_translated.yaml")["output.stations"]) == [1.0, 2.5]
    # strings stay strings, whatever YAML 1.1 would make of them unquoted (the re-emission used
    # yaml.safe_dump, which left 'n', '08', '1e5' plain: rcl then read False, 8.0, 100000.0)
    tricky = ["n", "Y", "08", "1e5", "4e-06", "inf", "0x1p3", "null", "", "on"]
    section = {**{f"s{i}": v for i, v in enumerate(tricky)}, "sl": ["n", "08"]}
    (tmp_path / "strings_translated.yaml").write_text(ros_params_text(section))
    got = overrides(tmp_path / "strings_translated.yaml")
    assert [got[f"s{i}"] for i in range(len(tricky))] == tricky and list(got["sl"]) == [
        "n",
        "08",
    ], got


def test_node_runs_with_stderr_closed_or_a_broken_pipe(tmp_path):
    """rclpy.init's stderr is held back and written after a successful init: with fd 2 closed,
    or a pipe nobody reads (rcl warns at init with ROS_LOCALHOST_ONLY), the node still runs."""
    import os

    argv = [
        PYTHON,
        "-m",
        "flexride_ros.ros.road_node",
        "--ros-args",
        "-p",
        "road.source:=bump",
        "-p",
        "road.duration:=0.2",
    ]
    closed = subprocess.run(
        argv,
        cwd=str(REPO),
        env=ros_env(domain_id()),
        stdout=subprocess.PIPE,
        preexec_fn=lambda: os.close(2),
        text=True,
        timeout=60,
    )
    assert closed.returncode == 0 and "published 201 samples" in closed.stdout, closed.stdout
    r, w = os.pipe()
    os.close(r)  # nobody reads: writes get EPIPE
    try:
        broken = subprocess.run(
            argv,
            cwd=str(REPO),
            env={**ros_env(domain_id()), "ROS_LOCALHOST_ONLY": "1"},
            stdout=subprocess.PIPE,
            stderr=w,
            text=True,
            timeout=60,
        )
    finally:
        os.close(w)
    assert broken.returncode == 0 and "published 201 samples" in broken.stdout, broken.stdout


def test_a_params_file_with_mixed_or_empty_lists_runs_the_node(tmp_path):
    """``output.stations: [1, 2.5]`` (rcl refused the file) and ``[]`` (rcl reads no value:
    the node said "got nothing"), read by the CLI as lists, run the node with those stations."""
    for stations, want in (("[1, 2.5]", [1.0, 2.5]), ("[]", [])):
        f = tmp_path / "lists.yaml"
        f.write_text(
            "flexride_sim:\n  ros__parameters:\n    duration: 0.1\n"
            f"    output.stations: {stations}\n"
        )
        out_mcap = tmp_path / f"lists{len(want)}.mcap"
        rc, out = _run(
            ["--params-file", str(f), "-p", f"record.path:={out_mcap}", "-p", "rerun.mode:=off"]
        )
        assert rc == 0, (stations, out)
        assert _recorded_parameters(out_mcap)["output.stations"] == want, stations


@pytest.mark.slow
def test_plain_and_ros_params_files_give_the_node_and_the_cli_the_same_parameters(tmp_path):
    """The node reads a plain mapping as the CLI does (issue 13, item 10): every form of the same
    values gives the node the same parameters (as it records them) and the CLI the same model."""
    from flexride_ros.config import load_params, node_params

    recorded, cli = {}, {}
    for name, text in PARAMS_FORMS.items():
        f = tmp_path / name
        f.write_text(text)
        out_mcap = tmp_path / f"{f.stem}.mcap"
        rc, out = _run(["--params-file", str(f), "-p", f"record.path:={out_mcap}"])
        assert rc == 0, (name, out)
        assert "flexride_sim: 100 steps" in out and "500 Hz" in out, (name, out)
        recorded[name] = _recorded_parameters(out_mcap)
        cli[name] = load_params(f, allowed_extra=node_params.node_parameter_names())
    for name in PARAMS_FORMS:
        got = {k: recorded[name][k] for k in SAME_PARAMS}
        assert got == SAME_PARAMS, (name, got)
        assert recorded[name] == {
            **recorded["ros.yaml"],
            "record.path": recorded[name]["record.path"],
        }, name
        assert cli[name] == cli["ros.yaml"], name
    assert (
        cli["plain.yaml"].vehicle.mass == 1300.0
        and cli["plain.yaml"].suspension.front.damping == 2500.0
    )
    # and through the CLI's node command, which checks the file with the CLI's loader first
    res = subprocess.run(
        [
            PYTHON,
            "-m",
            "flexride_ros.cli",
            "sim",
            "--ros-args",
            "--params-file",
            str(tmp_path / "plain.yaml"),
        ],
        cwd=str(REPO),
        env=ros_env(domain_id()),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0 and "flexride_sim: 100 steps" in res.stdout, res.stdout


@pytest.mark.slow
def test_params_file_errors_are_the_same_line_for_the_cli_and_the_node(tmp_path):
    """``wrong_node:`` only, duplicate keys (plain and ROS form), non-UTF-8 (plain and ROS form),
    a wrong key in a plain mapping: both refuse with the same reason, exit code 2."""
    files = {
        "wrong.yaml": b"wrong_node:\n  ros__parameters:\n    rate_hz: 100\n",
        "dup_ros.yaml": b"/**:\n  ros__parameters:\n    rate_hz: 100\n    rate_hz: 200\n",
        "dup_plain.yaml": b"vehicle:\n  mass: 1200.0\nvehicle:\n  length: 3.0\n",
        "latin1_ros.yaml": b"/**:\n  ros__parameters:\n    marker.frame_id: '\xe9'\n",
        "latin1_plain.yaml": b"marker.frame_id: '\xe9'\n",
        "unknown_plain.yaml": b"vehicle:\n  mas: 1200.0\n",
        # a quoted number and YAML 1.1's 1_200.0 are strings to rcl (PyYAML: a string, 1200.0)
        "quoted_ros.yaml": b"/**:\n  ros__parameters:\n    vehicle.mass: '1200'\n",
        "underscore_plain.yaml": b"vehicle.mass: 1_200.0\n",
    }
    for name, data in files.items():
        f = tmp_path / name
        f.write_bytes(data)
        rc, out = _run(["--params-file", str(f)])
        node_line = _assert_one_line_error(rc, out, name)
        cli = subprocess.run(
            [PYTHON, "-m", "flexride_ros.cli", "modes", "--params", str(f)],
            cwd=str(REPO),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            timeout=60,
        )
        assert cli.returncode == 2 and "Traceback" not in cli.stdout, (name, cli.stdout)
        cli_line = cli.stdout.strip().splitlines()[-1]
        # "flexride_sim: invalid parameters: <reason>" and "flexride modes: error: <reason>"
        reason = node_line.split("invalid parameters: ", 1)[1]
        assert cli_line.split("error: ", 1)[1] == reason, (name, node_line, cli_line)


# ---- start-up: outputs never clobber inputs or each other ----------------------------------
def _road_csv(path):
    t = np.arange(0, 2.0, 0.01)
    lines = ["time,front,rear"] + [f"{x:.2f},{0.01 * math.sin(x):.6f},{0.0:.6f}" for x in t]
    path.write_text("\n".join(lines) + "\n")
    return path.read_bytes()


def test_outputs_that_are_inputs_or_each_other_are_refused(tmp_path):
    road = tmp_path / "road.csv"
    content = _road_csv(road)
    os.symlink(road, tmp_path / "road_link.mcap")
    os.link(road, tmp_path / "road_hard.mcap")
    cases = {
        "record = road.file": ["-p", f"record.path:={road}"],
        "record = road.file via symlink": ["-p", f"record.path:={tmp_path / 'road_link.mcap'}"],
        "record = road.file via hard link": ["-p", f"record.path:={tmp_path / 'road_hard.mcap'}"],
    }
    for what, args in cases.items():
        rc, out = _run(
            ["-p", "road.source:=csv", "-p", f"road.file:={road}", "-p", "duration:=0.5", *args]
        )
        _assert_one_line_error(rc, out, "record.path", "road.file", "same file")
        assert road.read_bytes() == content, what  # the input is untouched
    same = tmp_path / "run.mcap"
    for rerun_path in (same, tmp_path / "." / "run.mcap"):
        rc, out = _run(
            [
                "-p",
                "duration:=0.5",
                "-p",
                f"record.path:={same}",
                "-p",
                "rerun.mode:=save",
                "-p",
                f"rerun.path:={rerun_path}",
            ]
        )
        _assert_one_line_error(rc, out, "record.path", "rerun.path", "same file")
        assert not same.exists()  # nothing started, nothing written
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "road.csv",
        "road_hard.mcap",
        "road_link.mcap",
    ]


# ---- the checks behind a runtime change (ROS-free) -------------------------------------------
def test_checked_model_rejects_what_the_ranges_would_let_through():
    """The second line of defence: a model built from parameters that bypass the physical
    ranges (damping 1e300) fails the pole / discretization checks."""
    from flexride_ros.runtime import sim_config
    from flexride_ros.solver.params import params_from_mapping

    rp = params_from_mapping({"model.type": "rigid"})
    model, dm = sim_config.checked_model(rp, 1e-3)
    sus = dataclasses.replace(
        rp.suspension, front=dataclasses.replace(rp.suspension.front, damping=1e300)
    )
    with pytest.raises(ValueError, match="pole|non-finite|spectral|singular"):
        sim_config.checked_model(dataclasses.replace(rp, suspension=sus), 1e-3)
    assert np.all(np.isfinite(dm.Phi))  # the unmodified model passes


# ---- runtime: SetParameters, one node run ----------------------------------------------------
def _read_mcap(path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None, "MCAP without summary (not finished)"
        for _schema, channel, _message, ros in reader.iter_decoded_messages():
            out.setdefault(channel.topic.lstrip("/"), []).append(ros)  # "bounce" or "/bounce"
    return out


def test_an_accepted_change_that_warns_says_so_in_its_result():
    """A valid runtime change whose model build warns (here: 2 bending modes, outside the
    accuracy tolerances) is applied, and the warning is both logged and in the
    SetParameters result's reason, so a client that changed it sees it."""
    dom = domain_id()
    client = TestClient(dom)
    p = NodeProcess(
        MODULE,
        {
            "duration": 60.0,
            "model.flexible_modes": 2,
            "rerun.mode": "off",
            "diagnostics.period": 0.5,
        },
        dom,
    )
    try:
        assert p.wait_for_line("flexible model", 60), p.text()
        diags = client.watch_diagnostics()
        assert client.wait_for(lambda: len(diags) >= 1, 15.0), p.text()
        res = client.set_parameters(NODE, {"model.structural_damping": 0.03})
        assert len(res) == 1 and res[0].successful, res[0].reason
        assert (
            res[0].reason.startswith("accepted with a warning: ")
            and "estimated truncation error" in res[0].reason
        )
        assert client.get_parameters(NODE, ["model.structural_damping"]) == [0.03]
        res = client.set_parameters(NODE, {"road.speed": 15.0})  # no model build: no warning
        assert res[0].successful and res[0].reason == "", res[0].reason
    finally:
        rc = p.stop()
        client.close()
    out = p.text()
    assert rc == 0, out
    assert out.count("estimated truncation error") == 2, out  # at start and at the change


RUNTIME_REJECTED = [
    # (parameter, value, what the reason must name)
    ("suspension.front.damping", 1e300, "suspension.front.damping"),
    ("suspension.front.damping", 1e20, "suspension.front.damping"),
    ("suspension.rear.damping", float("nan"), "suspension.rear.damping"),
    ("suspension.front.damping", float("inf"), "suspension.front.damping"),
    ("suspension.front.damping", -1.0, "suspension.front.damping"),
    ("suspension.front.damping", "abc", "suspension.front.damping"),
    ("model.structural_damping", -0.5, "model.structural_damping"),
    ("model.structural_damping", float("nan"), "model.structural_damping"),
    ("road.speed", 0.0, "road.speed"),
    ("rate_hz", 500, "rate_hz"),  # read-only
    ("use_sim_time", True, "use_sim_time"),  # the steps follow one clock from the start
    ("marker.frame_id", "", "marker.frame_id"),
    ("suspension.front.dampingg", 3000.0, "did you mean suspension.front.damping?"),  # undeclared
    ("", 1.0, "not a parameter of this node"),  # rclpy accepted an empty name
]


def test_runtime_changes_rejected_with_reason_and_nothing_non_finite(tmp_path):
    from std_msgs.msg import Float64

    mcap_path = tmp_path / "run.mcap"
    dom = domain_id()
    client = TestClient(dom)
    bounce = client.watch(Float64, "bounce", convert=lambda m: m.data)
    diags = client.watch_diagnostics()
    p = NodeProcess(
        MODULE,
        {
            "rate_hz": 500,
            "duration": 60.0,
            "record.path": str(mcap_path),
            "diagnostics.period": 0.5,
        },
        dom,
    )
    try:
        assert p.wait_for_line("flexible model", 60), p.text()
        assert client.wait_for(lambda: len(diags) >= 1, 15.0), p.text()
        before = client.get_parameters(
            NODE,
            ["suspension.front.damping", "suspension.rear.damping", "model.structural_damping"],
        )
        for name, value, needle in RUNTIME_REJECTED:
            res = client.set_parameters(NODE, {name: value})
            assert len(res) == 1 and not res[0].successful, (name, value)
            assert needle in res[0].reason, (name, value, res[0].reason)
            assert "\n" not in res[0].reason.strip(), res[0].reason
        # the running model untouched: the values read back are the old ones
        assert (
            client.get_parameters(
                NODE,
                [
                    "suspension.front.damping",
                    "suspension.rear.damping",
                    "model.structural_damping",
                ],
            )
            == before
        )
        # a valid change afterwards is applied (the rejected ones left nothing pending)
        res = client.set_parameters(NODE, {"model.structural_damping": 0.05})
        assert res[0].successful, res[0].reason
        res = client.set_parameters(
            NODE, {"suspension.front.damping": 3000}
        )  # an integer: as 3000.0
        assert res[0].successful, res[0].reason
        assert client.get_parameters(NODE, ["suspension.front.damping"]) == [3000.0]
        n0 = len(bounce)
        assert client.wait_for(lambda: len(bounce) > n0 + 500, 20.0), p.text()
        assert p.proc.poll() is None, p.text()
    finally:
        rc = p.stop()
        client.close()
    out = p.text()
    assert rc == 0, out
    assert "Traceback" not in out and "stepping stopped" not in out, out
    assert out.count("rejected parameter change") >= 1
    assert bounce and all(math.isfinite(b) and abs(b) < 1.0 for b in bounce), max(map(abs, bounce))
    rec = _read_mcap(mcap_path)
    for topic in ("bounce", "pitch"):
        vals = np.array([m.data for m in rec[topic]])
        assert vals.size > 500 and np.all(np.isfinite(vals)) and np.max(np.abs(vals)) < 1.0, topic
    state = np.array([list(m.position) + list(m.velocity) for m in rec["state"]])
    assert np.all(np.isfinite(state))


@pytest.mark.parametrize(
    "module,arg,needle",
    [
        ("flexride_ros.ros.road_node", "road.rate_hz:=abc", "road.rate_hz"),
        ("flexride_ros.ros.skyhook_node", "skyhook.coefficient:=abc", "skyhook.coefficient"),
        ("flexride_ros.ros.road_node", "road.speed:=0.0", "road.speed"),
        # the wheelbase taken from vehicle.length (road.wheelbase 0): the message names what was
        # given
        ("flexride_ros.ros.road_node", "vehicle.length:=1e20", "vehicle.length = 1e+20 m"),
    ],
)
def test_other_nodes_same_one_line_errors(module, arg, needle):
    """The road and skyhook nodes declare through the same ros/parameters.declare."""
    p = subprocess.run(
        [PYTHON, "-m", module, "--ros-args", "-p", arg],
        cwd=str(REPO),
        env=ros_env(domain_id()),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=60,
    )
    _assert_one_line_error(p.returncode, p.stdout, needle)


# ---- road files held to road.max_abs, as road topics are --------------------------------------
def test_road_file_beyond_road_max_abs_is_refused_at_start(tmp_path):
    """A road file with a 1e300 m sample (or over a lowered road.max_abs) is one line, exit 2,
    naming the file, the line and the bound: nothing steps, nothing is recorded."""
    road = tmp_path / "road.csv"
    _road_csv(road)
    lines = road.read_text().splitlines()
    lines[5] = "0.04,1e300,0.0"
    road.write_text("\n".join(lines) + "\n")
    bag = tmp_path / "bag"
    rc, out = _run(
        [
            "-p",
            "road.source:=csv",
            "-p",
            f"road.file:={road}",
            "-p",
            "duration:=0.5",
            "-p",
            f"record.path:={bag}",
        ]
    )
    line = _assert_one_line_error(
        rc, out, "road.source = csv", str(road), "line 6", "road.max_abs = 1 m"
    )
    assert "1e+300" in line
    assert not bag.exists()


def test_road_file_bound_follows_road_max_abs(tmp_path):
    """The file bound is the node's road.max_abs (ROS-free: the road source the node builds)."""
    from flexride_ros.config.node_params import ConfigError
    from flexride_ros.runtime.road_feed import road_source

    road = tmp_path / "road.csv"
    road.write_text("time,front,rear\n0,0,0\n1,0.2,0\n2,0,0\n")
    profile = tmp_path / "profile.csv"
    profile.write_text("x,z\n0,0\n1,0.2\n2,0\n")
    for path in (road, profile):
        values = {"road.source": "csv", "road.file": str(path), "road.speed": 20.0}
        assert road_source({**values, "road.max_abs": 1.0}, 3.0) is not None
        with pytest.raises(ConfigError, match=r"exceeds road.max_abs = 0.1 m"):
            road_source({**values, "road.max_abs": 0.1}, 3.0)


def test_flexride_sim_reads_the_section_of_the_renamed_node(tmp_path):
    """``flexride sim`` checks a params file as the node does: with ``-r __node:=car`` the
    ``car:`` section applies (the CLI's check wanted flexride_sim's and refused the file)."""
    f = tmp_path / "car.yaml"
    f.write_text("car:\n  ros__parameters:\n    duration: 0.05\n")
    res = subprocess.run(
        [
            PYTHON,
            "-m",
            "flexride_ros.cli",
            "sim",
            "--ros-args",
            "-r",
            "__node:=car",
            "--params-file",
            str(f),
        ],
        cwd=str(REPO),
        env=ros_env(domain_id()),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0 and "50 steps" in res.stdout, res.stdout


#: a node whose construction is interrupted (Ctrl-C, or SIGTERM under the node's own handlers)
INTERRUPTED_MAKE = r"""
import os, signal, sys
from flexride_ros.ros.node_main import run_node
own = sys.argv[1] == "own"
def make():
    os.kill(os.getpid(), signal.SIGTERM if own else signal.SIGINT)
    import time; time.sleep(5)
    raise SystemExit("the signal did not stop the start-up")
code, node = run_node(make, name="probe", args=[], invalid=(ValueError,), own_signals=own)
print("node", node)
sys.exit(code)
"""


@pytest.mark.parametrize("signals", ["rclpy", "own"])
def test_interrupt_while_the_node_is_made_is_one_line_exit_130(signals):
    """A stop during the node's construction is not a finished run: one line, exit 130 (it
    was exit 0 and nothing said); with rclpy's handler (SIGINT) and the node's own (SIGTERM)."""
    p = subprocess.run(
        [PYTHON, "-c", INTERRUPTED_MAKE, signals],
        cwd=str(REPO),
        env=ros_env(domain_id()),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 130, (p.returncode, p.stdout, p.stderr)
    assert p.stderr.strip() == "probe: interrupted during start-up", p.stderr
    assert "node None" in p.stdout


def test_a_namespaced_node_reads_the_sections_rcl_gives_it(tmp_path):
    """With ``-r __ns:=/car`` the node is /car/flexride_sim: a ``/car/flexride_sim:`` or
    ``/**/flexride_sim:`` section applies (it was refused: 'no section for node'), a bare
    ``flexride_sim:`` one does not (rcl ignores it for a namespaced node): one line, exit 2."""
    for section in ("/car/flexride_sim", "/**/flexride_sim"):
        path = tmp_path / "ns.yaml"
        path.write_text(
            f"{section}:\n  ros__parameters:\n    duration: 0.1\n    vehicle.mass: 1300.0\n"
        )
        rc, out = _run(
            ["-r", "__ns:=/car", "--params-file", str(path)], timeout=90
        )  # ends: duration read
        assert rc == 0 and "Traceback" not in out, (section, out)
    path.write_text("flexride_sim:\n  ros__parameters:\n    duration: 0.1\n")
    rc, out = _run(["-r", "__ns:=/car", "--params-file", str(path)])
    _assert_one_line_error(rc, out, "no section for node '/car/flexride_sim'", "ns.yaml")


def test_generated_runtime_changes_are_applied_in_range_or_refused_with_a_reason(tmp_path):
    """Hypothesis-generated SetParameters on one running node: every dynamic parameter (and a
    few read-only and unknown names) with floats (NaN, inf, subnormal, huge), integers,
    booleans and strings.  Each change is either applied, and reads back as the value given
    within the parameter's range, or refused with a one-line reason naming the parameter and
    the value read back unchanged; the node keeps stepping and records nothing non-finite."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st
    from std_msgs.msg import Float64

    from flexride_ros.config import node_params

    dynamic = sorted(
        [p.name for p in node_params.node_params("sim") if not p.read_only]
        + list(node_params.DYNAMIC_SOLVER_KEYS)
    )
    names = st.sampled_from(dynamic + ["rate_hz", "vehicle.mass", "road.speedd"])
    values = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.floats(min_value=-10.0, max_value=1e7),
        st.integers(-(10**15), 10**15),
        st.booleans(),
        # no NUL (a ROS string parameter ends at one: rclpy reads back 'a' for 'a\x00b')
        # and no lone surrogate (not UTF-8: the client cannot send it)
        st.text(
            st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=6
        ),
    )
    mcap_path = tmp_path / "gen.mcap"
    dom = domain_id()
    client = TestClient(dom)
    bounce = client.watch(Float64, "bounce", convert=lambda m: m.data)
    # duration 0: it runs until the test stops it (a slow DDS service under load cannot outlast it)
    p = NodeProcess(MODULE, {"rate_hz": 500, "duration": 0.0, "record.path": str(mcap_path)}, dom)
    seen = {"applied": 0, "refused": 0}
    try:
        assert p.wait_for_line("flexible model", 60), p.text()

        @settings(
            max_examples=60,
            deadline=None,
            database=None,
            derandomize=True,
            suppress_health_check=list(HealthCheck),
        )
        @given(name=names, value=values)
        def change(name, value):
            declared = name in dynamic or name in ("rate_hz", "vehicle.mass")
            before = client.get_parameters(NODE, [name])[0] if declared else None
            (res,) = client.set_parameters(NODE, {name: value})
            after = client.get_parameters(NODE, [name])[0] if declared else None
            if res.successful:
                seen["applied"] += 1
                spec = (
                    node_params.get(name) if name not in node_params.DYNAMIC_SOLVER_KEYS else None
                )
                if isinstance(value, str):
                    assert after == value, (name, value, after)
                else:
                    assert not isinstance(value, bool) and math.isfinite(value), (
                        name,
                        value,
                        res.reason,
                    )
                    assert after == float(value), (name, value, after)
                    if spec is not None and spec.minimum is not None:
                        assert spec.minimum <= after, (name, value)
                    if spec is not None and spec.maximum is not None:
                        assert after <= spec.maximum, (name, value)
            else:
                seen["refused"] += 1
                reason = res.reason.strip()
                assert reason and "\n" not in reason and "Traceback" not in reason, (
                    name,
                    value,
                    res.reason,
                )
                assert name.rstrip("d") in reason or "did you mean" in reason, (
                    name,
                    value,
                    reason,
                )
                assert after == before or (
                    isinstance(after, float) and math.isnan(after) and math.isnan(before)
                ), (name, value, before, after)

        change()
        n0 = len(bounce)
        assert client.wait_for(lambda: len(bounce) > n0 + 250, 20.0), p.text()  # still stepping
        assert p.proc.poll() is None, p.text()
    finally:
        rc = p.stop()
        client.close()
    out = p.text()
    assert rc == 0 and "Traceback" not in out and "stepping stopped" not in out, out
    print(f"\ngenerated SetParameters: {seen}")
    assert seen["applied"] >= 5 and seen["refused"] >= 5, seen  # both kinds were tried
    rec = _read_mcap(mcap_path)
    state = np.array([list(m.position) + list(m.velocity) for m in rec["state"]])
    assert len(state) > 500 and np.all(np.isfinite(state))


@pytest.mark.parametrize(
    "module,node,text,needles",
    [
        # more output stations than the limit, from a params file (200 k: the same check, 14 s of
        # YAML)
        (
            MODULE,
            "flexride_sim",
            "output.stations: [" + ", ".join(f"{i * 1e-3:.3f}" for i in range(5000)) + "]",
            ("output.stations: 5000 points, at most 1000",),
        ),
        ("flexride_ros.ros.road_node", "flexride_road", "road.rate_hz: [1", ("invalid YAML",)),
        (
            "flexride_ros.ros.road_node",
            "flexride_road",
            "road.speed: 1_0",
            ("road.speed", "expected a number"),
        ),
        (
            "flexride_ros.ros.skyhook_node",
            "flexride_skyhook",
            "skyhook.coefficient: abc",
            ("skyhook.coefficient", "expected a number"),
        ),
    ],
)
def test_params_file_mistakes_of_every_node_are_one_line_exit_2(
    tmp_path, module, node, text, needles
):
    """The road and skyhook nodes read params files through the same checks as the sim node;
    a list beyond its size limit is refused before anything is allocated."""
    path = tmp_path / "p.yaml"
    path.write_text(f"{node}:\n  ros__parameters:\n    {text}\n")
    before = path.read_bytes()
    p = subprocess.run(
        [PYTHON, "-m", module, "--ros-args", "--params-file", str(path)],
        cwd=str(REPO),
        env=ros_env(domain_id()),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=90,
    )
    _assert_one_line_error(p.returncode, p.stdout, *needles)
    assert path.read_bytes() == before and sorted(x.name for x in tmp_path.iterdir()) == ["p.yaml"]


def _rcl_full_name(remaps: list[str]) -> str:
    """Rcl's full name of the node flexride_sim after ``remaps`` (RCLError if rcl refuses them)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(args=["--ros-args", *remaps], context=ctx, domain_id=domain_id())
    try:
        node = Node(NODE, context=ctx)
        name = node.get_fully_qualified_name()
        node.destroy_node()
        return name
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize(
    "remaps",
    [
        ["-r", "__ns:=/car"],
        ["-r", "flexride_sim:__ns:=/car"],  # a rule for this node
        ["-r", "other:__ns:=/car"],  # another node's rule: this one stays in /
        ["-r", "__ns:=/car", "-r", "__ns:=/bus"],  # rcl takes the first rule
        ["-r", "__node:=x", "-r", "__ns:=/car"],
        ["-r", "__name:=x"],  # __name is __node
        ["-r", "__node:=x", "-r", "x:__ns:=/car"],  # the __ns rule for the new name
        ["-r", "__node:=x", "-r", "flexride_sim:__ns:=/car"],  # ... not for the old one
        ["-r", "flexride_sim:__node:=x", "-r", "x:__node:=y"],
        ["-r", "__ns:=/"],
    ],
    ids=lambda r: " ".join(r[1::2]),
)
def test_the_node_name_for_params_file_sections_follows_rcl_remap_rules(tmp_path, remaps):
    """check_params_files names the node as rcl does after the remaps (rclpy asked in each
    case): a file whose one section is rcl's full name of the node is read, one whose section
    is any other of the names these remaps could give is refused."""
    from flexride_ros.ros.node_main import check_params_files
    from flexride_ros.solver.params import ParamsError

    full = _rcl_full_name(remaps)
    for section in {
        full,
        "/flexride_sim",
        "/car/flexride_sim",
        "/bus/flexride_sim",
        "/x",
        "/car/x",
        "/y",
    }:
        path = tmp_path / "ns.yaml"
        path.write_text(f"{section}:\n  ros__parameters:\n    duration: 0.1\n")
        args = ["--ros-args", *remaps, "--params-file", str(path)]
        if section == full:
            assert check_params_files(args, NODE) == [(str(path), {"duration": 0.1})], (
                remaps,
                full,
            )
        else:
            with pytest.raises(ParamsError, match="no section for node"):
                check_params_files(args, NODE)


@pytest.mark.parametrize("ns", ["car", "/car/", "", "//car"])
def test_a_namespace_rcl_refuses_is_one_line_before_the_params_files(tmp_path, ns):
    """-r __ns:=car (relative), /car/, empty or //car: rcl refuses them (rclpy asked), and
    check_params_files says so instead of reading the file's sections for a name rcl would
    not give the node."""
    from rclpy._rclpy_pybind11 import RCLError

    from flexride_ros.ros.node_main import check_params_files
    from flexride_ros.solver.params import ParamsError

    with pytest.raises(RCLError):
        _rcl_full_name(["-r", f"__ns:={ns}"])
    path = tmp_path / "ns.yaml"
    path.write_text("/**:\n  ros__parameters:\n    duration: 0.1\n")
    with pytest.raises(ParamsError, match=r"__ns:=.*a namespace is absolute"):
        check_params_files(["--ros-args", "-r", f"__ns:={ns}", "--params-file", str(path)], NODE)


def test_a_huge_unknown_parameter_name_is_not_logged_in_full():
    """A 100 kB -p name for no parameter: one line that shows its start and its length."""
    rc, out = _run(["-p", "duration:=0.2", "-p", "x" * 100_000 + ":=1"])
    line = _assert_one_line_error(rc, out, "... (100000 characters): not a parameter of this node")
    assert len(line) < 400, len(line)


def test_a_megabyte_frame_id_from_a_params_file_is_refused(tmp_path):
    """A 1 MB marker.frame_id (from a params file: too long for a command line) was accepted
    and published with every marker: one line naming it and its length, exit 2."""
    f = tmp_path / "p.yaml"
    f.write_text(
        "flexride_sim:\n  ros__parameters:\n    duration: 0.2\n    marker.frame_id: "
        + "f" * 1_000_000
        + "\n"
    )
    rc, out = _run(["--params-file", str(f)])
    line = _assert_one_line_error(
        rc, out, "marker.frame_id: must be at most 4096 characters, got 1000000"
    )
    assert len(line) < 400, len(line)
