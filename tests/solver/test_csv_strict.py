r"""CSV cells are numbers as CSV writers write them, and a UTF-8 byte-order mark is not part
of the header (flexride_ros.solver.roadio).

Python's ``float()`` reads ``"1_0"`` as 10 and ``"\u0661\u0662"`` (Arabic-Indic digits) as
12; a CSV writer means neither, so both are refused as non-numeric with the line and column.
Excel and Windows tools write UTF-8 CSV with a leading BOM, which used to become part of
the first column name (``"\ufefftime"``), so ``time`` was "missing".
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from flexride_ros.solver.roadio import RoadFileError, read_road_file, read_table

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _csv(tmp_path, text: str, name: str = "road.csv", bom: bool = False, crlf: bool = False):
    data = text.replace("\n", "\r\n") if crlf else text
    raw = data.encode("utf-8")
    path = tmp_path / name
    path.write_bytes(b"\xef\xbb\xbf" + raw if bom else raw)
    return path


@pytest.mark.parametrize("cell", ["1_0", "0.0_1", "1e1_0", "\u0661\u0662", "\uff11", "1\u0660"])
def test_python_only_number_forms_are_non_numeric(tmp_path, cell):
    path = _csv(tmp_path, f"time,front,rear\n0,0,0\n0.1,{cell},0\n")
    with pytest.raises(RoadFileError) as exc:
        read_road_file(path)
    msg = str(exc.value)
    assert msg == f"{path}: line 3, column 2 (front): non-numeric value {cell!r}", msg
    with pytest.raises(RoadFileError, match="line 3, column 2"):
        read_table(path)


@pytest.mark.parametrize(
    "cell, value",
    [
        ("1", 1.0),
        ("-1.5", -1.5),
        ("+2e-3", 2e-3),
        (".5", 0.5),
        ("5.", 5.0),
        ("1E3", 1000.0),
        ("-0", 0.0),
        ("7.25e+01", 72.5),
    ],
)
def test_plain_decimal_forms_still_read(tmp_path, cell, value):
    path = _csv(tmp_path, f"time,front,rear\n0,0,0\n0.1,{cell},{cell}\n")
    t = read_road_file(path)
    assert t.front[1] == value and t.rear[1] == value  # exact: the same decimal text


def test_nan_still_parses_and_is_refused_as_non_finite(tmp_path):
    path = _csv(tmp_path, "time,front,rear\n0,0,0\n0.1,nan,0\n")
    with pytest.raises(RoadFileError, match="line 3, column front: non-finite value nan"):
        read_road_file(path)


@pytest.mark.parametrize("crlf", [False, True])
def test_utf8_bom_is_not_part_of_the_header(tmp_path, crlf):
    text = "Time,front,rear  # m\n0,0.0,0.0\n0.5,0.01,-0.02\n1.0,0.03,0.04\n"
    path = _csv(tmp_path, text, bom=True, crlf=crlf)
    assert path.read_bytes()[:3] == b"\xef\xbb\xbf"
    t = read_road_file(path)
    np.testing.assert_array_equal(t.time, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(t.front, [0.0, 0.01, 0.03])
    np.testing.assert_array_equal(t.rear, [0.0, -0.02, 0.04])
    # the same file without the BOM reads the same
    plain = read_road_file(_csv(tmp_path, text, name="plain.csv", crlf=crlf))
    np.testing.assert_array_equal(plain.u, t.u)
    assert list(read_table(path)) == ["time", "front", "rear"]


def test_bom_before_a_comment_line(tmp_path):
    path = _csv(tmp_path, "# drive of 2026-12-16\ntime,front,rear\n0,0,0\n1,0.5,0.25\n", bom=True)
    np.testing.assert_array_equal(read_road_file(path).rear, [0.0, 0.25])


def test_a_bom_inside_the_file_is_still_an_error(tmp_path):
    """Only a leading BOM is a BOM; one inside a cell is a stray character."""
    path = _csv(tmp_path, "time,front,rear\n0,0,0\n1,\ufeff0.5,0\n")
    with pytest.raises(RoadFileError, match="line 3, column 2 \\(front\\): non-numeric"):
        read_road_file(path)


def test_cli_reports_1_0_in_one_line_with_exit_2(tmp_path):
    path = _csv(tmp_path, "time,front,rear\n0,0,0\n0.001,1_0,0\n0.002,0,0\n")
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexride_ros.cli",
            "simulate",
            "--road",
            str(path),
            "--out",
            str(tmp_path / "out.csv"),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert (
        str(path) in lines[0] and "line 3, column 2 (front): non-numeric value '1_0'" in lines[0]
    )
