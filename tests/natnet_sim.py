#!/usr/bin/python3
"""A NatNet 3.1 server (OptiTrack Motive 2.x) for tests, written from the NatNet SDK's
documented packet layouts and checked against datagrams a real Motive sent
(../shared/protocols/natnet-motive): it serves the streams of a .kspec recording as Motive
skeletons.

Every message is u16 id | u16 payload bytes | payload, one per UDP datagram. To NAT_CONNECT (0)
it answers NAT_SERVERINFO (1): name[256], application version 2.2.0.0, NatNet version 3.1.0.0,
clock frequency, data port, multicast flag and group. To NAT_REQUEST_MODELDEF (4) it answers
NAT_MODELDEF (5) laid out as Motive's: per stream a skeleton (type 2: name, id, bones, each a
rigid-body description: name SKELETON_JOINT, id = joint + 1, parent id = parent joint + 1 or 0
for the root, offset, marker count 0) and its marker set (type 0), then a rigid body with one
marker (type 1) and the marker set `all`. After the descriptions it streams NAT_FRAMEOFDATA (7)
unicast to the client's address at the recording's rate: frame number, a marker set, no legacy
markers, a rigid body, the skeletons (id, bones: id, x, y, z, qx, qy, qz, qw, error, params; odd
skeletons send bone ids as skeleton id << 16 | bone id), no labeled markers, force plates or
devices, timecode, timestamp (s), three high-resolution timestamps (camera mid-exposure, data
received 1 ms and transmitted 3 ms later, on a 10 MHz clock), params, end tag. Positions are
taken as metres with Y up, as Motive streams them.

--motive-description FILE serves FILE (a captured NAT_MODELDEF datagram of a real Motive, e.g.
modeldef_packet_skeleton_v3.bin) as it is, and streams its skeletons' bones from the first
stream's joints (a CMU skeleton with cgspeed-mb names: Motive's Hip is Hips, LUArm LeftArm, ...).
--reorder-every N swaps two frames every N (one datagram overtaking another on the way);
--back-and-forth sends after every other frame one of 3 s before (numbers that go back and
forth). --copies N serves every stream N times; --corrupt sends, after every 10th frame, a malformed
datagram (a size field that disagrees with its length, a skeleton count the frame cannot hold,
a bone count the frame cannot hold) and prints how many to stderr at the end of the clip, then
stops streaming. Prints "listening PORT" when ready.

usage: /usr/bin/python3 tests/natnet_sim.py RECORDING PROTO_DIR [--port P] [--copies N] [--corrupt]
                                            [--loop] [--motive-description FILE]
                                            [--reorder-every N] [--back-and-forth]
"""
import os
import socket
import struct
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import qtm_sim  # noqa: E402  (the recording reader)

CONNECT, SERVERINFO, MODELDEF_REQ, MODELDEF, FRAME = 0, 1, 4, 5, 7
CLOCK_HZ = 10 ** 7  # the server's high-resolution clock; frames are transmitted 3 ms after mid-exposure


def msg(mid, payload):
    return struct.pack("<HH", mid, len(payload)) + payload


def cstr(s):
    return s.encode() + b"\0"


# Motive's baseline skeleton bones, and the joint of a CMU skeleton (cgspeed-mb names) each
# stands for, to serve a recording under a description captured from a real Motive
MOTIVE_BONES = {
    "Hip": "Hips", "Ab": "Spine", "Chest": "Spine1", "Neck": "Neck", "Head": "Head",
    "LShoulder": "LeftShoulder", "LUArm": "LeftArm", "LFArm": "LeftForeArm", "LHand": "LeftHand",
    "RShoulder": "RightShoulder", "RUArm": "RightArm", "RFArm": "RightForeArm", "RHand": "RightHand",
    "LThigh": "LeftUpLeg", "LShin": "LeftLeg", "LFoot": "LeftFoot", "LToe": "LeftToeBase",
    "RThigh": "RightUpLeg", "RShin": "RightLeg", "RFoot": "RightFoot", "RToe": "RightToeBase",
}


