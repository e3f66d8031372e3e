"""What reading an array costs in memory: the process's peak resident size
before and after one render of a 512^3 uint8 volume, C-ordered (read in
place) and Fortran-ordered (copied once into C order), each in a process of
its own. Run by scripts/python-overhead.sh."""

import resource
import subprocess
import sys

import numpy as np

import voxcast


def peak_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def one(layout):
    order = "F" if layout == "fortran" else "C"
    volume = np.zeros((512, 512, 512), np.uint8, order=order)
    volume[100:400, 100:400, 100:400] = 200
    renderer = voxcast.Renderer(validation=False)
    before = peak_mib()
    renderer.render(volume, size=(64, 64), skip_empty=False)
    print(f"{layout:>10}: volume {volume.nbytes / 2**20:.0f} MiB, peak {before:.0f} MiB before the render, "
          f"{peak_mib():.0f} MiB after (+{peak_mib() - before:.0f})")


if __name__ == "__main__":
    if len(sys.argv) > 1:
        one(sys.argv[1])
    else:
        for layout in ("C-ordered", "fortran"):
            subprocess.run([sys.executable, __file__, layout], check=True)
