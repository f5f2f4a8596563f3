//! The one scene language (DESIGN §4, issue 10) of `atp run`, `atp check`, the roles, `atp kernel` and the
//! benches: TOML, every key with a default, a unit and a doc line ([`keys::KEY_DOCS`]); unknown keys are
//! errors. `--set a.b.c=value` overrides any key, typed by this schema. Errors are one line naming the key.
//!
//! A scene says what exists, and the roles follow from it: `[md]` is the MD region Ω_md (absent: no
//! atoms), `[continuum]` the particle body (absent: an all-atom run); with both, the bridge couples them
//! through `[boundary]` and `[thermal]`. `[time]`, `[packet]`, `[strain]` and `[bus]` mean the same for every
//! scene. Units: `units` names the system; with `lj`, lengths are in σ (or the chain's spacing), masses
//! in atom masses, times in the potential's time unit (σ√(m/ε), or 1/ω = √(m/k) for the harmonic chain),
//! temperatures in ε/k_B.
//!
//! Files in the language before issue 10 (`mode = ...`, a top-level `[lattice]`) are read through the
//! migration path in [`legacy`], which says once on stderr what the new keys are.

pub mod keys;
pub mod legacy;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// Unit system: `"lj"` (reduced) or `"metal"` (Å, ps, eV, amu, K). Default `"lj"`.
    pub units: UnitsKey,
    /// Worker threads of the MD engine and of the continuum's stress update; 0 = `RAYON_NUM_THREADS` or
    /// all cores (results do not depend on it). Default 1.
    pub threads: usize,
    /// Time stepping.
    pub time: TimeKeys,
    /// The MD region Ω_md and its engine; absent: no atoms (a continuum-only scene).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub md: Option<MdKeys>,
    /// The particle body; absent: no particles (an all-atom scene, e.g. the full-MD reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub continuum: Option<ContinuumKeys>,
    /// The boundary Γ_md of the MD region (coupled scenes).
    pub boundary: BoundaryKeys,
    /// Thermal coupling across Γ_md (coupled scenes).
    pub thermal: ThermalKeys,
    /// The initial Wagner–Liu wave packet in Ω_md.
    pub packet: PacketKeys,
    /// A uniform initial displacement gradient of particles and atoms (the ghost-force test).
    pub strain: StrainKeys,
    /// Bus settings.
    pub bus: BusKeys,
    /// Files the roles write beside the recording.
    pub output: OutputKeys,
}

/// `[output]`: files the roles write beside the recording (`atp run --out DIR`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputKeys {
    /// The md role writes an extended-XYZ frame of the atoms (OVITO, ASE) every N particle steps, and at
    /// step 0 and the last, to `DIR/atoms.xyz` (`atp md --out FILE` by hand); 0 = none. Default 0.
    pub atoms_every: u64,
    /// The recorder writes Foxglove visual channels (`viz/atoms`, `viz/particles`: `foxglove.SceneUpdate`
    /// JSON) every N particle steps, and at step 0; 0 = none. Default 0.
    pub viz_every: u64,
}

/// Unit system key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum UnitsKey {
    /// Reduced units.
    #[default]
    Lj,
    /// LAMMPS metal units.
    Metal,
}

/// `[time]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeKeys {
    /// Particle time step Δt, time (the MD step is δt = Δt/`md.n_sub`). Default 1.
    pub dt: f64,
    /// Particle steps (lock-step rounds). Default 100.
    pub steps: u64,
}

/// `[md]`: the MD region and its engine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MdKeys {
    /// MD engine: `"atp"` (this project's engine) or `"lammps"` (LAMMPS through its C library, loaded at
    /// run time; hex lattices). Default `"atp"`.
    pub engine: String,
    /// The LAMMPS-backed engine's settings.
    pub lammps: LammpsKeys,
    /// The lattice of Ω_md.
    pub lattice: LatticeKeys,
    /// The interatomic potential.
    pub potential: PotentialKeys,
    /// Chain: lattice index of the first real atom (at first·a). Default −100.
    pub first: i64,
    /// Chain: lattice index of the last real atom. Default 100.
    pub last: i64,
    /// Hex: rows of Ω_md (≥ 4; rows 0 and rows−1 are the boundary rows). bcc/fcc: atomic layers of Ω_md
    /// along y, spacing a/2 (at least 2R + 2, R the potential's range in layers; the R layers at each
    /// face are the boundary atoms). Default 24.
    pub rows: usize,
    /// bcc/fcc: cubic cells of the slab along z, its periodic thickness N_z·a (plane strain: the plate is
    /// 2D). Default 4.
    pub thickness_cells: usize,
    /// Hex: 0 = Ω_md is a strip across the body, periodic along x with `md.lattice.atoms_per_row` atoms
    /// per row; S > 0 = a closed patch of S atoms per row (a parallelogram with edges along the rows and
    /// the 60° lattice direction) inside a non-periodic plate. Default 0.
    pub columns: usize,
    /// MD steps per particle step. Default 1.
    pub n_sub: u32,
    /// Hex: Verlet skin, length. Default 0.2.
    pub skin: f64,
    /// Hex, all-atom scenes: rows added below and above Ω_md; 0 = enough that a wave at the
    /// longitudinal sound speed cannot come back within the run. Default 0.
    pub pad_rows: usize,
    /// Hex: initial temperature, temperature: velocities drawn (seeded) at twice this kinetic
    /// temperature, so that after equipartition the lattice sits near it. Default 0 (at rest).
    pub temperature: f64,
    /// Seed of the initial velocities. Default 1.
    pub seed: u64,
}

