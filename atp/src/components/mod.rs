//! The components the roles are composed from, each selected by the scene: the continuum model
//! ([`model`]: bar, plate), the MD engine and its atom layout ([`engine`]: the chain's bond engine,
//! `atomistic::Md`), the geometry of Ω_md ([`region`]: chain, strip, patch), the boundary ([`kernels`]:
//! THK families, coarse-only, fixed, free) and the thermal coupling ([`thermal`]). Dimension-specific
//! numerics live in the numerical crates; these modules only build and join them.

pub mod engine;
pub mod kernels;
pub mod lammps;
pub mod model;
pub mod region;
pub mod slab;
pub mod thermal;

use crate::scene::{positive_key, Lattice, Scene, SceneError, UnitsKey};
use region::Hex;

fn err(s: impl Into<String>) -> SceneError {
    SceneError(s.into())
}

/// Boltzmann's constant in the scene's units, energy/temperature.
pub fn kb(s: &Scene) -> f64 {
    match s.units {
        UnitsKey::Lj => bridge::thermal::KB_LJ,
        UnitsKey::Metal => bridge::thermal::KB_METAL,
    }
}

/// `thermal.kappa` with its units' default for 0 (lj 20; metal 0.05 eV/(ps·Å·K) ≈ 80 W/(m·K)).
pub fn thermal_kappa(s: &Scene) -> f64 {
    match (s.thermal.kappa, s.units) {
        (k, _) if k != 0.0 => k,
        (_, UnitsKey::Lj) => 20.0,
        (_, UnitsKey::Metal) => 0.05,
    }
}

/// `thermal.top_temperature`, 0 = `thermal.hot_temperature`.
pub fn top_temperature(s: &Scene) -> f64 {
    match s.thermal.top_temperature {
        t if t != 0.0 => t,
        _ => s.thermal.hot_temperature,
    }
}

/// The thermal keys that do not depend on the lattice (one line naming the key otherwise).
fn check_thermal_keys(s: &Scene) -> Result<(), SceneError> {
    let t = &s.thermal;
    let nonneg = |name: &str, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(err(format!("key `{name}` = {v}: must be ≥ 0")))
        }
    };
    nonneg("thermal.kappa", t.kappa)?;
    nonneg("thermal.grid_kappa", t.grid_kappa)?;
    nonneg("thermal.top_temperature", t.top_temperature)?;
    positive_key("thermal.hot_temperature", t.hot_temperature)?;
    if t.hot_edges != "both" && t.hot_edges != "bottom" {
        return Err(err(format!(
            "key `thermal.hot_edges` = {:?}: expected \"both\" or \"bottom\"",
            t.hot_edges
        )));
    }
    for d in 0..2 {
        if t.cells[d] == 0 || t.nodes_per_cell[d] == 0 {
            return Err(err(format!(
                "key `thermal.cells`/`thermal.nodes_per_cell` = {:?}/{:?}: entries must be ≥ 1",
                t.cells, t.nodes_per_cell
            )));
        }
    }
    if s.md().temperature <= 0.0 {
        return Err(err(
            "key `md.temperature` = 0: the thermal coupling rescales peculiar velocities, which needs atoms with thermal motion (> 0)",
        ));
    }
    Ok(())
}

/// Boltzmann's constant over the units' kinetic-energy factor (m|v|² in energy: 1 in lj, mvv2e in
/// metal): m|v|²/(d·kinetic_kb) is an atom's kinetic temperature.
pub fn kinetic_kb(s: &Scene) -> f64 {
    kb(s) / units_mvv(s.units())
}

/// The kinetic-energy factor of a unit system (mass·velocity² → energy).
pub fn units_mvv(u: schemas::Units) -> f64 {
    match u {
        schemas::Units::Lj => atomistic::Units::Lj.mvv_to_energy(),
        schemas::Units::Metal => atomistic::Units::Metal.mvv_to_energy(),
    }
}

/// Masses (the units' mass) as inertia in energy·time²/length² (× mvv2e in metal): m|v|²·this is a
/// kinetic energy in the units' energy, as the thermal grid and cells count it.
pub fn inertia(masses: &[f64], u: schemas::Units) -> Vec<f64> {
    let mvv = units_mvv(u);
    masses.iter().map(|m| m * mvv).collect()
}

