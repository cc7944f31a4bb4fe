#!/usr/bin/python3
"""The node as users run it: real processes (node, replay, subscribe, the Python client) over
loopback UDP and ZeroMQ, real CMU clips (KINESPEC_CMU_DIR) and a bandai-1 clip
(KINESPEC_BANDAI_DIR), the shipped model.

usage: /usr/bin/python3 tests/node_e2e_test.py KINESPEC PYTHON_PROTO_DIR
"""
import collections
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from few_shot_test import BANDAI  # noqa: E402
from loopback import CMU, PipeLines, free_port, wait_for_line  # noqa: E402

KINESPEC = None
PROTO = None
HERE = os.path.dirname(os.path.abspath(__file__))


class NodeProcess:
    def __init__(self, *extra):
        self.udp = free_port(socket.SOCK_DGRAM)
        self.pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        self.pull = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        self.proc = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{self.udp}", "--zmq-pull", self.pull,
                                      "--pub", self.pub, "--print-endpoints", *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines = [self.proc.stdout.readline() for _ in range(3)]
        assert any(l.startswith("pub ") for l in lines), lines

    def stop(self):
        t0 = time.monotonic()
        self.proc.send_signal(signal.SIGINT)
        out, err = self.proc.communicate(timeout=10)
        return self.proc.returncode, time.monotonic() - t0, err


