//! Harmonic force constants of a perfect crystal from the engine's own forces, by central finite
//! differences, in the layered form of a THK half-lattice (issue 11).
//!
//! Φ_{iα,jβ} = ∂²V/∂x_{iα}∂x_{jβ} = −∂f_{iα}/∂x_{jβ} [energy/length²] for any [`ManyBody`] potential
//! (EAM included: the range is whatever the potential gives, up to twice the density cutoff), computed
//! by displacing atoms of one layer of a periodic crystal and reading the forces of [`Md::forces`].
//!
//! # Layers and sites
//!
//! The crystal is cut into layers normal to the axis `normal` ([`LayerSpec`]). Layer j ∈ ℤ is layer 0
//! translated by j·t, t = [`LayerSpec::advance`] (a lattice vector: for bcc with y = \[010\],
//! t = (a/2, a/2, a/2); for the 2D hexagonal lattice with close-packed rows along x, t = (a/2, a√3/2)).
//! Every layer is periodic in the in-layer directions (the other one or two axes, ascending) with
//! `cells[0] × cells[1]` cells of edges `cell` and `basis.len()` sites per cell; site s of layer j
//! sits at basis\[b\] + i0·cell\[0\] e_0 + i1·cell\[1\] e_1 + j·t with s = (i0·cells\[1\] + i1)·n_basis + b
//! (the "sheared" labelling: site s of every layer has the same neighbourhood). Dofs of a layer are
//! `[site][component]`, `components` = the engine's dimension.
//!
//! # Output
//!
//! [`LayeredForceConstants::blocks`] holds Φ_o for o = 0..=R (R the range found):
//! Φ_o[(s,c),(s',d)] = ∂²V/∂u_{j,s,c}∂u_{j+o,s',d}, the form of the bridge's `HalfLattice` couplings
//! for an eliminated region on the side of increasing layer index (the other side:
//! [`LayeredForceConstants::reversed`]). Plain data: atomistic does not depend on the bridge.
//!
//! # Procedure and error
//!
//! Every site of layer 0 and component d is displaced by ±h (stencil [`Stencil::Central2`]:
//! Φ = −(f(+h) − f(−h))/2h, truncation error h²/6 ∂³f, O(h²)) or by ±h, ±2h
//! ([`Stencil::Central4`]: Φ = −(−f(2h) + 8f(h) − 8f(−h) + f(−2h))/12h, error h⁴/30 ∂⁵f, O(h⁴)); the
//! round-off error is about ε_mach·|f_terms|/h. The column (0, s', d) gives the rows of every atom:
//! row atom p in layer j gives Φ_{(j,s,c),(0,s',d)}. By translation along the layers,
//! Φ_o[(s,c),(s',d)] is both the entry of the row atom (−o, s, c) and, transposed, of the row atom
//! (o, s', d) in column (0, s, c); the two estimates are averaged (the result is symmetric, Φ_0 = Φ_0ᵀ)
//! and their largest difference is reported ([`LayeredForceConstants::asymmetry`]: FD error plus any
//! defect of the layer labelling). Measured (tests/force_constants.rs), 2D LJ hexagon (blocks up to
//! 171 ε/σ²): |Φ_FD − Φ_analytic| = 5.6e-5 ε/σ² with Central2, h = 1e-4 σ (×4 at 2h); 2.7e-7 with
//! Central4, h = 1e-3 σ. Tabulated potentials (EAM: cubic splines on a grid dr, second derivative
//! discontinuous at the knots) need h of a few dr or more: a smaller h resolves the piecewise
//! stiffness (Fe_mm, dr = 5.3e-4 Å: h = 1e-4 Å differs from h = 2e-3 Å by 1.2e-3 of the scale; steps
//! ≥ 1e-3 Å agree to 5e-5 of it). Recommended: Central4 with h = 1e-3 σ (smooth potentials) or
//! h = 2e-3 Å (EAM tables).
//!
//! The acoustic sum rule Σ_{j} Φ_{iα,jβ} = 0 (no force under a rigid translation) holds to the FD error;
//! its largest residue is reported ([`LayeredForceConstants::asr_residual`]) and
//! [`LayeredForceConstants::enforce_acoustic_sum_rule`] removes it from the on-site blocks.
//!
//! The periodic box must hold the whole range twice along the normal: with P layers in the box, the
//! range found must satisfy 2R < P (else the images of the displaced layer alias: refused). Along the
//! in-layer axes the box period is the slab's own period, so the constants are those of the periodic
//! cross-section (images included), as the slab MD sees them.

