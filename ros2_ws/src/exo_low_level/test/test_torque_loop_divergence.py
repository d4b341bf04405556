# SPDX-License-Identifier: Apache-2.0
"""torque_loop reports a diverged learned trajectory (FAULT_LEARNING_DIVERGED) in the very tick
of the stride update that reset it, not one stride later."""

from __future__ import annotations

from rclpy.parameter import Parameter


def test_divergence_fault_in_the_tick_of_the_stride_update(make_node) -> None:
    from exo_low_level.core.learning import learning_diverged_count
    from exo_low_level.nodes.torque_loop import TorqueLoopNode
    from exo_msgs.msg import AnkleSensors, FaultStatus, TorqueSetpoint
    # K_l at its range's top and a tight ripple limit: an alternating +-5 N m error learned at
    # 1 rad/N m is a 5 rad, 250 Hz ripple after the first update
    node = make_node(TorqueLoopNode, parameter_overrides=[
        Parameter('controller', value='lrn'),
        Parameter('lrn.learning_gain_rad_per_nm', value=1.0),
        Parameter('lrn.ripple_limit_rad', value=0.05)])
    faults: list[int] = []
    raise_ = node._raise

    def spy(flags: int, text: str) -> None:
        faults.append((tick, flags))
        raise_(flags, text)

    node._raise = spy
    stride_samples = 100
    tick = 0
    for stride in range(3):
        for i in range(stride_samples):
            error = 5.0 if i % 2 == 0 else -5.0
            node._on_setpoint(TorqueSetpoint(tick=tick, desired_torque_nm=20.0, stance=True,
                                             stride_index=stride, sample_index=i))
            node._on_sensors(AnkleSensors(tick=tick, torque_nm=20.0 + error))
            tick += 1
            if learning_diverged_count(node.core.controller) > 0:
                break
        if learning_diverged_count(node.core.controller) > 0:
            break
    assert learning_diverged_count(node.core.controller) == 1
    diverged_at = tick - 1  # the tick whose step ran the stride update
    flagged = [k for k, flags in faults if flags & FaultStatus.FAULT_LEARNING_DIVERGED]
    assert flagged == [diverged_at]
    assert node.latched_flags & FaultStatus.FAULT_LEARNING_DIVERGED
