//! The circulant 2D THK convolution evaluated per Fourier mode along a periodic interface.
//!
//! For a kernel that keeps all M offsets (J = all), u_g^m[g] = Σ_k Σ_j E_{k,j} u_b^{m−k}[g−j] is a circular
//! convolution along the row, diagonal in the discrete Fourier transform û(n) = Σ_g u[g] e^{−2πi ng/M}:
//!
//!   û_g^m(n) = Σ_k Ê_k(n) û_b^{m−k}(n),   Ê_k(n) = Σ_j E_{k,j} e^{−2πi nj/M}   (2×2 complex blocks).
//!
//! The inputs are real, so n = 0..=⌊M/2⌋ suffice (Ê(M−n) = conj Ê(n)). Per MD step: one real DFT of the
//! boundary row, L·(⌊M/2⌋+1) complex 2×2 products and one inverse DFT — the cost of keeping about 4 offsets
//! in real space ([`super::ThkHistory2d`]) while keeping all M, exactly. The DFTs are direct sums over a
//! twiddle table (O(M²), fixed order: deterministic, no external FFT).

use super::kernel2d::ThkKernel2d;
use crate::BridgeError;

/// Ring buffer of the boundary rows' Fourier coefficients and the per-mode convolution.
#[derive(Debug, Clone)]
pub struct ThkFourier2d {
    m: usize,
    nq: usize,
    lags: usize,
    /// Ê_k(n): [k][n][c][d] as (re, im) pairs.
    eff: Vec<f64>,
    /// û_b^{m'}(n) of the last `lags` steps: [slot][n][c] as (re, im); slot (pushed − 1) mod lags newest.
    ring: Vec<f64>,
    pushed: usize,
    /// cos and sin of 2πt/M, t = 0..M.
    cos: Vec<f64>,
    sin: Vec<f64>,
    /// û_g(n)[c] scratch.
    acc: Vec<f64>,
}

impl ThkFourier2d {
    /// The dynamic state ([`crate::thk::HistoryState`]: ring, [pushed]).
    pub fn history_state(&self) -> crate::thk::HistoryState {
        crate::thk::HistoryState::of_ring(&self.ring, self.pushed)
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &crate::thk::HistoryState) -> Result<(), BridgeError> {
        s.restore_ring(&mut self.ring, &mut self.pushed)
    }
    /// The Fourier evaluation of `kernel` (validated; must keep all M offsets, J = all). Errors: invalid
    /// kernel, or offsets missing ([`BridgeError::Invalid`]).
    pub fn new(kernel: &ThkKernel2d) -> Result<Self, BridgeError> {
        kernel.validate()?;
        let m = kernel.atoms_per_row;
        if kernel.n_offsets() != m {
            return Err(BridgeError::Invalid {
                what: "Fourier THK",
                reason: format!(
                    "kernel keeps {} of the {m} offsets; the Fourier form needs all (J = all)",
                    kernel.n_offsets()
                ),
            });
        }
        let e = kernel.effective_displacement();
        let no = kernel.n_offsets();
        let lags = e.len() / (4 * no);
        let nq = m / 2 + 1;
        let cos: Vec<f64> = (0..m)
            .map(|t| (2.0 * std::f64::consts::PI * t as f64 / m as f64).cos())
            .collect();
        let sin: Vec<f64> = (0..m)
            .map(|t| (2.0 * std::f64::consts::PI * t as f64 / m as f64).sin())
            .collect();
        let mut eff = vec![0.0; lags * nq * 8];
        for k in 0..lags {
            for n in 0..nq {
                for (oi, &j) in kernel.offsets.iter().enumerate() {
                    let t = (n * j.rem_euclid(m as i64) as usize) % m;
                    let (c, s) = (cos[t], -sin[t]);
                    let blk = &e[(k * no + oi) * 4..(k * no + oi) * 4 + 4];
                    let at = (k * nq + n) * 8;
                    for q in 0..4 {
                        eff[at + 2 * q] += blk[q] * c;
                        eff[at + 2 * q + 1] += blk[q] * s;
                    }
                }
            }
        }
        Ok(Self {
            m,
            nq,
            lags,
            eff,
            ring: vec![0.0; lags * nq * 4],
            pushed: 0,
            cos,
            sin,
            acc: vec![0.0; nq * 4],
        })
    }

