#!/usr/bin/python3
"""The labels as `kinespec evaluate` measures them, checked from outside: its figures against
scikit-learn (balanced_accuracy_score, confusion_matrix) on the per-window labels of its own
JSON; the floors of leave-one-take-out cross-validation on ../shared/cmu (KINESPEC_CMU_DIR) with
its alternates; one take in two formats labelled alike; a synthetic standing clip labelled
'still'; frame rates from the manifests and FILE@RATE; train --tempo; --profile for train,
evaluate and study (on ../shared/bandai-1, KINESPEC_BANDAI_DIR); the old model format refused.

usage: /usr/bin/python3 tests/labels_test.py PATH/TO/kinespec PATH/TO/default_model.json
"""
import bisect
import collections
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

import numpy as np
from sklearn.metrics import balanced_accuracy_score, confusion_matrix

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from few_shot_test import BANDAI  # noqa: E402
from loopback import CMU  # noqa: E402

KINESPEC = None
MODEL = None
_CV = None


def run(*args, timeout=600):
    r = subprocess.run([KINESPEC, *args], capture_output=True, text=True, timeout=timeout)
    return r


def cross_validation():
    """One leave-one-take-out run shared by the tests (about 20 s on 2 cores)."""
    global _CV
    if _CV is None:
        r = run("evaluate", CMU, "--cv", "take", "--json")
        assert r.returncode == 0, r.stderr
        _CV = json.loads(r.stdout)
    return _CV


def window_times(c):
    return [(c["first_frame"] + k * c["hop_frames"]) / c["rate_hz"] for k in range(len(c["label"]))]


def agreement(a, b):
    """Fraction of a's labelled windows whose label equals b's window nearest in time (within
    half a window step of the slower clip), and how many were compared."""
    ta, tb = window_times(a), window_times(b)
    tol = 0.5 / min(a["rate_hz"], b["rate_hz"]) + 1e-9
    same = n = 0
    for t, lab in zip(ta, a["label"]):
        i = bisect.bisect_left(tb, t)
        best = min((j for j in (i - 1, i) if 0 <= j < len(tb)), key=lambda j: abs(tb[j] - t), default=None)
        if best is None or abs(tb[best] - t) > tol:
            continue
        n += 1
        same += lab == b["label"][best]
    return same / n, n


