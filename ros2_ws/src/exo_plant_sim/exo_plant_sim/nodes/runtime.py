# SPDX-License-Identifier: Apache-2.0
"""What every node of this package shares: ``run_node`` (the process main), ``FaultLatch``
and the QoS of the loop-rate streams.

Kept per package on purpose: the functional packages share nothing but exo_msgs (DESIGN.md).
"""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

#: subscriptions of the loop-rate streams
CONTROL_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# writer history of the loop-rate streams: 1 s at 1 kHz, so a reliable subscriber that stalls
# (the recorder during a flush, a VM pause) gets every sample; subscriptions keep CONTROL_QOS
STREAM_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """init, build the node, spin until shutdown, then ``node.shutdown()`` (if it has one),
    destroy and shut down. SIGINT while the node is still starting is a clean stop too."""
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        # EventsExecutor (C++ event queue): far less CPU per message than the
        # SingleThreadedExecutor; spin_once in a loop (its spin() ignores SIGINT in Jazzy)
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # the context was shut down (SIGINT) while the node was still starting: a clean stop
    finally:
        if node is not None:
            shutdown = getattr(node, 'shutdown', None)
            if shutdown is not None:
                shutdown()
            node.destroy_node()
        rclpy.try_shutdown()


class FaultLatch:
    """Mixin for a Node: ``_raise`` latches fault bits, logs and publishes each new one once.

    The node provides ``latched_flags`` (int) and ``_publish_faults(active, text)``.
    """

    latched_flags: int

    def _publish_faults(self, active: int = 0, text: str = '') -> None:
        raise NotImplementedError

    def _raise(self, flags: int, text: str) -> None:
        new = flags & ~self.latched_flags
        self.latched_flags |= flags
        if new:
            self.get_logger().warning(text)  # type: ignore[attr-defined]
            self._publish_faults(flags, text)
