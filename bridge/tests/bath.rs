//! The random term of the generalized Langevin THK boundary ([`PhononBath`], issue 11): its equal-time
//! statistics against the closed forms, the discrete fluctuation–dissipation relation with the kernel the
//! boundary uses, a harmonic chain (and a hex strip) kept at T by THK + R, determinism and resume, and the
//! refused parameters.
//!
//! Sampling errors are batch means (blocks much longer than the correlation time); every statistical
//! assertion is at 4–5 standard errors, with fixed seeds (deterministic outcomes).

mod common {
    pub mod hex_strip;
}

use bridge::thk::{
    clamped_covariance, stream_seed, BathConfig, BathState, HalfLattice, HexLattice, KernelForm,
    NormalRng, PhononBath, Side, ThkFourier2d, ThkHistory, ThkKernel, ThkKernel2d,
};
use bridge::BridgeError;

/// Mean and standard error of the mean from `blocks` batch means of `x`.
fn batch_mean(x: &[f64], blocks: usize) -> (f64, f64) {
    let len = x.len() / blocks;
    let means: Vec<f64> = (0..blocks)
        .map(|b| x[b * len..(b + 1) * len].iter().sum::<f64>() / len as f64)
        .collect();
    let m = means.iter().sum::<f64>() / blocks as f64;
    let var = means.iter().map(|b| (b - m).powi(2)).sum::<f64>() / (blocks - 1) as f64;
    (m, (var / blocks as f64).sqrt())
}

// ---------------------------------------------------------------------------------------------------------
// Equal-time statistics.

/// Chain k = 1.7, m = 0.6 (ω₀ = 1.68), k_BT = 0.35, δt = 0.03: ⟨R_g²⟩ = k_BT g/k for the layer g steps from
/// the clamp (bond stretches of a clamped, free-ended chain are independent, each ⟨e²⟩ = k_BT/k, and
/// R_g = Σ_{l≤g} e_l), shifted by the Verlet shadow term k_BT δt²/4m; ⟨Ṙ²⟩ = k_BT/m.
#[test]
fn chain_equal_time_statistics_match_the_closed_form() {
    let (k, m, kt, dt) = (1.7, 0.6, 0.35, 0.03);
    let lat = HalfLattice::chain(m, k);
    let mut bath = PhononBath::new(&lat, &BathConfig::new(kt, dt, 12.0, 2024)).expect("bath");
    let exact = bath.exact_covariance().expect("covariance")[0];
    let shadow = kt * dt * dt / (4.0 * m);
    let closed = kt / k;
    println!(
        "chain: N_h = {}, N_a = {}; exact discrete ⟨R²⟩ = {exact:.8} = k_BT/k·(1 + {:.3e}), \
         k_BT/k + k_BT δt²/4m = {:.8}",
        bath.layers(),
        bath.absorber_layers(),
        exact / closed - 1.0,
        closed + shadow
    );
    // Next order: k_BT (δt²/4m)² 2k (the (I − δt²Φ/4m)⁻¹ series, [Φ]_11 = 2k).
    let second = kt * (dt * dt / (4.0 * m)).powi(2) * 2.0 * k;
    assert!(
        (exact - closed - shadow - second).abs() < 0.1 * second,
        "{exact} vs {}",
        closed + shadow + second
    );
    let steps = 2_000_000;
    let layers = 4;
    let mut x2: Vec<Vec<f64>> = (0..layers).map(|_| Vec::with_capacity(steps)).collect();
    let mut v2 = Vec::with_capacity(steps);
    for _ in 0..steps {
        bath.step();
        for (g, s) in x2.iter_mut().enumerate() {
            s.push(bath.displacements()[g].powi(2));
        }
        v2.push(bath.current_velocity()[0].powi(2));
    }
    for (g, s) in x2.iter().enumerate() {
        let (mean, se) = batch_mean(s, 100);
        let want = kt * (g + 1) as f64 / k;
        println!(
            "  ⟨R_{}²⟩ = {mean:.6} ± {se:.6}, closed form k_BT·g/k = {want:.6} (+ shadow {shadow:.2e}): \
             ratio {:.4} ± {:.4}",
            g + 1,
            mean / want,
            se / want
        );
        assert!((mean - want - shadow).abs() < 4.0 * se, "layer {}", g + 1);
    }
    let (mean, se) = batch_mean(&v2, 100);
    println!(
        "  ⟨Ṙ²⟩ = {mean:.6} ± {se:.6}, k_BT/m = {:.6}: ratio {:.4} ± {:.4}",
        kt / m,
        mean * m / kt,
        se * m / kt
    );
    assert!((mean - kt / m).abs() < 4.0 * se);
}

/// The test lattice of `tests/common/hex_strip.rs` with M atoms per row.
fn hex(m: usize) -> HexLattice {
    HexLattice {
        k_transverse: 0.1,
        ..HexLattice::harmonic(1.0, 1.0, 1.0, m)
    }
}

