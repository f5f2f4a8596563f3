//! `summary.json` from a recording (documented in README.md): steps, wall time per role, bus time per
//! lock-step round, and the accuracy metrics.

use bus::recorder::Recording;
use schemas::{decode, Diag, Done, Envelope, MdBc, MdOut, Role, SetupMd, Topic};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The atomic trajectory of a recording: setup and every `md_out`, in step order.
pub struct MdTrace {
    /// Initial state.
    pub setup: SetupMd,
    /// `md_out(n)` (state at t_{n+1}) by n.
    pub out: Vec<MdOut>,
}

/// Extracts the MD trace.
pub fn md_trace(rec: &Recording) -> Result<MdTrace, String> {
    let run = rec.run_id().ok_or("recording has no run id")?.to_string();
    let mut setup = None;
    let mut out: BTreeMap<u64, MdOut> = BTreeMap::new();
    for m in &rec.messages {
        match m.topic {
            Topic::SetupMd => {
                setup = Some(
                    decode::<SetupMd>(m.topic, &run, &m.bytes)
                        .map_err(|e| e.to_string())?
                        .1,
                )
            }
            Topic::MdOut => {
                let (e, b): (Envelope, MdOut) =
                    decode(m.topic, &run, &m.bytes).map_err(|e| e.to_string())?;
                out.insert(e.step, b);
            }
            _ => {}
        }
    }
    Ok(MdTrace {
        setup: setup.ok_or("recording has no setup/md")?,
        out: out.into_values().collect(),
    })
}

/// For every atom of `run` (setup order) its index in `reference`, matched by atom id; the first id the
/// reference lacks is named.
pub fn atom_map(run: &MdTrace, reference: &MdTrace) -> Result<Vec<usize>, String> {
    let index: BTreeMap<i64, usize> = reference
        .setup
        .atom_id
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i))
        .collect();
    run.setup
        .atom_id
        .iter()
        .map(|id| {
            index
                .get(id)
                .copied()
                .ok_or(format!("reference has no atom {id}"))
        })
        .collect()
}

/// Relative space–time L2 difference of the coupled run's MD displacements against the reference's, on
/// the atoms of the coupled run, over the steps while the packet crosses Γ_md: from the first step at
/// which the reference's Σu² over those atoms has fallen below 95 % of its initial value to the last at
/// which it is still above 5 %. Returns (error, first step, last step).
pub fn displacement_rel_l2(
    run: &MdTrace,
    reference: &MdTrace,
) -> Result<(f64, usize, usize), String> {
    let atoms = atom_map(run, reference)?;
    // Dofs: every component of every atom (the chain 1, the slab 3).
    let d = run.setup.dim as usize;
    let map: Vec<usize> = atoms
        .iter()
        .flat_map(|&j| (0..d).map(move |c| d * j + c))
        .collect();
    let s = |u: &[f64]| map.iter().map(|&j| u[j] * u[j]).sum::<f64>();
    let s0 = s(&reference.setup.u0);
    let n = run.out.len().min(reference.out.len());
    let sr: Vec<f64> = (0..n).map(|k| s(&reference.out[k].u)).collect();
    let first = sr
        .iter()
        .position(|&x| x < 0.95 * s0)
        .ok_or("the packet never leaves Ω_md in the reference")?;
    let last = sr
        .iter()
        .rposition(|&x| x > 0.05 * s0)
        .unwrap_or(n - 1)
        .max(first);
    let (mut num, mut den) = (0.0, 0.0);
    for k in first..=last {
        for (i, &j) in map.iter().enumerate() {
            let d = run.out[k].u[i] - reference.out[k].u[j];
            num += d * d;
            den += reference.out[k].u[j] * reference.out[k].u[j];
        }
    }
    Ok(((num / den).sqrt(), first, last))
}

