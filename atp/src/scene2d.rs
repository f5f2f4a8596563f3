//! 2D hexagonal-lattice scenes (issue 5): a strip of Ω_md (M atoms per row, periodic along x with period
//! L = M·a, `md.rows` rows) across a plane-strain particle plate periodic along x with the same period.
//! Every key has a default, a unit and a doc line; unknown keys are errors (README.md, "2D lattice
//! scenes"). A scene is recognised as 2D by its `[lattice]` table.
//!
//! Units: `lj` (reduced: length σ, energy ε, mass m, time σ√(m/ε), temperature ε/k_B). Geometry: atom i of
//! global row r sits at x = ((i + r/2 + 1/4)·a) mod L, y = r·a√3/2; the MD rows are r = 0..rows−1 (rows
//! 0 and rows−1 are the boundary rows), the ghost rows r = −1 and r = rows (coupled) or the whole padded
//! strip (fullmd).

use crate::scene::{positive_key as positive, BusKeys, Mode, SceneError};
use bridge::thk::{HexLattice, KernelForm, KernelKind, KernelSpec, Side, Taper};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A 2D lattice scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Lattice2dScene {
    /// Unit system: `"lj"` only. Default `"lj"`.
    pub units: String,
    /// `"coupled"` (continuum + md + bridge) or `"fullmd"` (the all-atom reference: the strip padded so
    /// that nothing returns within the run, md only). Default `"coupled"`.
    pub mode: Mode,
    /// Worker threads of the MD engine and of the continuum's stress update (results do not depend on
    /// it). Default 1.
    pub threads: usize,
    /// Time stepping.
    pub time: TimeKeys,
    /// The lattice of Ω_md.
    pub lattice: LatticeKeys,
    /// The interatomic potential.
    pub potential: PotentialKeys,
    /// The MD region.
    pub md: MdKeys,
    /// The particle plate.
    pub continuum: ContinuumKeys,
    /// The boundary condition of Ω_md (the THK kernels).
    pub boundary: BoundaryKeys,
    /// The initial radial Wagner–Liu packet in Ω_md.
    pub packet: PacketKeys,
    /// A uniform initial displacement gradient of plate and atoms (the ghost-force test).
    pub strain: StrainKeys,
    /// Thermal coupling.
    pub thermal: ThermalKeys,
    /// Bus settings.
    pub bus: BusKeys,
}

/// `[time]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeKeys {
    /// Particle time step Δt, time. Default 0.132 (δt = Δt/n_sub ≈ 0.2/√(k_r/m) at the defaults).
    pub dt: f64,
    /// Particle steps. Default 120 (T ≈ 16: the packet has left Ω_md).
    pub steps: u64,
}

/// `[lattice]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LatticeKeys {
    /// `"hex"` (2D triangular lattice, rows along x). Default `"hex"`.
    pub style: String,
    /// Nearest-neighbour distance a, length. Default 2^{1/6} σ (the LJ minimum: no pre-stress).
    pub a: f64,
    /// Atom mass, mass. Default 1.
    pub mass: f64,
    /// Atoms per row along the periodic interface, M (≥ 2, even). Default 32.
    pub atoms_per_row: usize,
}

/// `[potential]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialKeys {
    /// `"lj"`: φ(r) = 4ε[(σ/r)¹² − (σ/r)⁶] for r < cutoff. Default `"lj"`.
    pub style: String,
    /// ε, energy. Default 1.
    pub epsilon: f64,
    /// σ, length. Default 1.
    pub sigma: f64,
    /// Cutoff r_c, length; must lie between a and √3·a (nearest neighbours only: the THK kernels, the
    /// Cauchy–Born plate and the ghost rows all assume it). Default 1.5.
    pub cutoff: f64,
}

