//! `atp kernel SCENE`: computes (or loads from the on-disk cache) the 2D time-history kernels of a
//! hexagonal-lattice scene and reports their static gain, decay, cost, stability and the time taken
//! (issue 5). Reads the `[lattice]`, `[potential]`, `[md]` and `[boundary]` tables of a 2D lattice scene
//! (`scenes/lattice2d.toml`); every key has a default, a unit and a doc line, unknown keys are errors.
//!
//! Units: `lj` (reduced: length σ, energy ε, mass m, time σ√(m/ε)).

use crate::scene::{load_typed, positive_key as positive, SceneError};
use bridge::thk::{kernel_report, HexLattice, KernelForm, KernelKind, KernelSpec, Side, Taper};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A 2D hexagonal-lattice scene, as far as its kernels go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KernelScene {
    /// Unit system: `"lj"` only (the linearised LJ lattice). Default `"lj"`.
    pub units: String,
    /// The lattice of Ω_md.
    pub lattice: LatticeKeys,
    /// The interatomic potential, linearised about the lattice (nearest neighbours).
    pub potential: PotentialKeys,
    /// The MD integrator.
    pub md: MdKeys,
    /// The THK boundary on the two interfaces of the strip.
    pub boundary: BoundaryKeys,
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
    /// `"lj"`: φ(r) = 4ε[(σ/r)¹² − (σ/r)⁶], linearised at r = a. Default `"lj"`.
    pub style: String,
    /// ε, energy. Default 1.
    pub epsilon: f64,
    /// σ, length. Default 1.
    pub sigma: f64,
}

/// `[md]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MdKeys {
    /// MD time step δt, time. Default 0.02 (δt·√(k_r/m) ≈ 0.15 at the defaults).
    pub dt: f64,
}

/// `[boundary]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundaryKeys {
    /// `"static_split"` (velocity form relative to the exact static response of the eliminated
    /// half-lattice: the recommended kernel when truncating), `"velocity"` or `"displacement"` (plain forms;
    /// unstable when truncated in 2D, see bridge::thk). Default `"static_split"`.
    pub kernel: String,
    /// Truncation time t_c, time (> 0). Default 5.3 (≈ 40/√(k_r/m): 7.7e-3 spurious energy with J = 8 in
    /// the bridge crate's strip table).
    pub t_c: f64,
    /// In-plane neighbours kept J: an integer, or `"all"` (all M offsets). Default 8.
    pub neighbours: Neighbours,
    /// Window of the dynamic part after t_c (static_split only): `"abrupt"`, `"bartlett"`, `"parzen"`.
    /// Default `"abrupt"`.
    pub taper: String,
    /// MD steps of the stability probe (a 12-row strip between the two kernels, energy left / E0);
    /// 0 = no probe. Default 3000.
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

impl Default for KernelScene {
    fn default() -> Self {
        KernelScene {
            units: "lj".into(),
            lattice: LatticeKeys::default(),
            potential: PotentialKeys::default(),
            md: MdKeys::default(),
            boundary: BoundaryKeys::default(),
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
        }
    }
}

impl Default for MdKeys {
    fn default() -> Self {
        MdKeys { dt: 0.02 }
    }
}

impl Default for BoundaryKeys {
    fn default() -> Self {
        BoundaryKeys {
            kernel: "static_split".into(),
            t_c: 5.3,
            neighbours: Neighbours::Count(8),
            taper: "abrupt".into(),
            probe_steps: 3000,
            cache_dir: PathBuf::from("out/kernels"),
        }
    }
}

fn err(s: impl Into<String>) -> SceneError {
    SceneError(s.into())
}

