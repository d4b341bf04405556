# SPDX-License-Identifier: Apache-2.0
"""rosbag2 helpers on the rosbags library: a typestore that knows exo_msgs, and bag reading.

Reading never modifies a bag (:class:`Bag`): the metadata is validated (its storage paths must
stay inside the bag folder), the storage files are opened read-only and parsed defensively, and
whatever is damaged (a torn tail, an undecodable chunk or message, an uncommitted sqlite
transaction) is dropped in memory and reported (:class:`BagReport`); a bag that cannot be read at
all raises :class:`BagError` with one line naming the reason.

The exo_msgs types are registered from the package's installed ``.msg`` files (found through
AMENT_PREFIX_PATH), so every bag carries the full message definitions and a lab PC's
``ros2 bag info`` / ``ros2 bag play`` can read it (rosbags round trip).
"""

from __future__ import annotations

import dataclasses
import functools
import os
import pathlib
import shutil
import sqlite3
import struct
import tempfile
import zlib
from collections.abc import Iterable, Iterator
from typing import Any

import yaml
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from exo_bringup.cliutil import CliError, one_line

# topic -> message type of the ankle graph; the recorder's default topic set
ANKLE_TOPICS: dict[str, str] = {
    '/exo/sensors': 'exo_msgs/msg/AnkleSensors',
    '/exo/ground_truth': 'exo_msgs/msg/PlantGroundTruth',
    '/exo/torque_setpoint': 'exo_msgs/msg/TorqueSetpoint',
    '/exo/motor_command': 'exo_msgs/msg/MotorCommand',
    '/exo/gait_phase': 'exo_msgs/msg/GaitPhase',
    '/exo/stride_summary': 'exo_msgs/msg/StrideSummary',
    '/exo/plant/faults': 'exo_msgs/msg/FaultStatus',
    '/exo/high_level/faults': 'exo_msgs/msg/FaultStatus',
    '/exo/low_level/faults': 'exo_msgs/msg/FaultStatus',
    '/exo/drive/state': 'exo_msgs/msg/DriveState',
}


def msg_dir(package: str = 'exo_msgs') -> pathlib.Path:
    """The installed ``share/<package>/msg`` directory (AMENT_PREFIX_PATH), or the source tree."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = pathlib.Path(prefix, 'share', package, 'msg')
        if candidate.is_dir():
            return candidate
    source = pathlib.Path(__file__).resolve().parents[2] / package / 'msg'
    if source.is_dir():
        return source
    raise FileNotFoundError(f'no msg/ directory of {package!r} on AMENT_PREFIX_PATH')


@functools.lru_cache(maxsize=1)
def typestore() -> Any:
    """ROS 2 Jazzy typestore with every exo_msgs message registered from its .msg file."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(msg_dir().glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(encoding='utf-8'),
                                        f'exo_msgs/msg/{path.stem}'))
    store.register(types)
    return store



# -- reading, read-only and defensively -----------------------------------------------------------
#: metadata.yaml larger than this is refused (a rosbag2 metadata file is a few kB)
MAX_METADATA_BYTES = 4 * 1024 * 1024
#: storage files per bag (split bags)
MAX_STORAGE_FILES = 10000
MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_DATA_END = 0x0F


class BagError(CliError):
    """A bag that cannot be read at all; the message (one line) names the bag and the reason."""

    def __init__(self, message: str) -> None:
        super().__init__(one_line(message))


@dataclasses.dataclass
class BagReport:
    """What reading a bag found: kept messages and everything dropped, with the reasons."""

    storage: str
    kept: int = 0
    dropped_messages: int = 0
    dropped_bytes: int = 0
    problems: list[str] = dataclasses.field(default_factory=list)

    @property
    def damaged(self) -> bool:
        return bool(self.problems)

    def line(self, bag: pathlib.Path | str) -> str:
        """The one line a tool prints when the bag was damaged."""
        first = '; '.join(self.problems[:3]) + ('; ...' if len(self.problems) > 3 else '')
        return (f'{bag} is damaged ({first}); repaired in memory, the input is untouched: kept '
                f'{self.kept} messages, dropped {self.dropped_messages} messages and '
                f'{self.dropped_bytes} bytes')


