"""`atp summary` in Python: the same fields, computed the same way (`atp/src/metrics.rs`,
`atp/src/metrics2d.rs`; README.md "summary.json"). Sums run in the Rust code's order over Python floats,
so the values agree with `atp summary` to the last bits except where a libm function (hypot, pow) rounds
differently; the CI test (tests/tests/python_reader.rs) compares them at 1e-12 relative.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional

try:
    import tomllib as _toml  # Python ≥ 3.11
except ModuleNotFoundError:  # pragma: no cover
    import tomli as _toml  # type: ignore[no-redef]


def _median(v: List[float]) -> Optional[float]:
    if not v:
        return None
    v = sorted(v)
    n = len(v)
    return v[n // 2] if n % 2 == 1 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def _decoded(rec, topic):
    return [m for m in rec.messages if m.encoding == "bincode" and m.topic == topic]


class _Trace:
    def __init__(self, rec):
        setups = _decoded(rec, "setup/md")
        if not setups:
            raise ValueError("recording has no setup/md")
        self.setup = setups[-1].body
        out = {}
        for m in _decoded(rec, "md_out"):
            out[m.step] = m.body
        self.out = [out[k] for k in sorted(out)]


def _energy_total(e) -> float:
    return e.kinetic + e.potential_interior + e.potential_boundary


def _round(x: float) -> float:
    """Rust's f64::round (half away from zero)."""
    return math.copysign(math.floor(abs(x) + 0.5), x)


def hex_bonds(setup):
    """Nearest-neighbour bonds of a 2D setup/md, ascending (i, j): pairs at distance a (within 1e-6·a),
    minimum image along periodic directions (metrics2d::hex_bonds)."""
    import numpy as np

    a = setup.lattice_constant
    x = np.asarray(setup.x0, dtype=float).reshape(-1, 2)
    period = list(setup.period) if len(setup.period) else [0.0, 0.0]
    bonds = []
    n = len(x)
    for i in range(n):
        r = x[i + 1 :] - x[i]
        for d in range(2):
            if period[d] > 0.0:
                r[:, d] -= period[d] * np.round(r[:, d] / period[d])
        near = np.nonzero(np.abs(np.hypot(r[:, 0], r[:, 1]) - a) <= 1e-5 * a)[0]
        for k in near:
            j = i + 1 + int(k)
            rr = [float(x[j, d] - x[i, d]) for d in range(2)]
            for d in range(2):
                if period[d] > 0.0:
                    rr[d] -= period[d] * _round(rr[d] / period[d])
            dist = math.hypot(rr[0], rr[1])
            if abs(dist - a) <= 1e-6 * a:
                bonds.append((i, j, rr[0] / dist, rr[1] / dist))
    return bonds


def linear_energy(bonds, mass, du, dv, kr, kt) -> float:
    """½Σm|dv|² + Σ_bonds ½[k_r((Δu)·ê)² + k_t((Δu)·t̂)²] (metrics2d::linear_energy)."""
    du = [float(v) for v in du]
    dv = [float(v) for v in dv]
    kinetic = 0.0
    for k, m in enumerate(mass):
        kinetic += 0.5 * float(m) * (dv[2 * k] * dv[2 * k] + dv[2 * k + 1] * dv[2 * k + 1])
    potential = 0.0
    for i, j, e0, e1 in bonds:
        d0, d1 = du[2 * j] - du[2 * i], du[2 * j + 1] - du[2 * i + 1]
        r = d0 * e0 + d1 * e1
        t = -d0 * e1 + d1 * e0
        potential += 0.5 * (kr * r * r + kt * t * t)
    return kinetic + potential


def _atom_map(run: _Trace, ref: _Trace) -> List[int]:
    index = {int(i): k for k, i in enumerate(ref.setup.atom_id)}
    out = []
    for i in run.setup.atom_id:
        if int(i) not in index:
            raise ValueError(f"reference has no atom {int(i)}")
        out.append(index[int(i)])
    return out


def _displacement_rel_l2(run: _Trace, ref: _Trace):
    # Dofs: every component of every atom (the chain 1, the slab 3).
    d = run.setup.dim
    mp = [d * j + c for j in _atom_map(run, ref) for c in range(d)]

    def s(u):
        acc = 0.0
        for j in mp:
            acc += float(u[j]) * float(u[j])
        return acc

    s0 = s(ref.setup.u0)
    n = min(len(run.out), len(ref.out))
    sr = [s(ref.out[k].u) for k in range(n)]
    first = next((k for k, x in enumerate(sr) if x < 0.95 * s0), None)
    if first is None:
        raise ValueError("the packet never leaves Ω_md in the reference")
    last = next((k for k in range(n - 1, -1, -1) if sr[k] > 0.05 * s0), n - 1)
    last = max(last, first)
    num = den = 0.0
    for k in range(first, last + 1):
        u, ur = run.out[k].u, ref.out[k].u
        for i, j in enumerate(mp):
            d = float(u[i]) - float(ur[j])
            num += d * d
            den += float(ur[j]) * float(ur[j])
    return math.sqrt(num / den), first, last