    /// Appends the boundary row u_b^m (2M values `[atom][x, y]` [length]) of the next MD step: stores its
    /// DFT. Allocation-free.
    pub fn push(&mut self, u_b: &[f64]) -> Result<(), BridgeError> {
        let m = self.m;
        if u_b.len() != 2 * m {
            return Err(BridgeError::LengthMismatch {
                what: "Fourier THK boundary row",
                expected: 2 * m,
                got: u_b.len(),
            });
        }
        let slot = self.pushed % self.lags;
        let nq = self.nq;
        let dst = &mut self.ring[slot * nq * 4..(slot + 1) * nq * 4];
        for n in 0..nq {
            let (mut xr, mut xi, mut yr, mut yi) = (0.0, 0.0, 0.0, 0.0);
            for g in 0..m {
                let t = (n * g) % m;
                let (c, s) = (self.cos[t], self.sin[t]);
                xr += u_b[2 * g] * c;
                xi -= u_b[2 * g] * s;
                yr += u_b[2 * g + 1] * c;
                yi -= u_b[2 * g + 1] * s;
            }
            dst[4 * n..4 * n + 4].copy_from_slice(&[xr, xi, yr, yi]);
        }
        self.pushed += 1;
        Ok(())
    }

    /// Ghost row u_g^m (2M values [length]) for the newest step pushed: per mode the sum over lags in
    /// ascending k, then the inverse real DFT in ascending n. Allocation-free.
    pub fn ghost_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        let (m, nq) = (self.m, self.nq);
        if out.len() != 2 * m {
            return Err(BridgeError::LengthMismatch {
                what: "Fourier THK ghost row",
                expected: 2 * m,
                got: out.len(),
            });
        }
        self.acc.iter_mut().for_each(|x| *x = 0.0);
        for k in 0..self.lags.min(self.pushed) {
            let slot = (self.pushed - 1 - k) % self.lags;
            self.accumulate(k, slot);
        }
        inverse_dft(m, nq, &self.acc, &self.cos, &self.sin, out);
        Ok(())
    }

    /// History terms of the lock-step split ([`super::ThkHistory`] module docs) for the particle step that
    /// follows the newest row pushed (MD step m0 = rows pushed − 1): h_s = Σ_{k=s}^{L−1} E_k u_b^{m0+s−k},
    /// s = 1..=n_sub, written to `out` flat [s−1][atom][x, y] (n_sub·2M values [length]); rows before step
    /// 0 are zero. The MD adds the near field Σ_{k<s} E_k u_b^{m0+s−k} of the current step (e.g. the
    /// [`super::NearField`] of [`ThkKernel2d::to_dense`]). Cost per particle step n_sub·(32·L·(⌊M/2⌋+1) +
    /// 8·M·(⌊M/2⌋+1)) flops. Allocation-free.
    pub fn history_terms_into(&mut self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        let (m, nq) = (self.m, self.nq);
        if out.len() != n_sub * 2 * m {
            return Err(BridgeError::LengthMismatch {
                what: "Fourier THK history terms",
                expected: n_sub * 2 * m,
                got: out.len(),
            });
        }
        for s in 1..=n_sub {
            self.acc.iter_mut().for_each(|x| *x = 0.0);
            for k in s..self.lags {
                // u_b^{m0+s−k}: j = k − s steps before the newest.
                let j = k - s;
                if j >= self.pushed {
                    break;
                }
                let slot = (self.pushed - 1 - j) % self.lags;
                self.accumulate(k, slot);
            }
            let (acc, cos, sin) = (&self.acc, &self.cos, &self.sin);
            inverse_dft(m, nq, acc, cos, sin, &mut out[(s - 1) * 2 * m..s * 2 * m]);
        }
        Ok(())
    }

    /// acc += Ê_k û(slot), per mode.
    fn accumulate(&mut self, k: usize, slot: usize) {
        let nq = self.nq;
        let u = &self.ring[slot * nq * 4..(slot + 1) * nq * 4];
        let e = &self.eff[k * nq * 8..(k + 1) * nq * 8];
        for n in 0..nq {
            let b = &e[8 * n..8 * n + 8];
            let (xr, xi, yr, yi) = (u[4 * n], u[4 * n + 1], u[4 * n + 2], u[4 * n + 3]);
            let a = &mut self.acc[4 * n..4 * n + 4];
            // [g_x; g_y] += [[b00, b01]; [b10, b11]] [x; y], complex.
            a[0] += b[0] * xr - b[1] * xi + b[2] * yr - b[3] * yi;
            a[1] += b[0] * xi + b[1] * xr + b[2] * yi + b[3] * yr;
            a[2] += b[4] * xr - b[5] * xi + b[6] * yr - b[7] * yi;
            a[3] += b[4] * xi + b[5] * xr + b[6] * yi + b[7] * yr;
        }
    }

    /// Floating-point operations of one push + ghost_into once the history is full: 32 per lag and mode
    /// (a complex 2×2 block times a complex 2-vector, accumulated), and 8 per mode and atom for each of the
    /// forward and inverse DFTs.
    pub fn flops_per_step(&self) -> u64 {
        (32 * self.lags * self.nq + 16 * self.nq * self.m) as u64
    }
}

