"""Declare a node's parameters from a (name -> type, unit, description, range) table.

Defaults come only from the package's YAML file (``share/<pkg>/config/<file>``, the
``ros__parameters`` of its first entry); --params-file and -p override them as usual.
"""
from __future__ import annotations

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)

from .defaults import package_defaults  # noqa: F401  (the nodes import it from here)
from .params import ParameterError


def declare_from_table(node, table: dict, defaults: dict) -> dict:
    """Declare every parameter of `table` on `node`; return {name: value}."""
    values = {}
    for name, (typ, unit, desc, low, high) in table.items():
        unit_txt = f" [{unit}]" if unit else ""
        descriptor = ParameterDescriptor(description=f"{desc}{unit_txt}")
        if typ is float:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif typ is int:
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        default = defaults[name]
        if typ is float:
            default = float(default)
        try:
            values[name] = node.declare_parameter(name, default, descriptor).value
        except InvalidParameterTypeException as err:
            raise ParameterError(f"{name} must be a {typ.__name__}{unit_txt}: {err}") from err
        except (InvalidParameterValueException, ParameterException) as err:
            raise ParameterError(
                f"{name} is outside [{low}, {high}]{unit_txt}: {err}") from err
    return values


def refuse_live_changes(node, reason_format: str):
    """Refuse every live parameter change except use_sim_time; `reason_format` gets {names}."""
    def callback(params):
        names = [p.name for p in params if p.name != "use_sim_time"]
        if names:
            return SetParametersResult(successful=False, reason=reason_format.format(names=names))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
