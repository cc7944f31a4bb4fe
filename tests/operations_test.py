#!/usr/bin/python3
"""Mistakes a user makes with the tools, run as real processes on loopback: each must end with
a message that says what is wrong and what to do, and an exit status that is not 0. And
recording while monitoring: `kinespec node --record` keeps everything it takes in, and the
recording replays to the same labels.

usage: /usr/bin/python3 tests/operations_test.py KINESPEC
"""
import collections
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import CMU, free_port, wait_for_line, wait_until  # noqa: E402
import kspec_file  # noqa: E402

KINESPEC = None
HERE = os.path.dirname(os.path.abspath(__file__))
REHEARSAL = os.path.join(HERE, "..", "replay_data", "rehearsal.kspec")


def run(*args, timeout=60):
    return subprocess.run([KINESPEC, *args], capture_output=True, text=True, timeout=timeout)


def start_node(*extra):
    udp = free_port(socket.SOCK_DGRAM)
    pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    p = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--print-endpoints", *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    while not any(l.startswith("pub ") for l in lines):  # udp, pull..., then pub
        lines.append(p.stdout.readline())
        assert lines[-1], (lines, p.stderr.read() if p.poll() is not None else "")
    return p, udp, pub


def stop(p):
    p.send_signal(2)
    out, err = p.communicate(timeout=10)
    return p.returncode, err


class SilentTraps(unittest.TestCase):
    def test_second_node_on_the_same_udp_port(self):
        node, udp, _ = start_node()
        try:
            r = run("node", "--udp", f"127.0.0.1:{udp}", "--pub", "tcp://127.0.0.1:0", "--duration", "0.2")
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn(f"port {udp} is already in use by process {node.pid} (kinespec)", r.stderr)
            self.assertIn("--record", r.stderr)  # what to do instead when you wanted to record
        finally:
            self.assertEqual(stop(node)[0], 0)

    def test_pub_endpoint_syntax_and_port_in_use(self):
        r = run("node", "--pub", "127.0.0.1:45480", "--duration", "0.1")
        self.assertEqual(r.returncode, 2)
        self.assertIn("is not tcp://HOST:PORT", r.stderr)
        r = run("subscribe", "localhost:45455", "--duration", "0.1")
        self.assertEqual(r.returncode, 2)
        self.assertIn("is not tcp://HOST:PORT", r.stderr)
        node, _, pub = start_node()
        try:
            r = run("node", "--udp", "127.0.0.1:0", "--pub", pub, "--duration", "0.2")
            self.assertEqual(r.returncode, 1)
            self.assertIn("Address already in use", r.stderr)
            self.assertIn("choose another", r.stderr)
        finally:
            stop(node)

    def test_config_errors_name_file_and_line(self):
        with tempfile.TemporaryDirectory() as d:
            cfg = os.path.join(d, "node.conf")
            with open(cfg, "w") as f:
                f.write("# studio\nudp = 127.0.0.1:0\npub = tcp://127.0.0.1:0\nwindow-sec = 2\n")
            r = run("node", "--config", cfg)
            self.assertEqual(r.returncode, 2)
            self.assertIn(f"{cfg}:4: unknown option '--window-sec'", r.stderr)
            with open(cfg, "w") as f:
                f.write("udp = 127.0.0.1:0\npub = tcp://127.0.0.1:0\ncutoff-hz = six\n")
            r = run("node", "--config", cfg)
            self.assertEqual(r.returncode, 2)
            self.assertIn(f"{cfg}:3: --cutoff-hz: 'six' is not a finite number", r.stderr)

    def test_subscribe_to_nothing_says_so(self):
        ep = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        r = run("subscribe", ep, "--duration", "2.6")
        self.assertEqual(r.returncode, 1)
        self.assertIn(f"nothing from {ep} for 2 s", r.stderr)

    def test_replay_to_nothing_fails(self):
        port = free_port(socket.SOCK_DGRAM)
        r = run("replay", REHEARSAL, "--udp", f"127.0.0.1:{port}", "--speed", "10", "--quiet")
        self.assertEqual(r.returncode, 1)
        self.assertIn("nothing is receiving there", r.stderr)

    def test_version_everywhere(self):
        r = run("--version")
        self.assertEqual(r.returncode, 0)
        version = r.stdout.split()[-1]
        self.assertRegex(version, r"^\d+\.\d+\.\d+$")
        help_text = run("--help").stdout
        subs = [l.split()[0] for l in help_text.splitlines() if l.startswith("  ")]
        self.assertGreater(len(subs), 10)
        for s in subs:
            r = run(s, "--version")
            self.assertEqual((r.returncode, r.stdout.strip()), (0, f"kinespec {s} {version}"), s)


