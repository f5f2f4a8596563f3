//! `atp bench lammps [SCENE] [--set key=value ...]`: what a particle step of the md role costs with our
//! engine, with the LAMMPS-backed engine, and what LAMMPS costs running the same atoms alone (`lmp`, no
//! coupling), side by side in one run. Each engine runs the scene's own atoms for `time.steps` particle
//! steps of n_sub MD steps with the ghosts prescribed every sub-step (at their sites: the hook's work
//! and the ghost writes are timed, the bridge is not); `lmp` runs the same atoms (`write_data` of the
//! LAMMPS engine's state) for the same number of MD steps with the ghosts held. Five rounds, interleaved;
//! medians and ratios.

use crate::components::engine;
use crate::components::lammps::LammpsEngine;
use crate::roles::md::{GhostUpdate, MdEngine};
use crate::scene::{self, Scene};
use std::path::Path;
use std::time::Instant;

type Fail = (String, u8);

fn failed(e: impl std::fmt::Display) -> Fail {
    (e.to_string(), 1)
}

/// Seconds per particle step of `e` over `steps` particle steps of `n_sub` MD steps, ghosts at their sites.
fn time_engine(e: &mut dyn MdEngine, steps: u64, n_sub: usize, ng: usize) -> Result<f64, Fail> {
    let mut hook = |_s: usize, _xb: &[f64], g: &mut GhostUpdate| -> Result<(), String> {
        g.set = ng > 0;
        g.coarse.clear();
        g.coarse.resize(ng, 0.0);
        g.has_fine = false;
        Ok(())
    };
    e.steps(n_sub, &mut hook).map_err(failed)?; // warm-up
    let t0 = Instant::now();
    for _ in 0..steps {
        e.steps(n_sub, &mut hook).map_err(failed)?;
    }
    Ok(t0.elapsed().as_secs_f64() / steps as f64)
}

/// `lmp` on `input`, seconds of its MD loop ("Loop time of T on …").
fn time_lmp(dir: &Path, input: &str) -> Result<f64, Fail> {
    let inp = dir.join("in.alone");
    let log = dir.join("log.alone");
    std::fs::write(&inp, input).map_err(failed)?;
    let o = std::process::Command::new("lmp")
        .arg("-in")
        .arg(&inp)
        .arg("-log")
        .arg(&log)
        .arg("-screen")
        .arg("none")
        .output()
        .map_err(|e| {
            failed(format!(
                "cannot run `lmp` ({e}): install the `lammps` package"
            ))
        })?;
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    if !o.status.success() {
        return Err(failed(format!(
            "lmp failed: {}",
            text.lines()
                .rev()
                .find(|l| l.starts_with("ERROR"))
                .unwrap_or("see its log")
        )));
    }
    text.lines()
        .find_map(|l| l.strip_prefix("Loop time of "))
        .and_then(|r| r.split_whitespace().next()?.parse::<f64>().ok())
        .ok_or_else(|| failed(format!("no `Loop time` in {}", log.display())))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The CLI.
pub fn cli(args: &[String], sets: &[String]) -> Result<(), Fail> {
    let path = args
        .first()
        .cloned()
        .unwrap_or_else(|| "scenes/lattice2d.toml".into());
    let load = |engine: &str| -> Result<Scene, Fail> {
        let mut s = sets.to_vec();
        s.push(format!("md.engine={engine}"));
        scene::load(Path::new(&path), &s).map_err(|e| (e.0, 2))
    };
    let (ours_s, lmp_s) = (load("atp")?, load("lammps")?);
    let n_sub = ours_s.md().n_sub as usize;
    let steps = ours_s.time.steps;
    let (mut ours, layout) = engine::build(&ours_s).map_err(|e| (e.0, 2))?;
    let (mut theirs, _) = LammpsEngine::new(&lmp_s).map_err(|e| (e.0, 2))?;
    let ng = layout.g_sites.len();
    let n_ghosts = ng / layout.dim;
    let n_atoms = layout.ids.len() + n_ghosts;
    let dir = std::env::temp_dir().join(format!("atp-bench-lammps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(failed)?;
    let input = theirs
        .standalone(&dir.join("atoms.data"), steps as usize * n_sub)
        .map_err(failed)?;
    println!(
        "atp bench lammps: {path}, {n_atoms} atoms ({} real, {} ghosts), {steps} particle steps × {n_sub} MD steps, 5 rounds (medians)",
        layout.ids.len(),
        n_ghosts
    );
    let (mut a, mut l, mut alone) = (vec![], vec![], vec![]);
    for _ in 0..5 {
        a.push(time_engine(ours.as_mut(), steps, n_sub, ng)?);
        l.push(time_engine(&mut theirs, steps, n_sub, ng)?);
        alone.push(time_lmp(&dir, &input)? / steps as f64);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let (a, l, alone) = (median(&mut a), median(&mut l), median(&mut alone));
    println!(
        "{:<44} {:>16} {:>14} {:>12}",
        "engine", "µs/particle step", "vs atp engine", "vs lmp alone"
    );
    for (name, t) in [
        ("atp engine (md role, ghosts every sub-step)", a),
        ("LAMMPS-backed engine (same)", l),
        ("lmp alone, same atoms, ghosts held", alone),
    ] {
        println!(
            "{:<44} {:>16.1} {:>14.2} {:>12.2}",
            name,
            t * 1e6,
            t / a,
            t / alone
        );
    }
    println!(
        "atom-steps/s: atp {:.3e}, LAMMPS-backed {:.3e}, lmp alone {:.3e}",
        (n_atoms * n_sub) as f64 / a,
        (n_atoms * n_sub) as f64 / l,
        (n_atoms * n_sub) as f64 / alone
    );
    Ok(())
}
