"""Security of the input paths (issue 6, item 5): no code execution from input, safe file paths.

* An AST scan of the package source (comments and strings do not count) forbids eval/exec,
  pickle/marshal/shelve loading, yaml.load without a safe loader, yaml.unsafe_load /
  full_load, subprocess with shell=True, os.system / os.popen, and np.load without an
  explicit ``allow_pickle=False``. The scanner is itself tested on a snippet.
* A pickled object array in an .npz road file is refused with RoadFileError and is never
  unpickled (a live payload proves it would have run).
* Road and parameter file paths that are a directory, a fifo, a dangling or looping symlink,
  a nonexistent path or contain a NUL byte give a clean one-line error and never block.
* The rerun server binds only to loopback.
"""

from __future__ import annotations

import ast
import os
import pickle
import threading
from pathlib import Path

import numpy as np
import pytest

from flexride_ros.config import load_params
from flexride_ros.solver.params import ParamsError
from flexride_ros.solver.road import RoadConfigError, make_road_source
from flexride_ros.solver.roadio import RoadFileError, read_profile_csv, read_road_file, read_table

PACKAGE = Path(__file__).resolve().parents[2] / "flexride_ros"

#: RclLoader, SpecLoader: the params-file and sweep-spec loaders (flexride_ros.config.rcl_yaml),
#: SafeLoader subclasses (test_rcl_loader_is_a_safe_loader)
SAFE_YAML_LOADERS = {
    "SafeLoader",
    "CSafeLoader",
    "BaseLoader",
    "CBaseLoader",
    "RclLoader",
    "SpecLoader",
}


def test_rcl_loader_is_a_safe_loader():
    """The loader the AST scan trusts by name constructs no Python objects."""
    import yaml

    from flexride_ros.config.rcl_yaml import RclLoader, SpecLoader

    assert issubclass(RclLoader, yaml.SafeLoader) and issubclass(SpecLoader, RclLoader)
    for text in (
        "a: !!python/object/apply:os.system ['true']",
        "a: !!python/name:os.system",
        "!!python/object:collections.OrderedDict {}",
    ):
        with pytest.raises(yaml.constructor.ConstructorError):
            yaml.load(text, Loader=RclLoader)
        with pytest.raises(yaml.constructor.ConstructorError):
            yaml.load(text, Loader=SpecLoader)


# =================================================================== AST scan


