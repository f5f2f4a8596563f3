//! Cell list + Verlet list with skin (half list, Newton's third law on), and the slab
//! decomposition that makes the force loops parallel *and* independent of the thread count.
//!
//! At every build the atoms are wrapped into the box and sorted by bin (bin index
//! `ix + nx·(iy + ny·iz)`, bins at least half of `cutoff + skin` wide, as LAMMPS's default
//! binsize), so a bin — and a run of bins along x — is a contiguous atom range. The list of
//! atom `i` holds the `j` within `cutoff + skin` in its own bin (`j > i`) and in the "forward"
//! bins of the 5×5(×5) stencil (offsets −2..=2), whose offset along the last dimension (the
//! *slab* dimension) is 0, +1 or +2. Bin planes along that dimension are grouped into slabs
//! of at least 2 planes; a pair stored with `i` in slab `s` therefore has `j` in slab `s` or
//! `s + 1` (mod the slab count when periodic). The
//! force loops run the even slabs in parallel, then the odd ones ([`slab_phases`]): no two
//! concurrent slabs write the same atom, and every atom's force is summed in an order fixed by
//! the geometry alone — 1 and N threads give the same bytes (DESIGN §9).
//!
//! Each neighbour is stored as `j << 5 | image` where `image ∈ 0..27` encodes the periodic
//! shift `(sx, sy, sz) ∈ {−1,0,1}³` applied to `x_j` (LAMMPS's ghost atom `x_j + s·L`).
//! The list is rebuilt when any atom has moved more than half the skin since the last build.

use crate::error::AtomisticError;
use crate::par::Exec;
use crate::simbox::SimBox;
use crate::system::System;
use crate::Result;

/// The neighbours of the atoms of one slab, CSR: the list of atom `lo + a` is
/// `neigh[offsets[a]..offsets[a + 1]]`.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct SlabList {
    /// First atom of the slab.
    pub lo: usize,
    /// One past the last atom.
    pub hi: usize,
    /// CSR offsets, `hi − lo + 1` entries.
    pub offsets: Vec<u32>,
    /// Packed neighbours `j << 5 | image`.
    pub neigh: Vec<u32>,
}

/// Half Verlet list over slabs (see the module documentation). Serialisable whole (an MD snapshot keeps
/// the list as built, so that a restored run sums its forces in the same order).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct NeighborList {
    /// Interaction cutoff (length).
    pub cutoff: f64,
    /// Skin (length), ≥ 0.
    pub skin: f64,
    /// Slabs covering `0..n_atoms` in order.
    pub slabs: Vec<SlabList>,
    /// Whether the slab dimension is periodic (the last slab writes into slab 0).
    pub wrap: bool,
    /// Shift vectors (length) per image code (27 used; 32 so that `code & 31` needs no check).
    pub shifts: [[f64; 3]; 32],
    /// Positions at the last build.
    x_build: Vec<f64>,
    /// Number of builds so far.
    pub builds: u64,
    /// Spatial dimension of the last build.
    dim: usize,
}

/// Image code of the shift `(sx, sy, sz)`.
#[inline]
pub fn image_code(s: [i32; 3]) -> u32 {
    ((s[0] + 1) + 3 * (s[1] + 1) + 9 * (s[2] + 1)) as u32
}

impl NeighborList {
    /// Whether the list (e.g. one restored from a snapshot) can serve `n` atoms in `dim` dimensions:
    /// its build dimension, stored positions and slabs agree with them.
    pub fn fits(&self, n: usize, dim: usize) -> bool {
        (self.x_build.is_empty() || (self.dim == dim && self.x_build.len() == n * dim))
            && self.cutoff.is_finite()
            && self.skin.is_finite()
            && self.slabs.iter().all(|s| {
                s.lo <= s.hi
                    && s.hi <= n
                    && s.offsets.len() == s.hi - s.lo + 1
                    && s.offsets.windows(2).all(|w| w[0] <= w[1])
                    && s.offsets
                        .last()
                        .is_some_and(|&o| o as usize == s.neigh.len())
                    && s.neigh.iter().all(|&p| ((p >> 5) as usize) < n)
            })
    }

