#!/usr/bin/python3
"""sweep.py - a random accuracy sweep: cohray's coherent renderer against its own exact reference.

usage: /usr/bin/python3 bench/sweep.py --bin BIN --cases N --seed S [--size 40] [--out DIR]
                                       [--only MODE] [--force-shading]
       /usr/bin/python3 bench/sweep.py --bin BIN --case SEED [--size 40] [--out DIR] [...]

Case i of a sweep is drawn from random.Random(S + i) alone, so any case is rerun from its seed
with --case SEED (the same --size, --only and --force-shading), which keeps its files. A case is
a random volume written as a NRRD (attached or detached header, raw; u8, i16, u16 or float, each
axis 2..40 samples, sometimes only 2 or 3 along one; smooth blobs, noise, plateaus, a sphere or
shell, or a gradient; spacings, or space directions with anisotropy, rotation, mirror and shear
in LPS or 3D-right-handed with an origin) and a random request for it, every field valid by
README "The request": a mode (composite most often, mip, minip, average, isosurface), materials
or a transfer function (steps, opacity 1) with control values often exactly at sample values,
gradient opacity, shading, clip planes and a crop, an orthographic or perspective camera by
angles or by an eye in or near the box, a background. Both are rendered by BIN/cohray-render
--threads 1 into float32 RGBA raw images, once as generated (algorithm coherent) and once with
algorithm reference; RGBA clamped to [0, 1], the largest difference of any channel of any pixel
must be at most 1/255 (the project's bound). A request that cohray-render refuses is counted
apart ("refused", with its error): every request drawn is valid, so a refusal is a finding too.

Prints each case that fails, crashes or is refused, then a summary (worst error per mode, the
10 worst cases with their seeds); writes DIR/sweep.json. Files of passing cases are deleted
(those of the others are kept in DIR). Exit status 1 when a case is over the bound or crashes.
Run it under `nice -n 19` on a shared machine. Needs /usr/bin/python3 with numpy."""
import argparse
import hashlib
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import time

import numpy as np

BOUND_255 = 1.0  # the project's bound, in units of 1/255
MODES = ["composite"] * 5 + ["mip", "minip", "average"] + ["isosurface"] * 2
TYPES = ["uint8", "int16", "uint16", "float"]
CONTENTS = ["blobs", "noise", "plateaus", "sphere", "gradient"]
SPACES = ["left-posterior-superior", "3D-right-handed"]
VIEWS = ["anterior", "posterior", "left", "right", "superior", "inferior"]
RENDER_TIMEOUT_S = 600

# ---------------------------------------------------------------------------------------------
# Volumes: a field in [0, 1] over the grid (z, y, x), stored as the type, placed in a world.


def smooth_field(rng, grid):
    """A sum of 1..5 Gaussian blobs of either sign, scaled to [0, 1]."""
    f = np.zeros(grid[0].shape)
    for _ in range(rng.randint(1, 5)):
        c = [rng.random() for _ in range(3)]
        w = rng.uniform(0.08, 0.5)
        d2 = sum((x - ci) ** 2 for x, ci in zip(grid, c))
        f += rng.choice([-1, 1]) * rng.uniform(0.3, 1) * np.exp(-d2 / (2 * w * w))
    return normalise(f)


def normalise(f):
    lo, hi = f.min(), f.max()
    return (f - lo) / (hi - lo) if hi > lo else np.zeros_like(f)


