//! Embedded-atom method as LAMMPS `pair_style eam` (DYNAMO funcfl), `eam/alloy` (setfl) and
//! `eam/fs` (Finnis–Sinclair), read from the standard files and interpolated exactly as LAMMPS
//! `pair_eam.cpp` does, so energies and forces agree to round-off:
//!
//! * `file2array`: setfl/fs tables are taken as they are; funcfl tables are resampled onto a
//!   common grid with the 4-point Lagrange formula of `PairEAM::file2array` (`nr`, `nrho` from
//!   `(int)(max/d + 0.5)`), and `z2r = 27.2·0.529·Z_i(r)·Z_j(r)` (Hartree·Bohr → eV·Å);
//! * `array2spline`: every table becomes per-interval cubics with 7 coefficients
//!   (`PairEAM::interpolate`: 4th-order finite-difference slopes, value/derivative pairs);
//! * evaluation: `p = r/dr + 1`, `m = min((int)p, nr−1)`, `p = min(p − m, 1)`; for F(ρ) the
//!   index is clamped to `[1, nrho−1]` and above `rhomax` the energy continues linearly.
//!
//! `E = Σ_i F_i(ρ_i) + ½ Σ_{i≠j} φ_ij(r_ij)`, `ρ_i = Σ_j ρ_j(r_ij)` (Daw & Baskes 1984).

use std::path::Path;

use crate::error::AtomisticError;
use crate::lj_cut::BLOCK;
use crate::neighbor::{SlabList, SlabOut};
use crate::Result;

/// The three LAMMPS EAM styles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EamStyle {
    /// `eam`: one DYNAMO funcfl file per type.
    Funcfl,
    /// `eam/alloy`: one setfl file, elements mapped to types.
    Alloy,
    /// `eam/fs`: one Finnis–Sinclair setfl file, density functions per element pair.
    Fs,
}

type Spline = Vec<[f64; 7]>;

/// The pairs of one slab found inside the cutoff by the density pass, with their distance,
/// for the force pass (one atom type only; empty otherwise). CSR like [`SlabList`].
#[derive(Debug, Clone, Default)]
pub struct PairCache {
    /// `hi − lo + 1` offsets into `pk` / `r`.
    pub offsets: Vec<u32>,
    /// Packed neighbours `j << 5 | image`, in list order.
    pub pk: Vec<u32>,
    /// `r_ij` (length).
    pub r: Vec<f64>,
}

/// Splined EAM tables ready for the force loops.
#[derive(Debug, Clone)]
pub struct Eam {
    /// Style read.
    pub style: EamStyle,
    /// Number of atom types.
    pub ntypes: usize,
    /// Cutoff (length).
    pub cutoff: f64,
    /// Mass per type from the file (mass).
    pub masses: Vec<f64>,
    nr: usize,
    nrho: usize,
    rdr: f64,
    rdrho: f64,
    rhomax: f64,
    frho: Vec<Spline>,
    rhor: Vec<Spline>,
    z2r: Vec<Spline>,
    type2frho: Vec<usize>,
    type2rhor: Vec<usize>,
    type2z2r: Vec<usize>,
}

fn bad(file: &str, reason: impl std::fmt::Display) -> AtomisticError {
    AtomisticError::BadFile {
        file: file.to_string(),
        reason: reason.to_string(),
    }
}

/// Line reader with LAMMPS's `next_values` / `next_dvector` semantics.
struct Reader<'a> {
    name: &'a str,
    lines: Vec<&'a str>,
    at: usize,
}

