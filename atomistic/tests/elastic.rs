//! Issue 11: Cauchy–Born elastic constants of the EAM potentials (atomistic/src/elastic.rs)
//! against LAMMPS's own finite-strain constants of the same potentials.
//!
//! * committed: `tests/data/elastic_lammps.txt`, made by `tests/lammps/elastic/make.sh`
//!   (`lmp` on `in.elastic`): C11, C12, C44 of bcc Fe (Mendelev 2003, `eam/fs`) and fcc Cu
//!   (Mishin 2001, `eam/alloy`) at LAMMPS's zero-pressure a, with the strains ±1e-6 and ±1e-4;
//! * live: the same script run now (skips with a message when `lmp` is missing, fails when
//!   `ATP_CI=1`);
//! * independent: P = ∂W/∂F and A = ∂P/∂F by central differences, rotation invariants, the
//!   [110] shear relations, the plane-strain reduction, the zero-pressure a and the energy per
//!   atom against LAMMPS.
//!
//! Units: Å, eV, GPa (LAMMPS bar × 1e-4). LAMMPS converts eV/Å³ to bar with 1.6021765e6, the
//! Rust code to GPa with 160.21766208: the comparisons of the same finite-difference protocol
//! convert with [`LMP_OVER_RUST`] (7.6e-8).

use std::path::{Path, PathBuf};
use std::process::Command;

use atomistic::elastic::{
    orientation, CubicLattice, EamCrystal, Mat3, Stiffness, EV_PER_A3_IN_GPA, LAMMPS_METAL_NKTV2P,
};
use atomistic::{Eam, EamStyle};

const POT: &str = "/usr/share/lammps/potentials";

/// LAMMPS GPa per Rust GPa for the same eV/Å³.
const LMP_OVER_RUST: f64 = LAMMPS_METAL_NKTV2P * 1e-4 / EV_PER_A3_IN_GPA;

/// One row of `elastic_lammps.txt`.
#[derive(Debug, Clone)]
struct Row {
    pot: String,
    style: String,
    elem: String,
    lat: String,
    a: f64,
    eps: f64,
    c: [f64; 3],
    pe_atom: f64,
    pressure_bar: f64,
}