    /// An empty list (built by [`NeighborList::build`]).
    pub fn new(cutoff: f64, skin: f64) -> Result<Self> {
        crate::error::positive("pair.cutoff", cutoff)?;
        crate::error::non_negative("md.skin", skin)?;
        Ok(NeighborList {
            cutoff,
            skin,
            slabs: Vec::new(),
            wrap: false,
            shifts: [[0.0; 3]; 32],
            x_build: Vec::new(),
            builds: 0,
            dim: 3,
        })
    }

    /// Whether some atom moved more than half the skin since the last build (or none yet).
    pub fn needs_rebuild(&self, x: &[f64]) -> bool {
        if self.x_build.len() != x.len() {
            return true;
        }
        let lim = 0.25 * self.skin * self.skin;
        let d = self.dim;
        x.chunks_exact(d)
            .zip(self.x_build.chunks_exact(d))
            .any(|(a, b)| {
                let mut r2 = 0.0;
                for k in 0..d {
                    let t = a[k] - b[k];
                    r2 += t * t;
                }
                r2 > lim
            })
    }

    /// Slab boundaries in atoms, `slabs.len() + 1` entries.
    pub fn bounds(&self) -> Vec<usize> {
        let mut b: Vec<usize> = self.slabs.iter().map(|s| s.lo).collect();
        b.push(self.slabs.last().map_or(0, |s| s.hi));
        b
    }

    /// Total number of stored pairs.
    pub fn n_pairs(&self) -> usize {
        self.slabs.iter().map(|s| s.neigh.len()).sum()
    }

