//! Issue 11: THK kernels from any potential — force constants from the MD engine's own forces by finite
//! differences (`atomistic::force_constants`), then static-split kernels of a layered lattice periodic
//! along the interface, per Fourier mode (`bridge::thk::ThkLayeredKernel`, `LayeredThk`).
//!
//! * 2D hexagonal LJ strip (scenes/lattice2d.toml: M = 32, a = 2^{1/6}σ, nearest neighbours, δt = 0.0264,
//!   t_c = 10.6): FD constants = `HexLattice::half_lattice` blocks (both sides); the layered kernel from the
//!   FD constants = `ThkKernel2d::numeric_split` per offset (static map and every lag); its history's ghost
//!   rows = `RowThk`'s on a random boundary history; real-space and Fourier evaluations and the lock-step
//!   split agree.
//! * bcc Fe, EAM (`Fe_mm.eam.fs`, a = 2.855 Å, metal units), x = \[100\], y = \[010\], z = \[001\], 6 × 4 cells
//!   per layer (the engine needs periodic edges ≥ 2(r_c + skin): Nz = 4, not 3): acoustic sum rule, the
//!   static rigid-translation gain, and absorption in a 3D slab MD with the layered kernels on both ends
//!   (a longitudinal and a transverse packet, energy left vs fixed ghosts).
//!
//! `cargo test --release -p bridge --test layered -- --nocapture` prints the figures. The tables are not
//! tests: `cargo run --release -p bridge --example layered_fe_tables -- absorption|harmonic|decay` runs
//! `fe_absorption_table` (against t_c, taper and offsets kept, with the THK's cost per MD step over the EAM
//! force computation, medians; ~5 min), `fe_harmonic_check` and `fe_kernel_decay` of this file.

use std::path::Path;

use atomistic::{
    layered_force_constants, Eam, EamStyle, Group, LayerSpec, LayeredForceConstants, LjCut,
    ManyBody, Md, SimBox, Stencil, System, Units,
};
use bridge::thk::{
    HexLattice, LayeredLattice, LayeredThk, RowThk, Side, Taper, ThkKernel2d, ThkLayeredKernel,
};

const POT: &str = "/usr/share/lammps/potentials";

// ---------------------------------------------------------------------------------------------------------
// Hexagonal LJ strip

const HEX_M: usize = 32;
const HEX_DT: f64 = 0.132 / 5.0;
const HEX_TC: f64 = 10.6;

fn hex_a() -> f64 {
    2f64.powf(1.0 / 6.0)
}

/// FD force constants of the hex strip as the coupled run builds it (atp HexEngine: x = (i + r/2 + 1/4)a,
/// y = r·a√3/2, `lj/cut` 1.5σ), M atoms per row, 8 rows periodic in y.
fn hex_fd(m: usize, h: f64, st: Stencil) -> LayeredForceConstants {
    let a = hex_a();
    let hr = a * 3f64.sqrt() / 2.0;
    let l = m as f64 * a;
    let p = 8;
    let mut x = vec![];
    for r in 0..p {
        for i in 0..m {
            let xx = (i as f64 + 0.5 * r as f64 + 0.25) * a;
            x.extend_from_slice(&[xx.rem_euclid(l), r as f64 * hr]);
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
        [0.0, -0.5 * hr, -0.5],
        [l, (p as f64 - 0.5) * hr, 0.5],
        [true, true, true],
    )
    .unwrap();
    let pot = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 1.5, false).unwrap());
    let mut md = Md::new(sys, bx, Units::Lj, pot, 0.3, 0.005, 1).unwrap();
    let spec = LayerSpec {
        normal: 1,
        advance: [0.5 * a, hr, 0.0],
        cell: [a, 1.0],
        cells: [m, 1],
        basis: vec![[0.25 * a, 0.0, 0.0]],
    };
    layered_force_constants(&mut md, &spec, h, st).unwrap()
}

fn layered_of(fc: &LayeredForceConstants) -> LayeredLattice {
    LayeredLattice::from_blocks(fc.inertia, fc.components, fc.cells, fc.basis, &fc.blocks).unwrap()
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
}

/// max |layered − kernel2d| over the static map and every lag and offset, and the scale max |kernel2d|.
fn compare_with_kernel2d(lay: &ThkLayeredKernel, k2: &ThkKernel2d) -> (f64, f64) {
    assert_eq!(lay.w(), 2);
    assert_eq!(lay.lags(), k2.lags());
    let g2 = k2.static_map.as_ref().expect("split");
    let (mut err, mut scale) = (0.0_f64, 0.0_f64);
    for (oi, &j) in k2.offsets.iter().enumerate() {
        let li = lay.offset_index([j, 0]).expect("offset");
        err = err.max(max_diff(lay.static_block(li), &g2[4 * oi..4 * oi + 4]));
        scale = scale.max(max_abs(&g2[4 * oi..4 * oi + 4]));
        for k in 0..k2.lags() {
            err = err.max(max_diff(lay.block(k, li), k2.block(k, oi)));
            scale = scale.max(max_abs(k2.block(k, oi)));
        }
    }
    (err, scale)
}

