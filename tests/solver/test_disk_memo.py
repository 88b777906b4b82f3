"""The automatic mode count and the truncation estimate kept between processes
(solver/disk_memo.py): a kept result equals the computed one, a bad file is recomputed,
a cache that cannot be written costs nothing but time, other code versions beyond the
newest few are removed and nothing that is not the cache's."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

#: builds a vehicle that is not a preset (so no other test's process filled the entry),
#: prints the count and the estimate
PROBE = """
import json
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import params_from_mapping
from flexride_ros.solver.accuracy import truncation_error_estimate
m = build_model(params_from_mapping({"vehicle.mass": 777.0, \
"suspension.front.stiffness": 41234.0}))
print(json.dumps([m.params.model.flexible_modes, truncation_error_estimate(m)]))
"""


def _probe(cache) -> list:
    env = {**os.environ, "FLEXRIDE_CACHE_DIR": str(cache)}
    r = subprocess.run(
        [sys.executable, "-c", PROBE],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _entries(cache: Path) -> list[Path]:
    return sorted(cache.glob("v-*/*.json"))


def test_kept_results_equal_computed_ones_and_bad_files_are_recomputed(tmp_path):
    computed = _probe("off")
    assert computed[0] >= 8 and set(computed[1]) == {"bounce", "pitch", "deflection_mid"}
    cache = tmp_path / "cache"
    assert _probe(cache) == computed  # computed, then written
    files = _entries(cache)
    assert [f.name.split("-")[0] for f in files] == ["auto", "truncation"], files
    assert _probe(cache) == computed  # read back: the same to the last digit
    # a value that is kept is used: poison it in a valid form and the process reports it
    auto = next(f for f in files if f.name.startswith("auto"))
    data = json.loads(auto.read_text())
    auto.write_text(json.dumps({**data, "value": computed[0] + 1}))
    assert _probe(cache)[0] == computed[0] + 1
    # what does not parse, holds the wrong type or another key's repr is recomputed
    for bad in (
        "{not json",
        json.dumps({**data, "value": "8"}),
        json.dumps({**data, "value": True}),
        json.dumps({**data, "key": "RideParams(other)"}),
        json.dumps([1, 2]),
    ):
        auto.write_text(bad)
        assert _probe(cache) == computed, bad


def test_an_unwritable_cache_costs_only_time(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory\n")
    assert _probe(blocker / "cache") == _probe("off")
    assert blocker.read_text() == "not a directory\n"


def test_other_code_versions_beyond_the_newest_are_removed_and_nothing_else(tmp_path):
    """Version directories of this module beyond KEEP_VERSIONS (newest kept, by mtime) are
    removed; a user's v-* folder, one holding a foreign file and a symlink are not touched."""
    from flexride_ros.solver.disk_memo import KEEP_VERSIONS, code_version

    cache = tmp_path / "cache"
    ours = []
    for j in range(KEEP_VERSIONS + 1):
        d = cache / f"v-{j:016x}"
        d.mkdir(parents=True)
        (d / f"auto-modes-{j:032x}.json").write_text("{}")
        os.utime(d, (1e9 + j, 1e9 + j))  # v-...0 the oldest
        ours.append(d)
    user = cache / "v-2.1-release"
    user.mkdir()
    (user / "notes.txt").write_text("precious\n")
    mixed = cache / f"v-{'ab' * 8}"
    mixed.mkdir()
    (mixed / f"auto-modes-{0:032x}.json").write_text("{}")
    (mixed / "thesis.tex").write_text("mine\n")
    os.utime(mixed, (1.0, 1.0))
    link = cache / f"v-{'cd' * 8}"
    link.symlink_to(user)
    _probe(cache)
    kept = [d for d in ours if d.exists()]
    assert kept == ours[-(KEEP_VERSIONS - 1) :], kept  # with the current one: KEEP_VERSIONS
    assert (user / "notes.txt").read_text() == "precious\n" and (mixed / "thesis.tex").exists()
    assert link.is_symlink()
    current = cache / f"v-{code_version()}"
    assert current.is_dir()
    assert all("RideParams(" in json.loads(f.read_text())["key"] for f in current.glob("*.json"))
