# SPDX-License-Identifier: Apache-2.0
"""Where default outputs go: ``bags/`` of the repository.

``./exo`` runs the Python subcommands in the caller's directory (so a relative ``BAG`` or
``--out`` is the caller's) and exports ``EXO_ROOT``; default outputs go to ``$EXO_ROOT/bags``.
Without ``EXO_ROOT`` (``ros2 run``, a plain ``python -m``) they go to ``bags/`` of the working
directory.
"""

from __future__ import annotations

import os
import pathlib


def bags_dir(*parts: str) -> pathlib.Path:
    """``<repository>/bags/<parts...>`` (see the module docstring)."""
    root = os.environ.get('EXO_ROOT')
    return (pathlib.Path(root) if root else pathlib.Path()).joinpath('bags', *parts)
