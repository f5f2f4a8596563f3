//! Issue 11: the anisotropic plane-strain material (continuum/src/anisotropic.rs).
//!
//! Patch-style checks of the law at a point (a uniform strain field gives the same F at every
//! point, so the stress field is uniform and equals C·ε), St. Venant–Kirchhoff frame
//! indifference, the isotropic special case against `ElasticPlane`, P = ∂W/∂F, the wave speeds,
//! and the refusal of invalid stiffnesses. Stiffness numbers: Cauchy–Born of Mendelev Fe
//! (atomistic/tests/elastic.rs prints them), GPa.

use continuum::anisotropic::{AnisotropicError, AnisotropicPlane};
use continuum::ElasticPlane;

/// Mendelev Fe at zero pressure, GPa (Cauchy–Born, atomistic::elastic).
const C11: f64 = 244.30652888764072;
const C12: f64 = 145.32428532047064;
const C44: f64 = 116.34995228149371;
/// bcc Fe mass density, amu/Å³ (55.845 amu per a³/2, a = 2.855324860793764 Å).
const RHO: f64 = 4.797862;

fn fe_100() -> [[f64; 3]; 3] {
    [[C11, C12, 0.0], [C12, C11, 0.0], [0.0, 0.0, C44]]
}

/// A general (triclinic-looking) in-plane stiffness: Fe rotated by 30° about z by hand.
fn general() -> [[f64; 3]; 3] {
    [
        [300.0, 90.0, 25.0],
        [90.0, 260.0, -18.0],
        [25.0, -18.0, 70.0],
    ]
}

fn strains() -> Vec<[f64; 4]> {
    vec![
        [1.001, 0.0, 0.0, 1.0],
        [1.0, 0.002, 0.0, 1.0],
        [1.0, 0.0, -0.0015, 0.999],
        [1.0007, 0.0011, -0.0004, 0.9993],
        [0.97, 0.04, 0.02, 1.03],
    ]
}

#[test]
fn uniform_strain_gives_c_times_epsilon_small_strain() {
    let m = AnisotropicPlane::new(general(), false)
        .unwrap()
        .with_zz([80.0, 70.0, 5.0])
        .unwrap();
    let c = general();
    for f in strains() {
        // A uniform displacement gradient u = (F − I)X: the same F at every point of a patch.
        let e = [f[0] - 1.0, f[3] - 1.0, f[1] + f[2]];
        let (p, w, s) = m.stress(&f);
        for i in 0..3 {
            let want: f64 = (0..3).map(|j| c[i][j] * e[j]).sum();
            let got = [s[0], s[1], s[3]][i];
            assert!(
                (got - want).abs() <= 1e-15 * want.abs().max(1e-300) * 4.0,
                "σ_{i}: {got} vs {want}"
            );
        }
        let szz = 80.0 * e[0] + 70.0 * e[1] + 5.0 * e[2];
        assert!((s[2] - szz).abs() <= 1e-15 * szz.abs() * 4.0);
        // P = σ, symmetric; W = ½ ε·C·ε.
        assert_eq!(p, [s[0], s[3], s[3], s[1]]);
        let want_w = 0.5 * (s[0] * e[0] + s[1] * e[1] + s[3] * e[2]);
        assert_eq!(w, want_w);
        assert!(w > 0.0);
    }
    // Superposition: the response is linear in ε.
    let (a, b) = (strains()[1], strains()[2]);
    let sum = [
        a[0] + b[0] - 1.0,
        a[1] + b[1],
        a[2] + b[2],
        a[3] + b[3] - 1.0,
    ];
    let (sa, sb, ss) = (m.stress(&a).2, m.stress(&b).2, m.stress(&sum).2);
    for k in 0..4 {
        assert!((ss[k] - sa[k] - sb[k]).abs() < 1e-13, "{k}");
    }
}

