//! Static response of an eliminated half-lattice that is periodic along the interface: the long-time limit
//! S_∞ of the step response, the part of a 2D THK that does not decay in time.
//!
//! The layered half-lattice ([`HalfLattice`], range 1) is translation invariant along the row when its
//! blocks Φ_0, Φ_1 are block circulant over the M sites. A mode u_{j,i} = e^{iqi} ξ_j (q = 2πn/M) turns the
//! static equations of the eliminated layers j ≥ 1,
//!
//!   Φ_1ᵀ u_{j−1} + Φ_0 u_j + Φ_1 u_{j+1} = 0,
//!
//! into the matrix recurrence A ξ_{j−1} + B ξ_j + C ξ_{j+1} = 0 with the c×c Fourier blocks A = Φ_1ᵀ(q),
//! B = Φ_0(q), C = Φ_1(q) (c = components per site). The bounded solution is ξ_j = T(q)^j ξ_0 with T the
//! minimal solvent of A + B T + C T² = 0 (spectral radius < 1), found by cyclic reduction (Bini–Meini,
//! quadratic convergence). At q = 0 a boundary translation translates the whole lattice: T(0) = I.
//!
//! The ghost row (layer 1) responds to a unit static displacement of boundary atom 0 in component d with
//! S_g[c][d] = (1/M) Σ_n e^{i q_n g} T(q_n)[c][d] (real: T(−q) = conj T(q)), and Σ_g S_g = I.

use nalgebra::{Complex, DMatrix};

use super::half_lattice::HalfLattice;
use crate::BridgeError;

type C = Complex<f64>;

/// Largest number of cyclic-reduction sweeps before [`static_response`] gives up.
const MAX_SWEEPS: usize = 200;

fn bad(reason: String) -> BridgeError {
    BridgeError::Invalid {
        what: "static half-lattice response",
        reason,
    }
}

/// Fourier block F(q)[c][d] = Σ_{i'} Φ[(0, c), (i', d)] e^{iqi'} (`transpose`: Φ[(i', d), (0, c)]).
fn fourier_block(phi: &[f64], m: usize, nc: usize, q: f64, transpose: bool) -> DMatrix<C> {
    let n = m * nc;
    DMatrix::from_fn(nc, nc, |c, d| {
        let mut s = C::new(0.0, 0.0);
        for i in 0..m {
            let x = if transpose {
                phi[(i * nc + d) * n + c]
            } else {
                phi[c * n + i * nc + d]
            };
            if x != 0.0 {
                let ph = q * i as f64;
                s += C::new(x * ph.cos(), x * ph.sin());
            }
        }
        s
    })
}

