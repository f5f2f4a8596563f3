//! Scenes (DESIGN §4): TOML, every key with a default, a unit and a doc line; unknown keys are errors.
//! `--set a.b.c=value` overrides any key, typed by this schema. Errors are one line naming the key.
//!
//! Units: the scene's unit system (`units`); for `lj` and the chain, length is the lattice spacing a
//! unless the potential sets another equilibrium distance, mass the atom mass, time 1/ω with ω = √(k/m)
//! for the harmonic chain.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// A scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// Unit system: `"lj"` (reduced) or `"metal"` (Å, ps, eV, amu, K). Default `"lj"`.
    pub units: UnitsKey,
    /// `"coupled"` (continuum + md + bridge) or `"fullmd"` (all-atom reference, md only). Default `"coupled"`.
    pub mode: Mode,
    /// Time stepping.
    pub time: TimeKeys,
    /// The particle bar.
    pub continuum: ContinuumKeys,
    /// The atomistic chain.
    pub md: MdKeys,
    /// The boundary of Ω_md.
    pub boundary: BoundaryKeys,
    /// The initial wave packet.
    pub packet: PacketKeys,
    /// Bus settings.
    pub bus: BusKeys,
    /// A 2D lattice scene (a file with a `[lattice]` table, [`crate::scene2d`]): `mode`, `time` and `bus`
    /// above are copied from it and the 1D tables are unused.
    #[serde(skip)]
    pub lattice2d: Option<Box<crate::scene2d::Lattice2dScene>>,
}

/// Unit system key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UnitsKey {
    /// Reduced units.
    Lj,
    /// LAMMPS metal units.
    Metal,
}

/// What runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Continuum over the whole body, MD in Ω_md, bridge between.
    Coupled,
    /// All atoms over the whole body (the reference): no continuum, no bridge.
    Fullmd,
}

/// `[time]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeKeys {
    /// Particle time step Δt, time. Default 1.0. Must not exceed the continuum's stable limit.
    pub dt: f64,
    /// Number of particle steps. Default 400.
    pub steps: u64,
}

/// `[continuum]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuumKeys {
    /// Left end of the bar, length. Default −300.
    pub x_min: f64,
    /// Right end of the bar, length. Default 300.
    pub x_max: f64,
    /// Particle spacing h, length. Default 5. The ends of Ω_md must fall on particles.
    pub spacing: f64,
    /// Kernel support radius in units of h. Default 2.0.
    pub support_factor: f64,
    /// Gauss points per background cell (1..=8). Default 5.
    pub gauss: usize,
}

/// `[md]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MdKeys {
    /// Lattice index of the first real atom (position first·a). Default −100.
    pub first: i64,
    /// Lattice index of the last real atom. Default 100.
    pub last: i64,
    /// Atom mass, mass. Default 1.
    pub mass: f64,
    /// MD steps per particle step (δt = Δt/n_sub). Default 20.
    pub n_sub: u32,
    /// Nearest-neighbour pair potential.
    pub potential: PotentialKeys,
}

/// `[md.potential]`: nearest-neighbour interaction of the chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialKeys {
    /// `"harmonic"`, `"lj"` or `"morse"`. Default `"harmonic"`.
    pub style: PotentialStyle,
    /// Harmonic spring constant k, energy/length². Default 1.
    pub k: f64,
    /// Harmonic and Morse equilibrium distance r0 (= lattice spacing a), length. Default 1.
    pub r0: f64,
    /// LJ well depth ε, energy. Default 1.
    pub epsilon: f64,
    /// LJ σ, length (a = 2^{1/6}σ). Default 2^{−1/6}, so that a = 1.
    pub sigma: f64,
    /// Morse well depth D0, energy. Default 1.
    pub d0: f64,
    /// Morse width α, 1/length. Default 1/√2, so that φ''(r0) = 2D0α² = 1.
    pub alpha: f64,
}

/// Potential style.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PotentialStyle {
    /// φ = ½k(r−r0)².
    Harmonic,
    /// φ = 4ε[(σ/r)¹²−(σ/r)⁶].
    Lj,
    /// φ = D0[e^{−2α(r−r0)} − 2e^{−α(r−r0)}].
    Morse,
}

/// `[boundary]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundaryKeys {
    /// `"thk"` (absorbing), `"fixed"` (ghosts at rest) or `"free"` (no ghosts). Default `"thk"`.
    #[serde(rename = "type")]
    pub kind: BoundaryType,
    /// THK kernel: `"exact"` (closed form of the harmonic chain) or `"numeric"` (impulse response of the
    /// eliminated half-lattice under the MD integrator). Default `"exact"`.
    pub kernel: KernelType,
    /// `"velocity"` or `"displacement"` form. Default `"velocity"` (stable under truncation).
    pub form: FormType,
    /// Truncation time t_c of the kernel, time; 0 = the whole run. Default 0.
    pub t_c: f64,
}

