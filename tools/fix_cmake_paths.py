# SPDX-License-Identifier: Apache-2.0
"""Rewrite the build-host paths that the ROS 2 Jazzy PyPI wheels hard-code in their CMake exports.

The wheels were built in a manylinux image whose interpreter lived in ``/opt/python/cp311-cp311``;
their exported ``*rosidl_generator_pyExport.cmake`` targets name that interpreter's include dir and
numpy's include dir, and CMake's generate step fails on the missing paths (README.md, toolchain
facts). This rewrites both to the paths of the interpreter running this script.

Idempotent: a second run finds nothing to rewrite and checks that the earlier rewrite is in place.
It fails with a clear message when the wheels changed so that the fix no longer applies.

Usage: python tools/fix_cmake_paths.py VENV_PREFIX
"""

from __future__ import annotations

import pathlib
import sys
import sysconfig

import numpy

OLD_PY_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
OLD_NUMPY_INCLUDE = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'
OLD_PREFIX = '/opt/python/cp311-cp311'
MARKER = '.exo-cmake-fixed'


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print('usage: fix_cmake_paths.py VENV_PREFIX', file=sys.stderr)
        return 2
    prefix = pathlib.Path(argv[1])
    share = prefix / 'share'
    new_py_include = sysconfig.get_paths()['include']
    new_numpy_include = numpy.get_include()
    for path in (new_py_include, new_numpy_include):
        if not pathlib.Path(path, 'Python.h' if path == new_py_include else 'numpy').exists():
            print(f'ERROR: fix_cmake_paths: expected include dir {path!r} does not exist',
                  file=sys.stderr)
            return 1
    exports = sorted(share.glob('*/cmake/*rosidl_generator_pyExport.cmake'))
    if not exports:
        print(f'ERROR: fix_cmake_paths: no *rosidl_generator_pyExport.cmake under {share}; '
              'the ROS 2 wheels changed layout, the CMake path fix no longer applies',
              file=sys.stderr)
        return 1
    fixed = 0
    for cmake in share.rglob('*.cmake'):
        text = cmake.read_text(encoding='utf-8', errors='surrogateescape')
        if OLD_PREFIX not in text:
            continue
        new = text.replace(OLD_NUMPY_INCLUDE, new_numpy_include).replace(
            OLD_PY_INCLUDE, new_py_include)
        if OLD_PREFIX in new:
            left = [line.strip() for line in new.splitlines() if OLD_PREFIX in line][:2]
            print(f'ERROR: fix_cmake_paths: {cmake} names an unknown build-host path '
                  f'{left!r}; the wheels changed, the CMake path fix no longer applies',
                  file=sys.stderr)
            return 1
        cmake.write_text(new, encoding='utf-8', errors='surrogateescape')
        fixed += 1
    marker = prefix / MARKER
    if fixed == 0 and not marker.exists():
        print(f'ERROR: fix_cmake_paths: no CMake file under {share} names {OLD_PREFIX!r}; '
              'the wheels changed, the CMake path fix no longer applies '
              '(see README.md, Toolchain notes)',
              file=sys.stderr)
        return 1
    bad = [str(p) for p in exports
           if new_py_include not in p.read_text(encoding='utf-8', errors='surrogateescape')]
    if bad:
        print(f'ERROR: fix_cmake_paths: {len(bad)} export files do not name {new_py_include!r} '
              f'after the fix, e.g. {bad[0]}', file=sys.stderr)
        return 1
    if fixed:
        marker.write_text(f'{fixed} files rewritten\n', encoding='utf-8')
        print(f'fix_cmake_paths: rewrote build-host paths in {fixed} CMake files')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