use crate::error::AtomisticError;
use crate::md::Md;
use crate::system::Group;
use crate::Result;

/// Finite-difference stencil of [`layered_force_constants`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Stencil {
    /// ±h, 2 force evaluations per dof, error O(h²) (h²/6 · ∂³f).
    Central2,
    /// ±h, ±2h, 4 force evaluations per dof, error O(h⁴) (h⁴/30 · ∂⁵f).
    Central4,
}

/// How a periodic crystal is cut into layers (module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LayerSpec {
    /// Axis normal to the layers (0, 1 or 2, < dim); layers are counted along +axis.
    pub normal: usize,
    /// Layer-advance lattice vector t [length] (`dim` components used): layer j = layer 0 + j·t.
    /// Its `normal` component is the layer spacing (> 0).
    pub advance: [f64; 3],
    /// In-layer cell edges [length] along the in-layer axes (ascending axes other than `normal`; in
    /// 2D the second entry is unused, give any positive value).
    pub cell: [f64; 2],
    /// Cells per layer along the in-layer axes (the box period is cells × cell; in 2D cells\[1\] = 1).
    pub cells: [usize; 2],
    /// Sites of the in-layer cell of layer 0 [length] (`dim` components, absolute positions).
    pub basis: Vec<[f64; 3]>,
}

impl LayerSpec {
    /// Sites per layer: cells\[0\]·cells\[1\]·basis.
    pub fn sites_per_layer(&self) -> usize {
        self.cells[0] * self.cells[1] * self.basis.len()
    }

    /// The in-layer axes (ascending, other than `normal`); in 2D the second is `usize::MAX`.
    pub fn in_layer_axes(&self, dim: usize) -> [usize; 2] {
        let mut a = [usize::MAX; 2];
        let mut n = 0;
        for k in 0..dim {
            if k != self.normal {
                a[n] = k;
                n += 1;
            }
        }
        a
    }

    /// (layer j, site s) of a point `x` [length] in the periodic box `lengths` [length], layer index
    /// wrapped into (−P/2, P/2] with P = `layers` (the box's layer count). Errors when the point is
    /// not a site (distance > 1e-6 of the cell).
    pub fn locate(&self, x: &[f64], lengths: [f64; 3], layers: i64) -> Result<(i64, usize)> {
        let dim = x.len();
        let n = self.normal;
        let t = self.advance;
        let ax = self.in_layer_axes(dim);
        let b0 = self
            .basis
            .first()
            .ok_or_else(|| bad("layer basis is empty"))?;
        let jr = ((x[n] - b0[n]) / t[n]).round() as i64;
        let mut j = jr.rem_euclid(layers);
        if j > layers / 2 {
            j -= layers;
        }
        let tol = 1e-6 * self.cell[0].max(t[n]);
        for (b, site) in self.basis.iter().enumerate() {
            // position relative to the basis site, layer j brought back to layer 0
            let mut rel = [0.0; 3];
            for k in 0..dim {
                let mut d = x[k] - j as f64 * t[k] - site[k];
                let l = lengths[k];
                d -= l * (d / l).round();
                rel[k] = d;
            }
            // the normal component must vanish modulo the box
            if rel[n].abs() > tol {
                continue;
            }
            let mut idx = [0usize; 2];
            let mut ok = true;
            for (q, &a) in ax.iter().enumerate() {
                if a == usize::MAX {
                    continue;
                }
                let f = rel[a] / self.cell[q];
                let i = f.round();
                if (f - i).abs() * self.cell[q] > tol {
                    ok = false;
                    break;
                }
                idx[q] = (i as i64).rem_euclid(self.cells[q] as i64) as usize;
            }
            if ok {
                let s = (idx[0] * self.cells[1] + idx[1]) * self.basis.len() + b;
                return Ok((j, s));
            }
        }
        Err(bad(format!(
            "atom at {:?} is not a site of the layered lattice (check LayerSpec)",
            &x[..dim]
        )))
    }
}

fn bad(reason: impl Into<String>) -> AtomisticError {
    AtomisticError::Unsupported(format!("force constants: {}", reason.into()))
}

