# SPDX-License-Identifier: Apache-2.0
"""``./exo replay BAG [--rate R] [--remap FROM:=TO] [--topics T ...]``: republish a bag.

Messages are published serialized, exactly as recorded, with their original spacing scaled by
``--rate`` (0 = as fast as possible). By default everything goes under ``/replay``
(``/exo/sensors`` -> ``/replay/exo/sensors``, ``/clock`` -> ``/replay/clock``), so a replay never
drives a live graph by accident; ``--live`` publishes on the recorded topics, and is refused (one
line, exit 2) while a drive on the ROS domain is armed (``/exo/drive/state``,
``/arm/drive/state``); a drive that arms during a live replay stops it. Remapping lets recorded
sensors drive another node offline (e.g. ``--remap /exo/sensors:=/replay/sensors``). The bag is
read read-only; a damaged one is repaired in memory (one line says what was dropped).

:func:`replay_low_level` answers "what would controller X have commanded on this walk": it feeds
a bag's /exo/sensors and /exo/torque_setpoint, tick by tick, into a fresh in-process
TorqueLoopNode with other parameters and returns its commands beside the recorded ones.
"""

from __future__ import annotations

import importlib
import pathlib
import sys
import time
from collections.abc import Callable
from typing import Any

from exo_bringup.bagio import Bag, open_bag
from exo_bringup.cliutil import ArgumentParser, CliError, float_in, report, run

#: namespace of everything a replay publishes (``/exo/sensors`` -> ``/replay/exo/sensors``)
REPLAY_NAMESPACE = '/replay'
#: prefixes of the drive-boundary nodes checked before a ``--live`` replay
DRIVE_PREFIXES = ('/exo', '/arm')


def output_topic(topic: str, remap: dict[str, str], namespace: str) -> str:
    """Where a recorded topic is published: its remap, else ``namespace + topic``."""
    if topic in remap:
        return remap[topic]
    return f'{namespace.rstrip("/")}{topic}' if namespace else topic