fn norm(a: &DMatrix<C>) -> f64 {
    a.iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// Minimal solvent T of A + B T + C T² = 0 by cyclic reduction; `None` if a pivot block is singular or the
/// iteration does not converge in [`MAX_SWEEPS`] sweeps.
fn minimal_solvent(a: &DMatrix<C>, b: &DMatrix<C>, c: &DMatrix<C>) -> Option<DMatrix<C>> {
    let (mut ak, mut bk, mut ck, mut bh) = (a.clone(), b.clone(), c.clone(), b.clone());
    let scale = norm(b).max(norm(a)).max(norm(c));
    for _ in 0..MAX_SWEEPS {
        if norm(&ak) <= 1e-17 * scale && norm(&ck) <= 1e-17 * scale {
            break;
        }
        let inv = bk.clone().try_inverse()?;
        let ka = &inv * &ak;
        let kc = &inv * &ck;
        let a_next = -(&ak * &ka);
        let c_next = -(&ck * &kc);
        let cka = &ck * &ka;
        bk = &bk - &ak * &kc - &cka;
        bh = &bh - &cka;
        ak = a_next;
        ck = c_next;
    }
    if norm(&ak) > 1e-12 * scale {
        return None;
    }
    let t = -(bh.try_inverse()? * a);
    // Residual of the quadratic, relative to the block scale.
    let res = a + b * &t + c * &t * &t;
    (norm(&res) <= 1e-10 * scale).then_some(t)
}

/// Static ghost-row response S_g (g = 0..M, `nc`×`nc` row-major blocks, flat [g][c][d]) of a range-1
/// half-lattice whose blocks are circulant over M = dofs_per_layer / components sites (module docs).
///
/// Errors: range ≠ 1, blocks not circulant, or a Fourier mode without a decaying static solution (the
/// lattice is not stable at that wavenumber).
pub fn static_response(lattice: &HalfLattice) -> Result<Vec<f64>, BridgeError> {
    let nc = lattice.components;
    let n = lattice.dofs_per_layer;
    if nc == 0 || n == 0 || n % nc != 0 {
        return Err(bad(format!("dofs_per_layer = {n}, components = {nc}")));
    }
    if lattice.range() != 1 || lattice.couplings.iter().any(|c| c.matrix.len() != n * n) {
        return Err(bad(
            "needs nearest-layer couplings only (range 1) with n×n blocks".into(),
        ));
    }
    let m = n / nc;
    let mut phi0 = vec![0.0; n * n];
    let mut phi1 = vec![0.0; n * n];
    for c in &lattice.couplings {
        let target = if c.layer_offset == 0 {
            &mut phi0
        } else {
            &mut phi1
        };
        for (t, x) in target.iter_mut().zip(&c.matrix) {
            *t += x;
        }
    }
    for (name, phi) in [("Φ_0", &phi0), ("Φ_1", &phi1)] {
        for i in 0..m {
            for c in 0..nc {
                for ip in 0..m {
                    for d in 0..nc {
                        let x = phi[(i * nc + c) * n + ip * nc + d];
                        let y = phi[c * n + ((ip + m - i) % m) * nc + d];
                        if (x - y).abs() > 1e-12 * (x.abs() + y.abs()).max(1e-300) {
                            return Err(bad(format!(
                                "{name} is not circulant over the {m} sites (site {i})"
                            )));
                        }
                    }
                }
            }
        }
    }
    let mut t_of_q = Vec::with_capacity(m);
    for k in 0..m {
        let q = 2.0 * std::f64::consts::PI * k as f64 / m as f64;
        if k == 0 {
            t_of_q.push(DMatrix::<C>::identity(nc, nc));
            continue;
        }
        let a = fourier_block(&phi1, m, nc, q, true);
        let b = fourier_block(&phi0, m, nc, q, false);
        let c = fourier_block(&phi1, m, nc, q, false);
        let t = minimal_solvent(&a, &b, &c).ok_or_else(|| {
            bad(format!(
                "no decaying static solution at wavenumber 2π·{k}/{m} (unstable lattice?)"
            ))
        })?;
        t_of_q.push(t);
    }
    let mut s = vec![0.0; m * nc * nc];
    for g in 0..m {
        for c in 0..nc {
            for d in 0..nc {
                let mut x = 0.0;
                for (k, t) in t_of_q.iter().enumerate() {
                    // Phase (k·g mod M) keeps the argument small and exact.
                    let ph = 2.0 * std::f64::consts::PI * ((k * g) % m) as f64 / m as f64;
                    let z = t[(c, d)];
                    x += z.re * ph.cos() - z.im * ph.sin();
                }
                s[(g * nc + c) * nc + d] = x / m as f64;
            }
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thk::{HexLattice, Side};

    /// Real-space oracle: the static problem on N eliminated layers (far end fixed) by block elimination
    /// from the far end, X_j = −(Φ_0 + Φ_1 X_{j+1})⁻¹ Φ_1ᵀ, X_{N+1} = 0; the ghost row is X_1 u_0.
    fn real_space(h: &HalfLattice, layers: usize) -> Vec<f64> {
        let n = h.dofs_per_layer;
        let p0 = nalgebra::DMatrix::from_row_slice(n, n, &h.couplings[0].matrix);
        let p1 = nalgebra::DMatrix::from_row_slice(n, n, &h.couplings[1].matrix);
        let mut x = nalgebra::DMatrix::<f64>::zeros(n, n);
        for _ in 0..layers {
            let lhs = &p0 + &p1 * &x;
            x = -(lhs.try_inverse().expect("invertible") * p1.transpose());
        }
        // Column block of boundary atom 0: ghost dof (g, c), boundary dof (0, d).
        let m = n / 2;
        let mut s = vec![0.0; m * 4];
        for g in 0..m {
            for c in 0..2 {
                for d in 0..2 {
                    s[(g * 2 + c) * 2 + d] = x[(2 * g + c, d)];
                }
            }
        }
        s
    }

    #[test]
    fn fourier_static_response_matches_real_space_elimination() {
        // N fixed layers: the q = 0 mode is linear in depth, T_N(0) = N/(N+1) instead of 1, a correction
        // −I/(M(N+1)) on every S_g; the q ≠ 0 modes converge exponentially in N.
        for (m, kt) in [(6, 0.0), (9, 0.3), (16, 0.1)] {
            let lat = HexLattice {
                k_transverse: kt,
                ..HexLattice::harmonic(1.0, 1.0, 1.0, m)
            };
            for side in [Side::Top, Side::Bottom] {
                let h = lat.half_lattice(side).expect("half lattice");
                let s = static_response(&h).expect("static");
                let layers = 400;
                let r = real_space(&h, layers);
                let corr = 1.0 / (m as f64 * (layers as f64 + 1.0));
                let mut err = 0.0_f64;
                let mut sum = [0.0; 4];
                for g in 0..m {
                    for q in 0..4 {
                        let diag = if q == 0 || q == 3 { corr } else { 0.0 };
                        err = err.max((s[g * 4 + q] - (r[g * 4 + q] + diag)).abs());
                        sum[q] += s[g * 4 + q];
                    }
                }
                println!("M = {m}, k_t = {kt}, {side:?}: |S_Fourier − S_real| = {err:.2e}, Σ_g S_g = {sum:?}");
                assert!(err < 1e-10, "{err}");
                assert!((sum[0] - 1.0).abs() < 1e-12 && (sum[3] - 1.0).abs() < 1e-12);
                assert!(sum[1].abs() < 1e-12 && sum[2].abs() < 1e-12);
            }
        }
    }

    #[test]
    fn non_circulant_or_long_range_lattice_is_refused() {
        let lat = HexLattice::harmonic(1.0, 1.0, 1.0, 4);
        let mut h = lat.half_lattice(Side::Top).expect("half");
        h.couplings[0].matrix[0] += 0.1;
        assert!(matches!(
            static_response(&h),
            Err(BridgeError::Invalid { .. })
        ));
        let mut h = lat.half_lattice(Side::Top).expect("half");
        h.couplings[1].layer_offset = 2;
        assert!(static_response(&h).is_err());
    }
}
