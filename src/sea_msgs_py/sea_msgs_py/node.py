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

import gc
import inspect
import json
import math
import os
import re
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
import rclpy.executors
import yaml
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from std_msgs.msg import String

from sea_msgs_py import cdr, contract, messages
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


def read_wrench(data: bytes, frame_id: str = contract.FRAME_OUTPUT
                ) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """``(stamp_ns, force_xyz, torque_xyz)`` of a WrenchStamped taken as bytes (a raw
    subscription): read by :mod:`sea_msgs_py.cdr` in about 1 µs when it is in
    ``frame_id``, where rclpy takes a message object in about 30 µs; in any other frame
    deserialised and read in full."""
    fast = cdr.decode_wrench_stamped(data, frame_id)
    if fast is not None:
        return fast
    msg = deserialize_message(data, WrenchStamped)
    f, t = msg.wrench.force, msg.wrench.torque
    return messages.stamp_ns(msg.header.stamp), (f.x, f.y, f.z), (t.x, t.y, t.z)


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


class RosArgumentsError(ValueError):
    """The node's ROS arguments cannot be used (a missing or unparsable params file)."""


def _params_files(args: list[str]) -> list[str]:
    """The ``--params-file`` paths among the ``--ros-args`` of ``args``."""
    files: list[str] = []
    in_ros = False
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(args):
            files.append(args[i + 1])
    return files


def check_params_files(args: list[str]) -> None:
    """Refuse a ``--params-file`` that is missing or not YAML, naming file and line.

    rcl would refuse it too, but with a log line, a multi-line message and the
    paths of its own C sources.

    Raises
    ------
    RosArgumentsError
        One line: the file and what is wrong with it.
    """
    for name in _params_files(args):
        path = Path(name)
        if not path.is_file():
            raise RosArgumentsError(f'--params-file {name}: no such file')
        try:
            content = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise RosArgumentsError(f'--params-file {name}: {exc.strerror}') from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, 'problem_mark', None)
            where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
            problem = getattr(exc, 'problem', None) or 'not YAML'
            raise RosArgumentsError(
                f'--params-file {name}: YAML syntax error{where}: {problem}') from None
        if not isinstance(content, dict) or not all(
                isinstance(v, dict) and isinstance(v.get('ros__parameters', {}), dict)
                for v in content.values()):
            raise RosArgumentsError(f'--params-file {name}: expected '
                                    "'<node>: ros__parameters: {name: value, ...}'")


def _rcl_reason(exc: Exception) -> str:
    """rcl's error text without its source locations (``, at /path/file.c:123``)."""
    text = ' '.join(str(exc).split())
    text = re.sub(r', at \S+:\d+', '', text)
    return text.removeprefix('failed to initialize rcl: ')


def init_rclpy(args: list[str] | None = None, **kwargs: Any) -> None:
    """``rclpy.init(args=args, **kwargs)`` that refuses bad ROS arguments in one line.

    The params files are checked first (:func:`check_params_files`).  Whatever
    else rcl refuses, its own log line on stderr is held back and its error is
    raised as one line.

    Raises
    ------
    RosArgumentsError
        The arguments cannot be used.
    """
    check_params_files(list(sys.argv[1:] if args is None else args))
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        failure = None
        try:
            rclpy.init(args=args, **kwargs)
        except _rclpy.UnknownROSArgsError as exc:
            failure = f'unknown ROS arguments: {exc}'
        except _rclpy.RCLError as exc:
            failure = _rcl_reason(exc)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        if failure is not None:
            raise RosArgumentsError(failure)
        held.seek(0)
        text = held.read()
    if text:  # what rcl said while it succeeded still goes to stderr
        sys.stderr.buffer.write(text)
        sys.stderr.flush()


