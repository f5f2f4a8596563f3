//! Accuracy metrics of the 2D coupled scenes (issue 5), from recordings: pure functions over decoded
//! messages (no I/O). Units are the scene's (`SetupMd::units`): length, time, mass, energy as declared
//! there; temperatures in K (metal) or ε/k_B (lj).
//!
//! - [`linear_energy`]: linearised nearest-neighbour energy of a displacement/velocity field on the 2D
//!   hexagonal lattice of a `setup/md`;
//! - [`spurious_energy_fraction`]: that energy of the difference between a coupled run and a full-MD
//!   reference at the last step, over the initial energy;
//! - [`thermal_ledger`]: heat the bridge asked for against kinetic energy the MD's rescale realised;
//! - [`cell_temperature_rel_error`]: time-averaged MD cell temperatures against the thermal grid's;
//! - [`ghost_force_rel_accel`]: the largest atomic acceleration after the first step over a force scale.

use crate::metrics::MdTrace;
use schemas::{MdBc, MdOut, SetupMd};
use std::collections::HashMap;

/// A nearest-neighbour bond of the reference lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bond {
    /// First atom (index into the real atoms of `setup/md`), `i < j`.
    pub i: usize,
    /// Second atom.
    pub j: usize,
    /// Unit vector from atom i to atom j (minimum image along periodic directions) (dimensionless).
    pub e: [f64; 2],
}

/// Relative tolerance on |x0_j − x0_i| = a that makes a pair a bond.
const BOND_TOL: f64 = 1e-6;

/// The nearest-neighbour bonds of a 2D `setup/md`: pairs of real atoms whose reference positions `x0` lie
/// at distance `lattice_constant` a (within 1e-6·a), with the minimum-image convention along directions d
/// where `period[d] > 0` (an empty `period` means none). Found by binning the atoms into square bins of side
/// ≥ a (the periodic extent divided into a whole number of bins), so O(N). Bonds are in ascending (i, j)
/// order. Errors: dim ≠ 2, inconsistent lengths, a ≤ 0 or non-finite positions, a period not longer than 2a (the minimum image
/// would not be unique).
pub fn hex_bonds(setup: &SetupMd) -> Result<Vec<Bond>, String> {
    if setup.dim != 2 {
        return Err(format!("setup/md has dim {}, need 2", setup.dim));
    }
    let n = setup.mass.len();
    if setup.x0.len() != 2 * n {
        return Err(format!(
            "setup/md: x0 has {} values for {n} atoms (need {})",
            setup.x0.len(),
            2 * n
        ));
    }
    let a = setup.lattice_constant;
    if !(a.is_finite() && a > 0.0) {
        return Err(format!("setup/md: lattice constant {a} is not positive"));
    }
    if let Some(k) = setup.x0.iter().position(|x| !x.is_finite()) {
        return Err(format!("setup/md: atom {} has a non-finite x0", k / 2));
    }
    let period = match setup.period.len() {
        0 => [0.0, 0.0],
        2 => [setup.period[0], setup.period[1]],
        l => return Err(format!("setup/md: period has {l} values, need 2 (or none)")),
    };
    for (d, &l) in period.iter().enumerate() {
        if !(l.is_finite() && l >= 0.0) || (l > 0.0 && l <= 2.0 * a) {
            return Err(format!(
                "setup/md: period[{d}] = {l} (need 0 or > 2a = {})",
                2.0 * a
            ));
        }
    }
    // Bin side ≥ a(1 + tolerance) so that every bond joins atoms in the same or adjacent bins.
    let side = a * (1.0 + 1e-3);
    let mut lo = [f64::INFINITY; 2];
    for k in 0..n {
        for d in 0..2 {
            lo[d] = lo[d].min(setup.x0[2 * k + d]);
        }
    }
    // Per direction: number of bins when periodic (wrapping), and the bin width.
    let mut nbins = [0i64; 2];
    let mut width = [side; 2];
    for d in 0..2 {
        if period[d] > 0.0 {
            nbins[d] = ((period[d] / side).floor() as i64).max(1);
            width[d] = period[d] / nbins[d] as f64;
        }
    }
    let bin_of = |k: usize| -> [i64; 2] {
        let mut b = [0i64; 2];
        for d in 0..2 {
            let x = setup.x0[2 * k + d];
            b[d] = if period[d] > 0.0 {
                let w = x - period[d] * (x / period[d]).floor();
                ((w / width[d]).floor() as i64).clamp(0, nbins[d] - 1)
            } else {
                ((x - lo[d]) / width[d]).floor() as i64
            };
        }
        b
    };
    let bins: Vec<[i64; 2]> = (0..n).map(bin_of).collect();
    let mut members: HashMap<[i64; 2], Vec<usize>> = HashMap::new();
    for (k, b) in bins.iter().enumerate() {
        members.entry(*b).or_default().push(k);
    }
    let mut bonds = Vec::new();
    let mut seen: Vec<[i64; 2]> = Vec::with_capacity(9);
    for i in 0..n {
        seen.clear();
        for oy in -1..=1 {
            for ox in -1..=1 {
                let mut b = [bins[i][0] + ox, bins[i][1] + oy];
                for d in 0..2 {
                    if period[d] > 0.0 {
                        b[d] = b[d].rem_euclid(nbins[d]);
                    }
                }
                if !seen.contains(&b) {
                    seen.push(b);
                }
            }
        }
        let mut js: Vec<usize> = seen
            .iter()
            .filter_map(|b| members.get(b))
            .flatten()
            .copied()
            .filter(|&j| j > i)
            .collect();
        js.sort_unstable();
        for j in js {
            let mut r = [0.0; 2];
            for d in 0..2 {
                r[d] = setup.x0[2 * j + d] - setup.x0[2 * i + d];
                if period[d] > 0.0 {
                    r[d] -= period[d] * (r[d] / period[d]).round();
                }
            }
            let dist = r[0].hypot(r[1]);
            if (dist - a).abs() <= BOND_TOL * a {
                bonds.push(Bond {
                    i,
                    j,
                    e: [r[0] / dist, r[1] / dist],
                });
            }
        }
    }
    Ok(bonds)
}