impl<'a> Reader<'a> {
    fn line(&mut self) -> Result<&'a str> {
        let l = self.lines.get(self.at).ok_or_else(|| {
            bad(
                self.name,
                format!("unexpected end of file at line {}", self.at + 1),
            )
        })?;
        self.at += 1;
        Ok(l)
    }
    fn words(&mut self, min: usize) -> Result<Vec<&'a str>> {
        let l = self.line()?;
        let w: Vec<&str> = l.split_whitespace().collect();
        if w.len() < min {
            return Err(bad(
                self.name,
                format!("line {}: expected {min} values, got `{l}`", self.at),
            ));
        }
        Ok(w)
    }
    fn num<T: std::str::FromStr>(&self, s: &str) -> Result<T> {
        s.parse().map_err(|_| {
            bad(
                self.name,
                format!("line {}: `{s}` is not a number", self.at),
            )
        })
    }
    /// `n` numbers from as many lines as needed, 1-based (index 0 is 0).
    fn dvector(&mut self, n: usize) -> Result<Vec<f64>> {
        let mut v = Vec::with_capacity(n + 1);
        v.push(0.0);
        while v.len() < n + 1 {
            let l = self.line()?;
            for w in l.split_whitespace() {
                let x: f64 = self.num(w)?;
                v.push(x);
            }
        }
        if v.len() != n + 1 {
            return Err(bad(
                self.name,
                format!("line {}: table does not end at a line end", self.at),
            ));
        }
        Ok(v)
    }
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| {
        bad(
            &path.display().to_string(),
            format!("cannot read EAM potential file: {e}"),
        )
    })
}

fn check_grid(name: &str, nrho: usize, drho: f64, nr: usize, dr: f64, cut: f64) -> Result<()> {
    if nrho < 5 || nr < 5 || !(drho > 0.0) || !(dr > 0.0) || !(cut > 0.0) {
        return Err(bad(
            name,
            format!("invalid EAM grid (nrho {nrho}, drho {drho}, nr {nr}, dr {dr}, cut {cut})"),
        ));
    }
    Ok(())
}

struct Funcfl {
    mass: f64,
    nrho: usize,
    drho: f64,
    nr: usize,
    dr: f64,
    cut: f64,
    frho: Vec<f64>,
    zr: Vec<f64>,
    rhor: Vec<f64>,
}

fn read_funcfl(path: &Path) -> Result<Funcfl> {
    let name = path.display().to_string();
    let text = read_text(path)?;
    let mut r = Reader {
        name: &name,
        lines: text.lines().collect(),
        at: 0,
    };
    r.line()?;
    let w = r.words(2)?;
    let mass: f64 = r.num(w[1])?;
    let w = r.words(5)?;
    let (nrho, drho, nr, dr, cut): (usize, f64, usize, f64, f64) = (
        r.num(w[0])?,
        r.num(w[1])?,
        r.num(w[2])?,
        r.num(w[3])?,
        r.num(w[4])?,
    );
    check_grid(&name, nrho, drho, nr, dr, cut)?;
    let frho = r.dvector(nrho)?;
    let zr = r.dvector(nr)?;
    let rhor = r.dvector(nr)?;
    Ok(Funcfl {
        mass,
        nrho,
        drho,
        nr,
        dr,
        cut,
        frho,
        zr,
        rhor,
    })
}

/// 4-point Lagrange resampling of a 1-based file table at `r` (LAMMPS `file2array`).
fn lagrange(table: &[f64], n: usize, d: f64, r: f64) -> f64 {
    let sixth = 1.0 / 6.0;
    let mut p = r / d + 1.0;
    let mut k = p as i64;
    k = k.min(n as i64 - 2);
    k = k.max(2);
    p -= k as f64;
    p = p.min(2.0);
    let cof1 = -sixth * p * (p - 1.0) * (p - 2.0);
    let cof2 = 0.5 * (p * p - 1.0) * (p - 2.0);
    let cof3 = -0.5 * p * (p + 1.0) * (p - 2.0);
    let cof4 = sixth * p * (p * p - 1.0);
    let k = k as usize;
    cof1 * table[k - 1] + cof2 * table[k] + cof3 * table[k + 1] + cof4 * table[k + 2]
}

