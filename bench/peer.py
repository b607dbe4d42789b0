#!/usr/bin/python3
"""peer.py - make bench-peer: cohray against VTK's CPU ray caster on the same work, in one run.

For each scene of bench/peer-scenes.json (a cohray request without a size) it renders the
exact answer once (cohray's "reference" algorithm), then the same view with cohray-render
(coherent, --threads N, one --batch process fed a line per frame, so that it keeps its volume
and cell classes between frames as VTK keeps its tables) and with VTK 9.1's vtkFixedPointVolumeRayCastMapper at each sample
distance asked for (N threads too), interleaved frame by frame: one untimed warm-up frame each,
then RUNS timed frames whose camera turns by k * WIGGLE degrees (the same for both renderers) so
that nothing is reused. It prints the median times, the ratio cohray / VTK, and the PSNR and
max error of each renderer's unturned frame against the reference; JSON into bench/out/peer.json.

Run by bench/peer.sh (which installs VTK, numpy and Xvfb and gives VTK a display); needs Debian's
/usr/bin/python3 with python3-vtk9 and python3-numpy.
usage: peer.py [--bin DIR] [--scenes FILE] [--out FILE] [--runs N] [--sd LIST] [--wiggle DEG]
               [--threads N] [--size N] [--only SUBSTRING] [--images DIR] [--min-psnr DB]
"""
import argparse
import gzip
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from turn import wiggle  # noqa: E402  (also bench/ab.py's and bench/final_frame.py's)

# ---------------------------------------------------------------------------------------------
# Volumes: the samples exactly as cohray loads them (file index axes, x fastest, origin 0,
# spacing from the file, NIfTI scaling applied), for the formats the scenes use.

NRRD_TYPES = {
    "int8": "i1", "signed char": "i1", "uint8": "u1", "uchar": "u1", "unsigned char": "u1",
    "int16": "i2", "short": "i2", "signed short": "i2", "short int": "i2",
    "uint16": "u2", "ushort": "u2", "unsigned short": "u2",
    "int32": "i4", "int": "i4", "signed int": "i4", "uint32": "u4", "uint": "u4",
    "unsigned int": "u4", "float": "f4", "double": "f8",
}
NIFTI_TYPES = {2: "u1", 4: "i2", 8: "i4", 16: "f4", 64: "f8", 256: "i1", 512: "u2", 768: "u4"}


def as_cohray_type(a):
    """cohray keeps u8, u16, i16 and f32 and widens the rest (i8 -> i16, others -> f32)."""
    if a.dtype.kind == "f" and a.dtype.itemsize == 4 or a.dtype.str[1:] in ("u1", "u2", "i2"):
        return a.astype(a.dtype.newbyteorder("="))
    return a.astype(np.int16 if a.dtype.str[1:] == "i1" else np.float32)


def load_nrrd(path):
    with open(path, "rb") as f:
        blob = f.read()
    fields, pos = {}, 0
    lines = blob.split(b"\n")
    if not lines[0].startswith(b"NRRD"):
        raise ValueError(f"{path}: not a NRRD file")
    pos = len(lines[0]) + 1
    for line in lines[1:]:
        pos += len(line) + 1
        s = line.decode("latin-1").rstrip("\r")
        if s == "":
            break
        if s.startswith("#") or ":" not in s:
            continue
        k, v = s.split(":", 1)
        fields[k.strip().lower()] = v.lstrip("=").strip()
    sizes = [int(x) for x in fields["sizes"].split()]
    if len(sizes) != 3:
        raise ValueError(f"{path}: only 3D NRRD volumes are read here")
    if "space directions" in fields:
        vecs = fields["space directions"].replace("(", " ").replace(")", " ").split()
        nums = [float(x) for x in " ".join(vecs).replace(",", " ").split()]
        spacing = [math.sqrt(sum(c * c for c in nums[3 * a:3 * a + 3])) for a in range(3)]
    else:
        spacing = [float(x) for x in fields.get("spacings", "1 1 1").split()]
    dt = np.dtype(NRRD_TYPES[fields["type"].lower()])
    if dt.itemsize > 1:
        dt = dt.newbyteorder("<" if fields.get("endian", "little") == "little" else ">")
    enc = fields.get("encoding", "raw").lower()
    datafile = fields.get("data file") or fields.get("datafile")
    if datafile:
        with open(os.path.join(os.path.dirname(path), datafile), "rb") as f:
            data = f.read()
    else:
        data = blob[pos:]
    if enc in ("gz", "gzip"):
        data = gzip.decompress(data)
    elif enc != "raw":
        raise ValueError(f"{path}: encoding {enc} is not read here")
    n = sizes[0] * sizes[1] * sizes[2]
    a = np.frombuffer(data, dtype=dt, count=n).reshape(sizes[2], sizes[1], sizes[0])
    return as_cohray_type(a), spacing


