//! 2D plane strain: linear patch test (SCNI and Gauss n×n), plane-wave convergence, energy conservation.
//!
//! `cargo test --release -p continuum --test plane2d -- --nocapture` prints the tables.

use continuum::integrate::ContinuumState;
use continuum::scni::{gauss, scni, Integration};
use continuum::{
    ElasticPlane, Essential, GaussQuadrature, Layout, ParticleSet, PlaneMaterial, PlaneModel,
    RefineZone, Region, ShapeFunctions, ShapeOptions,
};
use nalgebra::{DMatrix, DVector};

const E: f64 = 2.0;
const NU: f64 = 0.3;

fn integration(p: &ParticleSet, r: &Region, h: f64, order: usize) -> Integration {
    if order == 0 {
        scni(p, r, h, 4, &ShapeOptions::default()).expect("scni")
    } else {
        let q = GaussQuadrature::cells_2d(r, h, order).expect("cells");
        gauss(p, q, &ShapeOptions::default()).expect("gauss")
    }
}

/// Boundary rule of the square [0, L]²: SCNI's own edge points, or order-n Gauss on every cell edge.
fn boundary_rule(int: &Integration, l: f64, h: f64, order: usize) -> Vec<[f64; 4]> {
    if int.nodal {
        return int.boundary.clone();
    }
    let (xi, wi) = GaussQuadrature::legendre(order).expect("order");
    let n = (l / h).round() as usize;
    let mut out = Vec::new();
    for c in 0..n {
        for (x, w) in xi.iter().zip(&wi) {
            let s = (c as f64 + 0.5 + 0.5 * x) * h;
            let wl = 0.5 * h * w;
            out.push([s, 0.0, 0.0, -wl]);
            out.push([s, l, 0.0, wl]);
            out.push([0.0, s, -wl, 0.0]);
            out.push([l, s, wl, 0.0]);
        }
    }
    out
}

struct Patch {
    disp: f64,
    stress: f64,
}

/// Linear field u = (a0 + a1 X + a2 Y, b0 + b1 X + b2 Y): boundary particles prescribed, consistent
/// traction σ·n on the boundary, the interior solved from K d = f. Returns the largest relative errors
/// of the interior coefficients and of the stress at the integration points.
fn patch(jitter: f64, order: usize) -> Patch {
    let (l, h) = (1.0, 0.1);
    let r = Region::rectangle([0.0, 0.0], [l, l]).expect("region");
    let p = ParticleSet::on_region(
        &r,
        &Layout {
            spacing: h,
            support_factor: 2.0,
            jitter,
            seed: 11,
        },
    )
    .expect("particles");
    let int = integration(&p, &r, h, order);
    let bnd = boundary_rule(&int, l, h, order);
    patch_on(p, &r, int, &bnd, h)
}

/// A small-strain elastic plane model (E, ν; ρ₀ = 1, no viscosity, no initial temperature) on `p`.
fn elastic_model(p: ParticleSet, int: Integration, e: f64, nu: f64, h: f64) -> PlaneModel {
    let mat = ElasticPlane::new(e, nu, false).expect("mat");
    PlaneModel::new(p, int, PlaneMaterial::Elastic(mat), 1.0, h, None, 0.0).expect("model")
}

