# SPDX-License-Identifier: Apache-2.0
"""Each node's console script starts with ``--ros-args -p ...`` and stops cleanly on SIGINT."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[4]
INSTALL = ROOT / 'ros2_ws' / 'install'

# (package, executable, topic the node subscribes to last in its constructor, arguments):
# the test sends SIGINT once that subscription is visible, i.e. the node is fully up
NODES = [
    ('exo_plant_sim', 'ankle_plant', '/exo/motor_command',
     ['-p', 'delay_s:=0.004', '-p', 'seed:=3']),
    ('exo_plant_sim', 'ankle_plant', '/exo/motor_command',
     ['-p', 'mode:=realtime', '-p', 'rate_hz:=1000.0']),
    ('exo_high_level', 'torque_profile', '/exo/sensors', ['-p', 'time.peak_torque_nm:=30.0']),
    ('exo_low_level', 'torque_loop', '/exo/torque_setpoint', ['-p', 'pd.kp_rad_per_nm:=0.05']),
    ('exo_metabolic', 'metabolic_estimator', '/metabolic/breath', []),
    ('exo_plant_sim', 'knee_ankle_leg', '/exo/torque_setpoint', ['-p', 'seed:=2']),
    ('exo_plant_sim', 'hip_leg', '/exo/torque_setpoint',
     ['-p', 'mode:=realtime', '-p', 'human_frequency_hz:=1.2']),
    ('exo_high_level', 'torque_profile', '/exo/hip_sensors', ['-p', 'generator:=admittance']),
    ('exo_high_level', 'torque_profile', '/exo/knee_ankle_sensors',
     ['-p', 'generator:=energy_shaping', '-p', 'energy_shaping.strategy:=vsd']),
]


def _env(rclpy_context) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(rclpy_context.get_domain_id())
    return env


@pytest.mark.parametrize('pkg,exe,topic,args', NODES)
def test_node_starts_and_stops_cleanly(pkg, exe, topic, args, rclpy_context, make_node,
                                       spin_until, tmp_path) -> None:
    from rclpy.node import Node
    observer = make_node(Node, f'observer_{exe}')
    script = INSTALL / pkg / 'lib' / pkg / exe
    proc = subprocess.Popen([str(script), '--ros-args', *args], env=_env(rclpy_context),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        up = spin_until(lambda: observer.count_subscribers(topic) >= 1
                        or proc.poll() is not None, timeout_s=30.0)
        assert up and proc.poll() is None, proc.communicate(timeout=10)
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err, err


def test_recorder_script_writes_a_readable_bag_on_sigint(rclpy_context, make_node, spin_until,
                                                         tmp_path) -> None:
    from rclpy.node import Node
    observer = make_node(Node, 'observer_recorder')
    bag = tmp_path / 'bag'
    script = INSTALL / 'exo_bringup' / 'lib' / 'exo_bringup' / 'recorder'
    proc = subprocess.Popen([str(script), '--ros-args', '-p', f'output:={bag}',
                             '-p', 'storage:=sqlite3'], env=_env(rclpy_context),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the ground-truth subscription is created last: the bag is open with every connection
        assert spin_until(lambda: observer.count_subscribers('/exo/low_level/faults') >= 1
                          or proc.poll() is not None, timeout_s=30.0)
        assert proc.poll() is None, proc.communicate(timeout=10)
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert (bag / 'metadata.yaml').is_file(), (out, err, list(tmp_path.rglob('*')))
    from exo_bringup import bagio
    assert '/exo/sensors' in bagio.bag_info(bag)['topics']


def test_graph_script_runs_a_configuration(tmp_path) -> None:
    script = INSTALL / 'exo_bringup' / 'lib' / 'exo_bringup' / 'graph'
    res = subprocess.run([str(script), '--strides', '2'], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert 'real time' in res.stdout


def test_bad_parameter_fails_with_reason(rclpy_context) -> None:
    script = INSTALL / 'exo_low_level' / 'lib' / 'exo_low_level' / 'torque_loop'
    res = subprocess.run([str(script), '--ros-args', '-p', 'controller:=nonsense'],
                         capture_output=True, text=True, timeout=60, env=_env(rclpy_context))
    assert res.returncode != 0
    assert 'controller must be one of' in res.stderr
