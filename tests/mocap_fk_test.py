#!/usr/bin/python3
"""Forward kinematics of `kinespec positions` against an independent numpy implementation, on
real clips of every format in ../shared/cmu (KINESPEC_CMU_DIR overrides the path) and of
../shared/bandai-1 (KINESPEC_BANDAI_DIR), whose every joint has 6 channels.

The parsers and the kinematics below are written from the format descriptions, separately from
the C++ readers: BVH (R = product of channel rotations in listed order, p = p_parent + R_parent
t, t = the offset with each axis that has a position channel replaced by that channel, as
Blender's importer and MotionBuilder read it) and Acclaim ASF/AMC (C = axis rotation, bone tip = start +
R_parent C_parent^-1 C M C^-1 d, joints at bone starts). Tolerance: 1e-9 absolute on positions
in file units (the clips span 1..200 units).

usage: /usr/bin/python3 tests/mocap_fk_test.py PATH/TO/kinespec
"""
import os
import subprocess
import sys
import unittest

import numpy as np

KINESPEC = None
CMU = os.environ.get("KINESPEC_CMU_DIR",
                     os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "cmu"))
BANDAI = os.environ.get("KINESPEC_BANDAI_DIR",
                        os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "bandai-1"))


def rot(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def bvh_positions(path, frames, fingers=()):
    """World positions of `frames`. `fingers`: joints whose End Site of no length kinespec puts 0.6
    of the joint's own offset on (the fingers role where a skeleton has no finger joint, docs/capture.md,
    "Bring your own skeleton"); the file's offsets otherwise."""
    with open(path) as fh:
        toks = fh.read().split()
    i = 0
    joints = []  # (name, parent, offset, channels)
    stack = []
    while toks[i] != "MOTION":
        t = toks[i]
        if t in ("ROOT", "JOINT"):
            joints.append([toks[i + 1], stack[-1] if stack else -1, None, []])
            i += 2
        elif t == "End":
            joints.append([joints[stack[-1]][0] + "_end", stack[-1], None, []])
            i += 2
        elif t == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            joints[stack[-1]][2] = np.array([float(x) for x in toks[i + 1:i + 4]])
            i += 4
        elif t == "CHANNELS":
            n = int(toks[i + 1])
            joints[stack[-1]][3] = toks[i + 2:i + 2 + n]
            i += 2 + n
        else:
            i += 1
    for j in joints:
        if j[0].endswith("_end") and j[0][:-4] in fingers and not j[2].any():
            j[2] = 0.6 * joints[j[1]][2]
    nframes = int(toks[i + 2])
    i += 6  # MOTION Frames: N Frame Time: T
    nch = sum(len(j[3]) for j in joints)
    data = np.array([float(x) for x in toks[i:i + nframes * nch]]).reshape(nframes, nch)
    out = {}
    for f in frames:
        k = 0
        P, R = [], []
        for name, parent, off, chans in joints:
            t = off.copy()
            r = np.eye(3)
            for c in chans:
                v = data[f, k]
                k += 1
                if c.endswith("position"):
                    t["XYZ".index(c[0])] = v
                else:
                    r = r @ rot(c[0], v)
            if parent < 0:
                P.append(t)
                R.append(r)
            else:
                P.append(P[parent] + R[parent] @ t)
                R.append(R[parent] @ r)
        out[f] = [(j[0], p) for j, p in zip(joints, P)]
    return out


def ordered(order, angles):
    """order 'XYZ' = rotate about X first: R = Rz Ry Rx. angles: dict axis -> degrees."""
    r = np.eye(3)
    for ax in order:
        r = rot(ax, angles.get(ax, 0.0)) @ r
    return r


def asf_amc_positions(asf, amc, frames):
    with open(asf) as fh:
        lines = [l.split() for l in fh]
    section, bones, hier, cur = None, {}, {}, None
    root_order, root_axis = [], "XYZ"
    for w in lines:
        if not w or w[0].startswith("#"):
            continue
        if w[0].startswith(":"):
            section = w[0]
            continue
        if section == ":root":
            if w[0] == "order":
                root_order = [x.lower() for x in w[1:]]
            elif w[0] == "axis":
                root_axis = w[1].upper()
        elif section == ":bonedata":
            if w[0] == "begin":
                cur = {"dof": []}
            elif w[0] == "end":
                bones[cur["name"]] = cur
            elif w[0] == "name":
                cur["name"] = w[1]
            elif w[0] == "direction":
                cur["dir"] = np.array([float(x) for x in w[1:4]])
            elif w[0] == "length":
                cur["len"] = float(w[1])
            elif w[0] == "axis":
                cur["axis"] = ordered(w[4].upper(), dict(zip("XYZ", map(float, w[1:4]))))
                cur["order"] = w[4].upper()
            elif w[0] == "dof":
                cur["dof"] = [x.lower() for x in w[1:]]
        elif section == ":hierarchy" and w[0] not in ("begin", "end"):
            hier[w[0]] = w[1:]
    # motion
    motion, fr = {}, None
    with open(amc) as fh:
        amc_lines = [l.split() for l in fh]
    for w in amc_lines:
        if not w or w[0].startswith("#") or w[0].startswith(":"):
            continue
        if len(w) == 1 and w[0].isdigit():
            fr = int(w[0]) - 1
            motion[fr] = {}
        else:
            motion[fr][w[0]] = [float(x) for x in w[1:]]
    out = {}
    for f in frames:
        m = motion[f]
        vals = dict(zip(root_order, m["root"]))
        p_root = np.array([vals.get("tx", 0), vals.get("ty", 0), vals.get("tz", 0)])
        r_root = ordered(root_axis, {"X": vals.get("rx", 0), "Y": vals.get("ry", 0), "Z": vals.get("rz", 0)})
        pts = [("root", p_root)]

        def walk(bone, start, r_parent_frame):
            b = bones[bone]
            v = dict(zip(b["dof"], m.get(bone, [0] * len(b["dof"]))))
            M = ordered(b["order"], {"X": v.get("rx", 0), "Y": v.get("ry", 0), "Z": v.get("rz", 0)})
            g = r_parent_frame @ b["axis"] @ M  # global orientation of the bone's local frame
            pts.append((bone, start))
            tip = start + g @ b["axis"].T @ (b["dir"] / np.linalg.norm(b["dir"]) * b["len"])
            kids = hier.get(bone, [])
            if not kids:
                pts.append((bone + "_end", tip))
            for k in kids:
                walk(k, tip, g @ b["axis"].T)

        for k in hier["root"]:
            walk(k, p_root, r_root)
        out[f] = pts
    return out


def kinespec_positions(path, first, count):
    r = subprocess.run([KINESPEC, "positions", path, "--first", str(first), "--count", str(count)],
                       capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        raise AssertionError(r.stderr)
    out = {}
    for line in r.stdout.splitlines():
        if line.startswith("#"):
            continue
        f, j, name, x, y, z = line.split()
        out.setdefault(int(f), []).append((name, np.array([float(x), float(y), float(z)])))
    return out


class ForwardKinematics(unittest.TestCase):
    def compare(self, mine, ref, match_by_name):
        self.assertEqual(sorted(mine), sorted(ref))
        worst = 0.0
        for f in ref:
            if match_by_name:
                a = dict(mine[f])
                self.assertEqual(set(a), set(n for n, _ in ref[f]), f)
                for name, p in ref[f]:
                    worst = max(worst, np.max(np.abs(a[name] - p)))
            else:
                self.assertEqual([n for n, _ in mine[f]], [n for n, _ in ref[f]])
                for (_, p), (_, q) in zip(mine[f], ref[f]):
                    worst = max(worst, np.max(np.abs(p - q)))
        self.assertLess(worst, 1e-9)
        return worst

    def test_bvh_every_convention(self):
        for rel in ("modern/05_04.bvh", "salsa/60_02.bvh", "indian/94_04.bvh", "walk/35_02.bvh",
                    "alt/cgspeed/salsa/60_01.bvh"):
            path = os.path.join(CMU, rel)
            with self.subTest(rel):
                frames = [0, 1, 57, 100]
                mine = kinespec_positions(path, 0, 101)
                mine = {f: mine[f] for f in frames}
                self.compare(mine, bvh_positions(path, frames), match_by_name=False)

    def test_bvh_six_channel_joints(self):
        # bandai-1: every joint has position channels (holding its offset; the Hips' its place)
        for name in ("dataset-1_walk_normal_001.bvh", "dataset-1_run_old_001.bvh", "dataset-1_bow_giant_001.bvh"):
            path = os.path.join(BANDAI, "data", name)
            with self.subTest(name):
                frames = [0, 1, 17, 40]
                mine = kinespec_positions(path, 0, 41)
                mine = {f: mine[f] for f in frames}
                self.compare(mine, bvh_positions(path, frames, fingers=("Hand_L", "Hand_R")),
                             match_by_name=False)
                # bones have their own length (the reader once added the channels to the offset)
                at = dict(mine[0])
                self.assertAlmostEqual(np.linalg.norm(at["Spine"] - at["Hips"]), 15.7357, places=3)
                # the hands' End Sites have no length in the file: the fingers are put 0.6 forearm
                # lengths (22.29) beyond the wrist, and turn with it
                for side in "LR":
                    self.assertAlmostEqual(np.linalg.norm(at[f"Hand_{side}_end"] - at[f"Hand_{side}"]),
                                           0.6 * 22.2916, places=3)
                    self.assertAlmostEqual(np.linalg.norm(at[f"Toes_{side}_end"] - at[f"Toes_{side}"]), 0)

    def test_asf_amc(self):
        for asf, amc in (("walk/35.asf", "walk/35_01.amc"), ("salsa/60.asf", "salsa/60_01.amc")):
            with self.subTest(amc):
                frames = [0, 10, 200]
                mine = kinespec_positions(os.path.join(CMU, amc), 0, 201)
                mine = {f: mine[f] for f in frames}
                self.compare(mine, asf_amc_positions(os.path.join(CMU, asf), os.path.join(CMU, amc), frames),
                             match_by_name=True)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    if not os.path.isdir(CMU):
        sys.exit(f"CMU clips not found at {CMU}; set KINESPEC_CMU_DIR")
    unittest.main(verbosity=2)
