#!/usr/bin/python3
"""Writes the fuzz targets' seed corpora from what kinespec itself makes: two short generated
clips, replayed over loopback UDP and recorded by `kinespec record`.

usage: /usr/bin/python3 tests/fuzz/make_seeds.py KINESPEC OUTDIR
"""
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
import kspec_file  # noqa: E402


def main(kinespec, out):
    for t in ("routing", "peek", "bvh", "asf_amc", "kspec", "qtm", "natnet"):
        os.makedirs(os.path.join(out, t), exist_ok=True)
    with tempfile.TemporaryDirectory() as d:
        clips = []
        for style, seed in (("walk", 1), ("punch", 2)):
            clip = os.path.join(d, f"{style}.bvh")
            subprocess.run([kinespec, "generate", "--style", style, "--duration", "0.25", "--seed", str(seed),
                            "-o", clip], check=True)
            clips.append(clip)
            shutil.copy(clip, os.path.join(out, "bvh", f"{style}.bvh"))
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        rec_path = os.path.join(d, "r.kspec")
        rec = subprocess.Popen([kinespec, "record", "--udp", f"127.0.0.1:{port}", "-o", rec_path],
                               stderr=subprocess.PIPE, text=True)
        assert "recording on" in rec.stderr.readline()
        subprocess.run([kinespec, "replay", *clips, "--udp", f"127.0.0.1:{port}", "--quiet"], check=True)
        rec.send_signal(signal.SIGINT)  # (what it has received is recorded before it stops)
        rec.communicate(timeout=30)
        with open(rec_path, "rb") as f:
            data = f.read()
    recs, tail = kspec_file.records(data)
    assert tail is None and len(recs) > 20, (tail, len(recs))
    stripped = [kspec_file.envelope_bytes(p) for _, _, p in recs]
    with open(os.path.join(out, "kspec", "recording.kspec"), "wb") as f:
        f.write(data[:recs[min(40, len(recs) - 1)][1]])
    for k, e in enumerate(stripped[:24]):
        with open(os.path.join(out, "peek", f"envelope{k:02d}"), "wb") as f:
            f.write(e)
    # routing: the session in the target's framing, one seed from each sender
    for sender in range(3):
        with open(os.path.join(out, "routing", f"session{sender}"), "wb") as f:
            for e in stripped[:60]:
                f.write(struct.pack("<BH", (8 << 2) | sender, len(e)) + e)
    # qtm: what the QTM simulator (tests/qtm_sim.py) sends for the recording: the welcome, the
    # General and Skeleton parameters, the first data packets
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(kinespec)), "..", "python"))
    import qtm_sim
    with tempfile.TemporaryDirectory() as d:
        rec_file = os.path.join(d, "r.kspec")
        with open(rec_file, "wb") as f:
            f.write(data)
        server = qtm_sim.Server(qtm_sim.load(rec_file, sys.path[0]), 2, corrupt=True)
    stream = (qtm_sim.command("QTM RT Interface connected") + qtm_sim.command("Version set to 1.25")
              + qtm_sim.packet(qtm_sim.XML, server.general_xml().encode() + b"\0")
              + qtm_sim.packet(qtm_sim.XML, server.skeleton_xml().encode() + b"\0")
              + b"".join(server.packets[:8]))
    # natnet: what the NatNet simulator (tests/natnet_sim.py) sends: descriptions and frames,
    # each datagram prefixed by its length
    import natnet_sim
    with tempfile.TemporaryDirectory() as d:
        rec_file = os.path.join(d, "r.kspec")
        with open(rec_file, "wb") as f:
            f.write(data)
        nn = natnet_sim.Server(qtm_sim.load(rec_file, sys.path[0]), 2)
    grams = [nn.server_info(), nn.model_def()] + nn.frames[:6]
    with open(os.path.join(out, "natnet", "session"), "wb") as f:
        f.write(b"".join(struct.pack("<H", len(g)) + g for g in grams))
    # and what a real Motive sent (../shared/protocols/natnet-motive, KINESPEC_PROTOCOLS_DIR)
    from loopback import PROTOCOLS
    motive = os.path.join(PROTOCOLS, "natnet-motive")
    if os.path.isdir(motive):
        grams = []
        for name in ("serverinfo_packet_v3.bin", "modeldef_packet_skeleton_v3.bin", "modeldef_packet_v3.bin",
                     "mocapframe_packet_v3.bin", "mocapframe_packet_occluded_v3.bin"):
            with open(os.path.join(motive, name), "rb") as f:
                grams.append(f.read())
        with open(os.path.join(out, "natnet", "motive"), "wb") as f:
            f.write(b"".join(struct.pack("<H", len(g)) + g for g in grams))
    for chunk_byte in (0, 7, 63):
        with open(os.path.join(out, "qtm", f"stream{chunk_byte}"), "wb") as f:
            f.write(bytes([chunk_byte]) + stream)
    for name in os.listdir(os.path.join(HERE, "seeds", "asf_amc")):
        shutil.copy(os.path.join(HERE, "seeds", "asf_amc", name), os.path.join(out, "asf_amc", name))
    print(f"seeds: {len(recs)} records recorded -> {out}", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