/// Kinetic energy of the velocity difference between the run and the reference on the run's real atoms
/// at the last common step, ½ Σ m |v − v_ref|² (in the units' energy: amu·Å²/ps² × mvv2e in metal), over
/// the run's initial MD energy: what the coupling left behind (reflections, noise) that the all-atom
/// body does not have, for any lattice (the slab's; the 2D scenes use the linearised lattice energy,
/// [`crate::metrics2d::spurious_energy_fraction`]).
pub fn spurious_kinetic_fraction(run: &MdTrace, reference: &MdTrace) -> Result<f64, String> {
    let atoms = atom_map(run, reference)?;
    let d = run.setup.dim as usize;
    let last = run.out.len().checked_sub(1);
    let (Some(a), Some(b)) = (run.out.last(), last.and_then(|k| reference.out.get(k))) else {
        return Err("the reference is shorter than the run".into());
    };
    let mvv = match run.setup.units {
        schemas::Units::Metal => atomistic::Units::Metal.mvv_to_energy(),
        schemas::Units::Lj => 1.0,
    };
    let mut ke = 0.0;
    for (i, &j) in atoms.iter().enumerate() {
        for c in 0..d {
            let dv = a.v[d * i + c] - b.v[d * j + c];
            ke += 0.5 * run.setup.mass[i] * dv * dv;
        }
    }
    Ok(ke * mvv / run.setup.energy0.total())
}

/// Harmonic energy of a slab field (u, v) on the atoms of `setup` with the perfect crystal's force
/// constants `fc`: ½ Σ m|v|² + ½ uᵀΦu over the pairs of those atoms (the other atoms at zero), in the
/// units' energy (eV in metal). Atoms are placed by their id: `layer_site` gives its layer L and site s
/// of the force constants' layer (the slab: id = (L + 10⁶)·S + s + 1 for the S sites per layer; a
/// closed patch: [`crate::components::slab::Slab::patch_layer_site`]). The EAM lattice has no bond
/// energy; this is its linearisation at the reference.
pub fn slab_harmonic_energy(
    setup: &SetupMd,
    fc: &atomistic::LayeredForceConstants,
    layer_site: &dyn Fn(i64) -> (i64, usize),
    u: &[f64],
    v: &[f64],
) -> Result<f64, String> {
    let nd = fc.dofs_per_layer();
    let c = fc.components;
    if setup.dim as usize != c || u.len() != setup.atom_id.len() * c || v.len() != u.len() {
        return Err(format!(
            "slab energy: {} atoms of dim {} against {} values and {c} components",
            setup.atom_id.len(),
            setup.dim,
            u.len()
        ));
    }
    // Layer L → its displacements (dofs_per_layer, zero where the field has no atom).
    let mut layers: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    for (k, &id) in setup.atom_id.iter().enumerate() {
        let (l, s) = layer_site(id);
        let row = layers.entry(l).or_insert_with(|| vec![0.0; nd]);
        row[s * c..s * c + c].copy_from_slice(&u[k * c..k * c + c]);
    }
    let mvv = crate::components::units_mvv(setup.units);
    let kinetic: f64 = v
        .iter()
        .enumerate()
        .map(|(k, x)| 0.5 * setup.mass[k / c] * x * x)
        .sum::<f64>()
        * mvv;
    let mut potential = 0.0;
    for (l, a) in &layers {
        for (o, m) in &fc.blocks {
            let Some(b) = layers.get(&(l + *o as i64)) else {
                continue;
            };
            // uᵀΦu counts the pair (L, L + o) twice for o ≥ 1 (Φ_{−o} = Φ_oᵀ), once for o = 0.
            let w = if *o == 0 { 0.5 } else { 1.0 };
            for p in 0..nd {
                if a[p] == 0.0 {
                    continue;
                }
                let row = &m[p * nd..(p + 1) * nd];
                potential += w * a[p] * row.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
            }
        }
    }
    Ok(kinetic + potential)
}

