#!/usr/bin/python3
"""Labels across studios (issue 22): models learnt from ../shared/cmu (KINESPEC_CMU_DIR) scored on
the second studio's walk, run and punch takes in ../shared/bandai-1 (KINESPEC_BANDAI_DIR: other
performers, another skeleton, 15 styles), as those categories, with `kinespec train` and
`kinespec evaluate`:
- CMU alone: the recipe for another studio's walks and runs when only CMU's clips are at hand;
- the default model's recipe (scripts/train_default_model.sh): CMU and bandai-1 together, each
  bandai-1 style scored by a model that never saw it (every content of that style held out).

usage: /usr/bin/python3 tests/cross_studio_test.py KINESPEC MODEL            the test
       /usr/bin/python3 tests/cross_studio_test.py KINESPEC MODEL --table    docs/labels.md's table
"""
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from few_shot_test import BANDAI, STYLES  # noqa: E402
from loopback import CMU  # noqa: E402

KINESPEC = None
MODEL = None
CATEGORIES = ("walk", "run", "punch")  # bandai-1's contents that are CMU categories
# as scripts/train_default_model.sh trains the shipped model
DEFAULT_RECIPE = ["--embedding", "features,posture_mean,joint_speed,travel", "--tempo", "0.7,1.43", "--shrinkage",
                  "0.3", "--unknown-factor", "5"]
# CMU alone: one performer's runs of 1.1-1.3 s, faster than most of another studio's: movement
# parts only (no joint coordinates), the tempo copies, a wider 'unknown' and more shrinkage
CMU_ONLY_RECIPE = ["--embedding", "features,joint_speed,travel", "--tempo", "0.7,1.43", "--shrinkage", "0.3",
                   "--unknown-factor", "5"]
OLD_DEFAULT = []  # the shipped model before issue 22: kinespec train's defaults on CMU alone


def bandai_clips(styles=None, contents=CATEGORIES):
    """(content, style, path) of bandai-1's walk, run and punch takes (or of `contents`)."""
    out = []
    for f in sorted(os.listdir(os.path.join(BANDAI, "data"))):
        _, content, style, _ = f[:-4].split("_")  # dataset-1_{content}_{style}_{id}.bvh
        if (contents is None or content in contents) and (styles is None or style in styles):
            out.append((content, style, os.path.join(BANDAI, "data", f)))
    return out


def link_clips(d, clips):
    for content, _, path in clips:
        os.makedirs(os.path.join(d, content), exist_ok=True)
        os.symlink(path, os.path.join(d, content, os.path.basename(path)))


def link_cmu(d):
    """A folder of categories with every CMU clip (links; its manifests give the rates)."""
    os.makedirs(d)
    for name in ("MANIFEST.tsv", "ALT_MANIFEST.tsv", "alt"):
        os.symlink(os.path.join(CMU, name), os.path.join(d, name))
    for c in sorted(os.listdir(CMU)):
        if c != "alt" and os.path.isdir(os.path.join(CMU, c)):
            os.makedirs(os.path.join(d, c))
            for f in os.listdir(os.path.join(CMU, c)):
                os.symlink(os.path.join(CMU, c, f), os.path.join(d, c, f))


