# SPDX-License-Identifier: Apache-2.0
"""Clean stop on SIGINT / SIGTERM at any instant of a node process.

:func:`install` replaces Python's SIGINT handler (which raises KeyboardInterrupt wherever the
interpreter happens to be, including inside a callback that C++ executor code is running, where
an exception can end the process with abort()) and the default SIGTERM action (immediate death,
no motor disable) by a handler that only records the request. :func:`run_node` polls it between
executor waits; a request that arrives during imports, ``rclpy.init``, node construction or
shutdown is seen at the next check, and the process still ends through its shutdown path with
exit code 0.

Only node processes install it (their console-script entry modules call :func:`install` as
their first statement); importing a node module in a test changes no signal handling.
"""

from __future__ import annotations

import importlib
import signal
import threading
from collections.abc import Callable

_requested = threading.Event()
_signal_name = ''
_installed = False


def _handler(signum: int, frame: object) -> None:
    global _signal_name
    _signal_name = signal.Signals(signum).name
    _requested.set()


def install() -> None:
    """Install the recording handler for SIGINT and SIGTERM (main thread only; idempotent)."""
    global _installed
    if _installed or threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    _installed = True


def installed() -> bool:
    return _installed


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM arrived (or :func:`request_stop` was called)."""
    return _requested.is_set()


def request_stop() -> None:
    _requested.set()


def signal_name() -> str:
    return _signal_name


def lazy_main(target: str) -> Callable[[], int]:
    """A console-script entry point ``module:function`` imported only when called, so the
    entry module (which calls :func:`install` first) stays light."""
    module, _, function = target.partition(':')

    def main() -> int:
        return int(getattr(importlib.import_module(module), function)() or 0)

    main.__name__ = function
    main.__doc__ = f'Run {target}.'
    return main
