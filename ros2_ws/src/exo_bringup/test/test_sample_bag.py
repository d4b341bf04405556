# SPDX-License-Identifier: Apache-2.0
"""The committed sample bag speaks today's interfaces and keeps one clock.

Each connection's type hash (RIHS01) is computed from the message definition embedded in the bag
(parsed into an empty rosbags typestore, nothing else) and compared with the hash rosidl
generated for the built interface (``share/<pkg>/msg/<Type>.json`` on AMENT_PREFIX_PATH): a
message layout changed since the bag was written makes the test fail, and the bag must be
regenerated (``./exo demo --strides 2 --seed 1 --out bags/samples/demo_full_h1_pd_2strides``).
"""

from __future__ import annotations

import json
import os
import pathlib
import re

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[4]
SAMPLE = ROOT / 'bags' / 'samples' / 'demo_full_h1_pd_2strides'
_MSG_SPLIT = re.compile(r'^=+\nMSG: (\S+)\n', re.M)


def built_type_hash(msgtype: str) -> str:
    """RIHS01 hash of the built interface ``pkg/msg/Type`` (rosidl's type description JSON)."""
    pkg, kind, name = msgtype.split('/')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        path = pathlib.Path(prefix, 'share', pkg, kind, f'{name}.json')
        if prefix and path.is_file():
            hashes = json.loads(path.read_text())['type_hashes']
            return next(h['hash_string'] for h in hashes if h['type_name'] == msgtype)
    raise FileNotFoundError(f'no built type description of {msgtype} on AMENT_PREFIX_PATH')


def embedded_type_hash(msgtype: str, msgdef: str) -> str:
    """RIHS01 hash of a bag's embedded (ros2msg) definition, from that text alone."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.EMPTY)
    parts = _MSG_SPLIT.split(msgdef)
    types = dict(get_types_from_msg(parts[0], msgtype))
    for name, text in zip(parts[1::2], parts[2::2], strict=True):
        types.update(get_types_from_msg(text, name if '/msg/' in name
                                        else name.replace('/', '/msg/', 1)))
    store.register(types)
    return store.hash_rihs01(msgtype)


def _connections() -> list:
    from rosbags.highlevel import AnyReader

    from exo_bringup.bagio import typestore
    with AnyReader([SAMPLE / 'bag'], default_typestore=typestore()) as reader:
        return list(reader.connections)


def test_sample_bag_type_hashes_match_the_built_interfaces() -> None:
    connections = _connections()
    assert {c.topic for c in connections} >= {'/exo/sensors', '/exo/torque_setpoint',
                                              '/exo/motor_command'}
    meta = yaml.safe_load((SAMPLE / 'bag' / 'metadata.yaml').read_text())
    recorded = {t['topic_metadata']['name']: t['topic_metadata'].get('type_description_hash')
                for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    stale = []
    for conn in connections:
        want = built_type_hash(conn.msgtype)
        got = embedded_type_hash(conn.msgtype, conn.msgdef.data)
        if got != want or recorded.get(conn.topic) not in (want, '', None):
            stale.append(f'{conn.topic} ({conn.msgtype}): bag {got} / metadata '
                         f'{recorded.get(conn.topic)!r}, built {want}')
    assert not stale, 'regenerate the sample bag: ' + '; '.join(stale)


def test_embedded_hash_sees_a_changed_layout() -> None:
    """The check above can fail: one field more gives another hash."""
    conn = next(c for c in _connections() if c.msgtype == 'exo_msgs/msg/TorqueSetpoint')
    changed = conn.msgdef.data.replace('uint64 tick', 'uint64 tick\nfloat64 extra_nm', 1)
    assert changed != conn.msgdef.data
    assert embedded_type_hash(conn.msgtype, changed) != built_type_hash(conn.msgtype)


def test_sample_bag_has_one_clock() -> None:
    """Every header stamp from the node clocks of one lockstep run, whose sim time starts at the
    wall-clock time of the run: a 2-stride run spans seconds, and viewers show its real date."""
    from exo_bringup import bagio
    stamps = []
    for topic, _, msg in bagio.read_messages(SAMPLE / 'bag'):
        header = getattr(msg, 'header', None)
        if header is not None:
            stamps.append((topic, header.stamp.sec + 1e-9 * header.stamp.nanosec))
    first = min(s for _, s in stamps)
    late = sorted({topic for topic, s in stamps if s - first > 60.0})
    assert not late, f'stamps of {late} on another clock than the rest'
    assert first > 1.7e9  # 2023-11 or later: the run's date, not 1970


@pytest.mark.parametrize('name', ['summary.json'])
def test_sample_summary_uses_table_4_5_percent_of_peak(name) -> None:
    summary = json.loads((SAMPLE / name).read_text())
    m = summary['metrics']
    assert m['rmse_pct_peak'] == pytest.approx(100.0 * m['rmse_nm_mean'] / m['peak_desired_nm'])
    assert m['peak_desired_nm'] <= m['peak_desired_instantaneous_nm']


def test_sample_bag_placeholder_is_nan_before_the_first_heel_strike() -> None:
    """time_since_heel_strike_s is NaN until the first heel strike (never a 1e9 stand-in)."""
    import math

    from exo_bringup import bagio
    bag = bagio.Bag(SAMPLE / 'bag')
    times = [m.time_since_heel_strike_s for _, _, m in bag.messages(['/exo/torque_setpoint'])]
    first = next(i for i, t in enumerate(times) if not math.isnan(t))  # the first heel strike
    assert first > 0 and all(math.isnan(t) for t in times[:first])
    assert all(math.isfinite(t) and 0.0 <= t < 1e3 for t in times[first:])
