#!/usr/bin/env python3
"""Opens the OVITO/ParaView files of atp with real readers (`ase`, `meshio`) and checks their values
against the recording (decoded with python/atp_mcap) or the run's summary.

usage:
  check_outputs.py extxyz RUN.mcap ATOMS.xyz EVERY [pe]   the md role's / atp export's trajectory; with
                                                         `pe`, the md role's per-atom energies (Σ = reported)
  check_outputs.py vtu RUN.mcap DIR                  atp export --to vtu: DIR/coarse.pvd + coarse_*.vtu
  check_outputs.py csv RUN.mcap STEPS.csv            atp export --to csv
  check_outputs.py pvd DIR                           atp continuum-run: DIR/particles.pvd + particles_*.vtu
  check_outputs.py vtu-binary ASCII_DIR BINARY_DIR   the same run with output.vtu_binary: equal arrays
Prints one line of what was checked; exit 1 with the first failure.
"""
import json
import os
import sys
import xml.etree.ElementTree as ET

import numpy as np

import atp_mcap


def fail(msg):
    print(f"FAIL {msg}")
    sys.exit(1)


def pvd_entries(path):
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def check_extxyz(mcap, xyz, every, want_pe=False):
    import ase.io

    rec = atp_mcap.Recording(mcap)
    setup = rec.topic("setup/md")[0].body
    dim = setup.dim
    out = {m.step: m for m in rec.topic("md_out")}
    steps = max(out) + 1
    want = [k for k in range(steps + 1) if k % every == 0 or k == steps]
    frames = ase.io.read(xyz, index=":", format="extxyz")
    if len(frames) != len(want):
        fail(f"{xyz}: {len(frames)} frames, expected {len(want)} (steps {want})")
    period = list(setup.period) + [0.0] * 3
    x0 = np.zeros((len(setup.atom_id), 3))
    x0[:, :dim] = setup.x0.reshape(-1, dim)
    worst, worst_pe = 0.0, 0.0
    for fr, k in zip(frames, want):
        if fr.info.get("step") != k:
            fail(f"frame of step {fr.info.get('step')}, expected {k}")
        if k == 0:
            u, v, t, e = setup.u0, setup.v0, 0.0, setup.energy0
        else:
            m = out[k - 1]
            u, v, t, e = m.body.u, m.body.v, m.time, m.body.energy
        if fr.info.get("Time") != t:
            fail(f"step {k}: Time {fr.info.get('Time')}, recording {t}")
        if fr.info.get("kinetic") != e.kinetic:
            fail(f"step {k}: kinetic {fr.info.get('kinetic')}, recording {e.kinetic}")
        pos = x0.copy()
        pos[:, :dim] += u.reshape(-1, dim)
        for d in range(dim):
            if period[d] > 0:
                pos[:, d] = np.mod(pos[:, d], period[d])
        vel = np.zeros_like(pos)
        vel[:, :dim] = v.reshape(-1, dim)
        if not np.array_equal(fr.arrays["id"], setup.atom_id):
            fail(f"step {k}: atom ids differ")
        dp = np.abs(fr.get_positions() - pos).max()
        dv = np.abs(fr.arrays["velo"] - vel).max()
        worst = max(worst, dp, dv)
        if dp > 0 or dv > 0:
            fail(f"step {k}: positions differ by {dp}, velocities by {dv}")
        groups = np.ones(len(setup.atom_id), dtype=int)
        groups[np.asarray(setup.boundary, dtype=int)] = 2
        if not np.array_equal(fr.arrays["group"], groups):
            fail(f"step {k}: groups differ")
        # m|v|²/(d k_B): lj k_B = 1; metal amu·Å²/ps² → eV (mvv2e), k_B in eV/K (bridge::thermal::KB_METAL).
        mvv, kb = (1.0364269e-4, 8.617333262e-5) if setup.units == "Metal" else (1.0, 1.0)
        tk = setup.mass * (vel**2).sum(axis=1) * mvv / (dim * kb)
        if np.abs(fr.arrays["temperature"] - tk).max() > 1e-12 * max(1.0, tk.max()):
            fail(f"step {k}: per-atom temperatures differ by {np.abs(fr.arrays['temperature'] - tk).max()}")
        # The md role's per-atom potential energies (LAMMPS pe/atom, absolute): Σ pe + pe_ghosts − pe_reference
        # is the frame's potential_interior + potential_boundary (the energies from the perfect lattice).
        if want_pe:
            if "pe" not in fr.arrays:
                fail(f"step {k}: no pe column")
            want_unit = "eV" if setup.units == "Metal" else "epsilon"
            if fr.info.get("pe_units") != want_unit:
                fail(f"step {k}: pe_units {fr.info.get('pe_units')}, expected {want_unit}")
            total = fr.arrays["pe"].sum() + fr.info["pe_ghosts"]
            reported = e.potential_interior + e.potential_boundary + fr.info["pe_reference"]
            scale = max(abs(reported), abs(fr.info["pe_reference"]), 1e-300)
            rel = abs(total - reported) / scale
            worst_pe = max(worst_pe, rel)
            if rel > 1e-10:
                fail(f"step {k}: Σ pe + pe_ghosts = {total!r}, reported {reported!r} (relative {rel:.2e})")
    pbc = "".join("T" if p else "F" for p in frames[0].pbc)
    fr0_pe = frames[0].arrays.get("pe")
    print(f"extxyz {xyz}: ase read {len(frames)} frames of {len(frames[0])} atoms (steps {want[0]}..{want[-1]}, pbc {pbc}); positions, velocities, ids, groups, Time, energies = recording exactly"
          + (f"; Σ pe = reported potential energy to {worst_pe:.1e} relative (pe in {frames[0].info['pe_units']}, "
             f"frame 0 pe {fr0_pe.min():.6g}..{fr0_pe.max():.6g})" if want_pe else ""))