def load_nifti(path):
    with open(path, "rb") as f:
        blob = f.read()
    if blob[:2] == b"\x1f\x8b":
        blob = gzip.decompress(blob)
    end = "<" if int.from_bytes(blob[:4], "little") == 348 else ">"
    if int.from_bytes(blob[:4], "little" if end == "<" else "big") != 348:
        raise ValueError(f"{path}: only NIfTI-1 single files are read here")
    dim = np.frombuffer(blob, end + "i2", 8, 40)
    dtype = int(np.frombuffer(blob, end + "i2", 1, 70)[0])
    pixdim = np.frombuffer(blob, end + "f4", 8, 76)
    vox_offset, slope, inter = (float(x) for x in np.frombuffer(blob, end + "f4", 3, 108))
    nx, ny, nz = (int(x) for x in dim[1:4])
    dt = np.dtype(NIFTI_TYPES[dtype]).newbyteorder(end)
    a = np.frombuffer(blob, dt, nx * ny * nz, int(vox_offset)).reshape(nz, ny, nx)
    if slope != 0 and not (slope == 1 and inter == 0):
        a = (a.astype(np.float64) * slope + inter).astype(np.float32)
    return as_cohray_type(a), [abs(float(s)) for s in pixdim[1:4]]


def load_volume(path):
    if path.endswith((".nhdr", ".nrrd")):
        return load_nrrd(path)
    if path.endswith((".nii", ".nii.gz")):
        return load_nifti(path)
    raise ValueError(f"{path}: bench/peer.py reads NRRD and NIfTI-1 volumes only")


# ---------------------------------------------------------------------------------------------
# The camera of README "Conventions" (core/camera.c): eye, forward, up, and the view size.


def norm(v):
    return v / np.linalg.norm(v)


# The patient frame of the angles for a volume with patient axes (core/camera.h): columns x =
# left, y = superior, z = anterior, in LPS.
PATIENT_FRAME = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


class Place:
    """Where a volume sits in its world (cohray's stats: volume.orientation): the camera is set
    up there, and VTK, which holds the samples at i * s like cohray's renderer space, gets it
    mapped through the inverse of world <- renderer space."""

    def __init__(self, orientation, spacing):
        m = np.array(orientation["index_to_world"], float) if orientation else np.eye(4)
        s = np.asarray(spacing, float)
        self.patient = bool(orientation and orientation.get("known"))
        self.d = m[:3, :3] / s              # world <- renderer space (columns per axis)
        self.o = m[:3, 3]
        self.inv = np.linalg.inv(self.d)
        self.mirrored = np.linalg.det(self.d) < 0

    def box(self, ext):
        """The world box of the renderer box [0, ext]: its centre and half diagonal."""
        corners = np.array([[i, j, k] for i in (0, ext[0]) for j in (0, ext[1])
                            for k in (0, ext[2])], float)
        w = corners @ self.d.T + self.o
        lo, hi = w.min(axis=0), w.max(axis=0)
        return (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)

    def point(self, p):
        return self.inv @ (np.asarray(p, float) - self.o)

    def vector(self, v):
        return self.inv @ np.asarray(v, float)

    def default_up(self):
        return PATIENT_FRAME[:, 1] if self.patient else np.array([0.0, 1, 0])


