#!/usr/bin/python3
"""A kinespec client in Python: subscribes to a node and prints each performer's label.

Uses Debian's python3-zmq and python3-protobuf and the module generated from proto/ by the
build (build/python/kinespec_pb2.py):

    /usr/bin/python3 tools/python_subscriber.py --proto-dir build/python \
        [--endpoint tcp://127.0.0.1:45455] [--stream PREFIX] [--count N] [--seconds S]

Prints one line per update: `stream_id seq label q1 qc fill confidence`, and
`stream_id ended REASON`.
"""
import argparse
import math
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--endpoint", default="tcp://127.0.0.1:45455")
    ap.add_argument("--stream", default="", help="stream id prefix")
    ap.add_argument("--proto-dir", default="build/python", help="where kinespec_pb2.py is")
    ap.add_argument("--count", type=int, default=0, help="exit after N updates (0: never)")
    ap.add_argument("--seconds", type=float, default=0, help="exit after S seconds (0: never)")
    args = ap.parse_args()
    sys.path.insert(0, args.proto_dir)
    import zmq
    import kinespec_pb2 as pb

    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt_string(zmq.SUBSCRIBE, "f/" + args.stream)
    sub.connect(args.endpoint)
    poller = zmq.Poller()
    poller.register(sub, zmq.POLLIN)
    import time
    end = time.monotonic() + args.seconds if args.seconds > 0 else math.inf
    n = 0
    while time.monotonic() < end and (args.count == 0 or n < args.count):
        if not poller.poll(timeout=100):
            continue
        topic, body = sub.recv_multipart()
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