/// `[md.lammps]`: the LAMMPS-backed engine (`md.engine = "lammps"`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LammpsKeys {
    /// The LAMMPS shared library to load; "" = `ATP_LAMMPS_LIBRARY`, else the Debian package's
    /// `/usr/lib/x86_64-linux-gnu/liblammps.so.0`, else `liblammps.so.0` on the loader's path. Default "".
    pub library: String,
    /// LAMMPS's log file; "" = `atp-lammps-<pid>.log` in the system's temporary directory. Default "".
    pub log: String,
    /// 0 = the ghosts of MD step T+1 from the boundary atoms' predicted positions at T+1 (correct); 1 =
    /// from their positions at T, one step late: the negative control of the cross-engine tests, never
    /// for production. Default 0.
    pub ghost_lag: u32,
    /// Extra LAMMPS commands, run once after the engine's own setup and before the first step: output
    /// (`dump`, `compute`, `thermo_style`) or checks (`fix halt`); they must not change the atoms, the
    /// integrator, the pair style or `fix ext`. Default none.
    pub commands: Vec<String>,
    /// 0 = LAMMPS's serial styles; N ≥ 1 = its OPENMP styles on N threads (`-sf omp -pk omp N`: needs a
    /// library with the OPENMP package, e.g. the PyPI wheel; not the Debian one). Forces then differ from
    /// the serial styles' at round-off. Default 0.
    pub omp_threads: u32,
}

/// `[md.lattice]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LatticeKeys {
    /// `"chain"` (1D, atoms at i·a), `"hex"` (2D triangular, rows along x), or `"bcc"`/`"fcc"` (a 3D
    /// metal slab across the plate, periodic along x and z, x = \[100\], y = \[010\]; units metal, EAM).
    /// Default `"chain"`.
    pub style: String,
    /// Nearest-neighbour distance a, length; 0 = the potential's minimum (r0, or 2^{1/6}σ for LJ).
    /// bcc/fcc: the cubic lattice constant, Å; 0 = the potential's zero-pressure value. Default 0.
    pub a: f64,
    /// Atom mass, mass (bcc/fcc: the potential file's mass is used). Default 1.
    pub mass: f64,
    /// Hex: atoms per row along x, M (even; the strip's period L = M·a; a patch's edge kernels are
    /// computed on this period, ≥ 2 × columns). bcc/fcc: cubic cells along x (period M·a). Default 32.
    pub atoms_per_row: usize,
}

/// `[md.potential]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialKeys {
    /// `"harmonic"` (φ = ½k(r−r0)², chain), `"lj"` (φ = 4ε[(σ/r)¹²−(σ/r)⁶]) or `"morse"`
    /// (φ = D0[e^{−2α(r−r0)} − 2e^{−α(r−r0)}], chain). The chain bonds nearest neighbours only. Default
    /// `"lj"`.
    pub style: String,
    /// Harmonic spring constant k, energy/length². Default 1.
    pub k: f64,
    /// Harmonic and Morse equilibrium distance r0, length. Default 1.
    pub r0: f64,
    /// LJ well depth ε, energy. Default 1.
    pub epsilon: f64,
    /// LJ σ, length. Default 1.
    pub sigma: f64,
    /// Hex: LJ cutoff r_c, length, between a and √3·a (nearest neighbours: the THK kernels, the
    /// Cauchy–Born plate and the ghost rows assume it). Default 1.5.
    pub cutoff: f64,
    /// Morse well depth D0, energy. Default 1.
    pub d0: f64,
    /// Morse width α, 1/length. Default 1/√2 (φ''(r0) = 2D0α² = 1).
    pub alpha: f64,
    /// bcc/fcc (`eam/fs`, `eam/alloy`): the LAMMPS setfl potential file, as given (absolute or relative
    /// to the working directory), else in `$LAMMPS_POTENTIALS`, else `/usr/share/lammps/potentials`.
    /// Default `Fe_mm.eam.fs` (Mendelev et al. 2003).
    pub file: String,
    /// bcc/fcc: the element of the file the slab is made of. Default `Fe`.
    pub element: String,
}

