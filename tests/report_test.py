#!/usr/bin/python3
"""kinespec report against the live node it summarises: a node run with --record labels two
CMU clips replayed over loopback while `kinespec subscribe --json` keeps every update it
publishes; `kinespec report` of that recording must give, per performer and label, exactly the
node's count of labelled updates, the mean and standard deviation of the q1 and qc the node
published with them (1e-9), and the same sequence of label stretches. The timeline is valid SVG
with one band per stretch; a recording without its descriptions is reported as such, not as
nothing.

usage: /usr/bin/python3 tests/report_test.py KINESPEC
"""
import collections
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import unittest
import xml.etree.ElementTree as ET

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import kspec_file  # noqa: E402
from loopback import CMU, free_port, interrupt, wait_for_line  # noqa: E402

KINESPEC = None


def stats(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    m = sum(xs) / len(xs)
    return m, math.sqrt(max(0.0, sum(x * x for x in xs) / len(xs) - m * m))


class Report(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="kinespec-report-")

    def tearDown(self):
        shutil.rmtree(self.tmp, ignore_errors=True)

    def record_a_rehearsal(self):
        rec = os.path.join(self.tmp, "rehearsal.kspec")
        udp = free_port(socket.SOCK_DGRAM)
        pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        node = subprocess.Popen([KINESPEC, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--record", rec,
                                 "--print-endpoints"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.assertTrue(node.stdout.readline().startswith("udp "))
        sub = subprocess.Popen([KINESPEC, "subscribe", pub, "--json"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        # a subscriber misses what is published before ZeroMQ has connected it: a clip replayed
        # first, until its updates arrive, proves the subscription live for the two that follow
        warm = subprocess.run([KINESPEC, "replay", os.path.join(CMU, "walk", "35_02.bvh"), "--udp",
                               f"127.0.0.1:{udp}", "--id", "warm-up", "--quiet"], capture_output=True, timeout=60)
        self.assertEqual(warm.returncode, 0, warm.stderr)
        self.assertIsNotNone(wait_for_line(sub.stdout, '"stream_id":"warm-up"', 30), "no update reached subscribe")
        r = subprocess.run([KINESPEC, "replay", os.path.join(CMU, "modern", sorted(os.listdir(os.path.join(CMU, "modern")))[0]),
                            os.path.join(CMU, "punch", sorted(os.listdir(os.path.join(CMU, "punch")))[0]),
                            "--id", "ann", "--id", "ben", "--udp", f"127.0.0.1:{udp}", "--quiet"],
                           capture_output=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        _, node_err = interrupt(node)  # every stream ends; the recording is synced
        self.assertIn("stopped;", node_err)
        out, _ = interrupt(sub)
        updates = collections.defaultdict(list)
        for line in out.splitlines():
            if line.startswith("{"):
                u = json.loads(line)
                if not u["ended"] and u["label"]:
                    updates[u["stream_id"]].append(u)
        return rec, updates

    def test_report_equals_what_the_node_published(self):
        rec, updates = self.record_a_rehearsal()
        out = os.path.join(self.tmp, "report")
        r = subprocess.run([KINESPEC, "report", rec, "-o", out], capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(os.path.join(out, "report.json")) as f:
            rep = json.load(f)
        self.assertEqual(rep["problems"], [])
        by_stream = {p["stream"]: p for p in rep["performers"]}
        self.assertEqual(set(by_stream), {"warm-up", "ann", "ben"})
        for sid in ("ann", "ben"):
            p, ups = by_stream[sid], updates[sid]
            self.assertGreater(len(ups), 100, sid)
            self.assertEqual(p["updates"], len(ups), sid)
            live = collections.defaultdict(list)
            for u in ups:
                live[u["label"]].append(u)
            self.assertEqual({l["label"]: l["updates"] for l in p["labels"]},
                             {k: len(v) for k, v in live.items()}, sid)
            for l in p["labels"]:
                for f in ("q1", "qc"):
                    m, sd = stats([u[f] for u in live[l["label"]]])
                    self.assertAlmostEqual(l[f + "_mean"], m, delta=1e-9 * max(1, abs(m)))
                    self.assertAlmostEqual(l[f + "_sd"], sd, delta=1e-6 * max(1, sd))
            stretches = [u["label"] for k, u in enumerate(ups) if k == 0 or ups[k - 1]["label"] != u["label"]]
            self.assertEqual([s["label"] for s in p["spans"]], stretches, sid)
        # seconds: updates x hop / rate (120 Hz clips, hop 1)
        self.assertAlmostEqual(sum(l["seconds"] for l in by_stream["ann"]["labels"]),
                               by_stream["ann"]["updates"] / 120, delta=1e-6)
        # the figure: one band per stretch, each a <rect> with a <title>; the page names both
        svg = ET.parse(os.path.join(out, "timeline.svg")).getroot()
        titled = [e for e in svg.iter("{http://www.w3.org/2000/svg}rect")
                  if e.find("{http://www.w3.org/2000/svg}title") is not None]
        self.assertEqual(len(titled), sum(len(p["spans"]) for p in rep["performers"]))
        with open(os.path.join(out, "report.md")) as f:
            md = f.read()
        self.assertIn("## ann (session", md)
        self.assertIn("| label | time (s) | share | q1 level | q1 spread | qc level | qc spread |", md)
        self.assertIn("![labels over time](timeline.svg)", md)

        # the same recording without its descriptions: each session is named as not labelled
        with open(rec, "rb") as f:
            data = f.read()
        recs, _ = kspec_file.records(data)
        bare = os.path.join(self.tmp, "bare.kspec")
        with open(bare, "wb") as f:
            f.write(kspec_file.MAGIC_V2)
            for start, end, payload in recs:
                env = kspec_file.envelope_bytes(payload)
                if env[:1] != b"\x0a":  # a frame (field 2), not a description (field 1)
                    f.write(data[start:end])
        r = subprocess.run([KINESPEC, "report", bare, "-o", os.path.join(self.tmp, "bare")],
                           capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("stream ann (session", r.stderr)
        self.assertIn("no description recorded: not labelled", r.stderr)
        with open(os.path.join(self.tmp, "bare", "report.md")) as f:
            self.assertIn("## Not reported", f.read())
        r = subprocess.run([KINESPEC, "report", os.path.join(self.tmp, "report", "report.md"), "-o", out],
                           capture_output=True, text=True, timeout=30)
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("report.md", r.stderr)


if __name__ == "__main__":
    KINESPEC = os.path.abspath(sys.argv.pop(1))
    unittest.main()
