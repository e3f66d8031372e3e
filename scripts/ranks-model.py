#!/usr/bin/env python3
"""A model of a distributed frame from measured per-brick rates.

Reads one `voxcast render --memory-budget ... --json` line (a bricked
frame: per pass, its voxels and read, upload and GPU ms, and the frame's
samples and pixels) and predicts one frame's latency for a 4096^3 uint16
volume at 2048x2048 on K = 16..256 nodes, one rank each, at a stated
network bandwidth and latency:

- rates: bytes read and uploaded (with skipping built) per second, samples
  per second, from the measured frame (times --speedup, for a device that
  many times faster); samples per pixel scale with the volume's side (rays
  cross side/measured-side times as many voxels);
- chain, streamed: every brick read and uploaded each frame, the ranks'
  passes one after another (one band), K hand-overs of the 20-byte-a-pixel
  state;
- chain, 1 band, resident (each rank's share stays on its device): the
  passes alone, still one rank after another;
- chain, B bands, resident (voxcast's default: B = 4K, at most a band a
  row): a pipeline of B + K - 1 stages, each a rank's band: its share of
  the passes, a pass's fixed cost (--pass-us) and the band's hand-over;
- binary swap, resident: every rank's passes at once, then log2 K rounds
  (a message of half the rows held, and compositing them at --composite-gbps),
  then rank 0 receiving the other K - 1 shares one after another.

Usage: python3 scripts/ranks-model.py FRAME.json [--bandwidth GBPS]
  [--latency-us US] [--pass-us US] [--speedup X] [--json-out FILE]
Prints a Markdown table; --json-out also writes its rows.
"""
import argparse
import json
import math

parser = argparse.ArgumentParser()
parser.add_argument("frame")
parser.add_argument("--bandwidth", type=float, default=10.0, help="GB/s between nodes")
parser.add_argument("--latency-us", type=float, default=5.0, help="a message's latency")
parser.add_argument("--pass-us", type=float, default=20.0, help="a pass's submission and wait")
parser.add_argument("--composite-gbps", type=float, default=5.0, help="host compositing, GB/s of state")
parser.add_argument("--speedup", type=float, default=1.0, help="the device's sample rate over the measured one")
parser.add_argument("--json-out")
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
measured_rate = d["samples"] / (sum(p["gpu_ms"] or 0 for p in passes) / 1e3)
sample_rate = measured_rate * args.speedup
samples_per_pixel = d["samples"] / (size[0] * size[1])

target_side, height = 4096, 2048
target_pixels = height * height
volume = target_side**3 * 2
samples = target_pixels * samples_per_pixel * target_side / side
render = samples / sample_rate
stream = volume / read_rate + volume / upload_rate
state = target_pixels * 20
latency = args.latency_us * 1e-6
pass_cost = args.pass_us * 1e-6


def send(nbytes):
    return nbytes / (args.bandwidth * 1e9) + latency


print(f"Measured: {brick_bytes / 2**20:.0f} MiB of bricks read at {read_rate / 1e9:.2f} GB/s, "
      f"uploaded with skipping at {upload_rate / 1e9:.2f} GB/s, {measured_rate / 1e6:.1f} M samples/s, "
      f"{samples_per_pixel:.0f} samples a pixel at {side} voxels a side.")
print(f"Model: 4096^3 uint16 ({volume / 2**30:.0f} GiB), 2048x2048, {samples / 1e9:.1f} G samples a frame "
      f"at {sample_rate / 1e9:.2f} G samples/s ({args.speedup:g}x the measured), {args.bandwidth:g} GB/s and "
      f"{args.latency_us:g} us between nodes ({send(state) * 1e3:.1f} ms a state), {args.pass_us:g} us a pass, "
      f"compositing at {args.composite_gbps:g} GB/s.")
print()
print("| nodes | GiB a node | chain, streamed s | chain, 1 band s | chain, bands | chain, 4K bands s | binary swap s |")
print("|---|---|---|---|---|---|---|")
rows = []
for k in (16, 32, 64, 128, 256):
    streamed = stream + render + k * send(state)
    one_band = render + k * (send(state) + pass_cost)
    bands = min(4 * k, height)
    stage = render / k / bands + pass_cost + send(state / bands)
    banded = (bands + k - 1) * stage
    swap = render / k + pass_cost
    held = state
    for _ in range(int(math.log2(k))):
        held /= 2
        swap += send(held) + held / (args.composite_gbps * 1e9)
    swap += (k - 1) * send(state / k)
    row = {"nodes": k, "gib_a_node": volume / k / 2**30, "chain_streamed_s": streamed,
           "chain_one_band_s": one_band, "bands": bands, "chain_banded_s": banded, "binary_swap_s": swap}
    rows.append(row)
    print(f"| {k} | {row['gib_a_node']:.1f} | {streamed:.0f} | {one_band:.2f} | {bands} | {banded:.3f} | {swap:.3f} |")
if args.json_out:
    with open(args.json_out, "w") as f:
        json.dump({"speedup": args.speedup, "rows": rows}, f)