def read_skeletons(payload):
    """[(skeleton id, [(bone id, bone name without the skeleton's prefix)])] of a NatNet 3.x
    NAT_MODELDEF payload (the datasets this module writes, and Motive's)."""
    at = 0

    def i32():
        nonlocal at
        at += 4
        return struct.unpack_from("<i", payload, at - 4)[0]

    def string():
        nonlocal at
        end = payload.index(b"\0", at)
        v, at = payload[at:end].decode(), end + 1
        return v

    def body():  # name, id, parent, offset, markers (positions, required labels)
        nonlocal at
        name, bid = string(), i32()
        at += 16
        markers = i32()
        at += 16 * markers
        return bid, name

    out = []
    for _ in range(i32()):
        kind = i32()
        if kind == 0:
            string()
            for _ in range(i32()):
                string()
        elif kind == 1:
            body()
        elif kind == 2:
            name, sid = string(), i32()
            bones = [body() for _ in range(i32())]
            out.append((sid, [(b, n[len(name) + 1:] if n.startswith(name + "_") else n) for b, n in bones]))
        else:
            raise ValueError(f"dataset type {kind} is not written here")
    assert at == len(payload), (at, len(payload))
    return out


class Server:
    def __init__(self, streams, copies, motive_description=None):
        self.skeletons = qtm_sim.skeletons_of(streams, copies)
        self.rate = self.skeletons[0][1].nominal_rate_hz
        self.count = max(len(f) for _, _, f in self.skeletons)
        # per skeleton: its id and its bones (bone id, joint index in the recording)
        self.description = None
        self.bones = []
        for k, (_, d, _) in enumerate(self.skeletons):
            self.bones.append((k + 1, [(j + 1, j) for j in range(len(d.joint_names))]))
        if motive_description:
            with open(motive_description, "rb") as f:
                data = f.read()
            self.description = data
            joints = list(self.skeletons[0][1].joint_names)
            self.bones = [(sid, [(b, joints.index(MOTIVE_BONES[n])) for b, n in bones])
                          for sid, bones in read_skeletons(data[4:])]
        self.frames = [self.frame(i) for i in range(self.count)]

    def server_info(self):
        name = b"Motive (kinespec test server)".ljust(256, b"\0")
        return msg(SERVERINFO, name + bytes([2, 2, 0, 0]) + bytes([3, 1, 0, 0])
                   + struct.pack("<QHB4s", CLOCK_HZ, 1511, 0, bytes([239, 255, 42, 99])))

    def model_def(self):
        """As Motive 2.x sends them: per skeleton its description (bones are rigid-body
        descriptions named SKELETON_BONE, each with its marker count, 0) and its marker set, a
        rigid body with one marker, and the marker set `all`."""
        if self.description:
            return self.description
        body = [struct.pack("<i", 2 * len(self.skeletons) + 2)]
        for k, (name, d, _) in enumerate(self.skeletons):
            out = struct.pack("<i", 2) + cstr(name) + struct.pack("<ii", k + 1, len(d.joint_names))
            for j, jn in enumerate(d.joint_names):
                parent = d.parent_indices[j]
                out += cstr(f"{name}_{jn}") + struct.pack("<ii3fi", j + 1, parent + 1 if parent >= 0 else 0, 0, 0, 0, 0)
            body.append(out)
            body.append(struct.pack("<i", 0) + cstr(name) + struct.pack("<i", 2) + cstr("m1") + cstr("m2"))
        body.append(struct.pack("<i", 1) + cstr("wand") + struct.pack("<ii3f", 99, -1, 0, 0, 0)
                    + struct.pack("<i", 1) + struct.pack("<3f", 0.1, 0.2, 0.3) + struct.pack("<i", 0))
        body.append(struct.pack("<i", 0) + cstr("all") + struct.pack("<i", 2) + cstr("m1") + cstr("m2"))
        return msg(MODELDEF, b"".join(body))

    def frame(self, i, skeleton_count=None, bone_count=None):
        out = [struct.pack("<i", i)]
        out.append(struct.pack("<i", 1) + cstr("all") + struct.pack("<i", 2) + struct.pack("<6f", *([0.5] * 6)))
        out.append(struct.pack("<i", 0))  # legacy markers
        out.append(struct.pack("<i", 1) + struct.pack("<i7ffh", 99, 0, 1, 0, 0, 0, 0, 1, 0.001, 1))
        out.append(struct.pack("<i", len(self.bones) if skeleton_count is None else skeleton_count))
        for k, (sid, bones) in enumerate(self.bones):
            frames = self.skeletons[min(k, len(self.skeletons) - 1)][2]
            f = frames[min(i, len(frames) - 1)]
            out.append(struct.pack("<ii", sid, len(bones) if bone_count is None else bone_count))
            for bone, j in bones:
                bid = (sid << 16 | bone) if k % 2 else bone
                x, y, z = f.positions[3 * j:3 * j + 3]
                if j == 0 and len(f.root_orientation) == 4:
                    w, qx, qy, qz = f.root_orientation
                else:
                    w, qx, qy, qz = 1, 0, 0, 0
                out.append(struct.pack("<i3f4ffh", bid, x, y, z, qx, qy, qz, w, 0.0005, 1))
        out.append(struct.pack("<i", 0))  # labeled markers
        out.append(struct.pack("<i", 0))  # force plates
        out.append(struct.pack("<i", 0))  # devices
        out.append(struct.pack("<II", 0, 0))  # timecode
        out.append(struct.pack("<d", i / self.rate))
        mid = int(round(i / self.rate * CLOCK_HZ))  # camera mid-exposure, received, transmitted:
        out.append(struct.pack("<QQQ", mid, mid + CLOCK_HZ // 1000, mid + 3 * CLOCK_HZ // 1000))
        out.append(struct.pack("<hi", 0, 0))
        return msg(FRAME, b"".join(out))


def send_order(count, reorder_every, back_and_forth, rate):
    """The frames to send, in order: 0..count-1, with frames i and i + 1 swapped where
    i % reorder_every == reorder_every - 1 (a datagram overtaken on the way), and with
    back_and_forth after every other frame one of 3 s before it (a server whose numbers go
    back and forth)."""
    order = list(range(count))
    if reorder_every:
        for i in range(reorder_every - 1, count - 1, reorder_every):
            order[i], order[i + 1] = order[i + 1], order[i]
    if back_and_forth:
        stale = int(3 * rate)
        order = [x for i in order for x in ([i, i - stale] if i % 2 and i >= stale else [i])]
    return order


def serve(server, port, corrupt, loop, reorder_every=0, back_and_forth=False):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
    s.bind(("127.0.0.1", port))
    print("listening", s.getsockname()[1], flush=True)
    def answer(data, addr):
        """Answers NAT_CONNECT and NAT_REQUEST_MODELDEF; True after the descriptions."""
        mid = struct.unpack_from("<H", data)[0] if len(data) >= 2 else -1
        if mid == CONNECT:
            s.sendto(server.server_info(), addr)
        elif mid == MODELDEF_REQ:
            s.sendto(server.model_def(), addr)
            return True
        return False

    client = None
    while client is None:
        data, addr = s.recvfrom(65536)
        if answer(data, addr):
            client = addr
    malformed = 0
    s.setblocking(False)
    order = send_order(len(server.frames), reorder_every, back_and_forth, server.rate)
    while True:
        t0 = time.monotonic()
        for k, i in enumerate(order):
            f = server.frames[i]
            wait = t0 + k / server.rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            s.sendto(f, client)
            if corrupt and i % 10 == 5:
                kind = (i // 10) % 3
                if kind == 0:
                    bad = f[:-7]  # its size field now disagrees with its length
                elif kind == 1:
                    bad = server.frame(i, skeleton_count=10 ** 6)
                else:
                    bad = server.frame(i, bone_count=10 ** 6)
                s.sendto(bad, client)
                malformed += 1
            try:  # answer a client that connects again, without stopping the stream
                answer(*s.recvfrom(65536))
            except BlockingIOError:
                pass
        if corrupt:
            print(f"malformed {malformed}", file=sys.stderr, flush=True)
            time.sleep(60)
            return
        if not loop:
            time.sleep(60)
            return


if __name__ == "__main__":
    def more(ap):
        ap.add_argument("--motive-description", metavar="FILE")
        ap.add_argument("--reorder-every", type=int, default=0, metavar="N")
        ap.add_argument("--back-and-forth", action="store_true")

    def make(streams, a):
        server = Server(streams, a.copies, a.motive_description)
        server.order_options = (a.reorder_every, a.back_and_forth)
        return server
    qtm_sim.cli(make, lambda server, port, corrupt, loop: serve(server, port, corrupt, loop, *server.order_options),
                more)