def view_of(camera, ext, place):
    """The camera in the volume's world (core/camera.c), then mapped into renderer space."""
    ext = np.asarray(ext, float)
    ctr, R = place.box(ext)
    ortho = camera.get("projection", "orthographic") == "orthographic"
    zoom, fov = camera.get("zoom", 1.0), camera.get("fov", 30.0)
    if "eye" in camera:
        eye, center = np.array(camera["eye"], float), np.array(camera["center"], float)
        f = norm(center - eye)
        r = norm(np.cross(f, np.array(camera.get("up", place.default_up()), float)))
        u = np.cross(r, f)
        if ortho:  # the image plane 2R in front of the box centre, as cohray places it
            eye = eye + (float(np.dot(ctr - eye, f)) - 2 * R) * f
    else:
        views = {"anterior": (0, 0), "posterior": (180, 0), "left": (90, 0), "right": (-90, 0),
                 "superior": (180, 90), "inferior": (0, -90)}
        a0, e0 = views.get(camera.get("view", ""), (0, 0))
        A = math.radians(a0 + camera.get("azimuth", 0.0))
        E = math.radians(e0 + camera.get("elevation", 0.0))
        Q = math.radians(camera.get("roll", 0.0))
        e = np.array([math.cos(E) * math.sin(A), math.sin(E), math.cos(E) * math.cos(A)])
        u0 = np.array([-math.sin(E) * math.sin(A), math.cos(E), -math.sin(E) * math.cos(A)])
        f = -e
        r0 = np.cross(f, u0)
        u = math.cos(Q) * u0 + math.sin(Q) * r0
        if place.patient:
            e, f, u = PATIENT_FRAME @ e, PATIENT_FRAME @ f, PATIENT_FRAME @ u
        eye = ctr + e * (2 * R if ortho else R / math.sin(math.radians(fov) / 2))
    return {"ortho": ortho, "eye": place.point(eye), "fwd": norm(place.vector(f)),
            "up": norm(place.vector(u)), "R": R,
            "parallel_scale": R / zoom,  # half the view height
            "view_angle": fov / zoom}    # degrees, vertical


# ---------------------------------------------------------------------------------------------
# cohray: one bin/cohray-render --batch process for the whole run, fed one request line per
# frame, so that cohray keeps its volume and cell classes between frames as VTK keeps its
# tables (the stats' render time excludes start-up, load and encoding either way).


class Cohray:
    def __init__(self, bindir, threads, tmp):
        self.exe = os.path.join(bindir, "cohray-render")
        self.threads = threads
        self.tmp = tmp
        if not os.access(self.exe, os.X_OK):
            sys.exit(f"peer: {self.exe} not found (run make first)")
        self.proc = subprocess.Popen([self.exe, "--threads", str(threads), "--quiet", "--batch",
                                      "-"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE)

    def close(self):
        if self.proc:
            self.proc.stdin.close()
            self.proc.wait(timeout=60)
            self.proc = None

    def render(self, req, image=None):
        line = {"request": req}
        if image:
            line["output"] = image
        self.proc.stdin.write((json.dumps(line) + "\n").encode())
        self.proc.stdin.flush()
        out = self.proc.stdout.readline()
        if not out:
            err = self.proc.stderr.read().decode(errors="replace").strip()
            sys.exit(f"peer: cohray-render --batch ended: {err}\nrequest: {json.dumps(req)}")
        try:
            res = json.loads(out)
        except ValueError:
            sys.exit(f"peer: cohray-render printed no result JSON: {out[:400]!r}")
        if "error" in res:
            sys.exit(f"peer: cohray-render: {res['error']} ({res.get('field', '')})\n"
                     f"request: {json.dumps(req)}")
        stats = res["stats"]
        if stats.get("threads") != self.threads:
            sys.exit(f"peer: cohray-render ran {stats.get('threads')} threads, "
                     f"not {self.threads}")
        self.last_stats = stats
        return float(stats["time_ms"]["render"]), float(stats["cpu_ms"])

    def image(self, req, name):
        """Renders req into a float32 RGBA raw file; returns render ms, CPU ms, H x W x 4."""
        path = os.path.join(self.tmp, name + ".raw")
        ms, cpu = self.render(req, path)
        a = np.fromfile(path, "<f4")
        if a.size != req["width"] * req["height"] * 4:
            sys.exit(f"peer: {path}: {a.size} floats, want {req['width'] * req['height'] * 4}")
        os.unlink(path)
        return ms, cpu, a.reshape(req["height"], req["width"], 4)


# ---------------------------------------------------------------------------------------------
# VTK: vtkFixedPointVolumeRayCastMapper, off-screen, timed from VolumeMapperRenderStartEvent to
# VolumeMapperRenderEndEvent (the ray cast itself, not drawing its image into the window).


def vtk_image_data(samples, spacing):
    import vtk
    from vtk.util import numpy_support
    nz, ny, nx = samples.shape
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    img.SetOrigin(0, 0, 0)
    arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(samples).ravel(), deep=True)
    img.GetPointData().SetScalars(arr)
    return img


