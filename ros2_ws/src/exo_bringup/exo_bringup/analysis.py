# SPDX-License-Identifier: Apache-2.0
"""Stride segmentation and the thesis' tracking metrics, from offline traces or from a bag.

Metrics (thesis ch. 4.2.5): RMS error of each stride, their mean and SD (N m and % of peak), and
the RMS error of the average stride. "% of peak" is Table 4.5's: over the peak of the average
desired stride (``peak_desired_nm``); the highest instantaneous desired torque is reported apart
(``peak_desired_instantaneous_nm``). Strides begin at the detected heel
strikes (the setpoints' stride_index); samples before the first heel strike are not part of any
stride, and the stride in progress when the run stopped is dropped.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from exo_bringup import stats
from exo_bringup.bagio import Bag, read_messages
from exo_low_level.core.metrics import average_stride_rmse_nm, stride_rmse_nm

# Before the first heel strike setpoints and traces carry NaN; bags recorded before that change
# carry the placeholder min(time since heel strike, 1e9), read as "no heel strike yet" too
BEFORE_FIRST_HEEL_STRIKE_S = 1e8


def segment_strides(stride_index: np.ndarray, time_since_hs_s: np.ndarray,
                    *signals: np.ndarray) -> list[tuple[np.ndarray, ...]]:
    """Split per-tick signals into complete strides: [(signal0_stride, signal1_stride, ...)].

    Samples whose time since heel strike is not a time (NaN or inf before the first heel strike,
    or an old bag's 1e9 placeholder) belong to no stride.
    """
    since = np.asarray(time_since_hs_s, float)
    valid = np.isfinite(since) & (since < BEFORE_FIRST_HEEL_STRIKE_S)
    idx = np.asarray(stride_index)
    out = []
    strides = np.unique(idx[valid])
    for s in strides[:-1] if strides.size else []:  # the last stride may be incomplete
        sel = valid & (idx == s)
        out.append(tuple(np.asarray(sig)[sel] for sig in signals))
    return out


def tracking_metrics(strides: list[tuple[np.ndarray, np.ndarray]],
                     warmup_strides: int = 0) -> dict[str, Any]:
    """Metrics over strides [(measured_nm, desired_nm)], skipping the first ``warmup_strides``."""
    used = strides[warmup_strides:]
    if not used:
        raise ValueError(f'no strides left after {warmup_strides} warm-up strides '
                         f'(have {len(strides)})')
    rmse = np.array([stride_rmse_nm(m, d) for m, d in used])
    peak = stats.average_stride_peak_nm([d for _, d in used])  # Table 4.5's denominator
    rmse_avg = average_stride_rmse_nm([m for m, _ in used], [d for _, d in used])
    return {
        'strides': len(used),
        'warmup_strides': warmup_strides,
        'rmse_nm_per_stride': [float(x) for x in rmse],
        'rmse_nm_mean': float(rmse.mean()),
        'rmse_nm_sd': float(rmse.std(ddof=1)) if rmse.size > 1 else 0.0,
        'rmse_avg_nm': float(rmse_avg),
        'peak_desired_nm': peak,
        'peak_desired_instantaneous_nm': float(max(d.max() for _, d in used)),
        'rmse_pct_peak': stats.pct_of_peak(rmse.mean(), peak),
        'rmse_avg_pct_peak': stats.pct_of_peak(rmse_avg, peak),
    }


def bag_traces(bag: pathlib.Path | str | Bag) -> dict[str, np.ndarray]:
    """Per-tick traces joined by tick: sensors, setpoints and commands of an ankle bag.

    The bag is read read-only (:class:`exo_bringup.bagio.Bag`): a bag left by a killed recorder
    or otherwise damaged is repaired in memory, never on disk; what was dropped is in the Bag's
    ``report``.
    """
    sensors: dict[int, Any] = {}
    setpoints: dict[int, Any] = {}
    commands: dict[int, Any] = {}
    topics = {'/exo/sensors': sensors, '/exo/torque_setpoint': setpoints,
              '/exo/motor_command': commands}
    name = bag.path if isinstance(bag, Bag) else bag
    try:
        for topic, _, msg in read_messages(bag, list(topics)):
            topics[topic][int(msg.tick)] = msg
        ticks = sorted(set(sensors) & set(setpoints))
        if not ticks:
            raise ValueError(f'{name}: no tick has both /exo/sensors and /exo/torque_setpoint')
        return _traces(ticks, sensors, setpoints, commands)
    except (AttributeError, TypeError, OverflowError) as exc:  # a definition without the fields
        raise ValueError(f'{name}: the recorded messages lack the fields the analysis reads '
                         f'({exc})') from None


def _traces(ticks: list[int], sensors: dict[int, Any], setpoints: dict[int, Any],
            commands: dict[int, Any]) -> dict[str, np.ndarray]:
    return {
        'tick': np.array(ticks, dtype=float),
        'torque_nm': np.array([sensors[k].torque_nm for k in ticks]),
        'desired_torque_nm': np.array([setpoints[k].desired_torque_nm for k in ticks]),
        'stride_index': np.array([setpoints[k].stride_index for k in ticks], dtype=float),
        'time_since_heel_strike_s': np.array([setpoints[k].time_since_heel_strike_s
                                              for k in ticks]),
        'motor_velocity_command_rad_s': np.array([
            commands[k].desired_motor_velocity_rad_s if k in commands else np.nan
            for k in ticks]),
        'ankle_angle_rad': np.array([sensors[k].ankle_angle_rad for k in ticks]),
        'pulley_angle_rad': np.array([sensors[k].pulley_angle_rad for k in ticks]),
    }


def traces_metrics(traces: dict[str, np.ndarray], warmup_strides: int = 0) -> dict[str, Any]:
    strides = segment_strides(traces['stride_index'], traces['time_since_heel_strike_s'],
                              traces['torque_nm'], traces['desired_torque_nm'])
    return tracking_metrics(strides, warmup_strides)


def plot_strides(traces: dict[str, np.ndarray], rate_hz: float, path: pathlib.Path,
                 title: str) -> None:
    """Desired vs measured torque of all strides overlaid (like thesis Fig. 4.10), and the
    stride-wise RMS error over strides."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    strides = segment_strides(traces['stride_index'], traces['time_since_heel_strike_s'],
                              traces['torque_nm'], traces['desired_torque_nm'])
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={'width_ratios': [2, 1]})
    for i, (m, d) in enumerate(strides):
        t = np.arange(m.size) / rate_hz
        ax.plot(t, d, color='k', lw=0.8, alpha=0.5, label='desired' if i == 0 else None)
        ax.plot(t, m, color='tab:red', lw=0.6, alpha=0.35, label='measured' if i == 0 else None)
    ax.set_xlabel('time since heel strike (s)')
    ax.set_ylabel('ankle torque (N m)')
    ax.set_title(title)
    ax.legend(loc='upper right')
    ax.grid(alpha=0.3)
    rmse = [stride_rmse_nm(m, d) for m, d in strides]
    ax2.plot(range(len(rmse)), rmse, 'o-', ms=3)
    ax2.set_xlabel('stride')
    ax2.set_ylabel('stride RMS error (N m)')
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
