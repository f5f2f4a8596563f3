//! A THK history for kernels whose ghost–boundary coupling is sparse (the closed patch: each ghost sees J
//! boundary atoms of its own edge): the lock-step split of [`super::ThkHistory`] with only the non-zero
//! (ghost dof, boundary dof) pairs stored, O(nnz·L) per history term instead of O(n_ghost·n_boundary·L).

use super::kernel::ThkKernel;
use crate::BridgeError;

/// Ring buffer of the boundary history and the kept (ghost, boundary) pairs of an effective displacement
/// kernel E_k (the bridge side of the split; the MD applies the near field of the dense kernel).
#[derive(Debug, Clone)]
pub struct SparseThkHistory {
    n_ghost: usize,
    n_boundary: usize,
    lags: usize,
    /// Entries of ghost dof g: `row_off[g]..row_off[g + 1]`.
    row_off: Vec<usize>,
    /// Boundary dof of each entry.
    col: Vec<u32>,
    /// E_k of each entry, `[lag][entry]` (dimensionless).
    coef: Vec<f64>,
    /// Last `lags` boundary vectors (length); slot (pushed − 1) mod lags is the newest.
    ring: Vec<f64>,
    pushed: usize,
}

impl SparseThkHistory {
    /// The dynamic state ([`crate::thk::HistoryState`]: ring, [pushed]).
    pub fn history_state(&self) -> crate::thk::HistoryState {
        crate::thk::HistoryState::of_ring(&self.ring, self.pushed)
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &crate::thk::HistoryState) -> Result<(), BridgeError> {
        s.restore_ring(&mut self.ring, &mut self.pushed)
    }
    /// The pairs of `kernel` ([`ThkKernel::effective_displacement`]) with a non-zero coefficient at some
    /// lag, and the initial boundary fine-scale values u_b^0 (`initial`, n_boundary values, length) as MD
    /// step 0. Validates the kernel (an unstable displacement kernel is refused).
    pub fn new(kernel: &ThkKernel, initial: &[f64]) -> Result<Self, BridgeError> {
        kernel.validate()?;
        let (ng, nb) = (kernel.n_ghost, kernel.n_boundary);
        if initial.len() != nb {
            return Err(BridgeError::LengthMismatch {
                what: "initial boundary history",
                expected: nb,
                got: initial.len(),
            });
        }
        let eff = kernel.effective_displacement();
        let lags = eff.len() / (ng * nb);
        let (mut row_off, mut col, mut pairs) = (vec![0], vec![], vec![]);
        for g in 0..ng {
            for b in 0..nb {
                if (0..lags).any(|k| eff[k * ng * nb + g * nb + b] != 0.0) {
                    col.push(b as u32);
                    pairs.push(g * nb + b);
                }
            }
            row_off.push(col.len());
        }
        let coef: Vec<f64> = (0..lags)
            .flat_map(|k| pairs.iter().map(move |&p| (k, p)))
            .map(|(k, p)| eff[k * ng * nb + p])
            .collect();
        let mut h = Self {
            n_ghost: ng,
            n_boundary: nb,
            lags,
            row_off,
            col,
            coef,
            ring: vec![0.0; lags.max(1) * nb],
            pushed: 0,
        };
        h.push(initial)?;
        Ok(h)
    }

    /// Kept (ghost dof, boundary dof) pairs.
    pub fn nnz(&self) -> usize {
        self.col.len()
    }

    /// Appends boundary fine-scale values of consecutive MD steps (flat [step][boundary dof], a multiple of
    /// n_boundary values, length). Allocation-free.
    pub fn push(&mut self, values: &[f64]) -> Result<(), BridgeError> {
        let nb = self.n_boundary;
        if values.len() % nb != 0 {
            return Err(BridgeError::LengthMismatch {
                what: "sparse THK boundary history push",
                expected: (values.len() / nb + 1) * nb,
                got: values.len(),
            });
        }
        let cap = self.lags.max(1);
        for v in values.chunks_exact(nb) {
            let slot = self.pushed % cap;
            self.ring[slot * nb..(slot + 1) * nb].copy_from_slice(v);
            self.pushed += 1;
        }
        Ok(())
    }