#[test]
fn hex_fd_constants_equal_the_analytic_blocks() {
    let a = hex_a();
    let lat = HexLattice::lennard_jones(1.0, 1.0, a, 1.0, HEX_M);
    for (h, st, tol) in [
        (1e-4, Stencil::Central2, 1e-6),
        (3e-4, Stencil::Central4, 1e-10),
    ] {
        let fc = hex_fd(HEX_M, h, st);
        for side in [Side::Top, Side::Bottom] {
            let want = lat.half_lattice(side).unwrap();
            let got = match side {
                Side::Top => fc.clone(),
                Side::Bottom => fc.reversed(),
            };
            assert_eq!(got.range(), 1);
            let mut err = 0.0_f64;
            let mut scale = 0.0_f64;
            for c in &want.couplings {
                err = err.max(max_diff(got.block(c.layer_offset).unwrap(), &c.matrix));
                scale = scale.max(max_abs(&c.matrix));
            }
            println!(
                "hex LJ M = {HEX_M}, {side:?}, {st:?} h = {h:e}: max |Φ_FD − Φ_analytic| = {err:.2e} \
                 (relative {:.2e}); ASR residue {:.2e}, asymmetry {:.2e}",
                err / scale,
                fc.asr_residual,
                fc.asymmetry
            );
            assert!(err < tol * scale, "{err}");
        }
    }
}

