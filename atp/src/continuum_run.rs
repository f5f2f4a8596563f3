//! `atp continuum-run SCENE.toml [--out DIR] [--set k=v ...]`: a continuum-only scene (no MD, no bridge),
//! and `atp bench continuum` (speed against error on a 2D plane wave).
//!
//! Units: SI throughout (m, s, kg, K, Pa). Every key has a default; unknown keys are errors.

use continuum::integrate::ContinuumState;
use continuum::material2d::{adiabatic_jc_peak, simple_shear};
use continuum::scni::{gauss, scni, Integration};
use continuum::{
    BulkViscosity, Constraint, ElasticPlane, Eos, Essential, EssentialMethod, GaussQuadrature,
    JohnsonCook, JohnsonCookPlane, Layout, MieGruneisen, ParticleSet, PlaneMaterial, PlaneModel,
    RefineZone, Region, ShapeError, ShapeFunctions, ShapeOptions, ShapeTable,
};
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// Error: message and exit code (2 = bad input, 1 = the run failed).
pub struct RunError(pub String, pub u8);

fn bad(s: impl Into<String>) -> RunError {
    RunError(s.into(), 2)
}
fn failed(s: impl Into<String>) -> RunError {
    RunError(s.into(), 1)
}

/// A continuum-only scene.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// `"plane"` (2D plane-strain particle solid) or `"simple_shear"` (one material point in
    /// homogeneous adiabatic simple shear, through the solver's constitutive update). Default `plane`.
    pub kind: String,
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
    /// Time stepping.
    pub time: Time,
    /// Initial conditions.
    pub initial: Initial,
    /// Boundary sets and their conditions.
    pub boundary: Vec<Boundary>,
    /// How `fixed`, `symmetry_*` and `velocity` boundaries are imposed with the non-interpolating RK
    /// basis: `"transformation"` (mixed transformation method, Chen & Wang 2000: the prescribed
    /// velocity holds at the boundary particles' positions, Σ_J N_J(x_I) v_J = v̄_I, for any data) or
    /// `"coefficient"` (on the particles' coefficients, v_I = v̄_I: exact for constant/linear data only).
    /// Default `transformation`.
    pub boundary_method: String,
    /// ASB mixture criterion.
    pub asb: Asb,
    /// Output.
    pub output: Output,
    /// `kind = "simple_shear"` only.
    pub simple_shear: SimpleShear,
}

/// `[geometry]`: a polygon with holes; every ring closed (last vertex = first), vertices in m.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Geometry {
    /// Outer ring (m). Default: the square [0, 0.01]².
    pub outer: Vec<[f64; 2]>,
    /// Holes (m). Default none.
    pub holes: Vec<Vec<[f64; 2]>>,
}

/// `[particles]`.
#[derive(Debug, Clone, Deserialize)]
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
    /// Refined zones (`[[particles.refine]]`), graded spacing. Default none.
    pub refine: Vec<Refine>,
}

/// `[[particles.refine]]`: the rectangle [`min`, `max`] filled with its own grid of `spacing`, anchored at
/// `min` (extent a whole number of spacings); support = `support_factor` × this spacing. Later zones take
/// precedence where zones overlap. With zones, SCNI sub-cells and Gauss cells are sized from the finest
/// spacing h_min (`subcells`, `cell_factor` apply to h_min), and so are the bulk-viscosity length and the
/// conduction step bound. Each zone must lie inside the region's bounding box and hold a particle.
#[derive(Debug, Clone, Deserialize)]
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

/// `[quadrature]`.
#[derive(Debug, Clone, Deserialize)]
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

/// `[material]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// `"elastic"` or `"johnson_cook"`. Default elastic.
    pub kind: String,
    /// Reference density ρ₀ (kg/m³). Default 7830.
    pub density: f64,
    /// Young's modulus E (Pa). Default 208e9.
    pub youngs: f64,
    /// Poisson's ratio ν. Default 0.3.
    pub poisson: f64,
    /// Elastic only: St. Venant–Kirchhoff (true) or small strain (false). Default false.
    pub finite_strain: bool,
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
    /// Mie–Grüneisen C₀ (m/s). No default (required with `eos = "mie_gruneisen"`).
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

/// `[viscosity]`: q = ρ ℓ (c_q ℓ (tr D)² − c_l c tr D) in compression, ℓ = h.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Viscosity {
    /// On/off. Default false.
    pub enabled: bool,
    /// c_q. Default 1.5.
    pub quadratic: f64,
    /// c_l. Default 0.06.
    pub linear: f64,
}

