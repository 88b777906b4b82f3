"""File paths given as parameters, and the one way outputs are written (ROS-free).

The checks expand ``~`` and raise :class:`ValueError` with a message naming the parameter
or option (``what``), so that a node can report it as invalid configuration and the CLI as
one line.  Every file written goes into a new temporary file of an unpredictable name beside
its target (:func:`create_partial`), published only when complete (:meth:`Partial.publish`):
:class:`NewOutput` wraps the two for a file written at once, the table writers
(``recording.table_stream``) and the bag's ``metadata.yaml`` (``recording.rosbag2``) use
them too, so that nothing existing is lost and no link is ever written through.
"""

from __future__ import annotations

import errno
import io
import os
import re
import secrets
import shutil
import stat
from pathlib import Path
from typing import IO

from flexride_ros.solver.roadio import not_a_file_to_read

#: how each front end asks to replace an existing output file (named in the refusal)
REPLACE_HINT = {"node": "-p replace:=true", "cli": "--replace"}

#: ``os.open`` flag that refuses a symbolic link at the last component (0 where none exists)
NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
#: flags of every file this package creates: exclusively, never through a link
NEW_FILE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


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
    return (
        "a symbolic link"
        if stat.S_ISLNK(st.st_mode)
        else "a directory"
        if stat.S_ISDIR(st.st_mode)
        else "a FIFO"
        if stat.S_ISFIFO(st.st_mode)
        else "a device"
        if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
        else "not a regular file"
    )