def make_field(rng, g, kind, shape):
    """The content on the grid of shape (nz, ny, nx), coordinates scaled to [0, 1] per axis."""
    z, y, x = np.meshgrid(*[np.linspace(0, 1, n) for n in shape], indexing="ij")
    grid = [x, y, z]
    if kind == "blobs":
        return smooth_field(rng, grid)
    if kind == "noise":
        return g.random(shape)
    if kind == "plateaus":  # piecewise constant: levels of a smooth field, or boxes on a ground
        if rng.random() < 0.5:
            levels = rng.randint(2, 5)
            return np.floor(smooth_field(rng, grid) * levels * 0.999) / (levels - 1)
        f = np.full(shape, rng.random())
        for _ in range(rng.randint(1, 4)):
            sl = tuple(slice(*sorted(rng.sample(range(n + 1), 2))) for n in shape)
            f[sl] = rng.choice([0.0, 1.0, rng.random()])
        return f
    if kind == "sphere":
        c = [rng.uniform(0.2, 0.8) for _ in range(3)]
        d = np.sqrt(sum((x - ci) ** 2 for x, ci in zip(grid, c)))
        r = rng.uniform(0.15, 0.6)
        if rng.random() < 0.4:  # a solid ball: two values only
            return (d <= r).astype(float)
        return np.clip(1 - np.abs(d - r) / rng.uniform(0.05, 0.3), 0, 1)
    direction = [rng.gauss(0, 1) for _ in range(3)]
    if rng.random() < 0.3:  # along one axis: planes of equal samples
        direction = [float(k == direction.index(max(direction))) for k in range(3)]
    return normalise(sum(x * di for x, di in zip(grid, direction)))


def store(rng, f, typ):
    """The field as samples of the type, over a random part of the type's range."""
    if typ == "uint8":
        lo = rng.choice([0, rng.randint(0, 200)])
        return np.round(lo + f * rng.randint(1, 255 - lo)).astype("<u1")
    if typ == "int16":
        lo = rng.choice([-1024, 0, rng.randint(-30000, 20000)])
        return np.round(lo + f * rng.randint(1, 8000)).astype("<i2")
    if typ == "uint16":
        span = rng.choice([4095, 65535, rng.randint(1, 3000)])
        return np.round(f * span).astype("<u2")
    scale = rng.choice([1e-3, 1.0, 1e5, 10 ** rng.uniform(-4, 6)])
    return (rng.uniform(-1, 1) * scale + f * scale).astype("<f4")


def rotation(rng):
    """A uniform random rotation (a unit quaternion's matrix)."""
    q = np.array([rng.gauss(0, 1) for _ in range(4)])
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def placement(rng):
    """Header lines and (M, origin, space): world = origin + M (i, j, k), as the loader reads it
    (LPS and 3D-right-handed are taken as they are)."""
    s = [10 ** rng.uniform(math.log10(0.2), math.log10(4)) for _ in range(3)]
    if rng.random() < 0.2:
        s = [1.0] * 3
    if rng.random() < 0.45:
        return [f"spacings: {s[0]!r} {s[1]!r} {s[2]!r}"], np.diag(s), np.zeros(3), None
    m = np.diag(s)
    if rng.random() < 0.3:  # a shear
        sh = np.eye(3)
        sh[0, 1], sh[0, 2], sh[1, 2] = (rng.uniform(-0.5, 0.5) for _ in range(3))
        m = sh @ m
    if rng.random() < 0.6:
        m = rotation(rng) @ m
    if rng.random() < 0.3:  # a mirror: negative determinant
        m[:, rng.randrange(3)] *= -1
    origin = np.array([rng.uniform(-200, 200) for _ in range(3)]) if rng.random() < 0.7 \
        else np.zeros(3)
    space = rng.choice(SPACES)
    vec = " ".join("(" + ",".join(repr(float(x)) for x in m[:, c]) + ")" for c in range(3))
    lines = [f"space: {space}", f"space directions: {vec}",
             "space origin: (" + ",".join(repr(float(x)) for x in origin) + ")"]
    if rng.random() < 0.5:
        lines.append("kinds: domain domain domain")
    return lines, m, origin, space