/// LAMMPS `PairEAM::interpolate`: 1-based table `f[1..=n]` → `n + 1` spline rows.
fn interpolate(n: usize, delta: f64, f: &[f64]) -> Spline {
    let mut s = vec![[0.0; 7]; n + 1];
    for m in 1..=n {
        s[m][6] = f[m];
    }
    s[1][5] = s[2][6] - s[1][6];
    s[2][5] = 0.5 * (s[3][6] - s[1][6]);
    s[n - 1][5] = 0.5 * (s[n][6] - s[n - 2][6]);
    s[n][5] = s[n][6] - s[n - 1][6];
    for m in 3..=n - 2 {
        s[m][5] = ((s[m - 2][6] - s[m + 2][6]) + 8.0 * (s[m + 1][6] - s[m - 1][6])) / 12.0;
    }
    for m in 1..n {
        s[m][4] = 3.0 * (s[m + 1][6] - s[m][6]) - 2.0 * s[m][5] - s[m + 1][5];
        s[m][3] = s[m][5] + s[m + 1][5] - 2.0 * (s[m + 1][6] - s[m][6]);
    }
    s[n][4] = 0.0;
    s[n][3] = 0.0;
    for row in s.iter_mut().skip(1) {
        row[2] = row[5] / delta;
        row[1] = 2.0 * row[4] / delta;
        row[0] = 3.0 * row[3] / delta;
    }
    s
}

/// Lower-triangular index of the element pair (LAMMPS `type2z2r`).
fn tri(a: usize, b: usize) -> usize {
    let (r, c) = if a < b { (b, a) } else { (a, b) };
    r * (r + 1) / 2 + c
}

impl Eam {
    /// `pair_style eam` with `pair_coeff i i files[i]` for every type `i` (files read once per
    /// distinct path, as LAMMPS does by file name).
    pub fn funcfl(files: &[&Path]) -> Result<Self> {
        let mut uniq: Vec<&Path> = Vec::new();
        let mut map = Vec::new();
        for f in files {
            let k = match uniq.iter().position(|u| u == f) {
                Some(k) => k,
                None => {
                    uniq.push(f);
                    uniq.len() - 1
                }
            };
            map.push(k);
        }
        let ff: Vec<Funcfl> = uniq.iter().map(|p| read_funcfl(p)).collect::<Result<_>>()?;
        let (mut dr, mut drho, mut rmax, mut rhomax) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for f in &ff {
            dr = dr.max(f.dr);
            drho = drho.max(f.drho);
            rmax = rmax.max((f.nr - 1) as f64 * f.dr);
            rhomax = rhomax.max((f.nrho - 1) as f64 * f.drho);
        }
        let nr = (rmax / dr + 0.5) as usize;
        let nrho = (rhomax / drho + 0.5) as usize;
        let mut frho = Vec::new();
        for f in &ff {
            let mut t = vec![0.0; nrho + 1];
            for (m, tm) in t.iter_mut().enumerate().skip(1) {
                *tm = lagrange(&f.frho, f.nrho, f.drho, (m - 1) as f64 * drho);
            }
            frho.push(t);
        }
        frho.push(vec![0.0; nrho + 1]);
        let mut rhor = Vec::new();
        for f in &ff {
            let mut t = vec![0.0; nr + 1];
            for (m, tm) in t.iter_mut().enumerate().skip(1) {
                *tm = lagrange(&f.rhor, f.nr, f.dr, (m - 1) as f64 * dr);
            }
            rhor.push(t);
        }
        let mut z2r = Vec::new();
        for i in 0..ff.len() {
            for j in 0..=i {
                let mut t = vec![0.0; nr + 1];
                for (m, tm) in t.iter_mut().enumerate().skip(1) {
                    let r = (m - 1) as f64 * dr;
                    let zri = lagrange(&ff[i].zr, ff[i].nr, ff[i].dr, r);
                    let zrj = lagrange(&ff[j].zr, ff[j].nr, ff[j].dr, r);
                    *tm = 27.2 * 0.529 * zri * zrj;
                }
                z2r.push(t);
            }
        }
        let nt = files.len();
        let cut = ff.iter().map(|f| f.cut).fold(0.0, f64::max);
        let mut type2rhor = vec![0; nt * nt];
        let mut type2z2r = vec![0; nt * nt];
        for i in 0..nt {
            for j in 0..nt {
                type2rhor[i * nt + j] = map[i];
                type2z2r[i * nt + j] = tri(map[i], map[j]);
            }
        }
        Ok(Self::splined(
            EamStyle::Funcfl,
            nt,
            cut,
            map.iter().map(|&k| ff[k].mass).collect(),
            (nr, dr, nrho, drho),
            frho,
            rhor,
            z2r,
            map.clone(),
            type2rhor,
            type2z2r,
        ))
    }

