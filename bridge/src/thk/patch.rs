//! The THK of a closed 3D patch (issue 11: a metal Ω_md inside the plate, not a slab across it): a box of
//! a cubic crystal, finite along x and y, periodic along z, with a frame of R ghost layers around its four
//! faces. Each face takes the layered kernel of one half-lattice (the bottom face's, [`ThkLayeredKernel`]
//! of the reversed force constants, layers normal to y), rotated onto the face by the crystal's 90°
//! symmetry about z.
//!
//! # Face frames
//!
//! Face f maps a position p to p' = Q_f (p − o_f): Q_f the rotation about z that turns the face's outward
//! normal into −y (bottom I, right R(−90°), top R(180°), left R(+90°)), o_f a site of the face's outer
//! boundary layer. In that frame the patch's interior lies at y' ≥ 0 and the crystal is the kernel's own
//! (the cubic crystal maps to itself under these rotations about a site): layer L = y'/d, site
//! basis_b + i0·a e_x + i1·a e_z + L·t ([`FaceLattice`]); boundary layer q is L = q, ghost layer q is
//! L = −1 − q (the kernel's `[layer][site][component]` order of the bottom side).
//!
//! # Finite faces
//!
//! Along the face (i0) the kernel is truncated to |Δ0| ≤ J cells ([`ThkLayeredKernel::truncated`]: the
//! dropped offsets lumped into Δ = 0) and put on a period P = (ghost cells of the longest face) + 2J, so
//! that its circulant convolution is the linear one over each face: no ghost cell sees the wrap-around.
//! The four faces share that one kernel and are evaluated together per Fourier mode
//! ([`LayeredThk::fourier_batched`]: each block read once per step for four vectors), at a cost
//! independent of J. The boundary sites the kernel
//! reaches beyond the face's ends (outside the patch) take the displacement of the nearest boundary atom of
//! the same layer and z row (the end atom): offsets that run past an end are lumped onto it, as for the
//! hexagonal patch, so a uniform motion of the patch is transmitted exactly. Every ghost belongs to one
//! face: those below the bottom face or above the top one (corners included) to it, the others to the
//! left or right face; kernel outputs at sites a face does not own are dropped.
//!
//! Displacements enter the face frame as u' = Q_f u and leave it as u = Q_fᵀ u'.

use super::layered::{check_len as check, LayeredThk, ThkLayeredKernel};
use super::HistoryState;
use crate::BridgeError;
use std::collections::{BTreeMap, HashMap};

/// The crystal in the frame of the bottom face (module docs): layers normal to y, spacing d; all lengths
/// in the MD's unit.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceLattice {
    /// Layer spacing d.
    pub spacing: f64,
    /// Layer advance t (site s of layer L + 1 = site s of layer L + t).
    pub advance: [f64; 3],
    /// In-layer cell lengths along x and z.
    pub cell: [f64; 2],
    /// In-layer basis of layer 0 (the first at the origin).
    pub basis: Vec<[f64; 3]>,
    /// Cells along z (the patch's periodic thickness; the kernel's `cells[1]`).
    pub cells_z: usize,
}

impl FaceLattice {
    /// Labels (L, i0, i1 mod cells_z, b) of a face-frame position, if it is a site.
    fn label(&self, p: [f64; 3]) -> Option<(i64, i64, usize, usize)> {
        let d = self.spacing;
        let l = (p[1] / d).round();
        let tol = 1e-6 * d;
        if (p[1] - l * d).abs() > tol {
            return None;
        }
        let r = [
            p[0] - l * self.advance[0],
            p[1] - l * self.advance[1],
            p[2] - l * self.advance[2],
        ];
        for (b, bb) in self.basis.iter().enumerate() {
            let fx = (r[0] - bb[0]) / self.cell[0];
            let fz = (r[2] - bb[2]) / self.cell[1];
            if (r[1] - bb[1]).abs() < tol
                && (fx - fx.round()).abs() * self.cell[0] < tol
                && (fz - fz.round()).abs() * self.cell[1] < tol
            {
                let i1 = (fz.round() as i64).rem_euclid(self.cells_z as i64) as usize;
                return Some((l as i64, fx.round() as i64, i1, b));
            }
        }
        None
    }

    /// Face-frame position of site (L, i0, i1, b).
    fn site(&self, l: i64, i0: i64, i1: usize, b: usize) -> [f64; 3] {
        let bb = self.basis[b];
        let l = l as f64;
        [
            bb[0] + i0 as f64 * self.cell[0] + l * self.advance[0],
            bb[1] + l * self.advance[1],
            bb[2] + i1 as f64 * self.cell[1] + l * self.advance[2],
        ]
    }

    fn period_z(&self) -> f64 {
        self.cells_z as f64 * self.cell[1]
    }
}

