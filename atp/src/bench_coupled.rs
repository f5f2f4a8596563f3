//! `atp bench coupled [SCENE] [fraction=F] [runs=N] [--set key=value ...] [--out DIR]`: what the method
//! buys (issue 14). The coupled scene (default `scenes/lattice2d.toml`) with its plate grown until Ω_md is
//! the fraction F of the body's height (default 0.01: Ω_md is 1 % of the body's area; the plate and the
//! body share the period along x; a closed metal patch, `md.columns` > 0: F of the body's area, the plate
//! as wide on every side, the all-atom body padded along x and y), against an all-atom run of that whole body (the same scene without
//! `[continuum]`, `md.pad_rows` rows or layers of atoms on each side where the plate was), same time step
//! and run length. Both run in memory through the three participants (all-atom: the md role alone),
//! alternated, N times each (default 3, after one untimed coupled run that fills the kernel cache); wall
//! times are medians. Error: the coupled run's MD region against the all-atom run's same atoms
//! (`md_displacement_rel_l2` over the window the packet crosses Γ_md, and the spurious energy fraction:
//! the linearised lattice energy of the difference on the hex lattice, the harmonic energy with the FD
//! force constants on the slab). Prints a markdown table; with `--out DIR` also `coupled.csv`.

use crate::metrics;
use crate::runner::run_in_memory;
use crate::scene::{self, Lattice, Scene};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn fail(e: impl std::fmt::Display) -> (String, u8) {
    (e.to_string(), 1)
}

fn bad(e: impl std::fmt::Display) -> (String, u8) {
    (e.to_string(), 2)
}

/// One variant's runs.
struct Variant {
    name: &'static str,
    scene: Scene,
    /// Atoms integrated (real atoms; the coupled run's ghosts are set, not integrated) and particles.
    atoms: usize,
    particles: usize,
    walls: Vec<f64>,
}

