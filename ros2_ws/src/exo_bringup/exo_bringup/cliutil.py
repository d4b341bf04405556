# SPDX-License-Identifier: Apache-2.0
"""Shared pieces of the ./exo command-line tools: the one error convention (exo_safety.cli).

A bad argument or input prints one line ``prog: message`` on stderr and exits 2; see
:mod:`exo_safety.cli` (kept there so the functional packages share it without importing
exo_bringup).
"""

from __future__ import annotations

from exo_safety.cli import (
    EXIT_USAGE,
    ArgumentParser,
    CliError,
    float_in,
    int_in,
    one_line,
    report,
    run,
)

__all__ = ['EXIT_USAGE', 'ArgumentParser', 'CliError', 'float_in', 'int_in', 'one_line',
           'report', 'run']
