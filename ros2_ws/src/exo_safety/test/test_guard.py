# SPDX-License-Identifier: Apache-2.0
"""DriveGuard (pure): arming state machine, freshness by the passed clock only, tick
plausibility, command limits, directional limits, measurement plausibility."""

from __future__ import annotations

import math

import pytest

from exo_safety import guard as g
from exo_safety.guard import DirectionalLimit, DriveGuard, DriveState, GuardLimits

TIMEOUT_S = 0.02
LIMITS = GuardLimits(command_limits=(300.0,), command_timeout_s=TIMEOUT_S,
                     max_command_lag_ticks=10,
                     measurement_ranges=((-60.0, 250.0), (-1.2, 1.2)),
                     directional=(DirectionalLimit(measurement=0, lo=-math.inf, hi=100.0),),
                     command_names=('velocity',), measurement_names=('torque', 'angle'))
OK = (0.0, 0.0)  # plausible measurements, inside every directional limit


def armed_guard(now_s: float = 0.0) -> DriveGuard:
    guard = DriveGuard(LIMITS)
    assert guard.offer(now_s, 5, 5, (10.0,)) == 0
    assert guard.arm(now_s) == (True, 'armed')
    return guard


def test_starts_disarmed_and_holds_zero() -> None:
    guard = DriveGuard(LIMITS)
    assert guard.state is DriveState.DISARMED and not guard.armed
    assert guard.offer(0.0, 0, 0, (50.0,)) == 0  # accepted, but not applied
    assert guard.output(0.001, OK) == ((0.0,), g.FAULT_DISARMED)


def test_arm_refused_without_a_fresh_stream_with_reason() -> None:
    guard = DriveGuard(LIMITS)
    ok, text = guard.arm(1.0)
    assert not ok and 'no plausible motor command' in text and '20 ms' in text
    guard.offer(1.0, 3, 3, (1.0,))
    ok, _ = guard.arm(1.0 + 2 * TIMEOUT_S)  # the one command is too old by now
    assert not ok and guard.state is DriveState.DISARMED
    guard.offer(2.0, 4, 4, (1.0,))
    assert guard.arm(2.0 + 0.5 * TIMEOUT_S) == (True, 'armed')
    assert guard.arm(2.0 + 0.5 * TIMEOUT_S) == (True, 'already armed')


def test_lockstep_arming_needs_no_stream() -> None:
    guard = DriveGuard(LIMITS, require_fresh_stream_to_arm=False)
    assert guard.arm(0.0) == (True, 'armed')
    out, flags = guard.filter_lockstep(0, 0, (42.0,), OK)
    assert out == (42.0,) and flags == 0


def test_armed_applies_commands_and_a_stop_latches_until_reset_then_arm() -> None:
    guard = armed_guard()
    assert guard.output(0.001, OK) == ((10.0,), 0)
    assert guard.stop(g.FAULT_ESTOP, 'e-stop') is True
    assert guard.stop(g.FAULT_STALE_COMMAND, 'again') is False  # already latched: or-ed in
    assert guard.state is DriveState.STOPPED
    assert guard.stop_flags == g.FAULT_ESTOP | g.FAULT_STALE_COMMAND and guard.estops == 1
    # fresh commands keep arriving: the motor stays at zero, arming is refused
    for k in range(6, 20):
        guard.offer(0.001 * k, k, k, (10.0,))
        assert guard.output(0.001 * k, OK) == ((0.0,), g.FAULT_ESTOP | g.FAULT_STALE_COMMAND)
    ok, text = guard.arm(0.02)
    assert not ok and 'reset first' in text and 'e-stop' in text
    ok, text = guard.reset()
    assert ok and 'cleared' in text and guard.state is DriveState.DISARMED
    assert guard.stop_flags == 0
    # reset alone moves nothing: the command before the reset is forgotten
    assert guard.output(0.021, OK) == ((0.0,), g.FAULT_DISARMED)
    guard.offer(0.022, 21, 21, (7.0,))
    assert guard.arm(0.022)[0]
    assert guard.output(0.023, OK) == ((7.0,), 0)


