#!/usr/bin/python3
"""Teaching the room live, in a real browser: node (--control, --teach) + `kinespec dashboard
--control` + replays of another studio's takes (../shared/bandai-1, KINESPEC_BANDAI_DIR), the
page driven in Debian's headless Chromium (tests/browser/teach_check.js) by clicking and a key.
Two movements the shipped model does not know (walk, bow) are taught from three styles each (a 7 s example each); the
node switches to the model trained from them without a restart; then performances in styles
never taught are labelled with the taught labels. Also: the session folder holds the exact
frames and ranges (kinespec train reads it to the same model), the plane shows the taught
centroids, the timeline draws bands, and roll back returns to the shipped model.

usage: /usr/bin/python3 tests/teach_test.py KINESPEC SCREENSHOT.png
"""
import collections
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import free_port, interrupt  # noqa: E402
from few_shot_test import FEW_SHOT  # noqa: E402

KINESPEC = None
SHOT = None
HERE = os.path.dirname(os.path.abspath(__file__))
BROWSER_DIR = os.path.join(HERE, "browser")
BANDAI = os.environ.get("KINESPEC_BANDAI_DIR",
                        os.path.join(HERE, "..", "..", "shared", "bandai-1"))


def take(content, style):
    return os.path.join(BANDAI, "data", f"dataset-1_{content}_{style}_001.bvh")