def _dotted(node: ast.AST) -> str:
    """'np.load' for Attribute(Name('np'), 'load'); '' for anything else."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return ""


def _kw(call: ast.Call, name: str):
    for k in call.keywords:
        if k.arg == name:
            return k.value
    return None


def _is_const(node, value) -> bool:
    return isinstance(node, ast.Constant) and node.value is value


def scan_source(source: str, filename: str = "<snippet>") -> list[str]:
    """Return 'file:line: problem' for every unsafe call in ``source``."""
    tree = ast.parse(source, filename)
    # names bound by 'from X import Y [as Z]' -> 'X.Y'
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            for a in node.names:
                aliases[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.asname:
                    aliases[a.asname] = a.name
    problems = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = _dotted(node.func)
        head, _, rest = name.partition(".")
        full = aliases.get(head, head) + (f".{rest}" if rest else "")
        full = {"np.load": "numpy.load"}.get(full, full)
        where = f"{filename}:{node.lineno}"
        if full in ("eval", "exec", "builtins.eval", "builtins.exec"):
            problems.append(f"{where}: {full}()")
        elif full in (
            "pickle.load",
            "pickle.loads",
            "pickle.Unpickler",
            "cPickle.load",
            "cPickle.loads",
            "marshal.load",
            "marshal.loads",
            "shelve.open",
            "dill.load",
            "dill.loads",
            "joblib.load",
            "yaml.unsafe_load",
            "yaml.full_load",
            "yaml.load_all",
            "yaml.unsafe_load_all",
            "os.system",
            "os.popen",
            "torch.load",
        ):
            problems.append(f"{where}: {full}()")
        elif full == "yaml.load":
            loader = _kw(node, "Loader") or (node.args[1] if len(node.args) > 1 else None)
            loader_name = _dotted(loader).rpartition(".")[2] if loader is not None else ""
            if loader_name not in SAFE_YAML_LOADERS:
                problems.append(f"{where}: yaml.load() without a safe Loader")
        elif full == "numpy.load":
            if not _is_const(_kw(node, "allow_pickle"), False):
                problems.append(f"{where}: numpy.load() without allow_pickle=False")
        elif full.startswith(("subprocess.", "asyncio.create_subprocess")) or full in (
            "Popen",
            "run",
            "call",
        ):
            shell = _kw(node, "shell")
            if shell is not None and not _is_const(shell, False):
                problems.append(f"{where}: {full}(shell=...)")
    return problems


SNIPPET_BAD = """
import pickle, yaml, subprocess, os
import numpy as np
from pickle import loads as L
eval("1")
exec("x = 1")
pickle.load(f)
L(b"")
yaml.load(text)
yaml.load(text, Loader=yaml.Loader)
yaml.unsafe_load(text)
np.load("x.npz")
np.load("x.npz", allow_pickle=True)
subprocess.run("ls", shell=True)
os.system("ls")
"""
SNIPPET_OK = '''
import yaml, subprocess
import numpy as np
# eval("1") exec() pickle.load yaml.load(x) shell=True  -- comments do not count
"""eval(x); yaml.load(t); np.load(p)"""    # nor strings
s = "subprocess.run('ls', shell=True)"
yaml.load(text, Loader=yaml.SafeLoader)
yaml.safe_load(text)
np.load("x.npz", allow_pickle=False)
subprocess.run(["ls"], shell=False)
subprocess.run(["ls"])
model.eval()
'''


def test_scanner_finds_every_unsafe_call_and_ignores_comments_and_strings():
    bad = scan_source(SNIPPET_BAD)
    assert len(bad) == 11, bad
    assert scan_source(SNIPPET_OK) == []


def test_package_source_has_no_unsafe_calls():
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 10
    problems = []
    for f in files:
        problems += scan_source(f.read_text(encoding="utf-8"), str(f.relative_to(PACKAGE.parent)))
    assert problems == [], "\n".join(problems)


# =================================================================== pickled npz


class _Payload:
    """Unpickling this creates ``marker``: proof that the pickle was executed."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _pickled_npz(path: Path, marker: Path) -> Path:
    evil = np.empty(2, dtype=object)
    evil[0], evil[1] = _Payload(marker), 1.0
    np.savez(path, time=evil, front=np.zeros(2), rear=np.zeros(2))  # savez pickles object arrays
    return path


def test_pickled_object_array_in_npz_is_refused_not_executed(tmp_path):
    marker = tmp_path / "pwned"
    path = _pickled_npz(tmp_path / "evil.npz", marker)
    for call in (
        lambda: read_road_file(path),
        lambda: read_table(path),
        lambda: make_road_source("npz", path=str(path)),
    ):
        with pytest.raises(
            RoadFileError, match=r"evil\.npz: not a readable \.npz archive.*pickle"
        ):
            call()
        assert not marker.exists(), "the pickle payload ran"
    # The payload is live: loading with pickles allowed would have executed it.
    with np.load(path, allow_pickle=True) as archive:
        archive["time"]
    assert marker.exists()


def test_pickle_file_renamed_to_npz_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.npz"
    path.write_bytes(pickle.dumps({"time": _Payload(marker)}))
    with pytest.raises(RoadFileError, match=r"not a readable \.npz"):
        read_road_file(path)
    assert not marker.exists()


# =================================================================== file paths