def write_nrrd(rng, stem, samples, typ, place_lines):
    """samples (nz, ny, nx) as stem.nrrd (attached) or stem.nhdr + stem-data.raw."""
    nz, ny, nx = samples.shape
    lines = ["NRRD0004", "# cohray bench/sweep.py", f"type: {typ}", "dimension: 3",
             f"sizes: {nx} {ny} {nz}", "encoding: raw"]
    if samples.dtype.itemsize > 1:
        lines.append("endian: little")
    lines += place_lines
    data = np.ascontiguousarray(samples).tobytes()
    if rng.random() < 0.5:
        path = stem + ".nrrd"
        with open(path, "wb") as f:
            f.write(("\n".join(lines) + "\n\n").encode() + data)
        return path, [path]
    path, raw = stem + ".nhdr", stem + "-data.raw"
    with open(path, "w") as f:
        f.write("\n".join(lines + [f"data file: {os.path.basename(raw)}"]) + "\n")
    with open(raw, "wb") as f:
        f.write(data)
    return path, [path, raw]


class Volume:
    """What a request is drawn from: the samples' values and range, the world placement."""

    def __init__(self, samples, m, origin, space):
        self.values = np.unique(samples).astype(float)
        self.lo, self.hi = float(self.values[0]), float(self.values[-1])
        self.span = self.hi - self.lo if self.hi > self.lo else max(1.0, abs(self.lo))
        self.n = np.array(samples.shape[::-1])
        self.m, self.origin, self.space = m, origin, space
        corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        w = np.array([self.world(c * (self.n - 1)) for c in corners])
        self.box_lo, self.box_hi = w.min(axis=0), w.max(axis=0)
        self.diag = float(np.linalg.norm(self.box_hi - self.box_lo))
        self.step = float(np.mean(np.linalg.norm(m, axis=0)))

    def world(self, idx):
        return self.origin + self.m @ np.asarray(idx, float)

    def inside(self, rng):
        """A world point inside the (possibly sheared) box: a random continuous index."""
        return self.world([rng.uniform(0, n - 1) for n in self.n])


def make_volume(rng, stem):
    shape = [rng.randint(2, 40) for _ in range(3)]
    if rng.random() < 0.2:
        shape[rng.randrange(3)] = rng.choice([2, 3])
    shape = tuple(shape[::-1])  # (nz, ny, nx)
    g = np.random.default_rng(rng.getrandbits(64))
    kind, typ = rng.choice(CONTENTS), rng.choice(TYPES)
    samples = store(rng, make_field(rng, g, kind, shape), typ)
    lines, m, origin, space = placement(rng)
    path, files = write_nrrd(rng, stem, samples, typ, lines)
    desc = {"dims": [int(n) for n in shape[::-1]], "type": typ, "content": kind,
            "space": space or "none", "det": float(np.linalg.det(m)), "file": path}
    return path, files, Volume(samples, m, origin, space), desc


# ---------------------------------------------------------------------------------------------
# Requests: every field valid by README "The request".


def value(rng, vol):
    """A data value: often exactly a sample's (plateaus: the corner cases of equality) or an end
    of the range, else anywhere in it or a little beyond."""
    r = rng.random()
    if r < 0.35:
        return float(vol.values[rng.randrange(len(vol.values))])
    if r < 0.45:
        return rng.choice([vol.lo, vol.hi])
    return vol.lo + rng.uniform(-0.05, 1.05) * vol.span


def colour(rng):
    return [round(rng.random(), 3) for _ in range(3)]


def materials(rng, vol, mode):
    """1..4 ranges (lo, hi], ascending, apart or touching. Composite: an optical depth across
    the box of 0.2..30; the other modes colour one value by its opacity per unit length."""
    n = rng.randint(1, 4)
    pts = sorted({value(rng, vol) for _ in range(2 * n)})
    if len(pts) < 2:
        pts = [vol.lo - 0.5 * vol.span, vol.hi]
    out, i = [], 0
    while i + 1 < len(pts) and len(out) < n:
        m = {"range": [pts[i], pts[i + 1]], "color": colour(rng)}
        w = 10 ** rng.uniform(-0.7, 1.5) / vol.diag if mode == "composite" else \
            -math.log(1 - rng.uniform(0.05, 0.999))
        if rng.random() < 0.5:
            m["extinction"] = w
        else:
            m["opacity"] = min(1 - math.exp(-w), 0.999999)
        out.append(m)
        i += 1 if rng.random() < 0.3 else 2
    return out