/// Linearised nearest-neighbour energy of a 2D hexagonal-lattice field (energy):
/// ½ Σ_α m_α |dv_α|² + Σ_bonds ½ [k_r ((Δu)·ê)² + k_t ((Δu)·t̂)²], Δu = du_j − du_i, ê the unit bond vector
/// of [`hex_bonds`] (minimum image along periodic directions), t̂ ⊥ ê. `du` (length) and `dv`
/// (length/time) are flat `[atom][x, y]` in the order of `setup.atom_id`; masses from `setup.mass`;
/// `k_r`, `k_t` the radial and tangential bond stiffnesses (energy/length²) (for a central pair potential
/// k_r = φ''(a), k_t = φ'(a)/a, which is 0 at the equilibrium spacing). Errors: those of [`hex_bonds`],
/// `du`/`dv` of the wrong length.
pub fn linear_energy(
    setup: &SetupMd,
    du: &[f64],
    dv: &[f64],
    k_r: f64,
    k_t: f64,
) -> Result<f64, String> {
    let bonds = hex_bonds(setup)?;
    linear_energy_on(&bonds, &setup.mass, du, dv, k_r, k_t)
}

/// [`linear_energy`] over a given bond list (so repeated evaluations share one neighbour search).
fn linear_energy_on(
    bonds: &[Bond],
    mass: &[f64],
    du: &[f64],
    dv: &[f64],
    k_r: f64,
    k_t: f64,
) -> Result<f64, String> {
    let n = mass.len();
    for (what, v) in [("du", du), ("dv", dv)] {
        if v.len() != 2 * n {
            return Err(format!(
                "{what} has {} values for {n} atoms (need {})",
                v.len(),
                2 * n
            ));
        }
    }
    let kinetic: f64 = (0..n)
        .map(|k| 0.5 * mass[k] * (dv[2 * k] * dv[2 * k] + dv[2 * k + 1] * dv[2 * k + 1]))
        .sum();
    let potential: f64 = bonds
        .iter()
        .map(|b| {
            let d = [du[2 * b.j] - du[2 * b.i], du[2 * b.j + 1] - du[2 * b.i + 1]];
            let r = d[0] * b.e[0] + d[1] * b.e[1];
            let t = -d[0] * b.e[1] + d[1] * b.e[0];
            0.5 * (k_r * r * r + k_t * t * t)
        })
        .sum();
    Ok(kinetic + potential)
}