/// `[time]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Time {
    /// Δt (s) or `"auto"` (= safety × Δt_crit). Default "auto".
    pub dt: toml::Value,
    /// Fraction of the stable limit used by `dt = "auto"`. Default 0.5.
    pub safety: f64,
    /// End time (s). Default 1e-6.
    pub t_end: f64,
}

/// `[initial]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// Uniform initial velocity (m/s). Default [0, 0].
    pub velocity: [f64; 2],
}

/// `[[boundary]]`: the particles within `tol`·h of the segment `from`–`to`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Boundary {
    /// Name (in errors). Default "boundary".
    pub name: String,
    /// Segment start (m).
    pub from: [f64; 2],
    /// Segment end (m).
    pub to: [f64; 2],
    /// `"free"` (traction free), `"fixed"`, `"symmetry_x"` (u_x = 0), `"symmetry_y"` (u_y = 0),
    /// `"velocity"` (prescribed `velocity`, ramped over `ramp`). Default free.
    pub kind: String,
    /// Prescribed velocity (m/s), `kind = "velocity"`. Default [0, 0].
    pub velocity: [f64; 2],
    /// Ramp time (s); 0 = at once. Default 0.
    pub ramp: f64,
    /// Selection distance / `particles.spacing` (the base h). Default 0.01.
    pub tol: f64,
}

/// `[asb]`: a point is in a band when ε_p ≥ eps_c and T ≥ t_c.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Asb {
    /// ε_c. Default 0.3.
    pub eps_c: f64,
    /// T_c (K). Default 600.
    pub t_c: f64,
}

/// `[output]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Write a VTU file every N steps (and the last); 0 = only the last. Default 0.
    pub vtu_every: u64,
    /// Whether to write VTU files at all. Default true.
    pub vtu: bool,
}

/// `[simple_shear]`.
#[derive(Debug, Clone, Deserialize)]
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
            kind: "plane".into(),
            geometry: Geometry::default(),
            particles: Particles::default(),
            quadrature: Quad::default(),
            material: Material::default(),
            viscosity: Viscosity::default(),
            time: Time::default(),
            initial: Initial::default(),
            boundary: Vec::new(),
            boundary_method: "transformation".into(),
            asb: Asb::default(),
            output: Output::default(),
            simple_shear: SimpleShear::default(),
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
impl Default for Boundary {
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
        }
    }
}
impl Default for Output {
    fn default() -> Self {
        Self {
            vtu_every: 0,
            vtu: true,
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

/// Loads a scene with `--set` overrides; errors name the key (and line for the file's own keys).
pub fn load(path: &str, sets: &[String]) -> Result<Scene, RunError> {
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("{path}: {e}")))?;
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
        let msg = e.message().replace('\n', " ");
        match line {
            Some(l) => bad(format!("{path}:{l}: {msg}")),
            None => bad(format!("{path}: {msg}")),
        }
    })?;
    for s in sets {
        crate::scene::apply_set(&mut table, s).map_err(|e| bad(e.0))?;
    }
    serde_path_to_error::deserialize::<_, Scene>(toml::Value::Table(table)).map_err(|e| {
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
            Some(l) => bad(format!("{path}:{}: key `{key}`: {msg}", l + 1)),
            None => bad(format!("{path}: key `{key}`: {msg}")),
        }
    })
}

fn plane_material(m: &Material) -> Result<PlaneMaterial, RunError> {
    if !(m.density.is_finite() && m.density > 0.0) {
        return Err(bad(format!(
            "material.density must be positive, got {} kg/m³",
            m.density
        )));
    }
    let e = |x: continuum::Material2dError| bad(format!("{x}"));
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
                "material.eos `{k}`: expected `linear` or `mie_gruneisen`"
            )))
        }
    };
    if eos != Eos::Linear && m.kind != "johnson_cook" {
        return Err(bad(
            "material.eos = \"mie_gruneisen\" needs material.kind = \"johnson_cook\"".to_string(),
        ));
    }
    match m.kind.as_str() {
        "elastic" => Ok(PlaneMaterial::Elastic(
            ElasticPlane::new(m.youngs, m.poisson, m.finite_strain).map_err(e)?,
        )),
        "johnson_cook" => Ok(PlaneMaterial::JohnsonCook(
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
        )),
        k => Err(bad(format!(
            "material.kind `{k}`: expected `elastic` or `johnson_cook`"
        ))),
    }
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
    match sc.kind.as_str() {
        "simple_shear" => run_simple_shear(&sc, out),
        "plane" => run_plane(&sc, out),
        k => Err(bad(format!(
            "{path}: key `kind`: `{k}`: expected `plane` or `simple_shear`"
        ))),
    }
}