/// Hex half-lattice (M = 12, k = m = 1, k_t = 0.1, δt = 0.2): the ghost row's covariance per offset j and
/// component pair against the bath's own exact value k_BT(Φ̃⁻¹)_gg and the continuum closed form
/// k_BT(Φ⁻¹)_gg of the semi-infinite clamped half-lattice (1000 free-ended layers).
#[test]
fn hex_equal_time_statistics_match_the_closed_form() {
    let m = 12;
    let n = 2 * m;
    let (kt, dt) = (0.02, 0.2);
    let lat = hex(m).half_lattice(Side::Top).expect("half lattice");
    let mut bath = PhononBath::new(&lat, &BathConfig::new(kt, dt, 8.0, 7)).expect("bath");
    let exact = bath.exact_covariance().expect("exact");
    let closed = clamped_covariance(&lat, kt, 0.0, 1000).expect("closed form");
    let steps = 200_000;
    let offsets = [0usize, 1, 2, m / 2];
    // samples[j][c·2+d]: per step, the row average of R_{i,c} R_{i+j,d}.
    let mut samples: Vec<Vec<Vec<f64>>> = (0..offsets.len())
        .map(|_| (0..4).map(|_| Vec::with_capacity(steps)).collect())
        .collect();
    for _ in 0..steps {
        bath.step();
        let r = bath.current();
        for (oi, &j) in offsets.iter().enumerate() {
            for c in 0..2 {
                for d in 0..2 {
                    let s: f64 = (0..m)
                        .map(|i| r[2 * i + c] * r[2 * ((i + j) % m) + d])
                        .sum::<f64>()
                        / m as f64;
                    samples[oi][2 * c + d].push(s);
                }
            }
        }
    }
    let mut worst_shadow: f64 = 0.0;
    for (oi, &j) in offsets.iter().enumerate() {
        for c in 0..2 {
            for d in 0..2 {
                let (mean, se) = batch_mean(&samples[oi][2 * c + d], 100);
                let avg = |a: &[f64]| -> f64 {
                    (0..m)
                        .map(|i| a[(2 * i + c) * n + 2 * ((i + j) % m) + d])
                        .sum::<f64>()
                        / m as f64
                };
                let (ex, cl) = (avg(&exact), avg(&closed));
                println!(
                    "  offset {j}, ({c},{d}): sampled {mean:+.6e} ± {se:.1e}, exact discrete {ex:+.6e}, \
                     continuum closed form {cl:+.6e}"
                );
                assert!((mean - ex).abs() < 4.0 * se, "offset {j} ({c},{d})");
                if j == 0 && c == d {
                    worst_shadow = worst_shadow.max((ex / cl - 1.0).abs());
                }
            }
        }
    }
    // The shadow term (δt²/4)ΦM⁻¹Φ raises the variance by at most (ω_max δt)²/4 relative (ω_max² ≤ 9k/m
    // + 3k_t/m here), by ~ the mean of that over the ghost's spectrum in practice.
    let bound = (9.0 + 0.3) * dt * dt / 4.0;
    println!("  diagonal: exact discrete / continuum closed form − 1 = {worst_shadow:.3e} (bound {bound:.3e})");
    assert!(worst_shadow < bound);
}

// ---------------------------------------------------------------------------------------------------------
// Fluctuation–dissipation in time.

/// The discrete FDT of velocity Verlet for the chain: ½(C_n + C_{n+1})·k = k_BT B_n with C_n = ⟨R^{m+n}R^m⟩
/// and B_n = 1 − S_n the velocity-form kernel of `ThkKernel::numeric` (S the step response of the clamped
/// lattice; equivalently ½(C_{n−1} − C_{n+1})·k = k_BT Θ_n for the displacement form). Exact for n ≤ K
/// from the bath's own exact correlation; beyond K it is the finite reservoir's (reported).
#[test]
fn chain_fdt_is_exact_up_to_t_c() {
    let (k, m, kt, dt, t_c) = (1.7, 0.6, 0.35, 0.03, 12.0);
    let lat = HalfLattice::chain(m, k);
    let bath = PhononBath::new(&lat, &BathConfig::new(kt, dt, t_c, 1)).expect("bath");
    let kernel = ThkKernel::numeric(&lat, dt, t_c, KernelForm::Velocity).expect("kernel");
    let disp = ThkKernel::numeric(&lat, dt, t_c, KernelForm::Displacement).expect("kernel");
    let kk = kernel.lags() - 1;
    let c = bath.exact_correlation(3 * kk, &[0]).expect("correlation");
    let mut worst: f64 = 0.0;
    let mut worst_theta: f64 = 0.0;
    for n in 0..=kk {
        let lhs = 0.5 * (c[n] + c[n + 1]) * k;
        worst = worst.max((lhs - kt * kernel.coeffs[n]).abs());
        if n >= 1 {
            let lhs = 0.5 * (c[n - 1] - c[n + 1]) * k;
            worst_theta = worst_theta.max((lhs - kt * disp.coeffs[n]).abs());
        }
    }
    // The continuous-time kernel (the coupled run's default) differs by O(δt²).
    let exact =
        ThkKernel::exact_chain((k / m).sqrt(), dt, t_c, KernelForm::Velocity).expect("exact");
    let cont = (0..=kk)
        .map(|n| (0.5 * (c[n] + c[n + 1]) * k / kt - exact.coeffs[n]).abs())
        .fold(0.0, f64::max);
    let tail = (kk + 1..3 * kk)
        .map(|n| (0.5 * (c[n] + c[n + 1]) * k / kt).abs())
        .fold(0.0, f64::max);
    println!(
        "chain FDT, n ≤ K = {kk}: max |½(C_n + C_n+1)k − k_BT B_n| = {:.2e} k_BT, \
         |½(C_n−1 − C_n+1)k − k_BT Θ_n| = {:.2e} k_BT; vs exact_chain B_n: {cont:.2e}; \
         beyond K (kernel 0): max |½(C_n + C_n+1)k/k_BT| = {tail:.2e}",
        worst / kt,
        worst_theta / kt
    );
    assert!(worst < 1e-10 * kt, "{worst:e}");
    assert!(worst_theta < 1e-10 * kt, "{worst_theta:e}");
    assert!(cont < 2e-3, "{cont:e}");
}

