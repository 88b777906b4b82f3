"""The sim node's parameter validation and model (re)build (flexride_ros.runtime.sim_config)
and its outputs' specs (flexride_ros.runtime.outputs); no ROS."""

from __future__ import annotations

import numpy as np
import pytest

from flexride_ros.config import node_params
from flexride_ros.runtime import sim_config
from flexride_ros.runtime.outputs import NodeOutputs
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import params_from_mapping, params_to_flat


def _values(**kw):
    v = dict(params_to_flat(params_from_mapping({})))
    v.update(node_params.defaults("sim"))
    v.update(kw)
    return v


def test_validate_names_each_bad_parameter():
    assert sim_config.validate(_values()) == []
    r = sim_config.validate(_values(**{"marker.frame_id": "/map", "road.speed": 0.0}))
    assert any("marker.frame_id" in x for x in r) and any("road.speed" in x for x in r)
    r = sim_config.validate(_values(**{"output.stations": ["a"]}))
    assert r == ["parameters: output.stations: expected a number, got 'a'"]
    r = sim_config.validate(_values(**{"vehicle.mass": -1.0}))
    assert len(r) == 1 and "vehicle.mass" in r[0]


def test_build_equals_the_solver_and_rebuild_refuses_a_size_change():
    v = _values()
    _, model, dm = sim_config.build(v, 1e-3)
    ref = discretize(
        *(lambda m: (m.system, m.outputs))(build_model(params_from_mapping({}))), 1e-3
    )
    np.testing.assert_array_equal(dm.Phi, ref.Phi)
    softer = _values(**{"suspension.front.damping": 0.5 * v["suspension.front.damping"]})
    m2, dm2 = sim_config.rebuild(softer, 1e-3, dm)
    assert dm2.n_state == dm.n_state and not np.array_equal(dm2.Phi, dm.Phi)
    n = model.params.model.flexible_modes  # the automatic count built
    with pytest.raises(ValueError, match="alters the model size; restart"):
        sim_config.rebuild(_values(**{"model.flexible_modes": n + 1}), 1e-3, dm)


def test_rebuild_keeps_the_running_automatic_count_and_warns_through_the_callback():
    """r02 of the study family: tripled dampers move a fresh automatic choice (9 -> 12 modes);
    a running node keeps its count (the state size), and the warnings reach ``warn``."""
    from bench.convergence import random_vehicles

    flat = {
        **{x.name: x for x in random_vehicles(30)}["r02"].flat,
        "output.stations": [],
        "output.seats": [],
    }
    _, model, dm = sim_config.build(_values(**flat), 1e-3)
    n = model.params.model.flexible_modes
    damped = _values(
        **{
            **flat,
            "suspension.front.damping": 3 * flat["suspension.front.damping"],
            "suspension.rear.damping": 3 * flat["suspension.rear.damping"],
        }
    )
    assert sim_config.build(damped, 1e-3)[1].params.model.flexible_modes != n
    m2, dm2 = sim_config.rebuild(damped, 1e-3, dm, n)
    assert m2.params.model.flexible_modes == n and dm2.n_state == dm.n_state
    said: list[str] = []
    sim_config.rebuild(
        _values(**{**flat, "model.flexible_modes": 2}),
        1e-3,
        sim_config.build(_values(**{**flat, "model.flexible_modes": 2}), 1e-3)[2],
        None,
        said.append,
    )
    assert len(said) == 1 and "estimated truncation error" in said[0]


def test_node_outputs_refuse_a_directory_and_start_nothing_when_all_are_off(tmp_path):
    v = _values(**{"record.path": str(tmp_path), "rerun.mode": "off"})
    _, model, dm = sim_config.build(v, 1e-3)
    errors = []
    out = NodeOutputs(
        v,
        model,
        dm,
        n_inputs=2,
        actuated=False,
        rate_hz=1000,
        comfort=False,
        log_error=errors.append,
        log_warning=errors.append,
    ).open()
    assert (
        out.process is None
        and out.files == []
        and "bag directory already exists" in out.errors["record"]
    )
    assert (
        len(errors) == 1
        and errors[0].startswith("record.path = ")
        and "recording is disabled" in errors[0]
    )
    out.start(np.zeros(2), np.zeros(dm.n_outputs), None)
    assert out.writers == () and out.comfort_now() is None and out.backlog is None
    assert out.close() == f"record disabled: {out.errors['record']}"


@pytest.mark.parametrize(
    "url,warned",
    [
        ("rerun+http://0.0.0.0:0/proxy", True),
        ("rerun+http://192.0.2.7:0/proxy", True),
        ("rerun+http://127.0.0.1:0/proxy", False),
        ("rerun+http://localhost:0/proxy", False),
    ],
)
def test_rerun_serve_says_when_the_host_it_was_given_is_not_used(url, warned):
    """rerun.mode serve binds the loopback only: a wider host in rerun.url is said, not used."""
    v = _values(**{"record.path": "", "rerun.mode": "serve", "rerun.url": url})
    _, model, dm = sim_config.build(v, 1e-3)
    warnings: list[str] = []
    out = NodeOutputs(
        v,
        model,
        dm,
        n_inputs=2,
        actuated=False,
        rate_hz=1000,
        comfort=False,
        log_error=warnings.append,
        log_warning=warnings.append,
    ).open()
    try:
        said = [w for w in warnings if "is not used" in w]
        assert bool(said) == warned, warnings
        if warned:
            assert said[0].startswith(
                f"rerun.url {url!r}: rerun.mode 'serve' binds 127.0.0.1 only"
            )
    finally:
        out.close()
