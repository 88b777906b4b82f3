"""The sim node's outputs beside the topics: MCAP recording, rerun, comfort meter (ROS-free).

:class:`NodeOutputs` checks the output paths, starts the output child process
(:class:`~flexride_ros.recording.output_process.OutputProcess`, own interpreter and GIL) or,
if none can be started, runs the same sinks on an in-process
:class:`~flexride_ros.recording.output_worker.OutputWorker` thread.  The stepping thread
puts each step's ``(t_ns, u, y)`` (``t_ns``: the step's stamp on the node's ROS clock) into every object of :attr:`NodeOutputs.writers`
(``put`` never raises).  An output that fails at open or while running is *disabled* and
reported (``log_error``), listed in :attr:`NodeOutputs.errors`, and removed from
:attr:`NodeOutputs.files`; stepping goes on.  Why a child process: docs/measurements.md.
"""
from __future__ import annotations

import os
from typing import Any, Callable, Mapping

import numpy as np

from ..paths import output_path


def selected_record_topics(values: Mapping[str, Any], topics: Mapping[str, Any]) -> list[str]:
    """The keys ``record.topics`` selects among the node's ``topics`` (its default: all of
    them); ValueError naming ``record.topics`` for a name this node does not have."""
    from ..node_params import get as node_param
    default = list(node_param("record.topics").default)
    wanted = list(values.get("record.topics", default))
    if wanted == default:
        return [k for k in wanted if k in topics]
    missing = [k for k in wanted if k not in topics]
    if missing:
        raise ValueError(f"record.topics: {missing[0]!r} is not a topic of this node "
                         f"(valid here: {', '.join(topics)})")
    return wanted


def record_spec(values: Mapping[str, Any], model: Any, dm: Any, actuated: bool, *,
                topics: Mapping[str, tuple[str, Any]] | None = None,
                rate_hz: float | None = None) -> dict[str, Any]:
    """McapRecorder keyword arguments for ``record.path`` (raises ValueError naming it).

    ``record.path`` ending in ``.mcap`` (or naming an existing file) is one MCAP file,
    anything else a rosbag2 bag directory (``bag=True``). ``topics``: ``{key: (fully qualified name, offered QoS or
    None)}`` of every per-step topic this node has (keys of
    :data:`~flexride_ros.node_params.RECORD_TOPICS`; QoS in
    :func:`~flexride_ros.recording.rosbag2.qos_profile` form, None = rosbag2's default).
    ``record.topics`` selects among them: its default records all of them; a name given
    that this node does not have raises ValueError naming ``record.topics``.
    """
    from ..solver.statespace import state_space
    path = output_path(values["record.path"], "record.path")
    bag = not (str(values["record.path"]).lower().endswith(".mcap")
               or (os.path.exists(path) and not os.path.isdir(path)))    # e.g. /dev/full: that file
    kw: dict[str, Any] = {"bag": bag}
    if topics is not None:
        wanted = selected_record_topics(values, topics)
        kw.update(topics=wanted, topic_names={k: topics[k][0] for k in wanted},
                  qos={k: topics[k][1] for k in wanted if topics[k][1] is not None})
    if rate_hz is not None:
        kw["rate_hz"] = float(rate_hz)
    s = model.system
    meta = {
        "flexride.parameters": {k: values[k] for k in sorted(values)},
        "flexride.model": {
            "dt_s": dm.dt, "dof_names": list(s.dof_names),
            "M": s.M.tolist(), "C": s.C.tolist(), "K": s.K.tolist(), "K_in": s.K_in.tolist(),
            "C_in": s.C_in.tolist(), "wheelbase_m": model.wheelbase,
            "stations_m": model.stations.tolist(), "seats_m": model.seats.tolist(),
        },
        # continuous state space for control design (the same as `flexride ss`)
        "flexride.state_space": {k: (a.tolist() if isinstance(a, np.ndarray) else a)
                                 for k, a in state_space(model).items()},
    }
    return dict(path=path, output_names=list(dm.output_names),
                dof_names=list(s.dof_names), station_positions=model.stations.tolist(),
                metadata=meta, flush_interval_s=float(values["record.flush_interval"]),
                actuator_topics=actuated, **kw)


