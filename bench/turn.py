"""turn.py - a camera turned by a few degrees about the vertical: the wiggle between timed
frames of bench/peer.py, bench/ab.py and bench/final_frame.py, so that no two frames are alike.
Plain Python (no numpy), so that final_frame.py runs on a machine without it."""
import math


def wiggle(camera, deg, default_up):
    """The camera turned by deg about the vertical: azimuth + deg, or for an explicit eye the
    eye rotated about the centre around the up axis (given, else default_up) by deg
    (Rodrigues' rotation)."""
    c = dict(camera)
    if deg == 0:
        return c
    if "eye" in c:
        k = [float(x) for x in (c["up"] if "up" in c else default_up)]
        n = math.sqrt(sum(x * x for x in k))
        k = [x / n for x in k]
        ctr = [float(x) for x in c["center"]]
        v = [float(e) - o for e, o in zip(c["eye"], ctr)]
        t = math.radians(deg)
        kxv = [k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0]]
        kv = sum(a * b for a, b in zip(k, v))
        c["eye"] = [o + v[i] * math.cos(t) + kxv[i] * math.sin(t) + k[i] * kv * (1 - math.cos(t))
                    for i, o in enumerate(ctr)]
    else:
        c["azimuth"] = c.get("azimuth", 0.0) + deg
    return c
