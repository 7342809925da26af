"""A plain Foxglove WebSocket protocol client over a raw socket (RFC 6455 framing), for the tests.

It speaks only what a viewer needs: the handshake with the ``foxglove.sdk.v1``
subprotocol, the server's JSON ops (serverInfo, advertise), ``subscribe``, and the
binary message-data frames (opcode 1: subscription id, log time, payload).
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time

SUBPROTOCOL = "foxglove.sdk.v1"


class FoxgloveClient:
    def __init__(self, host: str, port: int, timeout: float = 10.0, subprotocol: str = SUBPROTOCOL):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           f"Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("server closed during the handshake")
            head += chunk
        head, self._buf = head.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        if not lines[0].startswith("HTTP/1.1 101"):
            raise ConnectionError(f"handshake refused: {lines[0]}")
        headers = {k.strip().lower(): v.strip() for k, _, v in (x.partition(":") for x in lines[1:])}
        self.protocol = headers.get("sec-websocket-protocol", "")
        self.channels: dict[int, dict] = {}
        self.server_info: dict = {}

    # ------------------------------------------------------------------ framing
    def _read(self, n: int) -> bytes:
        while len(self._buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("server closed the connection")
            self._buf += chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def _frame(self) -> tuple[int, bytes]:
        b0, b1 = self._read(2)
        opcode, n = b0 & 0x0F, b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._read(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._read(8))[0]
        mask = self._read(4) if b1 & 0x80 else None
        data = self._read(n)
        if mask:
            data = bytes(c ^ mask[i % 4] for i, c in enumerate(data))
        if not b0 & 0x80:  # fragmented: append continuation frames
            while True:
                op2, more, fin = self._continuation()
                data += more
                if fin:
                    break
        return opcode, data

    def _continuation(self) -> tuple[int, bytes, bool]:
        b0, b1 = self._read(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._read(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._read(8))[0]
        return b0 & 0x0F, self._read(n), bool(b0 & 0x80)

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        self.sock.sendall(head + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(payload)))

    # ------------------------------------------------------------------ protocol
    def recv(self):
        """The next op: ("json", dict) or ("message", subscription_id, log_time_ns, payload)."""
        while True:
            opcode, data = self._frame()
            if opcode == 1:
                op = json.loads(data)
                if op.get("op") == "advertise":
                    for ch in op["channels"]:
                        self.channels[ch["id"]] = ch
                elif op.get("op") == "serverInfo":
                    self.server_info = op
                return ("json", op)
            if opcode == 2 and data and data[0] == 1:
                sub, log_time = struct.unpack_from("<IQ", data, 1)
                return ("message", sub, log_time, data[13:])
            if opcode == 8:
                raise ConnectionError("server sent close")
            if opcode == 9:
                self._send(10, data)

    def wait_for_topics(self, topics, timeout: float = 10.0) -> dict[str, int]:
        """Read until every topic is advertised; returns topic -> channel id."""
        deadline = time.monotonic() + timeout
        while True:
            have = {ch["topic"]: cid for cid, ch in self.channels.items()}
            if all(t in have for t in topics):
                return have
            if time.monotonic() > deadline:
                raise AssertionError(f"not advertised: {set(topics) - set(have)}")
            self.recv()

    def subscribe(self, channel_ids) -> dict[int, int]:
        """Subscribe to channels; returns subscription id -> channel id."""
        subs = {i + 1: cid for i, cid in enumerate(channel_ids)}
        self._send(1, json.dumps({"op": "subscribe", "subscriptions": [{"id": s, "channelId": c}
                                                                     for s, c in subs.items()]}).encode())
        return subs

    def close(self) -> None:
        try:
            self._send(8, struct.pack(">H", 1000))
        except OSError:
            pass
        self.sock.close()