    /// `pair_style eam/alloy` or `eam/fs` with `pair_coeff * * file el_1 … el_ntypes`.
    pub fn setfl(path: &Path, style: EamStyle, elements: &[String]) -> Result<Self> {
        let name = path.display().to_string();
        let text = read_text(path)?;
        let mut r = Reader {
            name: &name,
            lines: text.lines().collect(),
            at: 0,
        };
        r.line()?;
        r.line()?;
        r.line()?;
        let w = r.words(1)?;
        let ne: usize = r.num(w[0])?;
        if w.len() != ne + 1 || ne == 0 {
            return Err(bad(&name, "line 4: incorrect element names"));
        }
        let names: Vec<String> = w[1..].iter().map(|s| s.to_string()).collect();
        let w = r.words(5)?;
        let (nrho, drho, nr, dr, cut): (usize, f64, usize, f64, f64) = (
            r.num(w[0])?,
            r.num(w[1])?,
            r.num(w[2])?,
            r.num(w[3])?,
            r.num(w[4])?,
        );
        check_grid(&name, nrho, drho, nr, dr, cut)?;
        let mut mass = Vec::new();
        let mut frho = Vec::new();
        let mut rhor = Vec::new();
        for _ in 0..ne {
            let w = r.words(2)?;
            mass.push(r.num::<f64>(w[1])?);
            frho.push(r.dvector(nrho)?);
            let nd = if style == EamStyle::Fs { ne } else { 1 };
            for _ in 0..nd {
                rhor.push(r.dvector(nr)?);
            }
        }
        let mut z2r = Vec::new();
        for i in 0..ne {
            for _ in 0..=i {
                z2r.push(r.dvector(nr)?);
            }
        }
        frho.push(vec![0.0; nrho + 1]);
        let map: Vec<usize> = elements
            .iter()
            .map(|e| {
                names
                    .iter()
                    .position(|n| n == e)
                    .ok_or_else(|| AtomisticError::UnknownElement {
                        file: name.clone(),
                        element: e.clone(),
                        available: names.join(", "),
                    })
            })
            .collect::<Result<_>>()?;
        let nt = elements.len();
        let mut type2rhor = vec![0; nt * nt];
        let mut type2z2r = vec![0; nt * nt];
        for i in 0..nt {
            for j in 0..nt {
                type2rhor[i * nt + j] = match style {
                    EamStyle::Fs => map[i] * ne + map[j],
                    _ => map[i],
                };
                type2z2r[i * nt + j] = tri(map[i], map[j]);
            }
        }
        Ok(Self::splined(
            style,
            nt,
            cut,
            map.iter().map(|&k| mass[k]).collect(),
            (nr, dr, nrho, drho),
            frho,
            rhor,
            z2r,
            map.clone(),
            type2rhor,
            type2z2r,
        ))
    }

    #[allow(clippy::too_many_arguments)]
    fn splined(
        style: EamStyle,
        ntypes: usize,
        cutoff: f64,
        masses: Vec<f64>,
        (nr, dr, nrho, drho): (usize, f64, usize, f64),
        frho: Vec<Vec<f64>>,
        rhor: Vec<Vec<f64>>,
        z2r: Vec<Vec<f64>>,
        type2frho: Vec<usize>,
        type2rhor: Vec<usize>,
        type2z2r: Vec<usize>,
    ) -> Self {
        Eam {
            style,
            ntypes,
            cutoff,
            masses,
            nr,
            nrho,
            rdr: 1.0 / dr,
            rdrho: 1.0 / drho,
            rhomax: (nrho - 1) as f64 * drho,
            frho: frho.iter().map(|t| interpolate(nrho, drho, t)).collect(),
            rhor: rhor.iter().map(|t| interpolate(nr, dr, t)).collect(),
            z2r: z2r.iter().map(|t| interpolate(nr, dr, t)).collect(),
            type2frho,
            type2rhor,
            type2z2r,
        }
    }

