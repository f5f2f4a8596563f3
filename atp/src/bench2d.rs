//! `atp bench thk2d [SCENE]`: speed against error of the 2D THK boundary (issue 5). For a grid of in-plane
//! neighbours kept J and truncation times t_c, the coupled scene runs through the three participants (in
//! memory) against its all-atom reference, and the THK's cost per MD step (the bridge's history term per
//! sub-step + the MD's near field, both interfaces) is timed beside the strip's force computation, in the
//! same process. Timings are medians; the ratio is what to compare across machines. Printed as a markdown
//! table; `--out DIR` also writes it as `DIR/thk2d.csv` and plots it, `DIR/thk2d.png` ([`crate::plot`]).

use crate::components::engine::HexEngine;
use crate::components::kernels::{hex_kernels, patch_kernel};
use crate::components::region::Hex;
use crate::metrics;
use crate::plot;
use crate::runner::run_in_memory;
use crate::scene::{self, Neighbours, Scene};
use crate::table::Table;
use bridge::thk::{RowThk, ThkHistory, ThkKernel2d};
use std::path::Path;

/// THK cost per MD step as the coupled run evaluates it (bridge: history terms of both interfaces once
/// per particle step — kept offsets in real space, all offsets per Fourier mode; md: the dense near field
/// per sub-step), median of 5 timed particle steps after a filled history, seconds; and the kernel's lags.
fn bridge_thk_cost(
    kernels: &(ThkKernel2d, ThkKernel2d),
    n_sub: usize,
) -> Result<(f64, usize), String> {
    let e = |e: bridge::BridgeError| e.to_string();
    let mut sides = vec![];
    let mut lags = 0;
    for k in [&kernels.0, &kernels.1] {
        let n = 2 * k.atoms_per_row;
        lags = k.lags();
        let mut h = RowThk::new(k).map_err(e)?;
        for i in 0..lags + 2 {
            h.push(&row(i, n)).map_err(e)?;
        }
        let dense = ThkHistory::new(&k.to_dense(), &vec![0.0; n]).map_err(e)?;
        let nf = dense.near_field(n_sub);
        let mut terms = vec![0.0; n_sub * n];
        h.history_terms_into(n_sub, &mut terms).map_err(e)?;
        sides.push((h, nf, n, terms));
    }
    let mut times = vec![];
    for _ in 0..5 {
        let t0 = std::time::Instant::now();
        for (h, nf, n, terms) in sides.iter_mut() {
            h.history_terms_into(n_sub, terms).map_err(e)?;
            let current = vec![1e-6; n_sub * *n];
            let mut out = vec![0.0; *n];
            for s in 1..=n_sub {
                nf.ghost_into(s, &current, &terms[(s - 1) * *n..s * *n], &mut out)
                    .map_err(e)?;
            }
            std::hint::black_box(&out);
        }
        times.push(t0.elapsed().as_secs_f64() / n_sub as f64);
    }
    times.sort_by(f64::total_cmp);
    Ok((times[2], lags))
}

/// THK cost per MD step of the patch's kernel as the run evaluates it (bridge: sparse history terms of the
/// kept ghost–boundary pairs per particle step; md: the dense near field per sub-step), median of 5,
/// seconds; and the lags.
fn dense_thk_cost(k: &bridge::thk::ThkKernel, n_sub: usize) -> Result<(f64, usize), String> {
    let e = |e: bridge::BridgeError| e.to_string();
    let (ng, nb) = (k.n_ghost, k.n_boundary);
    let lags = k.coeffs.len() / (ng * nb);
    let mut h = bridge::thk::SparseThkHistory::new(k, &row(0, nb)).map_err(e)?;
    for i in 1..lags + 2 {
        h.push(&row(i, nb)).map_err(e)?;
    }
    let nf = ThkHistory::new(k, &row(0, nb))
        .map_err(e)?
        .near_field(n_sub);
    let mut times = vec![];
    let mut terms = vec![0.0; n_sub * ng];
    for _ in 0..5 {
        let t0 = std::time::Instant::now();
        h.history_terms_into(n_sub, &mut terms).map_err(e)?;
        let current = vec![1e-6; n_sub * nb];
        let mut out = vec![0.0; ng];
        for s in 1..=n_sub {
            nf.ghost_into(s, &current, &terms[(s - 1) * ng..s * ng], &mut out)
                .map_err(e)?;
        }
        std::hint::black_box(&out);
        times.push(t0.elapsed().as_secs_f64() / n_sub as f64);
    }
    times.sort_by(f64::total_cmp);
    Ok((times[2], lags))
}

/// A deterministic non-zero boundary row.
fn row(i: usize, n: usize) -> Vec<f64> {
    (0..n)
        .map(|j| (((i * 37 + j * 11) % 101) as f64 - 50.0) * 1e-6)
        .collect()
}

fn fail(e: impl std::fmt::Display) -> (String, u8) {
    (e.to_string(), 1)
}

fn run(sc: &Scene, out: &Path) -> Result<bus::recorder::Recording, (String, u8)> {
    std::fs::create_dir_all(out).map_err(fail)?;
    let path = out.join("run.mcap");
    run_in_memory(sc, &scene::to_toml(sc), "bench", &path, None).map_err(fail)?;
    bus::recorder::read_recording(&path).map_err(fail)
}

