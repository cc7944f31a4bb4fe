#!/usr/bin/python3
"""`kinespec study` on a small labelled set made here (kinespec generate: three styles at mixed
frame rates, plus a corrupted clip), checked against scikit-learn: every Davies-Bouldin value of
grid.csv equals davies_bouldin_score of the points in points.csv, every accuracy equals
scikit-learn's leave-one-out NearestCentroid, summary.csv follows from grid.csv, the bootstrap
intervals agree with an independent numpy bootstrap of the same scheme, and the report defines its
terms, concludes, and lists every clip used and skipped. Figures exist and decode.

usage: /usr/bin/python3 tests/study_test.py KINESPEC
"""
import csv
import math
import os
import subprocess
import sys
import tempfile
import unittest
import xml.etree.ElementTree as ET

import numpy as np
from sklearn.metrics import davies_bouldin_score
from sklearn.model_selection import LeaveOneOut, cross_val_score
from sklearn.neighbors import NearestCentroid

KINESPEC = None


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class Study(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        d = cls.tmp.name
        cls.data = os.path.join(d, "clips")
        for style, rates in (("walk", (30, 60, 30)), ("punch", (60, 30, 30)), ("sway", (30, 30, 60))):
            os.makedirs(os.path.join(cls.data, style))
            for i, rate in enumerate(rates):
                subprocess.run([KINESPEC, "generate", "--style", style, "--duration", "6", "--rate-hz", str(rate),
                                "--seed", str(10 * i + 1), "-o", os.path.join(cls.data, style, f"{style}{i}.bvh")], check=True)
        with open(os.path.join(cls.data, "walk", "walk0.bvh")) as f:
            text = f.read()
        with open(os.path.join(cls.data, "walk", "broken.bvh"), "w") as f:
            f.write(text[: len(text) // 2])  # truncated MOTION data
        cls.out = os.path.join(d, "out")
        cls.proc = subprocess.run([KINESPEC, "study", cls.data, "-o", cls.out, "--cutoffs", "2:6:2", "--k-max", "3",
                                  "--threads", "2"], capture_output=True, text=True, timeout=300)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_ran(self):
        self.assertEqual(self.proc.returncode, 0, self.proc.stderr)
        self.assertIn("spectra", self.proc.stderr)  # progress was shown
        self.assertNotIn("\r", self.proc.stderr)  # stderr is a pipe here: no carriage returns

    def points(self):
        P = {}
        for r in rows(os.path.join(self.out, "points.csv")):
            P.setdefault((r["filter"], float(r["cutoff_hz"])), []).append(r)
        return P

    def test_grid_matches_scikit_learn(self):
        P = self.points()
        grid = rows(os.path.join(self.out, "grid.csv"))
        self.assertEqual(len(grid), 4 * 3 * 4 * 4)
        worst_db = 0
        for g in grid:
            sel = P[(g["filter"], float(g["cutoff_hz"]))]
            X = np.array([[float(r["q1_k" + g["k1"]]), float(r["qc_k" + g["k2"]])] for r in sel])
            y = np.array([r["category"] for r in sel])
            ref = davies_bouldin_score(X, y)
            worst_db = max(worst_db, abs(float(g["db"]) - ref) / ref)
            acc = cross_val_score(NearestCentroid(), X, y, cv=LeaveOneOut()).mean()
            self.assertAlmostEqual(float(g["loo_accuracy"]), acc, places=12, msg=g)
        self.assertLess(worst_db, 1e-11)  # same formula, different summation order

    def test_summary_follows_from_grid(self):
        grid = rows(os.path.join(self.out, "grid.csv"))
        summary = rows(os.path.join(self.out, "summary.csv"))
        self.assertEqual([s["filter"] for s in summary], ["gaussian", "ideal", "butterworth", "chebyshev1"])
        for s in summary:
            sel = [g for g in grid if g["filter"] == s["filter"]]
            unw = min((g for g in sel if g["k1"] == "0" and g["k2"] == "0"), key=lambda g: float(g["db"]))
            best = min(sel, key=lambda g: float(g["db"]))
            self.assertEqual(float(s["db_unweighted"]), float(unw["db"]))
            self.assertEqual(float(s["cutoff_unweighted_hz"]), float(unw["cutoff_hz"]))
            self.assertEqual(float(s["db_min"]), float(best["db"]))
            self.assertEqual((s["k1"], s["k2"]), (best["k1"], best["k2"]))
            self.assertLessEqual(float(s["db_min"]), float(s["db_unweighted"]))
        opt = rows(os.path.join(self.out, "optimized.csv"))
        for o in opt:
            # the real-valued search starts at the best grid point and never ends worse
            self.assertLessEqual(float(o["db"]), float(o["start_db"]) + 1e-12)
            self.assertTrue(0 <= float(o["k1"]) <= 6 and 0 <= float(o["k2"]) <= 6)  # --search-max 2 K

    def test_bootstrap_intervals_match_numpy(self):
        """Each category's clips drawn with replacement (count kept). With 3 clips a category the
        resampled DB and accuracy take few values (gaps between them), so a quantile is checked by
        its rank: the share of 4000 numpy resamples below kinespec's bound is 2.5% (97.5%) within
        2 points (Monte-Carlo error of kinespec's 1000 resamples and ours: ~0.55 points)."""
        P = self.points()
        rng = np.random.default_rng(3)

        def check_rank(samples, value, q, what):
            below = float(np.mean(samples < value - 1e-12))
            at_or_below = float(np.mean(samples <= value + 1e-12))
            self.assertLessEqual(below, q + 0.02, what)
            self.assertGreaterEqual(at_or_below, q - 0.02, what)

        for s in rows(os.path.join(self.out, "summary.csv")):
            sel = P[(s["filter"], float(s["cutoff_hz"]))]
            X = np.array([[float(r["q1_k" + s["k1"]]), float(r["qc_k" + s["k2"]])] for r in sel])
            y = np.array([r["category"] for r in sel])
            groups = [np.flatnonzero(y == c) for c in sorted(set(y))]
            right = np.array([NearestCentroid().fit(X[tr], y[tr]).predict(X[te])[0] == y[te][0]
                              for tr, te in LeaveOneOut().split(X)], float)
            dbs, accs = [], []
            for _ in range(4000):
                idx = np.concatenate([rng.choice(g, size=len(g), replace=True) for g in groups])
                dbs.append(davies_bouldin_score(X[idx], y[idx]))
                accs.append(right[idx].mean())
            dbs, accs = np.array(dbs), np.array(accs)
            f = s["filter"]
            self.assertLessEqual(float(s["db_min_lo"]), float(s["db_min_hi"]))
            check_rank(dbs, float(s["db_min_lo"]), 0.025, f + " DB lo")
            check_rank(dbs, float(s["db_min_hi"]), 0.975, f + " DB hi")
            check_rank(accs, float(s["loo_at_min_lo"]), 0.025, f + " accuracy lo")
            check_rank(accs, float(s["loo_at_min_hi"]), 0.975, f + " accuracy hi")
            self.assertLessEqual(float(s["loo_at_min_lo"]), float(s["loo_at_min"]) + 1e-12)

    def test_report_defines_its_terms_and_concludes(self):
        with open(os.path.join(self.out, "report.md")) as f:
            report = f.read()
        self.assertIn("## Conclusion", report)
        self.assertIn("*Weights' gain*", report)
        self.assertIn("*Search gain*", report)
        self.assertIn("95% bootstrap intervals over the clips", report)
        best = min(rows(os.path.join(self.out, "summary.csv")), key=lambda s: float(s["db_min"]))
        self.assertIn(f"The categories group best with **{best['filter']}**", report)
        self.assertNotIn("| at cut-off |", report)  # no column name repeated for two things

    def test_report_lists_used_and_skipped(self):
        with open(os.path.join(self.out, "report.md")) as f:
            report = f.read()
        for style in ("walk", "punch", "sway"):
            for i in range(3):
                self.assertIn(f"| {style}/{style}{i}.bvh |", report)
        self.assertIn("walk/broken.bvh", report)
        skipped = [r for r in rows(os.path.join(self.out, "clips.csv")) if r["status"] == "skipped"]
        self.assertEqual([r["clip"] for r in skipped], ["walk/broken.bvh"])
        self.assertIn("broken.bvh", skipped[0]["reason"])
        self.assertIn("broken.bvh:", skipped[0]["reason"])  # file:line of the cut
        self.assertIn("frame", skipped[0]["reason"])
        rates = {r["clip"]: float(r["rate_hz"]) for r in rows(os.path.join(self.out, "clips.csv")) if r["status"] == "used"}
        self.assertEqual(set(rates.values()), {30.0, 60.0})  # mixed rates, each at its own
        for s in rows(os.path.join(self.out, "summary.csv")):
            self.assertIn(f"| {s['filter']} |", report)

    def test_figures_exist_and_decode(self):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.image as mpimg
        fig = os.path.join(self.out, "figures")
        names = ["db_vs_cutoff"] + [f"{k}_{f}" for k in ("scatter", "heatmap")
                                    for f in ("gaussian", "ideal", "butterworth", "chebyshev1")]
        for n in names:
            png = os.path.join(fig, n + ".png")
            img = mpimg.imread(png)
            self.assertGreater(img.shape[0], 100)
            self.assertGreater(img.shape[1], 100)
            self.assertGreater(float(np.std(img)), 0.01, n)  # not a blank image
            root = ET.parse(os.path.join(fig, n + ".svg")).getroot()
            self.assertTrue(root.tag.endswith("svg"))

    def test_resample_brings_every_clip_to_one_rate(self):
        out = os.path.join(self.tmp.name, "out_rs")
        r = subprocess.run([KINESPEC, "study", self.data, "-o", out, "--cutoffs", "3:3:1", "--k-max", "1",
                            "--filters", "butterworth", "--resample-hz", "60", "--no-plots"],
                           capture_output=True, text=True, timeout=300)
        self.assertEqual(r.returncode, 0, r.stderr)
        used = [c for c in rows(os.path.join(out, "clips.csv")) if c["status"] == "used"]
        self.assertEqual({float(c["rate_hz"]) for c in used}, {60.0})
        # 180 frames at 30 Hz (frame time 0.033333333 s) -> 6 s at 60 Hz, 358 or 359 frames
        self.assertAlmostEqual({c["clip"]: int(c["frames"]) for c in used}["walk/walk0.bvh"], 359, delta=1)

    def test_bad_arguments(self):
        r = subprocess.run([KINESPEC, "study", self.data, "-o", os.path.join(self.tmp.name, "x"), "--cutoffs", "9:1:1"],
                           capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 2)
        self.assertIn("--cutoffs", r.stderr)
        r = subprocess.run([KINESPEC, "study", os.path.join(self.tmp.name, "nowhere"), "-o", os.path.join(self.tmp.name, "x")],
                           capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 1)
        self.assertIn("not a folder", r.stderr)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    unittest.main(verbosity=2)
