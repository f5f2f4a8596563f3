//! `atp md-run SCENE.toml [--out DIR]` (an MD-only scene: the issue-10 scene language with no
//! continuum, no coupling) and `atp bench md` (ours against LAMMPS, back to back, on the
//! `in.lj` and `in.eam` bench cases).
//!
//! Units: `lj` or `metal` as LAMMPS (the scene's `units`). Every key has a default (or, where a
//! value has no sensible one, a one-line error naming it); unknown keys are errors.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use atomistic::{
    create_velocities, read_data, Eam, EamStyle, Lattice, LjCut, ManyBody, Md, SimBox, System,
    Thermo, Units,
};
use serde::{Deserialize, Serialize};

use crate::continuum_run::{
    check_t_end_steps, from_table, parse_file, settle_t_end_steps, steps_for,
};

/// Error of md-run: message and exit code (2 = bad input, 1 = the run failed).
pub type Fail = (String, u8);

fn bad(s: impl Into<String>) -> Fail {
    (s.into(), 2)
}

/// An MD-only scene.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// `"lj"` or `"metal"` (LAMMPS `units`). Default lj (as LAMMPS).
    #[serde(default)]
    pub units: Units,
    /// Worker threads; 0 = `RAYON_NUM_THREADS` or all cores. Default 1.
    #[serde(default = "one")]
    pub threads: usize,
    /// Time stepping.
    #[serde(default)]
    pub time: Time,
    /// The MD region: engine, atoms, potential.
    #[serde(default)]
    pub md: MdScene,
    /// Output.
    #[serde(default)]
    pub output: Output,
}

/// `[time]`. Give `t_end` or `steps` (the other 0); neither given: 100 steps.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Time {
    /// The step (time: τ in lj, ps in metal); the MD step is dt / md.n_sub. Default as LAMMPS:
    /// 0.005 (lj), 0.001 (metal).
    pub dt: f64,
    /// End time (time); 0 = steps × dt. Default 0.
    pub t_end: f64,
    /// Number of steps (of dt); 0 = ⌈t_end / dt⌉. Default 100.
    pub steps: u64,
}

/// `neigh_modify = { ... }`: LAMMPS `neigh_modify every N delay D check yes|no`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct NeighScene {
    /// Consider a rebuild every this many steps (≥ 1). Default 1.
    pub every: u64,
    /// Not before this many steps since the last build. Default 0.
    pub delay: u64,
    /// Rebuild only if an atom moved more than half the skin. Default true.
    pub check: bool,
}

/// `[md]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MdScene {
    /// MD engine: `"atp"` (ours, `atomistic::Md`), the only one so far. Default atp.
    pub engine: String,
    /// LAMMPS data file (atom style atomic), relative to the scene file; "" = build the atoms from
    /// `md.lattice` and `md.region`. Default "".
    pub data_file: String,
    /// Block region in lattice units `[xlo, xhi, ylo, yhi, zlo, zhi]` (z ignored in 2D), with
    /// `md.lattice`. Default [0, 4, 0, 4, 0, 4].
    pub region: [f64; 6],
    /// Spatial dimension, 2 or 3 (LAMMPS `dimension`); 0 = 2 for a `hex` lattice, else 3. A 2D
    /// data file needs `dimension = 2`. Default 0.
    pub dimension: usize,
    /// Periodicity of the box, one LAMMPS `boundary` letter per dimension: `p` periodic, `f`
    /// non-periodic (fixed walls are not applied: atoms may leave the box). In 2D the z letter
    /// must be `p`. Default "p p p".
    pub periodic: String,
    /// Initial temperature of a lattice-built system (temperature: ε/k_B in lj, K in metal),
    /// velocities drawn with `seed`; 0 = at rest. A data file brings its own velocities. Default 0.
    pub temperature: f64,
    /// Seed of the initial velocities. Default 1.
    pub seed: u64,
    /// Neighbour skin (length: σ in lj, Å in metal). Default as LAMMPS: 0.3 (lj), 1.0 (metal).
    pub skin: f64,
    /// Neighbour-list rebuild policy. Default every 1 delay 0 check yes.
    pub neigh_modify: NeighScene,
    /// MD sub-steps per step: the MD step is time.dt / n_sub. Default 1.
    pub n_sub: u64,
    /// The lattice (LAMMPS `lattice`).
    pub lattice: LatticeScene,
    /// The interatomic potential (LAMMPS `pair_style` / `pair_coeff`).
    pub potential: PotentialScene,
}

/// `[md.lattice]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LatticeScene {
    /// `"sc"`, `"bcc"`, `"fcc"` or `"hex"` (2D). Default fcc.
    pub style: String,
    /// LAMMPS `lattice` scale: the lattice constant (Å) in metal, the reduced density in lj.
    /// Required when the atoms come from the lattice (no default: its meaning depends on `units`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Mass of type 1 of the lattice's atoms (mass: m in lj, amu in metal); EAM takes masses from
    /// the file. Default 1.
    pub mass: f64,
}