class Evaluate(unittest.TestCase):
    def test_figures_equal_scikit_learn(self):
        j = cross_validation()
        y_true, y_pred = [], []
        for c in j["clips"]:
            y_true += [c["category"]] * len(c["label"])
            y_pred += c["label"]
        # balanced accuracy over the categories present; predictions may also be still/unknown
        cats = j["categories"]
        recall = [np.mean([p == t for p, t in zip(y_pred, y_true) if t == cat]) for cat in cats]
        self.assertAlmostEqual(j["balanced_accuracy"], float(np.mean(recall)), places=12)
        if set(y_pred) <= set(cats):
            self.assertAlmostEqual(j["balanced_accuracy"], balanced_accuracy_score(y_true, y_pred), places=12)
        cm = confusion_matrix(y_true, y_pred, labels=j["columns"])
        np.testing.assert_array_equal(np.array(j["confusion"]), cm[:len(cats)])
        # recall per category is the confusion matrix's diagonal over its row
        for i, cat in enumerate(cats):
            self.assertAlmostEqual(j["per_category"][cat]["recall"], cm[i, i] / cm[i].sum(), places=12)
        # clip majority and label changes per minute from the per-clip lists
        right = changes = 0
        minutes = 0.0
        for c in j["clips"]:
            top = collections.Counter(c["label"]).most_common(1)[0][0]
            right += top == c["category"]
            changes += sum(1 for a, b in zip(c["label"], c["label"][1:]) if a != b)
            minutes += c["labelled_s"] / 60
        self.assertAlmostEqual(j["clip_majority_accuracy"], right / len(j["clips"]), places=12)
        self.assertAlmostEqual(j["label_changes_per_minute"], changes / minutes, places=9)

    def test_leave_one_take_out_floors(self):
        """Issue floors: balanced window accuracy >= 0.80, clip majority >= 0.90, <= 6 label
        changes per minute, every copy of a take held out together."""
        j = cross_validation()
        report = {k: j[k] for k in ("balanced_accuracy", "clip_majority_accuracy", "label_changes_per_minute")}
        print("\nleave-one-take-out:", report, file=sys.stderr)
        self.assertGreaterEqual(j["balanced_accuracy"], 0.80, report)
        self.assertGreaterEqual(j["clip_majority_accuracy"], 0.90, report)
        self.assertLessEqual(j["label_changes_per_minute"], 6.0, report)
        self.assertEqual(j["clips_trained_on"], 0)
        # the alternates were scored too (107 clips: 54 primary, 53 alternates)
        self.assertGreater(sum(1 for c in j["clips"] if c["clip"].startswith("alt/")), 40)

    def test_one_take_in_two_formats_labelled_alike(self):
        """The same held-out take from two sources (skeleton, rate, units) gets the same label
        in at least 90% of windows; over every take that has copies, in at least 95%."""
        clips = cross_validation()["clips"]
        by = {c["clip"]: c for c in clips}
        for a, b in (("salsa/60_01.amc", "alt/cgspeed/salsa/60_01.bvh"),   # ASF 60 Hz vs Daz BVH
                     ("modern/05_04.bvh", "alt/amass/modern/05_04.bvh"),   # MotionBuilder vs SMPL
                     ("walk/35_01.amc", "alt/amass/walk/35_01.bvh")):      # ASF 120 Hz vs SMPL 30 Hz
            share, n = agreement(by[a], by[b])
            print(f"\n{a} ~ {b}: {share:.3f} of {n} windows", file=sys.stderr)
            self.assertGreater(n, 50)
            self.assertGreaterEqual(share, 0.90, (a, b))
        same = total = 0
        worst = (1.0, ("", ""))
        for c in clips:
            if c["clip"].startswith("alt/"):
                continue
            take = os.path.splitext(os.path.basename(c["clip"]))[0]
            for o in clips:
                if o is not c and o["clip"].startswith("alt/") and os.path.basename(o["clip"]).startswith(take + "."):
                    share, n = agreement(c, o)
                    same += share * n
                    total += n
                    worst = min(worst, (share, (c["clip"], o["clip"])))
        print(f"\nevery take with copies: {same / total:.4f} of {total} windows alike; least {worst}",
              file=sys.stderr)
        self.assertGreater(total, 20000)
        self.assertGreaterEqual(same / total, 0.95)

    def test_still_and_training_note(self):
        with tempfile.TemporaryDirectory() as d:
            for style in ("still", "walk"):
                os.makedirs(os.path.join(d, style))
                r = run("generate", "--style", style, "--duration", "8", "-o", os.path.join(d, style, "gen.bvh"))
                self.assertEqual(r.returncode, 0, r.stderr)
            r = run("evaluate", d, "--model", MODEL, "--json")
            self.assertEqual(r.returncode, 0, r.stderr)
            j = json.loads(r.stdout)
            # without --model: the model the node uses without one (the shipped), the same figures
            r2 = run("evaluate", d, "--json")
            self.assertEqual(r2.returncode, 0, r2.stderr)
            self.assertEqual(json.loads(r2.stdout)["clips"], j["clips"])
            labels = {c["category"]: collections.Counter(c["label"]) for c in j["clips"]}
            self.assertEqual(set(labels["still"]), {"still"}, labels)
            # the generator's walk (its own 20-joint skeleton, never trained on) is a walk
            self.assertGreater(labels["walk"]["walk"], 0.9 * sum(labels["walk"].values()), labels)
            # a model scored on its own training clips says so
            r = run("evaluate", CMU, "--model", MODEL, "--no-alt")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("trained the model", r.stdout)

    def test_rates_from_manifest_and_at_rate(self):
        salsa = os.path.join(CMU, "salsa", "60_02.bvh")  # header 120 Hz, MANIFEST.tsv 60 Hz
        r = run("features", salsa, salsa + "@120", os.path.join(CMU, "alt", "cgspeed", "salsa", "60_01.bvh"), "--json")
        self.assertEqual(r.returncode, 0, r.stderr)
        rates = [json.loads(l)["rate_hz"] for l in r.stdout.splitlines()]
        self.assertEqual(rates, [60, 120, 60])
        r = run("features", salsa + "@fast")
        self.assertEqual(r.returncode, 1)
        self.assertIn("the rate after @ must be a positive number", r.stderr)

    def test_tempo_copies_are_the_clips_at_other_rates(self):
        """train --tempo 0.7 learns from each clip and from the same frames at 0.7 x its rate: the
        model of a folder trained so equals the model of the folder holding each clip twice, the
        copy declared at 0.7 x the rate in a MANIFEST.tsv (centroids and projection to 1e-9)."""
        clips = [("walk", "35_02", 30), ("run", "09_01", 30), ("salsa", "60_02", 60)]
        with tempfile.TemporaryDirectory() as d:
            manifest = ["category\tclip\tformat\tframes\tframe_rate_hz"]
            for part in ("plain", "copies"):
                for cat, take, hz in clips:
                    os.makedirs(os.path.join(d, part, cat), exist_ok=True)
                    with open(os.path.join(CMU, cat, take + ".bvh"), "rb") as f:
                        data = f.read()
                    names = [take] if part == "plain" else [take, take + "x"]
                    for n in names:
                        with open(os.path.join(d, part, cat, n + ".bvh"), "wb") as f:
                            f.write(data)
                    manifest += [f"{cat}\t{take}\tbvh\t0\t{hz}", f"{cat}\t{take}x\tbvh\t0\t{hz * 0.7}"]
                with open(os.path.join(d, part, "MANIFEST.tsv"), "w") as f:
                    f.write("\n".join(manifest) + "\n")
            models = []
            for part, extra in (("plain", ["--tempo", "0.7"]), ("copies", [])):
                out = os.path.join(d, part + ".json")
                r = run("train", os.path.join(d, part), "-o", out, *extra)
                self.assertEqual(r.returncode, 0, r.stderr)
                with open(out) as f:
                    models.append(json.load(f))
            # evaluate --cv trains on the copies of the other takes and scores the clips as recorded
            r = run("evaluate", os.path.join(d, "plain"), "--cv", "take", "--tempo", "0.7", "--json")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(sorted(c["clip"] for c in json.loads(r.stdout)["clips"]),
                             ["run/09_01.bvh", "salsa/60_02.bvh", "walk/35_02.bvh"])
            # with the held-out radius too: calibrated on whole takes, a clip and its copies together
            r = run("train", os.path.join(d, "plain"), "-o", os.path.join(d, "radius.json"), "--tempo", "0.7",
                    "--false-unknown", "0.05")
            self.assertEqual(r.returncode, 0, r.stderr)
        tempo, copies = models
        self.assertIn("walk/35_02.bvh@tempo0.7", tempo["clips"])
        self.assertEqual(len(tempo["clips"]), len(copies["clips"]))
        self.assertEqual(tempo["classifier"]["counts"], copies["classifier"]["counts"])
        for key in ("centroids", "projection", "mean"):
            np.testing.assert_allclose(np.array(tempo["classifier"][key]), np.array(copies["classifier"][key]),
                                       rtol=0, atol=1e-9, err_msg=key)
        r = run("evaluate", os.path.join(d, "missing"), "--cv", "take", "--tempo", "1")
        self.assertEqual(r.returncode, 2)
        self.assertIn("other than 1", r.stderr)

    def test_profile_option_maps_every_clip(self):
        """train, evaluate and study --profile FILE map every clip as a profile.txt beside them
        does: a profile of bandai-1's skeleton with the arms' sides swapped trains the model that
        profile.txt gives, not the one of the mapping found from the names; a profile that cannot
        be read is refused naming it."""
        clips = [os.path.join(BANDAI, "data", f"dataset-1_{c}_happy_001.bvh") for c in ("walk", "run", "bow")]
        r = run("profile", clips[0])
        self.assertEqual(r.returncode, 0, r.stderr)
        lines = []
        for line in r.stdout.splitlines():
            role, _, joint = line.partition("#")[0].strip().partition(" ")
            if role.split("_")[-1] in ("shoulder", "elbow", "wrist", "fingers"):  # Hand_L, Hand_L_end
                joint = re.sub(r"_([LR])(?=$|_end$)", lambda m: "_" + {"L": "R", "R": "L"}[m.group(1)], joint.strip())
            if role:
                lines.append(f"{role} {joint.strip()}")
        with tempfile.TemporaryDirectory() as d:
            profile = os.path.join(d, "swapped.txt")
            with open(profile, "w") as f:
                f.write("\n".join(lines) + "\n")
            for part in ("plain", "beside"):
                for c in clips:
                    content = os.path.basename(c).split("_")[1]
                    os.makedirs(os.path.join(d, part, content))
                    os.symlink(c, os.path.join(d, part, content, os.path.basename(c)))
            shutil.copy(profile, os.path.join(d, "beside", "profile.txt"))
            centroids = {}
            for name, folder, extra in (("found", "plain", []), ("given", "plain", ["--profile", profile]),
                                        ("beside", "beside", [])):
                out = os.path.join(d, name + ".json")
                r = run("train", os.path.join(d, folder), "-o", out, *extra)
                self.assertEqual(r.returncode, 0, r.stderr)
                with open(out) as f:
                    c = json.load(f)["classifier"]
                    # (the LDA space is the same for embeddings whose dimensions trade places: the
                    # training mean of each dimension tells the mappings apart)
                    centroids[name] = np.concatenate([np.ravel(c["centroids"]), c["mean"]])
            np.testing.assert_allclose(centroids["given"], centroids["beside"], rtol=0, atol=1e-12)
            self.assertGreater(np.abs(centroids["given"] - centroids["found"]).max(), 1e-3)
            r = run("evaluate", os.path.join(d, "plain"), "--model", os.path.join(d, "given.json"), "--profile",
                    profile, "--json")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(json.loads(r.stdout)["clips_trained_on"], 3)
            missing = os.path.join(d, "missing.txt")
            for cmd in (["train", os.path.join(d, "plain"), "-o", os.path.join(d, "x.json")],
                        ["evaluate", os.path.join(d, "plain"), "--cv", "take"],
                        ["study", os.path.join(d, "plain"), "-o", os.path.join(d, "study")]):
                r = run(*cmd, "--profile", missing)
                self.assertNotEqual(r.returncode, 0, cmd)
                self.assertIn("missing.txt", r.stderr, cmd)

    def test_old_model_and_bad_options_refused(self):
        with tempfile.TemporaryDirectory() as d:
            old = os.path.join(d, "old.json")
            with open(old, "w") as f:
                f.write('{"format": "kinespec-model/1", "settings": {}}')
            r = run("node", "--model", old, "--duration", "0.1")
            self.assertEqual(r.returncode, 1)
            self.assertIn("old.json", r.stderr)
            self.assertIn("retrain", r.stderr)
        r = run("evaluate", CMU, "--cv", "subject")
        self.assertEqual(r.returncode, 1)  # every category here is one subject
        self.assertIn("more than one subject", r.stderr)
        r = run("train", CMU, "-o", "/dev/null", "--embedding", "posture")
        self.assertEqual(r.returncode, 2)
        self.assertIn("posture", r.stderr)
        for weights, why in (("travel=2", "--embedding does not list"), ("joint_speed=0", "a number > 0"),
                             ("joint_speed", "PART=WEIGHT")):
            r = run("train", CMU, "-o", "/dev/null", "--part-weights", weights)
            self.assertEqual(r.returncode, 2, weights)
            self.assertIn(why, r.stderr, weights)

    def test_part_weights_divide_the_scales(self):
        """--part-weights PART=W: the model's scale of each of that part's dimensions is the
        unweighted model's over W (the rest as they were), the file says what it was trained with,
        and a model weighing a part its embedding lacks is refused naming it."""
        with tempfile.TemporaryDirectory() as d:
            models = {}
            for name, extra in (("plain", []), ("weighted", ["--part-weights", "joint_speed=0.25"])):
                out = os.path.join(d, name + ".json")
                r = run("train", CMU, "-o", out, "--no-alt", "--embedding", "features,joint_speed", *extra)
                self.assertEqual(r.returncode, 0, r.stderr)
                with open(out) as f:
                    models[name] = json.load(f)
            self.assertEqual(models["plain"]["part_weights"], "")
            self.assertEqual(models["weighted"]["part_weights"], "joint_speed=0.25")
            plain, weighted = (np.array(models[n]["classifier"]["scale"]) for n in ("plain", "weighted"))
            np.testing.assert_allclose(weighted[:2], plain[:2], rtol=1e-12)  # q1, qc
            np.testing.assert_allclose(weighted[2:], plain[2:] / 0.25, rtol=1e-12)  # 16 joint speeds
            models["weighted"]["part_weights"] = "travel=2"
            bad = os.path.join(d, "bad.json")
            with open(bad, "w") as f:
                json.dump(models["weighted"], f)
            r = run("node", "--model", bad, "--duration", "0.1")
            self.assertEqual(r.returncode, 1)
            self.assertIn("part_weights weighs 'travel'", r.stderr)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    MODEL = sys.argv.pop(1)
    if not os.path.isdir(CMU):
        sys.exit(f"CMU clips not found at {CMU}; set KINESPEC_CMU_DIR")
    unittest.main(verbosity=2)