    #[inline(always)]
    fn rindex(&self, r: f64) -> (usize, f64) {
        let mut p = r * self.rdr + 1.0;
        let m = (p as usize).min(self.nr - 1);
        p -= m as f64;
        (m, p.min(1.0))
    }

    /// Density pass of one slab: `ρ_i += ρ_j(r)`, `ρ_j += ρ_i(r)` into `out` (stride 1).
    pub fn rho_slab<const D: usize>(
        &self,
        x: &[f64],
        types: &[u32],
        list: &SlabList,
        shifts: &[[f64; 3]; 32],
        out: SlabOut<'_>,
    ) {
        let mut cache = PairCache::default();
        self.rho_slab_cached::<D>(x, types, list, shifts, out, &mut cache);
    }

    /// [`Eam::rho_slab`], also recording (one atom type) the in-cutoff pairs and their
    /// distances in `cache` for [`Eam::force_slab_cached`].
    pub fn rho_slab_cached<const D: usize>(
        &self,
        x: &[f64],
        types: &[u32],
        list: &SlabList,
        shifts: &[[f64; 3]; 32],
        mut out: SlabOut<'_>,
        cache: &mut PairCache,
    ) {
        let nt = self.ntypes;
        cache.offsets.clear();
        cache.pk.clear();
        cache.r.clear();
        let cutsq = self.cutoff * self.cutoff;
        let (xs, _) = x.as_chunks::<D>();
        if nt == 1 {
            // One table serves both directions: evaluate it once per pair. Per block of
            // neighbours: distances gathered, the in-cutoff ones compacted into the cache
            // without a branch, then the table evaluated over them in list order (the same
            // sums, in the same order, as a pair-by-pair loop).
            let rt = &self.rhor[self.type2rhor[0]][..];
            let offs = &list.offsets[..=list.hi - list.lo];
            cache.offsets.push(0);
            let mut rsq = [0.0f64; BLOCK];
            for (a, xi) in xs[list.lo..list.hi].iter().enumerate() {
                let xi = *xi;
                let mut rhoi = 0.0;
                for blk in list.neigh[offs[a] as usize..offs[a + 1] as usize].chunks(BLOCK) {
                    for (q, &pk) in blk.iter().enumerate() {
                        let j = (pk >> 5) as usize;
                        let sh = &shifts[(pk & 31) as usize];
                        let xj = &xs[j];
                        let mut r2 = 0.0;
                        for k in 0..D {
                            let d = xi[k] - (xj[k] + sh[k]);
                            r2 += d * d;
                        }
                        rsq[q] = r2;
                    }
                    let base = cache.pk.len();
                    cache.pk.resize(base + blk.len(), 0);
                    cache.r.resize(base + blk.len(), 0.0);
                    let (cpk, cr) = (&mut cache.pk[base..], &mut cache.r[base..]);
                    let mut n = 0;
                    for (q, &pk) in blk.iter().enumerate() {
                        cpk[n] = pk;
                        cr[n] = rsq[q];
                        n += (rsq[q] < cutsq) as usize;
                    }
                    for r in &mut cr[..n] {
                        *r = r.sqrt();
                    }
                    for (&pk, &r) in cpk[..n].iter().zip(&cr[..n]) {
                        let (m, p) = self.rindex(r);
                        let c = &rt[m];
                        let v = ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
                        rhoi += v;
                        out.at::<1>((pk >> 5) as usize)[0] += v;
                    }
                    cache.pk.truncate(base + n);
                    cache.r.truncate(base + n);
                }
                out.at::<1>(list.lo + a)[0] += rhoi;
                cache.offsets.push(cache.pk.len() as u32);
            }
            return;
        }
        for i in list.lo..list.hi {
            let a = i - list.lo;
            let xi = xs[i];
            let it = types[i] as usize;
            let mut rhoi = 0.0;
            for &pk in &list.neigh[list.offsets[a] as usize..list.offsets[a + 1] as usize] {
                let j = (pk >> 5) as usize;
                let sh = &shifts[(pk & 31) as usize];
                let xj = &xs[j];
                let mut rsq = 0.0;
                for k in 0..D {
                    let d = xi[k] - (xj[k] + sh[k]);
                    rsq += d * d;
                }
                if rsq < cutsq {
                    let jt = types[j] as usize;
                    let (m, p) = self.rindex(rsq.sqrt());
                    let c = &self.rhor[self.type2rhor[jt * nt + it]][m];
                    rhoi += ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
                    let c = &self.rhor[self.type2rhor[it * nt + jt]][m];
                    out.at::<1>(j)[0] += ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
                }
            }
            out.at::<1>(i)[0] += rhoi;
        }
    }