def tf_values(rng, vol, n):
    """n ascending control values, at most two at one value; sometimes a step (two at one)."""
    vals = sorted(value(rng, vol) for _ in range(n))
    if rng.random() < 0.3:
        vals.append(rng.choice(vals))
        vals.sort()
    return [v for i, v in enumerate(vals) if i < 2 or v != vals[i - 2]]


def transfer_function(rng, vol):
    cv = tf_values(rng, vol, rng.randint(2, 6))
    ov = tf_values(rng, vol, rng.randint(2, 6))
    power = rng.choice([1, 1, 3])
    op = [[v, 1.0 if rng.random() < 0.15 else round(rng.random() ** power, 4)] for v in ov]
    return {"color": [[v] + colour(rng) for v in cv], "opacity": op,
            "unit_distance": round(rng.uniform(0.3, 5), 3)}


def gradient_opacity(rng, vol):
    gmax = vol.span / vol.step * rng.uniform(0.05, 1)
    gs = sorted({0.0 if rng.random() < 0.3 else rng.uniform(0, gmax)
                 for _ in range(rng.randint(1, 4))})
    return [[g, round(rng.random(), 3)] for g in gs]


def shading(rng):
    if rng.random() < 0.2:
        return True
    keys = {"ambient": lambda: rng.random(), "diffuse": lambda: rng.random(),
            "specular": lambda: rng.random(), "specular_power": lambda: rng.uniform(1, 100)}
    return {k: round(f(), 3) for k, f in keys.items() if rng.random() < 0.8}


def unit(rng):
    v = np.array([rng.gauss(0, 1) for _ in range(3)])
    return v / np.linalg.norm(v)


def near_box(rng, vol):
    """A world point in the box, on a face of it, or just outside."""
    idx = [rng.uniform(0, n - 1) for n in vol.n]
    r = rng.random()
    if r < 0.4:
        return vol.world(idx)
    a = rng.randrange(3)
    idx[a] = rng.choice([0, vol.n[a] - 1])
    p = vol.world(idx)
    return p if r < 0.6 else p + unit(rng) * vol.diag * 10 ** rng.uniform(-4, -1.3)


def camera(rng, vol):
    c = {"projection": rng.choice(["orthographic", "perspective"]),
         "zoom": round(rng.uniform(0.5, 3), 3), "fov": round(rng.uniform(10, 80), 2)}
    if rng.random() < 0.2:
        eye = near_box(rng, vol)
        center = vol.inside(rng) if rng.random() < 0.5 else (vol.box_lo + vol.box_hi) / 2
        if np.linalg.norm(center - eye) < 1e-3 * vol.diag:
            center = eye + unit(rng) * vol.diag
        c.update(eye=[float(x) for x in eye], center=[float(x) for x in center])
        return c
    if rng.random() < 0.2:  # along the axes: rays parallel to the cells' faces
        c.update(azimuth=rng.choice([0, 90, 180, -90]), elevation=rng.choice([0, 0, 90, -90]),
                 roll=rng.choice([0, 90]))
    else:
        c.update(azimuth=round(rng.uniform(-180, 180), 2),
                 elevation=round(rng.uniform(-90, 90), 2), roll=round(rng.uniform(-180, 180), 2))
    if vol.space == "left-posterior-superior" and rng.random() < 0.3:
        c["view"] = rng.choice(VIEWS)
    return c


def clip_planes(rng, vol):
    """1..3 planes through points in the box; mostly all keeping one point of it, so that
    something is left to see."""
    keep = vol.inside(rng) if rng.random() < 0.9 else None
    out = []
    for _ in range(rng.choice([1, 1, 2, 3])):
        p, n = vol.inside(rng), unit(rng)
        if keep is not None and np.dot(keep - p, n) < 0:
            n = -n
        out.append({"point": [float(x) for x in p], "normal": [round(float(x), 4) for x in n]})
    return out