def _powi(x: float, n: int) -> float:
    """Rust's f64::powi (LLVM's powi: binary exponentiation by repeated squaring)."""
    r = 1.0
    while True:
        if n & 1:
            r *= x
        n //= 2
        if n == 0:
            return r
        x *= x


_METAL_MVV2E = 1.0364269e-4  # amu·Å²/ps² in eV (atomistic::Units::Metal.mvv_to_energy)


def _spurious_kinetic_fraction(run: _Trace, ref: _Trace) -> float:
    atoms = _atom_map(run, ref)
    d = run.setup.dim
    if not run.out or len(ref.out) < len(run.out):
        raise ValueError("the reference is shorter than the run")
    a, b = run.out[-1], ref.out[len(run.out) - 1]
    mvv = _METAL_MVV2E if run.setup.units == "Metal" else 1.0
    ke = 0.0
    for i, j in enumerate(atoms):
        for c in range(d):
            dv = float(a.v[d * i + c]) - float(b.v[d * j + c])
            ke += 0.5 * float(run.setup.mass[i]) * dv * dv
    return ke * mvv / _energy_total(run.setup.energy0)


def _lj_lattice(epsilon: float, sigma: float, a: float):
    s6, s12 = _powi(sigma, 6), _powi(sigma, 12)
    d1 = 4.0 * epsilon * (-12.0 * s12 / _powi(a, 13) + 6.0 * s6 / _powi(a, 7))
    d2 = 4.0 * epsilon * (156.0 * s12 / _powi(a, 14) - 42.0 * s6 / _powi(a, 8))
    return d2, d1 / a


def _max_nan(acc: float, x: float) -> float:
    return x if (math.isnan(x) or x > acc) else acc