/// Spurious energy of a coupled slab run: the harmonic energy ([`slab_harmonic_energy`]) of the
/// difference (u − u_ref, v − v_ref) on the run's real atoms at its last `md_out` step, over the
/// harmonic energy of the initial packet (u0, v0): the 3D counterpart of
/// [`crate::metrics2d::spurious_energy_fraction`]. Returns (fraction, step).
pub fn slab_spurious_energy_fraction(
    run: &MdTrace,
    reference: &MdTrace,
    slab: &crate::components::slab::Slab,
) -> Result<(f64, usize), String> {
    let fc = slab.force_constants().map_err(|e| e.0)?;
    let sites = (fc.dofs_per_layer() / fc.components) as i64;
    let layer_site = |id: i64| -> (i64, usize) {
        if slab.is_patch() {
            slab.patch_layer_site(id)
        } else {
            (
                (id - 1).div_euclid(sites) - 1_000_000,
                (id - 1).rem_euclid(sites) as usize,
            )
        }
    };
    let atoms = atom_map(run, reference)?;
    let d = run.setup.dim as usize;
    let n = run
        .out
        .len()
        .checked_sub(1)
        .ok_or("the run has no md_out")?;
    let (a, b) = (
        &run.out[n],
        reference
            .out
            .get(n)
            .ok_or("the reference is shorter than the run")?,
    );
    let diff = |x: &[f64], y: &[f64]| -> Vec<f64> {
        (0..atoms.len() * d)
            .map(|k| x[k] - y[atoms[k / d] * d + k % d])
            .collect()
    };
    let e = slab_harmonic_energy(
        &run.setup,
        fc,
        &layer_site,
        &diff(&a.u, &b.u),
        &diff(&a.v, &b.v),
    )?;
    let e0 = slab_harmonic_energy(&run.setup, fc, &layer_site, &run.setup.u0, &run.setup.v0)?;
    if !(e0 > 0.0) {
        return Err("spurious energy: the run starts with no packet energy".into());
    }
    Ok((e / e0, n))
}

/// Builds the summary of a run.
/// The slab of `sc`, built on the first call (its FD force constants take seconds) and lent after.
fn slab_once<'a>(
    cache: &'a mut Option<crate::components::slab::Slab>,
    sc: &crate::scene::Scene,
) -> Result<&'a crate::components::slab::Slab, String> {
    if cache.is_none() {
        *cache = Some(crate::components::slab::Slab::new(sc).map_err(|e| e.0)?);
    }
    cache.as_ref().ok_or_else(|| "slab".to_string())
}