def crop(rng, vol):
    out = []
    for k in range(3):
        a, b = sorted(rng.uniform(vol.box_lo[k], vol.box_hi[k]) for _ in range(2))
        if rng.random() < 0.3:  # a side of the crop on the box's own face
            a, b = (vol.box_lo[k], b) if rng.random() < 0.5 else (a, vol.box_hi[k])
        out += [float(a), float(b)] if a < b else [float(vol.box_lo[k]), float(vol.box_hi[k])]
    return out


def make_request(rng, vol, path, size, only, force_shading):
    mode = only or rng.choice(MODES)
    req = {"volume": path, "width": size, "height": size, "mode": mode}
    model = rng.choice(["materials", "transfer_function"] + ["none"] * (mode == "isosurface"))
    if mode == "isosurface":
        req["iso"] = min(max(value(rng, vol), vol.lo), vol.hi)  # in the data's range
    if model == "materials":
        req["materials"] = materials(rng, vol, mode)
    elif model == "transfer_function":
        req["transfer_function"] = transfer_function(rng, vol)
        if rng.random() < 0.25:
            req["gradient_opacity"] = gradient_opacity(rng, vol)
    if force_shading or rng.random() < 0.3:
        req["shading"] = shading(rng)
    if rng.random() < 0.25:
        req["clip_planes"] = clip_planes(rng, vol)
    if rng.random() < 0.15:
        req["crop"] = crop(rng, vol)
    req["camera"] = camera(rng, vol)
    if rng.random() < 0.3:
        req["background"] = colour(rng) + [round(rng.random(), 3)]
    req["algorithm"] = "coherent"
    return req


# ---------------------------------------------------------------------------------------------
# Rendering and comparing.


def render(binary, req, stem):
    """Renders req into stem.raw; returns (image H x W x 4, None), or (None, (status, message))
    with status "refused" (exit status 1: a bad request or volume) or "crash"."""
    with open(stem + ".json", "w") as f:
        json.dump(req, f, indent=1)
    cmd = [os.path.join(binary, "cohray-render"), "--threads", "1", "--quiet",
           "-o", stem + ".raw", stem + ".json"]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=RENDER_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return None, ("crash", f"no answer in {RENDER_TIMEOUT_S} s")
    except OSError as e:  # not the renderer's fault: the binary gone (a rebuild?), no sweep
        sys.exit(f"sweep: cannot run {cmd[0]}: {e} (rebuilt during the sweep? sweep a copy)")
    if p.returncode != 0:
        why = p.stderr.strip() or f"exit status {p.returncode}"
        return None, ("refused" if p.returncode == 1 else "crash",
                      f"{why} (exit status {p.returncode})")
    a = np.fromfile(stem + ".raw", "<f4")
    want = req["width"] * req["height"] * 4
    if a.size != want:
        return None, ("crash", f"{stem}.raw: {a.size} floats, want {want}")
    return a.reshape(req["height"], req["width"], 4), None


def compare(img, ref, background):
    """Max abs difference of RGBA clamped to [0, 1] (NaN counts as infinite), in 1/255; PSNR;
    the worst pixel; and the share of the reference's pixels off the background by more than
    1/255 (an image of background alone tests little)."""
    nans = int(np.isnan(img).sum() + np.isnan(ref).sum())
    seen = np.abs(np.clip(ref, 0, 1) - np.asarray(background)).max(axis=2) > 1 / 255
    d = np.abs(np.clip(img.astype(np.float64), 0, 1) - np.clip(ref.astype(np.float64), 0, 1))
    d[np.isnan(d)] = np.inf
    y, x, ch = np.unravel_index(int(np.argmax(d)), d.shape)
    mse = float(np.mean(d * d))
    return {"max_err_255": float(d[y, x, ch] * 255),
            "psnr_db": 10 * math.log10(1 / mse) if mse > 0 else math.inf, "nans": nans,
            "covered": float(np.mean(seen)),
            "worst_pixel": {"x": int(x), "y": int(y), "channel": "RGBA"[ch],
                            "coherent": float(img[y, x, ch]), "reference": float(ref[y, x, ch])}}


