"""Helpers shared by several test files: reference solutions, synthetic systems, recorder data.

Independent references (second-order lsim, random and two-mass test systems), the standard
wheel set, the bump + random road used by the wheel / chassis checks, and the synthetic
recorder run of the MCAP, output-process and rosbag2 tests.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import warnings
from pathlib import Path

import numpy as np
import scipy.signal

from flexride_ros.solver.system import OutputMap, SecondOrderSystem

# ---- the CLI in-process

#: a non-finite number printed
NONFINITE = re.compile(r"(?<![A-Za-z_])(nan|inf|-inf|NaN|Inf|infinity)(?![A-Za-z_])")


def run_cli(*args, cwd: Path):
    """main(args) in ``cwd`` with stdout/stderr captured; (rc, stdout, stderr)."""
    from flexride_ros.cli.commands import main  # not imported by the solver tests

    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("error")  # a warning would be an extra stderr line
            try:
                rc = main([str(a) for a in args])
            except SystemExit as exc:  # argparse
                rc = exc.code
    finally:
        os.chdir(old)
    return rc, out.getvalue(), err.getvalue()


def assert_one_line_error(rc, out, err, fragment):
    assert rc == 2, (rc, err[-2000:])
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert re.search(fragment, lines[0]), (fragment, lines[0])
    assert not NONFINITE.search(out), out
    return lines[0]


# ---- vehicles and roads
WHEELS = {
    "wheels.front.mass": 45.0,
    "wheels.front.tyre_stiffness": 2.0e5,
    "wheels.front.tyre_damping": 150.0,
    "wheels.rear.mass": 38.0,
    "wheels.rear.tyre_stiffness": 1.8e5,
    "wheels.rear.tyre_damping": 120.0,
}


# ---- independent references
def lsim_second_order(M, C, K, K_in, C_in, Cq, Cv, Du, Ddu, t, u):
    """Outputs y = Cq q + Cv q' + Du u + Ddu u' of M q'' + C q' + K q = K_in u + C_in u'.

    Exact for a piecewise-linear u (lsim's linear interpolation) with the shifted state;
    Ddu u' uses the left difference of u (the solver's convention)."""
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
    B0 = np.vstack([np.zeros_like(K_in), Mi @ K_in])
    B1 = np.vstack([np.zeros_like(C_in), Mi @ C_in])
    Cz = np.hstack([Cq, Cv])
    sysc = scipy.signal.StateSpace(A, B0 + A @ B1, Cz, Du + Cz @ B1)
    _, y, _ = scipy.signal.lsim(sysc, u, t, X0=np.zeros(2 * n))
    du = np.vstack([np.zeros((1, u.shape[1])), np.diff(u, axis=0) / (t[1] - t[0])])
    return np.atleast_2d(y.T).T + du @ Ddu.T


def bump_and_random_road(L, speed=10.0, dt=1e-3, T=2.5, seed=3):
    """50 mm x 0.5 m half-sine bump at 1 m plus a smooth random road; rear delayed by L / V (m)."""
    t = np.arange(0.0, T, dt)
    rng = np.random.default_rng(seed)
    xs = np.arange(-10.0, speed * T + 10.0, 0.05)
    rough = (
        np.convolve(rng.normal(size=xs.size), np.hanning(15) / np.hanning(15).sum(), "same") * 4e-3
    )

    def profile(x):
        b = np.where((x > 1.0) & (x < 1.5), 0.05 * np.sin(np.pi * (x - 1.0) / 0.5), 0.0)
        return b + np.interp(x, xs, rough)

    u = np.column_stack([profile(speed * t), profile(speed * t - L)])
    return t, u - u[0]


def rel_l2(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


# ---- test systems
def random_system(seed: int, n: int = 3, m: int = 2, ny: int = 7):
    """Random stable system: SPD M and K, PSD C (possibly rank deficient), random outputs."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n))
    M = X @ X.T + n * np.eye(n)
    X = rng.normal(size=(n, n))
    K = (X @ X.T + n * np.eye(n)) * 50.0
    X = rng.normal(size=(n, n - 1))  # rank n-1: one undamped direction is allowed
    C = X @ X.T * 0.3
    sys_ = SecondOrderSystem(
        M,
        C,
        K,
        rng.normal(size=(n, m)) * 30.0,
        rng.normal(size=(n, m)),
        tuple(f"q{i}" for i in range(n)),
        tuple(f"u{j}" for j in range(m)),
    )
    out = OutputMap(
        tuple(f"y{i}" for i in range(ny)),
        rng.normal(size=(ny, n)),
        rng.normal(size=(ny, n)),
        rng.normal(size=(ny, n)),
        rng.normal(size=(ny, m)),
        rng.normal(size=(ny, m)),
        ("-",) * ny,
    )
    return sys_, out


