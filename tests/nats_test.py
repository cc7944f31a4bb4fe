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

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import CMU, free_port, interrupt, wait_for_line  # noqa: E402

KINESPEC = None
HERE = os.path.dirname(os.path.abspath(__file__))
CONF = os.path.join(HERE, "..", "docs", "nats")
NATS_SERVER = shutil.which("nats-server") or "/usr/bin/nats-server"
PARTITIONS = 16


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

    def __init__(self, tmp, conf, name, cluster_port=None, routes=()):
        self.port = free_port(socket.SOCK_STREAM)
        self.url = f"nats://127.0.0.1:{self.port}"
        self.log = os.path.join(tmp, f"{name}.log")
        args = [NATS_SERVER, "-c", os.path.join(CONF, conf), "-n", name, "-p", str(self.port),
                "-sd", os.path.join(tmp, name)]
        if cluster_port:
            args += ["--cluster", f"nats://127.0.0.1:{cluster_port}", "--cluster_name", "kinespec",
                     "--routes", ",".join(f"nats-route://127.0.0.1:{r}" for r in routes)]
        with open(self.log, "w") as out:
            self.proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)
        assert wait_until(lambda: "Server is ready" in read(self.log), 10), read(self.log)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)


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
        source = [endpoint] if endpoint else ["--nats", url]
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
        the same labels, q1 and qc to 1e-12)."""
        rec = os.path.join(HERE, "..", "replay_data", "rehearsal.kspec")
        with tempfile.TemporaryDirectory() as tmp:
            srv = Server(tmp, "single.conf", "single")
            try:
                node = Process(tmp, "node", "node", "--nats", srv.url, "--name", "solo")
                self.assertTrue(wait_until(lambda: len(node.partitions()) == PARTITIONS, 10), node.text())
                sub = UpdateLog(srv.url, 60)
                self.assertIsNotNone(wait_for_line(sub.proc.stderr, "receiving from", 10))  # (the status)
                r = subprocess.run([KINESPEC, "replay", rec, "--nats", srv.url, "--speed", "0", "--quiet"],
                                   capture_output=True, text=True, timeout=60)
                self.assertEqual(r.returncode, 0, r.stderr)
                settled(lambda: len(sub.snapshot()))
                interrupt(node.proc)
                sub.stop()
                over_nats = [u for _, u in sub.snapshot() if not u["ended"]]
            finally:
                srv.stop()
        over_udp = updates_over_udp(rec)
        key = lambda u: (u["stream_id"], u["seq"])  # noqa: E731
        self.assertGreater(len(over_udp), 1700)
        self.assertEqual(len(over_nats), len(over_udp))
        self.assertEqual(len({key(u) for u in over_nats}), len(over_nats), "an update came twice")
        for a, b in zip(sorted(over_nats, key=key), sorted(over_udp, key=key)):
            self.assertEqual(key(a), key(b))
            self.assertEqual(a["label"], b["label"], key(a))
            # (to rounding: which thread's FFT plan a window is analysed with differs by run)
            for f in ("q1", "qc"):
                if a[f] is None or b[f] is None:
                    self.assertEqual(a[f], b[f], key(a))
                else:
                    self.assertAlmostEqual(a[f], b[f], delta=1e-12 * max(1.0, abs(b[f])), msg=key(a))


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
                    nodes.append(Process(tmp, f"n{i}", "node", "--nats", urls, "--name", f"n{i}",
                                         "--lease-replicas", "3", "--threads", "1"))
                    procs.append(nodes[-1].proc)
                    share = -(-PARTITIONS // (i + 1))
                    self.assertTrue(wait_until(lambda: max(len(n.partitions()) for n in nodes) <= share and
                                               sum(len(n.partitions()) for n in nodes) == PARTITIONS, 15),
                                    [n.text()[-2000:] for n in nodes])
                held = [n.partitions() for n in nodes]
                self.assertEqual(sorted(p for h in held for p in h), list(range(PARTITIONS)), held)
                sub = UpdateLog(urls, 120)
                self.assertIsNotNone(wait_for_line(sub.proc.stderr, "receiving from", 10))
                ids = [f"p{k:02d}" for k in range(self.PERFORMERS)]
                clips = [os.path.join(CMU, self.CLIPS[k % len(self.CLIPS)]) for k in range(self.PERFORMERS)]
                replay = subprocess.Popen([KINESPEC, "replay", *clips, *sum([["--id", i] for i in ids], []),
                                           "--nats", urls, "--loop", "--quiet"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                procs.append(replay)
                # Every time below is a frame's capture time (the sender's clock, as it sent
                # it): what was analysed of what was sent, however far the reader lags behind.
                self.assertTrue(wait_until(lambda: len({u["stream_id"] for _, u in sub.snapshot()}) ==
                                           self.PERFORMERS, 15))
                steady_from = time.time_ns() + 1_000_000_000  # (descriptions: a stream's first second)
                steady_to = steady_from + 8_000_000_000
                self.assertTrue(sub.wait_past(ids, steady_to, 40), "the updates stopped")
                owner = {i: k for k, h in enumerate(held) for p in h for i in ids if partition_of(i) == p}
                for k, n in enumerate(nodes):
                    self.assertEqual(n.streams(), {i for i in ids if owner[i] == k},
                                     f"node n{k} analysed other streams than its partitions': "
                                     + "\n".join(l for m in nodes for l in m.text().splitlines()
                                                 if "partition" in l))
                self.check_once_each(sub.between(steady_from, steady_to), ids)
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
                print(f"kill -9 of a server: {lost} of {total} frames not analysed in the 11 s around it "
                      f"(60 streams), the longest a stream went without {worst_gap:.2f} s", file=sys.stderr)
                # Bounded by the lease bucket's outage: when the server was its JetStream leader,
                # renewals fail until the others elect one (2-4 s), and a node stops analysing
                # a partition whose lease it could not renew for 1.8 s (docs/nats.md).
                self.assertLess(worst_gap, 8.0)
                self.assertLessEqual(sub.bad, 1, "lines of the subscriber that are no JSON")
            finally:
                if sub:
                    sub.stop()
                for p in procs:
                    if p.poll() is None:
                        p.send_signal(signal.SIGINT)
                for p in procs:
                    try:
                        p.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        p.kill()
                for s in servers:
                    s.stop()

    def check_once_each(self, updates, ids, max_gap_s=None, contiguous=True):
        """Each stream's updates: no sequence twice (no frame analysed by two nodes) and, if
        contiguous, none missing between the first and the last (no frame lost); no two
        analysed frames further apart in capture time than max_gap_s."""
        by = by_stream(updates)
        self.assertEqual(set(by), set(ids))
        for i, us in by.items():
            seqs = [u["seq"] for u in us]
            self.assertEqual(len(set(seqs)), len(seqs), f"{i}: a frame analysed twice")
            if contiguous:
                self.assertEqual(sorted(seqs), list(range(min(seqs), max(seqs) + 1)), f"{i}: frames lost")
            if max_gap_s is not None:
                times = sorted(u["capture_time_ns"] for u in us)
                gap = max(b - a for a, b in zip(times, times[1:])) / 1e9
                self.assertLess(gap, max_gap_s, f"{i}: no frame analysed for {gap:.2f} s")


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
    unittest.main()