/// Spurious (reflected) energy of a coupled 2D run: at the last `md_out` step n of `run`, the atoms of
/// `run` are matched to the `reference` (full-MD) atoms by `atom_id`, and E_lin(u − u_ref, v − v_ref) is
/// divided by E_lin(u0, v0) of `run.setup` ([`linear_energy`] on the run's lattice, stiffnesses `k_r`,
/// `k_t` (energy/length²)). Returns (fraction (dimensionless), n). Errors: `run` has no `md_out`, the
/// reference lacks step n, an atom id of `run` missing from the reference (the first one is named), a
/// dimension mismatch, E0 = 0.
pub fn spurious_energy_fraction(
    run: &MdTrace,
    reference: &MdTrace,
    k_r: f64,
    k_t: f64,
) -> Result<(f64, usize), String> {
    let n = run
        .out
        .len()
        .checked_sub(1)
        .ok_or("the run has no md_out")?;
    let r_out = reference.out.get(n).ok_or(format!(
        "the reference has no md_out step {n} (it has {} steps)",
        reference.out.len()
    ))?;
    let out = &run.out[n];
    if reference.setup.dim != run.setup.dim {
        return Err(format!(
            "reference has dim {}, run has dim {}",
            reference.setup.dim, run.setup.dim
        ));
    }
    let d = run.setup.dim as usize;
    let map = crate::metrics::atom_map(run, reference)?;
    let na = map.len();
    for (what, len, want) in [
        ("run md_out u", out.u.len(), na * d),
        ("run md_out v", out.v.len(), na * d),
        (
            "reference md_out u",
            r_out.u.len(),
            reference.setup.atom_id.len() * d,
        ),
        (
            "reference md_out v",
            r_out.v.len(),
            reference.setup.atom_id.len() * d,
        ),
    ] {
        if len != want {
            return Err(format!("{what} (step {n}) has {len} values, need {want}"));
        }
    }
    let diff = |a: &[f64], b: &[f64]| -> Vec<f64> {
        (0..na * d)
            .map(|k| a[k] - b[map[k / d] * d + k % d])
            .collect()
    };
    let (du, dv) = (diff(&out.u, &r_out.u), diff(&out.v, &r_out.v));
    let bonds = hex_bonds(&run.setup)?;
    let m = &run.setup.mass;
    let e0 = linear_energy_on(&bonds, m, &run.setup.u0, &run.setup.v0, k_r, k_t)?;
    if e0 == 0.0 || !e0.is_finite() {
        return Err(format!("the run's initial linearised energy is {e0}"));
    }
    let e = linear_energy_on(&bonds, m, &du, &dv, k_r, k_t)?;
    Ok((e / e0, n))
}

/// Energy ledger of the thermal coupling over a run (see [`thermal_ledger`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalLedger {
    /// max over steps of |realised − heat| / |heat| (dimensionless); 0 for steps where both are 0 or
    /// both below 1e-9 of the run's largest |heat| (round-off), infinity where heat = 0 but realised ≠ 0
    /// (NaN propagates).
    pub rel_error_max: f64,
    /// max over steps of `md_out(n).rescale_momentum_change` (dimensionless).
    pub momentum_change_max: f64,
    /// Σ_n `md_bc(n).heat_in`, the heat the bridge asked the atoms to take (energy).
    pub heat_total: f64,
    /// Σ_n `md_out(n).rescale_kinetic`, the kinetic energy the rescale realised (energy).
    pub rescaled_total: f64,
    /// Steps with `heat_in` ≠ 0.
    pub steps_with_heat: usize,
    /// max over steps of |realised − heat| (energy): the ledger where the net heat nearly vanishes (a
    /// steady flow through Ω_md: what enters one face leaves the other), which the relative error cannot
    /// measure.
    pub abs_error_max: f64,
}

/// max that keeps a NaN (f64::max would drop it).
fn max_nan(acc: f64, x: f64) -> f64 {
    if x.is_nan() || x > acc {
        x
    } else {
        acc
    }
}

