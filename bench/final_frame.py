#!/usr/bin/env python3
"""final_frame.py - the viewer's final frame, the one it asks for when a drag ends, per preset.

usage: python3 bench/final_frame.py [--bin BIN] [--size N] [--runs R] [--threads T]
                                    [--wiggle DEG] [--json FILE]

Starts BIN/cohray-server (T worker threads, a free port on 127.0.0.1, data/ and
config/presets/) and POSTs each preset of config/presets/ whose volume data/ holds to
/api/render as the viewer does when the mouse is released: the preset's request at N x N, as
PNG. Two warm-up frames per preset (they load the volume and build its cell classes, as the
drag's previews did in the viewer), then R frames, frame k with the camera turned by k * DEG
degrees so that no two are alike. Per preset the medians of the stats (X-Cohray-Stats:
time_ms.render, .encode, .total - the server's own time for the request, HTTP included) and of
the client's wall time, and the issue's goals: total <= 150 ms for the CT presets without
shading, <= 250 ms for mri-head, at 512x512 on a 2-core machine (the shaded presets have none:
printed for reference). Times move with the machine's load: read `cores` (the server's CPU time
over the frames' wall time, near T when nothing else ran). Plain Python: no numpy, no VTK."""
import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time
import urllib.error
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from turn import wiggle  # noqa: E402

GOALS = {"ct-head-bone": 150, "ct-head-skin": 150, "mri-head": 250}


def start_server(binary, threads):
    srv = subprocess.Popen([os.path.join(binary, "cohray-server"), "--listen", "127.0.0.1:0",
                            "--threads", str(threads), "--data-dir", "data",
                            "--presets-dir", "config/presets"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    line = srv.stdout.readline()  # "cohray-server listening on http://127.0.0.1:PORT/"
    if "http://" not in line:
        srv.kill()
        sys.exit(f"final_frame: cohray-server did not start: {line.strip()!r}")
    url = line.split("http://", 1)[1].split("/", 1)[0]
    return srv, url


def server_cpu_s(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def post(url, req):
    body = json.dumps(req).encode()
    r = urllib.request.Request(f"http://{url}/api/render", data=body,
                               headers={"Content-Type": "application/json"})
    t0 = time.perf_counter()
    try:
        with urllib.request.urlopen(r, timeout=300) as resp:
            resp.read()
            stats = json.loads(resp.headers["X-Cohray-Stats"])
    except urllib.error.HTTPError as e:  # the request refused: the preset is skipped
        return None, e.read().decode(errors="replace")
    except (urllib.error.URLError, OSError) as e:  # the server gone: nothing more to measure
        sys.exit(f"final_frame: POST /api/render failed: {e}")
    return ((time.perf_counter() - t0) * 1000, stats), None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="bin")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--wiggle", type=float, default=0.3, help="degrees per frame")
    ap.add_argument("--json", default="bench/out/final-frame.json")
    a = ap.parse_args()
    if a.runs < 1 or a.size < 1 or a.threads < 1:
        ap.error("--runs, --size and --threads take a whole number of at least 1")
    os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    srv, url = start_server(a.bin, a.threads)
    rows = []
    try:
        print(f"final_frame: cohray-server --threads {a.threads} at {url}, each preset at "
              f"{a.size}x{a.size} PNG; 2 warm-up frames, then the medians of {a.runs}")
        print(f"{'preset':<22} {'render':>8} {'encode':>8} {'total':>8} {'client':>8} "
              f"{'cores':>6}  goal (total)")
        for fn in sorted(os.listdir("config/presets")):
            if not fn.endswith(".json"):
                continue
            pid = fn[:-5]
            with open(os.path.join("config/presets", fn)) as f:
                preset = json.load(f)
            preset.pop("name", None)
            preset.update(width=a.size, height=a.size, format="png")
            frames, err = [], None
            cpu0, wall = 0.0, 0.0
            for k in range(-2, a.runs):
                cam = wiggle(preset["camera"], a.wiggle * max(k, 0), [0, 0, 1])
                req = dict(preset, camera=cam)
                if k == 0:
                    cpu0, t0 = server_cpu_s(srv.pid), time.perf_counter()
                res, err = post(url, req)
                if res is None:
                    break
                if k >= 0:
                    frames.append(res)
            if err is not None:
                print(f"{pid:<22} skipped: {err.strip()[:120]}")
                continue
            wall = time.perf_counter() - t0
            cores = (server_cpu_s(srv.pid) - cpu0) / wall if wall > 0 else float("nan")
            med = {k: statistics.median(s["time_ms"][k] for _, s in frames)
                   for k in ("render", "encode", "total")}
            client = statistics.median(ms for ms, _ in frames)
            goal = GOALS.get(pid) if a.size == 512 else None
            verdict = "" if goal is None else \
                f"<= {goal} ms: {'met' if med['total'] <= goal else 'not met'}"
            print(f"{pid:<22} {med['render']:8.1f} {med['encode']:8.1f} {med['total']:8.1f} "
                  f"{client:8.1f} {cores:6.2f}  {verdict}")
            rows.append(dict(preset=pid, render_ms=med["render"], encode_ms=med["encode"],
                             total_ms=med["total"], client_ms=client, cores=cores,
                             goal_ms=goal, met=None if goal is None else med["total"] <= goal))
    finally:
        srv.send_signal(signal.SIGTERM)
        srv.wait(30)
    os.makedirs(os.path.dirname(a.json) or ".", exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(dict(size=a.size, runs=a.runs, threads=a.threads, presets=rows), f, indent=1)
    print(f"JSON: {a.json}")
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
