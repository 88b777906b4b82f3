"""Parameter changes with one-line reasons that name the parameter (a mixin for rclpy nodes).

:class:`CheckedParameters` gives a node whose declarations are ``self._table``
(``{name: Param}``, :class:`~flexride_ros.solver.schema.Param`) a pre-set callback that
coerces integral values as at start-up (``damping := 3000`` is the float 3000.0; an
integral float for an integer parameter), and a ``set_parameters_atomically`` whose
rejection reason always names the parameter and the expected type with an example
(rclpy's own says only "Wrong parameter type ..."); an accepted change keeps the note the
node's callback left in ``self._accepted_note`` (e.g. a model build warning) as its reason,
which rclpy would drop.
"""

from __future__ import annotations

import difflib
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from ..config.node_params import ConfigError, shown_name
from . import parameters


class CheckedParameters:
    """Mixin before :class:`rclpy.node.Node`; register :meth:`_coerce_parameters` with
    ``add_pre_set_parameters_callback``."""

    _table: dict[str, Any]
    _accepted_note: str = ""

    def _coerce_parameters(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set callback: integral values coerced as at start-up; anything else unchanged
        (then rejected with a reason)."""
        out = []
        for p in params:
            d = self._table.get(p.name)
            try:
                out.append(parameters.coerce_override(d, p) if d is not None else p)
            except ConfigError:
                out.append(p)
        return out

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """rclpy's, with a rejection reason naming the parameter and its expected type, and an
        accepted change's note (``_accepted_note``) as its reason."""
        self._accepted_note = ""
        undeclared = [p.name for p in parameter_list if not self.has_parameter(p.name)]  # type: ignore[attr-defined]
        if undeclared:  # rclpy's reason names none of them ("undeclared parameter(s): []")
            name = undeclared[0]
            hint = (
                difflib.get_close_matches(name, list(self._table), n=1) if len(name) <= 200 else []
            )
            reason = (
                f"{shown_name(name)!r}: not a parameter of this node"
                + (f" (did you mean {hint[0]}?)" if hint else "")
                + "; its parameters are in docs/parameters.md"
            )
            self.get_logger().warning(f"rejected parameter change: {reason}")  # type: ignore[attr-defined]
            return SetParametersResult(successful=False, reason=reason)
        result = super().set_parameters_atomically(parameter_list)  # type: ignore[misc]
        if result.successful:
            result.reason, self._accepted_note = self._accepted_note, ""
            return result
        if not result.successful and not any(p.name in result.reason for p in parameter_list):
            if len(parameter_list) == 1 and parameter_list[0].name in self._table:
                p = parameter_list[0]
                try:
                    parameters.coerce_override(self._table[p.name], p)
                except ConfigError as e:
                    result.reason = str(e)
            if not any(p.name in result.reason for p in parameter_list):
                result.reason = f"{', '.join(p.name for p in parameter_list)}: {result.reason}"
            self.get_logger().warning(f"rejected parameter change: {result.reason}")  # type: ignore[attr-defined]
        return result
