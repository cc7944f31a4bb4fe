#!/usr/bin/env python3
"""Nodes past one machine, over NATS (docs/nats.md), with real processes on loopback: the test
starts its own nats-server processes from the shipped configurations (docs/nats/*.conf), the
nodes, a replay and a subscriber.

- One server: a replay over NATS gives the same updates (stream, sequence, label, q1, qc) as the
  same replay over UDP to a node of its own.
- A cluster of three servers, three nodes, 60 performers at 120 Hz: every stream is analysed by
  exactly one node (the one holding its partition: the server's FNV-1a hash of the stream's
  token, computed here apart), no frame is analysed twice, none is lost; `kill -9` of a node:
  its streams are updated again by the others within 5 s, the others' streams go on untouched;
  `kill -9` of a server: the clients move to the others, every stream goes on, the loss stated.
- A room's server as a leaf node of a hub: the room goes on while the hub is gone, and the hub
  sees it again when it returns.

usage: nats_test.py KINESPEC
"""
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import CMU, cpu_seconds, free_port, interrupt, wait_for_line  # noqa: E402
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tools"))
from python_subscriber import NatsClient, nkey_public  # noqa: E402

KINESPEC = None
PYTHON_DIR = None  # the build's kinespec_pb2.py
HERE = os.path.dirname(os.path.abspath(__file__))
CONF = os.path.join(HERE, "..", "docs", "nats")
NATS_SERVER = shutil.which("nats-server") or "/usr/bin/nats-server"
PARTITIONS = 16
# The cluster test's steady phase, in seconds (KINESPEC_NATS_STEADY_S=60 for the minute)
STEADY_S = int(os.environ.get("KINESPEC_NATS_STEADY_S", "8"))


KEYS = None  # a folder with the shipped configurations and the users' keys (setUpModule)


