#!/usr/bin/python3
"""Load figures of `kinespec bridge qtm|natnet`: a QTM RT server (tests/qtm_sim.py) or a NatNet
server (tests/natnet_sim.py) streams SKELETONS copies of a generated clip at RATE Hz into the
bridge, which sends to a node over loopback UDP.
Prints the frames the server streamed, the bridge sent and the node took, and the latency the
bridge adds to each frame (its packet's arrival to the frame sent): over the whole run, and the
worst per-second p99 and max of its status lines.

usage: /usr/bin/python3 bench/bridge_load.py KINESPEC PROTO_DIR [--system qtm|natnet]
                                             [--skeletons 20] [--rate 240] [--seconds 20]
"""
import argparse
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))
from loopback import free_port, wait_for_line  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("kinespec")
    ap.add_argument("proto")
    ap.add_argument("--system", choices=("qtm", "natnet"), default="qtm")
    ap.add_argument("--skeletons", type=int, default=20)
    ap.add_argument("--rate", type=float, default=240)
    ap.add_argument("--seconds", type=float, default=20)
    a = ap.parse_args()
    K = a.kinespec
    with tempfile.TemporaryDirectory() as d:
        clip = os.path.join(d, "dancer.bvh")
        subprocess.run([K, "generate", "--style", "walk", "--duration", str(a.seconds), "--rate-hz", str(a.rate),
                        "-o", clip], check=True)
        rec = os.path.join(d, "clip.kspec")
        port = free_port()
        r = subprocess.Popen([K, "record", "--udp", f"127.0.0.1:{port}", "-o", rec], stderr=subprocess.PIPE, text=True)
        assert wait_for_line(r.stderr, "recording on", 10)
        subprocess.run([K, "replay", clip, "--udp", f"127.0.0.1:{port}", "--speed", "20", "--quiet"], check=True)
        time.sleep(0.3)
        r.send_signal(signal.SIGINT)
        r.communicate(timeout=20)
        udp = free_port()
        pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        node = subprocess.Popen([K, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--print-endpoints"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        [node.stdout.readline() for _ in range(2)]
        sim = subprocess.Popen(["/usr/bin/python3", os.path.join(HERE, "..", "tests", f"{a.system}_sim.py"), rec,
                                a.proto, "--copies", str(a.skeletons)], stdout=subprocess.PIPE, text=True)
        sport = int(sim.stdout.readline().split()[1])
        t0 = time.monotonic()
        where = (["qtm", "--host", "127.0.0.1", "--port", str(sport)] if a.system == "qtm" else
                 ["natnet", "--server", "127.0.0.1", "--command-port", str(sport), "--data-port", str(free_port()),
                  "--unicast", "--rate-hz", str(a.rate)])
        br = subprocess.Popen([K, "bridge", *where, "--udp", f"127.0.0.1:{udp}", "--duration", str(a.seconds + 3)],
                              stderr=subprocess.PIPE, text=True)
        _, berr = br.communicate(timeout=a.seconds + 30)
        took = time.monotonic() - t0
        sim.send_signal(signal.SIGTERM)
        sim.wait(timeout=10)
        node.send_signal(signal.SIGINT)
        _, nerr = node.communicate(timeout=20)
    frames = int(a.seconds * a.rate) * a.skeletons
    lines = [l for l in berr.splitlines() if "latency p50" in l]
    p50s, p99s, maxs = [], [], []
    for l in lines:
        m = re.search(r"latency p50 (\d+) us p99 (\d+) us max (\d+) us", l)
        if m and int(m.group(3)) > 0:
            p50s.append(int(m.group(1)))
            p99s.append(int(m.group(2)))
            maxs.append(int(m.group(3)))
    sent = int(re.findall(r"(\d+) frames sent", lines[-1])[0]) if lines else 0
    node_in = int(re.search(r"(\d+) frames in", nerr).group(1))
    drops = int(re.search(r"(\d+) dropped", nerr).group(1))
    p50s.sort()
    print(f"bridge {a.system}: {a.skeletons} skeletons x {a.rate:g} Hz for {a.seconds:g} s ({took:.1f} s wall)")
    print(f"  frames: {frames} streamed by the server, {sent} sent by the bridge, {node_in} taken by the node, "
          f"{drops} dropped by the node, {frames - node_in} lost")
    if p50s:
        print(f"  added latency per second: p50 median {p50s[len(p50s) // 2]} us, p99 worst {max(p99s)} us "
              f"(median {sorted(p99s)[len(p99s) // 2]} us), max worst {max(maxs)} us, over {len(p50s)} s")
    run = re.search(r"whole run: p50 (\d+) p99 (\d+) max (\d+)", lines[-1]) if lines else None
    if run:
        print(f"  added latency per frame over the whole run: p50 {run.group(1)} us, p99 {run.group(2)} us, "
              f"max {run.group(3)} us")
    print("  " + lines[-1] if lines else berr[-2000:])


if __name__ == "__main__":
    main()
