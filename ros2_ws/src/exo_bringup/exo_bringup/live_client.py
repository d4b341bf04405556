# SPDX-License-Identifier: Apache-2.0
"""A small Foxglove WebSocket protocol client (what Foxglove does when it opens a connection).

Used by the live_view tests and ``./exo bench --live-view`` to join a live_view server as a
viewer would: read the channel and service advertisements, subscribe channels, receive the
binary message frames, call services. Decoding uses only what the server advertised: the
``ros2msg`` schema text is parsed into a fresh rosbags typestore (:func:`decoder`), so a test
that decodes a message proves the advertised definition matches the CDR bytes.

Wire format (foxglove.sdk.v1 = foxglove.websocket.v1): text frames are JSON (``serverInfo``,
``advertise``, ``advertiseServices``, ``serviceCallFailure``, ...); binary frames start with an
opcode byte: 0x01 message data (uint32 subscription id, uint64 log time ns, payload), 0x03
service call response (uint32 service id, uint32 call id, uint32 encoding length, encoding,
payload). A client's service call request is opcode 0x02 with the layout of the response.
"""

from __future__ import annotations

import json
import re
import struct
import threading
import time
from collections import defaultdict
from typing import Any

from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = 'foxglove.sdk.v1'
_MSG_SPLIT = re.compile(r'^=+\nMSG: (\S+)\n', re.M)


def decoder(schema_name: str, schema_text: str) -> Any:
    """A ``deserialize(payload) -> message`` for an advertised ``ros2msg`` schema (rosbags)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    parts = _MSG_SPLIT.split(schema_text)
    types: dict[str, Any] = {}
    types.update(get_types_from_msg(parts[0], schema_name))
    for name, text in zip(parts[1::2], parts[2::2], strict=True):
        types.update(get_types_from_msg(text, name if '/msg/' in name
                                        else name.replace('/', '/msg/', 1)))
    store.register(types)
    return lambda payload: store.deserialize_cdr(payload, schema_name)


class LiveClient:
    """Connect to ``ws://host:port``; a background thread collects what the server sends."""

    def __init__(self, url: str, open_timeout_s: float = 10.0) -> None:
        # legacy=True: a connection object closed by close() (websockets 17), not a context
        self.ws: ClientConnection = connect(url, subprotocols=[SUBPROTOCOL], legacy=True,
                                            open_timeout=open_timeout_s, max_size=None)
        self.channels: dict[str, dict[str, Any]] = {}   # topic -> advertised channel
        self.services: dict[str, dict[str, Any]] = {}   # name -> advertised service
        self.server_info: dict[str, Any] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)  # topic -> frames
        self.counts: dict[str, int] = defaultdict(int)
        self.keep = 2000                               # frames kept per topic
        self._sub_topic: dict[int, str] = {}
        self._responses: dict[int, tuple[bool, Any]] = {}
        self._call_id = 0
        self._lock = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        try:
            for frame in self.ws:
                with self._lock:
                    if self._handle(frame):
                        self._lock.notify_all()
        except Exception:  # noqa: BLE001 - the connection closed: the waits time out
            pass
        with self._lock:
            self._closed = True
            self._lock.notify_all()

    def _handle(self, frame: str | bytes) -> bool:
        """Take one frame; True if a waiter should look now (not for data: they poll)."""
        if isinstance(frame, str):
            msg = json.loads(frame)
            op = msg.get('op')
            if op == 'serverInfo':
                self.server_info = msg
            elif op == 'advertise':
                for channel in msg['channels']:
                    self.channels[channel['topic']] = channel
            elif op == 'unadvertise':
                gone = set(msg['channelIds'])
                self.channels = {t: c for t, c in self.channels.items() if c['id'] not in gone}
            elif op == 'advertiseServices':
                for service in msg['services']:
                    self.services[service['name']] = service
            elif op == 'serviceCallFailure':
                self._responses[msg['callId']] = (False, msg.get('message', ''))
            return True
        if frame[0] == 0x01:
            sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
            topic = self._sub_topic.get(sub_id)
            if topic is not None:
                self.counts[topic] += 1
                kept = self.messages[topic]
                kept.append((log_time, bytes(frame[13:])))
                if len(kept) > self.keep:
                    del kept[:len(kept) - self.keep]
            return False
        if frame[0] == 0x03:
            _, call_id, enc_len = struct.unpack_from('<III', frame, 1)
            self._responses[call_id] = (True, bytes(frame[13 + enc_len:]))
            return True
        return False

    def wait_for(self, condition: Any, timeout_s: float) -> bool:
        """Wait until ``condition(self)`` holds: checked under the receive lock at each
        advertisement or service answer and every 0.1 s (message data does not wake it)."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while not condition(self):
                left = deadline - time.monotonic()
                if left <= 0 or self._closed:
                    return bool(condition(self))
                self._lock.wait(min(left, 0.1))
            return True

    def subscribe(self, topics: list[str]) -> None:
        subs = []
        with self._lock:
            for topic in topics:
                channel = self.channels[topic]
                sub_id = len(self._sub_topic) + 1
                self._sub_topic[sub_id] = topic
                subs.append({'id': sub_id, 'channelId': channel['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def call(self, name: str, payload: bytes, timeout_s: float = 10.0) -> tuple[bool, Any]:
        """Call an advertised service with a CDR request: (True, response CDR) or
        (False, the server's failure message)."""
        with self._lock:
            self._call_id += 1
            call_id = self._call_id
            service_id = self.services[name]['id']
        encoding = b'cdr'
        self.ws.send(struct.pack('<BIII', 0x02, service_id, call_id, len(encoding))
                     + encoding + payload)
        if not self.wait_for(lambda c: call_id in c._responses, timeout_s):
            return False, f'no answer from {name} within {timeout_s} s'
        with self._lock:
            return self._responses.pop(call_id)

    def close(self) -> None:
        self.ws.close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> LiveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def watch(url: str, seconds: float, connect_timeout_s: float = 60.0) -> dict[str, Any]:
    """Join ``url`` as a viewer, subscribe every channel (also ones advertised later) for
    ``seconds`` and return the messages and rate received per topic."""
    end = time.monotonic() + connect_timeout_s
    while True:
        try:
            client = LiveClient(url)
            break
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)
    subscribed: set[str] = set()
    with client:
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            with client._lock:
                new = sorted(set(client.channels) - subscribed)
            if new:
                client.subscribe(new)
                subscribed.update(new)
            time.sleep(0.2)
        span = time.monotonic() - t0
        with client._lock:
            counts = dict(client.counts)
    return {'url': url, 'seconds': span, 'channels': sorted(subscribed), 'messages': counts,
            'rate_hz': {t: n / span for t, n in counts.items()}}


def main(argv: list[str] | None = None) -> int:
    """``python -m exo_bringup.live_client ws://HOST:PORT --seconds S [--out FILE]``."""
    import argparse
    import signal
    import sys

    parser = argparse.ArgumentParser(prog='live_client', description=watch.__doc__)
    parser.add_argument('url')
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--out', default=None, help='write the JSON result here (else stdout)')
    ns = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        result = watch(ns.url, ns.seconds)
    except KeyboardInterrupt:
        return 130
    except OSError as exc:
        print(f'live_client: cannot join {ns.url}: {exc}', file=sys.stderr)
        return 1
    text = json.dumps(result)
    if ns.out:
        with open(ns.out, 'w', encoding='utf-8') as fh:
            fh.write(text + '\n')
    else:
        print(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
