#!/usr/bin/python3
"""Figures of a `kinespec study` run, drawn from its CSVs with matplotlib (Debian's
python3-matplotlib). usage: /usr/bin/python3 tools/study_plots.py OUTDIR

Writes OUTDIR/figures/{scatter_F,heatmap_F}.{svg,png} per filter F and db_vs_cutoff.{svg,png}.
"""
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.ticker import FormatStrFormatter  # noqa: E402


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def num(x):
    return float("nan") if x in ("", "nan") else float(x)


def save(fig, outdir, name):
    for ext in ("svg", "png"):
        fig.savefig(os.path.join(outdir, "figures", f"{name}.{ext}"), dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(outdir):
    summary = rows(os.path.join(outdir, "summary.csv"))
    grid = rows(os.path.join(outdir, "grid.csv"))
    points = rows(os.path.join(outdir, "points.csv"))
    os.makedirs(os.path.join(outdir, "figures"), exist_ok=True)
    cats = sorted({p["category"] for p in points})
    colors = {c: plt.get_cmap("tab10")(i % 10) for i, c in enumerate(cats)}
    markers = "osD^vP*Xh<>"

    def pts(filt, cutoff, k1, k2):
        sel = [p for p in points if p["filter"] == filt and num(p["cutoff_hz"]) == cutoff]
        return [(p["category"], num(p[f"q1_k{k1}"]), num(p[f"qc_k{k2}"])) for p in sel]

    def db_at(filt, cutoff, k1, k2):
        for g in grid:
            if g["filter"] == filt and num(g["cutoff_hz"]) == cutoff and int(g["k1"]) == k1 and int(g["k2"]) == k2:
                return num(g["db"]), num(g["loo_accuracy"])
        return float("nan"), float("nan")

    for s in summary:
        f = s["filter"]
        fig, axes = plt.subplots(1, 2, figsize=(12, 5.2))
        panels = [("no weights", num(s["cutoff_unweighted_hz"]), 0, 0),
                  ("best weights", num(s["cutoff_hz"]), int(s["k1"]), int(s["k2"]))]
        for ax, (title, cut, k1, k2) in zip(axes, panels):
            P = pts(f, cut, k1, k2)
            for i, c in enumerate(cats):
                xs = [x for cc, x, y in P if cc == c]
                ys = [y for cc, x, y in P if cc == c]
                if not xs:
                    continue
                ax.scatter(xs, ys, s=28, color=colors[c], marker=markers[i % len(markers)], label=c, alpha=0.85,
                           edgecolor="white", linewidth=0.5)
                ax.scatter([sum(xs) / len(xs)], [sum(ys) / len(ys)], s=220, color=colors[c], marker="X",
                           edgecolor="black", linewidth=1.2, zorder=5)
            db, loo = db_at(f, cut, k1, k2)
            ax.set_title(f"{f} ({s['application']}), cut-off {cut:g} Hz, {title}: k1={k1}, k2={k2}\n"
                         f"Davies-Bouldin {db:.3f}, leave-one-out accuracy {100 * loo:.0f}%", fontsize=10)
            ax.set_xlabel(f"q1: motion intensity  ln(sum P(f) f^{k1} df)")
            ax.set_ylabel(f"qc: motion complexity  ln(sum curvature f^{k2} df)")
            ax.grid(alpha=0.3)
        fig.suptitle("Each panel has its own axes: a weight changes what q1 and qc measure (f^k scales them), "
                     "and the panels are at the cut-offs where each is best", fontsize=9, y=0.995)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="center right", title="category (X = centroid)", frameon=False)
        fig.subplots_adjust(right=0.86, wspace=0.25)
        save(fig, outdir, f"scatter_{f}")

        cut = num(s["cutoff_hz"])
        sel = [g for g in grid if g["filter"] == f and num(g["cutoff_hz"]) == cut]
        kmax = max(int(g["k1"]) for g in sel)
        M = [[float("nan")] * (kmax + 1) for _ in range(kmax + 1)]
        for g in sel:
            M[int(g["k2"])][int(g["k1"])] = num(g["db"])
        # Log colour scale from the minimum up to the 90th percentile, higher values in the top
        # colour (an outlier would otherwise own the scale and hide the region of the minimum).
        finite = sorted(v for row in M for v in row if not math.isnan(v) and v > 0)
        lo = finite[0] if finite else 1e-3
        hi = finite[int(0.9 * (len(finite) - 1))] if finite else 1.0
        hi = max(hi, lo * 1.01)
        fig, ax = plt.subplots(figsize=(6.4, 5.2))
        im = ax.imshow(M, origin="lower", cmap="viridis_r", aspect="equal", norm=LogNorm(vmin=lo, vmax=hi))
        ax.scatter([int(s["k1"])], [int(s["k2"])], marker="*", s=260, color="red", edgecolor="white", label="minimum")
        ax.set_xlabel("k1 (frequency weight of q1)")
        ax.set_ylabel("k2 (frequency weight of qc)")
        ax.set_xticks(range(kmax + 1))
        ax.set_yticks(range(kmax + 1))
        ax.set_title(f"{f}: Davies-Bouldin over (k1, k2) at {cut:g} Hz (lower is better)\n"
                     f"minimum {num(s['db_min']):.3f} at k1={s['k1']}, k2={s['k2']}", fontsize=10)
        cb = fig.colorbar(im, ax=ax, extend="max",
                          label=f"Davies-Bouldin index (log scale; above {hi:.3g}: the top colour)")
        cb.ax.yaxis.set_major_formatter(FormatStrFormatter("%.3g"))  # plain numbers, not 2x10^0
        cb.ax.yaxis.set_minor_formatter(FormatStrFormatter("%.3g"))
        ax.legend(loc="upper right", fontsize=8)
        save(fig, outdir, f"heatmap_{f}")

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for i, s in enumerate(summary):
        f = s["filter"]
        sel = [g for g in grid if g["filter"] == f]
        cuts = sorted({num(g["cutoff_hz"]) for g in sel})
        unw = [min(num(g["db"]) for g in sel if num(g["cutoff_hz"]) == c and g["k1"] == "0" and g["k2"] == "0") for c in cuts]
        best = [min((num(g["db"]) for g in sel if num(g["cutoff_hz"]) == c and not math.isnan(num(g["db"]))), default=float("nan"))
                for c in cuts]
        col = plt.get_cmap("tab10")(i)
        ax.plot(cuts, best, "-o", color=col, label=f"{f}: best weights")
        ax.plot(cuts, unw, "--", color=col, alpha=0.7, label=f"{f}: no weights")
    ax.set_xlabel("cut-off frequency (Hz)")
    ax.set_ylabel("Davies-Bouldin index (lower is better)")
    ax.set_title("Grouping of the categories against the jitter filter's cut-off")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    save(fig, outdir, "db_vs_cutoff")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
