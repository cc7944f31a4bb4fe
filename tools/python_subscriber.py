#!/usr/bin/python3
"""A kinespec client in Python: subscribes to a node and prints each performer's label.

Uses Debian's python3-zmq and python3-protobuf and the module generated from proto/
(kinespec_pb2.py), found with --proto-dir, else beside this script (as `cmake --install` puts
them: PREFIX/share/kinespec/python/), else in the build tree (build/python/):

    /usr/bin/python3 python_subscriber.py [--endpoint tcp://127.0.0.1:45455 | --nats URL
        [--nats-nkey FILE] [--nats-tls-ca FILE]] [--stream PREFIX] [--count N] [--seconds S]
        [--proto-dir DIR]

With --nats nats://HOST:PORT it reads every node's updates from a NATS server instead
(docs/nats.md), speaking the NATS client protocol itself (Debian has no Python NATS client);
--nats-nkey signs in with a reader's NKey (Debian's python3-cryptography), --nats-tls-ca checks
the servers' certificates against a private CA (tls:// URLs or servers that ask for TLS).

Prints one line per update: `stream_id seq label q1 qc fill confidence`, and
`stream_id ended REASON`.
"""
import argparse
import json
import math
import os
import select
import socket
import sys
import time
from urllib.parse import urlparse


def nkey_public(seed_text):
    """(public key text, Ed25519 private key) of a user NKey seed ("SU..."): base32 of two prefix
    bytes, the 32-byte seed and a CRC-16 (docs.nats.io, "NKeys")."""
    import base64
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
    from cryptography.hazmat.primitives import serialization
    raw = base64.b32decode(seed_text + "=" * (-len(seed_text) % 8))
    if len(raw) != 36 or crc16(raw[:-2]) != int.from_bytes(raw[-2:], "little"):
        raise ValueError("not an NKey seed (length or checksum)")
    key = Ed25519PrivateKey.from_private_bytes(raw[2:34])
    pub = bytes([20 << 3]) + key.public_key().public_bytes(serialization.Encoding.Raw,
                                                            serialization.PublicFormat.Raw)
    pub += crc16(pub).to_bytes(2, "little")
    return base64.b32encode(pub).decode().rstrip("="), key


def crc16(data):
    """CRC-16/XMODEM (polynomial 0x1021, initial 0), as NKeys check their text."""
    crc = 0
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


