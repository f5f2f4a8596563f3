//! Cauchy–Born hexagonal LJ lattice: P = ∂W/∂F, the nearest-neighbour closed form, the atomistic
//! traction across a horizontal cut.
//!
//! `cargo test --release -p continuum --test cauchy_born -- --nocapture` prints the measured figures.

use continuum::{CauchyBornHex, PairLaw, PlaneMaterial, PointState};

fn lj(cutoff: f64) -> PairLaw {
    PairLaw::Lj {
        epsilon: 1.0,
        sigma: 1.0,
        cutoff,
    }
}

fn r_min() -> f64 {
    2f64.powf(1.0 / 6.0)
}

const FS: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 1.0],
    [1.02, 0.015, -0.01, 0.985],
    [0.97, -0.03, 0.02, 1.01],
    [1.0, 0.05, 0.0, 1.0],
];

#[test]
fn piola_is_the_derivative_of_the_energy() {
    for (a, rc) in [(r_min(), 2.5), (1.1, 2.5), (r_min(), 1.5)] {
        let m = CauchyBornHex::new(a, lj(rc)).expect("valid");
        let mut worst = 0.0f64;
        for f in FS {
            let p = m.piola(&f);
            let scale = m.elastic_constants()[0] * 0.01;
            for k in 0..4 {
                let h = 1e-6;
                let (mut fp, mut fm) = (f, f);
                fp[k] += h;
                fm[k] -= h;
                let fd = (m.energy_density(&fp) - m.energy_density(&fm)) / (2.0 * h);
                worst = worst.max((fd - p[k]).abs() / p[k].abs().max(scale));
            }
        }
        println!("a {a:.4}, cutoff {rc}: max |P − ∂W/∂F (central FD)| relative {worst:.2e}");
        assert!(worst < 1e-7, "{worst}");
    }
}

#[test]
fn nearest_neighbours_at_the_minimum_match_the_closed_form() {
    let a = r_min();
    let m = CauchyBornHex::new(a, lj(1.5)).expect("valid"); // √3 a = 1.94 > 1.5: nearest neighbours only
    let k = 72.0 / 2f64.powf(1.0 / 3.0); // φ''(2^{1/6} σ) ε/σ²
    assert!((k - 57.146).abs() < 1e-3);
    let (_, _, d2) = lj(1.5).eval(a);
    assert!((d2 - k).abs() < 1e-12 * k, "{d2} vs {k}");
    let mu = 3f64.sqrt() * k / 4.0;
    let [c11, c12, c66] = m.elastic_constants();
    let err = [(c11 - 3.0 * mu), (c12 - mu), (c66 - mu)]
        .iter()
        .fold(0.0f64, |e, v| e.max(v.abs()))
        / mu;
    println!(
        "NN LJ at r_min: k = {k:.6}, μ = √3k/4 = {mu:.6}; C11 {c11:.6}, C12 {c12:.6}, C66 {c66:.6} (max rel err {err:.1e}); residual stress {:.1e}",
        m.reference_stress()
    );
    assert!(err < 1e-13, "{err}");
    assert!(m.reference_stress().abs() < 1e-12 * mu);
    assert_eq!(
        m.lame(),
        (c12 - m.reference_stress(), c66 + m.reference_stress())
    );
    // The tangent of P at F = I is the closed form: ∂P_xx/∂F_xx = C11, ∂P_xx/∂F_yy = C12, ∂P_xy/∂F_xy = C66.
    let h = 1e-6;
    let dp = |k: usize| {
        let (mut fp, mut fm) = ([1.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]);
        fp[k] += h;
        fm[k] -= h;
        let (pp, pm) = (m.piola(&fp), m.piola(&fm));
        [0, 1, 2, 3].map(|c| (pp[c] - pm[c]) / (2.0 * h))
    };
    let (d_xx, d_yy, d_xy) = (dp(0), dp(3), dp(1));
    for (got, want) in [
        (d_xx[0], c11),
        (d_yy[0], c12),
        (d_xy[1], c66),
        (d_yy[3], c11),
    ] {
        assert!((got - want).abs() < 1e-6 * c11, "{got} vs {want}");
    }
    // With the 2.5σ cutoff the lattice at r_min carries a (tensile) residual stress.
    let m25 = CauchyBornHex::new(a, lj(2.5)).expect("valid");
    println!(
        "LJ cutoff 2.5 at r_min: C = {:?}, residual stress t = {:.6}, effective Lamé {:?}",
        m25.elastic_constants(),
        m25.reference_stress(),
        m25.lame()
    );
    assert!(m25.reference_stress() > 0.0);
}

