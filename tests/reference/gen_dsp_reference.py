#!/usr/bin/python3
"""Reference values for tests/dsp_*_test.cpp, from numpy / scipy / scikit-learn.

Run with Debian's interpreter (it has python3-numpy, python3-scipy, python3-sklearn):
    /usr/bin/python3 tests/reference/gen_dsp_reference.py
It rewrites the *.txt files beside it. Every line is `tag value value ...`; the tests read them
with tests/reference_file.hpp. The spectrum reference is an independent numpy implementation of
METHOD.md sections 4-5, written from the formulas, not from the C++ code.
"""
import os
import numpy as np
from scipy import signal
from sklearn.metrics import davies_bouldin_score

HERE = os.path.dirname(os.path.abspath(__file__))


def fmt(values):
    return " ".join(repr(float(v)) for v in np.ravel(values))


def filters():
    """Coefficients and complex responses across families, orders 1..10, cut-offs 1..9 Hz."""
    out = []
    for kind in ("butterworth", "chebyshev1"):
        for fs in (30, 60, 120, 240):
            for order in range(1, 11):
                for fc in range(1, 10):
                    if kind == "butterworth":
                        sos = signal.butter(order, fc, fs=fs, output="sos")
                    else:
                        sos = signal.cheby1(order, 0.5, fc, fs=fs, output="sos")
                    freqs = np.concatenate(([0.0, fc * 0.5, fc, fc * 1.5],
                                            np.linspace(fs / 32, fs / 2, 16)))
                    _, h = signal.sosfreqz(sos, worN=freqs, fs=fs)
                    out.append(f"design {kind} {order} {fc} {fs} 0.5")
                    out.append("sos " + fmt(sos))
                    out.append("freqs " + fmt(freqs))
                    out.append("h " + fmt(np.column_stack((h.real, h.imag))))
    return out


def sosfilt_cases():
    rng = np.random.default_rng(20261214)
    out = []
    cases = [("butterworth", 4, 6.0, 120.0), ("chebyshev1", 4, 6.0, 120.0),
             ("butterworth", 3, 2.0, 30.0), ("chebyshev1", 7, 9.0, 240.0)]
    for kind, order, fc, fs in cases:
        if kind == "butterworth":
            sos = signal.butter(order, fc, fs=fs, output="sos")
        else:
            sos = signal.cheby1(order, 0.5, fc, fs=fs, output="sos")
        channels, n = 6, 300
        # positions-like signals: an offset, a slow movement, jitter
        t = np.arange(n) / fs
        x = np.empty((channels, n))
        for c in range(channels):
            x[c] = (rng.uniform(-1, 1) + 0.3 * np.sin(2 * np.pi * rng.uniform(0.2, 3) * t)
                    + 0.02 * rng.standard_normal(n))
        zi = signal.sosfilt_zi(sos)
        y = np.array([signal.sosfilt(sos, x[c], zi=zi * x[c, 0])[0] for c in range(channels)])
        z = np.array([signal.sosfiltfilt(sos, x[c]) for c in range(channels)])
        out.append(f"case {kind} {order} {fc} {fs} 0.5 {channels} {n}")
        out.append("x " + fmt(x))
        out.append("sosfilt " + fmt(y))
        out.append("sosfiltfilt " + fmt(z))
    return out


def freqdomain(x, fs, gain):
    """Frequency-domain filtering with the convention of dsp/offline_filter.hpp."""
    L = len(x)
    pad = L - 1
    left = 2 * x[0] - x[pad:0:-1]
    right = 2 * x[-1] - x[-2:-(pad + 2):-1]
    ext = np.concatenate((left, x, right))
    n = 2
    while n < len(ext):
        n *= 2
    X = np.fft.rfft(ext, n)
    f = np.arange(len(X)) * fs / n
    y = np.fft.irfft(X * gain(f), n)
    return y[pad:pad + L]