impl KernelScene {
    /// The kernel request of the scene, checked: one line naming the key on error.
    pub fn spec(&self) -> Result<KernelSpec, SceneError> {
        if self.units != "lj" {
            return Err(err(format!(
                "key `units` = {:?}: `atp kernel` supports \"lj\" only",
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
        let a = positive("lattice.a", self.lattice.a)?;
        let m = positive("lattice.mass", self.lattice.mass)?;
        let eps = positive("potential.epsilon", self.potential.epsilon)?;
        let sigma = positive("potential.sigma", self.potential.sigma)?;
        let dt = positive("md.dt", self.md.dt)?;
        let t_c = positive("boundary.t_c", self.boundary.t_c)?;
        let mrow = self.lattice.atoms_per_row;
        if mrow < 2 || !mrow.is_multiple_of(2) {
            return Err(err(format!(
                "key `lattice.atoms_per_row` = {mrow}: must be even and ≥ 2"
            )));
        }
        let neighbours = match &self.boundary.neighbours {
            Neighbours::Count(j) => Some(*j),
            Neighbours::Word(w) if w == "all" => None,
            Neighbours::Word(w) => {
                return Err(err(format!(
                    "key `boundary.neighbours` = {w:?}: expected an integer or \"all\""
                )))
            }
        };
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
        let taper = match self.boundary.taper.as_str() {
            "abrupt" => Taper::Abrupt,
            "bartlett" => Taper::Bartlett,
            "parzen" => Taper::Parzen,
            t => {
                return Err(err(format!(
                    "key `boundary.taper` = {t:?}: expected \"abrupt\", \"bartlett\" or \"parzen\""
                )))
            }
        };
        if taper != Taper::Abrupt && kind != KernelKind::StaticSplit {
            return Err(err(format!(
                "keys `boundary.taper` = {:?} / `boundary.kernel` = {:?}: a taper needs the static_split kernel",
                self.boundary.taper, self.boundary.kernel
            )));
        }
        Ok(KernelSpec {
            lattice: HexLattice::lennard_jones(eps, sigma, a, m, mrow),
            dt,
            t_c,
            neighbours,
            kind,
            taper,
            sides: vec![Side::Bottom, Side::Top],
            probe_steps: self.boundary.probe_steps,
        })
    }
}

/// `atp kernel SCENE [--set key=value ...]`: prints the report; exit 2 on a bad scene or a kernel the
/// bridge refuses (unstable, bad gain), 1 on a cache directory that cannot be written.
pub fn cli(positional: &[String], sets: &[String]) -> Result<(), (String, u8)> {
    let [path] = positional else {
        return Err(("atp kernel: expected exactly one SCENE".into(), 2));
    };
    let text = std::fs::read_to_string(path).map_err(|e| (format!("{path}: {e}"), 2))?;
    let sc: KernelScene = load_typed(&text, path, sets).map_err(|e| (e.0, 2))?;
    let spec = sc.spec().map_err(|e| (format!("{path}: {}", e.0), 2))?;
    let dir: &Path = &sc.boundary.cache_dir;
    std::fs::create_dir_all(dir).map_err(|e| {
        (
            format!("key `boundary.cache_dir` = {}: {e}", dir.display()),
            1,
        )
    })?;
    let report = kernel_report(&spec, Some(dir)).map_err(|e| (format!("{path}: {e}"), 2))?;
    print!("{report}");
    // The report is printed either way; a kernel that cannot be used is an error of the scene.
    for r in &report.sides {
        if let Err(why) = &r.accepted {
            return Err((
                format!(
                    "{path}: keys `boundary.*`: the {:?} kernel is refused: {why}",
                    r.side
                ),
                2,
            ));
        }
    }
    if let Some((p, _)) = &report.probe {
        if p.grew() {
            return Err((
                format!(
                    "{path}: keys `boundary.t_c`/`boundary.neighbours`/`boundary.taper`: the truncated kernels pump energy in (stability probe: strip energy {:.3e} E0 after {} MD steps); use a taper or a longer t_c",
                    p.energy_end, p.steps
                ),
                2,
            ));
        }
    }
    Ok(())
}
