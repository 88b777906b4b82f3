"""Property-based fuzzing (Hypothesis) of every input path of the solver side (issue 6, item 4).

Properties:

* params loader (``load_params`` / ``params_from_mapping``): any YAML text, any document, any
  mapping -> a validated ``RideParams`` or ``ParamsError``; never another exception.
* road readers (CSV / NPZ / MCAP; ``read_road_file``, ``read_table``, ``read_profile_csv``):
  random bytes, random mutations of a valid file, random numeric tables -> ``RoadFileError``
  (one line, naming the file) or a table with >= 2 samples, strictly increasing finite time
  and finite values. For generated tables the outcome is checked against an oracle.
* road-input path (``make_road_source``): random kinds and settings -> ``RoadConfigError`` /
  ``RoadFileError`` naming the setting or file, or a source whose samples are finite.

Every property has a "mutant" twin: the same property run against a deliberately broken
reader must fail, so none of these tests can pass vacuously.

Sized for CI: derandomized (reproducible), no example database, ~4000 cases in total.
"""

from __future__ import annotations

import io
import math
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, Phase, event, example, given, settings
from hypothesis import strategies as st
from hypothesis.errors import HypothesisException
from mcaputil import mcap_bytes

from flexride_ros.config import load_params
from flexride_ros.solver import params as params_mod
from flexride_ros.solver import road as road_mod
from flexride_ros.solver import roadio
from flexride_ros.solver.params import (
    SOLVER_KEY_NAMES,
    ParamsError,
    RideParams,
    params_from_mapping,
)
from flexride_ros.solver.road import ROAD_KINDS, RoadConfigError, make_road_source
from flexride_ros.solver.roadio import RoadFileError, read_profile_csv, read_road_file, read_table
from flexride_ros.solver.schema import Param

# Deeper runs off CI: FLEXRIDE_FUZZ_SCALE=20 multiplies every example budget;
# FLEXRIDE_FUZZ_RANDOM=1 draws fresh random examples instead of the fixed derandomized ones.
SCALE = float(os.environ.get("FLEXRIDE_FUZZ_SCALE", "1"))
COMMON = dict(
    deadline=None,
    derandomize=os.environ.get("FLEXRIDE_FUZZ_RANDOM", "") in ("", "0"),  # reproducible in CI
    database=None,  # no .hypothesis/ state between runs
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.filter_too_much,
        HealthCheck.function_scoped_fixture,
    ],
)


def fuzz(n: int):
    return settings(max_examples=max(1, int(n * SCALE)), **COMMON)


# A mutant must be caught quickly: no shrinking, few examples.
MUTANT = settings(max_examples=300, phases=[Phase.explicit, Phase.generate], **COMMON)

WORK = Path(tempfile.mkdtemp(prefix="flexride_fuzz_"))


def scratch(name: str, data: bytes) -> Path:
    p = WORK / name
    p.write_bytes(data)
    return p


def expect_mutant_caught(test, monkeypatch, target, name, broken):
    """Run the Hypothesis ``test`` with ``target.name`` replaced by ``broken``: it must fail."""
    monkeypatch.setattr(target, name, broken)
    with pytest.raises(Exception) as info:  # noqa: B017 - an AssertionError or the escaping exception
        test()
    # a misuse of Hypothesis itself would also "fail": it must be the property that failed
    assert not isinstance(info.value, HypothesisException), info.value


# =================================================================== params loader

KEYS = list(SOLVER_KEY_NAMES)
NEAR_KEYS = [
    "vehicle.mas",
    "vehicle",
    "suspension.front",
    "model.types",
    "output",
    "use_sim_time",
    "vehicle.mass.x",
    "ros__parameters",
    "/**",
    "flexride_sim",
    "",
    "1",
    "model.basis",
]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.integers(min_value=10**300, max_value=10**400),  # beyond the float range
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=1e-3, max_value=1e12),  # plausible values (reach the success path)
    st.sampled_from(
        [
            "flexible",
            "rigid",
            "analytical",
            "fem",
            "augmented",
            "4e-06",
            "nan",
            "inf",
            "1e400",
            "",
            "  7 ",
            "rigd",
        ]
    ),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(
            st.sampled_from(KEYS + NEAR_KEYS) | st.text(max_size=5), inner, max_size=4
        ),
    ),
    max_leaves=12,
)


