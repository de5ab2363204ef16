"""rclpy glue shared by the bench's nodes: QoS profiles and validated parameters.

This is the only module of ``sea_msgs_py`` that imports rclpy; the nodes use
it so that every one of them declares, validates, describes and refuses
parameters the same way, from one :class:`~sea_msgs_py.params.ParamSchema`.

Parameter descriptors
---------------------
:func:`describe` fills the ``rcl_interfaces/ParameterDescriptor`` of a spec, so
``ros2 param describe`` and rqt show it:

* ``description``: the meaning with the unit, ``'... [N·m/rad]'``;
* ``floating_point_range`` / ``integer_range``: the bounds.  rclpy 7.1.6 checks a
  range as closed at both ends (values within a relative 1e-6 of an end are
  accepted) and needs both ends: a one-sided bound is sent with the other end at
  the largest double (or int64) of that sign.  An open bound (``> 0``) cannot be
  expressed: the range says ``[0, ...]``, ``additional_constraints`` says ``> 0``
  and the node's own check refuses 0 (:func:`on_parameter_change`).  Integer
  bounds are exact (an open bound becomes the next integer).  Lists and pairs
  carry no range;
* ``additional_constraints``: the bounds and choices in words (rclpy does not
  enforce choices; the node's check does);
* ``read_only``: rclpy refuses any run-time change ("Trying to set a read-only
  parameter").

A node that calls :func:`read_validated_parameters` gets all of this; one that
also calls :func:`on_parameter_change` refuses run-time changes the schema
refuses, with the schema's reason.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import rclpy
import rclpy.executors
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from sea_msgs_py import contract
from sea_msgs_py.params import ParameterError, ParamSchema, ParamSpec

CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=contract.QOS_DEPTH_CONTROL,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                             depth=contract.QOS_DEPTH_DIAGNOSTICS,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=contract.QOS_DEPTH_EVENTS,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=contract.QOS_DEPTH_CONTROL,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

# Parameters every rclpy node may carry that are not ours to validate.
ROS_BUILTIN_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def builtin(name: str) -> bool:
    """True for parameters that rclpy itself declares or interprets."""
    return name in ROS_BUILTIN_PARAMETERS or name.startswith('qos_overrides.')


FLOAT_MAX = sys.float_info.max
INT64_MIN, INT64_MAX = -2 ** 63, 2 ** 63 - 1
_TYPES = {'bool': Parameter.Type.BOOL, 'int': Parameter.Type.INTEGER,
          'float': Parameter.Type.DOUBLE, 'str': Parameter.Type.STRING,
          'list': Parameter.Type.DOUBLE_ARRAY, 'pair': Parameter.Type.DOUBLE_ARRAY}


def describe(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS parameter descriptor of ``spec`` (see the module docstring)."""
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                                     additional_constraints=spec.constraints())
    low, high = spec.lower, spec.upper
    if low is None and high is None:
        return descriptor
    if spec.kind == 'float':
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-FLOAT_MAX if low is None else float(low),
            to_value=FLOAT_MAX if high is None else float(high), step=0.0)]
    elif spec.kind == 'int':
        first = INT64_MIN if low is None else (
            math.floor(low) + 1 if spec.exclusive_lower else math.ceil(low))
        last = INT64_MAX if high is None else (
            math.ceil(high) - 1 if spec.exclusive_upper else math.floor(high))
        descriptor.integer_range = [IntegerRange(
            from_value=max(first, INT64_MIN), to_value=min(last, INT64_MAX), step=0)]
    return descriptor


def declare_parameters(node: Node, schema: ParamSchema, values: Mapping[str, Any],
                       prefix: str = '') -> None:
    """Declare every parameter of ``schema`` on ``node`` with ``values`` and its descriptor.

    A parameter already declared (from an override) is declared again, statically
    typed as its spec says (an integer override of a float parameter becomes a
    double).  ``prefix`` is put before every name (``'plant.'``).  ``None`` (an
    optional parameter) declares the type without a value.
    """
    for spec in schema:
        name = prefix + spec.name
        if node.has_parameter(name):
            node.undeclare_parameter(name)
        value = values[spec.name]
        if value is None or (isinstance(value, list) and not value):
            node.declare_parameter(name, _TYPES[spec.kind], describe(spec))
        else:
            node.declare_parameter(name, value, describe(spec), ignore_override=True)