/// `[md]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MdKeys {
    /// Rows of Ω_md (≥ 4). Default 24.
    pub rows: usize,
    /// 0: Ω_md is a strip across the plate, periodic along x with `lattice.atoms_per_row` atoms per row.
    /// S > 0: a closed patch of S atoms per row inside a non-periodic plate — a parallelogram with edges
    /// along the rows and along the 60° lattice direction (atoms (i, r), 0 ≤ i < S, 0 ≤ r < rows, at
    /// ((i + r/2 + 1/4)·a, r·a√3/2)); its four edges use the strip kernels (the 60° edges rotated by the
    /// lattice's symmetry), computed with period `lattice.atoms_per_row` ≥ 2S and J = `boundary.neighbours`
    /// offsets; offsets that run past a corner are lumped onto the edge's end atom. Default 0.
    pub columns: usize,
    /// MD steps per particle step. Default 5.
    pub n_sub: u32,
    /// Verlet skin, length. Default 0.2.
    pub skin: f64,
    /// fullmd: rows added below and above Ω_md; 0 = enough that a wave at the longitudinal sound speed
    /// cannot come back within the run. Default 0.
    pub pad_rows: usize,
    /// Initial temperature of the atoms, temperature: velocities drawn (seeded) at twice this kinetic
    /// temperature, so that after equipartition with the potential energy the lattice sits near it.
    /// Default 0 (at rest).
    pub temperature: f64,
    /// Seed of the initial velocities. Default 1.
    pub seed: u64,
}

/// `[continuum]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuumKeys {
    /// Particle spacing along x in lattice spacings, h_x = n·a (an integer: the plate's period holds
    /// M/n particles; the force balance of a uniform strain is exact only for integer n). Default 4.
    pub atoms_per_spacing: usize,
    /// Plate extent below the bottom boundary row, length (the plate must cover the ghost rows and the
    /// supports around them). Default 80.
    pub below: f64,
    /// Plate extent above the top boundary row, length. Default 80.
    pub above: f64,
    /// Patch scenes: plate extent left of and right of the patch, length. Default 80.
    pub beside: f64,
    /// Kernel support radius over spacing (cubic B-spline). Default 2.
    pub support_factor: f64,
    /// Gauss points per direction in each cell between particle grid lines. Default 2.
    pub gauss: usize,
    /// Plate edges y = y_min, y_max: `"held"` (essential: velocity 0, the initial displacement kept) or
    /// `"free"`. Default `"held"`.
    pub edges: String,
    /// Stable-step safety: Δt must not exceed this fraction of the plate's estimated stable step.
    /// Default 1.
    pub dt_safety: f64,
}

/// `[boundary]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundaryKeys {
    /// `"thk"` (coarse field + THK fine part: absorbing) or `"fixed"` (ghosts at the coarse field only, no
    /// fine part: reflecting). Default `"thk"`.
    #[serde(rename = "type")]
    pub kind: String,
    /// `"static_split"` (velocity form relative to the exact static response of the eliminated
    /// half-lattice: the recommended kernel when truncating), `"velocity"` or `"displacement"` (plain forms;
    /// unstable when truncated in 2D, see bridge::thk). Default `"static_split"`.
    pub kernel: String,
    /// Truncation time t_c, time (> 0). Default 10.6 (≈ 80/√(k_r/m)).
    pub t_c: f64,
    /// In-plane neighbours kept J: an integer (evaluated in real space), or `"all"` (all M offsets,
    /// evaluated per Fourier mode along the periodic row: cheaper than J = 8 in real space and more
    /// accurate; `atp bench thk2d`). Default `"all"`.
    pub neighbours: Neighbours,
    /// Window of the dynamic part after t_c (static_split only): `"abrupt"`, `"bartlett"`, `"parzen"`.
    /// Default `"abrupt"`.
    pub taper: String,
    /// `atp kernel` only: MD steps of the stability probe (0 = none). Default 3000.
    pub probe_steps: usize,
    /// Directory of the kernel cache (keyed by lattice, potential, δt and truncation; created when
    /// missing). Relative paths are relative to the working directory. Default `"out/kernels"`.
    pub cache_dir: PathBuf,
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