/// The same relation sampled from the generated sequence, to its sampling error (batch means), and the
/// power check: without the half-step average (C_n·k against k_BT B_n) the same data fail.
#[test]
fn chain_fdt_holds_for_the_sampled_sequence() {
    let (k, m, kt, dt, t_c) = (1.0, 1.0, 0.5, 0.1, 6.0);
    let lat = HalfLattice::chain(m, k);
    let mut bath = PhononBath::new(&lat, &BathConfig::new(kt, dt, t_c, 99)).expect("bath");
    let kernel = ThkKernel::numeric(&lat, dt, t_c, KernelForm::Velocity).expect("kernel");
    let kk = kernel.lags() - 1;
    let (blocks, per) = (40, 100_000);
    let mut r: Vec<f64> = Vec::with_capacity(blocks * per + kk + 2);
    for _ in 0..blocks * per + kk + 2 {
        bath.step();
        r.push(bath.current()[0]);
    }
    // Per block: Ĉ_n = mean over t in the block of R^{t+n} R^t.
    let mut est = vec![vec![0.0; kk + 2]; blocks];
    for (b, e) in est.iter_mut().enumerate() {
        for (n, en) in e.iter_mut().enumerate() {
            let s: f64 = (b * per..(b + 1) * per).map(|t| r[t + n] * r[t]).sum();
            *en = s / per as f64;
        }
    }
    let stat = |f: &dyn Fn(&[f64], usize) -> f64, want: &dyn Fn(usize) -> f64| -> (f64, f64) {
        let (mut zmax, mut z2) = (0.0_f64, 0.0);
        for n in 0..=kk {
            let vals: Vec<f64> = est.iter().map(|e| f(e, n)).collect();
            let (mean, se) = batch_mean(&vals, blocks);
            let z = (mean - want(n)) / se;
            zmax = zmax.max(z.abs());
            z2 += z * z;
        }
        (zmax, (z2 / (kk + 1) as f64).sqrt())
    };
    let (zmax, zrms) = stat(&|e, n| 0.5 * (e[n] + e[n + 1]) * k, &|n| {
        kt * kernel.coeffs[n]
    });
    let (zmax_wrong, _) = stat(&|e, n| e[n] * k, &|n| kt * kernel.coeffs[n]);
    println!(
        "sampled FDT, {} steps, lags 0..={kk}: max |z| = {zmax:.2}, rms z = {zrms:.2} \
         (without the half-step average: max |z| = {zmax_wrong:.1})",
        blocks * per
    );
    assert!(zmax < 5.0 && zrms < 1.6, "{zmax} {zrms}");
    assert!(zmax_wrong > 5.0, "{zmax_wrong}");
}

/// The hex half-lattice (M = 8, δt = 0.2, t_c = 8): ½(C_n + C_{n+1})(−Φ_bg)ᵀ = k_BT D_n with D_n the
/// dynamic part of the static-split kernel (`ThkKernel2d::numeric_split`, all offsets), exact for n ≤ K.
#[test]
fn hex_fdt_matches_the_static_split_kernel() {
    let m = 8;
    let n = 2 * m;
    let (kt, dt, t_c) = (0.02, 0.2, 8.0);
    let lattice = hex(m);
    for side in [Side::Bottom, Side::Top] {
        let lat = lattice.half_lattice(side).expect("half lattice");
        let bath = PhononBath::new(&lat, &BathConfig::new(kt, dt, t_c, 3)).expect("bath");
        let kernel = ThkKernel2d::numeric_split(&lattice, side, dt, t_c).expect("kernel");
        let kk = kernel.lags() - 1;
        // Columns x, y of ghost atom 0; the rest by translation along the row.
        let c0 = bath
            .exact_correlation(kk + 1, &[0, 1])
            .expect("correlation");
        let corr = |lag: usize, g: usize, h: usize| -> f64 {
            // C[g][h] = C[(g − h) mod M atom, component][0, component of h].
            let (ia, ca) = (g / 2, g % 2);
            let (ib, cb) = (h / 2, h % 2);
            let i = (ia + m - ib) % m;
            c0[(lag * n + 2 * i + ca) * 2 + cb]
        };
        // F[b][g] = ∂f_b/∂u_g = −Φ_bg.
        let mut f = vec![0.0; n * n];
        let mut unit = vec![0.0; n];
        let mut col = vec![0.0; n];
        for g in 0..n {
            unit.iter_mut().for_each(|x| *x = 0.0);
            unit[g] = 1.0;
            bath.boundary_force_into(&unit, &mut col).expect("force");
            for b in 0..n {
                f[b * n + g] = col[b];
            }
        }
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for lag in 0..=kk {
            for g in 0..n {
                for b in 0..n {
                    let lhs: f64 = (0..n)
                        .map(|h| 0.5 * (corr(lag, g, h) + corr(lag + 1, g, h)) * f[b * n + h])
                        .sum();
                    // Offset j: ghost atom g/2 = boundary atom b/2 + j.
                    let j = ((g / 2 + m - b / 2) % m) as i64;
                    let oi = kernel
                        .offsets
                        .iter()
                        .position(|&o| o.rem_euclid(m as i64) == j)
                        .expect("offset");
                    let d = kernel.block(lag, oi)[2 * (g % 2) + b % 2];
                    worst = worst.max((lhs - kt * d).abs());
                    scale = scale.max((kt * d).abs());
                }
            }
        }
        println!(
            "hex {side:?} (M = {m}, K = {kk}): max |½(C_n + C_n+1)(−Φ_bg)ᵀ − k_BT D_n| = {:.2e} of max k_BT|D| \
             ({} + {} layers)",
            worst / scale,
            bath.layers(),
            bath.absorber_layers()
        );
        assert!(worst < 1e-9 * scale, "{side:?}: {worst:e}");
    }
}

