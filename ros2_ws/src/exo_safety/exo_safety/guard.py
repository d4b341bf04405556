# SPDX-License-Identifier: Apache-2.0
"""The drive-boundary guard: the last line of defence between a command stream and a motor.

Pure Python (no rclpy): every node that moves a motor (ankle_plant, canopen_drive, arm_plant,
knee_ankle_leg, hip_leg) owns one :class:`DriveGuard`, and the offline loop applies the same
object, so the lockstep graph and the offline loop stay equal. It trusts nothing upstream:

- **Arming** (IEC 80601-2-78 protective stop): the motor moves only in ``ARMED``; a guard starts
  ``DISARMED``. Any stop (e-stop, loss of the command stream, implausible measurement) latches
  ``STOPPED``; only :meth:`reset` (-> ``DISARMED``) and then :meth:`arm` move the motor again.
  A restarted upstream node changes nothing here; a restarted drive node comes up disarmed.
- **Freshness by the guard's own clock**: the caller passes its monotonic receive time
  (``now_s``); a message field (tick, stamp) never extends it. Armed and without an accepted
  command for ``command_timeout_s``: protective stop (FAULT_STALE_COMMAND).
- **Tick plausibility**: a command must answer a sample this node published, at most
  ``max_command_lag_ticks`` old; a future, stale or repeated tick is rejected and counted
  (FAULT_TICK_IMPLAUSIBLE).
- **Limits from the launch-time safety file** (read-only; :class:`GuardLimits`): a non-finite
  command or one beyond ``command_limits`` is rejected and counted (zero is applied);
  directional limits (:class:`DirectionalLimit`) let a command only move a measurement back
  inside its range (torque and position limits, as ros2_control enforces them after every
  controller).
- **Measurement plausibility**: a non-finite sample or one outside ``measurement_ranges``
  (physically impossible for the device) is a protective stop (FAULT_IMPLAUSIBLE_MEASUREMENT).

Fault bits equal exo_msgs/FaultStatus FAULT_* (checked in the tests).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from enum import IntEnum

FAULT_NONFINITE_INPUT = 1
FAULT_STALE_COMMAND = 8
FAULT_ESTOP = 64
FAULT_OUT_OF_RANGE_COMMAND = 1024
FAULT_TICK_IMPLAUSIBLE = 8192
FAULT_IMPLAUSIBLE_MEASUREMENT = 16384
FAULT_DISARMED = 65536


class DriveState(IntEnum):
    """exo_msgs/DriveState STATE_*."""

    DISARMED = 0
    ARMED = 1
    STOPPED = 2


@dataclasses.dataclass(frozen=True)
class DirectionalLimit:
    """Beyond ``[lo, hi]`` of measurement ``measurement``, command ``command`` may only act
    back towards the range: above ``hi`` it is capped at 0 (``sign`` +1: a positive command
    raises the measurement), below ``lo`` floored at 0.

    Attributes:
        measurement: index into the measurement vector.
        lo: lower bound (may be -inf).
        hi: upper bound (may be +inf).
        command: index into the command vector.
        sign: +1 if a positive command increases the measurement, -1 otherwise.
    """

    measurement: int
    lo: float
    hi: float
    command: int = 0
    sign: int = 1

    def __post_init__(self) -> None:
        if not self.lo < self.hi or math.isnan(self.lo) or math.isnan(self.hi):
            raise ValueError(f'directional limit needs lo < hi, got [{self.lo!r}, {self.hi!r}]')
        if self.sign not in (1, -1):
            raise ValueError(f'sign must be +1 or -1, got {self.sign!r}')


@dataclasses.dataclass(frozen=True)
class GuardLimits:
    """The hard limits of one drive, from the launch-time safety file.

    Attributes:
        command_limits: |command_i| <= command_limits[i] (rad/s for a velocity drive, N m for a
            torque drive); a command beyond is rejected, not clipped.
        command_timeout_s: armed, no accepted command for this long (wall time, the guard's
            clock): protective stop.
        max_command_lag_ticks: a command may answer a sample at most this many ticks old.
        measurement_ranges: (lo, hi) per measurement channel; outside: protective stop.
        directional: torque / position limits (see :class:`DirectionalLimit`).
        command_names, measurement_names: for the messages.
    """

    command_limits: tuple[float, ...]
    command_timeout_s: float
    max_command_lag_ticks: int
    measurement_ranges: tuple[tuple[float, float], ...]
    directional: tuple[DirectionalLimit, ...] = ()
    command_names: tuple[str, ...] = ()
    measurement_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.command_limits:
            raise ValueError('command_limits must name at least one channel')
        for i, limit in enumerate(self.command_limits):
            if not (math.isfinite(limit) and limit > 0.0):
                raise ValueError(f'command limit {i} must be finite and > 0, got {limit!r}')
        if not (math.isfinite(self.command_timeout_s) and 0.0 < self.command_timeout_s <= 1.0):
            raise ValueError(f'command_timeout_s must be in (0, 1] s, got '
                             f'{self.command_timeout_s!r}')
        if not 0 <= self.max_command_lag_ticks <= 1000:
            raise ValueError(f'max_command_lag_ticks must be in [0, 1000], got '
                             f'{self.max_command_lag_ticks!r}')
        for i, (lo, hi) in enumerate(self.measurement_ranges):
            if not lo < hi or math.isnan(lo) or math.isnan(hi):
                raise ValueError(f'measurement range {i} needs lo < hi, got [{lo!r}, {hi!r}]')
        n_cmd, n_meas = len(self.command_limits), len(self.measurement_ranges)
        for rule in self.directional:
            if not (0 <= rule.command < n_cmd and 0 <= rule.measurement < n_meas):
                raise ValueError(f'directional limit {rule} refers to a missing channel')
        if self.command_names and len(self.command_names) != n_cmd:
            raise ValueError('command_names must match command_limits')
        if self.measurement_names and len(self.measurement_names) != n_meas:
            raise ValueError('measurement_names must match measurement_ranges')

    def measurement_name(self, i: int) -> str:
        return self.measurement_names[i] if self.measurement_names else f'measurement {i}'

    def command_name(self, i: int) -> str:
        return self.command_names[i] if self.command_names else f'command {i}'


class DriveGuard:
    """Arming state machine + command intake + output filter of one drive (module docstring).

    The node calls :meth:`offer` for every received command (with its own receive time and the
    tick of the newest sample it published) and :meth:`output` once per tick, before it moves
    the motor, with the measurements of that tick.
    """

    def __init__(self, limits: GuardLimits, require_fresh_stream_to_arm: bool = True) -> None:
        self.limits = limits
        self.require_fresh_stream_to_arm = require_fresh_stream_to_arm
        self._zero = tuple(0.0 for _ in limits.command_limits)
        self.state = DriveState.DISARMED
        self.stop_flags = 0
        self.reason = 'disarmed at start: call arm'
        self.accepted = 0
        self.rejected = 0
        self.rejected_by_flag: dict[int, int] = {}
        self.stale_trips = 0
        self.implausible_measurements = 0
        self.estops = 0
        self._command: tuple[float, ...] | None = None
        self._command_time_s = -math.inf
        self._command_tick = -1
        self._armed_at_s = -math.inf
        self.last_reject_text = ''
        self._reject_flag = 0

    # -- arming ----------------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.state is DriveState.ARMED

    def arm(self, now_s: float) -> tuple[bool, str]:
        """Request ARMED; returns (success, reason). Refused while a stop is latched (reset
        first) or, if required, without a fresh accepted command stream."""
        if self.state is DriveState.ARMED:
            return True, 'already armed'
        if self.state is DriveState.STOPPED:
            return False, f'refused: protective stop latched ({self.reason}); call reset first'
        if self.require_fresh_stream_to_arm and not self._fresh(now_s):
            return False, ('refused: no plausible motor command received in the last '
                           f'{self.limits.command_timeout_s * 1e3:.0f} ms (is the loop running?)')
        self.state = DriveState.ARMED
        self.stop_flags = 0
        self.reason = 'armed'
        self._armed_at_s = now_s
        return True, 'armed'

    def reset(self) -> tuple[bool, str]:
        """Clear a latched stop (-> DISARMED; the motor stays at zero until :meth:`arm`)."""
        was = self.state
        self.state = DriveState.DISARMED
        cleared = self.stop_flags
        self.stop_flags = 0
        self.reason = 'disarmed by reset: call arm'
        self._command = None
        if was is DriveState.STOPPED:
            return True, f'protective stop cleared (was 0x{cleared:x}); disarmed, call arm'
        return True, f'disarmed (was {was.name.lower()}); call arm'

    def stop(self, flags: int, reason: str) -> bool:
        """Latch a protective stop; True if it is new (the motor was armed or disarmed)."""
        if flags & FAULT_ESTOP:
            self.estops += 1
        if self.state is DriveState.STOPPED:
            self.stop_flags |= flags
            return False
        self.state = DriveState.STOPPED
        self.stop_flags = flags
        self.reason = reason
        self._command = None
        return True

    # -- commands --------------------------------------------------------------------------------
    def _reject(self, flag: int, text: str) -> int:
        self.rejected += 1
        self.rejected_by_flag[flag] = self.rejected_by_flag.get(flag, 0) + 1
        self.last_reject_text = text
        self._reject_flag = flag
        # a refused command never leaves the previous one in force: zero applies until the
        # next accepted one, and the stream ages (protective stop after command_timeout_s)
        self._command = None
        return flag

    def offer(self, now_s: float, tick: int, newest_sample_tick: int,
              values: Sequence[float]) -> int:
        """Take one received command; returns 0 if accepted, else the FAULT_* bit of the
        reason (the command is dropped and zero applies until the next accepted one)."""
        limits = self.limits
        if len(values) != len(limits.command_limits):
            return self._reject(FAULT_OUT_OF_RANGE_COMMAND,
                                f'command has {len(values)} channels, expected '
                                f'{len(limits.command_limits)}')
        for i, value in enumerate(values):
            if not math.isfinite(value):
                return self._reject(FAULT_NONFINITE_INPUT,
                                    f'{limits.command_name(i)} is {value!r}')
        for i, value in enumerate(values):
            if abs(value) > limits.command_limits[i]:
                return self._reject(FAULT_OUT_OF_RANGE_COMMAND,
                                    f'{limits.command_name(i)} {value!r} beyond the limit '
                                    f'{limits.command_limits[i]!r}')
        if not (newest_sample_tick - limits.max_command_lag_ticks <= tick <= newest_sample_tick):
            return self._reject(FAULT_TICK_IMPLAUSIBLE,
                                f'command tick {tick} does not answer a recent sample (newest '
                                f'{newest_sample_tick}, lag <= {limits.max_command_lag_ticks})')
        if tick <= self._command_tick:  # a repeat must not extend freshness either
            return self._reject(FAULT_TICK_IMPLAUSIBLE,
                                f'command tick {tick} not newer than the last accepted '
                                f'{self._command_tick}')
        self.accepted += 1
        self._reject_flag = 0
        self._command = tuple(float(v) for v in values)
        self._command_time_s = now_s
        self._command_tick = tick
        return 0

    def _fresh(self, now_s: float) -> bool:
        """An accepted command arrived within ``command_timeout_s`` (own clock)."""
        return 0.0 <= now_s - self._command_time_s <= self.limits.command_timeout_s

    def check_measurements(self, measurements: Sequence[float]) -> tuple[int, str]:
        """(FAULT_IMPLAUSIBLE_MEASUREMENT, reason) for a non-finite or impossible sample."""
        for i, (lo, hi) in enumerate(self.limits.measurement_ranges):
            value = measurements[i]
            if not (lo <= value <= hi):  # also False for NaN
                return (FAULT_IMPLAUSIBLE_MEASUREMENT,
                        f'{self.limits.measurement_name(i)} = {value!r} outside the physical '
                        f'range [{lo}, {hi}]')
        return 0, ''

    def output(self, now_s: float, measurements: Sequence[float],
               check_freshness: bool = True) -> tuple[tuple[float, ...], int]:
        """The command to apply this tick and the FAULT_* bits that shaped it.

        ``check_freshness`` is False only in lockstep simulation, where the plant waits for
        the command of each tick and the graph runner handles the wall-time timeout.
        """
        flag, text = self.check_measurements(measurements)
        if flag:
            self.implausible_measurements += 1
            self.stop(flag, f'protective stop: {text}')
        if self.state is DriveState.STOPPED:
            return self._zero, self.stop_flags
        if self.state is DriveState.DISARMED:
            return self._zero, FAULT_DISARMED
        if check_freshness and not self._fresh(now_s):
            self.stale_trips += 1
            age = now_s - max(self._command_time_s, self._armed_at_s)
            self.stop(FAULT_STALE_COMMAND,
                      f'protective stop: no plausible motor command for {age * 1e3:.1f} ms '
                      f'(limit {self.limits.command_timeout_s * 1e3:.0f} ms)')
            return self._zero, self.stop_flags
        if self._command is None:  # the last command was refused: zero until a good one
            return self._zero, self._reject_flag
        return self._shape(self._command, measurements), 0

    def _shape(self, command: tuple[float, ...],
               measurements: Sequence[float]) -> tuple[float, ...]:
        if not self.limits.directional:
            return command
        out = list(command)
        for rule in self.limits.directional:
            value = measurements[rule.measurement]
            u = out[rule.command] * rule.sign
            if value > rule.hi and u > 0.0:
                out[rule.command] = 0.0
            elif value < rule.lo and u < 0.0:
                out[rule.command] = 0.0
        return tuple(out)

    def filter_lockstep(self, tick: int, current_tick: int, values: Sequence[float],
                        measurements: Sequence[float], now_s: float = 0.0
                        ) -> tuple[tuple[float, ...], int]:
        """Lockstep: offer the command of ``current_tick`` and return what to apply."""
        flag = self.offer(now_s, tick, current_tick, values)
        out, flags = self.output(now_s, measurements, check_freshness=False)
        return out, flags | flag