/// The species of the atoms in trajectories: the slab's element (`md.potential.element`), `X` for the
/// model lattices (chain, hexagon).
pub fn species(s: &Scene) -> String {
    match s.lattice() {
        Ok(Lattice::Slab) => s.md().potential.element.clone(),
        _ => "X".into(),
    }
}

/// What the scene models, one line per role and component (`atp check`).
pub fn describe(s: &Scene) -> Result<Vec<String>, SceneError> {
    let mut out = vec![];
    let roles: Vec<String> = s.roles().iter().map(|r| r.to_string()).collect();
    out.push(format!("roles: {}", roles.join(", ")));
    let md = s.md();
    let lattice = s.lattice()?;
    if lattice == Lattice::Slab {
        return describe_slab(s, out);
    }
    let region = match (lattice, md.columns) {
        (Lattice::Chain, _) => format!(
            "chain, atoms {}..={} ({} atoms), a = {}",
            md.first,
            md.last,
            md.last - md.first + 1,
            s.lattice_constant()
        ),
        (Lattice::Hex, 0) => format!(
            "hex strip, {} atoms per row × {} rows, periodic along x (L = {:.4}), a = {}",
            md.lattice.atoms_per_row,
            md.rows,
            Hex::new(s).period(),
            s.lattice_constant()
        ),
        (Lattice::Hex, c) => format!(
            "hex closed patch, {c} atoms per row × {} rows (four edges, four corners), a = {}",
            md.rows,
            s.lattice_constant()
        ),
        (Lattice::Slab, _) => unreachable!("described by describe_slab"),
    };
    let engine = match lattice {
        Lattice::Chain => "atp chain bonds + velocity Verlet",
        Lattice::Slab => "atp atomistic::Md (EAM, 3D)",
        Lattice::Hex if md.engine == "lammps" => {
            "LAMMPS through liblammps (lj/cut, fix nve, ghosts from fix external)"
        }
        Lattice::Hex => "atp atomistic::Md (neighbour lists, lj/cut)",
    };
    out.push(format!(
        "md: engine {engine}; potential {}; Ω_md {region}; δt = {} ({} sub-steps)",
        md.potential.style,
        s.md_dt(),
        md.n_sub
    ));
    if !s.coupled() {
        out.push(match lattice {
            Lattice::Chain => "all-atom run: ghosts at both ends held".into(),
            _ => format!(
                "all-atom run: Ω_md padded by {} rows, outer ring held",
                Hex::new(s).pad_rows()
            ),
        });
        return Ok(out);
    }
    let c = s.continuum();
    out.push(match c.model.as_str() {
        "bar" => format!(
            "continuum: 1D RKPM bar [{}, {}], h = {}, Cauchy–Born modulus φ''(a)·a = {:.6}, stiffness off inside Ω_md",
            c.x_min,
            c.x_max,
            c.spacing,
            engine::chain_linear_k(s)? * s.lattice_constant()
        ),
        _ => {
            let g = model::PlateGeometry::new(s)?;
            format!(
                "continuum: plane-strain RKPM plate, {} × {} particles (h = {:.4} × {:.4}){}, Cauchy–Born of the LJ potential, Gauss {}², edges {}, stiffness off inside Ω_md{}",
                g.counts[0],
                g.counts[1],
                g.h[0],
                g.h[1],
                if g.period > 0.0 { ", periodic along x" } else { "" },
                c.gauss,
                c.edges,
                if s.thermal.enabled { ", conduction" } else { "" }
            )
        }
    });
    let b = &s.boundary;
    let boundary = match b.kind.as_str() {
        "thk" => match lattice {
            Lattice::Chain => format!(
                "THK {} kernel, {} form, t_c = {}",
                if b.kernel == "numeric" {
                    "numeric"
                } else {
                    "exact"
                },
                b.form,
                s.t_c()
            ),
            _ => format!(
                "THK static-split kernels, t_c = {}, neighbours {}, taper {}{}",
                s.t_c(),
                match kernels::neighbours(s)? {
                    Some(j) => j.to_string(),
                    None => "all (per Fourier mode)".into(),
                },
                b.taper,
                if md.columns > 0 {
                    ", one dense patch kernel (edges from the strip kernels)"
                } else {
                    ", one per interface"
                }
            ),
        },
        "coarse" => "ghosts follow the coarse field (no fine part: reflecting)".into(),
        "fixed" => "ghosts held (reflecting)".into(),
        _ => "no ghosts (free ends)".into(),
    };
    out.push(format!(
        "bridge: ghost atoms from the particles' field; boundary {boundary}; projection + overlap force"
    ));
    out.push(if s.thermal.enabled {
        format!(
            "thermal: grid {}×{} cells over Ω_md, {}×{} rescaling cells, velocity increments",
            s.thermal.cells[0] * s.thermal.nodes_per_cell[0],
            s.thermal.cells[1] * s.thermal.nodes_per_cell[1],
            s.thermal.cells[0],
            s.thermal.cells[1]
        )
    } else {
        "thermal: off".into()
    });
    Ok(out)
}