/// One boundary row's THK evaluation: per Fourier mode when the kernel keeps all offsets (cheaper), else
/// in real space.
#[derive(Debug, Clone)]
pub enum RowThk {
    /// Real space, kept offsets ([`super::ThkHistory2d`]).
    Real(super::ThkHistory2d),
    /// All offsets, per Fourier mode.
    Fourier(ThkFourier2d),
}

impl RowThk {
    /// The dynamic state of the evaluation.
    pub fn history_state(&self) -> crate::thk::HistoryState {
        match self {
            RowThk::Real(h) => h.history_state(),
            RowThk::Fourier(h) => h.history_state(),
        }
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &crate::thk::HistoryState) -> Result<(), BridgeError> {
        match self {
            RowThk::Real(h) => h.restore_history(s),
            RowThk::Fourier(h) => h.restore_history(s),
        }
    }
    /// The cheaper evaluation of `k` (validated).
    pub fn new(k: &ThkKernel2d) -> Result<Self, BridgeError> {
        if k.n_offsets() == k.atoms_per_row && k.atoms_per_row > 1 {
            Ok(RowThk::Fourier(ThkFourier2d::new(k)?))
        } else {
            Ok(RowThk::Real(super::ThkHistory2d::new(k)?))
        }
    }

    /// Appends the boundary row of the next MD step.
    pub fn push(&mut self, u: &[f64]) -> Result<(), BridgeError> {
        match self {
            RowThk::Real(h) => h.push(u),
            RowThk::Fourier(h) => h.push(u),
        }
    }

    /// Ghost row for the newest step pushed.
    pub fn ghost_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        match self {
            RowThk::Real(h) => h.ghost_into(out),
            RowThk::Fourier(h) => h.ghost_into(out),
        }
    }

    /// History terms of the lock-step split after the newest row pushed
    /// ([`super::ThkHistory2d::history_terms_into`], [`ThkFourier2d::history_terms_into`]).
    pub fn history_terms_into(&mut self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        match self {
            RowThk::Real(h) => h.history_terms_into(n_sub, out),
            RowThk::Fourier(h) => h.history_terms_into(n_sub, out),
        }
    }
}

