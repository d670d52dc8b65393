#!/usr/bin/env python3
"""Plots for `ssvis eval`: reads eval.json, writes PNGs next to REPORT.md.

    python3 tools/plot_eval.py out/eval/eval.json out/eval

fig4_psnr_curves.png  PSNR against the normalized parameter, every scene, both rules
fig4_heatmap.png      the same as the paper's Fig. 4: per scene and rule, min blue .. max red
fig5_comparison.png   depth tuned per scene minus density at the fixed p'^, with the 0.2 dB band
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main(path, out):
    with open(path) as f:
        ev = json.load(f)
    scenes = ev["scenes"]
    names = [s["name"] for s in scenes]
    rules = [
        ("depth", "depth rule: p^ = p / p0", np.array(ev["depth_params"]) / ev["depth_p0"]),
        ("density", "density rule: p'^ = p' / p'0", np.array(ev["density_params"]) / ev["density_p0"]),
    ]

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for ax, (key, title, x) in zip(axes, rules):
        for s in scenes:
            style = "-" if s["view"] == "A" else "--"
            ax.plot(x, s[key + "_psnr"], style, marker="o", ms=3, label=s["name"])
        ax.set_xscale("log")
        ax.axvline(1.0, color="gray", lw=0.5)
        ax.set_title(title)
        ax.set_xlabel("normalized parameter")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("depth PSNR against the reference (dB)")
    axes[1].axvline(ev["density_fixed"], color="black", lw=0.8, ls=":")
    axes[1].legend(ncol=2, fontsize=8)
    fig.tight_layout()
    fig.savefig(f"{out}/fig4_psnr_curves.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, (key, title, x) in zip(axes, rules):
        m = np.array([s[key + "_psnr"] for s in scenes], dtype=float)
        lo = m.min(axis=1, keepdims=True)
        hi = m.max(axis=1, keepdims=True)
        norm = (m - lo) / np.where(hi > lo, hi - lo, 1)
        ax.imshow(norm, cmap="coolwarm", aspect="auto")
        ax.set_yticks(range(len(names)), names)
        ax.set_xticks(range(len(x)), [f"{v:.2g}" for v in x], rotation=60, fontsize=8)
        for i, s in enumerate(scenes):
            j = int(np.argmax(m[i]))
            ax.text(j, i, "x", ha="center", va="center", color="black")
        ax.set_title(title + " (per scene: min blue, max red; x = peak)")
        ax.set_xlabel("normalized parameter")
    fig.tight_layout()
    fig.savefig(f"{out}/fig4_heatmap.png", dpi=110)
    plt.close(fig)

    d = [s["depth_best_psnr"] - s["density_fixed_psnr"] for s in scenes]
    colors = ["tab:red" if v > 0.2 else "tab:blue" if v < -0.2 else "tab:gray" for v in d]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(names, d, color=colors)
    ax.axhspan(-0.2, 0.2, color="gray", alpha=0.2)
    ax.axhline(0, color="black", lw=0.5)
    ax.set_ylabel("depth (tuned) - density (p'^ = %g), dB" % ev["density_fixed"])
    ax.set_title("red: tuned depth better by > 0.2 dB; blue: density better; gray: same")
    fig.tight_layout()
    fig.savefig(f"{out}/fig5_comparison.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_eval.py EVAL_JSON OUT_DIR")
    main(sys.argv[1], sys.argv[2])
