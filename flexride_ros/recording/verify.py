"""Checks that an output file is finished: an MCAP recording, a rosbag2 bag, a rerun .rrd.

Each check returns why the file is not a finished one, or None.  ``mcap`` is imported only
when an MCAP file is checked (this module is on the sim node's start-up path, which needs no
``mcap``); an ``.rrd`` is checked by the ``rerun`` command line tool (``rerun rrd verify``).
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
from typing import Mapping

import yaml

__all__ = [
    "RRD_VERIFY_TIMEOUT_S",
    "RRD_VERIFY_BYTES_PER_S",
    "verify_mcap",
    "verify_bag_metadata",
    "verify_record",
    "rerun_binary",
    "verify_rrd",
]

#: longest a ``rerun rrd verify`` may take: this many s plus 1 s per
#: :data:`RRD_VERIFY_BYTES_PER_S` bytes of file (it decodes every message: ~80 MB/s after
#: 0.15 s of start-up here, docs/measurements.md, "Road-topic flood and output checks")
RRD_VERIFY_TIMEOUT_S = 60.0
RRD_VERIFY_BYTES_PER_S = 10e6


def verify_mcap(path: str, expected: Mapping[str, int] | None = None) -> str | None:
    """Why the MCAP file ``path`` is not a finished recording, or None: it must end in a
    footer with a summary holding statistics, and each channel whose topic is in
    ``expected`` (``{topic: messages written}``) must hold that many messages."""
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as e:  # noqa: BLE001 - mcap raises assorted errors for a truncated file
        return f"not a finished MCAP file ({type(e).__name__}: {e})"
    if summary is None or summary.statistics is None:
        return "not a finished MCAP file (no summary section)"
    counts = {
        summary.channels[cid].topic: n
        for cid, n in summary.statistics.channel_message_counts.items()
    }
    for topic, n in (expected or {}).items():
        if counts.get(topic, 0) != n:
            return f"{topic} holds {counts.get(topic, 0)} messages, {n} were written"
    return None


def verify_bag_metadata(bag_dir: str) -> str | None:
    """Why the rosbag2 directory ``bag_dir`` is not complete, or None: ``metadata.yaml``
    parses, names files that exist, and its message count is that of those files."""
    meta = os.path.join(bag_dir, "metadata.yaml")
    try:
        with open(meta, encoding="utf-8") as fh:
            info = (yaml.safe_load(fh) or {})["rosbag2_bagfile_information"]
        files = list(info["relative_file_paths"])
        declared = int(info["message_count"])
    except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError) as e:
        return f"{meta}: not a rosbag2 metadata file ({type(e).__name__}: {e})"
    total = 0
    from mcap.reader import make_reader

    for name in files:
        f = os.path.join(bag_dir, name)
        why = verify_mcap(f)
        if why is not None:
            return f"{f}: {why}"
        with open(f, "rb") as fh:
            total += make_reader(fh).get_summary().statistics.message_count
    if total != declared:
        return f"{meta}: message_count {declared}, its files hold {total}"
    return None


def verify_record(path: str, expected: Mapping[str, int] | None) -> str | None:
    """:func:`verify_mcap` for a ``.mcap`` file; for a rosbag2 directory
    :func:`verify_bag_metadata` and the counts of its one MCAP file."""
    if not os.path.isdir(path):
        return verify_mcap(path, expected)
    why = verify_bag_metadata(path)
    if why is None:
        mcaps = sorted(glob.glob(os.path.join(glob.escape(path), "*.mcap")))
        if len(mcaps) == 1:
            why = verify_mcap(mcaps[0], expected)
    return why


def rerun_binary() -> str | None:
    """The ``rerun`` command line tool of this environment (beside the interpreter, else on
    PATH)."""
    here = os.path.join(os.path.dirname(sys.executable), "rerun")
    return here if os.access(here, os.X_OK) else shutil.which("rerun")


def verify_rrd(path: str) -> str | None:
    """Why the .rrd file ``path`` is not finished, or None (``rerun rrd verify``: it decodes
    every message and checks the footers)."""
    exe = rerun_binary()
    if exe is None:
        return "cannot verify: no rerun command line tool"
    try:
        timeout = RRD_VERIFY_TIMEOUT_S + os.path.getsize(path) / RRD_VERIFY_BYTES_PER_S
        res = subprocess.run(
            [exe, "rrd", "verify", path],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"cannot verify: {e}"
    if res.returncode != 0:
        lines = [
            ln.strip()
            for ln in res.stdout.splitlines()
            if ln.strip() and "Verification failed" not in ln
        ]
        detail = "; ".join(lines).replace(f'"{path}": ', "")
        return f"rerun rrd verify failed: {detail or f'exit code {res.returncode}'}"
    return None