// ---------------------------------------------------------------------------------------------------------
// Heat keeping: a harmonic chain between two THK boundaries with and without R.

struct Heat {
    /// Mean kinetic temperature m⟨v²⟩ over the second half [energy].
    mean_t: f64,
    /// Its standard error from 20 batch means.
    se: f64,
    /// Final energy of the MD chain / initial.
    energy_ratio: f64,
}

/// Chain of `atoms` atoms (k = m = 1), ghosts at both ends from `kernel` through `ThkHistory` in the lock-step
/// split (n_sub = 20 as scenes/chain1d.toml: history terms h_s once per particle step, plus R^{m0+s} from
/// `add_next_into`, then the near field per MD step), velocity Verlet; velocities drawn with variance
/// 2·`t0` (u = 0: equipartition brings the kinetic temperature to t0).
fn chain_heat(
    atoms: usize,
    kernel: &ThkKernel,
    bath: Option<&BathConfig>,
    t0: f64,
    particle_steps: usize,
) -> Heat {
    let n_sub = 20;
    let dt = kernel.dt;
    let lat = HalfLattice::chain(1.0, 1.0);
    let mut baths: Option<[PhononBath; 2]> = bath.map(|c| {
        [0u64, 1].map(|s| {
            PhononBath::new(
                &lat,
                &BathConfig {
                    seed: stream_seed(c.seed, s),
                    ..c.clone()
                },
            )
            .expect("bath")
        })
    });
    let mut rng = NormalRng::new(5);
    let mut u = vec![0.0; atoms];
    let mut v: Vec<f64> = (0..atoms)
        .map(|_| (2.0 * t0).sqrt() * rng.normal())
        .collect();
    let vm = v.iter().sum::<f64>() / atoms as f64;
    v.iter_mut().for_each(|x| *x -= vm);
    let energy = |u: &[f64], v: &[f64]| -> f64 {
        0.5 * v.iter().map(|x| x * x).sum::<f64>()
            + 0.5 * u.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>()
    };
    let e0 = energy(&u, &v).max(1e-300);
    let mut hist = [0, atoms - 1].map(|b| ThkHistory::new(kernel, &[u[b]]).expect("history"));
    let near = hist[0].near_field(n_sub);
    let mut ghost = [hist[0].initial_ghost()[0], hist[1].initial_ghost()[0]];
    if let Some(b) = &baths {
        ghost[0] += b[0].current()[0];
        ghost[1] += b[1].current()[0];
    }
    let accel = |u: &[f64], g: [f64; 2], a: &mut [f64]| {
        for i in 0..atoms {
            let l = if i == 0 { g[0] } else { u[i - 1] };
            let r = if i == atoms - 1 { g[1] } else { u[i + 1] };
            a[i] = l + r - 2.0 * u[i];
        }
    };
    let mut a = vec![0.0; atoms];
    let mut an = vec![0.0; atoms];
    accel(&u, ghost, &mut a);
    let mut h = [vec![0.0; n_sub], vec![0.0; n_sub]];
    let mut current = [vec![0.0; n_sub], vec![0.0; n_sub]];
    let mut g1 = [0.0];
    let mut temps = Vec::new();
    for p in 0..particle_steps {
        for side in 0..2 {
            hist[side]
                .history_terms_into(n_sub, &mut h[side])
                .expect("h");
            if let Some(b) = baths.as_mut() {
                b[side].add_next_into(&mut h[side]).expect("R");
            }
        }
        for s in 1..=n_sub {
            for i in 0..atoms {
                u[i] += dt * v[i] + 0.5 * dt * dt * a[i];
            }
            for (side, &bi) in [0, atoms - 1].iter().enumerate() {
                current[side][s - 1] = u[bi];
                near.ghost_into(s, &current[side][..s], &h[side][s - 1..s], &mut g1)
                    .expect("ghost");
                ghost[side] = g1[0];
            }
            accel(&u, ghost, &mut an);
            for i in 0..atoms {
                v[i] += 0.5 * dt * (a[i] + an[i]);
            }
            std::mem::swap(&mut a, &mut an);
            if p >= particle_steps / 2 {
                temps.push(v.iter().map(|x| x * x).sum::<f64>() / atoms as f64);
            }
        }
        for side in 0..2 {
            hist[side].push(&current[side]).expect("push");
        }
    }
    let (mean_t, se) = batch_mean(&temps, 20);
    Heat {
        mean_t,
        se,
        energy_ratio: energy(&u, &v) / e0,
    }
}

const HEAT_ATOMS: usize = 50;
const HEAT_KT: f64 = 0.5;
/// 40 000 particle steps of 20 MD steps (δt = 0.05): t = 40 000, averages over the last 20 000.
const HEAT_STEPS: usize = 40_000;