    /// Wrap the atoms into the box, sort them by cell (permuting every per-atom array of
    /// `sys`), and build the list. Errors when a periodic edge is shorter than
    /// `2 (cutoff + skin)`.
    pub fn build(&mut self, sys: &mut System, sb: &SimBox, exec: &Exec) -> Result<()> {
        let dim = sys.dim;
        if dim < 2 {
            return Err(AtomisticError::Unsupported(
                "neighbour lists need dim 2 or 3".into(),
            ));
        }
        self.dim = dim;
        let n = sys.n_atoms();
        if n >= (1 << 27) {
            return Err(AtomisticError::Unsupported("more than 2^27 atoms".into()));
        }
        let rc = self.cutoff + self.skin;
        let l = sb.lengths();
        for k in 0..dim {
            if sb.periodic[k] && l[k] < 2.0 * rc {
                return Err(AtomisticError::Unsupported(format!(
                    "periodic box edge {k} ({}) is shorter than 2 × (cutoff + skin) = {}",
                    l[k],
                    2.0 * rc
                )));
            }
        }
        let chunk = 4096;
        exec.for_chunks2(&mut sys.x, &mut sys.image, chunk * dim, |_, x, image| {
            for (p, im) in x.chunks_exact_mut(dim).zip(image.chunks_exact_mut(dim)) {
                sb.wrap(p, im);
            }
        });
        // An atom past a non-periodic face is lost (LAMMPS's default `thermo_modify lost error`): binning it
        // into the edge cell would keep the pairs right but let an unstable run crawl on.
        if (0..dim).any(|k| !sb.periodic[k]) {
            for (i, p) in sys.x.chunks_exact(dim).enumerate() {
                if (0..dim).any(|k| !sb.periodic[k] && !(p[k] >= sb.lo[k] && p[k] <= sb.hi[k])) {
                    let c = |k: usize| if k < dim { p[k] } else { 0.0 };
                    return Err(AtomisticError::LostAtom {
                        id: sys.id[i],
                        x: c(0),
                        y: c(1),
                        z: c(2),
                    });
                }
            }
        }
        for (c, sh) in self.shifts.iter_mut().enumerate().take(27) {
            let s = [
                (c % 3) as f64 - 1.0,
                ((c / 3) % 3) as f64 - 1.0,
                (c / 9) as f64 - 1.0,
            ];
            for k in 0..3 {
                sh[k] = if k < dim { s[k] * l[k] } else { 0.0 };
            }
        }
        let mut nc = [1usize; 3];
        for k in 0..dim {
            nc[k] = ((l[k] / rc).floor() as usize).max(1);
        }
        let brute = (0..dim).any(|k| sb.periodic[k] && nc[k] < 3);
        let rc2 = rc * rc;
        let sd = dim - 1; // slab dimension
        if brute {
            // Small box: some periodic edge holds fewer than 3 cells, so the forward stencil
            // would meet one cell under two shifts. Bin the atoms (unsorted) per dimension —
            // one bin along such edges, `nc` bins along the others — and test every pair of
            // atoms in the same or adjacent bins (each adjacent bin once), j > i, with the
            // minimum-image shift `round(Δ/L)` (unique within cutoff + skin since L ≥ 2 rc).
            // Rows run in fixed blocks in parallel and are concatenated in row order: the same
            // list for any thread count.
            self.wrap = false;
            let x = &sys.x;
            let per = sb.periodic;
            let mut nb = [1usize; 3];
            for k in 0..dim {
                nb[k] = if per[k] && nc[k] < 3 { 1 } else { nc[k] };
            }
            let nbin = nb[0] * nb[1] * nb[2];
            let bin3 = |i: usize| -> [usize; 3] {
                let mut c = [0usize; 3];
                for k in 0..dim {
                    let t = ((x[i * dim + k] - sb.lo[k]) / l[k] * nb[k] as f64).floor();
                    c[k] = (t.max(0.0) as usize).min(nb[k] - 1);
                }
                c
            };
            let flat = |c: [usize; 3]| c[0] + nb[0] * (c[1] + nb[1] * c[2]);
            let mut start = vec![0usize; nbin + 1];
            let bins: Vec<usize> = (0..n).map(|i| flat(bin3(i))).collect();
            for &c in &bins {
                start[c + 1] += 1;
            }
            for c in 0..nbin {
                start[c + 1] += start[c];
            }
            let mut members = vec![0usize; n]; // atoms by bin, ascending within a bin
            let mut fill = start.clone();
            for (i, &c) in bins.iter().enumerate() {
                members[fill[c]] = i;
                fill[c] += 1;
            }
            // the distinct bins adjacent to each bin (itself included), ascending
            let near: Vec<Vec<usize>> = (0..nbin)
                .map(|c| {
                    let ci = [c % nb[0], (c / nb[0]) % nb[1], c / (nb[0] * nb[1])];
                    let mut v = Vec::with_capacity(27);
                    let r = |k: usize| if k < dim { -1i64..=1 } else { 0..=0 };
                    for dz in r(2) {
                        for dy in r(1) {
                            for dx in r(0) {
                                let o = [dx, dy, dz];
                                let mut cj = [0usize; 3];
                                let mut ok = true;
                                for k in 0..3 {
                                    let t = ci[k] as i64 + o[k];
                                    let m = nb[k] as i64;
                                    if t < 0 || t >= m {
                                        if per[k] && k < dim {
                                            cj[k] = t.rem_euclid(m) as usize;
                                        } else {
                                            ok = false;
                                        }
                                    } else {
                                        cj[k] = t as usize;
                                    }
                                }
                                if ok {
                                    v.push(flat(cj));
                                }
                            }
                        }
                    }
                    v.sort_unstable();
                    v.dedup();
                    v
                })
                .collect();
            let row = |i: usize, out: &mut Vec<u32>| {
                for &c in &near[bins[i]] {
                    for &j in &members[start[c]..start[c + 1]] {
                        if j <= i {
                            continue;
                        }
                        let mut s = [0i32; 3];
                        let mut r2 = 0.0;
                        for k in 0..dim {
                            let d = x[i * dim + k] - x[j * dim + k];
                            if per[k] {
                                s[k] = (d / l[k]).round() as i32;
                            }
                            let d = x[i * dim + k] - (x[j * dim + k] + s[k] as f64 * l[k]);
                            r2 += d * d;
                        }
                        if r2 < rc2 {
                            out.push(((j as u32) << 5) | image_code(s));
                        }
                    }
                }
            };
            let nblock = if exec.threads() > 1 {
                (16 * exec.threads()).min(n.max(1))
            } else {
                1
            };
            let blocks: Vec<(usize, usize)> = (0..nblock)
                .map(|b| (b * n / nblock, (b + 1) * n / nblock))
                .collect();
            let parts = exec.map(blocks, |(lo, hi)| {
                let mut neigh = Vec::new();
                let mut ends = Vec::with_capacity(hi - lo);
                for i in lo..hi {
                    row(i, &mut neigh);
                    ends.push(neigh.len());
                }
                (neigh, ends)
            });
            let mut sl = SlabList {
                lo: 0,
                hi: n,
                offsets: Vec::with_capacity(n + 1),
                neigh: Vec::with_capacity(parts.iter().map(|p| p.0.len()).sum()),
            };
            sl.offsets.push(0);
            for (neigh, ends) in parts {
                let base = sl.neigh.len();
                sl.offsets.extend(ends.iter().map(|&e| (base + e) as u32));
                sl.neigh.extend_from_slice(&neigh);
            }
            self.slabs = vec![sl];
        } else {
            // Bins at least (cutoff + skin) / 2 wide (LAMMPS's default binsize): the forward
            // stencil reaches ±2 bins. Bins along dimension 0 are contiguous in the sorted
            // order, so each stencil row of 5 bins is one range of atoms (two across a
            // periodic edge), and the candidates scanned are about half of those of
            // cutoff-wide cells. A periodic edge holds ≥ 6 bins here (≥ 3 cells), so no bin
            // is met under two shifts.
            let mut nc = [1usize; 3];
            for k in 0..dim {
                nc[k] = ((l[k] / (0.5 * rc)).floor() as usize).max(1);
            }
            // bin of every atom, then a stable counting sort
            let ncell = nc[0] * nc[1] * nc[2];
            let cell_of = |p: &[f64]| -> usize {
                let mut c = [0usize; 3];
                for k in 0..dim {
                    let t = ((p[k] - sb.lo[k]) / l[k] * nc[k] as f64).floor();
                    c[k] = (t.max(0.0) as usize).min(nc[k] - 1);
                }
                c[0] + nc[0] * (c[1] + nc[1] * c[2])
            };
            let mut cells = vec![0usize; n];
            {
                let x = &sys.x;
                exec.for_chunks(&mut cells, chunk, |c, out| {
                    for (a, o) in out.iter_mut().enumerate() {
                        let i = c * chunk + a;
                        *o = cell_of(&x[i * dim..(i + 1) * dim]);
                    }
                });
            }
            let mut start = vec![0usize; ncell + 1];
            for &c in &cells {
                start[c + 1] += 1;
            }
            for c in 0..ncell {
                start[c + 1] += start[c];
            }
            let mut fill = start.clone();
            let mut perm = vec![0usize; n]; // perm[new] = old
            for (i, &c) in cells.iter().enumerate() {
                perm[fill[c]] = i;
                fill[c] += 1;
            }
            if perm.iter().enumerate().any(|(a, &b)| a != b) {
                permute(sys, &perm);
            }
            // slabs: groups of ≥ 2 bin planes along the slab dimension (the stencil reaches
            // +2 planes, so a pair's j is in the slab of i or the next)
            let np = nc[sd];
            let periodic = sb.periodic[sd];
            // A multiple of 4 when there are 4 or more: each phase then has an even number
            // of equal slabs (balanced on 2 threads). The count depends on the geometry only,
            // never on the thread count (it fixes the summation order).
            let mut nslab = (np / 2).min(32);
            if nslab >= 4 {
                nslab -= nslab % 4;
            } else if periodic {
                nslab -= nslab % 2;
            }
            let nslab = nslab.max(1);
            self.wrap = periodic && nslab > 1;
            let plane = ncell / np; // cells per plane
            let bounds: Vec<usize> = (0..=nslab)
                .map(|s| start[(s * np / nslab) * plane])
                .collect();
            // forward stencil rows: offsets (o1, o2) of dimensions 1 and 2 after (0, 0) in
            // lexicographic order with the slab dimension most significant, each with bins
            // o0 ∈ −2..=2 along dimension 0; row (0, 0) has o0 ∈ 1..=2 (the own bin, j > i,
            // is added per atom)
            let mut stencil: Vec<[i32; 3]> = Vec::new();
            let r = |k: usize| if k < dim { -2..=2 } else { 0..=0 };
            for dz in r(2) {
                for dy in r(1) {
                    let o = [0, dy, dz];
                    let key = (1..dim).rev().map(|k| o[k]).find(|&v| v != 0);
                    match key {
                        None => stencil.push([1, 0, 0]),
                        Some(v) if v > 0 => stencil.push([-2, dy, dz]),
                        _ => {}
                    }
                }
            }
            let x = &sys.x;
            let cells_sorted: Vec<usize> = {
                let mut cs = vec![0usize; n];
                for c in 0..ncell {
                    for a in start[c]..start[c + 1] {
                        cs[a] = c;
                    }
                }
                cs
            };
            // positions by component (x of all atoms, then y, ...) for the vectorised
            // candidate distances
            let mut soa = vec![0.0; dim * n];
            exec.for_chunks(&mut soa, n.max(1), |k, out| {
                for (o, p) in out.iter_mut().zip(x.chunks_exact(dim)) {
                    *o = p[k];
                }
            });
            let g = Grid {
                nc,
                soa: &soa,
                n,
                start: &start,
                cells: &cells_sorted,
                stencil: &stencil,
                periodic: sb.periodic,
                l,
                rc2,
            };
            let slabs = exec.map((0..nslab).collect(), |s| {
                let (lo, hi) = (bounds[s], bounds[s + 1]);
                match dim {
                    2 => g.slab::<2>(x, lo, hi),
                    _ => g.slab::<3>(x, lo, hi),
                }
            });
            self.slabs = slabs;
        }
        self.x_build.clear();
        self.x_build.extend_from_slice(&sys.x);
        self.builds += 1;
        Ok(())
    }
}