def check_vtu(mcap, d):
    import meshio

    rec = atp_mcap.Recording(mcap)
    c = rec.topic("setup/continuum")[0].body
    b = rec.topic("setup/bridge")[0].body
    coarse = rec.topic("coarse")
    dim = c.dim
    entries = pvd_entries(os.path.join(d, "coarse.pvd"))
    if len(entries) != len(coarse):
        fail(f"coarse.pvd has {len(entries)} files, the recording {len(coarse)} coarse messages")
    x = c.x.reshape(-1, dim)[np.asarray(b.coarse_set, dtype=int)]
    for (t, f), m in zip(entries, coarse):
        if t != m.time:
            fail(f"{f}: time {t}, coarse({m.step}) at {m.time}")
        mesh = meshio.read(os.path.join(d, f))
        if not np.array_equal(mesh.points[:, :dim], x):
            fail(f"{f}: points are not the coarse set's particles")
        for name in ("d", "v", "a"):
            got = mesh.point_data[name][:, :dim]
            want = getattr(m.body, name).reshape(-1, dim)
            if not np.array_equal(got, want):
                fail(f"{f}: {name} differs by {np.abs(got - want).max()}")
        if len(m.body.temperature) and not np.array_equal(mesh.point_data["temperature"], m.body.temperature):
            fail(f"{f}: temperature differs")
    print(f"vtu {d}: meshio read {len(entries)} VTU files of {len(x)} particles from coarse.pvd; times, points, d, v, a = recording exactly")


