"""The default model against a full FEM (issue 14) and the truncation-error warning of build_model.

Vehicles come from the seeded family of ``bench/convergence.py`` (its FEM reference is built
there from the physics, independently of build_model's wheel code). Tolerances: relative L2
error 1e-3 in bounce and pitch, 5e-3 in mid-span deflection, on the bump and ISO roads at
1 kHz. The reference FEM here has 48 elements (fast; 96 on r10, see the test); in the study it
differs from 96 elements by 2.5e-4 on r00 and 3e-6 on r03, below the margins used: the automatic
default is at <= 0.55 of the tolerance on every vehicle of docs/convergence.md (0.26 on r00, 0.06
on r03, 0.53 on r10), the failing settings at >= 3x.
"""

import warnings

import numpy as np
import pytest

from bench.convergence import (
    OUTPUTS,
    ROADS,
    TOL,
    fem_reference,
    params_for,
    random_vehicles,
    rel_l2,
    road,
    simulate,
)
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
    assert (ModelOptions().basis, ModelOptions().flexible_modes) == (
        "augmented",
        0,
    )  # 0: automatic


@pytest.mark.parametrize("name", ["r00", "r03", "r10"])
def test_default_within_tolerance_and_silent(name):
    """The automatic count on a soft-ish beam without wheels, one with wheels, and the stiffest
    spring-to-beam vehicle without wheels (beta 138: no fixed count up to 20 met it)."""
    v = VEHICLES[name]
    model, fired = _build(v, "augmented", 0)
    assert not fired, fired[0].message
    n = model.params.model.flexible_modes
    wheels = 2 if "wheels.front.mass" in v.flat else 0
    assert 8 <= n <= 38 and model.system.n_dof == n + 4 + wheels  # augmented: n + 2 + 2 DOF
    # r10's 48-element FEM is itself 1.3e-3 off its 96-element one (above the bounce tolerance);
    # 96 and 192 elements put the automatic model at the same 0.53 of a tolerance
    assert _worst_error(v, model, 96 if name == "r10" else 48) <= 1.0


def test_automatic_count_where_it_is_defined_and_where_not():
    """8 (the fewest) on a wheeled vehicle whose estimate is tiny (r03); the passive vehicle's
    count with actuator inputs; 16 for a general chassis (offset spring); refused for the plain
    bases (their estimate misses the rigid-like modes' bending); a rigid model ignores it."""
    import dataclasses

    v = VEHICLES["r03"]
    assert _build(v, "augmented", 0)[0].params.model.flexible_modes == 8
    p = params_for(VEHICLES["r02"], "augmented", 0)
    act = dataclasses.replace(p, actuators=dataclasses.replace(p.actuators, enabled=True))
    assert (
        build_model(act).params.model.flexible_modes
        == build_model(p).params.model.flexible_modes
        > 8
    )
    offset = dataclasses.replace(
        p,
        suspension=dataclasses.replace(
            p.suspension, front=dataclasses.replace(p.suspension.front, position=0.2)
        ),
    )
    assert build_model(offset).params.model.flexible_modes == 16
    for basis in ("analytical", "fem"):
        with pytest.raises(
            ValueError, match=f"model.basis {basis} needs model.flexible_modes set"
        ):
            params_for(v, basis, 0)  # a parameter file or mapping
        plain = dataclasses.replace(p, model=dataclasses.replace(p.model, basis=basis))
        with pytest.raises(  # the same rule, written once: the same words
            ValueError, match=f"model.basis: model.basis {basis} needs model.flexible_modes set"
        ):
            build_model(plain)  # RideParams built in code
    rigid = dataclasses.replace(p, model=dataclasses.replace(p.model, type="rigid"))
    assert build_model(rigid).system.n_dof == 2


def test_automatic_count_is_the_fewest_the_estimate_accepts():
    """On r10 the automatic count is one the estimate accepts and the count below it is not
    (the selection runs on a 16-mode probe; the check here on the built models themselves)."""
    from flexride_ros.solver.accuracy import (
        AUTO_MARGIN,
        SAFETY,
        TOLERANCES,
        truncation_error_estimate,
    )

    v = VEHICLES["r10"]
    n = _build(v, "augmented", 0)[0].params.model.flexible_modes
    assert n > 16  # the old fixed default was outside the tolerances here
    for count, accepted in ((n, True), (n - 1, False)):
        est = truncation_error_estimate(_build(v, "augmented", count)[0])
        ok = all(SAFETY * e <= AUTO_MARGIN * TOLERANCES[k] for k, e in est.items())
        assert ok == accepted, (count, est)


@pytest.mark.parametrize(
    "name, basis, modes",
    [
        ("r10", "augmented", 16),  # soft beam on stiff springs, no wheels: 16 modes are not enough
        ("r00", "analytical", 2),  # the old default
    ],
)
def test_warning_fires_when_outside_tolerance(name, basis, modes):
    v = VEHICLES[name]
    model, fired = _build(v, basis, modes)
    assert fired, "no truncation-error warning"
    assert "model.flexible_modes" in str(fired[0].message)
    assert (
        _worst_error(v, model, 48) > 1.0
    )  # margin >= 3x: the FEM's 48-element error cannot flip it
