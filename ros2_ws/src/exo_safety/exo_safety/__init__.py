# SPDX-License-Identifier: Apache-2.0
"""The shared node runtime and the drive-boundary safety layer (see doc/hazards.md).

Light on import on purpose: console scripts import :mod:`exo_safety.signals` before anything
heavy so that SIGINT / SIGTERM at any instant ends a node cleanly.
"""
