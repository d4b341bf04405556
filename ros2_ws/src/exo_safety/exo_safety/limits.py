# SPDX-License-Identifier: Apache-2.0
"""The launch-time safety file: hard limits per device, read-only parameters of every node.

A safety file is an rcl parameter file that applies to every node (``/**``), so launch_ros can
pass it as one more ``--params-file`` and the graph runner as parameter overrides::

    /**:
      ros__parameters:
        safety:
          max_motor_velocity_rad_s: 300.0
          ...

Each node declares the ``safety.*`` names it uses as **read-only** parameters (so nothing can
raise them at run time) with the defaults below; the packaged files
(``exo_bringup/config/safety_<device>.yaml``) hold the same values (tested). Run-time settings of
a node that a limit bounds (torque_loop's ``max_motor_velocity_rad_s``, torque_profile's
``max_torque_nm``, ...) are refused above the limit with the reason.

Where a default comes from:
- ankle: 300 rad/s is the motor velocity command limit the loop always had (the drive's own limit
  is 400, ch. 4.2.3); 60 N m desired and 80 N m measured are the caps of torque_profile and
  torque_loop (the thesis' largest desired peak is 45-50 N m, Table 4.1); 100 N m is where the
  drive lets commands only unload the cable. The physical ranges are a factor 2-4 beyond what
  walking on the simulated plant reaches (ankle -0.25..0.5 rad, 7.6 rad/s, torque -0.6..56 N m,
  motor 264 rad/s over all four high-level controllers, see doc/hazards.md): outside them the
  sensor or the mechanics is broken.
- command timeout 20 ms = 10 periods at 500 Hz: the real-time graph's p99 round trip is 1.4-4.4
  ms on a loaded 2-core PC; a longer gap is a dead or starved loop.
"""

from __future__ import annotations

import math
import pathlib
from typing import Any

import yaml

from exo_safety.guard import DirectionalLimit, GuardLimits

#: the ankle exoskeleton (ankle_plant, canopen_drive, torque_loop, torque_profile)
ANKLE_DEFAULTS: dict[str, Any] = {
    'safety.max_motor_velocity_rad_s': 300.0,
    'safety.command_timeout_s': 0.02,
    'safety.max_command_lag_ticks': 10,
    'safety.max_desired_torque_nm': 60.0,
    'safety.max_torque_nm': 80.0,
    'safety.drive_torque_limit_nm': 100.0,
    'safety.max_timeout_ticks': 10,
    'safety.max_sensor_tick_jump': 50,
    'safety.torque_range_nm': [-60.0, 250.0],
    'safety.ankle_angle_range_rad': [-1.2, 1.2],
    'safety.ankle_velocity_range_rad_s': [-30.0, 30.0],
    'safety.pulley_angle_range_rad': [-50.0, 50.0],
    'safety.pulley_angle_limits_rad': [-20.0, 20.0],
    'safety.pulley_velocity_range_rad_s': [-200.0, 200.0],
    'safety.motor_velocity_range_rad_s': [-1500.0, 1500.0],
}

#: the rehabilitation arm (arm_plant): joint torque commands
ARM_DEFAULTS: dict[str, Any] = {
    'safety.max_joint_torque_nm': 1000.0,
    'safety.command_timeout_s': 0.05,
    'safety.max_command_lag_ticks': 10,
    'safety.joint_angle_range_rad': [-10.0, 10.0],
    'safety.joint_velocity_range_rad_s': [-50.0, 50.0],
    'safety.force_range_n': [-2000.0, 2000.0],
}

#: the knee-ankle and hip legs (knee_ankle_leg, hip_leg): joint torque setpoints
LEG_DEFAULTS: dict[str, Any] = {
    'safety.max_joint_torque_nm': 200.0,
    'safety.command_timeout_s': 0.02,
    'safety.max_command_lag_ticks': 10,
    'safety.joint_angle_range_rad': [-3.2, 3.2],
    'safety.joint_velocity_range_rad_s': [-50.0, 50.0],
}

DEVICES = {'ankle': ANKLE_DEFAULTS, 'arm': ARM_DEFAULTS, 'leg': LEG_DEFAULTS}


class SafetyFileError(ValueError):
    """A safety file that cannot be used (the node must not start on it)."""


