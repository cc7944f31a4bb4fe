#!/usr/bin/python3
"""`kinespec bridge qtm` and `kinespec bridge natnet` against a QTM RT server and a NatNet 3.1
server written from the protocol documents (tests/qtm_sim.py, tests/natnet_sim.py), all real
processes on loopback: a CMU clip replayed and recorded, served by
the simulator as a QTM skeleton (millimetres, Z up), bridged into a node beside the recording
itself. The bridged stream equals the replayed one (positions and root orientation to 1e-6 of
their size after the unit and axis conversion, the same labels update for update), also when
QTM streams local coordinates that the bridge composes; a server that restarts mid-stream is
taken back with a new session; malformed packets are counted and dropped, an absurd packet size
makes the bridge connect again, and nothing crashes. The simulators are checked against the
vendors' side: the QTM simulator holds to what Qualisys's own client qtm_rt showed (QtmRtFacts),
the NatNet one serves a skeleton description a real Motive sent (../shared/protocols, KINESPEC_PROTOCOLS_DIR),
which the node labels as it labels the clip.

usage: /usr/bin/python3 tests/bridge_test.py KINESPEC PYTHON_PROTO_DIR
"""
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from loopback import CMU, PROTOCOLS, free_port, wait_for_line, wait_until  # noqa: E402

KINESPEC = None
PROTO = None
CLIP = os.path.join(CMU, "modern", "05_04.bvh")  # cgspeed-mb, 120 Hz, 1200 frames


