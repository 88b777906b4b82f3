"""``paths.NewOutput``, the one way outputs are written, and the writers that use it: figures,
study folders (frf, compare, modes --plot, report), the state space, roads, sweep parts and
plots.  Files are hashed before and after; links are planted at the final names and at the
temporary ones; the CLI runs in-process.
"""

from __future__ import annotations

import errno
import hashlib
import os
import time
from pathlib import Path

import pytest
from support import assert_one_line_error, run_cli

from flexride_ros.recording.paths import NewOutput, OutputRefused


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ------------------------------------------------------------------------------ the writer


def test_a_new_file_is_published_whole_with_the_usual_mode(tmp_path):
    target = tmp_path / "sub" / "a.txt"
    old = os.umask(0o027)
    try:
        with NewOutput(target, "--out", text=True) as fh:
            fh.write("línea\n")
            assert not target.exists()  # nothing under the name until it is complete
    finally:
        os.umask(old)
    assert target.read_bytes() == "línea\n".encode()
    assert (target.stat().st_mode & 0o777) == 0o640  # 0o666 under the umask
    assert names(target.parent) == ["a.txt"]


def test_an_existing_file_is_refused_unless_replace(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"theirs")
    with pytest.raises(
        OutputRefused, match=r"--out = '.*a.bin' exists; give a new name, or --replace"
    ):
        with NewOutput(target, "--out") as fh:
            fh.write(b"ours")
    assert target.read_bytes() == b"theirs" and names(tmp_path) == ["a.bin"]
    with NewOutput(target, "--out", replace=True) as fh:
        fh.write(b"ours")
    assert target.read_bytes() == b"ours" and names(tmp_path) == ["a.bin"]


@pytest.mark.parametrize("replace", [False, True])
@pytest.mark.parametrize("dangling", [False, True])
def test_a_link_at_the_name_is_never_followed_nor_replaced(tmp_path, replace, dangling):
    victim = tmp_path / "victim"
    if not dangling:
        victim.write_bytes(b"precious")
    link = tmp_path / "out.png"
    link.symlink_to(victim)
    with pytest.raises(OutputRefused, match="is a symbolic link"):
        with NewOutput(link, "--plot", replace=replace) as fh:
            fh.write(b"x")
    assert link.is_symlink()
    assert (not victim.exists()) if dangling else victim.read_bytes() == b"precious"


def test_an_error_while_writing_leaves_nothing(tmp_path):
    target = tmp_path / "a.bin"
    with pytest.raises(RuntimeError):
        with NewOutput(target, "--out") as fh:
            fh.write(b"half")
            raise RuntimeError("the writer failed")
    assert names(tmp_path) == []


def test_a_file_that_appears_while_writing_is_kept(tmp_path):
    target = tmp_path / "a.bin"
    with pytest.raises(OutputRefused, match="appeared while this file was written"):
        with NewOutput(target, "--out") as fh:
            target.write_bytes(b"another process's")
            fh.write(b"ours")
    assert target.read_bytes() == b"another process's" and names(tmp_path) == ["a.bin"]


def test_a_temporary_file_swapped_for_a_link_is_not_published(tmp_path):
    """Someone who can write the folder replaces the temporary file by a link while it is
    written: the writer's bytes stay in the file it created (now unlinked), the link is not
    published, its target is unchanged."""
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious")
    target = tmp_path / "a.bin"
    w = NewOutput(target, "--out")
    with pytest.raises(OutputRefused, match="was replaced while it was written"):
        with w as fh:
            os.unlink(w.partial)
            os.symlink(victim, w.partial)
            fh.write(b"ours")
    assert victim.read_bytes() == b"precious" and not target.exists()
    assert names(tmp_path) == ["victim"]


def test_temporary_names_are_new_each_time_and_hidden(tmp_path):
    seen = set()
    for _ in range(3):
        w = NewOutput(tmp_path / "a.bin", "--out", replace=True)
        with w as fh:
            seen.add(os.path.basename(w.partial))
            fh.write(b"x")
    assert len(seen) == 3 and all(n.startswith(".a.bin.") and n.endswith(".partial") for n in seen)


def test_without_hard_links_the_file_is_still_created_exclusively(tmp_path, monkeypatch):
    """A file system without hard links (EPERM from link): an exclusive create, then a rename."""

    def no_link(*a, **k):
        raise OSError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "link", no_link)
    target = tmp_path / "a.bin"
    with NewOutput(target, "--out") as fh:
        fh.write(b"ours")
    assert target.read_bytes() == b"ours" and names(tmp_path) == ["a.bin"]
    with pytest.raises(OutputRefused, match="exists"):
        with NewOutput(target, "--out") as fh:
            fh.write(b"again")
    assert target.read_bytes() == b"ours"