/// `describe` for the metal slab, after the roles line in `out`.
fn describe_slab(s: &Scene, mut out: Vec<String>) -> Result<Vec<String>, SceneError> {
    let md = s.md();
    let slab = slab::Slab::new(s)?;
    out.push(format!(
        "md: engine atp atomistic::Md (EAM, 3D, neighbour lists); potential {} {} ({}); Ω_md {}; δt = {} ps ({} sub-steps), ω_max ≤ {:.1}/ps",
        md.potential.style,
        md.potential.element,
        md.potential.file,
        slab.describe(),
        s.md_dt(),
        md.n_sub,
        slab.omega_max_bound()?
    ));
    if !s.coupled() {
        out.push(format!(
            "all-atom run: Ω_md padded by {} layers per side, the outer {} held",
            slab.pad_layers, slab.ghost_layers
        ));
        return Ok(out);
    }
    let g = model::PlateGeometry::around(s, Some(&slab))?;
    let c = slab.cubic_constants_gpa()?;
    out.push(format!(
        "continuum: plane-strain RKPM plate, {} × {} particles (h = {:.4} × {:.4} Å), {}, anisotropic Cauchy–Born of the same potential (C11 {:.1}, C12 {:.1}, C44 {:.1} GPa at a = {:.5} Å; metal units), Gauss {}², edges {}, stiffness off inside Ω_md",
        g.counts[0],
        g.counts[1],
        g.h[0],
        g.h[1],
        if slab.is_patch() {
            "around the closed patch"
        } else {
            "periodic along x"
        },
        c[0],
        c[1],
        c[2],
        slab.a,
        s.continuum().gauss,
        s.continuum().edges
    ));
    let boundary = match s.boundary.kind.as_str() {
        "thk" => format!(
            "THK layered static-split kernels of the FD force constants ({}), t_c = {} ps, offsets {}, taper {}",
            if slab.is_patch() {
                "the bottom face's on all four faces, rotated; per Fourier mode on one padded period"
            } else {
                "both faces"
            },
            s.t_c(),
            match kernels::neighbours(s)? {
                Some(j) => format!("|Δ| ≤ {j}"),
                None => "all (per Fourier mode)".into(),
            },
            s.boundary.taper
        ),
        "coarse" => "ghosts follow the coarse field (u_z = 0; no fine part: reflecting)".into(),
        _ => "ghosts held (reflecting)".into(),
    };
    out.push(format!(
        "bridge: ghost atoms from the particles' field (x, y; u_z = 0) plus the fine part in x, y, z; boundary {boundary}; projection + overlap force of the x, y components"
    ));
    out.push(if s.thermal.enabled {
        format!(
            "thermal: grid {}×{} cells over Ω_md (x–y), {}×{} rescaling cells, velocity increments of all three components; κ = {} eV/(ps·Å·K), 3 k_B per atom{}",
            s.thermal.cells[0] * s.thermal.nodes_per_cell[0],
            s.thermal.cells[1] * s.thermal.nodes_per_cell[1],
            s.thermal.cells[0],
            s.thermal.cells[1],
            thermal_kappa(s),
            if s.boundary.random_force {
                "; phonon baths at the continuum's temperature on each face"
            } else {
                ""
            }
        )
    } else {
        "thermal: off".into()
    });
    Ok(out)
}