/// `[packet]`: u(x) = A a [1 + b cos(2πρ/(H a))] exp(−(ρ/(s a))²) ρ̂, ρ = |x − c| (minimum image along x),
/// on the real atoms of rows 1..rows−2 (the boundary rows start at rest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PacketKeys {
    /// Amplitude A, lattice spacings (0 = no packet). Default 1e-3.
    pub amplitude: f64,
    /// Gaussian width s, lattice spacings. Default 3.
    pub sigma: f64,
    /// Modulation wavelength H, lattice spacings. Default 2.5.
    pub wavelength: f64,
    /// Modulation depth b, dimensionless. Default 0.5.
    pub modulation: f64,
    /// Centre c = [x, y], length; empty = the centre of Ω_md. Default empty.
    pub center: Vec<f64>,
}

/// `[strain]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrainKeys {
    /// Initial uniform displacement gradient ∂u_i/∂X_j, row-major [∂u_x/∂x, ∂u_x/∂y, ∂u_y/∂x, ∂u_y/∂y],
    /// dimensionless, applied to every particle and atom (ghosts included) at rest; the x-derivatives
    /// must be 0 (the strip is periodic along x). Default [0, 0, 0, 0].
    pub gradient: [f64; 4],
}

/// `[thermal]`: diffusion on a grid over Ω_md with the plate's temperature on Γ_md; velocity factors per
/// rescaling cell put the heat that crossed Γ_md into the atoms (seed Eq. 4–6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThermalKeys {
    /// Thermal coupling on. Default false.
    pub enabled: bool,
    /// Rescaling cells over Ω_md, [nx, ny]; each must hold at least 8 atoms. Default [4, 2].
    pub cells: [usize; 2],
    /// Finite-volume grid cells per rescaling cell, [x, y] (the grid over Ω_md — the atoms' area, rows·a√3/2
    /// high, periodic along x — has cells·nodes_per_cell cells per direction; spacing ≥ a). Default [2, 2].
    pub nodes_per_cell: [usize; 2],
    /// Conductivity κ of plate and grid, energy/(time·temperature) (2D, per unit thickness). Plate and
    /// grid start at `md.temperature`; both use the lattice's classical heat capacity 2 k_B per atom.
    /// Default 20.
    pub kappa: f64,
    /// Conductivity of the grid over Ω_md, energy/(time·temperature); 0 = `thermal.kappa`. The lattice's
    /// own heat transport at low temperature is nearly ballistic over Ω_md, far faster than the plate's
    /// diffusion: a grid that is to follow the atoms needs a larger value. Default 0.
    pub grid_kappa: f64,
    /// Temperature held on the heated plate edges, temperature. Default 0.05.
    pub hot_temperature: f64,
    /// Heated plate edges: `"both"` (bottom and top: the faces of Ω_md see the same temperature) or
    /// `"bottom"` (heat flows up through plate and grid; the atoms, whose ghost rows do not pass heat,
    /// cannot carry that through-flux, so their cells do not follow the grid's gradient). Default `"both"`.
    pub hot_edges: String,
}

impl Default for Lattice2dScene {
    fn default() -> Self {
        Lattice2dScene {
            units: "lj".into(),
            mode: Mode::Coupled,
            threads: 1,
            time: TimeKeys::default(),
            lattice: LatticeKeys::default(),
            potential: PotentialKeys::default(),
            md: MdKeys::default(),
            continuum: ContinuumKeys::default(),
            boundary: BoundaryKeys::default(),
            packet: PacketKeys::default(),
            strain: StrainKeys::default(),
            thermal: ThermalKeys::default(),
            bus: BusKeys::default(),
        }
    }
}

impl Default for TimeKeys {
    fn default() -> Self {
        TimeKeys {
            dt: 0.132,
            steps: 120,
        }
    }
}

