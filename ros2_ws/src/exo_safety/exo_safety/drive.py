# SPDX-License-Identifier: Apache-2.0
"""The drive boundary as ROS: one :class:`DriveSafety` per node that moves a motor.

It declares the device's ``safety.*`` limits as read-only parameters (from the launch-time
safety file, :mod:`exo_safety.limits`), owns the :class:`~exo_safety.guard.DriveGuard`, and
offers the arming interface (:mod:`exo_safety.drive_client` documents the names):
``<prefix>/drive/arm|reset|estop`` services, ``<prefix>/drive/state`` (DriveState, transient
local) and the ``<prefix>/estop`` topic. Freshness is judged by ``time.monotonic()`` at receipt.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import String
from std_srvs.srv import Trigger

from exo_msgs.msg import DriveState as DriveStateMsg
from exo_msgs.msg import FaultStatus
from exo_safety.drive_client import drive_topic
from exo_safety.guard import DriveGuard, DriveState, GuardLimits
from exo_safety.limits import DEVICES, SafetyFileError, check_value
from exo_safety.runtime import EVENT_QOS, STATE_QOS


def declare_safety_parameters(node: Any, device: str,
                              names: Sequence[str] | None = None) -> dict[str, Any]:
    """Declare the ``safety.*`` parameters of ``device`` on ``node``, read-only, and return
    their validated values (SafetyFileError, a ValueError, if one is unusable)."""
    defaults = DEVICES[device]
    out: dict[str, Any] = {}
    for name in (names if names is not None else defaults):
        default = defaults[name]
        node.declare_parameter(name, default, ParameterDescriptor(
            description=f'hard limit from the launch-time safety file ({device}); read-only',
            read_only=True))
        out[name] = check_value(name, node.get_parameter(name).value, default)
    return out


class DriveSafety:
    """See the module docstring.

    Args:
        node: the drive node (a FaultLatch: its ``_raise(flags, text)`` reports faults).
        device: 'ankle', 'arm' or 'leg' (which ``safety.*`` names it declares).
        prefix: topic prefix of the arming interface ('/exo' or '/arm').
        make_limits: ``safety.*`` values -> GuardLimits.
        lockstep: lockstep simulation (arming needs no running command stream; freshness is
            the plant's lockstep timeout).
        stamp: the node's stamp of "now" (sim time in lockstep).
    """

    def __init__(self, node: Any, device: str, prefix: str,
                 make_limits: Callable[[dict[str, Any]], GuardLimits], lockstep: bool,
                 stamp: Callable[[], Time]) -> None:
        self.node = node
        self.values = declare_safety_parameters(node, device)
        try:
            limits = make_limits(self.values)
        except ValueError as exc:
            raise SafetyFileError(f'safety limits unusable: {exc}') from exc
        self.guard = DriveGuard(limits, require_fresh_stream_to_arm=not lockstep)
        self.lockstep = lockstep
        self._stamp = stamp
        self._reported_state: tuple[int, int] | None = None
        self._state_pub = node.create_publisher(DriveStateMsg, drive_topic(prefix, 'state'),
                                                STATE_QOS)
        node.create_service(Trigger, drive_topic(prefix, 'arm'), self._on_arm)
        node.create_service(Trigger, drive_topic(prefix, 'reset'), self._on_reset)
        node.create_service(Trigger, drive_topic(prefix, 'estop'), self._on_estop)
        topic = f'{prefix.rstrip("/")}/estop' if prefix else 'estop'
        node.create_subscription(String, topic, self._on_estop_topic, EVENT_QOS)
        self.publish_state()

    # -- requests --------------------------------------------------------------------------------
    @staticmethod
    def now_s() -> float:
        return time.monotonic()

    def _on_arm(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ok, text = self.guard.arm(self.now_s())
        response.success, response.message = ok, text
        log = self.node.get_logger()
        # one call site per severity: rclpy refuses a severity change at one call site
        if ok:
            log.warning(f'arm request: {text}')
        else:
            log.error(f'arm request: {text}')
        self.publish_state()
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ok, text = self.guard.reset()
        self.node.latched_flags = 0
        response.success, response.message = ok, text
        self.node.get_logger().warning(f'reset request: {text}')
        self.publish_state()
        self.node._publish_faults(0, text)
        return response

    def _on_estop(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        self.stop(FaultStatus.FAULT_ESTOP, 'e-stop (service): motor stopped, latched')
        response.success = True
        response.message = f'e-stop latched; call {drive_topic("", "reset")} then arm'
        return response

    def _on_estop_topic(self, msg: String) -> None:
        who = msg.data[:200] if isinstance(msg.data, str) else ''
        self.stop(FaultStatus.FAULT_ESTOP, f'e-stop ({who or "topic"}): motor stopped, latched')

    # -- guard events ----------------------------------------------------------------------------
    def stop(self, flags: int, reason: str) -> None:
        """Latch a protective stop, report it once."""
        new = self.guard.stop(flags, reason)
        self.report(flags, reason, force=new)

    def report(self, flags: int, text: str, force: bool = False) -> None:
        """Report guard flags as faults of the node; publish the state if it changed."""
        if flags:
            self.node._raise(flags, text)
        self.publish_state(only_if_changed=not force)

    def offer(self, tick: int, newest_sample_tick: int, values: Sequence[float]) -> int:
        flag = self.guard.offer(self.now_s(), tick, newest_sample_tick, values)
        if flag:
            self.node._raise(flag, f'command refused: {self.guard.last_reject_text}')
        return flag

    def output(self, measurements: Sequence[float], check_freshness: bool | None = None
               ) -> tuple[tuple[float, ...], int]:
        """The command to apply this tick (real time: freshness by receive time)."""
        if check_freshness is None:
            check_freshness = not self.lockstep
        out, flags = self.guard.output(self.now_s(), measurements,
                                       check_freshness=check_freshness)
        if flags and self.guard.state is DriveState.STOPPED:
            self.report(flags, self.guard.reason)
        return out, flags

    def check_measurements(self, measurements: Sequence[float]) -> None:
        """Lockstep steps without a command (timeout): still judge the measurements."""
        flag, text = self.guard.check_measurements(measurements)
        if flag:
            self.guard.implausible_measurements += 1
            self.stop(flag, f'protective stop: {text}')

    def filter_lockstep(self, tick: int, current_tick: int, values: Sequence[float],
                        measurements: Sequence[float]) -> tuple[tuple[float, ...], int]:
        flag = self.offer(tick, current_tick, values)
        out, flags = self.output(measurements, check_freshness=False)
        return out, flags | flag

    # -- state -----------------------------------------------------------------------------------
    def publish_state(self, only_if_changed: bool = False) -> None:
        g = self.guard
        key = (int(g.state), g.stop_flags)
        if only_if_changed and key == self._reported_state:
            return
        self._reported_state = key
        msg = DriveStateMsg()
        msg.header.stamp = self._stamp()
        msg.node_name = self.node.get_name()
        msg.state = int(g.state)
        msg.armed = g.armed
        msg.stop_flags = g.stop_flags
        msg.reason = g.reason
        msg.accepted_commands = g.accepted
        msg.rejected_commands = g.rejected
        msg.stale_trips = g.stale_trips
        msg.implausible_measurements = g.implausible_measurements
        msg.command_timeout_s = g.limits.command_timeout_s
        msg.command_limits = [float(v) for v in g.limits.command_limits]
        self._state_pub.publish(msg)
