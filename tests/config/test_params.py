"""Parameter loading and validation: one YAML for node and CLI, clear errors."""

import textwrap

import pytest

from flexride_ros.config import load_params, load_preset
from flexride_ros.solver.params import (
    PRESETS,
    ParamsError,
    RideParams,
    params_from_mapping,
    params_to_flat,
    station_positions,
)


def write(tmp_path, text, name="p.yaml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_ros_params_file_and_plain_mapping_agree(tmp_path):
    ros = write(
        tmp_path,
        """
        flexride_sim:
          ros__parameters:
            vehicle: {mass: 500.0, length: 3.0}
            suspension.front.stiffness: 30000.0
            rate_hz: 500
        """,
        "ros.yaml",
    )
    plain = write(
        tmp_path,
        """
        vehicle.mass: 500
        vehicle:
          length: 3
        suspension: {front: {stiffness: 3.0e4}}
        """,
        "plain.yaml",
    )
    a = load_params(ros, allowed_extra=["rate_hz"])
    b = load_params(plain)
    assert a == b
    assert a.vehicle.mass == 500.0 and a.vehicle.length == 3.0
    assert a.suspension.front.stiffness == 30000.0


def test_exponent_without_dot_is_a_number(tmp_path):
    # PyYAML reads 4e-06 as a string; it must still be accepted as a number.
    p = write(tmp_path, "vehicle:\n  area_moment: 4e-06\n")
    assert load_params(p).vehicle.area_moment == pytest.approx(4e-6, rel=0, abs=0)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("vehicle:\n  mas: 3.0\n", "did you mean 'vehicle.mass'"),
        ("vehicle:\n  mass: -1.0\n", "vehicle.mass: must be > 0"),
        ("vehicle:\n  length: 0\n", "vehicle.length: must be > 0"),
        ("vehicle:\n  youngs_modulus: 0.0\n", "vehicle.youngs_modulus"),
        ("vehicle:\n  area_moment: -2.0e-5\n", "vehicle.area_moment"),
        ("vehicle:\n  density: 0\n", "vehicle.density"),
        ("suspension:\n  rear:\n    stiffness: 0\n", "suspension.rear.stiffness: must be > 0"),
        ("suspension:\n  front:\n    damping: -5\n", "suspension.front.damping: must be >= 0"),
        ("vehicle:\n  mass: heavy\n", "vehicle.mass: expected a number, got 'heavy'"),
        ("vehicle:\n  mass: true\n", "vehicle.mass: expected a number"),
        ("model:\n  flexible_modes: -1\n", "model.flexible_modes: must be >= 0"),
        (
            "model:\n  basis: analytical\n",
            "model.basis: model.basis analytical needs model.flexible_modes set",
        ),
        ("model:\n  flexible_modes: 99\n", "model.flexible_modes: must be >= 0 and <= 38"),
        ("model:\n  flexible_modes: 2.5\n", "model.flexible_modes: expected an integer"),
        ("model:\n  type: flexibel\n", "did you mean 'flexible'"),
        ("output:\n  stations: [0.0, 9.0]\n", "output.stations: 9 m lies outside"),
        ("vehicle:\n  mass: .nan\n", "vehicle.mass: must be finite"),
    ],
)
def test_bad_values_name_key_file_and_line(tmp_path, text, needle):
    p = write(tmp_path, text)
    with pytest.raises(ParamsError) as err:
        load_params(p)
    msg = str(err.value)
    assert needle in msg
    assert str(p) in msg
    assert f"{p}:" in msg and "\n" not in msg


def test_error_line_number_points_at_key(tmp_path):
    p = write(tmp_path, "vehicle:\n  mass: 3.0\n  lenght: 2.0\n")
    with pytest.raises(ParamsError, match=r"p\.yaml:3: unknown parameter 'vehicle\.lenght'"):
        load_params(p)


def test_malformed_yaml_names_line(tmp_path):
    p = write(tmp_path, "vehicle:\n  mass: [1, 2\n")
    with pytest.raises(ParamsError, match=r"p\.yaml:\d+: invalid YAML"):
        load_params(p)


def test_missing_file():
    with pytest.raises(ParamsError, match="nope.yaml: cannot read"):
        load_params("nope.yaml")


def test_node_keys_rejected_unless_allowed(tmp_path):
    p = write(tmp_path, "rate_hz: 100\n")
    with pytest.raises(ParamsError, match="unknown parameter 'rate_hz'"):
        load_params(p)
    assert load_params(p, allowed_extra=["rate_hz"]) == RideParams()


def test_flat_roundtrip_and_defaults():
    params = load_preset("paper")
    again = params_from_mapping(params_to_flat(params))
    # stations become explicit in the flat form; everything else round-trips exactly
    assert again.vehicle == params.vehicle and again.suspension == params.suspension
    assert again.model == params.model
    assert station_positions(again) == station_positions(params)
    st = station_positions(params)
    assert len(st) == 11 and st[0] == 0.0 and st[-1] == params.vehicle.length
    assert st[5] == pytest.approx(params.vehicle.length / 2, abs=1e-15)


def test_presets_load_and_are_labelled():
    for name in PRESETS:
        load_preset(name)
    rigid = load_preset("paper_rigid")
    v = rigid.vehicle
    assert rigid.model.type == "rigid"
    # Table 3's J is the END inertia m L^2 / 3, kept as printed for reproducing the paper
    assert v.pitch_inertia == pytest.approx(v.mass * v.length**2 / 3, rel=1e-5)
    with pytest.raises(ParamsError, match="did you mean 'paper'"):
        load_preset("papr")


@pytest.mark.parametrize("key", ["output.stations", "output.seats"])
def test_output_points_are_bounded(key):
    """200 k stations would be 200 k output rows every step: refused in one line naming the key;
    the bound itself (1000) is accepted."""
    from flexride_ros.solver.params import MAX_OUTPUT_POINTS

    assert params_from_mapping({key: [1.0] * MAX_OUTPUT_POINTS})
    with pytest.raises(ParamsError, match=rf"{key}: 200000 points, at most {MAX_OUTPUT_POINTS}"):
        params_from_mapping({key: [1.0] * 200_000})


def test_params_files_and_presets_are_read_by_config_not_by_the_solver():
    """``load_params`` / ``load_preset`` / ``read_params_file`` are ``flexride_ros.config``'s
    (they know the ROS 2 params-file layout); the solver offers only mappings."""
    import flexride_ros.config as config
    import flexride_ros.solver as solver
    from flexride_ros.config import params_file

    for name in ("load_params", "load_preset", "read_params_file"):
        assert getattr(config, name) is getattr(params_file, name) and name in config.__all__
        assert name not in solver.__all__ and not hasattr(solver, name)