/// The patch test on given particles, integration and boundary rule (boundary particles = those on ∂Ω).
fn patch_on(p: ParticleSet, r: &Region, int: Integration, bnd: &[[f64; 4]], h: f64) -> Patch {
    let mut m = elastic_model(p.clone(), int, E, NU, h);
    let (a, b) = ([1e-3, 2e-3, -1e-3], [-2e-3, 0.5e-3, 1.5e-3]);
    let u = |x: &[f64]| {
        [
            a[0] + a[1] * x[0] + a[2] * x[1],
            b[0] + b[1] * x[0] + b[2] * x[1],
        ]
    };
    let f_exact = [1.0 + a[1], a[2], b[1], 1.0 + b[2]];
    let (_, _, sig) = ElasticPlane::new(E, NU, false)
        .expect("mat")
        .stress(&f_exact);
    let n = p.len();
    let exact: Vec<f64> = (0..n).flat_map(|i| u(p.position(i))).collect();
    // External force f_I = Σ_b N_I(x_b) σ·(n ℓ)_b.
    let pts: Vec<f64> = bnd.iter().flat_map(|b| [b[0], b[1]]).collect();
    let t = ShapeFunctions::evaluate(&p, &pts, false).expect("boundary shape");
    let mut fext = vec![0.0; 2 * n];
    for (k, bb) in bnd.iter().enumerate() {
        let tx = sig[0] * bb[2] + sig[3] * bb[3];
        let ty = sig[3] * bb[2] + sig[1] * bb[3];
        for e in t.row(k) {
            let i = t.index[e] as usize;
            fext[2 * i] += t.value[e] * tx;
            fext[2 * i + 1] += t.value[e] * ty;
        }
    }
    let on_boundary: Vec<bool> = (0..n)
        .map(|i| r.boundary_distance([p.position(i)[0], p.position(i)[1]]) < 1e-9)
        .collect();
    let free: Vec<usize> = (0..2 * n).filter(|&k| !on_boundary[k / 2]).collect();
    // Dense K by columns.
    let mut kmat = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let mut e = vec![0.0; 2 * n];
    let mut col = vec![0.0; 2 * n];
    for j in 0..2 * n {
        e[j] = 1.0;
        m.stiffness_apply(&e, &mut col);
        e[j] = 0.0;
        for i in 0..2 * n {
            kmat[(i, j)] = col[i];
        }
    }
    let mut db = exact.clone();
    for &k in &free {
        db[k] = 0.0;
    }
    let kdb = &kmat * DVector::from_vec(db.clone());
    let nf = free.len();
    let kff = DMatrix::from_fn(nf, nf, |i, j| kmat[(free[i], free[j])]);
    let rhs = DVector::from_fn(nf, |i, _| fext[free[i]] - kdb[free[i]]);
    let sol = kff.lu().solve(&rhs).expect("solvable");
    let mut d = db;
    for (i, &k) in free.iter().enumerate() {
        d[k] = sol[i];
    }
    let umax = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let disp = free
        .iter()
        .map(|&k| (d[k] - exact[k]).abs())
        .fold(0.0, f64::max)
        / umax;
    let mut fi = vec![0.0; 2 * n];
    m.internal_force(&d, 0.0, 0, &mut fi).expect("force");
    let smax = sig.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let stress = m
        .states
        .iter()
        .flat_map(|s| (0..4).map(move |k| (s.sigma[k] - sig[k]).abs()))
        .fold(0.0, f64::max)
        / smax;
    Patch { disp, stress }
}

/// Graded layout: base h = 0.1 on [0,1]², a zone of h = 0.05 inside, a zone of h = 0.025 nested in
/// it, and a zone of h = 1/30 on the right edge; SCNI sub-cells from the finest spacing.
#[test]
fn linear_patch_test_scni_on_a_graded_layout() {
    let r = Region::rectangle([0.0, 0.0], [1.0, 1.0]).expect("region");
    let zones = [
        RefineZone {
            min: [0.2, 0.2],
            max: [0.6, 0.7],
            spacing: 0.05,
        },
        RefineZone {
            min: [0.3, 0.3],
            max: [0.45, 0.5],
            spacing: 0.025,
        },
        RefineZone {
            min: [0.8, 0.0],
            max: [1.0, 0.4],
            spacing: 0.1 / 3.0,
        },
    ];
    println!("linear patch test on a graded layout, [0,1]², base h 0.1, zones {zones:?}");
    for jitter in [0.0, 0.2] {
        let p = ParticleSet::on_region_refined(
            &r,
            &Layout {
                spacing: 0.1,
                support_factor: 2.0,
                jitter,
                seed: 5,
            },
            &zones,
        )
        .expect("graded particles");
        let n = p.len();
        let (smin, smax) = p
            .support
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
        let int = scni(&p, &r, 0.025, 4, &ShapeOptions::default()).expect("scni");
        let bnd = int.boundary.clone();
        let res = patch_on(p, &r, int, &bnd, 0.025);
        println!(
            "  SCNI jitter {jitter}: {n} particles, supports {smin:.4}–{smax:.4}, max rel coefficient error {:.3e}, max rel stress error {:.3e}",
            res.disp, res.stress
        );
        assert!(n > 121 + 100, "zones must add particles: {n}");
        assert!((smin - 0.05).abs() < 1e-12 && (smax - 0.2).abs() < 1e-12);
        assert!(
            res.disp <= 1e-10 && res.stress <= 1e-10,
            "graded jitter {jitter}: {} {}",
            res.disp,
            res.stress
        );
    }
}