fn parse(text: &str) -> (String, Vec<Row>) {
    let mut version = String::new();
    let mut rows = Vec::new();
    for l in text.lines() {
        if l.starts_with('#') || l.trim().is_empty() {
            continue;
        }
        if let Some(v) = l.strip_prefix("lmp_version ") {
            version = v.to_string();
            continue;
        }
        let w: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(w.len(), 12, "bad row `{l}`");
        let f = |k: usize| -> f64 {
            w[k].parse()
                .unwrap_or_else(|_| panic!("`{}` in `{l}`", w[k]))
        };
        rows.push(Row {
            pot: w[0].into(),
            style: w[1].into(),
            elem: w[2].into(),
            lat: w[3].into(),
            a: f(5),
            eps: f(6),
            c: [f(7), f(8), f(9)],
            pe_atom: f(10),
            pressure_bar: f(11),
        });
    }
    assert!(version.starts_with("LAMMPS ("), "no lmp_version line");
    assert_eq!(rows.len(), 4, "expected Fe and Cu at two strains");
    (version, rows)
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn eam_of(pot: &str, style: &str, elem: &str) -> Eam {
    let st = match style {
        "eam/fs" => EamStyle::Fs,
        "eam/alloy" => EamStyle::Alloy,
        s => panic!("style {s}"),
    };
    Eam::setfl(&Path::new(POT).join(pot), st, &[elem.to_string()]).expect("potential")
}

fn lattice_of(lat: &str) -> CubicLattice {
    match lat {
        "bcc" => CubicLattice::Bcc,
        "fcc" => CubicLattice::Fcc,
        l => panic!("lattice {l}"),
    }
}

fn fe() -> Eam {
    eam_of("Fe_mm.eam.fs", "eam/fs", "Fe")
}
fn cu() -> Eam {
    eam_of("Cu_mishin1.eam.alloy", "eam/alloy", "Cu")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Every check of one table against the Rust code; returns the worst relative differences
/// (analytic vs LAMMPS at eps = 1e-6, same protocol vs LAMMPS at both strains).
fn check_rows(rows: &[Row]) -> (f64, f64) {
    let (mut worst_an, mut worst_fd) = (0.0f64, 0.0f64);
    for r in rows {
        let eam = eam_of(&r.pot, &r.style, &r.elem);
        let x = EamCrystal::new(&eam, lattice_of(&r.lat), 0).expect("crystal");
        // The lattice constant: LAMMPS's zero pressure is the Rust one to round-off.
        let eq = x.equilibrium(r.a * 1.001).expect("equilibrium");
        assert!(
            rel(eq.a, r.a) < 1e-14,
            "{}: a Rust {} LAMMPS {}",
            r.pot,
            eq.a,
            r.a
        );
        assert!(
            eq.pressure.abs() < 1e-10,
            "{}: p(a0) {} GPa",
            r.pot,
            eq.pressure
        );
        // The unstrained crystal: pressure and energy per atom at LAMMPS's a.
        let p = x.pressure(r.a).expect("p");
        assert!(
            (p - r.pressure_bar * 1e-4).abs() < 1e-10,
            "{}: p Rust {p} GPa LAMMPS {} bar",
            r.pot,
            r.pressure_bar
        );
        let e = x.energy(r.a, &IDENTITY).expect("energy");
        assert!(
            (e - r.pe_atom).abs() < 1e-12,
            "{}: energy per atom Rust {e} LAMMPS {}",
            r.pot,
            r.pe_atom
        );
        // The same finite-strain protocol: identical splines ⇒ agreement to round-off / eps.
        let fd = x.elastic_constants_fd(r.a, r.eps).expect("fd");
        let fdv = [fd.c11(), fd.c12(), fd.c44()];
        for k in 0..3 {
            let d = rel(fdv[k] * LMP_OVER_RUST, r.c[k]);
            worst_fd = worst_fd.max(d);
            assert!(
                d < 1e-7,
                "{} eps {}: C[{k}] Rust-fd {} LAMMPS {} (rel {d:e})",
                r.pot,
                r.eps,
                fdv[k] * LMP_OVER_RUST,
                r.c[k]
            );
        }
        // The analytic constants (what the plate uses) within 1e-4 of LAMMPS's at eps = 1e-6.
        if r.eps == 1e-6 {
            let an = x.elastic_constants(r.a).expect("analytic");
            let anv = [an.c11(), an.c12(), an.c44()];
            for k in 0..3 {
                let d = rel(anv[k], r.c[k]);
                worst_an = worst_an.max(d);
                println!(
                    "{} C{}: Rust {:.10} GPa, LAMMPS {:.10} GPa, rel {d:.2e}",
                    r.pot,
                    ["11", "12", "44"][k],
                    anv[k],
                    r.c[k]
                );
                assert!(
                    d < 1e-4,
                    "{}: C[{k}] Rust {} LAMMPS {} (rel {d:e})",
                    r.pot,
                    anv[k],
                    r.c[k]
                );
            }
        }
    }
    (worst_an, worst_fd)
}

const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

#[test]
fn committed_lammps_constants() {
    let text = std::fs::read_to_string(root().join("tests/data/elastic_lammps.txt")).expect("data");
    let (version, rows) = parse(&text);
    let (an, fd) = check_rows(&rows);
    println!("committed ({version}): analytic vs LAMMPS(1e-6) worst rel {an:.2e}; same protocol worst rel {fd:.2e}");
}

fn have_lmp() -> bool {
    let ok = Command::new("lmp")
        .arg("-h")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "lmp (Debian package lammps) is missing in CI"
        );
        eprintln!("SKIP: lmp not found (install lammps lammps-data); the live LAMMPS elastic-constant comparison did not run");
    }
    ok
}

