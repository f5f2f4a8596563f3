//! `atp continuum-run SCENE.toml [--out DIR] [--set k=v ...]`: a continuum-only scene (no MD, no bridge),
//! and `atp bench continuum` (speed against error on a 2D plane wave).
//!
//! Units: SI throughout (m, s, kg, K, Pa). Every key has a default; unknown keys are errors.

use atomistic::elastic::{CubicLattice, EamCrystal, Equilibrium};
use atomistic::{Eam, EamStyle};
use continuum::anisotropic::AnisotropicPlane;
use continuum::integrate::ContinuumState;
use continuum::material2d::{adiabatic_jc_peak, simple_shear};
use continuum::scni::{gauss, scni, Integration};
use continuum::{
    BulkViscosity, Constraint, ElasticPlane, Eos, Essential, EssentialMethod, GaussQuadrature,
    JohnsonCook, JohnsonCookPlane, Layout, MieGruneisen, ParticleSet, PlaneMaterial, PlaneModel,
    RefineZone, Region, ShapeError, ShapeFunctions, ShapeOptions, ShapeTable,
};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::units;
use std::time::Instant;

/// Error: message and exit code (2 = bad input, 1 = the run failed).
pub struct RunError(pub String, pub u8);

fn bad(s: impl Into<String>) -> RunError {
    RunError(s.into(), 2)
}
fn failed(s: impl Into<String>) -> RunError {
    RunError(s.into(), 1)
}

/// A continuum-only scene: the issue-10 scene language with no MD region (no `[md]`, `[boundary]`,
/// `[bridge]`). Keys, units and docs: [`KEY_DOCS`]; the README's continuum-run table.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// Unit system: `"si"` (m, s, kg, K, Pa), the only one the continuum models take. Required.
    pub units: String,
    /// Worker threads (0 = `RAYON_NUM_THREADS` or all cores); results do not depend on it. Default 1.
    pub threads: usize,
    /// Time stepping.
    pub time: Time,
    /// The continuum model and everything it is built from.
    pub continuum: Continuum,
    /// ASB mixture criterion.
    pub asb: Asb,
    /// Output.
    pub output: Output,
    /// The directory of the scene file (set by [`load`]; not a key): relative files of the scene
    /// (`continuum.material.potential`) are looked up there first.
    #[serde(skip)]
    pub dir: std::path::PathBuf,
}

/// `[continuum]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Continuum {
    /// `"plane"` (2D plane-strain particle solid) or `"simple_shear"` (one material point in
    /// homogeneous adiabatic simple shear, through the solver's constitutive update). Default `plane`.
    pub model: String,
    /// How `fixed`, `symmetry_*` and `velocity` conditions are imposed with the non-interpolating RK
    /// basis: `"transformation"` (mixed transformation method, Chen & Wang 2000: the prescribed
    /// velocity holds at the boundary particles' positions, Σ_J N_J(x_I) v_J = v̄_I, for any data) or
    /// `"coefficient"` (on the particles' coefficients, v_I = v̄_I: exact for constant/linear data only).
    /// Default `transformation`.
    pub boundary_method: String,
    /// Region.
    pub geometry: Geometry,
    /// Particle layout.
    pub particles: Particles,
    /// Integration.
    pub quadrature: Quad,
    /// Material.
    pub material: Material,
    /// Artificial bulk viscosity.
    pub viscosity: Viscosity,
    /// Initial conditions.
    pub initial: Initial,
    /// `model = "simple_shear"` only.
    pub simple_shear: SimpleShear,
    /// Essential boundary conditions of the particles (`[[continuum.essential]]`). Default none.
    pub essential: Vec<EssentialBc>,
}

/// `[continuum.geometry]`: a polygon with holes; every ring closed (last vertex = first), vertices in m.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Geometry {
    /// Outer ring (m). Default: the square [0, 0.01]².
    pub outer: Vec<[f64; 2]>,
    /// Holes (m). Default none.
    pub holes: Vec<Vec<[f64; 2]>>,
}

/// `[continuum.particles]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Particles {
    /// Grid spacing h (m). Default 5e-4.
    pub spacing: f64,
    /// Support radius / h (dimensionless). Default 2.0.
    pub support_factor: f64,
    /// Random move of interior particles, ±jitter·h per axis (dimensionless, [0, 0.5)). Default 0.
    pub jitter: f64,
    /// Jitter seed. Default 1.
    pub seed: u64,
    /// Refined zones (`[[continuum.particles.refine]]`), graded spacing. Default none.
    pub refine: Vec<Refine>,
}

/// `[[continuum.particles.refine]]`: the rectangle [`min`, `max`] filled with its own grid of `spacing`,
/// anchored at `min` (extent a whole number of spacings); support = `support_factor` × this spacing.
/// Later zones take precedence where zones overlap. With zones, SCNI sub-cells and Gauss cells are sized
/// from the finest spacing h_min (`subcells`, `cell_factor` apply to h_min), and so are the
/// bulk-viscosity length and the conduction step bound. Each zone must lie inside the region's bounding
/// box and hold a particle.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Refine {
    /// Lower corner (m). Required (default [0, 0]).
    pub min: [f64; 2],
    /// Upper corner (m). Required (default [0, 0]).
    pub max: [f64; 2],
    /// Particle spacing in the zone (m). Required (default 0, an error).
    pub spacing: f64,
}

impl Default for Refine {
    fn default() -> Self {
        Self {
            min: [0.0, 0.0],
            max: [0.0, 0.0],
            spacing: 0.0,
        }
    }
}

/// `[continuum.quadrature]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Quad {
    /// `"scni"` (stabilised conforming nodal integration) or `"gauss"` (background cells). Default scni.
    pub kind: String,
    /// Gauss points per cell per axis, n (1..=8). Default 2.
    pub order: usize,
    /// Background cell side / h (dimensionless). Default 1.
    pub cell_factor: f64,
    /// SCNI: background sub-cells per spacing per axis (even, ≥ 2). Default 4.
    pub subcells: usize,
}

/// `[continuum.material]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// `"elastic"`, `"johnson_cook"` or `"cauchy_born"` (linear-elastic anisotropic plane strain
    /// with the Cauchy–Born constants of an EAM crystal: keys `potential`, `style`, `element`,
    /// `lattice`, `lattice_constant`, `orientation_x`, `orientation_y`, `finite_strain`; no
    /// plasticity or heating). Default elastic.
    pub kind: String,
    /// Reference density ρ₀ (kg/m³). Default 7830. Not with `cauchy_born` (the crystal's
    /// density is used; giving the key is an error).
    pub density: f64,
    /// Young's modulus E (Pa). Default 208e9.
    pub youngs: f64,
    /// Poisson's ratio ν. Default 0.3.
    pub poisson: f64,
    /// `elastic` and `cauchy_born`: St. Venant–Kirchhoff (true) or small strain (false). Default
    /// false.
    pub finite_strain: bool,
    /// `cauchy_born`: the EAM potential file (LAMMPS setfl): a path relative to the scene's
    /// directory or absolute; a name not found there is looked up in `$LAMMPS_POTENTIALS`, then
    /// `/usr/share/lammps/potentials`. Default `Fe_mm.eam.fs` (Mendelev et al. 2003).
    pub potential: String,
    /// `cauchy_born`: the file's pair style, `"eam/fs"` or `"eam/alloy"` (a file named `*.eam.fs`
    /// / `*.eam.alloy` must be read with that style). Default `eam/fs`.
    pub style: String,
    /// `cauchy_born`: the element of the file the crystal is made of. Default `Fe`.
    pub element: String,
    /// `cauchy_born`: `"bcc"` or `"fcc"`. Default `bcc`.
    pub lattice: String,
    /// `cauchy_born`: lattice constant a (Å); 0 = the potential's zero-pressure value (found by
    /// Newton's method). Default 0.
    pub lattice_constant: f64,
    /// `cauchy_born`: the crystal direction (Miller indices) along the plate's x. Default [1, 0, 0].
    pub orientation_x: [i32; 3],
    /// `cauchy_born`: the crystal direction along the plate's y, orthogonal to `orientation_x`;
    /// z = x × y is the plane-strain axis. Default [0, 1, 0].
    pub orientation_y: [i32; 3],
    /// JC A (Pa). Default 792e6 (AISI 4340).
    pub a: f64,
    /// JC B (Pa). Default 510e6.
    pub b: f64,
    /// JC n. Default 0.26.
    pub n: f64,
    /// JC C. Default 0.014.
    pub c: f64,
    /// JC ε̇₀ (1/s). Default 1.
    pub eps0_rate: f64,
    /// JC m. Default 1.
    pub m: f64,
    /// Melting temperature T_m (K). Default 1793.
    pub t_melt: f64,
    /// Reference temperature T_r (K). Default 298.
    pub t_room: f64,
    /// Taylor–Quinney β. Default 0.9.
    pub taylor_quinney: f64,
    /// Specific heat c (J/(kg K)). Default 477.
    pub heat_capacity: f64,
    /// Initial temperature (K). Default 298.
    pub t_initial: f64,
    /// Thermal conductivity κ (W/(m K)) for explicit Fourier heat conduction; 0 = adiabatic (default).
    /// Johnson–Cook only (uses `heat_capacity`); Δt must not exceed ρ₀ c h²/(4κ).
    pub conductivity: f64,
    /// Johnson–Cook pressure law: `"linear"` (hypoelastic bulk K = λ + 2μ/3, default) or
    /// `"mie_gruneisen"` (keys `eos_c0`, `eos_s1`, `eos_s2`, `eos_s3`, `eos_gamma0`, `eos_a`; ρ₀ is `density`).
    pub eos: String,
    /// Mie–Grüneisen C₀ (m/s). Default 0 (must be set with `eos = "mie_gruneisen"`).
    pub eos_c0: f64,
    /// Mie–Grüneisen S₁. Default 0.
    pub eos_s1: f64,
    /// Mie–Grüneisen S₂. Default 0.
    pub eos_s2: f64,
    /// Mie–Grüneisen S₃. Default 0.
    pub eos_s3: f64,
    /// Mie–Grüneisen Γ₀. Default 0.
    pub eos_gamma0: f64,
    /// Mie–Grüneisen a. Default 0.
    pub eos_a: f64,
}

/// `[continuum.viscosity]`: q = ρ ℓ (c_q ℓ (tr D)² − c_l c tr D) in compression, ℓ = h.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Viscosity {
    /// On/off. Default false.
    pub enabled: bool,
    /// c_q. Default 1.5.
    pub quadratic: f64,
    /// c_l. Default 0.06.
    pub linear: f64,
}

/// `[time]`. Give `t_end` or `steps` (the other 0); neither given: `t_end` = 1e-6 s.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Time {
    /// Δt (s) or `"auto"` (= safety × Δt_crit). Default "auto".
    pub dt: toml::Value,
    /// Fraction of the stable limit used by `dt = "auto"`, in (0, 1]. Default 0.5.
    pub safety: f64,
    /// End time (s); 0 = `steps` × Δt. Default 1e-6.
    pub t_end: f64,
    /// Number of steps; 0 = ⌈t_end / Δt⌉. Default 0.
    pub steps: u64,
}

/// `[continuum.initial]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// Uniform initial velocity (m/s). Default [0, 0].
    pub velocity: [f64; 2],
}

/// `[[continuum.essential]]`: an essential condition on the particles within `tol`·h of the segment
/// `from`–`to`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EssentialBc {
    /// Name (in errors). Default "boundary".
    pub name: String,
    /// Segment start (m). Default [0, 0].
    pub from: [f64; 2],
    /// Segment end (m). Default [0, 0].
    pub to: [f64; 2],
    /// `"free"` (traction free), `"fixed"`, `"symmetry_x"` (u_x = 0), `"symmetry_y"` (u_y = 0),
    /// `"velocity"` (prescribed `velocity`, ramped over `ramp`). Default free.
    pub kind: String,
    /// Prescribed velocity (m/s), `kind = "velocity"`. Default [0, 0].
    pub velocity: [f64; 2],
    /// Ramp time (s); 0 = at once. Default 0.
    pub ramp: f64,
    /// Selection distance / `continuum.particles.spacing` (the base h). Default 0.01.
    pub tol: f64,
}

/// `[asb]`: a point is in a band when ε_p ≥ eps_c and T ≥ t_c.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Asb {
    /// ε_c. Default 0.3.
    pub eps_c: f64,
    /// T_c (K). Default 600.
    pub t_c: f64,
    /// The ASB indicator I = max(ε_p/ε_c, (T − T₀)/(T_c − T₀)) (T₀ = `continuum.material.t_initial`;
    /// the thermal term only when T_c > T₀) at which the molecular dynamics would join the run
    /// (`md.start = "auto"`, issue 12): the continuum-run reports when and where it is first reached
    /// (`asb.indicator` in summary.json), in (0, 1]. Default 0.5.
    pub start_indicator: f64,
}

/// `[output]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Write a VTU file every N steps (and the last); 0 = only the last. Default 0.
    pub vtu_every: u64,
    /// Whether to write VTU files at all. Default true.
    pub vtu: bool,
    /// VTU data as raw binary appended data (the same values in about half the bytes) instead of ASCII. Default false.
    pub vtu_binary: bool,
    /// Probe points: reference positions (m) inside the region where the displacement and the
    /// velocity (the RK fields u_h, v_h there) are written to `probes.csv` every `probe_every`
    /// steps (and at t = 0). Default none (no file).
    pub probes: Vec<[f64; 2]>,
    /// Steps between rows of `probes.csv` (≥ 1). Default 1.
    pub probe_every: u64,
    /// PNG maps of the particles (deformed positions) coloured by plastic strain and by temperature,
    /// at the ASB onset (`onset_eps_p.png`, `onset_temperature.png`) and at the end (`final_…`).
    /// Default true.
    pub pictures: bool,
}

