#!/usr/bin/env python3
"""ab.py - two cohray builds against each other on the peer benchmark's scenes, in one run.

usage: /usr/bin/python3 bench/ab.py OLD_BIN NEW_BIN [--scenes FILE] [--only TEXT] [--size N]
                                    [--runs R] [--threads T] [--wiggle DEG]

A change's speed-up is a ratio measured in one run: each build runs as one persistent
`cohray-render --batch -` process (volume and cell classes kept between frames, as in
bench/peer.py), the two render the same frames in turn - frame k with the camera turned by
k * wiggle degrees, the order of the two swapped every frame - so that a burst of other load
hits both. Per scene: one untimed warm-up frame each, then the median over R frames of the
stats' time_ms.render and cpu_ms of each, and new / old (below 1: the new build is faster); and
the median of the frames' own ratios (frame k of both, back to back), which a slow drift of the
machine's speed moves less.
Prints a table and the geometric mean; needs no VTK (bench/peer.py's scene and camera helpers
only; /usr/bin/python3 so that Debian's numpy is seen)."""
import argparse
import json
import math
import os
import statistics
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer  # noqa: E402  (scene_request, wiggle, Cohray)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--scenes", default="bench/peer-scenes.json")
    ap.add_argument("--only", default="", help="scenes whose name contains this")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--wiggle", type=float, default=0.3, help="degrees per frame")
    a = ap.parse_args()
    with open(a.scenes) as f:
        scenes = [s for s in json.load(f)["scenes"] if a.only in s["name"]]
    print(f"ab: {a.new} against {a.old}, cohray-render --threads {a.threads}, "
          f"{a.size}x{a.size}, median of {a.runs} frames each, in turn", flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="cohray-ab-") as tmp:
        old, new = peer.Cohray(a.old, a.threads, tmp), peer.Cohray(a.new, a.threads, tmp)
        for s in scenes:
            req = peer.scene_request(s, a.size)
            old.render(req)
            new.render(req)
            t = {"old": ([], []), "new": ([], [])}
            for k in range(a.runs):
                cam = peer.wiggle(req["camera"], k * a.wiggle, [0, 0, 1])
                r = dict(req, camera=cam)
                pair = (("old", old), ("new", new)) if k % 2 == 0 else (("new", new), ("old", old))
                for name, co in pair:
                    ms, cpu = co.render(r)
                    t[name][0].append(ms)
                    t[name][1].append(cpu)
            med = {n: (statistics.median(v[0]), statistics.median(v[1])) for n, v in t.items()}
            # Frame k of the two ran back to back: their ratio cancels a drift of the machine's
            # speed slower than a frame, which the ratio of the medians does not.
            paired = statistics.median(n / o for o, n in zip(t["old"][0], t["new"][0]))
            rows.append((s["name"], med["old"], med["new"], paired))
            print(f"  {s['name']:32} old {med['old'][0]:8.1f} ms  new {med['new'][0]:8.1f} ms  "
                  f"new/old {med['new'][0] / med['old'][0]:.3f} (CPU "
                  f"{med['new'][1] / med['old'][1]:.3f}; frame by frame {paired:.3f})", flush=True)
        old.close()
        new.close()
    if rows:
        gm = math.exp(sum(math.log(n[0] / o[0]) for _, o, n, _ in rows) / len(rows))
        gp = math.exp(sum(math.log(p) for _, _, _, p in rows) / len(rows))
        print(f"new / old, time: geometric mean {gm:.3f} over {len(rows)} scenes "
              f"(of the frame-by-frame ratios: {gp:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
