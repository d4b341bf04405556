# SPDX-License-Identifier: Apache-2.0
"""Every shipped parameter file is what rcl parses, and the graph runner reads the same files.

rcl's own parser (rcl_yaml_param_parser) runs when rclpy initialises a context with
``--ros-args --params-file FILE``: a file launch_ros would hand to a node and that rcl rejects
("Cannot have a value before ros__parameters") makes that init fail, as it kills the node.
"""

from __future__ import annotations

import pathlib

import pytest

from exo_bringup.graph import GRAPH_DEFAULTS, load_config

CONFIG_DIR = pathlib.Path(__file__).resolve().parents[1] / 'config'
SHIPPED = sorted(CONFIG_DIR.glob('*.yaml'))


def rcl_parse(path: pathlib.Path) -> None:
    """Raise rclpy's RCLError (a RuntimeError) with rcl's message if rcl refuses ``path``."""
    rclpy = pytest.importorskip('rclpy')
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(path)])
    context.try_shutdown()


def test_config_folder_is_not_empty() -> None:
    assert {p.name for p in SHIPPED} >= {'ankle_demo.yaml', 'ankle_drive.yaml', 'hilo.yaml',
                                         'arm.yaml', 'knee_ankle.yaml', 'hip.yaml'}


@pytest.mark.parametrize('path', SHIPPED, ids=lambda p: p.name)
def test_shipped_parameter_file_is_accepted_by_rcl(path) -> None:
    rcl_parse(path)


def test_rcl_rejects_a_top_level_value_as_a_lab_pc_would(tmp_path) -> None:
    bad = tmp_path / 'old_layout.yaml'
    bad.write_text('graph:\n  mode: lockstep\nankle_plant:\n  ros__parameters: {seed: 1}\n')
    with pytest.raises(RuntimeError, match='Cannot have a value before ros__parameters'):
        rcl_parse(bad)


def test_graph_loader_reads_settings_wildcard_and_node_sections(tmp_path) -> None:
    path = tmp_path / 'graph.yaml'
    path.write_text(
        'graph: {ros__parameters: {mode: realtime, strides: 4}}\n'
        '/**: {ros__parameters: {safety: {max_torque_nm: 70.0}, rate_hz: 250.0}}\n'
        'torque_loop: {ros__parameters: {controller: pid, rate_hz: 500.0, pd: {kd_s: 0.02}}}\n')
    rcl_parse(path)
    config = load_config(path)
    assert config['graph'] == {**GRAPH_DEFAULTS, 'mode': 'realtime', 'strides': 4}
    assert config['torque_loop'] == {'safety.max_torque_nm': 70.0, 'rate_hz': 500.0,
                                     'controller': 'pid', 'pd.kd_s': 0.02}
    assert config['ankle_plant'] == {'safety.max_torque_nm': 70.0, 'rate_hz': 250.0}


@pytest.mark.parametrize('text,match', [
    ('graph: {mode: lockstep}\n', "'graph' must hold only ros__parameters"),
    ('graph: {ros__parameters: {speed: 2}}\n', 'unknown graph settings'),
    ('torque_loop: {controller: pd}\n', "'torque_loop' must hold only ros__parameters"),
    ('arm_plant: {ros__parameters: {}}\n', 'unknown sections'),
])
def test_graph_loader_refuses_what_rcl_would_refuse(tmp_path, text, match) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_config(path)


def test_demo_configuration_keeps_its_settings() -> None:
    config = load_config(CONFIG_DIR / 'ankle_demo.yaml')
    assert config['graph']['mode'] == 'lockstep' and config['graph']['strides'] == 30
    assert config['torque_profile']['time.peak_torque_nm'] == pytest.approx(45.0)
    assert config['torque_loop']['pd.kp_rad_per_nm'] == pytest.approx(0.093)