fn check_heat(label: &str, kernel: &ThkKernel, t0: f64, seed: u64) -> f64 {
    let cfg = BathConfig::new(HEAT_KT, kernel.dt, kernel.t_c(), seed);
    let heat = chain_heat(HEAT_ATOMS, kernel, Some(&cfg), t0, HEAT_STEPS);
    let ratio = heat.mean_t / HEAT_KT;
    println!(
        "{label}, started at {:.0} T: ⟨T_kin⟩/T over the second half = {ratio:.4} ± {:.4}",
        t0 / HEAT_KT,
        heat.se / HEAT_KT
    );
    assert!((ratio - 1.0).abs() < 0.03, "{label}: {ratio}");
    ratio
}

/// Velocity form, the coupled run's kernel (`exact_chain`, t_c = 20): from 0 K and from 2T to T.
#[test]
fn chain_velocity_form_with_r_holds_t() {
    let kernel = ThkKernel::exact_chain(1.0, 0.05, 20.0, KernelForm::Velocity).expect("kernel");
    check_heat("velocity form, exact_chain, t_c = 20", &kernel, 0.0, 11);
    check_heat(
        "velocity form, exact_chain, t_c = 20",
        &kernel,
        2.0 * HEAT_KT,
        12,
    );
}

/// Velocity form, the discrete kernel (`numeric`, t_c = 20), and the displacement form (`numeric`, t_c = 95),
/// both from 0 K. The displacement form needs a static gain G ≤ 1 with R, not only |G − 1| ≤ 1e-3: G > 1
/// makes the rigid translation of the chain unstable (rate √(2k(G − 1)/Nm)) and R excites it — t_c = 100
/// (G = 1.00056) blew up to T ~ 1e11 within t = 40 000; t_c = 95 has G = 0.99954 (a weak pin).
#[test]
fn chain_numeric_and_displacement_forms_with_r_hold_t() {
    let lat = HalfLattice::chain(1.0, 1.0);
    let v = ThkKernel::numeric(&lat, 0.05, 20.0, KernelForm::Velocity).expect("kernel");
    check_heat("velocity form, numeric, t_c = 20", &v, 0.0, 13);
    let d = ThkKernel::numeric(&lat, 0.05, 95.0, KernelForm::Displacement).expect("kernel");
    assert!(d.rigid_gain() < 1.0);
    check_heat("displacement form, numeric, t_c = 95", &d, 0.0, 14);
}

/// Without R the same boundary drains the heat: from T the chain is nearly at rest after the run.
#[test]
fn chain_without_r_drains_the_heat() {
    let kernel = ThkKernel::exact_chain(1.0, 0.05, 20.0, KernelForm::Velocity).expect("kernel");
    let heat = chain_heat(HEAT_ATOMS, &kernel, None, HEAT_KT, 2_000);
    println!(
        "no R, started at T: ⟨T_kin⟩/T over the second half of t = 2000: {:.2e}; energy left {:.2e}",
        heat.mean_t / HEAT_KT,
        heat.energy_ratio
    );
    assert!(heat.mean_t / HEAT_KT < 0.05 && heat.energy_ratio < 0.05);
}

// ---------------------------------------------------------------------------------------------------------
// Heat keeping in 2D: the hex strip of tests/common/hex_strip.rs between static-split THK rows.

/// Strip M = 32, 24 rows (k = m = 1, k_t = 0.1, δt = 0.2), static-split kernels, all offsets, t_c = 80
/// (≈ 80/ω as scenes/lattice2d.toml), evaluated per Fourier mode; one bath per side from the same
/// half-lattices. From 0 K it heats to T; without R it stays cold. The residue is the kernel's truncation
/// tail (the noise carries the correlation beyond t_c that the truncated kernel does not dissipate),
/// measured (`hex_strip_probe`, defaults): ⟨T⟩/T = 1.023 ± 0.007 at t_c = 40, 1.020 ± 0.004 at t_c = 80,
/// 1.004 ± 0.004 at t_c = 120 (other seeds and absorbers: 1.038–1.053 at 40, 1.016–1.023 at 80, 0.998 at
/// 120).
#[test]
fn hex_strip_with_r_holds_t() {
    let (with_r, _) = hex_strip_temperature(80.0, None, None, None, 20_000, true);
    let (without, _) = hex_strip_temperature(80.0, None, None, None, 2_000, false);
    println!("  without R (from 0 K): {without:.2e}");
    assert!((with_r - 1.0).abs() < 0.03, "{with_r}");
    assert!(without < 1e-12);
}

/// `TC=40 NH=200 NA=200 cargo run --release -p bridge --example bath_tables -- probe`
/// (`LJ=1`: the LJ lattice and δt of scenes/lattice2d.toml; measured 1.0145 ± 0.0056 at TC=10.6 and
/// 0.9921 ± 0.0037 at TC=39.6).
/// A table, not a test: run it as an example (module docs).
#[allow(dead_code)]
pub fn hex_strip_probe() {
    let env = |k: &str| std::env::var(k).ok().map(|s| s.parse::<f64>().unwrap());
    // LJ=1: the LJ lattice of scenes/lattice2d.toml (ε = σ = m = 1, a = 2^{1/6}σ, δt = 0.132/5).
    let (lat, dt) = if env("LJ").is_some() {
        (
            HexLattice::lennard_jones(1.0, 1.0, 2f64.powf(1.0 / 6.0), 1.0, 32),
            0.132 / 5.0,
        )
    } else {
        (common::hex_strip::lattice(), common::hex_strip::DT)
    };
    let (r, se) = hex_strip_temperature_of(
        &lat,
        dt,
        env("TC").unwrap(),
        env("NH").map(|x| x as usize),
        env("NA").map(|x| x as usize),
        env("GAMMA"),
        env("STEPS").unwrap_or(20_000.0) as usize,
        true,
    );
    println!("probe: {r:.4} ± {se:.4}");
}