def plausible(key: str):
    """Mostly valid values of a solver key, so that the success path is exercised too."""
    if key == "model.type":
        return st.sampled_from(["flexible", "rigid"])
    if key == "model.basis":
        return st.sampled_from(["analytical", "fem", "augmented"])
    if key == "model.flexible_modes":
        return st.integers(1, 4)
    if key == "model.structural_damping":
        return st.floats(0, 0.5)
    if key.startswith("output."):
        return st.lists(st.floats(0, 4.0), max_size=4)
    if key in ("vehicle.cg_position", "vehicle.pitch_inertia"):
        return st.floats(0, 4.0)
    return st.floats(1e-3, 1e6) | st.integers(1, 10**5)


key_values = st.sampled_from(KEYS).flatmap(lambda k: st.tuples(st.just(k), plausible(k) | values))
flat_docs = st.one_of(
    st.dictionaries(st.sampled_from(KEYS + NEAR_KEYS), values, max_size=8),
    st.lists(
        st.sampled_from(KEYS).flatmap(lambda k: st.tuples(st.just(k), plausible(k))), max_size=8
    ).map(dict),
    st.lists(key_values, max_size=8).map(dict),
)


def nest(flat: dict) -> dict:
    """Dotted keys -> nested mapping (last write wins on conflicts)."""
    out: dict = {}
    for key, v in flat.items():
        node = out
        *head, last = str(key).split(".")
        for part in head:
            nxt = node.get(part)
            if not isinstance(nxt, dict):
                nxt = node[part] = {}
            node = nxt
        node[last] = v
    return out


@st.composite
def yaml_documents(draw) -> str:
    flat = draw(flat_docs)
    doc = nest(flat) if draw(st.booleans()) else flat
    wrap = draw(st.sampled_from(["plain", "/**", "flexride_sim", "other", "two", "bad_section"]))
    if wrap == "two":
        doc = {"a": {"ros__parameters": doc}, "b": {"ros__parameters": {}}}
    elif wrap == "bad_section":
        doc = {"/**": {"ros__parameters": draw(scalars)}, "vehicle.mass": 1.0}
    elif wrap != "plain":
        doc = {wrap: {"ros__parameters": doc}}
    return yaml.safe_dump(doc, default_flow_style=draw(st.booleans()), allow_unicode=True)


YAML_TOKENS = [
    "vehicle:",
    "  mass: ",
    "mass",
    ": ",
    "- ",
    "[",
    "]",
    "{",
    "}",
    ",",
    "&a ",
    "*a",
    "!!python/object ",
    "!!float ",
    "? ",
    "'",
    '"',
    "\n",
    "  ",
    "\t",
    "#",
    "1e3",
    ".nan",
    "~",
    "|",
    ">",
    "%YAML 1.1\n",
    "---\n",
    "...\n",
    "<<: *a",
    "ros__parameters:",
    "/**:",
    "\x00",
    "\ufeff",
    "é",
    "vehicle.mass: 1\n",
]
yaml_texts = st.one_of(
    st.lists(st.sampled_from(YAML_TOKENS), max_size=25).map("".join),
    st.text(max_size=80),
    yaml_documents(),
)


def check_params_loader(path: Path, loader=None) -> None:
    try:
        result = (loader or load_params)(path)
    except ParamsError as exc:
        msg = str(exc)
        assert "\n" not in msg, msg
        assert str(path) in msg, msg  # names the file
        event("rejected")
        return
    event("accepted")
    assert isinstance(result, RideParams)
    for key, value in params_mod.params_to_flat(result).items():
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, float):
                assert math.isfinite(v), (key, v)
    assert result.vehicle.mass > 0 and result.vehicle.length > 0


@fuzz(600)
@given(text=yaml_texts)
def test_params_random_yaml_text(text):
    check_params_loader(scratch("p.yaml", text.encode("utf-8", "surrogatepass")))


@fuzz(150)
@given(data=st.binary(max_size=200))
def test_params_random_bytes(data):
    check_params_loader(scratch("b.yaml", data))


