//! Stability probe of a pair of 2D THK boundaries: a harmonic hexagonal strip between them, started from a
//! localised packet at rest, integrated with velocity Verlet; the energy left in the strip is recorded.
//!
//! With exact kernels the strip is part of an infinite lattice at rest outside, so its energy (bonds with
//! both atoms in the strip, plus kinetic) never exceeds the initial energy E0 beyond the O((ωδt)²)
//! oscillation of Verlet's discrete energy, and decays as the packet leaves. A truncated boundary that
//! ends with more energy than it started with has pumped energy in — unstable or non-passive; the probe
//! flags it ([`ProbeResult::grew`]). A heuristic, not a proof: a slowly growing mode may need a longer run.

use super::fourier::RowThk;
use super::hex::{HexLattice, Side};
use super::kernel2d::ThkKernel2d;
use crate::BridgeError;

/// Outcome of [`stability_probe`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeResult {
    /// MD steps run.
    pub steps: usize,
    /// Largest strip energy over the run / E0 [dimensionless].
    pub energy_max: f64,
    /// Strip energy at the end / E0 [dimensionless].
    pub energy_end: f64,
}

impl ProbeResult {
    /// Whether the strip ended with more energy than it started with (energy pumped in by the boundary).
    pub fn grew(&self) -> bool {
        self.energy_end > 1.0 || self.energy_end.is_nan()
    }
}

/// The three bonds each atom (i, r) owns in the sheared labelling: (Δi, Δr).
const OWNED: [(i64, i64); 3] = [(1, 0), (0, 1), (-1, 1)];

