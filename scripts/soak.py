#!/usr/bin/python3
"""Soak: the node at 500 performers (bench/load_node) for a given time, with junk datagrams and
a sender that restarts every minute, reporting frames lost, the node's RSS over time and latency
percentiles. Not a ctest (it runs for minutes); figures go in bench/README.md.

usage: /usr/bin/python3 scripts/soak.py [--minutes M] [--performers N] [--junk-per-s J]
                                        [--build DIR] [--clip CLIP]

The restarting sender is `kinespec replay CLIP --loop --id restarter`, killed and started again
(a new process: a new source port and session) every minute while its stream is still open;
the node must take it back within a second or two (a sender that really restarted), which the
report shows as the gap between its last update of one session and the first of the next.
Junk: random bytes, truncated and bit-flipped copies of real datagrams, at J per second.
"""
import argparse
import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def rss_mb(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=20)
    ap.add_argument("--performers", type=int, default=500)
    ap.add_argument("--junk-per-s", type=float, default=200)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--clip", default=os.path.join(os.environ.get("KINESPEC_CMU_DIR", os.path.join(ROOT, "..", "shared", "cmu")),
                                                  "walk", "35_01.amc"))
    a = ap.parse_args()
    kinespec = os.path.join(a.build, "tools", "kinespec")
    load = subprocess.Popen([os.path.join(a.build, "bench", "load_node"), "--kinespec", kinespec, "--performers",
                             str(a.performers), "--seconds", str(a.minutes * 60)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = load.stderr.readline()
    m = re.search(r"node pid (\d+) udp 127.0.0.1:(\d+) pub (\S+)", line)
    assert m, line
    pid, port, pub = int(m.group(1)), int(m.group(2)), m.group(3)
    print(f"soak: node pid {pid}, udp {port}, {a.performers} performers, {a.minutes} min, "
          f"{a.junk_per_s:.0f} junk datagrams/s, a sender restart every 60 s", flush=True)
    stop = threading.Event()

    # the restarting sender's updates: session changes and their gaps
    import zmq
    sys.path.insert(0, os.path.join(a.build, "python"))
    import kinespec_pb2 as pb
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"f/restarter")
    sub.connect(pub)
    gaps, last = [], {"t": None, "session": None}

    def watch():
        while not stop.is_set():
            if sub.poll(100):
                _, body = sub.recv_multipart()
                u = pb.FeatureUpdate()
                u.ParseFromString(body)
                if u.ended:
                    continue
                now = time.monotonic()
                if last["session"] is not None and u.session != last["session"]:
                    gaps.append(now - last["t"])
                last["t"], last["session"] = now, u.session

    def junk():
        real = []
        cap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        cap.bind(("127.0.0.1", 0))
        cap.settimeout(0.5)
        p = subprocess.Popen([kinespec, "replay", a.clip, "--udp", f"127.0.0.1:{cap.getsockname()[1]}", "--quiet",
                              "--speed", "0"])
        try:
            while len(real) < 200:
                real.append(cap.recv(70000))
        except socket.timeout:
            pass
        p.wait()
        cap.close()
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rng = random.Random(7)
        period = 1.0 / a.junk_per_s
        next_t = time.monotonic()
        while not stop.is_set():
            kind = rng.randrange(3)
            if kind == 0 or not real:
                d = rng.randbytes(rng.randrange(1, 1500))
            elif kind == 1:
                r = rng.choice(real)
                d = r[:rng.randrange(1, len(r))]
            else:
                d = bytearray(rng.choice(real))
                for _ in range(rng.randrange(1, 8)):
                    d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
                d = bytes(d)
            out.sendto(d, ("127.0.0.1", port))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))

    def restarts():
        n = 0
        while not stop.is_set():
            p = subprocess.Popen([kinespec, "replay", a.clip, "--udp", f"127.0.0.1:{port}", "--loop", "--quiet",
                                  "--id", "restarter"])
            stop.wait(60)
            p.send_signal(signal.SIGKILL)  # a crash: no goodbye
            p.wait()
            n += 1

    threads = [threading.Thread(target=f, daemon=True) for f in (watch, junk, restarts)]
    for t in threads:
        t.start()
    t0 = time.monotonic()
    rss = []
    next_sample = t0
    while load.poll() is None:
        if time.monotonic() >= next_sample:
            r = rss_mb(pid)
            if r is not None:
                rss.append((time.monotonic() - t0, r))
                print(f"soak: {rss[-1][0] / 60:5.1f} min  node RSS {r:7.1f} MB", flush=True)
            next_sample += 60
        time.sleep(0.5)
    stop.set()
    out, err = load.communicate()
    print(out, end="")
    print("soak: (node drops above include the junk and the restarted sender's refused frames; "
          "'lost' counts only the load's own performers)")
    if rss:
        first = next((r for t, r in rss if t >= 60), rss[0][1])
        print(f"soak: node RSS {min(r for _, r in rss):.1f}..{max(r for _, r in rss):.1f} MB "
              f"(after the first minute {first:.1f} MB, at the end {rss[-1][1]:.1f} MB)")
    if gaps:
        print(f"soak: {len(gaps)} sender restarts taken back; gap between sessions "
              f"{min(gaps):.2f}..{max(gaps):.2f} s")
    else:
        print("soak: no sender restart observed")
    sys.exit(load.returncode)


if __name__ == "__main__":
    main()