/// Rotations about z of the four faces, real → face frame: bottom, right, top, left.
const ROTATIONS: [[[f64; 3]; 3]; 4] = [
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
    [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
];

/// Face names in the order of [`PatchThk::faces`].
pub const FACE_NAMES: [&str; 4] = ["bottom", "right", "top", "left"];

fn rot(q: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        q[0][0] * v[0] + q[0][1] * v[1] + q[0][2] * v[2],
        q[1][0] * v[0] + q[1][1] * v[1] + q[1][2] * v[2],
        q[2][0] * v[0] + q[2][1] * v[1] + q[2][2] * v[2],
    ]
}

fn rot_t(q: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        q[0][0] * v[0] + q[1][0] * v[1] + q[2][0] * v[2],
        q[0][1] * v[0] + q[1][1] * v[1] + q[2][1] * v[2],
        q[0][2] * v[0] + q[1][2] * v[1] + q[2][2] * v[2],
    ]
}

/// One face: its rotation, where its kernel's boundary sites read from and its ghost sites write to.
#[derive(Debug, Clone)]
struct Face {
    q: [[f64; 3]; 3],
    /// Boundary atom of each virtual boundary site (`[layer][site]` of the face kernel).
    gather: Vec<u32>,
    /// (virtual ghost site, ghost index) of the ghosts this face owns.
    scatter: Vec<(u32, u32)>,
}

impl Face {
    fn gather_into(&self, u: &[f64], ub: &mut [f64]) {
        for (v, &a) in self.gather.iter().enumerate() {
            let a = a as usize;
            let r = rot(&self.q, [u[3 * a], u[3 * a + 1], u[3 * a + 2]]);
            ub[3 * v..3 * v + 3].copy_from_slice(&r);
        }
    }

    fn scatter_from(&self, ug: &[f64], out: &mut [f64]) {
        for &(v, g) in &self.scatter {
            let (v, g) = (v as usize, g as usize);
            let r = rot_t(&self.q, [ug[3 * v], ug[3 * v + 1], ug[3 * v + 2]]);
            out[3 * g..3 * g + 3].copy_from_slice(&r);
        }
    }
}

/// The closed patch's THK (module docs): per MD step, [`PatchThk::push`] the boundary atoms' fine
/// displacements, then [`PatchThk::ghost_into`] (or, in the lock-step split, [`PatchThk::history_terms_into`]).
/// Vectors are 3 components per atom, in the order of the boundary and ghost sites given to
/// [`PatchThk::new`], in the MD's length unit.
#[derive(Debug, Clone)]
pub struct PatchThk {
    faces: Vec<Face>,
    /// The four faces' convolutions, one kernel (the same period P for all faces).
    thk: LayeredThk,
    /// Values of one face's virtual vector, 3·R·P·cells_z·basis.
    n_face: usize,
    ub: Vec<f64>,
    ug: Vec<f64>,
    period: usize,
    n_boundary: usize,
    n_ghost: usize,
    /// Kept offsets along each face, J.
    pub along: usize,
}

