//! Issue 11 (part): the plate's elastic constants computed from the MD potential
//! (`continuum.material.kind = "cauchy_born"`), measured in the RKPM plate.
//!
//! `scenes/continuum/fe-plate-wave.toml`: a 3 mm plane-strain bcc-Fe plate (Mendelev
//! `Fe_mm.eam.fs`, h = 20 µm, SCNI) driven on one edge by a longitudinal velocity ramp v₀ = 1 m/s
//! over τ = 40 ns; probes every 0.2 mm on the centre lines. Four runs: piston on the left edge
//! (front along x) or the bottom edge (along y), crystal x = [100], y = [010] or x = [1-10],
//! y = [110]. The measured front speed is compared with the speeds computed here, independently
//! of the code under test, from `atomistic::elastic` (C11, C12, C44 and the density of the
//! crystal at its zero-pressure a): √(C11/ρ) along ⟨100⟩, √((C11 + C12 + 2C44)/(2ρ)) along
//! ⟨110⟩ — 12.9 % apart.
//!
//! **How the arrival is measured.** At each probe the front's arrival time is its centroid,
//! t_c = t − u(t)/v₀ read on the plateau (averaged over [t½ + 0.75τ, t½ + 1.25τ], t½ the time v
//! crosses v₀/2): t_c is the first moment of the acceleration pulse, and the first moment of a
//! pulse in a linear dispersive medium travels at the group velocity of the k → 0 limit, which
//! for the RK discretisation (linearly consistent: the patch test) is the continuum's c exactly.
//! The speed is the least-squares slope of probe position against t_c over the 6 probes
//! (0.2 … 1.2 mm: a 1 mm = 50 h baseline; edge and corner waves reach the probes only after the
//! averaging window). The half-amplitude time t½ itself is not used for the speed: the dispersive
//! tail of the ramp's kinks runs through it and moves it by up to ±1.5 % of the speed at this
//! spacing (it converges with h: 0.01 % at h = 10 µm).
//!
//! **Tolerance: 0.5 %.** An error of a quarter particle spacing in the front position at each end
//! of the 50 h baseline is (h/4 + h/4)/50h = 1 % of the slope; the centroid locates the front well
//! inside that, and 0.5 % is still 25 times smaller than the ⟨100⟩/⟨110⟩ difference. Measured:
//! ≤ 5e-4. Each measured speed must also be more than 10 % away from the other direction's
//! prediction, so the test fails for a plate whose constants are not rotated (or not read from the
//! potential).
//!
//! Needs the release binary (`ATP_BIN`, tests/lib.rs) and Debian `lammps-data`
//! (/usr/share/lammps/potentials).

use atomistic::elastic::{CubicLattice, EamCrystal, AMU_PER_A3_IN_KG_PER_M3};
use atomistic::{Eam, EamStyle};
use atp_tests::{atp, atp_cmd, scene, summary, TempDir};
use std::ffi::OsString;
use std::path::Path;

const POT: &str = "/usr/share/lammps/potentials/Fe_mm.eam.fs";
/// Piston velocity (m/s) and ramp (s) of the shipped scene.
const V0: f64 = 1.0;
const TAU: f64 = 4e-8;
/// Relative tolerance on the measured front speed (module documentation).
const TOL: f64 = 5e-3;

/// √(C11/ρ) and √((C11 + C12 + 2C44)/(2ρ)) (m/s) of Mendelev Fe at its zero-pressure a, straight
/// from `atomistic::elastic` (GPa × 1e9, amu/Å³ × 1660.5390666).
fn fe_speeds() -> (f64, f64) {
    let eam = Eam::setfl(Path::new(POT), EamStyle::Fs, &["Fe".to_string()]).expect("Fe_mm");
    let x = EamCrystal::new(&eam, CubicLattice::Bcc, 0).expect("crystal");
    let a = x.equilibrium(2.8).expect("a0").a;
    let c = x.elastic_constants(a).expect("C");
    let rho = x.density(a) * AMU_PER_A3_IN_KG_PER_M3;
    (
        (c.c11() * 1e9 / rho).sqrt(),
        ((c.c11() + c.c12() + 2.0 * c.c44()) * 0.5e9 / rho).sqrt(),
    )
}

