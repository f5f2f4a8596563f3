//! Ghost-force test (issue 5): a uniform static strain applied through the particle plate leaves the coupled
//! hexagonal strip at rest.
//!
//! A harmonic hexagonal strip (M = 16 atoms per row, 8 rows, affine-periodic along x) with a ghost row on
//! each side ([`GhostRow2d`]: coarse part from RK shape functions of a particle plate at the ghost sites,
//! fine part from the static-split THK of the boundary rows' fine history). Particle coefficients
//! d_I = ε X_I for a uniform displacement gradient ε (RK with a linear basis reproduces it at any site),
//! atoms at u = ε X, at rest. After one particle step (n_sub MD steps, velocity Verlet) the largest atomic
//! acceleration must be ≤ 1e-8 of a single bond's force scale k_r a |ε|/m. Controls that must fail: the THK
//! applied to the total boundary displacement (no coarse/fine split), and fixed ghosts.

mod common {
    pub mod hex_strip;
}

use bridge::ghost::GhostRow2d;
use bridge::thk::{HexLattice, Side, ThkHistory2d, ThkKernel2d};
use common::hex_strip::Strip;
use continuum::{ParticleSet, ShapeFunctions};

const M: usize = 16;
const ROWS: usize = 8;
const DT: f64 = 0.1;
const N_SUB: usize = 10;
/// Displacement gradient ε (row-major ∂u_i/∂X_j): stretch, shear and rotation parts all present.
const EPS: [f64; 4] = [1.0e-3, 4.0e-4, -2.0e-4, 7.0e-4];

fn lattice() -> HexLattice {
    HexLattice {
        k_transverse: 0.1,
        ..HexLattice::harmonic(1.0, 1.0, 1.0, M)
    }
}

/// Unwrapped position of atom i of global row r: ((i + r/2) a, r a√3/2).
fn site(lat: &HexLattice, i: usize, r: i64) -> [f64; 2] {
    [
        (i as f64 + 0.5 * r as f64) * lat.spacing,
        r as f64 * lat.row_spacing(),
    ]
}

fn strained(x: [f64; 2]) -> [f64; 2] {
    [EPS[0] * x[0] + EPS[1] * x[1], EPS[2] * x[0] + EPS[3] * x[1]]
}

/// How the ghost rows are driven.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Ghosts {
    /// Coarse part from the particles + THK of the fine part (the method).
    Bridged,
    /// THK of the total boundary displacement, no coarse part (control).
    ThkOfTotal,
    /// Ghosts held at zero (control).
    Fixed,
}

/// Runs `steps` particle steps from the strained state; returns max |a| over all MD steps and atoms, max |a|
/// at the last MD step, and max |u − εX| at the end.
fn run(mode: Ghosts, steps: usize, neighbours: Option<usize>) -> (f64, f64, f64) {
    let lat = lattice();
    let mut strip = Strip::new(lat.clone(), 0, ROWS);
    strip.wrap = [
        EPS[0] * M as f64 * lat.spacing,
        EPS[2] * M as f64 * lat.spacing,
    ];
    // Particle plate covering every atom and ghost site with a margin: spacing 1.5 a, support 2 spacings.
    let h = 1.5;
    let (x0, y0) = (-4.5, -4.5);
    let nx = ((M as f64 + ROWS as f64 / 2.0 + 9.0) / h).ceil();
    let ny = ((ROWS as f64 * lat.row_spacing() + 9.0) / h).ceil();
    let plate =
        ParticleSet::uniform_2d([x0, y0], [x0 + nx * h, y0 + ny * h], h, 2.0).expect("plate");
    let np = plate.len();
    let mut d = vec![0.0; 2 * np];
    for p in 0..np {
        let u = strained([plate.x[2 * p], plate.x[2 * p + 1]]);
        d[2 * p] = u[0];
        d[2 * p + 1] = u[1];
    }
    let zeros = vec![0.0; 2 * np];
    let row_sites = |r: i64| -> Vec<f64> { (0..M).flat_map(|i| site(&lat, i, r)).collect() };
    let table = |r: i64| ShapeFunctions::evaluate(&plate, &row_sites(r), false).expect("shape");
    let kernel = |side: Side| {
        ThkKernel2d::numeric_split(&lat, side, DT, 10.0)
            .expect("kernel")
            .truncated(None, neighbours)
            .expect("truncated")
    };
    let (kb, kt) = (kernel(Side::Bottom), kernel(Side::Top));
    let top = ROWS as i64;
    let mut rows = (
        GhostRow2d::new(&kb, table(-1), table(0), np).expect("bottom row"),
        GhostRow2d::new(&kt, table(top), table(top - 1), np).expect("top row"),
    );
    let mut totals = (
        ThkHistory2d::new(&kb).expect("h"),
        ThkHistory2d::new(&kt).expect("h"),
    );
    let n = 2 * M;
    let nd = strip.dofs();
    let mut u0 = vec![0.0; nd];
    for rl in 0..ROWS {
        for i in 0..M {
            let x = strained(site(&lat, i, rl as i64));
            u0[2 * (rl * M + i)] = x[0];
            u0[2 * (rl * M + i) + 1] = x[1];
        }
    }
    let mut u = u0.clone();
    let mut v = vec![0.0; nd];
    let (mut a, mut a_new) = (vec![0.0; nd], vec![0.0; nd]);
    let (mut gb, mut gt) = (vec![0.0; n], vec![0.0; n]);
    let top_row = (ROWS - 1) * n;
    let ghosts = |rows: &mut (GhostRow2d, GhostRow2d),
                  totals: &mut (ThkHistory2d, ThkHistory2d),
                  s: usize,
                  u: &[f64],
                  gb: &mut [f64],
                  gt: &mut [f64]| match mode {
        Ghosts::Bridged => {
            rows.0.ghost_into(s, &u[..n], gb).expect("ghost");
            rows.1
                .ghost_into(s, &u[top_row..top_row + n], gt)
                .expect("ghost");
        }
        Ghosts::ThkOfTotal => {
            totals.0.push(&u[..n]).expect("push");
            totals.1.push(&u[top_row..top_row + n]).expect("push");
            totals.0.ghost_into(gb).expect("ghost");
            totals.1.ghost_into(gt).expect("ghost");
        }
        Ghosts::Fixed => {}
    };
    let mut worst = 0.0_f64;
    for step in 0..steps {
        rows.0
            .start_step(&d, &zeros, &zeros, DT, N_SUB)
            .expect("start");
        rows.1
            .start_step(&d, &zeros, &zeros, DT, N_SUB)
            .expect("start");
        if step == 0 {
            ghosts(&mut rows, &mut totals, 0, &u, &mut gb, &mut gt);
            strip.accel(&u, &gb, &gt, &mut a);
            worst = a.iter().fold(worst, |w, x| w.max(x.abs()));
        }
        for s in 1..=N_SUB {
            for p in 0..nd {
                u[p] += DT * v[p] + 0.5 * DT * DT * a[p];
            }
            ghosts(&mut rows, &mut totals, s, &u, &mut gb, &mut gt);
            strip.accel(&u, &gb, &gt, &mut a_new);
            for p in 0..nd {
                v[p] += 0.5 * DT * (a[p] + a_new[p]);
            }
            std::mem::swap(&mut a, &mut a_new);
            worst = a.iter().fold(worst, |w, x| w.max(x.abs()));
        }
    }
    let moved = u
        .iter()
        .zip(&u0)
        .fold(0.0_f64, |w, (x, y)| w.max((x - y).abs()));
    let last = a.iter().fold(0.0_f64, |w, x| w.max(x.abs()));
    (worst, last, moved)
}