impl PatchThk {
    /// The patch's THK from the bottom face's kernel `kernel` (cells [M, cells_z], any offsets kept), the
    /// crystal `lattice`, J (`along`, < M/2) and the reference sites of the boundary atoms (every atom
    /// within R layers of a face) and of the ghosts (the frame of R layers around the faces), both [x, y, z]
    /// with z in the periodic thickness. Errors: a ghost or boundary site not on the crystal, a ghost more
    /// than R layers out, shapes.
    pub fn new(
        kernel: &ThkLayeredKernel,
        lattice: &FaceLattice,
        along: usize,
        boundary: &[[f64; 3]],
        ghosts: &[[f64; 3]],
    ) -> Result<Self, BridgeError> {
        let bad = |reason: String| BridgeError::Invalid {
            what: "patch THK",
            reason,
        };
        kernel.validate()?;
        if kernel.components != 3 || kernel.basis != lattice.basis.len() {
            return Err(bad(format!(
                "the kernel has {} components and {} sites per cell; the crystal {} and 3",
                kernel.components,
                kernel.basis,
                lattice.basis.len()
            )));
        }
        if kernel.cells[1] != lattice.cells_z {
            return Err(bad(format!(
                "the kernel's period along z is {} cells, the patch's {}",
                kernel.cells[1], lattice.cells_z
            )));
        }
        if 2 * along >= kernel.cells[0] {
            return Err(bad(format!(
                "J = {along} offsets along a face need a kernel period of more than {} cells (it has {})",
                2 * along,
                kernel.cells[0]
            )));
        }
        if boundary.is_empty() || ghosts.is_empty() {
            return Err(bad("no boundary atoms or no ghosts".into()));
        }
        let r = kernel.range as i64;
        let nz = lattice.cells_z;
        let trunc = kernel.truncated(None, Some([along, nz]))?;
        let d = lattice.spacing;
        let pz = lattice.period_z();
        let wrap = |z: f64| (z + 0.25 * lattice.cell[1]).rem_euclid(pz) - 0.25 * lattice.cell[1];
        let res = 1e-3 * d;
        let key = |p: [f64; 3]| {
            (
                (p[0] / res).round() as i64,
                (p[1] / res).round() as i64,
                (wrap(p[2]) / res).round() as i64,
            )
        };
        let bmap: HashMap<(i64, i64, i64), usize> = boundary
            .iter()
            .enumerate()
            .map(|(i, p)| (key(*p), i))
            .collect();
        if bmap.len() != boundary.len() {
            return Err(bad("two boundary atoms at one site".into()));
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in boundary {
            for c in 0..2 {
                lo[c] = lo[c].min(p[c]);
                hi[c] = hi[c].max(p[c]);
            }
        }
        let tol = 0.25 * d;
        let owner = |p: &[f64; 3]| -> usize {
            if p[1] < lo[1] - tol {
                0
            } else if p[1] > hi[1] + tol {
                2
            } else if p[0] > hi[0] + tol {
                1
            } else {
                3
            }
        };
        // Face origins: a boundary site on each outer layer (the first in order, deterministic).
        let on = |c: usize, v: f64| {
            boundary
                .iter()
                .copied()
                .find(|p| (p[c] - v).abs() < tol)
                .expect("an extreme is attained")
        };
        let origins = [on(1, lo[1]), on(0, hi[0]), on(1, hi[1]), on(0, lo[0])];
        let nb = lattice.basis.len();
        // Per face: its frame, its boundary rows (for the lumping at the ends) and owned ghosts.
        struct Prep {
            rows: BTreeMap<(i64, usize, usize), Vec<(i64, usize)>>,
            owned: Vec<(usize, i64, usize, usize, usize)>,
        }
        let mut preps = vec![];
        for f in 0..4 {
            let q = ROTATIONS[f];
            let o = origins[f];
            let label = |p: &[f64; 3], what: &str| {
                let mut v = rot(&q, [p[0] - o[0], p[1] - o[1], p[2] - o[2]]);
                v[2] = wrap(v[2]);
                lattice.label(v).ok_or_else(|| {
                    bad(format!(
                        "{what} site {p:?} is not on the crystal of the {} face",
                        FACE_NAMES[f]
                    ))
                })
            };
            // The face's boundary atoms by (layer, z row, basis): (i0, atom), for the lumping at the ends.
            let mut rows: BTreeMap<(i64, usize, usize), Vec<(i64, usize)>> = BTreeMap::new();
            for (i, p) in boundary.iter().enumerate() {
                let (l, i0, i1, b) = label(p, "boundary")?;
                if (0..r).contains(&l) {
                    rows.entry((l, i1, b)).or_default().push((i0, i));
                }
            }
            let mut owned = vec![];
            for (g, p) in ghosts.iter().enumerate() {
                if owner(p) != f {
                    continue;
                }
                let (l, i0, i1, b) = label(p, "ghost")?;
                if !(-r..0).contains(&l) {
                    return Err(bad(format!(
                        "ghost {g} at {p:?} is {} layers outside the {} face (R = {r})",
                        -l, FACE_NAMES[f]
                    )));
                }
                owned.push(((-1 - l) as usize, i0, i1, b, g));
            }
            if owned.is_empty() {
                return Err(bad(format!("the {} face has no ghosts", FACE_NAMES[f])));
            }
            preps.push(Prep { rows, owned });
        }
        // One period for all faces (the longest face's ghost cells + 2J): one kernel in Fourier space.
        let span = |o: &[(usize, i64, usize, usize, usize)]| {
            let lo = o.iter().map(|x| x.1).min().unwrap_or(0);
            let hi = o.iter().map(|x| x.1).max().unwrap_or(0);
            (lo, hi)
        };
        let period = preps
            .iter()
            .map(|p| {
                let (lo, hi) = span(&p.owned);
                (hi - lo) as usize + 2 * along + 1
            })
            .max()
            .unwrap_or(1);
        let sites = period * nz * nb;
        let n_face = 3 * kernel.range * sites;
        let vsite = |i0v: usize, i1: usize, b: usize| (i0v * nz + i1) * nb + b;
        let mut faces = vec![];
        for (f, prep) in preps.iter().enumerate() {
            let q = ROTATIONS[f];
            let o = origins[f];
            let i0_min = span(&prep.owned).0 - along as i64;
            let mut gather = vec![0u32; kernel.range * sites];
            for ql in 0..kernel.range {
                for i0v in 0..period {
                    for i1 in 0..nz {
                        for b in 0..nb {
                            let i0 = i0v as i64 + i0_min;
                            let pf = lattice.site(ql as i64, i0, i1, b);
                            let pr = rot_t(&q, pf);
                            let p = [pr[0] + o[0], pr[1] + o[1], pr[2] + o[2]];
                            let atom = match bmap.get(&key(p)) {
                                Some(&a) => a,
                                None => {
                                    let row =
                                        prep.rows.get(&(ql as i64, i1, b)).ok_or_else(|| {
                                            bad(format!(
                                                "the {} face has no boundary atom in layer {ql}, z row {i1}",
                                                FACE_NAMES[f]
                                            ))
                                        })?;
                                    row.iter()
                                        .min_by_key(|(j, _)| ((j - i0).abs(), *j))
                                        .map(|x| x.1)
                                        .unwrap_or(0)
                                }
                            };
                            gather[ql * sites + vsite(i0v, i1, b)] = atom as u32;
                        }
                    }
                }
            }
            let scatter = prep
                .owned
                .iter()
                .map(|&(ql, i0, i1, b, g)| {
                    let v = ql * sites + vsite((i0 - i0_min) as usize, i1, b);
                    (v as u32, g as u32)
                })
                .collect();
            faces.push(Face { q, gather, scatter });
        }
        let mut k = trunc;
        k.cells = [period, nz];
        let thk = LayeredThk::fourier_batched(&k, 4)?;
        let mut seen = vec![false; ghosts.len()];
        for f in &faces {
            for &(_, g) in &f.scatter {
                seen[g as usize] = true;
            }
        }
        if let Some(g) = seen.iter().position(|s| !s) {
            return Err(bad(format!("ghost {g} belongs to no face")));
        }
        Ok(Self {
            faces,
            thk,
            n_face,
            ub: vec![0.0; 4 * n_face],
            ug: vec![0.0; 4 * n_face],
            period,
            n_boundary: boundary.len(),
            n_ghost: ghosts.len(),
            along,
        })
    }

    /// Number of boundary atoms.
    pub fn n_boundary(&self) -> usize {
        self.n_boundary
    }

    /// Number of ghosts.
    pub fn n_ghost(&self) -> usize {
        self.n_ghost
    }

    /// Period P of the faces' kernel (cells along a face).
    pub fn period(&self) -> usize {
        self.period
    }

    /// Appends the boundary atoms' fine displacements u_b^m of the next MD step (3 per atom).
    pub fn push(&mut self, u: &[f64]) -> Result<(), BridgeError> {
        check("patch THK boundary vector", 3 * self.n_boundary, u.len())?;
        let n = self.n_face;
        for (f, ub) in self.faces.iter().zip(self.ub.chunks_exact_mut(n)) {
            f.gather_into(u, ub);
        }
        self.thk.push(&self.ub)
    }

    /// The ghosts' fine displacements u_g^m of the newest step pushed (3 per ghost).
    pub fn ghost_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        check("patch THK ghost vector", 3 * self.n_ghost, out.len())?;
        self.thk.ghost_into(&mut self.ug)?;
        for (f, ug) in self.faces.iter().zip(self.ug.chunks_exact(self.n_face)) {
            f.scatter_from(ug, out);
        }
        Ok(())
    }