/// `[continuum]`: the particle body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuumKeys {
    /// `"bar"` (1D RKPM bar around a chain) or `"plate"` (plane-strain RKPM plate laid out around a hex
    /// Ω_md: periodic along x with the strip's period, or a box around a patch). Default `"plate"`.
    pub model: String,
    /// `"cauchy_born"`: the constitutive law of the MD potential (bar: the linearised modulus
    /// E = φ''(a)·a; plate: P(F) of the nearest-neighbour bond sum), computed, not typed in. Default
    /// `"cauchy_born"`.
    pub material: String,
    /// Bar: left end, length. Default −300.
    pub x_min: f64,
    /// Bar: right end, length. Default 300.
    pub x_max: f64,
    /// Bar: particle spacing h, length (the ends of Ω_md must fall on particles). Default 5.
    pub spacing: f64,
    /// Plate: particle spacing along x in lattice spacings, h_x = n·a (n divides M). Default 4.
    pub atoms_per_spacing: usize,
    /// Plate: extent below the bottom boundary row, length. Default 80.
    pub below: f64,
    /// Plate: extent above the top boundary row, length. Default 80.
    pub above: f64,
    /// Plate around a patch: extent left and right of the patch, length. Default 80.
    pub beside: f64,
    /// Kernel support radius over the spacing (cubic B-spline). Default 2.
    pub support_factor: f64,
    /// Gauss points per direction and background cell (bar: 1–8, cells near the ends and Γ_md split
    /// in 4; plate: cells between particle grid lines). Default 2.
    pub gauss: usize,
    /// Plate: outer edges `"held"` (velocity 0, the initial displacement kept) or `"free"`. Default
    /// `"held"`.
    pub edges: String,
    /// Plate: Δt must not exceed this fraction of the plate's estimated stable step. Default 1.
    pub dt_safety: f64,
}

/// `[boundary]`: Γ_md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundaryKeys {
    /// Ghost atoms: `"thk"` (coarse field + THK fine part: absorbing), `"coarse"` (the coarse field
    /// only: reflecting), `"fixed"` (held at their initial positions) or `"free"` (no ghosts; chain).
    /// Default `"thk"`.
    #[serde(rename = "type")]
    pub kind: String,
    /// THK kernel: `"auto"` (chain: `exact`; hex: `static_split`), `"exact"` (chain: closed form
    /// θ(t) = 2J₂(2t)/t), `"numeric"` (chain: impulse response of the eliminated half-lattice under the MD
    /// integrator), `"static_split"` (hex: velocity form relative to the exact static response), or the
    /// plain hex forms `"velocity"`/`"displacement"` (`atp kernel` only: unstable when truncated). Default
    /// `"auto"`.
    pub kernel: String,
    /// Chain kernels: `"velocity"` or `"displacement"` form (a displacement kernel whose static gain is
    /// not 1 is refused). Default `"velocity"`.
    pub form: String,
    /// Truncation time t_c of the kernel, time; 0 = the whole run. Default 0.
    pub t_c: f64,
    /// Hex: in-plane neighbours kept J, an integer (real space), or `"all"` (all M offsets, per Fourier
    /// mode along the periodic row; a patch needs an integer). Default `"all"`.
    pub neighbours: Neighbours,
    /// Hex, static_split: window of the dynamic part after t_c: `"abrupt"`, `"bartlett"`, `"parzen"`.
    /// Default `"abrupt"`.
    pub taper: String,
    /// `atp kernel` only: MD steps of the stability probe (0 = none). Default 3000.
    pub probe_steps: usize,
    /// Directory of the hex kernel cache (keyed by lattice, potential, δt and truncation; created when
    /// missing; relative to the working directory). Default `"out/kernels"`.
    pub cache_dir: PathBuf,
    /// The finite-temperature (generalized Langevin) boundary: with `type = "thk"` on a hex strip and
    /// `md.temperature` T0 > 0 (hex strip, or bcc/fcc slab: each face), add to each ghost row the random displacement R(t) of the eliminated
    /// half-lattice at k_B·T0 (a phonon bath per interface, `bridge::thk::PhononBath`, seeded from
    /// `md.seed`: replay and resume stay byte-exact), so that the absorbing boundary does not drain the
    /// heat. Default false: measured on `lattice2d-thermal.toml` with `boundary.type = "thk"` at a uniform
    /// T0 (README), the boundary without it drains the heat (⟨T⟩ 0.11 T0) and with it the strip heats
    /// past T0 (1.13 T0 after 300 steps, 1.37 T0 after 600): not yet a boundary to rely on.
    pub random_force: bool,
}

/// `boundary.neighbours`: a count or `"all"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Neighbours {
    /// J in-plane neighbours.
    Count(usize),
    /// `"all"`.
    Word(String),
}

