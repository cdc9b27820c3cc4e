"""Benchmark of one frame of the activity animation (app/viewer/activity.py).

Per frame the view computes the stress map of one sample (stress field at every vertex
of the sphere, colours) and sends the coloured sphere as binary glTF. Prints, for the
shipped synthetic walking cycle (101 samples) and the animation's mesh
(:data:`~app.viewer.activity.ANIMATION_RINGS`) against the stress view's default 48
rings, measured side by side in one run: the time of one frame (description and glTF)
and the glTF's size, i.e. the websocket traffic per frame at the play rate. Also the
time to recompute the series from the kept inputs (what each viewer connection does).

Run: ``PYTHONPATH=. .venv/bin/python bench/bench_activity_frames.py [--repeat 5]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import app.viewer.activity as anim
from app.services.activity import parse_csv, synthetic_csv
from hipmodel.activity import activity_stress


def _series(rings: int) -> anim.ActivitySeries:
    anim.ANIMATION_RINGS = rings  # read when the spheres are first built
    t, F, tcol = parse_csv(synthetic_csv())
    s = anim.ActivitySeries(activity_stress(t, F), F, {"normal": 49.4, "dysplastic": 10.0},
                            70.3, tcol)
    s.sphere("normal")
    return s


def _cycle(s: anim.ActivitySeries) -> tuple[float, int]:
    t0 = time.perf_counter()
    size = 0
    for k in range(s.n):
        f = s.frame("normal", k)
        size = len(s.glb("normal", f))
    return (time.perf_counter() - t0) / s.n, size


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores")
    default = anim.ANIMATION_RINGS
    results: dict[int, list[float]] = {default: [], 48: []}
    sizes: dict[int, int] = {}
    series = {r: _series(r) for r in results}
    anim.ANIMATION_RINGS = default
    for _ in range(args.repeat):  # interleaved: both see the same machine load
        for rings, s in series.items():
            dt, sizes[rings] = _cycle(s)
            results[rings].append(dt)
    for rings, times in results.items():
        ms = statistics.median(times) * 1e3
        print(f"{rings:3d} rings: {ms:6.2f} ms per frame (median of {args.repeat} cycles), "
              f"glTF {sizes[rings] / 1e3:7.1f} kB, at {anim.PLAY_FPS:g} frames/s "
              f"{sizes[rings] * anim.PLAY_FPS / 1e6:5.2f} MB/s")
    a, b = statistics.median(results[default]), statistics.median(results[48])
    print(f"ratio 48 / {default} rings: time {b / a:.2f}, bytes {sizes[48] / sizes[default]:.2f}")
    t, F, _ = parse_csv(synthetic_csv())
    big_t = np.linspace(0, 100, 20000)
    big_F = np.stack([np.interp(big_t, t, F[:, i]) for i in range(3)], -1)
    t0 = time.perf_counter()
    for _ in range(args.repeat):
        activity_stress(big_t, big_F)
    print(f"recompute a 20000-sample series: "
          f"{(time.perf_counter() - t0) / args.repeat * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