fn run_simple_shear(sc: &Scene, out: &Path) -> Result<(), RunError> {
    let PlaneMaterial::JohnsonCook(m) = plane_material(&sc.material)? else {
        return Err(bad(
            "simple_shear needs material.kind = \"johnson_cook\"".to_string()
        ));
    };
    let ss = &sc.simple_shear;
    if !(ss.rate.is_finite() && ss.rate > 0.0 && ss.gamma_end > 0.0 && ss.steps >= 3) {
        return Err(bad(
            "simple_shear: rate and gamma_end must be positive and steps ≥ 3",
        ));
    }
    let t0 = Instant::now();
    let h = simple_shear(&m, ss.rate, ss.gamma_end, ss.steps, sc.material.t_initial);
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
}

/// The finest particle spacing: `particles.spacing` or the smallest `particles.refine[].spacing` (m).
fn finest_spacing(sc: &Scene) -> f64 {
    sc.particles
        .refine
        .iter()
        .map(|z| z.spacing)
        .filter(|s| s.is_finite() && *s > 0.0)
        .fold(sc.particles.spacing, f64::min)
}

fn build_integration(
    sc: &Scene,
    p: &ParticleSet,
    region: &Region,
) -> Result<Integration, RunError> {
    let h = finest_spacing(sc);
    let opts = ShapeOptions::default();
    let shape_err = |e: ShapeError| bad(format!("{e}"));
    match sc.quadrature.kind.as_str() {
        "scni" => {
            scni(p, region, h, sc.quadrature.subcells, &opts).map_err(|e| bad(format!("{e}")))
        }
        "gauss" => {
            let q = GaussQuadrature::cells_2d(
                region,
                sc.quadrature.cell_factor * h,
                sc.quadrature.order,
            )
            .map_err(|e| bad(format!("quadrature: {e}")))?;
            gauss(p, q, &opts).map_err(shape_err)
        }
        k => Err(bad(format!(
            "quadrature.kind `{k}`: expected `scni` or `gauss`"
        ))),
    }
}