def _integers_as_doubles(node: Node) -> Callable[[list[Parameter]], list[Parameter]]:
    """``ros2 param set /node gain 2``: an integer for a double parameter is taken as 2.0."""
    def convert(parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for param in parameters:
            if (param.type_ == Parameter.Type.INTEGER and node.has_parameter(param.name)
                    and node.describe_parameter(param.name).type
                    == Parameter.Type.DOUBLE.value):
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
            out.append(param)
        return out
    return convert


def on_parameter_change(node: Node, schema: ParamSchema,
                        apply: Callable[[dict[str, Any]], None]) -> None:
    """Validate run-time parameter changes against ``schema``, then ``apply`` them.

    A change the schema refuses (an open bound, a choice, a read-only parameter,
    a NaN) is refused with the schema's reason; ``apply(changes)`` receives the
    validated values and may refuse them by raising :class:`ParameterError`.
    Register it after :func:`read_validated_parameters` (declaring calls it too).
    """
    def callback(parameters: list[Parameter]) -> SetParametersResult:
        try:
            changes = schema.validate({p.name: p.value for p in parameters
                                       if not builtin(p.name)}, runtime=True)
            if changes:
                apply(changes)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(callback)


def read_validated_parameters(node: Node, schema: ParamSchema,
                              passthrough_prefixes: tuple[str, ...] = ()
                              ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Validate the node's parameter overrides against ``schema``, declare the schema.

    The node must be created with
    ``automatically_declare_parameters_from_overrides=True`` so that every key
    of a ``--params-file`` or ``-p`` override is visible: keys that are neither
    in the schema nor under one of ``passthrough_prefixes`` are refused.  Every
    parameter of the schema is then declared with its value and descriptor
    (:func:`declare_parameters`); an integer given at run time for a double
    parameter is taken as a double.

    Returns
    -------
    values, passthrough
        The schema's validated values, and the raw values of parameters under
        ``passthrough_prefixes`` (validated by the caller, e.g. plant model
        parameters against the plant's own schema).

    Raises
    ------
    ParameterError
        Naming the parameter and the reason.
    """
    given = {name: param.value for name, param in node.get_parameters_by_prefix('').items()}
    passthrough: dict[str, Any] = {}
    overrides: dict[str, Any] = {}
    for name, value in given.items():
        if builtin(name):
            continue
        if any(name.startswith(p) for p in passthrough_prefixes):
            passthrough[name] = value
        else:
            overrides[name] = value
    values = schema.resolve(overrides)
    declare_parameters(node, schema, values)
    node.add_pre_set_parameters_callback(_integers_as_doubles(node))
    return values, passthrough


class DescriptionPublisher:
    """A latched JSON description (configuration in force) on a std_msgs/String topic."""

    def __init__(self, node: Node, topic: str) -> None:
        self._pub = node.create_publisher(String, topic, EVENTS_QOS)

    def publish(self, payload: dict[str, Any]) -> None:
        self._pub.publish(String(data=json.dumps(payload, default=str)))


EXECUTORS = ('single', 'events')
"""``SEA_EXECUTOR``: ``single`` (rclpy's SingleThreadedExecutor, the default) or
``events`` (``rclpy.experimental.EventsExecutor``)."""


def make_executor() -> rclpy.executors.Executor:
    """The executor ``SEA_EXECUTOR`` names (:data:`EXECUTORS`; default ``single``)."""
    import os

    name = os.environ.get('SEA_EXECUTOR', 'single') or 'single'
    if name not in EXECUTORS:
        raise ValueError(f"SEA_EXECUTOR={name!r}: one of {', '.join(EXECUTORS)}")
    if name == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return rclpy.executors.SingleThreadedExecutor()


def run_nodes(factories: Sequence[Callable[[], Node]], args: list[str] | None = None) -> int:
    """Init rclpy, build the nodes, spin them in one executor until shutdown.

    The executor is :func:`make_executor`'s.  A ``ValueError`` raised while a
    node is built (a :class:`ParameterError`, or a core's own validation) is
    printed as one line on stderr and the process exits with status 2.
    """
    rclpy.init(args=args)
    nodes: list[Node] = []
    try:
        try:
            executor = make_executor()
            for factory in factories:
                nodes.append(factory())
        except ValueError as exc:
            print(f'error: {exc}', file=sys.stderr, flush=True)
            return 2
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """:func:`run_nodes` for one node."""
    return run_nodes([factory], args)
