//! Per-cell temperature from peculiar velocities and velocity rescaling about the local
//! centre-of-mass velocity (issue 3).
//!
//! Atoms are grouped into cells (any assignment; [`assign_grid`] bins positions on a regular
//! grid over the box). In a cell with `n` atoms of masses `m_i`, the centre-of-mass velocity is
//! `V = Σ m_i v_i / Σ m_i`, the peculiar velocities `c_i = v_i − V`, and the temperature
//! `T = Σ m_i |c_i|² · mvv2e / (dof k_B)` with `dof = dim · (n − 1)` (the cell's momentum is
//! not thermal). Rescaling to `T*` sets `v_i ← V + λ c_i`, `λ = √(T*/T)`: the cell's momentum
//! `Σ m_i v_i = M V + λ Σ m_i c_i` is kept (Σ m_i c_i = 0 up to round-off) and its temperature
//! becomes `T*`.

use crate::simbox::SimBox;
#[cfg(doc)]
use crate::system::Group;
use crate::system::System;
use crate::units::Units;

/// Marks an atom that belongs to no cell (not counted, never rescaled).
pub const NO_CELL: usize = usize::MAX;

/// Thermo of one cell.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CellThermo {
    /// Number of atoms.
    pub n: usize,
    /// Total mass (mass).
    pub mass: f64,
    /// Centre-of-mass velocity (velocity); zero in an empty cell; components ≥ dim are 0.
    pub vcm: [f64; 3],
    /// Kinetic energy of the peculiar velocities (energy).
    pub ke: f64,
    /// Degrees of freedom `dim · (n − 1)` (0 for n ≤ 1).
    pub dof: usize,
    /// Temperature (temperature); 0 when `dof` is 0.
    pub temp: f64,
}

/// Cell index per atom on a regular `n[0] × n[1] × n[2]` grid over the box (`ix + n0 (iy + n1
/// iz)`, positions wrapped into periodic dimensions and clamped into the others); only
/// integrated ([`Group::Real`] and [`Group::Boundary`]) atoms are assigned, the others get [`NO_CELL`]. Components ≥ dim of `n` are
/// ignored. Returns `(cells, number of cells)`.
pub fn assign_grid(sys: &System, sb: &SimBox, n: [usize; 3]) -> (Vec<usize>, usize) {
    let d = sys.dim;
    let l = sb.lengths();
    let mut ncell = 1;
    for k in 0..d {
        assert!(n[k] > 0, "assign_grid: n[{k}] = 0");
        ncell *= n[k];
    }
    let cells = (0..sys.n_atoms())
        .map(|i| {
            if !sys.group[i].is_integrated() {
                return NO_CELL;
            }
            let mut c = 0;
            let mut stride = 1;
            for k in 0..d {
                let mut s = (sys.x[i * d + k] - sb.lo[k]) / l[k];
                if sb.periodic[k] {
                    s -= s.floor();
                }
                let b = ((s * n[k] as f64).floor().max(0.0) as usize).min(n[k] - 1);
                c += b * stride;
                stride *= n[k];
            }
            c
        })
        .collect();
    (cells, ncell)
}

/// Per-cell thermo; `cell[i]` is atom `i`'s cell (< `ncells`, or [`NO_CELL`]). Sums run in atom
/// order (deterministic).
pub fn cell_thermo(sys: &System, units: Units, cell: &[usize], ncells: usize) -> Vec<CellThermo> {
    let d = sys.dim;
    assert_eq!(
        cell.len(),
        sys.n_atoms(),
        "cell_thermo: one cell index per atom"
    );
    let mut out = vec![CellThermo::default(); ncells];
    let mut p = vec![[0.0f64; 3]; ncells];
    for (i, &c) in cell.iter().enumerate() {
        if c == NO_CELL {
            continue;
        }
        let m = sys.mass[i];
        out[c].n += 1;
        out[c].mass += m;
        for k in 0..d {
            p[c][k] += m * sys.v[i * d + k];
        }
    }
    for (o, pc) in out.iter_mut().zip(&p) {
        if o.n > 0 {
            for k in 0..d {
                o.vcm[k] = pc[k] / o.mass;
            }
        }
        o.dof = d * o.n.saturating_sub(1);
    }
    let mut mv2 = vec![0.0f64; ncells];
    for (i, &c) in cell.iter().enumerate() {
        if c == NO_CELL {
            continue;
        }
        let mut s = 0.0;
        for k in 0..d {
            let u = sys.v[i * d + k] - out[c].vcm[k];
            s += u * u;
        }
        mv2[c] += sys.mass[i] * s;
    }
    let mvv2e = units.mvv_to_energy();
    for (o, &s) in out.iter_mut().zip(&mv2) {
        o.ke = 0.5 * s * mvv2e;
        if o.dof > 0 {
            o.temp = s * mvv2e / (o.dof as f64 * units.boltz());
        }
    }
    out
}

/// Rescale the peculiar velocities of every cell `c` with `target[c]` finite and ≥ 0 about
/// the cell's centre-of-mass velocity so that its temperature becomes `target[c]`; cells with
/// `dof = 0` or zero peculiar kinetic energy (and NaN targets) are left as they are. Returns
/// the thermo before rescaling.
pub fn rescale_cells(
    sys: &mut System,
    units: Units,
    cell: &[usize],
    ncells: usize,
    target: &[f64],
) -> Vec<CellThermo> {
    assert_eq!(target.len(), ncells, "rescale_cells: one target per cell");
    let before = cell_thermo(sys, units, cell, ncells);
    let lambda: Vec<Option<f64>> = before
        .iter()
        .zip(target)
        .map(|(t, &tt)| (tt.is_finite() && tt >= 0.0 && t.temp > 0.0).then(|| (tt / t.temp).sqrt()))
        .collect();
    let d = sys.dim;
    for (i, &c) in cell.iter().enumerate() {
        if c == NO_CELL {
            continue;
        }
        if let Some(l) = lambda[c] {
            let vcm = before[c].vcm;
            for k in 0..d {
                let v = &mut sys.v[i * d + k];
                *v = vcm[k] + l * (*v - vcm[k]);
            }
        }
    }
    before
}