/// Whether the components this scene selects leave key `k` unread (`atp check` marks it `(unused)`).
pub fn unused(s: &Scene, k: &str) -> bool {
    let md = s.md();
    let chain = md.lattice.style == "chain";
    let slab = matches!(md.lattice.style.as_str(), "bcc" | "fcc");
    let patch = !chain && md.columns > 0;
    if slab {
        if let Some(p) = k.strip_prefix("md.potential.") {
            return !["style", "file", "element"].contains(&p);
        }
        if one_of_slab_unused(k) && !(patch && ["md.columns", "continuum.beside"].contains(&k)) {
            return true;
        }
    } else if [
        "md.potential.file",
        "md.potential.element",
        "md.thickness_cells",
    ]
    .contains(&k)
    {
        return true;
    }
    let under = |p: &str| k.starts_with(p);
    let one_of = |keys: &[&str]| keys.contains(&k);
    let pot = match md.potential.style.as_str() {
        "harmonic" => vec!["k", "r0"],
        "morse" => vec!["d0", "alpha", "r0"],
        _ if chain => vec!["epsilon", "sigma"],
        _ => vec!["epsilon", "sigma", "cutoff"],
    };
    if let Some(p) = k.strip_prefix("md.potential.") {
        return p != "style" && !pot.contains(&p);
    }
    if chain
        && one_of(&[
            "md.rows",
            "md.columns",
            "md.skin",
            "md.pad_rows",
            "md.temperature",
            "md.seed",
            "md.lattice.atoms_per_row",
            "threads",
        ])
    {
        return true;
    }
    if !chain && one_of(&["md.first", "md.last"]) {
        return true;
    }
    if under("strain.") && chain {
        return true;
    }
    if under("packet.") && k != "packet.amplitude" && s.packet.amplitude == 0.0 {
        return true;
    }
    if k == "md.pad_rows" && s.coupled() {
        return true;
    }
    if !s.coupled() {
        return under("boundary.") || under("thermal.");
    }
    if let Some(c) = k.strip_prefix("continuum.") {
        let bar = ["x_min", "x_max", "spacing"];
        let plate = [
            "atoms_per_spacing",
            "below",
            "above",
            "beside",
            "edges",
            "dt_safety",
        ];
        return (chain && plate.contains(&c))
            || (!chain && bar.contains(&c))
            || (c == "beside" && !patch);
    }
    if let Some(b) = k.strip_prefix("boundary.") {
        if b == "type" {
            return false;
        }
        if b == "probe_steps" {
            return true; // `atp kernel` only
        }
        if s.boundary.kind != "thk" {
            return true;
        }
        let hex_only = ["neighbours", "taper", "cache_dir"];
        return (chain && hex_only.contains(&b)) || (!chain && b == "form");
    }
    if let Some(t) = k.strip_prefix("thermal.") {
        return t != "enabled" && !s.thermal.enabled;
    }
    false
}

/// Keys the slab does not read.
fn one_of_slab_unused(k: &str) -> bool {
    [
        "md.lattice.mass",
        "md.columns",
        "md.first",
        "md.last",
        "continuum.beside",
        "continuum.x_min",
        "continuum.x_max",
        "continuum.spacing",
        "boundary.form",
    ]
    .contains(&k)
        || k.starts_with("md.lammps.")
}

/// Checks of the scene's components: one line naming the key on error.
pub fn check(s: &Scene) -> Result<(), SceneError> {
    match s.lattice()? {
        Lattice::Chain => check_chain(s),
        Lattice::Slab => check_slab(s),
        Lattice::Hex => {
            check_hex(s)?;
            if s.md().engine == "lammps" {
                let lib = lammps::library(s);
                atomistic::lammps::available(lib.as_deref())
                    .map_err(|why| err(format!("md.engine = \"lammps\": {why}")))?;
            }
            Ok(())
        }
    }
}