fn hex_strip_temperature(
    t_c: f64,
    layers: Option<usize>,
    absorber: Option<usize>,
    gamma: Option<f64>,
    steps: usize,
    bath: bool,
) -> (f64, f64) {
    let lat = common::hex_strip::lattice();
    hex_strip_temperature_of(
        &lat,
        common::hex_strip::DT,
        t_c,
        layers,
        absorber,
        gamma,
        steps,
        bath,
    )
}

/// [`hex_strip_temperature`] for any hex lattice and MD step `dt`.
#[allow(clippy::too_many_arguments)]
fn hex_strip_temperature_of(
    lat: &HexLattice,
    dt: f64,
    t_c: f64,
    layers: Option<usize>,
    absorber: Option<usize>,
    gamma: Option<f64>,
    steps: usize,
    bath: bool,
) -> (f64, f64) {
    use common::hex_strip::{Strip, M, ROWS};
    let kt = 0.01;
    let lat = lat.clone();
    let strip = Strip::new(lat.clone(), 0, ROWS);
    let kernels = [Side::Bottom, Side::Top]
        .map(|s| ThkKernel2d::numeric_split(&lat, s, dt, t_c).expect("kernel"));
    let run = |with_bath: bool, steps: usize| -> (f64, f64) {
        let mut thk = kernels
            .clone()
            .map(|k| ThkFourier2d::new(&k).expect("fourier"));
        let mut baths = with_bath.then(|| {
            [Side::Bottom, Side::Top].map(|s| {
                let half = lat.half_lattice(s).expect("half");
                let seed = stream_seed(77, s as u64);
                let cfg = BathConfig {
                    layers,
                    absorber_layers: absorber,
                    gamma,
                    ..BathConfig::new(kt, dt, t_c, seed)
                };
                PhononBath::new(&half, &cfg).expect("bath")
            })
        });
        let n = 2 * M;
        let nd = strip.dofs();
        let top = (ROWS - 1) * n;
        let mut u = vec![0.0; nd];
        let mut v = vec![0.0; nd];
        let mut a = vec![0.0; nd];
        let mut an = vec![0.0; nd];
        let (mut gb, mut gt) = (vec![0.0; n], vec![0.0; n]);
        let mut ghosts =
            |u: &[f64], gb: &mut [f64], gt: &mut [f64], b: &mut Option<[PhononBath; 2]>| {
                thk[0].push(&u[..n]).expect("push");
                thk[1].push(&u[top..top + n]).expect("push");
                thk[0].ghost_into(gb).expect("ghost");
                thk[1].ghost_into(gt).expect("ghost");
                if let Some(b) = b {
                    for (g, r) in gb.iter_mut().zip(b[0].current()) {
                        *g += r;
                    }
                    for (g, r) in gt.iter_mut().zip(b[1].current()) {
                        *g += r;
                    }
                }
            };
        ghosts(&u, &mut gb, &mut gt, &mut baths);
        strip.accel(&u, &gb, &gt, &mut a);
        let mut temps = Vec::new();
        for step in 1..=steps {
            for p in 0..nd {
                u[p] += dt * v[p] + 0.5 * dt * dt * a[p];
            }
            if let Some(b) = baths.as_mut() {
                b[0].step();
                b[1].step();
            }
            ghosts(&u, &mut gb, &mut gt, &mut baths);
            strip.accel(&u, &gb, &gt, &mut an);
            for p in 0..nd {
                v[p] += 0.5 * dt * (a[p] + an[p]);
            }
            std::mem::swap(&mut a, &mut an);
            if step > steps / 2 {
                temps.push(lat.mass * v.iter().map(|x| x * x).sum::<f64>() / nd as f64);
            }
        }
        let (mean, se) = batch_mean(&temps, 20);
        (mean / kt, se / kt)
    };
    let (t, se) = run(bath, steps);
    println!(
        "hex strip M = {M}, {ROWS} rows, t_c = {t_c}, bath {bath}: ⟨T_kin⟩/T over the second half of {steps} \
         steps = {t:.4} ± {se:.4}"
    );
    (t, se)
}

// ---------------------------------------------------------------------------------------------------------
// Determinism and resume.

fn sequence(bath: &mut PhononBath, steps: usize) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = vec![0.0; 10 * bath.n_ghost()];
    for _ in 0..steps / 10 {
        bath.next_into(&mut buf).expect("next");
        for x in &buf {
            out.extend_from_slice(&x.to_bits().to_le_bytes());
        }
    }
    out
}