/// `[md.potential]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialScene {
    /// `"lj"` (LAMMPS `lj/cut`, also accepted as `"lj/cut"`), `"eam"`, `"eam/alloy"`, `"eam/fs"`.
    /// Default lj.
    pub style: String,
    /// Potential file (EAM): relative to the scene, else in $LAMMPS_POTENTIALS or
    /// /usr/share/lammps/potentials. Default "" (required for the EAM styles).
    pub file: String,
    /// Element of every atom type (eam/alloy, eam/fs). Default none.
    pub elements: Vec<String>,
    /// Cutoff (length) of lj. Default 2.5.
    pub cutoff: f64,
    /// ε of lj (energy). Default 1.
    pub epsilon: f64,
    /// σ of lj (length). Default 1.
    pub sigma: f64,
    /// lj: shift the energy to 0 at the cutoff (`pair_modify shift yes`). Default false.
    pub shift: bool,
}

/// `[output]`.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Thermo output every this many MD steps (0: first and last only). Default 0.
    pub thermo_every: u64,
    /// Write the final state as a LAMMPS data file (relative to --out); "" = no. Default "".
    pub write_data: String,
    /// Write the final state as extended XYZ (relative to --out); "" = no. Default "".
    pub write_xyz: String,
    /// Write the final state as a LAMMPS text dump (relative to --out); "" = no. Default "".
    pub write_dump: String,
}

fn one() -> usize {
    1
}

impl Default for Time {
    fn default() -> Self {
        Self {
            dt: default_dt(Units::Lj),
            t_end: 0.0,
            steps: 100,
        }
    }
}
impl Default for NeighScene {
    fn default() -> Self {
        let n = atomistic::md::NeighModify::default();
        Self {
            every: n.every,
            delay: n.delay,
            check: n.check,
        }
    }
}
impl Default for MdScene {
    fn default() -> Self {
        Self {
            engine: "atp".into(),
            data_file: String::new(),
            region: [0.0, 4.0, 0.0, 4.0, 0.0, 4.0],
            dimension: 0,
            periodic: "p p p".into(),
            temperature: 0.0,
            seed: 1,
            skin: default_skin(Units::Lj),
            neigh_modify: NeighScene::default(),
            n_sub: 1,
            lattice: LatticeScene::default(),
            potential: PotentialScene::default(),
        }
    }
}
impl Default for LatticeScene {
    fn default() -> Self {
        Self {
            style: "fcc".into(),
            scale: None,
            mass: 1.0,
        }
    }
}
impl Default for PotentialScene {
    fn default() -> Self {
        Self {
            style: "lj".into(),
            file: String::new(),
            elements: Vec::new(),
            cutoff: 2.5,
            epsilon: 1.0,
            sigma: 1.0,
            shift: false,
        }
    }
}

/// LAMMPS's default `timestep` for the units.
fn default_dt(u: Units) -> f64 {
    match u {
        Units::Lj => 0.005,
        Units::Metal => 0.001,
    }
}

/// LAMMPS's default `neighbor` skin for the units.
fn default_skin(u: Units) -> f64 {
    match u {
        Units::Lj => 0.3,
        Units::Metal => 1.0,
    }
}

/// Every leaf key of an md-run scene: (dotted path, unit, one-line doc). `"—"`: dimensionless or
/// a word. A unit test keeps this in step with the scene structs and the shipped scenes.
pub const KEY_DOCS: &[(&str, &str, &str)] = &[
    ("units", "—", "unit system as LAMMPS: \"lj\" or \"metal\""),
    ("threads", "—", "worker threads; 0 = RAYON_NUM_THREADS or all cores (results do not depend on it)"),
    ("time.dt", "τ (lj) | ps (metal)", "the step; the MD step is dt / md.n_sub (default 0.005 lj, 0.001 metal, as LAMMPS)"),
    ("time.t_end", "τ (lj) | ps (metal)", "end time; 0 = steps × dt (give t_end or steps, the other 0)"),
    ("time.steps", "—", "number of steps of dt; 0 = ⌈t_end / dt⌉"),
    ("md.engine", "—", "MD engine: \"atp\" (ours), the only one so far"),
    ("md.data_file", "—", "LAMMPS data file (atom style atomic), relative to the scene; \"\" = atoms from md.lattice + md.region"),
    ("md.region", "lattice units", "block [xlo, xhi, ylo, yhi, zlo, zhi] filled with the lattice (z ignored in 2D)"),
    ("md.dimension", "—", "2 or 3; 0 = 2 for a hex lattice, else 3 (a 2D data file needs 2)"),
    ("md.periodic", "—", "box periodicity, LAMMPS boundary letters per dimension: p periodic, f non-periodic"),
    ("md.temperature", "ε/k_B (lj) | K (metal)", "initial temperature of a lattice-built system; 0 = at rest"),
    ("md.seed", "—", "seed of the initial velocities"),
    ("md.skin", "σ (lj) | Å (metal)", "neighbour skin (default 0.3 lj, 1.0 metal, as LAMMPS)"),
    ("md.neigh_modify.every", "—", "consider a neighbour-list rebuild every this many MD steps (≥ 1)"),
    ("md.neigh_modify.delay", "—", "no rebuild before this many MD steps since the last"),
    ("md.neigh_modify.check", "—", "rebuild only if an atom moved more than half the skin"),
    ("md.n_sub", "—", "MD sub-steps per step of time.dt (≥ 1)"),
    ("md.lattice.style", "—", "\"sc\", \"bcc\", \"fcc\" or \"hex\" (2D)"),
    ("md.lattice.mass", "m (lj) | amu (metal)", "mass of the lattice's atoms (EAM: from the file)"),
    ("md.lattice.scale", "Å (metal) | — (lj)", "LAMMPS lattice scale: lattice constant (metal), reduced density (lj); required with a lattice"),
    ("md.potential.style", "—", "\"lj\" (alias \"lj/cut\"), \"eam\", \"eam/alloy\" or \"eam/fs\""),
    ("md.potential.file", "—", "EAM potential file: relative to the scene, else $LAMMPS_POTENTIALS, /usr/share/lammps/potentials"),
    ("md.potential.elements", "—", "element of every atom type (eam/alloy, eam/fs)"),
    ("md.potential.cutoff", "σ (lj) | Å (metal)", "cutoff of lj"),
    ("md.potential.epsilon", "ε (lj) | eV (metal)", "ε of lj"),
    ("md.potential.sigma", "σ (lj) | Å (metal)", "σ of lj"),
    ("md.potential.shift", "—", "lj: energy shifted to 0 at the cutoff (pair_modify shift yes)"),
    ("output.thermo_every", "—", "thermo line every this many MD steps (0: first and last only)"),
    ("output.write_data", "—", "final state as a LAMMPS data file, relative to --out; \"\" = none"),
    ("output.write_xyz", "—", "final state as extended XYZ, relative to --out; \"\" = none"),
    ("output.write_dump", "—", "final state as a LAMMPS text dump, relative to --out; \"\" = none"),
];