    /// History terms of the lock-step split for the particle step after the newest push (as
    /// [`LayeredThk::history_terms_into`]), flat [s − 1][ghost][component], s = 1..=n_sub.
    pub fn history_terms_into(&mut self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        let ng = 3 * self.n_ghost;
        check("patch THK history terms", n_sub * ng, out.len())?;
        let n = 4 * self.n_face;
        let mut t = vec![0.0; n_sub * n];
        self.thk.history_terms_into(n_sub, &mut t)?;
        for s in 0..n_sub {
            let ts = &t[s * n..(s + 1) * n];
            for (f, tf) in self.faces.iter().zip(ts.chunks_exact(self.n_face)) {
                f.scatter_from(tf, &mut out[s * ng..(s + 1) * ng]);
            }
        }
        Ok(())
    }

    /// The dynamic state (a snapshot) of the four faces' history.
    pub fn history_state(&self) -> HistoryState {
        self.thk.history_state()
    }

    /// Continues from [`PatchThk::history_state`] of the same patch.
    pub fn restore_history(&mut self, s: &HistoryState) -> Result<(), BridgeError> {
        self.thk.restore_history(s)
    }

    /// Forgets the history (as if nothing had been pushed): the md side's near field starts every
    /// particle step from the current step's boundary displacements only.
    pub fn reset(&mut self) {
        self.thk.reset();
    }

    /// Floating-point operations of one push + ghost_into with a full history (all faces).
    pub fn flops_per_step(&self) -> u64 {
        self.thk.flops_per_step()
    }
}
