//! Numeric THK kernels: the impulse response of the eliminated half-lattice under velocity Verlet.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::kernel::{positive, truncation, KernelForm, ThkKernel};
use crate::BridgeError;

/// Force-constant block between a layer and the layer `layer_offset` further into the eliminated region.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LayerCoupling {
    /// Layer distance o ≥ 0 (0: within one layer).
    pub layer_offset: usize,
    /// Force-constant block Φ_o = ∂²V/∂u_j∂u_{j+o}, dofs_per_layer × dofs_per_layer row-major
    /// [energy/length²]. Φ_0 must be symmetric.
    pub matrix: Vec<f64>,
}

/// A harmonic half-lattice, layered normal to Γ_md (layers j ≤ 0 are MD atoms, j ≥ 1 are eliminated).
///
/// Equation of motion of layer j: m ü_j = −Φ_0 u_j − Σ_{o≥1} (Φ_o u_{j+o} + Φ_oᵀ u_{j−o}). With range
/// R = max offset, the boundary dofs are layers 0, −1, …, −(R−1) (ordered so) and the ghost dofs layers
/// 1, 2, …, R; ghost layer 1+r corresponds to boundary layer −r for the velocity form's identity map.
/// Each layer holds `dofs_per_layer` dofs laid out `[site][component]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HalfLattice {
    /// Degrees of freedom per layer (sites × components).
    pub dofs_per_layer: usize,
    /// Displacement components per site (1 for the chain).
    pub components: usize,
    /// Atomic mass [mass].
    pub mass: f64,
    /// Force-constant blocks; repeated offsets add up.
    pub couplings: Vec<LayerCoupling>,
}

impl HalfLattice {
    /// Nearest-neighbour chain of masses `mass` and springs `k` [energy/length²]: Φ_0 = 2k, Φ_1 = −k.
    pub fn chain(mass: f64, k: f64) -> Self {
        Self {
            dofs_per_layer: 1,
            components: 1,
            mass,
            couplings: vec![
                LayerCoupling {
                    layer_offset: 0,
                    matrix: vec![2.0 * k],
                },
                LayerCoupling {
                    layer_offset: 1,
                    matrix: vec![-k],
                },
            ],
        }
    }

    /// Range R: the largest layer offset (≥ 1).
    pub fn range(&self) -> usize {
        self.couplings
            .iter()
            .map(|c| c.layer_offset)
            .max()
            .unwrap_or(0)
    }