def opacity_of(m):
    """VTK's opacity per unit distance (ScalarOpacityUnitDistance 1) for one material."""
    return m["opacity"] if "opacity" in m else 1 - math.exp(-m["extinction"])


def vtk_transfer(materials, data_range):
    """The materials as step functions: opacity 0 up to lo, a on (lo + eps, hi], 0 from
    hi + eps; colour constant on each range (adjacent ranges meet without a gap)."""
    import vtk
    eps = 1e-6 * max(1.0, data_range[1] - data_range[0])
    ms = sorted(materials, key=lambda m: m["range"][0])
    otf, ctf = vtk.vtkPiecewiseFunction(), vtk.vtkColorTransferFunction()
    for i, m in enumerate(ms):
        lo, hi = m["range"]
        a = opacity_of(m)
        if i == 0 or ms[i - 1]["range"][1] != lo:
            otf.AddPoint(lo, 0.0)
        otf.AddPoint(lo + eps, a)
        otf.AddPoint(hi, a)
        if i + 1 == len(ms) or ms[i + 1]["range"][0] != hi:
            otf.AddPoint(hi + eps, 0.0)
        ctf.AddRGBPoint(lo + eps, *m["color"])
        ctf.AddRGBPoint(hi, *m["color"])
    return otf, ctf


def vtk_property(req, data_range):
    """The request's optical model as a vtkVolumeProperty: materials as step functions (above),
    a transfer function point by point (VTK's own model: colour and opacity piecewise linear,
    opacity per ScalarOpacityUnitDistance), gradient opacity, and shading with VTK's Phong
    coefficients (cohray's shading is VTK's headlight model)."""
    import vtk
    p = vtk.vtkVolumeProperty()
    p.SetInterpolationTypeToLinear()
    if "transfer_function" in req:
        tf = req["transfer_function"]
        otf, ctf = vtk.vtkPiecewiseFunction(), vtk.vtkColorTransferFunction()
        for v, a in tf["opacity"]:
            otf.AddPoint(v, min(a, 1.0))
        for v, r, g, b in tf["color"]:
            ctf.AddRGBPoint(v, r, g, b)
        p.SetScalarOpacityUnitDistance(tf.get("unit_distance", 1.0))
    else:
        otf, ctf = vtk_transfer(req["materials"], data_range)
        p.SetScalarOpacityUnitDistance(1.0)
    p.SetScalarOpacity(otf)
    p.SetColor(ctf)
    if "gradient_opacity" in req:
        gtf = vtk.vtkPiecewiseFunction()
        for g, f in req["gradient_opacity"]:
            gtf.AddPoint(g, f)
        p.SetGradientOpacity(gtf)
        p.DisableGradientOpacityOff()
    sh = req.get("shading", False)
    if sh:
        sh = sh if isinstance(sh, dict) else {}
        p.ShadeOn()
        p.SetAmbient(sh.get("ambient", 0.1))
        p.SetDiffuse(sh.get("diffuse", 0.7))
        p.SetSpecular(sh.get("specular", 0.2))
        p.SetSpecularPower(sh.get("specular_power", 10))
    else:
        p.ShadeOff()
    return p