class NatsClient:
    """The few commands of the NATS client protocol a kinespec client needs (docs.nats.io,
    "Client protocol"): CONNECT (with an NKey's signature of the server's nonce, and TLS when
    the server asks for it), SUB, PUB, PING/PONG, and MSG read back as (subject, payload)."""

    def __init__(self, url, nkey_file=None, tls_ca=None, name="kinespec python_subscriber"):
        u = urlparse(url.split(",")[0])
        self.sock = socket.create_connection((u.hostname or "127.0.0.1", u.port or 4222), timeout=5)
        self.buf = b""
        info = self._line()
        if not info.startswith(b"INFO "):
            raise ConnectionError(f"{url}: not a NATS server (it said {info[:60]!r})")
        info = json.loads(info[5:])
        if info.get("tls_required") or tls_ca or u.scheme == "tls":
            import ssl
            ctx = ssl.create_default_context(cafile=tls_ca)
            self.sock = ctx.wrap_socket(self.sock, server_hostname=u.hostname or "127.0.0.1")
        connect = {"verbose": False, "pedantic": False, "name": name,
                   "lang": "python", "version": "1", "protocol": 1}
        if nkey_file:
            import base64
            with open(nkey_file) as f:
                seed = next(l.strip() for l in f if l.strip().startswith("SU"))
            pub, key = nkey_public(seed)
            sig = key.sign(info.get("nonce", "").encode())
            connect.update(nkey=pub, sig=base64.urlsafe_b64encode(sig).decode().rstrip("="))
        self.sock.sendall(b"CONNECT " + json.dumps(connect).encode() + b"\r\nPING\r\n")
        while True:
            line = self._line()
            if line.startswith(b"-ERR"):
                self.sock.close()
                raise ConnectionError(f"{url}: {line.decode(errors='replace')}")
            if line == b"PONG":
                break
        self.sock.settimeout(None)
        self.sids = 0

    def close(self):
        self.sock.close()

    def sub(self, subject):
        self.sids += 1
        self.sock.sendall(f"SUB {subject} {self.sids}\r\n".encode())

    def pub(self, subject, payload):
        self.sock.sendall(b"PUB %s %d\r\n%s\r\n" % (subject.encode(), len(payload), payload))

    def flush(self, timeout=5):
        """PING, and what the server said before its PONG: its -ERR lines (a permissions
        violation is one, and leaves the connection open). Messages that came are kept."""
        self.sock.sendall(b"PING\r\n")
        errors, kept, end = [], b"", time.monotonic() + timeout
        self.sock.settimeout(timeout)
        try:
            while time.monotonic() < end:
                line = self._line()
                if line == b"PONG":
                    break
                if line.startswith(b"-ERR"):
                    errors.append(line.decode(errors="replace"))
                elif line.startswith(b"MSG "):
                    size = int(line.split()[-1])
                    while len(self.buf) < size + 2:
                        self._fill()
                    kept += line + b"\r\n" + self.buf[:size + 2]
                    self.buf = self.buf[size + 2:]
        finally:
            self.sock.settimeout(None)
        self.buf = kept + self.buf
        return errors

    def _fill(self):
        data = self.sock.recv(1 << 16)
        if not data:
            raise ConnectionError("the NATS server closed the connection")
        self.buf += data

    def _line(self):
        while b"\r\n" not in self.buf:
            self._fill()
        line, self.buf = self.buf.split(b"\r\n", 1)
        return line

    def next(self, timeout):
        """(subject, payload) of the next message, or None if none came within `timeout` s.
        A server's error (-ERR, e.g. a permissions violation) raises ConnectionError."""
        end = time.monotonic() + timeout
        while True:
            if b"\r\n" not in self.buf:
                left = end - time.monotonic()
                pending = getattr(self.sock, "pending", lambda: 0)()  # (TLS: already decrypted)
                if not pending and (left <= 0 or not select.select([self.sock], [], [], left)[0]):
                    return None
                self._fill()
                continue
            line = self._line()
            if line.startswith(b"MSG "):
                parts = line.split()  # MSG subject sid [reply-to] bytes
                size = int(parts[-1])
                while len(self.buf) < size + 2:
                    self._fill()
                payload, self.buf = self.buf[:size], self.buf[size + 2:]
                return parts[1].decode(), payload
            if line == b"PING":
                self.sock.sendall(b"PONG\r\n")
            elif line.startswith(b"-ERR"):
                raise ConnectionError(line.decode(errors="replace"))
            # (+OK, PONG, INFO: nothing to do)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--endpoint", default="tcp://127.0.0.1:45455")
    ap.add_argument("--nats", default="", help="a NATS server's URL (every node's updates)")
    ap.add_argument("--nats-nkey", default=None, help="this reader's NKey seed file (kinespec keygen --nats)")
    ap.add_argument("--nats-tls-ca", default=None, help="the CA (PEM) of the servers' certificates")
    ap.add_argument("--stream", default="", help="stream id prefix")
    ap.add_argument("--proto-dir", default="", help="where kinespec_pb2.py is")
    ap.add_argument("--count", type=int, default=0, help="exit after N updates (0: never)")
    ap.add_argument("--seconds", type=float, default=0, help="exit after S seconds (0: never)")
    args = ap.parse_args()
    here = os.path.dirname(os.path.abspath(__file__))
    for d in [args.proto_dir] if args.proto_dir else [here, os.path.join(here, "..", "build", "python")]:
        if os.path.exists(os.path.join(d, "kinespec_pb2.py")):
            sys.path.insert(0, d)
            break
    else:
        sys.exit("python_subscriber.py: kinespec_pb2.py not found (--proto-dir DIR; the build makes "
                 "build/python/kinespec_pb2.py, cmake --install puts it beside this script)")
    import kinespec_pb2 as pb

    receive, close = zmq_source(args) if not args.nats else nats_source(args)
    where = args.nats or args.endpoint
    end = time.monotonic() + args.seconds if args.seconds > 0 else math.inf
    n = 0
    connected = False
    while time.monotonic() < end and (args.count == 0 or n < args.count):
        got = receive()
        if got is None:
            continue
        is_status, body = got
        if is_status:
            if not connected:
                print(f"python_subscriber.py: receiving from {where}", file=sys.stderr, flush=True)
                connected = True
            continue
        u = pb.FeatureUpdate()
        u.ParseFromString(body)
        if not u.stream_id.startswith(args.stream):
            continue
        n += 1
        if u.ended:
            print(f"{u.stream_id} ended {u.end_reason}", flush=True)
        else:
            print(f"{u.stream_id} {u.sequence} {u.label or '-'} {u.q1:.4f} {u.qc:.4f} {u.window_fill:.2f} "
                  f"{u.confidence:.2f}", flush=True)
    close()


def zmq_source(args):
    """(receive, close): receive() gives (is_status, body) or None after 100 ms."""
    import zmq
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt_string(zmq.SUBSCRIBE, "f/" + args.stream)
    sub.setsockopt_string(zmq.SUBSCRIBE, "status")  # the node's heartbeat: we are connected
    sub.connect(args.endpoint)
    poller = zmq.Poller()
    poller.register(sub, zmq.POLLIN)

    def receive():
        if not poller.poll(timeout=100):
            return None
        topic, body = sub.recv_multipart()
        return topic == b"status", body

    def close():
        sub.close(linger=0)
        ctx.term()
    return receive, close


def nats_source(args):
    reader = NatsClient(args.nats, args.nats_nkey, args.nats_tls_ca)
    reader.sub("kinespec.f.*")
    reader.sub("kinespec.status.*")

    def receive():
        got = reader.next(0.1)
        if got is None:
            return None
        subject, body = got
        return subject.startswith("kinespec.status."), body
    return receive, reader.close


if __name__ == "__main__":
    main()