#[test]
fn same_seed_same_bytes_and_resume_continues_identically() {
    let lat = hex(6).half_lattice(Side::Bottom).expect("half");
    let cfg = BathConfig::new(0.03, 0.2, 4.0, 123);
    let build = |c: &BathConfig| PhononBath::new(&lat, c).expect("bath");
    let a = sequence(&mut build(&cfg), 500);
    let b = sequence(&mut build(&cfg), 500);
    assert_eq!(a, b, "same seed, same bytes");
    let other = sequence(
        &mut build(&BathConfig {
            seed: 124,
            ..cfg.clone()
        }),
        500,
    );
    let same_words = a
        .chunks(8)
        .zip(other.chunks(8))
        .filter(|(x, y)| x == y)
        .count();
    assert_eq!(same_words, 0, "two seeds share {same_words} values");
    assert_ne!(stream_seed(123, 0), stream_seed(123, 1));

    // Checkpoint at step 200: bytes, then a fresh bath restored from them continues identically.
    let mut run = build(&cfg);
    let head = sequence(&mut run, 200);
    let bytes = run.state().to_bytes();
    let tail = sequence(&mut run, 300);
    assert_eq!([head.clone(), tail.clone()].concat(), a);
    let state = BathState::from_bytes(&bytes).expect("decode");
    assert_eq!(state, run_state_at(&lat, &cfg, 200));
    let mut resumed = build(&BathConfig {
        seed: 999,
        ..cfg.clone()
    }); // the seed is in the state
    resumed.restore(&state).expect("restore");
    assert_eq!(resumed.step_index(), 200);
    assert_eq!(sequence(&mut resumed, 300), tail, "restored from bytes");
    // Re-seeding and fast-forwarding gives the same continuation.
    let mut ff = build(&cfg);
    ff.fast_forward(200);
    assert_eq!(sequence(&mut ff, 300), tail, "fast-forward");
    // Reset returns to step 0.
    ff.reset();
    assert_eq!(sequence(&mut ff, 500), a, "reset");
    // Damaged bytes are refused.
    assert!(BathState::from_bytes(&bytes[..bytes.len() - 1]).is_err());
    assert!(BathState::from_bytes(b"ATPBATH0").is_err());
    let mut short = build(&cfg);
    let wrong = BathState {
        x: vec![0.0; 3],
        ..state
    };
    assert!(matches!(
        short.restore(&wrong),
        Err(BridgeError::LengthMismatch { .. })
    ));
}

fn run_state_at(lat: &HalfLattice, cfg: &BathConfig, steps: u64) -> BathState {
    let mut b = PhononBath::new(lat, cfg).expect("bath");
    b.fast_forward(steps);
    b.state()
}

// ---------------------------------------------------------------------------------------------------------
// Refused parameters.

#[test]
fn bad_parameters_are_refused_with_one_clear_error() {
    let lat = HalfLattice::chain(1.0, 1.0);
    let ok = BathConfig::new(0.5, 0.05, 20.0, 1);
    let err = |lat: &HalfLattice, c: BathConfig| -> BridgeError {
        let e = PhononBath::new(lat, &c).expect_err("must be refused");
        let msg = e.to_string();
        println!("  {msg}");
        assert!(!msg.contains('\n'), "one line: {msg}");
        e
    };
    assert!(matches!(
        err(
            &lat,
            BathConfig {
                kt: -0.1,
                ..ok.clone()
            }
        ),
        BridgeError::InvalidParameter { name: "kt", .. }
    ));
    assert!(matches!(
        err(
            &lat,
            BathConfig {
                kt: f64::NAN,
                ..ok.clone()
            }
        ),
        BridgeError::InvalidParameter { name: "kt", .. }
    ));
    assert!(matches!(
        err(&HalfLattice::chain(0.0, 1.0), ok.clone()),
        BridgeError::InvalidParameter { name: "mass", .. }
    ));
    let need = PhononBath::required_layers(&lat, 0.05, 20.0).expect("required");
    match err(
        &lat,
        BathConfig {
            layers: Some(need - 1),
            ..ok.clone()
        },
    ) {
        BridgeError::Invalid { reason, .. } => {
            assert!(reason.contains("too few for t_c"), "{reason}")
        }
        e => panic!("{e}"),
    }
    assert!(PhononBath::new(
        &lat,
        &BathConfig {
            layers: Some(need),
            ..ok.clone()
        }
    )
    .is_ok());
    assert!(matches!(
        err(
            &lat,
            BathConfig {
                dt: 0.0,
                ..ok.clone()
            }
        ),
        BridgeError::InvalidParameter { name: "dt", .. }
    ));
    assert!(matches!(
        err(
            &lat,
            BathConfig {
                t_c: 0.01,
                ..ok.clone()
            }
        ),
        BridgeError::InvalidParameter { name: "t_c", .. }
    ));
    // ω_max δt = 2.4 > 2: the Verlet reservoir is unstable.
    assert!(matches!(
        err(
            &lat,
            BathConfig {
                dt: 1.2,
                t_c: 24.0,
                ..ok.clone()
            }
        ),
        BridgeError::Invalid { .. }
    ));
    assert!(matches!(
        err(
            &lat,
            BathConfig {
                absorber_layers: Some(0),
                ..ok.clone()
            }
        ),
        BridgeError::Invalid { .. }
    ));
    assert!(matches!(
        err(
            &lat,
            BathConfig {
                gamma: Some(-1.0),
                ..ok.clone()
            }
        ),
        BridgeError::InvalidParameter { name: "gamma", .. }
    ));
}

// ---------------------------------------------------------------------------------------------------------
// Report: the noise spectrum against the kernel's dissipation.

