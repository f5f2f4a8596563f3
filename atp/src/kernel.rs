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
    match sc.lattice().map_err(|e| (e.0, 2))? {
        Lattice::Hex => {}
        Lattice::Slab => return slab_report(&sc, path),
        Lattice::Chain => {
            return Err((format!("{path}: `atp kernel` reports the kernels of the hex lattice and of the bcc/fcc slab (md.lattice.style = \"hex\", \"bcc\" or \"fcc\")"), 2));
        }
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

/// The bcc/fcc slab's kernels (issue 11): the FD force constants they come from, then per face the
/// kernel's size, its uniform (rigid-translation) gain defect, how far its dynamic part has decayed at t_c
/// (largest |entry| of the last lag over the first), and its cost per MD step; the kernels go through the
/// cache as the bridge's do. Units: metal (Å, ps, eV).
fn slab_report(sc: &scene::Scene, path: &str) -> Result<(), (String, u8)> {
    use crate::components::{
        kernels::{slab_bottom_kernel, slab_kernels},
        slab::Slab,
    };
    let t0 = std::time::Instant::now();
    let slab = Slab::new(sc).map_err(|e| (format!("{path}: {}", e.0), 2))?;
    let fc = slab
        .force_constants()
        .map_err(|e| (format!("{path}: {}", e.0), 2))?;
    let t_fc = t0.elapsed().as_secs_f64();
    println!("{}", slab.describe());
    println!(
        "force constants (central differences h = 2e-3 Å, Central4): range R = {} layers, {} dofs per layer, largest |Φ| {:.4} eV/Å², acoustic-sum residue {:.2e} (enforced), asymmetry {:.2e}; {:.2} s",
        fc.range(),
        fc.dofs_per_layer(),
        fc.scale,
        fc.asr_residual,
        fc.asymmetry,
        t_fc
    );
    let t1 = std::time::Instant::now();
    // A closed patch rotates the bottom kernel onto all four faces: the top one is never built.
    let faces = if slab.is_patch() {
        vec![(
            "bottom",
            slab_bottom_kernel(sc, &slab).map_err(|e| (format!("{path}: {e}"), 2))?,
        )]
    } else {
        let (kb, kt) = slab_kernels(sc, &slab).map_err(|e| (format!("{path}: {e}"), 2))?;
        vec![("bottom", kb), ("top", kt)]
    };
    println!(
        "kernels ({}, static split, δt = {} ps, t_c = {} ps): {:.2} s (cache {})",
        if slab.is_patch() {
            "the bottom face's"
        } else {
            "bottom and top faces"
        },
        sc.md_dt(),
        sc.t_c(),
        t1.elapsed().as_secs_f64(),
        sc.boundary.cache_dir.display()
    );
    for (name, k) in &faces {
        k.validate()
            .map_err(|e| (format!("{path}: the {name} kernel is refused: {e}"), 2))?;
        let max_abs = |lag: usize| {
            (0..k.n_offsets())
                .flat_map(|oi| k.block(lag, oi).iter().map(|x| x.abs()))
                .fold(0.0_f64, f64::max)
        };
        let tail = max_abs(k.lags() - 1) / max_abs(0).max(f64::MIN_POSITIVE);
        let flops = bridge::thk::LayeredThk::new(k)
            .map_err(|e| (format!("{path}: {e}"), 2))?
            .flops_per_step();
        println!(
            "{name}: w = {} dofs per cell, {} cells, {} offsets kept, {} lags; uniform gain defect {:.2e}; last lag / first lag {:.2e}; {:.2} Mflop per MD step",
            k.w(),
            k.n_cells(),
            k.n_offsets(),
            k.lags(),
            k.gain_defect(),
            tail,
            flops as f64 * 1e-6
        );
        if k.gain_defect() > 1e-8 {
            return Err((
                format!(
                    "{path}: the {name} kernel's uniform gain defect {:.2e} exceeds 1e-8",
                    k.gain_defect()
                ),
                2,
            ));
        }
    }
    if slab.is_patch() {
        let sites = slab.patch_sites(false);
        let pick = |g: atomistic::Group| -> Vec<f64> {
            sites
                .iter()
                .filter(|x| x.1 == g)
                .flat_map(|x| x.0)
                .collect()
        };
        let (b, g) = (
            pick(atomistic::Group::Boundary),
            pick(atomistic::Group::Ghost),
        );
        let h = crate::components::kernels::metal_patch_thk(sc, &slab, &b, &g)
            .map_err(|e| (format!("{path}: {e}"), 2))?;
        println!(
            "closed patch: the bottom kernel on all four faces (rotated), J = {} cells along each face, one period of {} cells, {} boundary atoms, {} ghosts; {:.2} Mflop per MD step (the four faces)",
            h.along,
            h.period(),
            h.n_boundary(),
            h.n_ghost(),
            h.flops_per_step() as f64 * 1e-6
        );
    }
    Ok(())
}