/// Runs `steps` MD steps of a strip of `rows` rows of `lattice` between the ghost rows of `bottom`
/// (eliminated rows below, [`Side::Bottom`]) and `top` ([`Side::Top`]), from a radial Gaussian packet
/// (width 2a, amplitude 1e-3 a) centred in the strip, at rest. Errors: kernel sides, M or δt inconsistent
/// with the lattice or each other, rows < 4, steps = 0, invalid kernels.
pub fn stability_probe(
    lattice: &HexLattice,
    bottom: &ThkKernel2d,
    top: &ThkKernel2d,
    rows: usize,
    steps: usize,
) -> Result<ProbeResult, BridgeError> {
    lattice.check()?;
    let bad = |reason: String| BridgeError::Invalid {
        what: "stability probe",
        reason,
    };
    let m = lattice.atoms_per_row;
    if bottom.side != Side::Bottom || top.side != Side::Top {
        return Err(bad("kernels must be (bottom, top)".into()));
    }
    if bottom.atoms_per_row != m || top.atoms_per_row != m {
        return Err(bad(format!("kernels are not for M = {m} atoms per row")));
    }
    if bottom.dt != top.dt {
        return Err(bad("the two kernels have different δt".into()));
    }
    if rows < 4 || steps == 0 {
        return Err(bad(format!(
            "rows = {rows} (need ≥ 4), steps = {steps} (need ≥ 1)"
        )));
    }
    let dt = bottom.dt;
    let mut hb = RowThk::new(bottom)?;
    let mut ht = RowThk::new(top)?;
    let h = 3.0_f64.sqrt() / 2.0;
    let dirs = [[1.0, 0.0], [0.5, h], [-0.5, h]];
    let k = dirs.map(|d| lattice.bond_stiffness(d));
    let n = 2 * m;
    let nd = n * rows;
    // Packet: u = A e^{−(r/σ)²} r̂ about the strip centre, periodic distance along x; boundary rows zero.
    let a = lattice.spacing;
    let period = m as f64 * a;
    let (xc, yc) = (
        0.5 * period,
        0.5 * (rows as f64 - 1.0) * lattice.row_spacing(),
    );
    let sigma = 2.0 * a;
    let mut u = vec![0.0; nd];
    for r in 1..rows - 1 {
        for i in 0..m {
            let x = ((i as f64 + 0.5 * r as f64) * a).rem_euclid(period);
            let dx = (x - xc + 0.5 * period).rem_euclid(period) - 0.5 * period;
            let dy = r as f64 * lattice.row_spacing() - yc;
            let rr = (dx * dx + dy * dy).sqrt();
            if rr > 0.0 {
                let amp = 1e-3 * a * (-(rr / sigma).powi(2)).exp();
                u[2 * (r * m + i)] = amp * dx / rr;
                u[2 * (r * m + i) + 1] = amp * dy / rr;
            }
        }
    }
    let at = |u: &[f64], gb: &[f64], gt: &[f64], r: i64, i: usize| -> [f64; 2] {
        if r < 0 {
            [gb[2 * i], gb[2 * i + 1]]
        } else if r >= rows as i64 {
            [gt[2 * i], gt[2 * i + 1]]
        } else {
            let p = 2 * (r as usize * m + i);
            [u[p], u[p + 1]]
        }
    };
    let accel = |u: &[f64], gb: &[f64], gt: &[f64], acc: &mut [f64]| {
        acc.iter_mut().for_each(|x| *x = 0.0);
        for r in -1..rows as i64 {
            for i in 0..m {
                let own = at(u, gb, gt, r, i);
                for (b, &(di, dr)) in OWNED.iter().enumerate() {
                    let rp = r + dr;
                    if (r < 0 && dr == 0) || rp > rows as i64 {
                        continue;
                    }
                    let ip = (i as i64 + di).rem_euclid(m as i64) as usize;
                    let up = at(u, gb, gt, rp, ip);
                    let d = [up[0] - own[0], up[1] - own[1]];
                    let kk = &k[b];
                    let f = [kk[0] * d[0] + kk[1] * d[1], kk[2] * d[0] + kk[3] * d[1]];
                    if r >= 0 {
                        let p = 2 * (r as usize * m + i);
                        acc[p] += f[0] / lattice.mass;
                        acc[p + 1] += f[1] / lattice.mass;
                    }
                    if rp < rows as i64 {
                        let p = 2 * (rp as usize * m + ip);
                        acc[p] -= f[0] / lattice.mass;
                        acc[p + 1] -= f[1] / lattice.mass;
                    }
                }
            }
        }
    };
    let energy = |u: &[f64], v: &[f64]| -> f64 {
        let mut e = 0.0;
        for r in 0..rows {
            for i in 0..m {
                let p = 2 * (r * m + i);
                e += 0.5 * lattice.mass * (v[p] * v[p] + v[p + 1] * v[p + 1]);
                for (b, &(di, dr)) in OWNED.iter().enumerate() {
                    let rp = r as i64 + dr;
                    if rp >= rows as i64 {
                        continue;
                    }
                    let ip = (i as i64 + di).rem_euclid(m as i64) as usize;
                    let q = 2 * (rp as usize * m + ip);
                    let d = [u[q] - u[p], u[q + 1] - u[p + 1]];
                    let kk = &k[b];
                    e += 0.5
                        * (d[0] * (kk[0] * d[0] + kk[1] * d[1])
                            + d[1] * (kk[2] * d[0] + kk[3] * d[1]));
                }
            }
        }
        e
    };
    let mut v = vec![0.0; nd];
    let e0 = energy(&u, &v);
    let (mut gb, mut gt) = (vec![0.0; n], vec![0.0; n]);
    let (mut acc, mut acc_new) = (vec![0.0; nd], vec![0.0; nd]);
    let top_row = (rows - 1) * n;
    let mut ghosts = |u: &[f64], gb: &mut [f64], gt: &mut [f64]| -> Result<(), BridgeError> {
        hb.push(&u[..n])?;
        ht.push(&u[top_row..top_row + n])?;
        hb.ghost_into(gb)?;
        ht.ghost_into(gt)
    };
    ghosts(&u, &mut gb, &mut gt)?;
    accel(&u, &gb, &gt, &mut acc);
    let mut e_max = 1.0_f64;
    let mut e_end = 1.0;
    for _ in 0..steps {
        for p in 0..nd {
            u[p] += dt * v[p] + 0.5 * dt * dt * acc[p];
        }
        ghosts(&u, &mut gb, &mut gt)?;
        accel(&u, &gb, &gt, &mut acc_new);
        for p in 0..nd {
            v[p] += 0.5 * dt * (acc[p] + acc_new[p]);
        }
        std::mem::swap(&mut acc, &mut acc_new);
        e_end = energy(&u, &v) / e0;
        if !e_end.is_finite() {
            e_max = f64::INFINITY;
            break;
        }
        e_max = e_max.max(e_end);
    }
    Ok(ProbeResult {
        steps,
        energy_max: e_max,
        energy_end: e_end,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thk::KernelForm;

    #[test]
    fn exact_boundaries_lose_energy_and_unstable_truncations_are_flagged() {
        let lat = HexLattice {
            k_transverse: 0.1,
            ..HexLattice::harmonic(1.0, 1.0, 1.0, 16)
        };
        let dt = 0.2;
        let split = |side, t_c| ThkKernel2d::numeric_split(&lat, side, dt, t_c).expect("split");
        let plain = |side, t_c| {
            ThkKernel2d::numeric(&lat, side, dt, t_c, KernelForm::Velocity).expect("plain")
        };
        // Untruncated over the run: the strip only loses energy.
        let exact = stability_probe(
            &lat,
            &split(Side::Bottom, 80.0),
            &split(Side::Top, 80.0),
            12,
            400,
        )
        .expect("probe");
        println!("exact kernels, 400 steps: {exact:?}");
        assert!(!exact.grew() && exact.energy_end < 0.5, "{exact:?}");
        // t_c = 20, all offsets, 1500 steps (7.5 t_c beyond the kernel): the plain form grows without
        // bound, the static-split form decays.
        let (sb, st) = (split(Side::Bottom, 20.0), split(Side::Top, 20.0));
        let (pb, pt) = (plain(Side::Bottom, 20.0), plain(Side::Top, 20.0));
        let s = stability_probe(&lat, &sb, &st, 12, 1500).expect("probe");
        let p = stability_probe(&lat, &pb, &pt, 12, 1500).expect("probe");
        println!("t_c = 20, 1500 steps: static-split {s:?}; plain {p:?}");
        assert!(!s.grew() && s.energy_end < 0.1, "{s:?}");
        assert!(p.grew() && p.energy_end > 1e3, "{p:?}");
        // Inconsistent input is refused.
        assert!(stability_probe(&lat, &st, &sb, 12, 10).is_err());
        assert!(stability_probe(&lat, &sb, &st, 3, 10).is_err());
        assert!(stability_probe(&lat, &sb, &st, 12, 0).is_err());
        let other = HexLattice::harmonic(1.0, 1.0, 1.0, 8);
        assert!(stability_probe(&other, &sb, &st, 12, 10).is_err());
    }
}

#[cfg(test)]
mod taper_tests {
    use super::*;
    use crate::thk::{KernelForm, Taper};

    #[test]
    fn bartlett_taper_keeps_a_short_wide_truncation_stable() {
        // t_c = 10 with all offsets: the abrupt cut pumps energy in over 3000 steps, the tapered ones do not.
        let lat = HexLattice {
            k_transverse: 0.1,
            ..HexLattice::harmonic(1.0, 1.0, 1.0, 16)
        };
        let k = |side| ThkKernel2d::numeric_split(&lat, side, 0.2, 10.0).expect("split");
        let (b, t) = (k(Side::Bottom), k(Side::Top));
        let mut ends = Vec::new();
        for taper in [Taper::Abrupt, Taper::Bartlett, Taper::Parzen] {
            let (tb, tt) = (b.tapered(taper).expect("b"), t.tapered(taper).expect("t"));
            tb.validate().expect("gain kept");
            assert_eq!(tb.static_map, b.static_map);
            assert_eq!(tb.block(0, 0), b.block(0, 0));
            let p = stability_probe(&lat, &tb, &tt, 12, 3000).expect("probe");
            println!("t_c = 10, all offsets, {taper:?}: {p:?}");
            ends.push(p);
        }
        assert!(ends[0].grew(), "{:?}", ends[0]);
        assert!(!ends[1].grew() && ends[1].energy_end < 0.1, "{:?}", ends[1]);
        assert!(!ends[2].grew() && ends[2].energy_end < 0.1, "{:?}", ends[2]);
        // Bartlett weights: 1 at lag 0, 1/(K+1) at lag K.
        let bt = b.tapered(Taper::Bartlett).expect("bartlett");
        let last = b.lags() - 1;
        for q in 0..4 {
            let (x, y) = (bt.block(last, 0)[q], b.block(last, 0)[q]);
            assert!((x - y / b.lags() as f64).abs() <= 1e-16 * y.abs().max(1.0));
        }
        // Plain and displacement kernels cannot be tapered.
        let plain =
            ThkKernel2d::numeric(&lat, Side::Top, 0.2, 10.0, KernelForm::Velocity).expect("p");
        assert!(matches!(
            plain.tapered(Taper::Bartlett),
            Err(BridgeError::Invalid { .. })
        ));
    }
}