/// `[packet]`: the Wagner–Liu packet on the real atoms. Chain: u(x) = A/(A−u_c)(1 + b cos(2πξ/H))
/// (A e^{−(ξ/σ)²} − u_c) for |ξ| ≤ 5σ, ξ = (x − c)/a, u_c = A e^{−25}. Hex: radial,
/// u = A a [1 + b cos(2πρ/(H a))] e^{−(ρ/(σ a))²} ρ̂, ρ = |x − c|, the boundary rows at rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PacketKeys {
    /// Amplitude A, lattice spacings (0 = no packet). Default 1e-3.
    pub amplitude: f64,
    /// Width σ, lattice spacings. Default 3.
    pub sigma: f64,
    /// Modulation wavelength H, lattice spacings; 0 = σ/4. Default 2.5.
    pub wavelength: f64,
    /// Modulation depth b. Default 0.5.
    pub modulation: f64,
    /// Centre c, length: `[x]` (chain) or `[x, y]` (hex); empty = the centre of Ω_md. Default empty.
    pub center: Vec<f64>,
}

/// `[strain]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrainKeys {
    /// Hex strip or bcc/fcc slab (x, y; u_z = 0): initial uniform displacement gradient ∂u_i/∂X_j, row-major [∂u_x/∂x, ∂u_x/∂y, ∂u_y/∂x,
    /// ∂u_y/∂y], dimensionless, on every particle and atom (ghosts included) at rest; the x-derivatives
    /// must be 0. Default [0, 0, 0, 0].
    pub gradient: [f64; 4],
}

/// `[thermal]`: diffusion on a grid over Ω_md with the particles' temperature on Γ_md; velocity
/// increments per rescaling cell put the heat that crossed Γ_md into the atoms (seed Eq. 4–6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThermalKeys {
    /// Thermal coupling on. Default false.
    pub enabled: bool,
    /// Rescaling cells over Ω_md, [nx, ny]; each must hold at least 8 atoms. Default [4, 2].
    pub cells: [usize; 2],
    /// Grid cells per rescaling cell, [x, y] (grid spacing ≥ a). Default [2, 2].
    pub nodes_per_cell: [usize; 2],
    /// Conductivity κ of plate and grid; both start at `md.temperature` with the lattice's classical heat
    /// capacity (2 k_B per atom on the hex lattice, 3 k_B on the bcc/fcc slab). lj: energy/(time·temperature)
    /// (2D, per unit thickness); metal: the 3D conductivity, eV/(ps·Å·K) (1 W/(m·K) = 6.2415e-4; plate and
    /// grid multiply it by the slab's thickness). 0 = the units' default: lj 20, metal 0.05 (≈ 80 W/(m·K),
    /// iron near room temperature). Default 0.
    pub kappa: f64,
    /// Conductivity of the grid over Ω_md, energy/(time·temperature); 0 = `thermal.kappa`. Default 0.
    pub grid_kappa: f64,
    /// Temperature held on the heated plate edges, temperature. Default 0.05.
    pub hot_temperature: f64,
    /// Temperature held on the top plate edge when `hot_edges = "both"` (a patch's plate: its top edge),
    /// temperature; 0 = `hot_temperature`. Default 0.
    pub top_temperature: f64,
    /// Heated plate edges: `"both"` (bottom and top; a patch's plate: all four) or `"bottom"`. Default
    /// `"both"`.
    pub hot_edges: String,
}