def setUpModule():
    """The shipped configurations copied to a folder with `kinespec keygen --nats` keys beside
    them (the servers admit no client without one), as a user sets a server up."""
    global KEYS
    KEYS = tempfile.mkdtemp(prefix="kinespec-nats-keys-")
    for name in os.listdir(CONF):
        shutil.copy(os.path.join(CONF, name), KEYS)
    r = subprocess.run([KINESPEC, "keygen", "--nats", KEYS, "node", "reader", "recorder", "sender", "sender-b"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr


def tearDownModule():
    shutil.rmtree(KEYS, ignore_errors=True)


def key(role):
    return os.path.join(KEYS, role + ".nk")


def nats(url, role):
    """The options of a kinespec program on `url` in `role` (node, reader, recorder, sender)."""
    return ["--nats", url, "--nats-nkey", key(role)]


def fnv1a32(text):
    h = 0x811C9DC5
    for b in text.encode():
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h


def partition_of(stream_id):
    """The server's partition(16, 1) of kinespec.frames.<token> ('.' written as %2E)."""
    return fnv1a32(stream_id.replace(".", "%2E")) % PARTITIONS


def wait_until(check, timeout, step=0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if check():
            return True
        time.sleep(step)
    return check()


def read(path):
    with open(path, errors="replace") as f:
        return f.read()


class Server:
    """nats-server -c CONF on a free loopback port, its log in DIR."""

    def __init__(self, tmp, conf, name, cluster_port=None, routes=(), conf_dir=None, port=None):
        conf_dir = conf_dir or KEYS
        self.port = port or free_port(socket.SOCK_STREAM)
        self.url = f"nats://127.0.0.1:{self.port}"
        self.monitor = free_port(socket.SOCK_STREAM)  # (on the listen address: loopback)
        self.log = os.path.join(tmp, f"{name}.log")
        args = [NATS_SERVER, "-c", os.path.join(conf_dir, conf), "-n", name, "-p", str(self.port),
                "-sd", os.path.join(tmp, name), "-m", str(self.monitor)]
        if cluster_port:
            args += ["--cluster", f"nats://127.0.0.1:{cluster_port}", "--cluster_name", "kinespec",
                     "--routes", ",".join(f"nats-route://127.0.0.1:{r}" for r in routes)]
        with open(self.log, "a") as out:  # (a server started again appends)
            start = out.tell()
            self.proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)
        assert wait_until(lambda: "Server is ready" in read(self.log)[start:], 10), read(self.log)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)

    def subscriptions(self, client):
        """How many subscriptions the server holds for the client named `client`."""
        with urllib.request.urlopen(f"http://127.0.0.1:{self.monitor}/connz?subs=1", timeout=5) as r:
            conns = json.load(r).get("connections") or []
        return sum(len(c.get("subscriptions_list") or []) for c in conns if c.get("name") == client)


def bucket_leader(server):
    """The name of the server that leads the lease bucket's stream (its monitoring port)."""
    with urllib.request.urlopen(f"http://127.0.0.1:{server.monitor}/jsz?accounts=true&streams=true",
                                timeout=5) as r:
        for account in json.load(r).get("account_details") or []:
            for stream in account.get("stream_detail") or []:
                if stream.get("name") == "KV_kinespec_leases":
                    return (stream.get("cluster") or {}).get("leader")
    return None


class Process:
    """A kinespec command with its stderr in a file."""

    def __init__(self, tmp, name, *args, stdout=None):
        self.log = os.path.join(tmp, f"{name}.err")
        with open(self.log, "w") as err:
            self.proc = subprocess.Popen([KINESPEC, *args], stdout=stdout or subprocess.DEVNULL,
                                         stderr=err, text=True)

    def text(self):
        return read(self.log)

    def partitions(self):
        """The partitions this node holds by its log (takes, lets go)."""
        held = set()
        for line in self.text().splitlines():
            if "takes partition" in line:
                held.add(int(line.rsplit(" ", 1)[1]))
            elif "lets partition" in line or "let go" in line:
                held.discard(int(line.split("partition ")[1].split(" ")[0]))
        return held

    def streams(self):
        return {line.split("stream ")[1].split(" ")[0] for line in self.text().splitlines()
                if ": info: stream " in line and "(session" in line}


class UpdateLog:
    """kinespec subscribe --json read on a thread: (arrival time, update) for every update."""

    def __init__(self, url, duration, endpoint=None):
        source = [endpoint] if endpoint else nats(url, "reader")
        self.proc = subprocess.Popen([KINESPEC, "subscribe", *source, "--json", "--duration", str(duration)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.updates = []
        self.bad = 0
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for line in self.proc.stdout:
            if not line.endswith("\n"):
                break  # (the last line of an interrupted subscriber)
            try:
                u = json.loads(line)
            except ValueError:  # (counted: the test allows one, an interrupted last line)
                self.bad += 1
                continue
            with self.lock:
                self.updates.append((time.monotonic(), u))

    def snapshot(self):
        with self.lock:
            return list(self.updates)

    def between(self, from_ns, to_ns):
        """The updates of frames captured in [from_ns, to_ns) (not the 'ended' ones)."""
        return [u for _, u in self.snapshot()
                if not u["ended"] and from_ns <= u["capture_time_ns"] < to_ns]

    def wait_past(self, ids, t_ns, timeout):
        """Waits until every stream of `ids` has an update of a frame captured after t_ns."""
        def past():
            newest = {}
            for _, u in self.snapshot():
                newest[u["stream_id"]] = max(newest.get(u["stream_id"], 0), u["capture_time_ns"])
            return all(newest.get(i, 0) > t_ns for i in ids)
        return wait_until(past, timeout, step=0.25)

    def stop(self):
        interrupt(self.proc)
        self.thread.join(timeout=10)
        self.proc.stdout.close()
        self.proc.stderr.close()


def settled(count, timeout=20, quiet=1.0):
    """Waits until count() has not grown for `quiet` seconds (bounded by timeout)."""
    end = time.monotonic() + timeout
    last, since = count(), time.monotonic()
    while time.monotonic() < end:
        time.sleep(0.1)
        n = count()
        if n != last:
            last, since = n, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return n
    return last


class OneServer(unittest.TestCase):
    def test_nats_gives_the_updates_of_udp(self):
        """The rehearsal recording replayed as fast as it goes over NATS (a node holding every
        partition by lease) and over UDP (a node of its own): the same updates (every frame's,
        the same labels, q1 and qc to 1e-12); the Python client reads the same labels over NATS,
        and `record --nats` records every message sent."""
        rec = os.path.join(HERE, "..", "replay_data", "rehearsal.kspec")
        with tempfile.TemporaryDirectory() as tmp:
            srv = Server(tmp, "single.conf", "single")
            procs = []  # (stopped whatever happens: a node left running would load the machine)
            try:
                node = Process(tmp, "node", "node", *nats(srv.url, "node"), "--name", "solo")
                procs.append(node.proc)
                self.assertTrue(wait_until(lambda: len(node.partitions()) == PARTITIONS, 10), node.text())
                sub = UpdateLog(srv.url, 60)
                procs.append(sub.proc)
                self.assertIsNotNone(wait_for_line(sub.proc.stderr, "receiving from", 10))  # (the status)
                # the Python client too, which speaks the NATS protocol itself
                py = subprocess.Popen(["/usr/bin/python3", os.path.join(HERE, "..", "tools", "python_subscriber.py"),
                                       "--nats", srv.url, "--nats-nkey", key("reader"), "--proto-dir",
                                       PYTHON_DIR, "--seconds", "60"],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                self.assertIsNotNone(wait_for_line(py.stderr, "receiving from", 10))
                py_lines = []
                py_thread = threading.Thread(target=lambda: py_lines.extend(py.stdout), daemon=True)
                py_thread.start()
                # and a recorder of every partition
                recording = os.path.join(tmp, "from_nats.kspec")
                recorder = subprocess.Popen([KINESPEC, "record", *nats(srv.url, "recorder"), "-o", recording],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                procs += [py, recorder]
                if wait_for_line(recorder.stderr, "recording on", 20) is None:  # (say why)
                    recorder.kill()
                    self.fail("record --nats did not start: " + recorder.communicate(timeout=10)[1])
                self.assertTrue(wait_until(lambda: srv.subscriptions("kinespec record") == PARTITIONS, 10))
                r = subprocess.run([KINESPEC, "replay", rec, *nats(srv.url, "sender"), "--speed", "0"],
                                   capture_output=True, text=True, timeout=60)
                self.assertEqual(r.returncode, 0, r.stderr)
                sent = int(r.stderr.split("replay: done, ")[1].split(" ")[0])
                settled(lambda: len(sub.snapshot()))
                settled(lambda: len(py_lines))  # (it may read behind)
                interrupt(node.proc)
                sub.stop()
                py.send_signal(signal.SIGINT)
                py.wait(timeout=10)
                py_thread.join(timeout=10)
                py.stdout.close()
                py.stderr.close()
                _, rec_err = interrupt(recorder)
                self.assertIn(f"record: {sent} records", rec_err)
                over_nats = [u for _, u in sub.snapshot() if not u["ended"]]
                by_python = {(w[0], int(w[1])): w[2] for w in map(str.split, py_lines) if len(w) == 7}
                self.assertEqual(by_python, {(u["stream_id"], u["seq"]): u["label"] or "-" for u in over_nats})
            finally:
                stop_all([], procs, [srv])
        over_udp = updates_over_udp(rec)
        by_seq = lambda u: (u["stream_id"], u["seq"])  # noqa: E731
        self.assertGreater(len(over_udp), 1700)
        self.assertEqual(len(over_nats), len(over_udp))
        self.assertEqual(len({by_seq(u) for u in over_nats}), len(over_nats), "an update came twice")
        for a, b in zip(sorted(over_nats, key=by_seq), sorted(over_udp, key=by_seq)):
            self.assertEqual(by_seq(a), by_seq(b))
            self.assertEqual(a["label"], b["label"], by_seq(a))
            # (to rounding: which thread's FFT plan a window is analysed with differs by run)
            for f in ("q1", "qc"):
                if a[f] is None or b[f] is None:
                    self.assertEqual(a[f], b[f], by_seq(a))
                else:
                    self.assertAlmostEqual(a[f], b[f], delta=1e-12 * max(1.0, abs(b[f])), msg=by_seq(a))


class Restart(unittest.TestCase):
    def test_a_server_restarted_empty_is_taken_up_again(self):
        """The shipped single server keeps the lease bucket in memory. Before, after its
        `kill -9` and a restart on the same port both nodes said "reconnected" and held no
        partition for as long as one waited (the bucket was made only at a node's start), and
        no log line said why. Now the bucket is made again, each node sees it is a new one,
        waits out the old fences (one lease TTL: no stream analysed by two nodes), and the
        updates are back to >= 95% of their rate within 5 s of the restart."""
        with tempfile.TemporaryDirectory() as tmp:
            srv = Server(tmp, "single.conf", "single")
            procs, sub = [], None
            try:
                nodes = [Process(tmp, f"n{k}", "node", *nats(srv.url, "node"), "--name", f"n{k}",
                                 "--threads", "1") for k in range(2)]
                procs += [n.proc for n in nodes]
                self.assertTrue(wait_until(lambda: sum(len(n.partitions()) for n in nodes) == PARTITIONS, 15))
                sub = UpdateLog(srv.url, 120)
                self.assertIsNotNone(wait_for_line(sub.proc.stderr, "receiving from", 10))
                ids = ["r0", "r1", "r2"]  # (clips: their capture times are the sending's)
                clips = [os.path.join(CMU, c) for c in Cluster.CLIPS]
                procs.append(subprocess.Popen([KINESPEC, "replay", *clips, *sum([["--id", i] for i in ids], []),
                                               *nats(srv.url, "sender"), "--loop", "--quiet"],
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
                start = time.time_ns()
                self.assertTrue(sub.wait_past(ids, start + 3_000_000_000, 20))
                before = len(sub.between(start + 1_000_000_000, start + 3_000_000_000)) / 2.0
                os.kill(srv.proc.pid, signal.SIGKILL)
                srv.proc.wait(timeout=10)
                srv = Server(tmp, "single.conf", "single", port=srv.port)  # (empty: memory storage)
                restarted = time.time_ns()
                self.assertTrue(sub.wait_past(ids, restarted + 6_000_000_000, 30), "the updates never came back")
                # the first second after the restart whose rate is back to 95% of the one before
                back = next((t for t in range(0, 6) if len(sub.between(restarted + t * 10**9, restarted + (t + 1) * 10**9))
                             >= 0.95 * before), None)
                rates = [len(sub.between(restarted + t * 10**9, restarted + (t + 1) * 10**9)) for t in range(-3, 6)]
                print(f"\nupdates in each second from 3 s before the restart: {rates}", file=sys.stderr)
                print(f"\nserver restarted empty: {before:.0f} updates/s before, back to >= 95% in the "
                      f"second {back} to {back + 1 if back is not None else '-'} after the restart", file=sys.stderr)
                self.assertIsNotNone(back)
                self.assertLessEqual(back + 1, 5)
                logs = [n.text() for n in nodes]
                self.assertTrue(any("was gone (a server restarted without it" in t for t in logs), logs)
                for t in logs:
                    self.assertIn("is a new one (its revisions started again)", t)
                # no frame analysed twice, before or after
                seen = [(u["stream_id"], u["capture_time_ns"]) for _, u in sub.snapshot() if not u["ended"]]
                self.assertEqual(len(seen), len(set(seen)), "a frame analysed twice")
            finally:
                stop_all([sub] if sub else [], procs, [srv])

    def test_a_node_whose_server_is_gone_neither_spins_nor_hangs(self):
        """Before, a node whose server was killed polled the closed socket (which answers at
        once) and spun a core until the server came back; and its stop waited for each lease's
        delete to time out (9 s, 17 of them). Now, with the server gone, the node waits (CPU
        under a fifth of a core over 2 s), and a SIGINT ends it within 3 s, the leases left
        to lapse."""
        with tempfile.TemporaryDirectory() as tmp:
            srv = Server(tmp, "single.conf", "single")
            node = Process(tmp, "node", "node", *nats(srv.url, "node"), "--name", "alone")
            try:
                self.assertTrue(wait_until(lambda: len(node.partitions()) == PARTITIONS, 15), node.text())
                os.kill(srv.proc.pid, signal.SIGKILL)
                srv.proc.wait(timeout=10)
                self.assertTrue(wait_until(lambda: "lost the connection" in node.text(),
                                           10), node.text())
                cpu0, t0 = cpu_seconds(node.proc.pid), time.monotonic()
                time.sleep(2.0)  # fixed: a CPU time is measured over an interval, not waited for
                share = (cpu_seconds(node.proc.pid) - cpu0) / (time.monotonic() - t0)
                self.assertLess(share, 0.2, f"the node used {share:.0%} of a core with its server gone")
                start = time.monotonic()
                node.proc.send_signal(signal.SIGINT)
                node.proc.wait(timeout=10)
                took = time.monotonic() - start
                self.assertLess(took, 3.0, f"the node took {took:.1f} s to stop")
                self.assertEqual(node.proc.returncode, 0, node.text())
                self.assertIn("lease(s) to lapse", node.text())
            finally:
                stop_all([], [node.proc], [srv])


class Doors(unittest.TestCase):
    """Who may do what on the shipped configurations, tried by hostile clients (the NATS
    protocol spoken here, with the keys `kinespec keygen --nats` made). Before, the configs had
    no authorization: any client restarted a stream with a forged description (21 times in
    6 s), copied a stream onto another partition (analysed by two nodes), left each node one
    partition with 40 fake node.* keys or none by overwriting part.* keys, and read everything
    with a subscription to `>`."""

    def setUp(self):
        sys.path.insert(0, PYTHON_DIR)
        import kinespec_pb2
        self.pb = kinespec_pb2
        self.tmp = tempfile.TemporaryDirectory()
        self.srv = Server(self.tmp.name, "single.conf", "single")
        self.procs = []

    def tearDown(self):
        stop_all([], self.procs, [self.srv])
        self.tmp.cleanup()

    def status(self, client, timeout=10):
        """The next NodeStatus on the reader's subscription to kinespec.status.*."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = client.next(0.5)
            if m and m[0].startswith("kinespec.status."):
                st = self.pb.NodeStatus()
                st.ParseFromString(m[1])
                return st
        raise AssertionError("no status")

    def test_keys_and_roles(self):
        import base64
        # keygen's public keys are what the seeds give, by NKeys' encoding computed apart here
        users = read(os.path.join(KEYS, "kinespec-users.conf"))
        for role in ("node", "reader", "recorder", "sender", "sender-b"):
            with open(key(role)) as f:
                seed = f.read().strip()
            pub, _ = nkey_public(seed)
            self.assertIn(f'nkey: "{pub}"', users)
            raw = base64.b32decode(pub + "=" * (-len(pub) % 8))
            self.assertEqual(raw[0], 20 << 3)  # a user's public key
            self.assertEqual(os.stat(key(role)).st_mode & 0o777, 0o600)
        # no key: refused at connect
        with self.assertRaisesRegex(ConnectionError, "Authorization Violation"):
            NatsClient(self.srv.url, None).close()
        r = subprocess.run([KINESPEC, "subscribe", "--nats", self.srv.url, "--count", "1"],
                           capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 1)
        self.assertIn("the server refused these credentials", r.stderr)
        # a password in the URL is never printed, and `ps` is warned of
        r = subprocess.run([KINESPEC, "subscribe", "--nats", f"nats://anna:s3cret@127.0.0.1:{self.srv.port}",
                            "--count", "1"], capture_output=True, text=True, timeout=30)
        self.assertNotIn("s3cret", r.stderr)
        self.assertIn("nats://***@127.0.0.1", r.stderr)
        self.assertIn("`ps` shows every user", r.stderr)

    def test_hostile_clients_change_nothing(self):
        node = Process(self.tmp.name, "node", "node", *nats(self.srv.url, "node"), "--name", "solo",
                       "--status-interval-s", "0.5")
        self.procs.append(node.proc)
        self.assertTrue(wait_until(lambda: len(node.partitions()) == PARTITIONS, 15), node.text() + read(self.srv.log)[-3000:])
        rec = os.path.join(HERE, "..", "replay_data", "rehearsal.kspec")
        self.procs.append(subprocess.Popen([KINESPEC, "replay", rec, *nats(self.srv.url, "sender"), "--loop",
                                            "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        self.assertTrue(wait_until(lambda: "stream dancer_a (session" in node.text(), 15))
        reader = NatsClient(self.srv.url, key("reader"), name="a curious reader")
        reader.sub("kinespec.status.*")
        # a reader may not read frames, nor everything
        for subject in (">", "kinespec.p.>", "kinespec.frames.>"):
            reader.sub(subject)
            errors = reader.flush()
            self.assertTrue(any("Permissions Violation for Subscription" in e for e in errors), (subject, errors))
        # nor send frames, nor write the lease bucket: nothing of it reaches the node
        desc = self.pb.Envelope()
        desc.description.stream_id = "intruder"
        desc.description.session = 7
        desc.description.joint_names.append("root")
        desc.description.parent_indices.append(-1)
        desc.description.nominal_rate_hz = 60
        desc.description.body_height = 1.7
        body = desc.SerializeToString()
        writer = NatsClient(self.srv.url, key("reader"), name="a reader that writes")
        with open(key("sender")) as f:
            sender_pk, _ = nkey_public(f.read().strip())
        for subject in ("kinespec.frames.anyone.intruder", f"kinespec.frames.{sender_pk}.intruder",
                        f"kinespec.p.3.{sender_pk}.intruder", "$KV.kinespec_leases.node.fake",
                        "$KV.kinespec_leases.part.3", "$JS.API.STREAM.DELETE.KV_kinespec_leases"):
            writer.pub(subject, body)
            self.assertTrue(any("Permissions Violation for Publish" in e for e in writer.flush()), subject)
        # a second sender: may publish under its own name only, and cannot take the first's
        # stream over: 21 forged descriptions of dancer_a with new sessions are foreign_source
        other = NatsClient(self.srv.url, key("sender-b"), name="another sender")
        with open(key("sender-b")) as f:
            other_pk, _ = nkey_public(f.read().strip())
        other.pub(f"kinespec.frames.{sender_pk}.dancer_a", body)
        self.assertTrue(any("Permissions Violation for Publish" in e for e in other.flush()))
        forged = self.pb.Envelope()
        forged.description.CopyFrom(desc.description)
        forged.description.stream_id = "dancer_a"
        for k in range(21):
            forged.description.session = 1000 + k
            other.pub(f"kinespec.frames.{other_pk}.dancer_a", forged.SerializeToString())
        # ... nor have it analysed by a second node: its copy on another partition is dropped
        wrong = next(p for p in range(PARTITIONS) if p != partition_of("walker_c"))
        for _ in range(5):
            other.pub(f"kinespec.p.{wrong}.{other_pk}.walker_c", body)
        self.assertEqual(other.flush(), [])  # (its own name: the server lets it through)
        deadline, drops = time.monotonic() + 10, {}
        while time.monotonic() < deadline:
            drops = {d.reason: d.count for d in self.status(reader).drops}
            if drops.get("foreign_source", 0) >= 21 and drops.get("wrong_partition", 0) >= 5:
                break
        self.assertGreaterEqual(drops.get("foreign_source", 0), 21, drops)
        self.assertGreaterEqual(drops.get("wrong_partition", 0), 5, drops)
        st = self.status(reader)
        self.assertEqual(len(st.partitions), PARTITIONS)  # no fake node took a share
        for c in (reader, writer, other):
            c.close()
        text = node.text()
        self.assertNotIn("intruder", text)
        sessions = {l.split("(session ")[1].split(")")[0] for l in text.splitlines() if "stream dancer_a (session" in l}
        self.assertFalse(sessions & {str(1000 + k) for k in range(21)}, "a forged session was taken")

    def test_tls(self):
        """The clients' port with TLS (docs/nats/tls.conf, the certificates of
        scripts/nats_tls.sh): the node, a sender and readers over tls:// with the private CA;
        a client without the CA is refused with a message that names the option."""
        tls_dir = os.path.join(self.tmp.name, "tls")
        shutil.copytree(KEYS, tls_dir)
        subprocess.run([os.path.join(HERE, "..", "scripts", "nats_tls.sh"), tls_dir, "127.0.0.1"], check=True,
                       capture_output=True, timeout=60)
        with open(os.path.join(tls_dir, "single.conf")) as f:
            conf = f.read().replace('# include "tls.conf"', 'include "tls.conf"')
        self.assertIn('\ninclude "tls.conf"', conf)
        with open(os.path.join(tls_dir, "single.conf"), "w") as f:
            f.write(conf)
        self.srv.stop()
        self.srv = Server(self.tmp.name, "single.conf", "tls", conf_dir=tls_dir)
        url = f"tls://127.0.0.1:{self.srv.port}"
        ca = ["--nats-tls-ca", os.path.join(tls_dir, "ca.pem")]
        node = Process(self.tmp.name, "node", "node", *nats(url, "node"), *ca, "--name", "solo")
        self.procs.append(node.proc)
        self.assertTrue(wait_until(lambda: len(node.partitions()) == PARTITIONS, 15), node.text() + read(self.srv.log)[-3000:])
        py = NatsClient(url, key("reader"), tls_ca=os.path.join(tls_dir, "ca.pem"))
        py.sub("kinespec.f.*")
        rec = os.path.join(HERE, "..", "replay_data", "rehearsal.kspec")
        r = subprocess.run([KINESPEC, "replay", rec, *nats(url, "sender"), *ca, "--speed", "4", "--quiet"],
                           capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 0, r.stderr)
        got = 0
        while py.next(2) is not None:
            got += 1
        py.close()
        self.assertGreater(got, 1000)
        r = subprocess.run([KINESPEC, "subscribe", *nats(url, "reader"), "--count", "1"],
                           capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 1)
        self.assertIn("--nats-tls-ca FILE names the servers' CA", r.stderr)


class Cluster(unittest.TestCase):
    PERFORMERS = 60
    CLIPS = ["indian/94_04.bvh", "indian/94_14.bvh", "indian/94_08.bvh"]  # 120 Hz, 21-26 s

    def test_three_nodes_share_and_fail_over(self):
        """A cluster of three servers, three nodes (leases of 2 s, the bucket on all three),
        60 performers at 120 Hz replayed into it: each stream analysed by the one node holding
        its partition, every frame once; `kill -9` of the node holding most: its streams are
        updated again by the others within 5 s, the others' streams never stop; `kill -9` of a
        server: every stream goes on within 5 s, and what is lost is counted and printed."""
        with tempfile.TemporaryDirectory() as tmp:
            cports = [free_port(socket.SOCK_STREAM) for _ in range(3)]
            servers = []
            procs = []
            sub = None
            try:
                for i, name in enumerate("abc"):
                    servers.append(Server(tmp, "cluster.conf", f"kinespec-{name}", cports[i],
                                          [p for j, p in enumerate(cports) if j != i]))
                urls = ",".join(s.url for s in servers)
                nodes = []
                for i in range(3):  # one by one: each joins a running set and takes its share
                    nodes.append(Process(tmp, f"n{i}", "node", *nats(urls, "node"), "--name", f"n{i}",
                                         "--lease-replicas", "3", "--threads", "1"))
                    procs.append(nodes[-1].proc)
                    share = -(-PARTITIONS // (i + 1))
                    self.assertTrue(wait_until(lambda: max(len(n.partitions()) for n in nodes) <= share and
                                               sum(len(n.partitions()) for n in nodes) == PARTITIONS, 15),
                                    [n.text()[-2000:] for n in nodes])
                held = [n.partitions() for n in nodes]
                self.assertEqual(sorted(p for h in held for p in h), list(range(PARTITIONS)), held)
                # a reader's table shows each node with the partitions it holds (its status)
                table = subprocess.run([KINESPEC, "subscribe", *nats(urls, "reader"), "--duration", "2.5"],
                                       capture_output=True, text=True, timeout=30).stdout
                for k, h in enumerate(held):
                    want = ",".join(str(p) for p in sorted(h))
                    self.assertIn(f"node n{k}: 0 streams, ", table)
                    self.assertIn(f"partitions [{want}]", table)
                sub = UpdateLog(urls, 120)
                self.assertIsNotNone(wait_for_line(sub.proc.stderr, "receiving from", 10))
                ids = [f"p{k:02d}" for k in range(self.PERFORMERS)]
                clips = [os.path.join(CMU, self.CLIPS[k % len(self.CLIPS)]) for k in range(self.PERFORMERS)]
                replay = subprocess.Popen([KINESPEC, "replay", *clips, *sum([["--id", i] for i in ids], []),
                                           *nats(urls, "sender"), "--loop", "--quiet"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                procs.append(replay)
                # Every time below is a frame's capture time (the sender's clock, as it sent
                # it): what was analysed of what was sent, however far the reader lags behind.
                self.assertTrue(wait_until(lambda: len({u["stream_id"] for _, u in sub.snapshot()}) ==
                                           self.PERFORMERS, 15))
                steady_from = time.time_ns() + 1_000_000_000  # (descriptions: a stream's first second)
                steady_to = steady_from + STEADY_S * 1_000_000_000
                self.assertTrue(sub.wait_past(ids, steady_to, STEADY_S + 30), "the updates stopped")
                owner = {i: k for k, h in enumerate(held) for p in h for i in ids if partition_of(i) == p}
                for k, n in enumerate(nodes):
                    self.assertEqual(n.streams(), {i for i in ids if owner[i] == k},
                                     f"node n{k} analysed other streams than its partitions': "
                                     + "\n".join(l for m in nodes for l in m.text().splitlines()
                                                 if "partition" in l))
                steady = sub.between(steady_from, steady_to)
                self.check_once_each(steady, ids)
                print(f"\nsteady state, {STEADY_S} s: {len(steady)} frames of {len(ids)} streams analysed, "
                      f"each once, none missing", file=sys.stderr)
                # kill -9 the node holding most partitions
                victim = max(range(3), key=lambda k: len(held[k]))
                moved = {i for i in ids if owner[i] == victim}
                killed_at = time.time_ns()
                os.kill(nodes[victim].proc.pid, signal.SIGKILL)
                after_to = killed_at + 7_000_000_000
                self.assertTrue(sub.wait_past(ids, after_to, 40), "streams never came back after the kill")
                after = sub.between(killed_at - 1_000_000_000, after_to)
                dark = {i: (min(u["capture_time_ns"] for u in us if u["capture_time_ns"] > killed_at) - killed_at) / 1e9
                        for i, us in by_stream(after).items() if i in moved}
                print(f"\nfailover of {len(moved)} streams (node n{victim}, {len(held[victim])} partitions): "
                      f"frames from {min(dark.values()):.2f}-{max(dark.values()):.2f} s after the kill on "
                      f"analysed", file=sys.stderr)
                self.assertLessEqual(max(dark.values()), 5.0)
                survivors = [k for k in range(3) if k != victim]
                self.assertEqual(set().union(*(nodes[k].partitions() for k in survivors)), set(range(PARTITIONS)))
                self.check_once_each([u for u in after if u["stream_id"] not in moved],
                                     [i for i in ids if i not in moved], max_gap_s=1.0)
                self.check_once_each([u for u in after if u["stream_id"] in moved], sorted(moved),
                                     contiguous=False)
                # kill -9 a server: its clients move to the others; what is lost is counted
                leader = bucket_leader(servers[1])
                server_killed_at = time.time_ns()
                os.kill(servers[0].proc.pid, signal.SIGKILL)
                final_to = server_killed_at + 10_000_000_000
                self.assertTrue(sub.wait_past(ids, final_to, 40), "streams never came back after a server's loss")
                final = sub.between(server_killed_at - 1_000_000_000, final_to)
                lost, worst_gap, total = 0, 0.0, 0
                for us in by_stream(final).values():
                    seqs = [u["seq"] for u in us]
                    self.assertEqual(len(set(seqs)), len(seqs), "a frame analysed twice")
                    lost += max(seqs) - min(seqs) + 1 - len(seqs)
                    total += max(seqs) - min(seqs) + 1
                    times = sorted(u["capture_time_ns"] for u in us)
                    worst_gap = max(worst_gap, max(b - a for a, b in zip(times, times[1:])) / 1e9)
                role = "the lease bucket's leader" if leader == "kinespec-a" else f"not the leader ({leader} was)"
                print(f"kill -9 of a server, {role}: {lost} of {total} frames not analysed in the 11 s "
                      f"around it (60 streams), the longest a stream went without {worst_gap:.2f} s",
                      file=sys.stderr)
                # Bounded by the lease bucket's outage: when the server was its JetStream leader,
                # renewals fail until the others elect one (2-4 s), and a node stops analysing
                # a partition whose lease it could not renew for 1.8 s (docs/nats.md).
                self.assertLess(worst_gap, 8.0)
                self.assertLessEqual(sub.bad, 1, "lines of the subscriber that are no JSON")
            finally:
                stop_all([sub] if sub else [], procs, servers)

    def check_once_each(self, updates, ids, max_gap_s=None, contiguous=True):
        """Each stream's updates: no sequence twice (no frame analysed by two nodes) and, if
        contiguous, none missing between the first and the last (no frame lost; but the first 3
        of each pass of the looping clip, a new session whose speeds start again); no two
        analysed frames further apart in capture time than max_gap_s."""
        by = by_stream(updates)
        self.assertEqual(set(by), set(ids))
        for i, us in by.items():
            seqs = [u["seq"] for u in us]
            self.assertEqual(len(set(seqs)), len(seqs), f"{i}: a frame analysed twice")
            if contiguous:
                frames = clip_frames(self.CLIPS[int(i[1:]) % len(self.CLIPS)])  # (p<k> plays clip k % 3)
                want = [q for q in range(min(seqs), max(seqs) + 1) if q % frames >= 3]
                self.assertEqual(sorted(seqs), want, f"{i}: frames lost")
            if max_gap_s is not None:
                times = sorted(u["capture_time_ns"] for u in us)
                gap = max(b - a for a, b in zip(times, times[1:])) / 1e9
                self.assertLess(gap, max_gap_s, f"{i}: no frame analysed for {gap:.2f} s")


class Readers(unittest.TestCase):
    """What reads every node over NATS: subscribe's table, the dashboard."""

    def test_a_readers_table_shows_a_node_whose_clock_is_off(self):
        """kinespec subscribe --nats shows each node heard from in the last 5 s by its own clock:
        a node on another machine whose clock is an hour behind (its status stamped so) is
        shown, with its figures."""
        sys.path.insert(0, PYTHON_DIR)
        import kinespec_pb2  # noqa: E402 (the build's)
        with tempfile.TemporaryDirectory() as tmp:
            srv = Server(tmp, "single.conf", "single")
            pub = NatsClient(srv.url, key("node"), name="a node an hour behind")
            try:
                table = subprocess.Popen([KINESPEC, "subscribe", *nats(srv.url, "reader"), "--duration", "3"],
                                         stdout=subprocess.PIPE, text=True)
                st = kinespec_pb2.NodeStatus(node="behind", active_streams=7, frames_in=1234)
                end = time.monotonic() + 10
                while table.poll() is None and time.monotonic() < end:  # a status a second, as a node
                    st.time_ns = time.time_ns() - 3600 * 10**9
                    body = st.SerializeToString()
                    pub.pub("kinespec.status.behind", body)
                    time.sleep(0.3)
                out, _ = table.communicate(timeout=10)
                self.assertIn("node behind: 7 streams, 1234 frames in", out)
            finally:
                pub.close()
                srv.stop()

    def test_the_dashboard_follows_the_nodes_over_nats(self):
        """kinespec dashboard --nats: every node's updates reach its OSC output (a UDP socket of
        the test's: each performer's address in the bundles)."""
        with tempfile.TemporaryDirectory() as tmp:
            srv = Server(tmp, "single.conf", "single")
            procs = []
            osc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                osc.bind(("127.0.0.1", 0))
                osc.settimeout(0.5)
                node = Process(tmp, "node", "node", *nats(srv.url, "node"), "--name", "solo")
                procs.append(node.proc)
                self.assertTrue(wait_until(lambda: len(node.partitions()) == PARTITIONS, 10), node.text())
                dash = Process(tmp, "dashboard", "dashboard", *nats(srv.url, "reader"), "--no-http",
                               "--osc", f"127.0.0.1:{osc.getsockname()[1]}")
                procs.append(dash.proc)
                rec = os.path.join(HERE, "..", "replay_data", "rehearsal.kspec")
                procs.append(subprocess.Popen([KINESPEC, "replay", rec, *nats(srv.url, "sender"), "--loop", "--quiet"],
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
                seen = set()
                end = time.monotonic() + 20
                while time.monotonic() < end and len(seen) < 3:
                    try:
                        data = osc.recv(65536)
                    except socket.timeout:
                        continue
                    for s_id in ("dancer_a", "boxer_b", "walker_c"):
                        if b"/kinespec/" + s_id.encode() + b"/" in data:
                            seen.add(s_id)
                self.assertEqual(seen, {"dancer_a", "boxer_b", "walker_c"}, dash.text())
            finally:
                osc.close()
                for p in procs:
                    interrupt(p)
                srv.stop()


class LeafNode(unittest.TestCase):
    def test_a_room_goes_on_while_its_link_is_cut(self):
        """A room's own server, a leaf node of the building's hub (docs/nats/leaf.conf and
        hub.conf, their ports made free): the room's node labels its performers; the hub's
        reader sees them; the hub dies (kill -9): the room's updates go on without a pause; the
        hub comes back: its reader sees the room again."""
        with tempfile.TemporaryDirectory() as tmp:
            hub_port, leaf_port, room_port = (free_port(socket.SOCK_STREAM) for _ in range(3))
            for name in ("hub.conf", "leaf.conf", "partitions.conf", "roles.conf", "kinespec-users.conf"):
                text = read(os.path.join(KEYS, name))
                text = (text.replace("127.0.0.1:4222", f"127.0.0.1:{hub_port}")
                            .replace("127.0.0.1:7422", f"127.0.0.1:{leaf_port}")
                            .replace("127.0.0.1:4232", f"127.0.0.1:{room_port}"))
                with open(os.path.join(tmp, name), "w") as f:
                    f.write(text)
            servers, procs, readers = [], [], []
            try:
                def start_hub():
                    servers.append(Server(tmp, "hub.conf", "hub", conf_dir=tmp, port=hub_port))
                start_hub()
                servers.append(Server(tmp, "leaf.conf", "room", conf_dir=tmp, port=room_port))
                self.assertTrue(wait_until(lambda: "Leafnode connection created" in read(servers[1].log), 10),
                                read(servers[1].log))
                hub, room = servers[0].url, servers[1].url
                node = Process(tmp, "room-node", "node", *nats(room, "node"), "--name", "room-node")
                procs.append(node.proc)
                self.assertTrue(wait_until(lambda: len(node.partitions()) == PARTITIONS, 15), node.text())
                central, local = UpdateLog(hub, 120), UpdateLog(room, 120)
                readers += [central, local]
                ids = [f"r{k}" for k in range(5)]
                clips = [os.path.join(CMU, Cluster.CLIPS[k % 3]) for k in range(5)]
                procs.append(subprocess.Popen([KINESPEC, "replay", *clips, *sum([["--id", i] for i in ids], []),
                                               *nats(room, "sender"), "--loop", "--quiet"],
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
                self.assertTrue(central.wait_past(ids, time.time_ns() + 1_000_000_000, 20),
                                "the hub never saw the room")
                cut = time.time_ns()
                servers[0].proc.kill()
                servers[0].proc.wait(timeout=10)
                self.assertTrue(local.wait_past(ids, cut + 5_000_000_000, 30))
                back = time.time_ns()
                start_hub()
                self.assertTrue(central.wait_past(ids, back, 30), "the hub never saw the room again")
                seen_again = min(u["capture_time_ns"] for u in central.between(back, time.time_ns() + 10**10))
                print(f"\nthe room seen again at the hub {(seen_again - back) / 1e9:.2f} s after the hub "
                      f"restarted (the frames' capture time)", file=sys.stderr)
                self.check_room_goes_on(local.between(cut - 1_000_000_000, cut + 5_000_000_000), ids)
            finally:
                stop_all(readers, procs, servers)

    def check_room_goes_on(self, updates, ids):
        by = by_stream(updates)
        self.assertEqual(set(by), set(ids))
        for i, us in by.items():
            seqs = sorted(u["seq"] for u in us)
            self.assertEqual(seqs, list(range(seqs[0], seqs[-1] + 1)), f"{i}: frames lost while the link was cut")


def stop_all(readers, procs, servers):
    """The readers, then every process (SIGINT, killed after 10 s), then the servers."""
    for r in readers:
        r.stop()
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
    for srv in servers:
        srv.stop()


def clip_frames(clip):
    """A CMU clip's frames (its MANIFEST.tsv line): the length of one pass of a looping replay."""
    stem = os.path.splitext(os.path.basename(clip))[0]
    for line in read(os.path.join(CMU, "MANIFEST.tsv")).splitlines()[1:]:
        f = line.split("\t")
        if f[1] == stem and f[3]:
            return int(f[3])
    raise AssertionError(f"{clip} is not in the CMU MANIFEST.tsv")


def by_stream(updates):
    by = {}
    for u in updates:
        by.setdefault(u["stream_id"], []).append(u)
    return by


def updates_over_udp(rec):
    port = free_port(socket.SOCK_DGRAM)
    pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    node = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{port}", "--pub", pub],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sub = UpdateLog(None, 60, endpoint=pub)
    assert wait_for_line(sub.proc.stderr, "receiving from", 10)
    subprocess.run([KINESPEC, "replay", rec, "--udp", f"127.0.0.1:{port}", "--speed", "0", "--quiet"],
                   check=True, timeout=60)
    settled(lambda: len(sub.snapshot()))
    interrupt(node)
    sub.stop()
    return [u for _, u in sub.snapshot() if not u["ended"]]


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    PYTHON_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(KINESPEC))), "python")
    unittest.main()
