#!/usr/bin/python3
"""`cmake --install` into a temporary prefix, then the installed program run from elsewhere:
it finds its model and the dashboard's page under PREFIX/share/kinespec (not the source tree),
a node started from it serves, and the installed Python client finds its generated module
beside itself and prints a live update.

usage: /usr/bin/python3 tests/install_test.py BUILD_DIR
"""
import os
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import free_port, wait_for_line  # noqa: E402

BUILD = None
HERE = os.path.dirname(os.path.abspath(__file__))


class Install(unittest.TestCase):
    def test_installed_tree_runs_from_anywhere(self):
        with tempfile.TemporaryDirectory() as prefix, tempfile.TemporaryDirectory() as elsewhere:
            r = subprocess.run(["cmake", "--install", BUILD, "--prefix", prefix], capture_output=True, text=True,
                               timeout=120)
            self.assertEqual(r.returncode, 0, r.stderr)
            share = os.path.join(prefix, "share", "kinespec")
            for f in ("models/cmu_default.json", "dashboard/index.html", "dashboard/vendor/uplot/uPlot.iife.min.js",
                      "dashboard/vendor/uplot/LICENSE", "proto/kinespec.proto", "python/python_subscriber.py",
                      "python/kinespec_pb2.py", "systemd/kinespec-node.service", "study_plots.py"):
                self.assertTrue(os.path.isfile(os.path.join(share, f)), f)
            k = os.path.join(prefix, "bin", "kinespec")
            node_help = subprocess.run([k, "node", "--help"], capture_output=True, text=True, cwd=elsewhere).stdout
            self.assertIn(os.path.join(share, "models", "cmu_default.json"), node_help)
            dash_help = subprocess.run([k, "dashboard", "--help"], capture_output=True, text=True, cwd=elsewhere).stdout
            self.assertIn(os.path.join(share, "dashboard"), dash_help)
            udp = free_port(socket.SOCK_DGRAM)
            pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
            node = subprocess.Popen([k, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--duration", "12"],
                                    cwd=elsewhere, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            client = subprocess.Popen(["/usr/bin/python3", os.path.join(share, "python", "python_subscriber.py"),
                                       "--endpoint", pub, "--count", "5", "--seconds", "10"],
                                      cwd=elsewhere, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.assertIsNotNone(wait_for_line(client.stderr, "receiving from", 10), "the client never connected")
            rp = subprocess.run([k, "replay", os.path.join(HERE, "..", "replay_data", "rehearsal.kspec"),
                                 "--udp", f"127.0.0.1:{udp}", "--speed", "4", "--quiet"], cwd=elsewhere,
                                capture_output=True, text=True, timeout=60)
            out, err = client.communicate(timeout=20)
            node.terminate()
            node.communicate(timeout=10)
            self.assertEqual(rp.returncode, 0, rp.stderr)
            self.assertEqual(client.returncode, 0, err)
            self.assertEqual(len(out.splitlines()), 5, out + err)


if __name__ == "__main__":
    BUILD = sys.argv.pop(1)
    unittest.main(verbosity=2)