/// `[continuum.simple_shear]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimpleShear {
    /// Equivalent strain rate ε̇ (1/s); shear rate γ̇ = √3 ε̇. Default 1e4.
    pub rate: f64,
    /// Final shear γ. Default 2.
    pub gamma_end: f64,
    /// Steps. Default 20000.
    pub steps: usize,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            units: "si".into(),
            threads: 1,
            time: Time::default(),
            continuum: Continuum::default(),
            asb: Asb::default(),
            output: Output::default(),
            dir: std::path::PathBuf::new(),
        }
    }
}
impl Default for Continuum {
    fn default() -> Self {
        Self {
            model: "plane".into(),
            boundary_method: "transformation".into(),
            geometry: Geometry::default(),
            particles: Particles::default(),
            quadrature: Quad::default(),
            material: Material::default(),
            viscosity: Viscosity::default(),
            initial: Initial::default(),
            simple_shear: SimpleShear::default(),
            essential: Vec::new(),
        }
    }
}
impl Default for Geometry {
    fn default() -> Self {
        Self {
            outer: vec![
                [0.0, 0.0],
                [0.01, 0.0],
                [0.01, 0.01],
                [0.0, 0.01],
                [0.0, 0.0],
            ],
            holes: Vec::new(),
        }
    }
}
impl Default for Particles {
    fn default() -> Self {
        Self {
            spacing: 5e-4,
            support_factor: 2.0,
            jitter: 0.0,
            seed: 1,
            refine: Vec::new(),
        }
    }
}
impl Default for Quad {
    fn default() -> Self {
        Self {
            kind: "scni".into(),
            order: 2,
            cell_factor: 1.0,
            subcells: 4,
        }
    }
}
impl Default for Material {
    fn default() -> Self {
        Self {
            kind: "elastic".into(),
            density: 7830.0,
            youngs: 208e9,
            poisson: 0.3,
            finite_strain: false,
            potential: "Fe_mm.eam.fs".into(),
            style: "eam/fs".into(),
            element: "Fe".into(),
            lattice: "bcc".into(),
            lattice_constant: 0.0,
            orientation_x: [1, 0, 0],
            orientation_y: [0, 1, 0],
            a: 792e6,
            b: 510e6,
            n: 0.26,
            c: 0.014,
            eps0_rate: 1.0,
            m: 1.0,
            t_melt: 1793.0,
            t_room: 298.0,
            taylor_quinney: 0.9,
            heat_capacity: 477.0,
            t_initial: 298.0,
            conductivity: 0.0,
            eos: "linear".into(),
            eos_c0: 0.0,
            eos_s1: 0.0,
            eos_s2: 0.0,
            eos_s3: 0.0,
            eos_gamma0: 0.0,
            eos_a: 0.0,
        }
    }
}
impl Default for Viscosity {
    fn default() -> Self {
        Self {
            enabled: false,
            quadratic: 1.5,
            linear: 0.06,
        }
    }
}
impl Default for Time {
    fn default() -> Self {
        Self {
            dt: toml::Value::String("auto".into()),
            safety: 0.5,
            t_end: 1e-6,
            steps: 0,
        }
    }
}
impl Default for Initial {
    fn default() -> Self {
        Self {
            velocity: [0.0, 0.0],
        }
    }
}
impl Default for EssentialBc {
    fn default() -> Self {
        Self {
            name: "boundary".into(),
            from: [0.0, 0.0],
            to: [0.0, 0.0],
            kind: "free".into(),
            velocity: [0.0, 0.0],
            ramp: 0.0,
            tol: 0.01,
        }
    }
}
impl Default for Asb {
    fn default() -> Self {
        Self {
            eps_c: 0.3,
            t_c: 600.0,
            start_indicator: 0.5,
        }
    }
}
impl Default for Output {
    fn default() -> Self {
        Self {
            vtu_every: 0,
            vtu: true,
            vtu_binary: false,
            probes: Vec::new(),
            probe_every: 1,
            pictures: true,
        }
    }
}
impl Default for SimpleShear {
    fn default() -> Self {
        Self {
            rate: 1e4,
            gamma_end: 2.0,
            steps: 20000,
        }
    }
}

/// Every leaf key of a continuum-run scene: (dotted path, unit, one-line doc); entries of arrays of
/// tables as `path[].key`, the array itself as `path`. `"—"`: dimensionless or a word. A unit test keeps
/// this in step with the scene structs and the shipped scenes.
pub const KEY_DOCS: &[(&str, &str, &str)] = &[
    ("units", "—", "unit system: \"si\" (m, s, kg, K, Pa), the only one continuum-run takes; required"),
    ("threads", "—", "worker threads (0 = RAYON_NUM_THREADS or all cores); results do not depend on it"),
    ("time.dt", "s", "time step, or \"auto\" = safety × critical step (mechanical and conduction limits)"),
    ("time.safety", "—", "fraction of the critical step that dt = \"auto\" takes, in (0, 1]"),
    ("time.t_end", "s", "end time; 0 = steps × dt (give t_end or steps, the other 0)"),
    ("time.steps", "—", "number of steps; 0 = ⌈t_end / dt⌉"),
    ("continuum.model", "—", "\"plane\" (2D plane-strain RKPM particle solid) or \"simple_shear\" (one material point)"),
    ("continuum.boundary_method", "—", "essential conditions: \"transformation\" (at the particles' positions) or \"coefficient\" (on the coefficients)"),
    ("continuum.geometry.outer", "m", "outer ring of the region, closed (last vertex = first)"),
    ("continuum.geometry.holes", "m", "holes, closed rings"),
    ("continuum.particles.spacing", "m", "base grid spacing h"),
    ("continuum.particles.support_factor", "—", "support radius / local spacing"),
    ("continuum.particles.jitter", "—", "random move of interior particles, ±jitter·h per axis, in [0, 0.5)"),
    ("continuum.particles.seed", "—", "seed of the jitter"),
    ("continuum.particles.refine", "—", "refined zones (array of tables), later zones win where they overlap"),
    ("continuum.particles.refine[].min", "m", "lower corner of the zone"),
    ("continuum.particles.refine[].max", "m", "upper corner of the zone"),
    ("continuum.particles.refine[].spacing", "m", "particle spacing in the zone (> 0)"),
    ("continuum.quadrature.kind", "—", "\"scni\" (stabilised conforming nodal integration) or \"gauss\" (background cells)"),
    ("continuum.quadrature.order", "—", "Gauss points per cell per axis (1..=8)"),
    ("continuum.quadrature.cell_factor", "—", "Gauss background cell side / finest spacing"),
    ("continuum.quadrature.subcells", "—", "SCNI sub-cells per finest spacing per axis (even, ≥ 2)"),
    ("continuum.material.kind", "—", "\"elastic\", \"johnson_cook\" or \"cauchy_born\" (anisotropic elastic, constants of an EAM crystal)"),
    ("continuum.material.density", "kg/m³", "reference density ρ₀ (not with cauchy_born: the crystal's)"),
    ("continuum.material.youngs", "Pa", "Young's modulus E"),
    ("continuum.material.poisson", "—", "Poisson's ratio ν"),
    ("continuum.material.finite_strain", "—", "elastic, cauchy_born: St. Venant–Kirchhoff (true) or small strain (false)"),
    ("continuum.material.potential", "—", "cauchy_born: EAM setfl file, relative to the scene, else in $LAMMPS_POTENTIALS, /usr/share/lammps/potentials"),
    ("continuum.material.style", "—", "cauchy_born: \"eam/fs\" or \"eam/alloy\" (the file's pair style)"),
    ("continuum.material.element", "—", "cauchy_born: element of the file the crystal is made of"),
    ("continuum.material.lattice", "—", "cauchy_born: \"bcc\" or \"fcc\""),
    ("continuum.material.lattice_constant", "Å", "cauchy_born: lattice constant a; 0 = the potential's zero-pressure value"),
    ("continuum.material.orientation_x", "—", "cauchy_born: crystal direction (Miller indices) along the plate's x"),
    ("continuum.material.orientation_y", "—", "cauchy_born: crystal direction along y (⊥ orientation_x); z = x × y"),
    ("continuum.material.a", "Pa", "Johnson–Cook A"),
    ("continuum.material.b", "Pa", "Johnson–Cook B"),
    ("continuum.material.n", "—", "Johnson–Cook n"),
    ("continuum.material.c", "—", "Johnson–Cook C"),
    ("continuum.material.eps0_rate", "1/s", "Johnson–Cook reference strain rate ε̇₀"),
    ("continuum.material.m", "—", "Johnson–Cook thermal exponent m"),
    ("continuum.material.t_melt", "K", "melting temperature T_m"),
    ("continuum.material.t_room", "K", "reference temperature T_r"),
    ("continuum.material.taylor_quinney", "—", "Taylor–Quinney fraction β of plastic work turned into heat"),
    ("continuum.material.heat_capacity", "J/(kg K)", "specific heat c"),
    ("continuum.material.t_initial", "K", "initial temperature"),
    ("continuum.material.conductivity", "W/(m K)", "thermal conductivity κ (explicit Fourier, Johnson–Cook only); 0 = adiabatic"),
    ("continuum.material.eos", "—", "Johnson–Cook pressure: \"linear\" (hypoelastic bulk) or \"mie_gruneisen\""),
    ("continuum.material.eos_c0", "m/s", "Mie–Grüneisen C₀ (required with eos = \"mie_gruneisen\")"),
    ("continuum.material.eos_s1", "—", "Mie–Grüneisen S₁"),
    ("continuum.material.eos_s2", "—", "Mie–Grüneisen S₂"),
    ("continuum.material.eos_s3", "—", "Mie–Grüneisen S₃"),
    ("continuum.material.eos_gamma0", "—", "Mie–Grüneisen Γ₀"),
    ("continuum.material.eos_a", "—", "Mie–Grüneisen volume correction a"),
    ("continuum.viscosity.enabled", "—", "artificial bulk viscosity on/off"),
    ("continuum.viscosity.quadratic", "—", "quadratic coefficient c_q"),
    ("continuum.viscosity.linear", "—", "linear coefficient c_l"),
    ("continuum.initial.velocity", "m/s", "uniform initial velocity"),
    ("continuum.simple_shear.rate", "1/s", "equivalent strain rate ε̇ (shear rate γ̇ = √3 ε̇)"),
    ("continuum.simple_shear.gamma_end", "—", "final shear γ"),
    ("continuum.simple_shear.steps", "—", "steps of the simple-shear integration (≥ 3)"),
    ("continuum.essential", "—", "essential conditions of the particles (array of tables)"),
    ("continuum.essential[].name", "—", "name of the set (in errors)"),
    ("continuum.essential[].from", "m", "segment start"),
    ("continuum.essential[].to", "m", "segment end"),
    ("continuum.essential[].kind", "—", "\"free\", \"fixed\", \"symmetry_x\" (u_x = 0), \"symmetry_y\" (u_y = 0) or \"velocity\""),
    ("continuum.essential[].velocity", "m/s", "prescribed velocity (kind = \"velocity\")"),
    ("continuum.essential[].ramp", "s", "ramp time of the prescribed velocity; 0 = at once"),
    ("continuum.essential[].tol", "—", "selection distance / continuum.particles.spacing"),
    ("asb.eps_c", "—", "ASB criterion: plastic strain ε_c"),
    ("asb.t_c", "K", "ASB criterion: temperature T_c"),
    ("asb.start_indicator", "—", "indicator max(ε_p/ε_c, (T − T₀)/(T_c − T₀)) at which MD would start (md.start = \"auto\"): when and where it is first reached, in (0, 1]"),
    ("output.vtu_every", "—", "write a VTU file every N steps (and the last); 0 = only the last"),
    ("output.vtu", "—", "write VTU files at all"),
    ("output.vtu_binary", "—", "VTU data as raw binary appended data (same values, fewer bytes) instead of ASCII"),
    ("output.probes", "m", "probe points (reference positions in the region): u and v written to probes.csv"),
    ("output.probe_every", "—", "steps between rows of probes.csv (≥ 1)"),
    ("output.pictures", "—", "PNG maps of the particles coloured by ε_p and T at the ASB onset and at the end (onset_eps_p.png, onset_temperature.png, final_…)"),
];

/// Pre-issue-10 top-level keys of a continuum-run scene: (old key, its place in `[continuum]`, how the
/// note names the move).
const OLD_LAYOUT: &[(&str, &str, &str)] = &[
    ("kind", "model", "`kind` is now `continuum.model`"),
    (
        "boundary_method",
        "boundary_method",
        "`boundary_method` is `continuum.boundary_method`",
    ),
    (
        "geometry",
        "geometry",
        "`[geometry]` is `[continuum.geometry]`",
    ),
    (
        "particles",
        "particles",
        "`[particles]` is `[continuum.particles]`",
    ),
    (
        "quadrature",
        "quadrature",
        "`[quadrature]` is `[continuum.quadrature]`",
    ),
    (
        "material",
        "material",
        "`[material]` is `[continuum.material]`",
    ),
    (
        "viscosity",
        "viscosity",
        "`[viscosity]` is `[continuum.viscosity]`",
    ),
    ("initial", "initial", "`[initial]` is `[continuum.initial]`"),
    (
        "simple_shear",
        "simple_shear",
        "`[simple_shear]` is `[continuum.simple_shear]`",
    ),
    (
        "boundary",
        "essential",
        "`[[boundary]]` is `[[continuum.essential]]`",
    ),
];

/// Rewrites a pre-issue-10 continuum-run table (top-level `kind`, `[geometry]`, `[particles]`, …,
/// `[[boundary]]`) into the issue-10 layout; returns the one-line note naming the moved keys, or `None`
/// when the table already has the new layout.
pub(crate) fn migrate(table: &mut toml::Table, path: &str) -> Result<Option<String>, RunError> {
    let is_old = |k: &str, v: &toml::Value| k != "boundary" || v.is_array();
    let moved: Vec<&(&str, &str, &str)> = OLD_LAYOUT
        .iter()
        .filter(|(k, _, _)| table.get(*k).is_some_and(|v| is_old(k, v)))
        .collect();
    if moved.is_empty() {
        return Ok(None);
    }
    let mut notes: Vec<String> = Vec::new();
    let mut cont = match table.remove("continuum") {
        None => toml::Table::new(),
        Some(toml::Value::Table(t)) => t,
        Some(_) => return Err(bad(format!("{path}: key `continuum`: expected a table"))),
    };
    for (old, new, note) in moved {
        if cont.contains_key(*new) {
            return Err(bad(format!(
                "{path}: `{old}` (pre-issue-10 layout) and `continuum.{new}` both given: keep `continuum.{new}`"
            )));
        }
        if let Some(v) = table.remove(*old) {
            cont.insert(new.to_string(), v);
        }
        notes.push(note.to_string());
    }
    table.insert("continuum".into(), toml::Value::Table(cont));
    if !table.contains_key("units") {
        table.insert("units".into(), toml::Value::String("si".into()));
        notes.push("`units = \"si\"` is now required (taken as given)".into());
    }
    Ok(Some(format!(
        "atp: {path} uses the pre-issue-10 layout: {} (README, `atp continuum-run`)",
        notes.join(", ")
    )))
}

/// Reads and parses a scene file; a syntax error is one line with its line number.
pub(crate) fn parse_file(path: &str) -> Result<(String, toml::Table), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
        let msg = e.message().replace('\n', " ");
        match line {
            Some(l) => format!("{path}:{l}: {msg}"),
            None => format!("{path}: {msg}"),
        }
    })?;
    Ok((text, table))
}