def subscriber(endpoint, *extra):
    return subprocess.Popen([KINESPEC, "subscribe", endpoint, "--json", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


class NodeEndToEnd(unittest.TestCase):
    def test_labels_of_real_clips(self):
        """Replay real clips of four categories at once into the node (UDP and ZeroMQ PUSH): the
        most frequent label of each clip's labelled updates is its category."""
        node = NodeProcess()
        sub = subscriber(node.pub, "--duration", "25")
        self.assertIsNotNone(wait_for_line(sub.stderr, "receiving from", 10), "the subscriber never connected")
        clips = {"punch": "punch/144_13.bvh", "run": "run/09_02.bvh", "salsa": "salsa/60_03.bvh",
                 "walk": "walk/35_01.amc", "indian": "indian/94_07.bvh"}
        udp = [os.path.join(CMU, clips[c]) for c in ("punch", "run", "walk")]
        ids = ["punch", "run", "walk"]
        r1 = subprocess.Popen([KINESPEC, "replay", *udp, *sum([["--id", i] for i in ids], []), "--udp",
                               f"127.0.0.1:{node.udp}", "--speed", "3", "--quiet"])
        r2 = subprocess.Popen([KINESPEC, "replay", os.path.join(CMU, clips["salsa"]), "--rate-hz", "60", "--id", "salsa",
                               "--zmq", node.pull, "--speed", "3", "--quiet"])
        self.assertEqual(r1.wait(timeout=60), 0)
        self.assertEqual(r2.wait(timeout=60), 0)
        code, took, err = node.stop()  # (what the node has received is analysed before it stops)
        sub.send_signal(signal.SIGINT)  # (it shows what has arrived before it stops)
        out, _ = sub.communicate(timeout=10)
        self.assertEqual(code, 0, err)
        labels = collections.defaultdict(collections.Counter)
        ended = set()
        for line in out.splitlines():
            u = json.loads(line)
            for k in ("stream_id", "seq", "label", "q1", "qc", "window_fill", "latency_us"):
                self.assertIn(k, u)
            if u["ended"]:
                ended.add(u["stream_id"])
            elif u["label"]:
                labels[u["stream_id"]][u["label"]] += 1
        report = {k: v.most_common(3) for k, v in labels.items()}
        print(report, file=sys.stderr)
        for cat in ("punch", "run", "walk", "salsa"):
            self.assertEqual(labels[cat].most_common(1)[0][0], cat, report)
        self.assertEqual(ended, {"punch", "run", "walk", "salsa"})

    def test_shutdown_is_clean_and_fast(self):
        """SIGINT: exit 0 within 1 s, an 'ended' update for every stream, the Python client sees it."""
        node = NodeProcess()
        client = subprocess.Popen(["/usr/bin/python3", os.path.join(HERE, "..", "tools", "python_subscriber.py"),
                                   "--endpoint", node.pub, "--proto-dir", PROTO, "--seconds", "20"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.assertIsNotNone(wait_for_line(client.stderr, "receiving from", 10), "the Python client never connected")
        rp = subprocess.Popen([KINESPEC, "replay", os.path.join(HERE, "..", "replay_data", "rehearsal.kspec"),
                               "--udp", f"127.0.0.1:{node.udp}", "--loop", "--quiet"])
        lines = PipeLines(client.stdout)
        live = lambda ls: [l for l in ls if " ended " not in l]
        labelled = lambda ls: [l for l in live(ls) if len(l.split()) > 2 and l.split()[2] != "-"]
        # the stop comes while the streams are labelled
        lines.wait(lambda ls: len(live(ls)) > 300 and len(labelled(ls)) > 100, 30)
        code, took, err = node.stop()
        rp.send_signal(signal.SIGINT)
        rp.wait(timeout=10)
        ended = lambda ls: {l.split()[0] for l in ls if " ended shutdown" in l}
        lines.wait(lambda ls: len(ended(ls)) == 3, 10)
        client.send_signal(signal.SIGINT)
        out = "\n".join(lines.rest())
        cerr = client.stderr.read()
        client.wait(timeout=10)
        client.stdout.close()
        client.stderr.close()
        self.assertEqual(code, 0, err)
        self.assertLess(took, 1.0)
        self.assertEqual(ended(lines.lines), {"dancer_a", "boxer_b", "walker_c"}, out[-2000:] + cerr)
        self.assertGreater(len(live(out.splitlines())), 300)
        self.assertGreater(len(labelled(out.splitlines())), 100)

    def test_a_skeleton_unlike_the_models_is_named_once(self):
        """The node compares each stream's skeleton at its first frame with the model's training
        skeletons: bandai-1's skeleton mapped as `kinespec profile` finds it passes, the same clip
        with its elbows on the hand joints (forearms of no length) gets one warning naming the
        stream and the segments, and is still analysed."""
        clip = os.path.join(BANDAI, "data", "dataset-1_walk_happy_001.bvh")
        r = subprocess.run([KINESPEC, "profile", clip], capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 0, r.stderr)
        roles = [l.partition("#")[0].strip() for l in r.stdout.splitlines()]
        wrong = [l.replace("LowerArm_", "Hand_") if l.endswith("elbow") or "_elbow " in l else l for l in roles if l]
        self.assertIn("left_elbow Hand_L", wrong)
        with tempfile.TemporaryDirectory() as d:
            profile = os.path.join(d, "wrong.txt")
            with open(profile, "w") as f:
                f.write("\n".join(wrong) + "\n")
            node = NodeProcess()
            for ident, extra in (("mapped", []), ("elbows_on_hands", ["--profile", profile])):
                r = subprocess.run([KINESPEC, "replay", clip, "--id", ident, "--udp", f"127.0.0.1:{node.udp}",
                                    "--speed", "4", "--quiet", *extra], capture_output=True, text=True, timeout=60)
                self.assertEqual(r.returncode, 0, r.stderr)
            seen = wait_for_line(node.proc.stderr, "stream elbows_on_hands: skeleton unlike the model's", 10)
            code, _, err = node.stop()
        self.assertEqual(code, 0, err)
        self.assertIsNotNone(seen, err)
        log = "".join(seen) + err
        self.assertEqual(log.count("skeleton unlike"), 1, log)
        self.assertIn("left forearm 0.00 of the body height", log)
        self.assertIn("check its profile with `kinespec profile`", log)
        self.assertIn("stream elbows_on_hands ended", log)

    def test_bad_options_and_model(self):
        r = subprocess.run([KINESPEC, "node", "--cutoff-hz", "4", "--duration", "0.1", "--udp", "127.0.0.1:0",
                            "--pub", "tcp://127.0.0.1:0"], capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 1)
        self.assertIn("cutoff_hz is 4 here but 6 in the model", r.stderr)
        with tempfile.TemporaryDirectory() as d:
            bad = os.path.join(d, "m.json")
            with open(bad, "w") as f:
                f.write('{"format": "kinespec-model/1", "settings": {}}')
            r = subprocess.run([KINESPEC, "node", "--model", bad, "--duration", "0.1"], capture_output=True, text=True, timeout=30)
            self.assertEqual(r.returncode, 1)
            self.assertIn("m.json", r.stderr)
            cfg = os.path.join(d, "node.conf")
            with open(cfg, "w") as f:
                f.write("# node settings\nudp = 127.0.0.1:0\npub = tcp://127.0.0.1:0\nduration = 0.2\nbogus-option = 3\n")
            r = subprocess.run([KINESPEC, "node", "--config", cfg], capture_output=True, text=True, timeout=30)
            self.assertEqual(r.returncode, 2)
            self.assertIn("--bogus-option", r.stderr)
            with open(cfg, "w") as f:
                f.write("udp = 127.0.0.1:0\npub = tcp://127.0.0.1:0\nduration = 0.2\nlog-level = warn\n")
            r = subprocess.run([KINESPEC, "node", "--config", cfg], capture_output=True, text=True, timeout=30)
            self.assertEqual(r.returncode, 0, r.stderr)
        r = subprocess.run([KINESPEC, "node", "--help"], capture_output=True, text=True, timeout=30)
        for opt in ("--udp", "--zmq-sub", "--zmq-pull", "--pub", "--model", "--window-s", "--hop", "--config",
                    "--stream-timeout-s", "--max-streams", "--log-level"):
            self.assertIn(opt, r.stdout)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    PROTO = sys.argv.pop(1)
    if not os.path.isdir(CMU):
        sys.exit(f"CMU clips not found at {CMU}; set KINESPEC_CMU_DIR")
    unittest.main(verbosity=2)