def _inside(root: pathlib.Path, rel: object) -> pathlib.Path:
    """``root / rel`` for a relative path that stays inside ``root`` (symlinks followed)."""
    if not isinstance(rel, str) or not rel or '\x00' in rel:
        raise BagError(f'{root}: metadata.yaml relative_file_paths holds {rel!r}, not a file name')
    pure = pathlib.PurePosixPath(rel)
    if pure.is_absolute() or '..' in pure.parts or pathlib.PureWindowsPath(rel).drive:
        raise BagError(f'{root}: metadata.yaml relative_file_paths entry {rel!r} leaves the bag '
                       f'folder')
    path = root / pure.name if len(pure.parts) == 1 else root.joinpath(*pure.parts)
    try:
        resolved = path.resolve(strict=True)
    except (OSError, RuntimeError):
        raise BagError(f'{root}: storage file {rel!r} of metadata.yaml is missing') from None
    if root.resolve() not in resolved.parents:
        raise BagError(f'{root}: storage file {rel!r} resolves outside the bag folder')
    if not resolved.is_file():
        raise BagError(f'{root}: storage file {rel!r} is not a regular file')
    return resolved


def read_metadata(bag: pathlib.Path | str) -> dict[str, Any]:
    """The validated ``rosbag2_bagfile_information`` of a bag folder.

    Returns:
        ``{'storage': 'mcap'|'sqlite3', 'files': [absolute paths inside the folder],
        'message_count': int or None, 'custom_data': {str: str}}``.

    Raises:
        BagError: not a bag folder, unreadable, malformed or hostile metadata.yaml (a storage
            path that leaves the folder, a non-string custom datum, ...).
    """
    bag = pathlib.Path(bag)
    meta_path = bag / 'metadata.yaml'
    if not bag.is_dir() or not meta_path.is_file():
        raise BagError(f'{bag} is not a rosbag2 folder (no metadata.yaml)')
    try:
        if meta_path.stat().st_size > MAX_METADATA_BYTES:
            raise BagError(f'{meta_path}: larger than {MAX_METADATA_BYTES} bytes')
        text = meta_path.read_bytes().decode('utf-8')
        data = yaml.safe_load(text)
    except BagError:
        raise
    except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError, ValueError) as exc:
        raise BagError(f'{meta_path}: unreadable: {one_line(exc)}') from None
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{meta_path}: no rosbag2_bagfile_information mapping')
    storage = info.get('storage_identifier')
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'{meta_path}: storage_identifier {storage!r} is not mcap or sqlite3')
    rel = info.get('relative_file_paths')
    if not isinstance(rel, list) or not rel or len(rel) > MAX_STORAGE_FILES:
        raise BagError(f'{meta_path}: relative_file_paths must be a list of 1 to '
                       f'{MAX_STORAGE_FILES} file names')
    files = [_inside(bag, r) for r in rel]
    if len(set(files)) != len(files):
        raise BagError(f'{meta_path}: relative_file_paths names a file twice')
    custom = info.get('custom_data') or {}
    if not (isinstance(custom, dict) and all(isinstance(k, str) and isinstance(v, str)
                                             for k, v in custom.items())):
        raise BagError(f'{meta_path}: custom_data must map strings to strings')
    count = info.get('message_count')
    if not (isinstance(count, int) and not isinstance(count, bool) and count >= 0):
        count = None
    return {'storage': storage, 'files': files, 'message_count': count, 'custom_data': custom}


