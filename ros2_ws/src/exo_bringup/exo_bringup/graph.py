# SPDX-License-Identifier: Apache-2.0
"""The graph runner: all nodes of a configuration in one process on one executor.

This is the composition pattern (docs/architecture.md): the same node classes that ``ros2 run``
starts one per process are instantiated here on a single executor, in lockstep simulation (the
plant publishes /clock and steps only when the command of the current tick arrived; the other
nodes use sim time) or in real time (the plant steps on a wall timer). Tests and the demo use
it; ``ros2 run exo_bringup graph --ros-args -p config:=FILE`` runs a configuration standalone.

A configuration is an rcl parameter file (every top-level key a node name or ``/**`` holding
``ros__parameters``, so launch_ros can hand the same file to each node with ``--params-file``);
the runner's own settings sit under the key ``graph``, which no node is called::

    graph: {ros__parameters: {mode: lockstep, rate_hz: 500.0, seed: 1, strides: 30,
                              executor: events}}
    /**: {ros__parameters: {safety: {max_motor_velocity_rad_s: 300.0}}}
    ankle_plant: {ros__parameters: {delay_s: 0.006}}
    torque_profile: {ros__parameters: {generator: time, time: {peak_torque_nm: 45.0}}}
    torque_loop: {ros__parameters: {controller: pd}}

As under rcl, the ``/**`` parameters apply to every node and a node's own section wins over them.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from exo_bringup.nodes.recorder import RecorderNode
from exo_high_level.nodes.torque_profile import TorqueProfileNode
from exo_low_level.nodes.torque_loop import TorqueLoopNode
from exo_plant_sim.nodes.ankle_plant import AnklePlantNode
from exo_safety import signals
from exo_safety.drive_client import arm_drive
from exo_safety.limits import flatten

NODE_SECTIONS = ('ankle_plant', 'torque_profile', 'torque_loop', 'recorder')
#: the top-level key of the graph runner's settings; ``/**`` (rcl's wildcard) applies to all nodes
GRAPH_SECTION = 'graph'
WILDCARD = '/**'
GRAPH_DEFAULTS: dict[str, Any] = {'mode': 'lockstep', 'rate_hz': 500.0, 'seed': 1, 'strides': 30,
                                  'executor': 'events'}
# rclpy's EventsExecutor (C++ event queue) runs the lockstep chain about 5x faster than the
# SingleThreadedExecutor, whose wait-set rebuild per callback dominates; both are supported.
EXECUTORS = {'events': EventsExecutor, 'single': SingleThreadedExecutor}


class GraphError(RuntimeError):
    """The graph could not be brought up or did not make progress."""


def _ros_parameters(path: pathlib.Path, key: str, body: Any) -> dict[str, Any]:
    """The ``ros__parameters`` mapping of one top-level key, checked as rcl checks it."""
    if body is None:
        return {}
    if not isinstance(body, dict) or set(body) != {'ros__parameters'}:
        got = sorted(body) if isinstance(body, dict) else type(body).__name__
        raise ValueError(f'{path}: {key!r} must hold only ros__parameters (an rcl parameter '
                         f'file), got {got}')
    params = body['ros__parameters'] or {}
    if not isinstance(params, dict):
        raise ValueError(f'{path}: {key}.ros__parameters must be a mapping, got {params!r}')
    return params


def load_config(path: pathlib.Path | str) -> dict[str, Any]:
    """Read a graph configuration (see the module docstring); ValueError if malformed.

    Returns ``{'graph': settings, '<node>': {dotted name: value}}`` for every node of
    :data:`NODE_SECTIONS`, with the ``/**`` parameters below each node's own.
    """
    path = pathlib.Path(path)
    try:
        raw = yaml.safe_load(path.read_text(encoding='utf-8')) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f'cannot read graph configuration {path}: {exc}') from exc
    if not isinstance(raw, dict):
        raise ValueError(f'{path}: a graph configuration must be a mapping')
    unknown = set(raw) - set(NODE_SECTIONS) - {GRAPH_SECTION, WILDCARD}
    if unknown:
        raise ValueError(f'{path}: unknown sections {sorted(unknown)}; expected '
                         f'{GRAPH_SECTION}, {WILDCARD}, {", ".join(NODE_SECTIONS)}')
    settings = flatten(_ros_parameters(path, GRAPH_SECTION, raw.get(GRAPH_SECTION)))
    bad = set(settings) - set(GRAPH_DEFAULTS)
    if bad:
        raise ValueError(f'{path}: unknown graph settings {sorted(bad)}; expected '
                         f'{", ".join(GRAPH_DEFAULTS)}')
    common = flatten(_ros_parameters(path, WILDCARD, raw.get(WILDCARD)))
    config: dict[str, Any] = {GRAPH_SECTION: {**GRAPH_DEFAULTS, **settings}}
    for section in NODE_SECTIONS:
        config[section] = {**common,
                           **flatten(_ros_parameters(path, section, raw.get(section)))}
    return config


def default_config() -> dict[str, Any]:
    """The runner's defaults and no node parameters (every node on its declared defaults)."""
    return {GRAPH_SECTION: dict(GRAPH_DEFAULTS), **{s: {} for s in NODE_SECTIONS}}


def _overrides(values: dict[str, Any]) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def default_domain_id() -> int:
    """A DDS domain of this process alone (simulation runs must not hear each other)."""
    return int(os.environ.get('EXO_GRAPH_DOMAIN_ID', 150 + os.getpid() % 80))


class GraphRunner:
    """Plant + torque_profile + torque_loop (+ recorder) on one executor."""

    def __init__(self, config: dict[str, Any], record_path: pathlib.Path | None = None,
                 storage: str = 'mcap', metadata: dict[str, str] | None = None,
                 context: Any = None, domain_id: int | None = None) -> None:
        g = config['graph']
        self.mode = g['mode']
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"graph.mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        self.rate_hz = float(g['rate_hz'])
        self.seed = int(g['seed'])
        self._own_context = context is None
        if context is None:
            context = rclpy.Context()
            rclpy.init(context=context,
                       domain_id=default_domain_id() if domain_id is None else domain_id)
        self.context = context
        sim = self.mode == 'lockstep'
        common = {'rate_hz': self.rate_hz}
        timed = {'use_sim_time': sim}
        self.nodes: list[Any] = []
        self.recorder = None
        try:
            if record_path is not None:
                import json
                self.recorder = RecorderNode(context=context, parameter_overrides=_overrides({
                    **timed, 'output': str(record_path), 'storage': storage,
                    'metadata_json': json.dumps(metadata or {}), **config.get('recorder', {})}))
                self.nodes.append(self.recorder)
            self.low = TorqueLoopNode(context=context, parameter_overrides=_overrides(
                {**common, **timed, **config.get('torque_loop', {})}))
            self.high = TorqueProfileNode(context=context, parameter_overrides=_overrides(
                {**common, **timed, **config.get('torque_profile', {})}))
            # lockstep sim time counts from the wall-clock start of the run (bags show the date)
            self.sim_epoch_ns = (time.time_ns() // 1_000_000_000) * 1_000_000_000 if sim else 0
            self.plant = AnklePlantNode(context=context, parameter_overrides=_overrides({
                **common, 'mode': self.mode, 'seed': self.seed, 'autostart': False,
                'sim_epoch_ns': self.sim_epoch_ns, **config.get('ankle_plant', {})}))
            # the runner's own node: it arms the drive through its service, like any client
            self.client = Node('graph_runner', context=context)
        except BaseException:
            self.close()
            raise
        self.nodes += [self.low, self.high, self.plant, self.client]
        executor_kind = g.get('executor', 'events')
        if executor_kind not in EXECUTORS:
            self.close()
            raise ValueError(f'graph.executor must be one of {sorted(EXECUTORS)}, '
                             f'got {executor_kind!r}')
        self.executor = EXECUTORS[executor_kind](context=context)
        for node in self.nodes:
            self.executor.add_node(node)

    # -- bring-up ------------------------------------------------------------------------------
    def _expected_matches(self) -> list[tuple[Any, int, str]]:
        rec = 1 if self.recorder is not None else 0
        rec_topics = set(self.recorder.counts) if self.recorder is not None else set()

        def r(topic: str) -> int:
            return 1 if topic in rec_topics else 0

        sim_subs = 3 if self.mode == 'lockstep' else 0
        out = [
            (self.plant._sensor_pub, 2 + r('/exo/sensors'), '/exo/sensors'),
            (self.high._setpoint_pub, 1 + r('/exo/torque_setpoint'), '/exo/torque_setpoint'),
            (self.low._cmd_pub, 1 + r('/exo/motor_command'), '/exo/motor_command'),
        ]
        if self.plant._clock_pub is not None:
            out.append((self.plant._clock_pub, sim_subs - 1 + rec, '/clock'))
        if self.recorder is not None:
            for pub, topic in ((self.plant._truth_pub, '/exo/ground_truth'),
                               (self.high._phase_pub, '/exo/gait_phase'),
                               (self.low._stride_pub, '/exo/stride_summary')):
                if pub is not None:  # ankle_plant publish_ground_truth:=false has none
                    out.append((pub, r(topic), topic))
        return out

    def wait_connected(self, timeout_s: float = 10.0) -> None:
        """Spin until every publisher sees its subscribers; GraphError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        expected = self._expected_matches()
        while True:
            missing = [f'{topic} ({pub.get_subscription_count()}/{n})'
                       for pub, n, topic in expected if pub.get_subscription_count() < n]
            if not missing:
                return
            if time.monotonic() > deadline:
                raise GraphError(f'graph not connected after {timeout_s} s: {", ".join(missing)}')
            self.executor.spin_once(timeout_sec=0.01)

    # -- running -------------------------------------------------------------------------------
    def run(self, strides: int, progress: Callable[[int], None] | None = None,
            stall_timeout_s: float = 10.0) -> dict[str, Any]:
        """Run until the torque_profile node detects the heel strike of stride ``strides``."""
        self.wait_connected()
        t0 = time.monotonic()
        self.arm()
        if self.mode == 'lockstep':
            self.plant.kick()
        last_tick, last_progress_t = -1, time.monotonic()
        last_stride = -1
        spin = self.executor.spin_once
        high_gait = self.high.core.gait
        # a console script (entry.py) turns SIGINT / SIGTERM into a stop request: end the run
        while high_gait.stride_index < strides and not signals.stop_requested():
            spin(timeout_sec=0.1)
            if high_gait.stride_index != last_stride:
                last_stride = high_gait.stride_index
                if progress is not None:
                    progress(last_stride)
                now = time.monotonic()
                tick = self.plant.sample.tick
                if tick == last_tick and now - last_progress_t > stall_timeout_s:
                    raise GraphError(f'no progress for {stall_timeout_s} s at tick {tick}')
                last_tick, last_progress_t = tick, now
            elif time.monotonic() - last_progress_t > stall_timeout_s + 5.0:
                raise GraphError(f'stride {last_stride} did not end within '
                                 f'{stall_timeout_s + 5.0} s (tick {self.plant.sample.tick})')
        self.plant.shutdown()  # no further steps; the last sample still flows through
        self.drain()
        wall = time.monotonic() - t0
        ticks = self.plant.sample.tick + 1
        return {'ticks': ticks, 'wall_s': wall, 'sim_s': ticks / self.rate_hz,
                'realtime_factor': ticks / self.rate_hz / wall if wall > 0 else float('inf'),
                'lockstep_timeouts': self.plant.lockstep_timeouts}

    def arm(self, timeout_s: float = 10.0) -> None:
        """Arm the drive through ``/exo/drive/arm`` (real time: once commands flow)."""
        if self.mode == 'realtime':
            deadline = time.monotonic() + timeout_s
            while self.plant.safety.guard.accepted == 0:
                if time.monotonic() > deadline:
                    raise GraphError(f'no motor command reached the drive in {timeout_s} s')
                self.executor.spin_once(timeout_sec=0.01)
        ok, text = arm_drive(self.client, self.executor, '/exo', timeout_s)
        if not ok:
            raise GraphError(f'the drive refused to arm: {text}')

    def drain(self, timeout_s: float = 5.0) -> None:
        """Spin until the recorder holds every sample, setpoint and command published."""
        if self.recorder is None:
            for _ in range(20):
                self.executor.spin_once(timeout_sec=0.001)
            return
        counts = self.recorder.counts
        deadline = time.monotonic() + timeout_s

        def done() -> bool:
            return (counts.get('/exo/sensors', -1) in (-1, self.plant.sample.tick + 1)
                    and counts.get('/exo/torque_setpoint', -1) in (-1, self.high.samples)
                    and counts.get('/exo/motor_command', -1) in (-1, self.low.commands))

        while not done():
            if time.monotonic() > deadline:
                raise GraphError(f'recorder incomplete after {timeout_s} s: {counts}')
            self.executor.spin_once(timeout_sec=0.01)
        for _ in range(10):  # stride summaries and faults published in the same callbacks
            self.executor.spin_once(timeout_sec=0.001)

    def parameters(self) -> dict[str, dict[str, Any]]:
        """All parameter values of every node (for bag metadata and summary.json)."""
        out = {}
        for node in self.nodes:
            out[node.get_name()] = {name: p.value for name, p in
                                    sorted(node._parameters.items())}
        return out

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
        executor = getattr(self, 'executor', None)
        for node in self.nodes:
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        self.nodes = []
        if executor is not None:
            executor.shutdown()
        if self._own_context:
            rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> GraphRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    """``ros2 run exo_bringup graph --ros-args -p config:=FILE`` or ``graph FILE``."""
    args = rclpy.utilities.remove_ros_args(sys.argv if argv is None else argv)[1:]
    parser = argparse.ArgumentParser(prog='graph', description=__doc__.splitlines()[0])
    parser.add_argument('config', nargs='?', help='graph configuration YAML')
    parser.add_argument('--strides', type=int, default=None)
    ns = parser.parse_args(args)
    try:
        config = load_config(ns.config) if ns.config else default_config()
        strides = ns.strides or int(config['graph']['strides'])
        with GraphRunner(config) as runner:
            stats = runner.run(strides)
    except (ValueError, GraphError) as exc:
        print(f'graph: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    print(f"graph: {stats['ticks']} ticks in {stats['wall_s']:.1f} s "
          f"({stats['realtime_factor']:.2f}x real time)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
