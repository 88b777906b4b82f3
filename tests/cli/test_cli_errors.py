"""The real `flexride` CLI (subprocesses) given bad input files (issue 6, item 1, CLI part).

Every case must end with exit code 2, exactly one line on stderr that names the file and the
line / column / array / topic, nothing on stdout, and no traceback.
"""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcaputil import mcap_bytes

REPO = Path(__file__).resolve().parents[2]


def flexride(*args, cwd=REPO):
    env = dict(
        os.environ, PYTHONWARNINGS="default"
    )  # a stray warning would show as an extra stderr line
    return subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def assert_clean_error(res, path, fragment):
    """Exit 2, one stderr line naming ``path`` and matching ``fragment``, no traceback, empty
    stdout."""
    err = res.stderr
    assert res.returncode == 2, (res.returncode, err[-2000:])
    assert "Traceback" not in err, err[-2000:]
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("flexride "), line
    assert ": error: " in line, line
    if path is not None:
        assert str(path) in line, line
    assert re.search(fragment, line), (fragment, line)
    assert res.stdout == "", res.stdout
    return line


# ------------------------------------------------------------------------- input files

GOOD_CSV = "time,front,rear\n0,0,0\n0.5,0.01,0\n1.0,0,0.01\n"

CSV_CASES = {
    # name: (content, fragment naming the place)
    "missing_column": ("time,front\n0,0\n1,0\n", r"missing column\(s\) rear"),
    "non_monotonic": (
        "time,front,rear\n0,0,0\n0.5,0,0\n0.4,0,0\n",
        r"line 4: time 0\.4 is not greater .*line 3",
    ),
    "nan": (
        "# c\ntime,front,rear\n0,0,0\n1,nan,0\n",
        r"line 4, column front: non-finite value nan",
    ),
    "empty": ("", r"empty file"),
    "non_numeric": (
        "time,front,rear\n0,0,0\n1,0,x1\n",
        r"line 3, column 3 \(rear\): non-numeric value 'x1'",
    ),
    "header_only": ("time,front,rear\n", r"no data rows"),
    "ragged": ("time,front,rear\n0,0,0\n1,0\n", r"line 3: expected 3 fields"),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\xff\xfe garbage", r"cannot read|not UTF-8|non-numeric"),
}


def write(path: Path, content) -> Path:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


T0 = 1_700_000_000_000_000_000
STAMPS = [T0 + k * 10_000_000 for k in range(50)]
ROAD = {
    "/road/front": [(s, 0.001 * k) for k, s in enumerate(STAMPS)],
    "/road/rear": [(s, 0.0) for s in STAMPS],
}
T = np.linspace(0, 1, 5)