def _call_with_timeout(fn, fifo: Path | None = None, timeout: float = 20.0):
    """Run ``fn`` in a thread; a reader blocked on ``fifo`` is released and the test fails."""
    box: dict = {}

    def run():
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed back to the test
            box["error"] = exc

    th = threading.Thread(target=run, daemon=True)
    th.start()
    th.join(timeout)
    if th.is_alive():
        if fifo is not None:  # give the blocked open() a writer, then EOF
            fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
            os.close(fd)
        th.join(5)
        pytest.fail(f"{fn} blocked for {timeout} s on {fifo}")
    if "error" in box:
        raise box["error"]
    return box.get("value")


def _bad_paths(tmp_path: Path, suffix: str) -> dict[str, tuple[Path, str]]:
    d = tmp_path / f"dir{suffix}"
    d.mkdir()
    out = {
        "directory": (d, r"is a directory"),
        "missing": (tmp_path / f"missing{suffix}", r"file not found|No such file"),
    }
    dangling = tmp_path / f"dangling{suffix}"
    dangling.symlink_to(tmp_path / f"nowhere{suffix}")
    out["dangling_symlink"] = (dangling, r"file not found|No such file")
    loop = tmp_path / f"loop{suffix}"
    loop.symlink_to(loop)
    out["symlink_loop"] = (loop, r"cannot read|symbolic links")
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / f"fifo{suffix}"
        os.mkfifo(fifo)
        out["fifo"] = (fifo, r"not a regular file")
    return out


READERS = {
    ".csv": [
        read_road_file,
        read_table,
        read_profile_csv,
        lambda p: make_road_source("csv", path=str(p)),
    ],
    ".npz": [read_road_file, read_table, lambda p: make_road_source("npz", path=str(p))],
    ".mcap": [read_road_file, lambda p: make_road_source("mcap", path=str(p))],
}


@pytest.mark.parametrize("suffix", list(READERS))
def test_road_file_paths_give_clean_errors(tmp_path, suffix):
    for case, (path, fragment) in _bad_paths(tmp_path, suffix).items():
        for reader in READERS[suffix]:
            with pytest.raises(RoadFileError, match=fragment) as info:
                _call_with_timeout(
                    lambda reader=reader, path=path: reader(path),
                    fifo=path if case == "fifo" else None,
                )
            msg = str(info.value)
            assert str(path) in msg and "\n" not in msg, (case, msg)


def test_nul_byte_in_a_road_path_is_a_clean_error():
    for kind in ("csv", "npz", "mcap"):
        with pytest.raises((RoadFileError, RoadConfigError), match="invalid file path|null"):
            make_road_source(kind, path=f"evil\x00.{kind}")
    with pytest.raises(RoadFileError):
        read_road_file("evil\x00.csv")


def test_params_file_paths_give_clean_errors(tmp_path):
    for case, (path, _fragment) in _bad_paths(tmp_path, ".yaml").items():
        with pytest.raises(ParamsError) as info:
            _call_with_timeout(
                lambda path=path: load_params(path), fifo=path if case == "fifo" else None
            )
        msg = str(info.value)
        assert str(path) in msg and "\n" not in msg, (case, msg)
        if case in ("directory", "fifo"):
            assert ("directory" if case == "directory" else "not a regular file") in msg, msg
    with pytest.raises(ParamsError, match="null"):
        load_params("evil\x00.yaml")


def test_yaml_python_tags_are_not_executed(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.yaml"
    path.write_text(
        "vehicle.mass: !!python/object/apply:pathlib.Path.touch "
        "[!!python/object/apply:pathlib.Path "
        f"['{marker}']]\n"
    )
    with pytest.raises(ParamsError, match="invalid YAML"):
        load_params(path)
    assert not marker.exists()


# =================================================================== network


def test_rerun_server_binds_loopback_only():
    from flexride_ros.recording import rerun_stream

    assert rerun_stream.SERVE_HOST == "127.0.0.1"
    assert "127.0.0.1" in rerun_stream.DEFAULT_URL or "localhost" in rerun_stream.DEFAULT_URL
