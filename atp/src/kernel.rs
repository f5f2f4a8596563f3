//! `atp kernel SCENE`: computes (or loads from the on-disk cache) the 2D time-history kernels of a
//! hexagonal-lattice scene and reports their static gain, decay, cost, stability and the time taken
//! (issue 5). Reads a hex-lattice scene of the one scene language (e.g. `scenes/lattice2d.toml`): the
//! kernels follow from `[md.lattice]`, `[md.potential]`, `[time]`/`[md]` (δt = Δt/n_sub) and `[boundary]`.
//!
//! Units: `lj` (reduced: length σ, energy ε, mass m, time σ√(m/ε)).

use crate::components::kernels::hex_spec;
use crate::scene::{self, Lattice};
use bridge::thk::kernel_report;
use std::path::Path;

/// `atp kernel SCENE [--set key=value ...]`: prints the report; exit 2 on a bad scene or a kernel the
/// bridge refuses (unstable, bad gain), 1 on a cache directory that cannot be written.
pub fn cli(positional: &[String], sets: &[String]) -> Result<(), (String, u8)> {
    let [path] = positional else {
        return Err(("atp kernel: expected exactly one SCENE".into(), 2));
    };
    let text = std::fs::read_to_string(path).map_err(|e| (format!("{path}: {e}"), 2))?;
    let sc = scene::load_str(&text, path, sets).map_err(|e| (e.0, 2))?;
    if sc.lattice().map_err(|e| (e.0, 2))? != Lattice::Hex {
        return Err((format!("{path}: `atp kernel` reports the hex lattice's kernels (md.lattice.style = \"hex\")"), 2));
    }
    let spec = hex_spec(&sc).map_err(|e| (format!("{path}: {}", e.0), 2))?;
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