def run_case(seed, a, out):
    rng = random.Random(seed)
    stem = os.path.join(out, str(seed))
    path, files, vol, desc = make_volume(rng, stem)
    req = make_request(rng, vol, path, a.size, a.only, a.force_shading)
    rec = {"seed": seed, "mode": req["mode"],
           "model": "materials" if "materials" in req else
                    "transfer_function" if "transfer_function" in req else "none",
           "shading": "shading" in req, "gradient_opacity": "gradient_opacity" in req,
           "clip_planes": len(req.get("clip_planes", [])), "crop": "crop" in req,
           "camera": ("eye " if "eye" in req["camera"] else "") + req["camera"]["projection"],
           "volume": desc}
    t0 = time.perf_counter()
    img, err = render(a.bin, req, stem + "-coherent")
    t1 = time.perf_counter()
    ref, ref_err = render(a.bin, dict(req, algorithm="reference"), stem + "-reference")
    rec["seconds"] = {"coherent": t1 - t0, "reference": time.perf_counter() - t1}
    files += [stem + s for s in ("-coherent.json", "-coherent.raw",
                                 "-reference.json", "-reference.raw")]
    errs = [(w, e) for w, e in (("coherent", err), ("reference", ref_err)) if e]
    if errs:
        rec["status"] = "crash" if any(e[0] == "crash" for _, e in errs) else "refused"
        rec["errors"] = {w: e[1] for w, e in errs}
    else:
        rec.update(compare(img, ref, req.get("background", [0, 0, 0, 1])))
        rec["status"] = "fail" if rec["max_err_255"] > BOUND_255 or rec["nans"] else "ok"
    if rec["status"] == "ok" and a.case is None:
        for f in files:
            if os.path.exists(f):
                os.unlink(f)
    return rec, req


# ---------------------------------------------------------------------------------------------
# Reporting.


def flags(r):
    f = [r["model"]]
    f += [k for k in ("shading", "gradient_opacity", "crop") if r[k]]
    if r["clip_planes"]:
        f.append(f"clip{r['clip_planes']}")
    return " ".join(f + [r["camera"]])


def describe(r):
    v = r["volume"]
    s = (f"seed {r['seed']} {r['mode']:10} {flags(r)}; {v['type']} {v['content']} "
         f"{'x'.join(map(str, v['dims']))} space {v['space']}")
    if "max_err_255" in r:
        p = r["worst_pixel"]
        s += (f": max err {r['max_err_255']:.3f}/255, PSNR {r['psnr_db']:.1f} dB, worst "
              f"({p['x']}, {p['y']}) {p['channel']} {p['coherent']:.6g} vs {p['reference']:.6g}, "
              f"{100 * r['covered']:.0f}% covered")
        if r["nans"]:
            s += f", {r['nans']} NaN"
    return s


