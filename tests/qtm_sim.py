#!/usr/bin/python3
"""A QTM real-time server for tests, written from the QTM RT protocol documentation (version
1.25, little-endian port): it serves the streams of a .kspec recording as QTM skeletons.

Packets: u32 size (header included) | u32 type | payload. On connect it sends the command
"QTM RT Interface connected."; it answers "Version 1.25", "GetParameters General" (XML with the
frame rate), "GetParameters Skeleton" (XML: one <Skeleton> per stream, <Segment Name ID
Parent_ID> per joint, IDs that are not indices), and on "StreamFrames AllFrames Skeleton"
streams data packets at the recording's rate on an absolute schedule: timestamp (us), frame
number, one skeleton component (type 18): per skeleton its segment count and per segment id,
x, y, z (mm, Z up) and the orientation quaternion x, y, z, w (only the root's is meaningful;
the others identity), segments in reverse order. A stream's positions are taken as metres and
converted to QTM's frame: (X, Y, Z) Y-up -> (X, -Z, Y) Z-up, x 1000.

--copies N serves every stream N times (skeletons NAME, NAME_2, ...); --tracked A:B tracks the
last skeleton in frames A..B-1 only (segment count 0 otherwise: it appears and vanishes
mid-stream); --corrupt sends, between
good frames, malformed packets (a truncated component, a segment count too large, a data
packet shorter than its header) and packets with an unknown component type before the skeleton
component (valid: skipped by size), and after the last frame a packet of absurd size; it prints
how many malformed packets it sent to stderr and ends when the client has gone. Prints
"listening PORT" when ready.

usage: /usr/bin/python3 tests/qtm_sim.py RECORDING PROTO_DIR [--port P] [--copies N] [--corrupt]
                                         [--loop] [--tracked A:B]
"""
import argparse
import os
import socket
import struct
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

COMMAND, XML, DATA, ERROR = 1, 2, 3, 0
SKELETON = 18


def packet(kind, payload):
    return struct.pack("<II", 8 + len(payload), kind) + payload


def command(text):
    return packet(COMMAND, text.encode() + b"\0")


def load(path, proto_dir):
    sys.path.insert(0, proto_dir)
    import kspec_file
    entries, _ = kspec_file.read(path)
    streams = {}
    for e in entries:
        env = e.envelope
        if env.HasField("description"):
            d = env.description
            streams.setdefault(d.stream_id, {"desc": d, "frames": {}})
        elif env.HasField("frame"):
            f = env.frame
            if f.stream_id in streams:
                streams[f.stream_id]["frames"].setdefault(f.sequence, f)
    return streams


def to_qtm_position(x, y, z):
    return (x * 1000.0, -z * 1000.0, y * 1000.0)


def to_qtm_quaternion(w, x, y, z):
    """kinespec (w, x, y, z), Y up -> QTM (x, y, z, w), Z up: the same rotation in QTM's axes (its
    axis converted like a position, (X, Y, Z) -> (X, -Z, Y); its angle kept)."""
    return (x, -z, y, w)


def skeletons_of(streams, copies):
    """[(name, description, frames in sequence order)]: every stream `copies` times (NAME, NAME_2, ...)."""
    out = []
    for sid, s in streams.items():
        frames = [s["frames"][k] for k in sorted(s["frames"])]
        for c in range(copies):
            out.append((sid if c == 0 else f"{sid}_{c + 1}", s["desc"], frames))
    return out


class Server:
    def __init__(self, streams, copies, corrupt=False, tracked=None):
        self.skeletons = skeletons_of(streams, copies)
        self.tracked = tracked  # (A, B): the last skeleton is tracked in frames A..B-1 only
        self.rate = self.skeletons[0][1].nominal_rate_hz
        self.count = max(len(f) for _, _, f in self.skeletons)
        # with --corrupt, every 10th frame also carries an unknown component (type 99) before the
        # skeleton component: valid, a client skips it by its size
        unknown = struct.pack("<II", 16, 99) + b"\xff" * 8
        self.packets = [self.data_packet(i, unknown, 2) if corrupt and i % 10 == 7 else self.data_packet(i)
                        for i in range(self.count)]

    def ids(self, k, n):
        return [1000 * (k + 1) + 7 * j + 3 for j in range(n)]

    def general_xml(self):
        return (f"<QTM_Parameters_Ver_1.25><General><Frequency>{self.rate!r}</Frequency>"
                "<Capture_Time>10</Capture_Time></General></QTM_Parameters_Ver_1.25>")

    def skeleton_xml(self):
        out = ['<?xml version="1.0"?>\n<QTM_Parameters_Ver_1.25>\n  <Skeletons>']
        for k, (name, d, _) in enumerate(self.skeletons):
            ids = self.ids(k, len(d.joint_names))
            out.append(f'    <Skeleton Name="{name}">')
            for j, jn in enumerate(d.joint_names):
                parent = d.parent_indices[j]
                pa = f' Parent_ID="{ids[parent]}"' if parent >= 0 else ""
                out.append(f'      <Segment Name="{jn}" ID="{ids[j]}"{pa}>'
                           '<Position X="0" Y="0" Z="0"/><Rotation X="0" Y="0" Z="0" W="1"/></Segment>')
            out.append("    </Skeleton>")
        out.append("  </Skeletons>\n</QTM_Parameters_Ver_1.25>")
        return "\n".join(out)

    def skeleton_component(self, i):
        body = [struct.pack("<I", len(self.skeletons))]
        for k, (_, d, frames) in enumerate(self.skeletons):
            last = k == len(self.skeletons) - 1
            if i >= len(frames) or (last and self.tracked and not self.tracked[0] <= i < self.tracked[1]):
                body.append(struct.pack("<I", 0))  # not tracked
                continue
            f = frames[i]
            ids = self.ids(k, len(d.joint_names))
            n = len(d.joint_names)
            segs = []
            for j in reversed(range(n)):
                p = to_qtm_position(*f.positions[3 * j:3 * j + 3])
                q = to_qtm_quaternion(*f.root_orientation) if j == 0 and len(f.root_orientation) == 4 else (0, 0, 0, 1)
                segs.append(struct.pack("<I3f4f", ids[j], *p, *q))
            body.append(struct.pack("<I", n) + b"".join(segs))
        data = b"".join(body)
        return struct.pack("<II", 8 + len(data), SKELETON) + data

    def data_packet(self, i, extra=b"", components=1):
        ts = int(round(i * 1e6 / self.rate))
        comp = extra + self.skeleton_component(i)
        return packet(DATA, struct.pack("<QII", ts, i, components) + comp)