/// Builds particles, integration, model and constraints; every failure is one line.
pub fn build(sc: &Scene) -> Result<Built, RunError> {
    let region = Region::new(sc.geometry.outer.clone(), sc.geometry.holes.clone())
        .map_err(|e| bad(format!("geometry: {e}")))?;
    let material = plane_material(&sc.material)?;
    let h = sc.particles.spacing;
    let zones: Vec<RefineZone> = sc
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
            support_factor: sc.particles.support_factor,
            jitter: sc.particles.jitter,
            seed: sc.particles.seed,
        },
        &zones,
    )
    .map_err(|e| match e {
        e @ continuum::GeometryError::Refine { .. } => bad(format!("particles.refine: {e}")),
        e => bad(format!("{e}")),
    })?;
    // Moment matrices at the particles first: a support too small is named by its particle.
    let at_particles = ShapeFunctions::evaluate(&p, &p.x, false).map_err(|e| match e {
        ShapeError::IllConditioned {
            point,
            position,
            rcond,
        } => bad(format!(
            "particles.support_factor = {}: RK moment matrix singular at particle {point} {position:?} (rcond {rcond:.2e}): too few neighbours in its support, raise support_factor",
            sc.particles.support_factor
        )),
        e => bad(format!("{e}")),
    })?;
    let mut constraints = Vec::new();
    for b in &sc.boundary {
        let set = p
            .boundary_set(&b.name, b.from, b.to, b.tol * h)
            .map_err(|e| bad(format!("{e}")))?;
        let comps: &[(usize, f64)] = match b.kind.as_str() {
            "free" => &[],
            "fixed" => &[(0, 0.0), (1, 0.0)],
            "symmetry_x" => &[(0, 0.0)],
            "symmetry_y" => &[(1, 0.0)],
            "velocity" => &[(0, b.velocity[0]), (1, b.velocity[1])],
            k => {
                return Err(bad(format!(
                "boundary `{}`: kind `{k}`: expected free, fixed, symmetry_x, symmetry_y or velocity",
                b.name
            )))
            }
        };
        for &i in &set {
            for &(k, v) in comps {
                constraints.push(Constraint {
                    dof: 2 * i + k,
                    velocity: v,
                    ramp: b.ramp,
                });
            }
        }
    }
    let integration = build_integration(sc, &p, &region)?;
    let viscosity = sc.viscosity.enabled.then_some(BulkViscosity {
        quadratic: sc.viscosity.quadratic,
        linear: sc.viscosity.linear,
    });
    let mut model = PlaneModel::new(
        p,
        integration,
        material,
        sc.material.density,
        finest_spacing(sc),
        viscosity,
        sc.material.t_initial,
    )
    .map_err(|e| bad(format!("{e}")))?;
    if sc.material.conductivity != 0.0 {
        if sc.material.kind != "johnson_cook" {
            return Err(bad(
                "material.conductivity needs material.kind = \"johnson_cook\" (temperature)",
            ));
        }
        model
            .set_conduction(sc.material.conductivity, sc.material.heat_capacity)
            .map_err(|e| bad(format!("{e}")))?;
    }
    let method = match sc.boundary_method.as_str() {
        "transformation" => EssentialMethod::Transformation,
        "coefficient" => EssentialMethod::Coefficient,
        k => {
            return Err(bad(format!(
                "boundary_method `{k}`: expected `transformation` or `coefficient`"
            )))
        }
    };
    let bc = Essential::new(&model, &constraints, method).map_err(|e| bad(format!("{e}")))?;
    Ok(Built {
        model,
        at_particles,
        bc,
        region,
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

/// ASCII XML VTU of VTK_VERTEX cells at the current particle positions.
fn vtu(b: &Built, s: &ContinuumState, asb: &Asb, time: f64) -> String {
    let m = &b.model;
    let p = m.particles();
    let n = p.len();
    let u = interp(&b.at_particles, &s.d);
    let v = interp(&b.at_particles, &s.v_half);
    let ep = m.at_particles(|s| s.eps_p);
    let tt = m.at_particles(|s| s.temperature);
    let sig: Vec<Vec<f64>> = (0..4).map(|k| m.at_particles(|s| s.sigma[k])).collect();
    let mises = m.at_particles(|s| s.mises());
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

fn run_plane(sc: &Scene, out: &Path) -> Result<(), RunError> {
    let t_wall = Instant::now();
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
    if !(sc.time.t_end.is_finite() && sc.time.t_end > 0.0) {
        return Err(bad(format!(
            "time.t_end must be positive, got {}",
            sc.time.t_end
        )));
    }
    let steps = (sc.time.t_end / dt).ceil() as u64;
    let mut s = ContinuumState::at_rest(2 * n);
    for i in 0..n {
        s.v_half[2 * i] = sc.initial.velocity[0];
        s.v_half[2 * i + 1] = sc.initial.velocity[1];
    }
    b.bc.impose_velocity(&mut s.v_half, 0.0);
    let ke0 = b.model.kinetic_energy(&s.v_half);
    eprintln!(
        "continuum-run: {n} particles, {} integration points ({}), dt {dt:.4e} s (stable {dt_crit:.4e}), {steps} steps",
        b.model.n_points(),
        sc.quadrature.kind
    );
    let every = sc.output.vtu_every;
    let mut files = Vec::new();
    let mut flagged_history: Vec<(f64, usize)> = Vec::new();
    let mut onset: Option<(f64, [f64; 2])> = None;
    let mut t = 0.0;
    let progress = (steps / 10).max(1);
    for k in 0..steps {
        b.model
            .step(&mut s, dt, t, k, &b.bc)
            .map_err(|e| failed(format!("{e}")))?;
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
            }
        }
        let last = k + 1 == steps;
        if (every > 0 && (k + 1) % every == 0) || last {
            flagged_history.push((t, nflag));
            if sc.output.vtu {
                let name = format!("particles_{:06}.vtu", k + 1);
                write(&out.join(&name), &vtu(&b, &s, &sc.asb, t))?;
                files.push(name);
            }
        }
        if (k + 1) % progress == 0 {
            eprintln!(
                "continuum-run: step {}/{steps}, t = {t:.4e} s, {:.1} s",
                k + 1,
                t_wall.elapsed().as_secs_f64()
            );
        }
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
    let summary = serde_json::json!({
        "kind": "plane",
        "particles": n,
        "integration_points": b.model.n_points(),
        "quadrature": sc.quadrature.kind,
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
        },
        "vtu": files,
        "state_hash": fnv(&[&s.d, &s.v_half, &st]),
    });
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