def start(*args):
    return subprocess.Popen([KINESPEC, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def replay(udp, pairs):
    """One looping replay: (stream id, file) pairs."""
    args = ["replay", "--udp", f"127.0.0.1:{udp}", "--loop", "--quiet"]
    for sid, _ in pairs:
        args += ["--id", sid]
    return start(*args, *[f for _, f in pairs])


class TeachInTheBrowser(unittest.TestCase):
    def test_teach_two_movements_by_clicking(self):
        if not shutil.which("node") or not os.path.isdir(os.path.join(BROWSER_DIR, "node_modules")):
            self.fail("node and tests/browser/node_modules are needed (scripts/setup.sh installs them)")
        if not os.path.isdir(os.path.join(BANDAI, "data")):
            self.fail(f"{BANDAI}/data not found (set KINESPEC_BANDAI_DIR)")
        tmp = tempfile.mkdtemp(prefix="kinespec-teach-")
        room = os.path.join(tmp, "room")
        udp = free_port(socket.SOCK_DGRAM)
        pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        control = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        port = free_port(socket.SOCK_STREAM)
        node = start("node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--control", control,
                     "--teach", room, "--stream-timeout-s", "1.5", "--print-endpoints")
        self.assertTrue(node.stdout.readline().startswith("udp "))
        dash = start("dashboard", "--node", pub, "--control", control, "--http", f"127.0.0.1:{port}")
        self.assertIn(f"http://127.0.0.1:{port}/", dash.stdout.readline())
        teach_url = dash.stdout.readline().split()  # the page may teach only at this address
        self.assertEqual(teach_url[0], "teach")
        self.assertRegex(teach_url[1], rf"^http://127\.0\.0\.1:{port}/#teach=[0-9a-f]{{32}}$")
        # the room: three performers walk, three bow, in three styles
        teachers = replay(udp, [("ann", take("walk", "normal")), ("ben", take("bow", "normal")),
                                ("cat", take("walk", "active")), ("dan", take("bow", "active")),
                                ("eli", take("walk", "giant")), ("fin", take("bow", "giant"))])
        plan = {"rounds": [[{"stream": "ann", "label": "walk"}, {"stream": "ben", "label": "bow"}],
                           [{"stream": "cat", "label": "walk"}, {"stream": "dan", "label": "bow"}],
                           [{"stream": "eli", "label": "walk"}, {"stream": "fin", "label": "bow"}]],
                "hold_s": 7, "watch": ["eve", "fay", "gus", "hal"], "watch_s": 12}
        with open(os.path.join(tmp, "plan.json"), "w") as f:
            json.dump(plan, f)
        check = subprocess.Popen(["node", "teach_check.js", teach_url[1], SHOT,
                                  os.path.join(tmp, "plan.json")],
                                 cwd=BROWSER_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        learners = None
        try:
            deadline = time.monotonic() + 120
            taught = False
            while time.monotonic() < deadline and check.poll() is None:
                line = check.stderr.readline()
                if line.strip() == "TAUGHT":
                    taught = True
                    break
            if taught:
                interrupt(teachers)
                # performances in styles never taught
                learners = replay(udp, [("eve", take("walk", "happy")), ("fay", take("bow", "happy")),
                                        ("gus", take("walk", "tired")), ("hal", take("bow", "proud"))])
            out, err = check.communicate(timeout=120)
            # options the node cannot train with are refused before it starts, naming them
            refused = subprocess.run([KINESPEC, "model", "train", "--node", control, "--embedding",
                                      "features,joint_speed", "--part-weights", "travel=2"],
                                     capture_output=True, text=True, timeout=30)
        finally:
            for p in (learners, teachers, dash):
                if p:
                    interrupt(p)
            node_out, node_err = interrupt(node)
        self.assertEqual(check.returncode, 0, err + node_err[-3000:])
        self.assertEqual(refused.returncode, 1, refused.stdout + refused.stderr)
        self.assertIn("part_weights weighs travel", refused.stderr)
        r = json.loads(out)
        print("\nbrowser saw:", json.dumps({k: v for k, v in r.items() if k != "labels"}), file=sys.stderr)
        self.assertEqual(r["errors"], [])
        self.assertTrue(r["watcher_teach_hidden"])  # a page without the token only watches
        self.assertIn("walk", r["kept"])
        self.assertIn("3 examples", r["kept"])
        self.assertRegex(r["trained"], r"labelling with taught-1:[0-9a-f]{16} \(from 6 examples")
        self.assertIn("before: cmu_default", r["status_after_train"])
        self.assertEqual(sorted(r["plane_categories"]), ["bow", "walk"])
        # Each performance is labelled mostly with its movement, seldom with the other, and the
        # four together in 3 of 4 samples at least. (With the shape parts and each pass of a looping
        # clip a session of its own: 100% of every performance in 3 runs. With the shape parts and
        # the loop's seam analysed as movement, the proud bow was 26% walk: the windows over each
        # seam. Before the shape parts: 62-100% per performance in 5 runs, the rest `unknown`.)
        expected = {"eve": "walk", "fay": "bow", "gus": "walk", "hal": "bow"}
        right = total = 0
        for sid, want in expected.items():
            seen = collections.Counter(r["labels"][sid])
            print(f"{sid} ({want}): {dict(seen)}", file=sys.stderr)
            self.assertGreater(sum(seen.values()), 20, sid)
            self.assertGreater(seen[want] / sum(seen.values()), 0.5, (sid, dict(seen)))
            self.assertFalse(set(seen) - {"walk", "bow", "still", "unknown"}, (sid, dict(seen)))
            other = "bow" if want == "walk" else "walk"
            self.assertLess(seen[other] / sum(seen.values()), 0.25, (sid, dict(seen)))
            right += seen[want]
            total += sum(seen.values())
        self.assertGreater(right / total, 0.75)
        self.assertTrue(all(b >= 1 for b in r["bands"]), r["bands"])
        self.assertIn("labelling with cmu_default", r["rolled_back"])
        self.assertIn("labelling with model taught-1:", node_err)

        # the session folder: one recording and its ranges (4 examples of about hold_s each)
        files = sorted(os.listdir(room))
        kspec = [f for f in files if f.endswith(".kspec")]
        self.assertEqual(len(kspec), 1, files)
        self.assertIn("taught-1.json", files)
        with open(os.path.join(room, kspec[0][:-len(".kspec")] + ".ranges.tsv")) as f:
            lines = [l.rstrip("\n").split("\t") for l in f][1:]
        self.assertEqual(sorted((l[0], l[3]) for l in lines),
                         [("ann", "walk"), ("ben", "bow"), ("cat", "walk"), ("dan", "bow"), ("eli", "walk"),
                          ("fin", "bow")])
        for l in lines:
            self.assertGreater(float(l[2]) - float(l[1]), plan["hold_s"] - 0.5, l)
        # kinespec train reads the folder to the same model as the node's (same options)
        again = os.path.join(tmp, "again.json")
        t = subprocess.run([KINESPEC, "train", room, "-o", again, *FEW_SHOT],
                           capture_output=True, text=True, timeout=120)
        self.assertEqual(t.returncode, 0, t.stderr)
        with open(again) as f, open(os.path.join(room, "taught-1.json")) as g:
            a, b = json.load(f), json.load(g)
        self.assertEqual(a["classifier"]["categories"], b["classifier"]["categories"])
        for x, y in zip(a["classifier"]["centroids"], b["classifier"]["centroids"]):
            for u, v in zip(x, y):
                self.assertAlmostEqual(u, v, delta=1e-9 * max(1.0, abs(v)))
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    KINESPEC = os.path.abspath(sys.argv.pop(1))
    SHOT = os.path.abspath(sys.argv.pop(1))
    unittest.main()
