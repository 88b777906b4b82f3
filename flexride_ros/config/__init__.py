"""Configuration: the nodes' parameter table and rules (:mod:`.node_params`), parameters files
and presets read as ROS 2 reads them (:mod:`.params_file`, :mod:`.rcl_yaml`).

``load_params``, ``load_preset`` and ``read_params_file`` are offered here, imported on
first use, so that ``from flexride_ros.config.node_params import ...`` loads no YAML reader.
"""

from flexride_ros.solver.lazy_names import lazy_names

#: public name -> the module that defines it; imported on first use (PEP 562)
_EXPORTS = {
    "load_params": "params_file",
    "load_preset": "params_file",
    "read_params_file": "params_file",
}

__all__ = ["load_params", "load_preset", "read_params_file"]


__getattr__, __dir__ = lazy_names(__name__, globals(), _EXPORTS)