/// The sorted cell grid of one build, shared by the slab workers.
struct Grid<'a> {
    nc: [usize; 3],
    /// Positions component-major: `soa[k * n + a]`.
    soa: &'a [f64],
    n: usize,
    start: &'a [usize],
    cells: &'a [usize],
    stencil: &'a [[i32; 3]],
    periodic: [bool; 3],
    l: [f64; 3],
    rc2: f64,
}

impl Grid<'_> {
    /// The list of atoms `lo..hi`: candidates of a cell are a contiguous range of `x`; the
    /// distance test appends branch-free into a scratch row, then the row is copied.
    fn slab<const D: usize>(&self, x: &[f64], lo: usize, hi: usize) -> SlabList {
        let (xs, _) = x.as_chunks::<D>();
        let nc = self.nc;
        let rc2 = self.rc2;
        let maxcell = self
            .start
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0);
        // a range spans at most 5 bins (a row) or the own bin and 2 more; an atom's
        // candidates at most 2 + 5 · (stencil rows) bins
        let mut row = vec![0u32; (2 + 5 * self.stencil.len()) * maxcell + 1];
        let mut r2 = vec![0.0f64; 5 * maxcell + 1];
        let mut sl = SlabList {
            lo,
            hi,
            offsets: Vec::with_capacity(hi - lo + 1),
            neigh: Vec::with_capacity((hi - lo) * 40),
        };
        sl.offsets.push(0);
        // per stencil row run: candidate atom range, shift vector, image code
        let mut cand: Vec<(usize, usize, [f64; D], u32)> =
            Vec::with_capacity(2 * self.stencil.len());
        let mut cur_cell = usize::MAX;
        for i in lo..hi {
            let c = self.cells[i];
            let xi = xs[i];
            if c != cur_cell {
                cur_cell = c;
                cand.clear();
                let ci = [c % nc[0], (c / nc[0]) % nc[1], c / (nc[0] * nc[1])];
                'st: for o in self.stencil {
                    // dimensions 1, 2: one bin and shift per row
                    let mut cj = [0usize; 3];
                    let mut sh = [0i32; 3];
                    for k in 1..3 {
                        let t = ci[k] as i64 + o[k] as i64;
                        let m = nc[k] as i64;
                        if (0..m).contains(&t) {
                            cj[k] = t as usize;
                        } else if self.periodic[k] && k < D {
                            cj[k] = t.rem_euclid(m) as usize;
                            sh[k] = if t < 0 { -1 } else { 1 };
                        } else {
                            continue 'st;
                        }
                    }
                    // dimension 0: bins o0..=2 around ci[0], runs of equal shift
                    let m0 = nc[0] as i64;
                    let mut run: Option<(usize, usize, i32)> = None; // first bin, last bin, shift
                    let mut flush = |run: Option<(usize, usize, i32)>| {
                        if let Some((b0, b1, s0)) = run {
                            let s = [s0, sh[1], sh[2]];
                            let base = nc[0] * (cj[1] + nc[1] * cj[2]);
                            let mut shv = [0.0; D];
                            for k in 0..D {
                                shv[k] = s[k] as f64 * self.l[k];
                            }
                            cand.push((
                                self.start[base + b0],
                                self.start[base + b1 + 1],
                                shv,
                                image_code(s),
                            ));
                        }
                    };
                    for d0 in o[0]..=2 {
                        let t = ci[0] as i64 + d0 as i64;
                        let (b, s0) = if (0..m0).contains(&t) {
                            (t as usize, 0)
                        } else if self.periodic[0] {
                            (t.rem_euclid(m0) as usize, if t < 0 { -1 } else { 1 })
                        } else {
                            continue;
                        };
                        run = match run {
                            Some((b0, b1, rs)) if rs == s0 && b == b1 + 1 => Some((b0, b, rs)),
                            other => {
                                flush(other);
                                Some((b, b, s0))
                            }
                        };
                    }
                    flush(run);
                }
            }
            // own cell (j > i), then the stencil cells: r² of the whole candidate range into
            // `r2` (vectorised over the component arrays), then a branch-free append
            // (the own bin joins the first row run when that starts right after it, unshifted)
            let own = image_code([0, 0, 0]);
            let (first, rest) = match cand.first() {
                Some(&(j0, j1, _, code)) if code == own && j0 == self.start[c + 1] => {
                    ((i + 1, j1, [0.0; D], own), &cand[1..])
                }
                _ => ((i + 1, self.start[c + 1], [0.0; D], own), &cand[..]),
            };
            let ranges = std::iter::once(first).chain(rest.iter().copied());
            // the whole row of atom i is gathered in `row`, then appended once
            let mut n = 0;
            for (j0, j1, shv, code) in ranges {
                let len = j1 - j0;
                let r2 = &mut r2[..len];
                let xk = &self.soa[j0..j1];
                let (xik, sk) = (xi[0], shv[0]);
                for (r, &xj) in r2.iter_mut().zip(xk) {
                    let d = xik - (xj + sk);
                    *r = d * d;
                }
                for k in 1..D {
                    let xk = &self.soa[k * self.n + j0..k * self.n + j1];
                    let (xik, sk) = (xi[k], shv[k]);
                    for (r, &xj) in r2.iter_mut().zip(xk) {
                        let d = xik - (xj + sk);
                        *r += d * d;
                    }
                }
                let mut tag = ((j0 as u32) << 5) | code;
                for &r in r2.iter() {
                    if let Some(e) = row.get_mut(n) {
                        *e = tag;
                    }
                    n += (r < rc2) as usize;
                    tag = tag.wrapping_add(32);
                }
            }
            sl.neigh.extend_from_slice(&row[..n]);
            sl.offsets.push(sl.neigh.len() as u32);
        }
        sl
    }
}