#[test]
fn live_lammps_constants() {
    if !have_lmp() {
        return;
    }
    let d = std::env::temp_dir().join(format!("atp-elastic-live-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp");
    let out = d.join("elastic_lammps.txt");
    let st = Command::new(root().join("tests/lammps/elastic/make.sh"))
        .arg(&out)
        .arg(d.join("raw.txt"))
        .status()
        .expect("run make.sh");
    assert!(st.success(), "make.sh failed");
    let (version, rows) = parse(&std::fs::read_to_string(&out).expect("live output"));
    let (an, fd) = check_rows(&rows);
    println!("live ({version}): analytic vs LAMMPS(1e-6) worst rel {an:.2e}; same protocol worst rel {fd:.2e}");
    // The committed table is what this lmp prints.
    let (_, committed) = parse(
        &std::fs::read_to_string(root().join("tests/data/elastic_lammps.txt")).expect("data"),
    );
    for (l, c) in rows.iter().zip(&committed) {
        for k in 0..3 {
            assert!(
                rel(l.c[k], c.c[k]) < 1e-12,
                "{} live {:?} committed {:?}",
                l.pot,
                l.c,
                c.c
            );
        }
        assert!(rel(l.a, c.a) < 1e-15);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A general deformation gradient (stretch, shear, rotation; det ≈ 1.0).
fn f_general() -> Mat3 {
    [
        [1.012, 0.007, -0.004],
        [-0.003, 0.991, 0.009],
        [0.005, -0.006, 1.004],
    ]
}

#[test]
fn stress_is_the_derivative_of_the_energy() {
    for (eam, lat, a) in [
        (fe(), CubicLattice::Bcc, 2.8553),
        (cu(), CubicLattice::Fcc, 3.615),
    ] {
        let x = EamCrystal::new(&eam, lat, 0).expect("crystal");
        let om = x.volume_per_atom(a);
        for f in [IDENTITY, f_general()] {
            let p = x.piola(a, &f).expect("P");
            let pmax = p
                .iter()
                .flatten()
                .fold(0.0f64, |m, v| m.max(v.abs()))
                .max(1e-3);
            let h = 1e-6;
            let mut worst = 0.0f64;
            for i in 0..3 {
                for j in 0..3 {
                    let (mut fp, mut fm) = (f, f);
                    fp[i][j] += h;
                    fm[i][j] -= h;
                    let fd =
                        (x.energy(a, &fp).unwrap() - x.energy(a, &fm).unwrap()) / (2.0 * h) / om;
                    worst = worst.max((fd - p[i][j]).abs() / pmax);
                }
            }
            println!("{lat:?} F {:?}: max |dW/dF/Ω − P| / max|P| = {worst:.2e} (max|P| {pmax:.3e} eV/Å³)", f[0]);
            assert!(worst < 1e-6, "{lat:?}: {worst:e}");
        }
    }
}

#[test]
fn tangent_is_the_derivative_of_the_stress() {
    for (eam, lat, a) in [
        (fe(), CubicLattice::Bcc, 2.8553),
        (cu(), CubicLattice::Fcc, 3.615),
    ] {
        let x = EamCrystal::new(&eam, lat, 0).expect("crystal");
        let f = f_general();
        let t = x.tangent(a, &f).expect("A");
        let tmax = t
            .iter()
            .flatten()
            .flatten()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let h = 1e-7;
        let mut worst = 0.0f64;
        for k in 0..3 {
            for l in 0..3 {
                let (mut fp, mut fm) = (f, f);
                fp[k][l] += h;
                fm[k][l] -= h;
                let (pp, pm) = (x.piola(a, &fp).unwrap(), x.piola(a, &fm).unwrap());
                for i in 0..3 {
                    for j in 0..3 {
                        let fd = (pp[i][j] - pm[i][j]) / (2.0 * h);
                        worst = worst.max((fd - t[i][j][k][l]).abs() / tmax);
                    }
                }
            }
        }
        println!("{lat:?}: max |ΔP/ΔF − A| / max|A| = {worst:.2e} (max|A| {tmax:.3} eV/Å³)");
        assert!(worst < 1e-5, "{lat:?}: {worst:e}");
    }
}

/// At zero pressure the analytic constants are the limit of the finite-strain ones; Cu's
/// tables are smooth on the ±1e-5 scale, Fe's show the knots of its C¹ splines.
#[test]
fn finite_strain_constants_converge_to_the_analytic_ones() {
    for (eam, lat, a0, eps, tol) in [
        (cu(), CubicLattice::Fcc, 3.615, 1e-5, 1e-8),
        (fe(), CubicLattice::Bcc, 2.855, 1e-6, 2e-5),
        (fe(), CubicLattice::Bcc, 2.855, 1e-7, 1e-8),
    ] {
        let x = EamCrystal::new(&eam, lat, 0).expect("crystal");
        let a = x.equilibrium(a0).expect("eq").a;
        let an = x.elastic_constants(a).expect("an");
        let fd = x.elastic_constants_fd(a, eps).expect("fd");
        let mut worst = 0.0f64;
        for v in 0..6 {
            for d in 0..6 {
                worst = worst.max((fd.c[v][d] - an.c[v][d]).abs() / an.c11());
            }
        }
        println!("{lat:?} eps {eps:e}: max |C_fd − C| / C11 = {worst:.2e}");
        assert!(worst < tol, "{lat:?} eps {eps}: {worst:e}");
        assert!(an.cubic_deviation() < 1e-10 * an.c11(), "{:?}", an.c);
    }
}

#[test]
fn equilibrium_lattice_constant_and_cohesive_energy() {
    for (eam, lat, a0, e_ref) in [
        (fe(), CubicLattice::Bcc, 2.9, -4.122),
        (cu(), CubicLattice::Fcc, 3.5, -3.54),
    ] {
        let x = EamCrystal::new(&eam, lat, 0).expect("crystal");
        let eq = x.equilibrium(a0).expect("eq");
        println!("{lat:?}: {eq:?}; density {:.6} amu/Å³", x.density(eq.a));
        assert!((eq.energy_per_atom - e_ref).abs() < 5e-4, "{eq:?}");
        assert!(eq.pressure.abs() < 1e-10, "{eq:?}");
        // The bulk modulus from p(a) by central differences: B = −(a/3) dp/da.
        let h = 1e-6 * eq.a;
        let dpda = (x.pressure(eq.a + h).unwrap() - x.pressure(eq.a - h).unwrap()) / (2.0 * h);
        let b = -eq.a / 3.0 * dpda;
        let c = x.elastic_constants(eq.a).unwrap();
        assert!(
            rel(b, eq.bulk_modulus) < 1e-5,
            "B fd {b} analytic {}",
            eq.bulk_modulus
        );
        assert!(rel((c.c11() + 2.0 * c.c12()) / 3.0, eq.bulk_modulus) < 1e-13);
        // The energy is a minimum there.
        let e = |s: f64| x.energy(eq.a * s, &IDENTITY).unwrap();
        assert!(e(1.001) > eq.energy_per_atom && e(0.999) > eq.energy_per_atom);
    }
    // The published values: Mendelev Fe a = 2.8553 Å, Mishin Cu a = 3.615 Å.
    let a_fe = EamCrystal::new(&fe(), CubicLattice::Bcc, 0)
        .unwrap()
        .equilibrium(2.8)
        .unwrap()
        .a;
    assert!((a_fe - 2.8553).abs() < 1e-4, "{a_fe}");
    let a_cu = EamCrystal::new(&cu(), CubicLattice::Fcc, 0)
        .unwrap()
        .equilibrium(3.7)
        .unwrap()
        .a;
    assert!((a_cu - 3.615).abs() < 1e-3, "{a_cu}");
}

fn constants(eam: &Eam, lat: CubicLattice, a0: f64) -> Stiffness {
    let x = EamCrystal::new(eam, lat, 0).expect("crystal");
    x.elastic_constants(x.equilibrium(a0).unwrap().a).unwrap()
}

#[test]
fn rotated_constants_keep_the_invariants() {
    for (eam, lat, a0) in [
        (fe(), CubicLattice::Bcc, 2.855),
        (cu(), CubicLattice::Fcc, 3.615),
    ] {
        let c = constants(&eam, lat, a0);
        let (c11, c12, c44) = (c.c11(), c.c12(), c.c44());
        let tol = 1e-12 * c11;
        let t = c.tensor();
        let trace_ijij = |t: &[[[[f64; 3]; 3]; 3]; 3]| -> f64 {
            (0..3)
                .flat_map(|i| (0..3).map(move |j| (i, j)))
                .map(|(i, j)| t[i][j][i][j])
                .sum()
        };
        for (x, y, z) in [
            ([1, 0, 0], [0, 1, 0], [0, 0, 1]),
            ([1, -1, 0], [1, 1, 0], [0, 0, 1]),
            ([1, 1, -2], [-1, 1, 0], [1, 1, 1]),
            ([1, 2, 3], [-2, 1, 0], [-3, -6, 5]),
        ] {
            let r = c.oriented(x, y, z).expect("orientation");
            assert!((r.bulk_modulus() - c.bulk_modulus()).abs() < tol, "{x:?}");
            assert!((trace_ijij(&r.tensor()) - trace_ijij(&t)).abs() < 10.0 * tol);
            // Back to the cubic axes: Qᵀ.
            let q = orientation(x, y, z).unwrap();
            let mut qt = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    qt[i][j] = q[j][i];
                }
            }
            let back = r.rotated(&qt);
            for v in 0..6 {
                for d in 0..6 {
                    assert!((back.c[v][d] - c.c[v][d]).abs() < tol, "{x:?} {v}{d}");
                }
            }
        }
        // x = [1 −1 0], y = [1 1 0]: C'11 = (C11 + C12)/2 + C44, C'12 = (C11 + C12)/2 − C44,
        // C'66 = (C11 − C12)/2 (the [110] shear constant), C'33 = C11, C'44 = C'55 = C44.
        let r = c.oriented([1, -1, 0], [1, 1, 0], [0, 0, 1]).unwrap();
        let m = 0.5 * (c11 + c12);
        for (got, want) in [
            (r.c[0][0], m + c44),
            (r.c[1][1], m + c44),
            (r.c[0][1], m - c44),
            (r.c[5][5], 0.5 * (c11 - c12)),
            (r.c[2][2], c11),
            (r.c[3][3], c44),
            (r.c[4][4], c44),
            (r.c[0][2], c12),
            (r.c[0][5], 0.0),
            (r.c[1][5], 0.0),
        ] {
            assert!((got - want).abs() < tol, "{got} {want}");
        }
        // z = [111]: C'33 = (C11 + 2C12 + 4C44)/3.
        let r = c.oriented([1, 1, -2], [-1, 1, 0], [1, 1, 1]).unwrap();
        assert!((r.c[2][2] - (c11 + 2.0 * c12 + 4.0 * c44) / 3.0).abs() < tol);
    }
}

#[test]
fn plane_strain_stiffness_of_fe() {
    let c = constants(&fe(), CubicLattice::Bcc, 2.855);
    let tol = 1e-12 * c.c11();
    let p = c
        .oriented([1, 0, 0], [0, 1, 0], [0, 0, 1])
        .unwrap()
        .plane_strain();
    let want = [
        [c.c11(), c.c12(), 0.0],
        [c.c12(), c.c11(), 0.0],
        [0.0, 0.0, c.c44()],
    ];
    println!("Fe x=[100] y=[010]: {:?}, zz row {:?} (GPa)", p.c, p.zz);
    for i in 0..3 {
        for j in 0..3 {
            assert!((p.c[i][j] - want[i][j]).abs() < tol);
        }
    }
    assert!((p.zz[0] - c.c12()).abs() < tol && p.zz[2].abs() < tol);
    let p = c
        .oriented([1, -1, 0], [1, 1, 0], [0, 0, 1])
        .unwrap()
        .plane_strain();
    println!("Fe x=[1-10] y=[110]: {:?}, zz row {:?} (GPa)", p.c, p.zz);
    let m = 0.5 * (c.c11() + c.c12());
    let want = [
        [m + c.c44(), m - c.c44(), 0.0],
        [m - c.c44(), m + c.c44(), 0.0],
        [0.0, 0.0, 0.5 * (c.c11() - c.c12())],
    ];
    for i in 0..3 {
        for j in 0..3 {
            assert!((p.c[i][j] - want[i][j]).abs() < tol, "{i}{j}");
        }
    }
    // A general orientation couples shear and normal in-plane: C'16 ≠ 0, still symmetric.
    let p = c
        .oriented([1, 2, 3], [-2, 1, 0], [-3, -6, 5])
        .unwrap()
        .plane_strain();
    assert!(p.c[0][2].abs() > 1.0, "{:?}", p.c);
    for i in 0..3 {
        for j in 0..3 {
            assert_eq!(p.c[i][j], p.c[j][i]);
        }
    }
}

#[test]
fn bad_orientations_and_types_are_refused() {
    let e = orientation([1, 1, 0], [1, 0, 0], [0, 0, 1])
        .unwrap_err()
        .to_string();
    assert!(e.contains("not orthogonal") && e.contains("x·y = 1"), "{e}");
    let e = orientation([0, 1, 0], [1, 0, 0], [0, 0, 1])
        .unwrap_err()
        .to_string();
    assert!(e.contains("left-handed"), "{e}");
    let e = orientation([0, 0, 0], [1, 0, 0], [0, 0, 1])
        .unwrap_err()
        .to_string();
    assert!(e.contains("zero vector"), "{e}");
    let eam = fe();
    assert!(EamCrystal::new(&eam, CubicLattice::Bcc, 1).is_err());
    let x = EamCrystal::new(&eam, CubicLattice::Bcc, 0).unwrap();
    assert!(x.energy(2.855, &[[0.0; 3]; 3]).is_err());
    assert!(x.elastic_constants(-1.0).is_err());
}