#[test]
fn uniform_strain_leaves_the_coupled_strip_at_rest() {
    let lat = lattice();
    let eps = EPS.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    // A single bond's force scale, as an acceleration: k_r a |ε| / m.
    let scale = lat.k_radial * lat.spacing * eps / lat.mass;
    let (acc, last, moved) = run(Ghosts::Bridged, 1, Some(4));
    println!(
        "bridged ghosts, 1 particle step ({N_SUB} MD steps): max |a| / (k_r a |ε| / m) after it {:.3e}, \
         over it {:.3e}; max |u − εX| / (a |ε|) = {:.3e}",
        last / scale,
        acc / scale,
        moved / (lat.spacing * eps)
    );
    assert!(acc / scale <= 1e-8, "{}", acc / scale);
    assert!(moved / (lat.spacing * eps) <= 1e-8);
    // Several particle steps: still at rest (the fine history stays at round-off).
    let (acc3, _, _) = run(Ghosts::Bridged, 3, Some(4));
    println!(
        "bridged ghosts, 3 particle steps: over them {:.3e}",
        acc3 / scale
    );
    assert!(acc3 / scale <= 1e-8);
    // All offsets (the fine part evaluated per Fourier mode along the row).
    let (accf, _, _) = run(Ghosts::Bridged, 2, None);
    println!(
        "bridged ghosts, all offsets (Fourier), 2 particle steps: over them {:.3e}",
        accf / scale
    );
    assert!(accf / scale <= 1e-8);
    for mode in [Ghosts::ThkOfTotal, Ghosts::Fixed] {
        let (acc, last, _) = run(mode, 1, Some(4));
        println!(
            "control {mode:?}: max |a| / scale after the step {:.3e}, over it {:.3e}",
            last / scale,
            acc / scale
        );
        assert!(last / scale > 1e-2, "{mode:?}: {}", last / scale);
    }
}

#[test]
fn ghost_row_call_sequence_and_shapes_are_checked() {
    let lat = lattice();
    let plate = ParticleSet::uniform_2d([-4.5, -4.5], [25.5, 10.5], 1.5, 2.0).expect("plate");
    let np = plate.len();
    let sites: Vec<f64> = (0..M).flat_map(|i| site(&lat, i, -1)).collect();
    let t = ShapeFunctions::evaluate(&plate, &sites, false).expect("shape");
    let k = ThkKernel2d::numeric_split(&lat, Side::Bottom, DT, 1.0).expect("kernel");
    let mut row = GhostRow2d::new(&k, t.clone(), t.clone(), np).expect("row");
    let mut out = vec![0.0; 2 * M];
    let zeros = vec![0.0; 2 * np];
    let ub = vec![0.0; 2 * M];
    // Before start_step; then s = 1 before s = 0; s beyond n_sub; wrong lengths.
    assert!(row.ghost_into(0, &ub, &mut out).is_err());
    row.start_step(&zeros, &zeros, &zeros, DT, 4)
        .expect("start");
    assert!(row.ghost_into(1, &ub, &mut out).is_err());
    row.ghost_into(0, &ub, &mut out).expect("s = 0");
    assert!(row.ghost_into(0, &ub, &mut out).is_err());
    assert!(row.ghost_into(5, &ub, &mut out).is_err());
    assert!(row.ghost_into(1, &ub[1..], &mut out).is_err());
    assert!(row.start_step(&zeros[1..], &zeros, &zeros, DT, 4).is_err());
    assert!(row.start_step(&zeros, &zeros, &zeros, DT, 0).is_err());
    // A table with the wrong number of sites.
    let few = ShapeFunctions::evaluate(&plate, &sites[..2 * (M - 1)], false).expect("shape");
    let e = GhostRow2d::new(&k, few, t, np).expect_err("site count");
    println!("refused: {e}");
    assert!(!e.to_string().contains('\n'));
}