/// Reorder every per-atom array of `sys`: new atom `a` is old atom `perm[a]`.
pub fn permute(sys: &mut System, perm: &[usize]) {
    let d = sys.dim;
    fn vec_p<T: Copy>(v: &mut Vec<T>, perm: &[usize], w: usize) {
        let mut out = Vec::with_capacity(v.len());
        for &p in perm {
            out.extend_from_slice(&v[p * w..(p + 1) * w]);
        }
        *v = out;
    }
    vec_p(&mut sys.x, perm, d);
    vec_p(&mut sys.x0, perm, d);
    vec_p(&mut sys.v, perm, d);
    vec_p(&mut sys.f, perm, d);
    vec_p(&mut sys.f_ext, perm, d);
    vec_p(&mut sys.image, perm, d);
    vec_p(&mut sys.mass, perm, 1);
    vec_p(&mut sys.group, perm, 1);
    vec_p(&mut sys.id, perm, 1);
    vec_p(&mut sys.types, perm, 1);
}

/// Where one slab may write: its own atoms and the next slab's (see the module docs).
pub struct SlabOut<'a> {
    /// The slab's own atoms' entries (`stride` per atom).
    pub own: &'a mut [f64],
    /// First atom of `own`.
    pub own_lo: usize,
    /// One past the last atom of `own`.
    pub own_hi: usize,
    /// The next slab's entries (empty when there is none).
    pub next: &'a mut [f64],
    /// First atom of `next`.
    pub next_lo: usize,
}

