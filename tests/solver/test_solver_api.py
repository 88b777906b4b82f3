"""The uniform solver API: a RideModel is accepted wherever (system, outputs) is, with equal
results; short reprs; one named-column lookup with a clear KeyError; BatchResult.to_pandas;
one natural-frequency routine whose three methods agree where they describe the same body."""

from __future__ import annotations

import numpy as np
import pytest
from support import WHEELS

from flexride_ros.config import load_preset
from flexride_ros.solver import (
    DiscreteModel,
    RideModel,
    RideStateSpace,
    RoadTable,
    Stepper,
    analysis,
    build_model,
    discretize,
    frf,
    impulse_response,
    natural_frequencies,
    params_from_mapping,
    rigid_frequencies,
    simulate_batch,
    sine_response,
    state_space,
)

DT = 1e-3


@pytest.fixture(scope="module")
def big() -> RideModel:
    """A large model: 20 bending modes, wheels, actuators, seats, many stations."""
    return build_model(
        params_from_mapping(
            {
                **WHEELS,
                "actuators.enabled": True,
                "model.flexible_modes": 20,
                "output.seats": [0.5, 1.0, 2.0, 3.0],
                "output.stations": list(np.linspace(0.0, 4.25, 31)),
            }
        )
    )


def _road(n=400, m=2, seed=0):
    u = np.cumsum(np.random.default_rng(seed).normal(size=(n, m)), axis=0) * 1e-3
    u[0] = 0.0
    return u


# ---- reprs ------------------------------------------------------------------------------


def test_reprs_are_one_short_line_for_any_model_size(model, big):
    for m in (model, big):
        dm = m.discretize(DT)
        res = simulate_batch(dm, _road(m=dm.n_inputs))
        objs = (
            m,
            m.system,
            m.outputs,
            dm,
            res,
            state_space(m),
            state_space(m, velocity_inputs=True),
        )
        for obj in objs:
            r = repr(obj)
            assert "\n" not in r and len(r) <= 240, (type(obj).__name__, len(r), r)
            assert r.startswith(type(obj).__name__ + "(")
    r = repr(big.discretize(DT))
    assert "dt=0.001 s" in r and f"outputs={len(big.outputs.names)} [bounce, pitch" in r
    assert (
        f"states={2 * big.system.n_dof}" in r
        and "inputs=[front, rear, force_front, force_rear]" in r
    )
    r = repr(simulate_batch(model.discretize(DT), _road(10)))
    assert "samples=10" in r and "dt=0.001 s" in r and "t=0..0.009 s" in r and "method=" in r


# ---- RideModel accepted everywhere --------------------------------------------------------


def test_discretize_accepts_the_model_and_the_pair_with_equal_results(model):
    ref = discretize(model.system, model.outputs, DT)
    for dm in (
        discretize(model, DT),
        discretize(model, dt=DT),
        model.discretize(DT),
        discretize((model.system, model.outputs), DT),
        discretize(system=model.system, outputs=model.outputs, dt=DT),
    ):
        assert isinstance(dm, DiscreteModel)
        for k in ("Phi", "G0", "G1", "B1", "Cz", "D", "Ds", "Dd", "A", "B"):
            np.testing.assert_array_equal(getattr(dm, k), getattr(ref, k))
        assert dm.output_names == ref.output_names and dm.dt == DT


def test_analyses_accept_the_model_and_equal_the_pair_form(model):
    w = np.linspace(1.0, 300.0, 50)
    kw = dict(input="both", wheelbase_m=model.wheelbase, speed_mps=10.0)
    a, b = frf(model, w, **kw), frf(model.system, model.outputs, w, **kw)
    np.testing.assert_array_equal(a.H, b.H)
    # the model supplies its own wheelbase for the rear delay
    np.testing.assert_array_equal(frf(model, w, input="both", speed_mps=10.0).H, a.H)
    a, b = impulse_response(model, 0.5, DT), impulse_response(model.system, model.outputs, 0.5, DT)
    np.testing.assert_array_equal(a.y, b.y)
    a = sine_response(model, 0.01, 6.0, 6.0, DT)
    b = sine_response(model.system, model.outputs, 0.01, 6.0, 6.0, DT)
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(natural_frequencies(model), natural_frequencies(model.system))
    np.testing.assert_array_equal(
        natural_frequencies(model), natural_frequencies((model.system, model.outputs))
    )
    a, b = state_space(model), state_space(system=model.system, outputs=model.outputs)
    c = state_space(model.system, model.outputs)
    for k in ("A", "B", "C", "D", "E", "B1"):
        np.testing.assert_array_equal(a[k], b[k])
        np.testing.assert_array_equal(a[k], c[k])


def test_wrong_model_arguments_raise_type_error_naming_the_system(model):
    with pytest.raises(TypeError, match="RideModel"):
        discretize("not a model", DT)
    with pytest.raises(TypeError, match="OutputMap is missing"):
        frf(model.system, omega_rad_s=[1.0])
    with pytest.raises(TypeError, match="outputs must be an OutputMap, got list"):
        frf(model.system, [1.0, 2.0])
    with pytest.raises(TypeError, match="RideModel"):
        discretize("not a system", model.outputs, DT)


def test_state_space_keeps_item_access_and_is_a_named_result(model):
    ss = state_space(model)
    assert isinstance(ss, RideStateSpace)
    assert ss["A"] is ss.A and ss["output_names"] == model.outputs.names
    assert list(ss.keys())[:2] == ["format", "convention"] and dict(ss.items())["E"] is ss.E
    with pytest.raises(KeyError, match="known: format, convention, A"):
        ss["F"]
    with pytest.raises(AttributeError):
        ss.A = None  # frozen


