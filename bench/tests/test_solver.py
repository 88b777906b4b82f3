"""``python -m bench.solver`` (``make bench``): runs end to end on a tiny N, and its lsim
cross-check agrees with simulate_batch (the figures it prints are not asserted: speed is
measured by the benchmark, never in a test)."""

from __future__ import annotations

import pytest

from bench import solver as bench

pytestmark = pytest.mark.slow


def test_solver_bench_runs_and_its_lsim_cross_check_agrees(capsys):
    rows = bench.run_benchmark(
        steps=2000,
        modes=(2,),
        repeats=1,
        lsim_steps=1000,
        stepper_block=500,
        stepper_repeats=1,
        dlsim_steps=1000,
    )
    # lsim (interp=True) and the exact FOH batch solve the same piecewise-linear road exactly:
    # they differ by rounding only (measured 5e-13 relative), far below 1e-9.
    assert rows[0].lsim_maxrel < 1e-9
    assert rows[0].stepper_us > 0 and rows[0].batch_rate("modal") > 0
    assert (
        bench.main(["--steps", "2000", "--lsim-steps", "1000", "--repeats", "1", "--modes", "2"])
        == 0
    )
    out = capsys.readouterr().out
    assert "batch/lsim" in out and "scaled linearly" in out


def test_blas_block_measurement_runs(capsys):
    assert bench.main(["--blas", "--steps", "5000", "--repeats", "1"]) == 0
    assert "ratio one/blocked" in capsys.readouterr().out


def test_statespace_measurement_shows_the_dropped_e_error():
    lines = bench.dropped_e(duration_s=2.0).splitlines()
    rough = float(lines[1].split("susp_force_front ")[1].split(" %")[0])
    drop = float(lines[2].split("accel_cg: E dropped ")[1].split(" %")[0])
    vel = float(lines[2].split("velocity inputs ")[1].split(" %")[0])
    # E carries most of the damper force: without it the error is of the order of the signal
    assert rough > 50.0 and drop > 5.0 and vel < 0.01, lines