@fuzz(500)
@given(
    mapping=st.one_of(
        flat_docs,
        flat_docs.map(nest),
        values,
        st.dictionaries(st.integers() | st.none() | st.booleans(), values, max_size=3),
    )
)
def test_params_from_mapping_random(mapping):
    try:
        result = params_from_mapping(mapping, source="fuzz.yaml")
    except ParamsError as exc:
        assert str(exc).startswith("fuzz.yaml"), str(exc)
        event("rejected")
        return
    event("accepted")
    assert isinstance(result, RideParams)


def test_params_pathological_yaml_is_a_clean_error():
    # billion laughs through aliases (exponential if expanded), deep nesting, huge integers,
    # binary.
    laughs = ["l0: &l0 {x: 1, y: 1}"] + [
        f"l{i}: &l{i} {{a: *l{i - 1}, b: *l{i - 1}}}" for i in range(1, 40)
    ]
    cases = {
        "laughs.yaml": ("\n".join(laughs), "more than"),
        "deep.yaml": ("[" * 5000 + "]" * 5000, "nested too deeply"),
        "deepmap.yaml": ("{a: " * 200 + "1" + "}" * 200, "nested deeper"),
        "hugeint.yaml": ("vehicle.mass: " + "9" * 400, "vehicle.mass: must be finite"),
    }
    for name, (text, fragment) in cases.items():
        with pytest.raises(ParamsError, match=fragment):
            load_params(scratch(name, text.encode()))
    with pytest.raises(ParamsError, match="not UTF-8"):
        load_params(scratch("latin1.yaml", "vehicle.mass: 1 # caf\xe9\n".encode("latin-1")))


def test_params_mutant_is_caught(monkeypatch):
    """A loader whose number coercion trusts its input (float(v) of anything) must be caught."""
    original = Param.coerce

    def naive_coerce(spec, value, where=""):
        if spec.kind == "float":
            return float(value)  # TypeError on lists / None, OverflowError on huge ints ...
        return original(spec, value, where)

    run = MUTANT(
        given(text=yaml_texts)(
            lambda text: check_params_loader(
                scratch("m.yaml", text.encode("utf-8", "surrogatepass"))
            )
        )
    )
    expect_mutant_caught(run, monkeypatch, Param, "coerce", naive_coerce)


# =================================================================== road readers: common check


def check_table(table) -> None:
    """Success invariants of a road table."""
    t, f, r = table.time, table.front, table.rear
    assert t.ndim == f.ndim == r.ndim == 1
    assert t.size >= 2 and t.shape == f.shape == r.shape
    assert np.all(np.isfinite(t)) and np.all(np.isfinite(f)) and np.all(np.isfinite(r))
    assert np.all(np.diff(t) > 0)
    assert np.isfinite(t[-1] - t[0])


def read_checked(path: Path, reader=None, **kw):
    """Call the reader: return the table, or None after checking the RoadFileError message."""
    try:
        table = (reader or read_road_file)(path, **kw)
    except RoadFileError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(path) in msg, msg
        event("rejected")
        return None
    event("accepted")
    check_table(table)
    return table


# =================================================================== CSV


def csv_bytes(cols: dict[str, np.ndarray], fmt: str = "%.17g") -> bytes:
    names = list(cols)
    lines = [",".join(names)]
    for row in zip(*cols.values()):
        lines.append(",".join(fmt % float(v) for v in row))
    return ("\n".join(lines) + "\n").encode()


_t = np.linspace(0.0, 1.0, 12)
VALID_CSV = csv_bytes({"time": _t, "front": 0.01 * np.sin(7 * _t), "rear": 0.01 * np.cos(7 * _t)})


@st.composite
def mutations(draw, base: bytes, max_ops: int = 4) -> bytes:
    """Random byte-level edits of ``base``: flip, overwrite, delete, insert, duplicate,
    truncate."""
    data = bytearray(base)
    for _ in range(draw(st.integers(1, max_ops))):
        if not data:
            break
        op = draw(st.sampled_from(["flip", "set", "delete", "insert", "dup", "truncate"]))
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            data[i] = draw(st.sampled_from(b",\n#.-e0123456789 naif\x00\xff\r\x0c"))
        elif op == "delete":
            del data[i : i + draw(st.integers(1, 16))]
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "dup":
            j = min(len(data), i + draw(st.integers(1, 64)))
            data[i:i] = data[i:j]
        else:
            del data[i:]
    return bytes(data)