pub fn summary(
    rec: &Recording,
    reference: Option<&Recording>,
    steps: u64,
) -> Result<Value, String> {
    let run = rec.run_id().ok_or("recording has no run id")?.to_string();
    let mut wall = Map::new();
    let mut compute: BTreeMap<(Role, u64), f64> = BTreeMap::new();
    let mut cont_wait: BTreeMap<u64, f64> = BTreeMap::new();
    for m in &rec.messages {
        match m.topic {
            Topic::CtlDone => {
                let (e, d): (Envelope, Done) =
                    decode(m.topic, &run, &m.bytes).map_err(|e| e.to_string())?;
                wall.insert(e.sender.name().into(), json!(d.wall_s));
            }
            Topic::Diag(r) => {
                let (_, d): (Envelope, Diag) =
                    decode(m.topic, &run, &m.bytes).map_err(|e| e.to_string())?;
                *compute.entry((r, d.step)).or_default() += d.compute_s;
                if r == Role::Continuum {
                    cont_wait.insert(d.step, d.wait_s);
                }
            }
            _ => {}
        }
    }
    // Round n: the continuum's wait for correction(n+1) minus what bridge and md computed for step n.
    let rounds = cont_wait
        .keys()
        .next_back()
        .copied()
        .unwrap_or(0)
        .min(steps);
    let mut bus_rounds: Vec<f64> = (0..rounds)
        .filter_map(|n| {
            let w = cont_wait.get(&(n + 1))?;
            let c = compute.get(&(Role::Bridge, n)).unwrap_or(&0.0)
                + compute.get(&(Role::Md, n)).unwrap_or(&0.0);
            Some((w - c).max(0.0))
        })
        .collect();
    let mut metrics = Map::new();
    let trace = md_trace(rec)?;
    let e0 = trace.setup.energy0.total();
    let coupled = rec.messages.iter().any(|m| m.topic == Topic::SetupBridge);
    // The slab's metrics read its scene and build its slab (FD force constants: seconds) once.
    let scene3 = match (trace.setup.dim, rec.scene()) {
        (3, Some(text)) => {
            Some(crate::scene::parse_attachment(&text, "scene attachment").map_err(|e| e.0)?)
        }
        _ => None,
    };
    let mut slab3: Option<crate::components::slab::Slab> = None;
    if trace.setup.dim == 2 {
        metrics2d_into(rec, &run, &trace, reference, coupled, &mut metrics)?;
    } else if let (true, Some(last), 3) = (coupled, trace.out.last(), trace.setup.dim) {
        // The slab: the ghosts' own EAM energy (in `potential_boundary`) changes with the ghost field;
        // what stays in Ω_md is the real atoms' kinetic + interior energy.
        let inner = |e: &schemas::MdEnergy| e.kinetic + e.potential_interior;
        let e0 = inner(&trace.setup.energy0);
        metrics.insert(
            "md_energy_left_fraction".into(),
            json!(inner(&last.energy) / e0),
        );
        metrics.insert("md_energy_initial".into(), json!(e0));
        metrics.insert("md_energy_final".into(), json!(inner(&last.energy)));
        // Kinetic temperature 2K/(3 N k_B) of the real atoms, averaged over the second half of the run.
        let kb = match trace.setup.units {
            schemas::Units::Metal => atomistic::Units::Metal.boltz(),
            schemas::Units::Lj => 1.0,
        };
        let n = trace.setup.mass.len() as f64;
        let half = &trace.out[trace.out.len() / 2..];
        let t_mean = half.iter().map(|o| o.energy.kinetic).sum::<f64>() / half.len() as f64 * 2.0
            / (3.0 * n * kb);
        metrics.insert("md_kinetic_temperature_second_half".into(), json!(t_mean));
        if let Some(sc) = &scene3 {
            // The continuum's temperature on Γ_md: T0 (the plate starts there; without the thermal
            // coupling nothing changes it). With it, against the grid (below).
            let t0 = sc.md().temperature;
            if t0 > 0.0 && !sc.thermal.enabled {
                metrics.insert(
                    "md_temperature_rel_error".into(),
                    json!((t_mean - t0).abs() / t0),
                );
            }
            if sc.thermal.enabled {
                thermal_metrics_into(rec, &run, &trace, &mut metrics)?;
            }
        }
        // Ghost-force test of the slab (a uniform strain): the largest acceleration after the first
        // particle step over a force scale |Φ|_max·a·|ε|/m (the FD force constants' largest entry).
        if let Some(sc) = &scene3 {
            let eps = sc
                .strain
                .gradient
                .iter()
                .fold(0.0_f64, |m, e| m.max(e.abs()));
            if eps > 0.0 {
                let slab = slab_once(&mut slab3, sc)?;
                let fc = slab.force_constants().map_err(|e| e.0)?;
                let scale =
                    fc.scale * slab.a * eps / slab.mass * atomistic::Units::Metal.force_to_accel();
                metrics.insert(
                    "ghost_force_rel_accel".into(),
                    json!(crate::metrics2d::ghost_force_rel_accel(&trace, scale)?),
                );
            }
        }
    } else if let (true, Some(last)) = (coupled, trace.out.last()) {
        metrics.insert(
            "reflected_energy_fraction".into(),
            json!(last.energy.total() / e0),
        );
        metrics.insert("md_energy_initial".into(), json!(e0));
        metrics.insert("md_energy_final".into(), json!(last.energy.total()));
    }
    if let (Some(r), 1 | 3) = (reference, trace.setup.dim) {
        let rt = md_trace(r)?;
        let (err, first, last) = displacement_rel_l2(&trace, &rt)?;
        metrics.insert("md_displacement_rel_l2".into(), json!(err));
        metrics.insert("md_displacement_window_steps".into(), json!([first, last]));
        if trace.setup.dim == 3 {
            metrics.insert(
                "spurious_kinetic_fraction".into(),
                json!(spurious_kinetic_fraction(&trace, &rt)?),
            );
            let sc = scene3.as_ref().ok_or("recording has no scene attachment")?;
            let slab = slab_once(&mut slab3, sc)?;
            if trace.setup.energy0.total().abs() > 0.0 {
                let (f, n) = slab_spurious_energy_fraction(&trace, &rt, slab)?;
                metrics.insert("spurious_energy_fraction".into(), json!(f));
                metrics.insert("spurious_energy_step".into(), json!(n));
            }
        }
    }
    let scene_hash = rec.metadata.get("scene_hash").cloned().unwrap_or_default();
    // The bus's share of the run: Σ over the measured rounds of their bus time over the continuum's wall
    // time (the continuum drives the rounds).
    let bus_total: f64 = bus_rounds.iter().sum();
    let bus_share = wall
        .get(Role::Continuum.name())
        .and_then(|w| w.as_f64())
        .filter(|w| *w > 0.0 && !bus_rounds.is_empty())
        .map(|w| bus_total / w);
    Ok(json!({
        "run_id": run,
        "scene_hash": scene_hash,
        "steps": trace.out.len(),
        "wall_s": wall,
        "bus_s_per_round": median(&mut bus_rounds),
        "bus_rounds_measured": bus_rounds.len(),
        "bus_share": bus_share,
        "metrics": metrics,
    }))
}

