# SPDX-License-Identifier: Apache-2.0
"""The pure guard's fault bits and states are the exo_msgs constants."""

from __future__ import annotations

import pytest

from exo_safety import guard

msg = pytest.importorskip('exo_msgs.msg')


def test_fault_bits_equal_fault_status() -> None:
    names = [n for n in dir(guard) if n.startswith('FAULT_')]
    assert len(names) == 7
    for name in names:
        assert getattr(guard, name) == getattr(msg.FaultStatus, name), name


def test_fault_status_bits_are_distinct_powers_of_two() -> None:
    bits = [getattr(msg.FaultStatus, n) for n in dir(msg.FaultStatus)
            if n.startswith('FAULT_') and n != 'FAULT_NONE']
    assert len(set(bits)) == len(bits)
    assert all(b > 0 and b & (b - 1) == 0 for b in bits)


def test_drive_states_equal_drive_state_msg() -> None:
    for state in guard.DriveState:
        assert state.value == getattr(msg.DriveState, f'STATE_{state.name}')
    assert len(guard.DriveState) == len([n for n in dir(msg.DriveState)
                                         if n.startswith('STATE_')])