/// Pre-issue-10 keys of `[md]`: (old key, new dotted path, how the note names the move).
const OLD_MD_KEYS: &[(&str, &str, &str)] = &[
    ("pair", "md.potential", "`md.pair` is now `[md.potential]`"),
    ("timestep", "time.dt", "`md.timestep` is `time.dt`"),
    ("steps", "time.steps", "`md.steps` is `time.steps`"),
    (
        "thermo_every",
        "output.thermo_every",
        "`md.thermo_every` is `output.thermo_every`",
    ),
    (
        "write_data",
        "output.write_data",
        "`md.write_data` is `output.write_data`",
    ),
    (
        "write_xyz",
        "output.write_xyz",
        "`md.write_xyz` is `output.write_xyz`",
    ),
    (
        "write_dump",
        "output.write_dump",
        "`md.write_dump` is `output.write_dump`",
    ),
    ("threads", "threads", "`md.threads` is `threads`"),
    ("boundary", "md.periodic", "`md.boundary` is `md.periodic`"),
    ("mass", "md.lattice.mass", "`md.mass` is `md.lattice.mass`"),
    (
        "velocity",
        "md",
        "`md.velocity = { temperature, seed }` is `md.temperature`, `md.seed`",
    ),
];

/// Rewrites a pre-issue-10 md-run table (`md.pair`, `md.timestep`, `md.steps`, `md.velocity`, …)
/// into the issue-10 layout; returns the one-line note naming the moved keys, or `None` when the
/// table already has the new layout.
fn migrate(table: &mut toml::Table, path: &str) -> Result<Option<String>, Fail> {
    let Some(toml::Value::Table(md)) = table.get_mut("md") else {
        return Ok(None);
    };
    let mut moved: Vec<(String, toml::Value, &str, &str)> = Vec::new();
    for (old, new, note) in OLD_MD_KEYS {
        if let Some(v) = md.remove(*old) {
            moved.push((old.to_string(), v, new, note));
        }
    }
    if moved.is_empty() {
        return Ok(None);
    }
    let mut notes = Vec::new();
    for (old, v, new, note) in moved {
        let both = |new: &str| {
            bad(format!(
                "{path}: `md.{old}` (pre-issue-10 layout) and `{new}` both given: keep `{new}`"
            ))
        };
        if old == "velocity" {
            let Some(vel) = v.as_table() else {
                return Err(bad(format!(
                    "{path}: key `md.velocity`: expected {{ temperature, seed }}"
                )));
            };
            for (k, x) in vel {
                if k != "temperature" && k != "seed" {
                    return Err(bad(format!(
                        "{path}: key `md.velocity.{k}`: unknown (expected temperature, seed)"
                    )));
                }
                let Some(toml::Value::Table(md)) = table.get_mut("md") else {
                    unreachable!("md is a table")
                };
                if md.insert(k.clone(), x.clone()).is_some() {
                    return Err(both(&format!("md.{k}")));
                }
            }
        } else {
            let mut parts: Vec<&str> = new.split('.').collect();
            let last = parts.pop().unwrap_or(new);
            let mut t: &mut toml::Table = table;
            for p in parts {
                let e = t
                    .entry(p)
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                t = match e {
                    toml::Value::Table(x) => x,
                    _ => return Err(bad(format!("{path}: key `{p}`: expected a table"))),
                };
            }
            if t.insert(last.into(), v).is_some() {
                return Err(both(new));
            }
        }
        notes.push(note);
    }
    Ok(Some(format!(
        "atp: {path} uses the pre-issue-10 layout: {} (README, `atp md-run`)",
        notes.join(", ")
    )))
}