/// Inverse real DFT of the modes n = 0..=⌊M/2⌋ of a 2-component row: u[g] = (1/M) Σ_{n=0}^{M−1} û(n)
/// e^{2πi ng/M} with û(M−n) = conj û(n); ascending n for each atom.
fn inverse_dft(m: usize, nq: usize, acc: &[f64], cos: &[f64], sin: &[f64], out: &mut [f64]) {
    let inv = 1.0 / m as f64;
    for g in 0..m {
        let (mut x, mut y) = (0.0, 0.0);
        for n in 0..nq {
            let t = (n * g) % m;
            let (c, s) = (cos[t], sin[t]);
            let a = &acc[4 * n..4 * n + 4];
            let w = if n == 0 || 2 * n == m { 1.0 } else { 2.0 };
            x += w * (a[0] * c - a[1] * s);
            y += w * (a[2] * c - a[3] * s);
        }
        out[2 * g] = x * inv;
        out[2 * g + 1] = y * inv;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thk::{HexLattice, KernelForm, Side, ThkHistory2d};

    #[test]
    fn fourier_convolution_equals_the_real_space_one() {
        // Odd and even M, plain and static-split kernels, both sides.
        for (m, side) in [(7, Side::Top), (8, Side::Bottom), (12, Side::Top)] {
            let lat = HexLattice {
                k_transverse: 0.15,
                ..HexLattice::harmonic(1.0, 1.0, 1.0, m)
            };
            let kernels = [
                ThkKernel2d::numeric(&lat, side, 0.1, 3.0, KernelForm::Velocity).expect("plain"),
                ThkKernel2d::numeric_split(&lat, side, 0.1, 3.0).expect("split"),
                ThkKernel2d::numeric(&lat, side, 0.2, 120.0, KernelForm::Displacement)
                    .expect("displacement"),
            ];
            for k in &kernels {
                let mut real = ThkHistory2d::new(k).expect("real");
                let mut four = ThkFourier2d::new(k).expect("fourier");
                let n = 2 * m;
                let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
                let mut worst = 0.0_f64;
                let mut scale = 0.0_f64;
                for step in 0..80 {
                    let row: Vec<f64> = (0..n)
                        .map(|i| (0.3 * (step * n + i) as f64).sin() * 1e-2)
                        .collect();
                    real.push(&row).expect("push");
                    four.push(&row).expect("push");
                    real.ghost_into(&mut a).expect("ghost");
                    four.ghost_into(&mut b).expect("ghost");
                    scale = a.iter().fold(scale, |s, x| s.max(x.abs()));
                    worst = a
                        .iter()
                        .zip(&b)
                        .fold(worst, |w, (x, y)| w.max((x - y).abs()));
                }
                println!(
                    "M = {m} {side:?} {:?} split {}: |Fourier − real space| = {worst:.2e} (scale {scale:.2e})",
                    k.form,
                    k.static_map.is_some()
                );
                assert!(scale > 1e-4);
                assert!(worst <= 1e-13 * scale, "{worst} vs {scale}");
            }
        }
    }

    #[test]
    fn lock_step_split_with_fourier_history_equals_direct_convolution() {
        // Bridge: Fourier history terms h_s; MD: the dense near field E_0..E_{n_sub−1}. Their sum must be
        // the per-step convolution, for n_sub shorter and longer than the kernel.
        let m = 6;
        let lat = HexLattice {
            k_transverse: 0.1,
            ..HexLattice::harmonic(1.0, 1.0, 1.0, m)
        };
        let k = ThkKernel2d::numeric_split(&lat, Side::Top, 0.1, 2.0).expect("split");
        let n = 2 * m;
        let row = |step: usize| -> Vec<f64> {
            (0..n)
                .map(|i| ((0.17 * step as f64 + 0.9 * i as f64).cos()) * 1e-2)
                .collect()
        };
        for n_sub in [1, 4, 25] {
            let dense = k.to_dense();
            let near = crate::thk::ThkHistory::new(&dense, &row(0))
                .expect("dense")
                .near_field(n_sub);
            let mut four = ThkFourier2d::new(&k).expect("fourier");
            let mut direct = ThkHistory2d::new(&k).expect("direct");
            four.push(&row(0)).expect("push");
            direct.push(&row(0)).expect("push");
            let mut h = vec![0.0; n_sub * n];
            let (mut g, mut want) = (vec![0.0; n], vec![0.0; n]);
            let mut worst = 0.0_f64;
            for step in 0..6 {
                four.history_terms_into(n_sub, &mut h).expect("terms");
                let mut current = Vec::new();
                for s in 1..=n_sub {
                    let r = row(step * n_sub + s);
                    current.extend_from_slice(&r);
                    direct.push(&r).expect("push");
                    direct.ghost_into(&mut want).expect("ghost");
                    near.ghost_into(s, &current, &h[(s - 1) * n..s * n], &mut g)
                        .expect("near");
                    worst = g
                        .iter()
                        .zip(&want)
                        .fold(worst, |w, (a, b)| w.max((a - b).abs()));
                }
                for r in current.chunks_exact(n) {
                    four.push(r).expect("push");
                }
            }
            println!("n_sub = {n_sub}: |h + near − direct| = {worst:.2e}");
            assert!(worst < 1e-15, "n_sub = {n_sub}: {worst}");
        }
        let mut four = ThkFourier2d::new(&k).expect("fourier");
        assert!(four.history_terms_into(3, &mut [0.0; 5]).is_err());
    }

    #[test]
    fn truncated_offsets_and_bad_lengths_are_refused() {
        let lat = HexLattice::harmonic(1.0, 1.0, 1.0, 10);
        let k = ThkKernel2d::numeric_split(&lat, Side::Top, 0.1, 1.0).expect("k");
        let t = k.truncated(None, Some(1)).expect("trunc");
        assert!(matches!(
            ThkFourier2d::new(&t),
            Err(BridgeError::Invalid { .. })
        ));
        let mut f = ThkFourier2d::new(&k).expect("f");
        assert!(f.push(&[0.0; 19]).is_err());
        assert!(f.ghost_into(&mut [0.0; 21]).is_err());
    }
}