class _Buf:
    """Bounds-checked little-endian reads from one record body (ValueError when short)."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise ValueError(f'field of {n} bytes at {self.pos} overruns a {len(self.data)}-byte '
                             f'record')
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return struct.unpack('<H', self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack('<I', self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack('<Q', self.take(8))[0]

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode('utf-8')

    def rest(self) -> memoryview:
        return self.take(len(self.data) - self.pos)


def _records(data: memoryview, start: int) -> Iterator[tuple[int, int, memoryview]]:
    """(offset, opcode, body) of the records from ``start``; stops at the first torn one and
    yields (offset, -1, empty) for it."""
    pos, size = start, len(data)
    while pos < size:
        if pos + 9 > size:
            yield pos, -1, data[0:0]
            return
        op = data[pos]
        length = struct.unpack_from('<Q', data, pos + 1)[0]
        if op == 0 or pos + 9 + length > size:
            yield pos, -1, data[0:0]
            return
        yield pos, op, data[pos + 9:pos + 9 + length]
        pos += 9 + length


class _Salvage:
    """Every decodable message of a bag, read-only: (timestamp, connection id, raw CDR)."""

    def __init__(self, report: BagReport) -> None:
        self.report = report
        self.connections: dict[int, tuple[str, str]] = {}  # id -> (topic, msgtype)
        self.entries: list[tuple[int, int, bytes]] = []
        self.definitions: dict[str, tuple[str, str]] = {}  # msgtype -> (encoding, text)

    def drop(self, problem: str, messages: int = 0, nbytes: int = 0) -> None:
        problem = one_line(problem)
        if problem not in self.report.problems:
            self.report.problems.append(problem)
        self.report.dropped_messages += messages
        self.report.dropped_bytes += nbytes

    # mcap --------------------------------------------------------------------------------------
    def mcap(self, path: pathlib.Path, file_no: int) -> None:
        raw = path.read_bytes()
        data = memoryview(raw)
        if bytes(data[:8]) != MCAP_MAGIC:
            raise BagError(f'{path}: not an mcap file (bad magic)')
        if len(data) < 16 or bytes(data[-8:]) != MCAP_MAGIC:
            self.drop('no mcap footer (a killed recorder or a truncated copy)')
        schemas: dict[int, str] = {}
        channels: dict[int, int] = {}  # mcap channel id -> our connection id
        for offset, op, body in _records(data, 8):
            if op == -1:
                self.drop(f'torn record at byte {offset} of {path.name}', 0, len(data) - offset)
                return
            if op in (_OP_DATA_END, _OP_FOOTER):
                return  # the summary section that follows only repeats the data section
            try:
                if op == _OP_CHUNK:
                    self._chunk(body, offset, path, schemas, channels, file_no)
                else:
                    self._record(op, body, schemas, channels, file_no)
            except (ValueError, UnicodeDecodeError, struct.error) as exc:
                self.drop(f'undecodable record at byte {offset} of {path.name} ({exc})', 0,
                          9 + len(body))

    def _chunk(self, body: memoryview, offset: int, path: pathlib.Path,
               schemas: dict[int, str], channels: dict[int, int], file_no: int) -> None:
        from rosbags.rosbag2.storage_mcap import DECOMPRESSORS
        buf = _Buf(body)
        buf.u64()
        buf.u64()
        size, crc = buf.u64(), buf.u32()
        compression = buf.string()
        packed = buf.take(buf.u64())
        if compression not in DECOMPRESSORS:
            raise ValueError(f'chunk compression {compression!r} unknown')
        try:
            inner = bytes(DECOMPRESSORS[compression](bytes(packed), size))
        except Exception as exc:  # noqa: BLE001 - any decompressor failure: a damaged chunk
            raise ValueError(f'chunk does not decompress: {one_line(exc)}') from None
        if len(inner) != size or (crc and zlib.crc32(inner) != crc):
            raise ValueError('chunk size or CRC mismatch')
        view = memoryview(inner)
        for sub_offset, op, sub in _records(view, 0):
            if op == -1:
                self.drop(f'torn record inside the chunk at byte {offset} of {path.name}', 0,
                          len(view) - sub_offset)
                return
            try:
                self._record(op, sub, schemas, channels, file_no)
            except (ValueError, UnicodeDecodeError, struct.error) as exc:
                self.drop(f'undecodable record in the chunk at byte {offset} of {path.name} '
                          f'({exc})', 0, 9 + len(sub))

    def _record(self, op: int, body: memoryview, schemas: dict[int, str],
                channels: dict[int, int], file_no: int) -> None:
        buf = _Buf(body)
        if op == _OP_SCHEMA:
            sid, name, encoding = buf.u16(), buf.string(), buf.string()
            text = bytes(buf.take(buf.u32())).decode('utf-8')
            schemas[sid] = name
            if encoding in ('ros2msg', 'ros2idl') and text:
                self.definitions.setdefault(name, (encoding, text))
        elif op == _OP_CHANNEL:
            cid, sid, topic = buf.u16(), buf.u16(), buf.string()
            if sid not in schemas:
                raise ValueError(f'channel {topic!r} refers to unknown schema {sid}')
            if not topic.startswith('/') or schemas[sid].count('/') != 2:
                raise ValueError(f'channel {topic!r} of type {schemas[sid]!r} is not ROS 2')
            key = (topic, schemas[sid])
            ours = next((k for k, v in self.connections.items() if v == key), None)
            if ours is None:
                ours = len(self.connections) + 1
                self.connections[ours] = key
            channels[cid] = ours
        elif op == _OP_MESSAGE:
            cid, _seq, log_time = buf.u16(), buf.u32(), buf.u64()
            buf.u64()
            payload = bytes(buf.rest())
            if cid not in channels:
                self.drop('messages of an unknown channel', 1, len(body))
                return
            self.entries.append((log_time, channels[cid], payload))
        # header, message indexes, attachments, metadata, statistics: nothing to keep

    # sqlite3 -----------------------------------------------------------------------------------
    def sqlite(self, path: pathlib.Path) -> None:
        side = [p for p in (path.with_name(path.name + '-journal'),
                            path.with_name(path.name + '-wal')) if p.is_file()]
        if any(p.stat().st_size > 0 for p in side):
            # a killed writer: let sqlite roll the uncommitted tail back, in a copy
            self.drop('uncommitted sqlite transaction (a killed recorder): rolled back in a copy')
            with tempfile.TemporaryDirectory(prefix='exo-bag-') as tmp:
                copy = pathlib.Path(tmp) / path.name
                shutil.copyfile(path, copy)
                for p in side:
                    shutil.copyfile(p, copy.with_name(p.name))
                self._sqlite_rows(copy, f'file:{copy}', path)
            return
        try:
            self._sqlite_rows(path, f'file:{path}?mode=ro', path)
        except _Malformed:
            # a truncated file: its header promises pages that are gone; a copy with the page
            # count of what is there reads every page that survived
            with tempfile.TemporaryDirectory(prefix='exo-bag-') as tmp:
                copy = pathlib.Path(tmp) / path.name
                if not _sqlite_fixed_copy(path, copy):
                    raise BagError(f'{path}: not a rosbag2 sqlite3 database') from None
                self.drop('truncated or damaged sqlite file: read from a copy with its page count '
                          'set to the pages present')
                try:
                    self._sqlite_rows(copy, f'file:{copy}', path)
                except _Malformed as exc:
                    raise BagError(f'{path}: not a rosbag2 sqlite3 database ({exc})') from None

    def _sqlite_rows(self, path: pathlib.Path, uri: str, shown: pathlib.Path) -> None:
        try:
            conn = sqlite3.connect(uri, uri=True)
        except (sqlite3.Error, ValueError) as exc:
            raise BagError(f'{shown}: cannot open: {exc}') from None
        conn.text_factory = lambda b: b.decode('utf-8', 'replace')  # damaged text stays text
        try:
            try:
                topics = conn.execute('SELECT id, name, type FROM topics').fetchall()
            except (sqlite3.Error, ValueError) as exc:
                raise _Malformed(str(exc)) from None
            try:
                defs = conn.execute('SELECT topic_type, encoding, encoded_message_definition '
                                    'FROM message_definitions').fetchall()
            except (sqlite3.Error, ValueError):
                defs = []  # older bags: no definitions, the default typestore decodes
            for msgtype, encoding, text in defs:
                if isinstance(msgtype, str) and encoding in ('ros2msg', 'ros2idl') and \
                        isinstance(text, str) and text:
                    self.definitions.setdefault(msgtype, (encoding, text))
            ids = {}
            for tid, name, msgtype in topics:
                if not (isinstance(name, str) and isinstance(msgtype, str)
                        and msgtype.count('/') == 2):
                    self.drop(f'topic row {tid!r} is malformed')
                    continue
                key = (name, msgtype)
                ours = next((k for k, v in self.connections.items() if v == key), None)
                if ours is None:
                    ours = len(self.connections) + 1
                    self.connections[ours] = key
                ids[tid] = ours
            last, failures = -(2**63), 0
            limit = path.stat().st_size // 8 + 1000  # a row takes more bytes than this
            while True:  # in id ranges: a damaged page loses the rows it held, not the rest
                try:
                    rows = conn.execute('SELECT id, topic_id, timestamp, data FROM messages '
                                        'WHERE id > ? ORDER BY id LIMIT 200', (last,)).fetchall()
                except (sqlite3.Error, ValueError) as exc:
                    failures += 1
                    self.drop(f'damaged sqlite pages ({exc})')
                    if failures > 200 or last < 0:
                        return
                    last += 200  # skip past the damaged range
                    continue
                failures = 0
                if not rows:
                    return
                if not all(isinstance(r[0], int) for r in rows) or rows[-1][0] <= last \
                        or len(self.entries) > limit:
                    self.drop('damaged sqlite index (message ids out of order)')
                    return  # a corrupted b-tree may loop: stop where ids stop increasing
                for mid, tid, stamp, blob in rows:
                    if mid <= last:
                        continue
                    last = mid
                    if tid not in ids or not isinstance(stamp, int) or not isinstance(
                            blob, bytes):
                        self.drop('malformed message rows', 1,
                                  len(blob) if isinstance(blob, bytes) else 0)
                        continue
                    self.entries.append((stamp, ids[tid], blob))
        finally:
            conn.close()


class _Malformed(Exception):
    """sqlite could not read the bag's schema (truncated or damaged file)."""