BLEND = {"composite": "SetBlendModeToComposite", "mip": "SetBlendModeToMaximumIntensity",
         "minip": "SetBlendModeToMinimumIntensity", "average": "SetBlendModeToAverageIntensity"}


class VtkPeer:
    def __init__(self, img, req, size, sample_distance, threads, place):
        self.place = place
        import vtk
        self.vtk = vtk
        self.w, self.h = size
        self.win = vtk.vtkRenderWindow()
        self.win.SetOffScreenRendering(1)
        self.win.SetMultiSamples(0)
        self.win.SetSize(self.w, self.h)
        self.ren = vtk.vtkRenderer()
        self.ren.SetBackground(0, 0, 0)
        self.win.AddRenderer(self.ren)
        m = vtk.vtkFixedPointVolumeRayCastMapper()
        m.SetInputData(img)
        m.SetSampleDistance(sample_distance)
        m.AutoAdjustSampleDistancesOff()
        m.SetImageSampleDistance(1)
        m.LockSampleDistanceToInputSpacingOff()
        m.SetNumberOfThreads(threads)
        mode = req.get("mode", "composite")
        if mode not in BLEND:
            sys.exit(f"peer: mode {mode}: VTK's CPU mapper has no such blend mode here")
        getattr(m, BLEND[mode])()
        self.mapper = m
        p = vtk_property(req, img.GetScalarRange())
        self.volume = vtk.vtkVolume()
        self.volume.SetMapper(m)
        self.volume.SetProperty(p)
        self.ren.AddVolume(self.volume)
        self.ext = [(n - 1) * s for n, s in zip(img.GetDimensions(), img.GetSpacing())]
        self.marks = []
        m.AddObserver(vtk.vtkCommand.VolumeMapperRenderStartEvent,
                      lambda *_: self.marks.append(("start", time.perf_counter(),
                                                    time.process_time())))
        m.AddObserver(vtk.vtkCommand.VolumeMapperRenderEndEvent,
                      lambda *_: self.marks.append(("end", time.perf_counter(),
                                                    time.process_time())))
        self.grab = vtk.vtkWindowToImageFilter()
        self.grab.SetInput(self.win)
        self.grab.SetInputBufferTypeToRGB()
        self.grab.ReadFrontBufferOff()

    def set_camera(self, camera):
        v = view_of(camera, self.ext, self.place)
        c = self.ren.GetActiveCamera()
        c.SetPosition(*v["eye"])
        c.SetFocalPoint(*(v["eye"] + v["fwd"] * 2 * v["R"]))
        c.SetViewUp(*v["up"])
        c.SetParallelProjection(1 if v["ortho"] else 0)
        c.SetParallelScale(v["parallel_scale"])
        c.SetViewAngle(v["view_angle"])
        self.ren.ResetCameraClippingRange(0, self.ext[0], 0, self.ext[1], 0, self.ext[2])

    def render(self, camera):
        """One frame; returns the ray cast's wall time and the process's CPU time in it, ms."""
        self.set_camera(camera)
        self.marks = []
        t0 = time.perf_counter()
        self.win.Render()
        self.frame_ms = (time.perf_counter() - t0) * 1e3  # the whole frame, for the JSON
        if [m[0] for m in self.marks] != ["start", "end"]:
            sys.exit(f"peer: VTK's mapper fired {self.marks} (want one start and one end)")
        (_, w0, c0), (_, w1, c1) = self.marks
        return (w1 - w0) * 1e3, (c1 - c0) * 1e3

    def image(self):
        """The window as 8-bit RGB, top row first (as cohray's images)."""
        from vtk.util import numpy_support
        self.grab.Modified()
        self.grab.Update()
        out = self.grab.GetOutput()
        dims = out.GetDimensions()
        if dims[0] != self.w or dims[1] != self.h:
            sys.exit(f"peer: VTK's window is {dims[0]}x{dims[1]}, not {self.w}x{self.h}")
        a = numpy_support.vtk_to_numpy(out.GetPointData().GetScalars())
        a = a.reshape(self.h, self.w, -1)[::-1, :, :3]
        # A mirrored placement: VTK's right vector, f x up in its space, is the mirror of the
        # world's (see Place), so its image is ours mirrored left to right.
        return (a[:, ::-1] if self.place.mirrored else a).copy()


