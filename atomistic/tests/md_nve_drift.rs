//! Issue 3: NVE energy drift of an LJ fcc crystal (lj units, `fcc 0.8442`, 4×4×4 cells =
//! 256 atoms, `lj/cut 2.5`, T = 0.1, dt = 0.005, skin 0.3) over 10 000 steps:
//! `max_t |E(t) − E(0)| / |E(0)| ≤ 1e-5`, E = pe + ke (total), sampled every 10 steps, with
//! `pair_modify shift yes` (energy continuous at the cutoff); the unshifted potential is run
//! too and bounded more loosely (see there).
//! Run with `--release` (well under a second there).

use atomistic::{create_velocities, Group, Lattice, LjCut, ManyBody, Md, System, Units};

fn drift(shift: bool, tol: f64) -> f64 {
    let lat = Lattice::from_lammps("fcc", 0.8442, Units::Lj).unwrap();
    let (sb, x) = lat.fill_block([0.0, 4.0, 0.0, 4.0, 0.0, 4.0]).unwrap();
    let n = x.len() / 3;
    let mut sys = System::new(
        3,
        x,
        vec![1.0; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    create_velocities(&mut sys, Units::Lj, 0.1, 87287);
    let pot = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, shift).unwrap());
    let mut md = Md::new(sys, sb, Units::Lj, pot, 0.3, 0.005, 1).unwrap();
    let mut e = Vec::new();
    md.run(10_000, 10, |t| e.push(t.etotal)).unwrap();
    let e0 = e[0];
    let worst = e.iter().fold(0.0f64, |m, &v| m.max((v - e0).abs())) / e0.abs();
    let end = ((e[e.len() - 1] - e0) / e0).abs();
    eprintln!(
        "lj/cut 2.5 shift {shift}: {n} atoms, T0 = 0.1, 10 000 steps of 0.005: E0 = {e0:.12} per atom, max |ΔE|/|E0| = {worst:.3e}, end {end:.3e}, list builds {}",
        md.list.builds
    );
    assert_eq!(md.step, 10_000);
    assert!(worst <= tol, "relative energy drift {worst:e} > {tol:e}");
    worst
}

#[test]
fn nve_drift_lj_fcc_t01_unshifted() {
    // Without `pair_modify shift` the energy jumps by E(r_c) = −0.0163 each time a pair crosses
    // the cutoff (the 4th/5th fcc shells at 2.375/2.655 straddle r_c = 2.5); measured 2.2e-4,
    // a property of the truncated potential, not of the integrator: bounded loosely here.
    drift(false, 1e-3);
}

#[test]
fn nve_drift_lj_fcc_t01_shifted() {
    // The bound (measured 9.3e-6, deterministic).
    drift(true, 1e-5);
}