    /// History terms h_s = Σ_{k=s}^{L−1} E_k u_b^{m0+s−k}, s = 1..=n_sub, m0 the newest step pushed, flat
    /// [s−1][ghost dof] (length); steps before 0 are zero. Sums in ascending lag, then entry (fixed
    /// order). Allocation-free.
    pub fn history_terms_into(&self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        let (ng, nb, l) = (self.n_ghost, self.n_boundary, self.lags);
        if out.len() != n_sub * ng {
            return Err(BridgeError::LengthMismatch {
                what: "sparse THK history terms",
                expected: n_sub * ng,
                got: out.len(),
            });
        }
        out.iter_mut().for_each(|x| *x = 0.0);
        let (cap, nnz) = (l.max(1), self.col.len());
        for s in 1..=n_sub {
            let h = &mut out[(s - 1) * ng..s * ng];
            for k in s..l {
                let j = k - s;
                if j >= self.pushed {
                    break;
                }
                let slot = (self.pushed - 1 - j) % cap;
                let row = &self.ring[slot * nb..(slot + 1) * nb];
                let c = &self.coef[k * nnz..(k + 1) * nnz];
                for (g, hg) in h.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for e in self.row_off[g]..self.row_off[g + 1] {
                        acc += c[e] * row[self.col[e] as usize];
                    }
                    *hg += acc;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thk::{KernelForm, ThkHistory};

    #[test]
    fn sparse_history_equals_the_dense_one() {
        // A displacement kernel of 6 ghost × 5 boundary dofs, half the pairs zero, rigid gain 1.
        let (ng, nb, lags) = (6, 5, 9);
        let mut coeffs = vec![0.0; lags * ng * nb];
        for k in 0..lags {
            for g in 0..ng {
                for b in 0..nb {
                    if (g + b) % 2 == 0 && k > 0 {
                        coeffs[k * ng * nb + g * nb + b] =
                            ((k * 7 + g * 3 + b) % 11) as f64 * 1e-2 - 0.05;
                    }
                }
            }
        }
        // Fix the rigid gain: lag 0 absorbs the remainder so Σ_k Σ_b Θ = 1 per ghost (components 1).
        for g in 0..ng {
            let s: f64 = (0..lags)
                .flat_map(|k| (0..nb).map(move |b| (k, b)))
                .map(|(k, b)| coeffs[k * ng * nb + g * nb + b])
                .sum();
            coeffs[g * nb + (g % 2)] += 1.0 - s;
        }
        let k = ThkKernel {
            form: KernelForm::Displacement,
            dt: 0.1,
            coeffs,
            n_ghost: ng,
            n_boundary: nb,
            components: 1,
        };
        let init: Vec<f64> = (0..nb).map(|b| b as f64 * 1e-3).collect();
        let mut dense = ThkHistory::new(&k, &init).expect("dense");
        let mut sparse = SparseThkHistory::new(&k, &init).expect("sparse");
        assert!(sparse.nnz() < ng * nb);
        let n_sub = 3;
        let mut worst = 0.0_f64;
        let mut scale = 0.0_f64;
        for step in 0..8 {
            let hd = dense.history_terms(n_sub);
            let mut hs = vec![0.0; n_sub * ng];
            sparse.history_terms_into(n_sub, &mut hs).expect("terms");
            for (a, b) in hs.iter().zip(&hd) {
                worst = worst.max((a - b).abs());
                scale = scale.max(b.abs());
            }
            let v: Vec<f64> = (0..n_sub * nb)
                .map(|i| (((step * 13 + i * 5) % 17) as f64 - 8.0) * 1e-3)
                .collect();
            dense.push(&v).expect("push");
            sparse.push(&v).expect("push");
        }
        assert!(scale > 1e-4, "{scale}");
        assert!(worst <= 1e-15, "{worst}");
        assert!(sparse.push(&[0.0; 3]).is_err());
        assert!(sparse.history_terms_into(n_sub, &mut [0.0; 2]).is_err());
    }
}