@fuzz(300)
@given(data=st.one_of(st.binary(max_size=300), mutations(VALID_CSV)))
def test_csv_random_bytes_and_mutations(data):
    p = scratch("road.csv", data)
    read_checked(p)
    read_checked(p, reader=read_profile_csv_table)
    try:
        cols = read_table(p)
    except RoadFileError as exc:
        assert str(p) in str(exc) and "\n" not in str(exc)
    else:
        sizes = {a.size for a in cols.values()}
        assert len(sizes) <= 1 and all(a.ndim == 1 for a in cols.values())


def read_profile_csv_table(path):
    """read_profile_csv seen as a table (x -> time, z -> front and rear) for the shared checks."""
    x, z = read_profile_csv(path)
    return roadio.RoadTable(x, z, z)


cell_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.integers(-5, 5).map(float),
)


@st.composite
def numeric_tables(draw):
    """A road table with random values (often valid), random column order, extra columns,
    format."""
    n = draw(st.integers(0, 12))
    if draw(st.booleans()):  # mostly increasing time: reach the success path often
        steps = draw(st.lists(st.floats(min_value=1e-6, max_value=10.0), min_size=n, max_size=n))
        time = np.cumsum(steps) + draw(st.floats(-100, 100))
    else:
        time = np.array(draw(st.lists(cell_floats, min_size=n, max_size=n)), dtype=float)
    if n and draw(st.booleans()):  # a repeated or decreasing stamp
        i = draw(st.integers(0, n - 1))
        time[i] = time[max(i - 1, 0)] - draw(st.sampled_from([0.0, 1e-3]))
    front = np.array(draw(st.lists(cell_floats, min_size=n, max_size=n)), dtype=float)
    rear = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n)), dtype=float)
    cols = {"time": time, "front": front, "rear": rear}
    if draw(st.booleans()):
        cols["speed"] = np.full(n, 10.0)
    names = draw(st.permutations(list(cols)))
    drop = draw(st.sampled_from([None, None, None, "time", "front", "rear"]))
    return {k: cols[k] for k in names if k != drop}


def oracle_valid(cols: dict) -> bool:
    if not all(k in cols for k in ("time", "front", "rear")):
        return False
    t = cols["time"]
    return (
        t.size >= 2
        and all(np.all(np.isfinite(cols[k])) for k in ("time", "front", "rear"))
        and bool(np.all(np.diff(t) > 0))
        and bool(np.isfinite(t[-1] - t[0]))
    )


def check_numeric_csv(cols, fmt, reader=None):
    p = scratch("table.csv", csv_bytes(cols, fmt))
    table = read_checked(p, reader)
    # the oracle on the values as written (the format may round)
    written = {k: np.array([float(fmt % float(v)) for v in a]) for k, a in cols.items()}
    assert (table is not None) == oracle_valid(written), (cols, table)
    if table is not None:
        np.testing.assert_array_equal(table.time, written["time"])
        np.testing.assert_array_equal(table.front, written["front"])
        np.testing.assert_array_equal(table.rear, written["rear"])


@fuzz(400)
@given(cols=numeric_tables(), fmt=st.sampled_from(["%.17g", "%r", " %.6e ", "%.3g"]))
def test_csv_random_numeric_tables_match_oracle(cols, fmt):
    check_numeric_csv(cols, fmt)


def test_csv_mutant_without_monotonic_check_is_caught(monkeypatch):
    """A CSV reader that skips the series checks (NaN, order) must fail the oracle property."""
    run = MUTANT(given(cols=numeric_tables())(lambda cols: check_numeric_csv(cols, "%.17g")))
    expect_mutant_caught(run, monkeypatch, roadio, "_check_series", lambda *a, **k: None)