    fn check(&self) -> Result<(), BridgeError> {
        positive("mass", self.mass)?;
        let n = self.dofs_per_layer;
        let bad = |reason: String| {
            Err(BridgeError::Invalid {
                what: "half lattice",
                reason,
            })
        };
        if n == 0 || self.components == 0 || n % self.components != 0 {
            return bad(format!(
                "dofs_per_layer = {n} with components = {}",
                self.components
            ));
        }
        if self.range() == 0 {
            return bad(
                "no coupling with layer_offset ≥ 1: the boundary does not drive the lattice".into(),
            );
        }
        for c in &self.couplings {
            if c.matrix.len() != n * n {
                return bad(format!(
                    "coupling at offset {} has {} entries, want {}",
                    c.layer_offset,
                    c.matrix.len(),
                    n * n
                ));
            }
            if c.matrix.iter().any(|x| !x.is_finite()) {
                return bad(format!(
                    "coupling at offset {} is not finite",
                    c.layer_offset
                ));
            }
            if c.layer_offset == 0 {
                for i in 0..n {
                    for j in 0..i {
                        let (a, b) = (c.matrix[i * n + j], c.matrix[j * n + i]);
                        if (a - b).abs() > 1e-12 * (a.abs() + b.abs()).max(1e-300) {
                            return bad(format!("on-layer block Φ_0 not symmetric at ({i}, {j})"));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Number of eliminated layers that makes the response exact for K steps: under velocity Verlet a
    /// disturbance advances at most R layers per step, so the fixed far end at layer N_e + 1 cannot act on
    /// the ghost layers before step (2N_e + 2 − R)/R > K. N_e = ⌈R(K+1)/2⌉ + R + 1.
    pub fn eliminated_layers(&self, k_max: usize) -> usize {
        let r = self.range();
        (r * (k_max + 1)).div_ceil(2) + r + 1
    }
}

impl ThkKernel {
    /// Exact discrete kernel of the MD integrator: the response of the ghost layers of `lattice` to the
    /// boundary layers, integrated with velocity Verlet of step `dt` exactly as the MD does it, truncated
    /// at K = round(t_c/δt).
    ///
    /// The eliminated layers 1..=N_e ([`HalfLattice::eliminated_layers`], far end fixed) start at rest; for
    /// each boundary dof b a prescribed history u_b^m drives them:
    /// x^m = x^{m−1} + δt v^{m−1} + ½δt² a^{m−1}; a^m = F(x^m, u_b^m)/m; v^m = v^{m−1} + ½δt(a^{m−1} + a^m),
    /// starting from rest before step 0 (so v^0 = ½δt a^0: the input at step 0 arrives in a running MD).
    /// - displacement form: u_b^m = δ_{m0} (impulse) gives Θ_k = ghost displacement at step k; Θ_0 = 0 since
    ///   positions at step m use forces at m−1 (strictly causal);
    /// - velocity form: u_b^m = 1 for m ≥ 0 (step) gives S_k, and B_k = I − S_k, so the static gain is exactly
    ///   I at any truncation.
    ///
    /// The system is linear and time-invariant from rest, so this is the exact elimination for the first K
    /// steps (to round-off). Boundary dofs run in parallel (rayon); each is independent, so the result does not
    /// depend on the thread count. Cost O(R² K² dofs²).
    pub fn numeric(
        lattice: &HalfLattice,
        dt: f64,
        t_c: f64,
        form: KernelForm,
    ) -> Result<Self, BridgeError> {
        lattice.check()?;
        let k_max = truncation(dt, t_c)?;
        let n = lattice.dofs_per_layer;
        let r = lattice.range();
        let nb = r * n;
        let ne = lattice.eliminated_layers(k_max);
        let columns: Vec<Vec<f64>> = (0..nb)
            .into_par_iter()
            .map(|b| response_column(lattice, dt, k_max, ne, b, form == KernelForm::Velocity))
            .collect();
        let lags = k_max + 1;
        let mut coeffs = vec![0.0; lags * nb * nb];
        for (b, col) in columns.iter().enumerate() {
            for k in 0..lags {
                for g in 0..nb {
                    let s = col[k * nb + g];
                    coeffs[k * nb * nb + g * nb + b] = match form {
                        KernelForm::Displacement => s,
                        KernelForm::Velocity => (if g == b { 1.0 } else { 0.0 }) - s,
                    };
                }
            }
        }
        Ok(Self {
            form,
            dt,
            coeffs,
            n_ghost: nb,
            n_boundary: nb,
            components: lattice.components,
        })
    }
}

/// Ghost displacements (lags × n_ghost) for a unit impulse (`step = false`) or unit step on boundary dof `b`.
pub(super) fn response_column(
    lat: &HalfLattice,
    dt: f64,
    k_max: usize,
    ne: usize,
    b: usize,
    step: bool,
) -> Vec<f64> {
    let n = lat.dofs_per_layer;
    let r = lat.range();
    let nb = r * n;
    // Layer l ∈ [−(R−1), N_e] stored at index l + R − 1; layers > N_e are zero and not stored.
    let off = r - 1;
    let total = ne + r;
    let mut x = vec![0.0; total * n];
    let mut v = vec![0.0; total * n];
    let mut a = vec![0.0; total * n];
    let mut a_new = vec![0.0; total * n];
    // Boundary dof b = (layer index rb, dof i) ↔ lattice layer −rb.
    let (rb, ib) = (b / n, b % n);
    let b_slot = (off - rb) * n + ib;
    let mut out = vec![0.0; (k_max + 1) * nb];
    let inv_m = 1.0 / lat.mass;
    // Sparse rows of every block (nonzero entries in ascending column order): skipping exact zeros leaves
    // each sum bit-identical to the dense loop (x + ±0 = x; +0 + −0 = +0) and makes layers with many sites
    // (2D lattices: within-layer and next-layer blocks are banded circulants) cost O(nonzeros).
    let sparse: Vec<(usize, Vec<Vec<(usize, f64)>>, Vec<Vec<(usize, f64)>>)> = lat
        .couplings
        .iter()
        .map(|c| {
            let phi = &c.matrix;
            let direct = (0..n)
                .map(|p| {
                    (0..n)
                        .filter(|&q| phi[p * n + q] != 0.0)
                        .map(|q| (q, phi[p * n + q]))
                        .collect()
                })
                .collect();
            let transposed = (0..n)
                .map(|p| {
                    (0..n)
                        .filter(|&q| phi[q * n + p] != 0.0)
                        .map(|q| (q, phi[q * n + p]))
                        .collect()
                })
                .collect();
            (c.layer_offset, direct, transposed)
        })
        .collect();
    let forces = |x: &[f64], acc: &mut [f64], active: usize| {
        for j in 1..=active {
            let row = (j + off) * n;
            let acc_j = &mut acc[row..row + n];
            acc_j.iter_mut().for_each(|f| *f = 0.0);
            for (o, direct, transposed) in &sparse {
                let o = *o;
                // −Φ_o u_{j+o}
                if j + o <= ne {
                    let u = &x[(j + o + off) * n..(j + o + off + 1) * n];
                    for (f, entries) in acc_j.iter_mut().zip(direct) {
                        let mut s = 0.0;
                        for &(q, phi) in entries {
                            s += phi * u[q];
                        }
                        *f -= s;
                    }
                }
                // −Φ_oᵀ u_{j−o} (o ≥ 1)
                if o >= 1 {
                    let l = j + off - o; // ≥ 0 since j ≥ 1, o ≤ R
                    let u = &x[l * n..(l + 1) * n];
                    for (f, entries) in acc_j.iter_mut().zip(transposed) {
                        let mut s = 0.0;
                        for &(q, phi) in entries {
                            s += phi * u[q];
                        }
                        *f -= s;
                    }
                }
            }
            acc_j.iter_mut().for_each(|f| *f *= inv_m);
        }
    };
    // Step 0: boundary set, eliminated layers at rest (x = 0), ghost displacement 0. The MD runs through
    // step 0, so the velocity update of step 0 already holds half the kick of a^0:
    // v^0 = v^{−1} + ½δt(a^{−1} + a^0) = ½δt a^0 (this makes the response time-invariant; with v^0 = 0 the
    // kernel would lag by half a step).
    x[b_slot] = 1.0;
    forces(&x, &mut a, ne.min(r));
    for (vp, ap) in v.iter_mut().zip(&a) {
        *vp = 0.5 * dt * ap;
    }
    for m in 1..=k_max {
        // Layers that can have moved by step m: 1..=R·m (light cone).
        let active = ne.min(r * m);
        let half = 0.5 * dt * dt;
        for j in 1..=active {
            let row = (j + off) * n;
            for p in row..row + n {
                x[p] += dt * v[p] + half * a[p];
            }
        }
        x[b_slot] = if step { 1.0 } else { 0.0 };
        let active_f = ne.min(r * (m + 1));
        forces(&x, &mut a_new, active_f);
        for j in 1..=active_f {
            let row = (j + off) * n;
            for p in row..row + n {
                v[p] += 0.5 * dt * (a[p] + a_new[p]);
            }
        }
        std::mem::swap(&mut a, &mut a_new);
        for g in 0..nb {
            let (rg, ig) = (g / n, g % n);
            out[m * nb + g] = x[(1 + rg + off) * n + ig];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numeric_chain_kernel_matches_exact_kernel() {
        let dt = 0.05;
        let lat = HalfLattice::chain(1.0, 1.0);
        let num = ThkKernel::numeric(&lat, dt, 20.0, KernelForm::Velocity).expect("numeric");
        let exact = ThkKernel::exact_chain(1.0, dt, 20.0, KernelForm::Velocity).expect("exact");
        assert_eq!(num.lags(), exact.lags());
        let err = num
            .coeffs
            .iter()
            .zip(&exact.coeffs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let err1 = num.coeffs[1..]
            .iter()
            .zip(&exact.coeffs[1..])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "max |B_k^num − B_k^exact| (δt = 0.05, t ≤ 20) = {err:.3e} (lag 0: B_0^num = 1, B_0^exact = {}); \
             over k ≥ 1: {err1:.3e}",
            exact.coeffs[0]
        );
        assert!(err < 1e-3, "{err}");
        assert!(err1 < 1e-3, "{err1}");
        assert_eq!(num.coeffs[0], 1.0);

        let num_d = ThkKernel::numeric(&lat, dt, 20.0, KernelForm::Displacement).expect("numeric");
        let exact_d =
            ThkKernel::exact_chain(1.0, dt, 20.0, KernelForm::Displacement).expect("exact");
        let err_d = num_d
            .coeffs
            .iter()
            .zip(&exact_d.coeffs)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "max |Θ_k^num − Θ_k^exact| = {err_d:.3e} (Θ_k ≈ δt θ ≤ {:.3e})",
            exact_d.coeffs.iter().fold(0.0_f64, |m, c| m.max(*c))
        );
        assert_eq!(num_d.coeffs[0], 0.0);
        assert!(err_d < 1e-4, "{err_d}");
        // Step response = cumulative impulse response.
        let mut s = 0.0;
        for k in 0..num.lags() {
            s += num_d.coeffs[k];
            assert!((1.0 - num.coeffs[k] - s).abs() < 1e-12);
        }
    }

    #[test]
    fn far_end_does_not_matter() {
        // More eliminated layers than the light-cone bound change nothing: the kernel is exact for K steps.
        let lat = HalfLattice::chain(1.0, 1.0);
        let k = ThkKernel::numeric(&lat, 0.1, 10.0, KernelForm::Displacement).expect("numeric");
        let k_max = k.lags() - 1;
        let ne = lat.eliminated_layers(k_max);
        let long = response_column(&lat, 0.1, k_max, 3 * ne, 0, false);
        // 3 layers: the physical echo (speed 1) is back at t ≈ 6 < t_c.
        let short = response_column(&lat, 0.1, k_max, 3, 0, false);
        assert_eq!(long, k.coeffs);
        assert!(
            short.iter().zip(&k.coeffs).any(|(a, b)| a != b),
            "a short lattice reflects"
        );
    }

    #[test]
    fn two_dof_layers_decouple_like_two_chains() {
        // Two independent chains in one layer (k = 1 and k = 4): blocks are diagonal and match each chain.
        let lat = HalfLattice {
            dofs_per_layer: 2,
            components: 1,
            mass: 1.0,
            couplings: vec![
                LayerCoupling {
                    layer_offset: 0,
                    matrix: vec![2.0, 0.0, 0.0, 8.0],
                },
                LayerCoupling {
                    layer_offset: 1,
                    matrix: vec![-1.0, 0.0, 0.0, -4.0],
                },
            ],
        };
        let k2 = ThkKernel::numeric(&lat, 0.02, 2.0, KernelForm::Velocity).expect("2 dof");
        let c1 = ThkKernel::numeric(
            &HalfLattice::chain(1.0, 1.0),
            0.02,
            2.0,
            KernelForm::Velocity,
        )
        .expect("c1");
        let c4 = ThkKernel::numeric(
            &HalfLattice::chain(1.0, 4.0),
            0.02,
            2.0,
            KernelForm::Velocity,
        )
        .expect("c4");
        for k in 0..k2.lags() {
            let b = k2.block(k);
            assert_eq!(b[0], c1.coeffs[k]);
            assert_eq!(b[3], c4.coeffs[k]);
            assert_eq!(b[1], 0.0);
            assert_eq!(b[2], 0.0);
        }
        k2.validate().expect("valid");
    }

    #[test]
    fn bad_lattice_is_refused() {
        let mut lat = HalfLattice::chain(1.0, 1.0);
        lat.couplings.pop();
        assert!(matches!(
            ThkKernel::numeric(&lat, 0.05, 1.0, KernelForm::Velocity),
            Err(BridgeError::Invalid { .. })
        ));
        let lat = HalfLattice::chain(-1.0, 1.0);
        assert!(matches!(
            ThkKernel::numeric(&lat, 0.05, 1.0, KernelForm::Velocity),
            Err(BridgeError::InvalidParameter { name: "mass", .. })
        ));
    }
}

#[cfg(test)]
mod determinism {
    use super::*;

    #[test]
    fn numeric_kernel_is_bit_identical_for_any_thread_count() {
        let lat = HalfLattice {
            dofs_per_layer: 3,
            components: 1,
            mass: 1.0,
            couplings: vec![
                LayerCoupling {
                    layer_offset: 0,
                    matrix: vec![3.0, -0.4, 0.0, -0.4, 3.0, -0.4, 0.0, -0.4, 3.0],
                },
                LayerCoupling {
                    layer_offset: 1,
                    matrix: vec![-1.0, -0.1, 0.0, -0.1, -1.0, -0.1, 0.0, -0.1, -1.0],
                },
            ],
        };
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool")
                .install(|| {
                    ThkKernel::numeric(&lat, 0.05, 3.0, KernelForm::Velocity).expect("kernel")
                })
        };
        let one = run(1);
        let two = run(2);
        assert_eq!(one.coeffs.len(), 61 * 9);
        assert!(one
            .coeffs
            .iter()
            .zip(&two.coeffs)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
