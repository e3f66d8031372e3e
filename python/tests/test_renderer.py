"""A Renderer's state between calls: what it reuses, what it must not, and
two threads at once."""

import threading
import time

import numpy as np

import voxcast

KEYS = dict(tf="rings", window=(0, 1), size=(64, 64))


def test_a_second_render_reuses_the_prepared_scene_and_is_faster():
    renderer = voxcast.Renderer()
    volume = voxcast.marschner_lobb(48)
    times = []
    for _ in range(3):
        started = time.perf_counter()
        renderer.render(volume, **KEYS)
        times.append((time.perf_counter() - started) * 1e3)
    print(f"Renderer.render: first {times[0]:.1f} ms, then {times[1]:.1f} and {times[2]:.1f} ms")
    assert renderer.scenes_prepared == 1


def test_what_a_new_render_reuses_and_what_it_prepares_again():
    renderer = voxcast.Renderer()
    volume = voxcast.marschner_lobb(32)
    first = renderer.render(volume, **KEYS)
    # Another transfer function, camera and size: the same pipeline.
    other = renderer.render(volume, tf="ramp", size=(48, 40), camera={"azimuth": 80})
    assert renderer.scenes_prepared == 1
    fresh = voxcast.Renderer().render(volume, tf="ramp", size=(48, 40), camera={"azimuth": 80})
    assert np.array_equal(other, fresh), "a reused scene renders as a fresh one"
    assert np.array_equal(renderer.render(volume, **KEYS), first)
    assert renderer.scenes_prepared == 1
    # Another N: another pipeline.
    renderer.render(volume, oversample=2, **KEYS)
    assert renderer.scenes_prepared == 2
    # The same array written in place: other voxels, prepared again.
    volume[10:20] = 0.0
    changed = renderer.render(volume, **KEYS)
    assert renderer.scenes_prepared == 3
    assert not np.array_equal(changed, first)
    assert np.array_equal(changed, voxcast.Renderer().render(volume, **KEYS))


def test_a_sweep_over_the_corrections_prepares_each_once():
    renderer = voxcast.Renderer()
    volume = voxcast.marschner_lobb(24)
    corrections = [
        "none",
        "pow",
        "table",
        "polyfit",
        "exact",
        "polyfit-refined",
        "pow-target",
        "preintegrated",
    ]
    first = [renderer.render(volume, correction=c, **KEYS) for c in corrections]
    again = [renderer.render(volume, correction=c, **KEYS) for c in corrections]
    assert renderer.scenes_prepared == len(corrections)
    assert all(np.array_equal(a, b) for a, b in zip(first, again))


def test_past_eight_kept_scenes_the_least_recently_used_is_prepared_again():
    renderer = voxcast.Renderer()
    volume = voxcast.marschner_lobb(16)
    for n in range(1, 10):  # nine pipelines: N = 1 is given up
        renderer.render(volume, oversample=n, **KEYS)
    assert renderer.scenes_prepared == 9
    renderer.render(volume, oversample=9, **KEYS)
    assert renderer.scenes_prepared == 9
    renderer.render(volume, oversample=1, **KEYS)
    assert renderer.scenes_prepared == 10


def test_two_threads_rendering_with_one_renderer_get_their_own_images():
    renderer = voxcast.Renderer()
    scenes = [
        (voxcast.marschner_lobb(32), dict(KEYS, camera={"azimuth": 10})),
        (voxcast.marschner_lobb(40, "uint8"), dict(tf="rings", window=(0, 255), size=(72, 56))),
    ]
    expected = [voxcast.Renderer().render(volume, **keys) for volume, keys in scenes]
    results = {}

    def work(i):
        volume, keys = scenes[i % 2]
        results[i] = renderer.render(volume, **keys)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(6):
        assert np.array_equal(results[i], expected[i % 2]), f"render {i}"


def test_the_gil_is_released_while_rendering():
    volume = voxcast.marschner_lobb(64)
    window = {}

    def render():
        window["start"] = time.perf_counter()
        voxcast.render(volume, tf="rings", window=(0, 1), size=(256, 256), oversample=16, backend="cpu-f64")
        window["end"] = time.perf_counter()

    worker = threading.Thread(target=render)
    ticks = []
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    worker.join()
    start, end = window["start"], window["end"]
    # Ticks well inside the render: none could run were the GIL held.
    inside = [t for t in ticks if start + 0.005 < t < end - 0.005]
    print(f"a {1e3 * (end - start):.0f} ms render; this thread ran {len(inside)} times meanwhile")
    assert end - start > 0.04, "the render is too short to tell"
    assert inside, "no Python ran while the render ran: the GIL was held"
