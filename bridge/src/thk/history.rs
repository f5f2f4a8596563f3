//! The THK convolution split for the lock-step protocol (DESIGN §6, §8).
//!
//! Particle step n covers MD steps m0 + s, s = 1..=n_sub, with m0 = n·n_sub: at the start of step n the
//! boundary history u_b^m is known for m ≤ m0 (u_b^0 is the initial state) and the MD will compute positions
//! at m0 + s. Writing the convolution as u_g^m = Σ_{k=0}^{L−1} E_k u_b^{m−k}
//! ([`ThkKernel::effective_displacement`]), for m = m0 + s
//!
//!   u_g^{m0+s} = h_s + Σ_{k=0}^{s−1} E_k u_b^{m0+s−k},   h_s = Σ_{k=s}^{L−1} E_k u_b^{m0+s−k}.
//!
//! The history term h_s uses only values before the current particle step: the bridge computes it
//! ([`ThkHistory::history_terms`]) and sends it with `md_bc(n)`. The near field E_0..E_{n_sub−1} is short; it
//! travels once in `setup/bridge` ([`ThkHistory::near_field`]) and the MD adds the current step's part
//! ([`NearField::ghost`]) as soon as the boundary positions of substep s exist (lag 0 uses u_b^{m0+s} itself,
//! which the MD has after the position update and before the force computation).

use serde::{Deserialize, Serialize};

use super::kernel::ThkKernel;
use crate::BridgeError;

/// The dynamic state of a THK history (a solver snapshot): its ring of past boundary values (flat; complex
/// values as (re, im) pairs) and its counters. The kernel is rebuilt from the same inputs; only this
/// changes from step to step. Every history type has `history_state` and `restore_history`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HistoryState {
    /// The ring, flat.
    pub ring: Vec<f64>,
    /// The counters (position of the newest value, values pushed), as the history type defines them.
    pub counters: Vec<u64>,
}

impl HistoryState {
    /// The state of a real ring with one counter, the values pushed (the row, Fourier-row, patch and
    /// layered-slab histories).
    pub(crate) fn of_ring(ring: &[f64], pushed: usize) -> HistoryState {
        HistoryState {
            ring: ring.to_vec(),
            counters: vec![pushed as u64],
        }
    }

    /// Restores a state of [`HistoryState::of_ring`] into `ring` and `pushed` (checked first).
    pub(crate) fn restore_ring(
        &self,
        ring: &mut [f64],
        pushed: &mut usize,
    ) -> Result<(), BridgeError> {
        self.check(ring.len(), 1)?;
        *pushed = self.counter(0, usize::MAX / 2)?;
        ring.copy_from_slice(&self.ring);
        Ok(())
    }

    /// Checks `self` against a history with a ring of `ring` values and `counters` counters.
    pub(crate) fn check(&self, ring: usize, counters: usize) -> Result<(), BridgeError> {
        for (what, expected, got) in [
            ("THK history state ring", ring, self.ring.len()),
            ("THK history state counters", counters, self.counters.len()),
        ] {
            if expected != got {
                return Err(BridgeError::LengthMismatch {
                    what,
                    expected,
                    got,
                });
            }
        }
        if self.ring.iter().any(|x| !x.is_finite()) {
            return Err(BridgeError::Invalid {
                what: "THK history state",
                reason: "non-finite values".into(),
            });
        }
        Ok(())
    }

    /// Counter `k` as a usize no larger than `max`.
    pub(crate) fn counter(&self, k: usize, max: usize) -> Result<usize, BridgeError> {
        let c = self.counters[k];
        match usize::try_from(c) {
            Ok(c) if c <= max => Ok(c),
            _ => Err(BridgeError::Invalid {
                what: "THK history state",
                reason: format!("counter {k} = {c} is out of range (≤ {max})"),
            }),
        }
    }
}

/// Ring buffer of the boundary fine-scale history u_b^m, m ≤ m0, and the effective kernel (bridge side).
#[derive(Debug, Clone)]
pub struct ThkHistory {
    n_ghost: usize,
    n_boundary: usize,
    lags: usize,
    /// E_k, L blocks of n_ghost × n_boundary [dimensionless].
    eff: Vec<f64>,
    /// Last `cap` boundary vectors [length]; slot `head` holds u_b^{m0}.
    ring: Vec<f64>,
    cap: usize,
    head: usize,
    /// Global MD step of the newest stored value.
    m0: usize,
}

