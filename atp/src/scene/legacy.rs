//! The migration path for scenes in the language before issue 10: the 1D chain dialect (`mode`,
//! `[md] first/last/mass`, `[md.potential]`, `[continuum] x_min/...`) and the 2D lattice dialect (top-level
//! `[lattice]`, `[potential]`, `mode`). Recordings made before issue 10 carry their scene in that language
//! (replay, resume and summaries read it), and users may have such files.
//!
//! A legacy table is first completed with the old dialect's defaults (so that a key the file left out
//! keeps its old default value), then every key is moved to its place in the new language; a key the old
//! dialect did not know is an error naming it, as before. One line on stderr (once per process) says
//! which keys moved.

use super::{err, from_table, SceneError};
use std::sync::atomic::{AtomicBool, Ordering};
use toml::{Table, Value};

/// The old dialect of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    /// The 1D chain scene (`scene.rs` before issue 10).
    Chain,
    /// The 2D lattice scene (`scene2d.rs` before issue 10).
    Lattice2d,
}

/// The old 1D dialect's defaults (every key).
const CHAIN_DEFAULTS: &str = r#"
units = "lj"
mode = "coupled"
[time]
dt = 1.0
steps = 400
[continuum]
x_min = -300.0
x_max = 300.0
spacing = 5.0
support_factor = 2.0
gauss = 5
[md]
first = -100
last = 100
mass = 1.0
n_sub = 20
[md.potential]
style = "harmonic"
k = 1.0
r0 = 1.0
epsilon = 1.0
sigma = 0.8908987181403393
d0 = 1.0
alpha = 0.7071067811865476
[boundary]
type = "thk"
kernel = "exact"
form = "velocity"
t_c = 0.0
[packet]
amplitude = 0.15
sigma = 15.0
wavelength = 0.0
modulation = 0.1
center = 0.0
[bus]
timeout_s = 300.0
flush_every = 10
"#;

/// The old 2D dialect's defaults (every key).
const LATTICE2D_DEFAULTS: &str = r#"
units = "lj"
mode = "coupled"
threads = 1
[time]
dt = 0.132
steps = 120
[lattice]
style = "hex"
a = 1.122462048309373
mass = 1.0
atoms_per_row = 32
[potential]
style = "lj"
epsilon = 1.0
sigma = 1.0
cutoff = 1.5
[md]
rows = 24
columns = 0
n_sub = 5
skin = 0.2
pad_rows = 0
temperature = 0.0
seed = 1
[continuum]
atoms_per_spacing = 4
below = 80.0
above = 80.0
beside = 80.0
support_factor = 2.0
gauss = 2
edges = "held"
dt_safety = 1.0
[boundary]
type = "thk"
kernel = "static_split"
t_c = 10.6
neighbours = "all"
taper = "abrupt"
probe_steps = 3000
cache_dir = "out/kernels"
[packet]
amplitude = 1e-3
sigma = 3.0
wavelength = 2.5
modulation = 0.5
center = []
[strain]
gradient = [0.0, 0.0, 0.0, 0.0]
[thermal]
enabled = false
cells = [4, 2]
nodes_per_cell = [2, 2]
kappa = 20.0
grid_kappa = 0.0
hot_temperature = 0.05
hot_edges = "both"
[bus]
timeout_s = 300.0
flush_every = 10
"#;

/// The old dialect of `table`, if it is one: a top-level `[lattice]` (2D) or `mode` key (1D).
pub fn detect(table: &Table) -> Option<Dialect> {
    // A file with keys of the new language is read as one (an old key in it is then an unknown key,
    // named with its line), not migrated.
    let md = table.get("md").and_then(Value::as_table);
    let new_md = md.is_some_and(|m| m.contains_key("lattice") || m.contains_key("engine"));
    let new_continuum = table
        .get("continuum")
        .and_then(Value::as_table)
        .is_some_and(|c| c.contains_key("model"));
    if new_md || new_continuum {
        return None;
    }
    if table.contains_key("lattice") || table.contains_key("potential") {
        Some(Dialect::Lattice2d)
    } else if table.contains_key("mode") {
        Some(Dialect::Chain)
    } else {
        None
    }
}

static NOTED: AtomicBool = AtomicBool::new(false);

/// Rewrites an old-dialect table into the new language (module docs).
/// `note`: say once on stderr that the file is in the old language (not for recordings' attachments).
pub fn migrate(
    table: Table,
    dialect: Dialect,
    origin: &str,
    note: bool,
) -> Result<Table, SceneError> {
    let defaults: Table = match dialect {
        Dialect::Chain => CHAIN_DEFAULTS,
        Dialect::Lattice2d => LATTICE2D_DEFAULTS,
    }
    .parse()
    .map_err(|e| err(format!("legacy defaults: {e}")))?;
    check_known(&table, &defaults, "", origin)?;
    let mut old = defaults;
    merge(&mut old, table);
    let new = match dialect {
        Dialect::Chain => chain(old, origin)?,
        Dialect::Lattice2d => lattice2d(old, origin)?,
    };
    if note && !NOTED.swap(true, Ordering::Relaxed) {
        eprintln!(
            "atp: {origin} is in the scene language before issue 10 (read through the migration path): {}",
            match dialect {
                Dialect::Chain =>
                    "`mode = \"fullmd\"` is now a scene without `[continuum]`, `md.mass` is `md.lattice.mass`, `[continuum]` gains `model = \"bar\"`, `packet.center` is `[x]` in length (README \"Scene keys\")",
                Dialect::Lattice2d =>
                    "`[lattice]` is `[md.lattice]`, `[potential]` is `[md.potential]`, `mode = \"fullmd\"` is a scene without `[continuum]`, `boundary.type = \"fixed\"` is `\"coarse\"`, `[continuum]` gains `model = \"plate\"` (README \"Scene keys\")",
            }
        );
    }
    // Type errors of the old values, named by their new keys.
    from_table::<super::Scene>(new.clone(), origin)?;
    Ok(new)
}