def test_csv_mutant_leaking_decode_errors_is_caught(monkeypatch):
    """A CSV parser that lets UnicodeDecodeError escape must fail the random-bytes property."""

    def leaky_parse(path):
        path.read_bytes().decode("utf-8")  # raises on binary garbage
        return original(path)

    original = roadio._parse_csv
    run = MUTANT(
        given(data=st.binary(min_size=1, max_size=300))(
            lambda data: read_checked(scratch("leak.csv", data))
        )
    )
    expect_mutant_caught(run, monkeypatch, roadio, "_parse_csv", leaky_parse)


# =================================================================== NPZ


def npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # savez pickles object arrays: the reader must refuse them
    return buf.getvalue()


VALID_NPZ = npz_bytes({"time": _t, "front": np.sin(_t), "rear": np.cos(_t)})

npz_arrays = st.one_of(
    st.lists(cell_floats, max_size=6).map(lambda v: np.array(v, dtype=float)),
    st.lists(st.floats(0, 10), min_size=2, max_size=6).map(
        lambda v: np.cumsum(np.array(v) + 1e-3)
    ),
    st.lists(st.integers(-3, 3), max_size=5).map(lambda v: np.array(v, dtype=np.int64)),
    st.lists(st.integers(-3, 3), max_size=4).map(
        lambda v: np.array(v, dtype=np.int64).reshape(-1, 1)
    ),
    st.floats().map(np.float64).map(np.asarray),  # 0-d
    st.lists(st.text(max_size=3), max_size=4).map(lambda v: np.array(v, dtype=str)),
    st.lists(st.booleans(), max_size=4).map(np.array),
    st.lists(st.complex_numbers(max_magnitude=10), max_size=4).map(
        lambda v: np.array(v, dtype=complex)
    ),
    st.just(np.array([{"a": 1}, None], dtype=object)),
    st.just(np.zeros(3, dtype=[("a", "f8"), ("b", "i4")])),
)


@fuzz(300)
@given(
    arrays=st.dictionaries(
        st.sampled_from(["time", "front", "rear", "other", "Time"]), npz_arrays, max_size=4
    ),
    mutated=st.none() | mutations(VALID_NPZ),
    junk=st.none() | st.binary(max_size=120),
)
def test_npz_random_arrays_bytes_and_mutations(arrays, mutated, junk):
    for data in (npz_bytes(arrays), mutated, junk):
        if data is None:
            continue
        p = scratch("road.npz", data)
        read_checked(p)
        try:
            cols = read_table(p)
        except RoadFileError as exc:
            assert str(p) in str(exc)
        else:
            assert all(a.ndim == 1 and a.dtype == float for a in cols.values())


def test_npz_mutant_without_shape_check_is_caught(monkeypatch):
    """An NPZ reader that returns the arrays unchecked must fail the property."""

    def unchecked(path, arrays, wanted):
        return [np.asarray(arrays[w]) for w in wanted]

    run = MUTANT(
        given(
            arrays=st.fixed_dictionaries(
                {"time": npz_arrays, "front": npz_arrays, "rear": npz_arrays}
            )
        )(lambda arrays: read_checked(scratch("mut.npz", npz_bytes(arrays))))
    )
    expect_mutant_caught(run, monkeypatch, roadio, "_npz_columns", unchecked)


# =================================================================== MCAP


T0 = 1_700_000_000_000_000_000
_stamps = [T0 + k * 10_000_000 for k in range(20)]
_road = {
    "/road/front": [(s, 0.01 * k) for k, s in enumerate(_stamps)],
    "/road/rear": [(s, -0.01 * k) for k, s in enumerate(_stamps)],
    "/imu": [(s, 1.0) for s in _stamps[:3]],
}
VALID_MCAPS = [
    mcap_bytes(_road),  # one zstd chunk
    mcap_bytes(
        _road, compression="none", chunk_size=200
    ),  # many uncompressed chunks: mutations reach CDR
    mcap_bytes(_road, compression="lz4", chunk_size=500),
]