def two_mass_system(c1: float = 400.0, c2: float = 300.0, c3: float = 250.0):
    """Two masses in a chain between two moving bases (inputs: base displacements, m).

    base1 --k1,c1-- m1 --k2,c2-- m2 --k3,c3-- base2.  Outputs: displacements, velocities,
    accelerations and the two base-spring forces on the bodies.
    """
    m1, m2 = 250.0, 40.0
    k1, k2, k3 = 2.0e4, 1.5e5, 3.0e4
    M = np.diag([m1, m2])
    K = np.array([[k1 + k2, -k2], [-k2, k2 + k3]])
    C = np.array([[c1 + c2, -c2], [-c2, c2 + c3]])
    K_in = np.array([[k1, 0.0], [0.0, k3]])
    C_in = np.array([[c1, 0.0], [0.0, c3]])
    sys_ = SecondOrderSystem(M, C, K, K_in, C_in, ("x1", "x2"))
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    names = ("x1", "x2", "v1", "v2", "a1", "a2", "f1", "f2")
    Cq = np.vstack([I2, Z2, Z2, -np.diag([k1, k3])])
    Cv = np.vstack([Z2, I2, Z2, -np.diag([c1, c3])])
    Ca = np.vstack([Z2, Z2, I2, Z2])
    Du = np.vstack([Z2, Z2, Z2, np.diag([k1, k3])])
    Ddu = np.vstack([Z2, Z2, Z2, np.diag([c1, c3])])
    out = OutputMap(
        names, Cq, Cv, Ca, Du, Ddu, ("m", "m", "m/s", "m/s", "m/s^2", "m/s^2", "N", "N")
    )
    return sys_, out


# ---- a synthetic run for the recorder, output-process and rosbag2 tests
RECORDER_STATIONS = np.linspace(0.0, 5.0, 11)


RECORDER_TOPICS = {
    "road/front": "std_msgs/msg/Float64",
    "road/rear": "std_msgs/msg/Float64",
    "bounce": "std_msgs/msg/Float64",
    "pitch": "std_msgs/msg/Float64",
    "state": "sensor_msgs/msg/JointState",
    "deflection": "std_msgs/msg/Float64MultiArray",
}


def recorder_output_names(n_eta: int = 2, n_st: int = 11, eta_vel: bool = False) -> list[str]:
    names = [
        "bounce",
        "pitch",
        "bounce_velocity",
        "pitch_velocity",
        "bounce_acceleration",
        "pitch_acceleration",
    ]
    names += [f"eta_{i + 1}" for i in range(n_eta)]
    if eta_vel:
        names += [f"eta_{i + 1}_velocity" for i in range(n_eta)]
    names += ["deflection_mid"] + [f"deflection_{i}" for i in range(n_st)] + ["accel_cg"]
    return names


def recorder_synthetic(n: int, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Steps (n, 2) of road inputs (m) and outputs (n, ny) that differ per step and entry."""
    k = np.arange(n)[:, None]
    u = np.hstack([1e-3 * np.sin(0.01 * k), 2e-3 * np.cos(0.013 * k)])
    y = np.sin(0.001 * (k + 1) * (np.arange(len(names))[None, :] + 1.0)) * 1e-2
    return u, y
