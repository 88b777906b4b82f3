"""The flexride solver: pure numpy/scipy, never imports ROS.

Typical use::

    from flexride_ros.solver import load_preset, build_model, Stepper, simulate_batch, state_space

    model = build_model(load_preset("paper"))
    dm = model.discretize(1e-3)                 # = discretize(model, 1e-3)
    stepper = Stepper(dm)
    y = stepper.step(front_m, rear_m)          # outputs in dm.output_names order
    res = simulate_batch(dm, u)                 # u (N, 2) m; res["bounce"], res.to_pandas()
    ss = state_space(model, velocity_inputs=True)   # proper (A, B, C, D) with road velocity inputs

Every analysis entry point takes the model first: a ``RideModel``, a ``(system, outputs)``
pair, or ``system, outputs`` as two arguments (the older spelling).

Modules: ``params`` (YAML parameters), ``system`` (linear-system types), ``names`` (named
columns), ``beam`` (shared beam helpers), ``analytical``, ``fem``, ``chassis`` and ``rigid``
(physics), ``model`` (the coupled modal model), ``continuous`` (first-order form, output
equations), ``discrete``, ``stepper`` and ``batch`` (exact FOH stepping), ``frequencies``
(natural frequencies), ``analysis`` (FRF, impulse, sine, the paper's method), ``statespace``
(export), ``road`` and ``roadio`` (road inputs and files), ``comfort`` (ISO 2631-1).
"""
from .analysis import frf, impulse_response, paper_per_mode_response, sine_response
from .analytical import beam_frequencies, mode_shapes
from .batch import BatchResult, simulate_batch
from .comfort import RunningComfort, comfort_metrics, weighting_filter, weighting_response
from .discrete import DiscreteModel, discretize
from .fem import fem_frequencies, fem_output_map, fem_system
from .frequencies import natural_frequencies
from .model import RideModel, build_model
from .params import ParamsError, RideParams, load_params, load_preset, params_from_mapping
from .rigid import rigid_frequencies, rigid_system
from .road import RoadConfigError, RoadSource, iso8608_psd, make_road_source
from .roadio import RoadFileError, RoadTable, read_road_file, read_table, resample, write_table
from .statespace import RideStateSpace, export_state_space, state_space
from .stepper import Stepper
from .system import OutputMap, SecondOrderSystem

__all__ = [
    "BatchResult", "DiscreteModel", "OutputMap", "ParamsError", "RideModel", "RideParams",
    "RideStateSpace", "RoadConfigError", "RoadFileError", "RoadSource", "RoadTable",
    "RunningComfort", "SecondOrderSystem", "Stepper", "beam_frequencies", "build_model",
    "comfort_metrics", "discretize", "export_state_space", "fem_frequencies", "fem_output_map",
    "fem_system", "frf", "impulse_response", "iso8608_psd", "load_params", "load_preset",
    "make_road_source", "mode_shapes", "natural_frequencies", "paper_per_mode_response",
    "params_from_mapping", "read_road_file", "read_table", "resample", "rigid_frequencies",
    "rigid_system", "simulate_batch", "sine_response", "state_space", "weighting_filter",
    "weighting_response", "write_table",
]
