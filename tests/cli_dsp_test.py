#!/usr/bin/python3
"""`kinespec design` and `kinespec spectrum` as a user runs them: real processes, real files,
checked against scipy / numpy computed here and now (not against stored numbers).

usage: /usr/bin/python3 tests/cli_dsp_test.py PATH/TO/kinespec
"""
import json
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np
from scipy import signal

KINESPEC = None


def run(*args):
    return subprocess.run([KINESPEC, *args], capture_output=True, text=True, timeout=60)


class Design(unittest.TestCase):
    def test_json_matches_scipy_response(self):
        for kind, order, fc, fs in (("butterworth", 4, 6, 120), ("chebyshev1", 5, 3, 60),
                                    ("butterworth", 1, 9, 30), ("chebyshev1", 10, 1, 240)):
            r = run("design", "--filter", kind, "--order", str(order), "--cutoff-hz", str(fc),
                    "--rate-hz", str(fs), "--json")
            self.assertEqual(r.returncode, 0, r.stderr)
            out = json.loads(r.stdout)
            sos = np.array(out["sos"])
            self.assertEqual(sos.shape, ((order + 1) // 2, 6))
            ref = (signal.butter(order, fc, fs=fs, output="sos") if kind == "butterworth"
                   else signal.cheby1(order, 0.5, fc, fs=fs, output="sos"))
            f = np.linspace(0, fs / 2, 200)
            _, h1 = signal.sosfreqz(sos, worN=f, fs=fs)
            _, h2 = signal.sosfreqz(ref, worN=f, fs=fs)
            np.testing.assert_allclose(h1, h2, rtol=0, atol=1e-9)
            _, hc = signal.sosfreqz(ref, worN=[fc], fs=fs)
            self.assertAlmostEqual(out["gain_at_cutoff"], abs(hc[0]), places=10)

    def test_text_output_lists_sections(self):
        r = run("design", "--filter", "butterworth", "--order", "4", "--cutoff-hz", "6",
                "--rate-hz", "120")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("gain at cut-off: 0.7071067811", r.stdout)
        self.assertEqual(len([l for l in r.stdout.splitlines() if l.split()[:1] == ["1"]]), 1)

    def test_bad_parameters_are_named(self):
        cases = [(["--order", "0"], "order = 0"), (["--order", "11"], "order = 11"),
                 (["--cutoff-hz", "60"], "Nyquist"), (["--rate-hz", "-5"], "sample_rate_hz = -5"),
                 (["--cutoff-hz", "abc"], "'abc' is not a finite number")]
        for extra, needle in cases:
            args = {"--filter": "butterworth", "--order": "4", "--cutoff-hz": "6", "--rate-hz": "120"}
            for k, v in zip(extra[::2], extra[1::2]):
                args[k] = v
            flat = [x for kv in args.items() for x in kv]
            r = run("design", *flat)
            self.assertEqual(r.returncode, 2, (extra, r.stdout))
            self.assertIn(needle, r.stderr)
        r = run("design", "--filter", "bessel", "--cutoff-hz", "6", "--rate-hz", "120")
        self.assertEqual(r.returncode, 2)
        self.assertIn("bessel", r.stderr)
        r = run("design", "--filter", "butterworth", "--cutoff-hz", "6", "--rate-hz", "120", "--bogus")
        self.assertEqual(r.returncode, 2)
        self.assertIn("--bogus", r.stderr)


def numpy_features(v, dt, k1, k2):
    N = len(v)
    nzp = 2048
    while nzp < N:
        nzp *= 2
    w = np.hanning(N)  # numpy's Hann: 0.5 - 0.5 cos(2 pi n / (N - 1)), the same window
    S2 = np.sum(w ** 2)
    V = np.fft.rfft(v * w, nzp)
    P = 2 * dt / S2 * np.abs(V) ** 2
    P[0] /= 2
    P[-1] /= 2
    df = 1 / (nzp * dt)
    f = np.arange(len(P)) * df
    q1 = np.log(np.sum(P * (f ** k1 if k1 else 1) * df))
    c1 = (P[2:] - P[:-2]) / (2 * df)
    c2 = (P[2:] - 2 * P[1:-1] + P[:-2]) / df ** 2
    qc = np.log(np.sum(np.abs(c2) / (1 + c1 ** 2) ** 1.5 * (f[1:-1] ** k2 if k2 else 1) * df))
    return nzp, df, q1, qc, P


class Spectrum(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()

    def tearDown(self):
        self.tmp.cleanup()

    def write(self, name, text):
        p = os.path.join(self.tmp.name, name)
        with open(p, "w") as f:
            f.write(text)
        return p

    def test_features_match_numpy(self):
        rng = np.random.default_rng(3)
        for n, rate, k1, k2 in ((480, 120.0, 0, 0), (3000, 120.0, 2, 3), (90, 30.0, 1.5, 0.25)):
            v = np.abs(1 + np.sin(np.arange(n) * 0.2) + 0.1 * rng.standard_normal(n))
            p = self.write("v.txt", "# speed\n" + "\n".join(repr(x) for x in v) + "\n\n")
            r = run("spectrum", "--speed", p, "--rate-hz", str(rate), "--k1", str(k1), "--k2",
                    str(k2), "--json", "--psd")
            self.assertEqual(r.returncode, 0, r.stderr)
            out = json.loads(r.stdout)
            nzp, df, q1, qc, P = numpy_features(v, 1 / rate, k1, k2)
            self.assertEqual(out["n"], n)
            self.assertEqual(out["n_zp"], nzp)
            self.assertAlmostEqual(out["df_hz"], df, places=14)
            self.assertLess(abs(out["q1"] - q1), 1e-9 * abs(q1))
            self.assertLess(abs(out["qc"] - qc), 1e-9 * abs(qc))
            np.testing.assert_allclose(out["psd"], P, rtol=0, atol=1e-12 * P.max())

    def test_bad_files_name_file_and_line(self):
        p = self.write("bad.txt", "1.0\n2.0\nnot-a-number\n")
        r = run("spectrum", "--speed", p, "--rate-hz", "120")
        self.assertEqual(r.returncode, 1)
        self.assertIn("bad.txt:3", r.stderr)
        self.assertIn("not-a-number", r.stderr)
        p = self.write("nan.txt", "1.0\nnan\n")
        r = run("spectrum", "--speed", p, "--rate-hz", "120")
        self.assertEqual(r.returncode, 1)
        self.assertIn("nan.txt:2", r.stderr)
        p = self.write("inf.txt", "1.0\ninf\n3\n")
        r = run("spectrum", "--speed", p, "--rate-hz", "120")
        self.assertIn("inf.txt:2", r.stderr)
        for body, needle in (("", "0 value"), ("1.5\n", "1 value")):
            p = self.write("short.txt", body)
            r = run("spectrum", "--speed", p, "--rate-hz", "120")
            self.assertEqual(r.returncode, 1)
            self.assertIn(needle, r.stderr)
        p = self.write("still.txt", "0\n0\n0\n0\n")
        r = run("spectrum", "--speed", p, "--rate-hz", "120")
        self.assertEqual(r.returncode, 1)
        self.assertIn("no motion", r.stderr)
        r = run("spectrum", "--speed", os.path.join(self.tmp.name, "missing.txt"), "--rate-hz", "120")
        self.assertEqual(r.returncode, 1)
        self.assertIn("cannot open", r.stderr)
        r = run("spectrum", "--speed", p, "--rate-hz", "-1")
        self.assertEqual(r.returncode, 2)

    def test_help(self):
        for sub in ("design", "spectrum"):
            r = run(sub, "--help")
            self.assertEqual(r.returncode, 0)
            self.assertIn("usage: kinespec " + sub, r.stdout)
        r = run("--help")
        self.assertEqual(r.returncode, 0)
        self.assertIn("design", r.stdout)
        self.assertEqual(run("nonsense").returncode, 2)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    unittest.main(verbosity=2)
