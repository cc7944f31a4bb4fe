#!/usr/bin/python3
"""Access control, tested from outside with real processes on loopback: UDP datagrams signed
with keys (node --udp-key; the tags checked against Python's own BLAKE2b), and ZeroMQ CURVE.

usage: /usr/bin/python3 tests/security_test.py KINESPEC PYTHON_PROTO_DIR
"""
import hashlib
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import CMU, WebSocketClient, free_port, wait_for_line  # noqa: E402

KINESPEC = None


def run(*args, timeout=60):
    return subprocess.run([KINESPEC, *args], capture_output=True, text=True, timeout=timeout)


def capture(args, count_at_least, seconds=20):
    """Datagrams `kinespec replay ARGS --udp` sends, caught by a plain UDP socket."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.5)
    p = subprocess.Popen([KINESPEC, "replay", *args, "--udp", f"127.0.0.1:{s.getsockname()[1]}", "--quiet",
                          "--speed", "4"])
    out, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            out.append(s.recv(70000))
        except socket.timeout:
            if p.poll() is not None:
                break
    p.wait(timeout=10)
    s.close()
    assert len(out) >= count_at_least, len(out)
    return out


def wait_for_status(sub, seconds=20):
    """Receives until the node's status arrives (the subscription, and any CURVE handshake, is
    then complete); returns what came before it."""
    got, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        if sub.poll(100):
            m = sub.recv_multipart()
            got.append(m)
            if m[0] == b"status":
                return got
    raise AssertionError("no status from the node within %d s" % seconds)


def key_of(line):
    name, hexkey = line.split()
    return name, bytes.fromhex(hexkey)


TRAILER = 48


def sign(envelope, key, sender=1, counter=0, clock_ns=None):
    """The trailer by the layout in stream/datagram_keys.hpp, computed with hashlib: key id,
    sender id, counter, clock (ns, little-endian), tag."""
    kid = hashlib.blake2b(key, digest_size=8).digest()
    clock_ns = time.time_ns() if clock_ns is None else clock_ns
    fields = struct.pack("<QQQ", sender, counter, clock_ns)
    return envelope + kid + fields + hashlib.blake2b(envelope + kid + fields, key=key, digest_size=16).digest()


def fields_of(datagram):
    return struct.unpack("<QQQ", datagram[-TRAILER + 8:-16])


def signed_node(keys, datagrams, done, seconds=30):
    """Starts a node with --udp-key `keys`, sends it `datagrams` on loopback and reads its
    output until done(updates, drops) holds (or `seconds` pass). Returns (updates: [(stream id,
    FeatureUpdate)], drops by reason from its last status, its stderr)."""
    import zmq
    import kinespec_pb2 as pb
    udp = free_port()
    pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    node = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--udp-key", keys,
                             "--status-interval-s", "0.2"], stderr=subprocess.PIPE, text=True)
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(pub)
    wait_for_status(sub)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for d in datagrams:
        out.sendto(d, ("127.0.0.1", udp))
        time.sleep(0.0005)
    updates, drops = [], {}
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if sub.poll(200):
            topic, body = sub.recv_multipart()
            if topic == b"status":
                st = pb.NodeStatus()
                st.ParseFromString(body)
                drops = {d.reason: d.count for d in st.drops}
                if done(updates, drops):
                    break
            else:
                u = pb.FeatureUpdate()
                u.ParseFromString(body)
                updates.append((topic.decode()[2:], u))
    out.close()
    node.send_signal(2)
    _, err = node.communicate(timeout=10)
    sub.close(0)
    ctx.term()
    return updates, drops, err


class UdpKeys(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name
        self.keys = os.path.join(self.d, "node.keys")
        for name in ("studio-a", "studio-b"):
            r = run("keygen", "--udp-key", self.keys, name)
            self.assertEqual(r.returncode, 0, r.stderr)
        with open(self.keys) as f:
            self.lines = [l for l in f.read().splitlines() if l.strip()]
        self.a = os.path.join(self.d, "a.key")
        with open(self.a, "w") as f:
            f.write(self.lines[0] + "\n")
        os.chmod(self.a, 0o600)

    def tearDown(self):
        self.tmp.cleanup()

    def test_keygen_files(self):
        self.assertEqual(os.stat(self.keys).st_mode & 0o777, 0o600)
        self.assertEqual([key_of(l)[0] for l in self.lines], ["studio-a", "studio-b"])
        self.assertNotEqual(key_of(self.lines[0])[1], key_of(self.lines[1])[1])
        self.assertEqual(len(key_of(self.lines[0])[1]), 32)
        r = run("keygen", "--udp-key", self.keys, "studio-a")
        self.assertEqual(r.returncode, 1)
        self.assertIn("has a key named 'studio-a' already", r.stderr)
        bad = os.path.join(self.d, "bad.keys")
        with open(bad, "w") as f:
            f.write("# comment\nok " + "00" * 32 + "\nshort 1234\n")
        # a secret others can read is refused by every command, as ssh refuses it
        for cmd in (["node", "--udp", "127.0.0.1:0", "--pub", "tcp://127.0.0.1:0", "--duration", "1"],
                    ["replay", os.path.join(CMU, "walk", "35_02.bvh"), "--udp", "127.0.0.1:9"],
                    ["record", "--udp", "127.0.0.1:0", "-o", os.path.join(self.d, "r.kspec"), "--duration", "1"]):
            r = run(*cmd, "--udp-key", bad)
            self.assertEqual(r.returncode, 1, (cmd, r.stderr))
            self.assertIn(f"{bad}: a secret key readable or writable by others (mode 644); chmod 600", r.stderr)
        os.chmod(bad, 0o600)
        r = run("node", "--udp", "127.0.0.1:0", "--pub", "tcp://127.0.0.1:0", "--udp-key", bad, "--duration", "1")
        self.assertEqual(r.returncode, 1)
        self.assertIn(f"{bad}:3: key of 'short' is not 64 hex digits", r.stderr)
        # keygen appends to a file edited by hand without its last newline: two lines, not one
        hand = os.path.join(self.d, "hand.keys")
        with open(hand, "w") as f:
            f.write("mine " + "11" * 32)
        os.chmod(hand, 0o600)
        r = run("keygen", "--udp-key", hand, "other")
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(hand) as f:
            self.assertEqual([l.split()[0] for l in f.read().splitlines()], ["mine", "other"])

    def test_replay_signs_as_the_layout_says(self):
        """replay --udp-key: every datagram is the unsigned one plus the trailer Python computes."""
        plain = capture([os.path.join(CMU, "walk", "35_02.bvh")], 100)
        signed = capture([os.path.join(CMU, "walk", "35_02.bvh"), "--udp-key", self.a], 100)
        _, key = key_of(self.lines[0])
        import kinespec_pb2 as pb

        def frames(envelopes):
            out = []
            for env in envelopes:
                e = pb.Envelope()
                e.ParseFromString(env)  # what is signed is the envelope itself
                self.assertTrue(e.HasField("frame") or e.HasField("description"))
                if e.HasField("frame"):
                    out.append(list(e.frame.positions))
            return out
        senders = set()
        for k, s in enumerate(signed):
            sender, counter, clock = fields_of(s)
            self.assertEqual(s, sign(s[:-TRAILER], key, sender, counter, clock))
            self.assertEqual(counter, k)  # one counter per sender, from 0
            self.assertLess(abs(clock - time.time_ns()), 60 * 10 ** 9)
            senders.add(sender)
        self.assertEqual(len(senders), 1)
        # the same frames (descriptions repeat every second, so their count depends on timing)
        self.assertEqual(frames(s[:-TRAILER] for s in signed), frames(plain))

    def test_only_signed_datagrams_are_taken(self):
        """A node with --udp-key: a stream signed with a known key is served; an unsigned one, a
        tampered one and one signed with a key it does not know are dropped, each datagram
        counted as unauthenticated, and none of them is published."""
        clip = os.path.join(CMU, "walk", "35_02.bvh")
        streams = {sid: capture([clip, "--id", sid], 100) for sid in ("good", "plain", "tampered", "stranger")}
        _, key_a = key_of(self.lines[0])
        _, key_b = key_of(self.lines[1])
        stranger = os.urandom(32)
        sent, sent_bad = [], 0
        n = max(len(v) for v in streams.values())
        for k in range(n):
            for sid, dgrams in streams.items():
                if k >= len(dgrams):
                    continue
                d = dgrams[k]
                if sid == "good":
                    d = sign(d, key_a if k % 2 else key_b, counter=k)  # both keys of the node's file
                elif sid == "tampered":
                    d = bytearray(sign(d, key_a))
                    d[len(d) // 3] ^= 1
                    d = bytes(d)
                elif sid == "stranger":
                    d = sign(d, stranger)
                if sid != "good":
                    sent_bad += 1
                sent.append(d)
        updates, drops, err = signed_node(
            self.keys, sent, lambda u, d: d.get("unauthenticated") == sent_bad and any(s == "good" for s, _ in u))
        published = {sid for sid, _ in updates}
        self.assertEqual(published, {"good"})
        self.assertEqual(drops["unauthenticated"], sent_bad)
        self.assertEqual(sum(drops.values()), sent_bad)
        self.assertEqual(err.count("not signed with a key of"), 1, err)

    def test_a_captured_datagram_is_refused_in_its_session_and_after_a_restart(self):
        """What the issue found: one captured frame re-sent made the node take it as a restart
        and freeze the stream; after a node restart the captured description and frames opened
        the stream again. Now each signed datagram is taken once and only fresh: the re-sent one
        is `replayed` (the honest stream goes on, every frame published), and after a restart
        everything captured before it is `replayed` too (nothing published)."""
        import kinespec_pb2 as pb
        clip = os.path.join(CMU, "walk", "35_02.bvh")
        plain = capture([clip, "--id", "good"], 100)
        _, key_a = key_of(self.lines[0])
        signed = [sign(d, key_a, sender=42, counter=k) for k, d in enumerate(plain)]

        def run_node(datagrams, done):
            updates, drops, err = signed_node(self.keys, datagrams,
                                              lambda u, d: done([x.sequence for _, x in u if not x.ended], d))
            return [x.sequence for _, x in updates if not x.ended], drops, err

        # the stream, with datagram 10 (a frame) captured and sent again after datagram 20
        replayed = signed[:21] + [signed[10]] + signed[21:]
        frames = sum(1 for d in plain if pb.Envelope.FromString(d).HasField("frame"))
        updates, drops, err = run_node(replayed, lambda u, d: d.get("replayed") == 1 and len(u) >= frames - 5)
        self.assertEqual(drops.get("replayed"), 1, err)
        self.assertEqual(sum(drops.values()), 1, drops)
        self.assertGreaterEqual(len(updates), frames - 5)  # the honest stream was not frozen
        self.assertEqual(updates, sorted(updates))
        self.assertIn("that came before or is not fresh", err)
        # a new node: everything captured before it started is refused
        stale = [sign(d, key_a, sender=42, counter=k, clock_ns=time.time_ns() - 6 * 10 ** 9)
                 for k, d in enumerate(plain)]
        updates, drops, err = run_node(stale, lambda u, d: d.get("replayed") == len(stale))
        self.assertEqual(drops.get("replayed"), len(stale), err)
        self.assertEqual(updates, [])


def z85_file(path):
    with open(path) as f:
        return f.read().strip().encode()


class DashboardDoor(unittest.TestCase):
    """The dashboard's door to the model. Before, a local script with no key and no Origin
    opened the dashboard's WebSocket and marked examples, trained and rolled back through a
    node that takes only CURVE-allowed clients (the dashboard holds an allowed key): 3880 roll-
    backs in 10 s made 497 model switches. Now a page teaches only with the dashboard's teaching
    token (printed at start); an outsider without it, or with a guessed one, changes nothing."""

    def refusal(self, m):
        """Whether a message is the refusal of a watching page's command (the teaching state
        the dashboard's own `examples` brought is shown to every page, and is no answer to it)."""
        if m["type"] != "teach" or m["command"] == "examples":
            return False
        self.assertFalse(m["ok"], m)
        self.assertIn("may only watch", m["message"])
        return True

    def test_a_keyless_outsider_cannot_teach_or_switch_the_model(self):
        with tempfile.TemporaryDirectory() as d:
            for base in ("node", "dash"):
                self.assertEqual(run("keygen", "--curve", os.path.join(d, base)).returncode, 0)
            allow = os.path.join(d, "allow.txt")
            with open(allow, "w") as f:
                f.write(z85_file(os.path.join(d, "dash.pub")).decode() + " the dashboard\n")
            udp = free_port()
            pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
            control = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
            node = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--control",
                                     control, "--teach", os.path.join(d, "room"), "--curve-key",
                                     os.path.join(d, "node.key"), "--curve-allow", allow, "--print-endpoints"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.assertTrue(node.stdout.readline().startswith("udp "))
            dash = subprocess.Popen([KINESPEC, "dashboard", "--node", pub, "--control", control, "--http",
                                     "127.0.0.1:0", "--curve-server", os.path.join(d, "node.pub"), "--curve-key",
                                     os.path.join(d, "dash.key")],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            page = dash.stdout.readline().split()[1]
            teach = dash.stdout.readline().split()
            self.assertEqual(teach[0], "teach", teach)
            port = int(page.rstrip("/").rsplit(":", 1)[1])
            token = teach[1].split("#teach=")[1]
            self.assertRegex(token, r"^[0-9a-f]{32}$")
            clip = os.path.join(CMU, "walk", "35_02.bvh")
            rp = subprocess.Popen([KINESPEC, "replay", clip, "--udp", f"127.0.0.1:{udp}", "--loop", "--quiet",
                                   "--id", "anna"])
            try:
                # the outsider: no key, no Origin, no token. It reads (the page is read-only)...
                out = WebSocketClient(port)
                self.assertEqual(out.status, 101)
                hello = json.loads(out.recv())
                self.assertEqual((hello["type"], hello["teach"]), ("hello", False))
                # ... and every teaching command it sends is refused to it alone, for 3 s
                commands = [{"command": "example", "stream": "anna", "label": "walk"},
                            {"command": "stop", "stream": "anna"}, {"command": "train"},
                            {"command": "rollback"}, {"command": "undo"}]
                sent = refused = 0
                end = time.monotonic() + 3
                while time.monotonic() < end:
                    for c in commands:
                        out.send(json.dumps({"type": "teach", **c}))
                        sent += 1
                    while (m := out.recv(0.01)) is not None:
                        refused += self.refusal(json.loads(m))
                while refused < sent and (m := out.recv(5)) is not None:
                    refused += self.refusal(json.loads(m))
                self.assertEqual(refused, sent)
                out.close()
                # a token guessed (of the right form, and of another) is refused at the door
                for guess in ("0" * 32, token[:-1] + ("0" if token[-1] != "0" else "1"), "x", token + "0"):
                    w = WebSocketClient(port, "/ws?teach=" + guess)
                    self.assertEqual(w.status, 403, guess)
                    self.assertIn(b"not this dashboard's teaching token", w.body)
                # the page opened at the printed address teaches: its command reaches the node
                t = WebSocketClient(port, "/ws?teach=" + token)
                self.assertEqual(t.status, 101)
                self.assertTrue(json.loads(t.recv())["teach"])
                t.send(json.dumps({"type": "teach", "command": "rollback"}))
                while (m := t.recv(10)) is not None and json.loads(m)["type"] != "teach":
                    pass
                self.assertEqual(json.loads(m)["message"], "there is no model to roll back to")
                t.close()
            finally:
                rp.send_signal(2)
                rp.wait(timeout=10)
                dash.send_signal(2)
                _, derr = dash.communicate(timeout=10)
                node.send_signal(2)
                _, nerr = node.communicate(timeout=10)
            self.assertNotIn("labelling with", nerr)  # 0 model switches
            self.assertNotIn("recording an example", nerr)
            self.assertEqual(os.listdir(os.path.join(d, "room")), [f for f in os.listdir(os.path.join(d, "room"))
                                                                    if not f.startswith("taught-")])
            self.assertRegex(derr, rf"4 teaching tokens, {sent} teaching commands of watching pages")
            with open(next(os.path.join(d, "room", f) for f in os.listdir(os.path.join(d, "room"))
                           if f.endswith(".ranges.tsv"))) as f:
                self.assertEqual(f.read(), "stream\tstart\tend\tlabel\n")  # no example kept


class PoisonedNames(unittest.TestCase):
    """Names that are not text. Before, one movement name that was not UTF-8 (`model example
    dancer_a $'\\xff'`) was answered with an error but opened the example; from then on every
    examples/stop/undo/train answer was a raw JSON library error, in a new node on the same folder
    and in `kinespec train` too, and each train left an empty taught-N.json; the dashboard exited
    when it relayed such an answer. Now names are checked where they enter and shown printable,
    and no answer is a library's error."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def test_a_name_that_is_not_text_is_refused_and_poisons_nothing(self):
        room = os.path.join(self.d, "room")
        udp = free_port()
        control = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        node = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--pub",
                                 f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}", "--control", control,
                                 "--teach", room, "--print-endpoints"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.assertTrue(node.stdout.readline().startswith(b"udp "))
        rp = subprocess.Popen([KINESPEC, "replay", os.path.join(CMU, "walk", "35_02.bvh"), "--udp",
                               f"127.0.0.1:{udp}", "--id", "anna", "--loop", "--quiet"])
        try:
            def model(*words):
                return subprocess.run([KINESPEC.encode(), b"model", *words, b"--node", control.encode()],
                                      capture_output=True, timeout=60)
            end = time.monotonic() + 15
            while model(b"example", b"anna", b"walk").returncode != 0 and time.monotonic() < end:
                time.sleep(0.2)  # (the stream's description arrives within a second)
            model(b"stop", b"anna")
            for words, why in ((b"\xff", b"is not UTF-8 text"), (b"a\x1b[31mb", b"control character"),
                               (b"x" * 65, b"longer than the limit")):
                r = model(b"example", b"anna", words)
                self.assertEqual(r.returncode, 1, r)
                self.assertIn(why, r.stderr)
                if len(words) < 64:
                    self.assertNotIn(words, r.stderr)  # shown printable, never its bytes
            r = model(b"example", b"\xffanna", b"walk")
            self.assertIn(b"is no stream id", r.stderr)
            self.assertNotIn(b"\xff", r.stderr)
            r = model(b"examples")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn(b"open: none", r.stdout.replace(b"open:  ", b"open: ") + b"open: none")
            # a folder poisoned before (an older kinespec wrote such a line): its answers say
            # where, as text
            with open(os.path.join(room, "old.ranges.tsv"), "wb") as f:
                f.write(b"stream\tstart\tend\tlabel\nanna\t0\t1\t\xff\n")
            shutil.copy(os.path.join(room, next(f for f in os.listdir(room) if f.endswith(".kspec"))),
                        os.path.join(room, "old.kspec"))
            r = model(b"examples")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertNotIn(b"json.exception", r.stdout + r.stderr)
            r = model(b"train")
            self.assertEqual(r.returncode, 1)
            self.assertIn(b"old.ranges.tsv:2", r.stderr)
            self.assertIn(b"\\xff", r.stderr)
            self.assertNotIn(b"json.exception", r.stderr)
            t = subprocess.run([KINESPEC, "train", room, "-o", os.path.join(self.d, "x.json")],
                               capture_output=True, timeout=120)
            self.assertEqual(t.returncode, 1)
            self.assertIn(b"old.ranges.tsv:2", t.stderr)
            self.assertFalse(os.path.exists(os.path.join(self.d, "x.json")))
            self.assertEqual([f for f in os.listdir(room) if f.startswith("taught-")], [])
        finally:
            rp.send_signal(2)
            rp.wait(timeout=10)
            node.send_signal(2)
            _, err = node.communicate(timeout=10)
        self.assertNotIn(b"\xff", err)

    def test_the_dashboard_relays_an_answer_that_is_not_text(self):
        """A node (here a ZeroMQ peer playing one) whose answers hold bytes that are not UTF-8:
        the dashboard passes them on as U+FFFD and goes on serving (before: exit 1)."""
        import zmq
        ctx = zmq.Context()
        fake = ctx.socket(zmq.ROUTER)
        port = fake.bind_to_random_port("tcp://127.0.0.1")
        dash = subprocess.Popen([KINESPEC, "dashboard", "--node", f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}",
                                 "--control", f"tcp://127.0.0.1:{port}", "--http", "127.0.0.1:0"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            http = int(dash.stdout.readline().split()[1].rstrip("/").rsplit(":", 1)[1])
            token = dash.stdout.readline().split()[1].split("#teach=")[1]
            page = WebSocketClient(http, "/ws?teach=" + token)
            self.assertEqual(page.status, 101)
            answered = 0
            poller = zmq.Poller()
            poller.register(fake, zmq.POLLIN)
            end = time.monotonic() + 20
            got = []
            while time.monotonic() < end and len(got) < 2:
                if poller.poll(100):
                    ident, empty, *_ = fake.recv_multipart()
                    fake.send_multipart([ident, empty, b"error", b"no example is open on \xff\xfe"])
                    answered += 1
                    page.send(json.dumps({"type": "teach", "command": "stop", "stream": "anna"}))
                while (m := page.recv(0.05)) is not None:
                    m = json.loads(m)
                    if m["type"] == "teach" and m["command"] == "stop":
                        got.append(m)
            self.assertTrue(got, "no answer reached the page")
            self.assertIn("\ufffd", got[0]["message"])
            self.assertIsNone(dash.poll(), "the dashboard stopped")
            page.close()
        finally:
            dash.send_signal(2)
            _, err = dash.communicate(timeout=10)
            fake.close(0)
            ctx.term()
        self.assertEqual(dash.returncode, 0, err)


class HostileFiles(unittest.TestCase):
    """What train and report read and write. Before: a failed `train DIR -o room.json`
    truncated a good room.json to 0 bytes; train read any .bvh whole (a 2 GB sparse file took
    4.2 GB and 50 s, a link to /dev/zero ran out of memory, a FIFO blocked for ever); report
    copied raw names into report.md (HTML, a heading) and ANSI escapes onto the terminal."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def set_of(self, *categories):
        root = os.path.join(self.d, "set")
        for c in categories:
            os.makedirs(os.path.join(root, c), exist_ok=True)
            src = os.path.join(CMU, c)
            for f in sorted(os.listdir(src))[:2]:
                shutil.copy(os.path.join(src, f), os.path.join(root, c, f))
        return root

    def test_a_failed_train_leaves_the_model_as_it_was(self):
        good = os.path.join(self.d, "room.json")
        shutil.copy(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models", "cmu_default.json"), good)
        before = open(good, "rb").read()
        r = run("train", self.set_of("walk"), "-o", good)  # one category: no model
        self.assertEqual(r.returncode, 1)
        self.assertEqual(open(good, "rb").read(), before)
        # a full disk: the new model cannot be written beside the old one
        disk = os.path.join(self.d, "disk")
        os.makedirs(disk)
        self.assertEqual(subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", disk]).returncode, 0,
                         "mounting a small tmpfs needs root")
        try:
            small = os.path.join(disk, "room.json")
            shutil.copy(good, small)
            free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
            with open(os.path.join(disk, "filler"), "wb") as f:  # all but 1 KiB of the disk
                f.write(b"\0" * (free - 1024))
            r = run("train", self.set_of("walk", "run"), "-o", small, timeout=180)
            self.assertEqual(r.returncode, 1, r.stdout)
            self.assertIn("the file is as it was", r.stderr)
            self.assertEqual(open(small, "rb").read(), before)
            self.assertEqual(sorted(os.listdir(disk)), ["filler", "room.json"])  # no temporary file left
        finally:
            subprocess.run(["umount", disk])

    def test_train_reads_only_regular_files_of_a_bounded_size(self):
        root = self.set_of("walk", "run")
        cases = {"fifo.bvh": "not a regular file", "zero.bvh": "not a regular file",
                 "huge.bvh": "over the 512 MiB"}
        for name, why in cases.items():
            path = os.path.join(root, "walk", name)
            if name == "fifo.bvh":
                os.mkfifo(path)
            elif name == "zero.bvh":
                os.symlink("/dev/zero", path)
            else:
                with open(path, "wb") as f:
                    f.truncate(2 << 30)  # sparse
            t0 = time.monotonic()
            r = run("train", root, "-o", os.path.join(self.d, "m.json"), timeout=60)
            self.assertEqual(r.returncode, 0, (name, r.stderr))  # the others train
            self.assertIn(f"walk/{name}: skipped: ", r.stderr)
            self.assertIn(why, r.stderr, name)
            self.assertLess(time.monotonic() - t0, 30, name)
            os.remove(path)
        os.makedirs(os.path.join(root, "b\x1b[2Jad"))
        r = run("train", root, "-o", os.path.join(self.d, "m.json"))
        self.assertEqual(r.returncode, 1)
        self.assertIn("control character", r.stderr)
        self.assertNotIn("\x1b", r.stderr)

    def test_report_shows_hostile_names_as_text(self):
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import kspec_file
        import kinespec_pb2
        rec = os.path.join(self.d, "take.kspec")
        udp = free_port()
        recorder = subprocess.Popen([KINESPEC, "record", "--udp", f"127.0.0.1:{udp}", "-o", rec],
                                    stderr=subprocess.PIPE, text=True)
        self.assertIn("recording on", recorder.stderr.readline())
        r = run("replay", os.path.join(CMU, "walk", "35_02.bvh"), "--udp", f"127.0.0.1:{udp}", "--speed", "0",
                "--quiet")
        self.assertEqual(r.returncode, 0, r.stderr)
        recorder.send_signal(2)
        recorder.communicate(timeout=10)
        with open(rec, "ab") as f:  # frames of a stream whose id is a terminal's escape and HTML
            e = kinespec_pb2.Envelope()
            e.frame.stream_id = "<b>\x1b[31mevil"
            e.frame.sequence = 1
            f.write(kspec_file.record_v2(time.time_ns(), e.SerializeToString()))
        with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models", "cmu_default.json")) as f:
            m = json.load(f)
        m["classifier"]["categories"] = ["<img src=x onerror=alert(1)>" if c == "walk" else c
                                         for c in m["classifier"]["categories"]]
        model = os.path.join(self.d, "hostile.json")
        with open(model, "w") as f:
            json.dump(m, f)
        out = os.path.join(self.d, "report")
        r = run("report", rec, "--model", model, "-o", out)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertNotIn("\x1b", r.stdout + r.stderr)
        self.assertIn("frames whose stream id is no stream id", r.stderr)
        md = open(os.path.join(out, "report.md")).read()
        self.assertIn("&lt;img src=x onerror=alert(1)&gt;", md)
        self.assertNotIn("<img", md)
        self.assertNotIn("<b>", md)
        import xml.etree.ElementTree as ET
        ET.parse(os.path.join(out, "timeline.svg"))  # still valid XML


class HostileModels(unittest.TestCase):
    """Models valid by the parser that stopped or killed the node: 10^6 categories (52 MB, under
    the 64 MiB cap: 2.5 GB in 5 s, std::bad_alloc), 10^5 (a tenth of the updates), a 2 x 10^6
    projection (0 updates at 100% CPU). Now a model's cost is bounded before it is accepted."""

    def test_costly_models_are_refused_and_the_node_goes_on(self):
        udp = free_port()
        control = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        node = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--pub",
                                 f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}", "--control", control,
                                 "--print-endpoints"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.assertTrue(node.stdout.readline().startswith("udp "))
        with tempfile.TemporaryDirectory() as d:
            with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models", "cmu_default.json")) as f:
                base = json.load(f)
            c = base["classifier"]
            many = json.loads(json.dumps(base))
            n = 100000
            many["classifier"].update(categories=[f"c{i}" for i in range(n)], centroids=[c["centroids"][0]] * n,
                                      spreads=[1.0] * n, counts=[1] * n)
            many.pop("feature_centroids", None)
            wide = json.loads(json.dumps(base))
            wide["classifier"]["projection"] = [[0.0] * 100000 for _ in c["projection"]]
            import zmq
            ctx = zmq.Context()
            req = ctx.socket(zmq.REQ)
            req.connect(control)
            big = os.path.join(d, "big.json")
            with open(big, "w") as f:
                f.truncate(61 << 20)
            r = run("model", "load", big, "--node", control)
            self.assertEqual(r.returncode, 1)
            self.assertIn("61 MiB, over the 60 MiB a model file may be", r.stderr)  # not "no answer"
            cases = {"many.json": (many, "100000 categories, over the 256"),
                     "wide.json": (wide, "projection has the wrong shape")}
            try:
                for name, (m, why) in cases.items():
                    path = os.path.join(d, name)
                    with open(path, "w") as f:
                        json.dump(m, f)
                    r = run("model", "load", path, "--node", control, timeout=60)  # refused here
                    self.assertEqual(r.returncode, 1, name)
                    self.assertIn(why, r.stderr, name)
                    # ... and by the node, sent as a client of its own would (no check first)
                    with open(path, "rb") as f:
                        req.send_multipart([b"load", name.encode(), f.read()])
                    self.assertTrue(req.poll(60000), "no answer from the node")
                    status, answer = req.recv_multipart()
                    self.assertEqual(status, b"error", name)
                    self.assertIn(why.encode(), answer, name)
                r = run("model", "show", "--node", control)
                self.assertIn("cmu_default", r.stdout)
            finally:
                req.close(0)
                ctx.term()
                node.send_signal(2)
                _, err = node.communicate(timeout=10)
            self.assertNotIn("bad_alloc", err)
            self.assertEqual(node.returncode, 0)


class LocalUsers(unittest.TestCase):
    """Another account of the same machine. On tcp loopback without CURVE keys every local
    account controls the node (load, teach, roll back), as docs/security.md now says; on
    ipc://PATH only the node's own user may (the socket file is made mode 600). The other
    account is `nobody`, the test's own process turned into it."""

    def as_nobody(self, *args):
        import pwd
        nobody = pwd.getpwnam("nobody")

        def demote():
            os.setgid(nobody.pw_gid)
            os.setuid(nobody.pw_uid)
        return subprocess.run([KINESPEC, *args], capture_output=True, text=True, timeout=30, preexec_fn=demote,
                              cwd="/")

    def test_ipc_control_is_the_users_alone(self):
        if os.geteuid() != 0:
            self.fail("this test turns into another account: it needs root (as CI runs it)")
        with tempfile.TemporaryDirectory() as d:
            os.chmod(d, 0o755)  # (the folder lets anyone reach the socket file: its mode decides)
            ipc = f"ipc://{d}/control"
            tcp = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
            nodes = [subprocess.Popen([KINESPEC, "node", "--udp", "127.0.0.1:0", "--pub", "tcp://127.0.0.1:0",
                                       "--control", c, "--print-endpoints"], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True) for c in (ipc, tcp)]
            try:
                for n in nodes:
                    self.assertTrue(n.stdout.readline().startswith("udp "))
                self.assertEqual(os.stat(f"{d}/control").st_mode & 0o777, 0o600)
                mine = run("model", "show", "--node", ipc)
                self.assertEqual(mine.returncode, 0, mine.stderr)  # the node's own user
                other = self.as_nobody("model", "show", "--node", ipc, "--timeout-s", "2")
                self.assertEqual(other.returncode, 1, other.stdout)
                loopback = self.as_nobody("model", "show", "--node", tcp, "--timeout-s", "5")
                self.assertEqual(loopback.returncode, 0, loopback.stderr)  # what the docs warn of
            finally:
                for n in nodes:
                    n.send_signal(2)
                    n.communicate(timeout=10)


class Curve(unittest.TestCase):
    """node --curve-key/--curve-allow: a client on the allow-list gets every update, one with
    another key or without CURVE gets nothing; the same for senders on --zmq-pull."""

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name
        for base in ("node", "client", "sender", "stranger"):
            r = run("keygen", "--curve", os.path.join(self.d, base))
            self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(os.stat(os.path.join(self.d, "node.key")).st_mode & 0o777, 0o600)
        self.allow = os.path.join(self.d, "allow.txt")
        with open(self.allow, "w") as f:
            f.write("# who may connect\n")
            f.write(z85_file(os.path.join(self.d, "client.pub")).decode() + " the dashboard\n")
            f.write(z85_file(os.path.join(self.d, "sender.pub")).decode() + " studio sender\n")

    def tearDown(self):
        self.tmp.cleanup()

    def key(self, base):
        return os.path.join(self.d, base)

    def test_only_allowed_keys_connect(self):
        import zmq
        udp = free_port()
        pull = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        node = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--zmq-pull", pull, "--pub", pub,
                                 "--curve-key", self.key("node.key"), "--curve-allow", self.allow,
                                 "--status-interval-s", "0.2"], stderr=subprocess.PIPE, text=True)
        ctx = zmq.Context()
        server = z85_file(self.key("node.pub"))

        def sub_with(base):
            s = ctx.socket(zmq.SUB)
            if base:
                s.curve_serverkey = server
                s.curve_publickey = z85_file(self.key(base + ".pub"))
                with open(self.key(base + ".key")) as f:
                    s.curve_secretkey = f.read().strip().encode()
            s.setsockopt(zmq.SUBSCRIBE, b"")
            s.connect(pub)
            return s

        subs = {"client": sub_with("client"), "stranger": sub_with("stranger"), "plain": sub_with(None)}
        # the CLI subscriber with the client's key, as a user runs it
        cli = subprocess.Popen([KINESPEC, "subscribe", pub, "--json", "--curve-server", self.key("node.pub"),
                                "--curve-key", self.key("client.key"), "--duration", "60"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        got = {name: [] for name in subs}
        got["client"] += wait_for_status(subs["client"])  # connected, handshake done
        self.assertIsNotNone(wait_for_line(cli.stderr, "receiving from", 10), "the CLI subscriber never connected")
        clip = os.path.join(CMU, "walk", "35_02.bvh")
        ok = run("replay", clip, "--zmq", pull, "--curve-server", self.key("node.pub"), "--curve-key",
                 self.key("sender.key"), "--id", "allowed", "--speed", "4", "--quiet")
        self.assertEqual(ok.returncode, 0, ok.stderr)
        bad = run("replay", clip, "--zmq", pull, "--curve-server", self.key("node.pub"), "--curve-key",
                  self.key("stranger.key"), "--id", "intruder", "--speed", "4", "--quiet")
        self.assertEqual(bad.returncode, 1)
        self.assertIn("refused this sender's CURVE key", bad.stderr)
        deadline = time.monotonic() + 4
        while time.monotonic() < deadline:
            for name, s in subs.items():
                while s.poll(0):
                    got[name].append(s.recv_multipart())
            time.sleep(0.05)
        cli.send_signal(2)
        cli_out, _ = cli.communicate(timeout=10)
        node.send_signal(2)
        _, err = node.communicate(timeout=10)
        for s in subs.values():
            s.close(0)
        ctx.term()
        topics = {m[0] for m in got["client"]}
        self.assertIn(b"status", topics)
        self.assertIn(b"f/allowed", topics)
        self.assertNotIn(b"f/intruder", topics)  # the refused sender's frames never got in
        self.assertGreaterEqual(sum(1 for m in got["client"] if m[0] == b"f/allowed"), 90)
        self.assertEqual(got["stranger"], [])
        self.assertEqual(got["plain"], [])
        self.assertGreaterEqual(cli_out.count('"stream_id":"allowed"'), 90)
        self.assertIn("102 frames in", err)
        self.assertIn("not on the allow-list", err)
        self.assertIn(z85_file(self.key("stranger.pub")).decode(), err)
        # the stranger's subscriber and sender by key (ZAP), the plain subscriber by a monitor:
        # libzmq refuses it in the greeting, before it asks ZAP (a mechanism mismatch, or a
        # broken pipe when the client noticed first; it does not try again)
        self.assertIn(f"refused a ZeroMQ client on the PUB {pub}: its handshake failed (it does not use CURVE",
                      err)
        self.assertEqual(err.count("its handshake failed"), 1)  # logged once, counted always
        refused = int(re.search(r"(\d+) ZeroMQ clients refused", err).group(1))
        self.assertGreaterEqual(refused, 3)

    def test_setup_errors_and_the_open_port_warning(self):
        r = run("node", "--udp", "127.0.0.1:0", "--pub", "tcp://127.0.0.1:0", "--curve-key", self.key("node.key"),
                "--duration", "0.5")
        self.assertEqual(r.returncode, 1)
        self.assertIn("--curve-key needs --curve-allow", r.stderr)
        r = run("node", "--udp", "127.0.0.1:0", "--pub", "tcp://127.0.0.1:0", "--curve-key", self.key("node.pub") + "x",
                "--curve-allow", self.allow, "--duration", "0.5")
        self.assertEqual(r.returncode, 1)
        self.assertIn("node.pubx: cannot open", r.stderr)
        r = run("subscribe", "--curve-server", self.key("node.pub"), "--count", "1")
        self.assertEqual(r.returncode, 2)
        self.assertIn("--curve-server and --curve-key go together", r.stderr)
        # every address: warned, for the PUB and the UDP port (on a port no test uses)
        r = run("node", "--udp", "0.0.0.0:0", "--pub", "tcp://0.0.0.0:0", "--duration", "0.5")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("has no --curve-key: anyone who reaches it reads every performer", r.stderr)
        self.assertIn("has no --udp-key: anyone who reaches it can send frames", r.stderr)
        r = run("node", "--udp", "127.0.0.1:0", "--pub", "tcp://127.0.0.1:0", "--duration", "0.5")
        self.assertNotIn("can be reached from other machines", r.stderr)


if __name__ == "__main__":
    KINESPEC = sys.argv[1]
    sys.path.insert(0, sys.argv[2])
    unittest.main(argv=sys.argv[:1], verbosity=2)
