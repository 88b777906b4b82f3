"""The ``flexride`` CLI's one validator for options, paths and errors (ROS-free).

:func:`guarded` runs a subcommand after :func:`validate_options` (every number option
finite and in the range of :data:`OPTION_RULES`; sizes checked against the memory budget,
:mod:`flexride_ros.solver.limits`) and :func:`check_paths` (no output is an input or
another output, also through symlinks and hard links:
:func:`flexride_ros.recording.paths.check_distinct`).
Known error types (:data:`KNOWN_ERRORS`, and OSError on the user's paths) become one line
``flexride <command>: error: ...`` and exit code 2; files this run created before it failed
are removed and said so. Any other exception keeps its traceback: it is a bug.

:class:`OneLineParser` makes argparse's own errors one line too (no usage block).
"""

from __future__ import annotations

import argparse
import errno
import math
import os
import signal
import stat
import sys
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path

from flexride_ros.config.node_params import ConfigError
from flexride_ros.recording.paths import (
    REPLACE_HINT,
    OutputRefused,
    check_distinct,
    output_path,
)
from flexride_ros.solver.checks import ROAD_MAX_ABS_M, ValidationError
from flexride_ros.solver.limits import check_array, memory_limit_bytes, set_memory_limit_gb
from flexride_ros.solver.params import MAX_FLEXIBLE_MODES, SOLVER_SPECS, ParamsError
from flexride_ros.solver.road import RoadConfigError
from flexride_ros.solver.road_profiles import MAX_ISO_SAMPLES
from flexride_ros.solver.roadio import RoadFileError, not_a_file_to_read
from flexride_ros.solver.schema import POSITIVE, Param

#: exit code of every refused command line or input (argparse's, too)
EXIT_USAGE = 2

__all__ = [
    "CliError",
    "EXIT_USAGE",
    "OneLineParser",
    "OPTION_RULES",
    "validate_options",
    "check_paths",
    "guarded",
    "reject_passthrough_extras",
]


class CliError(Exception):
    """An expected user error found by a command: printed as one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse with its errors as one line ``<prog>: error: <message>`` (exit 2)."""

    def error(self, message: str):  # noqa: D401 - argparse's API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


#: the highest angular frequency an option may ask for (rad/s): 1e9 rad/s is far beyond any
#: mode of a vehicle, and (1e9)^2 * M stays far from overflow
OMEGA_MAX_RAD_S = 1e9
#: largest upper bound of the model's DOF (MAX_FLEXIBLE_MODES bending modes + 4 + 2 wheels):
#: for estimates
_MAX_DOF = MAX_FLEXIBLE_MODES + 6

#: the slowest vehicle speed an option may give (m/s): far below it the road's temporal
#: frequencies n v underflow to zero and the frequency grids cannot be built
SPEED_MIN_MPS = 1e-3
#: the lowest spatial frequency an option may give (cycles/m): a wavelength of 1000 km
N_MIN_CYCLES_PER_M = 1e-6