impl ThkHistory {
    /// Starts the history at MD step 0 with the initial boundary fine-scale displacement u_b^0 (`initial`,
    /// n_boundary values [length]); earlier values are 0. Validates the kernel ([`ThkKernel::validate`]):
    /// an unstable displacement kernel is refused here.
    pub fn new(kernel: &ThkKernel, initial: &[f64]) -> Result<Self, BridgeError> {
        kernel.validate()?;
        check_len("initial boundary history", kernel.n_boundary, initial.len())?;
        let eff = kernel.effective_displacement();
        let block = kernel.n_ghost * kernel.n_boundary;
        let lags = eff.len() / block;
        let cap = lags.saturating_sub(1).max(1);
        let mut ring = vec![0.0; cap * kernel.n_boundary];
        ring[..kernel.n_boundary].copy_from_slice(initial);
        Ok(Self {
            n_ghost: kernel.n_ghost,
            n_boundary: kernel.n_boundary,
            lags,
            eff,
            ring,
            cap,
            head: 0,
            m0: 0,
        })
    }

    /// The dynamic state ([`HistoryState`]: ring, [head, m0]).
    pub fn history_state(&self) -> HistoryState {
        HistoryState {
            ring: self.ring.clone(),
            counters: vec![self.head as u64, self.m0 as u64],
        }
    }

    /// Continues from `s`, taken from a history of the same kernel.
    pub fn restore_history(&mut self, s: &HistoryState) -> Result<(), BridgeError> {
        s.check(self.ring.len(), 2)?;
        let head = s.counter(0, self.cap - 1)?;
        let m0 = s.counter(1, usize::MAX)?;
        self.ring.copy_from_slice(&s.ring);
        self.head = head;
        self.m0 = m0;
        Ok(())
    }

    /// Global MD step m0 of the newest stored boundary value.
    pub fn current_step(&self) -> usize {
        self.m0
    }

    /// Number of ghost dofs.
    pub fn n_ghost(&self) -> usize {
        self.n_ghost
    }

    /// Number of boundary dofs.
    pub fn n_boundary(&self) -> usize {
        self.n_boundary
    }

    /// Ghost fine-scale displacement at MD step 0: u_g^0 = E_0 u_b^0 (0 for numeric kernels) [length].
    pub fn initial_ghost(&self) -> Vec<f64> {
        let nb = self.n_boundary;
        let initial = &self.ring[..nb];
        (0..self.n_ghost)
            .map(|g| dot(&self.eff[g * nb..(g + 1) * nb], initial))
            .collect()
    }

    /// Near-field kernel E_0..E_{n_sub−1} (zero blocks past the kernel's end), for the MD process.
    pub fn near_field(&self, n_sub: usize) -> NearField {
        let block = self.n_ghost * self.n_boundary;
        let mut coeffs = vec![0.0; n_sub * block];
        let used = n_sub.min(self.lags) * block;
        coeffs[..used].copy_from_slice(&self.eff[..used]);
        NearField {
            n_ghost: self.n_ghost,
            n_boundary: self.n_boundary,
            n_sub,
            coeffs,
        }
    }

    /// History terms h_s for s = 1..=n_sub (flat [s−1][ghost dof]) [length]; allocates the result.
    pub fn history_terms(&self, n_sub: usize) -> Vec<f64> {
        let mut out = vec![0.0; n_sub * self.n_ghost];
        self.history_terms_into(n_sub, &mut out).unwrap_or(());
        out
    }

    /// Allocation-free [`ThkHistory::history_terms`]: writes h_s into `out` (n_sub × n_ghost).
    /// Sums in ascending lag k for each ghost dof; cost O(L · n_sub · n_ghost · n_boundary).
    pub fn history_terms_into(&self, n_sub: usize, out: &mut [f64]) -> Result<(), BridgeError> {
        check_len("THK history terms", n_sub * self.n_ghost, out.len())?;
        let (ng, nb) = (self.n_ghost, self.n_boundary);
        let block = ng * nb;
        for s in 1..=n_sub {
            let h = &mut out[(s - 1) * ng..s * ng];
            h.iter_mut().for_each(|x| *x = 0.0);
            for k in s..self.lags {
                // u_b^{m0+s−k} = value j = k − s steps before m0 (j < cap = L − 1).
                let j = k - s;
                if j > self.m0 {
                    break; // before step 0: zero
                }
                let slot = (self.head + self.cap - j % self.cap) % self.cap;
                let u = &self.ring[slot * nb..(slot + 1) * nb];
                let e = &self.eff[k * block..(k + 1) * block];
                for (g, hg) in h.iter_mut().enumerate() {
                    *hg += dot(&e[g * nb..(g + 1) * nb], u);
                }
            }
        }
        Ok(())
    }

