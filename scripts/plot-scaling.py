#!/usr/bin/env python3
"""Plots the figures of docs/bricks.md from the rows the scaling scripts
wrote to target/scaling/ (scripts/scaling-plots.sh runs them all):

- bricks-scaling.png: frame time against brick count, and its parts;
- ranks-scaling.png: one frame's latency and the messages a rank sends
  against the number of ranks, for each way of compositing;
- ranks-model.png: the model's latency against nodes, at the measured
  device's rates and at 100 times them.

Usage: python3 scripts/plot-scaling.py DATA_DIR OUT_DIR (needs matplotlib)
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

data, out = Path(sys.argv[1]), Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
commit = (data / "commit").read_text().strip()
device = (data / "device").read_text().strip()


def lines(name):
    return [json.loads(line) for line in (data / name).read_text().splitlines() if line]


def finish(fig, name, title):
    fig.suptitle(f"{title}\n{device}, at {commit}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    print(f"wrote {out / name}")


bricks = [r for r in lines("bricks.jsonl") if r["budget"] != "unbricked"]
fig, ax = plt.subplots(figsize=(7, 3.8))
for key, label in [("frame_ms", "frame"), ("read_ms", "read"), ("upload_ms", "upload and skipping"), ("gpu_ms", "passes (GPU)")]:
    # A resident brick reads and uploads nothing: no point on a log axis.
    rows = [r for r in bricks if r[key] > 0]
    ax.plot([r["bricks"] for r in rows], [r[key] for r in rows], marker="o", label=label)
ax.set_xscale("log", base=2)
ax.set_yscale("log")
ax.set_xlabel("bricks (memory budgets from 64 MiB to 3 MiB)")
ax.set_ylabel("ms")
ax.legend(fontsize=8)
finish(fig, "bricks-scaling.png", "Bricked frame against brick count: engine 256^3 at 256x256, x5")

ranks = lines("ranks.jsonl")
ways = list(dict.fromkeys(r["way"] for r in ranks))
fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.8))
for way in ways:
    rows = [r for r in ranks if r["way"] == way]
    k = [r["ranks"] for r in rows]
    left.plot(k, [r["frame_ms"] for r in rows], marker="o", label=way)
    right.plot(k, [r["messages"] for r in rows], marker="o", label=way)
sent = sorted({r["sent_bytes"] for r in ranks if r["ranks"] > 1})
right.set_title(f"bytes the busiest rank sends: {', '.join(str(b) for b in sent)}", fontsize=8)
for ax, label in [(left, "one frame's latency, ms"), (right, "messages the busiest rank sends")]:
    ax.set_xscale("log", base=2)
    ax.set_xticks([1, 2, 4], ["1", "2", "4"])
    ax.set_xlabel("ranks")
    ax.set_ylabel(label)
left.legend(fontsize=7)
finish(fig, "ranks-scaling.png", "MPI ranks: engine at 512x512, x16, one lavapipe thread a rank")

fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), sharex=True)
for ax, name in zip(axes, ["model-1.json", "model-100.json"]):
    model = json.loads((data / name).read_text())
    rows = model["rows"]
    nodes = [r["nodes"] for r in rows]
    for key, label in [("chain_one_band_s", "chain, 1 band"), ("chain_banded_s", "chain, 4K bands"), ("binary_swap_s", "binary swap")]:
        ax.plot(nodes, [r[key] for r in rows], marker="o", label=label)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("nodes")
    ax.set_ylabel("one frame's latency, s")
    ax.set_title(f"{model['speedup']:g}x the measured sample rate", fontsize=8)
axes[0].legend(fontsize=7)
finish(fig, "ranks-model.png", "Model: 4096^3 uint16 at 2048x2048, resident bricks, 10 GB/s, 5 us")
