//! Every key of the scene language with its unit and one doc line, and the listing `atp check` prints
//! (the resolved value of every key, its unit, and whether it is the default). A unit test keeps this
//! table and the scene types in step.

use toml::{Table, Value};

/// (dotted key, unit, doc) for every leaf key of [`super::Scene`]. Units: `time`, `length`, `mass`,
/// `energy`, `temperature` are the scene's unit system (`units`); `—` dimensionless or a word.
pub const KEY_DOCS: &[(&str, &str, &str)] = &[
    ("units", "—", "unit system: lj or metal"),
    ("threads", "—", "worker threads of the MD engine and the plate's stress update; 0 = RAYON_NUM_THREADS or all cores (results do not depend on it)"),
    ("time.dt", "time", "particle step Δt (MD step δt = Δt/md.n_sub)"),
    ("time.steps", "—", "particle steps (lock-step rounds)"),
    ("md.engine", "—", "MD engine: atp, or lammps (liblammps loaded at run time; hex lattices)"),
    ("md.lammps.library", "path", "lammps engine: the shared library; \"\" = ATP_LAMMPS_LIBRARY, else liblammps.so.0 (Debian path first)"),
    ("md.lammps.ghost_lag", "MD steps", "lammps engine: 1 = ghosts one step late (the cross-engine tests' negative control); 0 = correct"),
    ("md.lammps.commands", "—", "lammps engine: extra LAMMPS commands after the setup (dump, compute, fix halt; not the atoms, integrator or pair style)"),
    ("md.lammps.omp_threads", "—", "lammps engine: 0 = serial styles; N ≥ 1 = OPENMP styles on N threads (-sf omp -pk omp N; a library with OPENMP, e.g. the PyPI wheel; round-off differences)"),
    ("md.lammps.log", "path", "lammps engine: LAMMPS's log file; \"\" = atp-lammps-<pid>.log in the temporary directory"),
    ("md.lattice.style", "—", "chain (1D), hex (2D triangular, rows along x), or bcc/fcc (3D metal slab across the plate, periodic along x and z; metal units, EAM)"),
    ("md.lattice.a", "length", "nearest-neighbour distance; 0 = the potential's minimum (bcc/fcc: the cubic lattice constant; 0 = zero pressure)"),
    ("md.lattice.mass", "mass", "atom mass (bcc/fcc: from the potential file)"),
    ("md.lattice.atoms_per_row", "—", "hex: atoms per row M (the strip's period M·a; patch kernels' period); bcc/fcc: cubic cells along x (a closed patch: the kernels' period, ≥ columns + the force constants' reach)"),
    ("md.potential.style", "—", "harmonic, lj or morse (chain: nearest-neighbour bonds); eam/fs or eam/alloy (bcc/fcc)"),
    ("md.potential.k", "energy/length²", "harmonic spring constant"),
    ("md.potential.r0", "length", "harmonic/Morse equilibrium distance"),
    ("md.potential.epsilon", "energy", "LJ ε"),
    ("md.potential.sigma", "length", "LJ σ"),
    ("md.potential.cutoff", "length", "hex: LJ cutoff, between a and √3·a"),
    ("md.potential.d0", "energy", "Morse well depth"),
    ("md.potential.alpha", "1/length", "Morse width"),
    ("md.potential.file", "path", "bcc/fcc: the EAM setfl file (as given, else $LAMMPS_POTENTIALS, /usr/share/lammps/potentials)"),
    ("md.potential.element", "—", "bcc/fcc: the element of the file"),
    ("md.first", "lattice index", "chain: first real atom"),
    ("md.last", "lattice index", "chain: last real atom"),
    ("md.rows", "—", "hex: rows of Ω_md (≥ 4); bcc/fcc: atomic layers along y, spacing a/2 (≥ 2R + 2)"),
    ("md.thickness_cells", "—", "bcc/fcc: cubic cells along z (the periodic thickness)"),
    ("md.columns", "—", "hex: 0 = periodic strip; S > 0 = closed patch of S atoms per row; bcc/fcc: 0 = slab across the plate, W > 0 = closed patch W cubic cells wide"),
    ("md.n_sub", "—", "MD steps per particle step"),
    ("md.skin", "length", "hex: Verlet skin"),
    ("md.pad_rows", "—", "hex all-atom: rows added on each side; 0 = from the sound speed and the run time"),
    ("md.temperature", "temperature", "hex: initial temperature (velocities at 2T, seeded)"),
    ("md.seed", "—", "seed of the initial velocities"),
    ("continuum.model", "—", "bar (1D, around a chain) or plate (plane strain, around a hex Ω_md)"),
    ("continuum.material", "—", "cauchy_born: the law of the MD potential, computed"),
    ("continuum.x_min", "length", "bar: left end"),
    ("continuum.x_max", "length", "bar: right end"),
    ("continuum.spacing", "length", "bar: particle spacing h"),
    ("continuum.atoms_per_spacing", "lattice spacings", "plate: particle spacing along x, h_x = n·a"),
    ("continuum.below", "length", "plate: extent below the bottom boundary row"),
    ("continuum.above", "length", "plate: extent above the top boundary row"),
    ("continuum.beside", "length", "plate around a patch: extent left and right of it"),
    ("continuum.support_factor", "spacing", "cubic B-spline support radius over the spacing"),
    ("continuum.gauss", "—", "Gauss points per direction and cell (1–8)"),
    ("continuum.edges", "—", "plate: outer edges held (velocity 0) or free"),
    ("continuum.dt_safety", "—", "plate: Δt ≤ dt_safety × the estimated stable step"),
    ("boundary.type", "—", "ghosts: thk (absorbing), coarse (coarse field only), fixed (held), free (none)"),
    ("boundary.kernel", "—", "auto, exact, numeric (chain); static_split, velocity, displacement (hex)"),
    ("boundary.form", "—", "chain kernels: velocity or displacement form"),
    ("boundary.t_c", "time", "kernel truncation; 0 = the whole run"),
    ("boundary.neighbours", "—", "hex: in-plane neighbours kept J, or all (per Fourier mode); bcc/fcc: cells kept along a face J (a closed patch needs an integer)"),
    ("boundary.taper", "—", "hex static_split: abrupt, bartlett or parzen window after t_c"),
    ("boundary.probe_steps", "—", "atp kernel: MD steps of the stability probe"),
    ("boundary.cache_dir", "path", "hex kernel cache directory"),
    ("boundary.random_force", "—", "experimental (default off: heats the strip, README): thk on a hex strip or a bcc/fcc slab at md.temperature > 0, add the phonon bath's random ghost displacement at k_B·T0 (GLE boundary)"),
    ("thermal.enabled", "—", "thermal coupling across Γ_md"),
    ("thermal.cells", "—", "rescaling cells [nx, ny] (≥ 8 atoms each)"),
    ("thermal.nodes_per_cell", "—", "grid cells per rescaling cell [x, y]"),
    ("thermal.kappa", "energy/(time·temperature); metal: eV/(ps·Å·K)", "conductivity of plate and grid (lj 2D; metal 3D, 1 W/(m·K) = 6.2415e-4); 0 = lj 20, metal 0.05"),
    ("thermal.grid_kappa", "as thermal.kappa", "conductivity of the grid over Ω_md; 0 = thermal.kappa"),
    ("thermal.hot_temperature", "temperature", "temperature held on the heated plate edges"),
    ("thermal.top_temperature", "temperature", "temperature held on the top edge with hot_edges = both; 0 = hot_temperature"),
    ("thermal.hot_edges", "—", "heated plate edges: both (a patch's plate: all) or bottom"),
    ("packet.amplitude", "lattice spacings", "packet amplitude A (0 = none)"),
    ("packet.sigma", "lattice spacings", "packet width σ"),
    ("packet.wavelength", "lattice spacings", "modulation wavelength H; 0 = σ/4"),
    ("packet.modulation", "—", "modulation depth b"),
    ("packet.center", "length", "centre [x] or [x, y]; empty = the centre of Ω_md"),
    ("strain.gradient", "—", "hex strip or bcc/fcc slab (in the x–y plane): initial ∂u_i/∂X_j, row-major [xx, xy, yx, yy]"),
    ("bus.timeout_s", "s", "timeout of every wait"),
    ("bus.flush_every", "steps", "the recorder flushes its MCAP chunk this often"),
    ("output.atoms_every", "steps", "md role: an extended-XYZ frame of the atoms every N particle steps (and step 0 and the last) to DIR/atoms.xyz; 0 = none"),
    ("output.viz_every", "steps", "recorder: Foxglove visual channels viz/atoms, viz/particles (foxglove.SceneUpdate JSON) every N particle steps and at step 0; 0 = none"),
    ("bus.stall_s", "s", "a role silent this long (no keep-alive either: stopped, hung) is reported by name and the run stops"),
    ("bus.snapshot_every", "steps", "each solver role records its state this often, so that `atp run --resume` restarts from the last snapshot instead of recomputing the run; 0 = none"),
];