/// The table (stdout, markdown); with `out`, also `out/thk2d.csv` and `out/thk2d.png` (spurious energy
/// against THK cost, one series per J, the Pareto front marked). Exit 2 on a bad scene, 1 on a failed run.
pub fn cli(args: &[String], out: Option<&Path>) -> Result<(), (String, u8)> {
    let path = args
        .first()
        .cloned()
        .unwrap_or_else(|| "scenes/lattice2d.toml".into());
    let base = scene::load(Path::new(&path), &[]).map_err(|e| (e.0, 2))?;
    if base.lattice().map_err(|e| (e.0, 2))? != scene::Lattice::Hex || !base.coupled() {
        return Err((format!("{path}: not a coupled hex-lattice scene"), 2));
    }
    let dir = std::env::temp_dir().join(format!("atp-bench-thk2d-{}", std::process::id()));
    let mut base = base;
    base.boundary.cache_dir = dir.join("kernels");
    let mut reference = base.clone();
    reference.continuum = None;
    let t0 = std::time::Instant::now();
    let rref = run(&reference, &dir.join("ref"))?;
    let t_run = base.time.dt * base.time.steps as f64;
    println!(
        "atp bench thk2d: {path}: {} atoms per row, {} rows, δt = {:.4}, n_sub = {}, T = {t_run:.2}; reference {:.1} s",
        base.md().lattice.atoms_per_row,
        base.md().rows,
        base.md_dt(),
        base.md().n_sub,
        t0.elapsed().as_secs_f64()
    );
    let (mut md, _) = HexEngine::new(&base).map_err(|e| (e.0, 2))?;
    let force = md.force_seconds(200);
    let hx = Hex::new(&base);
    println!(
        "strip force computation: {:.3e} s per MD step (median of 200)",
        force
    );
    let mut table = Table::new(&[
        "J",
        "t_c",
        "lags",
        "spurious E",
        "THK s/step",
        "THK/force",
        "spurious E within 3a of a corner",
    ]);
    let mut series: Vec<plot::Series> = vec![];
    let omega = (hx.lattice().k_radial / hx.mass).sqrt();
    let mut cells: Vec<(Neighbours, f64)> = vec![];
    let js = if hx.is_patch() {
        vec![
            Neighbours::Count(4),
            Neighbours::Count(8),
            Neighbours::Count(12),
        ]
    } else {
        vec![
            Neighbours::Count(4),
            Neighbours::Count(8),
            Neighbours::Word("all".into()),
        ]
    };
    for j in js {
        for tw in [20.0, 40.0, 80.0] {
            cells.push((j.clone(), tw / omega));
        }
        cells.push((j, t_run));
    }
    let mut fixed = base.clone();
    fixed.boundary.kind = "coarse".into();
    let rf = run(&fixed, &dir.join("fixed"))?;
    let s = metrics::summary(&rf, Some(&rref), base.time.steps).map_err(fail)?;
    let e_fixed = s["metrics"]["spurious_energy_fraction"]
        .as_f64()
        .unwrap_or(f64::NAN);
    table.push(vec![
        "fixed".into(),
        "-".into(),
        "-".into(),
        format!("{e_fixed:.3e}"),
        "-".into(),
        "-".into(),
    ]);
    for (j, t_c) in cells {
        let mut l = base.clone();
        l.boundary.neighbours = j.clone();
        l.boundary.t_c = t_c;
        let rec = run(&l, &dir.join("coupled"))?;
        let s = metrics::summary(&rec, Some(&rref), l.time.steps).map_err(fail)?;
        let e = s["metrics"]["spurious_energy_fraction"]
            .as_f64()
            .unwrap_or(f64::NAN);
        let corner = s["metrics"]["spurious_energy_corner_fraction"].as_f64();
        let kernels = hex_kernels(&l).map_err(fail)?;
        let n_sub = l.md().n_sub as usize;
        let (thk, lags) = if hx.is_patch() {
            let setup = metrics::md_trace(&rec).map_err(fail)?.setup;
            let k = patch_kernel(&hx, &kernels.0, &kernels.1, &setup).map_err(fail)?;
            dense_thk_cost(&k, n_sub).map_err(fail)?
        } else {
            bridge_thk_cost(&kernels, n_sub).map_err(fail)?
        };
        let jl = match j {
            Neighbours::Count(n) => n.to_string(),
            Neighbours::Word(w) => w,
        };
        table.push(vec![
            jl.clone(),
            format!("{t_c:.2}"),
            lags.to_string(),
            format!("{e:.3e}"),
            format!("{thk:.3e}"),
            format!("{:.2}", thk / force),
            corner.map_or(String::new(), |c| format!("{c:.3e}")),
        ]);
        let name = format!("J = {jl}");
        match series.iter_mut().find(|s| s.name == name) {
            Some(s) => s.points.push((thk / force, e)),
            None => series.push(plot::Series::points(name, vec![(thk / force, e)])),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!();
    print!("{}", table.markdown());
    if let Some(out) = out {
        let title = format!(
            "THK boundary of {}: error against cost (fixed boundary: {e_fixed:.2e})",
            Path::new(&path)
                .file_name()
                .map_or(path.clone(), |f| f.to_string_lossy().into_owned())
        );
        let (csv, png) = (out.join("thk2d.csv"), out.join("thk2d.png"));
        write_report(out, &table, &csv)?;
        plot::scatter_pareto(
            &png,
            &title,
            "THK cost per MD step / strip force cost",
            "spurious energy fraction",
            &series,
        )
        .map_err(fail)?;
        println!("\nwrote {} and {}", csv.display(), png.display());
    }
    Ok(())
}

/// The table as CSV at `csv`, in `out` (created).
pub fn write_report(out: &Path, table: &Table, csv: &Path) -> Result<(), (String, u8)> {
    std::fs::create_dir_all(out)
        .and_then(|_| std::fs::write(csv, table.csv()))
        .map_err(|e| (format!("{}: {e}", csv.display()), 1))
}
