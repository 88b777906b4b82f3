"""File paths given as parameters: checks shared by the nodes (ROS-free).

Both functions expand ``~`` and raise :class:`ValueError` with a message naming the
parameter (``what``), so that a node can report it as invalid configuration.
"""
from __future__ import annotations

import os
import stat

from flexride_ros.solver.roadio import not_a_file_to_read


#: how each front end asks to replace an existing output file (named in the refusal)
REPLACE_HINT = {"node": "-p replace:=true", "cli": "--replace"}


def special_kind(path: str | os.PathLike[str]) -> str | None:
    """What stands at ``path`` when it is not a regular file: "a symbolic link", "a directory",
    "a FIFO", "a device" or "not a regular file" (a socket); None when it is absent or a
    regular file.  The link itself is examined (``lstat``), never its target."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    if stat.S_ISREG(st.st_mode):
        return None
    return ("a symbolic link" if stat.S_ISLNK(st.st_mode)
            else "a directory" if stat.S_ISDIR(st.st_mode)
            else "a FIFO" if stat.S_ISFIFO(st.st_mode)
            else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
            else "not a regular file")


def not_replaceable(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` must never be written through or replaced by a new regular file
    (:func:`special_kind`), or None when it is absent or a regular file."""
    kind = special_kind(path)
    return None if kind is None else "is a symbolic link (not followed)" if kind == "a symbolic link" else f"is {kind}"


def claim_new_file(path: str | os.PathLike[str], what: str, replace: bool = False,
                   hint: str = REPLACE_HINT["node"]) -> None:
    """Create ``path`` as a new empty regular file, exclusively (``O_EXCL | O_NOFOLLOW``: a
    link planted there is never followed, a file that appeared since the checks is never
    clobbered).  With ``replace`` a regular file there is removed first; a link, FIFO,
    device or directory never is.  ValueError naming ``what`` otherwise.  The writer then
    opens the file it owns."""
    why = not_replaceable(path)
    if why is not None:
        raise ValueError(f"{what} = {os.fspath(path)!r} {why}; give a regular file's name")
    if replace:
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        os.close(os.open(path, flags, 0o666))
    except FileExistsError:
        raise ValueError(f"{what} = {os.fspath(path)!r} exists; give a new name, or {hint} "
                         "to replace it") from None


def output_path(value: str, what: str, replace: bool = False, hint: str = REPLACE_HINT["node"]) -> str:
    """Path of an output file from a parameter: ``~`` expanded, a directory refused.

    ``record.path`` not ending in ``.mcap`` names a rosbag2 bag directory to be created:
    an existing directory there is refused as an existing bag directory.

    An existing file is refused unless ``replace`` (``hint`` says how to ask for that); a
    symbolic link, FIFO or device at the name always is (:func:`not_replaceable`): outputs
    are never written through a link nor turned into regular files.

    Missing parent directories are created by the writers (McapRecorder, rerun save); a
    parent that exists but is not a directory is refused here.
    """
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what}: empty path")
    if "\x00" in value:
        raise ValueError(f"{what}: NUL character in the path")
    path = os.path.expanduser(value)
    if (what == "record.path" and os.path.isdir(path) and not path.lower().endswith(".mcap")):
        # record.path not ending in .mcap names the bag directory the recorder creates; like
        # ros2 bag record, an existing one is refused (it holds another recording)
        raise ValueError(f"{what} = {value!r}: that bag directory already exists; "
                         "give a new name or remove it")
    if path.endswith(os.sep) or os.path.isdir(path):
        raise ValueError(f"{what} = {value!r} is a directory; give a file name")
    why = not_replaceable(path)
    if why is not None:
        raise ValueError(f"{what} = {value!r} {why}; give a regular file's name")
    if not replace and os.path.lexists(path):
        raise ValueError(f"{what} = {value!r} exists; give a new name, or {hint} to replace it")
    parent = os.path.dirname(os.path.abspath(path))
    probe = parent
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if probe and not os.path.isdir(probe):
        raise ValueError(f"{what} = {value!r}: {probe!r} is not a directory")
    return path


def input_path(value: str, what: str) -> str:
    """Path of an input file from a parameter: ``~`` expanded; must be an existing file."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what}: empty path")
    path = os.path.expanduser(value)
    if os.path.isdir(path):
        raise ValueError(f"{what} = {value!r} is a directory; give a file name")
    if not os.path.exists(path):
        raise ValueError(f"{what} = {value!r}: no such file")
    why = not_a_file_to_read(path)
    if why is not None:
        raise ValueError(f"{what} = {value!r} {why}")
    return path


def same_file(a: str, b: str) -> bool:
    """True if paths ``a`` and ``b`` name the same file: equal after ``~`` and symlinks are
    resolved (``realpath``), or both exist with the same device and inode (hard links)."""
    a, b = os.path.expanduser(a), os.path.expanduser(b)
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        sa, sb = os.stat(a), os.stat(b)
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def check_distinct(inputs: dict[str, str], outputs: dict[str, str]) -> None:
    """Raise :class:`ValueError` if an output is one of the inputs or another output.

    ``inputs`` / ``outputs`` map a name (an option or a parameter, e.g. ``road.file``) to a
    path; empty paths are skipped. Call it before anything is opened: writing an output would
    clobber the input (or the two outputs each other) and both files would be lost.
    """
    outs = [(k, v) for k, v in outputs.items() if isinstance(v, str) and v]
    ins = [(k, v) for k, v in inputs.items() if isinstance(v, str) and v]
    for i, (ko, vo) in enumerate(outs):
        for ki, vi in ins:
            if same_file(vo, vi):
                raise ValueError(f"{ko} = {vo!r} is the same file as the input {ki} = {vi!r}; "
                                 "give the output another name")
        for ko2, vo2 in outs[i + 1:]:
            if same_file(vo, vo2):
                raise ValueError(f"{ko} = {vo!r} and {ko2} = {vo2!r} are the same file; give each output its own")
