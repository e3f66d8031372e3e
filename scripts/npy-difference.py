#!/usr/bin/env python3
"""The largest difference of any value between two float32 .npy files of
the same shape (voxcast render --out-float), without NumPy.

Usage: python3 scripts/npy-difference.py A.npy B.npy
"""
import array
import struct
import sys


def floats(path):
    """The values of a version 1 .npy file of little-endian float32."""
    data = open(path, "rb").read()
    if data[:6] != b"\x93NUMPY" or data[6] != 1 or b"'<f4'" not in data[:128]:
        sys.exit(f"{path}: not a version 1 float32 .npy file")
    header = struct.unpack("<H", data[8:10])[0]
    values = array.array("f")
    values.frombytes(data[10 + header:])
    return values


def difference(a, b):
    x, y = floats(a), floats(b)
    if len(x) != len(y):
        sys.exit(f"{a} and {b} hold {len(x)} and {len(y)} values")
    return max((abs(p - q) for p, q in zip(x, y)), default=0.0)


if __name__ == "__main__":
    print(difference(sys.argv[1], sys.argv[2]))