/// The scene's table after migration, unit defaults, `--set` overrides and step settling.
fn resolved_table(path: &str, sets: &[String]) -> Result<(String, toml::Table), Fail> {
    let (text, mut table) = parse_file(path).map_err(bad)?;
    if let Some(n) = migrate(&mut table, path)? {
        eprintln!("{n}");
    }
    settle_t_end_steps(&mut table, sets);
    for s in sets {
        crate::scene::apply_set(&mut table, s).map_err(|e| bad(e.0))?;
    }
    let units: Units = match table.get("units") {
        None => Units::default(),
        Some(v) => v.clone().try_into().map_err(|e: toml::de::Error| {
            bad(format!(
                "{path}: key `units`: {}",
                e.message().replace('\n', " ")
            ))
        })?,
    };
    // The defaults that depend on the units (LAMMPS's): time.dt, md.skin.
    for (section, key, v) in [
        ("time", "dt", default_dt(units)),
        ("md", "skin", default_skin(units)),
    ] {
        if let toml::Value::Table(t) = table
            .entry(section)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        {
            t.entry(key).or_insert(toml::Value::Float(v));
        }
    }
    Ok((text, table))
}

/// Loads a scene with `--set` overrides (a pre-issue-10 file through the migration, with one note
/// on stderr); errors name the key.
fn load(path: &str, sets: &[String]) -> Result<Scene, Fail> {
    let (text, table) = resolved_table(path, sets)?;
    from_table(table, path, &text).map_err(bad)
}

/// For `atp check`: (the resolved scene, every key filled in; the all-defaults scene for the
/// scene's units), as TOML tables. The key with no default (`md.lattice.scale`) is absent from
/// the second.
pub fn resolved(path: &str, sets: &[String]) -> Result<(toml::Table, toml::Table), Fail> {
    let sc = load(path, sets)?;
    let table = |s: &Scene| match toml::Value::try_from(s) {
        Ok(toml::Value::Table(t)) => Ok(t),
        Ok(_) => Err(("scene: not a table".to_string(), 1)),
        Err(e) => Err((format!("scene: {e}"), 1)),
    };
    let mut d = Scene {
        units: sc.units,
        threads: 1,
        time: Time {
            dt: default_dt(sc.units),
            ..Time::default()
        },
        md: MdScene {
            skin: default_skin(sc.units),
            ..MdScene::default()
        },
        output: Output::default(),
    };
    d.md.lattice.scale = None;
    Ok((table(&sc)?, table(&d)?))
}

fn resolve(base: &Path, f: &str) -> PathBuf {
    let p = base.join(f);
    if p.exists() || Path::new(f).is_absolute() {
        return p;
    }
    let dirs = [
        std::env::var("LAMMPS_POTENTIALS").unwrap_or_default(),
        "/usr/share/lammps/potentials".to_string(),
    ];
    for d in dirs {
        if !d.is_empty() && Path::new(&d).join(f).exists() {
            return Path::new(&d).join(f);
        }
    }
    p
}

/// The MD step δt = time.dt / md.n_sub and the number of MD steps.
fn md_steps(sc: &Scene) -> Result<(f64, u64), Fail> {
    let t = &sc.time;
    if !(t.dt.is_finite() && t.dt > 0.0) {
        return Err(bad(format!("time.dt = {}: must be > 0", t.dt)));
    }
    if sc.md.n_sub == 0 {
        return Err(bad("md.n_sub = 0: must be >= 1"));
    }
    check_t_end_steps(t.t_end, t.steps, "", true).map_err(bad)?;
    let steps = if t.steps > 0 {
        t.steps
    } else {
        steps_for(t.t_end, t.dt)
    };
    Ok((t.dt / sc.md.n_sub as f64, steps * sc.md.n_sub))
}

