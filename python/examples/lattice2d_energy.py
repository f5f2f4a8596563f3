#!/usr/bin/env python3
"""A lattice2d recording in Python (the README's example, run by tests/tests/python_reader.rs).

    atp run scenes/lattice2d.toml --out out/l2 --set time.steps=200
    python3 python/examples/lattice2d_energy.py out/l2/run.mcap out/l2/energy.png

Plots the energy of the MD region Ω_md over time (kinetic, interior and boundary potential, total) and
the ghost atoms' coarse displacement along the interface at a few steps; prints what it plotted.
"""
import sys

import numpy as np

import atp_mcap

path = sys.argv[1]
png = sys.argv[2] if len(sys.argv) > 2 else None

rec = atp_mcap.Recording(path)
setup = rec.topic("setup/md")[0].body                  # atoms, ghosts, masses, time step
dim = setup.dim
out = rec.topic("md_out")                               # the atoms at t_{n+1}, one per particle step
t = np.array([m.time for m in out])
kin = np.array([m.body.energy.kinetic for m in out])
pot_i = np.array([m.body.energy.potential_interior for m in out])
pot_b = np.array([m.body.energy.potential_boundary for m in out])
total = kin + pot_i + pot_b

ghost_x0 = setup.ghost_x0.reshape(-1, dim)              # reference sites of the ghost atoms
bcs = rec.topic("md_bc")                                # ghost trajectories over each particle step
n_sub = setup.n_sub
# md_bc.ghost_coarse is [sub-step][ghost][dim]; the last sub-step is the ghosts at t_{n+1}.
ghost_u = np.array([m.body.ghost_coarse.reshape(n_sub, -1, dim)[-1] for m in bcs])

print(f"{path}: {len(out)} md_out, {len(setup.atom_id)} atoms, {len(ghost_x0)} ghosts, t = {t[0]:.4g}..{t[-1]:.4g}")
print(f"energy of Ω_md: total {total[0]:.6e} -> {total[-1]:.6e} (kinetic {kin[-1]:.3e}, interior {pot_i[-1]:.3e}, boundary {pot_b[-1]:.3e})")
print(f"largest ghost displacement: {np.abs(ghost_u).max():.3e} at step {int(np.abs(ghost_u).max(axis=(1, 2)).argmax())}")

if png:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for y, label in [(kin, "kinetic"), (pot_i, "interior potential"), (pot_b, "boundary potential"), (total, "total")]:
        a1.plot(t, y, label=label)
    a1.set_xlabel("time")
    a1.set_ylabel("energy of Ω_md")
    a1.legend()
    bottom = ghost_x0[:, 1] < np.median(ghost_x0[:, 1])  # the ghost row below Ω_md
    order = np.argsort(ghost_x0[bottom, 0])
    for k in sorted({0, len(bcs) // 2, len(bcs) - 1}):
        a2.plot(ghost_x0[bottom, 0][order], ghost_u[k][bottom][order, 1], label=f"step {bcs[k].step}")
    a2.set_xlabel("x of the ghost site (bottom row)")
    a2.set_ylabel("coarse ghost displacement u_y")
    a2.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=80)
    print(f"wrote {png}")
