#!/usr/bin/env python3
"""The hat's continuum-only ASB onset against particle refinement (issue 12; README, "The onset does not
converge under refinement"). Not a test: it prints one line per level.

    python3 tests/continuum/hat_convergence.py [--radius R] [--safety S] LEVEL ...

LEVEL is SPACING/REFINED in metres (the particle spacing outside and inside the ligament's refined zone),
e.g. 1e-4/5e-5 5e-5/2.5e-5. --radius R (m, default 0: the scene's sharp corners) rounds the hollow's
corner (3.2, 1.0) mm and the crown's concave corner (3.0, 2.0) mm with 8-segment arcs of radius R.
--safety is `time.safety` (default 0.25). Needs target/release/atp (`cargo build --release --bin atp`), or
$ATP_BIN.
"""
import argparse, json, math, os, subprocess, sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

def outer(r):
    mm = 1e-3
    def arc(c, a0, a1, n=8):
        return [[c[0] + r * math.cos(a0 + (a1 - a0) * k / n), c[1] + r * math.sin(a0 + (a1 - a0) * k / n)]
                for k in range(n + 1)]
    if r == 0:
        hollow, crown = [[3.2 * mm, 1.0 * mm]], [[3.0 * mm, 2.0 * mm]]
    else:
        hollow = arc([3.2 * mm + r, 1.0 * mm - r], math.pi, math.pi / 2)
        crown = arc([3.0 * mm - r, 2.0 * mm + r], 0.0, -math.pi / 2)
    pts = [[0.0, 0.0], [3.2 * mm, 0.0]] + hollow + [[5.0 * mm, 1.0 * mm], [5.0 * mm, 5.0 * mm],
          [3.0 * mm, 5.0 * mm]] + crown + [[0.0, 2.0 * mm], [0.0, 0.0]]
    return "[" + ", ".join("[%.9e, %.9e]" % (x, y) for x, y in pts) + "]"

def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--radius", type=float, default=0.0)
    ap.add_argument("--safety", type=float, default=0.25)
    ap.add_argument("--out", default="out/hat-convergence")
    ap.add_argument("levels", nargs="+")
    a = ap.parse_args()
    atp = os.environ.get("ATP_BIN", os.path.join(ROOT, "target", "release", "atp"))
    for lv in a.levels:
        s, f = lv.split("/")
        out = os.path.join(a.out, "r%g_%s" % (a.radius, f))
        cmd = [atp, "continuum-run", os.path.join(ROOT, "scenes/continuum/hat.toml"), "--out", out,
               "--set", "continuum.geometry.outer=" + outer(a.radius),
               "--set", "continuum.particles.spacing=" + s,
               "--set", "continuum.particles.refine=[{min=[2.6e-3,0.6e-3], max=[3.6e-3,2.4e-3], spacing=%s}]" % f,
               "--set", "output.pictures=false", "--set", "output.vtu_every=0",
               "--set", "time.safety=%g" % a.safety]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            print("radius %g, spacing %s / %s: failed: %s" % (a.radius, s, f, p.stderr.strip().splitlines()[-1]))
            continue
        d = json.load(open(os.path.join(out, "summary.json")))
        asb = d["asb"]
        print("radius %g, spacing %s / %s: %s particles, onset %s at %s" % (
            a.radius, s, f, d.get("particles"), asb.get("onset_time"), asb.get("onset_position")))

if __name__ == "__main__":
    sys.exit(main())
