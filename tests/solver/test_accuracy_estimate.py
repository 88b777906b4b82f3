"""The truncation-error warning of build_model (solver/accuracy.py) on the undamped ``rig`` preset.

The rig has no dampers: an omitted mode excited by a force that steps at every sample rings
forever, so the estimate must not hold the (continuous) spring forces as steps. Reference: the
full FEM of bench/convergence.py on its bump and ISO roads, at 48 elements (fast; on the rig it
differs from 96 elements by 0.24 of the tolerance, while the automatic 8-mode model differs from
the 96-element FEM by 0.12 of it: hence the bound 0.5 below). Expectations: the rig with the
default (automatic) count (config/rig.yaml) is well within the issue-14 tolerances and builds
silently; with 2 modes it is far outside and the warning fires. The soft-beam case the warning must
keep flagging (r10) is in test_convergence.py.
"""

import warnings

import numpy as np
import pytest

from bench.convergence import OUTPUTS, ROADS, TOL, fem_reference, rel_l2, road, simulate
from flexride_ros.config import load_preset
from flexride_ros.solver import build_model, params_from_mapping
from flexride_ros.solver.params import params_to_flat

TOL_VEC = np.array([TOL[o] for o in OUTPUTS])


def _build(modes):
    flat = {**params_to_flat(load_preset("rig")), "model.flexible_modes": modes}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = build_model(params_from_mapping(flat, source="rig"))
    return model, [w for w in caught if "estimated truncation error" in str(w.message)]


@pytest.fixture(scope="module")
def fem():
    """[(road samples, FEM outputs)] for each road, computed once."""
    p = load_preset("rig")
    sysf, outf = fem_reference(p, 48)
    roads = [road(r, float(p.vehicle.length), seed=i) for i, r in enumerate(ROADS)]
    return [(u, simulate(sysf, outf, u)) for u in roads]


def _worst_error(model, fem):
    return max(
        float(np.max(rel_l2(simulate(model.system, model.outputs, u), y) / TOL_VEC))
        for u, y in fem
    )


def test_rig_preset_is_the_default_mode_count_and_silent(fem):
    assert load_preset("rig").model.flexible_modes == 0  # automatic
    model, fired = _build(0)
    assert not fired, fired[0].message
    assert model.params.suspension.front.damping == 0.0 == model.params.suspension.rear.damping
    assert _worst_error(model, fem) < 0.5  # 0.24 against this FEM (module docstring)


def test_rig_with_two_modes_warns_rightly(fem):
    model, fired = _build(2)
    assert fired, "no truncation-error warning"
    assert _worst_error(model, fem) > 10.0  # measured 66x the bounce tolerance


@pytest.mark.parametrize("a0, a1", [(400.0, 0.0), (4e4, 12.0), (3.9e9, 800.0), (2500.0, 100.0)])
def test_foh_filter_equals_the_augmented_exponential(a0, a1):
    """The estimate's closed-form first-order hold of one omitted mode (undamped, light,
    kHz-stiff and critically damped oscillators) against the FOH from one expm of the
    augmented matrix ``[[A dt, B dt, 0], [0, 0, 1], [0, 0, 0]]`` (model.md §7): the same
    response at every frequency. scipy.signal.cont2discrete + ss2tf is less precise here:
    6e-6 on the stiff case."""
    import scipy.linalg
    import scipy.signal

    from flexride_ros.solver.accuracy import DT_S, _foh_filter

    A, B = np.array([[0.0, 1.0], [-a0, -a1]]), np.array([0.0, 0.5])
    aug = np.zeros((4, 4))
    aug[:2, :2], aug[:2, 2], aug[2, 3] = A * DT_S, B * DT_S, 1.0
    E = scipy.linalg.expm(aug)
    Ad, G0, G1 = E[:2, :2], E[:2, 2] - E[:2, 3], E[:2, 3]
    w = np.linspace(0.01, np.pi - 0.01, 200)
    ref = np.array(
        [np.linalg.solve(np.exp(1j * x) * np.eye(2) - Ad, G0 + np.exp(1j * x) * G1)[0] for x in w]
    )
    b, a = _foh_filter(a0, a1, 0.5)
    _, h = scipy.signal.freqz(b, a, w)
    assert np.max(np.abs(h - ref) / np.abs(ref)) < 1e-9


def test_actuated_model_has_the_passive_estimate_and_warns_the_same():
    """Actuator inputs held at zero: the same suspension forces, so the same estimate (to
    rounding) and the same warning as the passive vehicle at a count outside the tolerances."""
    from flexride_ros.solver.accuracy import truncation_error_estimate

    def build(**kw):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            m = build_model(params_from_mapping({"model.flexible_modes": 2, **kw}))
        return truncation_error_estimate(m), [
            w for w in caught if "estimated truncation error" in str(w.message)
        ]

    (passive, w_p), (actuated, w_a) = build(), build(**{"actuators.enabled": True})
    assert passive.keys() == actuated.keys()
    assert all(abs(actuated[k] / passive[k] - 1) < 1e-9 for k in passive), (passive, actuated)
    assert len(w_p) == len(w_a) == 1 and str(w_p[0].message) == str(w_a[0].message)