def flatten(params: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested ROS parameter dicts -> dotted names (``{time: {a: 1}}`` -> ``{'time.a': 1}``)."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def check_value(name: str, value: Any, default: Any) -> Any:
    """Validate one safety value against the type of its default; SafetyFileError if bad."""
    if isinstance(default, list):
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in value)):
            raise SafetyFileError(f'{name} must be a [lo, hi] pair of numbers, got {value!r}')
        lo, hi = float(value[0]), float(value[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise SafetyFileError(f'{name} must be finite with lo < hi, got {value!r}')
        return [lo, hi]
    if isinstance(default, int):
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise SafetyFileError(f'{name} must be a non-negative integer, got {value!r}')
        return value
    if (not isinstance(value, (int, float)) or isinstance(value, bool)
            or not math.isfinite(value) or value <= 0.0):
        raise SafetyFileError(f'{name} must be a finite number > 0, got {value!r}')
    return float(value)


def load_safety_file(path: str | pathlib.Path, device: str) -> dict[str, Any]:
    """The ``safety.*`` values of a safety file for ``device`` (ankle, arm, leg), validated and
    completed with the defaults; SafetyFileError with the reason if the file is unusable."""
    if device not in DEVICES:
        raise SafetyFileError(f'unknown device {device!r}; one of {sorted(DEVICES)}')
    path = pathlib.Path(path)
    try:
        raw = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise SafetyFileError(f'cannot read safety file {path}: {exc}') from exc
    if (not isinstance(raw, dict) or set(raw) != {'/**'} or not isinstance(raw['/**'], dict)
            or not isinstance(raw['/**'].get('ros__parameters'), dict)):
        raise SafetyFileError(f'{path}: a safety file holds exactly '
                              "'/**: {ros__parameters: {safety: {...}}}'")
    values = flatten(raw['/**']['ros__parameters'])
    defaults = DEVICES[device]
    unknown = sorted(set(values) - set(defaults))
    if unknown:
        raise SafetyFileError(f'{path}: unknown {device} safety parameters {unknown}')
    return {name: check_value(name, values.get(name, default), default)
            for name, default in defaults.items()}


def ankle_guard_limits(v: dict[str, Any]) -> GuardLimits:
    """GuardLimits of the ankle drive from its ``safety.*`` values.

    Measurements (AnkleSensors order): ankle angle, ankle velocity, pulley angle, pulley
    velocity, motor velocity, torque. One command: motor velocity (positive winds the cable:
    torque and pulley angle rise).
    """
    torque_limit = float(v['safety.drive_torque_limit_nm'])
    pulley_lo, pulley_hi = v['safety.pulley_angle_limits_rad']
    return GuardLimits(
        command_limits=(float(v['safety.max_motor_velocity_rad_s']),),
        command_timeout_s=float(v['safety.command_timeout_s']),
        max_command_lag_ticks=int(v['safety.max_command_lag_ticks']),
        measurement_ranges=(tuple(v['safety.ankle_angle_range_rad']),
                            tuple(v['safety.ankle_velocity_range_rad_s']),
                            tuple(v['safety.pulley_angle_range_rad']),
                            tuple(v['safety.pulley_velocity_range_rad_s']),
                            tuple(v['safety.motor_velocity_range_rad_s']),
                            tuple(v['safety.torque_range_nm'])),
        directional=(DirectionalLimit(measurement=5, lo=-math.inf, hi=torque_limit),
                     DirectionalLimit(measurement=2, lo=float(pulley_lo), hi=float(pulley_hi))),
        command_names=('desired_motor_velocity_rad_s',),
        measurement_names=('ankle_angle_rad', 'ankle_velocity_rad_s', 'pulley_angle_rad',
                           'pulley_velocity_rad_s', 'motor_velocity_rad_s', 'torque_nm'))


def ankle_measurements(sample: Any) -> tuple[float, ...]:
    """The measurement vector of :func:`ankle_guard_limits` from an ankle sample (a plant's
    SensorSample or an exo_msgs/AnkleSensors): the one place that fixes its order."""
    return (sample.ankle_angle_rad, sample.ankle_velocity_rad_s, sample.pulley_angle_rad,
            sample.pulley_velocity_rad_s, sample.motor_velocity_rad_s, sample.torque_nm)


def joint_guard_limits(v: dict[str, Any], n_joints: int, with_force: bool = False,
                       n_force: int = 0) -> GuardLimits:
    """GuardLimits of a joint-torque drive (arm, legs): measurements are the joint angles,
    then the joint velocities (then the force components); commands the joint torques.
    A joint beyond its angle range may only be torqued back (position limit)."""
    q_lo, q_hi = v['safety.joint_angle_range_rad']
    dq = tuple(v['safety.joint_velocity_range_rad_s'])
    ranges: list[tuple[float, float]] = [(q_lo, q_hi)] * n_joints + [dq] * n_joints
    if with_force:
        ranges += [tuple(v['safety.force_range_n'])] * n_force
    return GuardLimits(
        command_limits=(float(v['safety.max_joint_torque_nm']),) * n_joints,
        command_timeout_s=float(v['safety.command_timeout_s']),
        max_command_lag_ticks=int(v['safety.max_command_lag_ticks']),
        measurement_ranges=tuple(ranges))