impl Default for LatticeKeys {
    fn default() -> Self {
        LatticeKeys {
            style: "hex".into(),
            a: 2f64.powf(1.0 / 6.0),
            mass: 1.0,
            atoms_per_row: 32,
        }
    }
}

impl Default for PotentialKeys {
    fn default() -> Self {
        PotentialKeys {
            style: "lj".into(),
            epsilon: 1.0,
            sigma: 1.0,
            cutoff: 1.5,
        }
    }
}

impl Default for MdKeys {
    fn default() -> Self {
        MdKeys {
            rows: 24,
            columns: 0,
            n_sub: 5,
            skin: 0.2,
            pad_rows: 0,
            temperature: 0.0,
            seed: 1,
        }
    }
}

impl Default for ContinuumKeys {
    fn default() -> Self {
        ContinuumKeys {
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
            kernel: "static_split".into(),
            t_c: 10.6,
            neighbours: Neighbours::Word("all".into()),
            taper: "abrupt".into(),
            probe_steps: 3000,
            cache_dir: PathBuf::from("out/kernels"),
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
            kappa: 20.0,
            grid_kappa: 0.0,
            hot_temperature: 0.05,
            hot_edges: "both".into(),
        }
    }
}

fn err(s: impl Into<String>) -> SceneError {
    SceneError(s.into())
}

/// The boundary of Ω_md.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary2d {
    /// Coarse field + THK fine part.
    Thk,
    /// Coarse field only.
    Fixed,
}

impl Lattice2dScene {
    /// MD time step δt = Δt/n_sub, time.
    pub fn md_dt(&self) -> f64 {
        self.time.dt / self.md.n_sub as f64
    }

    /// The linearised lattice (nearest neighbours).
    pub fn hex(&self) -> HexLattice {
        HexLattice::lennard_jones(
            self.potential.epsilon,
            self.potential.sigma,
            self.lattice.a,
            self.lattice.mass,
            self.lattice.atoms_per_row,
        )
    }

    /// Period L = M·a along x, length.
    pub fn period(&self) -> f64 {
        self.lattice.atoms_per_row as f64 * self.lattice.a
    }

    /// Row spacing a√3/2, length.
    pub fn row_spacing(&self) -> f64 {
        self.lattice.a * 3f64.sqrt() / 2.0
    }

    /// Whether Ω_md is a closed patch (`md.columns` > 0).
    pub fn is_patch(&self) -> bool {
        self.md.columns > 0
    }

    /// Reference site of atom i of global row r, length (module docs; wrapped into [0, L) for the strip).
    pub fn site(&self, i: i64, r: i64) -> [f64; 2] {
        let [x, y] = self.site_f(i as f64, r as f64);
        if self.is_patch() {
            [x, y]
        } else {
            [x.rem_euclid(self.period()), y]
        }
    }

    /// Atom id of atom i of global row r (the same id in the coupled run and in its reference).
    pub fn atom_id(&self, i: i64, r: i64) -> i64 {
        if self.is_patch() {
            (r + 1_000_000) * 4_000_000 + i + 2_000_000
        } else {
            (r + 1_000_000) * self.lattice.atoms_per_row as i64 + i + 1
        }
    }

    /// Patch: whether the lattice point (i, r) is a real atom of Ω_md, and whether it is on its edge.
    pub fn in_patch(&self, i: i64, r: i64) -> (bool, bool) {
        let (s, n) = (self.md.columns as i64, self.md.rows as i64);
        let inside = (0..s).contains(&i) && (0..n).contains(&r);
        (
            inside,
            inside && (i == 0 || i == s - 1 || r == 0 || r == n - 1),
        )
    }

    /// Patch: sheared coordinates (i, r) of a point x (real-valued; the inverse of [`Self::site`]).
    pub fn sheared(&self, x: [f64; 2]) -> [f64; 2] {
        let r = x[1] / self.row_spacing();
        [x[0] / self.lattice.a - 0.5 * r - 0.25, r]
    }

