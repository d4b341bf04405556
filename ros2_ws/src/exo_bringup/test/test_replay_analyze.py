# SPDX-License-Identifier: Apache-2.0
"""Bag replay republishes every message; analyze reproduces the demo's metrics from the bag."""

from __future__ import annotations

import json
import pathlib
import subprocess

import pytest

from exo_bringup.demo import run_demo
from exo_bringup.replay import replay

ROOT = pathlib.Path(__file__).resolve().parents[4]


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> tuple[pathlib.Path, dict]:
    out = tmp_path_factory.mktemp('replay') / 'run'
    summary = run_demo(strides=2, out=out, seed=2, storage='sqlite3', show_progress=False)
    return out / 'bag', summary


def test_replay_republishes_every_message_remapped(bag, make_node, spin_until, executor) -> None:
    from rclpy.node import Node

    from exo_msgs.msg import AnkleSensors
    path, summary = bag
    sink = make_node(Node, 'replay_sink')
    got: list[int] = []
    sink.create_subscription(AnkleSensors, '/replayed/sensors', lambda m: got.append(m.tick), 1000)
    source = make_node(Node, 'replay_source')
    ticks = summary['run']['ticks']
    counts = replay(path, 0.0, {'/exo/sensors': '/replayed/sensors'}, ['/exo/sensors'], source,
                    spin=executor.spin_once)
    assert counts == {'/replayed/sensors': ticks}
    assert spin_until(lambda: len(got) == ticks, timeout_s=10.0)
    assert got == list(range(ticks))


def test_analyze_cli_matches_demo_summary(bag) -> None:
    path, summary = bag
    res = subprocess.run([str(ROOT / 'exo'), 'analyze', str(path), '--json'],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout)
    assert got['rmse_nm_mean'] == pytest.approx(summary['metrics']['rmse_nm_mean'], rel=1e-12)
    assert got['topics']['/exo/sensors'] == summary['run']['ticks']
    bad = subprocess.run([str(ROOT / 'exo'), 'analyze', str(path.parent)], capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and 'not a rosbag2 folder' in bad.stderr


def test_launch_files_compile() -> None:
    for launch in (ROOT / 'ros2_ws' / 'src' / 'exo_bringup' / 'launch').glob('*.launch.py'):
        compile(launch.read_text(), str(launch), 'exec')


def test_committed_sample_bag_stays_readable() -> None:
    """bags/samples/ holds a small demo bag: the current analysis must read it unchanged."""
    sample = ROOT / 'bags' / 'samples' / 'demo_full_h1_pd_2strides'
    summary = json.loads((sample / 'summary.json').read_text())
    from exo_bringup import analysis, bagio
    traces = analysis.bag_traces(sample / 'bag')
    metrics = analysis.traces_metrics(traces)
    assert metrics['strides'] == summary['metrics']['strides'] == 2
    assert metrics['rmse_nm_mean'] == pytest.approx(summary['metrics']['rmse_nm_mean'], rel=1e-12)
    assert set(bagio.ANKLE_TOPICS) <= set(bagio.bag_info(sample / 'bag')['topics'])
