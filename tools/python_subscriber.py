#!/usr/bin/python3
"""A kinespec client in Python: subscribes to a node and prints each performer's label.

Uses Debian's python3-zmq and python3-protobuf and the module generated from proto/
(kinespec_pb2.py), found with --proto-dir, else beside this script (as `cmake --install` puts
them: PREFIX/share/kinespec/python/), else in the build tree (build/python/):

    /usr/bin/python3 python_subscriber.py [--endpoint tcp://127.0.0.1:45455 | --nats URL]
        [--stream PREFIX] [--count N] [--seconds S] [--proto-dir DIR]

With --nats nats://HOST:PORT it reads every node's updates from a NATS server instead
(docs/nats.md), speaking the NATS client protocol itself (Debian has no Python NATS client).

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


class NatsReader:
    """The few commands of the NATS client protocol a reader needs (docs.nats.io, "Client
    protocol"): CONNECT, SUB, PING/PONG, and MSG read back as (subject, payload)."""

    def __init__(self, url):
        u = urlparse(url.split(",")[0])
        self.sock = socket.create_connection((u.hostname or "127.0.0.1", u.port or 4222), timeout=5)
        self.buf = b""
        info = self._line()
        if not info.startswith(b"INFO "):
            raise ConnectionError(f"{url}: not a NATS server (it said {info[:60]!r})")
        connect = {"verbose": False, "pedantic": False, "name": "kinespec python_subscriber",
                   "lang": "python", "version": "1", "protocol": 1}
        self.sock.sendall(b"CONNECT " + json.dumps(connect).encode() + b"\r\nPING\r\n")
        while True:
            line = self._line()
            if line.startswith(b"-ERR"):
                raise ConnectionError(f"{url}: {line.decode(errors='replace')}")
            if line == b"PONG":
                break
        self.sock.sendall(b"SUB kinespec.f.* 1\r\nSUB kinespec.status.* 2\r\n")
        self.sock.settimeout(None)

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
        """(subject, payload) of the next message, or None if none came within `timeout` s."""
        end = time.monotonic() + timeout
        while True:
            if b"\r\n" not in self.buf:
                left = end - time.monotonic()
                if left <= 0 or not select.select([self.sock], [], [], left)[0]:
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
    reader = NatsReader(args.nats)

    def receive():
        got = reader.next(0.1)
        if got is None:
            return None
        subject, body = got
        return subject.startswith("kinespec.status."), body
    return receive, reader.sock.close


if __name__ == "__main__":
    main()