/// Noise/dissipation ratio S(ω)cos(ωδt/2) / (2k_BT/k · Re B̂(ω)) of the chain (k = m = 1, δt = 0.05) for the
/// default bath and a 1200 + 400-layer reference, t_c = 20 and 100 (1 = the MD in contact sits at T mode by
/// mode). `cargo run --release -p bridge --example bath_tables -- spectrum`.
/// A table, not a test: run it as an example (module docs).
#[allow(dead_code)]
pub fn spectrum_report() {
    let (dt, kt) = (0.05, 1.0);
    let lat = HalfLattice::chain(1.0, 1.0);
    for t_c in [20.0, 100.0] {
        let kern = ThkKernel::numeric(&lat, dt, t_c, KernelForm::Velocity).expect("kernel");
        let lags = 40_000;
        for (label, cfg) in [
            ("default", BathConfig::new(kt, dt, t_c, 1)),
            (
                "reference",
                BathConfig {
                    layers: Some(6000),
                    absorber_layers: Some(2000),
                    gamma: Some(0.001),
                    ..BathConfig::new(kt, dt, t_c, 1)
                },
            ),
        ] {
            let b = PhononBath::new(&lat, &cfg).expect("bath");
            let c = b.exact_correlation(lags, &[0]).expect("correlation");
            let ratio = |w: f64| -> f64 {
                let s: f64 = c[0]
                    + 2.0
                        * (1..lags)
                            .map(|n| c[n] * (w * n as f64 * dt).cos())
                            .sum::<f64>();
                let bre: f64 = (0..kern.lags())
                    .map(|n| kern.coeffs[n] * (w * (n as f64 + 0.5) * dt).cos())
                    .sum();
                s * (0.5 * w * dt).cos() / (2.0 * kt * bre)
            };
            let grid: Vec<f64> = (1..78).map(|j| 2.0 * j as f64 / 80.0).collect();
            let worst_low = grid
                .iter()
                .filter(|&&w| w <= 0.1)
                .map(|&w| (ratio(w) - 1.0).abs())
                .fold(0.0, f64::max);
            let worst = grid
                .iter()
                .map(|&w| (ratio(w) - 1.0).abs())
                .fold(0.0, f64::max);
            let rms = (grid.iter().map(|&w| (ratio(w) - 1.0).powi(2)).sum::<f64>()
                / grid.len() as f64)
                .sqrt();
            let line: Vec<String> = [0.0125, 0.05, 0.1, 0.2, 0.4, 0.8, 1.2, 1.6, 1.9]
                .iter()
                .map(|&w| format!("{w}:{:.3}", ratio(w)))
                .collect();
            println!(
                "t_c = {t_c}, {label} ({} + {} layers, γ_max = {:.3}): |ratio − 1| max {worst:.3} (ω ≤ 0.1: \
                 {worst_low:.3}), rms {rms:.3}\n    {}",
                b.layers(),
                b.absorber_layers(),
                b.gamma(),
                line.join(" ")
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// A bath that follows the continuum's temperature.

/// `set_kt` mid-run: a chain bath built at k_BT = 0.35 and moved to 0.7 after 1000 steps samples the
/// closed-form statistics of 0.7 from then on (⟨R_1²⟩ = k_BT/k + shadow, ⟨Ṙ²⟩ = k_BT/m) — the scaled
/// state is canonical at once, no relaxation; and moved back down to 0.2, those of 0.2. The state carries
/// k_BT: a bath restored from the bytes of a moved one continues bit-identically.
#[test]
fn set_kt_moves_the_bath_to_the_new_temperature_at_once() {
    let (k, m, dt) = (1.7, 0.6, 0.03);
    let lat = HalfLattice::chain(m, k);
    let cfg = BathConfig::new(0.35, dt, 12.0, 77);
    let mut bath = PhononBath::new(&lat, &cfg).expect("bath");
    bath.fast_forward(1000);
    for kt in [0.7, 0.2] {
        bath.set_kt(kt).expect("set_kt");
        assert_eq!(bath.config().kt, kt);
        let steps = 400_000;
        let (mut x2, mut v2) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
        for _ in 0..steps {
            bath.step();
            x2.push(bath.displacements()[0].powi(2));
            v2.push(bath.current_velocity()[0].powi(2));
        }
        let shadow = kt * dt * dt / (4.0 * m);
        let (mx, sx) = batch_mean(&x2, 100);
        let (mv, sv) = batch_mean(&v2, 100);
        println!(
            "k_BT → {kt}: ⟨R_1²⟩ k/k_BT = {:.4} ± {:.4}, ⟨Ṙ²⟩ m/k_BT = {:.4} ± {:.4}",
            mx * k / kt,
            sx * k / kt,
            mv * m / kt,
            sv * m / kt
        );
        assert!((mx - kt / k - shadow).abs() < 4.0 * sx, "⟨R²⟩ at {kt}");
        assert!((mv - kt / m).abs() < 4.0 * sv, "⟨Ṙ²⟩ at {kt}");
    }
    // The state carries k_BT: restored into a bath built at the scene's temperature, it continues identically.
    let bytes = bath.state().to_bytes();
    let tail = sequence(&mut bath, 200);
    let mut resumed = PhononBath::new(&lat, &cfg).expect("bath");
    resumed
        .restore(&BathState::from_bytes(&bytes).expect("decode"))
        .expect("restore");
    assert_eq!(resumed.config().kt, 0.2);
    assert_eq!(sequence(&mut resumed, 200), tail);
    assert!(bath.set_kt(-1.0).is_err());
    assert!(bath.set_kt(f64::NAN).is_err());
    let mut cold = PhononBath::new(&lat, &BathConfig::new(0.0, dt, 12.0, 1)).expect("bath");
    assert!(cold.set_kt(0.1).is_err(), "a bath at 0 has no scale");
}