#[test]
fn stress_is_the_derivative_of_the_energy() {
    for finite in [false, true] {
        let m = AnisotropicPlane::new(general(), finite).unwrap();
        let f = [1.02, 0.03, -0.01, 0.97];
        let (p, _, _) = m.stress(&f);
        for k in 0..4 {
            let h = 1e-6;
            let (mut fp, mut fm) = (f, f);
            fp[k] += h;
            fm[k] -= h;
            let fd = (m.stress(&fp).1 - m.stress(&fm).1) / (2.0 * h);
            assert!(
                (fd - p[k]).abs() < 1e-7 * p[k].abs().max(1.0),
                "finite {finite} k {k}: {fd} {}",
                p[k]
            );
        }
    }
}

#[test]
fn isotropic_case_is_elastic_plane() {
    for finite in [false, true] {
        let iso = ElasticPlane::new(200.0, 0.29, finite).unwrap();
        let an = AnisotropicPlane::isotropic(iso.lambda, iso.mu, finite).unwrap();
        for f in strains() {
            let (p1, w1, s1) = iso.stress(&f);
            let (p2, w2, s2) = an.stress(&f);
            for k in 0..4 {
                assert!(
                    (p1[k] - p2[k]).abs() < 1e-12 * 200.0,
                    "P {k}: {p1:?} {p2:?}"
                );
                assert!(
                    (s1[k] - s2[k]).abs() < 1e-12 * 200.0,
                    "σ {k}: {s1:?} {s2:?}"
                );
            }
            assert!((w1 - w2).abs() < 1e-12 * w1.abs().max(1e-6), "{w1} {w2}");
        }
    }
}

fn rot(t: f64) -> [f64; 4] {
    [t.cos(), -t.sin(), t.sin(), t.cos()]
}

/// A · B for 2×2 matrices stored [xx, xy, yx, yy].
fn mul(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    ]
}

#[test]
fn st_venant_kirchhoff_is_frame_indifferent() {
    let m = AnisotropicPlane::new(general(), true)
        .unwrap()
        .with_zz([80.0, 70.0, 5.0])
        .unwrap();
    for f in strains() {
        let (p, w, s) = m.stress(&f);
        for t in [0.3, 1.7, -2.9] {
            let q = rot(t);
            let (pq, wq, sq) = m.stress(&mul(&q, &f));
            // W(QF) = W(F), P(QF) = Q P(F), σ(QF) = Q σ(F) Qᵀ, σ_zz unchanged.
            // Round-off of E = ½(FᵀF − I) is ~1e-16 absolute: W to ~1e-16·|S|.
            assert!((wq - w).abs() < 1e-15 * 300.0, "{wq} {w}");
            let qp = mul(&q, &p);
            for k in 0..4 {
                assert!((pq[k] - qp[k]).abs() < 1e-12, "P {k}");
            }
            let sm = [s[0], s[3], s[3], s[1]];
            let qt = [q[0], q[2], q[1], q[3]];
            let qsq = mul(&mul(&q, &sm), &qt);
            for (got, want) in [
                (sq[0], qsq[0]),
                (sq[1], qsq[3]),
                (sq[3], qsq[1]),
                (sq[2], s[2]),
            ] {
                assert!((got - want).abs() < 1e-12, "σ {got} {want}");
            }
        }
    }
    // A pure rotation is stress free for SVK, not for the small-strain law.
    let q = rot(0.2);
    let (p, w, _) = m.stress(&q);
    assert!(
        p.iter().all(|v| v.abs() < 1e-12) && w.abs() < 1e-12,
        "{p:?}"
    );
    let small = AnisotropicPlane::new(general(), false).unwrap();
    assert!(small.stress(&q).1 > 1e-3);
}

