# SPDX-License-Identifier: Apache-2.0
"""./exo demo: bag contents, summary, figure, and bad input."""

from __future__ import annotations

import json
import pathlib
import subprocess

import pytest

from exo_bringup import analysis, bagio
from exo_bringup.demo import DemoError, run_demo

ROOT = pathlib.Path(__file__).resolve().parents[4]


@pytest.fixture(scope='module')
def demo_out(tmp_path_factory: pytest.TempPathFactory) -> tuple[pathlib.Path, dict]:
    out = tmp_path_factory.mktemp('demo') / 'run'
    summary = run_demo(strides=3, out=out, seed=4, show_progress=False)
    return out, summary


def test_demo_writes_complete_folder(demo_out) -> None:
    out, summary = demo_out
    assert (out / 'bag' / 'metadata.yaml').is_file()
    assert (out / 'torque_tracking.png').stat().st_size > 10_000
    on_disk = json.loads((out / 'summary.json').read_text())
    assert on_disk['seed'] == 4
    assert on_disk['metrics']['strides'] == 3
    assert len(on_disk['metrics']['rmse_nm_per_stride']) == 3
    assert on_disk['parameters']['torque_loop']['pd.kp_rad_per_nm'] == pytest.approx(0.093)
    assert not list(out.parent.glob('.*.partial'))


def test_demo_bag_holds_every_topic_with_expected_counts(demo_out) -> None:
    out, summary = demo_out
    info = bagio.bag_info(out / 'bag')
    topics = info['topics']
    ticks = summary['run']['ticks']
    for topic in ('/exo/sensors', '/exo/ground_truth', '/exo/torque_setpoint',
                  '/exo/motor_command'):
        assert topics[topic]['count'] == ticks, topic
    # one stride summary per completed stride, one gait event per heel strike (strides 0..3)
    assert topics['/exo/stride_summary']['count'] == 3
    assert topics['/exo/gait_phase']['count'] == 4
    assert set(bagio.ANKLE_TOPICS) <= set(topics)
    assert info['custom_data']['seed'] == '4'
    # the bag carries the message definitions: a fresh typestore built from the bag reads it
    from rosbags.highlevel import AnyReader
    with AnyReader([out / 'bag']) as reader:  # no default typestore: definitions from the bag
        conn = next(c for c in reader.connections if c.topic == '/exo/motor_command')
        raw = next(reader.messages(connections=[conn]))[2]
        msg = reader.deserialize(raw, conn.msgtype)
        assert msg.controller == 'pd'


def test_summary_matches_independent_recomputation_from_bag(demo_out) -> None:
    out, summary = demo_out
    traces = analysis.bag_traces(out / 'bag')
    strides = analysis.segment_strides(traces['stride_index'], traces['time_since_heel_strike_s'],
                                       traces['torque_nm'], traces['desired_torque_nm'])
    import numpy as np
    rmse = [float(np.sqrt(np.mean((m - d) ** 2))) for m, d in strides]
    np.testing.assert_allclose(rmse, summary['metrics']['rmse_nm_per_stride'], rtol=1e-12)


def test_existing_output_folder_is_refused(demo_out) -> None:
    out, _ = demo_out
    with pytest.raises(DemoError, match='already exists'):
        run_demo(strides=3, out=out, seed=1, show_progress=False)


def _exo_demo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / 'exo'), 'demo', *args], capture_output=True, text=True,
                          timeout=300)


def test_bad_arguments_give_one_line_and_nonzero_exit(tmp_path: pathlib.Path) -> None:
    res = _exo_demo('--strides', 'many')
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "expected an integer, got 'many'" in res.stderr
    for bad in ('1', '99999999999999999999', '-3'):
        res = _exo_demo('--strides', bad, '--out', str(tmp_path / 'x'))
        assert res.returncode == 2 and 'argument --strides: must be in [2, ' in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert not (tmp_path / 'x').exists()


def test_unwritable_output_gives_one_line(tmp_path: pathlib.Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a folder')
    res = _exo_demo('--out', str(blocker / 'sub' / 'run'), '--strides', '2')
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert 'cannot create' in res.stderr


def test_interrupted_run_leaves_nothing_that_looks_complete(tmp_path, monkeypatch) -> None:
    from exo_bringup import demo

    def boom(*args, **kwargs):
        raise DemoError('simulated failure in the middle of the run')

    monkeypatch.setattr(demo, '_run', boom)
    with pytest.raises(DemoError):
        run_demo(strides=3, out=tmp_path / 'run', seed=1, show_progress=False)
    assert list(tmp_path.iterdir()) == []