/// `packet.amplitude` (in `unit`s of the lattice) and `packet.center` of a 2D-plane packet.
fn check_packet(s: &Scene, unit: &str) -> Result<(), SceneError> {
    let p = &s.packet;
    if p.amplitude >= 0.1 {
        return Err(err(format!(
            "key `packet.amplitude` = {}: must be in [0, 0.1) {unit}",
            p.amplitude
        )));
    }
    if !(p.center.is_empty() || p.center.len() == 2) {
        return Err(err(format!(
            "key `packet.center`: {} values, expected 2 ([x, y]) or none",
            p.center.len()
        )));
    }
    Ok(())
}

/// `strain.gradient` of a region periodic along x (the `what`): small, finite, no ∂/∂x.
fn check_strain(s: &Scene, what: &str) -> Result<(), SceneError> {
    let g = &s.strain.gradient;
    if g.iter().any(|x| !x.is_finite() || x.abs() > 0.05) {
        return Err(err(format!(
            "key `strain.gradient` = {g:?}: entries must be finite and at most 0.05 in magnitude"
        )));
    }
    if g[0] != 0.0 || g[2] != 0.0 {
        return Err(err(format!(
            "key `strain.gradient` = {g:?}: ∂u/∂x (entries 0 and 2) must be 0: the {what} is periodic along x"
        )));
    }
    Ok(())
}

/// The plate's edges and step safety, and ghosts for the THK: what every coupled plate scene checks.
fn check_plate_and_ghosts(s: &Scene, what: &str) -> Result<(), SceneError> {
    let c = s.continuum();
    if c.edges != "held" && c.edges != "free" {
        return Err(err(format!(
            "key `continuum.edges` = {:?}: expected \"held\" or \"free\"",
            c.edges
        )));
    }
    positive_key("continuum.dt_safety", c.dt_safety)?;
    let b = &s.boundary;
    if b.kind == "free" {
        return Err(err(format!(
            "key `boundary.type` = \"free\": the {what} needs ghosts (\"thk\", \"coarse\" or \"fixed\")"
        )));
    }
    if b.kind == "thk" && s.t_c() < s.md_dt() {
        return Err(err(format!(
            "key `boundary.t_c` = {}: shorter than one MD step δt = {:.4}",
            b.t_c,
            s.md_dt()
        )));
    }
    Ok(())
}

