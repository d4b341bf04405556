# SPDX-License-Identifier: Apache-2.0
"""Generator registry: ids, parameter specs and construction from flat overrides.

The ids are used the same way in ROS parameters (``<id>.<name>``), the CLI, bags and figures.
Every parameter is a flat scalar (float, int, bool or str), so the torque_profile node can
declare it as a ROS parameter with its range and description; choice parameters (str) list their
allowed values in the description and are checked by the parameter dataclass.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from exo_high_level.admittance.generator import (
    ADMITTANCE_RANGES,
    AdmittanceFlatParams,
)
from exo_high_level.admittance.generator import make_from_flat as _make_admittance
from exo_high_level.core.angle_profile import (
    AngleProfile,
    NodeCurveParams,
    PiecewiseParams,
    PiecewiseProfile,
)
from exo_high_level.core.emg import EMGParams, EMGProfile
from exo_high_level.core.nmm import NMMParams, NMMProfile
from exo_high_level.core.quasi_stiffness import LinearStiffnessParams, LinearStiffnessProfile
from exo_high_level.core.spline_profile import SplineProfile, SplineProfileParams
from exo_high_level.core.time_profile import TimeProfile, TimeProfileParams
from exo_high_level.core.types import TorqueGenerator
from exo_high_level.core.zero import ZeroParams, ZeroProfile
from exo_high_level.energy_shaping.generator import (
    ENERGY_SHAPING_RANGES,
    EnergyShapingFlatParams,
)
from exo_high_level.energy_shaping.generator import make_from_flat as _make_energy_shaping

#: the ankle generators: fed by exo_msgs/AnkleSensors, output the plantarflexion torque (>= 0)
GENERATOR_IDS: tuple[str, ...] = (
    'time', 'angle', 'nmm', 'emg', 'linear', 'piecewise', 'spline', 'zero')

#: generators of the other joint configurations, with the sensor message that feeds them:
#: 'knee_ankle' (exo_msgs/KneeAnkleSensors, seed 001) and 'hip' (exo_msgs/HipSensors, seed 003)
JOINT_GENERATOR_INPUTS: dict[str, str] = {'energy_shaping': 'knee_ankle', 'admittance': 'hip'}
JOINT_GENERATOR_IDS: tuple[str, ...] = tuple(JOINT_GENERATOR_INPUTS)
ALL_GENERATOR_IDS: tuple[str, ...] = GENERATOR_IDS + JOINT_GENERATOR_IDS
INPUT_KINDS: tuple[str, ...] = ('ankle', 'knee_ankle', 'hip')


def input_kind(generator_id: str) -> str:
    """'ankle', 'knee_ankle' or 'hip': the sensor stream a generator runs on."""
    return JOINT_GENERATOR_INPUTS.get(_check(generator_id), 'ankle')


#: generators whose desired torque is a function of the ankle angle (CLI --angle, figures)
ANGLE_BASED_IDS: tuple[str, ...] = ('angle', 'linear', 'piecewise')

Range = tuple[Any, Any, str]

_NODE_RANGES: dict[str, Range] = {}
for _i in range(5):
    _NODE_RANGES[f'theta_{_i}_rad'] = (-0.8, 0.8, f'angle of node {_i}, rad (plantarflexion +)')
    _NODE_RANGES[f'torque_{_i}_nm'] = (0.0, 150.0, f'torque of node {_i}, N m')
_NODE_RANGES.update({
    'scale': (0.0, 3.0, 'S: scale on every node torque (eq. 6.3)'),
    'velocity_threshold_rad_s': (-1.0, 5.0, 'ankle velocity above which it plantarflexes'),
    'hysteresis_rad': (0.0, 0.2, 'rise above the stride minimum angle needed for the transition'),
    'transition_torque': (None, None, "tau'_2 source: 'desired' or 'measured'"),
    'literal_equation': (None, None, 'evaluate eq. 4.29/6.3 as printed, without + tau_(i-1)'),
})

_TABLE: dict[str, tuple[type, Callable[[Any, float], TorqueGenerator], dict[str, Range]]] = {
    'time': (TimeProfileParams, lambda p, dt: TimeProfile(p), {
        'stride_period_s': (0.3, 3.0, 'xi of eq. 4.28, s'),
        'peak_torque_nm': (0.0, 150.0, 'tau_p of eq. 4.28, N m'),
        'use_estimated_period': (None, None, 'use the running stride-period estimate as xi'),
    }),
    'angle': (NodeCurveParams, lambda p, dt: AngleProfile(p), dict(_NODE_RANGES)),
    'piecewise': (PiecewiseParams, lambda p, dt: PiecewiseProfile(p), dict(_NODE_RANGES)),
    'linear': (LinearStiffnessParams, lambda p, dt: LinearStiffnessProfile(p), {
        'theta_0_rad': (-0.8, 0.8, 'theta_0,l: angle where torque starts, rad (Table 6.1: -2 deg)'),
        'stiffness_nm_per_rad': (0.0, 2000.0, 'K_des,0 of eq. 6.2, N m/rad (5 N m/deg)'),
        'scale': (0.0, 3.0, 'S of eq. 6.2 (K_des = S K_des,0)'),
    }),
    'spline': (SplineProfileParams, lambda p, dt: SplineProfile(p), {
        'peak_torque_nm': (0.0, 150.0, 'phi_1: peak torque, N m'),
        'peak_time_pct': (0.0, 100.0, 'phi_2: peak time, % of stride'),
        'rise_time_pct': (0.0, 100.0, 'phi_3: rise time A1->A2, % of stride'),
        'fall_time_pct': (0.0, 100.0, 'phi_4: drop time A2->A3, % of stride'),
        'anchor_torque_nm': (0.0, 20.0, 'torque at A1 and A3, N m'),
        'end_pct': (1.0, 100.0, 'torque back to zero at this % of stride'),
        'stride_period_s': (0.3, 3.0, 'nominal stride period when not using the estimate, s'),
        'use_estimated_period': (None, None, '% of stride from the running period estimate'),
        'spline_form': (None, None, "'hermite' (zero slope at the peak) or 'clamped'"),
    }),
    'nmm': (NMMParams, lambda p, dt: NMMProfile(p, dt), {
        'reflex_gain_per_n': (0.0, 0.1, 'K_R: reflex gain, per N'),
        'reflex_delay_s': (0.0, 0.2, 'D_R: reflex delay, s'),
        'prestim': (0.0, 1.0, 'PreStim: stimulation offset'),
        'stim_min': (0.0, 1.0, 'lower stimulation threshold'),
        'stim_max': (0.0, 1.0, 'upper stimulation threshold'),
        'filter_hz': (1.0, 200.0, 'omega_q: output low-pass cut-off, Hz'),
        'filter_order': (1, 8, 'Butterworth order of the output low-pass'),
        'offset_n': (-500.0, 500.0, 'tau_o^nmm: offset on the filtered force, N'),
        'gain_nm_per_n': (0.0, 0.5, 'K_nmm: N m of desired torque per N of muscle force'),
        'l_ce_opt_m': (0.001, 1.0, 'l_ce,opt, m'),
        'l_se_slack_m': (0.001, 1.0, 'l_se,sl, m'),
        'l_mtu_0_m': (0.001, 2.0, 'l_mtu,0: MTU length at zero ankle angle, m'),
        'f_max_n': (1.0, 20000.0, 'F_max, N'),
        'fv_shape': (0.01, 5.0, 'A: force-velocity constant'),
        'fl_width': (0.01, 5.0, 'W: force-length width'),
        'fv_max': (1.001, 5.0, 'F_v^max: eccentric force factor'),
        'u_max': (0.001, 1.0, 'u_max: SE strain at F_max'),
        'v_max_m_s': (0.01, 10.0, 'v_max, m/s'),
        'k1_n_per_m': (1e-6, 1e5, 'k_1: sub-slack PE stiffness, N/m'),
        'k_pe': (0.0, 100.0, 'k_pe: PE quadratic coefficient'),
        't_act_s': (0.001, 1.0, 't_a: activation time constant, s'),
        't_deact_s': (0.001, 1.0, 't_d: deactivation time constant, s'),
        'pre_act': (0.0, 1.0, 'PreAct: initial activation'),
        'moment_arm_m': (0.001, 0.2, 'r in l_mtu = l_mtu,0 - r theta_e, m'),
        'activation_form': (None, None, "'standard' or 'printed' activation dynamics"),
        'integrator': (None, None, "'bdf2' or 'euler' for the contractile length"),
        'reflex_stance_only': (None, None, 'force feedback only in stance'),
    }),
    'emg': (EMGParams, lambda p, dt: EMGProfile(p, dt), {
        'highpass_hz': (0.1, 500.0, 'F_hp: high-pass cut-off, Hz'),
        'lowpass_hz': (0.1, 500.0, 'F_lp: low-pass cut-off, Hz'),
        'gain_nm_per_v': (0.0, 5000.0, 'K_emg: N m per V of processed EMG'),
        'offset_v': (-1.0, 1.0, 'tau_o^emg: offset on the processed EMG, V'),
        'highpass_order': (1, 8, 'Butterworth order of the high-pass'),
        'lowpass_order': (1, 8, 'Butterworth order of the low-pass'),
        'saturation_v': (0.001, 100.0, 'amplifier rail: |emg| at or above it is flagged, V'),
    }),
    'zero': (ZeroParams, lambda p, dt: ZeroProfile(p), {}),
    'energy_shaping': (EnergyShapingFlatParams, _make_energy_shaping,
                       dict(ENERGY_SHAPING_RANGES)),
    'admittance': (AdmittanceFlatParams, _make_admittance, dict(ADMITTANCE_RANGES)),
}


def _check(generator_id: str) -> str:
    if generator_id not in _TABLE:
        raise ValueError(f'unknown generator {generator_id!r}; one of {ALL_GENERATOR_IDS}')
    return generator_id


def default_params(generator_id: str) -> Any:
    """The default parameter dataclass of a generator (thesis values)."""
    return _TABLE[_check(generator_id)][0]()


def param_specs(generator_id: str) -> list[tuple[str, Any, Any, Any, str]]:
    """(name, default, min, max, description) of each parameter of a generator.

    min/max are None for bool and str parameters.
    """
    params_cls, _, ranges = _TABLE[_check(generator_id)]
    defaults = params_cls()
    return [(f.name, getattr(defaults, f.name), *ranges[f.name])
            for f in dataclasses.fields(params_cls)]


def _coerce(generator_id: str, name: str, value: Any, default: Any) -> Any:
    """Check the type against the default's; ints are accepted for float parameters."""
    where = f'{generator_id}.{name}'
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f'{where} must be a bool, got {value!r}')
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ValueError(f'{where} must be an integer, got {value!r}')
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{where} must be a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f'{where} must be finite, got {value!r}')
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ValueError(f'{where} must be a string, got {value!r}')
        return value
    return value