def rerun_spec(values: Mapping[str, Any], model: Any, dm: Any) -> dict[str, Any]:
    """RerunStreamer keyword arguments for ``rerun.*`` (raises ValueError naming rerun.path)."""
    mode = values["rerun.mode"]
    path = output_path(values["rerun.path"], "rerun.path") if mode == "save" else values["rerun.path"]
    return dict(mode=mode, path=path, url=values["rerun.url"], rate_hz=float(values["rerun.rate_hz"]),
                output_names=list(dm.output_names), stations_m=model.stations.tolist(),
                length_m=model.wheelbase, exaggeration=float(values["marker.exaggeration"]),
                n_inputs=int(dm.n_inputs), comfort_fs_hz=1.0 / float(dm.dt))


class NodeOutputs:
    """MCAP / rerun / comfort of one node run (see the module docstring).

    ``values``: the node's parameters; ``comfort``: meter ``accel_cg`` (``comfort.rate_hz`` > 0);
    ``record_topics``: the node's per-step topics for :func:`record_spec` (None: the
    recorder's own relative names and default QoS);
    ``log_error`` / ``log_warning``: one-line reports (called from any thread).
    """

    def __init__(self, values: Mapping[str, Any], model: Any, dm: Any, *, n_inputs: int, actuated: bool,
                 rate_hz: int, comfort: bool, log_error: Callable[[str], Any],
                 log_warning: Callable[[str], Any],
                 record_topics: Mapping[str, tuple[str, Any]] | None = None) -> None:
        self._v = values
        self._n_in = int(n_inputs)
        self._ny = dm.n_outputs
        self._rate_hz = int(rate_hz)
        self._i_acc = dm.output_names.index("accel_cg")
        self._log_error, self._log_warning = log_error, log_warning
        self.files: list[str] = []
        self.errors: dict[str, str] = {}
        self.record: dict[str, Any] | None = None
        self.rerun: dict[str, Any] | None = None
        self.process: Any = None              # recording.output_process.OutputProcess
        self.worker: Any = None               # recording.output_worker.OutputWorker (fallback)
        self.meter: Any = None                # solver.comfort.RunningComfort (fallback)
        self.writers: tuple[Any, ...] = ()    # what each step is put into
        self._sinks: dict[str, Callable] = {}
        self._closers: dict[str, Callable] = {}
        self._comfort = comfort
        v = values
        if v["record.path"]:
            try:
                self.record = record_spec(v, model, dm, actuated, topics=record_topics, rate_hz=rate_hz)
                self.files.append(v["record.path"])
            except (OSError, ValueError) as e:
                self._failed_at_open("record", str(e))
        if v["rerun.mode"] != "off":
            try:
                self.rerun = rerun_spec(v, model, dm)
                if v["rerun.mode"] == "save":
                    self.files.append(v["rerun.path"])
            except (OSError, ValueError) as e:
                self._failed_at_open("rerun", str(e))
        from ..recording.foxglove_live import foxglove_spec
        self.foxglove: dict[str, Any] | None = None
        try:
            self.foxglove = foxglove_spec(v, dm.output_names, model.stations.tolist(),
                                          n_inputs=self._n_in, rate_hz=float(rate_hz))
        except ValueError as e:
            self._failed_at_open("foxglove", str(e))
        comfort_kw = {"fs_hz": float(rate_hz), "index": self._i_acc} if comfort else None
        if self.record or self.rerun or comfort_kw or self.foxglove:
            from ..recording.output_process import OutputProcess, open_sinks
            try:
                # started now: its ~2 s of imports overlap the rest of the node's start
                self.process = OutputProcess(dm.n_outputs, self._n_in, record=self.record,
                                             rerun=self.rerun, comfort=comfort_kw, foxglove=self.foxglove)
                self.process.on_sink_error = self.failed
            except OSError as e:
                # e.g. RLIMIT_FSIZE below the ring's size, or no fork/exec allowed: same outputs,
                # written by a thread of this process (more GIL contention with the stepping)
                log_warning(f"output process unavailable ({e}); MCAP / rerun are "
                            "written by a thread of this process")
                self._sinks, self._closers = open_sinks(self.record, self.rerun, self._failed_at_open)
                from ..recording.foxglove_live import open_foxglove
                open_foxglove(self.foxglove, self._sinks, self._closers, self._failed_at_open)

    @property
    def child_meters_comfort(self) -> bool:
        """True if the child process meters comfort (the node then publishes its snapshot)."""
        return self._comfort and self.process is not None

    def start(self, u0: np.ndarray, y0: np.ndarray, publish_comfort: Callable[[np.ndarray], Any] | None,
              on_worker_start: Callable[[], Any] | None = None, t0_ns: int = 0) -> None:
        """Before the first step: start the fallback worker if needed and put step 0 (stamped
        ``t0_ns`` on the node's ROS clock, the initial equilibrium, so that an offline replay
        from static equilibrium reproduces the recording exactly).  ``publish_comfort(values)`` publishes a fallback comfort
        snapshot ``[a_w, MTVV, VDV]`` every ``comfort.rate_hz``."""
        sinks = dict(self._sinks)
        if self._comfort and self.process is None and publish_comfort is not None:
            sinks["comfort"] = self._comfort_sink(publish_comfort)
        if sinks:
            from ..recording.output_worker import OutputWorker
            self.worker = OutputWorker(self._ny, sinks, n_inputs=self._n_in, on_thread_start=on_worker_start)
            self.worker.on_sink_error = lambda name, msg: self.failed(name, msg, False)
        self.writers = tuple(w for w in (self.process, self.worker) if w is not None)
        for w in self.writers:
            w.put(int(t0_ns), u0, y0)

    def _comfort_sink(self, publish: Callable[[np.ndarray], Any]) -> Callable[[int, list, np.ndarray], None]:
        from ..solver.comfort import RunningComfort
        self.meter = rc = RunningComfort(float(self._rate_hz), "Wk")
        i_acc = self._i_acc
        every = max(1, int(round(self._rate_hz / float(self._v["comfort.rate_hz"]))))
        vals = np.zeros(3)
        steps = [0]          # t_ns is a ROS-clock stamp: count the steps instead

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
            self._log_error(f"record.path: {message}; recording is disabled, stepping continues")
        elif name == "foxglove":
            self.errors["foxglove"] = message
            self._log_error(f"{message}; the Foxglove live view is disabled, stepping continues")
            return
        else:
            self.errors["rerun"] = f"rerun.mode = {v['rerun.mode']}: {message}"
            self._log_error(f"rerun.mode = {v['rerun.mode']}: {message}; rerun is disabled, stepping continues")
        path = v["record.path"] if name == "record" else v["rerun.path"]
        if path in self.files:
            self.files.remove(path)

    def failed(self, name: str, message: str, at_open: bool = False) -> None:
        """An output failed (reader / worker thread): disable it, report, go on."""
        if at_open:
            self._failed_at_open(name, message)
            return
        v = self._v
        what = {"record": f"MCAP recording {v['record.path']!r}",
                "rerun": f"rerun ({v['rerun.mode']})", "comfort": "comfort metrics",
                "foxglove": "Foxglove live view"}[name]
        self.errors[name] = message
        if name == "record" and v["record.path"] in self.files:
            self.files.remove(v["record.path"])
        self._log_error(f"{what} failed and is disabled, stepping continues: {message}")

    def close(self) -> str:
        """Drain and finish every output; the first error of the run ('' if none)."""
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
        return error