def check_csv(mcap, path):
    rec = atp_mcap.Recording(mcap)
    a = np.genfromtxt(path, delimiter=",", names=True)
    setup = rec.topic("setup/md")[0].body
    out = {m.step: m.body for m in rec.topic("md_out")}
    co = {m.step: m.body for m in rec.topic("coarse")}
    dt = rec.topic("setup/continuum")[0].body.dt
    if len(a) != max(out) + 2:
        fail(f"{path}: {len(a)} rows, expected {max(out) + 2}")
    for row in a:
        k = int(row["step"])
        e = setup.energy0 if k == 0 else out[k - 1].energy
        if row["time"] != k * dt or row["md_kinetic"] != e.kinetic or row["md_potential_interior"] != e.potential_interior:
            fail(f"{path}: row {k} differs from the recording")
        if k in co and (row["continuum_kinetic"] != co[k].kinetic or row["continuum_strain"] != co[k].strain):
            fail(f"{path}: row {k}: continuum energies differ")
    print(f"csv {path}: {len(a)} rows = recording exactly")


def check_pvd(d):
    import meshio

    s = json.load(open(os.path.join(d, "summary.json")))
    entries = pvd_entries(os.path.join(d, "particles.pvd"))
    if [f for _, f in entries] != s["vtu"]:
        fail(f"particles.pvd lists {[f for _, f in entries]}, the run wrote {s['vtu']}")
    ts = [t for t, _ in entries]
    if any(b <= a for a, b in zip(ts, ts[1:])):
        fail(f"particles.pvd times are not increasing: {ts}")
    for t, f in entries:
        k = int(f.split("_")[1].split(".")[0])
        if abs(t - k * s["dt_s"]) > 1e-12 * abs(t):
            fail(f"{f}: time {t}, expected step {k} × dt {s['dt_s']}")
        m = meshio.read(os.path.join(d, f))
        if len(m.points) != s["particles"] or "u" not in m.point_data:
            fail(f"{f}: {len(m.points)} points, point data {list(m.point_data)}")
    if abs(ts[-1] - s["t_end_s"]) > 1e-12 * s["t_end_s"]:
        fail(f"last time {ts[-1]}, t_end {s['t_end_s']}")
    print(f"pvd {d}: meshio read the {len(entries)} VTU files of particles.pvd ({s['particles']} particles), times k·dt up to t_end")


def check_vtu_binary(da, db):
    import meshio

    ea, eb = pvd_entries(os.path.join(da, "particles.pvd")), pvd_entries(os.path.join(db, "particles.pvd"))
    if ea != eb:
        fail(f"the two series differ: {ea} / {eb}")
    size = [0, 0]
    for t, f in ea:
        if b"AppendedData" not in open(os.path.join(db, f), "rb").read():
            fail(f"{db}/{f} has no appended data")
        a, b = meshio.read(os.path.join(da, f)), meshio.read(os.path.join(db, f))
        if not np.array_equal(a.points, b.points) or sorted(a.point_data) != sorted(b.point_data):
            fail(f"{f}: points or fields differ")
        for k in a.point_data:
            if not np.array_equal(a.point_data[k], b.point_data[k]):
                fail(f"{f}: {k} differs between ASCII and binary")
        if b.field_data["TimeValue"][0] != t:
            fail(f"{f}: TimeValue {b.field_data['TimeValue']} against the pvd's {t}")
        size[0] += os.path.getsize(os.path.join(da, f))
        size[1] += os.path.getsize(os.path.join(db, f))
    print(f"vtu-binary: {len(ea)} files, every array equal to the ASCII files' (meshio), {size[1] / size[0]:.2f} of their bytes")


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else ""
    if mode == "extxyz" and len(sys.argv) in (5, 6) and sys.argv[5:] in ([], ["pe"]):
        check_extxyz(sys.argv[2], sys.argv[3], int(sys.argv[4]), want_pe=sys.argv[5:] == ["pe"])
    elif mode == "vtu" and len(sys.argv) == 4:
        check_vtu(sys.argv[2], sys.argv[3])
    elif mode == "csv" and len(sys.argv) == 4:
        check_csv(sys.argv[2], sys.argv[3])
    elif mode == "vtu-binary" and len(sys.argv) == 4:
        check_vtu_binary(sys.argv[2], sys.argv[3])
    elif mode == "pvd" and len(sys.argv) == 3:
        check_pvd(sys.argv[2])
    else:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