/// `[bus]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusKeys {
    /// Timeout of every wait, s: a backstop (a stopped or dead peer is reported after `stall_s`), long
    /// enough for the slowest set-up measured here (a slab's kernels and phonon baths on a loaded 2-core
    /// machine: over 60 s). Default 300.
    pub timeout_s: f64,
    /// The recorder closes and flushes its chunk every this many particle steps. Default 10.
    pub flush_every: u64,
    /// A role that sends nothing for this long — not even the keep-alives its Zenoh runtime sends while
    /// it computes, so a long step is not a stall — is reported by name and the run stops (it is the
    /// Zenoh link lease), s. Default 10.
    pub stall_s: f64,
    /// Each solver role publishes its dynamic state (`snapshot/<role>`, recorded) every this many
    /// particle steps, so that `atp run --resume` restores the last one instead of recomputing the run;
    /// 0 = none. Default 1000.
    pub snapshot_every: u64,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            units: UnitsKey::Lj,
            threads: 1,
            time: TimeKeys::default(),
            md: None,
            continuum: None,
            boundary: BoundaryKeys::default(),
            thermal: ThermalKeys::default(),
            packet: PacketKeys::default(),
            strain: StrainKeys::default(),
            bus: BusKeys::default(),
            output: OutputKeys::default(),
        }
    }
}
impl Default for TimeKeys {
    fn default() -> Self {
        TimeKeys {
            dt: 1.0,
            steps: 100,
        }
    }
}
impl Default for MdKeys {
    fn default() -> Self {
        MdKeys {
            engine: "atp".into(),
            lammps: LammpsKeys::default(),
            lattice: LatticeKeys::default(),
            potential: PotentialKeys::default(),
            first: -100,
            last: 100,
            rows: 24,
            thickness_cells: 4,
            columns: 0,
            n_sub: 1,
            skin: 0.2,
            pad_rows: 0,
            temperature: 0.0,
            seed: 1,
        }
    }
}
impl Default for LatticeKeys {
    fn default() -> Self {
        LatticeKeys {
            style: "chain".into(),
            a: 0.0,
            mass: 1.0,
            atoms_per_row: 32,
        }
    }
}
impl Default for PotentialKeys {
    fn default() -> Self {
        PotentialKeys {
            style: "lj".into(),
            k: 1.0,
            r0: 1.0,
            epsilon: 1.0,
            sigma: 1.0,
            cutoff: 1.5,
            d0: 1.0,
            alpha: std::f64::consts::FRAC_1_SQRT_2,
            file: "Fe_mm.eam.fs".into(),
            element: "Fe".into(),
        }
    }
}
impl Default for ContinuumKeys {
    fn default() -> Self {
        ContinuumKeys {
            model: "plate".into(),
            material: "cauchy_born".into(),
            x_min: -300.0,
            x_max: 300.0,
            spacing: 5.0,
            atoms_per_spacing: 4,
            below: 80.0,
            above: 80.0,
            beside: 80.0,
            support_factor: 2.0,
            gauss: 2,
            edges: "held".into(),
            dt_safety: 1.0,
        }
    }
}
impl Default for BoundaryKeys {
    fn default() -> Self {
        BoundaryKeys {
            kind: "thk".into(),
            kernel: "auto".into(),
            form: "velocity".into(),
            t_c: 0.0,
            neighbours: Neighbours::Word("all".into()),
            taper: "abrupt".into(),
            probe_steps: 3000,
            cache_dir: PathBuf::from("out/kernels"),
            random_force: false,
        }
    }
}
impl Default for PacketKeys {
    fn default() -> Self {
        PacketKeys {
            amplitude: 1e-3,
            sigma: 3.0,
            wavelength: 2.5,
            modulation: 0.5,
            center: vec![],
        }
    }
}
impl Default for ThermalKeys {
    fn default() -> Self {
        ThermalKeys {
            enabled: false,
            cells: [4, 2],
            nodes_per_cell: [2, 2],
            kappa: 0.0,
            grid_kappa: 0.0,
            hot_temperature: 0.05,
            top_temperature: 0.0,
            hot_edges: "both".into(),
        }
    }
}
impl Default for BusKeys {
    fn default() -> Self {
        BusKeys {
            timeout_s: 300.0,
            flush_every: 10,
            stall_s: 10.0,
            snapshot_every: 1000,
        }
    }
}

/// A scene error: one line naming the key (and the file).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError(pub String);

impl std::fmt::Display for SceneError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for SceneError {}

pub(crate) fn err(s: impl Into<String>) -> SceneError {
    SceneError(s.into())
}

/// `v` when it is positive and finite, else an error naming scene key `name`.
pub fn positive_key(name: &str, v: f64) -> Result<f64, SceneError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(err(format!(
            "key `{name}` = {v}: must be a positive number"
        )))
    }
}

/// Parses `value` of a `--set key=value` as a TOML value; a bare word is a string.
fn parse_value(v: &str) -> toml::Value {
    let doc = format!("v = {v}");
    match doc.parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(v.into())),
        Err(_) => toml::Value::String(v.to_string()),
    }
}

/// Applies one `key=value` override to a TOML table.
pub fn apply_set(table: &mut toml::Table, set: &str) -> Result<(), SceneError> {
    let (key, value) = set.split_once('=').ok_or_else(|| {
        err(format!(
            "--set {set}: expected key=value (e.g. --set boundary.type=fixed)"
        ))
    })?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(err(format!("--set {set}: malformed key `{key}`")));
    }
    let parts: Vec<&str> = key.split('.').collect();
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        let e = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = e
            .as_table_mut()
            .ok_or_else(|| err(format!("--set {set}: `{p}` is not a table")))?;
    }
    t.insert(
        parts[parts.len() - 1].to_string(),
        parse_value(value.trim()),
    );
    Ok(())
}

/// Deserialises a table into a scene type, naming the key path of any error.
pub(crate) fn from_table<T: serde::de::DeserializeOwned>(
    table: toml::Table,
    origin: &str,
) -> Result<T, SceneError> {
    let de = toml::Value::Table(table);
    serde_path_to_error::deserialize::<_, T>(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.inner().message().replace('\n', " ").trim().to_string();
        if path == "." || path.is_empty() {
            err(format!("{origin}: {inner}"))
        } else {
            err(format!("{origin}: key `{path}`: {inner}"))
        }
    })
}

/// Parses TOML text, a syntax error as one line with its line number.
pub(crate) fn parse_table(text: &str, origin: &str) -> Result<toml::Table, SceneError> {
    text.parse().map_err(|e: toml::de::Error| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
        let msg = e.message().replace('\n', " ");
        match line {
            Some(l) => err(format!("{origin}:{l}: {msg}")),
            None => err(format!("{origin}: {msg}")),
        }
    })
}