def test_reset_when_not_stopped_disarms() -> None:
    guard = armed_guard()
    ok, text = guard.reset()
    assert ok and 'was armed' in text and guard.state is DriveState.DISARMED


def test_stream_loss_is_a_protective_stop_by_the_passed_clock() -> None:
    guard = armed_guard(now_s=10.0)
    assert guard.output(10.0 + 0.9 * TIMEOUT_S, OK) == ((10.0,), 0)
    out, flags = guard.output(10.0 + 1.1 * TIMEOUT_S, OK)
    assert out == (0.0,) and flags == g.FAULT_STALE_COMMAND
    assert guard.state is DriveState.STOPPED and guard.stale_trips == 1
    assert 'no plausible motor command' in guard.reason


def test_a_far_future_tick_is_rejected_and_never_extends_freshness() -> None:
    """The issue's first unsafe case: one command with a huge tick disabled the watchdog."""
    guard = armed_guard(now_s=0.0)
    for tick in (6, 1000, 2**63 - 1, 2**64 - 1):
        assert guard.offer(0.01, tick, 5, (10.0,)) == g.FAULT_TICK_IMPLAUSIBLE
    assert guard.rejected_by_flag == {g.FAULT_TICK_IMPLAUSIBLE: 4}
    # the refused command does not keep the last one in force: zero applies at once
    assert guard.output(0.011, OK) == ((0.0,), g.FAULT_TICK_IMPLAUSIBLE)
    # and freshness still counts from the last accepted command (t = 0)
    out, flags = guard.output(1.1 * TIMEOUT_S, OK)
    assert out == (0.0,) and flags == g.FAULT_STALE_COMMAND
    assert guard.state is DriveState.STOPPED


def test_stale_repeated_and_backwards_ticks_are_rejected() -> None:
    guard = armed_guard()  # accepted tick 5
    assert guard.offer(0.001, 20, 40, (1.0,)) == g.FAULT_TICK_IMPLAUSIBLE  # lag 20 > 10
    assert guard.offer(0.001, 30, 40, (1.0,)) == 0                         # lag 10: ok
    assert guard.offer(0.002, 35, 40, (1.0,)) == 0
    assert guard.offer(0.003, 33, 40, (1.0,)) == g.FAULT_TICK_IMPLAUSIBLE  # older than 35
    assert guard.offer(0.004, 35, 40, (1.0,)) == g.FAULT_TICK_IMPLAUSIBLE  # a repeat
    assert 'not newer than the last accepted 35' in guard.last_reject_text
    assert guard.offer(0.005, -1, 40, (1.0,)) == g.FAULT_TICK_IMPLAUSIBLE
    assert guard.accepted == 3 and guard.rejected == 4


def test_a_repeated_command_does_not_extend_freshness() -> None:
    guard = armed_guard(now_s=0.0)  # accepted tick 5 at t = 0
    for k in range(1, 10):  # a stuck upstream repeats it while the drive's ticks advance
        assert guard.offer(0.002 * k, 5, 5 + k, (10.0,)) == g.FAULT_TICK_IMPLAUSIBLE
    assert guard.output(1.1 * TIMEOUT_S, OK) == ((0.0,), g.FAULT_STALE_COMMAND)


@pytest.mark.parametrize('value, flag', [
    (math.nan, g.FAULT_NONFINITE_INPUT), (math.inf, g.FAULT_NONFINITE_INPUT),
    (-math.inf, g.FAULT_NONFINITE_INPUT), (300.0001, g.FAULT_OUT_OF_RANGE_COMMAND),
    (-1e300, g.FAULT_OUT_OF_RANGE_COMMAND)])
def test_bad_commands_are_rejected_not_clipped(value: float, flag: int) -> None:
    guard = armed_guard()
    assert guard.offer(0.001, 6, 6, (value,)) == flag
    assert guard.output(0.002, OK) == ((0.0,), flag)
    assert guard.state is DriveState.ARMED  # dropped, not a stop; the stream ages
    assert guard.offer(0.003, 7, 7, (300.0,)) == 0  # the limit itself is allowed
    assert guard.output(0.004, OK) == ((300.0,), 0)