# ---------------------------------------------------------------------------------------------
# Comparison against the reference: RGB only, both sides clamped to [0, 1].


def to_u8(rgb):
    """round(255 * clamp(v, 0, 1)), half up, NaN -> 0: what cohray's PNG stores."""
    v = np.nan_to_num(rgb.astype(np.float64), nan=0.0).clip(0, 1)
    return np.floor(v * 255 + 0.5).astype(np.uint8)


def compare(u8, ref):
    ref = np.nan_to_num(ref[..., :3].astype(np.float64), nan=0.0).clip(0, 1)
    d = np.abs(u8.astype(np.float64) / 255 - ref)
    mse = float(np.mean(d * d))
    return {"psnr_db": 10 * math.log10(1 / mse) if mse > 0 else float("inf"),
            "max_err": float(d.max()), "max_err_255": float(d.max() * 255),
            "rmse_255": math.sqrt(mse) * 255,
            "pixels_over_2_255": int(np.count_nonzero(d.max(axis=2) > 2 / 255 + 1e-9))}


def write_png(path, rgb):
    import vtk
    from vtk.util import numpy_support
    h, w, _ = rgb.shape
    img = vtk.vtkImageData()
    img.SetDimensions(w, h, 1)
    img.GetPointData().SetScalars(
        numpy_support.numpy_to_vtk(np.ascontiguousarray(rgb[::-1]).reshape(-1, 3), deep=True))
    wr = vtk.vtkPNGWriter()
    wr.SetFileName(path)
    wr.SetInputData(img)
    wr.Write()


# ---------------------------------------------------------------------------------------------


def scene_request(s, size):
    """The scene as a cohray request: the preset's fields under the scene's own."""
    req = {}
    if "preset" in s:
        with open(s["preset"]) as f:
            req.update(json.load(f))
        req.pop("name", None)  # a preset's label, not a request field
    req.update({k: v for k, v in s.items() if k not in ("name", "preset", "min_psnr")})
    req.update({"width": size, "height": size, "background": [0, 0, 0, 1],
                "algorithm": "coherent"})
    req.setdefault("camera", {})
    return req


LEGEND = """
ms: median wall time of the render (cohray: its stats' time_ms.render; VTK: the mapper's ray cast,
VolumeMapperRenderStartEvent to ...EndEvent); cpu: median CPU ms in it, all threads; cores: cpu / ms
(about the thread count on an idle machine, less when something else ran). ratio: cohray / VTK
(below 1: cohray faster). PSNR and max error: the unturned frame against cohray's exact reference
image, RGB clamped to [0,1]; max error in [0,1] units and (in 1/255). VTK's image is the 8-bit RGB
read back from its window, cohray's the float image quantised as its PNG stores it, round(255*v).
"""