    /// One pair of atoms of types `(it, jt)` at distance `r` < cutoff: `(ρ at i from j, ρ at j from i, φ(r))`
    /// (density, density, energy), the same table values as the density and force passes. For per-atom
    /// energies ([`crate::Md::energy_per_atom`]), not the hot loop.
    pub fn pair_terms(&self, it: usize, jt: usize, r: f64) -> (f64, f64, f64) {
        let nt = self.ntypes;
        let (m, p) = self.rindex(r);
        let cubic = |c: &[f64; 7]| ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
        let rho_i = cubic(&self.rhor[self.type2rhor[jt * nt + it]][m]);
        let rho_j = cubic(&self.rhor[self.type2rhor[it * nt + jt]][m]);
        let phi = cubic(&self.z2r[self.type2z2r[it * nt + jt]][m]) / r;
        (rho_i, rho_j, phi)
    }

    /// `(F'(ρ), F(ρ))` for an atom of type `t` (energy, energy per density); beyond `rhomax`
    /// F continues linearly.
    #[inline]
    pub fn embed(&self, t: usize, rho: f64) -> (f64, f64) {
        let mut p = rho * self.rdrho + 1.0;
        let m = (p as i64).min(self.nrho as i64 - 1).max(1) as usize;
        p -= m as f64;
        p = p.min(1.0);
        let c = &self.frho[self.type2frho[t]][m];
        let fp = (c[0] * p + c[1]) * p + c[2];
        let mut phi = ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
        if rho > self.rhomax {
            phi += fp * (rho - self.rhomax);
        }
        (fp, phi)
    }

    /// `[F(ρ), F'(ρ), F''(ρ)]` for an atom of type `t` (eV, eV per density, eV per density²):
    /// the same cubic as [`Eam::embed`] and its second derivative `(2 c₀ p + c₁)/Δρ`; beyond
    /// `rhomax` F is linear (F'' = 0). For elastic constants ([`crate::elastic`]).
    pub fn embed_d2(&self, t: usize, rho: f64) -> [f64; 3] {
        let (fp, f) = self.embed(t, rho);
        let mut p = rho * self.rdrho + 1.0;
        let m = (p as i64).min(self.nrho as i64 - 1).max(1) as usize;
        p -= m as f64;
        let c = &self.frho[self.type2frho[t]][m];
        let fpp = if rho > self.rhomax || p > 1.0 {
            0.0
        } else {
            (2.0 * c[0] * p + c[1]) * self.rdrho
        };
        [f, fp, fpp]
    }