/// Thermal ledger: for particle step n, `md_bc(n).heat_in` is the heat the bridge asked for (the λ_c it
/// sent) and `md_out(n).rescale_kinetic` the kinetic energy the MD realised with them (energy). `bcs[n]`
/// = md_bc(n), `outs[n]` = md_out(n); steps beyond the shorter slice are ignored.
pub fn thermal_ledger(bcs: &[MdBc], outs: &[MdOut]) -> ThermalLedger {
    let mut l = ThermalLedger {
        rel_error_max: 0.0,
        momentum_change_max: 0.0,
        heat_total: 0.0,
        rescaled_total: 0.0,
        steps_with_heat: 0,
        abs_error_max: 0.0,
    };
    // Steps whose |Q| is round-off of the run's largest (1e-9 of it: a start from rest, a flow whose
    // in and out cancel) have no meaningful relative error; they count in `abs_error_max` only.
    let q_max = bcs.iter().fold(0.0_f64, |m, b| m.max(b.heat_in.abs()));
    for (bc, out) in bcs.iter().zip(outs) {
        let (q, k) = (bc.heat_in, out.rescale_kinetic);
        let rel = if q != 0.0 && q.abs() < 1e-9 * q_max && (k - q).abs() < 1e-9 * q_max {
            0.0
        } else if q == 0.0 {
            if k == 0.0 {
                0.0
            } else {
                f64::INFINITY
            }
        } else {
            (k - q).abs() / q.abs()
        };
        l.rel_error_max = max_nan(l.rel_error_max, rel);
        l.abs_error_max = max_nan(l.abs_error_max, (k - q).abs());
        l.momentum_change_max = max_nan(l.momentum_change_max, out.rescale_momentum_change);
        l.heat_total += q;
        l.rescaled_total += k;
        l.steps_with_heat += usize::from(q != 0.0);
    }
    l
}

/// Time-averaged cell temperatures of the atoms against the thermal grid's: over particle steps n with
/// n ≥ max(`from_step`, 1) for which both md_bc(n) and md_out(n−1) exist, averages per cell
/// `md_out(n−1).cell_temperature` (the atoms at t_n) and `md_bc(n).grid_cell_temperature` (the grid at t_n)
/// (temperature), and returns max over cells |⟨T_md⟩ − ⟨T_grid⟩| / ⟨T_grid⟩ (dimensionless).
/// `bcs[n]` = md_bc(n), `outs[n]` = md_out(n). Errors: no such steps, no cells, a step whose cell
/// count differs from the first's (naming the step).
pub fn cell_temperature_rel_error(
    bcs: &[MdBc],
    outs: &[MdOut],
    from_step: usize,
) -> Result<f64, String> {
    let first = from_step.max(1);
    let end = bcs.len().min(outs.len() + 1);
    if first >= end {
        return Err(format!(
            "no particle step n ≥ {first} with md_bc(n) and md_out(n−1) ({} md_bc, {} md_out)",
            bcs.len(),
            outs.len()
        ));
    }
    let nc = outs[first - 1].cell_temperature.len();
    if nc == 0 {
        return Err(format!("md_out({}) has no cell temperatures", first - 1));
    }
    let (mut t_md, mut t_grid) = (vec![0.0; nc], vec![0.0; nc]);
    for n in first..end {
        let (tm, tg) = (&outs[n - 1].cell_temperature, &bcs[n].grid_cell_temperature);
        if tm.len() != nc || tg.len() != nc {
            return Err(format!(
                "step {n}: md_out({}) has {} cell temperatures, md_bc({n}) has {}, expected {nc}",
                n - 1,
                tm.len(),
                tg.len()
            ));
        }
        for c in 0..nc {
            t_md[c] += tm[c];
            t_grid[c] += tg[c];
        }
    }
    let steps = (end - first) as f64;
    Ok((0..nc)
        .map(|c| {
            let (m, g) = (t_md[c] / steps, t_grid[c] / steps);
            (m - g).abs() / g
        })
        .fold(0.0, max_nan))
}