/// Build the engine from a scene; `base` is the scene's directory, `dt` the MD step.
fn build(sc: &Scene, base: &Path, dt: f64, threads: Option<usize>) -> Result<Md, Fail> {
    let md = &sc.md;
    if md.engine != "atp" {
        return Err(bad(format!(
            "md.engine `{}`: expected `atp` (the only engine so far)",
            md.engine
        )));
    }
    let from_data = !md.data_file.is_empty();
    let hex = !from_data && md.lattice.style == "hex";
    let dim = match (md.dimension, hex, from_data) {
        (0 | 2, true, _) => 2,
        (0 | 3, false, _) => 3,
        (2, false, true) => 2,
        (d, _, _) => {
            return Err(bad(format!(
                "md.dimension = {d}: expected 2 (hex lattice or a 2D data file) or 3 (sc, bcc, fcc)"
            )))
        }
    };
    let periodic = {
        let b = &md.periodic;
        let w: Vec<&str> = b.split_whitespace().collect();
        let mut p = [true; 3];
        if w.len() != 3 || w.iter().any(|c| *c != "p" && *c != "f") {
            return Err(bad(format!(
                "md.periodic = \"{b}\": expected three letters p|f, e.g. \"p f p\""
            )));
        }
        for k in 0..3 {
            p[k] = w[k] == "p";
        }
        if dim == 2 && !p[2] {
            return Err(bad(format!(
                "md.periodic = \"{b}\": the z boundary must be p in 2D"
            )));
        }
        p
    };
    let (mut sys, sb, masses): (System, SimBox, Vec<Option<f64>>) =
        match (from_data, md.lattice.scale) {
            (true, None) => {
                let mut d = read_data(&base.join(&md.data_file), dim)
                    .map_err(|e| bad(e.to_string()))?;
                d.simbox.periodic = periodic;
                (d.system, d.simbox, d.masses)
            }
            (false, Some(scale)) => {
                let lat = Lattice::from_lammps(&md.lattice.style, scale, sc.units)
                    .map_err(|e| bad(format!("md.lattice: {e}")))?;
                let (sb, x) = lat
                    .fill_region(md.region, None, periodic)
                    .map_err(|e| bad(format!("md.region: {e}")))?;
                let n = x.len() / dim;
                if n == 0 {
                    return Err(bad("md.region holds no lattice sites"));
                }
                let m = md.lattice.mass;
                let sys = System::new(
                    dim,
                    x,
                    vec![m; n],
                    vec![atomistic::Group::Real; n],
                    (1..=n as i64).collect(),
                )
                .map_err(|e| bad(format!("md: {e}")))?;
                (sys, sb, vec![Some(m)])
            }
            (true, Some(_)) => {
                return Err(bad(
                    "md: give exactly one of `md.data_file` or the lattice (`md.lattice.scale` + `md.region`)",
                ))
            }
            (false, None) => {
                return Err(bad(
                    "md.lattice.scale: missing: give the lattice (`md.lattice.scale`, the lattice constant in metal, the reduced density in lj; + `md.region`) or `md.data_file`",
                ))
            }
        };
    let ntypes = masses.len().max(1);
    let p = &md.potential;
    let pot = match p.style.as_str() {
        "lj" | "lj/cut" => ManyBody::LjCut(
            LjCut::new(ntypes, p.epsilon, p.sigma, p.cutoff, p.shift)
                .map_err(|e| bad(e.to_string()))?,
        ),
        "eam" | "eam/alloy" | "eam/fs" => {
            if p.file.is_empty() {
                return Err(bad(format!(
                    "md.potential.file is required for {}",
                    p.style
                )));
            }
            let path = resolve(base, &p.file);
            let eam = if p.style == "eam" {
                let files = vec![path.as_path(); ntypes];
                Eam::funcfl(&files)
            } else {
                if p.elements.len() != ntypes {
                    return Err(bad(format!(
                        "md.potential.elements: {} given, the system has {ntypes} atom types",
                        p.elements.len()
                    )));
                }
                let st = if p.style == "eam/fs" {
                    EamStyle::Fs
                } else {
                    EamStyle::Alloy
                };
                Eam::setfl(&path, st, &p.elements)
            }
            .map_err(|e| bad(e.to_string()))?;
            for i in 0..sys.n_atoms() {
                sys.mass[i] = eam.masses[sys.types[i] as usize];
            }
            ManyBody::Eam(eam)
        }
        other => {
            return Err(bad(format!(
                "md.potential.style `{other}`: expected lj (alias lj/cut), eam, eam/alloy or eam/fs"
            )))
        }
    };
    if !(md.temperature.is_finite() && md.temperature >= 0.0) {
        return Err(bad(format!(
            "md.temperature = {}: must be >= 0",
            md.temperature
        )));
    }
    if md.temperature > 0.0 {
        if from_data {
            return Err(bad(
                "md.temperature: only with a lattice (a data file brings its velocities)",
            ));
        }
        create_velocities(&mut sys, sc.units, md.temperature, md.seed);
    }
    let mut m = Md::new(
        sys,
        sb,
        sc.units,
        pot,
        md.skin,
        dt,
        threads.unwrap_or(crate::scene::worker_threads(sc.threads)),
    )
    .map_err(|e| bad(e.to_string()))?;
    let n = &md.neigh_modify;
    if n.every == 0 {
        return Err(bad("md.neigh_modify.every must be >= 1"));
    }
    m.neigh = atomistic::md::NeighModify {
        every: n.every,
        delay: n.delay,
        check: n.check,
    };
    Ok(m)
}

fn line(t: &Thermo) -> String {
    format!(
        "{:>8} {:>22.15e} {:>22.15e} {:>22.15e} {:>22.15e} {:>22.15e}",
        t.step, t.temp, t.pe, t.ke, t.etotal, t.press
    )
}

