#!/usr/bin/python3
"""Teaching a room's own movements from a few examples (issue 19): the ten contents of
../shared/bandai-1 (KINESPEC_BANDAI_DIR) that every style performs - walk, run, dash, walk-back,
walk-left, walk-right, bow, bye, byebye, guide - taught with `kinespec train` from the clips of k
styles and scored with `kinespec evaluate` on the clips of the other 15 - k styles: performers
the model never saw moving in moods it was never shown. The styles taught are drawn by a seeded
random choice, so every figure can be made again.

usage: /usr/bin/python3 tests/few_shot_test.py KINESPEC              the test (k = 2, 4 choices)
       /usr/bin/python3 tests/few_shot_test.py KINESPEC --table      docs/teaching.md's table (seeds 0-7
                                                                     per k, and k = 2 on seeds 8-23)
       /usr/bin/python3 tests/few_shot_test.py KINESPEC --untaught   docs/teaching.md's `unknown` rows:
                                                                     bandai-1's other contents
                                                                     against models of the ten
"""
import json
import os
import random
import subprocess
import sys
import tempfile
import unittest

KINESPEC = None
BANDAI = os.environ.get("KINESPEC_BANDAI_DIR",
                        os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "bandai-1"))
CONTENTS = ["walk", "run", "dash", "walk-back", "walk-left", "walk-right", "bow", "bye", "byebye", "guide"]
STYLES = ["normal", "happy", "sad", "angry", "proud", "not-confident", "masculinity", "feminine", "childish",
          "old", "tired", "active", "musical", "giant", "chimpira"]
# what teaching from a few examples takes (docs/teaching.md)
FEW_SHOT = ["--embedding", "features,speed_shape,travel_dir,travel,swing_shape,travel_spread,accel_shape,travel_pace,twist,tilt_swing",
            "--false-unknown", "0.05", "--part-weights", "swing_shape=0.3,twist=0.5"]


# what `kinespec train` used whatever the examples (now: with more than 5 takes a movement)
OLD_DEFAULTS = ["--embedding", "features,posture_mean,joint_speed"]


def bandai_clips():
    """(content, style, path) of every clip of bandai-1, dataset-1_{content}_{style}_{id}.bvh."""
    for f in sorted(os.listdir(os.path.join(BANDAI, "data"))):
        _, content, style, _ = f[:-4].split("_")
        yield content, style, os.path.join(BANDAI, "data", f)


def clips_by_style():
    out = {s: [] for s in STYLES}
    for content, style, path in bandai_clips():
        if content in CONTENTS:
            out[style].append((content, path))
    return out


def taught_styles(k, seed):
    return random.Random(seed).sample(STYLES, k)


def untaught_clips():
    """bandai-1's contents other than the ten (respond, call, punch, kick, slash, dance-short)."""
    return [(content, path) for content, _, path in bandai_clips() if content not in CONTENTS]


def mean(js, key):
    """The mean of one figure of evaluate's JSONs."""
    return sum(j[key] for j in js) / len(js)


def mean_unknown(js):
    """The mean of their `unknown` shares."""
    return sum(map(unknown_share, js)) / len(js)


