#!/usr/bin/python3
"""A QTM real-time server for tests, written from the QTM RT protocol documentation (version
1.25, little-endian port) and checked against Qualisys's own Python client, qtm_rt, until
2026-12-24 (since, tests/bridge_test.py QtmRtFacts asserts what it showed): it serves the streams of a .kspec
recording as QTM skeletons.

Packets: u32 size (header included) | u32 type | payload. On connect it sends the command
"QTM RT Interface connected" (no full stop, as QTM and the clients' checks have it). Commands
are case-insensitive (qtm_rt sends them in lower case): "Version V" (answered "Version set to
V"; under 1.21 and later the skeleton parameters are nested, before it flat), "QTMVersion",
"ByteOrder", "GetState" (an event), "GetParameters General|Skeleton|Skeleton:global|All" (XML:
the frame rate; one <Skeleton> per stream, a <Segment Name ID> per joint with IDs that are not
indices, nested in its parent under 1.21+ with the elements QTM adds, or flat with Parent_ID), and
"StreamFrames AllFrames Skeleton:global" or "... Skeleton": data packets at the recording's rate
on an absolute schedule until "StreamFrames Stop": timestamp (us), frame number, one skeleton
component (type 18): per skeleton its segment count and per segment id, x, y, z (mm, Z up) and
the orientation quaternion x, y, z, w, segments in reverse order. With :global every segment is in
the world's frame; without, each is relative to its parent (position and orientation in the
parent's frame), as QTM sends `Skeleton`. The root's orientation is the stream's; every other
segment turns about its own axis by an angle that grows with the frame, so local data are not
world data in disguise. A stream's positions are taken as metres and converted to QTM's frame:
(X, Y, Z) Y-up -> (X, -Z, Y) Z-up, x 1000. Anything else is answered "Parse error".

--no-global refuses Skeleton:global, as a QTM that does not know it; --names N1,N2 names the
skeletons; --silent-after N sends N frames per connection, then nothing (the connection stays
open until the client closes it); --copies N serves every
stream N times (skeletons NAME, NAME_2, ...); --tracked A:B tracks the last skeleton in frames
A..B-1 only (segment count 0 otherwise: it appears and vanishes mid-stream); --corrupt sends,
between good frames, malformed packets (a truncated component, a segment count too large, a data
packet shorter than its header) and packets with an unknown component type before the skeleton
component (valid: skipped by size), and after the last frame a packet of absurd size; it prints
how many malformed packets it sent to stderr and ends when the client has gone. Prints
"listening PORT" when ready.

usage: /usr/bin/python3 tests/qtm_sim.py RECORDING PROTO_DIR [--port P] [--copies N] [--corrupt]
                                         [--loop] [--tracked A:B] [--no-global] [--names N1,N2]
                                         [--silent-after N]
"""
import argparse
import math
import os
import select
import socket
import struct
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

COMMAND, XML, DATA, ERROR, EVENT = 1, 2, 3, 0, 6
EVENT_CONNECTED = 1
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


