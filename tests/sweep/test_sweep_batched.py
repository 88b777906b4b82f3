"""A sweep's batched evaluation against the single-case path.

The cases of a task are evaluated in groups (one model per design point, every road of the
point from one modal decomposition: ``spectral_responses``); each case's metrics must equal
``spectral_response(build_model(params), class, speed)`` to 1e-9 relative, also when the
design changes the chassis and the mode count from one point to the next (so the model
cache and the grouping must notice every change of structure).
"""

from __future__ import annotations

import math
import textwrap

import pytest

from flexride_ros.solver import build_model, params_from_mapping
from flexride_ros.solver.spectral import spectral_response
from flexride_ros.sweep import evaluate_cases, parse_spec
from flexride_ros.sweep.execute import _batches
from flexride_ros.sweep.metrics import METRICS

SPEC = """
    base: paper
    fixed: {wheels.front.mass: 40, wheels.front.tyre_stiffness: 200000,
            wheels.rear.mass: 40, wheels.rear.tyre_stiffness: 200000}
    method: spectral
    design: lhs
    samples: 6
    seed: 3
    parameters:
      suspension.front.damping: {min: 800, max: 6000, log: true}
      suspension.rear.stiffness: {min: 20000, max: 50000}
      vehicle.area_moment: {min: 5.0e-6, max: 5.0e-5, log: true}
      vehicle.mass: {min: 450, max: 800}
      model.flexible_modes: [0, 5]
    road: {classes: [B, C], speeds_mps: [12, 25]}
    metrics: [a_w, accel_cg_rms, susp_travel_rms, tyre_load_rms, deflection_mid_rms]
    """


def _single_case(case, metrics) -> dict[str, float]:
    """The metrics of one case from spectral_response on its own model."""
    model = build_model(params_from_mapping(case.flat, source="case"))
    res = spectral_response(model, road_class=case.road_class, speed_mps=case.speed_mps)
    out = {}
    for name in metrics:
        m = METRICS[name]
        if m.kind == "comfort":
            out[name] = res.a_w
        else:
            out[name] = max(res.rms[o] for o in m.outputs if o in res.rms)
    return out, model


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_batched_cases_equal_the_single_case_path():
    spec = parse_spec(textwrap.dedent(SPEC))
    assert len(spec.cases) == 24
    rows = evaluate_cases([c.task(spec.metrics) for c in spec.cases])
    structures = set()
    for case, row in zip(spec.cases, rows):
        assert row["case_id"] == case.case_id and row["error"] is None, row
        want, model = _single_case(case, spec.metrics)
        structures.add((model.system.n_dof, model.params.model.flexible_modes))
        for name, value in want.items():
            assert math.isclose(row[name], value, rel_tol=1e-9, abs_tol=0.0), (name, row, want)
    # the design changes the structure between points (DOFs, mode count), not only the values
    assert len(structures) >= 2, structures


def test_batches_keep_the_cases_of_a_design_point_together():
    spec = parse_spec(textwrap.dedent(SPEC))
    tasks = [c.task(spec.metrics) for c in spec.cases]  # 4 roads per design point
    for size in (1, 3, 4, 5, 100):
        batches = _batches(tasks, size)
        assert [t for b in batches for t in b] == tasks
        for b in batches:
            flats = [t["flat"] for t in b]
            assert len(b) % 4 == 0 and all(flats[i] == flats[i - i % 4] for i in range(len(b)))
            assert len(b) <= max(size, 4) + 3