# ---- named columns -----------------------------------------------------------------------


def test_one_named_column_lookup_everywhere(model):
    dm = model.discretize(DT)
    res = simulate_batch(dm, _road())
    st = Stepper(dm)
    y = np.array(st.step(0.01, 0.0))
    fr = frf(model, [1.0, 10.0])
    imp = impulse_response(model, 0.1, DT)
    table = RoadTable(np.arange(3.0), np.ones(3), np.zeros(3))
    i = model.outputs.names.index("pitch")
    for obj in (model.outputs, dm, res, st, fr, imp):
        assert obj.index("pitch") == i and "pitch" in obj and "nope" not in obj
        with pytest.raises(
            KeyError, match=r"unknown output 'nope'; known: bounce, pitch, bounce_velocity"
        ):
            obj.index("nope")
    np.testing.assert_array_equal(res["pitch"], res.outputs[:, i])
    assert res.get("pitch").base is not None  # a view, not a copy
    np.testing.assert_array_equal(fr["pitch"], fr.H[:, i])
    np.testing.assert_array_equal(imp["pitch"], imp.y[:, i])
    assert st.get("pitch") == y[i]
    np.testing.assert_array_equal(table["front"], np.ones(3))
    with pytest.raises(KeyError, match="unknown road column 'left'; known: time, front, rear"):
        table["left"]
    with pytest.raises(KeyError, match="unknown output"):
        res["nope"]


def test_to_pandas(model):
    pd = pytest.importorskip("pandas")
    res = simulate_batch(model.discretize(DT), _road(), t0=2.0)
    df = res.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == list(res.names)
    assert df.index.name == "time_s"
    np.testing.assert_array_equal(df.index.to_numpy(), res.time)
    np.testing.assert_array_equal(df.to_numpy(), res.outputs)
    assert (
        df.attrs["units"]["accel_cg"] == "m/s^2"
        or df.attrs["units"]["accel_cg"] == res.units[res.index("accel_cg")]
    )
    df.iloc[0, 0] = 99.0  # the frame owns its data
    assert res.outputs[0, 0] != 99.0


# ---- natural frequencies -----------------------------------------------------------------


def test_natural_frequencies_three_methods_agree(model):
    w_sys = natural_frequencies(model)  # Ritz upper bounds of the exact ones
    w_an = natural_frequencies(model, "analytical", 4)
    w_fem = natural_frequencies(model, "fem", 4, elements=200)
    w_par = natural_frequencies(model.params, "analytical", 4)
    np.testing.assert_array_equal(w_an, w_par)
    # FEM vs determinant roots: converged Hermite beam, 200 elements (model.md §6): < 1e-7
    np.testing.assert_allclose(w_fem, w_an, rtol=1e-7)
    # the 2-bending-mode coupled model: bending modes exact (they are its basis), rigid-like
    # modes slightly stiff (the chordless basis misses their bending content): within 0.02 %
    assert np.all(w_sys >= w_an * (1 - 1e-12)) and np.all(w_sys <= w_an * (1 + 2e-4))
    with pytest.raises(ValueError, match="only 4 modes"):
        natural_frequencies(model, "system", 5)
    with pytest.raises(ValueError, match="method must be one of"):
        natural_frequencies(model, "eig")


def test_rigid_closed_form_uses_the_models_own_body():
    """Offset springs and an off-centre CG: the closed form on the model's mass, inertia and
    spring positions equals the eigenvalues of its matrices (two independent computations)."""
    p = params_from_mapping(
        {
            "model.type": "rigid",
            "vehicle.cg_position": 1.9,
            "vehicle.pitch_inertia": 1700.0,
            "suspension.front.position": 0.3,
            "suspension.rear.position": 0.4,
        }
    )
    m = build_model(p)
    w = natural_frequencies(m, "analytical")
    x1, x2 = 0.3, p.vehicle.length - 0.4
    ref = rigid_frequencies(
        p.vehicle.mass,
        1700.0,
        1.9 - x1,
        x2 - 1.9,
        p.suspension.front.stiffness,
        p.suspension.rear.stiffness,
    )
    np.testing.assert_allclose(w, ref, rtol=1e-12)
    np.testing.assert_allclose(w, natural_frequencies(m, "system"), rtol=1e-10)
    with pytest.raises(ValueError, match="rigid"):
        natural_frequencies(m, "fem")


def test_general_chassis_frequencies_fem_not_the_uniform_formula():
    p = params_from_mapping(
        {
            "suspension.front.position": 0.4,
            "suspension.rear.position": 0.5,
            "model.flexible_modes": 6,
            "model.basis": "augmented",
        }
    )
    m = build_model(p)
    with pytest.raises(ValueError, match="uniform beam"):
        natural_frequencies(m, "analytical")
    w_fem = natural_frequencies(m, "fem", 4, elements=120)
    # the augmented Ritz model of the same chassis FEM reproduces its lowest modes closely
    np.testing.assert_allclose(natural_frequencies(m)[:4], w_fem, rtol=1e-4)
    # and it is not the uniform end-spring beam's answer
    assert abs(w_fem[2] / natural_frequencies(load_preset("paper"), "analytical", 3)[2] - 1) > 1e-3


def test_analysis_reexports_the_one_routine():
    from flexride_ros.solver import frequencies

    assert analysis.natural_frequencies is frequencies.natural_frequencies