/// Ghost-force figure: `md_out(0).accel_max` (the largest |a| over the real atoms after the first particle
/// step (length/time²)) over `scale` (length/time²), the acceleration a bond's force scale gives an atom
/// (chosen by the caller, e.g. k_r·a/m). Errors: no `md_out`, `scale` not positive and finite.
pub fn ghost_force_rel_accel(trace: &MdTrace, scale: f64) -> Result<f64, String> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(format!("acceleration scale {scale} is not positive"));
    }
    let out = trace.out.first().ok_or("the run has no md_out")?;
    Ok(out.accel_max / scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use schemas::{MdEnergy, Units};

    fn setup(x0: Vec<f64>, a: f64, period: [f64; 2]) -> SetupMd {
        let n = x0.len() / 2;
        SetupMd {
            units: Units::Lj,
            dim: 2,
            lattice_constant: a,
            atom_id: (0..n as i64).collect(),
            x0,
            mass: vec![1.0; n],
            boundary: vec![],
            ghost_x0: vec![],
            dt: 0.01,
            n_sub: 1,
            linear_k: 1.0,
            energy0: MdEnergy::default(),
            u0: vec![0.0; 2 * n],
            v0: vec![0.0; 2 * n],
            f0_interior: vec![0.0; 2 * n],
            period: period.to_vec(),
        }
    }

    /// Hexagonal strip: `rows` rows of `m` atoms along x (odd rows shifted by a/2), origin off zero so that
    /// positions straddle the periodic cell; periodic along x with period m·a if `periodic`.
    fn strip(m: usize, rows: usize, a: f64, periodic: bool) -> SetupMd {
        let mut x0 = Vec::with_capacity(2 * m * rows);
        for j in 0..rows {
            for i in 0..m {
                x0.push(-2.3 * a + (i as f64 + 0.5 * (j % 2) as f64) * a);
                x0.push(0.7 + j as f64 * a * 3f64.sqrt() / 2.0);
            }
        }
        let period = if periodic { m as f64 * a } else { 0.0 };
        setup(x0, a, [period, 0.0])
    }

    fn md_out(u: Vec<f64>, v: Vec<f64>) -> MdOut {
        MdOut {
            u_boundary: vec![],
            u,
            v,
            f_interior: vec![],
            energy: MdEnergy::default(),
            cell_temperature: vec![],
            accel_max: 0.0,
            rescale_kinetic: 0.0,
            rescale_momentum_change: 0.0,
        }
    }

    fn md_bc(heat_in: f64, grid_cell_temperature: Vec<f64>) -> MdBc {
        MdBc {
            ghost_coarse: vec![],
            boundary_coarse: vec![],
            thk_history: vec![],
            lambda: vec![],
            heat_in,
            grid_cell_temperature,
        }
    }

    #[test]
    fn bond_counts_of_periodic_and_open_strips() {
        let (m, rows, a) = (6, 4, 1.1225);
        let per = hex_bonds(&strip(m, rows, a, true)).expect("bonds");
        let open = hex_bonds(&strip(m, rows, a, false)).expect("bonds");
        // Periodic: M bonds per row, 2M per row pair; open: M − 1 per row, 2M − 1 per row pair.
        assert_eq!(per.len(), 3 * rows * m - 2 * m);
        assert_eq!(open.len(), rows * (m - 1) + (rows - 1) * (2 * m - 1));
        let mut coord = vec![0usize; m * rows];
        for b in &per {
            assert!(b.i < b.j);
            assert!((b.e[0].hypot(b.e[1]) - 1.0).abs() < 1e-12);
            coord[b.i] += 1;
            coord[b.j] += 1;
        }
        // Interior rows: full hexagonal coordination 6; edge rows 4.
        assert!(
            coord[m..m * (rows - 1)].iter().all(|&c| c == 6),
            "{coord:?}"
        );
        assert!(coord[..m].iter().all(|&c| c == 4));
        // A reference-run-sized strip (50 000 atoms) through the binning.
        let (m, rows) = (250, 200);
        let big = strip(m, rows, a, true);
        let t = std::time::Instant::now();
        let n_big = hex_bonds(&big).expect("bonds").len();
        let dt = t.elapsed().as_secs_f64();
        println!(
            "strip 6×4: {} periodic bonds, {} open; {}-atom strip: {n_big} bonds in {dt:.3} s",
            per.len(),
            open.len(),
            m * rows
        );
        assert_eq!(n_big, 3 * rows * m - 2 * m);
        assert!(dt < 5.0, "{dt}");
    }

    #[test]
    fn translation_and_rotation_cost_no_bond_energy() {
        let s = strip(7, 5, 1.0, true);
        let n = s.mass.len();
        let du: Vec<f64> = (0..2 * n)
            .map(|k| if k % 2 == 0 { 0.3 } else { -0.7 })
            .collect();
        let zero = vec![0.0; 2 * n];
        assert_eq!(linear_energy(&s, &du, &zero, 3.0, 0.5).expect("e"), 0.0);
        // Infinitesimal rotation u = ω ẑ × x (open strip: not periodic): no stretch, pure tangential.
        let s = strip(7, 5, 1.0, false);
        let w = 1e-3;
        let du: Vec<f64> = (0..n)
            .flat_map(|k| [-w * s.x0[2 * k + 1], w * s.x0[2 * k]])
            .collect();
        let nb = hex_bonds(&s).expect("bonds").len() as f64;
        let radial = linear_energy(&s, &du, &zero, 3.0, 0.0).expect("e");
        let tangential = linear_energy(&s, &du, &zero, 0.0, 2.0).expect("e");
        let want = nb * 0.5 * 2.0 * w * w;
        println!("rotation: radial {radial:.2e}, tangential {tangential:.6e} (want {want:.6e})");
        assert!(radial.abs() < 1e-12 * want, "{radial}");
        assert!((tangential - want).abs() < 1e-12 * want);
    }

    #[test]
    fn single_bond_radial_and_tangential() {
        let a = 1.3;
        let (c, s) = (0.5, 3f64.sqrt() / 2.0); // bond at 60°
        let st = setup(vec![0.0, 0.0, a * c, a * s], a, [0.0, 0.0]);
        let zero = [0.0; 4];
        let (kr, kt, d) = (5.0, 0.8, 0.01);
        let e = linear_energy(&st, &[0.0, 0.0, d * c, d * s], &zero, kr, kt).expect("e");
        assert!((e - 0.5 * kr * d * d).abs() < 1e-15 * kr, "{e}");
        let e = linear_energy(&st, &[0.0, 0.0, -d * s, d * c], &zero, kr, kt).expect("e");
        assert!((e - 0.5 * kt * d * d).abs() < 1e-15 * kr, "{e}");
        // Not at distance a (beyond the 1e-6 tolerance): no bond.
        let far = setup(vec![0.0, 0.0, a * (1.0 + 1e-5), 0.0], a, [0.0, 0.0]);
        assert!(hex_bonds(&far).expect("bonds").is_empty());
        let near = setup(vec![0.0, 0.0, a * (1.0 + 1e-7), 0.0], a, [0.0, 0.0]);
        assert_eq!(hex_bonds(&near).expect("bonds").len(), 1);
    }

    #[test]
    fn wrap_around_bonds_are_found() {
        let (m, a, kr, kt, d) = (5, 1.0, 2.0, 0.5, 0.02);
        let per = strip(m, 1, a, true);
        let open = strip(m, 1, a, false);
        let zero = vec![0.0; 2 * m];
        let mut du = zero.clone();
        du[0] = d; // atom 0 along the row: bonds to atom 1 and, across the wrap, atom m − 1
        let ep = linear_energy(&per, &du, &zero, kr, kt).expect("e");
        let eo = linear_energy(&open, &du, &zero, kr, kt).expect("e");
        assert!((ep - kr * d * d).abs() < 1e-15, "{ep}");
        assert!((eo - 0.5 * kr * d * d).abs() < 1e-15, "{eo}");
        du[0] = 0.0;
        du[1] = d; // across the row: tangential on both bonds
        let ep = linear_energy(&per, &du, &zero, kr, kt).expect("e");
        assert!((ep - kt * d * d).abs() < 1e-15, "{ep}");
        let wrap = hex_bonds(&per).expect("bonds");
        let b = wrap
            .iter()
            .find(|b| b.i == 0 && b.j == m - 1)
            .expect("wrap bond");
        assert_eq!(b.e, [-1.0, 0.0], "minimum image: from atom 0 to the left");
    }

    #[test]
    fn hand_computed_triangle() {
        let s3 = 3f64.sqrt();
        let mut st = setup(vec![0.0, 0.0, 1.0, 0.0, 0.5, s3 / 2.0], 1.0, [0.0, 0.0]);
        st.mass = vec![1.0, 2.0, 3.0];
        let du = [0.0, 0.0, 0.1, 0.0, 0.0, 0.2];
        let dv = [0.1, 0.0, 0.0, 0.1, 0.1, 0.1];
        let (kr, kt) = (2.0, 0.5);
        // Kinetic ½(1·0.01 + 2·0.01 + 3·0.02) = 0.045. Bonds (r = Δu·ê, t = Δu·t̂):
        // 0–1: r² = 0.01, t² = 0; 0–2: r² = 0.03, t² = 0.01; 1–2: r² = 0.0325 + 0.01√3, t² = 0.0175 − 0.01√3.
        let want = 0.045
            + 0.5 * kr * (0.01 + 0.03 + 0.0325 + 0.01 * s3)
            + 0.5 * kt * (0.01 + 0.0175 - 0.01 * s3);
        let e = linear_energy(&st, &du, &dv, kr, kt).expect("e");
        println!("triangle: E_lin = {e:.15} (hand {want:.15})");
        assert!((e - want).abs() < 1e-15, "{e} vs {want}");
    }

    #[test]
    fn linear_energy_refuses_bad_input() {
        let s = strip(4, 2, 1.0, true);
        let z = vec![0.0; 16];
        assert!(linear_energy(&s, &z[..15], &z, 1.0, 1.0).is_err());
        assert!(linear_energy(&s, &z, &z[..14], 1.0, 1.0).is_err());
        let mut s3 = s.clone();
        s3.dim = 3;
        assert!(linear_energy(&s3, &z, &z, 1.0, 1.0).is_err());
        let mut short = s.clone();
        short.period = vec![2.0, 0.0];
        let e = hex_bonds(&short).expect_err("period 2a");
        assert!(e.contains("period[0]"), "{e}");
        let mut nan = s;
        nan.x0[5] = f64::NAN;
        assert!(hex_bonds(&nan).expect_err("nan").contains("atom 2"));
    }

    /// A full-MD reference strip (ids 100 + k, random state over three steps) and a coupled run on its rows
    /// 1..4 listed in reverse order, whose last state is the reference's plus a known perturbation.
    fn traces() -> (MdTrace, MdTrace) {
        let (m, rows) = (8, 6);
        let mut rs = strip(m, rows, 1.0, true);
        rs.atom_id = (0..(m * rows) as i64).map(|k| 100 + k).collect();
        let nr = m * rows;
        let mut seed = 1u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let out: Vec<MdOut> = (0..3)
            .map(|_| {
                md_out(
                    (0..2 * nr).map(|_| rnd()).collect(),
                    (0..2 * nr).map(|_| rnd()).collect(),
                )
            })
            .collect();
        let reference = MdTrace {
            setup: rs.clone(),
            out,
        };
        let picked: Vec<usize> = (m..(rows - 1) * m).rev().collect();
        let mut s = setup(
            picked
                .iter()
                .flat_map(|&k| [rs.x0[2 * k], rs.x0[2 * k + 1]])
                .collect(),
            1.0,
            [m as f64, 0.0],
        );
        s.atom_id = picked.iter().map(|&k| rs.atom_id[k]).collect();
        s.mass = vec![2.0; picked.len()];
        s.v0[6] = 1.0; // E0 = ½·2·1² = 1
        let take = |f: &[f64]| -> Vec<f64> {
            picked
                .iter()
                .flat_map(|&k| [f[2 * k], f[2 * k + 1]])
                .collect()
        };
        let mut run_out: Vec<MdOut> = reference
            .out
            .iter()
            .map(|o| md_out(take(&o.u), take(&o.v)))
            .collect();
        let last = run_out.last_mut().expect("steps");
        for k in 0..picked.len() {
            last.u[2 * k] += 0.25; // uniform translation: no energy
            last.u[2 * k + 1] -= 0.5;
        }
        last.v[9] += 0.2; // ½·2·0.2² = 0.04
        (
            MdTrace {
                setup: s,
                out: run_out,
            },
            reference,
        )
    }

    #[test]
    fn spurious_energy_of_a_known_difference() {
        let (run, reference) = traces();
        let (f, n) = spurious_energy_fraction(&run, &reference, 3.0, 0.7).expect("fraction");
        println!("spurious energy fraction {f:.15} at step {n} (hand 0.04)");
        assert_eq!(n, 2);
        assert!((f - 0.04).abs() < 1e-13, "{f}");
        // The reference must hold step n.
        let mut short = MdTrace {
            setup: reference.setup.clone(),
            out: reference.out[..2].to_vec(),
        };
        let e = spurious_energy_fraction(&run, &short, 3.0, 0.7).expect_err("short");
        assert!(e.contains("step 2"), "{e}");
        // A run atom the reference lacks is named.
        short.out = reference.out.clone();
        short.setup.atom_id[20] = 7;
        let e = spurious_energy_fraction(&run, &short, 3.0, 0.7).expect_err("missing");
        assert_eq!(e, "reference has no atom 120");
        // E0 = 0 is refused.
        let mut still = MdTrace {
            setup: run.setup.clone(),
            out: run.out.clone(),
        };
        still.setup.v0.fill(0.0);
        assert!(spurious_energy_fraction(&still, &reference, 3.0, 0.7).is_err());
        still.out.clear();
        assert!(spurious_energy_fraction(&still, &reference, 3.0, 0.7).is_err());
    }

    #[test]
    fn thermal_ledger_compares_asked_and_realised() {
        let heat = [0.0, 2.0, 4.0, 0.0, -1.0, 9.0];
        let realised = [0.0, 2.0 + 2e-12, 3.9, 0.0, -1.0];
        let mom = [0.0, 1e-16, 3e-16, 0.0, 2e-16];
        let bcs: Vec<MdBc> = heat.iter().map(|&q| md_bc(q, vec![])).collect();
        let mut outs: Vec<MdOut> = realised
            .iter()
            .zip(&mom)
            .map(|(&k, &p)| MdOut {
                rescale_kinetic: k,
                rescale_momentum_change: p,
                ..md_out(vec![], vec![])
            })
            .collect();
        let l = thermal_ledger(&bcs, &outs);
        println!("{l:?}");
        assert!(
            (l.rel_error_max - 0.025).abs() < 1e-15,
            "{}",
            l.rel_error_max
        );
        assert_eq!(l.momentum_change_max, 3e-16);
        assert_eq!(l.heat_total, 5.0, "the unmatched md_bc(5) is ignored");
        assert!((l.rescaled_total - (4.9 + 2e-12)).abs() < 1e-14);
        assert_eq!(l.steps_with_heat, 3);
        assert!((l.abs_error_max - 0.1).abs() < 1e-14, "{}", l.abs_error_max);
        // A round-off step (|Q| and |ΔK − Q| below 1e-9 of the largest |Q| = 9) has no relative error.
        let mut tiny = bcs.clone();
        tiny[0] = md_bc(-4e-15, vec![]);
        let mut tiny_out = outs.clone();
        tiny_out[0].rescale_kinetic = -1.6e-15;
        let lt = thermal_ledger(&tiny, &tiny_out);
        assert!((lt.rel_error_max - 0.025).abs() < 1e-15, "{lt:?}");
        assert!(lt.abs_error_max >= 2.4e-15);
        outs[3].rescale_kinetic = 1e-3; // realised with no heat asked
        assert_eq!(thermal_ledger(&bcs, &outs).rel_error_max, f64::INFINITY);
        outs[2].rescale_kinetic = f64::NAN; // a NaN is not lost in the max
        assert!(thermal_ledger(&bcs, &outs).rel_error_max.is_nan());
    }

    #[test]
    fn cell_temperatures_pair_atoms_at_t_n_with_the_grid_at_t_n() {
        let outs: Vec<MdOut> = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [100.0, 100.0]]
            .iter()
            .map(|t| MdOut {
                cell_temperature: t.to_vec(),
                ..md_out(vec![], vec![])
            })
            .collect();
        let bcs: Vec<MdBc> = [[999.0, 999.0], [1.0, 2.0], [3.0, 4.0], [5.0, 8.0]]
            .iter()
            .map(|t| md_bc(0.0, t.to_vec()))
            .collect();
        // n = 1..3: ⟨T_md⟩ = (3, 4) from md_out(0..2), ⟨T_grid⟩ = (3, 14/3) from md_bc(1..3).
        let e = cell_temperature_rel_error(&bcs, &outs, 0).expect("e");
        println!("cell temperature rel error {e:.15} (hand 1/7)");
        assert!((e - 1.0 / 7.0).abs() < 1e-15, "{e}");
        let e = cell_temperature_rel_error(&bcs, &outs, 3).expect("e");
        assert!((e - 0.25).abs() < 1e-15, "{e}");
        assert!(cell_temperature_rel_error(&bcs, &outs, 4).is_err());
        assert!(cell_temperature_rel_error(&bcs[..1], &outs, 0).is_err());
        let mut bad = bcs.clone();
        bad[2].grid_cell_temperature.push(1.0);
        let e = cell_temperature_rel_error(&bad, &outs, 1).expect_err("mismatch");
        assert!(e.starts_with("step 2:"), "{e}");
        let empty: Vec<MdOut> = outs.iter().map(|_| md_out(vec![], vec![])).collect();
        assert!(cell_temperature_rel_error(&bcs, &empty, 1).is_err());
    }

    #[test]
    fn ghost_force_uses_the_first_step() {
        let s = strip(4, 2, 1.0, true);
        let out = [0.5, 7.0]
            .iter()
            .map(|&a| MdOut {
                accel_max: a,
                ..md_out(vec![], vec![])
            })
            .collect();
        let mut t = MdTrace { setup: s, out };
        assert_eq!(ghost_force_rel_accel(&t, 2.0).expect("ratio"), 0.25);
        assert!(ghost_force_rel_accel(&t, 0.0).is_err());
        assert!(ghost_force_rel_accel(&t, f64::NAN).is_err());
        t.out.clear();
        assert!(ghost_force_rel_accel(&t, 2.0).is_err());
    }
}
