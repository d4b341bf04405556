# SPDX-License-Identifier: Apache-2.0
"""The safety-file loader refuses unusable files with the reason; the packaged safety files hold
exactly the code defaults; the GuardLimits builders use the values."""

from __future__ import annotations

import math
import pathlib

import pytest
import yaml

from exo_safety import limits
from exo_safety.limits import (
    ANKLE_DEFAULTS,
    ARM_DEFAULTS,
    DEVICES,
    LEG_DEFAULTS,
    SafetyFileError,
    ankle_guard_limits,
    joint_guard_limits,
    load_safety_file,
)

CONFIG = pathlib.Path(__file__).resolve().parents[2] / 'exo_bringup' / 'config'
PACKAGED = {'ankle': CONFIG / 'safety_ankle.yaml', 'arm': CONFIG / 'safety_arm.yaml',
            'leg': CONFIG / 'safety_leg.yaml'}


def nest(values: dict[str, object]) -> dict[str, object]:
    out: dict[str, object] = {}
    for name, value in values.items():
        node = out
        *parents, leaf = name.split('.')
        for key in parents:
            node = node.setdefault(key, {})  # type: ignore[assignment]
        node[leaf] = value  # type: ignore[index]
    return out


def write(tmp_path: pathlib.Path, content: object) -> pathlib.Path:
    path = tmp_path / 'safety.yaml'
    path.write_text(content if isinstance(content, str) else yaml.safe_dump(content),
                    encoding='utf-8')
    return path


def safety_file(tmp_path: pathlib.Path, **overrides: object) -> pathlib.Path:
    values = {name.split('.', 1)[1]: v for name, v in ANKLE_DEFAULTS.items()}
    values.update(overrides)
    return write(tmp_path, {'/**': {'ros__parameters': {'safety': values}}})


@pytest.mark.parametrize('device', sorted(DEVICES))
def test_packaged_safety_files_equal_the_code_defaults(device: str) -> None:
    path = PACKAGED[device]
    raw = yaml.safe_load(path.read_text(encoding='utf-8'))
    # every default is written out (nothing silently falls back to the code)
    assert raw == {'/**': {'ros__parameters': nest(DEVICES[device])}}
    assert load_safety_file(path, device) == DEVICES[device]
    # each value carries a comment saying where it comes from
    text = path.read_text(encoding='utf-8').splitlines()
    for name in DEVICES[device]:
        leaf = name.split('.', 1)[1]
        i = next(i for i, line in enumerate(text) if line.strip().startswith(f'{leaf}:'))
        assert text[i - 1].strip().startswith('#'), f'{path.name}: {leaf} has no comment'


@pytest.mark.parametrize('device', sorted(DEVICES))
def test_packaged_safety_files_are_rcl_parameter_files(device: str) -> None:
    """rclpy reads them as launch_ros passes them (--params-file): one /** entry."""
    from rclpy.parameter import Parameter, parameter_dict_from_yaml_file
    params = parameter_dict_from_yaml_file(str(PACKAGED[device]), use_wildcard=True)
    got = {name: Parameter.from_parameter_msg(p).value for name, p in params.items()}
    want = DEVICES[device]
    assert set(got) == set(want)
    for name, value in want.items():
        assert list(got[name]) == value if isinstance(value, list) else got[name] == value


def test_defaults_pass_their_own_checks_and_build_guard_limits() -> None:
    for device, defaults in DEVICES.items():
        for name, value in defaults.items():
            assert limits.check_value(name, value, value) == value, (device, name)
    ankle = ankle_guard_limits(ANKLE_DEFAULTS)
    assert ankle.command_limits == (300.0,) and ankle.command_timeout_s == 0.02
    assert ankle.measurement_ranges[5] == (-60.0, 250.0)  # torque
    assert ankle.directional[0].hi == 100.0 and ankle.directional[1].lo == -20.0
    arm = joint_guard_limits(ARM_DEFAULTS, 2, with_force=True, n_force=2)
    assert arm.command_limits == (1000.0, 1000.0) and len(arm.measurement_ranges) == 6
    leg = joint_guard_limits(LEG_DEFAULTS, 2)
    assert leg.command_limits == (200.0, 200.0) and leg.measurement_ranges[3] == (-50.0, 50.0)


def test_a_partial_file_is_completed_with_defaults(tmp_path: pathlib.Path) -> None:
    path = write(tmp_path, {'/**': {'ros__parameters': {'safety': {
        'max_motor_velocity_rad_s': 150.0}}}})
    values = load_safety_file(path, 'ankle')
    assert values['safety.max_motor_velocity_rad_s'] == 150.0
    assert values['safety.command_timeout_s'] == ANKLE_DEFAULTS['safety.command_timeout_s']