/// `atp md-run SCENE.toml [--out DIR] [--set key=value ...]`.
pub fn run_with_sets(
    positional: &[String],
    out: Option<&str>,
    sets: &[String],
) -> Result<(), Fail> {
    let [scene] = positional else {
        return Err(bad("expected exactly one SCENE.toml"));
    };
    let sc = load(scene, sets)?;
    let base = Path::new(scene)
        .parent()
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let (dt, steps) = md_steps(&sc)?;
    let mut md = build(&sc, &base, dt, None)?;
    let out = PathBuf::from(out.unwrap_or("."));
    std::fs::create_dir_all(&out).map_err(|e| (format!("{}: {e}", out.display()), 1))?;
    println!(
        "atp md-run: {} atoms, {} threads, {} steps",
        md.sys.n_atoms(),
        md.threads(),
        steps
    );
    println!(
        "{:>8} {:>22} {:>22} {:>22} {:>22} {:>22}",
        "Step", "Temp", "PotEng", "KinEng", "TotEng", "Press"
    );
    let mut thermo = Vec::new();
    let t0 = Instant::now();
    md.run(steps, sc.output.thermo_every, |t| {
        println!("{}", line(t));
        thermo.push(*t);
    })
    .map_err(|e| (e.to_string(), 1))?;
    let wall = t0.elapsed().as_secs_f64();
    let n = md.sys.n_atoms();
    let rate = n as f64 * steps as f64 / wall;
    println!(
        "wall {wall:.3} s, {rate:.4e} atom-steps/s (pair {:.3} s, neigh {:.3} s, integrate {:.3} s, {} list builds)",
        md.timings.pair, md.timings.neigh, md.timings.integrate, md.list.builds
    );
    let summary = serde_json::json!({
        "atoms": n,
        "steps": steps,
        "threads": md.threads(),
        "thermo": thermo,
        "atom_steps_per_s": rate,
        "wall_s": wall,
        "timings": md.timings,
        "list_builds": md.list.builds,
    });
    let w = |name: &str, text: String| -> Result<(), Fail> {
        std::fs::write(out.join(name), text).map_err(|e| (format!("{name}: {e}"), 1))
    };
    w(
        "summary.json",
        serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n",
    )?;
    let masses: Vec<f64> = {
        let nt = md.sys.types.iter().max().map_or(1, |&t| t as usize + 1);
        let mut m = vec![1.0; nt];
        for i in 0..n {
            m[md.sys.types[i] as usize] = md.sys.mass[i];
        }
        m
    };
    let o = &sc.output;
    if !o.write_data.is_empty() {
        w(
            &o.write_data,
            atomistic::data_file::format_data(&md.sys, &md.simbox, &masses, "atp md-run"),
        )?;
    }
    if !o.write_xyz.is_empty() {
        w(
            &o.write_xyz,
            atomistic::data_file::format_xyz(&md.sys, &md.simbox, md.step),
        )?;
    }
    if !o.write_dump.is_empty() {
        w(
            &o.write_dump,
            atomistic::data_file::format_dump(&md.sys, &md.simbox, md.step),
        )?;
    }
    Ok(())
}

const IN_LJ: &str = "units lj\natom_style atomic\nlattice fcc 0.8442\nregion box block 0 20 0 20 0 20\ncreate_box 1 box\ncreate_atoms 1 box\nmass 1 1.0\nvelocity all create 1.44 87287 loop geom\npair_style lj/cut 2.5\npair_coeff 1 1 1.0 1.0 2.5\nneighbor 0.3 bin\nneigh_modify delay 0 every 20 check no\nfix 1 all nve\n";
const IN_EAM: &str = "units metal\natom_style atomic\nlattice fcc 3.615\nregion box block 0 20 0 20 0 20\ncreate_box 1 box\ncreate_atoms 1 box\npair_style eam\npair_coeff 1 1 Cu_u3.eam\nvelocity all create 1600.0 376847 loop geom\nneighbor 1.0 bin\nneigh_modify every 1 delay 5 check yes\nfix 1 all nve\ntimestep 0.005\n";

