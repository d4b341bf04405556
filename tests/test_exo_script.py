# SPDX-License-Identifier: Apache-2.0
"""The ./exo entry script and the CMake path fix."""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXO = ROOT / 'exo'
FIX = ROOT / 'tools' / 'fix_cmake_paths.py'


def run(*args: str, **kw: object) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXO), *args], capture_output=True, text=True, timeout=300, **kw)


def test_unknown_subcommand_exits_2_with_usage() -> None:
    res = run('no-such-subcommand')
    assert res.returncode == 2
    assert "unknown subcommand 'no-such-subcommand'" in res.stderr
    assert 'usage: ./exo' in res.stderr


def test_missing_subcommand_exits_2() -> None:
    assert run().returncode == 2


def test_env_runs_command_in_workspace_without_rebuilding() -> None:
    res = run('env', '--', 'python', '-c', 'import exo_msgs.msg, rclpy; print("ok")')
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == 'ok'
    assert 'colcon build' not in res.stderr  # nothing changed: no rebuild


def test_commands_run_in_the_callers_directory(tmp_path: pathlib.Path) -> None:
    """A relative BAG or --out is the caller's; default outputs go under the repository's bags/."""
    code = ('import os; from exo_bringup.paths import bags_dir; '
            'print(os.getcwd()); print(bags_dir("demo"))')
    res = run('env', '--', 'python', '-c', code, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    cwd, bags = res.stdout.split()
    assert pathlib.Path(cwd).resolve() == tmp_path.resolve()
    assert pathlib.Path(bags) == ROOT / 'bags' / 'demo'


def test_env_without_command_is_usage_error() -> None:
    assert run('env', '--').returncode == 2


def test_help_lists_every_subcommand_from_the_one_list() -> None:
    """The Python CLI's subparsers are the only list: ./exo --help shows all of them, the
    entry script keeps no list of its own."""
    from exo_bringup.cli import SHELL_SUBCOMMANDS, SUBCOMMANDS
    res = run('--help')
    assert res.returncode == 0, res.stderr
    listed = set(re.findall(r'^    (\S+)', res.stdout, re.M))
    assert listed == set(SUBCOMMANDS) | set(SHELL_SUBCOMMANDS)
    assert 'PY_SUBCOMMANDS' not in EXO.read_text()
    # and a Python subcommand is reached through the same entry (its own argparse help)
    sim = run('sim', '--help')
    assert sim.returncode == 0 and '--strides' in sim.stdout, sim.stderr


def _fake_prefix(tmp_path: pathlib.Path, body: str) -> pathlib.Path:
    cmake = tmp_path / 'share' / 'std_msgs' / 'cmake'
    cmake.mkdir(parents=True)
    (cmake / 'export_std_msgs__rosidl_generator_pyExport.cmake').write_text(body)
    return tmp_path


def _fix(prefix: pathlib.Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(FIX), str(prefix)], capture_output=True,
                          text=True, timeout=60)


def test_cmake_fix_rewrites_and_is_idempotent(tmp_path: pathlib.Path) -> None:
    body = ('INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp311-cp311/include/python3.11;'
            '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"\n')
    prefix = _fake_prefix(tmp_path, body)
    first = _fix(prefix)
    assert first.returncode == 0, first.stderr
    text = next(prefix.glob('share/*/cmake/*.cmake')).read_text()
    assert '/opt/python' not in text
    import sysconfig

    import numpy
    assert sysconfig.get_paths()['include'] in text and numpy.get_include() in text
    second = _fix(prefix)
    assert second.returncode == 0, second.stderr
    assert next(prefix.glob('share/*/cmake/*.cmake')).read_text() == text


def test_cmake_fix_fails_clearly_when_wheels_change(tmp_path: pathlib.Path) -> None:
    prefix = _fake_prefix(tmp_path, 'INTERFACE_INCLUDE_DIRECTORIES "/usr/include"\n')
    res = _fix(prefix)
    assert res.returncode == 1
    assert 'no longer applies' in res.stderr
    other = tmp_path / 'b'
    other.mkdir()
    prefix2 = _fake_prefix(other, '"/opt/python/cp311-cp311/include/python3.12"\n')
    res2 = _fix(prefix2)
    assert res2.returncode == 1
    assert 'unknown build-host path' in res2.stderr


@pytest.mark.parametrize('pkg,exe', [
    ('exo_plant_sim', 'ankle_plant'), ('exo_plant_sim', 'canopen_drive'),
    ('exo_metabolic', 'metabolic_estimator'), ('exo_low_level', 'torque_loop'),
    ('exo_plant_sim', 'arm_plant'), ('exo_low_level', 'arm_controller'),
    ('exo_metabolic', 'hilo_optimizer'), ('exo_metabolic', 'respirometer_sim'),
    ('exo_high_level', 'torque_profile'), ('exo_bringup', 'recorder'), ('exo_bringup', 'graph'),
])
def test_console_script_installed_where_ros2_run_looks(pkg: str, exe: str) -> None:
    path = ROOT / 'ros2_ws' / 'install' / pkg / 'lib' / pkg / exe
    assert path.is_file() and os.access(path, os.X_OK), path


def test_concurrent_calls_on_a_built_tree_both_run() -> None:
    procs = [subprocess.Popen([str(EXO), 'env', '--', 'python', '-c', 'print("ok")'],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0 and out.strip() == 'ok', err
        assert 'No module named' not in err


def test_a_call_waits_while_another_holds_the_setup_lock(tmp_path: pathlib.Path) -> None:
    """The lock a set-up or rebuild holds: ./exo says it waits, and proceeds once released."""
    import fcntl
    lock = tmp_path / 'setup.lock'
    env = {**os.environ, 'EXO_SETUP_LOCK': str(lock)}
    with open(lock, 'w') as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # as a set-up in progress would
        proc = subprocess.Popen([str(EXO), 'env', '--', 'python', '-c', 'print("after")'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env)
        line = proc.stderr.readline()  # blocks until the script reports the wait
        assert 'waiting for another ./exo' in line, line
        assert proc.poll() is None  # still waiting: the lock is held
        fcntl.flock(held, fcntl.LOCK_UN)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0 and out.strip() == 'after', err


def test_stamps_are_written_only_when_a_step_finished() -> None:
    """An interrupted set-up or build leaves no stamp (so the next call redoes it), and a venv
    left incomplete is removed and made again."""
    text = EXO.read_text()
    venv = text[text.index('ensure_venv() {'):text.index('# colcon build of ros2_ws')]
    assert venv.index('.exo-venv-incomplete"  #') < venv.index('pip install')
    assert venv.rindex('echo "$want" >"$VENV/.exo-venv-stamp"') > venv.index('fix_cmake_paths')
    assert 'rm -rf "$VENV"' in venv
    build = text[text.index('ensure_build() {'):text.index('enter_env() {')]
    assert build.index('rm -f "$WS/.exo-build-stamp"') < build.index('colcon" build')
    assert build.index('echo "$want" >"$WS/.exo-build-stamp"') > build.index('colcon" build')