    /// Appends the boundary fine-scale values of the particle step just run, u_b^{m0+1..=m0+n_sub} (flat
    /// [s−1][boundary dof], length a multiple of n_boundary) [length]. Allocation-free.
    pub fn push(&mut self, values: &[f64]) -> Result<(), BridgeError> {
        let nb = self.n_boundary;
        if values.len() % nb != 0 {
            return Err(BridgeError::LengthMismatch {
                what: "THK boundary history push",
                expected: (values.len() / nb + 1) * nb,
                got: values.len(),
            });
        }
        for v in values.chunks_exact(nb) {
            self.head = (self.head + 1) % self.cap;
            self.ring[self.head * nb..(self.head + 1) * nb].copy_from_slice(v);
            self.m0 += 1;
        }
        Ok(())
    }
}

/// The near-field part of the THK (lags 0..n_sub−1), held by the MD process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NearField {
    /// Number of ghost dofs.
    pub n_ghost: usize,
    /// Number of boundary dofs.
    pub n_boundary: usize,
    /// MD sub-steps per particle step.
    pub n_sub: usize,
    /// E_0..E_{n_sub−1}, blocks n_ghost × n_boundary row-major [dimensionless].
    pub coeffs: Vec<f64>,
}

impl NearField {
    /// Ghost fine-scale displacement at substep s (1..=n_sub) [length]:
    /// u_g^{m0+s} = h_s + Σ_{k=0}^{s−1} E_k u_b^{m0+s−k}.
    /// `current` holds u_b^{m0+1..=m0+s'} for some s' ≥ s (flat [substep][boundary dof]); `history_term` is h_s
    /// (n_ghost values, from the bridge's `history_terms`).
    pub fn ghost(
        &self,
        s: usize,
        current: &[f64],
        history_term: &[f64],
    ) -> Result<Vec<f64>, BridgeError> {
        let mut out = vec![0.0; self.n_ghost];
        self.ghost_into(s, current, history_term, &mut out)?;
        Ok(out)
    }

