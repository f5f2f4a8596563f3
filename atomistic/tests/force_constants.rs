//! Issue 11: harmonic force constants from the engine's own forces by central differences
//! (`atomistic::force_constants`).
//!
//! * 2D hexagonal LJ lattice, nearest neighbours (cutoff 1.5 σ as scenes/lattice2d.toml): the FD
//!   blocks equal the closed form K(n) = φ''(a) n⊗n + φ'(a)/a (I − n⊗n) per bond (written out here,
//!   independently of the bridge's `HexLattice`), to the FD error; the error falls as h² (Central2)
//!   and as h⁴ (Central4).
//! * bcc Fe, EAM (`Fe_mm.eam.fs`), layers normal to y = \[010\], 6 × 4 cells per layer: range 4 layers
//!   (5.71 Å; the density cutoff 4.2 Å would allow 8.4 Å), acoustic sum rule and symmetry to the FD
//!   error, in-layer translation invariance (circulant blocks), two stencils agree.

use std::path::Path;

use atomistic::{
    layered_force_constants, Eam, EamStyle, Group, LayerSpec, LayeredForceConstants, LjCut,
    ManyBody, Md, SimBox, Stencil, System, Units,
};

const POT: &str = "/usr/share/lammps/potentials";

/// The hex strip of the coupled runs (atp HexEngine: atom i of row r at x = (i + r/2 + 1/4)a,
/// y = r·a√3/2), M atoms per row, P rows, periodic in x and y.
fn hex_md(m: usize, p: usize) -> (Md, LayerSpec, f64) {
    let a = 2f64.powf(1.0 / 6.0);
    let h = a * 3f64.sqrt() / 2.0;
    let l = m as f64 * a;
    let mut x = vec![];
    for r in 0..p {
        for i in 0..m {
            let xx = (i as f64 + 0.5 * r as f64 + 0.25) * a;
            x.extend_from_slice(&[xx.rem_euclid(l), r as f64 * h]);
        }
    }
    let n = m * p;
    let sys = System::new(
        2,
        x,
        vec![1.0; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    let bx = SimBox::new(
        2,
        [0.0, -0.5 * h, -0.5],
        [l, (p as f64 - 0.5) * h, 0.5],
        [true, true, true],
    )
    .unwrap();
    let pot = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 1.5, false).unwrap());
    let md = Md::new(sys, bx, Units::Lj, pot, 0.3, 0.005, 1).unwrap();
    let spec = LayerSpec {
        normal: 1,
        advance: [0.5 * a, h, 0.0],
        cell: [a, 1.0],
        cells: [m, 1],
        basis: vec![[0.25 * a, 0.0, 0.0]],
    };
    (md, spec, a)
}