    /// `[ρ, ρ', ρ'']` at `r` (Å): the electron density that a neighbour of type `nb` at
    /// distance `r` puts on an atom of type `host` (the table the density pass uses for the host),
    /// and its first two r-derivatives (density, density/Å, density/Å²); zero at `r ≥ cutoff`.
    pub fn rho_d2(&self, host: usize, nb: usize, r: f64) -> [f64; 3] {
        if r >= self.cutoff {
            return [0.0; 3];
        }
        self.cubic_d2(&self.rhor[self.type2rhor[nb * self.ntypes + host]], r)
    }

    /// `[φ, φ', φ'']` of the pair potential between types `ti`, `tj` at `r` (Å): eV, eV/Å,
    /// eV/Å², from the `z2r = r φ` table as the force pass does (`φ = z2/r`,
    /// `φ' = z2'/r − φ/r`, `φ'' = z2''/r − 2φ'/r`); zero at `r ≥ cutoff`.
    pub fn phi_d2(&self, ti: usize, tj: usize, r: f64) -> [f64; 3] {
        if r >= self.cutoff {
            return [0.0; 3];
        }
        let [z2, z2p, z2pp] = self.cubic_d2(&self.z2r[self.type2z2r[ti * self.ntypes + tj]], r);
        let recip = 1.0 / r;
        let phi = z2 * recip;
        let phip = z2p * recip - phi * recip;
        [phi, phip, z2pp * recip - 2.0 * phip * recip]
    }

    /// Value, r-derivative and second r-derivative of the spline row for `r` (the force loops'
    /// index and arithmetic for the first two); the second is 0 where `p` is clamped (past the
    /// last table point).
    #[inline]
    fn cubic_d2(&self, table: &Spline, r: f64) -> [f64; 3] {
        let (m, p) = self.rindex(r);
        let c = &table[m];
        let v = ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
        let d = (c[0] * p + c[1]) * p + c[2];
        let clamped = r * self.rdr + 1.0 - m as f64 > 1.0;
        let dd = if clamped {
            0.0
        } else {
            (2.0 * c[0] * p + c[1]) * self.rdr
        };
        [v, d, dd]
    }

    /// [`Eam::force_slab`] over the pairs `cache` recorded in the density pass of the same
    /// positions (one atom type); falls back to the list otherwise.
    #[allow(clippy::too_many_arguments)]
    pub fn force_slab_cached<const D: usize>(
        &self,
        x: &[f64],
        types: &[u32],
        fp: &[f64],
        list: &SlabList,
        shifts: &[[f64; 3]; 32],
        out: SlabOut<'_>,
        eflag: bool,
        cache: &PairCache,
    ) -> (f64, f64) {
        if self.ntypes == 1 && cache.offsets.len() == list.hi - list.lo + 1 {
            if eflag {
                self.force_slab_1::<D, true>(x, fp, list, shifts, out, cache)
            } else {
                self.force_slab_1::<D, false>(x, fp, list, shifts, out, cache)
            }
        } else {
            self.force_slab::<D>(x, types, fp, list, shifts, out, eflag)
        }
    }