fn check_slab(s: &Scene) -> Result<(), SceneError> {
    let md = s.md();
    let pos = |name: &str, v: f64| positive_key(name, v).map(|_| ());
    if md.engine != "atp" && md.engine != "lammps" {
        return Err(err(format!(
            "key `md.engine` = {:?}: expected \"atp\" or \"lammps\"",
            md.engine
        )));
    }
    if md.engine == "lammps" && (s.thermal.enabled || s.boundary.random_force) {
        return Err(err(
            "key `md.engine` = \"lammps\": the metal's thermal coupling and phonon baths run on the atp engine so far",
        ));
    }
    check_strain(s, "slab")?;
    if md.columns > 0 {
        if s.thermal.enabled {
            return Err(err(
                "key `thermal.enabled`: the thermal coupling of a closed metal patch (`md.columns` > 0) is not built yet (the slab has it)",
            ));
        }
        if s.boundary.random_force {
            return Err(err(
                "key `boundary.random_force`: the phonon baths of a closed metal patch (`md.columns` > 0) are not built yet (the slab has them)",
            ));
        }
    }
    if s.thermal.enabled {
        check_thermal_keys(s)?;
    }
    if s.boundary.random_force && (s.boundary.kind != "thk" || md.temperature <= 0.0) {
        return Err(err(
            "key `boundary.random_force`: the phonon bath needs `boundary.type = \"thk\"` and `md.temperature` > 0",
        ));
    }
    if !(md.temperature.is_finite() && md.temperature >= 0.0) {
        return Err(err(format!(
            "key `md.temperature` = {}: must be ≥ 0",
            md.temperature
        )));
    }
    pos("md.skin", md.skin)?;
    check_packet(s, "lattice constants")?;
    let slab = slab::Slab::new(s)?;
    let r = slab.ghost_layers;
    if slab.is_patch() {
        if md.columns < r + 1 {
            return Err(err(format!(
                "key `md.columns` = {}: a closed metal patch needs at least R + 1 = {} cubic cells across (2R + 2 layers; R = {r}, the potential's range)",
                md.columns,
                r + 1
            )));
        }
        // The harmonic energy of the metrics wraps the patch's rows onto the force constants' period.
        // Offsets between a layer's cells and the next R layers' (sheared by up to R/2 cells), plus reach.
        let reach = (2.0 * slab.eam.cutoff / slab.a).ceil() as usize + 1 + r.div_ceil(2);
        if slab.cells[0] < md.columns + reach {
            return Err(err(format!(
                "keys `md.lattice.atoms_per_row` = {} / `md.columns` = {}: the kernels' period must exceed the patch's width by the force constants' reach ({reach} cells): at least {}",
                slab.cells[0],
                md.columns,
                md.columns + reach
            )));
        }
        if s.coupled() && s.boundary.kind == "thk" {
            let j = kernels::patch_neighbours(s)?;
            if 2 * j >= slab.cells[0] {
                return Err(err(format!(
                    "keys `boundary.neighbours` = {j} / `md.lattice.atoms_per_row` = {}: J cells along a face need a kernel period of more than 2J",
                    slab.cells[0]
                )));
            }
        }
    }
    if md.rows < 2 * r + 2 {
        return Err(err(format!(
            "key `md.rows` = {}: the slab needs at least 2R + 2 = {} layers (R = {r} boundary layers per face, the potential's range)",
            md.rows,
            2 * r + 2
        )));
    }
    let w = slab.omega_max_bound()?;
    if s.md_dt() * w >= 2.0 {
        return Err(err(format!(
            "keys `time.dt`/`md.n_sub`: MD step δt = {} ps is not below the velocity-Verlet limit 2/ω_max ≥ {:.5} ps",
            s.md_dt(),
            2.0 / w
        )));
    }
    if !s.coupled() {
        return Ok(());
    }
    let c = s.continuum();
    if c.model != "plate" {
        return Err(err(format!(
            "key `continuum.model` = {:?}: the slab couples to the \"plate\"",
            c.model
        )));
    }
    let (m, n) = (slab.cells[0], c.atoms_per_spacing);
    if n == 0 || !m.is_multiple_of(n) || m / n < 4 {
        return Err(err(format!(
            "key `continuum.atoms_per_spacing` = {n}: must divide md.lattice.atoms_per_row = {m} (cubic cells along x) and leave at least 4 particles per period"
        )));
    }
    check_plate_and_ghosts(s, "slab")?;
    if s.boundary.kind == "thk" {
        kernels::slab_options(s)?;
    }
    model::PlateGeometry::around(s, Some(&slab))?;
    if s.thermal.enabled {
        thermal::check_slab_cells(s, &slab)?;
    }
    Ok(())
}

