"""Hostile input to the ``flexride`` CLI (issue 13, items 2, 5-10, CLI side).

For each case: exit code 2, exactly one line on stderr naming what is wrong, no traceback,
nothing non-finite printed, and no file changed that the user did not ask to write (every
file under the case's folder is hashed before and after). Most cases run in-process
(``flexride_ros.cli.main``); a few run as subprocesses (warnings, the real stderr, disk full).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcaputil import mcap_bytes
from support import NONFINITE, assert_one_line_error, run_cli

from flexride_ros.config import load_params, load_preset
from flexride_ros.recording.paths import check_distinct, same_file
from flexride_ros.solver import limits
from flexride_ros.solver.checks import ValidationError, check_discrete, check_model, check_number
from flexride_ros.solver.params import ParamsError

REPO = Path(__file__).resolve().parents[2]


def snapshot(root: Path) -> dict[str, tuple[int, str]]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(root))] = (
                p.stat().st_mtime_ns,
                hashlib.sha256(p.read_bytes()).hexdigest(),
            )
    return out


# --------------------------------------------------------------------------- fixtures

GOOD_CSV = "time,front,rear\n0,0,0\n0.5,0.01,0\n1.0,0,0.01\n"
T0 = 1_700_000_000_000_000_000


@pytest.fixture()
def case_dir(tmp_path):
    (tmp_path / "road.csv").write_text(GOOD_CSV)
    (tmp_path / "plain.yaml").write_text("vehicle:\n  mass: 600.0\n")
    (tmp_path / "afile").write_text("not a folder\n")
    (tmp_path / "wrong.yaml").write_text(
        "wrong_node:\n  ros__parameters:\n    vehicle:\n      mass: 500.0\n"
    )
    (tmp_path / "dup.yaml").write_text(
        "/**:\n  ros__parameters:\n    rate_hz: 100\n    rate_hz: 200\n"
    )
    (tmp_path / "plain_bad.yaml").write_text("vehicel.mass: 3.0\n")
    return tmp_path


def yaml_file(d: Path, name: str, text: str | bytes) -> str:
    p = d / name
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return name


# Extreme values that pass the schema's sign checks (issue 13, item 6): each is refused by the
# physical ranges (solver/checks.py) naming the key; the model is never built.
EXTREME_PARAMS = {
    "mass_tiny": ("vehicle:\n  mass: 1.0e-300\n", r"vehicle\.mass: 1e-300 kg is outside"),
    "length_tiny": ("vehicle:\n  length: 1.0e-300\n", r"vehicle\.length"),
    "spring_tiny": (
        "suspension:\n  front:\n    stiffness: 1.0e-9\n",
        r"suspension\.front\.stiffness",
    ),
    "spring_vs_beam": (
        "suspension:\n  front:\n    stiffness: 0.01\n",
        r"k L\^3 / \(E I\) = .* outside",
    ),
    "ei_huge": ("vehicle:\n  youngs_modulus: 1.0e300\n", r"vehicle\.youngs_modulus"),
    "area_moment_huge": ("vehicle:\n  area_moment: 1.0e200\n", r"vehicle\.area_moment"),
    "pitch_inertia_tiny": (
        "model:\n  type: rigid\nvehicle:\n  pitch_inertia: 1.0e-300\n",
        r"vehicle\.pitch_inertia",
    ),
    "damping_huge": (
        "suspension:\n  front:\n    damping: 1.0e300\n",
        r"suspension\.front\.damping",
    ),
    "damping_1e20": ("suspension:\n  rear:\n    damping: 1.0e20\n", r"suspension\.rear\.damping"),
    "stiffness_huge_report": (
        "suspension:\n  front:\n    stiffness: 1.0e300\n",
        r"suspension\.front\.stiffness",
    ),
    "wheel_tiny": (
        "wheels:\n  front:\n    mass: 1.0e-300\n    tyre_stiffness: 2.0e5\n",
        r"wheels\.front\.mass",
    ),
    "duplicate_key": (
        "vehicle:\n  mass: 600.0\n  mass: 700.0\n",
        r":3: duplicate key vehicle\.mass \(first at line 2\)",
    ),
    "wrong_node": (
        "wrong_node:\n  ros__parameters:\n    vehicle:\n      mass: 500.0\n",
        r"no section for node 'flexride_sim' \(sections: wrong_node\)",
    ),
    "non_utf8": ("vehicle:\n  mass: 600.0 # caf\xe9\n".encode("latin-1"), r"not UTF-8"),
}
COMMANDS_WITH_PARAMS = {
    "modes": lambda p: ["modes", "--params", p],
    "modes_system": lambda p: ["modes", "--method", "system", "--params", p],
    "frf": lambda p: ["frf", "--params", p, "--out", "studies"],
    "report": lambda p: ["report", "--params", p, "--out", "rep", "--quick"],
    "simulate": lambda p: ["simulate", "--params", p, "--road", "road.csv", "--out", "o.csv"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS_WITH_PARAMS))
@pytest.mark.parametrize("case", sorted(EXTREME_PARAMS))
def test_extreme_parameters_are_one_line_errors(case_dir, case, command):
    if command in ("report", "frf", "simulate") and case not in (
        "mass_tiny",
        "stiffness_huge_report",
        "duplicate_key",
        "wrong_node",
        "pitch_inertia_tiny",
    ):
        pytest.skip("the same validator as modes; a few representatives keep the suite fast")
    text, fragment = EXTREME_PARAMS[case]
    name = yaml_file(case_dir, "p.yaml", text)
    before = snapshot(case_dir)
    rc, out, err = run_cli(*COMMANDS_WITH_PARAMS[command](name), cwd=case_dir)
    line = assert_one_line_error(rc, out, err, fragment)
    assert "p.yaml" in line
    assert snapshot(case_dir) == before


# ------------------------------------------------------------------- option values (item 6-8)

OPTION_CASES = {
    "modes_count": (["modes", "--count", "10000"], r"--count: must be >= 1 and <= 40, got 10000"),
    "modes_elements": (["modes", "--method", "fem", "--elements", "10000000"], r"--elements"),
    "road_seed": (["road", "--seed", "-1", "--out", "r.csv"], r"--seed: must be >= 0"),
    "road_rate": (
        ["road", "--rate", "1e9", "--speed", "10", "--out", "r.csv"],
        r"--rate: must be > 0 and <= 1e\+07",
    ),
    "road_samples": (
        ["road", "--rate", "1e7", "--speed", "0.001", "--out", "r.csv"],
        r"this would need .* GB \(limit 4 GB; "
        r"raise it with --memory-limit-gb or FLEXRIDE_MEMORY_LIMIT_GB\)",
    ),
    "road_dx": (["road", "--length", "1e7", "--dx", "1e-6", "--out", "r.csv"], r"this would need"),
    "road_length_min": (
        ["road", "--length", "5", "--out", "r.csv"],
        r"--length: must be >= 10 and <= 1e\+07 m",
    ),
    "road_iso_samples": (
        ["--memory-limit-gb", "100", "road", "--length", "1e7", "--out", "r.csv"],
        r"--length 1e\+07 m at --dx 0\.05 m is 2e\+08 samples, "
        r"more than the 33554432 .* raise --dx",
    ),
    "compare_amp_nan": (
        ["compare", "--excitation", "sine", "--amplitude", "nan"],
        r"--amplitude: must be finite",
    ),
    "compare_amp_huge": (
        ["compare", "--excitation", "sine", "--amplitude", "1e300"],
        r"--amplitude: must be",
    ),
    "compare_omega_huge": (["compare", "--excitation", "sine", "--omega", "1e300"], r"--omega"),
    "compare_omega_nyquist": (["compare", "--excitation", "sine", "--omega", "4000"], r"Nyquist"),
    "compare_dt": (
        ["compare", "--excitation", "impulse", "--dt", "1e-9"],
        r"steps\): this would need .* GB",
    ),
    "compare_seed": (["compare", "--excitation", "iso8608", "--seed", "-5"], r"--seed"),
    "frf_omega_max": (
        ["frf", "--omega-max", "1e300"],
        r"--omega-max: must be > 0 and <= 1e\+09 rad/s",
    ),
    "frf_omega_inf": (["frf", "--omega-max", "inf"], r"--omega-max"),
    "frf_order": (
        ["frf", "--omega-min", "100", "--omega-max", "10"],
        r"--omega-max 10 must be > --omega-min",
    ),
    "frf_points": (
        ["frf", "--points", "100000000"],
        r"frf --points 100000000: this would need .* GB",
    ),
    "frf_points_zero": (["frf", "--points", "0"], r"--points"),
    "comfort_discard": (
        ["comfort", "--in", "road.csv", "--column", "front", "--discard", "nan"],
        r"--discard",
    ),
    "simulate_rate": (
        ["simulate", "--road", "road.csv", "--out", "o.csv", "--rate", "nan"],
        r"--rate",
    ),
    "simulate_modes": (
        ["simulate", "--road", "road.csv", "--out", "o.csv", "--flexible-modes", "1000"],
        r"--flexible-modes",
    ),
    "run_duration": (["run", "--duration", "-1", "--out-dir", "runs"], r"--duration: must be > 0"),
    "run_duration_nan": (
        ["run", "--duration", "nan", "--out-dir", "runs"],
        r"--duration: must be finite",
    ),
    "run_params_wrong_node": (
        ["run", "--params", "wrong.yaml", "--out-dir", "runs"],
        r"wrong\.yaml: no section for node 'flexride_sim'",
    ),
    "sim_params_wrong_node": (
        ["sim", "--ros-args", "--params-file", "wrong.yaml"],
        r"wrong\.yaml: no section",
    ),
    "sim_params_dup": (
        ["sim", "--ros-args", "--params-file", "dup.yaml"],
        r"dup\.yaml:4: duplicate key .*rate_hz \(first at line 3\)",
    ),
    "sim_params_plain_bad": (
        ["sim", "--ros-args", "--params-file", "plain_bad.yaml"],
        r"plain_bad\.yaml:1: unknown",
    ),
    "spectral_speed": (["spectral", "--speed", "inf"], r"--speed"),
    "sim_bogus": (["sim", "--bogus"], r"unrecognized arguments: --bogus .*--ros-args"),
    "skyhook_bogus": (["skyhook", "extra", "--ros-args"], r"unrecognized arguments: extra"),
    "argparse_type": (["modes", "--count", "abc"], r"argument --count: invalid int value: 'abc'"),
    "memory_limit_bad": (
        ["--memory-limit-gb", "-3", "modes"],
        r"--memory-limit-gb: must be a finite number",
    ),
    "memory_limit_low": (["--memory-limit-gb", "0.001", "frf"], r"limit 0\.001 GB"),
}


@pytest.mark.parametrize("case", sorted(OPTION_CASES))
def test_bad_option_values(case_dir, case):
    argv, fragment = OPTION_CASES[case]
    before = snapshot(case_dir)
    try:
        rc, out, err = run_cli(*argv, cwd=case_dir)
    finally:
        limits.set_memory_limit_gb(None)
    assert_one_line_error(rc, out, err, fragment)
    assert snapshot(case_dir) == before  # nothing written, not even the output folder's files


def test_road_length_documented_minimum_works(case_dir):
    """--length 10 (the node's road.iso8608.length minimum) gives a road; it was refused naming
    road.n_min, which is not an option of this command."""
    rc, out, err = run_cli("road", "--length", "10", "--out", "r10.csv", cwd=case_dir)
    assert rc == 0, err
    assert len((case_dir / "r10.csv").read_text().splitlines()) == 201


@pytest.mark.parametrize(
    "command",
    [
        ["modes"],
        ["frf"],
        ["comfort", "--in", "road.csv", "--column", "front"],
        ["road", "--out", "r.csv"],
        ["sim"],
    ],
)
@pytest.mark.parametrize("value", ["-5", "0", "lots", "nan"])
def test_invalid_memory_limit_env_is_refused_by_every_command(
    case_dir, monkeypatch, command, value
):
    """FLEXRIDE_MEMORY_LIMIT_GB=-5: modes ran (rc 0) while frf refused it; now every command
    refuses it the same way, before running."""
    monkeypatch.setenv(limits.ENV_VAR, value)
    before = snapshot(case_dir)
    rc, out, err = run_cli(*command, cwd=case_dir)
    assert_one_line_error(
        rc, out, err, rf"^flexride {command[0]}: error: FLEXRIDE_MEMORY_LIMIT_GB: .*{value}"
    )
    assert snapshot(case_dir) == before


# ------------------------------------------------------------------------- results (item 8)


def test_comfort_on_overflowing_values_is_an_error(case_dir):
    t = np.arange(3000) * 1e-3
    z = np.where(np.arange(3000) % 2, 1e300, -1e300)
    (case_dir / "huge.csv").write_text(
        "time,z\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, z))
    )
    before = snapshot(case_dir)
    rc, out, err = run_cli("comfort", "--in", "huge.csv", "--column", "z", cwd=case_dir)
    assert_one_line_error(rc, out, err, r"huge\.csv: column z: result a_w is inf: .*overflow")
    rc, out, err = run_cli("comfort", "--in", "huge.csv", "--column", "z", "--json", cwd=case_dir)
    assert_one_line_error(rc, out, err, r"a_w")
    assert out == ""
    assert snapshot(case_dir) == before


def test_comfort_of_a_zero_signal_prints_no_nan(case_dir):
    """An all-zero signal: a_w, VDV, MTVV 0; the crest factor peak / a_w = 0/0 is said to be
    undefined with the reason (it printed 'crest factor nan', rc 0); JSON gives null."""
    (case_dir / "zero.csv").write_text(
        "time,accel_cg\n" + "".join(f"{k * 1e-3!r},0\n" for k in range(2000))
    )
    rc, out, err = run_cli("comfort", "--in", "zero.csv", "--column", "accel_cg", cwd=case_dir)
    assert rc == 0, err
    assert not NONFINITE.search(out), out
    assert "crest factor n/a (the weighted signal is zero)" in out
    assert re.search(r"MTVV +0 m/s²  \(max 1 s running r\.m\.s\.\)\n", out), out
    rc, out, err = run_cli(
        "comfort", "--in", "zero.csv", "--column", "accel_cg", "--json", cwd=case_dir
    )
    assert rc == 0 and not NONFINITE.search(out), out
    assert json.loads(out) == {"a_w": 0.0, "vdv": 0.0, "mtvv": 0.0, "crest_factor": None}


@pytest.mark.parametrize("kind", ["csv", "npz", "mcap"])
def test_road_files_are_held_to_road_max_abs(case_dir, kind):
    """1e300 m in a road file is refused like on a topic (road.max_abs, default 1 m), naming the
    place."""
    if kind == "csv":
        (case_dir / "big.csv").write_text("time,front,rear\n0,0,0\n0.5,1e300,0\n1,0,0\n")
        where = r"line 3, column front"
    elif kind == "npz":
        np.savez(
            case_dir / "big.npz",
            time=[0.0, 0.5, 1.0],
            front=[0.0, 0.0, 0.0],
            rear=[0.0, -2.0, 0.0],
        )
        where = r"column rear"
    else:
        stamps = [T0 + k * 10_000_000 for k in range(20)]
        (case_dir / "big.mcap").write_bytes(
            mcap_bytes(
                {
                    "/road/front": [(s, 5.0) for s in stamps],
                    "/road/rear": [(s, 0.0) for s in stamps],
                }
            )
        )
        where = r"column front"
    before = snapshot(case_dir)
    rc, out, err = run_cli("simulate", "--road", f"big.{kind}", "--out", "o.csv", cwd=case_dir)
    assert_one_line_error(rc, out, err, where + r": .* exceeds road\.max_abs = 1 m")
    assert snapshot(case_dir) == before


@pytest.mark.parametrize("case", ["csv_1e6_s", "mcap_1e18_ns"])
def test_road_file_spans_are_estimated_before_writing(case_dir, case):
    """A 2-row CSV spanning 1e6 s or an MCAP spanning 1e18 ns: refused before the first row."""
    if case == "csv_1e6_s":
        (case_dir / "long.csv").write_text("time,front,rear\n0,0,0\n1e6,0,0\n")
        name = "long.csv"
    else:
        (case_dir / "long.mcap").write_bytes(
            mcap_bytes(
                {
                    "/road/front": [(T0, 0.0), (T0 + 10**18, 0.0)],
                    "/road/rear": [(T0, 0.0), (T0 + 10**18, 0.0)],
                }
            )
        )
        name = "long.mcap"
    before = snapshot(case_dir)
    rc, out, err = run_cli("simulate", "--road", name, "--out", "o.csv", cwd=case_dir)
    assert_one_line_error(
        rc,
        out,
        err,
        r"steps x .* columns .*: this would write .* GB to o\.csv \(.* GB free there\)",
    )
    assert snapshot(case_dir) == before


# ------------------------------------------------------------------- paths (items 2, 6, 9)


def test_output_equal_to_input_is_refused_also_through_links(case_dir):
    os.symlink(case_dir / "road.csv", case_dir / "sym.csv")
    os.link(case_dir / "road.csv", case_dir / "hard.csv")
    (case_dir / "sub").mkdir()
    for out in (
        "road.csv",
        "./road.csv",
        "sub/../road.csv",
        "sym.csv",
        "hard.csv",
        str(case_dir / "road.csv"),
    ):
        before = snapshot(case_dir)
        rc, so, err = run_cli("simulate", "--road", "road.csv", "--out", out, cwd=case_dir)
        assert_one_line_error(rc, so, err, r"--out = .* is the same file as the input --road")
        assert snapshot(case_dir) == before
    rc, so, err = run_cli("road", "--params", "plain.yaml", "--out", "plain.yaml", cwd=case_dir)
    assert_one_line_error(rc, so, err, r"same file as the input --params")
    rc, so, err = run_cli(
        "sweep",
        str(REPO / "config" / "sweep.yaml"),
        "--out",
        "s.parquet",
        "--plot",
        "s.parquet",
        cwd=case_dir,
    )
    assert_one_line_error(
        rc, so, err, r"--out = 's\.parquet' and --plot = 's\.parquet' are the same file"
    )


def test_paths_functions_the_node_shares(tmp_path):
    a = tmp_path / "a.mcap"
    a.write_bytes(b"x")
    os.link(a, tmp_path / "b.mcap")
    assert same_file(str(a), str(tmp_path / "b.mcap"))
    assert same_file(str(a), str(tmp_path / "." / "a.mcap"))
    assert not same_file(str(a), str(tmp_path / "c.mcap"))
    with pytest.raises(
        ValueError, match=r"record\.path = .* and rerun\.path = .* are the same file"
    ):
        check_distinct(
            {"road.file": str(tmp_path / "r.csv")},
            {"record.path": str(a), "rerun.path": str(tmp_path / "b.mcap")},
        )
    with pytest.raises(
        ValueError, match=r"record\.path = .* is the same file as the input road\.file"
    ):
        check_distinct({"road.file": str(a)}, {"record.path": str(a)})
    check_distinct(
        {"road.file": str(a)}, {"record.path": str(tmp_path / "x.mcap"), "rerun.path": ""}
    )


OUTPUT_PATH_CASES = {
    # (argv with OUT as the output, what OUT is)
    "road_dir": (["road", "--out", "OUT"], "dir", r"is a directory"),
    "simulate_dir": (
        ["simulate", "--road", "road.csv", "--out", "OUT.csv"],
        "dir",
        r"is a directory",
    ),
    "ss_parent_file": (["ss", "--out", "afile/m.npz"], None, r"'afile' is not a directory|afile"),
    "frf_file": (
        ["frf", "--out", "afile"],
        None,
        r"--out = 'afile' exists and is not a directory",
    ),
    "compare_file": (
        ["compare", "--excitation", "bump", "--out", "afile"],
        None,
        r"not a directory",
    ),
    "report_file": (["report", "--quick", "--out", "afile"], None, r"not a directory"),
    "modes_plot_file": (
        ["modes", "--plot", "afile"],
        None,
        r"--plot = 'afile' exists and is not a directory",
    ),
    "run_out_dir_file": (
        ["run", "--duration", "1", "--out-dir", "afile"],
        None,
        r"--out-dir = 'afile'",
    ),
    "road_readonly": (["road", "--out", "ro/r.csv"], "ro", r"ro/r\.csv: Permission denied"),
    "frf_readonly": (["frf", "--out", "ro"], "ro", r"ro.*Permission denied"),
    "modes_plot_readonly": (["modes", "--plot", "ro"], "ro", r"ro.*Permission denied"),
}


@pytest.mark.parametrize("case", sorted(OUTPUT_PATH_CASES))
def test_unwritable_outputs(case_dir, case):
    argv, kind, fragment = OUTPUT_PATH_CASES[case]
    if kind == "dir":
        (case_dir / ("OUT.csv" if "OUT.csv" in argv else "OUT")).mkdir()
    if kind == "ro":
        if os.geteuid() == 0:
            pytest.skip(
                "root writes into read-only folders; the disk-full test covers the write errors"
            )
        (case_dir / "ro").mkdir(mode=0o555)
    before = snapshot(case_dir)
    rc, out, err = run_cli(*argv, cwd=case_dir)
    assert_one_line_error(rc, out, err, fragment)
    assert snapshot(case_dir) == before


# ------------------------------------------------------- disk full (subprocess, RLIMIT_FSIZE)


def _limited(max_bytes: int):
    def pre():
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    return pre


@pytest.mark.parametrize(
    "argv, written",
    [
        (["road", "--out", "r.csv"], ["r.csv"]),
        (["simulate", "--road", "road.csv", "--out", "o.csv"], ["o.csv"]),
        (["frf", "--out", "studies"], ["studies/frf.csv"]),
        (["compare", "--excitation", "bump", "--out", "studies"], ["studies"]),
    ],
)
def test_disk_full_is_one_line_and_the_partial_file_removed(case_dir, argv, written):
    """A write failing with EFBIG (RLIMIT_FSIZE: what a full disk does to the writer) is one
    line naming the path; the partly written file is removed, never reported as written, and
    no temporary file is left."""
    before = snapshot(case_dir)
    res = subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", *argv],
        cwd=case_dir,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_limited(4096),
        env=dict(os.environ, PYTHONWARNINGS="default"),
    )
    assert_one_line_error(res.returncode, res.stdout, res.stderr, r"File too large|No space left")
    # every writer fills a hidden temporary file and publishes it only when complete: the
    # failed one is removed by its writer, nothing was ever under the output's name
    assert "wrote " not in res.stderr
    assert snapshot(case_dir) == before
    for w in written:
        p = case_dir / w
        assert not p.is_file(), p


@pytest.mark.parametrize("signum", [15, 2])
def test_interrupted_simulate_leaves_no_output_under_its_name(case_dir, signum):
    """SIGTERM / SIGINT a few seconds into a long simulate: it left a 351 MB partial kill.csv under
    the final name and printed nothing. Now the rows go to a hidden partial file renamed at the
    end: the signal removes it, one line says so, exit 128 + the signal; a kill.csv there before
    is left untouched."""
    import signal
    import time

    (case_dir / "old.csv").write_text("the user's earlier result\n")
    before = snapshot(case_dir)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "flexride_ros.cli",
            "simulate",
            "--road-kind",
            "sine",
            "--road-opt",
            "wavelength=5,speed=10",
            "--rate",
            "100000",
            "--duration",
            "100",
            "--out",
            "old.csv",
            "--replace",
        ],
        cwd=case_dir,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not list(case_dir.glob(".old.csv.partial-*")):
        time.sleep(0.05)
    assert list(case_dir.glob(".old.csv.partial-*")), "the run never started writing"
    time.sleep(0.5)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, (proc.returncode, err)
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == [
        f"flexride simulate: interrupted by {signal.Signals(signum).name}; "
        "nothing written to old.csv"
    ]
    assert snapshot(case_dir) == before  # old.csv as it was, no partial file left


@pytest.mark.parametrize("name", ["k.csv", "k.npz"])
def test_what_a_sigkilled_simulate_left_is_removed_by_the_next_run(case_dir, name):
    """SIGKILL cannot be caught: the partial file (and an .npz's scratch directory) stays. The
    next run writing the same output removes what a dead process left, and keeps a partial
    file of a process still alive (here: this test's own pid)."""
    import os
    import time

    alive = case_dir / f".{name}.partial-{os.getpid()}"
    alive.write_text("another writer's rows\n")
    argv = [
        sys.executable,
        "-m",
        "flexride_ros.cli",
        "simulate",
        "--road-kind",
        "sine",
        "--road-opt",
        "wavelength=5,speed=10",
        "--rate",
        "100000",
        "--duration",
        "100",
        "--out",
        name,
    ]
    proc = subprocess.Popen(
        argv, cwd=case_dir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    mine = f".{name}.partial-{proc.pid}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not any(
        e.name.startswith(mine) for e in case_dir.iterdir()
    ):
        time.sleep(0.05)
    time.sleep(0.5)
    proc.kill()
    proc.wait(timeout=30)
    left = sorted(e.name for e in case_dir.iterdir() if e.name.startswith(mine))
    assert left, "the killed run left nothing to clean up"
    r = subprocess.run(
        argv[:-6] + ["--rate", "100", "--duration", "1", "--out", name],
        cwd=case_dir,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert not [e.name for e in case_dir.iterdir() if e.name.startswith(mine)], left
    assert alive.read_text() == "another writer's rows\n" and (case_dir / name).is_file()


def test_stale_partial_cleanup_removes_exactly_the_dead_writers_files(tmp_path):
    """Only ``.<name>.partial-<dead pid>`` and its ``.npz-XXXXXXXX`` scratch directory go; a user's
    ``.bak`` or folder named alike, another output's partial file, a live pid's file and a
    symlinked directory's target stay."""
    import os

    from flexride_ros.recording.paths import remove_stale_partials

    dead = 2**22 + 12345  # above the kernel's pid_max default: no such process
    gone = [f".out.npz.partial-{dead}", f".out.npz.partial-{dead}.npz-abcd_123"]
    (tmp_path / gone[0]).write_text("rows")
    (tmp_path / gone[1]).mkdir()
    (tmp_path / gone[1] / "bounce.npy").write_bytes(b"x")
    kept = [
        f".out.npz.partial-{dead}.bak",
        f".out.npz.partial-{dead}.keep",
        f".out.npz.partial-15168.npz.partial-{dead}",
        f".out.npz.partial-{os.getppid()}",
    ]
    for k in kept:
        (tmp_path / k).write_text("mine")
    target = tmp_path / "elsewhere"
    target.mkdir()
    (target / "f").write_text("keep")
    (tmp_path / f".out.npz.partial-{dead + 1}.npz-zzzzzzzz").symlink_to(
        target, target_is_directory=True
    )
    remove_stale_partials(tmp_path / "out.npz")
    left = {e.name for e in tmp_path.iterdir()}
    assert not set(gone) & left and set(kept) <= left, sorted(left)
    assert (target / "f").read_text() == "keep"


@pytest.mark.parametrize("out", ["loop1", "/dev/full", "/dev/null"])
def test_refused_output_is_not_said_to_be_incomplete(case_dir, out):
    """An --out refused before anything was written ('unsupported suffix') is not said to 'may be
    incomplete' (it was for an existing loop1, /dev/full, /dev/null)."""
    (case_dir / "loop1").write_text("kept\n")
    before = snapshot(case_dir)
    rc, so, err = run_cli(
        "simulate",
        "--road-kind",
        "sine",
        "--road-opt",
        "wavelength=5,speed=10",
        "--duration",
        "1",
        "--out",
        out,
        cwd=case_dir,
    )
    line = assert_one_line_error(
        rc,
        so,
        err,
        rf"--out (= '{re.escape(out)}' (exists|is a device)|"
        rf"{re.escape(out)}: unsupported suffix)",
    )
    assert "incomplete" not in line and "removed" not in line, line
    assert snapshot(case_dir) == before


def test_subprocess_stderr_is_one_line_with_warnings_on(case_dir):
    """The real process (warnings at their default) prints one line: no RuntimeWarning first."""
    (case_dir / "p.yaml").write_text("vehicle:\n  mass: 1.0e-300\n")
    for argv in (
        ["modes", "--params", "p.yaml"],
        ["simulate", "--params", "p.yaml", "--road", "road.csv", "--out", "o.csv"],
        ["frf", "--omega-max", "1e300"],
    ):
        res = subprocess.run(
            [sys.executable, "-W", "default", "-m", "flexride_ros.cli", *argv],
            cwd=case_dir,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert_one_line_error(res.returncode, res.stdout, res.stderr, r"error: ")


# ---------------------------------------------------------------------- validator units


def test_check_number_and_model_checks():
    assert check_number("--x", "3", 1, 5, integer=True) == 3
    for bad in ("abc", None, True, math.nan, math.inf, 0.5, 10):
        with pytest.raises(ValidationError, match=r"^--x: "):
            check_number("--x", bad, 1, 5, integer=True)
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model

    model = build_model(load_preset("paper"))
    poles = check_model(model)
    # independent: the undamped frequencies of the same system are the |imag| of lightly damped
    # poles within the damping; here just that the slowest pole magnitude is the first natural
    # frequency to within the damping ratio's effect (|s| = omega_n for a second-order pole pair)
    w = model.system.undamped_frequencies()
    assert abs(np.min(np.abs(poles)) / np.min(w) - 1) < 0.5
    check_discrete(discretize(model, 1e-3))


def test_check_model_rejects_an_unstable_system():
    """A negative stiffness (bypassing the schema) gives a pole in the right half-plane."""
    from dataclasses import replace

    from flexride_ros.solver.model import build_model

    model = build_model(load_preset("paper"))
    system = replace(model.system, K=-np.asarray(model.system.K))
    with pytest.raises(ValidationError, match=r"unstable \(pole "):
        check_model(system)


def test_params_loader_same_result_for_every_form(tmp_path):
    """ROS section '/**', the node's name, '/flexride_sim' and a plain mapping: the same values;
    several sections merged."""
    body = "    vehicle:\n      mass: 610.0\n"
    for name in ("/**", "flexride_sim", "/flexride_sim"):
        p = tmp_path / "f.yaml"
        p.write_text(
            f"{name!r}:\n  ros__parameters:\n{body}"
            if name.startswith("/")
            else f"{name}:\n  ros__parameters:\n{body}"
        )
        assert load_params(p).vehicle.mass == 610.0
    # several sections that apply are merged in file order, as rcl merges them (checked
    # against rclpy in test_rcl_yaml): the later value wins, the other keys stay
    (tmp_path / "two.yaml").write_text(
        "/**:\n  ros__parameters:\n    vehicle:\n      mass: 1.0\n"
        "      length: 3.0\n"
        "flexride_sim:\n  ros__parameters:\n    vehicle:\n      mass: 2.0\n"
    )
    two = load_params(tmp_path / "two.yaml")
    assert (two.vehicle.mass, two.vehicle.length) == (2.0, 3.0)
    (tmp_path / "bad.yaml").write_text(
        "/**:\n  ros__parameters:\n    vehicle.mass: 1.0\n"
        "flexride_sim:\n  ros__parameters:\n    vehicle.mass: heavy\n"
    )
    with pytest.raises(ParamsError, match=r"bad\.yaml:6: vehicle\.mass: expected a number"):
        load_params(tmp_path / "bad.yaml")
    (tmp_path / "other.yaml").write_text(
        "flexride_skyhook:\n  ros__parameters:\n    vehicle:\n      mass: 1.0\n"
    )
    with pytest.raises(ParamsError, match=r"no section for node 'flexride_sim'"):
        load_params(tmp_path / "other.yaml")
    assert load_params(tmp_path / "other.yaml", node_name="flexride_skyhook").vehicle.mass == 1.0


def test_memory_budget_env_and_override(monkeypatch):
    monkeypatch.setenv(limits.ENV_VAR, "0.5")
    assert limits.memory_limit_bytes() == 0.5e9
    with pytest.raises(limits.MemoryBudgetError, match=r"this would need 0\.8 GB \(limit 0\.5 GB"):
        limits.check_array(1e8, 8, "x")
    limits.set_memory_limit_gb(2)
    try:
        limits.check_array(1e8, 8, "x")  # 0.8 GB < 2 GB
    finally:
        limits.set_memory_limit_gb(None)
    monkeypatch.setenv(limits.ENV_VAR, "lots")
    with pytest.raises(ValidationError, match=limits.ENV_VAR):
        limits.memory_limit_bytes()


# ------------------------------------------------ real read-only and full file systems (tmpfs)


@contextlib.contextmanager
def tmpfs(path: Path, options: str):
    """A tmpfs mounted at ``path`` (root only); skips the test where mounting is not permitted."""
    path.mkdir(exist_ok=True)
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True
    )
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode(errors='replace').strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.mark.parametrize(
    "argv",
    [
        ["road", "--out", "fs/r.csv"],
        ["frf", "--out", "fs/studies"],
        ["compare", "--excitation", "bump", "--out", "fs"],
        ["report", "--quick", "--out", "fs"],
        ["modes", "--plot", "fs"],
        ["simulate", "--road", "road.csv", "--out", "fs/o.csv"],
        ["ss", "--out", "fs/m.npz"],
        ["run", "--duration", "1", "--out-dir", "fs/runs"],
    ],
)
def test_read_only_file_system(case_dir, argv):
    with tmpfs(case_dir / "fs", "size=64k,ro"):
        before = snapshot(case_dir)
        rc, out, err = run_cli(*argv, cwd=case_dir)
        # simulate estimates its output first (the free space of a read-only tmpfs is its size)
        assert_one_line_error(
            rc, out, err, r"fs.*Read-only file system|this would write .* to fs/o\.csv"
        )
        assert snapshot(case_dir) == before


@pytest.mark.parametrize(
    "argv",
    [
        ["road", "--out", "fs/r.csv"],
        ["frf", "--out", "fs"],
        ["report", "--quick", "--out", "fs"],
        ["simulate", "--road", "road.csv", "--out", "fs/o.csv"],
    ],
)
def test_full_disk(case_dir, argv):
    """A 64 kB tmpfs: the write fails with ENOSPC; one line, and nothing left in it."""
    with tmpfs(case_dir / "fs", "size=64k"):
        (case_dir / "fs" / "keep.txt").write_text("the user's file\n")
        before = snapshot(case_dir)
        rc, out, err = run_cli(*argv, cwd=case_dir)
        line = assert_one_line_error(
            rc,
            out,
            err,
            r"No space left on device|this would write .* MB to fs/o\.csv "
            r"\(0\.0\d+ MB free there\)",
        )
        assert "wrote " not in err
        assert snapshot(case_dir) == before, (
            line
        )  # keep.txt untouched, the partial outputs removed


# --------------------------------------------------------- CSV forms (item 10) and generated cases


def test_csv_underscore_number_and_bom(case_dir):
    (case_dir / "us.csv").write_text("time,front,rear\n0,0,0\n1_0,0,0\n")
    rc, out, err = run_cli("simulate", "--road", "us.csv", "--out", "o.csv", cwd=case_dir)
    assert_one_line_error(
        rc, out, err, r"us\.csv: line 3, column 1 \(time\): non-numeric value '1_0'"
    )
    (case_dir / "bom.csv").write_bytes(b"\xef\xbb\xbf" + GOOD_CSV.encode())
    rc, out, err = run_cli("simulate", "--road", "bom.csv", "--out", "o.csv", cwd=case_dir)
    assert rc == 0, err


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_EXTREMES = st.sampled_from(
    [1e-300, 1e300, 5e-324, 1e-30, 1e30, 1e-12, 1e20, 1e-3, 1e13, 0.0, -1e-300]
)
_ANY_FLOAT = st.one_of(
    _EXTREMES,
    _EXTREMES,
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=1e-8, max_value=1e12),
)
_KEYS = (
    "vehicle.mass",
    "vehicle.length",
    "vehicle.youngs_modulus",
    "vehicle.area_moment",
    "suspension.front.stiffness",
    "suspension.rear.damping",
    "wheels.front.mass",
    "wheels.front.tyre_stiffness",
    "vehicle.pitch_inertia",
    "model.structural_damping",
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    values=st.dictionaries(st.sampled_from(_KEYS), _ANY_FLOAT, min_size=1, max_size=4),
    rigid=st.booleans(),
    dt=st.sampled_from([1e-4, 1e-3, 1e-2]),
)
def test_generated_parameters_are_refused_or_give_a_finite_stable_model(values, rigid, dt):
    """Any float for these keys: ParamsError (one line, naming a key) or a model whose poles are
    finite and stable and whose discretization is finite: never another exception."""
    from flexride_ros.solver.discrete import discretize
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import params_from_mapping, params_to_flat

    flat = params_to_flat(load_preset("paper"))
    flat.update(values)
    flat["model.type"] = "rigid" if rigid else "flexible"
    flat["model.flexible_modes"] = 4
    try:
        p = params_from_mapping(flat)
    except ParamsError as exc:
        msg = str(exc)
        assert "\n" not in msg and any(k.split(".")[-1] in msg for k in flat), msg
        return
    with warnings.catch_warnings():
        warnings.simplefilter(
            "ignore", RuntimeWarning
        )  # the accuracy estimate's truncation warning
        try:
            model = build_model(p)
        except ValueError as exc:  # e.g. a wheel without a tyre: a ValueError naming the key
            assert "\n" not in str(exc) and "." in str(exc), exc
            return
        poles = check_model(model)
        dm = discretize(model, dt)
    assert (
        np.all(np.isfinite(poles)) and np.all(np.isfinite(dm.Phi)) and np.all(np.isfinite(dm.G1))
    )


@settings(max_examples=40, deadline=None)
@given(
    points=st.one_of(st.integers(), st.sampled_from([0, 1, 2, 10**9, 10**12])),
    omega=st.one_of(st.floats(), st.sampled_from([1e300, 1e9, 1e10, 0.0, -1.0])),
    amplitude=st.floats(),
    dt=st.one_of(st.floats(), st.sampled_from([1e-12, 1e-9, 1e-6, 1.0, 2.0])),
)
def test_generated_option_values_are_validated_before_running(points, omega, amplitude, dt):
    """validate_options: a ValidationError naming the option, or values every study can run with
    (finite, in range, within the memory budget)."""
    import argparse

    from flexride_ros.cli.checks import validate_options
    from flexride_ros.solver.limits import memory_limit_bytes

    frf = argparse.Namespace(
        points=points, omega_min=1.0, omega_max=omega, speed=None, input="front"
    )
    cmp = argparse.Namespace(
        excitation="sine",
        dt=dt,
        duration=None,
        speed=None,
        amplitude=amplitude,
        omega=omega,
        seed=1,
        fem_elements=0,
    )
    for command, ns in (("frf", frf), ("compare", cmp)):
        try:
            validate_options(command, ns)
        except ValidationError as exc:
            assert re.match(r"^(--[a-z-]+|frf --points|compare: )", str(exc)), exc
            assert "\n" not in str(exc)
            continue
        assert all(math.isfinite(v) for v in vars(ns).values() if isinstance(v, float))
        if command == "frf":
            assert 2 <= points and points * 26 * 26 * 64 <= memory_limit_bytes()
            assert 1.0 < omega <= 1e9
        else:
            assert 0 < dt <= 1 and abs(amplitude) <= 1 and 0 < omega < math.pi / dt


@pytest.mark.parametrize(
    "args, option",
    [
        (["--speed", "1e-320"], "--speed"),
        (["--speed", "5e-324"], "--speed"),
        (["--n-min", "1e-300"], "--n-min"),
        (["--n-max", "1e-12"], "--n-max"),
    ],
)
def test_spectral_speeds_and_frequencies_that_underflow_are_one_line_naming_the_option(
    args, option
):
    """1e-320 m/s overflowed the frequency grid's size (a traceback), 5e-324 m/s and --n-min
    1e-300 gave messages that named no option."""
    res = subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", "spectral", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert (
        res.returncode == 2
        and len(lines) == 1
        and lines[0].startswith(f"flexride spectral: error: {option}:")
    ), res.stderr


def test_road_opt_takes_the_names_its_errors_use(case_dir):
    """The errors name road settings as the node does (road.wavelength); --road-opt takes that
    name too, with the same result as the short one (it was refused as road.road.speed)."""
    rc, so, err = run_cli(
        "simulate",
        "--road-kind",
        "sine",
        "--road-opt",
        "speed=10",
        "--duration",
        "0.2",
        "--out",
        "a.csv",
        cwd=case_dir,
    )
    assert_one_line_error(
        rc, so, err, r"needs exactly one of road\.wavelength \(m\) or road\.frequency"
    )
    for name, opts in (
        ("short.csv", "speed=10,wavelength=5"),
        ("long.csv", "road.speed=10,road.wavelength=5"),
    ):
        rc, so, err = run_cli(
            "simulate",
            "--road-kind",
            "sine",
            "--road-opt",
            opts,
            "--duration",
            "0.2",
            "--out",
            name,
            cwd=case_dir,
        )
        assert rc == 0, err
    assert (case_dir / "short.csv").read_text() == (case_dir / "long.csv").read_text()
