//! Wave absorption by the 2D hexagonal THK boundary (issue 5, "Strip, full kernels").
//!
//! A harmonic hexagonal strip, M = 32 atoms per row (periodic along x), 24 rows, THK ghost rows top and
//! bottom driven by the kernels applied to the total displacement (no coarse part); a radial Wagner–Liu-type
//! packet starts at rest in the middle. The all-atom reference pads the strip by T/(2δt) + 4 rows on each side
//! so nothing comes back in time. Harness: `tests/common/hex_strip.rs`.

mod common {
    pub mod hex_strip;
}

use bridge::thk::{stability_probe, KernelForm, Side, Taper, ThkKernel2d};
use common::hex_strip::*;

#[test]
fn full_kernels_reproduce_the_all_atom_reference() {
    let steps = (T_END / DT).round() as usize;
    let strip = Strip::new(lattice(), 0, ROWS);
    let u0 = packet(&strip);
    let e0 = strip.energy(&u0, &vec![0.0; u0.len()], 0, ROWS);
    let reference = reference(steps);
    let scale = u0.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let fixed = run(&strip, &u0, steps, None);
    let fixed_spurious = spurious(&strip, &fixed, &reference, e0);
    let left_ref = strip.energy(&reference.0, &reference.1, 0, ROWS) / e0;
    println!("energy left in the MD rows, reference: {left_ref:.3e}; fixed ghosts: spurious {fixed_spurious:.3e}");
    assert!(fixed_spurious > 0.5, "{fixed_spurious}");
    for form in [KernelForm::Velocity, KernelForm::Displacement] {
        let (kb, kt) = full_kernels(steps, form);
        let r = run(&strip, &u0, steps, Some((&kb, &kt)));
        let s = spurious(&strip, &r, &reference, e0);
        let du =
            r.u.iter()
                .zip(&reference.0)
                .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        println!(
            "{form:?}, full kernels (J = M/2, t_c = T): spurious {s:.3e}, max |u − u_ref| / max |u0| = {:.3e}, \
             energy left {:.3e}; THK/force flops {:.1}",
            du / scale,
            strip.energy(&r.u, &r.v, 0, ROWS) / e0,
            r.thk_flops as f64 / r.force_flops as f64
        );
        assert!(s <= 1e-8, "{s}");
        assert!(du / scale <= 1e-10, "{}", du / scale);
    }
}

#[test]
fn spurious_energy_table() {
    let (t, split, plain) = table(0, true);
    print!("{t}");
    let at = |cells: &[Cell], j: Option<usize>, tc: Option<f64>| {
        cells
            .iter()
            .find(|c| c.j == j && c.t_c == tc && c.taper == Taper::Abrupt)
            .map(|c| c.spurious)
            .expect("cell")
    };
    // Every static-split truncation stays bounded: no cell holds more energy than the initial state (the
    // plain form at t_c = 5 does: 1.27 E0).
    for c in &split {
        assert!(
            c.energy_left < 1.0,
            "J {:?} t_c {:?}: {}",
            c.j,
            c.t_c,
            c.energy_left
        );
    }
    // Moderate truncations reach 1e-2 with the static-split kernel; the plain one stays far above.
    assert!(at(&split, None, Some(40.0)) <= 1e-2);
    assert!(at(&split, Some(8), Some(40.0)) <= 1e-2);
    assert!(at(&split, None, Some(40.0)) * 10.0 < at(&plain, None, Some(40.0)));
    // The Fourier evaluation keeps all offsets at the flop cost of a few: cheaper than J = 4 in real space.
    for f in split
        .iter()
        .filter(|c| c.fourier && c.taper == Taper::Abrupt)
    {
        let j4 = split
            .iter()
            .find(|c| c.j == Some(4) && c.t_c == f.t_c && c.taper == Taper::Abrupt)
            .map(|c| c.flops_ratio)
            .expect("cell");
        assert!(f.flops_ratio < j4, "{} vs {j4}", f.flops_ratio);
    }
    // The Bartlett taper costs accuracy at equal t_c (it is for stability, tested in bridge::thk).
    let bart = |tc| {
        split
            .iter()
            .find(|c| c.fourier && c.taper == Taper::Bartlett && c.t_c == tc)
            .map(|c| c.spurious)
            .expect("cell")
    };
    assert!(bart(Some(80.0)) <= 1e-2 && bart(Some(80.0)) > at(&split, None, Some(80.0)));
    // The cells that reach 1e-2 are stable: 2000 MD steps (10 t_c past the kernel) end below E0, while the
    // plain form at the same truncation grows.
    let lat = lattice();
    let k = |side, form: Option<KernelForm>| match form {
        None => ThkKernel2d::numeric_split(&lat, side, DT, 40.0).expect("split"),
        Some(f) => ThkKernel2d::numeric(&lat, side, DT, 40.0, f).expect("plain"),
    };
    for (form, j) in [
        (None, None),
        (None, Some(8)),
        (Some(KernelForm::Velocity), None),
    ] {
        let b = k(Side::Bottom, form).truncated(None, j).expect("trunc");
        let t = k(Side::Top, form).truncated(None, j).expect("trunc");
        let p = stability_probe(&lat, &b, &t, 12, 2000).expect("probe");
        println!("probe t_c = 40, J = {j:?}, {form:?}: {p:?}");
        assert_eq!(p.grew(), form.is_some(), "{p:?}");
    }
    // Untruncated, both are exact.
    assert!(at(&split, None, None) <= 1e-8);
}