/// Runs `sc` in memory into `dir/run.mcap`; returns the wall time, s.
fn run(sc: &Scene, dir: &Path) -> Result<f64, (String, u8)> {
    std::fs::create_dir_all(dir).map_err(fail)?;
    let path = dir.join("run.mcap");
    let _ = std::fs::remove_file(&path);
    let t0 = Instant::now();
    run_in_memory(sc, &scene::to_toml(sc), "bench-coupled", &path, None).map_err(fail)?;
    Ok(t0.elapsed().as_secs_f64())
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The command (module docs).
pub fn cli(args: &[String], sets: &[String], out: Option<&str>) -> Result<(), (String, u8)> {
    let mut path = "scenes/lattice2d.toml".to_string();
    let (mut fraction, mut runs) = (0.01_f64, 3usize);
    for a in args {
        if let Some(v) = a.strip_prefix("fraction=") {
            fraction = v
                .parse()
                .ok()
                .filter(|f: &f64| *f > 0.0 && *f < 1.0)
                .ok_or_else(|| {
                    bad(format!(
                        "atp bench coupled: fraction={v}: expected 0 < F < 1"
                    ))
                })?;
        } else if let Some(v) = a.strip_prefix("runs=") {
            runs = v.parse().ok().filter(|n| *n >= 1).ok_or_else(|| {
                bad(format!(
                    "atp bench coupled: runs={v}: expected an integer ≥ 1"
                ))
            })?;
        } else if a.contains('=') {
            return Err(bad(format!(
                "atp bench coupled: {a}: expected fraction=F or runs=N (scene keys go in --set)"
            )));
        } else {
            path = a.clone();
        }
    }
    let mut base = scene::load(Path::new(&path), sets).map_err(|e| bad(e.0))?;
    if !base.coupled() || base.continuum().model != "plate" {
        return Err(bad(format!(
            "atp bench coupled: {path}: not a coupled strip across a plate (continuum.model = \"plate\")"
        )));
    }
    // A closed metal patch: Ω_md's width along x (0 for a strip) and the atoms per pair of layers (x, y).
    let mut patch: Option<(f64, f64)> = None;
    // Ω_md's height and the row (layer) spacing of the lattice.
    let (h_md, spacing, per_row) = match base.lattice().map_err(|e| bad(e.0))? {
        Lattice::Hex => {
            let h = crate::components::region::Hex::new(&base);
            if h.is_patch() {
                return Err(bad(format!(
                    "atp bench coupled: {path}: a closed patch (md.columns > 0); the bench grows a strip's plate"
                )));
            }
            (
                h.rows as f64 * h.row_spacing(),
                h.row_spacing(),
                h.atoms_per_row,
            )
        }
        Lattice::Slab => {
            let s = crate::components::slab::Slab::new(&base).map_err(|e| bad(e.0))?;
            if s.is_patch() {
                let per_pair = (s.cells[1] * s.face_lattice().basis.len()) as f64 / 2.0;
                patch = Some((2.0 * s.columns as f64 * s.spacing(), per_pair));
            }
            (base.md().rows as f64 * s.spacing(), s.spacing(), s.sites())
        }
        Lattice::Chain => {
            return Err(bad(format!(
                "atp bench coupled: {path}: the chain has no plate"
            )))
        }
    };
    // The plate grown symmetrically until Ω_md is `fraction` of the body's height (a closed patch: of
    // its area, the plate as wide on every side); the all-atom body has as many rows (layers) of atoms on
    // each side.
    let side = match patch {
        None => 0.5 * (h_md / fraction - h_md),
        Some((w, _)) => {
            // (w + 2s)(h + 2s) = w·h/F.
            let (b, c) = (2.0 * (w + h_md), w * h_md * (1.0 - 1.0 / fraction));
            (-b + (b * b - 16.0 * c).sqrt()) / 8.0
        }
    };
    let pad = (side / spacing).round() as usize;
    {
        let c = base.continuum.as_mut().ok_or_else(|| bad("no continuum"))?;
        c.below = side;
        c.above = side;
        if patch.is_some() {
            c.beside = side;
        }
    }
    let dir = std::env::temp_dir().join(format!("atp-bench-coupled-{}", std::process::id()));
    base.boundary.cache_dir = dir.join("kernels");
    crate::components::check(&base).map_err(|e| bad(e.0))?;
    let mut all = base.clone();
    all.continuum = None;
    all.md.as_mut().ok_or_else(|| bad("no md"))?.pad_rows = pad;
    crate::components::check(&all).map_err(|e| bad(e.0))?;
    let rows = base.md().rows;
    let steps = base.time.steps as usize * base.md().n_sub as usize;
    let particles = crate::components::model::PlateGeometry::new(&base)
        .map(|g| g.counts[0] * g.counts[1])
        .map_err(|e| bad(e.0))?;
    let mut variants = [
        Variant {
            name: "all-atom body",
            scene: all,
            atoms: match patch {
                None => per_row * (rows + 2 * pad),
                Some((w, per_pair)) => {
                    let xl = (w / spacing).round() as usize + 2 * pad;
                    (per_pair * (xl * (rows + 2 * pad)) as f64) as usize
                }
            },
            particles: 0,
            walls: vec![],
        },
        Variant {
            name: "coupled",
            scene: base,
            atoms: match patch {
                None => per_row * rows,
                Some((w, per_pair)) => {
                    (per_pair * ((w / spacing).round() as usize * rows) as f64) as usize
                }
            },
            particles,
            walls: vec![],
        },
    ];
    println!(
        "atp bench coupled: {path}: Ω_md {rows} rows ({h_md:.2} high) in a body {:.1} high (Ω_md {:.2} % of its {}; plate {side:.1} on each side, the all-atom body {pad} rows), {} MD steps, {runs} runs each, alternated",
        h_md + 2.0 * side,
        100.0 * fraction,
        if patch.is_some() { "area" } else { "height" },
        steps
    );
    // Untimed: fills the kernel cache.
    run(&variants[1].scene, &dir.join("warm"))?;
    for k in 0..runs {
        for (i, v) in variants.iter_mut().enumerate() {
            let w = run(&v.scene, &dir.join(format!("v{i}")))?;
            v.walls.push(w);
            eprintln!("  run {}/{runs}: {} {w:.2} s", k + 1, v.name);
        }
    }
    let rec = |i: usize| bus::recorder::read_recording(&dir.join(format!("v{i}/run.mcap")));
    let (r_all, r_cpl) = (rec(0).map_err(fail)?, rec(1).map_err(fail)?);
    let (t_all, t_cpl) = (
        metrics::md_trace(&r_all).map_err(fail)?,
        metrics::md_trace(&r_cpl).map_err(fail)?,
    );
    let (l2, _, _) = metrics::displacement_rel_l2(&t_cpl, &t_all).map_err(fail)?;
    let summary = metrics::summary(&r_cpl, Some(&r_all), t_cpl.out.len() as u64).map_err(fail)?;
    let spurious = summary["metrics"]["spurious_energy_fraction"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let (w_all, w_cpl) = (median(&variants[0].walls), median(&variants[1].walls));
    println!();
    println!("| variant | atoms | particles | atom-steps | wall s (median of {runs}) | md displacement rel L2 | spurious energy fraction |");
    println!("|---|---|---|---|---|---|---|");
    let mut csv = String::from("variant,atoms,particles,atom_steps,wall_s_median,wall_s_all,md_displacement_rel_l2,spurious_energy_fraction\n");
    for (i, v) in variants.iter().enumerate() {
        let (e1, e2) = if i == 0 {
            ("(reference)".to_string(), "(reference)".to_string())
        } else {
            (format!("{l2:.3e}"), format!("{spurious:.3e}"))
        };
        println!(
            "| {} | {} | {} | {:.3e} | {:.2} | {e1} | {e2} |",
            v.name,
            v.atoms,
            v.particles,
            (v.atoms * steps) as f64,
            median(&v.walls)
        );
        let walls: Vec<String> = v.walls.iter().map(|w| format!("{w:.4}")).collect();
        csv.push_str(&format!(
            "{},{},{},{},{:.6},{},{},{}\n",
            v.name,
            v.atoms,
            v.particles,
            v.atoms * steps,
            median(&v.walls),
            walls.join(";"),
            if i == 0 {
                String::new()
            } else {
                format!("{l2:e}")
            },
            if i == 0 {
                String::new()
            } else {
                format!("{spurious:e}")
            }
        ));
    }
    println!();
    println!(
        "coupled / all-atom: wall {:.3} ({:.1}× cheaper), atom-steps {:.4} ({:.0}× fewer); MD-region error: displacement rel L2 {l2:.2e}, spurious energy {spurious:.2e}",
        w_cpl / w_all,
        w_all / w_cpl,
        variants[1].atoms as f64 / variants[0].atoms as f64,
        variants[0].atoms as f64 / variants[1].atoms as f64
    );
    if let Some(o) = out {
        let o = PathBuf::from(o);
        std::fs::create_dir_all(&o).map_err(fail)?;
        std::fs::write(o.join("coupled.csv"), csv).map_err(fail)?;
        println!("wrote {}", o.join("coupled.csv").display());
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