#[test]
fn linear_patch_test_scni_regular_and_jittered_and_gauss_orders() {
    println!("linear patch test, [0,1]², h = 0.1, support 2h, boundary particles prescribed + consistent traction");
    println!(
        "  quadrature   jitter   max rel coefficient error   max rel stress error   pass (≤1e-10)"
    );
    for jitter in [0.0, 0.2] {
        for order in [0usize, 2, 3, 4, 6, 8] {
            let r = patch(jitter, order);
            let name = if order == 0 {
                "SCNI".to_string()
            } else {
                format!("Gauss {order}x{order}")
            };
            let pass = r.disp <= 1e-10 && r.stress <= 1e-10;
            println!(
                "  {name:<12} {jitter:<8} {:<27.3e} {:<22.3e} {pass}",
                r.disp, r.stress
            );
            if order == 0 {
                assert!(pass, "SCNI jitter {jitter}: {} {}", r.disp, r.stress);
            }
        }
    }
}

/// Plane wave along x in a strip (ν = 0: no lateral coupling, traction-free sides are exact):
/// u_x = ½[g(x − ct) + g(x + ct)], g Gaussian of width 1, c = √(E/ρ).
fn plane_wave_error(h: f64, order: usize) -> (usize, f64) {
    let (x0, x1, t_end) = (-15.0, 15.0, 8.0);
    let w = 5.0 * h;
    let r = Region::rectangle([x0, 0.0], [x1, w]).expect("region");
    let p = ParticleSet::on_region(
        &r,
        &Layout {
            spacing: h,
            support_factor: 2.0,
            jitter: 0.0,
            seed: 1,
        },
    )
    .expect("particles");
    let int = integration(&p, &r, h, order);
    let mut m = elastic_model(p.clone(), int, 1.0, 0.0, h);
    let g = |x: f64| (-x * x / 2.0).exp();
    let n = p.len();
    let dt_crit = m.stable_dt(&Essential::none());
    let steps = (t_end / (0.5 * dt_crit)).ceil() as usize;
    let dt = t_end / steps as f64;
    let mut d = vec![0.0; 2 * n];
    for i in 0..n {
        d[2 * i] = g(p.position(i)[0]);
    }
    let mut s = ContinuumState {
        d,
        v_half: vec![0.0; 2 * n],
        a: vec![0.0; 2 * n],
    };
    // v_{−½} = −½Δt a_0.
    let mut a0 = vec![0.0; 2 * n];
    m.internal_force(&s.d, 0.0, 0, &mut a0).expect("f");
    for k in 0..2 * n {
        s.v_half[k] = -0.5 * dt * a0[k] / m.lumped_mass()[k / 2];
    }
    for k in 0..steps {
        m.step(&mut s, dt, k as f64 * dt, k as u64, &Essential::none())
            .expect("step");
    }
    // L2 error of u_x on a fixed evaluation rule (Gauss 4×4 on cells of 0.1), relative.
    let ev = GaussQuadrature::cells_2d(&r, 0.1_f64.min(w), 4).expect("eval");
    let t = ShapeFunctions::evaluate(&p, &ev.points, false).expect("eval shape");
    let (mut num, mut den) = (0.0, 0.0);
    for q in 0..ev.len() {
        let x = ev.points[2 * q];
        let mut uh = 0.0;
        for e in t.row(q) {
            uh += t.value[e] * s.d[2 * t.index[e] as usize];
        }
        let ue = 0.5 * (g(x - t_end) + g(x + t_end));
        num += ev.weights[q] * (uh - ue).powi(2);
        den += ev.weights[q] * ue * ue;
    }
    (n, (num / den).sqrt())
}