@pytest.mark.parametrize('content, match', [
    ({'ankle_plant': {'ros__parameters': {'safety': {}}}}, "exactly '/\\*\\*"),
    ({'/**': {'ros__parameters': {}}, 'torque_loop': {}}, "exactly '/\\*\\*"),
    ({'/**': {'parameters': {}}}, "exactly '/\\*\\*"),
    ({'/**': ['ros__parameters']}, "exactly '/\\*\\*"),
    ([1, 2], "exactly '/\\*\\*"),
    ('', "exactly '/\\*\\*"),
    ('/**: {ros__parameters: {safety: {max_motor_velocity_rad_s: [}}}', 'cannot read'),
    ({'/**': {'ros__parameters': {'safety': {'max_motor_velocity': 1.0}}}},
     "unknown ankle safety parameters \\['safety.max_motor_velocity'\\]"),
    ({'/**': {'ros__parameters': {'max_torque_nm': 1.0}}}, 'unknown ankle safety'),
])
def test_bad_files_are_refused_with_the_reason(tmp_path: pathlib.Path, content: object,
                                               match: str) -> None:
    with pytest.raises(SafetyFileError, match=match):
        load_safety_file(write(tmp_path, content), 'ankle')


@pytest.mark.parametrize('name, value, match', [
    ('max_motor_velocity_rad_s', '.nan', 'finite number > 0'),
    ('max_motor_velocity_rad_s', '.inf', 'finite number > 0'),
    ('max_motor_velocity_rad_s', -300.0, 'finite number > 0'),
    ('max_motor_velocity_rad_s', 0.0, 'finite number > 0'),
    ('max_motor_velocity_rad_s', '"300"', 'finite number > 0'),
    ('max_motor_velocity_rad_s', 'true', 'finite number > 0'),
    ('max_command_lag_ticks', -1, 'non-negative integer'),
    ('max_command_lag_ticks', 2.5, 'non-negative integer'),
    ('max_command_lag_ticks', '"10"', 'non-negative integer'),
    ('torque_range_nm', '[250.0, -60.0]', 'lo < hi'),
    ('torque_range_nm', '[1.0, 1.0]', 'lo < hi'),
    ('torque_range_nm', '[.nan, 1.0]', 'lo < hi'),
    ('torque_range_nm', '[-.inf, 1.0]', 'lo < hi'),
    ('torque_range_nm', '[1.0]', r'\[lo, hi\] pair'),
    ('torque_range_nm', '[1.0, 2.0, 3.0]', r'\[lo, hi\] pair'),
    ('torque_range_nm', '["a", "b"]', r'\[lo, hi\] pair'),
    ('torque_range_nm', '5.0', r'\[lo, hi\] pair'),
])
def test_bad_values_are_refused_with_the_reason(tmp_path: pathlib.Path, name: str,
                                                value: object, match: str) -> None:
    text = yaml.safe_dump({'/**': {'ros__parameters': {'safety': {
        k.split('.', 1)[1]: v for k, v in ANKLE_DEFAULTS.items() if k != f'safety.{name}'}}}})
    text = text.replace('    safety:\n', f'    safety:\n      {name}: {value}\n', 1)
    path = write(tmp_path, text)
    with pytest.raises(SafetyFileError, match=match) as info:
        load_safety_file(path, 'ankle')
    assert f'safety.{name}' in str(info.value)


def test_unknown_device_and_missing_file(tmp_path: pathlib.Path) -> None:
    with pytest.raises(SafetyFileError, match='unknown device'):
        load_safety_file(PACKAGED['ankle'], 'wheelchair')
    with pytest.raises(SafetyFileError, match='cannot read'):
        load_safety_file(tmp_path / 'missing.yaml', 'ankle')
    # an arm file is not an ankle file
    with pytest.raises(SafetyFileError, match='unknown ankle safety parameters'):
        load_safety_file(PACKAGED['arm'], 'ankle')


def test_a_file_beyond_the_guard_limits_is_unusable(tmp_path: pathlib.Path) -> None:
    """The loader checks types; the GuardLimits builder refuses what the guard cannot use."""
    values = load_safety_file(safety_file(tmp_path, command_timeout_s=5.0), 'ankle')
    with pytest.raises(ValueError, match=r'command_timeout_s must be in \(0, 1\]'):
        ankle_guard_limits(values)
    assert math.isfinite(values['safety.command_timeout_s'])