def kinespec(*args):
    r = subprocess.run([KINESPEC, *args], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout


def cmu_alone(recipe):
    """A model of CMU alone scoring every walk, run and punch take of bandai-1: [evaluate's JSON]."""
    with tempfile.TemporaryDirectory() as d:
        model = os.path.join(d, "model.json")
        kinespec("train", CMU, "-o", model, *recipe)
        link_clips(os.path.join(d, "bandai"), bandai_clips())
        return [json.loads(kinespec("evaluate", os.path.join(d, "bandai"), "--model", model, "--json"))]


def bandai_alone(recipe):
    """The other way: a model of all 16 of bandai-1's contents scoring CMU's walk, run and punch
    clips (primary and alternates): [evaluate's JSON]."""
    with tempfile.TemporaryDirectory() as d:
        model, cmu = os.path.join(d, "model.json"), os.path.join(d, "cmu")
        link_clips(os.path.join(d, "bandai"), bandai_clips(contents=None))
        kinespec("train", os.path.join(d, "bandai"), "-o", model, *recipe)
        link_cmu(cmu)
        for c in os.listdir(cmu):
            if c not in CATEGORIES and os.path.isdir(os.path.join(cmu, c)) and c != "alt":
                shutil.rmtree(os.path.join(cmu, c))
        return [json.loads(kinespec("evaluate", cmu, "--model", model, "--json"))]


def styles_held_out(recipe, styles):
    """Per style of `styles`, a model of CMU and bandai-1 without that style scoring its takes."""
    out = []
    with tempfile.TemporaryDirectory() as d:
        for s in styles:
            train, test, model = (os.path.join(d, f"{part}-{s}") for part in ("train", "test", "model"))
            link_cmu(train)
            link_clips(train, [c for c in bandai_clips() if c[1] != s])
            link_clips(test, bandai_clips([s]))
            kinespec("train", train, "-o", model, *recipe)
            out.append(json.loads(kinespec("evaluate", test, "--model", model, "--json")))
    return out


def pooled(results):
    """Per category (windows, right, clips, clips right) over several evaluations, and the walk and
    run figures: recall each, balanced (their mean) and clip majority of their clips."""
    per = {}
    for j in results:
        for c, v in j["per_category"].items():
            p = per.setdefault(c, [0, 0, 0, 0])
            p[0] += v["windows"]
            p[1] += round(v["recall"] * v["windows"])
            p[2] += v["clips"]
            p[3] += v["clips_right"]
    recall = {c: p[1] / p[0] for c, p in per.items() if p[0]}
    walk_run = [per[c] for c in ("walk", "run")]
    return {"recall": recall, "per": per, "balanced": (recall["walk"] + recall["run"]) / 2,
            "clips": sum(p[3] for p in walk_run) / sum(p[2] for p in walk_run),
            "clips_of": f"{sum(p[3] for p in walk_run)} of {sum(p[2] for p in walk_run)}"}


class CrossStudio(unittest.TestCase):
    def test_shipped_model_is_the_default_recipe(self):
        with open(MODEL) as f:
            m = json.load(f)
        self.assertTrue(m["trained_with"].endswith(" ".join(DEFAULT_RECIPE)), m["trained_with"])
        for c in ("walk/dataset-1_walk_happy_001.bvh", "run/dataset-1_run_old_001.bvh", "walk/35_01.amc",
                  "run/09_01.bvh@tempo0.7"):
            self.assertIn(c, m["clips"])

    def test_cmu_alone_carries_walk_and_run(self):
        """Floor (issue 22): trained on CMU alone, >= 0.70 of bandai-1's walk and of its run windows
        right and >= 0.80 of its walk and run clips. Before: walk 50%, run 6%, 19 of 44 clips."""
        p = pooled(cmu_alone(CMU_ONLY_RECIPE))
        print(f"CMU alone: walk {p['recall']['walk']:.3f}, run {p['recall']['run']:.3f}, clips {p['clips_of']}")
        self.assertGreaterEqual(p["recall"]["walk"], 0.70)
        self.assertGreaterEqual(p["recall"]["run"], 0.70)
        self.assertGreaterEqual(p["clips"], 0.80)

    def test_default_recipe_on_styles_it_never_saw(self):
        """Floor (issue 22): the default model's recipe >= 0.80 balanced over walk and run and >= 0.90
        of their clips on styles held out (four seeded of the 15 here; --table: all)."""
        p = pooled(styles_held_out(DEFAULT_RECIPE, random.Random(22).sample(STYLES, 4)))
        print(f"styles held out: walk {p['recall']['walk']:.3f}, run {p['recall']['run']:.3f}, "
              f"clips {p['clips_of']}")
        self.assertGreaterEqual(p["balanced"], 0.80)
        self.assertGreaterEqual(p["clips"], 0.90)


def table():
    rows = [("CMU alone", "kinespec train's defaults (the model before)", cmu_alone(OLD_DEFAULT)),
            ("CMU alone", "the default recipe", cmu_alone(DEFAULT_RECIPE)),
            ("CMU alone", "the CMU-alone recipe", cmu_alone(CMU_ONLY_RECIPE)),
            ("bandai-1 alone (16 contents), scoring CMU", "kinespec train's defaults", bandai_alone(OLD_DEFAULT)),
            ("bandai-1 alone (16 contents), scoring CMU", "the default recipe", bandai_alone(DEFAULT_RECIPE)),
            ("CMU + bandai-1, each style held out", "kinespec train's defaults", styles_held_out(OLD_DEFAULT, STYLES)),
            ("CMU + bandai-1, each style held out", "the default recipe", styles_held_out(DEFAULT_RECIPE, STYLES))]
    print("| trained on | options | walk windows | run windows | punch windows | walk + run clips |")
    print("|---|---|---|---|---|---|")
    for trained, opts, results in rows:
        p = pooled(results)
        print(f"| {trained} | {opts} | {p['recall']['walk']:.1%} | {p['recall']['run']:.1%} | "
              f"{p['recall']['punch']:.1%} | {p['clips_of']} |")
        if trained.startswith("CMU +") or opts.startswith("the CMU"):
            by_style = {}
            for j in results:
                for c in j["clips"]:
                    if c["category"] in ("walk", "run") and c["label"]:
                        style = c["clip"].split("_")[2]
                        right = sum(lab == c["category"] for lab in c["label"])
                        s = by_style.setdefault(style, {}).setdefault(c["category"], [0, 0])
                        s[0] += right
                        s[1] += len(c["label"])
            print("    per style (walk, run): " + ", ".join(
                f"{s} {v.get('walk', [0, 1])[0] / v.get('walk', [0, 1])[1]:.0%}/"
                f"{(v['run'][0] / v['run'][1]) if 'run' in v else float('nan'):.0%}" for s, v in sorted(by_style.items())))


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    MODEL = sys.argv.pop(1)
    for d, var in ((CMU, "KINESPEC_CMU_DIR"), (BANDAI, "KINESPEC_BANDAI_DIR")):
        if not os.path.isdir(d):
            sys.exit(f"clips not found at {d}; set {var}")
    if "--table" in sys.argv:
        table()
    else:
        unittest.main(verbosity=2)
