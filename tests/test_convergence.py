"""The default model against a full FEM (issue 14) and the truncation-error warning of build_model.

Vehicles come from the seeded family of ``bench/convergence.py`` (its FEM reference is built
there from the physics, independently of build_model's wheel code). Tolerances: relative L2
error 1e-3 in bounce and pitch, 5e-3 in mid-span deflection, on the bump and ISO roads at
1 kHz. The reference FEM here has 48 elements (fast); in the study it differs from 96 elements
by <= 4.3e-4 of the signal (2.5e-4 on r00, 3e-6 on r03), below the margins used: the default
is at <= 0.1 of the tolerance on both vehicles checked, the failing settings at >= 3x.
"""
import warnings

import numpy as np
import pytest

from bench.convergence import (ROADS, TOL, OUTPUTS, fem_reference, params_for, random_vehicles, rel_l2, road,
                               simulate)
from flexride_ros.solver import build_model
from flexride_ros.solver.params import ModelOptions

VEHICLES = {v.name: v for v in random_vehicles(30)}
TOL_VEC = np.array([TOL[o] for o in OUTPUTS])


def _build(vehicle, basis, modes):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = build_model(params_for(vehicle, basis, modes))
    fired = [w for w in caught if "estimated truncation error" in str(w.message)]
    return model, fired


def _worst_error(vehicle, model, elements):
    """Worst (error / tolerance) over the outputs and both roads against the FEM."""
    p = model.params
    sysf, outf = fem_reference(p, elements)
    worst = 0.0
    for i, r in enumerate(ROADS):
        u = road(r, float(p.vehicle.length), seed=i)
        e = rel_l2(simulate(model.system, model.outputs, u), simulate(sysf, outf, u))
        worst = max(worst, float(np.max(e / TOL_VEC)))
    return worst


def test_default_is_the_studied_choice():
    assert (ModelOptions().basis, ModelOptions().flexible_modes) == ("augmented", 16)


@pytest.mark.parametrize("name", ["r00", "r03"])   # soft-ish beam without wheels; with wheels
def test_default_within_tolerance_and_silent(name):
    v = VEHICLES[name]
    model, fired = _build(v, "augmented", 16)
    assert not fired, fired[0].message
    assert _worst_error(v, model, 48) <= 1.0


@pytest.mark.parametrize("name, basis, modes", [
    ("r10", "augmented", 16),      # soft beam on stiff springs, no wheels: 16 modes are not enough
    ("r00", "analytical", 2),      # the old default
])
def test_warning_fires_when_outside_tolerance(name, basis, modes):
    v = VEHICLES[name]
    model, fired = _build(v, basis, modes)
    assert fired, "no truncation-error warning"
    assert "model.flexible_modes" in str(fired[0].message)
    assert _worst_error(v, model, 48) > 1.0      # margin >= 3x: the FEM's 48-element error cannot flip it