def udp_bound(pid):
    """The local addresses (hex ADDR:PORT of /proc/net/udp) of process pid's UDP sockets."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        link = os.readlink(f"/proc/{pid}/fd/{fd}")
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    with open("/proc/net/udp") as f:
        return [l.split()[1] for l in f.read().splitlines()[1:] if l.split()[9] in inodes]


class Proc:
    """A background process whose stderr is read when it is stopped (and what wait_stderr read
    before)."""

    def __init__(self, args, **kw):
        self.p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
        self.err_read = []

    def wait_stderr(self, text, timeout):
        """Reads stderr until a line holds `text` (True) or `timeout` s pass (False)."""
        lines = wait_for_line(self.p.stderr, text, timeout)
        self.err_read += lines or []
        return lines is not None

    def stop(self, sig=signal.SIGINT, timeout=15):
        if self.p.poll() is None:
            self.p.send_signal(sig)
        out, err = self.p.communicate(timeout=timeout)
        return self.p.returncode, out, "".join(self.err_read) + err


def simulator(recording, *extra, port=0):
    s = Proc(["/usr/bin/python3", os.path.join(HERE, "qtm_sim.py"), recording, PROTO, "--port", str(port), *extra])
    line = s.p.stdout.readline()
    assert line.startswith("listening"), line
    return s, int(line.split()[1])


def node(*extra):
    udp = free_port(socket.SOCK_DGRAM)
    pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    n = Proc([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--print-endpoints", *extra])
    lines = [n.p.stdout.readline() for _ in range(2)]
    assert any(l.startswith("pub ") for l in lines), lines
    return n, udp, pub


def read_recording(path, live=False):
    """The descriptions and frames of a node's recording, by stream. `live`: the node is still
    writing it, so the last record may not be whole yet (it is left for the next read); a
    recording the node has finished must end clean."""
    sys.path.insert(0, PROTO)
    import kspec_file
    entries, tail = kspec_file.read(path)
    assert live or tail is None, tail
    desc, frames = {}, {}
    for e in entries:
        env = e.envelope
        if env.HasField("description"):
            desc.setdefault(env.description.stream_id, []).append(env.description)
        elif env.HasField("frame"):
            frames.setdefault(env.frame.stream_id, []).append(env.frame)
    return desc, frames


def sessions_in(rec, stream, live=False):
    """The sessions of `stream`'s frames in the node's recording `rec` (read_recording's `live`)."""
    return {f.session for f in read_recording(rec, live)[1].get(stream, [])}


def wait_sessions(rec, stream, n, seconds):
    """Polls the recording the node is writing until `stream` has n sessions (or `seconds` pass)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        time.sleep(0.5)
        if len(sessions_in(rec, stream, live=True)) >= n:
            return


class SameStream:
    """The check both bridges pass: the bridged stream `bridged` in the node's recording `rec`
    equals the recording replayed beside it (stream 05_04): the same joints, parents and rate,
    every frame once in order, positions and root orientation to 1e-6 of their size (or the
    tolerance given), and the
    same label in every update the subscriber printed (`sout`)."""

    def wait_frames(self, rec, stream, n, seconds):
        """Waits until the node's recording holds n frames of `stream` (or `seconds` pass)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            time.sleep(0.5)
            if os.path.getsize(rec) > 0:
                _, fr = read_recording(rec, live=True)
                if len(fr.get(stream, [])) >= n:
                    return fr
        return read_recording(rec, live=True)[1]

    def restart_server(self, start, kind, bridged):
        """The server streams a while, is killed, and comes back on the same port: the bridge
        takes it back as a second session. Returns the bridge's stderr."""
        rec = os.path.join(self.tmp.name, bridged + "_restart.kspec")
        n, udp, pub = node("--record", rec)
        port = free_port(kind)
        sim, sport = start(self.clip, "--loop", port=port)
        br = self.bridge(sport, udp)
        self.wait_frames(rec, bridged, 200, 10)
        sim.stop(signal.SIGKILL)
        sim, _ = start(self.clip, "--loop", port=port)
        wait_sessions(rec, bridged, 2, 20)
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        n.stop()
        sessions = sessions_in(rec, bridged)  # finished: whole to its end
        self.assertEqual(code, 0, berr)
        self.assertEqual(len(sessions), 2, berr[-3000:])
        return berr

    def beside_replay(self, start, name, bridged, sim_extra=(), bridge_extra=()):
        """A node recording to NAME.kspec and a subscriber; the simulator `start`ed on the clip
        and the bridge into the node; the clip itself replayed into the same node (stream
        05_04) at its own pace, until the node holds 1200 frames of `bridged`. Everything stops
        with exit code 0. Returns (recording, the subscriber's output, the bridge's stderr)."""
        rec = os.path.join(self.tmp.name, name + ".kspec")
        n, udp, pub = node("--record", rec)
        sub = Proc([KINESPEC, "subscribe", pub, "--json", "--duration", "40"])
        self.assertIsNotNone(wait_for_line(sub.p.stderr, "receiving from", 10))
        sim, port = start(self.clip, *sim_extra)
        br = self.bridge(port, udp, *bridge_extra)
        rp = subprocess.run([KINESPEC, "replay", self.clip, "--udp", f"127.0.0.1:{udp}", "--quiet"], timeout=60)
        self.assertEqual(rp.returncode, 0)
        self.wait_frames(rec, bridged, 1200, 20)
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        ncode, _, nerr = n.stop()
        _, sout, _ = sub.stop()
        self.assertEqual(code, 0, berr)
        self.assertEqual(ncode, 0, nerr)
        return rec, sout, berr

    def assert_same_stream(self, rec, bridged, sout, berr, tolerance=1e-6):
        desc, frames = read_recording(rec)
        b, r = frames[bridged], frames["05_04"]
        self.assertEqual([f.sequence for f in b], list(range(1200)), berr[-2000:])
        d = desc[bridged][0]
        self.assertEqual(list(d.joint_names), list(self.desc.joint_names))
        self.assertEqual(list(d.parent_indices), list(self.desc.parent_indices))
        self.assertEqual(d.nominal_rate_hz, self.desc.nominal_rate_hz)
        self.assertEqual(d.units, "m")
        worst = 0.0
        by_seq = {f.sequence: f for f in r}
        for f in b:
            o = by_seq[f.sequence]
            for x, y in zip(f.positions, o.positions):
                worst = max(worst, abs(x - y) / max(1.0, abs(y)))
            for x, y in zip(f.root_orientation, o.root_orientation):
                worst = max(worst, abs(x - y))
        self.assertLess(worst, tolerance)
        labels = {}
        for line in sout.splitlines():
            u = json.loads(line)
            if not u["ended"]:
                labels.setdefault(u["stream_id"], {})[u["seq"]] = u["label"]
        lb, lr = labels[bridged], labels["05_04"]
        self.assertGreater(len(lb), 1100)
        self.assertTrue(any(lb.values()))  # labelled windows, not only warm-up ones
        self.assertEqual(lb, {k: v for k, v in lr.items() if k in lb})


class QtmBridge(SameStream, unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.clip = os.path.join(cls.tmp.name, "clip.kspec")
        port = free_port()
        rec = Proc([KINESPEC, "record", "--udp", f"127.0.0.1:{port}", "-o", cls.clip])
        assert wait_for_line(rec.p.stderr, "recording on", 10)
        subprocess.run([KINESPEC, "replay", CLIP, "--udp", f"127.0.0.1:{port}", "--speed", "10", "--quiet"],
                       check=True, timeout=60)
        time.sleep(0.3)  # the last datagrams in the recorder's socket
        rec.stop()
        desc, frames = read_recording(cls.clip)
        cls.desc = desc["05_04"][0]
        cls.frames = frames["05_04"]
        assert len(cls.frames) == 1200, len(cls.frames)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def bridge(self, qport, udp, *extra):
        return Proc([KINESPEC, "bridge", "qtm", "--host", "127.0.0.1", "--port", str(qport), "--udp",
                     f"127.0.0.1:{udp}", "--id-prefix", "qtm-", *extra])

    def test_bridged_stream_equals_the_replayed_one(self):
        height = ("--body-height", repr(self.desc.body_height))
        rec, sout, berr = self.beside_replay(simulator, "both", "qtm-05_04", bridge_extra=height)
        self.assert_same_stream(rec, "qtm-05_04", sout, berr)
        self.assertIn("0 packets dropped", berr)
        # the status line reports the added latency
        self.assertRegex(berr, r"latency p50 \d+ us p99 \d+ us")

    def test_local_skeleton_data_are_composed_into_world_positions(self):
        """A QTM that does not know `Skeleton:global` streams `Skeleton`: every segment relative
        to its parent (the simulator turns every segment, so local is not world in disguise).
        The bridge composes world positions: the same stream as the replayed one."""
        height = ("--body-height", repr(self.desc.body_height))
        rec, sout, berr = self.beside_replay(simulator, "local", "qtm-05_04", ("--no-global",), height)
        self.assertIn("does not know Skeleton:global", berr)
        # float32 local transforms composed along chains of up to 9 segments: 1e-5 (0.01 mm)
        self.assert_same_stream(rec, "qtm-05_04", sout, berr, tolerance=1e-5)

    def test_a_silent_open_server_is_left_and_connected_again(self):
        """QTM keeps the connection open but sends nothing after 100 frames: after 3 s without a
        frame the bridge connects again (a new session), as it does for NatNet."""
        rec = os.path.join(self.tmp.name, "silent.kspec")
        n, udp, pub = node("--record", rec)
        sim, qport = simulator(self.clip, "--silent-after", "100")
        br = self.bridge(qport, udp)
        wait_sessions(rec, "qtm-05_04", 2, 20)
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        n.stop()
        sessions = sessions_in(rec, "qtm-05_04")  # finished: whole to its end
        self.assertEqual(code, 0, berr)
        self.assertEqual(len(sessions), 2, berr[-2000:])
        self.assertIn("no frame for 3 s", berr)

    def test_skeletons_that_would_share_a_stream_are_refused(self):
        """Skeletons `A b` and `A_b` both make stream qtm-A_b: the second is refused with a
        message; the first streams alone, every frame once."""
        rec = os.path.join(self.tmp.name, "names.kspec")
        n, udp, pub = node("--record", rec)
        sim, qport = simulator(self.clip, "--copies", "2", "--names", "A b,A_b")
        br = self.bridge(qport, udp)
        fr = self.wait_frames(rec, "qtm-A_b", 1200, 25)
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        n.stop()
        self.assertEqual(code, 0, berr)
        self.assertIn("'A b' and 'A_b' both make stream qtm-A_b", berr)
        self.assertEqual([f.sequence for f in fr["qtm-A_b"]], list(range(1200)))
        self.assertEqual(sorted(fr), ["qtm-A_b"])

    def test_server_restart_is_a_new_session(self):
        berr = self.restart_server(simulator, socket.SOCK_STREAM, "qtm-05_04")
        self.assertIn("2 connection(s)", berr)
        self.assertIn("connecting again", berr)

    def test_a_skeleton_that_appears_and_vanishes_starts_and_ends_its_stream(self):
        """Two skeletons; the second is tracked in frames 300..699 only: its stream starts at
        frame 300 (its description first) and the node ends it by timeout while the first goes on."""
        rec = os.path.join(self.tmp.name, "vanish.kspec")
        # a 2 s timeout: the vanished skeleton ends 2 s after frame 699, the other streams on
        # to frame 1199 (4.2 s after it); and the node is stopped first, within 2 s of that last
        # frame (with 1 s and the bridge stopped first, a loaded machine sometimes let the other
        # stream time out too before the node's shutdown)
        n, udp, pub = node("--record", rec, "--stream-timeout-s", "2")
        sub = Proc([KINESPEC, "subscribe", pub, "--json", "--duration", "40"])
        self.assertIsNotNone(wait_for_line(sub.p.stderr, "receiving from", 10))
        sim, qport = simulator(self.clip, "--copies", "2", "--tracked", "300:700")
        br = self.bridge(qport, udp)
        self.wait_frames(rec, "qtm-05_04", 1200, 25)
        n.stop()
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        _, sout, _ = sub.stop()
        self.assertEqual(code, 0, berr)
        _, fr = read_recording(rec)
        self.assertEqual([f.sequence for f in fr["qtm-05_04_2"]], list(range(300, 700)))
        self.assertEqual([f.sequence for f in fr["qtm-05_04"]], list(range(1200)))
        ends = {}
        last_update = {}
        for line in sout.splitlines():
            u = json.loads(line)
            if u["ended"]:
                ends[u["stream_id"]] = (u["end_reason"], max(last_update.values(), default=0))
            else:
                last_update[u["stream_id"]] = u["seq"]
        self.assertEqual(ends["qtm-05_04_2"][0], "timeout")
        # ended while the other skeleton was still streaming (its updates went on past 700)
        self.assertLess(ends["qtm-05_04_2"][1], 1199)
        self.assertEqual(ends["qtm-05_04"][0], "shutdown")

    def test_malformed_packets_are_counted_and_dropped(self):
        rec = os.path.join(self.tmp.name, "bad.kspec")
        n, udp, pub = node("--record", rec)
        sim, qport = simulator(self.clip, "--corrupt")
        br = self.bridge(qport, udp)
        serr = ""
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            time.sleep(0.5)
            if sim.p.poll() is not None:
                break
            _, fr = read_recording(rec, live=True)
            if len(fr.get("qtm-05_04", [])) >= 1200:
                break
        # the absurd packet after the last frame: the bridge says so (and reconnects)
        self.assertTrue(br.wait_stderr("framing is lost", 15), "the bridge never said framing is lost")
        code, _, berr = br.stop()
        _, _, serr = sim.stop(signal.SIGTERM)
        ncode, _, nerr = n.stop()
        self.assertEqual(code, 0, berr)
        self.assertEqual(ncode, 0, nerr)
        _, fr = read_recording(rec)
        # every good frame (those with an unknown component too) arrived, once each
        first = [f.sequence for f in fr["qtm-05_04"]][:1200]
        self.assertEqual(first, list(range(1200)))
        # 120 malformed data packets dropped (one every 10 frames), then the absurd size
        self.assertRegex(berr, r"120 packets dropped")
        self.assertIn("framing is lost", berr)
        self.assertIn("malformed 121", serr)



class QtmRtFacts(unittest.TestCase):
    """tests/qtm_sim.py holds to what Qualisys's own Python client, qtm_rt, showed of QTM (the simulator
    was driven by qtm_rt in every CI run from 2026-12-16 to 2026-12-24; the client is no longer
    kept in ../shared): a client written here from the QTM RT protocol document, speaking as qtm_rt
    does (its commands in lower case), gets the welcome without a full stop, the version,
    QTMVersion, ByteOrder, the General parameters and the skeleton parameters (the nested form
    from version 1.21 on, the flat one with Parent_ID under it), and streams `skeleton:global`
    frames whose positions equal the recording's (mm, Z up) within 1e-3 mm, and `skeleton` frames
    that, composed with scipy's rotations, give the same world positions."""

    COMMAND, XML, DATA = 1, 2, 3

    @classmethod
    def setUpClass(cls):
        QtmBridge.setUpClass.__func__(cls)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    class Client:
        """QTM RT over TCP: packets of u32 size (header included), u32 type, payload."""

        def __init__(self, port):
            self.s = socket.create_connection(("127.0.0.1", port), timeout=10)
            self.buf = b""

        def packet(self):
            while len(self.buf) < 8 or len(self.buf) < struct.unpack_from("<I", self.buf)[0]:
                chunk = self.s.recv(65536)
                if not chunk:
                    raise ConnectionError("the server closed the connection")
                self.buf += chunk
            size, kind = struct.unpack_from("<II", self.buf)
            payload, self.buf = self.buf[8:size], self.buf[size:]
            return kind, payload

        def ask(self, text):
            """Sends a command; returns the answer (type, payload without its NUL)."""
            body = text.encode() + b"\0"
            self.s.sendall(struct.pack("<II", 8 + len(body), QtmRtFacts.COMMAND) + body)
            kind, payload = self.packet()
            return kind, payload.rstrip(b"\0")

    def session(self, version, work):
        """Runs `work(client)` against a fresh simulator after the welcome and `version V`."""
        sim, port = simulator(self.clip)
        try:
            c = self.Client(port)
            try:
                # the welcome as QTM sends it and qtm_rt compares it: no full stop
                self.assertEqual(c.packet(), (self.COMMAND, b"QTM RT Interface connected\0"))
                self.assertEqual(c.ask(f"version {version}"), (self.COMMAND, f"Version set to {version}".encode()))
                return work(c)
            finally:
                c.s.close()
        finally:
            sim.stop(signal.SIGTERM)

    def streamed(self, c, component, n):
        """The first n streamed frames: {frame number: [(id, (x, y, z), (qx, qy, qz, qw))]}."""
        body = f"streamframes allframes {component}".encode() + b"\0"
        c.s.sendall(struct.pack("<II", 8 + len(body), self.COMMAND) + body)
        got = {}
        while len(got) < n:
            kind, p = c.packet()
            self.assertEqual(kind, self.DATA)
            _, frame, components = struct.unpack_from("<QII", p)
            at, segs = 16, None
            for _ in range(components):
                size, ctype = struct.unpack_from("<II", p, at)
                if ctype == 18:  # skeleton: count, then per skeleton its segments
                    (count,) = struct.unpack_from("<I", p, at + 8)
                    self.assertEqual(count, 1)
                    (nseg,) = struct.unpack_from("<I", p, at + 12)
                    segs = [struct.unpack_from("<I3f4f", p, at + 16 + 32 * k) for k in range(nseg)]
                at += size
            got[frame] = [(s[0], tuple(s[1:4]), tuple(s[4:8])) for s in segs]
        return got

    def served(self, i):
        """Frame i's world positions (mm, Z up) by joint, as the simulator packs them (float32;
        the recording's units are taken as metres, as the simulator does)."""
        import numpy as np
        p = self.frames[i].positions
        return [tuple(float(np.float32(v)) for v in (p[3 * j] * 1000.0, -p[3 * j + 2] * 1000.0, p[3 * j + 1] * 1000.0))
                for j in range(len(p) // 3)]

    def test_parameters_nested_and_flat(self):
        import xml.etree.ElementTree as ET

        def xml(c, what):
            kind, text = c.ask(f"getparameters {what}")
            self.assertEqual(kind, self.XML)
            return text

        def work(c):
            return (c.ask("qtmversion")[1], c.ask("byteorder")[1], xml(c, "general"), xml(c, "skeleton:global"))
        version, order, general, skel = self.session("1.25", work)
        self.assertIn(b"QTM Version", version)
        self.assertEqual(order, b"Byte order is little endian")
        self.assertEqual(float(ET.fromstring(general).find("General/Frequency").text), self.desc.nominal_rate_hz)
        sk = ET.fromstring(skel).find("Skeletons/Skeleton")
        self.assertIsNotNone(sk.find("Segments"))
        names, parents = [], []

        def walk(seg, parent):
            names.append(seg.get("Name"))
            parents.append(parent)
            me = len(names) - 1
            for child in seg.findall("Segment"):
                walk(child, me)
        walk(sk.find("Segments/Segment"), -1)
        order_of = {n: k for k, n in enumerate(self.desc.joint_names)}
        self.assertEqual(sorted(names), sorted(self.desc.joint_names))
        for n, p in zip(names, parents):
            want = self.desc.parent_indices[order_of[n]]
            self.assertEqual(names[p] if p >= 0 else None, self.desc.joint_names[want] if want >= 0 else None)
        flat = self.session("1.20", lambda c: xml(c, "skeleton"))
        segs = ET.fromstring(flat).findall("Skeletons/Skeleton/Segment")
        self.assertEqual([s.get("Name") for s in segs], list(self.desc.joint_names))
        self.assertEqual(sum("Parent_ID" not in s.attrib for s in segs), 1)

    def test_streamed_positions_equal_the_served_ones(self):
        # (one connection each: frames sent before the server read `StreamFrames Stop` would
        # arrive in the next stream)
        world = self.session("1.25", lambda c: self.streamed(c, "skeleton:global", 240))
        local = self.session("1.25", lambda c: self.streamed(c, "skeleton", 240))
        worst = 0.0
        for i, segs in world.items():
            want = self.served(i)
            by_joint = sorted(segs, key=lambda s: s[0])  # ids grow with the joint index
            self.assertEqual(len(by_joint), len(want))
            for (_, pos, _), w in zip(by_joint, want):
                worst = max(worst, max(abs(a - b) for a, b in zip(pos, w)))
        self.assertLess(worst, 1e-3)  # mm (the float32 values packed, read back exactly)
        # local: each segment in its parent's frame; composed with scipy, the world positions
        from scipy.spatial.transform import Rotation
        import numpy as np
        worst = 0.0
        parents = list(self.desc.parent_indices)
        for i, segs in local.items():
            by_joint = sorted(segs, key=lambda s: s[0])
            rot, pos = [None] * len(by_joint), [None] * len(by_joint)
            for j, (_, p, q) in enumerate(by_joint):
                r = Rotation.from_quat(q)
                if parents[j] < 0:
                    rot[j], pos[j] = r, np.array(p)
                else:
                    rot[j] = rot[parents[j]] * r
                    pos[j] = pos[parents[j]] + rot[parents[j]].apply(p)
            scale = max(1.0, float(np.max(np.abs(self.served(i)))))
            worst = max(worst, float(np.max(np.abs(np.array(pos) - np.array(self.served(i))))) / scale)
        # float32 local transforms composed along chains of up to 9 segments: 1e-6 of the size
        print(f"qtm: world {len(world)} frames exact; local composed to {worst:.2e} of the size", file=sys.stderr)
        self.assertLess(worst, 1e-6)
        self.assertEqual(len(world), 240)
        self.assertEqual(len(local), 240)


def natnet_simulator(recording, *extra, port=0):
    s = Proc(["/usr/bin/python3", os.path.join(HERE, "natnet_sim.py"), recording, PROTO, "--port", str(port), *extra])
    line = s.p.stdout.readline()
    assert line.startswith("listening"), line
    return s, int(line.split()[1])


class NatNetBridge(SameStream, unittest.TestCase):
    """The same for `kinespec bridge natnet` against tests/natnet_sim.py (NatNet 3.1, unicast)."""

    @classmethod
    def setUpClass(cls):
        QtmBridge.setUpClass.__func__(cls)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def bridge(self, cport, udp, *extra):
        return Proc([KINESPEC, "bridge", "natnet", "--server", "127.0.0.1", "--command-port", str(cport),
                     "--data-port", str(free_port()), "--unicast", "--rate-hz", repr(self.desc.nominal_rate_hz),
                     "--udp", f"127.0.0.1:{udp}", "--id-prefix", "nn-", *extra])

    def test_bridged_stream_equals_the_replayed_one(self):
        height = ("--body-height", repr(self.desc.body_height))
        rec, sout, berr = self.beside_replay(natnet_simulator, "nn_both", "nn-05_04", bridge_extra=height)
        self.assert_same_stream(rec, "nn-05_04", sout, berr)
        self.assertIn("0 packets dropped", berr)
        self.assertNotIn("streams at", berr)  # the rate given is the rate the timestamps say
        # the system's latency from its high-resolution timestamps (the server says 3 ms)
        self.assertIn("system latency p50 3000 us", berr)

    def test_a_real_motive_description_is_labelled(self):
        """The skeleton description a real Motive sent (bones named `Skeleton 002_Hip`, ...,
        each with its marker count), served with frames of the clip's joints under those bones:
        the bridge reads it, the node finds the optitrack profile and labels the stream as it
        labels the clip replayed beside it."""
        motive = os.path.join(PROTOCOLS, "natnet-motive", "modeldef_packet_skeleton_v3.bin")
        rec, sout, berr = self.beside_replay(natnet_simulator, "nn_motive", "nn-Skeleton_002",
                                             ("--motive-description", motive))
        self.assertIn("0 packets dropped", berr)
        desc, frames = read_recording(rec)
        d = desc["nn-Skeleton_002"][0]
        self.assertEqual(len(d.joint_names), 21)
        self.assertEqual(d.joint_names[0], "Hip")
        self.assertEqual([f.sequence for f in frames["nn-Skeleton_002"]], list(range(1200)))
        labels = {}
        for line in sout.splitlines():
            u = json.loads(line)
            if not u["ended"] and u["label"]:
                labels.setdefault(u["stream_id"], {})[u["seq"]] = u["label"]
        lb, lr = labels.get("nn-Skeleton_002", {}), labels["05_04"]
        self.assertGreater(len(lb), 900, berr[-2000:])
        same = sum(lb[k] == lr.get(k) for k in lb) / len(lb)
        print(f"Motive skeleton: {len(lb)} labelled updates, {same:.3f} as the clip's", file=sys.stderr)
        self.assertGreater(same, 0.8)

    def test_only_the_servers_datagrams_are_read_on_the_interface_towards_it(self):
        """The bridge's sockets are bound on loopback for a server on 127.0.0.1 (not 0.0.0.0),
        and frames from another socket (frame number 0, which would start a new session every
        time) are counted and dropped: the stream goes on in one session."""
        rec = os.path.join(self.tmp.name, "nn_foreign.kspec")
        n, udp, pub = node("--record", rec)
        sim, cport = natnet_simulator(self.clip)
        data_port = free_port()
        br = Proc([KINESPEC, "bridge", "natnet", "--server", "127.0.0.1", "--command-port", str(cport),
                   "--data-port", str(data_port), "--unicast", "--rate-hz", repr(self.desc.nominal_rate_hz),
                   "--udp", f"127.0.0.1:{udp}", "--id-prefix", "nn-"])
        self.wait_frames(rec, "nn-05_04", 100, 10)
        bound = udp_bound(br.p.pid)
        self.assertTrue(any(b.endswith(f":{data_port:04X}") for b in bound), bound)
        self.assertTrue(all(b.startswith("0100007F:") for b in bound), bound)  # 127.0.0.1
        foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        frame = struct.pack("<HHi", 7, 20, 0) + struct.pack("<iiiii", 0, 0, 0, 0, 0)
        for _ in range(20):
            foreign.sendto(frame, ("127.0.0.1", data_port))
            time.sleep(0.05)
        foreign.close()
        fr = self.wait_frames(rec, "nn-05_04", 1200, 20)
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        n.stop()
        self.assertEqual(code, 0, berr)
        self.assertEqual({f.session for f in fr["nn-05_04"]}.__len__(), 1, berr[-2000:])
        self.assertEqual([f.sequence for f in fr["nn-05_04"]], list(range(1200)))
        self.assertIn("not the server", berr)
        self.assertRegex(berr, r"\b20 packets dropped")

    def test_bind_takes_the_frames_on_the_address_given(self):
        """--bind 127.0.0.2 (loopback has every 127.x address): both sockets are bound there and
        the server's frames arrive on it; an address this machine does not have is refused at
        start with a message naming it."""
        rec = os.path.join(self.tmp.name, "nn_bind.kspec")
        n, udp, pub = node("--record", rec)
        sim, cport = natnet_simulator(self.clip)
        br = self.bridge(cport, udp, "--bind", "127.0.0.2")
        self.wait_frames(rec, "nn-05_04", 100, 10)
        bound = udp_bound(br.p.pid)
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        n.stop()
        self.assertEqual(code, 0, berr)
        # the command and data sockets on 127.0.0.2 (the third sends to the node)
        self.assertEqual(sum(b.startswith("0200007F:") for b in bound), 2, bound)
        self.assertIn("sockets bound on 127.0.0.2", berr)
        r = subprocess.run([KINESPEC, "bridge", "natnet", "--server", "127.0.0.1", "--command-port", str(cport),
                            "--unicast", "--bind", "192.0.2.7", "--udp", f"127.0.0.1:{udp}", "--duration", "1"],
                           capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("cannot bind UDP port 0: Cannot assign requested address on 192.0.2.7 (--bind", r.stderr)

    def test_server_restart_is_a_new_session(self):
        berr = self.restart_server(natnet_simulator, socket.SOCK_DGRAM, "nn-05_04")
        self.assertIn("no frame for 3 s", berr)

    def test_frames_out_of_order_are_dropped_not_a_new_session(self):
        """Before, one reordered datagram (two frames swapped every 3 s) restarted every
        performer of the bridge (18 restarts in 16 s), and a server whose frame numbers went
        back and forth restarted them at every frame with a log line each. Now a late frame is
        dropped and counted, with one log line: one session, every other frame in order."""
        for extra, dropped in ((["--reorder-every", "360"], 3), (["--back-and-forth"], 0)):
            rec = os.path.join(self.tmp.name, f"nn_order{len(extra)}.kspec")
            n, udp, pub = node("--record", rec)
            sim, cport = natnet_simulator(self.clip, *extra)
            br = self.bridge(cport, udp)
            fr = self.wait_frames(rec, "nn-05_04", 1200 - dropped, 30)
            code, _, berr = br.stop()
            sim.stop(signal.SIGTERM)
            n.stop()
            self.assertEqual(code, 0, berr)
            seqs = [f.sequence for f in fr["nn-05_04"]]
            self.assertEqual({f.session for f in fr["nn-05_04"]}.__len__(), 1, (extra, berr[-2000:]))
            self.assertEqual(seqs, sorted(seqs), extra)  # in order, each once
            self.assertGreaterEqual(len(seqs), 1200 - dropped, extra)
            self.assertNotIn("a new session", berr, extra)
            self.assertEqual(berr.count("came after frame"), 1, extra)  # one log line
            self.assertRegex(berr, r"\b[1-9]\d* out of order", extra)

    def test_malformed_datagrams_are_counted_and_dropped(self):
        rec = os.path.join(self.tmp.name, "nn_bad.kspec")
        n, udp, pub = node("--record", rec)
        sim, cport = natnet_simulator(self.clip, "--corrupt")
        br = self.bridge(cport, udp)
        self.assertIsNotNone(wait_for_line(sim.p.stderr, "malformed", 30))
        wait_until(lambda: len(read_recording(rec, live=True)[1].get("nn-05_04", [])) >= 1200, 10)
        code, _, berr = br.stop()
        sim.stop(signal.SIGTERM)
        ncode, _, nerr = n.stop()
        self.assertEqual(code, 0, berr)
        self.assertEqual(ncode, 0, nerr)
        _, fr = read_recording(rec)
        self.assertEqual([f.sequence for f in fr["nn-05_04"]], list(range(1200)))
        self.assertRegex(berr, r"120 packets dropped")


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    PROTO = sys.argv.pop(1)
    unittest.main(verbosity=2)