def summary(recs, a, seconds):
    done = [r for r in recs if "max_err_255" in r]
    by = {k: [r for r in recs if r["status"] == k] for k in ("ok", "fail", "refused", "crash")}
    print(f"\nsweep: {len(recs)} cases (seeds {a.seed}..{a.seed + a.cases - 1}), size {a.size}, "
          f"{seconds:.0f} s; compared {len(done)}, refused {len(by['refused'])}, "
          f"crashed {len(by['crash'])}, over {BOUND_255:g}/255: {len(by['fail'])}; "
          f"{sum(r['covered'] == 0 for r in done)} images of background only")
    print(f"{'mode':12} {'cases':>5} {'over':>5} {'worst /255':>10} {'seed':>9} "
          f"{'ref s':>7} {'coh s':>7}")
    modes = {}
    for m in sorted({r["mode"] for r in recs}):
        rs = [r for r in done if r["mode"] == m]
        worst = max(rs, key=lambda r: r["max_err_255"], default=None)
        modes[m] = {"cases": len(rs), "over": sum(r["status"] == "fail" for r in rs),
                    "worst_255": worst and worst["max_err_255"],
                    "worst_seed": worst and worst["seed"]}
        ref_s = sum(r["seconds"]["reference"] for r in recs if r["mode"] == m)
        coh_s = sum(r["seconds"]["coherent"] for r in recs if r["mode"] == m)
        print(f"{m:12} {len(rs):5} {modes[m]['over']:5} "
              f"{worst['max_err_255'] if worst else math.nan:10.3f} "
              f"{worst['seed'] if worst else '-':>9} {ref_s:7.1f} {coh_s:7.1f}")
    print("\n10 worst cases:")
    for r in sorted(done, key=lambda r: -r["max_err_255"])[:10]:
        print("  " + describe(r))
    return {"cases": len(recs), "compared": len(done), "refused": len(by["refused"]),
            "crashed": len(by["crash"]), "over_bound": len(by["fail"]), "bound_255": BOUND_255,
            "seed": a.seed, "size": a.size, "only": a.only, "force_shading": a.force_shading,
            "seconds": seconds, "modes": modes}


def binary_id(binary):
    """The renderer's sha256 (first 12 hex digits): which build the sweep measured."""
    with open(os.path.join(binary, "cohray-render"), "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:12]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="bin")
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1400000)
    ap.add_argument("--case", type=int, help="rerun the case of this seed, keeping its files")
    ap.add_argument("--size", type=int, default=40)
    ap.add_argument("--out", help="the cases' files and sweep.json (default: a new temp dir)")
    ap.add_argument("--only", choices=sorted(set(MODES)), help="every case in this mode")
    ap.add_argument("--force-shading", action="store_true", help="every case shaded")
    a = ap.parse_args()
    if a.cases < 1 or a.size < 1:
        ap.error("--cases and --size take a whole number of at least 1")
    a.bin = os.path.abspath(a.bin)
    out = os.path.abspath(a.out or tempfile.mkdtemp(prefix="cohray-sweep-"))
    os.makedirs(out, exist_ok=True)
    if a.case is not None:
        a.seed, a.cases = a.case, 1
    build = binary_id(a.bin)
    print(f"sweep: {a.bin}/cohray-render (sha256 {build}) --threads 1, coherent against "
          f"reference, {a.cases} case(s) from seed {a.seed}, {a.size}x{a.size}; files in {out}",
          flush=True)
    t0 = time.perf_counter()
    recs = []
    for i in range(a.cases):
        rec, req = run_case(a.seed + i, a, out)
        recs.append(rec)
        if rec["status"] != "ok" or a.case is not None:
            print(f"{rec['status'].upper()}: {describe(rec)}", flush=True)
            for who, e in rec.get("errors", {}).items():
                print(f"  {who}: {e}")
            print(f"  request: {json.dumps(req)}", flush=True)
        elif (i + 1) % 25 == 0:
            print(f"  {i + 1}/{a.cases} cases, {time.perf_counter() - t0:.0f} s", flush=True)
    doc = summary(recs, a, time.perf_counter() - t0)
    doc["binary"] = {"path": os.path.join(a.bin, "cohray-render"), "sha256_12": build}
    if binary_id(a.bin) != build:
        doc["binary"]["changed_during_sweep"] = True
        print(f"sweep: WARNING: {a.bin}/cohray-render changed during the sweep: the cases "
              "measured two builds")
    doc["results"] = recs
    with open(os.path.join(out, "sweep.json"), "w") as f:
        json.dump(doc, f, indent=1)
    print(f"JSON: {os.path.join(out, 'sweep.json')}")
    return 1 if doc["over_bound"] or doc["crashed"] else 0


if __name__ == "__main__":
    sys.exit(main())
