#!/usr/bin/env python3
"""ParaView itself opens a run's snapshots: a short can run by `pelletdem run --local` with a
few snapshots, exported by `pelletdem export --vtk` (VTK XML PolyData and .pvd collections);
Debian's pvpython (headless: no render window is made) reads the three .pvd collections and
the XDMF sidecar (Xdmf3 reader), and what it read must match the HDF5 file read by h5py: the
time steps, the sphere count, the compressive_force of every sphere, the wall triangles, the
contact count and every contact's normal force (N). With Xvfb, pvbatch also renders the
snapshot with examples/paraview/render_snapshot.py and the picture must show the pellets.
Exits 77 (ctest: skipped) with a line saying why where ParaView is not installed.
  test_paraview.py --pelletdem CLI [--pvpython PATH]
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SKIP = 77
# 0.1 s of the quick can with a snapshot every 0.02 s: 5 snapshots
SHORT = {"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1, "steadyStart": 0.02,
         "sampleMass": 0.1, "snapshotInterval": 0.02}
STEP = 2


def check(cond, what):
    if not cond:
        raise AssertionError(what)


def close(a, b, what):
    check(len(a) == len(b), "%s: %d values, want %d" % (what, len(a), len(b)))
    for x, y in zip(a, b):
        check(abs(x - y) <= 1e-12 * max(1.0, abs(y)), "%s: %r, want %r" % (what, x, y))


def render(pvbatch, script_args):
    """pvbatch under a virtual X server of its own: Debian's ParaView renders only through X (its
    build has neither EGL nor OSMesa). Xvfb -displayfd names its display once it takes
    connections. A connection to it fails now and then on some hosts (a sandbox's Unix sockets:
    2-14 % of xcb_connect calls to a healthy Xvfb failed on this project's machine, and
    xvfb-run's pvbatch with them), so a run that could not reach the server is tried again."""
    for attempt in range(4):
        x = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            display = x.stdout.readline().strip()
            check(display.isdigit(), "Xvfb did not start")
            env = dict(os.environ, DISPLAY=":" + display)
            r = subprocess.run([pvbatch] + script_args, capture_output=True, text=True, timeout=120, env=env)
        finally:
            x.terminate()
            x.wait(timeout=30)
        if r.returncode == 0 or "bad X server connection" not in r.stderr:
            break
        print("[paraview] pvbatch could not reach Xvfb (attempt %d), again" % (attempt + 1))
    return r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pelletdem", required=True)
    ap.add_argument("--pvpython", default=shutil.which("pvpython") or shutil.which("pvbatch"))
    args = ap.parse_args()
    if not args.pvpython:
        print("[paraview] SKIPPED: ParaView's pvpython is not installed (Debian 12: apt-get install paraview "
              "python3-paraview, as deploy/install-deps.sh does)")
        return SKIP
    import h5py

    tmp = tempfile.mkdtemp(prefix="pelletdem-pv-")
    try:
        with open(os.path.join(tmp, "can.json"), "w") as f:
            json.dump(SHORT, f)
        h5 = os.path.join(tmp, "can.h5")
        r = subprocess.run([args.pelletdem, "run", "--local", "--file", os.path.join(tmp, "can.json"), "--out", h5],
                           capture_output=True, text=True, timeout=120)
        check(r.returncode == 0, "run --local: " + r.stderr)
        vtp = os.path.join(tmp, "vtp")
        r = subprocess.run([args.pelletdem, "export", h5, "--vtk", vtp], capture_output=True, text=True, timeout=60)
        check(r.returncode == 0, "export: " + r.stderr)
        with h5py.File(h5, "r") as f:
            snaps = f["snapshots"]
            count = int(snaps.attrs["count"])
            times = [float(snaps["%05d" % k].attrs["time"]) for k in range(count)]
            s = snaps["%05d" % STEP]
            spheres = s["position"].shape[0]
            force = [float(x) for x in s["compressive_force"][:]]
            triangles = s["wall_triangles"].shape[0]
            wall_names = s.attrs["wall_names"].split("\n")
            contact_fn = [float(x) for x in s["contact_normal_force"][:]]
            contact_ft = s["contact_tangential_force"][:]
            # the force network's ends: a contact starts at its first sphere's centre and ends at
            # the second's, or for a wall contact (wall index >= 0) on the wall
            ends, pair, wall = s["contact_ends"][:], s["contact_spheres"][:], s["contact_wall"][:]
            position = s["position"][:]
            for k in range(len(contact_fn)):
                check((ends[2 * k] == position[pair[k][0]]).all(), "contact %d does not start at its sphere" % k)
                check((pair[k][1] < 0) == (wall[k] >= 0), "contact %d: spheres %s, wall %d" % (k, pair[k], wall[k]))
                if pair[k][1] >= 0:
                    check((ends[2 * k + 1] == position[pair[k][1]]).all(), "contact %d does not end at its sphere" % k)
        check(count == 5, "%d snapshots in the file, want 5" % count)
        check((wall >= 0).any() and (wall < 0).any(), "want pellet-pellet and pellet-wall contacts in a settled can")

        # pvpython opens a render view only when asked to: no display is needed to read
        env = dict(os.environ)
        env.pop("DISPLAY", None)
        r = subprocess.run([args.pvpython, os.path.join(HERE, "paraview_read.py"), "--vtp-dir", vtp, "--xdmf",
                            os.path.join(tmp, "can.xdmf"), "--step", str(STEP)],
                           capture_output=True, text=True, timeout=120, env=env)
        lines = [line for line in r.stdout.splitlines() if line.startswith("PARAVIEW-JSON ")]
        check(r.returncode == 0 and lines, "pvpython: rc %d\n%s\n%s" % (r.returncode, r.stdout, r.stderr[-3000:]))
        pv = json.loads(lines[-1][len("PARAVIEW-JSON "):])

        for name in ("particles", "walls", "contacts"):
            close(pv[name]["times"], times, name + ".pvd time steps")
            check(len(pv[name]["datasets"]) == 1, "%s.pvd: %d datasets" % (name, len(pv[name]["datasets"])))
        p = pv["particles"]["datasets"][0]
        check(p["points"] == spheres and p["cells"] == spheres, "particles.pvd: %d points" % p["points"])
        close(p["compressive_force"], force, "particles.pvd compressive_force")
        check({"radius", "pellet_id", "velocity", "angular_velocity", "orientation"} <= set(p["point_arrays"]),
              "particles.pvd arrays %s" % p["point_arrays"])
        w = pv["walls"]["datasets"][0]
        check(w["cells"] == triangles and "wall" in w["cell_arrays"], "walls.pvd: %d triangles" % w["cells"])
        check(w["wall_names"] == wall_names == ["can", "baffle"], "walls.pvd wall_names %s" % w["wall_names"])
        c = pv["contacts"]["datasets"][0]
        check(c["cells"] == len(contact_fn) and c["points"] == 2 * len(contact_fn), "contacts.pvd: %d lines" % c["cells"])
        close(c["normal_force"], contact_fn, "contacts.pvd normal_force")
        close([v for t in c["tangential_force"] for v in t], [float(v) for v in contact_ft.ravel()],
              "contacts.pvd tangential_force")

        # the XDMF sidecar: one block per temporal collection (walls, contacts, particles)
        x = pv["xdmf"]
        close(x["times"], times, "XDMF time steps")
        by_points = {d["points"]: d for d in x["datasets"]}
        check(len(x["datasets"]) == 3, "XDMF: %d datasets, want walls, contacts, particles" % len(x["datasets"]))
        xp = [d for d in x["datasets"] if d["compressive_force"] is not None]
        check(len(xp) == 1 and xp[0]["points"] == spheres, "XDMF particles: %s" % by_points.keys())
        close(xp[0]["compressive_force"], force, "XDMF compressive_force")
        xc = [d for d in x["datasets"] if d["normal_force"] is not None]
        check(len(xc) == 1 and xc[0]["cells"] == len(contact_fn), "XDMF contacts")
        close(xc[0]["normal_force"], contact_fn, "XDMF contact_normal_force")
        xw = [d for d in x["datasets"] if "wall_of_triangle" in d["cell_arrays"]]
        check(len(xw) == 1 and xw[0]["cells"] == triangles, "XDMF walls")

        rendered = "not rendered (no Xvfb)"
        pvbatch = shutil.which("pvbatch")
        if shutil.which("Xvfb") and pvbatch:
            png = os.path.join(tmp, "can.png")
            r = render(pvbatch, [os.path.join(ROOT, "examples", "paraview", "render_snapshot.py"), vtp, png,
                                 "--snapshot", str(STEP), "--size", "640", "480", "--no-legend"])
            check(r.returncode == 0 and os.path.exists(png), "render_snapshot.py: " + r.stdout + r.stderr[-3000:])
            import matplotlib.image
            rgb = matplotlib.image.imread(png)[:, :, :3]
            height, width = rgb.shape[:2]
            check((width, height) == (640, 480), "picture %dx%d" % (width, height))
            # the pellets are coloured by their force (viridis: purple to yellow), the walls and
            # their edges grey (no colour bar: --no-legend); the 36 pellets of this can cover
            # some 0.5 % of the picture
            coloured = int(((rgb.max(axis=2) - rgb.min(axis=2)) > 0.15).sum())
            check(coloured > 0.002 * width * height, "%d coloured pixels: no pellets in the picture" % coloured)
            rendered = "rendered by pvbatch (%d of %d pixels coloured)" % (coloured, width * height)
        print("[paraview] ok: ParaView %s read %d snapshots of %d spheres, %d contacts at t = %.3g s "
              "(.pvd and XDMF); %s" % (pv["version"], count, spheres, len(contact_fn), times[STEP], rendered))
        return 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