/// Force on the atoms below a horizontal cut from the atoms above, per atom of a row (one atom per row
/// below, every atom above), for the lattice deformed by F.
fn cut_force(m: &CauchyBornHex, f: &[f64; 4]) -> [f64; 2] {
    let a = m.a;
    let hy = 0.5 * 3f64.sqrt() * a;
    let pair = m.pair;
    let rc = pair.cutoff();
    let reach = (rc / (a * 0.5)).ceil() as i64 + 2;
    let pos = |i: i64, n: i64| {
        let x = [a * (i as f64 + 0.5 * n as f64), hy * n as f64];
        [f[0] * x[0] + f[1] * x[1], f[2] * x[0] + f[3] * x[1]]
    };
    let mut total = [0.0; 2];
    for n_lo in -reach..=0 {
        // One representative atom of row n_lo (translation invariance along the row).
        let xi = pos(0, n_lo);
        for n_hi in 1..=reach {
            for i in -4 * reach..=4 * reach {
                let xj = pos(i, n_hi);
                let d = [xj[0] - xi[0], xj[1] - xi[1]];
                let r = d[0].hypot(d[1]);
                let (_, d1, _) = pair.eval(r);
                // Force on i from j: φ'(r) (x_j − x_i)/r.
                total[0] += d1 * d[0] / r;
                total[1] += d1 * d[1] / r;
            }
        }
    }
    total
}

#[test]
fn bond_forces_across_a_horizontal_cut_equal_the_piola_traction() {
    let mut worst = 0.0f64;
    for (a, rc) in [(r_min(), 2.5), (r_min(), 1.5), (1.08, 3.0)] {
        let m = CauchyBornHex::new(a, lj(rc)).expect("valid");
        for f in FS {
            let p = m.piola(&f);
            let t = [p[1] * a, p[3] * a]; // P·ŷ per atom of a row (row period a)
            let c = cut_force(&m, &f);
            let scale = m.elastic_constants()[0] * a;
            let e = (c[0] - t[0]).abs().max((c[1] - t[1]).abs()) / scale;
            assert!(
                f == FS[0] || t[0].hypot(t[1]) > 1e-3 * scale,
                "trivial traction"
            );
            worst = worst.max(e);
        }
    }
    println!("atomistic cut force vs a P·ŷ: max relative difference {worst:.2e} (scale C11·a)");
    assert!(worst < 1e-14, "{worst}");
}

#[test]
fn plane_material_variant_is_hyperelastic_and_keeps_the_temperature() {
    let m = CauchyBornHex::new(r_min(), lj(2.5)).expect("valid");
    let mat = PlaneMaterial::CauchyBorn(m);
    let mut s = PointState::reference(0.3);
    let f = FS[1];
    let p = mat.update(&mut s, &f, 0.01);
    assert_eq!(p, m.piola(&f));
    assert_eq!(s.f, f);
    assert_eq!(s.temperature, 0.3);
    assert!((s.work - m.energy_density(&f)).abs() < 1e-15);
    // Cauchy stress is symmetric (σ_xy from both off-diagonal products) and σ = P Fᵀ / J.
    let j = f[0] * f[3] - f[1] * f[2];
    let syx = (p[2] * f[0] + p[3] * f[1]) / j;
    assert!((syx - s.sigma[3]).abs() < 1e-12 * s.sigma[0].abs().max(1.0));
    // Objectivity: P(R F) = R P(F).
    let (c, sn) = (0.6f64, 0.8f64);
    let rf = [
        c * f[0] - sn * f[2],
        c * f[1] - sn * f[3],
        sn * f[0] + c * f[2],
        sn * f[1] + c * f[3],
    ];
    let prf = m.piola(&rf);
    let rp = [
        c * p[0] - sn * p[2],
        c * p[1] - sn * p[3],
        sn * p[0] + c * p[2],
        sn * p[1] + c * p[3],
    ];
    let e = (0..4).map(|k| (prf[k] - rp[k]).abs()).fold(0.0, f64::max);
    assert!(e < 1e-12, "{e}");
    assert!((m.energy_density(&rf) - m.energy_density(&f)).abs() < 1e-12);
    // Reference state: zero strain energy.
    assert_eq!(m.energy_density(&[1.0, 0.0, 0.0, 1.0]), 0.0);
    // Invalid parameters are refused.
    assert!(CauchyBornHex::new(-1.0, lj(2.5)).is_err());
    assert!(CauchyBornHex::new(1.0, lj(f64::NAN)).is_err());
}