def run(k, seed, options, untaught=False):
    """Teaches the styles of choice `seed` (k of them) and scores the others (with `untaught`,
    the other contents in every style): evaluate's JSON."""
    clips, taught = clips_by_style(), taught_styles(k, seed)
    scored = untaught_clips() if untaught else [c for s in STYLES if s not in taught for c in clips[s]]
    with tempfile.TemporaryDirectory() as d:
        for part, chosen in (("taught", [c for s in taught for c in clips[s]]), ("unseen", scored)):
            for content, path in chosen:
                os.makedirs(os.path.join(d, part, content), exist_ok=True)
                os.symlink(path, os.path.join(d, part, content, os.path.basename(path)))
        model = os.path.join(d, "model.json")
        r = subprocess.run([KINESPEC, "train", os.path.join(d, "taught"), "-o", model, *options],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        r = subprocess.run([KINESPEC, "evaluate", os.path.join(d, "unseen"), "--model", model, "--json"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)


def unknown_share(j):
    """The fraction of the unseen styles' windows published as `unknown`."""
    if "unknown" not in j["columns"]:  # (evaluate leaves out a label nothing was given)
        return 0.0
    col = j["columns"].index("unknown")
    return sum(row[col] for row in j["confusion"]) / sum(sum(row) for row in j["confusion"])


class FewShot(unittest.TestCase):
    def test_two_styles_taught_hold_on_the_other_thirteen(self):
        """Before (the defaults `kinespec train` had for any number of examples): 0.21 balanced on these choices, almost every
        window `unknown` (the rejection radius came from the taught clips' own windows) and walk-back
        taken for walk (no part of the embedding saw where the body goes). The few-shot options before
        the shape parts: 0.69 balanced and 0.70 of clips on average, the worst choice 0.47. With the
        shape parts and bandai-1's fingers at the wrist (its hands' End Sites have no length): 0.768
        balanced, 0.787 of clips on these four choices; the fingers turned with the hand 0.782 / 0.801;
        and swing_shape weighted 0.3: 0.785 / 0.805 (the worst of the four 0.758 -> 0.738); with
        travel_pace and the smoothing's first window weighing one: 0.795 / 0.821; with twist 0.813 /
        0.841 (the worst 0.741 -> 0.755); with tilt_swing and a filling window replacing the
        smoothing's evidence 0.837 / 0.878 (the worst 0.780)."""
        few, plain = [], []
        for seed in range(4):
            j = run(2, seed, FEW_SHOT)
            few.append(j)
            plain.append(run(2, seed, OLD_DEFAULTS))
            if seed == 0:  # with no option given, train sees few examples and takes the same options
                same = run(2, seed, [])
                for key in ("balanced_accuracy", "clip_majority_accuracy", "confusion"):
                    self.assertEqual(same[key], j[key], key)
            print(f"taught {'+'.join(taught_styles(2, seed))}: balanced {j['balanced_accuracy']:.3f}, clip majority "
                  f"{j['clip_majority_accuracy']:.3f}, unknown {unknown_share(j):.3f} (defaults: "
                  f"{plain[-1]['balanced_accuracy']:.3f})", file=sys.stderr)
            self.assertEqual(j["clips_trained_on"], 0)  # scored on clips it never saw
        self.assertGreater(mean(few, "balanced_accuracy"), 0.825)  # issue 19's floor: 0.75 (8 choices)
        self.assertGreater(mean(few, "clip_majority_accuracy"), 0.865)  # 0.85 (8); before: 0.841
        self.assertGreater(min(j["balanced_accuracy"] for j in few), 0.77)
        self.assertGreater(mean(few, "balanced_accuracy"), mean(plain, "balanced_accuracy") + 0.3)
        self.assertLess(max(unknown_share(j) for j in few), 0.08)  # calibrated for 5% on held-out clips


def table():
    print("| styles taught (k) | choices | defaults: balanced / clip majority | few-shot options: balanced "
          "(min-max) / clip majority / unknown |")
    print("|---|---|---|---|")
    # the choices of styles the options were chosen on (seeds 0-7), then for k = 2 the 16 never
    # used to choose
    for k, seeds in ((1, range(8)), (2, range(8)), (3, range(8)), (5, range(8)), (2, range(8, 24))):
        plain = [run(k, s, OLD_DEFAULTS) for s in seeds]
        few = [run(k, s, FEW_SHOT) for s in seeds]
        b = [j["balanced_accuracy"] for j in few]
        print(f"| {k} | {len(seeds)}{'' if seeds.start == 0 else f' (seeds {seeds.start}-{seeds.stop - 1})'} | {mean(plain, 'balanced_accuracy'):.3f} / {mean(plain, 'clip_majority_accuracy'):.3f} "
              f"| {mean(few, 'balanced_accuracy'):.3f} ({min(b):.3f}-{max(b):.3f}) / "
              f"{mean(few, 'clip_majority_accuracy'):.3f} / {mean_unknown(few):.3f} |", flush=True)


def untaught():
    """How much of bandai-1's untaught contents each rule calls `unknown`, against how the taught
    ten fare in the other styles (k = 2, choices 0-3)."""
    print("| rule | taught movements, other styles: balanced / `unknown` | untaught movements called `unknown` |")
    print("|---|---|---|")
    at = FEW_SHOT.index("--false-unknown") + 1
    rules = (("the old defaults of `kinespec train` (3 x spread)", OLD_DEFAULTS), ("the few-shot options", FEW_SHOT),
             *((f"the few-shot options, `--false-unknown {r}`", [*FEW_SHOT[:at], r, *FEW_SHOT[at + 1:]])
               for r in ("0.2", "0.4")))
    for name, options in rules:
        known = [run(2, s, options) for s in range(4)]
        other = [run(2, s, options, untaught=True) for s in range(4)]
        print(f"| {name} | {mean(known, 'balanced_accuracy'):.2f} / {100 * mean_unknown(known):.1f}% | "
              f"{100 * mean_unknown(other):.1f}% |", flush=True)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    if "--untaught" in sys.argv:
        untaught()
    elif "--table" in sys.argv:
        table()
    else:
        unittest.main()