/// Loads a scene file with `--set` overrides and validates it.
pub fn load(path: &Path, sets: &[String]) -> Result<Scene, SceneError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| err(format!("{}: {e}", path.display())))?;
    load_str(&text, &path.display().to_string(), sets)
}

/// [`load`] from text; `origin` names the source in errors.
pub fn load_str(text: &str, origin: &str, sets: &[String]) -> Result<Scene, SceneError> {
    validated(parse_str(text, origin, sets)?, origin)
}

/// A recording's scene attachment (`origin` names the recording), validated: like [`load_str`], but a
/// scene in the language before issue 10 is migrated silently (the recording cannot be edited).
pub fn load_attachment(text: &str, origin: &str, sets: &[String]) -> Result<Scene, SceneError> {
    validated(parse_inner(text, origin, sets, false)?, origin)
}

fn validated(scene: Scene, origin: &str) -> Result<Scene, SceneError> {
    scene
        .validate()
        .map_err(|e| err(format!("{origin}: {}", e.0)))?;
    Ok(scene)
}

/// The scene of `text` with `--set` overrides, not validated: TOML syntax errors and unknown keys of the
/// file with their line, errors after `--set` naming the key path. A file in the language before issue 10
/// goes through [`legacy::migrate`] first.
pub fn parse_str(text: &str, origin: &str, sets: &[String]) -> Result<Scene, SceneError> {
    parse_inner(text, origin, sets, true)
}

/// [`parse_str`] of a recording's attachment: no migration note.
pub fn parse_attachment(text: &str, origin: &str) -> Result<Scene, SceneError> {
    parse_inner(text, origin, &[], false)
}

fn parse_inner(text: &str, origin: &str, sets: &[String], note: bool) -> Result<Scene, SceneError> {
    let mut table = parse_table(text, origin)?;
    if let Some(kind) = legacy::detect(&table) {
        table = legacy::migrate(table, kind, origin, note)?;
    } else if let Err(e) = from_table::<Scene>(table.clone(), origin) {
        // Unknown keys of the file itself, with a line number.
        return Err(locate(e, text, origin));
    }
    if sets.is_empty() {
        return from_table(table, origin);
    }
    for s in sets {
        apply_set(&mut table, s)?;
    }
    from_table(table, &format!("{origin} with --set"))
}

/// Adds the line of the offending key to an error message from the file.
fn locate(e: SceneError, text: &str, origin: &str) -> SceneError {
    // serde reports "unknown field `name`"; the key path tells the table.
    let msg = e.0.clone();
    let name = msg
        .split("unknown field `")
        .nth(1)
        .and_then(|s| s.split('`').next());
    let key = msg
        .split("key `")
        .nth(1)
        .and_then(|s| s.split('`').next())
        .map(|k| k.rsplit('.').next().unwrap_or(k).to_string());
    let wanted = name.map(|s| s.to_string()).or(key);
    if let Some(w) = wanted {
        for (i, l) in text.lines().enumerate() {
            let t = l.trim_start();
            if t.starts_with(&w) && t[w.len()..].trim_start().starts_with('=') {
                return SceneError(msg.replacen(origin, &format!("{origin}:{}", i + 1), 1));
            }
        }
    }
    e
}

/// What a scene file describes, which decides the command that runs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneKind {
    /// Roles over the bus: a coupled scene (`[md]` + `[continuum]` of model `bar`/`plate`) or its
    /// all-atom reference (`[md]` of a chain or hex Ω_md, no `[continuum]`).
    Roles,
    /// A continuum-only body (`continuum.model` = `plane` or `simple_shear`): `atp continuum-run`.
    ContinuumOnly,
    /// The MD engine alone on a LAMMPS-style system (`md.region`/`md.data_file`/`md.lattice.scale`, …): `atp
    /// md-run`.
    MdOnly,
}