def not_replaceable(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` must never be written through or replaced by a new regular file
    (:func:`special_kind`), or None when it is absent or a regular file."""
    kind = special_kind(path)
    return (
        None
        if kind is None
        else "is a symbolic link (not followed)"
        if kind == "a symbolic link"
        else f"is {kind}"
    )


class OutputRefused(ValueError):
    """An output that may not be written (it exists, or a link, FIFO, device or folder stands at
    its name): the message names the option or parameter."""


def _named(what: str | None, path: str) -> str:
    """How a refusal names an output: ``what = 'path'``, or the path alone without ``what``."""
    return f"{what} = {path!r}" if what else path


def check_new_output(
    path: str | os.PathLike[str],
    what: str | None,
    replace: bool = False,
    hint: str = REPLACE_HINT["cli"],
    *,
    shown: str | None = None,
) -> None:
    """ValueError naming ``what`` if :class:`NewOutput` would refuse ``path`` now: a link, FIFO,
    device or folder there, or an existing file without ``replace``.  For a check before long
    work; the writer checks again.  ``shown``: the name as the user gave it (default
    ``path``)."""
    named = _named(what, os.fspath(path) if shown is None else shown)
    why = not_replaceable(path)
    if why is not None:
        raise OutputRefused(f"{named} {why}; give a regular file's name")
    if not replace and os.path.lexists(path):
        raise OutputRefused(f"{named} exists; give a new name, or {hint} to replace it")


def claim_new_file(
    path: str | os.PathLike[str],
    what: str | None,
    replace: bool = False,
    hint: str = REPLACE_HINT["node"],
) -> None:
    """Create ``path`` as a new empty regular file, exclusively (``O_EXCL | O_NOFOLLOW``: a
    link planted there is never followed, a file that appeared since the checks is never
    clobbered).  With ``replace`` a regular file there is removed first; a link, FIFO,
    device or directory never is.  ValueError naming ``what`` otherwise.  The writer then
    opens the file it owns."""
    check_new_output(path, what, replace=True)  # refuses a link, FIFO, device or folder
    if replace:
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass
    try:
        os.close(os.open(path, NEW_FILE_FLAGS, 0o666))
    except FileExistsError:
        raise OutputRefused(
            f"{_named(what, os.fspath(path))} exists; give a new name, or {hint} to replace it"
        ) from None


def partial_name(path: str | os.PathLike[str], *, pid: bool = False) -> str:
    """Absolute path of a new temporary file beside ``path``: hidden, with 12 random hex
    digits that nobody can guess to plant a link there in advance.  ``.NAME.<random>.partial``;
    with ``pid`` ``.NAME.partial-<pid>-<random>``, the form of a streaming writer (one that
    runs long), whose leftovers after a SIGKILL :func:`remove_stale_partials` tells from a
    running writer's."""
    folder, name = os.path.split(os.path.abspath(os.fspath(path)))
    tag = secrets.token_hex(6)
    return os.path.join(
        folder, f".{name}.partial-{os.getpid()}-{tag}" if pid else f".{name}.{tag}.partial"
    )


class Partial:
    """A new temporary file beside ``target`` (made by :func:`create_partial`): ``path``, its
    open descriptor ``fd`` (the caller owns and closes it) and inode ``ino``; published at
    ``target`` by :meth:`publish`, removed by :meth:`discard`.  Refusals name ``what``."""

    def __init__(self, target: str, path: str, fd: int, ino: int, what: str | None) -> None:
        self.target, self.path, self.fd, self.ino, self.what = target, path, fd, ino, what

    def publish(self, *, replace: bool = False, hint: str = REPLACE_HINT["cli"]) -> None:
        """Put the complete file (closed by the caller) at ``target``: without ``replace`` by
        a hard link, which fails rather than clobber a file that appeared meanwhile (where the
        file system has none, by an exclusive create and a rename); with ``replace`` by an
        atomic rename over the regular file there.  :class:`OutputRefused` if the temporary
        file is no longer the one created (nothing published), or if a file (without
        ``replace``) or a link, FIFO, device or folder stands at ``target`` now (left as it
        is).  The caller then calls :meth:`discard`."""
        named = _named(self.what, self.target)
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            st = None
        if st is None or not stat.S_ISREG(st.st_mode) or st.st_ino != self.ino:
            raise OutputRefused(
                f"{named}: its partial file {self.path!r} was replaced while it was written; "
                "nothing published"
            )
        if replace:
            why = not_replaceable(self.target)
            if why is not None:
                raise OutputRefused(f"{named} {why}; not replaced (the result is not written)")
            os.replace(self.path, self.target)
            return
        try:
            os.link(self.path, self.target, follow_symlinks=False)
        except FileExistsError:
            raise OutputRefused(
                f"{named} exists (it appeared while this file was written); give a new name, "
                f"or {hint} to replace it"
            ) from None
        except OSError as e:
            if e.errno not in (
                errno.EPERM,
                errno.ENOTSUP,
                errno.EOPNOTSUPP,
                errno.EXDEV,
                errno.EMLINK,
                errno.ENOSYS,
            ):
                raise
            claim_new_file(self.target, self.what, hint=hint)  # no hard links here
            os.replace(self.path, self.target)

    def discard(self) -> None:
        """Remove the temporary file (if it is still there: after :meth:`publish` by a hard
        link it is; after a rename it is not)."""
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


def create_partial(
    path: str | os.PathLike[str],
    what: str | None = None,
    *,
    pid: bool = False,
    make_folders: bool = True,
) -> Partial:
    """Create :func:`partial_name` beside ``path`` (missing folders made if
    ``make_folders``, else FileNotFoundError), exclusively (``O_EXCL | O_NOFOLLOW``: a link
    planted at its name is never followed). :class:`OutputRefused` naming ``what`` if
    anything stands at that name."""
    target = os.fspath(path)
    if make_folders:
        os.makedirs(os.path.dirname(os.path.abspath(target)), exist_ok=True)
    partial = partial_name(target, pid=pid)
    try:
        fd = os.open(partial, NEW_FILE_FLAGS, 0o666)
    except FileExistsError:
        why = not_replaceable(partial) or "exists"
        raise OutputRefused(
            f"{_named(what, target)}: its partial file = {partial!r} {why}; nothing written"
        ) from None
    return Partial(target, partial, fd, os.fstat(fd).st_ino, what)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # another user's process (or not a pid we can judge): leave it
    return True


def remove_stale_partials(path: str | os.PathLike[str]) -> None:
    """Remove what a killed (SIGKILL) streaming writer of ``path`` left beside it: exactly
    its ``.<name>.partial-<pid>[-<random>]`` files (:func:`partial_name` with ``pid``) and
    their ``....npz-XXXXXXXX`` scratch directories whose process is gone (called before a
    writer makes its own).  Whether it is gone is judged on this machine (``kill(pid, 0)``):
    two hosts or containers with their own pid namespaces writing the same output name into
    one shared directory are not supported (one may take the other's live partial for a dead
    one's)."""
    path = Path(path)
    pattern = re.compile(
        rf"\.{re.escape(path.name)}\.partial-([0-9]+)(?:-[0-9a-f]{{12}})?"
        r"(\.npz-[A-Za-z0-9_]{8})?"
    )
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return
    for e in entries:
        m = pattern.fullmatch(e.name)
        pid = int(m.group(1)) if m else 0
        # this process's own pid: left by an earlier process that had it (pid reuse)
        if m is None or (pid != os.getpid() and _pid_alive(pid)):
            continue
        try:
            if m.group(2) and e.is_dir() and not e.is_symlink():
                shutil.rmtree(e)
            elif not m.group(2) and not e.is_dir():
                e.unlink()
        except OSError:
            pass


class NewOutput:
    """Write the file ``path`` so that nothing existing is lost (a context manager).

    ``__enter__`` refuses at once what may not be written (a link, FIFO, device or folder at
    ``path``; an existing file unless ``replace``; ``hint`` says how to ask for that), then
    creates ``.NAME.<random>.partial`` beside it (:func:`create_partial`) and returns it open
    (binary, or text in UTF-8 with ``text``).  On a clean exit the complete file (flushed to
    disk first with ``fsync``) is published at ``path`` (:meth:`Partial.publish`: a hard link
    without ``replace``, a rename over the regular file there with it).  On an exception, or
    a refusal at publication, the temporary file is removed and ``path`` is as it was.
    Refusals are :class:`OutputRefused` naming ``what`` (without ``what``: the path alone).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        what: str | None,
        *,
        replace: bool = False,
        hint: str = REPLACE_HINT["cli"],
        text: bool = False,
        fsync: bool = False,
    ) -> None:
        self.path = os.fspath(path)
        self.what = what
        self.replace = bool(replace)
        self.hint = hint
        self.text = bool(text)
        self.fsync = bool(fsync)
        self.partial: str | None = None
        self._file: IO | None = None
        self._partial: Partial | None = None

    def __enter__(self) -> IO:
        check_new_output(self.path, self.what, self.replace, self.hint)
        self._partial = create_partial(self.path, self.what)
        self.partial = self._partial.path
        raw = os.fdopen(self._partial.fd, "wb")
        self._file = io.TextIOWrapper(raw, encoding="utf-8", newline="\n") if self.text else raw
        return self._file

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self._file is not None and self._partial is not None
        try:
            if exc_type is None and self.fsync:
                self._file.flush()
                os.fsync(self._file.fileno())
            self._file.close()
            if exc_type is None:
                self._partial.publish(replace=self.replace, hint=self.hint)
        finally:
            self._partial.discard()


def output_path(
    value: str, what: str, replace: bool = False, hint: str = REPLACE_HINT["node"]
) -> str:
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
    if what == "record.path" and os.path.isdir(path) and not path.lower().endswith(".mcap"):
        # record.path not ending in .mcap names the bag directory the recorder creates; like
        # ros2 bag record, an existing one is refused (it holds another recording)
        raise ValueError(
            f"{what} = {value!r}: that bag directory already exists; give a new name or remove it"
        )
    if path.endswith(os.sep) or os.path.isdir(path):
        raise ValueError(f"{what} = {value!r} is a directory; give a file name")
    check_new_output(path, what, replace, hint, shown=value)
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
                raise ValueError(
                    f"{ko} = {vo!r} is the same file as the input {ki} = {vi!r}; "
                    "give the output another name"
                )
        for ko2, vo2 in outs[i + 1 :]:
            if same_file(vo, vo2):
                raise ValueError(
                    f"{ko} = {vo!r} and {ko2} = {vo2!r} are the same file; "
                    "give each output its own"
                )