/// Boundary type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundaryType {
    /// Time-history kernel.
    Thk,
    /// Fixed ghosts.
    Fixed,
    /// No ghosts.
    Free,
}

/// Kernel type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KernelType {
    /// Closed form.
    Exact,
    /// Computed from the lattice.
    Numeric,
}

/// Kernel form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FormType {
    /// Velocity form.
    Velocity,
    /// Displacement form.
    Displacement,
}

/// `[packet]`: the Wagner–Liu packet u(x) = A/(A−u_c)·(1 + b·cos(2π(x−x0)/H))·(A·e^{−((x−x0)/σ)²} − u_c)
/// for |x−x0| ≤ 5σ, u_c = A·e^{−25}, zero initial velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PacketKeys {
    /// Amplitude A, in lattice spacings. Default 0.15.
    pub amplitude: f64,
    /// Width σ, in lattice spacings. Default 15.
    pub sigma: f64,
    /// Wavelength H of the fine modulation, in lattice spacings; 0 = σ/4. Default 0.
    pub wavelength: f64,
    /// Modulation depth b. Default 0.1.
    pub modulation: f64,
    /// Centre x0, in lattice spacings. Default 0. The packet must lie inside Ω_md.
    pub center: f64,
}

/// `[bus]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusKeys {
    /// Timeout of every wait, seconds. Default 60.
    pub timeout_s: f64,
    /// The recorder closes and flushes its chunk every this many particle steps. Default 10.
    pub flush_every: u64,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            units: UnitsKey::Lj,
            mode: Mode::Coupled,
            time: TimeKeys::default(),
            continuum: ContinuumKeys::default(),
            md: MdKeys::default(),
            boundary: BoundaryKeys::default(),
            packet: PacketKeys::default(),
            bus: BusKeys::default(),
            lattice2d: None,
        }
    }
}
impl Default for TimeKeys {
    fn default() -> Self {
        TimeKeys {
            dt: 1.0,
            steps: 400,
        }
    }
}
impl Default for ContinuumKeys {
    fn default() -> Self {
        ContinuumKeys {
            x_min: -300.0,
            x_max: 300.0,
            spacing: 5.0,
            support_factor: 2.0,
            gauss: 5,
        }
    }
}
impl Default for MdKeys {
    fn default() -> Self {
        MdKeys {
            first: -100,
            last: 100,
            mass: 1.0,
            n_sub: 20,
            potential: PotentialKeys::default(),
        }
    }
}
impl Default for PotentialKeys {
    fn default() -> Self {
        PotentialKeys {
            style: PotentialStyle::Harmonic,
            k: 1.0,
            r0: 1.0,
            epsilon: 1.0,
            sigma: 2f64.powf(-1.0 / 6.0),
            d0: 1.0,
            alpha: std::f64::consts::FRAC_1_SQRT_2,
        }
    }
}
impl Default for BoundaryKeys {
    fn default() -> Self {
        BoundaryKeys {
            kind: BoundaryType::Thk,
            kernel: KernelType::Exact,
            form: FormType::Velocity,
            t_c: 0.0,
        }
    }
}
impl Default for PacketKeys {
    fn default() -> Self {
        PacketKeys {
            amplitude: 0.15,
            sigma: 15.0,
            wavelength: 0.0,
            modulation: 0.1,
            center: 0.0,
        }
    }
}
impl Default for BusKeys {
    fn default() -> Self {
        BusKeys {
            timeout_s: 60.0,
            flush_every: 10,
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

fn err(s: impl Into<String>) -> SceneError {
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
fn from_table<T: serde::de::DeserializeOwned>(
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

/// Loads a scene file with `--set` overrides and validates it.
pub fn load(path: &Path, sets: &[String]) -> Result<Scene, SceneError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| err(format!("{}: {e}", path.display())))?;
    load_str(&text, &path.display().to_string(), sets)
}

/// [`load`] from text; `origin` names the source in errors.
pub fn load_str(text: &str, origin: &str, sets: &[String]) -> Result<Scene, SceneError> {
    let is_2d = text
        .parse::<toml::Table>()
        .is_ok_and(|t| t.contains_key("lattice"));
    if is_2d {
        let l: crate::scene2d::Lattice2dScene = load_typed(text, origin, sets)?;
        l.validate()
            .map_err(|e| err(format!("{origin}: {}", e.0)))?;
        return Ok(Scene::from_2d(l));
    }
    let scene: Scene = load_typed(text, origin, sets)?;
    scene.validate()?;
    Ok(scene)
}

/// Any scene type from text with `--set` overrides (not validated): TOML syntax errors and unknown keys of
/// the file with their line, errors after `--set` naming the key path.
pub fn load_typed<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
    sets: &[String],
) -> Result<T, SceneError> {
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
        let msg = e.message().replace('\n', " ");
        match line {
            Some(l) => err(format!("{origin}:{l}: {msg}")),
            None => err(format!("{origin}: {msg}")),
        }
    })?;
    // Unknown keys of the file itself, with a line number.
    if let Err(e) = from_table::<T>(table.clone(), origin) {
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

/// Serialises a scene back to TOML (the resolved scene every child process reads).
pub fn to_toml(scene: &Scene) -> String {
    match &scene.lattice2d {
        Some(l) => toml::to_string(l.as_ref()).unwrap_or_default(),
        None => toml::to_string(scene).unwrap_or_default(),
    }
}

impl Scene {
    /// The run-level view of a 2D lattice scene (mode, time, bus copied; the scene kept whole).
    pub fn from_2d(l: crate::scene2d::Lattice2dScene) -> Scene {
        Scene {
            mode: l.mode,
            time: TimeKeys {
                dt: l.time.dt,
                steps: l.time.steps,
            },
            bus: l.bus.clone(),
            lattice2d: Some(Box::new(l)),
            ..Scene::default()
        }
    }

    /// Roles this scene runs (the recorder comes on top).
    pub fn roles(&self) -> Vec<schemas::Role> {
        use schemas::Role;
        match self.mode {
            Mode::Coupled => vec![Role::Continuum, Role::Md, Role::Bridge],
            Mode::Fullmd => vec![Role::Md],
        }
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
        self.time.dt / self.md.n_sub as f64
    }

    /// Lattice spacing a = equilibrium distance of the potential, length.
    pub fn lattice_constant(&self) -> f64 {
        let p = &self.md.potential;
        match p.style {
            PotentialStyle::Harmonic | PotentialStyle::Morse => p.r0,
            PotentialStyle::Lj => 2f64.powf(1.0 / 6.0) * p.sigma,
        }
    }

    /// Checks every value against its meaning; the first violation as one line naming the key.
    pub fn validate(&self) -> Result<(), SceneError> {
        let pos = |name: &str, v: f64| positive_key(name, v).map(|_| ());
        pos("time.dt", self.time.dt)?;
        if self.time.steps == 0 {
            return Err(err("key `time.steps` = 0: must be at least 1"));
        }
        pos("md.mass", self.md.mass)?;
        if self.md.n_sub == 0 {
            return Err(err("key `md.n_sub` = 0: must be at least 1"));
        }
        let p = &self.md.potential;
        match p.style {
            PotentialStyle::Harmonic => {
                pos("md.potential.k", p.k)?;
                pos("md.potential.r0", p.r0)?;
            }
            PotentialStyle::Lj => {
                pos("md.potential.epsilon", p.epsilon)?;
                pos("md.potential.sigma", p.sigma)?;
            }
            PotentialStyle::Morse => {
                pos("md.potential.d0", p.d0)?;
                pos("md.potential.alpha", p.alpha)?;
                pos("md.potential.r0", p.r0)?;
            }
        }
        if self.md.last <= self.md.first {
            return Err(err(format!(
                "keys `md.first` = {} and `md.last` = {}: need first < last",
                self.md.first, self.md.last
            )));
        }
        pos("packet.amplitude", self.packet.amplitude)?;
        pos("packet.sigma", self.packet.sigma)?;
        if self.packet.wavelength < 0.0 || !self.packet.wavelength.is_finite() {
            return Err(err(format!(
                "key `packet.wavelength` = {}: must be ≥ 0",
                self.packet.wavelength
            )));
        }
        let a = self.lattice_constant();
        let (lo, hi) = (self.md.first as f64 * a, self.md.last as f64 * a);
        let (plo, phi) = (
            (self.packet.center - 5.0 * self.packet.sigma) * a,
            (self.packet.center + 5.0 * self.packet.sigma) * a,
        );
        if plo < lo || phi > hi {
            return Err(err(format!(
                "keys `packet.center`/`packet.sigma`: the packet spans [{plo}, {phi}], outside Ω_md = [{lo}, {hi}]"
            )));
        }
        pos("bus.timeout_s", self.bus.timeout_s)?;
        if self.bus.flush_every == 0 {
            return Err(err("key `bus.flush_every` = 0: must be at least 1"));
        }
        if !(self.boundary.t_c.is_finite() && self.boundary.t_c >= 0.0) {
            return Err(err(format!(
                "key `boundary.t_c` = {}: must be ≥ 0 (0 = whole run)",
                self.boundary.t_c
            )));
        }
        if self.mode == Mode::Coupled {
            let c = &self.continuum;
            pos("continuum.spacing", c.spacing)?;
            pos("continuum.support_factor", c.support_factor)?;
            if !(1..=8).contains(&c.gauss) {
                return Err(err(format!(
                    "key `continuum.gauss` = {}: must be in 1..=8",
                    c.gauss
                )));
            }
            if c.x_max <= c.x_min {
                return Err(err(
                    "keys `continuum.x_min`/`continuum.x_max`: need x_min < x_max",
                ));
            }
            let on_grid = |x: f64| {
                ((x - c.x_min) / c.spacing - ((x - c.x_min) / c.spacing).round()).abs() < 1e-9
            };
            if !on_grid(lo) || !on_grid(hi) || lo - a < c.x_min || hi + a > c.x_max {
                return Err(err(format!(
                    "keys `md.first`/`md.last`: the ends of Ω_md ({lo}, {hi}) must lie on particles of the bar \
                     (x_min + j·spacing) inside [{}, {}]",
                    c.x_min, c.x_max
                )));
            }
        }
        crate::physics::check_stability(self)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str, sets: &[&str]) -> Result<Scene, SceneError> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        load_str(text, "t.toml", &sets)
    }

    #[test]
    fn the_empty_scene_is_the_default_and_valid() {
        assert_eq!(load("", &[]).unwrap(), Scene::default());
    }

    #[test]
    fn committed_scenes_load() {
        for f in ["chain1d.toml", "chain1d-fullmd.toml"] {
            let p = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../scenes")
                .join(f);
            super::load(&p, &[]).unwrap_or_else(|e| panic!("{f}: {e}"));
        }
    }

    #[test]
    fn set_is_typed_by_the_schema() {
        let s = load(
            "",
            &[
                "time.dt=0.5",
                "md.n_sub=10",
                "boundary.type=fixed",
                "packet.sigma=12",
            ],
        )
        .unwrap();
        assert_eq!(s.time.dt, 0.5);
        assert_eq!(s.md.n_sub, 10);
        assert_eq!(s.boundary.kind, BoundaryType::Fixed);
        assert_eq!(s.packet.sigma, 12.0);
        // An integer where a float is expected is accepted; a string where an integer is expected is not.
        assert_eq!(load("", &["time.dt=1"]).unwrap().time.dt, 1.0);
        let e = load("", &["md.n_sub=abc"]).unwrap_err().0;
        assert!(e.contains("md.n_sub") && e.contains("invalid type"), "{e}");
    }

    #[test]
    fn errors_name_the_key_in_one_line() {
        let cases: &[(&str, &[&str], &str)] = &[
            (
                "[md]\nmasss = 1.0\n",
                &[],
                "t.toml:2: key `md.masss`: unknown field `masss`",
            ),
            ("", &["nosuch.key=1"], "unknown field `nosuch`"),
            ("", &["time.dt"], "expected key=value"),
            ("", &["=3"], "malformed key"),
            ("[md]\nmass = -1.0\n", &[], "key `md.mass` = -1"),
            (
                "[time]\ndt = 8.0\n",
                &[],
                "key `time.dt` = 8: above the stable limit",
            ),
            ("", &["md.n_sub=1"], "key `md.n_sub` = 1"),
            (
                "",
                &["boundary.form=displacement", "boundary.t_c=3"],
                "boundary.t_c",
            ),
            ("", &["packet.sigma=30"], "outside Ω_md"),
            ("", &["md.first=-99"], "must lie on particles"),
            ("time = [\n", &[], "t.toml:1:"),
        ];
        for (text, sets, want) in cases {
            let e = load(text, sets).unwrap_err().0;
            assert!(e.contains(want), "{text:?} {sets:?}: {e}");
            assert_eq!(e.lines().count(), 1, "{e}");
        }
    }

    #[test]
    fn the_resolved_scene_round_trips() {
        let s = load("", &["boundary.kernel=numeric", "boundary.t_c=10"]).unwrap();
        assert_eq!(load(&to_toml(&s), &[]).unwrap(), s);
    }
}
