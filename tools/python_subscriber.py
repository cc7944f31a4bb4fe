#!/usr/bin/python3
"""A kinespec client in Python: subscribes to a node and prints each performer's label.

Uses Debian's python3-zmq and python3-protobuf and the module generated from proto/
(kinespec_pb2.py), found with --proto-dir, else beside this script (as `cmake --install` puts
them: PREFIX/share/kinespec/python/), else in the build tree (build/python/):

    /usr/bin/python3 python_subscriber.py [--endpoint tcp://127.0.0.1:45455] [--stream PREFIX]
        [--count N] [--seconds S] [--proto-dir DIR]

Prints one line per update: `stream_id seq label q1 qc fill confidence`, and
`stream_id ended REASON`.
"""
import argparse
import math
import os
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--endpoint", default="tcp://127.0.0.1:45455")
    ap.add_argument("--stream", default="", help="stream id prefix")
    ap.add_argument("--proto-dir", default="", help="where kinespec_pb2.py is")
    ap.add_argument("--count", type=int, default=0, help="exit after N updates (0: never)")
    ap.add_argument("--seconds", type=float, default=0, help="exit after S seconds (0: never)")
    args = ap.parse_args()
    here = os.path.dirname(os.path.abspath(__file__))
    for d in [args.proto_dir] if args.proto_dir else [here, os.path.join(here, "..", "build", "python")]:
        if os.path.exists(os.path.join(d, "kinespec_pb2.py")):
            sys.path.insert(0, d)
            break
    else:
        sys.exit("python_subscriber.py: kinespec_pb2.py not found (--proto-dir DIR; the build makes "
                 "build/python/kinespec_pb2.py, cmake --install puts it beside this script)")
    import zmq
    import kinespec_pb2 as pb

    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt_string(zmq.SUBSCRIBE, "f/" + args.stream)
    sub.setsockopt_string(zmq.SUBSCRIBE, "status")  # the node's heartbeat: we are connected
    sub.connect(args.endpoint)
    poller = zmq.Poller()
    poller.register(sub, zmq.POLLIN)
    import time
    end = time.monotonic() + args.seconds if args.seconds > 0 else math.inf
    n = 0
    connected = False
    while time.monotonic() < end and (args.count == 0 or n < args.count):
        if not poller.poll(timeout=100):
            continue
        topic, body = sub.recv_multipart()
        if topic == b"status":
            if not connected:
                print(f"python_subscriber.py: receiving from {args.endpoint}", file=sys.stderr, flush=True)
                connected = True
            continue
        u = pb.FeatureUpdate()
        u.ParseFromString(body)
        n += 1
        if u.ended:
            print(f"{u.stream_id} ended {u.end_reason}", flush=True)
        else:
            print(f"{u.stream_id} {u.sequence} {u.label or '-'} {u.q1:.4f} {u.qc:.4f} {u.window_fill:.2f} "
                  f"{u.confidence:.2f}", flush=True)
    sub.close(linger=0)
    ctx.term()


if __name__ == "__main__":
    main()