def freqdomain_cases():
    rng = np.random.default_rng(7)
    out = []
    fs, n = 60.0, 257
    t = np.arange(n) / fs
    x = 0.5 + np.sin(2 * np.pi * 1.3 * t) + 0.2 * np.sin(2 * np.pi * 11 * t) \
        + 0.05 * rng.standard_normal(n)
    for fam, fc in (("gaussian", 3.0), ("ideal", 4.0)):
        if fam == "gaussian":
            g = lambda f: np.exp(-0.5 * np.log(2) * (f / fc) ** 2)  # noqa: E731
        else:
            g = lambda f: (f <= fc).astype(float)  # noqa: E731
        out.append(f"fcase {fam} {fc} {fs} {n}")
        out.append("x " + fmt(x))
        out.append("y " + fmt(freqdomain(x, fs, g)))
    # Butterworth magnitude applied in the frequency domain
    sos = signal.butter(4, 5.0, fs=fs, output="sos")
    g = lambda f: np.abs(signal.sosfreqz(sos, worN=f, fs=fs)[1])  # noqa: E731
    out.append(f"fcase butterworth 5.0 {fs} {n}")
    out.append("x " + fmt(x))
    out.append("y " + fmt(freqdomain(x, fs, g)))
    return out


def psd_features(v, dt, weights):
    """METHOD.md sections 4-5, written with numpy from the formulas (1-based in the text)."""
    N = len(v)
    nzp = 2048
    while nzp < N:
        nzp *= 2
    n = np.arange(1, N + 1)
    w = 0.5 * (1 - np.cos(2 * np.pi * (n - 1) / (N - 1)))
    S2 = np.sum(w ** 2)
    vw = np.zeros(nzp)
    vw[:N] = v * w
    m = np.arange(1, nzp // 2 + 2)
    V = np.array([np.sum(vw * np.exp(-2j * np.pi * (mm - 1) * np.arange(nzp) / nzp)) for mm in m]) \
        if nzp <= 2048 and N < 200 else np.fft.fft(vw)[: nzp // 2 + 1]
    P = 2 * dt / S2 * np.abs(V) ** 2
    P[0] = dt / S2 * np.abs(V[0]) ** 2
    P[-1] = dt / S2 * np.abs(V[-1]) ** 2
    df = 1.0 / (nzp * dt)
    f = (m - 1) * df
    res = []
    for k1, k2 in weights:
        fw1 = np.where(f == 0, 1.0 if k1 == 0 else 0.0, f ** k1 if k1 else 1.0)
        q1 = np.log(np.sum(P * fw1 * df))
        c1 = (P[2:] - P[:-2]) / (2 * df)
        c2 = (P[2:] - 2 * P[1:-1] + P[:-2]) / df ** 2
        fm = f[1:-1]
        fw2 = fm ** k2 if k2 else np.ones_like(fm)
        qc = np.log(np.sum(np.abs(c2) / (1 + c1 ** 2) ** 1.5 * fw2 * df))
        res.append((k1, k2, q1, qc))
    return nzp, df, S2, P, res


def spectrum_cases():
    rng = np.random.default_rng(42)
    out = []
    weights = [(0, 0), (1, 0), (0, 1), (2, 3), (2.5, 3.7), (10, 10), (0.3, 7.25)]
    for rate, N in ((120.0, 480), (30.0, 100), (120.0, 3000), (60.0, 2048), (240.0, 2049)):
        dt = 1.0 / rate
        t = np.arange(N) * dt
        v = np.abs(1.0 + 0.6 * np.sin(2 * np.pi * 1.7 * t) + 0.3 * np.sin(2 * np.pi * 4.2 * t + 1)
                   + 0.1 * rng.standard_normal(N))
        nzp, df, S2, P, res = psd_features(v, dt, weights)
        out.append(f"spectrum {rate} {N} {nzp} {df!r} {S2!r}")
        out.append("v " + fmt(v))
        out.append("psd " + fmt(P))
        for k1, k2, q1, qc in res:
            out.append(f"features {k1!r} {k2!r} {q1!r} {qc!r}")
    return out


def db_cases():
    rng = np.random.default_rng(1979)
    out = []
    for k, dim, per in ((2, 2, 10), (3, 2, 15), (7, 2, 8), (5, 5, 12), (4, 3, 1 + 5)):
        centers = rng.uniform(-5, 5, size=(k, dim))
        X = np.vstack([c + rng.normal(scale=rng.uniform(0.2, 1.5), size=(per, dim)) for c in centers])
        y = np.repeat(np.arange(k), per)
        perm = rng.permutation(len(y))
        X, y = X[perm], y[perm]
        out.append(f"db {k} {dim} {len(y)} {davies_bouldin_score(X, y)!r}")
        out.append("points " + fmt(X))
        out.append("labels " + " ".join(str(int(v)) for v in y))
    return out


def window_stats_cases():
    """Mean and population variance (numpy, two passes) of random 5-dimensional series over the
    window dsp::WindowStats covers: blocks of B = ceil(window / min(8, window)) samples, the
    block being filled plus as many of the latest complete blocks as fit in `window` samples."""
    rng = np.random.default_rng(2013)
    out = []
    for window, n, scale, offset in ((1, 20, 1.0, 0.0), (7, 60, 0.01, 0.3), (37, 500, 0.05, -1.2),
                                     (240, 700, 0.02, 0.4)):
        x = offset + scale * rng.standard_normal((n, 5))
        b = -(-window // min(8, window))
        out.append(f"series {window} {n} 5")
        out.append("x " + fmt(x))
        for t in range(n):
            pushed = t + 1
            partial = pushed % b
            fit = min(pushed // b, (window - partial) // b)
            covered = partial + fit * b
            w = x[pushed - covered:pushed]
            out.append("mean " + fmt(w.mean(axis=0)))
            out.append("var " + fmt(w.var(axis=0)))
    return out


def np_resample_path(x, points):
    """Points equally spaced along the polyline x (rows), by linear interpolation (numpy)."""
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    want = np.linspace(0.0, cum[-1], points)
    return np.column_stack([np.interp(want, cum, x[:, k]) for k in range(x.shape[1])])


def np_course(x, points):
    p = np_resample_path(x, points)
    steps = np.diff(p, axis=0)
    norms = np.linalg.norm(steps, axis=1, keepdims=True)
    unit = np.where(norms > 1e-12, steps / np.maximum(norms, 1e-300), 0.0)
    unitvec = lambda v: v / np.linalg.norm(v) if np.linalg.norm(v) > 1e-12 else 0 * v
    travel = unitvec(np.abs(steps).sum(axis=0))
    extent = unitvec(p.max(axis=0) - p.min(axis=0))
    return unit, travel, extent


def np_dtw(a, b, w):
    """Dynamic time warping of two sequences of unit steps, local cost 1 - <a_i, b_j>, within
    |i - j| <= w, the cheapest path from (0, 0) to (m - 1, m - 1): the textbook recurrence."""
    m = len(a)
    cost = 1.0 - a @ b.T
    D = np.full((m + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, m + 1):
        for j in range(max(1, i - w), min(m, i + w) + 1):
            D[i, j] = cost[i - 1, j - 1] + min(D[i - 1, j], D[i, j - 1], D[i - 1, j - 1])
    return D[m, m]


def templates_cases():
    """Courses of random walks (uneven steps, some frames repeated) compared as dsp/templates.hpp
    says: resampled by path length, unit steps, banded DTW, the two correction factors."""
    rng = np.random.default_rng(2017)
    out = []
    for rows_a, rows_b, dims, points, band in ((30, 45, 2, 16, 0.2), (60, 25, 5, 16, 0.1),
                                               (120, 90, 51, 16, 0.2), (40, 40, 3, 32, 0.0),
                                               (80, 50, 7, 8, 0.5)):
        a = np.cumsum(rng.normal(size=(rows_a, dims)) * rng.uniform(0.1, 2.0, size=(rows_a, 1)), axis=0)
        b = np.cumsum(rng.normal(size=(rows_b, dims)) * rng.uniform(0.1, 2.0, size=(rows_b, 1)), axis=0)
        a[5] = a[4]  # a frame that does not move
        ua, ta, ea = np_course(a, points)
        ub, tb, eb = np_course(b, points)
        w = int(np.ceil(band * points))
        dtw = np_dtw(ua, ub, w)
        score = dtw / max(0.01, ta @ tb) / max(0.01, ea @ eb)
        out.append(f"case {rows_a} {rows_b} {dims} {points} {band!r} {dtw!r} {score!r}")
        out.append("a " + fmt(a))
        out.append("b " + fmt(b))
        out.append("resampled_a " + fmt(np_resample_path(a, points)))
    return out


def write(name, lines):
    with open(os.path.join(HERE, name), "w") as f:
        f.write("# generated by gen_dsp_reference.py; do not edit\n")
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    write("filters.txt", filters())
    write("sosfilt.txt", sosfilt_cases())
    write("freqdomain.txt", freqdomain_cases())
    write("spectrum.txt", spectrum_cases())
    write("davies_bouldin.txt", db_cases())
    write("window_stats.txt", window_stats_cases())
    write("templates.txt", templates_cases())