def road_file(tmp_path: Path, case: str) -> tuple[Path, str]:
    """Build the bad road file of ``case``; return (path, expected fragment)."""
    fmt, _, name = case.partition(":")
    if fmt == "csv":
        content, fragment = CSV_CASES[name]
        return write(tmp_path / f"{name}.csv", content), fragment
    if fmt == "npz":
        arrays, fragment = {
            "missing_array": (
                dict(time=T, front=T),
                r"missing array\(s\) rear \(archive has: front, time\)",
            ),
            "wrong_shape": (
                dict(time=T, front=np.zeros((5, 2)), rear=T),
                r"array front must be 1-D, has shape \(5, 2\)",
            ),
            "ragged": (
                dict(time=T, front=T, rear=T[:3]),
                r"array rear has 3 elements, time has 5",
            ),
            "pickled": (
                dict(time=np.array([object(), 1], dtype=object), front=T, rear=T),
                r"not a readable \.npz .*pickle|is not real numeric",
            ),
        }[name]
        return write(tmp_path / f"{name}.npz", npz_bytes(**arrays)), fragment
    if fmt == "mcap":
        good = mcap_bytes(ROAD)
        data, fragment = {
            "truncated": (good[: len(good) // 2], r"corrupt or truncated MCAP"),
            "missing_topic": (
                mcap_bytes({"/road/front": ROAD["/road/front"], "/imu": [(T0, 1.0)]}),
                r"topic road/rear \(rear\) has no messages; topics in the file: /imu, /road/front",
            ),
            "other_schema": (
                mcap_bytes(
                    {
                        "/road/front": [(s, "x") for s in STAMPS[:3]],
                        "/road/rear": ROAD["/road/rear"],
                    },
                    schemas={"/road/front": ("std_msgs/msg/String", "string data")},
                ),
                r"topic /road/front: schema 'std_msgs/msg/String'",
            ),
            "not_mcap": (b"time,front,rear\n0,0,0\n", r"corrupt or truncated MCAP"),
        }[name]
        return write(tmp_path / f"{name}.mcap", data), fragment
    if fmt == "path":
        if name == "directory":
            p = tmp_path / "dir.csv"
            p.mkdir()
            return p, r"is a directory"
        if name == "fifo":
            p = tmp_path / "pipe.csv"
            os.mkfifo(p)
            return p, r"not a regular file"
        if name == "missing":
            return tmp_path / "nope.npz", r"file not found"
        if name == "suffix":
            return write(tmp_path / "road.txt", GOOD_CSV), r"unsupported road file type '\.txt'"
    raise AssertionError(case)


ROAD_CASES = (
    [f"csv:{n}" for n in CSV_CASES]
    + ["npz:missing_array", "npz:wrong_shape", "npz:ragged", "npz:pickled"]
    + ["mcap:truncated", "mcap:missing_topic", "mcap:other_schema", "mcap:not_mcap"]
    + ["path:directory", "path:fifo", "path:missing", "path:suffix"]
)


@pytest.mark.parametrize("case", ROAD_CASES)
def test_simulate_bad_road_file(tmp_path, case):
    if case == "path:fifo" and not hasattr(os, "mkfifo"):
        pytest.skip("no fifos on this platform")
    path, fragment = road_file(tmp_path, case)
    res = flexride(
        "simulate",
        "--preset",
        "paper",
        "--road",
        path,
        "--rate",
        "100",
        "--out",
        tmp_path / "out.csv",
    )
    assert_clean_error(res, path, fragment)
    assert not (tmp_path / "out.csv").exists()  # nothing half-written


# ------------------------------------------------------------------------- parameter files

YAML_CASES = {
    "syntax": ("vehicle:\n  mass: 600\n  length: [4.25\n", r":\d+: invalid YAML"),
    "tab_indent": ("vehicle:\n\tmass: 600\n", r":2: invalid YAML"),
    "unknown_key": (
        "vehicle:\n  mass: 600\n  lenght: 4.25\n",
        r":3: unknown parameter 'vehicle.lenght' "
        r"\(did you mean 'vehicle.length'\?\)",
    ),
    "wrong_type": (
        "flexride_sim:\n  ros__parameters:\n    vehicle.mass: heavy\n",
        r":3: vehicle.mass: expected a number, got 'heavy'",
    ),
    "out_of_range": ("model:\n  flexible_modes: -1\n", r":2: model.flexible_modes: must be >= 0"),
    "not_a_mapping": ("- 1\n- 2\n", r"expected a mapping"),
    "empty_float_tag": ("vehicle.mass: !!float\n", r":1: vehicle.mass: no value"),
    "empty_list_item": (
        "output:\n  stations:\n    - 1.0\n    -\n",
        r":2: output.stations: item 2 has no value",
    ),
    "binary": (b"\xff\xfe\x00\x01vehicle", r"not UTF-8"),
}


@pytest.mark.parametrize("name", list(YAML_CASES))
def test_modes_bad_params_file(tmp_path, name):
    content, fragment = YAML_CASES[name]
    path = write(tmp_path / f"{name}.yaml", content)
    assert_clean_error(flexride("modes", "--params", path), path, fragment)


def test_params_path_is_a_directory_or_missing(tmp_path):
    d = tmp_path / "params.yaml"
    d.mkdir()
    assert_clean_error(flexride("modes", "--params", d), d, r"is a directory")
    missing = tmp_path / "missing.yaml"
    road = write(tmp_path / "road.csv", GOOD_CSV)
    assert_clean_error(
        flexride("simulate", "--params", missing, "--road", road, "--out", tmp_path / "o.csv"),
        missing,
        r"No such file",
    )


def test_road_subcommand_bad_params(tmp_path):
    path = write(tmp_path / "p.yaml", "suspension:\n  front:\n    stiffness: -1\n")
    res = flexride(
        "road",
        "--params",
        path,
        "--speed",
        "10",
        "--rate",
        "100",
        "--length",
        "200",
        "--out",
        tmp_path / "r.csv",
    )
    assert_clean_error(res, path, r":3: suspension.front.stiffness: must be > 0")


# ------------------------------------------------------------------------- comfort --in


@pytest.mark.parametrize(
    "name, content, fragment",
    [
        (
            "nonnumeric.csv",
            "time,a\n0,1\n0.1,zz\n",
            r"line 3, column 2 \(a\): non-numeric value 'zz'",
        ),
        ("nocol.csv", "time,a\n0,1\n0.1,2\n0.2,3\n", r"no column 'accel_cg'"),
        ("garbage.npz", b"PK\x03\x04 not a zip", r"not a readable \.npz"),
    ],
)
def test_comfort_bad_input(tmp_path, name, content, fragment):
    path = write(tmp_path / name, content)
    res = flexride("comfort", "--in", path, "--column", "accel_cg")
    assert_clean_error(res, path, fragment)


# ------------------------------------------------------------------------- options


@pytest.mark.parametrize("rate", ["0", "-5", "nan", "inf", "1e300"])
def test_simulate_absurd_rate(tmp_path, rate):
    road = write(tmp_path / "road.csv", GOOD_CSV)
    res = flexride("simulate", "--road", road, "--rate", rate, "--out", tmp_path / "o.csv")
    assert_clean_error(res, None, r"--rate")


@pytest.mark.parametrize("out", ["missing_dir/o.csv", "o.txt"])
def test_simulate_unwritable_out(tmp_path, out):
    road = write(tmp_path / "road.csv", GOOD_CSV)
    res = flexride("simulate", "--road", road, "--rate", "100", "--out", tmp_path / out)
    assert_clean_error(res, tmp_path / out, r".")


def test_report_takes_flexible_modes_like_every_model_building_command(capsys):
    """``report --flexible-modes N`` reaches the model the report builds; a bad N is one line,
    exit 2."""
    from flexride_ros.cli.commands import build_parser, main

    args = build_parser().parse_args(["report", "--out", "unused", "--flexible-modes", "4"])
    from flexride_ros.cli.params import load_params_from_args

    assert (
        load_params_from_args(args, flexible_modes=args.flexible_modes).model.flexible_modes == 4
    )
    assert main(["report", "--out", "unused", "--flexible-modes", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--flexible-modes" in err[0]