/// Every key of `t` must be a key of the old dialect (`d`); the first unknown one is an error.
fn check_known(t: &Table, d: &Table, prefix: &str, origin: &str) -> Result<(), SceneError> {
    for (k, v) in t {
        let path = format!("{prefix}{k}");
        match (d.get(k), v) {
            (None, _) => return Err(err(format!("{origin}: key `{path}`: unknown field `{k}`"))),
            (Some(Value::Table(dt)), Value::Table(vt)) => {
                check_known(vt, dt, &format!("{path}."), origin)?
            }
            _ => {}
        }
    }
    Ok(())
}

/// `over` merged into `base`, tables recursively.
fn merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn take_table(t: &mut Table, k: &str) -> Table {
    match t.remove(k) {
        Some(Value::Table(x)) => x,
        _ => Table::new(),
    }
}

fn mode_fullmd(t: &Table, origin: &str) -> Result<bool, SceneError> {
    match t.get("mode").and_then(Value::as_str) {
        Some("coupled") => Ok(false),
        Some("fullmd") => Ok(true),
        other => Err(err(format!(
            "{origin}: key `mode` = {other:?}: expected \"coupled\" or \"fullmd\""
        ))),
    }
}

fn as_f64(v: Option<&Value>) -> Option<f64> {
    match v {
        Some(Value::Float(x)) => Some(*x),
        Some(Value::Integer(i)) => Some(*i as f64),
        _ => None,
    }
}

fn chain(mut old: Table, origin: &str) -> Result<Table, SceneError> {
    let fullmd = mode_fullmd(&old, origin)?;
    let mut new = Table::new();
    for k in ["units", "time", "bus"] {
        if let Some(v) = old.remove(k) {
            new.insert(k.into(), v);
        }
    }
    let mut md = take_table(&mut old, "md");
    let pot = take_table(&mut md, "potential");
    let mut lattice = Table::new();
    lattice.insert("style".into(), Value::String("chain".into()));
    lattice.insert("a".into(), Value::Float(0.0));
    if let Some(m) = md.remove("mass") {
        lattice.insert("mass".into(), m);
    }
    // The old chain computed a from the potential (r0, or 2^{1/6}σ for LJ): a = 0 says the same.
    let style = pot.get("style").and_then(Value::as_str).unwrap_or("");
    let a = match style {
        "lj" => 2f64.powf(1.0 / 6.0) * as_f64(pot.get("sigma")).unwrap_or(f64::NAN),
        _ => as_f64(pot.get("r0")).unwrap_or(f64::NAN),
    };
    md.insert("lattice".into(), Value::Table(lattice));
    md.insert("potential".into(), Value::Table(pot));
    new.insert("md".into(), Value::Table(md));
    let mut cont = take_table(&mut old, "continuum");
    if !fullmd {
        cont.insert("model".into(), Value::String("bar".into()));
        new.insert("continuum".into(), Value::Table(cont));
    }
    let boundary = take_table(&mut old, "boundary");
    new.insert("boundary".into(), Value::Table(boundary));
    let mut packet = take_table(&mut old, "packet");
    // Old centre: lattice spacings; new: length.
    let c = as_f64(packet.get("center")).unwrap_or(0.0);
    packet.insert("center".into(), Value::Array(vec![Value::Float(c * a)]));
    new.insert("packet".into(), Value::Table(packet));
    Ok(new)
}

fn lattice2d(mut old: Table, origin: &str) -> Result<Table, SceneError> {
    let fullmd = mode_fullmd(&old, origin)?;
    let mut new = Table::new();
    for k in [
        "units", "threads", "time", "bus", "packet", "strain", "thermal",
    ] {
        if let Some(v) = old.remove(k) {
            new.insert(k.into(), v);
        }
    }
    let mut md = take_table(&mut old, "md");
    md.insert(
        "lattice".into(),
        Value::Table(take_table(&mut old, "lattice")),
    );
    md.insert(
        "potential".into(),
        Value::Table(take_table(&mut old, "potential")),
    );
    new.insert("md".into(), Value::Table(md));
    let mut cont = take_table(&mut old, "continuum");
    if !fullmd {
        cont.insert("model".into(), Value::String("plate".into()));
        new.insert("continuum".into(), Value::Table(cont));
    }
    let mut boundary = take_table(&mut old, "boundary");
    if boundary.get("type").and_then(Value::as_str) == Some("fixed") {
        // The old 2D "fixed" drove the ghosts with the coarse field (no fine part).
        boundary.insert("type".into(), Value::String("coarse".into()));
    }
    new.insert("boundary".into(), Value::Table(boundary));
    Ok(new)
}
