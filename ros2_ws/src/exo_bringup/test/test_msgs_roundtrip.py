# SPDX-License-Identifier: Apache-2.0
"""Every exo_msgs message round-trips through an in-process publisher/subscriber."""

from __future__ import annotations

import pathlib

import pytest

MSG_DIR = pathlib.Path(__file__).resolve().parents[2] / 'exo_msgs' / 'msg'
MSG_NAMES = sorted(p.stem for p in MSG_DIR.glob('*.msg'))


def _fill(msg: object, seed: int) -> None:
    """Give every field a non-default value derived from its type and position."""
    import array

    for i, (name, kind) in enumerate(msg.get_fields_and_field_types().items()):
        value = getattr(msg, name)
        k = seed + i + 1
        if kind == 'std_msgs/Header':
            value.stamp.sec = k
            value.stamp.nanosec = 1000 * k
            value.frame_id = f'frame{k}'
        elif kind == 'boolean':
            setattr(msg, name, True)
        elif kind == 'string':
            setattr(msg, name, f'text{k}')
        elif kind in ('float64', 'float32', 'double'):
            setattr(msg, name, k + 0.25)
        elif kind.startswith(('uint', 'int', 'octet')):
            setattr(msg, name, k)
        elif kind.startswith('sequence<double') or kind.startswith('sequence<float64'):
            setattr(msg, name, array.array('d', [k + 0.5, -k - 0.5, 0.125]))
        elif kind.startswith('sequence<string'):
            setattr(msg, name, [f'a{k}', f'b{k}'])
        else:
            raise AssertionError(f'test does not know how to fill {name}: {kind}')


#: float fields whose unit is the drive's, not the message's (no single suffix can name it)
MIXED_UNITS = {
    'DriveState.command_limits': 'per command channel of the drive: rad/s for the ankle '
                                 'velocity drive, N m for the arm and leg torque drives',
}


def test_every_message_has_header_and_no_unitless_floats() -> None:
    import importlib
    mod = importlib.import_module('exo_msgs.msg')
    assert len(MSG_NAMES) >= 13
    for exempt in MIXED_UNITS:  # an exemption names a field that exists
        msg_name, field = exempt.split('.')
        assert field in getattr(mod, msg_name).get_fields_and_field_types(), exempt
    for name in MSG_NAMES:
        fields = getattr(mod, name).get_fields_and_field_types()
        assert fields.get('header') == 'std_msgs/Header', name
        for field, kind in fields.items():
            if f'{name}.{field}' in MIXED_UNITS:
                continue
            if 'float' in kind or 'double' in kind:
                units = ('_rad', '_nm', '_s', '_w', '_m', '_n', '_v', '_hz', '_min', '_kg',
                         'phase', 'value', 'candidate', 'best', '_size', '_w_per_kg')
                assert any(u in field for u in units), f'{name}.{field} has no unit in its name'


@pytest.mark.parametrize('name', MSG_NAMES)
def test_message_round_trip(name: str, make_node, spin_until) -> None:
    import importlib

    from rclpy.node import Node
    cls = getattr(importlib.import_module('exo_msgs.msg'), name)
    node = make_node(Node, f'roundtrip_{name.lower()}')
    got: list[object] = []
    topic = f'/test/roundtrip/{name}'
    node.create_subscription(cls, topic, got.append, 10)
    pub = node.create_publisher(cls, topic, 10)
    assert spin_until(lambda: pub.get_subscription_count() >= 1)
    msg = cls()
    _fill(msg, 3)
    pub.publish(msg)
    assert spin_until(lambda: bool(got))
    assert got[0] == msg
    assert got[0] is not msg