def _option(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def _int(dest: str, lo: int, hi: int) -> Param:
    """The spec of the integer option ``--DEST`` in ``[lo, hi]``."""
    return Param(_option(dest), "int", None, minimum=lo, maximum=hi)


def _num(dest: str, lo: float | None, hi: float | None = None, unit: str = "") -> Param:
    """The spec of the number option ``--DEST`` in ``[lo, hi]`` (None: unbounded)."""
    return Param(_option(dest), "float", None, unit, minimum=lo, maximum=hi)


def _pos(dest: str, hi: float | None = None, unit: str = "") -> Param:
    """The spec of the number option ``--DEST`` in ``(0, hi]``."""
    return Param(_option(dest), "float", None, unit, maximum=hi, **POSITIVE)


def _key(dest: str, key: str) -> Param:
    """The spec of the option ``--DEST`` that sets the solver key ``key``: its kind and range."""
    return replace(SOLVER_SPECS[key], name=_option(dest), default=None)


_MODES = _key("flexible_modes", "model.flexible_modes")
_SPEED = _num("speed", SPEED_MIN_MPS, 1e3, "m/s")
_N_MIN, _N_MAX = (_num(d, N_MIN_CYCLES_PER_M, 1e3, "cycles/m") for d in ("n_min", "n_max"))
_SEED = _int("seed", 0, 2**32 - 1)

#: the number options of each command (each a :class:`~flexride_ros.solver.schema.Param`
#: named ``--option``): :func:`validate_options` checks every one given
OPTION_RULES: dict[str, tuple[Param, ...]] = {
    "modes": (_int("count", 1, 40), _int("elements", 2, 5000), _MODES),
    "simulate": (_pos("rate", 1e7, "Hz"), _pos("duration", None, "s"), _MODES),
    "ss": (_MODES,),
    "run": (_pos("duration", 1e7, "s"),),
    "road": (
        _SEED,
        _num("length", 10.0, 1e7, "m"),
        _pos("dx", 100.0, "m"),
        _N_MIN,
        _N_MAX,
        _SPEED,
        _pos("rate", 1e7, "Hz"),
        _pos("duration", 1e9, "s"),
    ),
    "comfort": (_num("discard", 0.0, None, "s"),),
    "frf": (
        _int("points", 2, 10**9),
        _SPEED,
        _pos("omega_min", OMEGA_MAX_RAD_S, "rad/s"),
        _pos("omega_max", OMEGA_MAX_RAD_S, "rad/s"),
        _MODES,
    ),
    "compare": (
        _pos("dt", 1.0, "s"),
        _pos("duration", 1e7, "s"),
        _SPEED,
        _num("amplitude", -ROAD_MAX_ABS_M, ROAD_MAX_ABS_M, "m"),
        _pos("omega", OMEGA_MAX_RAD_S, "rad/s"),
        _SEED,
        _key("fem_elements", "chassis.fem_elements"),
        _MODES,
    ),
    "spectral": (_SPEED, _N_MIN, _N_MAX, _MODES),
    "sweep": (_int("workers", 0, 256), _num("flush_every", 0.0, 1e6, "s")),
    "report": (_MODES,),
}

#: bytes kept per sample / frequency point, upper bounds of what the studies allocate:
#: a road sample (t, front, rear, the generator's FFT work arrays), one time step of compare
#: (states and outputs of up to four models), one FRF point (complex (n, n) systems and their
#: solutions); budgets only need the order of magnitude
BYTES_PER_ROAD_SAMPLE = 128
BYTES_PER_COMPARE_STEP = 4 * 8 * (4 * _MAX_DOF + 64)
BYTES_PER_FRF_POINT = 4 * 16 * _MAX_DOF * _MAX_DOF

_DEFAULT_DURATION = {"impulse": 5.0, "sine": 30.0, "bump": 3.0, "iso8608": 10.0}


def _memory_checks(command: str, args: argparse.Namespace) -> None:
    if command == "frf":
        # lazy: studies.toolkit (matplotlib's pieces, the studies) adds ~30 ms (measured with
        # -X importtime) to every command's start-up; only frf needs it here
        from flexride_ros.studies.toolkit import FRF_POINTS

        if getattr(args, "frequencies_hz", None):
            n = len(number_list(args.frequencies_hz, "--frequencies-hz"))
            check_array(n, BYTES_PER_FRF_POINT, f"frf --frequencies-hz ({n} frequencies)")
        else:
            check_array(
                args.points or FRF_POINTS,
                BYTES_PER_FRF_POINT,
                f"frf --points {args.points or FRF_POINTS}",
            )
    elif command == "compare":
        duration = args.duration or _DEFAULT_DURATION.get(args.excitation, 30.0)
        check_array(
            duration / args.dt,
            BYTES_PER_COMPARE_STEP,
            f"compare: {duration:g} s at --dt {args.dt:g} ({duration / args.dt:.3g} steps)",
        )
    elif command == "road":
        if args.rate is not None and args.speed is not None:
            duration = args.duration or args.length / args.speed
            check_array(
                duration * args.rate,
                BYTES_PER_ROAD_SAMPLE,
                f"road: {duration:g} s at --rate {args.rate:g} "
                f"({duration * args.rate:.3g} samples)",
            )
        check_array(
            args.length / args.dx,
            BYTES_PER_ROAD_SAMPLE,
            f"road: --length {args.length:g} at --dx {args.dx:g} "
            f"({args.length / args.dx:.3g} samples)",
        )
        if args.length / args.dx > MAX_ISO_SAMPLES:
            raise ValidationError(
                f"--length {args.length:g} m at --dx {args.dx:g} m is {args.length / args.dx:.3g} "
                f"samples, more than the {MAX_ISO_SAMPLES} an ISO 8608 road is synthesized with: "
                f"raise --dx to >= {args.length / MAX_ISO_SAMPLES:.3g} m or shorten --length"
            )


def validate_options(command: str, args: argparse.Namespace) -> None:
    """Raise :class:`ValidationError` naming the first bad option of ``args``: any float not
    finite, a value outside :data:`OPTION_RULES` or a size beyond the memory budget."""
    for dest, value in vars(args).items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ValidationError(f"{_option(dest)}: must be finite, got {value!r}")
    for rule in OPTION_RULES.get(command, ()):
        value = getattr(args, rule.name[2:].replace("-", "_"), None)
        reason = None if value is None else rule.check(value)
        if reason:
            raise ValidationError(reason)
    if command == "frf" and getattr(args, "frequencies_hz", None) is not None:
        number_list(
            args.frequencies_hz,
            "--frequencies-hz",
            maximum=OMEGA_MAX_RAD_S / (2 * math.pi),
            unit="Hz",
        )
        given = [o for o in ("omega_min", "omega_max", "points") if getattr(args, o) is not None]
        if given:
            raise ValidationError(
                f"--frequencies-hz gives the frequencies itself; drop {_option(given[0])}"
            )
    if command == "frf" and args.omega_max is not None:
        # lazy, as in _memory_checks: ~30 ms of start-up for the one command that needs it
        from flexride_ros.studies.toolkit import FRF_OMEGA_MIN_RAD_S

        omega_min = getattr(args, "omega_min", None) or FRF_OMEGA_MIN_RAD_S
        if not args.omega_max > omega_min:
            raise ValidationError(
                f"--omega-max {args.omega_max:g} must be > --omega-min {omega_min:g} rad/s"
            )
    if command == "road" and args.n_max is not None and not args.n_max > args.n_min:
        raise ValidationError(f"--n-max {args.n_max:g} must be > --n-min {args.n_min:g} cycles/m")
    if command == "compare" and args.omega is not None and not args.omega < math.pi / args.dt:
        raise ValidationError(
            f"--omega {args.omega:g} rad/s is at or above the Nyquist frequency pi / --dt = "
            f"{math.pi / args.dt:.6g} rad/s of --dt {args.dt:g} s: lower it or the time step"
        )
    _memory_checks(command, args)


def number_list(
    text: str, option: str, *, maximum: float | None = None, unit: str = ""
) -> list[float]:
    """``"a,b,c"`` as floats, each finite and > 0 (and <= ``maximum``), else ValidationError
    naming ``option`` and the bad item."""
    items = [x.strip() for x in str(text).split(",")]
    if not any(items):
        raise ValidationError(
            f"{option}: expected a comma-separated list of numbers, got {text!r}"
        )
    spec = Param(option, "float", None, unit, maximum=maximum, **POSITIVE)
    values = []
    for x in items:
        try:
            v = float(x)
        except ValueError:
            raise ValidationError(
                f"{option}: {x!r} is not a number (expected e.g. 1.5,10,38.8)"
            ) from None
        reason = spec.check(v)
        if reason:
            raise ValidationError(reason)
        values.append(v)
    return values


# ------------------------------------------------------------------------------ paths

#: (dest, what) of the options that name input files / output files / output folders
INPUTS = {"params": "--params", "road": "--road", "spec": "SPEC"}
FILE_OUTPUTS = {"simulate": ("out",), "ss": ("out",), "road": ("out",), "sweep": ("out", "plot")}
DIR_OUTPUTS = {
    "frf": ("out",),
    "compare": ("out",),
    "report": ("out",),
    "modes": ("plot",),
    "run": ("out_dir",),
}


def _paths(
    command: str, args: argparse.Namespace
) -> tuple[dict[str, str], dict[str, str], dict[str, str]]:
    ns = vars(args)
    inputs = {what: ns[d] for d, what in INPUTS.items() if isinstance(ns.get(d), str)}
    if command == "comfort" and ns.get("input"):
        inputs["--in"] = ns["input"]
    files = {_option(d): ns[d] for d in FILE_OUTPUTS.get(command, ()) if ns.get(d)}
    dirs = {_option(d): ns[d] for d in DIR_OUTPUTS.get(command, ()) if ns.get(d)}
    if command == "frf" and ns.get("out"):  # --out FILE.csv (not a folder): the CSV, PNG beside it
        from flexride_ros.studies.toolkit import frf_out_paths  # lazy: see _memory_checks

        csv, png = frf_out_paths(ns["out"])
        if csv.parent != Path(ns["out"]):
            dirs.pop("--out")
            files["--out"] = str(csv)
            if ns.get("plot"):
                files["--out (figure)"] = str(png)
    return inputs, files, dirs


def check_paths(command: str, args: argparse.Namespace) -> None:
    """Refuse (ValueError naming both options) an output that is an input or another output,
    an output file that is a directory, an output folder that is a file, a name that is not
    valid UTF-8."""
    inputs, files, dirs = _paths(command, args)
    try:
        for what, value in {**inputs, **files, **dirs}.items():
            try:
                value.encode("utf-8")
            except UnicodeEncodeError:
                raise ValidationError(
                    f"{what} {repr(os.fsencode(value))[1:]}: the name is not valid UTF-8; "
                    "give a UTF-8 name (Parquet, MCAP and ROS 2 take only those)"
                ) from None
        for what, value in inputs.items():
            why = not_a_file_to_read(os.path.expanduser(value))
            if why is not None:
                raise ValidationError(f"{what} {value!r} {why}")
        check_distinct(inputs, {**files, **dirs})  # the more precise word first
        for what, value in files.items():
            resumed = command == "sweep" and what == "--out"  # a results file is resumed
            output_path(
                value,
                what,
                replace=bool(vars(args).get("replace")) or resumed,
                hint=REPLACE_HINT["cli"],
            )
        for what, value in dirs.items():
            if os.path.exists(value) and not os.path.isdir(value):
                raise ValidationError(f"{what} = {value!r} exists and is not a directory")
        check_distinct(inputs, {**files, **dirs})
    # recording.paths raises ValueError (the node reports it as configuration)
    except ValueError as exc:
        raise ValidationError(str(exc)) from None


# ------------------------------------------------------------------------------ outputs


class _Outputs:
    """What this run may create: the files and folders existing before, to remove the new ones
    after a failure (a partly written file is never left looking finished)."""

    def __init__(self, files: Mapping[str, str], dirs: Mapping[str, str]):
        self.files = [Path(p) for p in files.values()]
        self.dirs = [Path(p) for p in dirs.values()]
        self.before = {p: self._signature(p) for p in self.files if os.path.lexists(p)}
        self.dir_before = {d: self._listing(d) for d in self.dirs}

    @staticmethod
    def _signature(p: Path) -> tuple | None:
        """What tells whether a file existing before was written to: (inode, size, mtime) of a
        regular file; None for a device, a fifo, ... (nothing 'incomplete' to say about them)."""
        try:
            st = os.stat(p)
        except OSError:
            return None
        return (st.st_ino, st.st_size, st.st_mtime_ns) if stat.S_ISREG(st.st_mode) else None

    @staticmethod
    def _listing(d: Path) -> set[Path] | None:
        if not d.is_dir():
            return None
        out = set()
        for root, _, names in os.walk(d):
            out.update(Path(root) / n for n in names)
            if len(out) > 100_000:
                break
        return out

    def cleanup(self) -> str:
        """Remove what this run created; a note for the error line ('' if nothing)."""
        removed, kept = [], []
        for p in self.files:
            if not os.path.lexists(p):
                continue
            if p not in self.before:
                removed.append(p)
            elif self.before[p] is not None and self._signature(p) != self.before[p]:
                kept.append(p)  # the user's file, overwritten in part: said, not removed
        for d, before in self.dir_before.items():
            after = self._listing(d) or set()
            removed += sorted(after - (before or set()))
        done = []
        for p in removed:
            try:
                p.unlink()
                done.append(p)
            except OSError:
                kept.append(p)
        notes = []
        if done:
            notes.append(
                f"removed what this run wrote: {', '.join(map(str, done[:3]))}"
                + (f" and {len(done) - 3} more" if len(done) > 3 else "")
            )
        if kept:
            notes.append(f"{', '.join(map(str, kept[:3]))} may be incomplete")
        return "; ".join(notes)


_FS_ERRNOS = {
    errno.ENOSPC,
    errno.EFBIG,
    errno.EDQUOT,
    errno.EROFS,
    errno.EACCES,
    errno.EPERM,
    errno.EIO,
    errno.ENOENT,
    errno.ENOTDIR,
    errno.EISDIR,
    errno.EEXIST,
    errno.ENAMETOOLONG,
    errno.ELOOP,
    errno.ETXTBSY,
    errno.EBUSY,
}


def known_errors() -> tuple[type[BaseException], ...]:
    """The user-input error types of the package (each prints as one line)."""
    # lazy: imported when an error is being handled; these modules add ~16 ms (solver.road),
    # ~30 ms (studies.toolkit), ~150 ms (sweep.*, pandas and pyarrow) and ~20 ms
    # (config.node_params) to a command's start-up (measured with -X importtime)
    from flexride_ros.studies.toolkit import StudyError
    from flexride_ros.sweep.execute import SweepRunError
    from flexride_ros.sweep.spec import SpecError
    from flexride_ros.sweep.store import StoreError

    errors: list[type[BaseException]] = [
        CliError,
        ValidationError,
        ParamsError,
        RoadFileError,
        RoadConfigError,
        StudyError,
        OutputRefused,
        SpecError,
        StoreError,
        SweepRunError,
        MemoryError,
        ConfigError,
    ]
    return tuple(errors)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def guarded(command: str, args: argparse.Namespace | None, call: Callable[[], int]) -> int:
    """Validate ``args`` (None: a pass-through command), run ``call`` and map the known errors
    to one line on stderr and exit code 2 (see the module docstring)."""
    prefix = f"flexride {command}: error: "
    outputs = None
    resumable = None
    previous = None if args is None or command in NODE_COMMANDS else _catch_sigterm()
    try:
        # the memory limit in force (--memory-limit-gb, else FLEXRIDE_MEMORY_LIMIT_GB) is checked
        # by every command, not only by those that estimate a size
        memory_limit_bytes()
        if args is not None:
            validate_options(command, args)
            check_paths(command, args)
            _, files, dirs = _paths(command, args)
            resumable = files.pop("--out") if command == "sweep" and "--out" in files else None
            outputs = _Outputs(files, dirs)
        return call()
    except (KeyboardInterrupt, Terminated) as exc:
        # SIGINT / SIGTERM: what this run created is removed (simulate writes a hidden partial
        # file renamed only at the end), one line says so; exit 128 + the signal number
        signum = exc.signum if isinstance(exc, Terminated) else signal.SIGINT
        note = outputs.cleanup() if outputs else ""
        if not note and outputs and (outputs.files or outputs.dirs):
            note = "nothing written to " + ", ".join(map(str, outputs.files + outputs.dirs))
        if resumable:  # a sweep's results are kept: run it again to resume
            note = "; ".join(
                x
                for x in (note, f"the cases done are kept in {resumable} (run again to resume)")
                if x
            )
        print(
            f"flexride {command}: interrupted by {signal.Signals(signum).name}"
            + (f"; {note}" if note else ""),
            file=sys.stderr,
        )
        return 128 + int(signum)
    except (*known_errors(), OSError) as exc:
        if isinstance(exc, OSError):
            if not (exc.errno in _FS_ERRNOS or exc.filename is not None):
                raise
            where = (
                exc.filename
                or ", ".join(map(str, (outputs.files + outputs.dirs) if outputs else ()))
                or "output"
            )
            msg = f"{where}: {exc.strerror or exc}"
        elif isinstance(exc, MemoryError):
            msg = (
                f"out of memory ({exc or 'allocation failed'}); lower the sizes or durations given"
            )
        else:
            msg = str(exc)
        note = outputs.cleanup() if outputs else ""
        print(prefix + _one_line(msg) + (f" ({note})" if note else ""), file=sys.stderr)
        return EXIT_USAGE
    finally:
        _restore_sigterm(previous)


#: commands running a ROS node: rclpy and the node handle SIGTERM themselves (closing the bag)
NODE_COMMANDS = ("sim", "skyhook", "run")


class Terminated(BaseException):
    """SIGTERM received (raised by the handler :func:`guarded` installs), like
    KeyboardInterrupt."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = signum


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def _catch_sigterm():
    """Turn SIGTERM into :class:`Terminated` (main thread only); the previous handler, or None."""
    try:
        return signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread: signals cannot be handled here
        return None


def _restore_sigterm(previous) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def reject_passthrough_extras(command: str, rest: list[str]) -> None:
    """A pass-through node command takes only ROS arguments: anything before ``--ros-args``
    (other than -h/--help) is refused."""
    head = []
    for a in rest:
        if a == "--ros-args":
            break
        head.append(a)
    extras = [a for a in head if a not in ("-h", "--help")]
    if extras:
        raise ValidationError(
            f"unrecognized arguments: {' '.join(extras)} (the node takes ROS arguments after "
            f"--ros-args, e.g. flexride {command} --ros-args -p duration:=10.0)"
        )


def split_global_options(argv: list[str]) -> list[str]:
    """Apply and remove the leading global options (``--memory-limit-gb GB``) of ``argv``."""
    argv = list(argv)
    while argv and argv[0].startswith("--memory-limit-gb"):
        opt = argv.pop(0)
        if "=" in opt:
            value = opt.split("=", 1)[1]
        elif argv:
            value = argv.pop(0)
        else:
            raise ValidationError("--memory-limit-gb: expected a number of GB")
        set_memory_limit_gb(value)
    return argv
