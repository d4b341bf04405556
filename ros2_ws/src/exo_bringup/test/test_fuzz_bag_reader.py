# SPDX-License-Identifier: Apache-2.0
"""Fuzzing the bag reader and its in-memory repair, the metadata parser and the graph
configuration loader (issue 15). Property: a clean error (BagError / ValueError) or a correct
result, never another exception, and the input files never change (hash before and after).

hypothesis runs derandomized (the same examples every run).
"""

from __future__ import annotations

import hashlib
import pathlib
import shutil
import tempfile

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from exo_bringup import bagio

FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
N_MSGS = 40


def _digest(folder: pathlib.Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob('*')):
        if p.is_file():
            h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope='module')
def clean_bags(tmp_path_factory) -> dict[str, pathlib.Path]:
    """Small bags written by rosbags' Writer: N_MSGS AnkleSensors with ticks 0..N-1."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header  # noqa: N813

    store = bagio.typestore()
    AnkleSensors = store.types['exo_msgs/msg/AnkleSensors']  # noqa: N806
    Time = store.types['builtin_interfaces/msg/Time']  # noqa: N806
    out = {}
    for storage, plugin in (('mcap', StoragePlugin.MCAP), ('sqlite3', StoragePlugin.SQLITE3)):
        path = tmp_path_factory.mktemp(f'fuzz_{storage}') / 'bag'
        with Writer(path, version=9, storage_plugin=plugin) as writer:
            conn = writer.add_connection('/exo/sensors', 'exo_msgs/msg/AnkleSensors',
                                         typestore=store)
            for k in range(N_MSGS):
                kwargs = {}
                for f, (kind, spec) in store.fielddefs['exo_msgs/msg/AnkleSensors'][1]:
                    if f in ('header', 'tick'):
                        continue
                    kwargs[f] = _zero(kind, spec)
                msg = AnkleSensors(header=Header(stamp=Time(sec=k, nanosec=0), frame_id=''),
                                   tick=k, **kwargs)
                writer.write(conn, 1_000_000_000 * (k + 1),
                             store.serialize_cdr(msg, 'exo_msgs/msg/AnkleSensors'))
        out[storage] = path
    return out


def _zero(kind: object, spec: object) -> object:
    """A default value of a rosbags field definition (base types only in AnkleSensors)."""
    name = spec[0] if isinstance(spec, tuple) else spec
    if name == 'bool':
        return False
    if name == 'string':
        return ''
    if isinstance(name, str) and name.startswith(('float', 'double')):
        return 0.0
    return 0


def test_clean_bags_read_back_exactly(clean_bags) -> None:
    for path in clean_bags.values():
        bag = bagio.Bag(path)
        assert [m.tick for _, _, m in bag.messages()] == list(range(N_MSGS))
        assert not bag.report.damaged


def _check(bag_dir: pathlib.Path) -> None:
    before = _digest(bag_dir)
    try:
        bag = bagio.Bag(bag_dir)
        ticks = [getattr(m, 'tick', None) for _, _, m in bag.messages()]  # a flipped schema
        # may rename the field: still a decodable message
        info = bagio.bag_info(bag)
    except bagio.BagError as exc:
        assert str(exc) and '\n' not in str(exc)
    else:
        # what is kept is a subset of what was written, with the report consistent
        assert bag.report.kept == len(ticks) <= N_MSGS + 5
        assert len(info['topics']) <= 2  # a flipped topic name is still a (wrong) name
        if not bag.report.damaged:
            assert bag.report.dropped_messages == 0
    assert _digest(bag_dir) == before


@settings(FUZZ, max_examples=200)
@given(storage=st.sampled_from(['mcap', 'sqlite3']),
       flips=st.lists(st.tuples(st.floats(0.0, 1.0, allow_nan=False), st.integers(0, 7)),
                      min_size=0, max_size=6),
       cut=st.one_of(st.none(), st.floats(0.0, 1.0, allow_nan=False)),
       junk=st.binary(max_size=64))
def test_damaged_storage_gives_result_or_clean_error(clean_bags, tmp_path, storage, flips, cut,
                                                     junk) -> None:
    work = pathlib.Path(tempfile.mkdtemp(dir=tmp_path)) / 'bag'
    shutil.copytree(clean_bags[storage], work)
    f = next(p for p in work.iterdir() if p.suffix in ('.mcap', '.db3'))
    data = bytearray(f.read_bytes())
    for pos, bit in flips:
        i = min(int(pos * len(data)), len(data) - 1)
        data[i] ^= 1 << bit
    if cut is not None:
        del data[int(cut * len(data)):]
    data += junk
    f.write_bytes(bytes(data))
    _check(work)


@FUZZ
@given(text=st.one_of(st.text(max_size=300), st.binary(max_size=300).map(
    lambda b: b.decode('latin-1'))),
       keep_info=st.booleans())
def test_fuzzed_metadata_gives_result_or_clean_error(clean_bags, tmp_path, text,
                                                     keep_info) -> None:
    work = pathlib.Path(tempfile.mkdtemp(dir=tmp_path)) / 'bag'
    shutil.copytree(clean_bags['mcap'], work)
    meta = work / 'metadata.yaml'
    if keep_info:  # a valid document with one fuzzed value spliced in
        original = meta.read_text()
        text = original.replace('bag.mcap', text.replace('\n', ' ')[:80] or 'x', 1)
    meta.write_text(text, encoding='utf-8', errors='surrogateescape')
    _check(work)


@FUZZ
@given(doc=st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=20)),
    lambda children: st.one_of(st.lists(children, max_size=4),
                               st.dictionaries(st.text(max_size=12), children, max_size=4)),
    max_leaves=20),
       section=st.sampled_from(['graph', '/**', 'ankle_plant', 'torque_loop', 'recorder',
                                'nonsense']))
def test_graph_config_loader_gives_result_or_value_error(tmp_path, doc, section) -> None:
    import yaml

    from exo_bringup.graph import load_config
    path = pathlib.Path(tempfile.mkdtemp(dir=tmp_path)) / 'config.yaml'
    text = yaml.safe_dump({section: {'ros__parameters': doc}}, allow_unicode=True)
    path.write_text(text, encoding='utf-8')
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    try:
        config = load_config(path)
    except ValueError as exc:
        assert str(exc)
    else:
        assert isinstance(config, dict) and 'graph' in config
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


@FUZZ
@given(raw=st.binary(max_size=400))
def test_graph_config_loader_on_raw_bytes(tmp_path, raw) -> None:
    from exo_bringup.graph import load_config
    path = pathlib.Path(tempfile.mkdtemp(dir=tmp_path)) / 'config.yaml'
    path.write_bytes(raw)
    try:
        load_config(path)
    except ValueError:
        pass
    assert path.read_bytes() == raw
