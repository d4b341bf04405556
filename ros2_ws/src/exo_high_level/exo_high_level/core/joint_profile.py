# SPDX-License-Identifier: Apache-2.0
"""The torque_profile core of the knee-ankle and hip configurations (seeds 001 and 003).

:class:`exo_high_level.core.profile.TorqueProfile` serves the ankle generators (a unidirectional
Bowden cable: plantarflexion torque >= 0, zero in swing). The energy-shaping and admittance
generators drive bidirectional joints instead, so this core outputs *signed* joint torques, each
capped symmetrically at ``max_torque_nm`` (FLAG_CAPPED), with the same rules otherwise:

- non-finite inputs give zero torque on every joint with FLAG_INPUT_REJECTED (counted);
- a non-finite generator output gives zero torque with FLAG_INPUT_REJECTED (counted);
- a generator change is applied at the next heel strike in the knee-ankle configuration (never
  mid-stance); the hip configuration (the swing leg of seed 003) has no heel switch, so a change
  applies at the next sample and the new filter starts from rest (documented transient).

Sign conventions (exo_msgs): ankle plantarflexion positive, knee extension positive, hip flexion
positive. ``desired_torque_nm = max(0, ankle)`` is what a unidirectional ankle cable can apply.
"""

from __future__ import annotations

import dataclasses
import math
from typing import cast

from exo_high_level.admittance.generator import AdmittanceGenerator, HipHighLevelInput
from exo_high_level.core.gait_phase import EVENT_MISSED_HEEL_STRIKE, GaitPhase, GaitState
from exo_high_level.core.profile import FLAG_CAPPED, FLAG_INPUT_REJECTED, FLAG_STRIDE_DISCARDED
from exo_high_level.core.types import TorqueGenerator
from exo_high_level.energy_shaping.generator import (
    EnergyShapingGenerator,
    KneeAnkleHighLevelInput,
)

#: input kind of each joint generator class
_KIND_OF = {EnergyShapingGenerator: 'knee_ankle', AdmittanceGenerator: 'hip'}


def generator_kind(generator: TorqueGenerator) -> str:
    """'knee_ankle' or 'hip'; ValueError for an ankle-only generator."""
    for cls, kind in _KIND_OF.items():
        if isinstance(generator, cls):
            return kind
    raise ValueError(f'{type(generator).__name__} ({generator.generator_id!r}) is an ankle '
                     'generator; use TorqueProfile')


@dataclasses.dataclass(slots=True)
class JointSetpointOut:
    """Signed desired joint torques (N m) of one sample and the gait state."""

    ankle_signed_nm: float
    knee_nm: float
    hip_nm: float
    gait: GaitState
    flags: int
    generator_id: str

    @property
    def desired_torque_nm(self) -> float:
        """The part a unidirectional ankle cable can apply (plantarflexion, >= 0)."""
        return max(0.0, self.ankle_signed_nm)


def _swing_state(sample_index: int, time_s: float) -> GaitState:
    """Gait state of the hip configuration: no heel switch, one open-ended 'stride'."""
    return GaitState(stride_index=0, sample_index=sample_index, time_since_heel_strike_s=time_s,
                     stride_period_estimate_s=1.0, last_stride_period_s=0.0, heel_strike=False,
                     stance=False, event=0, stride_valid=False)