/// The kind of a scene table (also of the layouts before issue 10).
pub fn kind(t: &toml::Table) -> SceneKind {
    let model = t
        .get("continuum")
        .and_then(|c| c.get("model"))
        .and_then(|m| m.as_str());
    if matches!(model, Some("plane") | Some("simple_shear"))
        || t.get("kind").is_some_and(|k| k.is_str())
    {
        return SceneKind::ContinuumOnly;
    }
    let md = t.get("md").and_then(|m| m.as_table());
    let md_run_keys = [
        "region",
        "data_file",
        "dimension",
        "periodic",
        "neigh_modify",
        "pair",
        "timestep",
        "velocity",
        "thermo_every",
        "write_data",
        "write_xyz",
        "write_dump",
        "boundary",
        "threads",
        "steps",
    ];
    // A bcc/fcc lattice is the md-run's (LAMMPS-style) unless it has the keys of the slab of the one
    // scene language (its all-atom reference has no `[continuum]` either).
    let slab = md.is_some_and(|m| m.contains_key("rows") || m.contains_key("thickness_cells"))
        || md
            .and_then(|m| m.get("lattice"))
            .is_some_and(|l| l.get("a").is_some() || l.get("atoms_per_row").is_some());
    let scale = md.and_then(|m| m.get("lattice")).is_some_and(|l| {
        l.get("scale").is_some()
            || !slab
                && l.get("style")
                    .and_then(|s| s.as_str())
                    .is_some_and(|s| ["fcc", "bcc", "sc"].contains(&s))
    });
    if t.get("continuum").is_none()
        && (scale
            || t.get("output")
                .and_then(|o| o.as_table())
                .is_some_and(|o| o.keys().any(|k| k != "atoms_every" && k != "viz_every"))
            || md.is_some_and(|m| md_run_keys.iter().any(|k| m.contains_key(*k))))
    {
        return SceneKind::MdOnly;
    }
    SceneKind::Roles
}

/// Serialises a scene back to TOML (the resolved scene every child process reads).
pub fn to_toml(scene: &Scene) -> String {
    toml::to_string(scene).unwrap_or_default()
}

/// The key `threads` of every scene kind: `n`, or for 0 `RAYON_NUM_THREADS`, else every core.
pub fn worker_threads(n: usize) -> usize {
    if n > 0 {
        return n;
    }
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .or_else(|| std::thread::available_parallelism().ok().map(|n| n.get()))
        .unwrap_or(1)
}

/// What the scene models (`atp check`): the roles and their components.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lattice {
    /// 1D chain.
    Chain,
    /// 2D hexagonal lattice.
    Hex,
    /// 3D cubic metal slab (bcc or fcc, EAM) across the plane-strain plate.
    Slab,
}

impl Scene {
    /// Roles this scene runs (the recorder comes on top).
    pub fn roles(&self) -> Vec<schemas::Role> {
        use schemas::Role;
        match (&self.md, &self.continuum) {
            (Some(_), Some(_)) => vec![Role::Continuum, Role::Md, Role::Bridge],
            (Some(_), None) => vec![Role::Md],
            (None, Some(_)) => vec![Role::Continuum],
            (None, None) => vec![],
        }
    }

    /// Whether both the continuum and the MD region exist (the bridge couples them).
    pub fn coupled(&self) -> bool {
        self.md.is_some() && self.continuum.is_some()
    }

    /// The MD keys (every solver scene has them today; validated).
    pub fn md(&self) -> &MdKeys {
        static DEFAULT: std::sync::OnceLock<MdKeys> = std::sync::OnceLock::new();
        self.md
            .as_ref()
            .unwrap_or_else(|| DEFAULT.get_or_init(MdKeys::default))
    }

    /// The continuum keys (defaults when absent).
    pub fn continuum(&self) -> &ContinuumKeys {
        static DEFAULT: std::sync::OnceLock<ContinuumKeys> = std::sync::OnceLock::new();
        self.continuum
            .as_ref()
            .unwrap_or_else(|| DEFAULT.get_or_init(ContinuumKeys::default))
    }

    /// The lattice of Ω_md.
    pub fn lattice(&self) -> Result<Lattice, SceneError> {
        match self.md().lattice.style.as_str() {
            "chain" => Ok(Lattice::Chain),
            "hex" => Ok(Lattice::Hex),
            "bcc" | "fcc" => Ok(Lattice::Slab),
            s => Err(err(format!(
                "key `md.lattice.style` = {s:?}: expected \"chain\", \"hex\", \"bcc\" or \"fcc\""
            ))),
        }
    }

    /// Worker threads (`threads`; 0 = `RAYON_NUM_THREADS`, else every core).
    pub fn worker_threads(&self) -> usize {
        worker_threads(self.threads)
    }

    /// Schema unit system.
    pub fn units(&self) -> schemas::Units {
        match self.units {
            UnitsKey::Lj => schemas::Units::Lj,
            UnitsKey::Metal => schemas::Units::Metal,
        }
    }

    /// MD time step δt = Δt/n_sub, time.
    pub fn md_dt(&self) -> f64 {
        self.time.dt / self.md().n_sub as f64
    }

    /// Kernel truncation t_c, time (`boundary.t_c`, 0 = the whole run).
    pub fn t_c(&self) -> f64 {
        if self.boundary.t_c > 0.0 {
            self.boundary.t_c
        } else {
            self.time.dt * self.time.steps as f64
        }
    }

    /// Nearest-neighbour distance a, length (`md.lattice.a`, or the potential's minimum).
    pub fn lattice_constant(&self) -> f64 {
        let m = self.md();
        if m.lattice.a > 0.0 {
            return m.lattice.a;
        }
        let p = &m.potential;
        match p.style.as_str() {
            "lj" => 2f64.powf(1.0 / 6.0) * p.sigma,
            _ => p.r0,
        }
    }

