# SPDX-License-Identifier: Apache-2.0
"""Clean stop on SIGINT / SIGTERM at any instant of a node process.

:func:`install` replaces Python's SIGINT handler (which raises KeyboardInterrupt wherever the
interpreter happens to be, including inside a callback that C++ executor code is running, where
an exception can end the process with abort()) and the default SIGTERM action (immediate death,
no motor disable) by a handler that only records the request. :func:`run_node` polls it between
executor waits; a request that arrives during imports, ``rclpy.init``, node construction or
shutdown is seen at the next check, and the process still ends through its shutdown path with
exit code 0.

Only node processes install it (their executables ``<pkg>/scripts/<node>`` run
:func:`run_script`); importing a node module in a test changes no signal handling.
"""

from __future__ import annotations

import importlib
import signal
import threading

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


def ignore_further() -> None:
    """The stop is under way: ignore further SIGINT / SIGTERM until the process has exited.

    Python restores the default actions when it finalizes, while the DDS threads are still being
    torn down; a second Ctrl-C there would kill the process mid-shutdown. An ignored disposition
    survives finalization (SIGKILL still ends a hung shutdown).
    """
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def installed() -> bool:
    return _installed


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM arrived (or :func:`request_stop` was called)."""
    return _requested.is_set()


def request_stop() -> None:
    _requested.set()


def signal_name() -> str:
    return _signal_name



def run_script(target: str) -> None:
    """The body of every node executable (``<pkg>/scripts/<node>``): install the handler, then
    unblock SIGINT / SIGTERM, then import and run ``module:function`` and exit with its code.

    The executables start as ``#!/usr/bin/env -S --block-signal=INT,TERM python3``: from the
    exec on, both signals are blocked (held pending by the kernel, inherited by Python) until
    this function has installed the recording handler, so a signal at any instant of the start
    - Python's own start-up included - becomes a clean stop request; none is lost or fatal.
    """
    install()
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    module, _, function = target.partition(':')
    try:
        code = getattr(importlib.import_module(module), function)()
    finally:
        ignore_further()
    raise SystemExit(int(code or 0))