def _metrics2d(rec, trace: _Trace, ref: Optional[_Trace], coupled: bool, metrics: Dict):
    text = rec.scene
    if text is None:
        raise ValueError("recording has no scene attachment")
    sc = _toml.loads(text)
    md = sc.get("md", {})
    lat, pot = md.get("lattice", {}), md.get("potential", {})
    eps_, sig = float(pot.get("epsilon", 1.0)), float(pot.get("sigma", 1.0))
    a = float(lat.get("a", 0.0))
    if a <= 0.0:
        a = 2.0 ** (1.0 / 6.0) * sig if pot.get("style", "lj") == "lj" else float(pot.get("r0", 1.0))
    mass = float(lat.get("mass", 1.0))
    kr, kt = _lj_lattice(eps_, sig, a)
    setup = trace.setup
    bonds = hex_bonds(setup)
    e0 = linear_energy(bonds, setup.mass, setup.u0, setup.v0, kr, kt)
    if trace.out:
        last = trace.out[-1]
        if e0 > 0.0:
            left = linear_energy(bonds, setup.mass, last.u, last.v, kr, kt)
            metrics["md_energy_left_fraction"] = left / e0
        metrics["md_energy_initial_linear"] = e0
    if ref is not None:
        n = len(trace.out) - 1
        if n < 0:
            raise ValueError("the run has no md_out")
        if n >= len(ref.out):
            raise ValueError(f"the reference has no md_out step {n} (it has {len(ref.out)} steps)")
        mp = _atom_map(trace, ref)
        out, rout = trace.out[n], ref.out[n]
        du = [float(out.u[k]) - float(rout.u[mp[k // 2] * 2 + k % 2]) for k in range(2 * len(mp))]
        dv = [float(out.v[k]) - float(rout.v[mp[k // 2] * 2 + k % 2]) for k in range(2 * len(mp))]
        if e0 == 0.0 or not math.isfinite(e0):
            raise ValueError(f"the run's initial linearised energy is {e0}")
        metrics["spurious_energy_fraction"] = linear_energy(bonds, setup.mass, du, dv, kr, kt) / e0
        metrics["spurious_energy_step"] = n
        columns, rows = int(md.get("columns", 0)), int(md.get("rows", 24))
        if columns > 0:
            h = a * math.sqrt(3.0) / 2.0

            def site(i, r):
                return ((i + 0.5 * r + 0.25) * a, r * h)

            c, r_ = columns - 1, rows - 1
            corners = [site(i, r) for i, r in [(0, 0), (c, 0), (0, r_), (c, r_)]]
            x0 = [float(v) for v in setup.x0]
            near = [
                any(math.hypot(x0[2 * k] - kx, x0[2 * k + 1] - ky) <= 3.0 * a * (1.0 + 1e-9) for kx, ky in corners)
                for k in range(len(x0) // 2)
            ]
            duc = [0.0] * len(x0)
            dvc = [0.0] * len(x0)
            for k, j in enumerate(mp):
                if near[k]:
                    for d in range(2):
                        duc[2 * k + d] = float(out.u[2 * k + d]) - float(rout.u[2 * j + d])
                        dvc[2 * k + d] = float(out.v[2 * k + d]) - float(rout.v[2 * j + d])
            metrics["spurious_energy_corner_fraction"] = linear_energy(bonds, setup.mass, duc, dvc, kr, kt) / e0
            metrics["corner_atom_share"] = sum(near) / len(near)
    grad = sc.get("strain", {}).get("gradient", [0.0, 0.0, 0.0, 0.0])
    eps = 0.0
    for g in grad:
        eps = max(eps, abs(float(g)))
    if eps > 0.0:
        scale = kr * a * eps / mass
        if not trace.out:
            raise ValueError("the run has no md_out")
        metrics["ghost_force_rel_accel"] = trace.out[0].accel_max / scale
    if coupled and sc.get("thermal", {}).get("enabled", False):
        bcs_by = {}
        for m in _decoded(rec, "md_bc"):
            bcs_by[m.step] = m.body
        bcs = [bcs_by[k] for k in sorted(bcs_by)]
        outs = trace.out
        rel = mom = heat = resc = ab = 0.0
        # Steps whose |Q| is round-off of the run's largest (1e-9 of it) count in the absolute error only
        # (atp/src/metrics2d.rs, thermal_ledger).
        q_max = 0.0
        for bc in bcs:
            q_max = max(q_max, abs(bc.heat_in))
        for bc, o in zip(bcs, outs):
            q, k = bc.heat_in, o.rescale_kinetic
            if q != 0.0 and abs(q) < 1e-9 * q_max and abs(k - q) < 1e-9 * q_max:
                r = 0.0
            elif q == 0.0:
                r = 0.0 if k == 0.0 else math.inf
            else:
                r = abs(k - q) / abs(q)
            rel = _max_nan(rel, r)
            ab = _max_nan(ab, abs(k - q))
            mom = _max_nan(mom, o.rescale_momentum_change)
            heat += q
            resc += k
        metrics["thermal_ledger_rel_error"] = rel
        metrics["thermal_ledger_abs_error"] = ab
        metrics["cell_momentum_change_max"] = mom
        metrics["thermal_heat_in_total"] = heat
        metrics["thermal_rescaled_total"] = resc
        frm = len(bcs) // 2
        nc = len(bcs[0].grid_cell_temperature) if bcs else 0
        tm, tg, count = [0.0] * nc, [0.0] * nc, 0
        for n in range(max(frm, 1), min(len(bcs), len(outs) + 1)):
            o, b = outs[n - 1], bcs[n]
            if len(o.cell_temperature) != nc or len(b.grid_cell_temperature) != nc:
                continue
            for c in range(nc):
                tm[c] += float(o.cell_temperature[c])
                tg[c] += float(b.grid_cell_temperature[c])
            count += 1
        kk = float(max(count, 1))
        metrics["cell_temperature_md_mean"] = [t / kk for t in tm]
        metrics["cell_temperature_grid_mean"] = [t / kk for t in tg]
        metrics["cell_temperature_window_steps"] = [max(frm, 1), max(frm, 1) + count]
        metrics["cell_temperature_rel_error"] = _cell_temperature_rel_error(bcs, outs, frm)
        sm, sg = sum(tm), sum(tg)
        if count > 0 and sg > 0.0:
            metrics["md_temperature_rel_error"] = abs(sm - sg) / sg


def _cell_temperature_rel_error(bcs, outs, from_step: int) -> float:
    first = max(from_step, 1)
    end = min(len(bcs), len(outs) + 1)
    if first >= end:
        raise ValueError(f"no particle step n ≥ {first} with md_bc(n) and md_out(n−1)")
    nc = len(outs[first - 1].cell_temperature)
    if nc == 0:
        raise ValueError(f"md_out({first - 1}) has no cell temperatures")
    tmd, tgr = [0.0] * nc, [0.0] * nc
    for n in range(first, end):
        tm, tg = outs[n - 1].cell_temperature, bcs[n].grid_cell_temperature
        if len(tm) != nc or len(tg) != nc:
            raise ValueError(f"step {n}: cell counts differ")
        for c in range(nc):
            tmd[c] += float(tm[c])
            tgr[c] += float(tg[c])
    steps = float(end - first)
    out = 0.0
    for c in range(nc):
        m, g = tmd[c] / steps, tgr[c] / steps
        out = _max_nan(out, abs(m - g) / g)
    return out


def summary(rec, ref=None) -> dict:
    run = rec.run_id
    if run is None:
        raise ValueError("recording has no run id")
    wall: Dict[str, float] = {}
    compute: Dict[tuple, float] = {}
    cont_wait: Dict[int, float] = {}
    for m in rec.messages:
        if m.encoding != "bincode":
            continue
        if m.topic == "ctl/done":
            wall[m.sender] = m.body.wall_s
        elif m.topic.startswith("diag/"):
            role = m.topic[len("diag/") :]
            d = m.body
            compute[(role, d.step)] = compute.get((role, d.step), 0.0) + d.compute_s
            if role == "continuum":
                cont_wait[d.step] = d.wait_s
    rounds = max(cont_wait) if cont_wait else 0
    bus_rounds = []
    for n in range(rounds):
        w = cont_wait.get(n + 1)
        if w is None:
            continue
        c = compute.get(("bridge", n), 0.0) + compute.get(("md", n), 0.0)
        bus_rounds.append(max(w - c, 0.0))
    metrics: Dict = {}
    trace = _Trace(rec)
    e0 = _energy_total(trace.setup.energy0)
    coupled = any(m.topic == "setup/bridge" for m in rec.messages)
    rt = _Trace(ref) if ref is not None else None
    if trace.setup.dim == 2:
        _metrics2d(rec, trace, rt, coupled, metrics)
    elif coupled and trace.out and trace.setup.dim == 3:
        # The slab: the ghosts' own EAM energy (in potential_boundary) changes with the ghost field; what
        # stays in Ω_md is the real atoms' kinetic + interior energy.
        inner = lambda e: e.kinetic + e.potential_interior
        e0i, last = inner(trace.setup.energy0), inner(trace.out[-1].energy)
        metrics["md_energy_left_fraction"] = last / e0i
        metrics["md_energy_initial"] = e0i
        metrics["md_energy_final"] = last
        # Kinetic temperature 2K/(3 N k_B) of the real atoms over the second half of the run (k_B as
        # atomistic::Units::boltz: LAMMPS's 8.617343e-5 eV/K in metal).
        kb = 8.617343e-5 if trace.setup.units == "Metal" else 1.0
        half = trace.out[len(trace.out) // 2 :]
        ksum = 0.0
        for o in half:
            ksum += o.energy.kinetic
        metrics["md_kinetic_temperature_second_half"] = ksum / len(half) * 2.0 / (3.0 * len(trace.setup.mass) * kb)
    elif coupled and trace.out:
        last = _energy_total(trace.out[-1].energy)
        metrics["reflected_energy_fraction"] = last / e0
        metrics["md_energy_initial"] = e0
        metrics["md_energy_final"] = last
    if rt is not None and trace.setup.dim in (1, 3):
        err, first, last = _displacement_rel_l2(trace, rt)
        metrics["md_displacement_rel_l2"] = err
        metrics["md_displacement_window_steps"] = [first, last]
        if trace.setup.dim == 3:
            metrics["spurious_kinetic_fraction"] = _spurious_kinetic_fraction(trace, rt)
    # The bus's share of the run: the measured rounds' bus time summed (in order, as atp/src/metrics.rs)
    # over the continuum's wall time.
    bus_total = 0.0
    for b in bus_rounds:
        bus_total += b
    w = wall.get("continuum")
    bus_share = bus_total / w if (w is not None and w > 0.0 and bus_rounds) else None
    return {
        "run_id": run,
        "scene_hash": rec.metadata.get("atp", {}).get("scene_hash", ""),
        "steps": len(trace.out),
        "wall_s": dict(sorted(wall.items())),
        "bus_s_per_round": _median(bus_rounds),
        "bus_rounds_measured": len(bus_rounds),
        "bus_share": bus_share,
        "metrics": dict(sorted(metrics.items())),
    }