/// The 2D metrics (README.md, "summary.json"): `spurious_energy_fraction` (with a reference),
/// `md_energy_left_fraction`, `ghost_force_rel_accel` (scenes with an initial strain),
/// `thermal_ledger_rel_error`, `cell_momentum_change_max`, `cell_temperature_rel_error` (thermal scenes).
fn metrics2d_into(
    rec: &Recording,
    run: &str,
    trace: &MdTrace,
    reference: Option<&Recording>,
    coupled: bool,
    metrics: &mut Map<String, Value>,
) -> Result<(), String> {
    use crate::metrics2d as m2;
    let text = rec.scene().ok_or("recording has no scene attachment")?;
    let sc = crate::scene::parse_attachment(&text, "scene attachment").map_err(|e| e.0)?;
    let hx = crate::components::region::Hex::new(&sc);
    let hex = hx.lattice();
    let (kr, kt) = (hex.k_radial, hex.k_transverse);
    let e0 = m2::linear_energy(&trace.setup, &trace.setup.u0, &trace.setup.v0, kr, kt)?;
    if let Some(last) = trace.out.last() {
        if e0 > 0.0 {
            let left = m2::linear_energy(&trace.setup, &last.u, &last.v, kr, kt)?;
            metrics.insert("md_energy_left_fraction".into(), json!(left / e0));
        }
        metrics.insert("md_energy_initial_linear".into(), json!(e0));
    }
    if let Some(r) = reference {
        let rt = md_trace(r)?;
        let (f, n) = m2::spurious_energy_fraction(trace, &rt, kr, kt)?;
        metrics.insert("spurious_energy_fraction".into(), json!(f));
        metrics.insert("spurious_energy_step".into(), json!(n));
        if hx.is_patch() {
            // Where the spurious energy sits: the error field restricted to the atoms within 3a of a
            // corner (zero elsewhere), over E0, and those atoms' share of the patch.
            let (c, r) = (hx.columns as i64 - 1, hx.rows as i64 - 1);
            let corners: Vec<[f64; 2]> = [(0, 0), (c, 0), (0, r), (c, r)]
                .iter()
                .map(|&(i, r)| hx.site(i, r))
                .collect();
            let near: Vec<bool> = trace
                .setup
                .x0
                .chunks_exact(2)
                .map(|x| {
                    corners
                        .iter()
                        .any(|k| (x[0] - k[0]).hypot(x[1] - k[1]) <= 3.0 * hx.a * (1.0 + 1e-9))
                })
                .collect();
            let map = atom_map(trace, &rt)?;
            let (last, refo) = (&trace.out[n], &rt.out[n]);
            let mut du = vec![0.0; trace.setup.x0.len()];
            let mut dv = du.clone();
            for (k, &j) in map.iter().enumerate() {
                if !near[k] {
                    continue;
                }
                for d in 0..2 {
                    du[2 * k + d] = last.u[2 * k + d] - refo.u[2 * j + d];
                    dv[2 * k + d] = last.v[2 * k + d] - refo.v[2 * j + d];
                }
            }
            let e_corner = m2::linear_energy(&trace.setup, &du, &dv, kr, kt)?;
            metrics.insert(
                "spurious_energy_corner_fraction".into(),
                json!(e_corner / e0),
            );
            metrics.insert(
                "corner_atom_share".into(),
                json!(near.iter().filter(|&&b| b).count() as f64 / near.len() as f64),
            );
        }
    }
    let eps = sc
        .strain
        .gradient
        .iter()
        .fold(0.0_f64, |m, e| m.max(e.abs()));
    if eps > 0.0 {
        // A single bond's force scale as an acceleration: k_r a |ε| / m.
        let scale = kr * hx.a * eps / hx.mass;
        metrics.insert(
            "ghost_force_rel_accel".into(),
            json!(m2::ghost_force_rel_accel(trace, scale)?),
        );
    }
    if coupled && sc.thermal.enabled {
        thermal_metrics_into(rec, run, trace, metrics)?;
    }
    Ok(())
}