/// Layered harmonic force constants (module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LayeredForceConstants {
    /// Displacement components per site (the engine's dimension, 2 or 3).
    pub components: usize,
    /// Cells per layer along the two in-layer axes.
    pub cells: [usize; 2],
    /// Sites per in-layer cell.
    pub basis: usize,
    /// Atomic mass [mass] (every atom the same).
    pub mass: f64,
    /// The mass in energy·time²/length² (mass × [`crate::Units::mvv_to_energy`]: = mass in `lj`,
    /// mass × 1.0364e-4 eV·ps²/(amu·Å²) in `metal`): the m of m ü = −Φ u with Φ in energy/length² and ü
    /// in length/time², the mass a harmonic model of these constants (the bridge's `HalfLattice`) needs.
    pub inertia: f64,
    /// (o, Φ_o) for o = 0..=R, each dofs_per_layer × dofs_per_layer row-major [energy/length²]:
    /// Φ_o[(s,c),(s',d)] = ∂²V/∂u_{j,s,c}∂u_{j+o,s',d}. Φ_0 is symmetric.
    pub blocks: Vec<(usize, Vec<f64>)>,
    /// Step h [length].
    pub h: f64,
    /// Stencil used.
    pub stencil: Stencil,
    /// Largest |Φ_{(−o,s,c),(0,s',d)} − Φ_{(o,s',d),(0,s,c)}| between the two estimates that were
    /// averaged [energy/length²].
    pub asymmetry: f64,
    /// Largest |Σ_j Φ_{iα,jβ}| over rows iα and components β before any enforcement
    /// [energy/length²].
    pub asr_residual: f64,
    /// Largest |Φ| [energy/length²] (the scale of the residues).
    pub scale: f64,
    /// Largest |f| on any atom at the reference positions [force] (0 for a crystal at equilibrium).
    pub reference_force: f64,
}

impl LayeredForceConstants {
    /// Dofs per layer: sites × components.
    pub fn dofs_per_layer(&self) -> usize {
        self.cells[0] * self.cells[1] * self.basis * self.components
    }

    /// Range R: the largest layer offset with a block.
    pub fn range(&self) -> usize {
        self.blocks.iter().map(|b| b.0).max().unwrap_or(0)
    }

    /// Block Φ_o, if present.
    pub fn block(&self, o: usize) -> Option<&[f64]> {
        self.blocks
            .iter()
            .find(|b| b.0 == o)
            .map(|b| b.1.as_slice())
    }

    /// The constants for an eliminated region on the side of decreasing layer index (layers counted
    /// the other way): Φ'_o = Φ_oᵀ, same site labelling.
    pub fn reversed(&self) -> Self {
        let n = self.dofs_per_layer();
        let mut r = self.clone();
        for (_, m) in &mut r.blocks {
            let t: Vec<f64> = (0..n * n).map(|i| m[(i % n) * n + i / n]).collect();
            *m = t;
        }
        r
    }

    /// Row sums Σ_{o, s'} (Φ_o + Φ_oᵀ[o ≥ 1])[(s,c),(s',d)] per (s, c, d), flat [s][c][d]
    /// [energy/length²]: the force on site s (component c) when every atom moves by e_d.
    pub fn row_sums(&self) -> Vec<f64> {
        let n = self.dofs_per_layer();
        let nc = self.components;
        let sites = n / nc;
        let mut r = vec![0.0; sites * nc * nc];
        for (o, m) in &self.blocks {
            for p in 0..n {
                let (s, c) = (p / nc, p % nc);
                for q in 0..n {
                    let d = q % nc;
                    let mut x = m[p * n + q];
                    if *o >= 1 {
                        x += m[q * n + p];
                    }
                    r[(s * nc + c) * nc + d] += x;
                }
            }
        }
        r
    }

    /// Largest |row sum| ([`LayeredForceConstants::row_sums`]) [energy/length²].
    pub fn asr_defect(&self) -> f64 {
        self.row_sums().iter().fold(0.0, |m, x| m.max(x.abs()))
    }

    /// Removes the acoustic-sum-rule residue: the symmetric part of every site's row sum is
    /// subtracted from its on-site block of Φ_0 (Φ_0 stays symmetric). What is left,
    /// [`LayeredForceConstants::asr_defect`], is the antisymmetric part of the residue (round-off of
    /// the averaged FD estimates). Returns the defect before.
    pub fn enforce_acoustic_sum_rule(&mut self) -> f64 {
        let before = self.asr_defect();
        let r = self.row_sums();
        let n = self.dofs_per_layer();
        let nc = self.components;
        let sites = n / nc;
        if let Some((_, m)) = self.blocks.iter_mut().find(|b| b.0 == 0) {
            for s in 0..sites {
                for c in 0..nc {
                    for d in 0..nc {
                        let sym = 0.5 * (r[(s * nc + c) * nc + d] + r[(s * nc + d) * nc + c]);
                        m[(s * nc + c) * n + s * nc + d] -= sym;
                    }
                }
            }
        }
        before
    }
}