fn lmp_rate(dir: &Path, input: &str, np: usize, steps: u64) -> Result<f64, Fail> {
    let f = dir.join(format!("in.bench{np}"));
    std::fs::write(&f, format!("{input}thermo 50\nrun {steps}\n"))
        .map_err(|e| (e.to_string(), 1))?;
    let mut cmd = if np > 1 {
        let mut c = Command::new("mpirun");
        c.args([
            "-np",
            &np.to_string(),
            "--allow-run-as-root",
            "--oversubscribe",
            "lmp",
        ]);
        c
    } else {
        Command::new("lmp")
    };
    let o = cmd
        .args(["-in", f.to_str().unwrap_or(""), "-log", "none"])
        .current_dir(dir)
        .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
        .output()
        .map_err(|e| (format!("cannot run lmp: {e}"), 1))?;
    let s = String::from_utf8_lossy(&o.stdout);
    // "Loop time of 1.23 on 1 procs for 100 steps with 32000 atoms"
    for l in s.lines() {
        if let Some(rest) = l.strip_prefix("Loop time of ") {
            let w: Vec<&str> = rest.split_whitespace().collect();
            let t: f64 = w[0].parse().unwrap_or(f64::NAN);
            let atoms: f64 = w
                .last()
                .and_then(|_| w.get(w.len() - 2))
                .and_then(|a| a.parse().ok())
                .unwrap_or(f64::NAN);
            return Ok(atoms * steps as f64 / t);
        }
    }
    Err((
        format!(
            "lmp gave no loop time: {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        1,
    ))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// `atp bench md [REPEAT] [ours]`: LAMMPS serial / `mpirun -np 2` and ours (1 and 2 threads) back
/// to back on in.lj and in.eam (32 000 atoms, 100 steps), same initial state (LAMMPS's
/// `write_data` after `velocity create`), median of `repeat` (default 3) runs each.
pub fn bench(args: &[String]) -> Result<(), Fail> {
    let repeat: usize = args.iter().find_map(|s| s.parse().ok()).unwrap_or(3).max(1);
    // `ours`: skip the LAMMPS runs (quick iteration on our engine; ratios print as NaN)
    let ours_only = args.iter().any(|a| a == "ours");
    let dir = std::env::temp_dir().join(format!("atp-bench-md-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| (e.to_string(), 1))?;
    let steps = 100u64;
    println!("atp bench md: 32000 atoms, {steps} steps, median of {repeat} runs (atom-steps/s)");
    println!(
        "{:<6} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10}",
        "case", "lmp 1", "lmp -np 2", "atp 1 thr", "atp 2 thr", "1thr/lmp1", "2thr/np2"
    );
    for (name, input, units, pair) in [
        (
            "lj",
            IN_LJ,
            "lj",
            "skin = 0.3\nneigh_modify = { every = 20, delay = 0, check = false }\n[md.potential]\nstyle = \"lj\"\ncutoff = 2.5",
        ),
        (
            "eam",
            IN_EAM,
            "metal",
            "skin = 1.0\nneigh_modify = { every = 1, delay = 5, check = true }\n[md.potential]\nstyle = \"eam\"\nfile = \"Cu_u3.eam\"",
        ),
    ] {
        // the common initial state
        let f = dir.join("in.state");
        std::fs::write(&f, format!("{input}write_data state_{name}.data\n"))
            .map_err(|e| (e.to_string(), 1))?;
        let o = Command::new("lmp")
            .args(["-in", "in.state", "-log", "none", "-screen", "none"])
            .current_dir(&dir)
            .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
            .status()
            .map_err(|e| (format!("cannot run lmp: {e}"), 1))?;
        if !o.success() {
            return Err(("lmp failed writing the initial state".into(), 1));
        }
        let scene = dir.join(format!("{name}.toml"));
        std::fs::write(
            &scene,
            format!("units = \"{units}\"\n[time]\ndt = 0.005\nsteps = {steps}\n[output]\nthermo_every = 0\n[md]\ndata_file = \"state_{name}.data\"\n{pair}\n"),
        )
        .map_err(|e| (e.to_string(), 1))?;
        let sc = load(scene.to_str().unwrap_or(""), &[])?;
        let (dt, _) = md_steps(&sc)?;
        let mut r = [vec![], vec![], vec![], vec![]];
        let mut timings = Vec::new();
        for _ in 0..repeat {
            if ours_only {
                r[0].push(f64::NAN);
                r[1].push(f64::NAN);
            } else {
                r[0].push(lmp_rate(&dir, input, 1, steps)?);
                r[1].push(lmp_rate(&dir, input, 2, steps)?);
            }
            for (k, th) in [(2usize, 1usize), (3, 2)] {
                let mut md = build(&sc, &dir, dt, Some(th))?;
                let t0 = Instant::now();
                md.run(steps, 0, |_| {}).map_err(|e| (e.to_string(), 1))?;
                let wall = t0.elapsed().as_secs_f64();
                r[k].push(md.sys.n_atoms() as f64 * steps as f64 / wall);
                timings.push((th, wall, md.timings, md.list.builds));
            }
        }
        let m: Vec<f64> = r.into_iter().map(median).collect();
        println!(
            "{:<6} {:>12.3e} {:>12.3e} {:>12.3e} {:>12.3e} {:>10.2} {:>10.2}",
            name,
            m[0],
            m[1],
            m[2],
            m[3],
            m[2] / m[0],
            m[3] / m[1]
        );
        for th in [1, 2] {
            // the run of median wall time for this thread count
            let mut runs: Vec<_> = timings.iter().filter(|t| t.0 == th).collect();
            runs.sort_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((th, wall, t, b)) = runs.get(runs.len() / 2) {
                println!(
                    "       ours {th} thr, median run: wall {wall:.3} s = pair {:.3} + neigh {:.3} + integrate {:.3} s, {b} list builds",
                    t.pair, t.neigh, t.integrate
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::continuum_run::leaf_keys;
    use std::collections::BTreeSet;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    /// The shipped md-run scenes and the md-run test fixtures.
    fn shipped() -> Vec<String> {
        let mut v = Vec::new();
        for d in ["scenes/md", "tests/md/bad"] {
            for e in std::fs::read_dir(root().join(d)).expect("dir") {
                let p = e.expect("entry").path();
                if p.extension().is_some_and(|x| x == "toml") {
                    v.push(p.display().to_string());
                }
            }
        }
        v.sort();
        v
    }

    fn to_table(s: &Scene) -> toml::Table {
        match toml::Value::try_from(s).expect("serialise") {
            toml::Value::Table(t) => t,
            _ => unreachable!(),
        }
    }

    /// Every leaf key of the default scene (with a lattice scale), and of every shipped scene and
    /// fixture has a KEY_DOCS entry; every entry is such a key.
    #[test]
    fn md_run_key_docs_cover_every_key_of_the_default_and_shipped_scenes() {
        let docs = crate::continuum_run::docs_set(KEY_DOCS);
        let mut full = Scene {
            units: Units::Lj,
            threads: 1,
            time: Time::default(),
            md: MdScene::default(),
            output: Output::default(),
        };
        full.md.lattice.scale = Some(1.0);
        let mut seen = BTreeSet::new();
        leaf_keys(&to_table(&full), "", &mut seen);
        for k in &seen {
            assert!(
                docs.contains(k),
                "default scene key `{k}` has no KEY_DOCS entry"
            );
        }
        let shipped = shipped();
        assert!(shipped.len() >= 9);
        crate::continuum_run::check_shipped(
            &docs,
            &shipped,
            &mut seen,
            &|t, p| migrate(t, p).ok().flatten().is_some(),
            &|p| load(p, &[]).map(|_| ()).map_err(|e| e.0),
        );
        let stale: Vec<&String> = docs.difference(&seen).collect();
        assert!(stale.is_empty(), "KEY_DOCS entries for no key: {stale:?}");
    }

    /// The pre-issue-10 lj bench scene (as at 1d231e2) migrates to exactly the shipped one.
    #[test]
    fn md_run_old_layout_migrates_to_the_shipped_lj_bench() {
        let old = r#"units = "lj"
[md]
lattice = { style = "fcc", scale = 0.8442 }
region = [0, 20, 0, 20, 0, 20]
mass = 1.0
velocity = { temperature = 1.44, seed = 87287 }
pair = { style = "lj/cut", cutoff = 2.5 }
skin = 0.3
timestep = 0.005
steps = 100
thermo_every = 50
threads = 2
"#;
        let d = std::env::temp_dir().join(format!("atp-md-run-old-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("tmp");
        let f = d.join("old.toml");
        std::fs::write(&f, old).expect("write");
        let mut t: toml::Table = old.parse().expect("old");
        let note = migrate(&mut t, "old.toml").ok().flatten().expect("a note");
        for moved in [
            "`md.pair` is now `[md.potential]`",
            "`md.timestep` is `time.dt`",
            "`md.velocity = { temperature, seed }` is `md.temperature`, `md.seed`",
            "`md.threads` is `threads`",
        ] {
            assert!(note.contains(moved), "{note}");
        }
        let mut migrated = load(f.to_str().unwrap_or(""), &[]).expect("migrated");
        let path = root().join("scenes/md/lj-bench.toml").display().to_string();
        let shipped = load(&path, &[]).unwrap_or_else(|e| panic!("{}", e.0));
        // `lj/cut` is an alias of `lj`.
        assert_eq!(migrated.md.potential.style, "lj/cut");
        migrated.md.potential.style = "lj".into();
        assert_eq!(to_table(&migrated), to_table(&shipped));
        let _ = std::fs::remove_dir_all(&d);
    }

    /// Unit-dependent defaults (LAMMPS's) and the steps from t_end / n_sub.
    #[test]
    fn md_run_defaults_follow_the_units() {
        let d = std::env::temp_dir().join(format!("atp-md-run-def-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("tmp");
        let f = d.join("metal.toml");
        std::fs::write(
            &f,
            "units = \"metal\"\n[time]\nt_end = 0.5\n[md]\nn_sub = 2\n",
        )
        .expect("write");
        let p = f.to_str().unwrap_or("");
        let sc = load(p, &[]).expect("load");
        assert_eq!((sc.time.dt, sc.md.skin, sc.time.steps), (0.001, 1.0, 0));
        assert_eq!(md_steps(&sc).expect("steps"), (0.0005, 1000));
        let (r, def) = resolved(p, &[]).expect("resolved");
        assert_eq!(def["md"]["skin"].as_float(), Some(1.0));
        assert_eq!(r["time"]["dt"].as_float(), Some(0.001));
        assert!(
            def["units"].as_str() == Some("metal")
                && !def["md"]["lattice"]
                    .as_table()
                    .is_some_and(|l| l.contains_key("scale"))
        );
        let sc = load(p, &["time.steps=7".into()]).expect("load");
        assert_eq!(md_steps(&sc).expect("steps"), (0.0005, 14));
        std::fs::write(&f, "[md.lattice]\nscale = 0.8442\n").expect("write");
        let sc = load(p, &[]).expect("units default");
        assert_eq!(
            (sc.units, sc.time.dt, sc.md.skin, sc.time.steps),
            (Units::Lj, 0.005, 0.3, 100)
        );
        std::fs::write(&f, "units = \"si\"\n").expect("write");
        let e = load(p, &[]).expect_err("units si");
        assert!(e.0.contains("key `units`"), "{}", e.0);
        let _ = std::fs::remove_dir_all(&d);
    }
}