/// The thermal coupling's metrics of any lattice (README.md, "summary.json"): `thermal_ledger_rel_error`,
/// `cell_momentum_change_max`, `cell_temperature_rel_error` and the per-cell means over the second half,
/// `md_temperature_rel_error` of the whole Ω_md against the grid.
fn thermal_metrics_into(
    rec: &Recording,
    run: &str,
    trace: &MdTrace,
    metrics: &mut Map<String, Value>,
) -> Result<(), String> {
    use crate::metrics2d as m2;
    let mut bcs: BTreeMap<u64, MdBc> = BTreeMap::new();
    for m in &rec.messages {
        if m.topic == Topic::MdBc {
            let (e, b): (Envelope, MdBc) =
                decode(m.topic, run, &m.bytes).map_err(|e| e.to_string())?;
            bcs.insert(e.step, b);
        }
    }
    let bcs: Vec<MdBc> = bcs.into_values().collect();
    let l = m2::thermal_ledger(&bcs, &trace.out);
    metrics.insert("thermal_ledger_rel_error".into(), json!(l.rel_error_max));
    metrics.insert("thermal_ledger_abs_error".into(), json!(l.abs_error_max));
    metrics.insert(
        "cell_momentum_change_max".into(),
        json!(l.momentum_change_max),
    );
    metrics.insert("thermal_heat_in_total".into(), json!(l.heat_total));
    metrics.insert("thermal_rescaled_total".into(), json!(l.rescaled_total));
    let from = bcs.len() / 2;
    // Per-cell averages over the same window, for the reader: atoms (md_out(n−1), t_n) and grid
    // (md_bc(n), t_n).
    let nc = bcs.first().map_or(0, |b| b.grid_cell_temperature.len());
    let (mut tm, mut tg, mut count) = (vec![0.0; nc], vec![0.0; nc], 0usize);
    for n in from.max(1)..bcs.len().min(trace.out.len() + 1) {
        let (o, b) = (&trace.out[n - 1], &bcs[n]);
        if o.cell_temperature.len() != nc || b.grid_cell_temperature.len() != nc {
            continue;
        }
        for c in 0..nc {
            tm[c] += o.cell_temperature[c];
            tg[c] += b.grid_cell_temperature[c];
        }
        count += 1;
    }
    let k = count.max(1) as f64;
    metrics.insert(
        "cell_temperature_md_mean".into(),
        json!(tm.iter().map(|t| t / k).collect::<Vec<f64>>()),
    );
    metrics.insert(
        "cell_temperature_grid_mean".into(),
        json!(tg.iter().map(|t| t / k).collect::<Vec<f64>>()),
    );
    metrics.insert(
        "cell_temperature_window_steps".into(),
        json!([from.max(1), from.max(1) + count]),
    );
    metrics.insert(
        "cell_temperature_rel_error".into(),
        json!(m2::cell_temperature_rel_error(&bcs, &trace.out, from)?),
    );
    // The whole Ω_md: |⟨T_md⟩ − ⟨T_grid⟩| / ⟨T_grid⟩ over the same window, cells averaged (the cells
    // hold equal numbers of atoms): whether the boundary keeps the heat.
    let (sm, sg): (f64, f64) = (tm.iter().sum(), tg.iter().sum());
    if count > 0 && sg > 0.0 {
        metrics.insert(
            "md_temperature_rel_error".into(),
            json!((sm - sg).abs() / sg),
        );
    }
    Ok(())
}