#[test]
fn hex_layered_kernel_reproduces_kernel2d_and_row_thk() {
    let a = hex_a();
    let lat = HexLattice::lennard_jones(1.0, 1.0, a, 1.0, HEX_M);
    let fc = hex_fd(HEX_M, 3e-4, Stencil::Central4);
    for side in [Side::Top, Side::Bottom] {
        let t0 = std::time::Instant::now();
        let k2 = ThkKernel2d::numeric_split(&lat, side, HEX_DT, HEX_TC).unwrap();
        let t2 = t0.elapsed().as_secs_f64();
        let fcs = match side {
            Side::Top => fc.clone(),
            Side::Bottom => fc.reversed(),
        };
        let t0 = std::time::Instant::now();
        let lay = ThkLayeredKernel::numeric_split(&layered_of(&fcs), HEX_DT, HEX_TC).unwrap();
        let tl = t0.elapsed().as_secs_f64();
        let (err, scale) = compare_with_kernel2d(&lay, &k2);
        // The same kernel from the analytic blocks: the layered construction alone (round-off).
        let exact = LayeredLattice::new(lat.half_lattice(side).unwrap(), [HEX_M, 1], 1).unwrap();
        let lay_exact = ThkLayeredKernel::numeric_split(&exact, HEX_DT, HEX_TC).unwrap();
        let (err_exact, _) = compare_with_kernel2d(&lay_exact, &k2);
        println!(
            "{side:?}: layered (FD constants) vs ThkKernel2d::numeric_split, M = {HEX_M}, K = {}: max |Δ| = \
             {err:.2e} (relative {:.2e}); from the analytic blocks {err_exact:.2e}; build {tl:.2} s vs {t2:.2} s",
            k2.lags() - 1,
            err / scale,
        );
        assert!(err < 1e-8 * scale, "{err}");
        assert!(err_exact < 1e-12 * scale, "{err_exact}");
        lay.validate().unwrap();
        assert!(lay.gain_defect() < 1e-9, "{}", lay.gain_defect());

        // Ghost rows on a random boundary history: LayeredThk = RowThk.
        let n = 2 * HEX_M;
        // SplitMix64 in [−½, ½).
        let mut rng = 0x1234_5678_9abc_def0_u64;
        let mut next = move || {
            rng = rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = rng;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut row = RowThk::new(&k2).unwrap();
        let mut four = LayeredThk::new(&lay).unwrap();
        let mut four_exact = LayeredThk::new(&lay_exact).unwrap();
        let mut real = LayeredThk::real(&lay_exact).unwrap();
        let (mut g1, mut g2, mut g3, mut g4) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let (mut e_fd, mut e_exact, mut e_real, mut sc) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        for _ in 0..k2.lags() + 40 {
            let u: Vec<f64> = (0..n).map(|_| 1e-2 * next()).collect();
            row.push(&u).unwrap();
            four.push(&u).unwrap();
            four_exact.push(&u).unwrap();
            real.push(&u).unwrap();
            row.ghost_into(&mut g1).unwrap();
            four.ghost_into(&mut g2).unwrap();
            four_exact.ghost_into(&mut g3).unwrap();
            real.ghost_into(&mut g4).unwrap();
            sc = sc.max(max_abs(&g1));
            e_fd = e_fd.max(max_diff(&g1, &g2));
            e_exact = e_exact.max(max_diff(&g1, &g3));
            e_real = e_real.max(max_diff(&g3, &g4));
        }
        println!(
            "{side:?}: ghost rows over {} random steps (scale {sc:.2e}): |layered(FD) − RowThk| = {e_fd:.2e}, \
             |layered(analytic) − RowThk| = {e_exact:.2e}, |real space − Fourier| = {e_real:.2e}",
            k2.lags() + 40
        );
        assert!(e_fd < 1e-8 * sc, "{e_fd}");
        assert!(e_exact < 1e-12 * sc, "{e_exact}");
        assert!(e_real < 1e-12 * sc, "{e_real}");
    }
}

#[test]
fn layered_lock_step_split_and_truncation() {
    // Small hex strip: history terms + near field = the per-step convolution; truncation and taper keep
    // the uniform gain; offsets lumped; the cache round-trips.
    let m = 8;
    let lat = HexLattice {
        k_transverse: 0.2,
        ..HexLattice::harmonic(1.0, 1.0, 1.0, m)
    };
    let ll = LayeredLattice::new(lat.half_lattice(Side::Top).unwrap(), [m, 1], 1).unwrap();
    let full = ThkLayeredKernel::numeric_split(&ll, 0.1, 4.0).unwrap();
    let n = 2 * m;
    for k in [
        full.clone(),
        full.truncated(Some(2.0), Some([1, 0])).unwrap(),
        full.truncated(Some(3.0), None)
            .unwrap()
            .tapered(Taper::Parzen),
    ] {
        k.validate().unwrap();
        assert!(k.gain_defect() < 1e-12, "{}", k.gain_defect());
        let n_sub = 4;
        let near = k.near_field(n_sub);
        let mut split = LayeredThk::new(&k).unwrap();
        let mut direct = LayeredThk::real(&k).unwrap();
        let row = |step: usize| -> Vec<f64> {
            (0..n)
                .map(|i| ((0.17 * step as f64 + 0.9 * i as f64).cos()) * 1e-2)
                .collect()
        };
        split.push(&row(0)).unwrap();
        direct.push(&row(0)).unwrap();
        let mut h = vec![0.0; n_sub * n];
        let (mut g, mut want) = (vec![0.0; n], vec![0.0; n]);
        let mut worst = 0.0_f64;
        for step in 0..12 {
            split.history_terms_into(n_sub, &mut h).unwrap();
            let mut current = vec![];
            for s in 1..=n_sub {
                let r = row(step * n_sub + s);
                current.extend_from_slice(&r);
                direct.push(&r).unwrap();
                direct.ghost_into(&mut want).unwrap();
                near.ghost_into(s, &current, &h[(s - 1) * n..s * n], &mut g)
                    .unwrap();
                worst = worst.max(max_diff(&g, &want));
            }
            for r in current.chunks_exact(n) {
                split.push(r).unwrap();
            }
        }
        println!(
            "offsets {}, lags {}: |history + near − direct| = {worst:.2e}",
            k.n_offsets(),
            k.lags()
        );
        assert!(worst < 1e-15, "{worst}");
    }
    let t = full.truncated(None, Some([1, 0])).unwrap();
    assert_eq!(t.offsets, vec![[0, 0], [1, 0], [-1, 0]]);
    // Cache: computed, then read back identical.
    let dir = std::env::temp_dir().join(format!("atp-layered-cache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (a, s1, path) = ThkLayeredKernel::cached(&dir, &ll, 0.1, 4.0).unwrap();
    let (b, s2, _) = ThkLayeredKernel::cached(&dir, &ll, 0.1, 4.0).unwrap();
    println!("cache: {s1:?} then {s2:?} ({})", path.display());
    assert!(matches!(s1, bridge::thk::CacheStatus::Missing));
    assert!(matches!(s2, bridge::thk::CacheStatus::Hit));
    assert_eq!(a, full);
    assert_eq!(a, b);
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------------------------
// bcc Fe slab, EAM

const FE_A: f64 = 2.855;
const FE_CELLS: [usize; 2] = [6, 4];
const FE_DT: f64 = 0.002; // ps

fn fe_eam() -> Eam {
    Eam::setfl(
        &Path::new(POT).join("Fe_mm.eam.fs"),
        EamStyle::Fs,
        &["Fe".to_string()],
    )
    .unwrap()
}

/// FD force constants of the bcc Fe crystal, layers normal to y = [010] (spacing a/2), 16 layers.
fn fe_fc() -> LayeredForceConstants {
    let eam = fe_eam();
    let mass = eam.masses[0];
    let [mx, mz] = FE_CELLS;
    let ny = 8;
    let a = FE_A;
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
    let mut md = Md::new(sys, bx, Units::Metal, ManyBody::Eam(eam), 0.3, FE_DT, 1).unwrap();
    let spec = LayerSpec {
        normal: 1,
        advance: [0.5 * a; 3],
        cell: [a, a],
        cells: FE_CELLS,
        basis: vec![[0.0, 0.0, 0.0]],
    };
    let mut fc = layered_force_constants(&mut md, &spec, 2e-3, Stencil::Central4).unwrap();
    fc.enforce_acoustic_sum_rule();
    fc
}

/// The slab: layers L = 0..nl (y = L a/2), ghosts L < R and L ≥ nl − R; atom (L, s = ix·Nz + iz) at
/// ((ix + L/2)a, L a/2, (iz + L/2)a) wrapped into the periodic x, z box; id = L·sites + s + 1.
struct Slab {
    md: Md,
    r: usize,
    nl: usize,
    sites: usize,
    /// Reference sites of every atom, ascending id (= (L, s) order).
    x0: Vec<f64>,
    pe_ref: f64,
    /// Median wall time per MD step of the last run: THK (both sides: gather, push, convolution,
    /// scatter) and EAM forces [s].
    medians: (f64, f64),
}

impl Slab {
    fn new(r: usize, md_layers: usize) -> Slab {
        let eam = fe_eam();
        let mass = eam.masses[0];
        let [mx, mz] = FE_CELLS;
        let a = FE_A;
        let nl = md_layers + 2 * r;
        let sites = mx * mz;
        let (lx, lz) = (mx as f64 * a, mz as f64 * a);
        let wrap = |v: f64, l: f64| (v + 0.25 * a).rem_euclid(l) - 0.25 * a;
        let mut x0 = vec![];
        let mut group = vec![];
        for l in 0..nl {
            for ix in 0..mx {
                for iz in 0..mz {
                    let h = 0.5 * l as f64;
                    x0.extend_from_slice(&[
                        wrap((ix as f64 + h) * a, lx),
                        h * a,
                        wrap((iz as f64 + h) * a, lz),
                    ]);
                    group.push(if l < r || l >= nl - r {
                        Group::Ghost
                    } else if l < 2 * r || l >= nl - 2 * r {
                        Group::Boundary
                    } else {
                        Group::Real
                    });
                }
            }
        }
        let n = nl * sites;
        let sys = System::new(
            3,
            x0.clone(),
            vec![mass; n],
            group,
            (1..=n as i64).collect(),
        )
        .unwrap();
        let ymax = (nl - 1) as f64 * 0.5 * a;
        let bx = SimBox::new(
            3,
            [-0.25 * a, -3.0, -0.25 * a],
            [lx - 0.25 * a, ymax + 3.0, lz - 0.25 * a],
            [true, false, true],
        )
        .unwrap();
        let mut md = Md::new(sys, bx, Units::Metal, ManyBody::Eam(eam), 0.3, FE_DT, 1).unwrap();
        md.forces(true);
        let pe_ref = md.pe;
        Slab {
            md,
            r,
            nl,
            sites,
            x0,
            pe_ref,
            medians: (0.0, 0.0),
        }
    }

    /// Largest force on an integrated atom at the reference (the ghost layers complete the bulk).
    fn reference_force(&self) -> f64 {
        let f = self.md.forces_by_id();
        let g = self.md.groups_by_id();
        let mut m = 0.0_f64;
        for (k, gr) in g.iter().enumerate() {
            if *gr != Group::Ghost {
                m = m.max(max_abs(&f[3 * k..3 * k + 3]));
            }
        }
        m
    }

    /// Puts the packet u(y) = A exp(−((y − y_c)/s)²) cos(2π(y − y_c)/λ) e_pol on the integrated atoms, at rest.
    fn set_packet(&mut self, pol: usize, amp: f64, s: f64, lambda: f64) {
        let yc = 0.5 * (self.nl - 1) as f64 * 0.5 * FE_A;
        let idx = self.md.index_by_id().to_vec();
        let g = self.md.groups_by_id();
        for (k, &i) in idx.iter().enumerate() {
            if g[k] == Group::Ghost {
                continue;
            }
            let y = self.x0[3 * k + 1];
            let d = y - yc;
            let u =
                amp * (-(d / s).powi(2)).exp() * (2.0 * std::f64::consts::PI * d / lambda).cos();
            self.md.sys.x[3 * i + pol] += u;
        }
        self.md.update_forces().unwrap();
    }

    /// Kinetic + potential energy above the reference [eV].
    fn energy(&mut self) -> f64 {
        self.md.forces(true);
        let conv = self.md.units.mvv_to_energy();
        let g = &self.md.sys.group;
        let mut ke = 0.0;
        for i in 0..self.md.sys.n_atoms() {
            if g[i] == Group::Ghost {
                continue;
            }
            let v = &self.md.sys.v[3 * i..3 * i + 3];
            ke += 0.5 * self.md.sys.mass[i] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) * conv;
        }
        ke + self.md.pe - self.pe_ref
    }

    /// Boundary/ghost layer of side `top` (layer r of the boundary, r' of the ghosts).
    fn boundary_layer(&self, top: bool, r: usize) -> usize {
        if top {
            self.nl - self.r - 1 - r
        } else {
            self.r + r
        }
    }

    fn ghost_layer(&self, top: bool, r: usize) -> usize {
        if top {
            self.nl - self.r + r
        } else {
            self.r - 1 - r
        }
    }

    /// Runs `steps` MD steps with the layered THK histories (bottom, top) on the ghosts, or fixed ghosts
    /// (`None`). Returns (energy left fraction, THK seconds, force seconds).
    fn run(&mut self, steps: usize, thk: Option<(LayeredThk, LayeredThk)>) -> (f64, f64, f64) {
        let e0 = self.energy();
        let (r, sites) = (self.r, self.sites);
        let nb = r * sites * 3;
        let mut hist = thk;
        let (mut ub, mut ug) = (vec![0.0; nb], vec![0.0; nb]);
        let n_ghost = self.md.n_ghost();
        let mut gx = vec![0.0; n_ghost * 3];
        // Ghost order (ascending id): bottom layers 0..R, then top layers nl−R..nl.
        let nl = self.nl;
        let ghost_slot = move |layer: usize| -> usize {
            if layer < r {
                layer
            } else {
                layer - (nl - r) + r
            }
        };
        let layers: Vec<[usize; 4]> = (0..r)
            .map(|q| {
                [
                    self.boundary_layer(false, q),
                    self.ghost_layer(false, q),
                    self.boundary_layer(true, q),
                    self.ghost_layer(true, q),
                ]
            })
            .collect();
        let x0 = self.x0.clone();
        // The history starts with the state of step 0.
        if let Some((bot, top)) = hist.as_mut() {
            let u = self.md.displacements_by_id();
            for (side, h) in [(0usize, bot), (1usize, top)] {
                for (q, ls) in layers.iter().enumerate() {
                    let lb = ls[2 * side];
                    ub[q * sites * 3..(q + 1) * sites * 3]
                        .copy_from_slice(&u[lb * sites * 3..(lb + 1) * sites * 3]);
                }
                h.push(&ub).unwrap();
            }
        }
        let mut thk_s = 0.0;
        let pair0 = self.md.timings.pair;
        let (mut thk_steps, mut force_steps) =
            (Vec::with_capacity(steps), Vec::with_capacity(steps));
        for _ in 0..steps {
            let (t_before, p_before) = (thk_s, self.md.timings.pair);
            self.md
                .step_with(false, |md| {
                    let Some((bot, top)) = hist.as_mut() else {
                        return Ok(());
                    };
                    let t0 = std::time::Instant::now();
                    let u = md.displacements_by_id();
                    for (side, h) in [(0usize, bot), (1usize, top)] {
                        for (q, ls) in layers.iter().enumerate() {
                            let lb = ls[2 * side];
                            let src = &u[lb * sites * 3..(lb + 1) * sites * 3];
                            ub[q * sites * 3..(q + 1) * sites * 3].copy_from_slice(src);
                        }
                        h.push(&ub).unwrap();
                        h.ghost_into(&mut ug).unwrap();
                        for (q, ls) in layers.iter().enumerate() {
                            let lg = ls[2 * side + 1];
                            let slot = ghost_slot(lg);
                            for t in 0..sites * 3 {
                                gx[slot * sites * 3 + t] =
                                    x0[lg * sites * 3 + t] + ug[q * sites * 3 + t];
                            }
                        }
                    }
                    thk_s += t0.elapsed().as_secs_f64();
                    md.set_ghost_positions(&gx, None)
                })
                .unwrap();
            thk_steps.push(thk_s - t_before);
            force_steps.push(self.md.timings.pair - p_before);
        }
        let force_s = self.md.timings.pair - pair0;
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        self.medians = (median(thk_steps), median(force_steps));
        (self.energy() / e0, thk_s, force_s)
    }
}

struct FeKernels {
    top: ThkLayeredKernel,
    bottom: ThkLayeredKernel,
    build_s: f64,
}

fn fe_kernels(fc: &LayeredForceConstants, t_c: f64) -> FeKernels {
    let t0 = std::time::Instant::now();
    let top = ThkLayeredKernel::numeric_split(&layered_of(fc), FE_DT, t_c).unwrap();
    let bottom = ThkLayeredKernel::numeric_split(&layered_of(&fc.reversed()), FE_DT, t_c).unwrap();
    FeKernels {
        top,
        bottom,
        build_s: t0.elapsed().as_secs_f64(),
    }
}

const FE_MD_LAYERS: usize = 120;
const FE_STEPS: usize = 1500; // 3 ps
/// Packet: Gaussian width s [Å] and carrier wavelength λ [Å] (well inside the Brillouin zone: the slow
/// zone-boundary components of a shorter packet are still in the slab after several ps).
const PACKET_S: f64 = 6.0;
const PACKET_LAMBDA: f64 = 16.0;

#[test]
fn fe_eam_slab_kernels_absorb() {
    let fc = fe_fc();
    let r = fc.range();
    println!(
        "Fe EAM force constants: range {r} layers, {} dofs/layer, ASR residue {:.2e} (after enforcement \
         {:.2e}), asymmetry {:.2e} of scale {:.3} eV/Å²",
        fc.dofs_per_layer(),
        fc.asr_residual,
        fc.asr_defect(),
        fc.asymmetry,
        fc.scale
    );
    assert!(fc.asr_residual < 1e-9 * fc.scale);
    let t_c = 1.0;
    let ks = fe_kernels(&fc, t_c);
    println!(
        "kernels (top + bottom) t_c = {t_c} ps, δt = {FE_DT} ps, K = {}, w = {}, {} offsets: built in {:.1} s",
        ks.top.lags() - 1,
        ks.top.w(),
        ks.top.n_offsets(),
        ks.build_s
    );
    for k in [&ks.top, &ks.bottom] {
        k.validate().unwrap();
        let d = k.gain_defect();
        println!("uniform (rigid-translation) gain defect {d:.2e}");
        assert!(d < 1e-8, "{d}");
        // A uniform boundary displacement held: the ghosts follow it exactly once the history is full.
        let mut h = LayeredThk::new(k).unwrap();
        let n = k.n_dofs();
        let u: Vec<f64> = (0..n).map(|i| [0.3, -0.7, 0.2][i % 3] * 1e-2).collect();
        let mut g = vec![0.0; n];
        for _ in 0..k.lags() + 2 {
            h.push(&u).unwrap();
        }
        h.ghost_into(&mut g).unwrap();
        let e = max_diff(&g, &u);
        println!("uniform translation 1e-2 Å: |u_g − u_b| = {e:.2e} Å");
        assert!(e < 1e-10, "{e}");
    }
    let slab = Slab::new(r, FE_MD_LAYERS);
    let f_ref = slab.reference_force();
    println!(
        "slab: {} atoms, max |f| at the reference on integrated atoms {f_ref:.1e} eV/Å",
        slab.md.sys.n_atoms()
    );
    assert!(f_ref < 1e-9, "{f_ref}");
    for (name, pol) in [("longitudinal", 1usize), ("transverse", 0usize)] {
        let mut res = vec![];
        for thk in [false, true] {
            let mut slab = Slab::new(r, FE_MD_LAYERS);
            slab.set_packet(pol, 1e-3, PACKET_S, PACKET_LAMBDA);
            let h = thk.then(|| {
                (
                    LayeredThk::new(&ks.bottom).unwrap(),
                    LayeredThk::new(&ks.top).unwrap(),
                )
            });
            let (left, ts, fs) = slab.run(FE_STEPS, h);
            println!(
                "{name} packet, {}: energy left after {:.2} ps = {left:.3e}{}",
                if thk { "layered THK" } else { "fixed ghosts" },
                FE_STEPS as f64 * FE_DT,
                if thk {
                    format!(
                        " (THK {:.2} s vs EAM forces {:.2} s: ratio {:.2})",
                        ts,
                        fs,
                        ts / fs
                    )
                } else {
                    String::new()
                }
            );
            res.push(left);
        }
        assert!(res[0] >= 0.5, "{name}: fixed {}", res[0]);
        assert!(res[1] < 1e-2, "{name}: THK {}", res[1]);
    }
}

/// A table, not a test: run it as an example (module docs).
#[allow(dead_code)]
pub fn fe_absorption_table() {
    let fc = fe_fc();
    let r = fc.range();
    let full = fe_kernels(&fc, 2.0);
    println!(
        "kernel build (both sides, t_c = 2 ps, K = {}, {} modes computed of {}): {:.1} s",
        full.top.lags() - 1,
        (FE_CELLS[0] * FE_CELLS[1] + 4) / 2,
        FE_CELLS[0] * FE_CELLS[1],
        full.build_s
    );
    println!("| t_c ps | taper | offsets kept | evaluation | L left | T left | THK ms/step | EAM ms/step | ratio |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let cases: Vec<(f64, Taper, Option<[usize; 2]>)> = vec![
        (0.25, Taper::Abrupt, None),
        (0.5, Taper::Abrupt, None),
        (1.0, Taper::Abrupt, None),
        (2.0, Taper::Abrupt, None),
        (0.5, Taper::Parzen, None),
        (1.0, Taper::Parzen, None),
        (1.0, Taper::Abrupt, Some([1, 1])),
        (1.0, Taper::Abrupt, Some([0, 0])),
    ];
    for (t_c, taper, offs) in cases {
        let cut = |k: &ThkLayeredKernel| k.truncated(Some(t_c), offs).unwrap().tapered(taper);
        let (kb, kt) = (cut(&full.bottom), cut(&full.top));
        let mut left = [0.0; 2];
        let mut med = (0.0, 0.0);
        for (i, pol) in [1usize, 0usize].into_iter().enumerate() {
            let mut slab = Slab::new(r, FE_MD_LAYERS);
            slab.set_packet(pol, 1e-3, PACKET_S, PACKET_LAMBDA);
            let (l, _, _) = slab.run(
                FE_STEPS,
                Some((LayeredThk::new(&kb).unwrap(), LayeredThk::new(&kt).unwrap())),
            );
            left[i] = l;
            med = slab.medians;
        }
        let eval = if kb.n_offsets() == kb.n_cells() {
            "Fourier"
        } else {
            "real"
        };
        println!(
            "| {t_c} | {taper:?} | {} | {eval} | {:.2e} | {:.2e} | {:.2} | {:.2} | {:.2} |",
            kb.n_offsets(),
            left[0],
            left[1],
            1e3 * med.0,
            1e3 * med.1,
            med.0 / med.1
        );
    }
}

/// Harmonic layered chain with the FD blocks (real space, all sites): the same packet and kernels as the
/// slab MD, to separate the kernel from the EAM engine.
/// A table, not a test: run it as an example (module docs).
#[allow(dead_code)]
pub fn fe_harmonic_check() {
    let fc = fe_fc();
    let r = fc.range();
    let t_c: f64 = std::env::var("FE_TC")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1.0);
    let taper = match std::env::var("FE_TAPER").as_deref() {
        Ok("parzen") => Taper::Parzen,
        Ok("bartlett") => Taper::Bartlett,
        _ => Taper::Abrupt,
    };
    let mut ks = fe_kernels(&fc, t_c);
    ks.top = ks.top.tapered(taper);
    ks.bottom = ks.bottom.tapered(taper);
    println!("harmonic check: t_c = {t_c} ps, {taper:?}");
    let n = fc.dofs_per_layer();
    let nl = FE_MD_LAYERS + 2 * r;
    let m = fc.inertia;
    let blocks: Vec<(usize, Vec<f64>)> = fc.blocks.clone();
    let force = |u: &[f64], f: &mut [f64]| {
        f.iter_mut().for_each(|x| *x = 0.0);
        for j in r..nl - r {
            for (o, phi) in &blocks {
                for p in 0..n {
                    let mut s = 0.0;
                    for q in 0..n {
                        s += phi[p * n + q] * u[(j + o) * n + q];
                        if *o >= 1 {
                            s += phi[q * n + p] * u[(j - o) * n + q];
                        }
                    }
                    f[j * n + p] -= s;
                }
            }
        }
    };
    for pol in [1usize, 0usize] {
        for thk in [false, true] {
            let mut u = vec![0.0; nl * n];
            let yc = 0.5 * (nl - 1) as f64 * 0.5 * FE_A;
            for j in r..nl - r {
                let d = j as f64 * 0.5 * FE_A - yc;
                let a = 1e-3
                    * (-(d / PACKET_S).powi(2)).exp()
                    * (2.0 * std::f64::consts::PI * d / PACKET_LAMBDA).cos();
                for s in 0..n / 3 {
                    u[j * n + 3 * s + pol] = a;
                }
            }
            let mut v = vec![0.0; nl * n];
            let mut f = vec![0.0; nl * n];
            let energy = |u: &[f64], v: &[f64], f: &mut [f64]| {
                force(u, f);
                let mut e = 0.0;
                for j in r..nl - r {
                    for p in 0..n {
                        e += 0.5 * m * v[j * n + p].powi(2) - 0.5 * u[j * n + p] * f[j * n + p];
                    }
                }
                e
            };
            let e0 = energy(&u, &v, &mut f);
            let mut hb = LayeredThk::new(&ks.bottom).unwrap();
            let mut ht = LayeredThk::new(&ks.top).unwrap();
            let mut ub = vec![0.0; r * n];
            let mut ug = vec![0.0; r * n];
            let mut apply = |u: &mut [f64], hb: &mut LayeredThk, ht: &mut LayeredThk| {
                for q in 0..r {
                    ub[q * n..(q + 1) * n].copy_from_slice(&u[(r + q) * n..(r + q + 1) * n]);
                }
                hb.push(&ub).unwrap();
                hb.ghost_into(&mut ug).unwrap();
                for q in 0..r {
                    u[(r - 1 - q) * n..(r - q) * n].copy_from_slice(&ug[q * n..(q + 1) * n]);
                }
                for q in 0..r {
                    let l = nl - r - 1 - q;
                    ub[q * n..(q + 1) * n].copy_from_slice(&u[l * n..(l + 1) * n]);
                }
                ht.push(&ub).unwrap();
                ht.ghost_into(&mut ug).unwrap();
                for q in 0..r {
                    let l = nl - r + q;
                    u[l * n..(l + 1) * n].copy_from_slice(&ug[q * n..(q + 1) * n]);
                }
            };
            if thk {
                apply(&mut u, &mut hb, &mut ht);
            }
            force(&u, &mut f);
            let dt = FE_DT;
            let steps: usize = std::env::var("FE_STEPS")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(FE_STEPS);
            for _ in 0..steps {
                for j in r..nl - r {
                    for p in 0..n {
                        let i = j * n + p;
                        v[i] += 0.5 * dt * f[i] / m;
                        u[i] += dt * v[i];
                    }
                }
                if thk {
                    apply(&mut u, &mut hb, &mut ht);
                }
                force(&u, &mut f);
                for j in r..nl - r {
                    for p in 0..n {
                        let i = j * n + p;
                        v[i] += 0.5 * dt * f[i] / m;
                    }
                }
            }
            println!(
                "harmonic pol {pol} thk {thk}: energy left {:.3e}",
                energy(&u, &v, &mut f) / e0
            );
        }
    }
}

/// The layered step response against the dense integrator of `ThkKernel::numeric` (plain velocity form,
/// B = I − S) for the Fe lattice (R = 4, 3 components, 6 × 4 cells), a short t_c.
#[test]
fn fe_layered_step_response_equals_the_dense_one() {
    let fc = fe_fc();
    let ll = layered_of(&fc);
    let t_c = 30.0 * FE_DT;
    let lay = ThkLayeredKernel::numeric_split(&ll, FE_DT, t_c).unwrap();
    let dense =
        bridge::thk::ThkKernel::numeric(&ll.half, FE_DT, t_c, bridge::thk::KernelForm::Velocity)
            .unwrap();
    let nb = dense.n_boundary;
    let w = lay.w();
    let [m0, m1] = FE_CELLS;
    let nn = m0 * m1;
    let cd = 3;
    let full = |cell: usize, p: usize| (p / cd) * nn * cd + cell * cd + p % cd;
    let (mut err, mut scale) = (0.0_f64, 0.0_f64);
    for k in 0..lay.lags() {
        let bd = dense.block(k);
        for (oi, d) in lay.offsets.iter().enumerate() {
            let cg =
                (d[0].rem_euclid(m0 as i64) as usize) * m1 + d[1].rem_euclid(m1 as i64) as usize;
            for g in 0..w {
                for b in 0..w {
                    // S_k = G − B_k (layered); S_k = δ − B_k (dense)
                    let s_lay = lay.static_block(oi)[g * w + b] - lay.block(k, oi)[g * w + b];
                    let id = if full(cg, g) == full(0, b) { 1.0 } else { 0.0 };
                    let s_dense = id - bd[full(cg, g) * nb + full(0, b)];
                    err = err.max((s_lay - s_dense).abs());
                    scale = scale.max(s_dense.abs());
                }
            }
        }
    }
    println!(
        "Fe: layered vs dense step response over {} lags: {err:.2e} (scale {scale:.2e})",
        lay.lags()
    );
    assert!(err < 1e-12 * scale.max(1e-300), "{err}");
}

/// Diagnostic: how the dynamic part B_k of the Fe kernel decays (t_c = 2 ps). Some zone-boundary modes
/// (q_z = π/a or q_x = π/a with the other component not) ring for several ps around their static value.
/// A table, not a test: run it as an example (module docs).
#[allow(dead_code)]
pub fn fe_kernel_decay() {
    let fc = fe_fc();
    let ks = fe_kernels(&fc, 2.0);
    let k = &ks.top;
    for lag in [0usize, 1, 10, 50, 100, 200, 400, 600, 800, 1000] {
        let mut m = 0.0_f64;
        let mut m0 = 0.0_f64;
        for oi in 0..k.n_offsets() {
            m = m.max(max_abs(k.block(lag, oi)));
            if k.offsets[oi] == [0, 0] {
                m0 = m0.max(max_abs(k.block(lag, oi)));
            }
        }
        println!("lag {lag}: max |B| = {m:.3e}, offset 0: {m0:.3e}");
    }
    println!("max |G| = {:.3e}", max_abs(&k.static_map));
}