/// Closed-form nearest-neighbour blocks Φ_0, Φ_1 of the hex strip (top side), LJ ε = σ = 1.
fn hex_analytic(m: usize, a: f64) -> (Vec<f64>, Vec<f64>) {
    let d1 = 4.0 * (-12.0 / a.powi(13) + 6.0 / a.powi(7));
    let d2 = 4.0 * (156.0 / a.powi(14) - 42.0 / a.powi(8));
    let (kr, kt) = (d2, d1 / a);
    let s = 3f64.sqrt() / 2.0;
    let bonds: [(i64, i64, [f64; 2]); 6] = [
        (1, 0, [1.0, 0.0]),
        (-1, 0, [-1.0, 0.0]),
        (0, 1, [0.5, s]),
        (-1, 1, [-0.5, s]),
        (0, -1, [-0.5, -s]),
        (1, -1, [0.5, -s]),
    ];
    let n = 2 * m;
    let (mut p0, mut p1) = (vec![0.0; n * n], vec![0.0; n * n]);
    for i in 0..m {
        for (di, dr, u) in bonds {
            let k = [
                kr * u[0] * u[0] + kt * (1.0 - u[0] * u[0]),
                (kr - kt) * u[0] * u[1],
                (kr - kt) * u[0] * u[1],
                kr * u[1] * u[1] + kt * (1.0 - u[1] * u[1]),
            ];
            let j = (i as i64 + di).rem_euclid(m as i64) as usize;
            for c in 0..2 {
                for d in 0..2 {
                    p0[(2 * i + c) * n + 2 * i + d] += k[2 * c + d];
                    if dr == 0 {
                        p0[(2 * i + c) * n + 2 * j + d] -= k[2 * c + d];
                    } else if dr == 1 {
                        p1[(2 * i + c) * n + 2 * j + d] -= k[2 * c + d];
                    }
                }
            }
        }
    }
    (p0, p1)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn hex_lj_force_constants_equal_the_closed_form() {
    let m = 8;
    let (mut md, spec, a) = hex_md(m, 8);
    let x_before = md.sys.x.clone();
    let (p0, p1) = hex_analytic(m, a);
    let kr = p0.iter().fold(0.0_f64, |s, x| s.max(x.abs()));
    let mut errs = vec![];
    for (h, st) in [
        (1e-4, Stencil::Central2),
        (2e-4, Stencil::Central2),
        (1e-3, Stencil::Central4),
        (3e-4, Stencil::Central4),
    ] {
        let fc = layered_force_constants(&mut md, &spec, h, st).unwrap();
        assert_eq!(md.sys.x, x_before, "positions restored bit for bit");
        assert_eq!(fc.range(), 1);
        assert_eq!(fc.dofs_per_layer(), 2 * m);
        let e0 = max_diff(fc.block(0).unwrap(), &p0);
        let e1 = max_diff(fc.block(1).unwrap(), &p1);
        let err = e0.max(e1);
        println!(
            "hex LJ, M = {m}, {st:?} h = {h:e}: max |Φ_FD − Φ_analytic| = {err:.2e} ε/σ² \
             (scale {kr:.3}); asymmetry {:.2e}, ASR residue {:.2e}, reference |f| {:.1e}",
            fc.asymmetry, fc.asr_residual, fc.reference_force
        );
        assert!(fc.asr_residual < 1e-6 * kr, "{}", fc.asr_residual);
        errs.push(err);
    }
    // Central2: error ∝ h² (×4 for 2h, within 20 %); Central4: h⁴ (1e-3 → 3e-4: ≈ 1/120).
    let ratio = errs[1] / errs[0];
    assert!((3.2..4.8).contains(&ratio), "h² scaling: ratio {ratio}");
    assert!(errs[0] < 1e-6 * kr, "{}", errs[0]);
    assert!(errs[2] < 1e-8 * kr, "{}", errs[2]);
    assert!(errs[3] < 1e-10 * kr, "{}", errs[3]);
    // The bottom side is the transpose.
    let fc = layered_force_constants(&mut md, &spec, 1e-3, Stencil::Central4).unwrap();
    let r = fc.reversed();
    let n = 2 * m;
    for i in 0..n {
        for j in 0..n {
            assert_eq!(
                r.block(1).unwrap()[i * n + j],
                fc.block(1).unwrap()[j * n + i]
            );
        }
    }
}

/// A bcc Fe crystal, cubic orientation, mx × ny × mz cells, sites at the lattice points.
fn fe_md(mx: usize, ny: usize, mz: usize) -> (Md, LayerSpec) {
    let eam = Eam::setfl(
        &Path::new(POT).join("Fe_mm.eam.fs"),
        EamStyle::Fs,
        &["Fe".to_string()],
    )
    .unwrap();
    let a = 2.855;
    let mass = eam.masses[0];
    let mut x = vec![];
    for k in 0..mz {
        for j in 0..ny {
            for i in 0..mx {
                for b in [[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]] {
                    x.extend_from_slice(&[
                        (i as f64 + b[0]) * a,
                        (j as f64 + b[1]) * a,
                        (k as f64 + b[2]) * a,
                    ]);
                }
            }
        }
    }
    let n = x.len() / 3;
    let sys = System::new(
        3,
        x,
        vec![mass; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    let bx = SimBox::new(
        3,
        [-0.25 * a; 3],
        [
            (mx as f64 - 0.25) * a,
            (ny as f64 - 0.25) * a,
            (mz as f64 - 0.25) * a,
        ],
        [true; 3],
    )
    .unwrap();
    let md = Md::new(sys, bx, Units::Metal, ManyBody::Eam(eam), 0.3, 0.001, 1).unwrap();
    let spec = LayerSpec {
        normal: 1,
        advance: [0.5 * a, 0.5 * a, 0.5 * a],
        cell: [a, a],
        cells: [mx, mz],
        basis: vec![[0.0, 0.0, 0.0]],
    };
    (md, spec)
}

/// Largest deviation of the blocks from circulant form over the cells (in-layer translation).
fn circulant_defect(fc: &LayeredForceConstants) -> f64 {
    let n = fc.dofs_per_layer();
    let [mx, mz] = fc.cells;
    let nc = fc.components;
    let mut worst = 0.0_f64;
    for (_, m) in &fc.blocks {
        for ix in 0..mx {
            for iz in 0..mz {
                let s = ix * mz + iz;
                for jx in 0..mx {
                    for jz in 0..mz {
                        let t = jx * mz + jz;
                        let t0 = ((jx + mx - ix) % mx) * mz + (jz + mz - iz) % mz;
                        for c in 0..nc {
                            for d in 0..nc {
                                let a = m[(s * nc + c) * n + t * nc + d];
                                let b = m[c * n + t0 * nc + d];
                                worst = worst.max((a - b).abs());
                            }
                        }
                    }
                }
            }
        }
    }
    worst
}

#[test]
fn bcc_fe_eam_force_constants() {
    // 6 × 4 cells per layer (the engine needs periodic edges ≥ 2 (r_c + skin) = 11.2 Å: 4 cells), 8 cells
    // = 16 layers along y (range 5 needs > 10).
    let (mut md, spec) = fe_md(6, 8, 4);
    let t0 = std::time::Instant::now();
    let mut fc = layered_force_constants(&mut md, &spec, 2e-3, Stencil::Central4).unwrap();
    let took = t0.elapsed().as_secs_f64();
    // The splined tables (dr = 5.3e-4 Å) have a discontinuous second derivative at their knots: a step
    // below a few dr resolves the piecewise stiffness (measured: h = 1e-4 Å Central2 differs from
    // h = 2e-3 Å Central4 by 1.2e-2 eV/Å², 1.2e-3 of the scale), steps ≥ 1e-3 Å average over the knots
    // and agree with each other to ≈ 5e-4 eV/Å².
    let fc2 = layered_force_constants(&mut md, &spec, 2e-3, Stencil::Central2).unwrap();
    let fc3 = layered_force_constants(&mut md, &spec, 1e-4, Stencil::Central2).unwrap();
    let scale = fc.scale;
    let dh = fc
        .blocks
        .iter()
        .zip(&fc2.blocks)
        .fold(0.0_f64, |m, (a, b)| m.max(max_diff(&a.1, &b.1)));
    let dsmall = fc
        .blocks
        .iter()
        .zip(&fc3.blocks)
        .fold(0.0_f64, |m, (a, b)| m.max(max_diff(&a.1, &b.1)));
    let circ = circulant_defect(&fc);
    println!(
        "bcc Fe EAM, 6×4 cells/layer, 16 layers: range R = {} layers, {} dofs/layer, built in {took:.2} s \
         (Central4, h = 2e-3 Å); scale max|Φ| = {scale:.4} eV/Å², reference |f| = {:.1e} eV/Å; \
         asymmetry {:.2e}, ASR residue {:.2e}, circulant defect {circ:.2e} eV/Å²; \
         |Φ(Central4, 2e-3) − Φ(Central2, 2e-3)| = {dh:.2e}, − Φ(Central2, 1e-4)| = {dsmall:.2e} eV/Å²",
        fc.range(),
        fc.dofs_per_layer(),
        fc.reference_force,
        fc.asymmetry,
        fc.asr_residual,
    );
    // 2 × 4.2 Å density cutoff allows 5 layers (7.14 Å) but no pair of sites 5 layers apart shares a
    // neighbour within 4.2 Å: measured range 4 (5.71 Å).
    assert_eq!(fc.range(), 4);
    assert_eq!(fc.dofs_per_layer(), 72);
    assert!(fc.reference_force < 1e-10, "{}", fc.reference_force);
    assert!(fc.asymmetry < 1e-6 * scale, "{}", fc.asymmetry);
    assert!(fc.asr_residual < 1e-7 * scale, "{}", fc.asr_residual);
    assert!(circ < 1e-7 * scale, "{circ}");
    assert!(dh < 1e-4 * scale, "{dh}");
    assert!(dsmall < 3e-3 * scale, "{dsmall}");
    // The outermost block is small but not zero; nothing past it.
    let last = fc
        .block(4)
        .unwrap()
        .iter()
        .fold(0.0_f64, |m, x| m.max(x.abs()));
    assert!(last > 1e-6 * scale && last < 0.1 * scale, "{last}");
    let before = fc.enforce_acoustic_sum_rule();
    let after = fc.asr_defect();
    println!("ASR defect before enforcement {before:.2e}, after {after:.2e} eV/Å²");
    assert!(after <= before, "{after} vs {before}");
    // A box too short along y for the range is refused.
    let (mut short, spec) = fe_md(6, 4, 4);
    let e = layered_force_constants(&mut short, &spec, 1e-3, Stencil::Central4).unwrap_err();
    assert!(e.to_string().contains("alias"), "{e}");
}