    /// Checks every value against its meaning; the first violation as one line naming the key. The
    /// component checks (stability limits, geometry) run in [`crate::components::check`].
    pub fn validate(&self) -> Result<(), SceneError> {
        let pos = |name: &str, v: f64| positive_key(name, v).map(|_| ());
        if self.md.is_none() {
            return Err(err(if self.continuum.is_some() {
                "no `[md]`: a continuum-only scene of `model = \"bar\"`/`\"plate\"` has nothing to run (continuum-only bodies are `atp continuum-run` scenes)"
            } else {
                "the scene has neither `[md]` nor `[continuum]`: nothing to run"
            }));
        }
        pos("time.dt", self.time.dt)?;
        if self.time.steps == 0 {
            return Err(err("key `time.steps` = 0: must be at least 1"));
        }
        pos("bus.timeout_s", self.bus.timeout_s)?;
        if !(self.bus.stall_s.is_finite() && self.bus.stall_s >= 0.1) {
            return Err(err(format!(
                "key `bus.stall_s` = {}: must be at least 0.1 s",
                self.bus.stall_s
            )));
        }
        if self.bus.flush_every == 0 {
            return Err(err("key `bus.flush_every` = 0: must be at least 1"));
        }
        let md = self.md();
        match md.engine.as_str() {
            "atp" => {}
            "lammps" if ["hex", "bcc", "fcc"].contains(&md.lattice.style.as_str()) => {
                if md.lammps.ghost_lag > 1 {
                    return Err(err(format!(
                        "key `md.lammps.ghost_lag` = {}: expected 0 or 1",
                        md.lammps.ghost_lag
                    )));
                }
            }
            "lammps" => {
                return Err(err(format!(
                    "key `md.engine` = \"lammps\": the LAMMPS-backed engine runs the hex lattices and the bcc/fcc metal (`md.lattice.style` = {:?}; LAMMPS has no 1D)",
                    md.lattice.style
                )))
            }
            e => {
                return Err(err(format!(
                    "key `md.engine` = {e:?}: expected \"atp\" or \"lammps\""
                )))
            }
        }
        if md.n_sub == 0 {
            return Err(err("key `md.n_sub` = 0: must be at least 1"));
        }
        pos("md.lattice.mass", md.lattice.mass)?;
        if !(md.lattice.a.is_finite() && md.lattice.a >= 0.0) {
            return Err(err(format!(
                "key `md.lattice.a` = {}: must be ≥ 0 (0 = the potential's minimum)",
                md.lattice.a
            )));
        }
        let b = &self.boundary;
        if !["thk", "coarse", "fixed", "free"].contains(&b.kind.as_str()) {
            return Err(err(format!(
                "key `boundary.type` = {:?}: expected \"thk\", \"coarse\", \"fixed\" or \"free\"",
                b.kind
            )));
        }
        if !(b.t_c.is_finite() && b.t_c >= 0.0) {
            return Err(err(format!(
                "key `boundary.t_c` = {}: must be ≥ 0 (0 = whole run)",
                b.t_c
            )));
        }
        if !["velocity", "displacement"].contains(&b.form.as_str()) {
            return Err(err(format!(
                "key `boundary.form` = {:?}: expected \"velocity\" or \"displacement\"",
                b.form
            )));
        }
        if let Some(c) = &self.continuum {
            if c.material != "cauchy_born" {
                return Err(err(format!(
                    "key `continuum.material` = {:?}: expected \"cauchy_born\"",
                    c.material
                )));
            }
            if !(c.support_factor.is_finite() && c.support_factor > 1.0) {
                return Err(err(format!(
                    "key `continuum.support_factor` = {}: must be > 1",
                    c.support_factor
                )));
            }
            if !(1..=8).contains(&c.gauss) {
                return Err(err(format!(
                    "key `continuum.gauss` = {}: must be in 1..=8",
                    c.gauss
                )));
            }
        }
        let p = &self.packet;
        if !(p.amplitude.is_finite() && p.amplitude >= 0.0) {
            return Err(err(format!(
                "key `packet.amplitude` = {}: must be ≥ 0",
                p.amplitude
            )));
        }
        pos("packet.sigma", p.sigma)?;
        if !(p.wavelength.is_finite() && p.wavelength >= 0.0) {
            return Err(err(format!(
                "key `packet.wavelength` = {}: must be ≥ 0 (0 = σ/4)",
                p.wavelength
            )));
        }
        if !(p.modulation.is_finite() && p.modulation.abs() <= 1.0) {
            return Err(err(format!(
                "key `packet.modulation` = {}: must be in [−1, 1]",
                p.modulation
            )));
        }
        if self.thermal.enabled && !self.coupled() {
            return Err(err(
                "key `thermal.enabled`: the thermal coupling needs both `[md]` and `[continuum]`",
            ));
        }
        crate::components::check(self)
    }
}

#[cfg(test)]
mod tests;
