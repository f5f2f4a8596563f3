//! The kernel description [`ThkKernel`] and the exact harmonic-chain kernels.

use serde::{Deserialize, Serialize};

use crate::bessel::{chain_beta, chain_theta};
use crate::BridgeError;

/// Largest tolerated |static gain − 1| of a displacement-form kernel.
pub const GAIN_TOLERANCE: f64 = 1e-3;

/// Which convolution the coefficients feed (module docs of [`crate::thk`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum KernelForm {
    /// u_g^m = u_b^m − Σ_k B_k (u_b^{m−k} − u_b^{m−k−1}); static gain 1 at any truncation.
    Velocity,
    /// u_g^m = Σ_k Θ_k u_b^{m−k}; unstable when truncated early (∫₀³θ = 1.09 for the chain).
    Displacement,
}

/// A discrete time-history kernel, truncated at K = `lags() − 1` MD steps.
///
/// Dof layout: boundary dofs and ghost dofs are each `[site][component]` with `components` numbers per site.
/// The velocity form requires `n_ghost == n_boundary` and maps ghost dof i to boundary dof i (a rigid
/// translation of the boundary moves the ghosts rigidly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThkKernel {
    /// Which convolution the coefficients belong to.
    pub form: KernelForm,
    /// MD time step δt [scene time unit].
    pub dt: f64,
    /// Coefficients per lag k = 0..=K, each an n_ghost × n_boundary row-major block [dimensionless]:
    /// B_k (velocity form) or Θ_k (displacement form).
    pub coeffs: Vec<f64>,
    /// Number of ghost dofs (rows).
    pub n_ghost: usize,
    /// Number of boundary dofs (columns).
    pub n_boundary: usize,
    /// Displacement components per site (1 for the chain, 2 or 3 for lattices) — used by the gain check.
    pub components: usize,
}

impl ThkKernel {
    /// Exact kernel of the semi-infinite nearest-neighbour harmonic chain (ω = √(k/m) [1/time]), sampled
    /// for the MD step `dt` and truncated at `t_c` (K = round(t_c/δt) lags after lag 0).
    ///
    /// Time is scaled t' = ω t, so the kernels are θ(t') = 2J₂(2t')/t' and β̃(t') = J₁(2t')/t'
    /// ([`crate::bessel`]). Discretisation:
    /// - velocity form: B_k = ½(β̃(kω δt) + β̃((k+1)ω δt)), the trapezoid mean of β̃ over the MD interval
    ///   [(m−k−1)δt, (m−k)δt] on which u̇_b = (u_b^{m−k} − u_b^{m−k−1})/δt is constant. Lag 0 therefore uses
    ///   u_b^m, the position of the same MD step (available before forces are computed).
    /// - displacement form: Θ_k = w_k ω δt θ(kω δt), trapezoid weights w_0 = w_K = ½, w_k = 1 otherwise
    ///   (θ(0) = 0, so only the end weight at K matters).
    ///
    /// These are continuous-time kernels; the exact discrete kernel of the MD integrator is
    /// [`ThkKernel::numeric`]. Errors: non-positive or non-finite `omega`, `dt`, `t_c`, or t_c < δt.
    pub fn exact_chain(
        omega: f64,
        dt: f64,
        t_c: f64,
        form: KernelForm,
    ) -> Result<Self, BridgeError> {
        positive("omega", omega)?;
        let k_max = truncation(dt, t_c)?;
        let h = omega * dt;
        let coeffs = match form {
            KernelForm::Velocity => {
                let beta: Vec<f64> = (0..=k_max + 1).map(|k| chain_beta(k as f64 * h)).collect();
                beta.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
            }
            KernelForm::Displacement => (0..=k_max)
                .map(|k| {
                    let w = if k == 0 || k == k_max { 0.5 } else { 1.0 };
                    w * h * chain_theta(k as f64 * h)
                })
                .collect(),
        };
        Ok(Self {
            form,
            dt,
            coeffs,
            n_ghost: 1,
            n_boundary: 1,
            components: 1,
        })
    }

    /// Number of lags K + 1.
    pub fn lags(&self) -> usize {
        self.coeffs
            .len()
            .checked_div(self.n_ghost * self.n_boundary)
            .unwrap_or(0)
    }

    /// Truncation time t_c = K δt [scene time unit].
    pub fn t_c(&self) -> f64 {
        self.lags().saturating_sub(1) as f64 * self.dt
    }

    /// Coefficient block of lag k (n_ghost × n_boundary, row-major); empty when k > K.
    pub fn block(&self, k: usize) -> &[f64] {
        let b = self.n_ghost * self.n_boundary;
        self.coeffs.get(k * b..(k + 1) * b).unwrap_or(&[])
    }