fn check_chain(s: &Scene) -> Result<(), SceneError> {
    let md = s.md();
    let pos = |name: &str, v: f64| positive_key(name, v).map(|_| ());
    let p = &md.potential;
    match p.style.as_str() {
        "harmonic" => {
            pos("md.potential.k", p.k)?;
            pos("md.potential.r0", p.r0)?;
        }
        "lj" => {
            pos("md.potential.epsilon", p.epsilon)?;
            pos("md.potential.sigma", p.sigma)?;
        }
        "morse" => {
            pos("md.potential.d0", p.d0)?;
            pos("md.potential.alpha", p.alpha)?;
            pos("md.potential.r0", p.r0)?;
        }
        other => {
            return Err(err(format!(
                "key `md.potential.style` = {other:?}: the chain takes \"harmonic\", \"lj\" or \"morse\""
            )))
        }
    }
    if md.last <= md.first {
        return Err(err(format!(
            "keys `md.first` = {} and `md.last` = {}: need first < last",
            md.first, md.last
        )));
    }
    if s.strain.gradient.iter().any(|g| *g != 0.0) {
        return Err(err(
            "key `strain.gradient`: the ghost-force test runs on the hex strip",
        ));
    }
    if s.thermal.enabled {
        return Err(err(
            "key `thermal.enabled`: the thermal coupling runs on the hex lattice",
        ));
    }
    let a = s.lattice_constant();
    let (lo, hi) = (md.first as f64 * a, md.last as f64 * a);
    if s.packet.amplitude > 0.0 {
        if !(s.packet.center.is_empty() || s.packet.center.len() == 1) {
            return Err(err(format!(
                "key `packet.center`: {} values, the chain takes 1 ([x]) or none",
                s.packet.center.len()
            )));
        }
        let c = region::chain_centre(s);
        let (plo, phi) = (c - 5.0 * s.packet.sigma * a, c + 5.0 * s.packet.sigma * a);
        if plo < lo || phi > hi {
            return Err(err(format!(
                "keys `packet.center`/`packet.sigma`: the packet spans [{plo}, {phi}], outside Ω_md = [{lo}, {hi}]"
            )));
        }
    }
    let k = engine::chain_linear_k(s)?;
    if !(k.is_finite() && k > 0.0) {
        return Err(err(format!(
            "key `md.potential`: φ''(a) = {k}: the chain is not stable at a"
        )));
    }
    let md_limit = atomistic::linear::stable_dt(k, md.lattice.mass)
        .map_err(|e| err(format!("key `md`: {e}")))?;
    if s.md_dt() >= md_limit {
        return Err(err(format!(
            "key `md.n_sub` = {}: MD step δt = Δt/n_sub = {:.4} is not below the velocity-Verlet limit {:.4} (2/ω_max)",
            md.n_sub,
            s.md_dt(),
            md_limit
        )));
    }
    if let Some(c) = &s.continuum {
        if c.model != "bar" {
            return Err(err(format!(
                "key `continuum.model` = {:?}: a chain couples to the \"bar\"",
                c.model
            )));
        }
        pos("continuum.spacing", c.spacing)?;
        if c.x_max <= c.x_min {
            return Err(err(
                "keys `continuum.x_min`/`continuum.x_max`: need x_min < x_max",
            ));
        }
        let on_grid =
            |x: f64| ((x - c.x_min) / c.spacing - ((x - c.x_min) / c.spacing).round()).abs() < 1e-9;
        if !on_grid(lo) || !on_grid(hi) || lo - a < c.x_min || hi + a > c.x_max {
            return Err(err(format!(
                "keys `md.first`/`md.last`: the ends of Ω_md ({lo}, {hi}) must lie on particles of the bar \
                 (x_min + j·spacing) inside [{}, {}]",
                c.x_min, c.x_max
            )));
        }
        let bar = model::build_bar(s, false)?;
        let limit = bar.stable_dt();
        if s.time.dt > limit {
            return Err(err(format!(
                "key `time.dt` = {}: above the stable limit {:.4} of the particle bar (central difference, 2/ω_max)",
                s.time.dt, limit
            )));
        }
        // A velocity-form kernel has static gain 1 by construction; a displacement-form one must be
        // checked (the bridge builds the kernel it uses itself).
        if s.boundary.kind == "thk" {
            if !["auto", "exact", "numeric"].contains(&s.boundary.kernel.as_str()) {
                return Err(err(format!(
                    "key `boundary.kernel` = {:?}: the chain takes \"auto\", \"exact\" or \"numeric\"",
                    s.boundary.kernel
                )));
            }
            if s.boundary.form == "displacement" {
                kernels::chain_kernel(s)?;
            }
        }
    }
    Ok(())
}