class JointTorqueProfile:
    """See the module docstring."""

    def __init__(self, gait: GaitPhase, generator: TorqueGenerator, max_torque_nm: float) -> None:
        if not (math.isfinite(max_torque_nm) and max_torque_nm >= 0.0):
            raise ValueError(f'max_torque_nm must be finite and >= 0, got {max_torque_nm!r}')
        self.kind = generator_kind(generator)
        self.gait = gait
        self.generator = generator
        self.max_torque_nm = max_torque_nm
        self._pending: TorqueGenerator | None = None
        self.rejected_count = 0
        self._hip_samples = 0
        self._hip_time_s = 0.0

    def request_generator(self, generator: TorqueGenerator) -> None:
        """Use ``generator`` from the next heel strike (knee-ankle) or sample (hip) on."""
        kind = generator_kind(generator)
        if kind != self.kind:
            raise ValueError(f'generator {generator.generator_id!r} runs on {kind} sensors, '
                             f'this profile on {self.kind} sensors')
        self._pending = generator

    def _cap(self, tau: float) -> tuple[float, int]:
        lim = self.max_torque_nm
        if tau > lim:
            return lim, FLAG_CAPPED
        if tau < -lim:
            return -lim, FLAG_CAPPED
        return tau, 0

    def step_knee_ankle(self, dt_s: float, heel_contact: bool, ankle_angle_rad: float,
                        ankle_velocity_rad_s: float, knee_angle_rad: float,
                        knee_velocity_rad_s: float, heel_angle_rad: float,
                        ankle_torque_nm: float = 0.0) -> JointSetpointOut:
        """One KneeAnkleSensors sample (exo_msgs conventions) -> ankle and knee torques."""
        if self.kind != 'knee_ankle':
            raise ValueError(f'this profile runs on {self.kind} sensors, not knee_ankle')
        gait = self.gait.update(dt_s, heel_contact)
        if gait.heel_strike:
            if self._pending is not None:
                self.generator, self._pending = self._pending, None
            self.generator.on_heel_strike(gait.stride_index)
        flags = FLAG_STRIDE_DISCARDED if gait.event == EVENT_MISSED_HEEL_STRIKE else 0
        gid = self.generator.generator_id
        values = (ankle_angle_rad, ankle_velocity_rad_s, knee_angle_rad, knee_velocity_rad_s,
                  heel_angle_rad, ankle_torque_nm)
        if not all(math.isfinite(v) for v in values):
            self.rejected_count += 1
            return JointSetpointOut(0.0, 0.0, 0.0, gait, flags | FLAG_INPUT_REJECTED, gid)
        inp = KneeAnkleHighLevelInput(
            gait.time_since_heel_strike_s, gait.stride_period_estimate_s, gait.stride_index,
            gait.sample_index, gait.heel_strike, gait.stance, ankle_angle_rad,
            ankle_velocity_rad_s, ankle_torque_nm, 0.0, knee_angle_rad=knee_angle_rad,
            knee_velocity_rad_s=knee_velocity_rad_s, heel_angle_rad=heel_angle_rad)
        out = cast(EnergyShapingGenerator, self.generator).step_knee_ankle(dt_s, inp)
        # seed 001 convention (dorsiflexion / extension positive) -> exo_msgs (plantarflexion +)
        ankle, knee = -out.ankle_nm, out.knee_nm
        if not (math.isfinite(ankle) and math.isfinite(knee)):
            self.rejected_count += 1
            return JointSetpointOut(0.0, 0.0, 0.0, gait, flags | FLAG_INPUT_REJECTED, gid)
        ankle, fa = self._cap(ankle)
        knee, fk = self._cap(knee)
        return JointSetpointOut(ankle, knee, 0.0, gait, flags | fa | fk, gid)

    def step_hip(self, dt_s: float, hip_angle_rad: float,
                 hip_velocity_rad_s: float) -> JointSetpointOut:
        """One HipSensors sample -> hip torque (flexion positive)."""
        if self.kind != 'hip':
            raise ValueError(f'this profile runs on {self.kind} sensors, not hip')
        if self._pending is not None:
            self.generator, self._pending = self._pending, None
        self._hip_samples += 1
        self._hip_time_s += dt_s
        gait = _swing_state(self._hip_samples, self._hip_time_s)
        gid = self.generator.generator_id
        if not (math.isfinite(hip_angle_rad) and math.isfinite(hip_velocity_rad_s)):
            self.rejected_count += 1
            return JointSetpointOut(0.0, 0.0, 0.0, gait, FLAG_INPUT_REJECTED, gid)
        inp = HipHighLevelInput(self._hip_time_s, 1.0, 0, self._hip_samples, False, False, 0.0,
                                0.0, 0.0, 0.0, hip_angle_rad=hip_angle_rad,
                                hip_velocity_rad_s=hip_velocity_rad_s)
        tau = self.generator.step(dt_s, inp)
        if not math.isfinite(tau):
            self.rejected_count += 1
            return JointSetpointOut(0.0, 0.0, 0.0, gait, FLAG_INPUT_REJECTED, gid)
        tau, fh = self._cap(tau)
        return JointSetpointOut(0.0, 0.0, tau, gait, fh, gid)