    /// Static gain G (n_ghost × n_boundary): the ghost response to a boundary displacement held constant for
    /// ever. Displacement form: G = Σ_{k=0}^{K} Θ_k. Velocity form: G = I by construction (all differences
    /// vanish), so it holds at any truncation.
    pub fn static_gain(&self) -> Vec<f64> {
        let b = self.n_ghost * self.n_boundary;
        let mut g = vec![0.0; b];
        match self.form {
            KernelForm::Displacement => {
                for k in 0..self.lags() {
                    for (gi, c) in g.iter_mut().zip(self.block(k)) {
                        *gi += c;
                    }
                }
            }
            KernelForm::Velocity => {
                for i in 0..self.n_ghost.min(self.n_boundary) {
                    g[i * self.n_boundary + i] = 1.0;
                }
            }
        }
        g
    }

    /// Gain that is farthest from the rigid-translation value: for ghost dof i (component c) and each
    /// component c', Σ_{boundary dofs b of component c'} G_ib should be δ_cc'. Returns the worst such sum,
    /// offset so that 1 means "exact" (i.e. returns 1 + worst deviation with its sign). For the chain this
    /// is simply Σ_k Θ_k.
    pub fn rigid_gain(&self) -> f64 {
        let g = self.static_gain();
        let nc = self.components.max(1);
        let mut worst = 1.0_f64;
        for i in 0..self.n_ghost {
            for c in 0..nc {
                let want = if i % nc == c { 1.0 } else { 0.0 };
                let s: f64 = (c..self.n_boundary)
                    .step_by(nc)
                    .map(|b| g[i * self.n_boundary + b])
                    .sum();
                if (s - want).abs() > (worst - 1.0).abs() || s.is_nan() {
                    worst = 1.0 + (s - want);
                }
            }
        }
        worst
    }

    /// Checks shapes and finiteness, and refuses a displacement-form kernel whose rigid static gain
    /// ([`ThkKernel::rigid_gain`]) differs from 1 by more than [`GAIN_TOLERANCE`]
    /// ([`BridgeError::UnstableKernel`]): such a boundary pumps energy or drifts.
    pub fn validate(&self) -> Result<(), BridgeError> {
        positive("dt", self.dt)?;
        let b = self.n_ghost * self.n_boundary;
        if b == 0 || self.coeffs.is_empty() || self.coeffs.len() % b != 0 {
            return Err(BridgeError::Invalid {
                what: "THK kernel",
                reason: format!(
                    "{} coefficients do not form blocks of {} × {}",
                    self.coeffs.len(),
                    self.n_ghost,
                    self.n_boundary
                ),
            });
        }
        if self.components == 0
            || self.n_boundary % self.components != 0
            || self.n_ghost % self.components != 0
        {
            return Err(BridgeError::Invalid {
                what: "THK kernel",
                reason: format!(
                    "components = {} does not divide the dof counts",
                    self.components
                ),
            });
        }
        if self.form == KernelForm::Velocity && self.n_ghost != self.n_boundary {
            return Err(BridgeError::Invalid {
                what: "THK kernel",
                reason: "velocity form needs n_ghost == n_boundary".into(),
            });
        }
        if let Some(bad) = self.coeffs.iter().position(|c| !c.is_finite()) {
            return Err(BridgeError::Invalid {
                what: "THK kernel",
                reason: format!("coefficient {bad} is not finite"),
            });
        }
        if self.form == KernelForm::Displacement {
            let gain = self.rigid_gain();
            if (gain - 1.0).abs() > GAIN_TOLERANCE {
                return Err(BridgeError::UnstableKernel {
                    t_c: self.t_c(),
                    gain,
                });
            }
        }
        Ok(())
    }

    /// The same convolution written as a displacement kernel E_k, k = 0..L−1 (L = K+1 for the displacement
    /// form, L = K+2 for the velocity form), u_g^m = Σ_k E_k u_b^{m−k}. Velocity form, from summation by parts:
    /// E_0 = I − B_0, E_k = B_{k−1} − B_k (1 ≤ k ≤ K), E_{K+1} = B_K; Σ E_k = I exactly in exact arithmetic.
    pub fn effective_displacement(&self) -> Vec<f64> {
        match self.form {
            KernelForm::Displacement => self.coeffs.clone(),
            KernelForm::Velocity => {
                let b = self.n_ghost * self.n_boundary;
                let lags = self.lags();
                let mut e = vec![0.0; (lags + 1) * b];
                for k in 0..=lags {
                    let blk = &mut e[k * b..(k + 1) * b];
                    if k < lags {
                        for (x, c) in blk.iter_mut().zip(self.block(k)) {
                            *x -= c;
                        }
                    }
                    if k == 0 {
                        for i in 0..self.n_ghost {
                            blk[i * self.n_boundary + i] += 1.0;
                        }
                    } else {
                        for (x, c) in blk.iter_mut().zip(self.block(k - 1)) {
                            *x += c;
                        }
                    }
                }
                e
            }
        }
    }