    /// Allocation-free [`NearField::ghost`].
    pub fn ghost_into(
        &self,
        s: usize,
        current: &[f64],
        history_term: &[f64],
        out: &mut [f64],
    ) -> Result<(), BridgeError> {
        if s == 0 || s > self.n_sub {
            return Err(BridgeError::InvalidParameter {
                name: "substep s",
                value: s as f64,
                reason: "must lie in 1..=n_sub",
            });
        }
        let (ng, nb) = (self.n_ghost, self.n_boundary);
        if current.len() < s * nb {
            return Err(BridgeError::LengthMismatch {
                what: "current-step boundary history",
                expected: s * nb,
                got: current.len(),
            });
        }
        check_len("THK history term", ng, history_term.len())?;
        check_len("ghost output", ng, out.len())?;
        out.copy_from_slice(history_term);
        for k in (0..s).rev() {
            let u = &current[(s - 1 - k) * nb..(s - k) * nb];
            let e = &self.coeffs[k * ng * nb..(k + 1) * ng * nb];
            for (g, o) in out.iter_mut().enumerate() {
                *o += dot(&e[g * nb..(g + 1) * nb], u);
            }
        }
        Ok(())
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y)
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), BridgeError> {
    if expected == got {
        Ok(())
    } else {
        Err(BridgeError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thk::{HalfLattice, KernelForm};

    fn boundary(m: usize, nb: usize) -> Vec<f64> {
        (0..nb)
            .map(|b| (0.37 * m as f64 + b as f64).sin() * (1.0 + 0.01 * m as f64) + 0.1 * b as f64)
            .collect()
    }

    fn check_split(kernel: &ThkKernel, n_sub: usize, steps: usize) -> f64 {
        let nb = kernel.n_boundary;
        let mut full: Vec<f64> = boundary(0, nb);
        let mut hist = ThkHistory::new(kernel, &full).expect("history");
        let direct0 = kernel.convolve_direct(&full).expect("direct");
        let init = hist.initial_ghost();
        let mut worst = init
            .iter()
            .zip(&direct0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let near = hist.near_field(n_sub);
        for n in 0..steps {
            let h = hist.history_terms(n_sub);
            let mut current = Vec::new();
            for s in 1..=n_sub {
                let m = n * n_sub + s;
                current.extend(boundary(m, nb));
                full.extend(boundary(m, nb));
                let g = near
                    .ghost(
                        s,
                        &current,
                        &h[(s - 1) * kernel.n_ghost..s * kernel.n_ghost],
                    )
                    .expect("ghost");
                let d = kernel.convolve_direct(&full).expect("direct");
                for (a, b) in g.iter().zip(&d) {
                    worst = worst.max((a - b).abs());
                }
            }
            hist.push(&current).expect("push");
        }
        worst
    }

    #[test]
    fn history_plus_near_field_equals_direct_convolution() {
        let chain = HalfLattice::chain(1.0, 1.0);
        for form in [KernelForm::Velocity, KernelForm::Displacement] {
            // A displacement kernel must be long to pass the gain check (∫₀^100 θ = 1 − 5e-4).
            let t_c = if form == KernelForm::Velocity {
                10.0
            } else {
                100.0
            };
            let exact = ThkKernel::exact_chain(1.0, 0.05, t_c, form).expect("exact");
            let numeric = ThkKernel::numeric(&chain, 0.05, t_c, form).expect("numeric");
            for k in [&exact, &numeric] {
                // n_sub smaller and larger than the kernel length; run past the kernel length.
                for n_sub in [1, 7, 10, 250] {
                    let err = check_split(k, n_sub, (k.lags() * 13 / 10 / n_sub).max(3));
                    assert!(err < 1e-13, "{form:?} n_sub = {n_sub}: {err:e}");
                }
            }
        }
        // A matrix kernel (2 dofs per layer, range 2 → 4 × 4 blocks).
        let lat = HalfLattice {
            dofs_per_layer: 2,
            components: 1,
            mass: 1.5,
            couplings: vec![
                crate::thk::LayerCoupling {
                    layer_offset: 0,
                    matrix: vec![3.0, -0.5, -0.5, 3.0],
                },
                crate::thk::LayerCoupling {
                    layer_offset: 1,
                    matrix: vec![-1.0, -0.2, -0.1, -1.0],
                },
                crate::thk::LayerCoupling {
                    layer_offset: 2,
                    matrix: vec![-0.1, 0.0, 0.05, -0.1],
                },
            ],
        };
        let k = ThkKernel::numeric(&lat, 0.05, 2.0, KernelForm::Velocity).expect("matrix kernel");
        assert_eq!((k.n_ghost, k.n_boundary), (4, 4));
        let err = check_split(&k, 6, 30);
        assert!(err < 1e-13, "matrix kernel: {err:e}");
        println!("history + near field vs direct convolution: max diff {err:e}");
    }

    #[test]
    fn unstable_kernel_cannot_start_a_history() {
        let k = ThkKernel::exact_chain(1.0, 0.05, 3.0, KernelForm::Displacement).expect("kernel");
        assert!(matches!(
            ThkHistory::new(&k, &[0.0]),
            Err(BridgeError::UnstableKernel { .. })
        ));
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let k = ThkKernel::exact_chain(1.0, 0.05, 1.0, KernelForm::Velocity).expect("kernel");
        assert!(ThkHistory::new(&k, &[0.0, 1.0]).is_err());
        let mut h = ThkHistory::new(&k, &[0.0]).expect("history");
        let near = h.near_field(4);
        assert!(near.ghost(0, &[0.0], &[0.0]).is_err());
        assert!(near.ghost(5, &[0.0; 5], &[0.0]).is_err());
        assert!(near.ghost(3, &[0.0; 2], &[0.0]).is_err());
        assert!(h.history_terms_into(4, &mut [0.0; 3]).is_err());
        assert!(h.push(&[0.0; 4]).is_ok());
        assert_eq!(h.current_step(), 4);
    }
}