def multiply(a, b):
    """a b for quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def rotate(q, v):
    """v rotated by the unit quaternion q (x, y, z, w)."""
    x, y, z, _ = multiply(multiply(q, (*v, 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def skeletons_of(streams, copies):
    """[(name, description, frames in sequence order)]: every stream `copies` times (NAME, NAME_2, ...)."""
    out = []
    for sid, s in streams.items():
        frames = [s["frames"][k] for k in sorted(s["frames"])]
        for c in range(copies):
            out.append((sid if c == 0 else f"{sid}_{c + 1}", s["desc"], frames))
    return out


class Server:
    def __init__(self, streams, copies, corrupt=False, tracked=None, no_global=False, names=None,
                 silent_after=None):
        self.skeletons = skeletons_of(streams, copies)
        if names:  # skeleton names given (--names)
            self.skeletons = [(n, d, f) for n, (_, d, f) in zip(names, self.skeletons)]
        self.silent_after = silent_after  # frames sent per connection before it goes silent
        self.version = "1.25"  # what the client set with `Version`
        self.no_global = no_global  # as a QTM that does not know `Skeleton:global`
        self.tracked = tracked  # (A, B): the last skeleton is tracked in frames A..B-1 only
        self.rate = self.skeletons[0][1].nominal_rate_hz
        self.count = max(len(f) for _, _, f in self.skeletons)
        # with --corrupt, every 10th frame also carries an unknown component (type 99) before the
        # skeleton component: valid, a client skips it by its size
        unknown = struct.pack("<II", 16, 99) + b"\xff" * 8
        self.corrupt = corrupt
        self.unknown = unknown
        self.packets = self.stream(local=False)
        self._local = None

    def stream(self, local):
        """The data packets of the whole recording, world (`Skeleton:global`) or local."""
        if local and self._local is not None:
            return self._local
        out = [self.data_packet(i, self.unknown, 2, local) if self.corrupt and i % 10 == 7
               else self.data_packet(i, local=local) for i in range(self.count)]
        if local:
            self._local = out
        return out

    def ids(self, k, n):
        return [1000 * (k + 1) + 7 * j + 3 for j in range(n)]

    def general_xml(self):
        return (f"<QTM_Parameters_Ver_{self.version}><General><Frequency>{self.rate!r}</Frequency>"
                "<Capture_Time>10</Capture_Time><Start_On_External_Trigger>false</Start_On_External_Trigger>"
                "<Start_On_Trigger_NO>false</Start_On_Trigger_NO><Start_On_Trigger_NC>false</Start_On_Trigger_NC>"
                "<Start_On_Trigger_Software>false</Start_On_Trigger_Software>"
                "<External_Time_Base><Enabled>false</Enabled></External_Time_Base>"
                "<Processing_Actions><PreProcessing2D>false</PreProcessing2D><Tracking>3D</Tracking>"
                "<TwinSystemMerge>false</TwinSystemMerge><SplineFill>false</SplineFill><AIM>false</AIM>"
                "<Track6DOF>false</Track6DOF><ForceData>false</ForceData><GazeVector>false</GazeVector>"
                "<ExportTSV>false</ExportTSV><ExportC3D>false</ExportC3D><ExportMatlabFile>false</ExportMatlabFile>"
                "<ExportAviFile>false</ExportAviFile></Processing_Actions>"
                f"</General></QTM_Parameters_Ver_{self.version}>")

    def nested(self):
        """The 1.21+ form of the skeleton parameters (and QTM 2019.1+'s): <Segments> holding the
        root <Segment Name ID>, each segment holding its children."""
        return tuple(int(x) for x in self.version.split(".")) >= (1, 21)

    def skeleton_xml(self):
        v = self.version
        out = [f'<?xml version="1.0"?>\n<QTM_Parameters_Ver_{v}>\n  <Skeletons>']
        for k, (name, d, _) in enumerate(self.skeletons):
            ids = self.ids(k, len(d.joint_names))
            out.append(f'    <Skeleton Name="{name}">')
            if not self.nested():
                for j, jn in enumerate(d.joint_names):
                    parent = d.parent_indices[j]
                    pa = f' Parent_ID="{ids[parent]}"' if parent >= 0 else ""
                    out.append(f'      <Segment Name="{jn}" ID="{ids[j]}"{pa}>'
                               '<Position X="0" Y="0" Z="0"/><Rotation X="0" Y="0" Z="0" W="1"/></Segment>')
            else:
                out.append("      <Solver>Global Optimization</Solver>\n      <Scale>1</Scale>\n      <Segments>")
                children = {}
                for j, parent in enumerate(d.parent_indices):
                    children.setdefault(parent, []).append(j)

                def segment(j, depth):
                    pad = "  " * depth
                    out.append(f'{pad}<Segment Name="{d.joint_names[j]}" ID="{ids[j]}">')
                    out.append(f"{pad}  <Solver>Global Optimization</Solver>")
                    for t in ("Transform", "DefaultTransform"):
                        out.append(f'{pad}  <{t}><Position X="0" Y="0" Z="0"/>'
                                   f'<Rotation X="0" Y="0" Z="0" W="1"/></{t}>')
                    out.append(f'{pad}  <DegreesOfFreedom><RotationX><Constraint LowerBound="-180" '
                               f'UpperBound="180"/></RotationX></DegreesOfFreedom>')
                    out.append(f'{pad}  <Endpoint X="0" Y="0" Z="0"/><Markers/><RigidBodies/>')
                    for c in children.get(j, []):
                        segment(c, depth + 1)
                    out.append(f"{pad}</Segment>")

                for root in children.get(-1, []):
                    segment(root, 4)
                out.append("      </Segments>")
            out.append("    </Skeleton>")
        out.append(f"  </Skeletons>\n</QTM_Parameters_Ver_{v}>")
        return "\n".join(out)

    def segment_rotation(self, k, j, i, f):
        """A segment's world orientation in QTM's axes (x, y, z, w): the root's is the stream's;
        every other segment turns about its own axis by an angle that grows with the frame (so
        local coordinates are no world coordinates in disguise)."""
        if j == 0 and len(f.root_orientation) == 4:
            return to_qtm_quaternion(*f.root_orientation)
        a = 0.3 + 0.17 * j + 0.004 * i + 0.5 * k
        axis = (math.sin(j), math.cos(j), 0.5)
        n = math.sqrt(sum(x * x for x in axis))
        return tuple(x / n * math.sin(a / 2) for x in axis) + (math.cos(a / 2),)

    def segments(self, k, i, local):
        """[(id, position, orientation)] of skeleton k in frame i, in QTM's world frame or (local)
        each relative to its parent, as QTM's `Skeleton` component without `:global` sends them."""
        _, d, frames = self.skeletons[k]
        f = frames[i]
        ids = self.ids(k, len(d.joint_names))
        world = [(to_qtm_position(*f.positions[3 * j:3 * j + 3]), self.segment_rotation(k, j, i, f))
                 for j in range(len(d.joint_names))]
        out = []
        for j, (p, q) in enumerate(world):
            parent = d.parent_indices[j]
            if local and parent >= 0:
                pp, pq = world[parent]
                inv = (-pq[0], -pq[1], -pq[2], pq[3])
                p = rotate(inv, tuple(a - b for a, b in zip(p, pp)))
                q = multiply(inv, q)
            out.append((ids[j], p, q))
        return out

    def skeleton_component(self, i, local=False):
        body = [struct.pack("<I", len(self.skeletons))]
        for k, (_, d, frames) in enumerate(self.skeletons):
            last = k == len(self.skeletons) - 1
            if i >= len(frames) or (last and self.tracked and not self.tracked[0] <= i < self.tracked[1]):
                body.append(struct.pack("<I", 0))  # not tracked
                continue
            segs = [struct.pack("<I3f4f", sid, *p, *q) for sid, p, q in reversed(self.segments(k, i, local))]
            body.append(struct.pack("<I", len(segs)) + b"".join(segs))
        data = b"".join(body)
        return struct.pack("<II", 8 + len(data), SKELETON) + data

    def data_packet(self, i, extra=b"", components=1, local=False):
        ts = int(round(i * 1e6 / self.rate))
        comp = extra + self.skeleton_component(i, local)
        return packet(DATA, struct.pack("<QII", ts, i, components) + comp)


def answer(conn, server, text):
    """Answers one command as QTM does (commands are case-insensitive). Returns the packets to
    stream after `StreamFrames ... Skeleton[:global]`, else None."""
    words = text.split()
    cmd = [w.lower() for w in words]
    if not cmd:
        conn.sendall(packet(ERROR, b"Parse error\0"))
    elif cmd[0] == "version" and len(cmd) == 2:
        server.version = words[1]
        conn.sendall(command("Version set to " + words[1]))
    elif cmd[0] == "qtmversion":
        conn.sendall(command("QTM Version is 2.17 (build 4000) (kinespec test server)"))
    elif cmd[0] == "byteorder":
        conn.sendall(command("Byte order is little endian"))
    elif cmd[0] == "getstate":
        conn.sendall(packet(EVENT, bytes([EVENT_CONNECTED])))
    elif cmd[0] == "getparameters" and len(cmd) >= 2:
        xml = []
        for what in cmd[1:]:
            if what == "general" or what == "all":
                xml.append(server.general_xml())
            if what == "skeleton" or what == "all" or (what == "skeleton:global" and not server.no_global):
                xml.append(server.skeleton_xml())
            elif what not in ("general", "all"):
                conn.sendall(packet(ERROR, b"Parse error\0"))
                return None
        # one document: the parameters side by side under one root
        root = f"QTM_Parameters_Ver_{server.version}"
        inner = "".join(x.split(f"<{root}>", 1)[1].rsplit(f"</{root}>", 1)[0] for x in xml)
        conn.sendall(packet(XML, f'<?xml version="1.0"?>\n<{root}>{inner}</{root}>'.encode() + b"\0"))
    elif cmd[0] == "streamframes" and len(cmd) >= 3:
        components = cmd[2:]
        if "skeleton:global" in components and not server.no_global:
            return server.stream(local=False)
        if "skeleton" in components:
            return server.stream(local=True)
        conn.sendall(packet(ERROR, b"Parse error\0"))
    else:
        conn.sendall(packet(ERROR, b"Parse error\0"))
    return None


class Commands:
    """Cuts the client's bytes into command packets."""

    def __init__(self):
        self.buf = b""
        self.pending = []  # whole commands not yet answered

    def feed(self, chunk):
        self.buf += chunk
        while len(self.buf) >= 8:
            size, _ = struct.unpack_from("<II", self.buf)
            if len(self.buf) < size:
                break
            self.pending.append(self.buf[8:size].split(b"\0")[0].decode())
            self.buf = self.buf[size:]

    def next(self):
        return self.pending.pop(0) if self.pending else None


def stream(conn, server, packets, commands, corrupt, loop):
    """Sends `packets` at the recording's rate on an absolute schedule (and again with --loop)
    until the client says `StreamFrames Stop` (True: the session goes on) or goes (False)."""
    t0 = time.monotonic()
    if server.silent_after is not None:
        packets = packets[:server.silent_after]
        loop = False
    while True:
        for i, p in enumerate(packets):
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
                server.malformed += 1
            if select.select([conn], [], [], 0)[0]:
                chunk = conn.recv(65536)
                if not chunk:
                    return False
                commands.feed(chunk)
                while (text := commands.next()) is not None:
                    if text.lower().split() == ["streamframes", "stop"]:
                        return True
                    answer(conn, server, text)
        if not loop:
            break
        t0 = time.monotonic()
    if corrupt:
        conn.sendall(struct.pack("<II", 0x7FFFFFF0, DATA))  # absurd size: framing lost
        server.malformed += 1
        print(f"malformed {server.malformed}", file=sys.stderr, flush=True)
    # keep the connection open until the client goes
    conn.settimeout(30)
    while conn.recv(65536):
        pass
    return False


def serve(server, port, corrupt, loop):
    ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    ls.bind(("127.0.0.1", port))
    ls.listen(4)
    print("listening", ls.getsockname()[1], flush=True)
    server.malformed = 0
    while True:
        conn, _ = ls.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.sendall(command("QTM RT Interface connected"))
        commands = Commands()
        try:
            going = True
            while going:
                text = commands.next()
                if text is None:
                    chunk = conn.recv(65536)
                    if not chunk:
                        break
                    commands.feed(chunk)
                    continue
                packets = answer(conn, server, text)
                if packets is not None:
                    going = stream(conn, server, packets, commands, corrupt, loop)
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
    def more(ap):
        ap.add_argument("--no-global", action="store_true", help="refuse Skeleton:global, as a QTM before it knew it")
        ap.add_argument("--names", help="N1,N2,...: the skeletons' names")
        ap.add_argument("--silent-after", type=int, help="N: per connection, N frames, then silence (open)")
    cli(lambda streams, a: Server(streams, a.copies, a.corrupt, a.tracked, a.no_global,
                                  a.names.split(",") if a.names else None, a.silent_after), serve, more)