impl SlabOut<'_> {
    /// The entries of atom `j` (`stride` wide), in `own` or `next`.
    #[inline(always)]
    pub fn at<const S: usize>(&mut self, j: usize) -> &mut [f64; S] {
        let o = j.wrapping_sub(self.own_lo);
        let (buf, o) = if o < self.own_hi - self.own_lo {
            (&mut *self.own, o)
        } else {
            (&mut *self.next, j.wrapping_sub(self.next_lo))
        };
        &mut buf.as_chunks_mut::<S>().0[o]
    }
}

/// Run `kernel(slab, out)` over all slabs in two phases (even slabs, then odd slabs), each
/// phase in parallel; `data` holds `stride` values per atom. Returns the kernels' results in
/// slab order.
pub fn slab_phases<T: Send>(
    exec: &Exec,
    bounds: &[usize],
    wrap: bool,
    stride: usize,
    data: &mut [f64],
    kernel: impl Fn(usize, SlabOut<'_>) -> T + Sync,
) -> Vec<T> {
    let nslab = bounds.len() - 1;
    let mut results: Vec<Option<T>> = (0..nslab).map(|_| None).collect();
    for phase in 0..2 {
        // split data into slab slices
        let mut slices: Vec<Option<&mut [f64]>> = Vec::with_capacity(nslab);
        let mut rest = &mut data[..];
        for s in 0..nslab {
            let len = (bounds[s + 1] - bounds[s]) * stride;
            let (a, b) = rest.split_at_mut(len);
            slices.push(Some(a));
            rest = b;
        }
        let mut jobs: Vec<(usize, SlabOut<'_>)> = Vec::new();
        let mut s = phase;
        while s < nslab {
            let own = slices[s].take().expect("slab slice taken once per phase");
            let nxt = if s + 1 < nslab {
                Some(s + 1)
            } else if wrap && nslab > 1 {
                Some(0)
            } else {
                None
            };
            let (next, next_lo): (&mut [f64], usize) = match nxt {
                Some(t) if t != s => (slices[t].take().expect("next slab free"), bounds[t]),
                _ => (&mut [], 0),
            };
            jobs.push((
                s,
                SlabOut {
                    own,
                    own_lo: bounds[s],
                    own_hi: bounds[s + 1],
                    next,
                    next_lo,
                },
            ));
            s += 2;
        }
        let out = exec.map(jobs, |(s, o)| (s, kernel(s, o)));
        for (s, r) in out {
            results[s] = Some(r);
        }
    }
    results
        .into_iter()
        .map(|r| r.expect("every slab ran"))
        .collect()
}
