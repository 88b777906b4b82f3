"""The flexride solver: pure numpy/scipy, never imports ROS.

Typical use::

    from flexride_ros.config import load_preset      # presets and params files: the config layer
    from flexride_ros.solver import build_model, Stepper, simulate_batch, state_space

    model = build_model(load_preset("paper"))
    dm = model.discretize(1e-3)                 # = discretize(model, 1e-3)
    stepper = Stepper(dm)
    y = stepper.step(front_m, rear_m)          # outputs in dm.output_names order
    res = simulate_batch(dm, u)                 # u (N, 2) m; res["bounce"], res.to_pandas()
    ss = state_space(model, velocity_inputs=True)   # proper (A, B, C, D) with road velocity inputs

Every analysis entry point takes the model first: a ``RideModel``, a ``(system, outputs)``
pair, or ``system, outputs`` as two arguments (the older spelling).

Modules: ``params`` (typed parameters, their schema and validation), ``number_text`` (C's
number spellings), ``system`` (linear-system types), ``names`` (named
columns), ``beam`` (shared beam helpers), ``analytical``, ``fem``, ``chassis`` and ``rigid``
(physics), ``model`` (the coupled modal model), ``continuous`` (first-order form, output
equations), ``discrete``, ``stepper`` and ``batch`` (exact FOH stepping), ``frequencies``
(natural frequencies), ``analysis`` (FRF, impulse, sine, the paper's method), ``statespace``
(export), ``road`` and ``roadio`` (road inputs and files), ``comfort`` (ISO 2631-1).
"""

from .lazy_names import lazy_names

#: public name -> the module that defines it; imported on first use (PEP 562), so that
#: ``from flexride_ros.solver.params import ...`` does not load scipy.signal and the rest
_EXPORTS = {
    'BatchResult': 'batch',
    'DiscreteModel': 'discrete',
    'OutputMap': 'system',
    'ParamsError': 'params',
    'RideModel': 'model',
    'RideParams': 'params',
    'RideStateSpace': 'statespace',
    'RoadConfigError': 'road',
    'RoadFileError': 'roadio',
    'RoadSource': 'road',
    'RoadTable': 'roadio',
    'RunningComfort': 'comfort',
    'SecondOrderSystem': 'system',
    'Stepper': 'stepper',
    'beam_frequencies': 'analytical',
    'build_model': 'model',
    'comfort_metrics': 'comfort',
    'discretize': 'discrete',
    'export_state_space': 'statespace',
    'fem_frequencies': 'fem',
    'fem_output_map': 'fem',
    'fem_system': 'fem',
    'frf': 'analysis',
    'impulse_response': 'analysis',
    'iso8608_psd': 'road',
    'make_road_source': 'road',
    'mode_shapes': 'analytical',
    'natural_frequencies': 'frequencies',
    'paper_per_mode_response': 'analysis',
    'params_from_mapping': 'params',
    'read_road_file': 'roadio',
    'read_table': 'roadio',
    'resample': 'roadio',
    'rigid_frequencies': 'rigid',
    'rigid_system': 'rigid',
    'simulate_batch': 'batch',
    'sine_response': 'analysis',
    'state_space': 'statespace',
    'weighting_filter': 'comfort',
    'weighting_response': 'comfort',
    'write_table': 'roadio',
}

__all__ = [
    "BatchResult",
    "DiscreteModel",
    "OutputMap",
    "ParamsError",
    "RideModel",
    "RideParams",
    "RideStateSpace",
    "RoadConfigError",
    "RoadFileError",
    "RoadSource",
    "RoadTable",
    "RunningComfort",
    "SecondOrderSystem",
    "Stepper",
    "beam_frequencies",
    "build_model",
    "comfort_metrics",
    "discretize",
    "export_state_space",
    "fem_frequencies",
    "fem_output_map",
    "fem_system",
    "frf",
    "impulse_response",
    "iso8608_psd",
    "make_road_source",
    "mode_shapes",
    "natural_frequencies",
    "paper_per_mode_response",
    "params_from_mapping",
    "read_road_file",
    "read_table",
    "resample",
    "rigid_frequencies",
    "rigid_system",
    "simulate_batch",
    "sine_response",
    "state_space",
    "weighting_filter",
    "weighting_response",
    "write_table",
]


__getattr__, __dir__ = lazy_names(__name__, globals(), _EXPORTS)