    /// Centre of Ω_md, length.
    pub fn md_centre(&self) -> [f64; 2] {
        let (rows, h) = (self.md.rows as f64, self.row_spacing());
        if self.is_patch() {
            let c = self.md.columns as f64;
            self.site_f(0.5 * (c - 1.0), 0.5 * (rows - 1.0))
        } else {
            [0.5 * self.period(), 0.5 * (rows - 1.0) * h]
        }
    }

    /// The unwrapped site of real-valued sheared coordinates (i, r), length.
    fn site_f(&self, i: f64, r: f64) -> [f64; 2] {
        [
            (i + 0.5 * r + 0.25) * self.lattice.a,
            r * self.row_spacing(),
        ]
    }

    /// Longitudinal sound speed of the linearised lattice, length/time: c_l = √(3μ/ρ), μ = √3 k_r/4,
    /// ρ = m/A0, A0 = a²√3/2.
    pub fn sound_speed(&self) -> f64 {
        let k = self.hex().k_radial;
        let a = self.lattice.a;
        let mu = 3f64.sqrt() * k / 4.0;
        let rho = self.lattice.mass / (a * a * 3f64.sqrt() / 2.0);
        (3.0 * mu / rho).sqrt()
    }

    /// fullmd: the padding rows on each side (module docs of `md.pad_rows`).
    pub fn pad_rows(&self) -> usize {
        if self.md.pad_rows > 0 {
            return self.md.pad_rows;
        }
        let t = self.time.dt * self.time.steps as f64;
        (0.5 * self.sound_speed() * t / self.row_spacing()).ceil() as usize + 4
    }

    /// The boundary condition.
    pub fn boundary_kind(&self) -> Result<Boundary2d, SceneError> {
        match self.boundary.kind.as_str() {
            "thk" => Ok(Boundary2d::Thk),
            "fixed" => Ok(Boundary2d::Fixed),
            k => Err(err(format!(
                "key `boundary.type` = {k:?}: expected \"thk\" or \"fixed\""
            ))),
        }
    }

    /// Packet displacement of atom i of global row r, length (zero on the boundary rows and outside Ω_md).
    pub fn packet(&self, i: i64, r: i64) -> [f64; 2] {
        let p = &self.packet;
        if p.amplitude == 0.0 {
            return [0.0; 2];
        }
        if self.is_patch() {
            let (inside, edge) = self.in_patch(i, r);
            if !inside || edge {
                return [0.0; 2];
            }
        } else if r <= 0 || r >= self.md.rows as i64 - 1 {
            return [0.0; 2];
        }
        let a = self.lattice.a;
        let l = self.period();
        let [x, y] = self.site(i, r);
        let (xc, yc) = match p.center.as_slice() {
            [x, y] => (*x, *y),
            _ => {
                let c = self.md_centre();
                (c[0], c[1])
            }
        };
        let dx = if self.is_patch() {
            x - xc
        } else {
            (x - xc + 0.5 * l).rem_euclid(l) - 0.5 * l
        };
        let dy = y - yc;
        let rho = (dx * dx + dy * dy).sqrt();
        if rho == 0.0 {
            return [0.0; 2];
        }
        let w = p.amplitude
            * a
            * (1.0 + p.modulation * (2.0 * std::f64::consts::PI * rho / (p.wavelength * a)).cos())
            * (-(rho / (p.sigma * a)).powi(2)).exp();
        [w * dx / rho, w * dy / rho]
    }

    /// Uniform-strain displacement at x, length.
    pub fn strained(&self, x: [f64; 2]) -> [f64; 2] {
        let g = &self.strain.gradient;
        [g[0] * x[0] + g[1] * x[1], g[2] * x[0] + g[3] * x[1]]
    }