fn check_hex(s: &Scene) -> Result<(), SceneError> {
    let md = s.md();
    let pos = |name: &str, v: f64| positive_key(name, v).map(|_| ());
    if s.units != UnitsKey::Lj {
        return Err(err(format!(
            "key `units` = {:?}: the hex lattice scenes support \"lj\" only",
            s.units
        )));
    }
    if md.potential.style != "lj" {
        return Err(err(format!(
            "key `md.potential.style` = {:?}: the hex lattice takes \"lj\"",
            md.potential.style
        )));
    }
    let h = Hex::new(s);
    let a = h.a;
    pos("md.potential.epsilon", h.epsilon)?;
    pos("md.potential.sigma", h.sigma)?;
    let rc = h.cutoff;
    if !(rc > a && rc < 3f64.sqrt() * a) {
        return Err(err(format!(
            "key `md.potential.cutoff` = {rc}: must lie between a = {a:.4} and √3·a = {:.4} (nearest neighbours only)",
            3f64.sqrt() * a
        )));
    }
    let m = h.atoms_per_row;
    if m < 2 || !m.is_multiple_of(2) {
        return Err(err(format!(
            "key `md.lattice.atoms_per_row` = {m}: must be even and ≥ 2"
        )));
    }
    if md.rows < 4 {
        return Err(err(format!(
            "key `md.rows` = {}: must be at least 4",
            md.rows
        )));
    }
    pos("md.skin", md.skin)?;
    let w = (h.lattice().k_radial / h.mass).sqrt();
    // Velocity Verlet on the hex lattice: ω_max ≤ 2√2·ω (≈ 3ω); δt·ω_max < 2.
    if s.md_dt() * w * 3.0 >= 2.0 {
        return Err(err(format!(
            "keys `time.dt`/`md.n_sub`: MD step δt = {:.4} is too large for the lattice (δt·√(k_r/m) = {:.3} must stay below 2/3)",
            s.md_dt(),
            s.md_dt() * w
        )));
    }
    if !(md.temperature.is_finite() && md.temperature >= 0.0) {
        return Err(err(format!(
            "key `md.temperature` = {}: must be ≥ 0",
            md.temperature
        )));
    }
    check_packet(s, "lattice spacings")?;
    check_strain(s, "strip")?;
    if h.is_patch() {
        let cols = h.columns;
        if cols < 4 {
            return Err(err(format!(
                "key `md.columns` = {cols}: a patch needs at least 4"
            )));
        }
        if m < 2 * cols {
            return Err(err(format!(
                "keys `md.lattice.atoms_per_row` = {m} / `md.columns` = {cols}: the patch's edge kernels are computed on a period of at least 2 × columns"
            )));
        }
        if s.strain.gradient.iter().any(|g| *g != 0.0) {
            return Err(err(
                "key `strain.gradient`: the ghost-force test runs on the strip only (md.columns = 0)",
            ));
        }
    }
    if !s.coupled() {
        return Ok(());
    }
    let c = s.continuum();
    if c.model != "plate" {
        return Err(err(format!(
            "key `continuum.model` = {:?}: a hex Ω_md couples to the \"plate\"",
            c.model
        )));
    }
    let n = c.atoms_per_spacing;
    if n == 0 || !m.is_multiple_of(n) || m / n < 4 {
        return Err(err(format!(
            "key `continuum.atoms_per_spacing` = {n}: must divide md.lattice.atoms_per_row = {m} and leave at least 4 particles per period"
        )));
    }
    for (k, v) in [
        ("continuum.below", c.below),
        ("continuum.above", c.above),
        ("continuum.beside", c.beside),
    ] {
        if !v.is_finite() {
            return Err(err(format!("key `{k}` = {v}: must be finite")));
        }
    }
    check_plate_and_ghosts(s, "hex lattice")?;
    if s.boundary.kind == "thk" {
        kernels::hex_spec(s)?;
        if h.is_patch() {
            match kernels::neighbours(s)? {
                Some(j) if j <= h.columns.min(h.rows) => {}
                other => {
                    return Err(err(format!(
                        "key `boundary.neighbours` = {other:?}: a patch needs an integer J ≤ min(columns, rows) (offsets along a finite edge)"
                    )))
                }
            }
        }
    }
    // The plate must cover Ω_md and its ghost rows (one line naming the key otherwise).
    model::PlateGeometry::new(s)?;
    if s.thermal.enabled {
        check_thermal_keys(s)?;
        thermal::check_cells(s, &h)?;
    }
    Ok(())
}