class LeanExecutor(rclpy.executors.SingleThreadedExecutor):
    """A single-threaded executor with a wait set built once, running callbacks directly.

    rclpy's SingleThreadedExecutor rebuilds its wait set from every node's entities on
    every wait (an ``ExitStack`` entry, a filter and an add per entity) and wraps every
    callback in a :class:`rclpy.task.Task` coroutine.  A bench node carries about 40
    entities: its subscriptions and timers, eight parameter and description services,
    and one QoS-event handler per publisher and subscription.  This executor

    * keeps the lists of subscriptions, timers, services, clients and guard conditions (and the
      wait set sized for them) until a node adds or destroys an entity (rclpy then
      triggers the executor's guard condition);
    * on each wait, re-adds only those handles, waits, and runs *every* ready callback
      of that wait directly (timers, subscriptions, services, client responses, guard
      conditions);
    * leaves the QoS-event handlers (incompatible-QoS warnings) out of the hot wait and
      serves them, with what else rclpy's own path knows (tasks: coroutine callbacks,
      a future's done-callbacks), with one pass of the SingleThreadedExecutor every
      ``generic_period_s`` of wall time, or at once while a task is pending.

    Measured (``docs/real-bench.md``): on a node carrying the driver's entities, a
    ping-pong callback costs about 70 us of CPU against about 400 us with rclpy's
    SingleThreadedExecutor.
    """

    def __init__(self, *, context: Any = None, generic_period_s: float = 0.5) -> None:
        super().__init__(context=context)
        self._generic_period_s = generic_period_s
        self._next_generic_s = 0.0
        self._plan: tuple[Any, ...] | None = None

    def _build_plan(self) -> None:
        nodes = self.get_nodes()
        subs = [s for n in nodes for s in n.subscriptions]
        timers = [t for n in nodes for t in n.timers]
        services = [s for n in nodes for s in n.services]
        guards = [g for n in nodes for g in n.guards]
        clients = [c for n in nodes for c in n.clients]
        own = [self._guard, self._sigint_gc]
        wait_set = _rclpy.WaitSet(len(subs), len(guards) + len(own), len(timers),
                                  len(clients), len(services), 0, self._context.handle)
        self._plan = (wait_set,
                      [s.handle for s in subs], [t.handle for t in timers],
                      [s.handle for s in services], [g.handle for g in guards + own],
                      [c.handle for c in clients],
                      {s.handle.pointer: s for s in subs},
                      {t.handle.pointer: t for t in timers},
                      {s.handle.pointer: s for s in services},
                      {g.handle.pointer: g for g in guards},
                      {c.handle.pointer: c for c in clients})

    def spin_once(self, timeout_sec: float | None = None) -> None:
        now = time.monotonic()
        with self._tasks_lock:  # rclpy's path leaves its finished handlers listed
            if self._tasks:
                self._tasks = [t for t in self._tasks if not t[0].done()]
            busy = bool(self._tasks)
        if self._plan is None:
            self._build_plan()
        if busy:
            super().spin_once(timeout_sec)
            return
        if now >= self._next_generic_s:  # QoS events and the rest, now and then
            self._next_generic_s = now + self._generic_period_s
            super().spin_once(0.0)
            return
        try:
            self._lean_pass(-1 if timeout_sec is None or timeout_sec < 0
                            else int(timeout_sec * 1e9))
        except InvalidHandle:  # an entity destroyed under us: plan again
            self._plan = None

    def _lean_pass(self, timeout_ns: int) -> None:
        (wait_set, sub_h, timer_h, service_h, guard_h, client_h,
         subs, timers, services, guards, clients) = self._plan
        wait_set.clear_entities()
        for h in sub_h:
            wait_set.add_subscription(h)
        for h in timer_h:
            wait_set.add_timer(h)
        for h in service_h:
            wait_set.add_service(h)
        for h in guard_h:
            wait_set.add_guard_condition(h)
        for h in client_h:
            wait_set.add_client(h)
        wait_set.wait(timeout_ns)
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise rclpy.executors.ExternalShutdownException()
        ready_guards = wait_set.get_ready_entities('guard_condition')
        if self._guard.handle.pointer in ready_guards:
            self._plan = None  # an entity or node came or went (or a wake-up)
        for ptr in wait_set.get_ready_entities('timer'):
            tmr = timers.get(ptr)
            if tmr is not None and tmr.handle.is_timer_ready():
                tmr.handle.call_timer()
                self._result(tmr.callback())
        for ptr in wait_set.get_ready_entities('subscription'):
            sub = subs.get(ptr)
            if sub is None:
                continue
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is not None:
                self._result(sub.callback(taken[0]) if sub._callback_type
                             is Subscription.CallbackType.MessageOnly
                             else sub.callback(*taken))
        for ptr in wait_set.get_ready_entities('service'):
            srv = services.get(ptr)
            if srv is None:
                continue
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
            if header is not None:
                srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
        for ptr in wait_set.get_ready_entities('client'):
            client = clients.get(ptr)
            if client is None:
                continue
            header, response = client.handle.take_response(client.srv_type.Response)
            if header is None:
                continue
            try:
                future = client.get_pending_request(header.request_id.sequence_number)
            except KeyError:  # the request was cancelled
                continue
            future._set_executor(self)  # its done-callbacks run as tasks
            future.set_result(response)
        for ptr in ready_guards:
            gc = guards.get(ptr)
            if gc is not None and gc.callback is not None:
                self._result(gc.callback())

    def _result(self, result: Any) -> None:
        """A callback that was a coroutine function runs on as a task (rclpy's path)."""
        if inspect.iscoroutine(result):
            self.create_task(result)