def test_wrong_channel_count_is_rejected() -> None:
    guard = armed_guard()
    assert guard.offer(0.001, 6, 6, (1.0, 2.0)) == g.FAULT_OUT_OF_RANGE_COMMAND
    assert '2 channels' in guard.last_reject_text


@pytest.mark.parametrize('measurements', [
    (math.nan, 0.0), (0.0, math.inf), (-1e6, 0.0), (251.0, 0.0), (0.0, 1e300), (0.0, -1.3)])
def test_an_implausible_measurement_is_a_latched_protective_stop(measurements) -> None:
    guard = armed_guard()
    out, flags = guard.output(0.001, measurements)
    assert out == (0.0,) and flags == g.FAULT_IMPLAUSIBLE_MEASUREMENT
    assert guard.state is DriveState.STOPPED and guard.implausible_measurements == 1
    assert 'outside the physical range' in guard.reason
    guard.offer(0.002, 6, 6, (10.0,))
    assert guard.output(0.003, OK)[0] == (0.0,)  # good samples again: still stopped


def test_directional_limit_lets_the_command_only_unload() -> None:
    guard = armed_guard()
    guard.offer(0.001, 6, 6, (10.0,))
    assert guard.output(0.002, (120.0, 0.0)) == ((0.0,), 0)    # above 100: no winding
    guard.offer(0.003, 7, 7, (-10.0,))
    assert guard.output(0.004, (120.0, 0.0)) == ((-10.0,), 0)  # unwinding allowed
    guard.offer(0.005, 8, 8, (10.0,))
    assert guard.output(0.006, (99.0, 0.0)) == ((10.0,), 0)    # inside: as commanded


def test_negative_sign_directional_limit() -> None:
    limits = GuardLimits(command_limits=(1.0,), command_timeout_s=0.1, max_command_lag_ticks=0,
                         measurement_ranges=((-10.0, 10.0),),
                         directional=(DirectionalLimit(0, -1.0, 1.0, sign=-1),))
    guard = DriveGuard(limits, require_fresh_stream_to_arm=False)
    guard.arm(0.0)
    assert guard.filter_lockstep(0, 0, (1.0,), (2.0,))[0] == (1.0,)   # lowers it: allowed
    assert guard.filter_lockstep(1, 1, (-1.0,), (2.0,))[0] == (0.0,)  # raises it: blocked
    assert guard.filter_lockstep(2, 2, (1.0,), (-2.0,))[0] == (0.0,)


@pytest.mark.parametrize('kwargs, match', [
    ({'command_limits': ()}, 'at least one'),
    ({'command_limits': (0.0,)}, 'finite and > 0'),
    ({'command_limits': (math.inf,)}, 'finite and > 0'),
    ({'command_timeout_s': 0.0}, r'\(0, 1\]'),
    ({'command_timeout_s': 2.0}, r'\(0, 1\]'),
    ({'command_timeout_s': math.nan}, r'\(0, 1\]'),
    ({'max_command_lag_ticks': -1}, r'\[0, 1000\]'),
    ({'measurement_ranges': ((1.0, 1.0),)}, 'lo < hi'),
    ({'measurement_ranges': ((math.nan, 1.0),)}, 'lo < hi'),
    ({'directional': (DirectionalLimit(3, 0.0, 1.0),)}, 'missing channel'),
    ({'command_names': ('a', 'b')}, 'command_names'),
])
def test_guard_limits_are_validated(kwargs, match) -> None:
    base = dict(command_limits=(1.0,), command_timeout_s=0.02, max_command_lag_ticks=10,
                measurement_ranges=((-1.0, 1.0),))
    with pytest.raises(ValueError, match=match):
        GuardLimits(**{**base, **kwargs})


def test_directional_limit_is_validated() -> None:
    with pytest.raises(ValueError, match='lo < hi'):
        DirectionalLimit(0, 1.0, 1.0)
    with pytest.raises(ValueError, match='sign'):
        DirectionalLimit(0, 0.0, 1.0, sign=0)
