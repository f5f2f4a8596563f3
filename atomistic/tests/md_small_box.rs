//! Issue 3: the small-box neighbour fallback (a periodic edge shorter than 3 (cutoff + skin):
//! all pairs by minimum image, built in parallel row blocks).
//!
//! * Forces equal those of the same crystal replicated 2×2×2 (which takes the cell-list path):
//!   every replica of an atom feels the force of the original, to round-off.
//! * 1 and 2 threads: identical bytes after 200 steps, in 3D (fcc) and 2D (hex).

use atomistic::{create_velocities, Group, Lattice, LjCut, ManyBody, Md, SimBox, System, Units};

fn lj() -> ManyBody {
    ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, false).unwrap())
}

fn engine(style: &str, scale: f64, cells: [f64; 2], threads: usize) -> Md {
    let lat = Lattice::from_lammps(style, scale, Units::Lj).unwrap();
    let d = lat.dim();
    let (sb, x) = lat
        .fill_block([0.0, cells[0], 0.0, cells[1], 0.0, cells[0]])
        .unwrap();
    let n = x.len() / d;
    let mut sys = System::new(
        d,
        x,
        vec![1.0; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    create_velocities(&mut sys, Units::Lj, 0.7, 31337);
    Md::new(sys, sb, Units::Lj, lj(), 0.3, 0.005, threads).unwrap()
}

/// Whether the engine took the small-box path (one slab over all atoms).
fn brute(md: &Md) -> bool {
    md.list.slabs.len() == 1 && md.list.slabs[0].hi == md.sys.n_atoms()
}

/// The small-box engine after 50 steps against the same state replicated `reps` times per
/// dimension (cell-list path): max |Δf| / max |f| over every replica of every atom.
fn replica_error(style: &str, scale: f64, cells: [f64; 2], reps: [usize; 3]) -> f64 {
    let mut small = engine(style, scale, cells, 2);
    assert!(brute(&small), "{style} {cells:?} takes the small-box path");
    for _ in 0..50 {
        small.step(false).unwrap();
    }
    small.forces(false);
    let d = small.sys.dim;
    let n = small.sys.n_atoms();
    let l = small.simbox.lengths();
    let (x, f) = (small.positions_by_id(), small.forces_by_id());
    let nrep = reps[..d].iter().product::<usize>();
    let mut xr = Vec::with_capacity(nrep * d * n);
    for c in 0..nrep {
        let s = [
            c % reps[0],
            (c / reps[0]) % reps[1],
            c / (reps[0] * reps[1]),
        ];
        for a in 0..n {
            for k in 0..d {
                xr.push(x[d * a + k] + s[k] as f64 * l[k]);
            }
        }
    }
    let m = nrep * n;
    let sys = System::new(
        d,
        xr,
        vec![1.0; m],
        vec![Group::Real; m],
        (1..=m as i64).collect(),
    )
    .unwrap();
    let mut hi = small.simbox.hi;
    for k in 0..d {
        hi[k] = small.simbox.lo[k] + reps[k] as f64 * l[k];
    }
    let sb = SimBox::new(d, small.simbox.lo, hi, [true; 3]).unwrap();
    let big = Md::new(sys, sb, Units::Lj, lj(), 0.3, 0.005, 2).unwrap();
    assert!(!brute(&big), "the replica takes the cell-list path");
    let fb = big.forces_by_id();
    let scale = f.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let mut worst = 0.0f64;
    for c in 0..nrep {
        for a in 0..d * n {
            worst = worst.max((fb[c * d * n + a] - f[a]).abs());
        }
    }
    let e = worst / scale;
    eprintln!(
        "{style} {cells:?} small box ({n} atoms, {} pairs) vs {reps:?} replica ({m} atoms): max |Δf| / max |f| = {e:.3e}",
        small.list.n_pairs()
    );
    e
}

#[test]
fn small_box_forces_equal_the_replicated_crystal() {
    // fcc 0.8442, 4 cells: L = 6.72 σ, between 2 and 3 × (2.5 + 0.3): one bin per dimension
    let e = replica_error("fcc", 0.8442, [4.0, 4.0], [2, 2, 2]);
    assert!(e <= 1e-12, "fcc: forces differ: {e:e}");
    // hex 0.9, 6 × 30 cells: narrow periodic x (6.8 σ: one bin), 10 bins along y
    let e = replica_error("hex", 0.9, [6.0, 30.0], [2, 1, 1]);
    assert!(e <= 1e-12, "hex strip: forces differ: {e:e}");
}

fn bytes(style: &str, scale: f64, cells: [f64; 2], threads: usize) -> (Vec<u8>, u64) {
    let mut md = engine(style, scale, cells, threads);
    assert!(brute(&md), "{style}: small-box path");
    let mut out = Vec::new();
    md.run(200, 100, |t| {
        for v in [t.temp, t.pe, t.press] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    })
    .unwrap();
    for v in [
        md.positions_by_id(),
        md.velocities_by_id(),
        md.forces_by_id(),
    ] {
        for a in v {
            out.extend_from_slice(&a.to_le_bytes());
        }
    }
    (out, md.list.builds)
}

#[test]
fn small_box_one_and_two_threads_identical() {
    for (style, scale, cells) in [("fcc", 0.8442, [4.0, 4.0]), ("hex", 0.9, [6.0, 30.0])] {
        let (a, builds) = bytes(style, scale, cells, 1);
        let (b, _) = bytes(style, scale, cells, 2);
        eprintln!(
            "{style} {cells:?}: 200 steps, {builds} list builds, {} bytes compared",
            a.len()
        );
        assert!(builds > 1, "{style}: the list was rebuilt during the run");
        assert!(a == b, "{style}: 1 and 2 threads differ");
    }
}