@st.composite
def mcap_inputs(draw) -> bytes:
    kind = draw(st.sampled_from(["mutate", "mutate", "mutate", "truncate", "magic", "bytes"]))
    base = draw(st.sampled_from(VALID_MCAPS))
    if kind == "mutate":
        return draw(mutations(base, max_ops=3))
    if kind == "truncate":
        return base[: draw(st.integers(0, len(base) - 1))]
    if kind == "magic":  # the MCAP magic, then garbage
        return base[:8] + draw(st.binary(max_size=200))
    return draw(st.binary(max_size=200))


@fuzz(800)
@given(data=mcap_inputs())
def test_mcap_random_bytes_truncations_and_mutations(data):
    read_checked(scratch("road.mcap", data))


@st.composite
def mcap_streams(draw):
    """Random topics, stamps (repeats, disorder), values (NaN) and schemas."""
    streams, schemas = {}, {}
    topics = ["/road/front", "road/rear"] if draw(st.booleans()) else []
    topics += draw(
        st.lists(
            st.sampled_from(["/road/front", "road/rear", "/road/rear", "/imu", "road/front "]),
            min_size=0,
            max_size=3,
            unique=True,
        )
    )
    for topic in dict.fromkeys(topics):
        n = draw(st.integers(0, 6))
        offs = draw(st.lists(st.integers(0, 10**9), min_size=n, max_size=n))
        if draw(st.integers(0, 3)):
            offs = sorted(set(offs))
        streams[topic] = [
            (T0 + o, v) for o, v in zip(offs, draw(st.lists(cell_floats, min_size=n, max_size=n)))
        ]
        if draw(st.integers(0, 5)) == 0:
            schemas[topic] = ("std_msgs/msg/Float32", "float32 data")
            streams[topic] = [(t, 1.0) for t, _ in streams[topic]]  # any representable value
    return streams, schemas


def check_mcap_streams(drawn, reader=None):
    streams, schemas = drawn
    p = scratch("gen.mcap", mcap_bytes(streams, schemas=schemas))
    table = read_checked(p, reader)
    if table is not None:  # a road topic with messages of another schema must have been refused
        assert not any(
            k.strip("/ ") in ("road/front", "road/rear") and streams[k] for k in schemas
        ), drawn


@fuzz(250)
@given(drawn=mcap_streams())
def test_mcap_random_topics_stamps_values(drawn):
    check_mcap_streams(drawn)


def test_mcap_mutant_without_checks_is_caught(monkeypatch):
    """An MCAP reader that does not reject NaN / repeated stamps must fail the property."""

    def sloppy(path, front_topic, rear_topic):
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        # Every failure is wrapped as a RoadFileError: only the NaN / time-order checks are
        # missing.
        try:
            out = {"front": ([], []), "rear": ([], [])}
            with open(path, "rb") as fh:
                for _s, ch, m, msg in make_reader(
                    fh, decoder_factories=[DecoderFactory()]
                ).iter_decoded_messages():
                    which = {"road/front": "front", "road/rear": "rear"}.get(
                        ch.topic.strip().lstrip("/")
                    )
                    if which:
                        out[which][0].append(m.log_time / 1e9)
                        out[which][1].append(float(msg.data))
            t = np.array(out["front"][0])
            return roadio.RoadTable(
                t, np.array(out["front"][1]), np.interp(t, *map(np.array, out["rear"]))
            )
        except Exception as exc:
            raise RoadFileError(f"{path}: {exc}") from None

    run = MUTANT(given(drawn=mcap_streams())(lambda drawn: check_mcap_streams(drawn)))
    expect_mutant_caught(run, monkeypatch, roadio, "_read_mcap", sloppy)


# =================================================================== road-input path

FILES = WORK / "files"
FILES.mkdir(exist_ok=True)
(FILES / "good.csv").write_bytes(VALID_CSV)
(FILES / "profile.csv").write_text("x,z\n0,0\n1,0.01\n2,0\n")
(FILES / "bad.csv").write_text("time,front\n0,1\n")
(FILES / "good.npz").write_bytes(VALID_NPZ)
(FILES / "pickle.npz").write_bytes(npz_bytes({"time": np.array([object()], dtype=object)}))
(FILES / "good.mcap").write_bytes(VALID_MCAPS[0])
(FILES / "cut.mcap").write_bytes(VALID_MCAPS[0][:100])
(FILES / "dir.csv").mkdir(exist_ok=True)
if hasattr(os, "mkfifo") and not (FILES / "fifo.csv").exists():
    os.mkfifo(FILES / "fifo.csv")