def serve(server, port, corrupt, loop):
    ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    ls.bind(("127.0.0.1", port))
    ls.listen(4)
    print("listening", ls.getsockname()[1], flush=True)
    malformed = 0
    while True:
        conn, _ = ls.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.sendall(command("QTM RT Interface connected."))
        buf = b""
        streaming = False
        while not streaming:
            chunk = conn.recv(65536)
            if not chunk:
                break
            buf += chunk
            while len(buf) >= 8:
                size, kind = struct.unpack_from("<II", buf)
                if len(buf) < size:
                    break
                text = buf[8:size].split(b"\0")[0].decode()
                buf = buf[size:]
                if text.startswith("Version"):
                    conn.sendall(command("Version set to " + text.split()[1]))
                elif text == "GetParameters General":
                    conn.sendall(packet(XML, server.general_xml().encode() + b"\0"))
                elif text == "GetParameters Skeleton":
                    conn.sendall(packet(XML, server.skeleton_xml().encode() + b"\0"))
                elif text.startswith("StreamFrames"):
                    streaming = True
                else:
                    conn.sendall(packet(ERROR, b"Parse error\0"))
        if not streaming:
            conn.close()
            continue
        t0 = time.monotonic()
        try:
            while True:
                for i, p in enumerate(server.packets):
                    wait = t0 + i / server.rate - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                    conn.sendall(p)
                    if corrupt and i % 10 == 5:
                        bad = [
                            # a component whose size runs past the packet
                            packet(DATA, struct.pack("<QII", 0, i, 1) + struct.pack("<II", 10 ** 6, SKELETON)),
                            # a segment count the component cannot hold
                            packet(DATA, struct.pack("<QII", 0, i, 1) + struct.pack("<III", 16, SKELETON, 1) + struct.pack("<I", 10 ** 6)),
                            # shorter than the data header
                            packet(DATA, b"\1\2\3"),
                        ][(i // 10) % 3]
                        conn.sendall(bad)
                        malformed += 1
                if not loop:
                    break
                t0 = time.monotonic()
            if corrupt:
                conn.sendall(struct.pack("<II", 0x7FFFFFF0, DATA))  # absurd size: framing lost
                malformed += 1
                print(f"malformed {malformed}", file=sys.stderr, flush=True)
            # keep the connection open until the client goes
            conn.settimeout(30)
            while conn.recv(65536):
                pass
        except (BrokenPipeError, ConnectionResetError, socket.timeout):
            pass
        conn.close()
        if corrupt:
            return  # one corrupted run: the counts stay what the test expects


def cli(make_server, serve_fn, more_args=None):
    """The simulators' command line: RECORDING PROTO_DIR [--port] [--copies] [--corrupt] [--loop]
    [--tracked], and what `more_args(parser)` adds; make_server(streams, args)."""
    ap = argparse.ArgumentParser()
    ap.add_argument("recording")
    ap.add_argument("proto_dir")
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--copies", type=int, default=1)
    ap.add_argument("--corrupt", action="store_true")
    ap.add_argument("--loop", action="store_true")
    ap.add_argument("--tracked", help="A:B: the last skeleton is tracked in frames A..B-1 only")
    if more_args:
        more_args(ap)
    a = ap.parse_args()
    a.tracked = tuple(int(x) for x in a.tracked.split(":")) if a.tracked else None
    serve_fn(make_server(load(a.recording, a.proto_dir), a), a.port, a.corrupt, a.loop)

if __name__ == "__main__":
    cli(lambda streams, a: Server(streams, a.copies, a.corrupt, a.tracked), serve)
