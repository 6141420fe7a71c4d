"""What both nodes need of ROS 2: importing it, the arguments, the parameters, the spin loop."""

from __future__ import annotations

import dataclasses
import signal
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

from vpbo._config import read_yaml
from vpbo.errors import ConfigError, show

BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service")
"""Parameters every rclpy node declares itself."""

INSTALL_HINT = ("install ROS 2 (Humble or later) and source it, or pip install 'vpbo[ros]' and build "
                "ackermann_msgs with ros/build_msgs.sh; see docs/car.md")


def require_ros() -> SimpleNamespace:
    """Import rclpy and the message types, or fail with one line.

    Returns
    -------
    types.SimpleNamespace
        ``rclpy``, the QoS and parameter classes, and the message classes ``Odometry``,
        ``AckermannDriveStamped``, ``Bool``, ``String``, ``Float64``, ``Int64``.

    Raises
    ------
    ConfigError
        rclpy or one of the message packages is missing.
    """
    try:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
    except ImportError as exc:
        raise ConfigError(f"ROS 2 is not available ({exc}): {INSTALL_HINT}") from None
    try:
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Bool, Float64, Int64, String
    except ImportError as exc:
        raise ConfigError(f"a ROS 2 message package is missing ({exc}): {INSTALL_HINT}") from None
    try:
        from ackermann_msgs.msg import AckermannDriveStamped
    except ImportError:
        raise ConfigError("ackermann_msgs is not installed: on a ROS 2 car apt install "
                          "ros-$ROS_DISTRO-ackermann-msgs; with the wheels, build it with ros/build_msgs.sh") from None
    from rcl_interfaces.msg import ParameterDescriptor
    from rosgraph_msgs.msg import Clock

    return SimpleNamespace(
        rclpy=rclpy, SingleThreadedExecutor=SingleThreadedExecutor, QoSProfile=QoSProfile,
        sensor_qos=qos_profile_sensor_data, SignalHandlerOptions=SignalHandlerOptions,
        ParameterDescriptor=ParameterDescriptor, Odometry=Odometry, AckermannDriveStamped=AckermannDriveStamped,
        Bool=Bool, String=String, Float64=Float64, Int64=Int64, Clock=Clock,
    )


def check_ros_args(args: list[str]) -> None:
    """Check the ``--params-file`` files among ROS arguments, so that a bad one fails in one line.

    Raises
    ------
    ConfigError
        A missing or unreadable file, YAML that does not parse, or a file that is not a mapping of
        node names to ``{ros__parameters: {...}}``.
    """
    for i, arg in enumerate(args):
        if arg != "--params-file":
            continue
        if i + 1 >= len(args):
            raise ConfigError("--params-file: no file given")
        path = args[i + 1]
        data = read_yaml(path)
        if not isinstance(data, dict) or not data:
            raise ConfigError(f"{path}: a ROS parameter file maps node names to {{ros__parameters: ...}}, "
                              f"got {show(data)}")
        for node, section in data.items():
            params = section.get("ros__parameters") if isinstance(section, dict) else None
            if not isinstance(params, dict):
                raise ConfigError(f"{path}: {node}: expected a mapping with the key ros__parameters")


def create_node(ros: SimpleNamespace, name: str, args: list[str], given: dict[str, Any]) -> Any:
    """``rclpy.init`` (without its signal handlers) and a node with ``given`` over the parameter files.

    Raises
    ------
    ConfigError
        rcl refused the arguments.
    """
    from rclpy.parameter import Parameter

    check_ros_args(args)
    try:
        ros.rclpy.init(args=["vpbo", *args], signal_handler_options=ros.SignalHandlerOptions.NO)
    except Exception as exc:  # rclpy raises its own RCLError
        raise ConfigError(f"ROS arguments {' '.join(args)!r}: {str(exc).splitlines()[0]}") from None
    overrides = [Parameter(k, value=v) for k, v in given.items() if v is not None]
    return ros.rclpy.create_node(name, parameter_overrides=overrides,
                                 automatically_declare_parameters_from_overrides=True)


def declare_settings(ros: SimpleNamespace, node: Any, cls: type, build: Callable[[dict[str, Any]], Any]) -> Any:
    """Declare every field of ``cls`` as a parameter (its ``doc`` the description) and build the settings.

    Raises
    ------
    ConfigError
        A parameter the node does not know, or a value ``build`` refuses.
    """
    known = [f for f in dataclasses.fields(cls)]
    names = {f.name for f in known}
    declared = set(node.list_parameters([], 0).names)
    unknown = sorted(n for n in declared - names - set(BUILTIN_PARAMETERS) if not n.startswith("qos_overrides."))
    if unknown:
        raise ConfigError(f"parameter {unknown[0]!r} is not a parameter of {node.get_name()} "
                          f"(allowed: {', '.join(sorted(names))})")
    values: dict[str, Any] = {}
    for f in known:
        value = f.default
        if node.has_parameter(f.name):
            value = node.get_parameter(f.name).value
            node.undeclare_parameter(f.name)
        values[f.name] = value
    settings = build(values)
    for f in known:
        descriptor = ros.ParameterDescriptor(description=f.metadata["doc"], read_only=True)
        node.declare_parameter(f.name, getattr(settings, f.name), descriptor, ignore_override=True)
    return settings


class StopSignals:
    """SIGINT and SIGTERM set :attr:`reason` instead of killing the process (restored by :meth:`restore`)."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum: int, frame: object) -> None:
        self.reason = signal.Signals(signum).name

    def restore(self) -> None:
        """Put the previous handlers back."""
        for s, handler in self._old.items():
            signal.signal(s, handler)


def spin(ros: SimpleNamespace, node: Any, until: Callable[[], str | None], period: float = 0.01) -> str:
    """Spin ``node`` until ``until()`` gives a reason (a signal, the end of the run), which is returned.

    Exceptions raised in callbacks propagate.
    """
    executor = ros.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while True:
            why = until()
            if why is not None:
                return why
            executor.spin_once(timeout_sec=period)
    finally:
        executor.remove_node(node)


def publish_for(publisher: Any, msg: Any, count: int = 3, gap: float = 0.02) -> None:
    """Publish ``msg`` ``count`` times, ``gap`` [s] apart, and wait briefly for reliable delivery."""
    from rclpy.duration import Duration

    for i in range(count):
        publisher.publish(msg)
        if i + 1 < count:
            time.sleep(gap)
    try:
        publisher.wait_for_all_acked(Duration(seconds=0.5))
    except Exception:  # no reliable subscriber, or a middleware without the call
        pass


def shutdown(ros: SimpleNamespace, node: Any) -> None:
    """Destroy ``node`` and shut rclpy down (quietly, if already down)."""
    try:
        node.destroy_node()
    finally:
        if ros.rclpy.ok():
            ros.rclpy.shutdown()