#[test]
fn wave_speeds_of_a_cubic_crystal() {
    let m = AnisotropicPlane::new(fe_100(), false).unwrap();
    let [(px, sx), (py, sy)] = m.wave_speeds_xy(RHO).unwrap();
    let tol = 1e-13;
    assert!(((px * px * RHO) - C11).abs() < tol * C11);
    assert!(((sx * sx * RHO) - C44).abs() < tol * C11);
    assert_eq!((px, sx), (py, sy));
    // Along [110]: (C11 + C12 + 2C44)/2 and (C11 − C12)/2.
    let (p, s) = m.wave_speeds(RHO, [1.0, 1.0]).unwrap();
    let (l, t) = (0.5 * (C11 + C12 + 2.0 * C44), 0.5 * (C11 - C12));
    assert!((p * p * RHO - l).abs() < tol * C11, "{} {l}", p * p * RHO);
    assert!((s * s * RHO - t).abs() < tol * C11, "{} {t}", s * s * RHO);
    // Fe is stiffest along [110] in the (001) plane (C11 − C12 − 2C44 < 0).
    let cmax = m.max_wave_speed(RHO).unwrap();
    assert!((cmax - p).abs() < 1e-12 * p, "{cmax} {p}");
    // The same crystal in x = [1−10], y = [110] axes: the x wave is the [110] one.
    let m = 0.5 * (C11 + C12);
    let r = AnisotropicPlane::new(
        [
            [m + C44, m - C44, 0.0],
            [m - C44, m + C44, 0.0],
            [0.0, 0.0, t],
        ],
        false,
    )
    .unwrap();
    let [(rx, rsx), _] = r.wave_speeds_xy(RHO).unwrap();
    assert!((rx - p).abs() < 1e-13 * p && (rsx - s).abs() < 1e-13 * s);
    assert!((r.max_wave_speed(RHO).unwrap() - cmax).abs() < 1e-12 * cmax);
    // A general stiffness: the maximum is at least every sampled speed.
    let g = AnisotropicPlane::new(general(), false).unwrap();
    let gmax = g.max_wave_speed(1.0).unwrap();
    for k in 0..1000 {
        let th = k as f64 * 0.00314159;
        let (p, _) = g.wave_speeds(1.0, [th.cos(), th.sin()]).unwrap();
        assert!(p <= gmax * (1.0 + 1e-12), "{th}: {p} > {gmax}");
    }
    assert!(matches!(
        g.wave_speeds(0.0, [1.0, 0.0]),
        Err(AnisotropicError::Density(_))
    ));
}

#[test]
fn invalid_stiffness_is_refused() {
    // C12 > C11: the strain (1, −1, 0) has negative energy.
    let e = AnisotropicPlane::new(
        [[100.0, 150.0, 0.0], [150.0, 100.0, 0.0], [0.0, 0.0, 50.0]],
        false,
    )
    .unwrap_err();
    match &e {
        AnisotropicError::NotPositiveDefinite {
            min_eigenvalue,
            eigenvector,
            ..
        } => {
            assert!((min_eigenvalue + 50.0).abs() < 1e-12, "{e}");
            assert!((eigenvector[0] + eigenvector[1]).abs() < 1e-12, "{e}");
        }
        other => panic!("{other}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("not positive definite") && msg.contains("smallest eigenvalue -5.0000"),
        "{msg}"
    );
    // Zero shear stiffness: semi-definite, refused too.
    assert!(matches!(
        AnisotropicPlane::new(
            [[100.0, 50.0, 0.0], [50.0, 100.0, 0.0], [0.0, 0.0, 0.0]],
            true
        ),
        Err(AnisotropicError::NotPositiveDefinite { .. })
    ));
    // Not symmetric.
    let e = AnisotropicPlane::new(
        [[100.0, 50.0, 1.0], [50.0, 100.0, 0.0], [0.0, 0.0, 30.0]],
        false,
    )
    .unwrap_err();
    assert!(
        matches!(e, AnisotropicError::NotSymmetric { row: 2, col: 0, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("not symmetric"));
    // Not finite.
    let mut c = fe_100();
    c[1][1] = f64::NAN;
    let e = AnisotropicPlane::new(c, false).unwrap_err();
    assert!(e.to_string().contains("`c[1][1]` = NaN"), "{e}");
    assert!(AnisotropicPlane::new(fe_100(), false)
        .unwrap()
        .with_zz([f64::INFINITY, 0.0, 0.0])
        .is_err());
    // Round-off asymmetry is accepted and symmetrised.
    let mut c = general();
    c[0][1] *= 1.0 + 1e-15;
    let m = AnisotropicPlane::new(c, false).unwrap();
    assert_eq!(m.c[0][1], m.c[1][0]);
}