/// Deserialises a resolved table; an error is one line naming the key (and the line of an unknown key
/// of the file's own).
pub(crate) fn from_table<T: serde::de::DeserializeOwned>(
    table: toml::Table,
    path: &str,
    text: &str,
) -> Result<T, String> {
    serde_path_to_error::deserialize::<_, T>(toml::Value::Table(table)).map_err(|e| {
        let key = e.path().to_string();
        let msg = e.inner().message().replace('\n', " ");
        let name = msg
            .split("unknown field `")
            .nth(1)
            .and_then(|s| s.split('`').next())
            .map(str::to_string);
        let line = name.and_then(|n| {
            text.lines().position(|l| {
                let t = l.trim_start();
                t.starts_with(&n) && t[n.len()..].trim_start().starts_with('=')
            })
        });
        match line {
            Some(l) => format!("{path}:{}: key `{key}`: {msg}", l + 1),
            None => format!("{path}: key `{key}`: {msg}"),
        }
    })
}

/// `time.t_end` and `time.steps`: one of them is given, the other is 0. Where the file (or, later,
/// a `--set`) gives only one, the other is set to 0 here, so a default never competes with a value
/// the user gave; a `--set` of one overrides the file's other.
pub(crate) fn settle_t_end_steps(table: &mut toml::Table, sets: &[String]) {
    let set_keys: Vec<&str> = sets
        .iter()
        .filter_map(|s| s.split_once('=').map(|(k, _)| k.trim()))
        .collect();
    let (s_steps, s_t_end) = (
        set_keys.contains(&"time.steps"),
        set_keys.contains(&"time.t_end"),
    );
    let time = table.get("time").and_then(toml::Value::as_table);
    let (f_steps, f_t_end) = (
        time.is_some_and(|t| t.contains_key("steps")),
        time.is_some_and(|t| t.contains_key("t_end")),
    );
    let zero = if s_steps != s_t_end {
        if s_steps {
            "t_end"
        } else {
            "steps"
        }
    } else if !s_steps && f_steps != f_t_end {
        if f_steps {
            "t_end"
        } else {
            "steps"
        }
    } else {
        return;
    };
    let v = if zero == "steps" {
        toml::Value::Integer(0)
    } else {
        toml::Value::Float(0.0)
    };
    if let toml::Value::Table(t) = table
        .entry("time")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
    {
        t.insert(zero.into(), v);
    }
}

/// Steps to reach `t_end` with step `dt`: ⌈t_end / dt⌉, except that a quotient within 1e-9 (relative)
/// of a whole number is that number (so t_end = 0.5, dt = 0.005 is 100 steps, not 101).
pub(crate) fn steps_for(t_end: f64, dt: f64) -> u64 {
    let q = t_end / dt;
    let r = q.round();
    if r >= 1.0 && (q - r).abs() <= 1e-9 * r {
        r as u64
    } else {
        q.ceil() as u64
    }
}

/// `[time]` `t_end` (in `unit`) and `steps` checked: t_end finite and ≥ 0, at most one of them
/// positive; both 0 is an error unless `zero_ok` (md-run: `steps = 0` runs no step, as LAMMPS `run 0`).
pub(crate) fn check_t_end_steps(
    t_end: f64,
    steps: u64,
    unit: &str,
    zero_ok: bool,
) -> Result<(), String> {
    if !(t_end.is_finite() && t_end >= 0.0) {
        return Err(format!("time.t_end must be positive, got {t_end}"));
    }
    match (t_end > 0.0, steps > 0) {
        (true, true) => Err(format!(
            "time.t_end = {t_end}{unit} and time.steps = {steps} both given: give one, the other 0"
        )),
        (false, false) if !zero_ok => Err(format!(
            "time.t_end must be positive, got {t_end} (or give time.steps)"
        )),
        _ => Ok(()),
    }
}

/// The scene's table after migration, `--set` overrides and step settling, with the migration note.
fn resolved_table(path: &str, sets: &[String]) -> Result<(String, toml::Table), RunError> {
    let (text, mut table) = parse_file(path).map_err(bad)?;
    let note = migrate(&mut table, path)?;
    if let Some(n) = note {
        eprintln!("{n}");
    }
    settle_t_end_steps(&mut table, sets);
    for s in sets {
        crate::scene::apply_set(&mut table, s).map_err(|e| bad(e.0))?;
    }
    check_units(&table, path)?;
    if table.get("boundary").is_some_and(toml::Value::is_table) {
        return Err(bad(format!(
            "{path}: key `boundary`: `[boundary]` is the boundary of the MD region, and a continuum-run scene has none; essential conditions of the particles are `[[continuum.essential]]`"
        )));
    }
    Ok((text, table))
}

fn check_units(table: &toml::Table, path: &str) -> Result<(), RunError> {
    match table.get("units") {
        None => Err(bad(format!(
            "{path}: key `units`: missing: continuum-run scenes are SI, add `units = \"si\"`"
        ))),
        Some(toml::Value::String(s)) if s == "si" => Ok(()),
        Some(v) => Err(bad(format!(
            "{path}: key `units`: {v}: the continuum models (plane, simple_shear) are SI, `units = \"si\"`"
        ))),
    }
}

/// Loads a scene with `--set` overrides (a pre-issue-10 file through [`migrate`], with one note on
/// stderr); errors name the key (and line for the file's own keys).
pub fn load(path: &str, sets: &[String]) -> Result<Scene, RunError> {
    let (text, table) = resolved_table(path, sets)?;
    let density_given = table
        .get("continuum")
        .and_then(|c| c.get("material"))
        .and_then(|m| m.get("density"))
        .is_some();
    let mut sc: Scene = from_table(table, path, &text).map_err(bad)?;
    if density_given && sc.continuum.material.kind == "cauchy_born" {
        return Err(bad(format!(
            "{path}: key `continuum.material.density`: not with kind = \"cauchy_born\" (the density is the crystal's, from the potential's mass and the lattice constant): remove the key"
        )));
    }
    sc.dir = Path::new(path)
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    Ok(sc)
}

/// For `atp check`: (the resolved scene, every key filled in; the all-defaults scene), as TOML tables.
/// Keys with no default (`units`) are absent from the second.
pub fn resolved(path: &str, sets: &[String]) -> Result<(toml::Table, toml::Table), RunError> {
    let sc = load(path, sets)?;
    let table = |s: &Scene| match toml::Value::try_from(s) {
        Ok(toml::Value::Table(t)) => Ok(t),
        Ok(_) => Err(failed("scene: not a table")),
        Err(e) => Err(failed(format!("scene: {e}"))),
    };
    let mut defaults = table(&Scene::default())?;
    defaults.remove("units");
    Ok((table(&sc)?, defaults))
}

/// The material law of a scene with its reference density, and for `kind = "cauchy_born"` what was
/// computed from the potential.
pub struct PlateMaterial {
    /// The law (stress in Pa).
    pub material: PlaneMaterial,
    /// Reference density ρ₀ (kg/m³): `continuum.material.density`, or the crystal's.
    pub density: f64,
    /// `kind = "cauchy_born"`: the crystal and its constants.
    pub crystal: Option<Crystal>,
}

/// The Cauchy–Born constants of `kind = "cauchy_born"`, computed from the potential
/// (`atomistic::elastic`) and converted to SI by [`crate::units`].
#[derive(Debug, Clone)]
pub struct Crystal {
    /// The potential file read.
    pub file: PathBuf,
    /// Element, lattice name (`bcc`/`fcc`) and pair style, as given.
    pub element: String,
    /// `bcc` or `fcc`.
    pub lattice: &'static str,
    /// Pair style as given (`eam/fs`, `eam/alloy`).
    pub style: String,
    /// Lattice constant a (Å).
    pub a: f64,
    /// Whether `a` is the potential's zero-pressure value (`lattice_constant = 0`).
    pub zero_pressure: bool,
    /// Pressure of the crystal at `a` (GPa; ~1e-12 at the zero-pressure a).
    pub pressure_gpa: f64,
    /// C11, C12, C44 in the cubic crystal frame (GPa).
    pub cubic_gpa: [f64; 3],
    /// Crystal directions along the plate's x, y and the plane-strain axis z = x × y (Miller).
    pub orientation: [[i32; 3]; 3],
    /// Plane-strain stiffness in the plate's frame (Pa), Voigt (xx, yy, xy), engineering γ_xy.
    pub c_pa: [[f64; 3]; 3],
    /// σ_zz row (Pa).
    pub zz_pa: [f64; 3],
    /// Mass density (kg/m³).
    pub density: f64,
    /// (quasi-P, quasi-S) plane-wave speeds along x and along y (m/s).
    pub speeds: [(f64, f64); 2],
    /// The largest in-plane wave speed over all directions (m/s; sets the stable step).
    pub max_speed: f64,
}

impl Crystal {
    /// Lines for `atp check` (units in each line).
    pub fn describe(&self) -> Vec<String> {
        let o = &self.orientation;
        let mut v = vec![
            format!(
                "material cauchy_born: {} {} from {} ({}), a = {:.6} Å ({}, p = {:.2e} GPa), density {:.3} kg/m³; cubic C11 {:.3}, C12 {:.3}, C44 {:.3} GPa",
                self.lattice,
                self.element,
                self.file.display(),
                self.style,
                self.a,
                if self.zero_pressure { "zero pressure" } else { "given" },
                self.pressure_gpa,
                self.density,
                self.cubic_gpa[0],
                self.cubic_gpa[1],
                self.cubic_gpa[2]
            ),
            format!(
                "  orientation x = {:?}, y = {:?}, z = {:?}; plane-strain C (GPa; rows σ_xx, σ_yy, σ_xy; columns ε_xx, ε_yy, γ_xy):",
                o[0], o[1], o[2]
            ),
        ];
        // Entries below 1e-12 of the largest are rotation round-off: shown as 0.
        let big = self
            .c_pa
            .iter()
            .flatten()
            .fold(0.0f64, |m, x| m.max(x.abs()));
        let gpa = |x: f64| {
            if x.abs() <= 1e-12 * big {
                0.0
            } else {
                x / units::PA_PER_GPA
            }
        };
        for row in &self.c_pa {
            v.push(format!(
                "    [{:>10.4} {:>10.4} {:>10.4}]",
                gpa(row[0]),
                gpa(row[1]),
                gpa(row[2])
            ));
        }
        v.push(format!(
            "  wave speeds (m/s): along x P {:.2} S {:.2}, along y P {:.2} S {:.2}, fastest in-plane {:.2}",
            self.speeds[0].0, self.speeds[0].1, self.speeds[1].0, self.speeds[1].1, self.max_speed
        ));
        v
    }

    /// The block of summary.json (SI, with the crystal-frame constants in GPa).
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "kind": "cauchy_born",
            "potential": self.file.display().to_string(),
            "element": self.element,
            "lattice": self.lattice,
            "lattice_constant_angstrom": self.a,
            "zero_pressure": self.zero_pressure,
            "pressure_gpa": self.pressure_gpa,
            "cubic_c11_c12_c44_gpa": self.cubic_gpa,
            "orientation_xyz": self.orientation,
            "c_pa": self.c_pa,
            "zz_pa": self.zz_pa,
            "density_kg_m3": self.density,
            "wave_speed_x_m_s": [self.speeds[0].0, self.speeds[0].1],
            "wave_speed_y_m_s": [self.speeds[1].0, self.speeds[1].1],
            "wave_speed_max_m_s": self.max_speed,
        })
    }
}

/// Where a LAMMPS potential file named `name` is: relative to `dir` (or absolute), else in
/// `$LAMMPS_POTENTIALS`, else in `/usr/share/lammps/potentials`. Err: the places looked at, in order.
pub(crate) fn find_potential(name: &str, dir: &Path) -> Result<PathBuf, Vec<String>> {
    let p = Path::new(name);
    let mut tried = Vec::new();
    let here = if p.is_absolute() {
        p.to_path_buf()
    } else {
        dir.join(p)
    };
    if here.is_file() {
        return Ok(here);
    }
    tried.push(here.display().to_string());
    if !p.is_absolute() {
        for d in [
            std::env::var("LAMMPS_POTENTIALS").unwrap_or_default(),
            "/usr/share/lammps/potentials".to_string(),
        ] {
            if d.is_empty() {
                continue;
            }
            let q = Path::new(&d).join(p);
            if q.is_file() {
                return Ok(q);
            }
            tried.push(q.display().to_string());
        }
    }
    Err(tried)
}

/// The potential file of `continuum.material.potential` ([`find_potential`] from the scene directory).
fn potential_path(name: &str, dir: &Path) -> Result<PathBuf, RunError> {
    if name.is_empty() {
        return Err(bad(
            "continuum.material.potential: empty (kind = \"cauchy_born\" needs an EAM file)",
        ));
    }
    find_potential(name, dir).map_err(|tried| {
        bad(format!(
            "continuum.material.potential `{name}`: no such file (looked for {})",
            tried.join(", ")
        ))
    })
}

