#!/usr/bin/python3
"""How long a node takes to train a model from examples taught live (issue 19: <= 2 s for 20).

A node with --control and --teach; N CMU clips replayed as N performers, each at --rate-hz
(default 120: the clips' own rates are 30-60 Hz, a capture system's are 100-240, and the cost is
per frame); every performer gets ROUNDS examples of HOLD_S seconds, each labelled with
its clip's category (kinespec model example / stop); then `kinespec model train`, REPEAT times,
and the node's own figure for each (train_s: reading the session folder, streaming every
example through the pipeline, fitting, calibrating the unknown radius, saving, loading). Also
the node's frames lost while it trains (the training thread runs at nice 10).

usage: /usr/bin/python3 bench/teach_time.py KINESPEC [--performers 10] [--rounds 2] [--hold-s 6]
       [--repeat 5] [--rate-hz 120] [--cmu DIR]
"""
import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from loopback import CMU, free_port  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("kinespec")
    ap.add_argument("--performers", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--hold-s", type=float, default=6)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rate-hz", type=float, default=120)
    ap.add_argument("--cmu", default=CMU)
    a = ap.parse_args()
    firsts, seconds = [], []  # a clip of every category first, then second clips
    for cat in ("walk", "run", "punch", "modern", "salsa", "indian", "charleston"):
        d = os.path.join(a.cmu, cat)
        fs = [(cat, os.path.join(d, f)) for f in sorted(os.listdir(d)) if f.endswith(".bvh")]
        firsts += fs[:1]
        seconds += fs[1:2]
    clips = (firsts + seconds)[:a.performers]
    tmp = tempfile.mkdtemp(prefix="kinespec-teach-bench-")
    udp = free_port(socket.SOCK_DGRAM)
    pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    control = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    node = subprocess.Popen([a.kinespec, "node", "--udp", f"127.0.0.1:{udp}", "--pub", pub,
                             "--control", control, "--teach", os.path.join(tmp, "room")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1)
    ids = [f"p{k}" for k in range(len(clips))]
    rargs = [a.kinespec, "replay", "--udp", f"127.0.0.1:{udp}", "--loop", "--quiet",
             "--rate-hz", str(a.rate_hz)]
    for i in ids:
        rargs += ["--id", i]
    replay = subprocess.Popen(rargs + [f for _, f in clips], stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    def model(*args, timeout=70):
        r = subprocess.run([a.kinespec, "model", *args, "--node", control, "--json"],
                           capture_output=True, text=True, timeout=timeout)
        if r.returncode:
            raise SystemExit(f"kinespec model {' '.join(args)}: {r.stderr}")
        return json.loads(r.stdout) if r.stdout.startswith("{") else r.stdout

    try:
        time.sleep(2)
        for _ in range(a.rounds):
            for i, (cat, _) in zip(ids, clips):
                model("example", i, cat)
            time.sleep(a.hold_s)
            for i in ids:
                model("stop", i)
        times = []
        for _ in range(a.repeat):
            r = model("train")
            times.append(r["train_s"])
        examples = r["examples"]
    finally:
        replay.terminate()
        replay.wait()
        node.send_signal(2)
        _, err = node.communicate(timeout=20)
    lost = [l for l in err.splitlines() if "stopped;" in l]
    times.sort()
    print(f"{examples} examples of {a.hold_s:g} s at {a.rate_hz:g} Hz ({len(clips)} performers, "
          f"{a.rounds} rounds): "
          f"train_s median {times[len(times) // 2]:.3f}, min {times[0]:.3f}, max {times[-1]:.3f} "
          f"({a.repeat} trainings)")
    print(lost[-1] if lost else err[-500:])


if __name__ == "__main__":
    main()