def replay(bag: pathlib.Path | Bag, rate: float, remap: dict[str, str],
           topics: list[str] | None, node: object, spin: object = None,
           wait_matched_s: float = 2.0, namespace: str = REPLAY_NAMESPACE,
           abort: Callable[[], str] | None = None) -> dict[str, int]:
    """Publish the bag's messages through ``node``; returns counts per output topic.

    Every message goes to :func:`output_topic` (``namespace + topic`` unless remapped; namespace
    '' publishes on the recorded topics). The bag is read read-only; messages that do not
    deserialize are not published (counted in the Bag's ``report``). Before the first message
    it waits up to ``wait_matched_s`` for every publisher to see a subscriber, so nothing is
    published into the void; ``spin`` (e.g. an executor's ``spin_once``), if given, is called
    between messages so in-process subscribers keep up. ``abort``, if given, is asked before
    every message; a non-empty answer stops the replay with a :class:`CliError` of that reason.
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    opened = open_bag(bag)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    counts: dict[str, int] = {}
    pubs: dict[str, tuple[Any, str]] = {}
    for topic, msgtype in opened.topics.items():
        if topics is not None and topic not in topics:
            continue
        pkg, _, name = msgtype.split('/')
        try:
            cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
        except (ImportError, AttributeError):
            raise CliError(f'{opened.path}: message type {msgtype} of {topic} is not '
                           f'installed') from None
        out = output_topic(topic, remap, namespace)
        pubs[topic] = (node.create_publisher(cls, out, qos), out)
        counts[out] = 0
    deadline = time.monotonic() + wait_matched_s
    while (any(p.get_subscription_count() == 0 for p, _ in pubs.values())
           and time.monotonic() < deadline):
        if spin is not None:
            spin(timeout_sec=0.01)
        else:
            time.sleep(0.01)
    t_bag0 = t_wall0 = None
    for topic, _, stamp, raw in opened.raw_messages(list(pubs)):
        if rate > 0:
            if t_bag0 is None:
                t_bag0, t_wall0 = stamp, time.monotonic()
            due = t_wall0 + (stamp - t_bag0) / 1e9 / rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)  # pacing to the recorded timing, not synchronisation
        if abort is not None and (why := abort()):
            raise CliError(f'replay stopped after {sum(counts.values())} messages: {why}')
        pub, out = pubs[topic]
        pub.publish(raw)
        counts[out] += 1
        if spin is not None:
            spin(timeout_sec=0.0)
    return counts


def replay_low_level(bag: pathlib.Path | str, parameters: dict[str, Any] | None = None,
                     context: Any = None, domain_id: int | None = None,
                     timeout_s: float = 10.0) -> dict[str, Any]:
    """Drive a fresh TorqueLoopNode with a bag's sensors and setpoints; collect its commands.

    Tick by tick (lockstep, whatever the bag's original timing): /clock is set to the sensor
    stamp, the sensor sample and the setpoint of the tick are published (serialized, as
    recorded), and the node is spun until its command for the tick is out, so no message is
    dropped and the result does not depend on machine speed. The node runs on sim time driven
    by that /clock, so its sensor watchdog sees the recorded timing.

    Args:
        bag: rosbag2 folder holding /exo/sensors and /exo/torque_setpoint.
        parameters: TorqueLoopNode parameter overrides (e.g. ``{'controller': 'pid'}``);
            ``rate_hz`` defaults to the rate of the recorded sensor stamps.
        context: rclpy context to use (default: a private one on ``domain_id``).
        domain_id: DDS domain of the private context (default: the graph runner's choice).
        timeout_s: wall time to wait for any one command.

    Returns:
        ``{'tick', 'motor_velocity_rad_s', 'desired_torque_nm', 'torque_error_nm',
        'recorded_motor_velocity_rad_s', 'fault_flags'}`` (numpy arrays, one entry per tick with
        a command; the recorded column is NaN where the bag has no command),
        ``'controller'`` (of the replayed node) and ``'recorded_controller'``.

    Raises:
        RuntimeError: the node gave no command for a tick within ``timeout_s``.
    """
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from exo_low_level.nodes.torque_loop import TorqueLoopNode
    from exo_msgs.msg import AnkleSensors, MotorCommand, TorqueSetpoint

    opened = open_bag(bag)
    bag = opened.path
    sensors: dict[int, tuple[int, bytes]] = {}
    setpoints: dict[int, bytes] = {}
    recorded: dict[int, tuple[float, str]] = {}
    for topic, _, _, raw, msg in opened.records(
            ['/exo/sensors', '/exo/torque_setpoint', '/exo/motor_command']):
        if topic == '/exo/sensors':
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            sensors.setdefault(msg.tick, (stamp, raw))
        elif topic == '/exo/torque_setpoint':
            setpoints.setdefault(msg.tick, raw)
        elif not msg.fault_flags or msg.tick not in recorded:
            recorded[msg.tick] = (msg.desired_motor_velocity_rad_s, msg.controller)
    ticks = sorted(t for t in sensors if t in setpoints)
    if len(ticks) < 2:
        raise RuntimeError(f'{bag}: fewer than two ticks with both sensors and a setpoint')
    params = dict(parameters or {})
    if 'rate_hz' not in params:
        steps = np.diff([sensors[t][0] for t in ticks]) / np.diff(ticks)
        params['rate_hz'] = float(1e9 / np.median(steps))
    params['use_sim_time'] = True

    own = context is None
    if own:
        from exo_bringup.graph import default_domain_id
        context = rclpy.Context()
        rclpy.init(context=context,
                   domain_id=default_domain_id() if domain_id is None else domain_id)
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Any] = []
    try:
        low = TorqueLoopNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])
        feeder = Node('replay_low_level_feeder', context=context)
        nodes += [low, feeder]
        for node in nodes:
            executor.add_node(node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        clock_pub = feeder.create_publisher(Clock, '/clock', qos)
        sensor_pub = feeder.create_publisher(AnkleSensors, '/exo/sensors', qos)
        setpoint_pub = feeder.create_publisher(TorqueSetpoint, '/exo/torque_setpoint', qos)
        got: dict[int, MotorCommand] = {}

        def on_command(msg: MotorCommand) -> None:
            if not (msg.fault_flags and msg.tick in got):
                got.setdefault(msg.tick, msg)

        feeder.create_subscription(MotorCommand, '/exo/motor_command', on_command, qos)
        deadline = time.monotonic() + timeout_s
        pubs = (clock_pub, sensor_pub, setpoint_pub)
        while any(p.get_subscription_count() == 0 for p in pubs) or \
                low._cmd_pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise RuntimeError('replay_low_level: node not connected')
            executor.spin_once(timeout_sec=0.01)
        for tick in ticks:
            stamp, raw_sensors = sensors[tick]
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(stamp, 1_000_000_000)
            clock_pub.publish(clock)
            sensor_pub.publish(raw_sensors)
            setpoint_pub.publish(setpoints[tick])
            deadline = time.monotonic() + timeout_s
            while tick not in got:
                if time.monotonic() > deadline:
                    raise RuntimeError(f'replay_low_level: no command for tick {tick}')
                executor.spin_once(timeout_sec=0.01)
        controller = low.core.controller.controller_id
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        if own:
            rclpy.try_shutdown(context=context)
    cmds = [got[t] for t in ticks]
    return {
        'tick': np.array(ticks, dtype=np.int64),
        'motor_velocity_rad_s': np.array([c.desired_motor_velocity_rad_s for c in cmds]),
        'desired_torque_nm': np.array([c.desired_torque_nm for c in cmds]),
        'torque_error_nm': np.array([c.torque_error_nm for c in cmds]),
        'fault_flags': np.array([c.fault_flags for c in cmds], dtype=np.int64),
        'recorded_motor_velocity_rad_s': np.array(
            [recorded[t][0] if t in recorded else np.nan for t in ticks]),
        'controller': controller,
        'recorded_controller': next((recorded[t][1] for t in ticks if t in recorded), ''),
    }


PROG = 'exo replay'


def _armed_watch(node: Any, executor: Any) -> Callable[[], str]:
    """Keep listening to the drive states: the answer names a drive that armed, else ''."""
    from exo_msgs.msg import DriveState
    from exo_safety.drive_client import drive_topic
    from exo_safety.runtime import STATE_QOS
    armed: set[str] = set()

    def on_state(msg: DriveState) -> None:
        if msg.armed:
            armed.add(msg.node_name)
        else:
            armed.discard(msg.node_name)

    for prefix in DRIVE_PREFIXES:
        node.create_subscription(DriveState, drive_topic(prefix, 'state'), on_state, STATE_QOS)
    return lambda: f'drive {sorted(armed)[0]} armed' if armed else ''


def main(argv: list[str]) -> int:
    """``./exo replay``: one line and exit 2 for a bad argument, a bad bag or a refused replay."""
    return run(PROG, lambda: _main(argv))


def _main(argv: list[str]) -> int:
    parser = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument('bag', type=pathlib.Path)
    parser.add_argument('--rate', type=float_in(0.0, 1000.0), default=1.0,
                        help='playback speed (1 = recorded timing, 0 = as fast as possible)')
    parser.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                        help=f'publish FROM on TO (under {REPLAY_NAMESPACE} unless --live)')
    parser.add_argument('--topics', nargs='+', default=None)
    parser.add_argument('--live', action='store_true',
                        help='publish on the recorded topics themselves (refused while an armed '
                             'drive is on the ROS domain)')
    parser.add_argument('--drive-wait-s', type=float_in(0.1, 60.0), default=1.5,
                        help='how long to listen for drive states before a --live replay')
    ns = parser.parse_args(argv)
    remap = {}
    for item in ns.remap:
        src, sep, dst = item.partition(':=')
        if not sep or not src.startswith('/') or not dst.startswith('/'):
            parser.error(f'--remap expects /FROM:=/TO (absolute topic names), got {item!r}')
        if not ns.live and not dst.startswith(REPLAY_NAMESPACE + '/'):
            parser.error(f'--remap target {dst!r} is outside {REPLAY_NAMESPACE}/: add --live to '
                         f'publish on live topics')
        remap[src] = dst
    bag = Bag(ns.bag)  # validated before anything is published
    if bag.report.damaged:
        print(f'{PROG}: {bag.report.line(ns.bag)}', file=sys.stderr)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('bag_replay', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        if ns.live:
            from exo_safety.drive_client import live_armed_drives
            armed = [f'{prefix}: {name}' for prefix in DRIVE_PREFIXES
                     for name in live_armed_drives(node, executor, prefix, ns.drive_wait_s)]
            if armed:
                return report(PROG, f'refused: --live would publish on the topics of armed '
                                    f'drives ({", ".join(armed)}); disarm them or replay '
                                    f'under {REPLAY_NAMESPACE}')
            abort = _armed_watch(node, executor)
        else:
            abort = None
        counts = replay(bag, ns.rate, remap, ns.topics, node,
                        spin=executor.spin_once if ns.live else None,
                        namespace='' if ns.live else REPLAY_NAMESPACE, abort=abort)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    print(' '.join(f'{t}={n}' for t, n in sorted(counts.items())))
    return 0