    /// Force pass of one slab; returns `(pair energy, virial)` when `eflag`.
    #[allow(clippy::too_many_arguments)]
    pub fn force_slab<const D: usize>(
        &self,
        x: &[f64],
        types: &[u32],
        fp: &[f64],
        list: &SlabList,
        shifts: &[[f64; 3]; 32],
        mut out: SlabOut<'_>,
        eflag: bool,
    ) -> (f64, f64) {
        let nt = self.ntypes;
        let cutsq = self.cutoff * self.cutoff;
        let (xs, _) = x.as_chunks::<D>();
        let (mut e, mut w) = (0.0, 0.0);
        for i in list.lo..list.hi {
            let a = i - list.lo;
            let xi = xs[i];
            let it = types[i] as usize;
            let fpi = fp[i];
            let mut fi = [0.0; D];
            for &pk in &list.neigh[list.offsets[a] as usize..list.offsets[a + 1] as usize] {
                let j = (pk >> 5) as usize;
                let sh = &shifts[(pk & 31) as usize];
                let xj = &xs[j];
                let mut del = [0.0; D];
                let mut rsq = 0.0;
                for k in 0..D {
                    del[k] = xi[k] - (xj[k] + sh[k]);
                    rsq += del[k] * del[k];
                }
                if rsq < cutsq {
                    let jt = types[j] as usize;
                    let r = rsq.sqrt();
                    let (m, p) = self.rindex(r);
                    let c = &self.rhor[self.type2rhor[it * nt + jt]][m];
                    let rhoip = (c[0] * p + c[1]) * p + c[2];
                    let c = &self.rhor[self.type2rhor[jt * nt + it]][m];
                    let rhojp = (c[0] * p + c[1]) * p + c[2];
                    let c = &self.z2r[self.type2z2r[it * nt + jt]][m];
                    let z2p = (c[0] * p + c[1]) * p + c[2];
                    let z2 = ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
                    let recip = 1.0 / r;
                    let phi = z2 * recip;
                    let phip = z2p * recip - phi * recip;
                    let psip = fpi * rhojp + fp[j] * rhoip + phip;
                    let fpair = -psip * recip;
                    let fj = out.at::<D>(j);
                    for k in 0..D {
                        fi[k] += del[k] * fpair;
                        fj[k] -= del[k] * fpair;
                    }
                    if eflag {
                        e += phi;
                        w += rsq * fpair;
                    }
                }
            }
            let f = out.at::<D>(i);
            for k in 0..D {
                f[k] += fi[k];
            }
        }
        (e, w)
    }

    /// Force pass for one atom type over the density pass's in-cutoff pairs and distances: one
    /// ρ' and one φ table lookup per pair (ρ'_i = ρ'_j).
    #[inline(always)]
    fn force_slab_1<const D: usize, const E: bool>(
        &self,
        x: &[f64],
        fp: &[f64],
        list: &SlabList,
        shifts: &[[f64; 3]; 32],
        mut out: SlabOut<'_>,
        cache: &PairCache,
    ) -> (f64, f64) {
        let (xs, _) = x.as_chunks::<D>();
        let rt = &self.rhor[self.type2rhor[0]][..];
        let zt = &self.z2r[self.type2z2r[0]][..];
        let (mut e, mut w) = (0.0, 0.0);
        let offs = &cache.offsets[..=list.hi - list.lo];
        for (a, xi) in xs[list.lo..list.hi].iter().enumerate() {
            let i = list.lo + a;
            let xi = *xi;
            let fpi = fp[i];
            let mut fi = [0.0; D];
            let (o0, o1) = (offs[a] as usize, offs[a + 1] as usize);
            for (&pk, &r) in cache.pk[o0..o1].iter().zip(&cache.r[o0..o1]) {
                let j = (pk >> 5) as usize;
                let sh = &shifts[(pk & 31) as usize];
                let xj = &xs[j];
                let mut del = [0.0; D];
                let mut rsq = 0.0;
                for k in 0..D {
                    del[k] = xi[k] - (xj[k] + sh[k]);
                    rsq += del[k] * del[k];
                }
                {
                    let (m, p) = self.rindex(r);
                    let c = &rt[m];
                    let rhop = (c[0] * p + c[1]) * p + c[2];
                    let c = &zt[m];
                    let z2p = (c[0] * p + c[1]) * p + c[2];
                    let z2 = ((c[3] * p + c[4]) * p + c[5]) * p + c[6];
                    let recip = 1.0 / r;
                    let phi = z2 * recip;
                    let phip = z2p * recip - phi * recip;
                    let psip = fpi * rhop + fp[j] * rhop + phip;
                    let fpair = -psip * recip;
                    let fj = out.at::<D>(j);
                    for k in 0..D {
                        fi[k] += del[k] * fpair;
                        fj[k] -= del[k] * fpair;
                    }
                    if E {
                        e += phi;
                        w += rsq * fpair;
                    }
                }
            }
            let f = out.at::<D>(i);
            for k in 0..D {
                f[k] += fi[k];
            }
        }
        (e, w)
    }
}