#[test]
fn plane_wave_converges_at_second_order_scni() {
    let mut errs = Vec::new();
    println!("2D plane-strain plane wave (ν = 0, strip 30 × 5h, t = 8), SCNI, dt = ½ dt_crit");
    println!("  h        particles   L2 rel error   rate");
    for h in [0.2, 0.1, 0.05, 0.025] {
        let (n, e) = plane_wave_error(h, 0);
        let rate = errs.last().map(|p: &f64| (p / e).log2());
        println!(
            "  {h:<8} {n:<11} {e:<14.4e} {}",
            rate.map_or("-".into(), |r| format!("{r:.3}"))
        );
        errs.push(e);
    }
    for w in errs.windows(2) {
        let rate = (w[0] / w[1]).log2();
        assert!(rate >= 1.8, "rate {rate} < 1.8: {errs:?}");
    }
}

/// Elastic energy conservation, 2D plane strain, SCNI, free 1 × 1 plate (h = 0.1, ν = 0.3), no
/// viscosity, 10 000 central-difference steps at 0.9 Δt_crit from a smooth initial displacement.
///
/// For a linear problem, M(v_{n+½} − v_{n−½}) = −Δt K d_n and d_{n+1} − d_n = Δt v_{n+½} conserve
/// exactly (to round-off) the discrete energy
///   H_{n+½} = ½ v_{n+½}ᵀ M v_{n+½} + ½ d_nᵀ K d_{n+1},
/// because H_{n+½} − H_{n−½} = ½(v₊ + v₋)ᵀ M(v₊ − v₋) + ½ d_nᵀ K (d_{n+1} − d_{n−1}) = 0 with K = Kᵀ.
/// We measure the drift max_n |H_{n+½} − H_{½}| / H_{½} of this discrete conserved energy (not the
/// oscillating ½vᵀMv + ½dᵀKd, which differs by O(Δt²) and does not drift either).
#[test]
fn elastic_energy_is_conserved_over_10000_steps_scni() {
    let (l, h) = (1.0, 0.1);
    let r = Region::rectangle([0.0, 0.0], [l, l]).expect("region");
    let p = ParticleSet::on_region(
        &r,
        &Layout {
            spacing: h,
            support_factor: 2.0,
            jitter: 0.0,
            seed: 1,
        },
    )
    .expect("particles");
    let int = integration(&p, &r, h, 0);
    let mut m = elastic_model(p.clone(), int, E, NU, h);
    let n = p.len();
    let dt = 0.9 * m.stable_dt(&Essential::none());
    let mut d = vec![0.0; 2 * n];
    for i in 0..n {
        let x = p.position(i);
        d[2 * i] = 1e-3 * (std::f64::consts::PI * x[0]).sin() * (x[1] - 0.3).powi(2);
        d[2 * i + 1] = -1e-3 * (2.0 * x[0] * x[1]).cos();
    }
    let mut s = ContinuumState {
        d,
        v_half: vec![0.0; 2 * n],
        a: vec![0.0; 2 * n],
    };
    let mut a0 = vec![0.0; 2 * n];
    m.internal_force(&s.d, 0.0, 0, &mut a0).expect("f");
    for k in 0..2 * n {
        s.v_half[k] = -0.5 * dt * a0[k] / m.lumped_mass()[k / 2];
    }
    let mut kd = vec![0.0; 2 * n];
    let steps = 10_000u64;
    let (mut h0, mut drift, mut ke_max) = (f64::NAN, 0.0f64, 0.0f64);
    for k in 0..steps {
        let d_n = s.d.clone();
        m.step(&mut s, dt, k as f64 * dt, k, &Essential::none())
            .expect("step");
        m.stiffness_apply(&s.d, &mut kd);
        let ke = m.kinetic_energy(&s.v_half);
        let pe = 0.5 * d_n.iter().zip(&kd).map(|(a, b)| a * b).sum::<f64>();
        let hn = ke + pe;
        ke_max = ke_max.max(ke);
        if k == 0 {
            h0 = hn;
        }
        drift = drift.max((hn - h0).abs() / h0);
    }
    println!(
        "energy conservation (SCNI, {n} particles, {steps} steps, dt = 0.9 dt_crit = {dt:.4e}): H = {h0:.6e}, max KE {ke_max:.3e}, max |H − H₀|/H₀ = {drift:.3e}"
    );
    assert!(ke_max > 0.1 * h0, "the plate must actually vibrate");
    assert!(drift <= 1e-6, "energy drift {drift:.3e} > 1e-6");
}