EXECUTORS = ('lean', 'single', 'events')
"""``SEA_EXECUTOR``: ``lean`` (:class:`LeanExecutor`, the default), ``single``
(rclpy's SingleThreadedExecutor) or ``events`` (``rclpy.experimental.EventsExecutor``)."""


def make_executor() -> rclpy.executors.Executor:
    """The executor ``SEA_EXECUTOR`` names (:data:`EXECUTORS`; default ``lean``)."""
    name = os.environ.get('SEA_EXECUTOR', 'lean') or 'lean'
    if name not in EXECUTORS:
        raise ValueError(f"SEA_EXECUTOR={name!r}: one of {', '.join(EXECUTORS)}")
    if name == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if name == 'lean':
        return LeanExecutor()
    return rclpy.executors.SingleThreadedExecutor()


def freeze_heap() -> None:
    """Collect once, then exempt every object alive now from later collections.

    A node process holds about 99 000 objects once rclpy, numpy and numba are
    imported; a full collection of them took 26 ms, longer than the driver's 20 ms
    command watchdog, and Python starts one on its own whenever enough objects have
    survived.  After ``gc.freeze`` a full collection covers only what was allocated
    since (``docs/real-bench.md``), and that is still collected.
    """
    gc.collect()
    gc.freeze()


def run_nodes(factories: Sequence[Callable[[], Node]], args: list[str] | None = None) -> int:
    """Init rclpy, build the nodes, spin them in one executor until shutdown.

    The executor is :func:`make_executor`'s.  Bad ROS arguments (:func:`init_rclpy`)
    and a ``ValueError`` raised while a node is built (a :class:`ParameterError`, a
    core's own validation, a parameter override of the wrong type) are printed as one
    line on stderr and the process exits with status 2.
    """
    nodes: list[Node] = []
    try:
        try:
            init_rclpy(args)
            executor = make_executor()
            for factory in factories:
                nodes.append(factory())
        except (ValueError, ParameterException) as exc:
            print(f'error: {exc}', file=sys.stderr, flush=True)
            return 2
        for node in nodes:
            executor.add_node(node)
        freeze_heap()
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


def run_node_own_signals(factory: Callable[[], Node],
                         body: Callable[[Node, rclpy.executors.Executor, list[str]], int],
                         args: list[str] | None = None,
                         on_exit: Callable[[Node], None] | None = None) -> int:
    """:func:`run_node` for a node that handles SIGINT and SIGTERM itself.

    rclpy is initialised without its signal handlers: SIGINT and SIGTERM append
    ``'SIGINT (Ctrl-C)'`` or ``'SIGTERM'`` to the list ``stop``, so the node can close
    what it holds (a bag, a run) before the process ends.  The node is built, added
    to :func:`make_executor`'s executor, and ``body(node, executor, stop)`` runs the
    spin loop; its return value is the exit status.  Bad ROS arguments
    (:func:`init_rclpy`) and a ``ValueError`` raised while the node is built are
    printed as one line on stderr (exit status 2).  At the end ``on_exit(node)``
    runs (if given), the node is destroyed and rclpy shut down.
    """
    import signal

    from rclpy.signals import SignalHandlerOptions

    try:
        init_rclpy(args, signal_handler_options=SignalHandlerOptions.NO)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr, flush=True)
        return 2
    stop: list[str] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append('SIGINT (Ctrl-C)'))
    signal.signal(signal.SIGTERM, lambda *_: stop.append('SIGTERM'))
    node = None
    try:
        try:
            node = factory()
        except ValueError as exc:
            print(f'error: {exc}', file=sys.stderr, flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        freeze_heap()
        return body(node, executor, stop)
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