def _sqlite_fixed_copy(path: pathlib.Path, copy: pathlib.Path) -> bool:
    """Copy a sqlite file cut to whole pages, with the header's page count set to them."""
    data = bytearray(path.read_bytes())
    if len(data) < 100 or not data.startswith(b'SQLite format 3\x00'):
        return False
    page = int.from_bytes(data[16:18], 'big')
    page = 65536 if page == 1 else page
    if page < 512 or page & (page - 1):
        return False
    pages = len(data) // page
    if pages < 1:
        return False
    del data[pages * page:]
    data[28:32] = pages.to_bytes(4, 'big')
    copy.write_bytes(bytes(data))
    return True


def _bag_typestore(definitions: dict[str, tuple[str, str]], report: BagReport) -> Any:
    """The default typestore with the bag's own message definitions on top (a bag recorded
    with an older .msg decodes with the definition it was recorded with, as AnyReader does)."""
    from rosbags.typesys import get_types_from_idl
    base = typestore()
    if not definitions:
        return base
    typs = dict(base.fielddefs)
    for msgtype, (encoding, text) in definitions.items():
        try:
            if encoding == 'ros2msg':
                typs.update(get_types_from_msg(text, msgtype))
            else:
                sep = '=' * 80 + '\n'
                for block in text.split(sep)[1:] if text.startswith(f'{sep}IDL: ') else [text]:
                    typs.update(get_types_from_idl(block.split('\n', 1)[-1]))
        except Exception as exc:  # noqa: BLE001 - a damaged definition: the default one decodes
            report.problems.append(f'unparsable definition of {msgtype} ({type(exc).__name__})')
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(typs)
    except Exception as exc:  # noqa: BLE001
        report.problems.append(f"the bag's message definitions conflict ({one_line(exc)})")
        return base
    return store