/// Explicit Fourier conduction against the closed form: on the insulated unit square, the mode
/// T = T₀ + A cos(k_x x) cos(k_y y) decays as exp(−κ|k|²t/(ρc)). SCNI and Gauss 4×4, two spacings,
/// ρ = c = κ = 1, Δt = ¼ of `conduction_dt`, to t = 1/rate (amplitude e⁻¹). The decay rate is
/// measured from the mass-weighted projection of the particle temperatures onto the mode.
#[test]
fn heat_conduction_decays_a_cosine_mode_at_kappa_k2_over_rho_c() {
    use std::f64::consts::PI;
    println!("heat conduction: decay rate of cos(k·x) modes vs κ|k|²/(ρc)");
    let mut errs = Vec::new();
    for order in [0usize, 4] {
        for (mx, my) in [(1.0, 0.0), (1.0, 1.0)] {
            for h in [0.1, 0.05, 0.025] {
                let r = Region::rectangle([0.0, 0.0], [1.0, 1.0]).expect("region");
                let p = ParticleSet::on_region(
                    &r,
                    &Layout {
                        spacing: h,
                        support_factor: 2.0,
                        jitter: 0.0,
                        seed: 1,
                    },
                )
                .expect("particles");
                let int = integration(&p, &r, h, order);
                let mut m = elastic_model(p.clone(), int, E, NU, h);
                m.set_conduction(1.0, 1.0).expect("conduction");
                let (kx, ky) = (mx * PI, my * PI);
                let phi = |x: &[f64]| (kx * x[0]).cos() * (ky * x[1]).cos();
                let pts = m.integration().quadrature.points.clone();
                for (q, s) in m.states.iter_mut().enumerate() {
                    s.temperature = 300.0 + phi(&pts[2 * q..2 * q + 2]);
                }
                let amp = |m: &PlaneModel| {
                    let t = m.particle_temperatures();
                    let (mut a, mut b) = (0.0, 0.0);
                    for (i, ti) in t.iter().enumerate() {
                        let f = phi(m.particles().position(i));
                        let w = m.lumped_mass()[i];
                        a += w * (ti - 300.0) * f;
                        b += w * f * f;
                    }
                    a / b
                };
                let rate = kx * kx + ky * ky;
                let dt = 0.25 * m.conduction_dt();
                let steps = (1.0 / rate / dt).round() as usize;
                let a0 = amp(&m);
                for _ in 0..steps {
                    m.conduct(dt);
                }
                let a1 = amp(&m);
                let measured = (a0 / a1).ln() / (steps as f64 * dt);
                let rel = (measured - rate) / rate;
                println!(
                    "  {:<9} h {h:<5} k = ({mx}π, {my}π): rate {measured:.5} (exact {rate:.5}), rel {rel:+.2e}",
                    if order == 0 { "SCNI".to_string() } else { format!("Gauss {order}×{order}") }
                );
                errs.push(((order, mx as u32, my as u32), h, rel));
            }
        }
    }
    // Second order in h (the spatial error dominates; forward Euler adds ~ rate·Δt/2 ≈ 1e-4 relative).
    for w in errs.windows(2) {
        if w[0].0 == w[1].0 {
            let p = (w[0].2 / w[1].2).abs().log2();
            assert!(
                p >= 1.8,
                "{:?}: order {p:.2} between h {} and {}",
                w[0].0,
                w[0].1,
                w[1].1
            );
        }
    }
    for (c, h, rel) in &errs {
        if *h == 0.025 {
            assert!(rel.abs() < 1e-2, "{c:?} h {h}: rate error {rel:.2e}");
        }
    }
}