/// Leaf keys of a table (dotted; arrays of tables as `key[].leaf`), with their values, in order.
pub fn leaves(t: &Table) -> Vec<(String, Value)> {
    fn walk(t: &Table, prefix: &str, out: &mut Vec<(String, Value)>) {
        for (k, v) in t {
            let path = format!("{prefix}{k}");
            match v {
                Value::Table(s) => walk(s, &format!("{path}."), out),
                Value::Array(a) if !a.is_empty() && a.iter().all(|x| x.is_table()) => {
                    for x in a {
                        if let Value::Table(s) = x {
                            walk(s, &format!("{path}[]."), out);
                        }
                    }
                }
                _ => out.push((path, v.clone())),
            }
        }
    }
    let mut out = vec![];
    walk(t, "", &mut out);
    out
}

/// The value at a dotted path (`a.b[].c` is not looked up: array-of-table entries have no default).
fn lookup<'a>(t: &'a Table, path: &str) -> Option<&'a Value> {
    let mut parts = path.split('.');
    let mut v = t.get(parts.next()?)?;
    for p in parts {
        v = v.as_table()?.get(p)?;
    }
    Some(v)
}

/// The `atp check` listing: one line per leaf key of `resolved` — key, value, unit, `(default)` when
/// it equals `defaults`, `(unused)` when `unused(key)` says the scene's components do not read it — and
/// the doc line. A key missing from `docs` is an error (a bug).
pub fn listing(
    resolved: &Table,
    defaults: &Table,
    docs: &[(&str, &str, &str)],
    unused: &dyn Fn(&str) -> bool,
) -> Result<String, String> {
    let rows = leaves(resolved);
    let mut out = String::new();
    let width = rows.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    for (k, v) in rows {
        let (unit, doc) = docs
            .iter()
            .find(|d| d.0 == k)
            .map(|d| (d.1, d.2))
            .ok_or_else(|| format!("key `{k}` has no entry in the key table"))?;
        let is_default = !k.contains("[]") && lookup(defaults, &k) == Some(&v);
        let value = match &v {
            Value::String(s) => format!("{s:?}"),
            other => other.to_string(),
        };
        let mark = match (is_default, unused(&k)) {
            (_, true) => "(unused)",
            (true, false) => "(default)",
            _ => "",
        };
        out += &format!("{k:<width$}  {value:<24} {unit:<16} {mark:<9}  {doc}\n");
    }
    Ok(out)
}