# ------------------------------------------------------------------------------ study folders

#: folder commands: (argv without the folder, option naming the folder, a file each writes)
FOLDER_WRITERS = {
    "frf": (["frf", "--frequencies-hz", "1,2", "--plot"], "--out", "frf.png"),
    "compare": (
        ["compare", "--excitation", "bump", "--duration", "0.5", "--plot"],
        "--out",
        "compare_bump.csv",
    ),
    "modes": (["modes", "--count", "2", "--elements", "40"], "--plot", "modes.png"),
}


@pytest.mark.parametrize("command", sorted(FOLDER_WRITERS))
def test_a_folder_command_keeps_the_files_already_in_its_folder(tmp_path, command):
    argv, option, name = FOLDER_WRITERS[command]
    folder = tmp_path / "studies"
    folder.mkdir()
    (folder / name).write_bytes(b"an earlier result")
    (folder / "notes.txt").write_text("the user's notes\n")
    rc, so, err = run_cli(*argv, option, "studies", cwd=tmp_path)
    line = assert_one_line_error(
        rc, so, err, rf"{option} = 'studies/{name}' exists; give a new name, or --replace"
    )
    if command == "compare":  # its figure came before the CSV: removed, and said
        assert "removed what this run wrote: studies/compare_bump.png" in line, line
    assert (folder / name).read_bytes() == b"an earlier result"
    assert names(folder) == sorted([name, "notes.txt"])  # nothing new left beside them
    rc, so, err = run_cli(*argv, option, "studies", "--replace", cwd=tmp_path)
    assert rc == 0, err
    assert (folder / name).read_bytes() != b"an earlier result"
    assert (folder / "notes.txt").read_text() == "the user's notes\n"
    assert not [n for n in names(folder) if n.endswith(".partial")]


@pytest.mark.parametrize("command", sorted(FOLDER_WRITERS))
def test_a_link_planted_at_a_figure_name_is_never_written_through(tmp_path, command):
    argv, option, name = FOLDER_WRITERS[command]
    folder = tmp_path / "studies"
    folder.mkdir()
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious")
    (folder / name).symlink_to(victim)
    rc, so, err = run_cli(*argv, option, "studies", "--replace", cwd=tmp_path)
    assert_one_line_error(
        rc, so, err, rf"{option} = 'studies/{name}' is a symbolic link \(not followed\)"
    )
    assert victim.read_bytes() == b"precious" and (folder / name).is_symlink()


def test_report_refuses_an_existing_page_before_any_work(tmp_path):
    folder = tmp_path / "rep"
    folder.mkdir()
    (folder / "report.md").write_text("an earlier report\n")
    t0 = time.monotonic()
    rc, so, err = run_cli("report", "--quick", "--out", "rep", cwd=tmp_path)
    elapsed = time.monotonic() - t0
    assert_one_line_error(
        rc, so, err, r"--out = 'rep/report.md' exists; give a new name, or --replace"
    )
    assert elapsed < 5.0, f"refused only after {elapsed:.1f} s (the report's work ran first)"
    assert (
        names(folder) == ["report.md"]
        and (folder / "report.md").read_text() == "an earlier report\n"
    )


# ------------------------------------------------------------------------------ sweep parts


def test_a_link_at_a_sweep_part_name_is_refused_and_its_target_kept(tmp_path):
    from flexride_ros.sweep import store
    from flexride_ros.sweep.spec import parse_spec

    spec = parse_spec(
        "method: spectral\nparameters:\n  suspension.front.damping: [1000, 2000]\n"
        "road: {classes: [C], speeds_mps: [20]}\nmetrics: [a_w]\n"
    )
    out = tmp_path / "r.parquet"
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious")
    w = store.PartWriter(out, spec, run_id="r1")
    store.parts_dir(out).mkdir()
    (store.parts_dir(out) / "part-r1-000001.parquet").symlink_to(victim)
    rows = [
        {"case_id": c.case_id, "a_w": 1.0, "error": None, "elapsed_s": 0.0} for c in spec.cases
    ]
    with pytest.raises(OutputRefused, match="is a symbolic link"):
        w.write(rows)
    assert victim.read_bytes() == b"precious"
    assert not [p for p in store.parts_dir(out).iterdir() if p.name.endswith(".partial")]