/// The probes file: reference positions (m) from its header and the rows (t, then u_x, u_y, v_x,
/// v_y per probe).
fn probes(out: &Path) -> (Vec<[f64; 2]>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(out.join("probes.csv")).expect("probes.csv");
    let mut lines = text.lines();
    let head = lines.next().expect("header");
    let list = head
        .split("(m): ")
        .nth(1)
        .and_then(|s| s.split(';').next())
        .expect("positions in the header");
    let pos: Vec<[f64; 2]> = list
        .split("] [")
        .map(|p| {
            let v: Vec<f64> = p
                .trim_matches(|c| c == '[' || c == ']')
                .split(',')
                .map(|x| x.trim().parse().expect("position"))
                .collect();
            [v[0], v[1]]
        })
        .collect();
    let cols = lines.next().expect("column names");
    assert!(cols.starts_with("t_s,u_x_0"), "{cols}");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().expect("number")).collect())
        .collect();
    assert!(rows.iter().all(|r| r.len() == 1 + 4 * pos.len()));
    (pos, rows)
}

/// Runs the scene with `sets`; returns (summary, probe positions, rows).
fn run(name: &str, sets: &[String]) -> (serde_json::Value, Vec<[f64; 2]>, Vec<Vec<f64>>) {
    let d = TempDir::new(name);
    let mut args: Vec<OsString> = vec![
        "continuum-run".into(),
        scene("continuum/fe-plate-wave.toml").into(),
        "--out".into(),
        d.path().into(),
    ];
    for s in sets {
        args.push("--set".into());
        args.push(s.into());
    }
    let o = atp_cmd(&args).output().expect("start atp");
    assert!(
        o.status.success(),
        "{name}: {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let (pos, rows) = probes(d.path());
    (summary(d.path()), pos, rows)
}

/// (speed, per-probe centroid arrival times) along `axis` (0 x, 1 y) from the probes that lie on
/// the centre line crossed by that front (the other coordinate = 1.5 mm), as in the module
/// documentation.
fn front_speed(pos: &[[f64; 2]], rows: &[Vec<f64>], dt: f64, axis: usize) -> (f64, Vec<f64>) {
    let other = 1 - axis;
    let mut xs = Vec::new();
    let mut tc = Vec::new();
    for (k, p) in pos.iter().enumerate() {
        if (p[other] - 1.5e-3).abs() > 1e-9 || (p[axis] - 1.5e-3).abs() < 1e-9 {
            continue;
        }
        let (cu, cv) = (1 + 4 * k + axis, 1 + 4 * k + 2 + axis);
        // v is the leapfrog velocity at t − dt/2.
        let half = rows
            .windows(2)
            .find(|w| w[0][cv] < 0.5 * V0 && w[1][cv] >= 0.5 * V0)
            .map(|w| {
                let (t0, t1) = (w[0][0] - 0.5 * dt, w[1][0] - 0.5 * dt);
                t0 + (0.5 * V0 - w[0][cv]) / (w[1][cv] - w[0][cv]) * (t1 - t0)
            })
            .unwrap_or_else(|| panic!("probe {k} {p:?}: the front never arrives"));
        let window: Vec<f64> = rows
            .iter()
            .filter(|r| r[0] >= half + 0.75 * TAU && r[0] <= half + 1.25 * TAU)
            .map(|r| r[0] - r[cu] / V0)
            .collect();
        let last = rows.last().map_or(0.0, |r| r[0]);
        assert!(
            window.len() >= 5 && last >= half + 1.25 * TAU,
            "probe {k} {p:?}: the run ends before the plateau window ({} rows)",
            window.len()
        );
        xs.push(p[axis]);
        tc.push(window.iter().sum::<f64>() / window.len() as f64);
    }
    assert_eq!(xs.len(), 6, "probes on the centre line");
    let n = xs.len() as f64;
    let (mt, mx) = (tc.iter().sum::<f64>() / n, xs.iter().sum::<f64>() / n);
    let sxy: f64 = tc.iter().zip(&xs).map(|(t, x)| (t - mt) * (x - mx)).sum();
    let sxx: f64 = tc.iter().map(|t| (t - mt) * (t - mt)).sum();
    (sxy / sxx, tc)
}

#[test]
fn wave_fronts_in_the_fe_plate_travel_at_the_cauchy_born_speeds() {
    let (c100, c110) = fe_speeds();
    println!("Cauchy–Born (atomistic::elastic): c[100] = √(C11/ρ) = {c100:.3} m/s, c[110] = {c110:.3} m/s");
    let bottom = "continuum.essential=[{name=\"piston\", from=[0.0, 0.0], to=[3e-3, 0.0], kind=\"velocity\", velocity=[0.0, 1.0], ramp=4e-8}]".to_string();
    let rot = [
        "continuum.material.orientation_x=[1,-1,0]".to_string(),
        "continuum.material.orientation_y=[1,1,0]".to_string(),
    ];
    let cases: [(&str, usize, Vec<String>, f64, f64); 4] = [
        ("x=[100] y=[010], along x", 0, vec![], c100, c110),
        (
            "x=[100] y=[010], along y",
            1,
            vec![bottom.clone()],
            c100,
            c110,
        ),
        ("x=[1-10] y=[110], along x", 0, rot.to_vec(), c110, c100),
        (
            "x=[1-10] y=[110], along y",
            1,
            [rot.to_vec(), vec![bottom.clone()]].concat(),
            c110,
            c100,
        ),
    ];
    let mut failures = Vec::new();
    for (k, (what, axis, sets, want, other)) in cases.into_iter().enumerate() {
        let (s, pos, rows) = run(&format!("cb-plate-{k}"), &sets);
        let dt = s["dt_s"].as_f64().expect("dt_s");
        let (c, tc) = front_speed(&pos, &rows, dt, axis);
        let rel = c / want - 1.0;
        let m = &s["material"];
        let reported = m[if axis == 0 {
            "wave_speed_x_m_s"
        } else {
            "wave_speed_y_m_s"
        }][0]
            .as_f64()
            .unwrap_or(f64::NAN);
        println!(
            "{what}: measured {c:.2} m/s, Cauchy–Born {want:.2} m/s (rel {rel:+.2e}, tolerance {TOL:e}); runner's own figure {reported:.2} m/s; {} particles, dt {dt:.3e} s; centroid arrivals (ns) {:?}",
            s["particles"],
            tc.iter().map(|t| (t * 1e11).round() / 100.0).collect::<Vec<_>>()
        );
        if rel.abs() > TOL {
            failures.push(format!("{what}: {c} m/s vs {want} m/s (rel {rel:e})"));
        }
        if (c / other - 1.0).abs() < 0.1 {
            failures.push(format!(
                "{what}: {c} m/s is within 10 % of the other direction's {other} m/s"
            ));
        }
        if (reported / want - 1.0).abs() > 1e-9 {
            failures.push(format!(
                "{what}: summary reports {reported} m/s, not {want}"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// `atp check` shows what the potential gives: the cubic constants, the rotated 3×3 and the
/// density, as computed here from `atomistic::elastic`.
#[test]
fn check_shows_the_computed_stiffness_and_density() {
    let path = scene("continuum/fe-plate-wave.toml");
    for (sets, row0) in [
        (vec![], "244.3065   145.3243     0.0000"),
        (
            vec![
                "--set",
                "continuum.material.orientation_x=[1,-1,0]",
                "--set",
                "continuum.material.orientation_y=[1,1,0]",
            ],
            "311.1654    78.4655     0.0000",
        ),
    ] {
        let mut args: Vec<OsString> = vec!["check".into(), path.clone().into()];
        args.extend(sets.iter().map(Into::into));
        let o = atp(&args);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let eam = Eam::setfl(Path::new(POT), EamStyle::Fs, &["Fe".to_string()]).expect("Fe_mm");
        let x = EamCrystal::new(&eam, CubicLattice::Bcc, 0).expect("crystal");
        let a = x.equilibrium(2.8).expect("a0").a;
        let c = x.elastic_constants(a).expect("C");
        let rho = x.density(a) * AMU_PER_A3_IN_KG_PER_M3;
        let want = [
            format!("a = {a:.6} Å (zero pressure"),
            format!("density {rho:.3} kg/m³"),
            format!(
                "cubic C11 {:.3}, C12 {:.3}, C44 {:.3} GPa",
                c.c11(),
                c.c12(),
                c.c44()
            ),
            row0.to_string(),
        ];
        for w in &want {
            assert!(out.contains(w.as_str()), "`{w}` missing from:\n{out}");
        }
        let material: Vec<&str> = out
            .lines()
            .skip_while(|l| !l.starts_with("material cauchy_born"))
            .take(6)
            .collect();
        println!("{}", material.join("\n"));
    }
}

/// Bad input of the new material: one line naming the key, exit 2, nothing run.
#[test]
fn bad_cauchy_born_input_is_one_line_and_exit_2() {
    let path = scene("continuum/fe-plate-wave.toml");
    for (set, expected) in [
        (
            "continuum.material.potential=no_such.eam.fs",
            "continuum.material.potential `no_such.eam.fs`: no such file",
        ),
        (
            "continuum.material.style=eam",
            "continuum.material.style `eam`: expected `eam/fs` or `eam/alloy`",
        ),
        (
            "continuum.material.style=eam/alloy",
            "continuum.material.style = \"eam/alloy\": the file",
        ),
        (
            "continuum.material.orientation_y=[1,1,0]",
            "continuum.material.orientation_y = [1, 1, 0]: not orthogonal to orientation_x = [1, 0, 0]",
        ),
        (
            "continuum.material.orientation_x=[0,0,0]",
            "continuum.material.orientation_x = [0, 0, 0]",
        ),
        ("continuum.material.lattice=hcp", "continuum.material.lattice `hcp`"),
        ("continuum.material.element=Cu", "continuum.material.element"),
        (
            "continuum.material.lattice_constant=-1.0",
            "continuum.material.lattice_constant = -1",
        ),
        (
            "continuum.material.density=7874.0",
            "key `continuum.material.density`: not with kind = \"cauchy_born\"",
        ),
        (
            "continuum.material.orientation_z=[0,0,1]",
            "key `continuum.material.orientation_z`: unknown field `orientation_z`",
        ),
    ] {
        for cmd in ["continuum-run", "check"] {
            let d = TempDir::new("cb-bad");
            let mut args: Vec<OsString> = vec![cmd.into(), path.clone().into()];
            if cmd == "continuum-run" {
                args.extend(["--out".into(), d.path().into()]);
            }
            args.extend(["--set".into(), set.into()]);
            let o = atp(&args);
            let err = String::from_utf8_lossy(&o.stderr);
            println!("{cmd} --set {set}: {}", err.trim());
            assert_eq!(o.status.code(), Some(2), "{cmd} {set}: {err}");
            assert_eq!(err.trim().lines().count(), 1, "{cmd} {set}: {err}");
            assert!(err.contains(expected), "{cmd} {set}: `{err}` lacks `{expected}`");
            if cmd == "continuum-run" {
                assert!(
                    !d.join("summary.json").exists() && !d.join("probes.csv").exists(),
                    "{set}: output written"
                );
            } else {
                assert!(o.stdout.is_empty(), "{set}: check printed {:?}", o.stdout);
            }
        }
    }
}
