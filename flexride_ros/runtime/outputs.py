"""The sim node's outputs beside the topics: MCAP recording, rerun, comfort meter (ROS-free).

:class:`NodeOutputs` stores the node's output settings; its :meth:`~NodeOutputs.open` checks
the output paths and starts the output child process
(:class:`~flexride_ros.recording.output_process.OutputProcess`, own interpreter and GIL) or,
if none can be started, runs the same sinks on an in-process
:class:`~flexride_ros.recording.output_worker.OutputWorker` thread.  The stepping thread
puts each step's ``(t_ns, u, y)`` (``t_ns``: the step's stamp on the node's ROS clock) into
every object of :attr:`NodeOutputs.writers` (``put`` never raises).  An output that fails at
open or while running is *disabled* and reported (``log_error``), listed in
:attr:`NodeOutputs.errors`, and removed from :attr:`NodeOutputs.files`; stepping goes on.
Why a child process: docs/measurements.md.

Failures no sink raises are watched for while running, so that they are reported when they
happen (log line, /diagnostics ERROR) and not only at exit: a ``rerun.mode: serve`` port
already in use (rerun's gRPC server fails in a thread of its own) is refused at open; a full
file system or a reached file size limit under an output file (rerun's file writer only logs
that) is seen by a watch thread within :data:`WATCH_PERIOD_S`.

A file is listed in :attr:`NodeOutputs.files` only once :meth:`NodeOutputs.close` has
verified it finished (:mod:`flexride_ros.recording.verify`); one that fails is named with the
reason in the error (exit code 1).
"""

from __future__ import annotations

import os
import resource
import socket
import threading
from typing import Any, Callable, Mapping

import numpy as np

from ..config.node_params import get as node_param
from ..recording.foxglove_live import beyond_loopback, foxglove_spec, open_foxglove
from ..recording.output_process import OutputProcess, open_sinks
from ..recording.output_worker import OutputWorker
from ..recording.paths import claim_new_file, output_path
from ..recording.rerun_stream import SERVE_HOST, port_from_url, url_host
from ..recording.step_messages import CLOCK_RECEIVED, MESSAGE_TOPICS
from ..recording.verify import verify_record, verify_rrd
from ..solver.comfort import RunningComfort
from ..solver.statespace import state_space

#: period of the watch thread's file-system checks (s)
WATCH_PERIOD_S = 0.25