    /// Reference (oracle) evaluation of u_g^m straight from the definition in the module docs, given the full
    /// history `history` = u_b^0..=u_b^m (flat, (m+1) × n_boundary). Cost O(K); allocates; for tests.
    pub fn convolve_direct(&self, history: &[f64]) -> Result<Vec<f64>, BridgeError> {
        let nb = self.n_boundary;
        if nb == 0 || history.is_empty() || history.len() % nb != 0 {
            return Err(BridgeError::LengthMismatch {
                what: "THK history",
                expected: nb * (history.len() / nb.max(1)).max(1),
                got: history.len(),
            });
        }
        let m = history.len() / nb - 1;
        let at = |j: isize, b: usize| {
            if j < 0 {
                0.0
            } else {
                history[j as usize * nb + b]
            }
        };
        let mut out = vec![0.0; self.n_ghost];
        if self.form == KernelForm::Velocity {
            out.copy_from_slice(&history[m * nb..m * nb + self.n_ghost.min(nb)]);
        }
        for k in 0..self.lags().min(m + 1) {
            let blk = self.block(k);
            let j = (m - k) as isize;
            for (i, o) in out.iter_mut().enumerate() {
                for b in 0..nb {
                    let c = blk[i * nb + b];
                    match self.form {
                        KernelForm::Displacement => *o += c * at(j, b),
                        KernelForm::Velocity => *o -= c * (at(j, b) - at(j - 1, b)),
                    }
                }
            }
        }
        Ok(out)
    }
}

/// Checks that a parameter is finite and > 0.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<(), BridgeError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(BridgeError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// K = round(t_c/δt) ≥ 1, with parameter checks.
pub(crate) fn truncation(dt: f64, t_c: f64) -> Result<usize, BridgeError> {
    positive("dt", dt)?;
    positive("t_c", t_c)?;
    let k = (t_c / dt).round();
    if !(1.0..=1e8).contains(&k) {
        return Err(BridgeError::InvalidParameter {
            name: "t_c",
            value: t_c,
            reason: "t_c/dt must lie between 1 and 1e8 MD steps",
        });
    }
    Ok(k as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displacement_kernel_truncated_at_three_is_refused() {
        let k = ThkKernel::exact_chain(1.0, 0.05, 3.0, KernelForm::Displacement).expect("kernel");
        let err = k.validate().expect_err("must refuse");
        match err {
            BridgeError::UnstableKernel { t_c, gain } => {
                println!("refused: {err}");
                assert!((t_c - 3.0).abs() < 1e-12);
                assert!((gain - 1.092).abs() < 2e-3, "gain {gain}");
            }
            other => panic!("wrong error {other:?}"),
        }
        assert!(!err.to_string().contains('\n'));
        assert!(err.to_string().contains("velocity form"));
        // The velocity form with the same truncation is accepted.
        let v = ThkKernel::exact_chain(1.0, 0.05, 3.0, KernelForm::Velocity).expect("kernel");
        v.validate().expect("velocity form is stable");
        // A long displacement kernel is accepted (gain 1 − β̃(200) ≈ 1 − 4e-5).
        let long =
            ThkKernel::exact_chain(1.0, 0.05, 200.0, KernelForm::Displacement).expect("kernel");
        long.validate().expect("long kernel accepted");
    }

    #[test]
    fn bad_parameters_are_typed_errors() {
        assert!(matches!(
            ThkKernel::exact_chain(0.0, 0.05, 3.0, KernelForm::Velocity),
            Err(BridgeError::InvalidParameter { name: "omega", .. })
        ));
        assert!(matches!(
            ThkKernel::exact_chain(1.0, f64::NAN, 3.0, KernelForm::Velocity),
            Err(BridgeError::InvalidParameter { name: "dt", .. })
        ));
        assert!(matches!(
            ThkKernel::exact_chain(1.0, 0.05, 0.01, KernelForm::Velocity),
            Err(BridgeError::InvalidParameter { name: "t_c", .. })
        ));
    }

    #[test]
    fn effective_form_equals_velocity_form() {
        let k = ThkKernel::exact_chain(1.3, 0.05, 2.0, KernelForm::Velocity).expect("kernel");
        let e = k.effective_displacement();
        assert_eq!(e.len(), k.lags() + 1);
        assert!((e.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        let hist: Vec<f64> = (0..100).map(|m| (0.1 * m as f64).sin() + 0.2).collect();
        for m in [0usize, 5, 40, 41, 99] {
            let direct = k.convolve_direct(&hist[..=m]).expect("conv")[0];
            let eff: f64 = (0..e.len().min(m + 1)).map(|j| e[j] * hist[m - j]).sum();
            assert!((direct - eff).abs() < 1e-14, "m = {m}: {direct} vs {eff}");
        }
    }
}