    /// In-plane neighbours kept (`None` = all).
    pub fn neighbours(&self) -> Result<Option<usize>, SceneError> {
        match &self.boundary.neighbours {
            Neighbours::Count(j) => Ok(Some(*j)),
            Neighbours::Word(w) if w == "all" => Ok(None),
            Neighbours::Word(w) => Err(err(format!(
                "key `boundary.neighbours` = {w:?}: expected an integer or \"all\""
            ))),
        }
    }

    /// The kernel request of the scene, checked: one line naming the key on error.
    pub fn spec(&self) -> Result<KernelSpec, SceneError> {
        let dt = self.md_dt();
        let t_c = positive("boundary.t_c", self.boundary.t_c)?;
        let kind = match self.boundary.kernel.as_str() {
            "static_split" => KernelKind::StaticSplit,
            "velocity" => KernelKind::Plain(KernelForm::Velocity),
            "displacement" => KernelKind::Plain(KernelForm::Displacement),
            k => {
                return Err(err(format!(
                "key `boundary.kernel` = {k:?}: expected \"static_split\", \"velocity\" or \"displacement\""
            )))
            }
        };
        let taper = self.taper()?;
        if taper != Taper::Abrupt && kind != KernelKind::StaticSplit {
            return Err(err(format!(
                "keys `boundary.taper` = {:?} / `boundary.kernel` = {:?}: a taper needs the static_split kernel",
                self.boundary.taper, self.boundary.kernel
            )));
        }
        Ok(KernelSpec {
            lattice: self.hex(),
            dt,
            t_c,
            neighbours: self.neighbours()?,
            kind,
            taper,
            sides: vec![Side::Bottom, Side::Top],
            probe_steps: self.boundary.probe_steps,
        })
    }

    /// `boundary.taper`.
    pub fn taper(&self) -> Result<Taper, SceneError> {
        match self.boundary.taper.as_str() {
            "abrupt" => Ok(Taper::Abrupt),
            "bartlett" => Ok(Taper::Bartlett),
            "parzen" => Ok(Taper::Parzen),
            t => Err(err(format!(
                "key `boundary.taper` = {t:?}: expected \"abrupt\", \"bartlett\" or \"parzen\""
            ))),
        }
    }