def port_in_use(host: str, port: int) -> str | None:
    """Why ``host:port`` cannot be listened on (e.g. "Address already in use"), or None."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(
            socket.SOL_SOCKET, socket.SO_REUSEADDR, 1
        )  # as servers bind: TIME_WAIT is no conflict
        try:
            sock.bind((host, int(port)))
        except OSError as e:
            return e.strerror or str(e)
    return None


def file_system_problem(path: str) -> str | None:
    """Why writing more to ``path`` must fail now, or None: no free block on its file system
    (the reserved ones count for root, who may use them), or its size at this process's
    RLIMIT_FSIZE."""
    d = os.path.dirname(os.path.abspath(path))
    try:
        st = os.statvfs(d)
    except OSError:
        return None
    free = st.f_bfree if os.geteuid() == 0 else st.f_bavail
    if st.f_blocks and free == 0:
        return f"No space left on device ({d} is full)"
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY:
        try:
            if os.path.getsize(path) >= limit:
                return f"File too large (RLIMIT_FSIZE {limit} bytes reached)"
        except OSError:
            pass
    return None


def selected_record_topics(values: Mapping[str, Any], topics: Mapping[str, Any]) -> list[str]:
    """The keys ``record.topics`` selects among the node's ``topics`` (``{key: (fully
    qualified name, ...)}``; its default, or every name of it in any order: all of them, each
    resolved name once, as ``ros2 bag record -a`` records it: with ``-r road/rear:=road/front``
    ``road/front`` is recorded, ``road/rear`` is the same topic).  A name given is a key
    (``bounce``) or the fully qualified name a key resolves to (``/car/bounce``, a remap's
    target).  ValueError naming ``record.topics`` for a name this node does not have, and for
    two keys given that resolve to one name (a bag holds a topic once: choose one)."""
    default = list(node_param("record.topics").default)
    wanted = list(values.get("record.topics", default))
    if CLOCK_RECEIVED in topics:  # on sim time '/clock' is the clock the node receives
        default = [CLOCK_RECEIVED if k == "/clock" else k for k in default]
        wanted = [CLOCK_RECEIVED if k == "/clock" else k for k in wanted]

    def shown(k: str) -> str:
        """The key as users write it."""
        return "/clock" if k == CLOCK_RECEIVED else k

    if sorted(wanted) == sorted(default):
        first: dict[str, str] = {}
        for k in default:
            if k in topics:
                first.setdefault(topics[k][0], k)
        return list(first.values())
    resolved: dict[str, list[str]] = {}
    for k, v in topics.items():
        resolved.setdefault(v[0], []).append(k)
    chosen = []
    for k in wanted:
        keys = [k] if k in topics else resolved.get(k, [])
        if not keys:
            raise ValueError(
                f"record.topics: {k!r} is not a topic of this node "
                f"(valid here: {', '.join(shown(t) for t in topics)}; or as resolved: "
                f"{', '.join(resolved)})"
            )
        if len(keys) > 1:
            raise ValueError(
                f"record.topics: {k!r} is where {' and '.join(keys)} both resolve: "
                "give the one to record by its own name"
            )
        if keys[0] not in chosen:
            chosen.append(keys[0])
    names: dict[str, str] = {}
    for k in chosen:
        name = topics[k][0]
        if name in names:
            raise ValueError(
                f"record.topics: {shown(names[name])} and {shown(k)} both resolve to {name}, "
                "and a bag holds a topic once: choose one in record.topics"
            )
        names[name] = k
    return chosen


def record_spec(
    values: Mapping[str, Any],
    model: Any,
    dm: Any,
    actuated: bool,
    *,
    topics: Mapping[str, tuple[str, Any]] | None = None,
    rate_hz: float | None = None,
) -> dict[str, Any]:
    """McapRecorder keyword arguments for ``record.path`` (raises ValueError naming it).

    ``record.path`` ending in ``.mcap`` (or naming an existing file) is one MCAP file,
    anything else a rosbag2 bag directory (``bag=True``). ``topics``:
    ``{key: (fully qualified name, offered QoS or None)}`` of every per-step topic this node
    has (keys of :data:`~flexride_ros.config.node_params.RECORD_TOPICS`; QoS in
    :func:`~flexride_ros.recording.rosbag2.qos_profile` form, None = rosbag2's default).
    ``record.topics`` selects among them: its default records all of them; a name given that
    this node does not have raises ValueError naming ``record.topics``.
    """
    replace = bool(values.get("replace", False))
    path = output_path(values["record.path"], "record.path", replace=replace)
    bag = not (
        str(values["record.path"]).lower().endswith(".mcap")
        or (os.path.exists(path) and not os.path.isdir(path))
    )  # replaced: that file
    kw: dict[str, Any] = {"bag": bag}
    if topics is not None:
        wanted = selected_record_topics(values, topics)
        # keys not recorded that resolve to a recorded topic's name are named too (e.g.
        # road/rear remapped to road/front), so a replay finds both inputs
        names = {topics[k][0] for k in wanted}
        kw.update(
            topics=wanted,
            topic_names={k: v[0] for k, v in topics.items() if v[0] in names},
            qos={k: topics[k][1] for k in wanted if topics[k][1] is not None},
        )
    if rate_hz is not None:
        kw["rate_hz"] = float(rate_hz)
    s = model.system
    meta = {
        # model.flexible_modes as built (0, automatic, stored as the count it chose): a replay of
        # the recording builds the same model whatever a later version would choose
        "flexride.parameters": {
            k: (model.params.model.flexible_modes if k == "model.flexible_modes" else values[k])
            for k in sorted(values)
        },
        "flexride.model": {
            "dt_s": dm.dt,
            "dof_names": list(s.dof_names),
            "M": s.M.tolist(),
            "C": s.C.tolist(),
            "K": s.K.tolist(),
            "K_in": s.K_in.tolist(),
            "C_in": s.C_in.tolist(),
            "wheelbase_m": model.wheelbase,
            "stations_m": model.stations.tolist(),
            "seats_m": model.seats.tolist(),
        },
        # continuous state space for control design (the same as `flexride ss`)
        "flexride.state_space": {
            k: (a.tolist() if isinstance(a, np.ndarray) else a)
            for k, a in state_space(model).items()
        },
    }
    return dict(
        path=path,
        output_names=list(dm.output_names),
        dof_names=list(s.dof_names),
        station_positions=model.stations.tolist(),
        metadata=meta,
        flush_interval_s=float(values["record.flush_interval"]),
        actuator_topics=actuated,
        **kw,
    )


def rerun_spec(values: Mapping[str, Any], model: Any, dm: Any) -> dict[str, Any]:
    """RerunStreamer keyword arguments for ``rerun.*`` (raises ValueError naming rerun.path)."""
    mode = values["rerun.mode"]
    path = (
        output_path(values["rerun.path"], "rerun.path", replace=bool(values.get("replace", False)))
        if mode == "save"
        else values["rerun.path"]
    )
    return dict(
        mode=mode,
        path=path,
        url=values["rerun.url"],
        rate_hz=float(values["rerun.rate_hz"]),
        output_names=list(dm.output_names),
        stations_m=model.stations.tolist(),
        length_m=model.wheelbase,
        exaggeration=float(values["marker.exaggeration"]),
        n_inputs=int(dm.n_inputs),
        comfort_fs_hz=1.0 / float(dm.dt),
    )


class NodeOutputs:
    """MCAP / rerun / comfort of one node run (see the module docstring).

    The constructor only stores its arguments; :meth:`open` opens the outputs (as
    ``McapRecorder`` / ``RerunStreamer`` / ``FoxgloveLive`` do), :meth:`start` puts step 0,
    :meth:`close` finishes and verifies them.

    ``values``: the node's parameters; ``comfort``: meter ``accel_cg`` (``comfort.rate_hz`` > 0);
    ``record_topics``: the node's per-step topics for :func:`record_spec` (None: the
    recorder's own relative names and default QoS);
    ``log_error`` / ``log_warning``: one-line reports (called from any thread).
    """

    def __init__(
        self,
        values: Mapping[str, Any],
        model: Any,
        dm: Any,
        *,
        n_inputs: int,
        actuated: bool,
        rate_hz: int,
        comfort: bool,
        log_error: Callable[[str], Any],
        log_warning: Callable[[str], Any],
        record_topics: Mapping[str, tuple[str, Any]] | None = None,
    ) -> None:
        self._v = values
        self._n_in = int(n_inputs)
        self._ny = dm.n_outputs
        self._rate_hz = int(rate_hz)
        self._i_acc = -1  # accel_cg's column of y, looked up by open()
        self._log_error, self._log_warning = log_error, log_warning
        self.files: list[str] = []
        self.errors: dict[str, str] = {}
        self.record: dict[str, Any] | None = None
        self.rerun: dict[str, Any] | None = None
        self.process: Any = None  # recording.output_process.OutputProcess
        self.worker: Any = None  # recording.output_worker.OutputWorker (fallback)
        self.meter: Any = None  # solver.comfort.RunningComfort (fallback)
        self.writers: tuple[Any, ...] = ()  # what each step is put into
        self._first: tuple[np.ndarray, np.ndarray] | None = None  # step 0 until put_first
        self._sinks: dict[str, Callable] = {}
        self._closers: dict[str, Callable] = {}
        #: the files that were to be written and are not, or were found not finished at
        #: close: {path: reason}
        self.failed_files: dict[str, str] = {}
        self._watch: Any = None  # threading.Thread of :meth:`_watch_main`
        self._watch_stop: Any = None
        self._comfort = comfort
        self.foxglove: dict[str, Any] | None = None
        self._model, self._dm, self._actuated = model, dm, actuated
        self._record_topics = record_topics
        self._opened = False

    def open(self) -> "NodeOutputs":
        """Check the output paths, claim the files, check the rerun port, then start the
        output process (or open the sinks for the fallback thread).  An output that cannot
        be opened is disabled and reported (``log_error``), not raised.  Returns the outputs.
        """
        if self._opened:
            raise RuntimeError("NodeOutputs was opened already")
        self._opened = True
        v, model, dm, rate_hz = self._v, self._model, self._dm, self._rate_hz
        self._i_acc = dm.output_names.index("accel_cg")
        if v["record.path"]:
            self._open_record(v, model, dm, self._actuated, self._record_topics, rate_hz)
        if v["rerun.mode"] != "off":
            self._open_rerun(v, model, dm)
        self._open_foxglove(v, model, dm, rate_hz)
        comfort_kw = {"fs_hz": float(rate_hz), "index": self._i_acc} if self._comfort else None
        if self.record or self.rerun or comfort_kw or self.foxglove:
            self._start_process(dm.n_outputs, comfort_kw)
        return self

    def _open_record(
        self,
        v: Mapping[str, Any],
        model: Any,
        dm: Any,
        actuated: bool,
        record_topics: Mapping[str, tuple[str, Any]] | None,
        rate_hz: int,
    ) -> None:
        """The recording's spec (``record.path``), its file claimed (not a bag's directory)."""
        try:
            self.record = record_spec(
                v, model, dm, actuated, topics=record_topics, rate_hz=rate_hz
            )
            if not self.record["bag"]:  # a bag's directory is created new by the recorder
                claim_new_file(self.record["path"], "record.path", bool(v["replace"]))
            self.files.append(v["record.path"])
        except (OSError, ValueError) as e:
            self._failed_at_open("record", str(e))

    def _open_rerun(self, v: Mapping[str, Any], model: Any, dm: Any) -> None:
        """The rerun stream's spec: its .rrd claimed (``save``), its port checked (``serve``)."""
        try:
            self.rerun = rerun_spec(v, model, dm)
            if v["rerun.mode"] == "save":
                claim_new_file(self.rerun["path"], "rerun.path", bool(v["replace"]))
                self.files.append(v["rerun.path"])
            elif v["rerun.mode"] == "serve":
                # rerun's gRPC server reports a busy port only in its own thread's log
                port = port_from_url(self.rerun["url"])
                host = url_host(self.rerun["url"])
                if host and beyond_loopback(host):
                    self._log_warning(
                        f"rerun.url {self.rerun['url']!r}: rerun.mode 'serve' binds "
                        f"{SERVE_HOST} only (its host {host!r} is not used); a viewer on "
                        "another machine reaches it through an SSH tunnel"
                    )
                why = port_in_use(SERVE_HOST, port)
                if why is not None:
                    self.rerun = None
                    self._failed_at_open("rerun", f"cannot serve on {SERVE_HOST}:{port}: {why}")
        except (OSError, ValueError) as e:
            self.rerun = None
            self._failed_at_open("rerun", str(e))

    def _open_foxglove(self, v: Mapping[str, Any], model: Any, dm: Any, rate_hz: int) -> None:
        """The live view's spec (None: off); a warning if it is served beyond loopback."""
        try:
            self.foxglove = foxglove_spec(
                v,
                dm.output_names,
                model.stations.tolist(),
                n_inputs=self._n_in,
                rate_hz=float(rate_hz),
            )
        except ValueError as e:
            self._failed_at_open("foxglove", str(e))
        if self.foxglove is not None and beyond_loopback(self.foxglove["host"]):
            self._log_warning(
                f"foxglove.host {self.foxglove['host']!r}: the live view is served beyond this "
                "machine's loopback, to anyone who can reach that address (the Foxglove WebSocket "
                "protocol has no authentication)"
            )

    def _start_process(self, n_outputs: int, comfort_kw: dict[str, Any] | None) -> None:
        """The output process (started now: its ~2 s of imports overlap the rest of the
        node's start), else the same outputs opened here for the fallback worker thread."""
        try:
            self.process = OutputProcess(
                n_outputs,
                self._n_in,
                record=self.record,
                rerun=self.rerun,
                comfort=comfort_kw,
                foxglove=self.foxglove,
            )
            self.process.on_sink_error = self.failed
        except OSError as e:
            # e.g. RLIMIT_FSIZE below the ring's size, or no fork/exec allowed: same outputs,
            # written by a thread of this process (more GIL contention with the stepping)
            self._log_warning(
                f"output process unavailable ({e}); MCAP / rerun are "
                "written by a thread of this process"
            )
            self._sinks, self._closers = open_sinks(self.record, self.rerun, self._failed_at_open)
            open_foxglove(self.foxglove, self._sinks, self._closers, self._failed_at_open)

    @property
    def child_meters_comfort(self) -> bool:
        """True if the child process meters comfort (the node then publishes its snapshot)."""
        return self._comfort and self.process is not None

    def start(
        self,
        u0: np.ndarray,
        y0: np.ndarray,
        publish_comfort: Callable[[np.ndarray], Any] | None,
        on_worker_start: Callable[[], Any] | None = None,
        t0_ns: int | None = 0,
    ) -> None:
        """Before the first step: start the fallback worker if needed and put step 0 (stamped
        ``t0_ns`` on the node's ROS clock, the initial equilibrium, so that an offline replay
        from static equilibrium reproduces the recording exactly).  ``publish_comfort(values)``
        publishes a fallback comfort snapshot ``[a_w, MTVV, VDV]`` every ``comfort.rate_hz``.

        ``t0_ns=None``: step 0 is put later by :meth:`put_first`, once its stamp is known (the
        node fixes its first deadline after this start-up work, so that none of it makes the
        first steps late)."""
        if not self._opened:
            raise RuntimeError("NodeOutputs.start() before open()")
        sinks = dict(self._sinks)
        if self._comfort and self.process is None and publish_comfort is not None:
            sinks["comfort"] = self._comfort_sink(publish_comfort)
        if sinks:
            self.worker = OutputWorker(
                self._ny, sinks, n_inputs=self._n_in, on_thread_start=on_worker_start
            )
            self.worker.on_sink_error = lambda name, msg: self.failed(name, msg, False)
        self.writers = tuple(w for w in (self.process, self.worker) if w is not None)
        self._first = (np.array(u0, dtype=float), np.array(y0, dtype=float))
        if t0_ns is not None:
            self.put_first(t0_ns)
        if self._watched() and self._watch is None:
            self._watch_stop = threading.Event()
            self._watch = threading.Thread(
                target=self._watch_main, daemon=True, name="flexride-outputs-watch"
            )
            self._watch.start()

    def put_first(self, t0_ns: int) -> None:
        """Put step 0 (the ``u0``, ``y0`` given to :meth:`start`) stamped ``t0_ns``, once."""
        first, self._first = self._first, None
        if first is not None:
            for w in self.writers:
                w.put(int(t0_ns), *first)

    def _watched(self) -> dict[str, str]:
        """``{output name: file path}`` of the file outputs still running."""
        out = {}
        if self.record is not None and "record" not in self.errors:
            out["record"] = str(self.record["path"])
        if self.rerun is not None and self.rerun["mode"] == "save" and "rerun" not in self.errors:
            out["rerun"] = str(self.rerun["path"])
        return out

    def _watch_main(self) -> None:
        """Every WATCH_PERIOD_S: a full file system or a reached size limit under a running
        file output fails that output now (its writer may only notice at close)."""
        while not self._watch_stop.wait(WATCH_PERIOD_S):
            for name, path in self._watched().items():
                why = file_system_problem(path)
                if why is not None:
                    self.failed(name, why)

    def _comfort_sink(
        self, publish: Callable[[np.ndarray], Any]
    ) -> Callable[[int, list, np.ndarray], None]:
        self.meter = rc = RunningComfort(float(self._rate_hz), "Wk")
        i_acc = self._i_acc
        every = max(1, int(round(self._rate_hz / float(self._v["comfort.rate_hz"]))))
        vals = np.zeros(3)
        steps = [0]  # t_ns is a ROS-clock stamp: count the steps instead

        def comfort_sink(t_ns: int, u: list, y: np.ndarray) -> None:
            rc.update(y.item(i_acc))
            k = steps[0]
            steps[0] = k + 1
            if k % every == 0:
                vals[0], vals[1], vals[2] = rc.a_w, rc.mtvv, rc.vdv
                publish(vals)

        return comfort_sink

    def comfort_now(self) -> tuple[float, float, float] | None:
        """``(a_w, MTVV, VDV)`` of accel_cg so far (m/s^2, m/s^2, m/s^1.75), or None."""
        if self.meter is not None:
            return (self.meter.a_w, self.meter.mtvv, self.meter.vdv)
        if self.process is not None:
            return self.process.comfort()
        return None

    @property
    def backlog(self) -> int | None:
        """Steps queued to the child and not yet written (None without a child)."""
        return self.process.backlog if self.process is not None else None

    def child_cpu_s(self) -> float:
        """CPU time of the output child process (s; still known after it has finished)."""
        return self.process.child_cpu_s if self.process is not None else 0.0

    def _failed_at_open(self, name: str, message: str) -> None:
        v = self._v
        if name == "record":
            self.errors["record"] = message
            where = "" if message.startswith("record.path") else "record.path: "
            self._log_error(f"{where}{message}; recording is disabled, stepping continues")
        elif name == "foxglove":
            self.errors["foxglove"] = message
            self._log_error(f"{message}; the Foxglove live view is disabled, stepping continues")
            return
        else:
            self.errors["rerun"] = f"rerun.mode = {v['rerun.mode']}: {message}"
            self._log_error(
                f"rerun.mode = {v['rerun.mode']}: {message}; rerun is disabled, stepping continues"
            )
        path = v["record.path"] if name == "record" else v["rerun.path"]
        if path in self.files:
            self.files.remove(path)
            self.failed_files[path] = message

    def failed(self, name: str, message: str, at_open: bool = False) -> None:
        """An output failed (reader / worker thread): disable it, report, go on."""
        if at_open:
            self._failed_at_open(name, message)
            return
        v = self._v
        if name in self.errors:  # said once (the watch thread and the writer may both see it)
            return
        what = {
            "record": f"MCAP recording {v['record.path']!r}",
            "rerun": f"rerun ({v['rerun.mode']})",
            "comfort": "comfort metrics",
            "foxglove": "Foxglove live view",
        }[name]
        self.errors[name] = message
        path = {"record": v["record.path"], "rerun": v["rerun.path"]}.get(name)
        if path in self.files:
            self.files.remove(path)
            self.failed_files[path] = message
        self._log_error(f"{what} failed and is disabled, stepping continues: {message}")

    def close(self) -> str:
        """Drain and finish every output, then verify each file of :attr:`files` (a file
        that fails is moved to :attr:`failed_files`); the first error of the run followed by
        every failed verification ('' if none)."""
        if self._watch is not None:
            self._watch_stop.set()
            self._watch.join(timeout=5.0)
        error = ""
        for w in (self.worker, self.process):
            if w is not None:
                w.close()
                if w.error:
                    error = error or f"recording: {w.error}"
                if w.backlog and not w.error:
                    error = error or f"recording: {w.backlog} steps not written"
        for name, close in self._closers.items():
            try:
                close()
            except Exception as e:
                error = error or f"{name}: {e}"
        if self.process is not None:
            for name, msg in self.process.closed_report.get("errors", {}).items():
                error = error or f"{name}: {msg}"
        for name, msg in dict(self.errors).items():
            error = error or f"{name} disabled: {msg}"
        self._verify_files()
        failed = [f"{p} failed: {why}" for p, why in self.failed_files.items()]
        return "; ".join(([error] if error else []) + failed)

    def _expected_counts(self) -> dict[str, int] | None:
        """``{topic: messages}`` the output child says it wrote into the MCAP (None: not known,
        e.g. the in-process fallback)."""
        rep = self.process.closed_report if self.process is not None else {}
        if not rep or self.record is None or "topic_names" not in self.record:
            return None
        rows, messages = int(rep.get("consumed", 0)), dict(rep.get("messages") or {})
        return {
            name: (int(messages.get(key, 0)) if key in MESSAGE_TOPICS else rows)
            for key, name in self.record["topic_names"].items()
        }

    def _verify_files(self) -> None:
        v = self._v
        for path in list(self.files):
            if path == v["record.path"] and self.record is not None:
                why = verify_record(str(self.record["path"]), self._expected_counts())
            elif path == v["rerun.path"] and self.rerun is not None:
                why = verify_rrd(str(self.rerun["path"]))
            else:
                continue
            if why is not None:
                self.files.remove(path)
                self.failed_files[path] = why
                self._log_error(f"{path}: not a finished file: {why}")
