#!/usr/bin/env python3
"""A model of a distributed frame from measured per-brick rates.

Reads one `voxcast render --memory-budget ... --json` line (a bricked
frame: per pass, its voxels and read, upload and GPU ms, and the frame's
samples and pixels) and predicts a frame of a 4096^3 uint16 volume at
2048x2048 on K = 16..256 nodes, one rank each, at a stated network
bandwidth and latency:

- rates: bytes read and uploaded (with skipping built) per second, samples
  per second, from the measured frame; samples per pixel scale with the
  volume's side (rays cross side/measured-side times as many voxels);
- chain (voxcast's compositing now): one frame's passes run one rank after
  another, so its latency is the whole volume's work plus K hand-overs of
  the 20-byte-a-pixel state; successive frames overlap, one every
  (work / K + hand-over);
- banded chain (the next step): the frame in B bands following each other
  down the chain: latency about work / K + (K - 1) bands' work, the same
  bytes in pieces;
- streamed (every frame reads and uploads its bricks, as now) or resident
  (each rank's share stays on its device between frames: render only).

Usage: python3 scripts/ranks-model.py FRAME.json [--bandwidth GBPS] [--latency-us US] [--bands B]
Prints a Markdown table.
"""
import argparse
import json

parser = argparse.ArgumentParser()
parser.add_argument("frame")
parser.add_argument("--bandwidth", type=float, default=10.0, help="GB/s between nodes")
parser.add_argument("--latency-us", type=float, default=5.0)
parser.add_argument("--bands", type=int, default=64)
args = parser.parse_args()

with open(args.frame) as f:
    d = json.load(f)
passes = d["bricks"]["passes"]
size = d["settings"]["size"]
side = d["settings"]["volume_dims"][0]
voxel_bytes = {"uint8": 1, "uint16": 2, "int8": 1, "int16": 2, "float32": 4}[d["settings"]["voxel_type"]]
brick_bytes = sum(p["voxels"][0] * p["voxels"][1] * p["voxels"][2] for p in passes) * voxel_bytes
read_rate = brick_bytes / (sum(p["read_ms"] for p in passes) / 1e3)
upload_rate = brick_bytes / (sum(p["upload_ms"] for p in passes) / 1e3)
sample_rate = d["samples"] / (sum(p["gpu_ms"] or 0 for p in passes) / 1e3)
samples_per_pixel = d["samples"] / (size[0] * size[1])

target_side, target_pixels = 4096, 2048 * 2048
volume = target_side**3 * 2
samples = target_pixels * samples_per_pixel * target_side / side
render = samples / sample_rate
stream = volume / read_rate + volume / upload_rate
state = target_pixels * 20
hand_over = state / (args.bandwidth * 1e9) + args.latency_us * 1e-6

print(f"Measured: {brick_bytes / 2**20:.0f} MiB of bricks read at {read_rate / 1e9:.2f} GB/s, "
      f"uploaded with skipping at {upload_rate / 1e9:.2f} GB/s, {sample_rate / 1e6:.1f} M samples/s, "
      f"{samples_per_pixel:.0f} samples a pixel at {side} voxels a side.")
print(f"Model: 4096^3 uint16 ({volume / 2**30:.0f} GiB), 2048x2048, {samples / 1e9:.1f} G samples a frame, "
      f"{args.bandwidth:g} GB/s and {args.latency_us:g} us between nodes ({hand_over * 1e3:.1f} ms a hand-over), {args.bands} bands.")
print()
print("| nodes | GiB a node | chain latency s, streamed | chain s a frame, streamed | chain latency s, resident | chain s a frame, resident | banded latency s, resident |")
print("|---|---|---|---|---|---|---|")
for k in (16, 32, 64, 128, 256):
    streamed = stream + render
    latency_streamed = streamed + k * hand_over
    per_frame_streamed = streamed / k + hand_over
    latency_resident = render + k * hand_over
    per_frame_resident = render / k + hand_over
    band = render / k / args.bands
    banded = render / k + (k - 1) * (band + hand_over / args.bands)
    print(f"| {k} | {volume / k / 2**30:.1f} | {latency_streamed:.0f} | {per_frame_streamed:.1f} | "
          f"{latency_resident:.1f} | {per_frame_resident:.2f} | {banded:.2f} |")