class Bag:
    """A bag read read-only into memory, every damaged part dropped and reported.

    Opening never writes to the bag folder: mcap files are parsed record by record (a torn tail
    or an undecodable chunk is dropped, the rest kept), sqlite3 databases are opened
    ``mode=ro`` (a hot journal of a killed writer is rolled back in a temporary copy). Messages
    that do not deserialize are dropped as they are met (counted in :attr:`report`).

    Raises:
        BagError: the folder or its metadata is malformed, or no storage file is readable.
    """

    def __init__(self, path: pathlib.Path | str) -> None:
        self.path = pathlib.Path(path)
        meta = read_metadata(self.path)
        self.storage: str = meta['storage']
        self.custom_data: dict[str, str] = dict(meta['custom_data'])
        self.report = BagReport(self.storage)
        salvage = _Salvage(self.report)
        for i, file in enumerate(meta['files']):
            try:
                if self.storage == 'mcap':
                    salvage.mcap(file, i)
                else:
                    salvage.sqlite(file)
            except OSError as exc:
                raise BagError(f'{file}: unreadable: {one_line(exc)}') from None
        salvage.entries.sort(key=lambda e: e[0])  # time order (stable: file order on ties)
        self.connections = salvage.connections
        self._store = _bag_typestore(salvage.definitions, self.report)
        self._entries = salvage.entries
        self._bad: set[int] = set()  # entries found undecodable
        self.report.kept = len(self._entries)
        if meta['message_count'] is not None and meta['message_count'] != len(self._entries) \
                and not self.report.damaged:
            self.report.problems.append(
                f"metadata.yaml counts {meta['message_count']} messages, the storage holds "
                f'{len(self._entries)}')

    @property
    def topics(self) -> dict[str, str]:
        """topic -> message type."""
        return {t: m for t, m in self.connections.values()}

    def raw_messages(self, topics: Iterable[str] | None = None, check: bool = True
                     ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, msgtype, timestamp ns, raw CDR) in time order; with ``check`` only messages
        that deserialize (the others are dropped and counted)."""
        for topic, msgtype, stamp, raw, _ in self._iter(topics, check):
            yield topic, msgtype, stamp, raw

    def messages(self, topics: Iterable[str] | None = None
                 ) -> Iterator[tuple[str, int, Any]]:
        """(topic, timestamp ns, deserialized message) in time order."""
        for topic, _, stamp, _, msg in self._iter(topics, True):
            yield topic, stamp, msg

    def records(self, topics: Iterable[str] | None = None
                ) -> Iterator[tuple[str, str, int, bytes, Any]]:
        """(topic, msgtype, timestamp ns, raw CDR, deserialized message) in time order."""
        return self._iter(topics, True)

    def _iter(self, topics: Iterable[str] | None, check: bool
              ) -> Iterator[tuple[str, str, int, bytes, Any]]:
        wanted = None if topics is None else set(topics)
        store = self._store
        for i, (stamp, cid, raw) in enumerate(self._entries):
            topic, msgtype = self.connections[cid]
            if (wanted is not None and topic not in wanted) or i in self._bad:
                continue
            msg = None
            if check:
                try:
                    msg = store.deserialize_cdr(raw, msgtype)
                except Exception as exc:  # noqa: BLE001 - any decode failure: a damaged message
                    self._bad.add(i)
                    problem = f'undecodable {msgtype} on {topic} ({type(exc).__name__})'
                    if problem not in self.report.problems:
                        self.report.problems.append(problem)
                    self.report.dropped_messages += 1
                    self.report.dropped_bytes += len(raw)
                    self.report.kept -= 1
                    continue
            yield topic, msgtype, stamp, raw, msg

    def counts(self) -> dict[str, int]:
        """Messages per topic held by the storage (before deserialization)."""
        out: dict[str, int] = {t: 0 for t in self.topics}
        for _, cid, _ in self._entries:
            out[self.connections[cid][0]] += 1
        return out

    def duration_ns(self) -> int:
        if not self._entries:
            return 0
        return self._entries[-1][0] - self._entries[0][0]


def open_bag(bag: pathlib.Path | str | Bag) -> Bag:
    """A :class:`Bag` (itself when given one)."""
    return bag if isinstance(bag, Bag) else Bag(bag)


def read_messages(bag: pathlib.Path | str | Bag,
                  topics: list[str] | None = None) -> Iterator[tuple[str, int, Any]]:
    """Yield (topic, bag timestamp ns, deserialized message) in time order (read-only)."""
    yield from open_bag(bag).messages(topics)


def bag_info(bag: pathlib.Path | str | Bag) -> dict[str, Any]:
    """Topic -> (type, count), plus custom metadata, as ``ros2 bag info`` would show."""
    b = open_bag(bag)
    counts = b.counts()
    return {'topics': {t: {'type': m, 'count': counts[t]} for t, m in b.topics.items()},
            'custom_data': b.custom_data, 'duration_ns': b.duration_ns()}