def make_params(generator_id: str, **overrides: Any) -> Any:
    """Validated parameter dataclass from flat overrides (ValueError names the bad value)."""
    params_cls, _, ranges = _TABLE[_check(generator_id)]
    unknown = set(overrides) - set(ranges)
    if unknown:
        raise ValueError(f'unknown parameters for generator {generator_id!r}: {sorted(unknown)}')
    defaults = params_cls()
    clean = {}
    for name, value in overrides.items():
        value = _coerce(generator_id, name, value, getattr(defaults, name))
        lo, hi, _ = ranges[name]
        if lo is not None and not lo <= value <= hi:
            raise ValueError(f'{generator_id}.{name} must be in [{lo}, {hi}], got {value!r}')
        clean[name] = value
    return params_cls(**clean)


def make_generator(generator_id: str, dt_s: float, **overrides: Any) -> TorqueGenerator:
    """Build a generator for loop sample time ``dt_s`` from flat parameter overrides.

    Raises:
        ValueError: unknown id or parameter, wrong type, out of range, or an inconsistent set
            (e.g. non-monotonic node angles, overlapping spline times), with the reason.
    """
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f'dt_s must be finite and > 0, got {dt_s!r}')
    params = make_params(generator_id, **overrides)
    return _TABLE[generator_id][1](params, float(dt_s))