    /// Checks every value against its meaning; the first violation as one line naming the key.
    pub fn validate(&self) -> Result<(), SceneError> {
        if self.units != "lj" {
            return Err(err(format!(
                "key `units` = {:?}: the 2D lattice scenes support \"lj\" only",
                self.units
            )));
        }
        if self.lattice.style != "hex" {
            return Err(err(format!(
                "key `lattice.style` = {:?}: expected \"hex\"",
                self.lattice.style
            )));
        }
        if self.potential.style != "lj" {
            return Err(err(format!(
                "key `potential.style` = {:?}: expected \"lj\"",
                self.potential.style
            )));
        }
        if self.threads == 0 {
            return Err(err("key `threads` = 0: must be at least 1"));
        }
        positive("time.dt", self.time.dt)?;
        if self.time.steps == 0 {
            return Err(err("key `time.steps` = 0: must be at least 1"));
        }
        let a = positive("lattice.a", self.lattice.a)?;
        positive("lattice.mass", self.lattice.mass)?;
        positive("potential.epsilon", self.potential.epsilon)?;
        positive("potential.sigma", self.potential.sigma)?;
        let rc = self.potential.cutoff;
        if !(rc > a && rc < 3f64.sqrt() * a) {
            return Err(err(format!(
                "key `potential.cutoff` = {rc}: must lie between a = {a:.4} and √3·a = {:.4} (nearest neighbours only)",
                3f64.sqrt() * a
            )));
        }
        let m = self.lattice.atoms_per_row;
        if m < 2 || !m.is_multiple_of(2) {
            return Err(err(format!(
                "key `lattice.atoms_per_row` = {m}: must be even and ≥ 2"
            )));
        }
        if self.md.rows < 4 {
            return Err(err(format!(
                "key `md.rows` = {}: must be at least 4",
                self.md.rows
            )));
        }
        if self.md.n_sub == 0 {
            return Err(err("key `md.n_sub` = 0: must be at least 1"));
        }
        positive("md.skin", self.md.skin)?;
        let w = (self.hex().k_radial / self.lattice.mass).sqrt();
        // Velocity Verlet on the hex lattice: ω_max = √(8 k_r / m)·… ≤ 2√2·ω (≈ 3ω); δt·ω_max < 2.
        if self.md_dt() * w * 3.0 >= 2.0 {
            return Err(err(format!(
                "keys `time.dt`/`md.n_sub`: MD step δt = {:.4} is too large for the lattice (δt·√(k_r/m) = {:.3} must stay below 2/3)",
                self.md_dt(),
                self.md_dt() * w
            )));
        }
        if !(self.md.temperature.is_finite() && self.md.temperature >= 0.0) {
            return Err(err(format!(
                "key `md.temperature` = {}: must be ≥ 0",
                self.md.temperature
            )));
        }
        let c = &self.continuum;
        let n = c.atoms_per_spacing;
        if n == 0 || !m.is_multiple_of(n) || m / n < 4 {
            return Err(err(format!(
                "key `continuum.atoms_per_spacing` = {n}: must divide lattice.atoms_per_row = {m} and leave at least 4 particles per period"
            )));
        }
        if !(c.support_factor.is_finite() && c.support_factor > 1.0) {
            return Err(err(format!(
                "key `continuum.support_factor` = {}: must be > 1",
                c.support_factor
            )));
        }
        if c.gauss == 0 || c.gauss > 8 {
            return Err(err(format!(
                "key `continuum.gauss` = {}: must be 1..=8",
                c.gauss
            )));
        }
        if c.edges != "held" && c.edges != "free" {
            return Err(err(format!(
                "key `continuum.edges` = {:?}: expected \"held\" or \"free\"",
                c.edges
            )));
        }
        positive("continuum.dt_safety", c.dt_safety)?;
        for (k, v) in [("continuum.below", c.below), ("continuum.above", c.above)] {
            if !v.is_finite() {
                return Err(err(format!("key `{k}` = {v}: must be finite")));
            }
        }
        let b = &self.boundary;
        self.boundary_kind()?;
        self.spec()?;
        if b.t_c < self.md_dt() {
            return Err(err(format!(
                "key `boundary.t_c` = {}: shorter than one MD step δt = {:.4}",
                b.t_c,
                self.md_dt()
            )));
        }
        let p = &self.packet;
        if !(p.amplitude.is_finite() && p.amplitude >= 0.0 && p.amplitude < 0.1) {
            return Err(err(format!(
                "key `packet.amplitude` = {}: must be in [0, 0.1) lattice spacings",
                p.amplitude
            )));
        }
        positive("packet.sigma", p.sigma)?;
        positive("packet.wavelength", p.wavelength)?;
        if !(p.modulation.is_finite() && p.modulation.abs() <= 1.0) {
            return Err(err(format!(
                "key `packet.modulation` = {}: must be in [−1, 1]",
                p.modulation
            )));
        }
        if !(p.center.is_empty() || p.center.len() == 2) {
            return Err(err(format!(
                "key `packet.center`: {} values, expected 2 ([x, y]) or none",
                p.center.len()
            )));
        }
        let g = &self.strain.gradient;
        if g.iter().any(|x| !x.is_finite() || x.abs() > 0.05) {
            return Err(err(format!(
                "key `strain.gradient` = {g:?}: entries must be finite and at most 0.05 in magnitude"
            )));
        }
        if g[0] != 0.0 || g[2] != 0.0 {
            return Err(err(format!(
                "key `strain.gradient` = {g:?}: ∂u/∂x (entries 0 and 2) must be 0: the strip is periodic along x"
            )));
        }
        if self.is_patch() {
            let cols = self.md.columns;
            if cols < 4 {
                return Err(err(format!(
                    "key `md.columns` = {cols}: a patch needs at least 4"
                )));
            }
            if m < 2 * cols {
                return Err(err(format!(
                    "keys `lattice.atoms_per_row` = {m} / `md.columns` = {cols}: the patch's edge kernels are computed on a period of at least 2 × columns"
                )));
            }
            match self.neighbours()? {
                Some(j) if j <= cols.min(self.md.rows) => {}
                other => {
                    return Err(err(format!(
                        "key `boundary.neighbours` = {other:?}: a patch needs an integer J ≤ min(columns, rows) (offsets along a finite edge)"
                    )))
                }
            }
            if self.thermal.enabled {
                return Err(err("key `thermal.enabled`: the thermal coupling runs on the strip only (md.columns = 0)"));
            }
            if self.strain.gradient.iter().any(|g| *g != 0.0) {
                return Err(err("key `strain.gradient`: the ghost-force test runs on the strip only (md.columns = 0)"));
            }
            if !self.continuum.beside.is_finite() {
                return Err(err(format!(
                    "key `continuum.beside` = {}: must be finite",
                    self.continuum.beside
                )));
            }
        }
        // The plate must cover Ω_md and its ghost rows (one line naming the key otherwise).
        crate::physics2d::Geometry::new(self)?;
        let t = &self.thermal;
        if t.enabled {
            if self.mode == Mode::Fullmd {
                return Err(err(
                    "key `thermal.enabled`: the thermal coupling needs mode = \"coupled\"",
                ));
            }
            positive("thermal.kappa", t.kappa)?;
            if !(t.grid_kappa.is_finite() && t.grid_kappa >= 0.0) {
                return Err(err(format!(
                    "key `thermal.grid_kappa` = {}: must be ≥ 0 (0 = thermal.kappa)",
                    t.grid_kappa
                )));
            }
            positive("thermal.hot_temperature", t.hot_temperature)?;
            if t.hot_edges != "both" && t.hot_edges != "bottom" {
                return Err(err(format!(
                    "key `thermal.hot_edges` = {:?}: expected \"both\" or \"bottom\"",
                    t.hot_edges
                )));
            }
            let (lx, ly) = (self.period(), self.md.rows as f64 * self.row_spacing());
            for d in 0..2 {
                if t.cells[d] == 0 || t.nodes_per_cell[d] == 0 {
                    return Err(err(format!(
                        "key `thermal.cells`/`thermal.nodes_per_cell` = {:?}/{:?}: entries must be ≥ 1",
                        t.cells, t.nodes_per_cell
                    )));
                }
            }
            let atoms_per_cell = (m * self.md.rows) as f64 / (t.cells[0] * t.cells[1]) as f64;
            if atoms_per_cell < 8.0 {
                return Err(err(format!(
                    "key `thermal.cells` = {:?}: a rescaling cell would hold about {atoms_per_cell:.1} atoms; the lattice allows at most {} cells (≥ 8 atoms each)",
                    t.cells,
                    (m * self.md.rows) / 8
                )));
            }
            let hx = lx / (t.cells[0] * t.nodes_per_cell[0]) as f64;
            let hy = ly / (t.cells[1] * t.nodes_per_cell[1]) as f64;
            if hx.min(hy) < a {
                return Err(err(format!(
                    "keys `thermal.cells`/`thermal.nodes_per_cell`: grid spacing {:.3} × {:.3} is finer than the lattice spacing a = {a:.3}",
                    hx, hy
                )));
            }
            if self.md.temperature <= 0.0 {
                return Err(err(
                    "key `md.temperature` = 0: the thermal coupling rescales peculiar velocities, which needs atoms with thermal motion (> 0)",
                ));
            }
        }
        Ok(())
    }
}