/// Force constants of the perfect crystal held by `md` (module docs), by central differences of step
/// `h` [length] with `stencil`.
///
/// Requirements (errors otherwise): every atom Real, one mass, the box periodic along every axis, the
/// box length along the normal a whole (even: so that the layer labelling wraps) number P of layer
/// spacings, the in-layer lengths = cells × cell, every atom a site of `spec`
/// ([`LayerSpec::locate`]), 0 < 2h ≤ skin/2 (the list is not rebuilt), and the range R found with
/// 2R < P. The engine's positions are restored bit for bit; the forces in `md.sys.f` are those of the
/// reference positions on return. Cost: 2·(or 4·)·sites·dim force evaluations.
pub fn layered_force_constants(
    md: &mut Md,
    spec: &LayerSpec,
    h: f64,
    stencil: Stencil,
) -> Result<LayeredForceConstants> {
    let dim = md.sys.dim;
    let n_atoms = md.sys.n_atoms();
    if !(h.is_finite() && h > 0.0) {
        return Err(AtomisticError::InvalidParameter {
            name: "force constants h",
            value: h,
            reason: "must be finite and > 0",
        });
    }
    let reach = match stencil {
        Stencil::Central2 => h,
        Stencil::Central4 => 2.0 * h,
    };
    if reach > 0.5 * md.list.skin {
        return Err(AtomisticError::InvalidParameter {
            name: "force constants h",
            value: h,
            reason: "the largest displacement must not exceed half the neighbour skin",
        });
    }
    if spec.normal >= dim || spec.basis.is_empty() {
        return Err(bad("normal axis beyond the dimension, or an empty basis"));
    }
    if md.sys.group.iter().any(|g| *g != Group::Real) {
        return Err(bad("every atom must be Real"));
    }
    let mass = md.sys.mass[0];
    if md.sys.mass.iter().any(|m| *m != mass) {
        return Err(bad("atoms of different masses"));
    }
    let l = md.simbox.lengths();
    if (0..dim).any(|k| !md.simbox.periodic[k]) {
        return Err(bad("the box must be periodic along every axis"));
    }
    let tn = spec.advance[spec.normal];
    if tn.is_nan() || tn <= 0.0 {
        return Err(bad("the normal component of the layer advance must be > 0"));
    }
    let pf = l[spec.normal] / tn;
    let layers = pf.round() as i64;
    if (pf - pf.round()).abs() > 1e-9 * pf || layers < 2 || layers % 2 != 0 {
        return Err(bad(format!(
            "box length along the normal is {pf} layer spacings (need an even whole number)"
        )));
    }
    let ax = spec.in_layer_axes(dim);
    for (q, &a) in ax.iter().enumerate() {
        if a == usize::MAX {
            if spec.cells[q] != 1 {
                return Err(bad("in 2D cells[1] must be 1"));
            }
            continue;
        }
        let want = spec.cells[q] as f64 * spec.cell[q];
        if (l[a] - want).abs() > 1e-9 * want {
            return Err(bad(format!(
                "box length {} along axis {a} is not cells × cell = {want}",
                l[a]
            )));
        }
        // P·t must be a period of the in-layer lattice (the labelling wraps across the box)
        let f = layers as f64 * spec.advance[a] / spec.cell[q];
        if (f - f.round()).abs() > 1e-9 * f.abs().max(1.0) {
            return Err(bad(
                "P layer advances are not an in-layer lattice vector: use another layer count",
            ));
        }
    }
    let sites = spec.sites_per_layer();
    let nc = dim;
    let ndl = sites * nc;
    // Layer and site of every atom (internal order; the list is not rebuilt below, so it stays valid).
    let mut where_ = Vec::with_capacity(n_atoms);
    let mut col_atom = vec![usize::MAX; sites];
    let mut count = vec![0usize; sites];
    for i in 0..n_atoms {
        let (j, s) = spec.locate(&md.sys.x[i * dim..(i + 1) * dim], l, layers)?;
        where_.push((j, s));
        if j == 0 {
            col_atom[s] = i;
        }
        count[s] += 1;
    }
    if col_atom.contains(&usize::MAX) {
        return Err(bad("layer 0 lacks some site"));
    }
    if count.iter().any(|&c| c as i64 != layers) || n_atoms as i64 != layers * sites as i64 {
        return Err(bad(format!(
            "{n_atoms} atoms do not fill {layers} layers of {sites} sites once each"
        )));
    }
    md.forces(false);
    let reference_force = md.sys.f.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let half = layers / 2;
    // raw[j + base][row dof][col dof]: Φ_{(j,s,c),(0,s',d)}, j ∈ (−P/2, P/2]
    let base = half - 1;
    let nl = layers as usize;
    let mut raw = vec![0.0; nl * ndl * ndl];
    // Force differences f(+ph) − f(−ph) first, so that an atom the displacement does not reach gets
    // exactly 0 (its forces are the same bits at every stencil point).
    let pairs: &[(f64, f64)] = match stencil {
        Stencil::Central2 => &[(1.0, 0.5)],
        Stencil::Central4 => &[(1.0, 8.0 / 12.0), (2.0, -1.0 / 12.0)],
    };
    let mut df = vec![0.0; n_atoms * dim];
    let mut fplus = vec![0.0; n_atoms * dim];
    for (s_col, &ia) in col_atom.iter().enumerate() {
        for d in 0..dim {
            let at = ia * dim + d;
            let x0 = md.sys.x[at];
            df.iter_mut().for_each(|v| *v = 0.0);
            for &(p, wt) in pairs {
                md.sys.x[at] = x0 + p * h;
                md.forces(false);
                fplus.copy_from_slice(&md.sys.f);
                md.sys.x[at] = x0 - p * h;
                md.forces(false);
                for ((a, fp), fm) in df.iter_mut().zip(&fplus).zip(&md.sys.f) {
                    *a += wt * (fp - fm);
                }
            }
            md.sys.x[at] = x0;
            let col = s_col * nc + d;
            for (i, &(j, s)) in where_.iter().enumerate() {
                let li = (j + base) as usize;
                for c in 0..dim {
                    raw[(li * ndl + s * nc + c) * ndl + col] = -df[i * dim + c] / h;
                }
            }
        }
    }
    md.forces(false);
    let scale = raw.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    // Range: the largest |j| with a nonzero entry.
    let mut range = 0usize;
    for j in -(half - 1)..=half {
        let li = (j + base) as usize;
        if raw[li * ndl * ndl..(li + 1) * ndl * ndl]
            .iter()
            .any(|x| *x != 0.0)
        {
            range = range.max(j.unsigned_abs() as usize);
        }
    }
    if 2 * range as i64 >= layers {
        return Err(bad(format!(
            "the force constants reach {range} layers: the box's {layers} layers alias them \
             (need more than {} layers along the normal)",
            2 * range
        )));
    }
    let mut asymmetry = 0.0_f64;
    let mut asr_residual = 0.0_f64;
    // ASR per row dof (layer-0 rows, all columns: Σ over layers of the column of layer −j ...), from raw:
    // Σ_{j, s'} Φ_{(0,s,c),(j,s',d)} = Σ_{j,s'} Φ_{(−j,s,c),(0,s',d)} by translation.
    for p in 0..ndl {
        for d in 0..nc {
            let mut sum = 0.0;
            for li in 0..nl {
                for sp in 0..sites {
                    sum += raw[(li * ndl + p) * ndl + sp * nc + d];
                }
            }
            asr_residual = asr_residual.max(sum.abs());
        }
    }
    let mut blocks = Vec::with_capacity(range + 1);
    for o in 0..=range as i64 {
        let lm = (-o + base) as usize; // rows of layer −o
        let lp = (o + base) as usize; // rows of layer +o
        let mut m = vec![0.0; ndl * ndl];
        for p in 0..ndl {
            for q in 0..ndl {
                let a = raw[(lm * ndl + p) * ndl + q];
                let b = raw[(lp * ndl + q) * ndl + p];
                asymmetry = asymmetry.max((a - b).abs());
                m[p * ndl + q] = 0.5 * (a + b);
            }
        }
        blocks.push((o as usize, m));
    }
    Ok(LayeredForceConstants {
        components: nc,
        cells: spec.cells,
        basis: spec.basis.len(),
        mass,
        inertia: mass * md.units.mvv_to_energy(),
        blocks,
        h,
        stencil,
        asymmetry,
        asr_residual,
        scale,
        reference_force,
    })
}