def fmt_err(c):
    return f"{c['max_err']:.4f} ({c['max_err_255']:3.0f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="bin")
    ap.add_argument("--scenes", default="bench/peer-scenes.json")
    ap.add_argument("--out", default="bench/out/peer.json")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--sd", default="1,0.5", help="VTK sample distances, comma-separated")
    ap.add_argument("--wiggle", type=float, default=0.3, help="degrees per frame")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--only", default="", help="scenes whose name contains this")
    ap.add_argument("--images", default="", help="write each frame 0 and the reference as PNG")
    ap.add_argument("--min-psnr", type=float, default=25.0,
                    help="below this VTK's view or transfer function does not match ours")
    a = ap.parse_args()
    sds = [float(x) for x in a.sd.split(",")]
    import vtk
    with open(a.scenes) as f:
        scenes = [s for s in json.load(f)["scenes"] if a.only in s["name"]]
    if a.images:
        os.makedirs(a.images, exist_ok=True)
    print(f"peer: cohray-render --threads {a.threads} (coherent) against VTK "
          f"{vtk.vtkVersion.GetVTKVersion()} vtkFixedPointVolumeRayCastMapper "
          f"({a.threads} threads), {a.size}x{a.size}, median of {a.runs} frames turned by "
          f"k*{a.wiggle} deg after one warm-up; {os.cpu_count()} CPUs", flush=True)
    results, bad = [], []
    with tempfile.TemporaryDirectory(prefix="cohray-peer-") as tmp:
        co = Cohray(a.bin, a.threads, tmp)
        for s in scenes:
            req = scene_request(s, a.size)
            try:
                samples, spacing = load_volume(req["volume"])
            except (OSError, ValueError, KeyError) as e:
                sys.exit(f"peer: scene {s['name']}: volume {req['volume']}: {e}"
                         " (make data prepares data/)")
            t0 = time.perf_counter()
            ref_ms, _, ref = co.image(dict(req, algorithm="reference"), "reference")
            print(f"  {s['name']}: reference {ref_ms / 1e3:.1f} s "
                  f"(samples {samples.shape[::-1]} {samples.dtype}, spacing {spacing})",
                  flush=True)
            img = vtk_image_data(samples, spacing)
            # The volume's placement, as cohray loaded it (the reference render's stats).
            vol_stats = co.last_stats.get("volume", {})
            place = Place(vol_stats.get("orientation"), vol_stats.get("spacing", spacing))
            peers = [VtkPeer(img, req, (a.size, a.size), sd, a.threads, place)
                     for sd in sds]
            base = req["camera"]
            # Warm-up: one untimed frame each (VTK builds its tables; cohray the page cache).
            co.render(req)
            for p in peers:
                p.render(base)
            co_ms, co_cpu = [], []
            vtk_ms, vtk_cpu, vtk_frame = ([[] for _ in peers] for _ in range(3))
            co_img, vtk_img = None, [None] * len(peers)
            for k in range(a.runs):
                cam = wiggle(base, k * a.wiggle, place.default_up())
                r = dict(req, camera=cam)
                if k == 0:
                    ms, cpu, im = co.image(r, "frame0")
                    co_img = to_u8(im[..., :3])
                else:
                    ms, cpu = co.render(r)
                co_ms.append(ms)
                co_cpu.append(cpu)
                for i, p in enumerate(peers):
                    ms, cpu = p.render(cam)
                    vtk_ms[i].append(ms)
                    vtk_cpu[i].append(cpu)
                    vtk_frame[i].append(p.frame_ms)
                    if k == 0:
                        vtk_img[i] = p.image()
            co_res = {"times_ms": co_ms, "median_ms": statistics.median(co_ms),
                      "cpu_ms": co_cpu, "median_cpu_ms": statistics.median(co_cpu),
                      **compare(co_img, ref)}
            vres = []
            for i, sd in enumerate(sds):
                med, cpu = statistics.median(vtk_ms[i]), statistics.median(vtk_cpu[i])
                c = compare(vtk_img[i], ref)
                vres.append({"sample_distance": sd, "times_ms": vtk_ms[i], "median_ms": med,
                             "cpu_ms": vtk_cpu[i], "median_cpu_ms": cpu,
                             "frame_ms": vtk_frame[i],
                             "median_frame_ms": statistics.median(vtk_frame[i]),
                             "ratio_cohray_over_vtk": co_res["median_ms"] / med,
                             "cpu_ratio_cohray_over_vtk": co_res["median_cpu_ms"] / cpu, **c})
                if c["psnr_db"] < s.get("min_psnr", a.min_psnr):
                    bad.append(f"{s['name']} sd {sd:g}: VTK at {c['psnr_db']:.1f} dB")
            if a.images:
                stem = os.path.join(a.images, s["name"].replace(" ", "_"))
                write_png(stem + "-reference.png", to_u8(ref[..., :3]))
                write_png(stem + "-cohray.png", co_img)
                for i, sd in enumerate(sds):
                    write_png(f"{stem}-vtk-sd{sd:g}.png", vtk_img[i])
            results.append({"name": s["name"], "request": req, "reference_ms": ref_ms,
                            "samples": {"dims": list(samples.shape[::-1]),
                                        "type": str(samples.dtype), "spacing": spacing},
                            "cohray": co_res, "vtk": vres,
                            "scene_s": time.perf_counter() - t0})
            del peers
        co.close()

    print()
    print(LEGEND)
    hdr = (f"{'scene':26} {'renderer':11} {'ms':>7} {'cpu':>7} {'cores':>5} {'ratio':>6} "
           f"{'cpu ratio':>9} {'PSNR dB':>8} {'max err (1/255)':>16}")
    print(hdr)
    print("-" * len(hdr))
    for r in results:
        c = r["cohray"]
        print(f"{r['name']:26} {'cohray':11} {c['median_ms']:7.1f} {c['median_cpu_ms']:7.1f} "
              f"{c['median_cpu_ms'] / c['median_ms']:5.2f} {'':>6} {'':>9} {c['psnr_db']:8.2f} {fmt_err(c):>16}")
        for v in r["vtk"]:
            print(f"{'':26} {'VTK sd ' + format(v['sample_distance'], 'g'):11} "
                  f"{v['median_ms']:7.1f} {v['median_cpu_ms']:7.1f} "
                  f"{v['median_cpu_ms'] / v['median_ms']:5.2f} {v['ratio_cohray_over_vtk']:6.2f} {v['cpu_ratio_cohray_over_vtk']:9.2f} "
                  f"{v['psnr_db']:8.2f} {fmt_err(v):>16}")
    print()
    for i, sd in enumerate(sds):
        for key, what in (("ratio_cohray_over_vtk", "time"), ("cpu_ratio_cohray_over_vtk", "CPU")):
            ratios = [r["vtk"][i][key] for r in results]
            if ratios:
                gm = math.exp(sum(math.log(x) for x in ratios) / len(ratios))
                print(f"cohray / VTK sd {sd:g}, {what:4}: geometric mean {gm:.2f} "
                      f"(range {min(ratios):.2f} .. {max(ratios):.2f}) over {len(ratios)} scenes")
    doc = {"vtk_version": vtk.vtkVersion.GetVTKVersion(), "cpus": os.cpu_count(),
           "threads": a.threads, "size": a.size, "runs": a.runs, "wiggle_deg": a.wiggle,
           "sample_distances": sds,
           "cohray_time": "stats time_ms.render of bin/cohray-render --threads N --batch -"
                          " (one process: volume and cell classes kept between frames)",
           "vtk_time": "VolumeMapperRenderStartEvent to VolumeMapperRenderEndEvent"
                       " (frame_ms: the whole vtkRenderWindow.Render call)",
           "cohray_image": "float32 raw quantised to round(255*clamp(v)), as its PNG",
           "vtk_image": "8-bit RGB read back with vtkWindowToImageFilter",
           "errors": "RGB against algorithm reference, clamped to [0,1], unturned frame",
           "scenes": results}
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(doc, f, indent=1)
    print(f"JSON: {a.out}")
    if bad:
        print("peer: VTK does not see what cohray sees (camera or transfer function mismatch):\n  "
              + "\n  ".join(bad), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