/// z = x × y of integer directions, divided by the gcd of its components (lowest Miller indices).
fn cross_i(x: [i32; 3], y: [i32; 3]) -> [i32; 3] {
    let z = [
        x[1] * y[2] - x[2] * y[1],
        x[2] * y[0] - x[0] * y[2],
        x[0] * y[1] - x[1] * y[0],
    ];
    let gcd = |mut a: i32, mut b: i32| {
        (a, b) = (a.abs(), b.abs());
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let g = gcd(gcd(z[0], z[1]), z[2]);
    if g > 1 {
        z.map(|v| v / g)
    } else {
        z
    }
}

/// The zero-pressure lattice constant (Å): the energy per atom scanned over nearest-neighbour
/// distances from 1.5 Å to 0.95 × the cutoff (400 samples), Newton from the lowest sample.
pub(crate) fn zero_pressure(
    x: &EamCrystal,
    lattice: CubicLattice,
    cutoff: f64,
) -> Result<Equilibrium, String> {
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let nn = lattice.nearest_neighbour();
    let (r0, r1) = (1.5, 0.95 * cutoff);
    if r1 <= r0 {
        return Err(format!("cutoff {cutoff} Å too short for a crystal"));
    }
    let mut best: Option<(f64, f64)> = None;
    for k in 0..=400 {
        let a = (r0 + (r1 - r0) * k as f64 / 400.0) / nn;
        let e = x.energy(a, &id).map_err(|e| e.to_string())?;
        if e.is_finite() && best.is_none_or(|(_, b)| e < b) {
            best = Some((a, e));
        }
    }
    let (a, _) = best.ok_or("no finite energy")?;
    x.equilibrium(a).map_err(|e| e.to_string())
}

/// `kind = "cauchy_born"`: reads the potential, builds the crystal, computes its elastic constants
/// (GPa, `atomistic::elastic`), rotates them to the plate's axes and converts them to SI. Every
/// failure is one line naming the key.
fn cauchy_born_crystal(m: &Material, dir: &Path) -> Result<Crystal, RunError> {
    let one = |s: String| s.replace('\n', " ");
    let style = match m.style.as_str() {
        "eam/fs" => EamStyle::Fs,
        "eam/alloy" => EamStyle::Alloy,
        k => {
            return Err(bad(format!(
                "continuum.material.style `{k}`: expected `eam/fs` or `eam/alloy`"
            )))
        }
    };
    let lattice = match m.lattice.as_str() {
        "bcc" => CubicLattice::Bcc,
        "fcc" => CubicLattice::Fcc,
        k => {
            return Err(bad(format!(
                "continuum.material.lattice `{k}`: expected `bcc` or `fcc`"
            )))
        }
    };
    if !(m.lattice_constant.is_finite() && m.lattice_constant >= 0.0) {
        return Err(bad(format!(
            "continuum.material.lattice_constant = {}: must be ≥ 0 Å (0 = the zero-pressure value)",
            m.lattice_constant
        )));
    }
    let (x, y) = (m.orientation_x, m.orientation_y);
    for (v, key) in [(x, "orientation_x"), (y, "orientation_y")] {
        if v == [0, 0, 0] {
            return Err(bad(format!(
                "continuum.material.{key} = {v:?}: the zero vector is no direction"
            )));
        }
    }
    let dot: i64 = (0..3).map(|k| x[k] as i64 * y[k] as i64).sum();
    if dot != 0 {
        return Err(bad(format!(
            "continuum.material.orientation_y = {y:?}: not orthogonal to orientation_x = {x:?} (x·y = {dot})"
        )));
    }
    let z = cross_i(x, y);
    let file = potential_path(&m.potential, dir)?;
    let fname = file
        .file_name()
        .map(|f| f.to_string_lossy().to_string())
        .unwrap_or_default();
    for (suffix, named) in [(".eam.fs", "eam/fs"), (".eam.alloy", "eam/alloy")] {
        if fname.ends_with(suffix) && m.style != named {
            return Err(bad(format!(
                "continuum.material.style = \"{}\": the file {} is named as `{named}` (*{suffix}); give style = \"{named}\"",
                m.style,
                file.display()
            )));
        }
    }
    let eam = Eam::setfl(&file, style, std::slice::from_ref(&m.element)).map_err(|e| {
        let key = if matches!(e, atomistic::AtomisticError::UnknownElement { .. }) {
            "element"
        } else {
            "potential"
        };
        bad(one(format!(
            "continuum.material.{key} ({} as {}): {e}",
            file.display(),
            m.style
        )))
    })?;
    let pot = |e: String| {
        bad(one(format!(
            "continuum.material.potential ({} {} of {}): {e}",
            m.lattice,
            m.element,
            file.display()
        )))
    };
    let xtal = EamCrystal::new(&eam, lattice, 0).map_err(|e| pot(e.to_string()))?;
    let (a, zero) = if m.lattice_constant == 0.0 {
        (
            zero_pressure(&xtal, lattice, eam.cutoff).map_err(pot)?.a,
            true,
        )
    } else {
        (m.lattice_constant, false)
    };
    let cubic = xtal.elastic_constants(a).map_err(|e| pot(e.to_string()))?;
    let oriented = cubic.oriented(x, y, z).map_err(|e| {
        bad(one(format!(
            "continuum.material.orientation_x/orientation_y: {e}"
        )))
    })?;
    let ps = oriented.plane_strain();
    let c_pa = units::gpa_to_pa_3x3(ps.c);
    let zz_pa = ps.zz.map(units::gpa_to_pa);
    let density = units::amu_per_a3_to_kg_per_m3(xtal.density(a));
    let law = AnisotropicPlane::new(c_pa, false).map_err(|e| {
        bad(format!(
            "continuum.material (cauchy_born of {}): {e}",
            file.display()
        ))
    })?;
    let speeds = law
        .wave_speeds_xy(density)
        .map_err(|e| bad(format!("continuum.material: {e}")))?;
    let max_speed = law
        .max_wave_speed(density)
        .map_err(|e| bad(format!("continuum.material: {e}")))?;
    let pressure_gpa = xtal.pressure(a).map_err(|e| pot(e.to_string()))?;
    Ok(Crystal {
        file,
        element: m.element.clone(),
        lattice: lattice.name(),
        style: m.style.clone(),
        a,
        zero_pressure: zero,
        pressure_gpa,
        cubic_gpa: [cubic.c11(), cubic.c12(), cubic.c44()],
        orientation: [x, y, z],
        c_pa,
        zz_pa,
        density,
        speeds,
        max_speed,
    })
}

/// For `atp check`: the lines describing what the scene's material computes (the Cauchy–Born
/// constants and density of `kind = "cauchy_born"`; nothing for the other kinds).
pub fn describe_material(path: &str, sets: &[String]) -> Result<Vec<String>, RunError> {
    let sc = load(path, sets)?;
    if sc.continuum.material.kind != "cauchy_born" {
        return Ok(Vec::new());
    }
    Ok(cauchy_born_crystal(&sc.continuum.material, &sc.dir)?.describe())
}

fn plane_material(m: &Material, dir: &Path) -> Result<PlateMaterial, RunError> {
    if m.kind == "cauchy_born" {
        if m.eos != "linear" {
            return Err(bad(
                "continuum.material.eos = \"mie_gruneisen\" needs continuum.material.kind = \"johnson_cook\"".to_string(),
            ));
        }
        let crystal = cauchy_born_crystal(m, dir)?;
        let law = AnisotropicPlane::new(crystal.c_pa, m.finite_strain)
            .and_then(|a| a.with_zz(crystal.zz_pa))
            .map_err(|e| {
                bad(format!(
                    "continuum.material (cauchy_born of {}): {e}",
                    crystal.file.display()
                ))
            })?;
        return Ok(PlateMaterial {
            material: PlaneMaterial::Anisotropic(law),
            density: crystal.density,
            crystal: Some(crystal),
        });
    }
    if !(m.density.is_finite() && m.density > 0.0) {
        return Err(bad(format!(
            "continuum.material.density must be positive, got {} kg/m³",
            m.density
        )));
    }
    // The crate's messages start `material: `; the scene key is `continuum.material`.
    let e = |x: continuum::Material2dError| bad(format!("continuum.{x}"));
    let eos = match m.eos.as_str() {
        "linear" => Eos::Linear,
        "mie_gruneisen" => Eos::MieGruneisen(MieGruneisen {
            rho0: m.density,
            c0: m.eos_c0,
            s1: m.eos_s1,
            s2: m.eos_s2,
            s3: m.eos_s3,
            gamma0: m.eos_gamma0,
            a: m.eos_a,
        }),
        k => {
            return Err(bad(format!(
                "continuum.material.eos `{k}`: expected `linear` or `mie_gruneisen`"
            )))
        }
    };
    if eos != Eos::Linear && m.kind != "johnson_cook" {
        return Err(bad(
            "continuum.material.eos = \"mie_gruneisen\" needs continuum.material.kind = \"johnson_cook\"".to_string(),
        ));
    }
    let material = match m.kind.as_str() {
        "elastic" => PlaneMaterial::Elastic(
            ElasticPlane::new(m.youngs, m.poisson, m.finite_strain).map_err(e)?,
        ),
        "johnson_cook" => PlaneMaterial::JohnsonCook(
            JohnsonCookPlane::new(
                ElasticPlane::new(m.youngs, m.poisson, false).map_err(e)?,
                JohnsonCook {
                    a: m.a,
                    b: m.b,
                    n: m.n,
                    c: m.c,
                    eps0_rate: m.eps0_rate,
                    m: m.m,
                    t_melt: m.t_melt,
                    t_room: m.t_room,
                },
                m.taylor_quinney,
                m.density,
                m.heat_capacity,
            )
            .and_then(|j| j.with_eos(eos))
            .map_err(e)?,
        ),
        k => {
            return Err(bad(format!(
                "continuum.material.kind `{k}`: expected `elastic`, `johnson_cook` or `cauchy_born`"
            )))
        }
    };
    Ok(PlateMaterial {
        material,
        density: m.density,
        crystal: None,
    })
}

/// FNV-1a over the bits of the given arrays (the determinism fingerprint in summary.json).
fn fnv(parts: &[&[f64]]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for v in *p {
            for b in v.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    format!("{h:016x}")
}

fn write(path: &Path, text: &str) -> Result<(), RunError> {
    std::fs::write(path, text).map_err(|e| failed(format!("{}: {e}", path.display())))
}

/// `atp continuum-run`.
pub fn run(path: &str, sets: &[String], out: &Path) -> Result<(), RunError> {
    let sc = load(path, sets)?;
    std::fs::create_dir_all(out).map_err(|e| failed(format!("{}: {e}", out.display())))?;
    let go = || match sc.continuum.model.as_str() {
        "simple_shear" => run_simple_shear(&sc, out),
        "plane" => run_plane(&sc, out),
        k => Err(bad(format!(
            "{path}: key `continuum.model`: `{k}`: expected `plane` or `simple_shear`"
        ))),
    };
    continuum::with_threads(sc.threads, go)
        .map_err(|e| bad(format!("{path}: key `threads`: {e}")))?
}

fn run_simple_shear(sc: &Scene, out: &Path) -> Result<(), RunError> {
    let PlaneMaterial::JohnsonCook(m) = plane_material(&sc.continuum.material, &sc.dir)?.material
    else {
        return Err(bad(
            "continuum.model = \"simple_shear\" needs continuum.material.kind = \"johnson_cook\""
                .to_string(),
        ));
    };
    let ss = &sc.continuum.simple_shear;
    if !(ss.rate.is_finite() && ss.rate > 0.0 && ss.gamma_end > 0.0 && ss.steps >= 3) {
        return Err(bad(
            "continuum.simple_shear: rate and gamma_end must be positive and steps ≥ 3",
        ));
    }
    let t0 = Instant::now();
    let h = simple_shear(
        &m,
        ss.rate,
        ss.gamma_end,
        ss.steps,
        sc.continuum.material.t_initial,
    );
    if h.iter().flatten().any(|v| !v.is_finite()) {
        return Err(failed("simple_shear: non-finite stress or temperature"));
    }
    // Peak of σ_eq(ε_p), refined by the parabola through the three samples around the maximum.
    let k = (1..h.len() - 1)
        .max_by(|&a, &b| h[a][2].total_cmp(&h[b][2]))
        .unwrap_or(1);
    let (x0, x1, x2) = (h[k - 1][1], h[k][1], h[k + 1][1]);
    let (y0, y1, y2) = (h[k - 1][2], h[k][2], h[k + 1][2]);
    let d = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let (peak_e, peak_s) = if d != 0.0 {
        let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / d;
        let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / d;
        let c =
            (x1 * x2 * (x1 - x2) * y0 + x2 * x0 * (x2 - x0) * y1 + x0 * x1 * (x0 - x1) * y2) / d;
        (-b / (2.0 * a), c - b * b / (4.0 * a))
    } else {
        (x1, y1)
    };
    let (cf_e, cf_s) = adiabatic_jc_peak(&m, ss.rate);
    let last = h[h.len() - 1];
    let onset = h
        .iter()
        .position(|r| r[1] >= sc.asb.eps_c && r[3] >= sc.asb.t_c);
    let dt = ss.gamma_end / (3f64.sqrt() * ss.rate) / ss.steps as f64;
    let summary = serde_json::json!({
        "kind": "simple_shear",
        "steps": ss.steps,
        "dt_s": dt,
        "wall_s": t0.elapsed().as_secs_f64(),
        "simple_shear": {
            "peak_stress": peak_s,
            "strain_at_peak": peak_e,
            "temperature_at_peak": h[k][3],
            "closed_form_peak_stress": cf_s,
            "closed_form_strain_at_peak": cf_e,
            "peak_stress_rel_error": (peak_s - cf_s) / cf_s,
            "strain_at_peak_rel_error": (peak_e - cf_e) / cf_e,
            "final_gamma": last[0],
            "final_plastic_strain": last[1],
            "final_stress": last[2],
            "final_temperature": last[3],
            "homologous_temperature_final": m.jc.homologous(last[3]),
        },
        "asb": {
            "onset_time": onset.map(|i| (i + 1) as f64 * dt),
            "onset_position": onset.map(|_| [0.0, 0.0]),
        },
    });
    eprintln!(
        "simple shear: peak σ_eq {peak_s:.6e} Pa at ε_p {peak_e:.6} (closed form {cf_s:.6e} at {cf_e:.6})"
    );
    write(
        &out.join("summary.json"),
        &serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )
}

/// The plane problem built from a scene.
pub struct Built {
    /// Model.
    pub model: PlaneModel,
    /// Shape values at the particles (for u, v at particles).
    pub at_particles: ShapeTable,
    /// Essential conditions, ready to apply.
    pub bc: Essential,
    /// Region.
    pub region: Region,
    /// `kind = "cauchy_born"`: the crystal's constants.
    pub crystal: Option<Crystal>,
    /// For each constraint of `bc` (deduplicated, ascending dof): the index of the
    /// `[[continuum.essential]]` set it came from (a dof in several sets: the last, as `bc` keeps).
    pub bc_set: Vec<usize>,
}

/// The finest particle spacing: `particles.spacing` or the smallest `particles.refine[].spacing` (m).
fn finest_spacing(sc: &Scene) -> f64 {
    sc.continuum
        .particles
        .refine
        .iter()
        .map(|z| z.spacing)
        .filter(|s| s.is_finite() && *s > 0.0)
        .fold(sc.continuum.particles.spacing, f64::min)
}

fn build_integration(
    sc: &Scene,
    p: &ParticleSet,
    region: &Region,
) -> Result<Integration, RunError> {
    let h = finest_spacing(sc);
    let opts = ShapeOptions::default();
    let shape_err = |e: ShapeError| bad(format!("{e}"));
    match sc.continuum.quadrature.kind.as_str() {
        "scni" => scni(p, region, h, sc.continuum.quadrature.subcells, &opts)
            .map_err(|e| bad(format!("{e}"))),
        "gauss" => {
            let q = GaussQuadrature::cells_2d(
                region,
                sc.continuum.quadrature.cell_factor * h,
                sc.continuum.quadrature.order,
            )
            .map_err(|e| bad(format!("continuum.quadrature: {e}")))?;
            gauss(p, q, &opts).map_err(shape_err)
        }
        k => Err(bad(format!(
            "continuum.quadrature.kind `{k}`: expected `scni` or `gauss`"
        ))),
    }
}

/// Builds particles, integration, model and constraints; every failure is one line.
pub fn build(sc: &Scene) -> Result<Built, RunError> {
    let region = Region::new(
        sc.continuum.geometry.outer.clone(),
        sc.continuum.geometry.holes.clone(),
    )
    .map_err(|e| bad(format!("continuum.geometry: {e}")))?;
    let PlateMaterial {
        material,
        density,
        crystal,
    } = plane_material(&sc.continuum.material, &sc.dir)?;
    let h = sc.continuum.particles.spacing;
    let zones: Vec<RefineZone> = sc
        .continuum
        .particles
        .refine
        .iter()
        .map(|z| RefineZone {
            min: z.min,
            max: z.max,
            spacing: z.spacing,
        })
        .collect();
    let p = ParticleSet::on_region_refined(
        &region,
        &Layout {
            spacing: h,
            support_factor: sc.continuum.particles.support_factor,
            jitter: sc.continuum.particles.jitter,
            seed: sc.continuum.particles.seed,
        },
        &zones,
    )
    .map_err(|e| match e {
        e @ continuum::GeometryError::Refine { .. } => {
            bad(format!("continuum.particles.refine: {e}"))
        }
        e => bad(format!("{e}")),
    })?;
    // Moment matrices at the particles first: a support too small is named by its particle.
    let at_particles = ShapeFunctions::evaluate(&p, &p.x, false).map_err(|e| match e {
        ShapeError::IllConditioned {
            point,
            position,
            rcond,
        } => bad(format!(
            "continuum.particles.support_factor = {}: RK moment matrix singular at particle {point} {position:?} (rcond {rcond:.2e}): too few neighbours in its support, raise support_factor",
            sc.continuum.particles.support_factor
        )),
        e => bad(format!("{e}")),
    })?;
    let mut constraints = Vec::new();
    let mut set_of_dof = std::collections::BTreeMap::new();
    for (si, b) in sc.continuum.essential.iter().enumerate() {
        let set = p
            .boundary_set(&b.name, b.from, b.to, b.tol * h)
            .map_err(|e| bad(format!("continuum.essential: {e}")))?;
        let comps: &[(usize, f64)] = match b.kind.as_str() {
            "free" => &[],
            "fixed" => &[(0, 0.0), (1, 0.0)],
            "symmetry_x" => &[(0, 0.0)],
            "symmetry_y" => &[(1, 0.0)],
            "velocity" => &[(0, b.velocity[0]), (1, b.velocity[1])],
            k => {
                return Err(bad(format!(
                "continuum.essential `{}`: kind `{k}`: expected free, fixed, symmetry_x, symmetry_y or velocity",
                b.name
            )))
            }
        };
        for &i in &set {
            for &(k, v) in comps {
                set_of_dof.insert(2 * i + k, si);
                constraints.push(Constraint {
                    dof: 2 * i + k,
                    velocity: v,
                    ramp: b.ramp,
                });
            }
        }
    }
    let integration = build_integration(sc, &p, &region)?;
    let viscosity = sc.continuum.viscosity.enabled.then_some(BulkViscosity {
        quadratic: sc.continuum.viscosity.quadratic,
        linear: sc.continuum.viscosity.linear,
    });
    let mut model = PlaneModel::new(
        p,
        integration,
        material,
        density,
        finest_spacing(sc),
        viscosity,
        sc.continuum.material.t_initial,
    )
    .map_err(|e| bad(format!("{e}")))?;
    if sc.continuum.material.conductivity != 0.0 {
        if sc.continuum.material.kind != "johnson_cook" {
            return Err(bad(
                "continuum.material.conductivity needs continuum.material.kind = \"johnson_cook\" (temperature)",
            ));
        }
        model
            .set_conduction(
                sc.continuum.material.conductivity,
                sc.continuum.material.heat_capacity,
            )
            .map_err(|e| bad(format!("{e}")))?;
    }
    let method = match sc.continuum.boundary_method.as_str() {
        "transformation" => EssentialMethod::Transformation,
        "coefficient" => EssentialMethod::Coefficient,
        k => {
            return Err(bad(format!(
                "continuum.boundary_method `{k}`: expected `transformation` or `coefficient`"
            )))
        }
    };
    let bc = Essential::new(&model, &constraints, method).map_err(|e| bad(format!("{e}")))?;
    let bc_set = bc
        .constraints()
        .iter()
        .map(|c| set_of_dof.get(&c.dof).copied().unwrap_or(0))
        .collect();
    Ok(Built {
        model,
        at_particles,
        bc,
        region,
        crystal,
        bc_set,
    })
}

fn interp(t: &ShapeTable, d: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; 2 * t.n_points()];
    for p in 0..t.n_points() {
        for e in t.row(p) {
            let i = t.index[e] as usize;
            out[2 * p] += t.value[e] * d[2 * i];
            out[2 * p + 1] += t.value[e] * d[2 * i + 1];
        }
    }
    out
}

impl Asb {
    /// The ASB indicator max(ε_p/ε_c, (T − T₀)/(T_c − T₀)) of a point with plastic strain `eps_p` and
    /// temperature `t` (K), from the initial temperature `t0` (K): 1 where either half of the mixture
    /// criterion is met, the thermal term left out when T_c ≤ T₀ (that half is met from the start).
    pub fn indicator(&self, eps_p: f64, t: f64, t0: f64) -> f64 {
        let strain = eps_p / self.eps_c;
        if self.t_c > t0 {
            strain.max((t - t0) / (self.t_c - t0))
        } else {
            strain
        }
    }
}

/// ASCII XML VTU of VTK_VERTEX cells at the current particle positions.
fn vtu(b: &Built, s: &ContinuumState, asb: &Asb, t0: f64, time: f64) -> String {
    let m = &b.model;
    let p = m.particles();
    let n = p.len();
    let u = interp(&b.at_particles, &s.d);
    let v = interp(&b.at_particles, &s.v_half);
    let ep = m.at_particles(|s| s.eps_p);
    let tt = m.at_particles(|s| s.temperature);
    let sig: Vec<Vec<f64>> = (0..4).map(|k| m.at_particles(|s| s.sigma[k])).collect();
    let mises = m.at_particles(|s| s.mises());
    let indicator: Vec<f64> = (0..n).map(|i| asb.indicator(ep[i], tt[i], t0)).collect();
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>\n<FieldData><DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">{time:e}</DataArray></FieldData>\n<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">");
    for i in 0..n {
        let q = p.position(i);
        let _ = writeln!(x, "{:e} {:e} 0", q[0] + u[2 * i], q[1] + u[2 * i + 1]);
    }
    x.push_str("</DataArray></Points>\n<Cells>\n<DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">\n");
    for i in 0..n {
        let _ = write!(x, "{i} ");
    }
    x.push_str("\n</DataArray>\n<DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\">\n");
    for i in 0..n {
        let _ = write!(x, "{} ", i + 1);
    }
    x.push_str("\n</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    for _ in 0..n {
        x.push_str("1 ");
    }
    x.push_str("\n</DataArray>\n</Cells>\n<PointData>\n");
    let vec3 = |x: &mut String, name: &str, f: &[f64]| {
        let _ = writeln!(x, "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\" format=\"ascii\">");
        for i in 0..n {
            let _ = writeln!(x, "{:e} {:e} 0", f[2 * i], f[2 * i + 1]);
        }
        x.push_str("</DataArray>\n");
    };
    vec3(&mut x, "u", &u);
    vec3(&mut x, "v", &v);
    let scalar = |x: &mut String, name: &str, f: &[f64]| {
        let _ = writeln!(
            x,
            "<DataArray type=\"Float64\" Name=\"{name}\" format=\"ascii\">"
        );
        for val in f {
            let _ = write!(x, "{val:e} ");
        }
        x.push_str("\n</DataArray>\n");
    };
    scalar(&mut x, "eps_p", &ep);
    scalar(&mut x, "T", &tt);
    scalar(&mut x, "sigma_mises", &mises);
    scalar(&mut x, "asb_indicator", &indicator);
    let _ = writeln!(
        x,
        "<DataArray type=\"Float64\" Name=\"sigma\" NumberOfComponents=\"6\" format=\"ascii\">"
    );
    for i in 0..n {
        // xx yy zz xy yz xz (ParaView's symmetric-tensor order)
        let _ = writeln!(
            x,
            "{:e} {:e} {:e} {:e} 0 0",
            sig[0][i], sig[1][i], sig[2][i], sig[3][i]
        );
    }
    x.push_str("</DataArray>\n<DataArray type=\"UInt8\" Name=\"flagged\" format=\"ascii\">\n");
    for i in 0..n {
        let f = ep[i] >= asb.eps_c && tt[i] >= asb.t_c;
        x.push_str(if f { "1 " } else { "0 " });
    }
    x.push_str("\n</DataArray>\n</PointData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    x
}

/// The VTU of [`vtu`] with every array as raw binary appended data (`output.vtu_binary`): the same
/// fields and values, each block an 8-byte little-endian length then the data (`header_type="UInt64"`).
fn vtu_binary(b: &Built, s: &ContinuumState, asb: &Asb, t0: f64, time: f64) -> Vec<u8> {
    let m = &b.model;
    let p = m.particles();
    let n = p.len();
    let u = interp(&b.at_particles, &s.d);
    let v = interp(&b.at_particles, &s.v_half);
    let ep = m.at_particles(|s| s.eps_p);
    let tt = m.at_particles(|s| s.temperature);
    let sig: Vec<Vec<f64>> = (0..4).map(|k| m.at_particles(|s| s.sigma[k])).collect();
    let mises = m.at_particles(|s| s.mises());
    let indicator: Vec<f64> = (0..n).map(|i| asb.indicator(ep[i], tt[i], t0)).collect();
    let mut xml = String::new();
    let mut data: Vec<u8> = Vec::new();
    let mut array = |xml: &mut String, ty: &str, attrs: &str, bytes: Vec<u8>| {
        let _ = writeln!(
            xml,
            "<DataArray type=\"{ty}\"{attrs} format=\"appended\" offset=\"{}\"/>",
            data.len()
        );
        data.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
        data.extend_from_slice(&bytes);
    };
    let f64s =
        |it: &mut dyn Iterator<Item = f64>| -> Vec<u8> { it.flat_map(f64::to_le_bytes).collect() };
    let i32s =
        |it: &mut dyn Iterator<Item = i32>| -> Vec<u8> { it.flat_map(i32::to_le_bytes).collect() };
    xml.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n<FieldData>\n");
    array(
        &mut xml,
        "Float64",
        " Name=\"TimeValue\" NumberOfTuples=\"1\"",
        time.to_le_bytes().to_vec(),
    );
    let _ = writeln!(
        xml,
        "</FieldData>\n<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n<Points>"
    );
    let pts = f64s(&mut (0..n).flat_map(|i| {
        let q = p.position(i);
        [q[0] + u[2 * i], q[1] + u[2 * i + 1], 0.0]
    }));
    array(&mut xml, "Float64", " NumberOfComponents=\"3\"", pts);
    xml.push_str("</Points>\n<Cells>\n");
    array(
        &mut xml,
        "Int32",
        " Name=\"connectivity\"",
        i32s(&mut (0..n as i32)),
    );
    array(
        &mut xml,
        "Int32",
        " Name=\"offsets\"",
        i32s(&mut (1..=n as i32)),
    );
    array(&mut xml, "UInt8", " Name=\"types\"", vec![1u8; n]);
    xml.push_str("</Cells>\n<PointData>\n");
    for (name, f) in [("u", &u), ("v", &v)] {
        let bytes = f64s(&mut (0..n).flat_map(|i| [f[2 * i], f[2 * i + 1], 0.0]));
        array(
            &mut xml,
            "Float64",
            &format!(" Name=\"{name}\" NumberOfComponents=\"3\""),
            bytes,
        );
    }
    for (name, f) in [
        ("eps_p", &ep),
        ("T", &tt),
        ("sigma_mises", &mises),
        ("asb_indicator", &indicator),
    ] {
        array(
            &mut xml,
            "Float64",
            &format!(" Name=\"{name}\""),
            f64s(&mut f.iter().copied()),
        );
    }
    let sigma =
        f64s(&mut (0..n).flat_map(|i| [sig[0][i], sig[1][i], sig[2][i], sig[3][i], 0.0, 0.0]));
    array(
        &mut xml,
        "Float64",
        " Name=\"sigma\" NumberOfComponents=\"6\"",
        sigma,
    );
    let flagged: Vec<u8> = (0..n)
        .map(|i| u8::from(ep[i] >= asb.eps_c && tt[i] >= asb.t_c))
        .collect();
    array(&mut xml, "UInt8", " Name=\"flagged\"", flagged);
    xml.push_str("</PointData>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_");
    let mut out = xml.into_bytes();
    out.extend_from_slice(&data);
    out.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
    out
}

/// `output.probes`: the RK shape functions at the probe points, for `probes.csv`.
struct Probes {
    points: Vec<[f64; 2]>,
    table: ShapeTable,
}

impl Probes {
    /// `None` without probes; errors (one line, the key) for `probe_every` = 0 or a point outside
    /// the region.
    fn new(sc: &Scene, b: &Built) -> Result<Option<Self>, RunError> {
        let pts = &sc.output.probes;
        if pts.is_empty() {
            return Ok(None);
        }
        if sc.output.probe_every == 0 {
            return Err(bad("output.probe_every must be ≥ 1"));
        }
        let h = finest_spacing(sc);
        for (k, p) in pts.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite() && b.region.contains(*p, 1e-9 * h)) {
                return Err(bad(format!(
                    "output.probes[{k}] = {p:?} m: not inside the region"
                )));
            }
        }
        let flat: Vec<f64> = pts.iter().flatten().copied().collect();
        let table = ShapeFunctions::evaluate(b.model.particles(), &flat, false)
            .map_err(|e| bad(format!("output.probes: {e}")))?;
        Ok(Some(Self {
            points: pts.clone(),
            table,
        }))
    }

    fn header(&self, out: &mut String) {
        let _ = writeln!(
            out,
            "# probes at reference positions (m): {}; u (m) at t, v (m/s) the leapfrog velocity at t - dt/2 (0 at t = 0)",
            self.points
                .iter()
                .map(|p| format!("[{:e}, {:e}]", p[0], p[1]))
                .collect::<Vec<_>>()
                .join(" ")
        );
        out.push_str("t_s");
        for k in 0..self.points.len() {
            let _ = write!(out, ",u_x_{k},u_y_{k},v_x_{k},v_y_{k}");
        }
        out.push('\n');
    }

    fn row(&self, out: &mut String, s: &ContinuumState, t: f64) {
        let u = interp(&self.table, &s.d);
        let v = interp(&self.table, &s.v_half);
        let _ = write!(out, "{t:e}");
        for k in 0..self.points.len() {
            let _ = write!(
                out,
                ",{:e},{:e},{:e},{:e}",
                u[2 * k],
                u[2 * k + 1],
                v[2 * k],
                v[2 * k + 1]
            );
        }
        out.push('\n');
    }
}

/// The forces the essential conditions put on the body, per `[[continuum.essential]]` set with
/// constraints (N/m: per unit thickness in plane strain), beside the set's prescribed displacement
/// ∫ v̄ dt (m; central difference: Σ Δt v̄(t_{n+½})): `reactions.csv` (one row per step: the punch's
/// force against its displacement on the hat) and `summary.json` `reactions`, with the momentum
/// ledger Σ_n Δt Σ_sets F against Σ_J M_J (v_J(end) − v_J(0)) (the internal forces sum to zero).
struct Reactions {
    /// (set index, name, the set's first constraint of x and of y).
    sets: Vec<(usize, String, [Option<usize>; 2])>,
    /// Per constraint of `bc`: its entry in `sets`.
    slot: Vec<usize>,
    /// Per set: force now, peak |force| (signed), prescribed displacement, per component.
    force: Vec<[f64; 2]>,
    peak: Vec<[f64; 2]>,
    disp: Vec<[f64; 2]>,
    /// Σ_n Δt Σ_constraints F per component (N·s/m), and the momentum at the start (kg/(m s)·m).
    impulse: [f64; 2],
    impulse_abs: [f64; 2],
    p0: [f64; 2],
    csv: String,
}

impl Reactions {
    fn new(sc: &Scene, b: &Built, s: &ContinuumState) -> Reactions {
        let mut sets: Vec<(usize, String, [Option<usize>; 2])> = Vec::new();
        for (c, (&si, con)) in b.bc_set.iter().zip(b.bc.constraints()).enumerate() {
            let k = con.dof % 2;
            match sets.iter_mut().find(|e| e.0 == si) {
                Some(e) => {
                    e.2[k].get_or_insert(c);
                }
                None => {
                    let mut first = [None, None];
                    first[k] = Some(c);
                    sets.push((si, sc.continuum.essential[si].name.clone(), first));
                }
            }
        }
        sets.sort_by_key(|e| e.0);
        let slot = b
            .bc_set
            .iter()
            .map(|si| sets.iter().position(|e| e.0 == *si).unwrap_or(0))
            .collect();
        let mut csv = String::from("t_s");
        for (_, name, _) in &sets {
            let _ = write!(
                csv,
                ",{name}_ux_m,{name}_uy_m,{name}_fx_n_per_m,{name}_fy_n_per_m"
            );
        }
        csv.push('\n');
        let n = sets.len();
        Reactions {
            sets,
            slot,
            force: vec![[0.0; 2]; n],
            peak: vec![[0.0; 2]; n],
            disp: vec![[0.0; 2]; n],
            impulse: [0.0; 2],
            impulse_abs: [0.0; 2],
            p0: momentum(b, &s.v_half),
            csv,
        }
    }

    /// The step from `t` (forces `f` of [`continuum::PlaneModel::step_reactions`]).
    fn add(&mut self, b: &Built, f: &[f64], t: f64, dt: f64) {
        if self.sets.is_empty() {
            return;
        }
        for x in &mut self.force {
            *x = [0.0; 2];
        }
        let cons = b.bc.constraints();
        for (c, &fc) in f.iter().enumerate() {
            let k = cons[c].dof % 2;
            self.force[self.slot[c]][k] += fc;
            self.impulse[k] += dt * fc;
            self.impulse_abs[k] += dt * fc.abs();
        }
        let _ = write!(self.csv, "{:e}", t + dt);
        for (j, (_, _, first)) in self.sets.iter().enumerate() {
            for k in 0..2 {
                if let Some(c) = first[k] {
                    self.disp[j][k] += dt * cons[c].velocity_at(t + 0.5 * dt);
                }
                if self.force[j][k].abs() > self.peak[j][k].abs() {
                    self.peak[j][k] = self.force[j][k];
                }
            }
            let (u, f) = (self.disp[j], self.force[j]);
            let _ = write!(self.csv, ",{:e},{:e},{:e},{:e}", u[0], u[1], f[0], f[1]);
        }
        self.csv.push('\n');
    }

    fn summary(&self, b: &Built, s: &ContinuumState) -> serde_json::Value {
        let p1 = momentum(b, &s.v_half);
        let err: Vec<f64> = (0..2)
            .map(|k| {
                let dp = p1[k] - self.p0[k];
                (dp - self.impulse[k]).abs() / self.impulse_abs[k].max(f64::MIN_POSITIVE)
            })
            .collect();
        let sets: serde_json::Map<String, serde_json::Value> = self
            .sets
            .iter()
            .enumerate()
            .map(|(j, (_, name, _))| {
                (
                    name.clone(),
                    serde_json::json!({
                        "peak_force_n_per_m": self.peak[j],
                        "final_force_n_per_m": self.force[j],
                        "displacement_m": self.disp[j],
                    }),
                )
            })
            .collect();
        serde_json::json!({
            "file": "reactions.csv",
            "sets": sets,
            "impulse_n_s_per_m": self.impulse,
            "momentum_change": [p1[0] - self.p0[0], p1[1] - self.p0[1]],
            "momentum_ledger_rel_error": err.iter().copied().fold(0.0, f64::max),
        })
    }
}

/// `output.pictures`: `DIR/<stem>_eps_p.png` and `DIR/<stem>_temperature.png`, the particles at their
/// deformed positions (mm) coloured by ε_p and by T (K) at time `t`; returns the file names.
fn pictures(
    b: &Built,
    s: &ContinuumState,
    out: &Path,
    stem: &str,
    what: &str,
    t: f64,
) -> Result<Vec<String>, RunError> {
    let m = &b.model;
    let p = m.particles();
    let u = interp(&b.at_particles, &s.d);
    let pts: Vec<(f64, f64)> = (0..p.len())
        .map(|i| {
            let q = p.position(i);
            (1e3 * (q[0] + u[2 * i]), 1e3 * (q[1] + u[2 * i + 1]))
        })
        .collect();
    let mut names = Vec::new();
    for (field, label, vals) in [
        ("eps_p", "plastic strain ε_p", m.at_particles(|s| s.eps_p)),
        (
            "temperature",
            "temperature T (K)",
            m.at_particles(|s| s.temperature),
        ),
    ] {
        let name = format!("{stem}_{field}.png");
        let title = format!("{label} {what}, t = {:.3} µs", t * 1e6);
        crate::plot::field_map(
            &out.join(&name),
            &title,
            ("x (mm)", "y (mm)"),
            &pts,
            &vals,
            label,
        )
        .map_err(failed)?;
        names.push(name);
    }
    Ok(names)
}

/// Σ_J M_J v_J per component (kg/(m s)·m = N·s/m per unit thickness).
fn momentum(b: &Built, v: &[f64]) -> [f64; 2] {
    let m = b.model.lumped_mass();
    let mut p = [0.0; 2];
    for (i, mi) in m.iter().enumerate() {
        p[0] += mi * v[2 * i];
        p[1] += mi * v[2 * i + 1];
    }
    p
}

fn run_plane(sc: &Scene, out: &Path) -> Result<(), RunError> {
    let t_wall = Instant::now();
    if !(sc.asb.start_indicator > 0.0 && sc.asb.start_indicator <= 1.0) {
        return Err(bad(format!(
            "asb.start_indicator must be in (0, 1], got {}",
            sc.asb.start_indicator
        )));
    }
    if !(sc.asb.eps_c > 0.0 && sc.asb.eps_c.is_finite()) {
        return Err(bad(format!(
            "asb.eps_c must be positive, got {}",
            sc.asb.eps_c
        )));
    }
    let mut b = build(sc)?;
    let n = b.model.particles().len();
    // Mechanical limit (on the constrained subspace), and the explicit conduction limit ρ₀ c h²/(4κ)
    // when conduction is on.
    let dt_crit = b.model.stable_dt(&b.bc).min(b.model.conduction_dt());
    let dt = match &sc.time.dt {
        toml::Value::String(s) if s == "auto" => {
            if !(sc.time.safety > 0.0 && sc.time.safety <= 1.0) {
                return Err(bad(format!(
                    "time.safety must be in (0, 1], got {}",
                    sc.time.safety
                )));
            }
            sc.time.safety * dt_crit
        }
        toml::Value::Float(v) if *v > 0.0 => *v,
        toml::Value::Integer(v) if *v > 0 => *v as f64,
        other => {
            return Err(bad(format!(
                "time.dt: expected a positive number of seconds or \"auto\", got {other}"
            )))
        }
    };
    if dt > dt_crit {
        return Err(bad(format!(
            "time.dt = {dt:e} s is above the stable limit {dt_crit:e} s (use dt = \"auto\" or ≤ {dt_crit:e})"
        )));
    }
    check_t_end_steps(sc.time.t_end, sc.time.steps, " s", false).map_err(bad)?;
    let steps = if sc.time.steps > 0 {
        sc.time.steps
    } else {
        steps_for(sc.time.t_end, dt)
    };
    let mut s = ContinuumState::at_rest(2 * n);
    for i in 0..n {
        s.v_half[2 * i] = sc.continuum.initial.velocity[0];
        s.v_half[2 * i + 1] = sc.continuum.initial.velocity[1];
    }
    b.bc.impose_velocity(&mut s.v_half, 0.0);
    let ke0 = b.model.kinetic_energy(&s.v_half);
    eprintln!(
        "continuum-run: {n} particles, {} integration points ({}), dt {dt:.4e} s (stable {dt_crit:.4e}), {steps} steps",
        b.model.n_points(),
        sc.continuum.quadrature.kind
    );
    let probes = Probes::new(sc, &b)?;
    let mut probe_rows = String::new();
    if let Some(pr) = &probes {
        pr.header(&mut probe_rows);
        pr.row(&mut probe_rows, &s, 0.0);
    }
    let every = sc.output.vtu_every;
    let mut files = Vec::new();
    let mut series: Vec<(f64, String)> = Vec::new();
    let mut flagged_history: Vec<(f64, usize)> = Vec::new();
    let mut onset: Option<(f64, [f64; 2])> = None;
    // The ASB indicator (`Asb::indicator`): the first time each level is reached, and where (the
    // reference position of the point with the largest indicator then).
    let t0 = sc.continuum.material.t_initial;
    let ind = &sc.asb;
    let mut levels: Vec<f64> = vec![0.25, 0.5, 0.75, 1.0];
    if !levels.contains(&ind.start_indicator) {
        levels.push(ind.start_indicator);
        levels.sort_by(f64::total_cmp);
    }
    let mut reached: Vec<Option<(f64, [f64; 2], f64)>> = vec![None; levels.len()];
    let mut t = 0.0;
    let progress = (steps / 10).max(1);
    // On a terminal a progress bar (steps, rate, ETA); otherwise a line every 10 %.
    let bar = {
        use std::io::IsTerminal;
        std::io::stderr()
            .is_terminal()
            .then(|| crate::progress_bar(steps))
    };
    let mut reactions = Reactions::new(sc, &b, &s);
    let mut pictures_written: Vec<String> = Vec::new();
    for k in 0..steps {
        let f = b
            .model
            .step_reactions(&mut s, dt, t, k, &b.bc)
            .map_err(|e| failed(format!("{e}")))?;
        reactions.add(&b, &f, t, dt);
        t = (k + 1) as f64 * dt;
        // ASB: first flagged integration point.
        let pts = &b.model.integration().quadrature.points;
        let nflag = b
            .model
            .states
            .iter()
            .filter(|p| p.eps_p >= sc.asb.eps_c && p.temperature >= sc.asb.t_c)
            .count();
        if onset.is_none() && nflag > 0 {
            if let Some(q) = b
                .model
                .states
                .iter()
                .position(|p| p.eps_p >= sc.asb.eps_c && p.temperature >= sc.asb.t_c)
            {
                onset = Some((t, [pts[2 * q], pts[2 * q + 1]]));
                if sc.output.pictures {
                    pictures_written.extend(pictures(&b, &s, out, "onset", "at the ASB onset", t)?);
                }
            }
        }
        if reached.iter().any(Option::is_none) {
            let (q, imax) = b
                .model
                .states
                .iter()
                .map(|p| ind.indicator(p.eps_p, p.temperature, t0))
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |m, (q, i)| if i > m.1 { (q, i) } else { m },
                );
            for (r, &l) in reached.iter_mut().zip(&levels) {
                if r.is_none() && imax >= l {
                    *r = Some((t, [pts[2 * q], pts[2 * q + 1]], imax));
                }
            }
        }
        let last = k + 1 == steps;
        if (every > 0 && (k + 1) % every == 0) || last {
            flagged_history.push((t, nflag));
            if sc.output.vtu {
                let name = format!("particles_{:06}.vtu", k + 1);
                if sc.output.vtu_binary {
                    let p = out.join(&name);
                    std::fs::write(&p, vtu_binary(&b, &s, &sc.asb, t0, t))
                        .map_err(|e| failed(format!("{}: {e}", p.display())))?;
                } else {
                    write(&out.join(&name), &vtu(&b, &s, &sc.asb, t0, t))?;
                }
                series.push((t, name.clone()));
                files.push(name);
                // The series so far (ParaView opens it while the run goes on), time values in s.
                write(&out.join("particles.pvd"), &crate::export::pvd(&series))?;
            }
        }
        if let Some(pr) = &probes {
            if (k + 1) % sc.output.probe_every == 0 || last {
                pr.row(&mut probe_rows, &s, t);
            }
        }
        if let Some(b) = &bar {
            b.set_position(k + 1);
            crate::progress_rate(b, k + 1, t_wall);
            b.set_message(format!("t = {t:.4e} s"));
        } else if (k + 1) % progress == 0 {
            eprintln!(
                "continuum-run: step {}/{steps}, t = {t:.4e} s, {:.1} s",
                k + 1,
                t_wall.elapsed().as_secs_f64()
            );
        }
    }
    if let Some(b) = bar {
        b.abandon();
    }
    // Velocity at t_n needs a_n: one more force evaluation without advancing is not taken; report
    // the half-step kinetic energy.
    let ke = b.model.kinetic_energy(&s.v_half);
    let work = b.model.stress_work();
    let maxf = |f: &dyn Fn(&continuum::PointState) -> f64| {
        b.model
            .states
            .iter()
            .map(f)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let finite = s.d.iter().chain(&s.v_half).all(|v| v.is_finite());
    let st: Vec<f64> = b
        .model
        .states
        .iter()
        .flat_map(|p| {
            [
                p.sigma[0],
                p.sigma[1],
                p.sigma[2],
                p.sigma[3],
                p.eps_p,
                p.temperature,
            ]
        })
        .collect();
    let tmax = maxf(&|p| p.temperature);
    let start = levels
        .iter()
        .position(|&l| l == ind.start_indicator)
        .and_then(|i| reached[i]);
    match start {
        Some((t_s, x_s, _)) => eprintln!(
            "continuum-run: ASB indicator reaches {} (md.start = \"auto\") at t = {t_s:.4e} s, reference position [{:.4e}, {:.4e}] m (md.placement = \"auto\")",
            ind.start_indicator, x_s[0], x_s[1]
        ),
        None => eprintln!(
            "continuum-run: the ASB indicator stays below {} by t = {t:.4e} s",
            ind.start_indicator
        ),
    }
    match onset {
        Some((t_on, x_on)) => eprintln!(
            "continuum-run: ASB onset at t = {t_on:.4e} s, reference position [{:.4e}, {:.4e}] m (ε_p ≥ {}, T ≥ {} K)",
            x_on[0], x_on[1], sc.asb.eps_c, sc.asb.t_c
        ),
        None => eprintln!(
            "continuum-run: no ASB onset by t = {t:.4e} s (no point with ε_p ≥ {} and T ≥ {} K)",
            sc.asb.eps_c, sc.asb.t_c
        ),
    }
    if probes.is_some() {
        write(&out.join("probes.csv"), &probe_rows)?;
    }
    if !reactions.sets.is_empty() {
        write(&out.join("reactions.csv"), &reactions.csv)?;
    }
    if sc.output.pictures {
        pictures_written.extend(pictures(&b, &s, out, "final", "at the end", t)?);
    }
    let mut summary = serde_json::json!({
        "kind": "plane",
        "particles": n,
        "integration_points": b.model.n_points(),
        "quadrature": sc.continuum.quadrature.kind,
        "steps": steps,
        "dt_s": dt,
        "dt_stable_s": dt_crit,
        "dt_fraction_of_stable": dt / dt_crit,
        "t_end_s": t,
        "area_m2": b.region.area(),
        "wall_s": t_wall.elapsed().as_secs_f64(),
        "finite": finite,
        "energy": {
            "kinetic_initial_j_per_m": ke0,
            "kinetic_final_half_step_j_per_m": ke,
            "stress_work_j_per_m": work,
        },
        "max_plastic_strain": maxf(&|p| p.eps_p),
        "max_temperature_k": tmax,
        "max_homologous_temperature": if let PlaneMaterial::JohnsonCook(j) = b.model.material() { j.jc.homologous(tmax) } else { 0.0 },
        "max_mises_pa": maxf(&|p| p.mises()),
        "max_displacement_m": s.d.iter().fold(0.0f64, |m, v| m.max(v.abs())),
        "asb": {
            "eps_c": sc.asb.eps_c,
            "t_c_k": sc.asb.t_c,
            "onset": onset.is_some(),
            "onset_time": onset.map(|o| o.0),
            "onset_position": onset.map(|o| o.1),
            "flagged_over_time": flagged_history,
            "indicator": {
                "t0_k": t0,
                "thermal_term": ind.t_c > t0,
                "start_indicator": ind.start_indicator,
                "start_time": start.map(|r| r.0),
                "start_position": start.map(|r| r.1),
                "levels": levels.iter().zip(&reached).map(|(l, r)| serde_json::json!({
                    "level": l,
                    "time": r.map(|r| r.0),
                    "position": r.map(|r| r.1),
                    "value": r.map(|r| r.2),
                })).collect::<Vec<_>>(),
                "max_final": b.model.states.iter().map(|p| ind.indicator(p.eps_p, p.temperature, t0)).fold(0.0, f64::max),
            },
        },
        "vtu": files,
        "state_hash": fnv(&[&s.d, &s.v_half, &st]),
    });
    if !reactions.sets.is_empty() {
        summary["reactions"] = reactions.summary(&b, &s);
    }
    summary["pictures"] = serde_json::json!(pictures_written);
    if let Some(c) = &b.crystal {
        summary["material"] = c.summary();
    }
    write(
        &out.join("summary.json"),
        &serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    if !finite {
        return Err(failed("continuum-run: non-finite fields at the end"));
    }
    Ok(())
}

/// Repeats of the stepping phase per (scheme, threads); the table quotes their median.
const BENCH_REPEATS: usize = 3;

/// One benchmark configuration after setup: the model, its initial state and the exact solution.
struct BenchCase {
    model: PlaneModel,
    states0: Vec<continuum::PointState>,
    s0: ContinuumState,
    dt: f64,
    steps: usize,
    /// Setup phases (s): particles + shape table + integration, model, stable dt, initial fit.
    phases: [f64; 4],
    /// Residual max |Σ_J N_J(x_I) d_J − g(x_I)| of the initial fit.
    fit_residual: f64,
}

/// The bench problem: a standing plane wave u_x = cos(kx) cos(ckt) in the strip [0, L] × [0, W] with
/// free edges (exact for ν = 0: σ_xx = 0 at x = 0, L since k = mπ/L), E = ρ = 1 (c = 1), h = 1.
struct BenchWave {
    l: f64,
    w: f64,
    k: f64,
    t_end: f64,
    jitter: f64,
}

impl BenchWave {
    fn new(target: usize, jitter: f64) -> Self {
        // rows ≈ √(target/10), columns = target/rows; wavelength ≈ 48 h (dispersion of the RK basis
        // small enough that the quadrature error shows on the jittered layout: at 12 h every scheme
        // errs by ~25 %); t = 2⅛ periods (cos ckt = 1/√2, where the error is first order in the phase
        // error).
        let rows = ((target as f64 / 10.0).sqrt()).round().max(6.0);
        let cols = (target as f64 / rows).round().max(24.0);
        let l = cols - 1.0;
        let m = (2.0 * l / 48.0).round().max(1.0);
        let k = m * std::f64::consts::PI / l;
        let period = 2.0 * std::f64::consts::PI / k;
        Self {
            l,
            w: rows - 1.0,
            k,
            t_end: 2.125 * period,
            jitter,
        }
    }

    fn g(&self, x: f64) -> f64 {
        (self.k * x).cos()
    }

    fn setup(&self, order: usize) -> Result<BenchCase, RunError> {
        let t0 = Instant::now();
        let h = 1.0;
        let region =
            Region::rectangle([0.0, 0.0], [self.l, self.w]).map_err(|e| bad(e.to_string()))?;
        let p = ParticleSet::on_region(
            &region,
            &Layout {
                spacing: h,
                support_factor: 2.0,
                jitter: self.jitter,
                seed: 7,
            },
        )
        .map_err(|e| bad(e.to_string()))?;
        let opts = ShapeOptions::default();
        let int = if order == 0 {
            scni(&p, &region, h, 4, &opts).map_err(|e| bad(e.to_string()))?
        } else {
            let q = GaussQuadrature::cells_2d(&region, h, order).map_err(|e| bad(e.to_string()))?;
            gauss(&p, q, &opts).map_err(|e| bad(e.to_string()))?
        };
        let t_shape = t0.elapsed().as_secs_f64();
        let mat = ElasticPlane::new(1.0, 0.0, false).map_err(|e| bad(e.to_string()))?;
        let mut m = PlaneModel::new(
            p.clone(),
            int,
            PlaneMaterial::Elastic(mat),
            1.0,
            h,
            None,
            0.0,
        )
        .map_err(|e| bad(e.to_string()))?;
        let t_model = t0.elapsed().as_secs_f64();
        let dt_crit = m.stable_dt(&Essential::none());
        let t_dt = t0.elapsed().as_secs_f64();
        let steps = (self.t_end / (0.5 * dt_crit)).ceil() as usize;
        let dt = self.t_end / steps as f64;
        // Initial coefficients fitted so that u_h(X_I) = g(X_I) at every particle (Richardson on
        // Λ_IJ = N_J(X_I); the RK basis does not interpolate, and d_I = g(X_I) alone would leave an
        // O(h²) error the same for every quadrature).
        let n = p.len();
        let lam = ShapeFunctions::evaluate(&p, &p.x, false).map_err(|e| bad(e.to_string()))?;
        let gx: Vec<f64> = (0..n).map(|i| self.g(p.position(i)[0])).collect();
        let mut dx = gx.clone();
        let mut res = f64::INFINITY;
        for _ in 0..400 {
            let mut r = vec![0.0; n];
            for (i, ri) in r.iter_mut().enumerate() {
                let u: f64 = lam
                    .row(i)
                    .map(|e| lam.value[e] * dx[lam.index[e] as usize])
                    .sum();
                *ri = gx[i] - u;
            }
            res = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if res < 1e-13 {
                break;
            }
            for i in 0..n {
                dx[i] += r[i];
            }
        }
        let mut s = ContinuumState::at_rest(2 * n);
        for i in 0..n {
            s.d[2 * i] = dx[i];
        }
        let mut a0 = vec![0.0; 2 * n];
        m.internal_force(&s.d, 0.0, 0, &mut a0)
            .map_err(|e| failed(e.to_string()))?;
        for k in 0..2 * n {
            s.v_half[k] = -0.5 * dt * a0[k] / m.lumped_mass()[k / 2];
        }
        let states0 = m.states.clone();
        let t_fit = t0.elapsed().as_secs_f64();
        Ok(BenchCase {
            model: m,
            states0,
            s0: s,
            dt,
            steps,
            phases: [t_shape, t_model - t_shape, t_dt - t_model, t_fit - t_dt],
            fit_residual: res,
        })
    }

    /// Steps `c` from its initial state; (stepping wall s, u error, σ_xx error):
    /// ‖u_h − u‖ / ‖u(0)‖ at the particles (lumped-mass weights, u_h(X_I) = Σ N_J(X_I) d_J) and
    /// ‖σ_xx,h − σ_xx‖ / ‖E k sin kx‖ at the integration points (quadrature weights).
    fn run(&self, c: &mut BenchCase, lam: &ShapeTable) -> Result<(f64, f64, f64), RunError> {
        let m = &mut c.model;
        m.states.clone_from(&c.states0);
        let mut s = c.s0.clone();
        let bc = Essential::none();
        let t1 = Instant::now();
        for k in 0..c.steps {
            m.step(&mut s, c.dt, k as f64 * c.dt, k as u64, &bc)
                .map_err(|e| failed(e.to_string()))?;
        }
        let wall = t1.elapsed().as_secs_f64();
        // σ at t_end: one more stress evaluation at d_N (no step taken).
        let mut f = vec![0.0; s.d.len()];
        m.internal_force(&s.d, 0.0, c.steps as u64, &mut f)
            .map_err(|e| failed(e.to_string()))?;
        let p = m.particles();
        let ct = (self.k * self.t_end).cos();
        let u = interp(lam, &s.d);
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..p.len() {
            let x = p.position(i)[0];
            let w = m.lumped_mass()[i];
            num += w * (u[2 * i] - self.g(x) * ct).powi(2);
            den += w * self.g(x).powi(2);
        }
        let eu = (num / den).sqrt();
        let q = &m.integration().quadrature;
        let (mut num, mut den) = (0.0, 0.0);
        for (qi, st) in m.states.iter().enumerate() {
            let x = q.points[2 * qi];
            let amp = -self.k * (self.k * x).sin();
            num += q.weights[qi] * (st.sigma[0] - amp * ct).powi(2);
            den += q.weights[qi] * amp * amp;
        }
        Ok((wall, eu, (num / den).sqrt()))
    }
}

/// `atp bench continuum [PARTICLES] [JITTER]`: speed against error on a 2D plane-strain standing plane
/// wave (ν = 0) on ~`target` particles: particle-steps/s and quadrature-point-steps/s for Gauss 2×2,
/// Gauss 4×4 and SCNI on 1 and 2 threads (median of [`BENCH_REPEATS`] runs of the stepping phase),
/// beside the displacement and stress errors each gives. Setup runs once per scheme (on 2 threads);
/// its phases are printed, the stable-dt Lanczos among them.
pub fn bench(target: usize, jitter: f64) -> Result<(), RunError> {
    let wv = BenchWave::new(target, jitter);
    println!(
        "atp bench continuum: standing wave u_x = cos(kx)cos(kt), E = ρ = 1, ν = 0, strip {} × {} (h = 1, jitter ±{jitter}h), k = {:.5} (λ = {:.3} h), t = {:.3} (2⅛ periods), dt = ½ dt_crit, median of {BENCH_REPEATS} stepping runs",
        wv.l, wv.w, wv.k, 2.0 * std::f64::consts::PI / wv.k, wv.t_end
    );
    let mut rows = Vec::new();
    for (name, order) in [("gauss 2x2", 2usize), ("gauss 4x4", 4), ("scni", 0)] {
        let mut c = continuum::with_threads(2, || wv.setup(order)).map_err(failed)??;
        let [a, b, d, f] = c.phases;
        println!(
            "  {name}: setup {:.2} s = particles + shape table/integration {a:.2} s, model {b:.2} s, stable dt (Lanczos) {d:.2} s{}, initial fit {f:.2} s (residual {:.1e})",
            a + b + d + f,
            if d > 0.5 * (a + b + d + f) { " ← dominates setup" } else { "" },
            c.fit_residual
        );
        let lam = ShapeFunctions::evaluate(c.model.particles(), &c.model.particles().x, false)
            .map_err(|e| bad(e.to_string()))?;
        for threads in [1usize, 2] {
            let mut walls = Vec::new();
            let mut errs = Vec::new();
            for _ in 0..BENCH_REPEATS {
                let r =
                    continuum::with_threads(threads, || wv.run(&mut c, &lam)).map_err(failed)??;
                walls.push(r.0);
                errs.push((r.1, r.2));
            }
            if errs.windows(2).any(|w| w[0] != w[1]) {
                return Err(failed(format!(
                    "bench continuum: {name} on {threads} threads is not reproducible: {errs:?}"
                )));
            }
            walls.sort_by(f64::total_cmp);
            let wall = walls[walls.len() / 2];
            rows.push((
                name,
                threads,
                c.model.particles().len(),
                c.model.n_points(),
                c.steps,
                wall,
                errs[0],
            ));
        }
    }
    println!(
        "{:<10} {:>7} {:>10} {:>10} {:>6} {:>14} {:>15} {:>11} {:>11} {:>9}",
        "scheme",
        "threads",
        "particles",
        "int. pts",
        "steps",
        "particle-st/s",
        "qpoint-steps/s",
        "u L2 err",
        "σxx L2 err",
        "step s"
    );
    for (name, threads, n, nq, steps, wall, (eu, es)) in rows {
        println!(
            "{:<10} {:>7} {:>10} {:>10} {:>6} {:>14.3e} {:>15.3e} {:>11.3e} {:>11.3e} {:>9.3}",
            name,
            threads,
            n,
            nq,
            steps,
            (n * steps) as f64 / wall,
            (nq * steps) as f64 / wall,
            eu,
            es,
            wall
        );
    }
    Ok(())
}

/// `atp continuum-run SCENE.toml [--out DIR] [--set k=v ...]` (default out dir `out/continuum`).
pub fn cli(positional: &[String], out: Option<&str>, sets: &[String]) -> Result<(), RunError> {
    let [scene] = positional else {
        return Err(bad(
            "usage: atp continuum-run SCENE.toml [--out DIR] [--set key=value ...]",
        ));
    };
    run(scene, sets, Path::new(out.unwrap_or("out/continuum")))
}

/// `atp bench continuum [PARTICLES] [JITTER]` (defaults 100 000 and 0.2: interior particles moved by
/// up to ±0.2 h per axis).
pub fn bench_cli(args: &[String]) -> Result<(), RunError> {
    let jitter = match args.get(1) {
        None => 0.2,
        Some(s) => s
            .parse::<f64>()
            .ok()
            .filter(|j| (0.0..0.5).contains(j))
            .ok_or_else(|| {
                bad(format!(
                    "atp bench continuum: JITTER `{s}` must be a number in [0, 0.5)"
                ))
            })?,
    };
    let target = match args.first() {
        None => 100_000,
        Some(s) => s
            .parse::<usize>()
            .ok()
            .filter(|&n| n >= 1000)
            .ok_or_else(|| {
                bad(format!(
                    "atp bench continuum: PARTICLES `{s}` must be an integer ≥ 1000"
                ))
            })?,
    };
    bench(target, jitter)
}

/// Dotted paths of the leaf keys of a scene table: entries of an array of tables as `path[].key`
/// (and the array itself as `path`), any other array (empty ones included) as one leaf.
#[cfg(test)]
pub(crate) fn leaf_keys(
    t: &toml::Table,
    prefix: &str,
    out: &mut std::collections::BTreeSet<String>,
) {
    for (k, v) in t {
        let p = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(sub) => leaf_keys(sub, &p, out),
            toml::Value::Array(a) if !a.is_empty() && a.iter().all(toml::Value::is_table) => {
                out.insert(p.clone());
                for e in a {
                    if let toml::Value::Table(sub) = e {
                        leaf_keys(sub, &format!("{p}[]"), out);
                    }
                }
            }
            _ => {
                out.insert(p);
            }
        }
    }
}

/// Test helper of the scene modules: the keys of a KEY_DOCS table, each once, each with a unit and a doc.
#[cfg(test)]
pub(crate) fn docs_set(docs: &[(&str, &str, &str)]) -> std::collections::BTreeSet<String> {
    let set: std::collections::BTreeSet<String> = docs.iter().map(|e| e.0.to_string()).collect();
    assert_eq!(set.len(), docs.len(), "duplicate KEY_DOCS entries");
    for (k, unit, doc) in docs {
        assert!(!unit.is_empty() && !doc.is_empty(), "{k}: unit and doc");
    }
    set
}

/// Test helper of the scene modules: every leaf key of every shipped scene has a KEY_DOCS entry, no
/// shipped scene is in the layout before issue 10 (`migrates` says whether the migration path would
/// change a table), and each loads (`loads`); the keys seen are added to `seen`.
#[cfg(test)]
pub(crate) fn check_shipped(
    docs: &std::collections::BTreeSet<String>,
    shipped: &[String],
    seen: &mut std::collections::BTreeSet<String>,
    migrates: &dyn Fn(&mut toml::Table, &str) -> bool,
    loads: &dyn Fn(&str) -> Result<(), String>,
) {
    for path in shipped {
        let (_, mut t) = parse_file(path).expect("parse");
        let mut keys = std::collections::BTreeSet::new();
        leaf_keys(&t, "", &mut keys);
        for k in &keys {
            assert!(docs.contains(k), "{path}: key `{k}` has no KEY_DOCS entry");
        }
        assert!(
            !migrates(&mut t, path),
            "{path} uses the pre-issue-10 layout"
        );
        loads(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        seen.extend(keys);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    fn root() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    /// The shipped continuum-run scenes.
    fn shipped() -> Vec<String> {
        let mut v = vec![root().join("scenes/simple_shear.toml")];
        for e in std::fs::read_dir(root().join("scenes/continuum")).expect("scenes/continuum") {
            let p = e.expect("entry").path();
            if p.extension().is_some_and(|x| x == "toml") {
                v.push(p);
            }
        }
        v.sort();
        v.into_iter().map(|p| p.display().to_string()).collect()
    }

    fn to_table(s: &Scene) -> toml::Table {
        match toml::Value::try_from(s).expect("serialise") {
            toml::Value::Table(t) => t,
            _ => unreachable!(),
        }
    }

    /// Every leaf key of the default scene, of a scene with one refine zone and one essential
    /// condition, and of every shipped scene has a KEY_DOCS entry; every entry is such a key.
    #[test]
    fn continuum_run_key_docs_cover_every_key_of_the_default_and_shipped_scenes() {
        let docs = docs_set(KEY_DOCS);
        let mut full = Scene::default();
        full.continuum.particles.refine.push(Refine::default());
        full.continuum.essential.push(EssentialBc::default());
        let mut seen = BTreeSet::new();
        for t in [to_table(&Scene::default()), to_table(&full)] {
            let mut keys = BTreeSet::new();
            leaf_keys(&t, "", &mut keys);
            for k in &keys {
                assert!(
                    docs.contains(k),
                    "default scene key `{k}` has no KEY_DOCS entry"
                );
            }
            seen.extend(keys);
        }
        check_shipped(
            &docs,
            &shipped(),
            &mut seen,
            &|t, p| migrate(t, p).ok().flatten().is_some(),
            &|p| load(p, &[]).map(|_| ()).map_err(|e| e.0),
        );
        let stale: Vec<&String> = docs.difference(&seen).collect();
        assert!(stale.is_empty(), "KEY_DOCS entries for no key: {stale:?}");
    }

    /// The pre-issue-10 hat scene (as at 1d231e2) migrates to exactly the shipped one.
    #[test]
    fn continuum_run_old_layout_migrates_to_the_shipped_hat() {
        let old = r#"kind = "plane"
[geometry]
outer = [[0.0, 0.0], [3.2e-3, 0.0], [3.2e-3, 1.0e-3], [5.0e-3, 1.0e-3], [5.0e-3, 5.0e-3],
         [3.0e-3, 5.0e-3], [3.0e-3, 2.0e-3], [0.0, 2.0e-3], [0.0, 0.0]]
[particles]
spacing = 1e-4
support_factor = 2.0
[[particles.refine]]
min = [2.6e-3, 0.6e-3]
max = [3.6e-3, 2.4e-3]
spacing = 5e-5
[quadrature]
kind = "scni"
[material]
kind = "johnson_cook"
[viscosity]
enabled = true
[time]
dt = "auto"
safety = 0.5
t_end = 8e-6
[[boundary]]
name = "base"
from = [0.0, 0.0]
to = [3.2e-3, 0.0]
kind = "fixed"
[[boundary]]
name = "axis"
from = [5.0e-3, 1.0e-3]
to = [5.0e-3, 5.0e-3]
kind = "symmetry_x"
[[boundary]]
name = "punch"
from = [3.0e-3, 5.0e-3]
to = [5.0e-3, 5.0e-3]
kind = "velocity"
velocity = [0.0, -50.0]
ramp = 1e-6
[asb]
eps_c = 0.3
t_c = 600.0
[output]
vtu_every = 500
"#;
        let mut t: toml::Table = old.parse().expect("old hat");
        let note = migrate(&mut t, "hat.toml").ok().flatten().expect("a note");
        assert!(note.contains("`kind` is now `continuum.model`"), "{note}");
        assert!(
            note.contains("`[[boundary]]` is `[[continuum.essential]]`"),
            "{note}"
        );
        settle_t_end_steps(&mut t, &[]);
        let migrated: Scene = from_table(t, "hat.toml", old).expect("migrated hat");
        let path = root()
            .join("scenes/continuum/hat.toml")
            .display()
            .to_string();
        let shipped = load(&path, &[]).unwrap_or_else(|e| panic!("{}", e.0));
        assert_eq!(to_table(&migrated), to_table(&shipped));
    }

    #[test]
    fn continuum_run_steps_and_t_end() {
        assert_eq!(steps_for(0.5, 0.005), 100);
        assert_eq!(steps_for(1e-6, 3e-7), 4);
        assert_eq!(steps_for(2e-5, 2e-5 / 7.0), 7);
        let mut t: toml::Table = "[time]\nt_end = 1e-6\n".parse().expect("toml");
        settle_t_end_steps(&mut t, &["time.steps=5".to_string()]);
        assert_eq!(t["time"]["t_end"].as_float(), Some(0.0));
        let mut t: toml::Table = "[time]\nsteps = 5\n".parse().expect("toml");
        settle_t_end_steps(&mut t, &[]);
        assert_eq!(t["time"]["t_end"].as_float(), Some(0.0));
        assert!(check_t_end_steps(1e-6, 5, " s", false).is_err());
        assert!(check_t_end_steps(0.0, 0, " s", false).is_err());
        assert!(check_t_end_steps(0.0, 0, "", true).is_ok());
    }

    /// `kind = "cauchy_born"`: for a small uniform strain the law's Cauchy stress is C·ε, with C the
    /// 6×6 of `atomistic::elastic` (computed here independently: setfl, zero-pressure a, rotation to
    /// the Miller axes) × 1e9 — rows σ_xx, σ_yy, σ_zz, σ_xy of C·(ε_xx, ε_yy, 0, 0, 0, γ_xy); the
    /// density is the file's mass per atomic volume in kg/m³. Small strain (ε ~ 1e-3, the law is
    /// linear): to 1e-12 of the largest stress; St. Venant–Kirchhoff at ε ~ 1e-6: to 1e-5 (its
    /// difference is O(ε)). Bcc Fe (eam/fs)
    /// in three orientations and fcc Cu (eam/alloy).
    #[test]
    fn cauchy_born_material_stress_is_c_times_strain() {
        let pot = "/usr/share/lammps/potentials";
        let cases = [
            (
                "Fe_mm.eam.fs",
                "eam/fs",
                "Fe",
                "bcc",
                2.8,
                [1, 0, 0],
                [0, 1, 0],
                false,
            ),
            (
                "Fe_mm.eam.fs",
                "eam/fs",
                "Fe",
                "bcc",
                2.8,
                [1, -1, 0],
                [1, 1, 0],
                false,
            ),
            (
                "Fe_mm.eam.fs",
                "eam/fs",
                "Fe",
                "bcc",
                2.8,
                [1, 1, 1],
                [1, -1, 0],
                false,
            ),
            (
                "Fe_mm.eam.fs",
                "eam/fs",
                "Fe",
                "bcc",
                2.8,
                [1, 1, 1],
                [1, -1, 0],
                true,
            ),
            (
                "Cu_mishin1.eam.alloy",
                "eam/alloy",
                "Cu",
                "fcc",
                3.7,
                [1, 1, 2],
                [-1, 1, 0],
                false,
            ),
        ];
        for (file, style, el, lat, guess, x, y, finite) in cases {
            let m = Material {
                kind: "cauchy_born".into(),
                potential: file.into(),
                style: style.into(),
                element: el.into(),
                lattice: lat.into(),
                orientation_x: x,
                orientation_y: y,
                finite_strain: finite,
                ..Material::default()
            };
            let got = plane_material(&m, Path::new(".")).unwrap_or_else(|e| panic!("{}", e.0));
            // Independent: straight from atomistic.
            let eam = Eam::setfl(
                &Path::new(pot).join(file),
                if style == "eam/fs" {
                    EamStyle::Fs
                } else {
                    EamStyle::Alloy
                },
                &[el.to_string()],
            )
            .expect("potential");
            let lattice = if lat == "bcc" {
                CubicLattice::Bcc
            } else {
                CubicLattice::Fcc
            };
            let xt = EamCrystal::new(&eam, lattice, 0).expect("crystal");
            let a = xt.equilibrium(guess).expect("a0").a;
            let z = cross_i(x, y);
            let c6 = xt
                .elastic_constants(a)
                .expect("C")
                .oriented(x, y, z)
                .expect("orientation")
                .c;
            let atoms = if lat == "bcc" { 2.0 } else { 4.0 };
            let rho = eam.masses[0] / (a * a * a / atoms) * 1660.5390666;
            assert!(
                (got.density - rho).abs() <= 1e-12 * rho,
                "{file}: ρ {} vs {rho}",
                got.density
            );
            let cr = got.crystal.as_ref().expect("crystal block");
            assert!((cr.a - a).abs() <= 1e-12 * a, "{file}: a {} vs {a}", cr.a);
            // The small-strain law is linear: a strain of 1e-3 keeps the round-off of F − I at
            // ~1e-13; St. Venant–Kirchhoff differs from C·ε by O(ε): 1e-6.
            let eps = if finite { 1e-6 } else { 1e-3 };
            let (exx, eyy, gxy) = (0.9 * eps, -0.55 * eps, 0.7 * eps);
            let f = [1.0 + exx, 0.5 * gxy, 0.5 * gxy, 1.0 + eyy];
            let mut st = continuum::PointState::reference(300.0);
            got.material.update(&mut st, &f, 1e-9);
            let e6 = [exx, eyy, 0.0, 0.0, 0.0, gxy];
            let want: Vec<f64> = [0usize, 1, 2, 5]
                .iter()
                .map(|&v| (0..6).map(|d| c6[v][d] * e6[d]).sum::<f64>() * 1e9)
                .collect();
            let big = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let tol = if finite { 1e-5 } else { 1e-12 };
            for k in 0..4 {
                let err = (st.sigma[k] - want[k]).abs() / big;
                println!(
                    "{file} x={x:?} y={y:?} finite={finite}: σ[{k}] {:.9e} Pa, C·ε {:.9e} Pa, rel {err:.1e}",
                    st.sigma[k], want[k]
                );
                assert!(
                    err <= tol,
                    "{file} x={x:?} y={y:?}: σ[{k}] rel {err:e} > {tol:e}"
                );
            }
            // Elastic only: temperature carried, no plastic strain.
            assert_eq!((st.temperature, st.eps_p), (300.0, 0.0));
        }
        // The [110] longitudinal speed of Fe with x = [1-10]: √((C11 + C12 + 2 C44) / 2ρ).
        let m = Material {
            kind: "cauchy_born".into(),
            orientation_x: [1, -1, 0],
            orientation_y: [1, 1, 0],
            ..Material::default()
        };
        let cr = plane_material(&m, Path::new("."))
            .unwrap_or_else(|e| panic!("{}", e.0))
            .crystal
            .expect("crystal");
        let [c11, c12, c44] = cr.cubic_gpa;
        let c110 = ((c11 + c12 + 2.0 * c44) * 0.5e9 / cr.density).sqrt();
        for s in [cr.speeds[0].0, cr.speeds[1].0, cr.max_speed] {
            assert!((s - c110).abs() <= 1e-9 * c110, "{s} vs {c110}");
        }
    }

    /// `resolved`: every key of the scene, and the defaults without the required `units`.
    #[test]
    fn continuum_run_resolved_fills_every_key() {
        let path = root()
            .join("scenes/continuum/hat.toml")
            .display()
            .to_string();
        let (r, d) =
            resolved(&path, &["time.t_end=1e-6".into()]).unwrap_or_else(|e| panic!("{}", e.0));
        let (mut kr, mut kd) = (BTreeSet::new(), BTreeSet::new());
        leaf_keys(&r, "", &mut kr);
        leaf_keys(&d, "", &mut kd);
        assert!(
            kd.iter().all(|k| kr.contains(k)),
            "{:?}",
            kd.difference(&kr).collect::<Vec<_>>()
        );
        assert_eq!(r["time"]["t_end"].as_float(), Some(1e-6));
        assert_eq!(r["continuum"]["material"]["a"].as_float(), Some(792e6));
        assert!(!d.contains_key("units") && r.contains_key("units"));
    }
}