PATHS = [str(p) for p in sorted(FILES.iterdir())] + [
    str(FILES / "missing.mcap"),
    "",
    "a\x00b.csv",
    "no_suffix",
]

SETTING_NAMES = sorted(
    {n for names in ROAD_KINDS.values() for n in names} | {"speed", "wheelbase", "x0", "duration"}
)

extreme_numbers = st.sampled_from(
    [
        5e-324,
        1e-300,
        1e-13,
        1e-12,
        1e12,
        1e13,
        1e300,
        1.7976931348623157e308,
        -1e300,
        -1e12,
        0.0,
        -0.0,
    ]
)
setting_values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 10**4),
    st.integers(min_value=10**300, max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e4, max_value=1e4),
    st.floats(min_value=1e-3, max_value=1e3),
    st.sampled_from(
        [5e-324, 1e-300, 1e-13, 1e-12, 1e12, 1e13, 1e300, 1.7976931348623157e308, -1e300, -1e12]
    ),
    st.sampled_from(
        [
            "A",
            "h",
            "Z",
            "rounded",
            "half_sine",
            "linear",
            "log",
            "space",
            "time",
            "road/front",
            "",
            "1.5",
            "nan",
        ]
    ),
    st.sampled_from(PATHS),
    st.lists(
        st.floats(allow_nan=True)
        | st.floats(0, 10)
        | st.sampled_from([5e-324, 1.7e308, -1.7e308]),
        max_size=5,
    ),
    st.lists(st.floats(0, 10), min_size=2, max_size=5).map(
        lambda v: list(np.cumsum(np.array(v) + 0.1))
    ),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=1),
)


GOOD_TEXT = {
    "road_class": list("ABCDEFGHabc"),
    "shape": ["rounded", "half_sine"],
    "method": ["linear", "log"],
    "domain": ["space", "time"],
    "front_topic": ["road/front", "/road/front"],
    "rear_topic": ["/road/rear"],
}
GOOD_PATHS = {"csv": ["good.csv", "profile.csv"], "npz": ["good.npz"], "mcap": ["good.mcap"]}


def good_value(kind: str, name: str):
    if name in GOOD_TEXT:
        return st.sampled_from(GOOD_TEXT[name])
    if name == "path":
        return st.sampled_from([str(FILES / f) for f in GOOD_PATHS.get(kind, ["good.csv"])])
    if name == "seed":
        return st.integers(0, 2**40)
    if name in ("time", "front", "rear"):
        return st.lists(st.floats(0.01, 1.0), min_size=2, max_size=6).map(
            lambda v: list(np.cumsum(v))
        )
    return st.floats(1e-2, 1e2)


@st.composite
def road_settings(draw):
    kind = draw(st.sampled_from(list(ROAD_KINDS)) | st.sampled_from(["", "ISO8608", "bumps"]))
    names = list(ROAD_KINDS.get(kind, ())) + ["speed", "wheelbase", "x0", "duration"]
    chosen = draw(st.lists(st.sampled_from(names), unique=True, max_size=len(names)))
    if draw(st.integers(0, 4)) == 0:
        chosen.append(draw(st.sampled_from(SETTING_NAMES)))
    settings_ = {}
    # 0: all hostile, 1: one hostile value, 2: one extreme (finite) number, 3-4: all plausible
    hostile = draw(st.integers(0, 4))
    victim = draw(st.sampled_from(chosen)) if chosen else None
    for name in chosen:
        if hostile == 0 or (hostile == 1 and name == victim):
            settings_[name] = draw(setting_values)
        elif hostile == 2 and name == victim:
            settings_[name] = draw(extreme_numbers)
        else:
            settings_[name] = draw(good_value(kind, name))
    if kind == "sine" and hostile >= 2:  # exactly one of wavelength / frequency
        settings_.pop(draw(st.sampled_from(["wavelength", "frequency"])), None)
    if draw(st.booleans()):  # a plausible vehicle more often than not
        settings_.setdefault("speed", draw(st.floats(0.5, 40)))
        settings_.setdefault("wheelbase", draw(st.floats(0, 5)))
    if kind == "iso8608" and draw(st.booleans()):  # keep the synthesized road small (CI time)
        settings_["length"], settings_["dx"] = draw(
            st.sampled_from([(200.0, 0.5), (100.0, 0.1), (1e6, 1e-4)])
        )
    return kind, settings_, draw(st.booleans())