class RecordWhileMonitoring(unittest.TestCase):
    def labels(self, node_args, replay_file, speed):
        node, udp, pub = start_node(*node_args)
        sub = subprocess.Popen([KINESPEC, "subscribe", pub, "--json"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        self.assertIsNotNone(wait_for_line(sub.stderr, "receiving from", 10), "the subscriber never connected")
        r = run("replay", replay_file, "--udp", f"127.0.0.1:{udp}", "--speed", str(speed), "--quiet", timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        code, err = stop(node)  # (what the node has received is analysed before it stops)
        self.assertEqual(code, 0, err)
        sub.send_signal(2)
        out, _ = sub.communicate(timeout=10)
        got = {}
        for line in out.splitlines():
            u = json.loads(line)
            if not u["ended"]:
                got[(u["stream_id"], u["seq"])] = (u["label"], u["raw_label"], u["confidence"])
        return got, err

    def test_node_record_replays_to_the_same_labels(self):
        with tempfile.TemporaryDirectory() as d:
            rec = os.path.join(d, "rehearsal.kspec")
            first, err = self.labels(["--record", rec], REHEARSAL, 2)
            self.assertIn(f"recorded 3660 messages to {rec}", err)  # 3600 frames, 60 descriptions
            again, _ = self.labels([], rec, 2)
        self.assertGreater(len(first), 3500)
        common = set(first) & set(again)
        self.assertGreater(len(common), 0.99 * len(first))
        # the same labels; the confidence to 1e-9 (FFTW's plans differ per thread in the last bit)
        same = sum(first[k][:2] == again[k][:2] and abs(first[k][2] - again[k][2]) < 1e-9 for k in common)
        self.assertEqual(same, len(common))
        per = collections.Counter(v[0] for v in first.values())
        print("\nlabels of the recorded rehearsal:", dict(per), file=sys.stderr)



class HostileSenders(unittest.TestCase):
    def test_protobuf_log_lines_do_not_flood(self):
        """Datagrams with invalid UTF-8 in a string field: protobuf logged a line for each (2081
        in one run); now the first is logged and the rest counted."""
        node, udp, _ = start_node()
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        bad = bytes([0x12, 4, 0x0A, 2, 0xFF, 0xFE])  # Envelope.frame.stream_id = b"\xff\xfe"
        for _ in range(300):
            s.sendto(bad, ("127.0.0.1", udp))
            time.sleep(0.0005)
        code, err = stop(node)  # (what the node has received is read before it stops)
        self.assertEqual(code, 0, err)
        lines = [l for l in err.splitlines() if "protobuf" in l.lower()]
        self.assertLessEqual(len(lines), 2, lines[:5])
        self.assertTrue(any("further messages of this kind are only counted" in l for l in lines), err[-2000:])

    def test_huge_zeromq_messages_are_refused(self):
        """A PUSH peer sending 96 MiB messages: ZeroMQ buffered them whole (300 MiB messages took
        the node to 730 MiB); with ZMQ_MAXMSGSIZE the peer is dropped, the node stays small and
        keeps serving."""
        import zmq
        pull = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        node, udp, pub = start_node("--zmq-pull", pull)
        ctx = zmq.Context()
        push = ctx.socket(zmq.PUSH)
        push.setsockopt(zmq.LINGER, 0)
        push.connect(pull)
        big = b"\x12" + b"\xff" * (96 << 20)
        for _ in range(3):
            push.send(big)
        time.sleep(1.5)  # (no event says a refused message was not buffered: 288 MiB take 0.2 s)
        with open(f"/proc/{node.pid}/status") as f:
            rss_kb = int(next(l for l in f if l.startswith("VmRSS:")).split()[1])
        push.close()
        ctx.term()
        # the node still analyses an honest stream
        sub = subprocess.Popen([KINESPEC, "subscribe", pub, "--json", "--count", "20", "--duration", "15"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.assertIsNotNone(wait_for_line(sub.stderr, "receiving from", 10), "the subscriber never connected")
        r = run("replay", REHEARSAL, "--udp", f"127.0.0.1:{udp}", "--speed", "4", "--quiet")
        out, _ = sub.communicate(timeout=30)
        code, err = stop(node)
        self.assertEqual(code, 0, err)
        self.assertLess(rss_kb, 90 * 1024, f"node RSS {rss_kb} kB after 3 x 96 MiB messages")
        self.assertEqual(len(out.splitlines()), 20)


class ModelControl(unittest.TestCase):
    def test_model_load_show_rollback_from_the_command_line(self):
        """kinespec model against a node run with --control: a copy of the default model under
        another name is loaded while a clip streams (its updates name it from then on, the stream
        goes on), show names both, rollback returns; a model of other settings is refused with the
        reason; a node that is not there is said so within the timeout."""
        node, udp, pub = start_node("--control", "tcp://127.0.0.1:0")
        control = node.stdout.readline().split()
        self.assertEqual(control[0], "control", control)
        control = control[1]
        with tempfile.TemporaryDirectory() as d:
            default = os.path.join(HERE, "..", "models", "cmu_default.json")
            room = os.path.join(d, "room.json")
            with open(default) as f:
                model = json.load(f)
            with open(room, "w") as f:
                json.dump(model, f)
            model["settings"]["window_s"] = 1.5
            other = os.path.join(d, "other.json")
            with open(other, "w") as f:
                json.dump(model, f)
            sub = subprocess.Popen([KINESPEC, "subscribe", pub, "--json", "--duration", "30"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.assertIsNotNone(wait_for_line(sub.stderr, "receiving from", 10))
            clip = os.path.join(CMU, "walk", "35_02.bvh")
            rp = subprocess.Popen([KINESPEC, "replay", clip, "--udp", f"127.0.0.1:{udp}", "--loop", "--quiet"])
            try:
                self.assertIsNotNone(wait_for_line(sub.stdout, '"label":"walk"', 15))
                r = run("model", "load", room, "--node", control)
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertRegex(r.stdout, r"the node labels with room:[0-9a-f]{16}")
                room_id = r.stdout.split()[-1]
                self.assertIsNotNone(wait_for_line(sub.stdout, f'"model":"{room_id}"', 10))
                r = run("model", "show", "--node", control)
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertRegex(r.stdout, rf"model +{room_id}: charleston, indian, .*walk")
                self.assertRegex(r.stdout, r"previous +cmu_default:[0-9a-f]{16}")
                r = run("model", "load", other, "--node", control)
                self.assertEqual(r.returncode, 1)
                self.assertIn("the node refused it: the model was trained with other settings", r.stderr)
                self.assertIn("window_s is 2 here but 1.5 in the model", r.stderr)
                r = run("model", "rollback", "--node", control)
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertRegex(r.stdout, r"the node labels with cmu_default:")
            finally:
                rp.send_signal(2)
                rp.wait(timeout=10)
            code, err = stop(node)
            sub.send_signal(2)
            out, _ = sub.communicate(timeout=10)
            self.assertEqual(code, 0, err)
            ups = [json.loads(l) for l in out.splitlines() if l.startswith("{")]
            self.assertEqual({u["stream_id"] for u in ups}, {"35_02"})
            self.assertEqual(sum(u["ended"] for u in ups), 1)  # once, at the node's shutdown
        r = run("model", "show", "--node", f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}", "--timeout-s", "0.5")
        self.assertEqual(r.returncode, 1)
        self.assertIn("no answer from", r.stderr)
        self.assertIn("is a node running with --control", r.stderr)


class BigRecordings(unittest.TestCase):
    def test_replay_streams_a_recording_instead_of_loading_it(self):
        """replay read a whole recording into memory before sending it (92 MiB -> 350 MB); now
        it keeps an index and reads each record as it sends it: a 96 MiB recording replays in
        under 40 MB (peak RSS of the process, from the kernel)."""
        if os.environ.get("KINESPEC_SANITIZED"):
            self.skipTest("the sanitizers' runtime has its own memory")
        # 6200 frames of 16 KiB (an unknown field pads each: replay sends it as recorded), all
        # received at once (one checksum to compute here; replay --speed 0 sends them at once
        # anyway)
        frame = bytes([0x0A, 3]) + b"big" + bytes([0x18, 5]) + b"\x9a\x06" + kspec_file.varint(16384) + b"x" * 16384
        envelope = b"\x12" + kspec_file.varint(len(frame)) + frame
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "big.kspec")
            record = kspec_file.record_v2(10**18, envelope)
            with open(path, "wb") as f:  # a record at a time: this process stays small, and
                f.write(kspec_file.MAGIC_V2)  # so does the child forked from it, until exec
                for _ in range(6200):
                    f.write(record)
            self.assertGreater(os.path.getsize(path), 96 << 20)
            sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # never read: the kernel drops
            sink.bind(("127.0.0.1", 0))
            p = subprocess.Popen([KINESPEC, "replay", path, "--udp", f"127.0.0.1:{sink.getsockname()[1]}",
                                  "--speed", "0", "--quiet"], stderr=subprocess.PIPE, text=True)
            _, status, usage = os.wait4(p.pid, 0)
            err = p.stderr.read()
            p.stderr.close()
            p.returncode = os.waitstatus_to_exitcode(status)
            sink.close()
            self.assertEqual(p.returncode, 0, err)
            print(f"replay of {os.path.getsize(path) >> 20} MiB: peak RSS {usage.ru_maxrss // 1024} MB",
                  file=sys.stderr)
            # (ru_maxrss counts the child's life from the fork: the test process is ~15 MB)
            self.assertLess(usage.ru_maxrss, 40 * 1024)


class Recorder(unittest.TestCase):
    def test_a_full_disk_stops_the_recording_not_the_analysis(self):
        """The node records to a file that cannot grow past 64 KiB (ulimit -f: writes fail with
        EFBIG, as on a full disk with ENOSPC): the labels go on to the end, the failure is logged
        once and shown in the node's status, and the node says what it did not record. When the
        space returns (the limit raised on the running node), the recording resumes by itself and
        the file holds whole records only. Before, the node exited 1 at the first failed write and
        every performer's labels stopped."""
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "full.kspec")
            udp = free_port(socket.SOCK_DGRAM)
            pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
            node = subprocess.Popen(["prlimit", "--fsize=65536:unlimited", KINESPEC, "node", "--udp",
                                     f"127.0.0.1:{udp}", "--pub", pub, "--record", out, "--print-endpoints"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            lines = [node.stdout.readline() for _ in range(2)]
            self.assertTrue(any(l.startswith("pub ") for l in lines), lines)
            sub = subprocess.Popen([KINESPEC, "subscribe", pub, "--json", "--duration", "60"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            table = subprocess.Popen([KINESPEC, "subscribe", pub, "--duration", "60"],  # status footer
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.assertIsNotNone(wait_for_line(sub.stderr, "receiving from", 10))
            self.assertIsNotNone(wait_for_line(table.stderr, "receiving from", 10))
            clip = os.path.join(CMU, "modern", "05_04.bvh")  # 1200 frames: ~0.5 MB of records
            subprocess.run([KINESPEC, "replay", clip, "--udp", f"127.0.0.1:{udp}", "--speed", "4", "--quiet"],
                           check=True, timeout=60)
            failing = wait_for_line(table.stdout, "FAILING", 10)
            self.assertIsNotNone(failing)
            failing = failing[-1]
            self.assertIn(f"recording {out}: ", failing)
            self.assertIn("File too large", failing)
            self.assertRegex(failing, r"not recorded: [1-9]\d* messages, [1-9]\d* bytes")
            # the space returns: the recording resumes by itself (tried again every 5 s)
            subprocess.run(["prlimit", "--pid", str(node.pid), "--fsize=unlimited:unlimited"], check=True)
            again = subprocess.Popen([KINESPEC, "replay", clip, "--id", "after", "--udp", f"127.0.0.1:{udp}",
                                      "--loop", "--quiet"])
            resumed = wait_for_line(node.stderr, "resumed", 20)
            # and goes on past where the limit stopped it (not only the first records after it)
            end = time.monotonic() + 20
            while resumed and os.path.getsize(out) <= 65536 and time.monotonic() < end:
                time.sleep(0.05)
            again.send_signal(2)
            again.wait(timeout=10)
            self.assertIsNotNone(resumed)
            node.send_signal(2)
            _, nerr = node.communicate(timeout=15)
            nerr = "".join(resumed) + nerr
            for p in (sub, table):
                p.send_signal(2)
            sout, _ = sub.communicate(timeout=15)
            table.communicate(timeout=15)
            self.assertEqual(node.returncode, 0, nerr[-2000:])
            self.assertIn("the analysis goes on", nerr)
            self.assertRegex(nerr, r"NOT recorded after a write failure: \d+ messages, \d+ bytes")
            ups = [json.loads(l) for l in sout.splitlines()]
            labelled = [u for u in ups if not u["ended"] and u["label"] and u["stream_id"] == "05_04"]
            self.assertGreater(len(labelled), 300)  # labels to the end of the clip
            with open(out, "rb") as f:
                data = f.read()
            recs, broken_at = kspec_file.records(data)
            self.assertIsNone(broken_at)  # whole records only: no torn one where the disk filled
            self.assertGreater(len(data), 65536)
            self.assertIn(b"after", recs[-1][2])  # frames of after the space returned

    def test_bytes_as_received_and_sigint_under_a_flood(self):
        """The recorder re-serialised what it got (an unknown field a newer sender adds was
        lost) and, under a continuous flood, never left its drain loop to see SIGINT."""
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "flood.kspec")
            port = free_port(socket.SOCK_DGRAM)
            rec = subprocess.Popen([KINESPEC, "record", "--udp", f"127.0.0.1:{port}", "-o", out],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.assertIsNotNone(wait_for_line(rec.stderr, "recording on", 10))
            # a frame envelope with an unknown field 99 (varint 7) inside the frame
            frame = bytes([0x0A, 1, ord("s"), 0x18, 5]) + bytes([0x98, 0x06, 7])
            env = bytes([0x12, len(frame)]) + frame
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            stop_flood = threading.Event()

            def flood():
                while not stop_flood.is_set():
                    for _ in range(200):
                        s.sendto(env, ("127.0.0.1", port))
            threads = [threading.Thread(target=flood) for _ in range(2)]
            for t in threads:
                t.start()
            wait_until(lambda: os.path.exists(out) and os.path.getsize(out) > 100 * len(env), 10)  # (the flood is being recorded)
            t0 = time.monotonic()
            rec.send_signal(2)
            try:
                rec.communicate(timeout=5)
                took = time.monotonic() - t0
            finally:
                stop_flood.set()
                for t in threads:
                    t.join()
            self.assertEqual(rec.returncode, 0)
            self.assertLess(took, 0.5)
            with open(out, "rb") as f:
                data = f.read()
            self.assertGreater(data.count(env), 1000)  # every record holds the bytes as sent


    def test_max_bytes_rotates_and_keeps_everything(self):
        def records(path):
            with open(path, "rb") as f:
                b = f.read()
            recs, tail = kspec_file.records(b)
            self.assertIsNone(tail)
            return len(recs), len(b)
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "r.kspec")
            port = free_port(socket.SOCK_DGRAM)
            rec = subprocess.Popen([KINESPEC, "record", "--udp", f"127.0.0.1:{port}", "-o", out, "--max-bytes", "300000"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.assertIsNotNone(wait_for_line(rec.stderr, "recording on", 10))
            r = run("replay", REHEARSAL, "--udp", f"127.0.0.1:{port}", "--speed", "8", "--quiet")
            self.assertEqual(r.returncode, 0, r.stderr)
            rec.send_signal(2)  # (what it has received is recorded before it stops)
            _, err = rec.communicate(timeout=10)
            files = sorted(f for f in os.listdir(d))
            self.assertGreaterEqual(len(files), 4, files)  # 1.35 MB in files of ~300 kB
            total = 0
            for f in files:
                n, size = records(os.path.join(d, f))
                total += n
                self.assertLess(size, 300000 + 64 * 1024, f)  # at most one round past the limit
            self.assertEqual(total, 3660, err)
            self.assertIn("3660 records", err)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    unittest.main(verbosity=2)