def check_road_source(kind, settings_, strict, factory=None):
    try:
        src = (factory or make_road_source)(kind, strict=strict, **settings_)
    except RoadFileError as exc:
        msg = str(exc)
        assert "\n" not in msg
        assert any(
            str(v) in msg or repr(str(v)) in msg for v in settings_.values() if isinstance(v, str)
        ), msg
        event("rejected (file)")
        return
    except RoadConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg
        assert re.search(r"road\.\w+|road table|road profile|road kind", msg), msg
        event("rejected")
        return
    event("accepted")
    d = src.duration_s
    assert d is None or (math.isfinite(d) and d >= 0), d
    horizon = min(d if d is not None else 60.0, 1e4)
    t = np.concatenate([np.linspace(-1.0, horizon, 257), [0.0, horizon + 5.0]])
    front, rear = src.sample(t)
    assert np.shape(front) == t.shape and np.shape(rear) == t.shape
    assert np.all(np.isfinite(front)) and np.all(np.isfinite(rear)), (kind, settings_)


# Found by this fuzzer (before the fixes in road.py): finite but absurd settings whose signal
# overflows to NaN/inf, values beyond the float range, and inputs that crashed with TypeError.
ABSURD = [
    ("sine", {"frequency": 1.7976931348623157e308}),  # sin(inf)
    ("sine", {"wavelength": 5e-324, "speed": 10.0, "wheelbase": 1.0}),  # s / wavelength = inf
    (
        "chirp",
        {"domain": "time", "method": "log", "f_start": 1e-300, "f_end": 1e300},
    ),  # log(f1/f0) = inf
    ("iso8608", {"speed": 1.0, "wheelbase": 1.0, "length": 1e300, "dx": 1e-300}),  # round(inf)
    ("bump", {"speed": 5e-324, "wheelbase": 1.0}),  # delay wheelbase / speed = inf
    ("bump", {"speed": 10**400, "wheelbase": 1.0}),  # OverflowError in float()
    (
        "table",
        {"time": [0.0, 5e-324], "front": [-1.7e308, 1.7e308], "rear": [0.0, 0.0]},
    ),  # slope = inf
    ("table", {"time": {}, "front": [1, 2], "rear": [1, 2]}),  # TypeError
    ("csv", {"path": "a\x00b.csv"}),  # ValueError: embedded null byte
]


@fuzz(1000)
@given(drawn=road_settings())
@example(drawn=("sine", {"frequency": 1.7976931348623157e308}, True))
@example(
    drawn=(
        "table",
        {"time": [0.0, 5e-324], "front": [-1.7e308, 1.7e308], "rear": [0.0, 0.0]},
        True,
    )
)
def test_make_road_source_random_settings(drawn):
    check_road_source(*drawn)


@pytest.mark.parametrize("kind, settings_", ABSURD, ids=[f"{k}-{'-'.join(s)}" for k, s in ABSURD])
def test_absurd_road_settings_are_refused_cleanly(kind, settings_):
    with pytest.raises((RoadConfigError, RoadFileError)) as info:
        make_road_source(kind, **settings_)
    assert re.search(r"road\.\w+|road table|a\\x00b\.csv", str(info.value)), str(info.value)


def test_road_source_mutant_is_caught(monkeypatch):
    """A settings reader that converts with float() unchecked (NaN, inf, strings pass) must be
    caught."""

    def naive_number(self, name, default=None, *, positive=False, nonneg=False):
        return float(self.values.get(name, 1.0 if default is None else default))

    run = MUTANT(given(drawn=road_settings())(lambda drawn: check_road_source(*drawn)))
    expect_mutant_caught(run, monkeypatch, road_mod._Settings, "number", naive_number)
