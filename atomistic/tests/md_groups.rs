//! Issue 3 (needed by issue 5): atom groups (Real, Boundary, Ghost), prescribed ghosts and
//! external forces in the [`Md`] engine.
//!
//! * `ghosts_following_a_larger_run_reproduce_its_interior`: a 2D hexagonal LJ strip whose
//!   ghost bands (wider than the cutoff) are prescribed, step by step, to follow the trajectory
//!   of a larger all-Real periodic run; the strip's interior (Real + Boundary) must match that
//!   run to round-off. A control with the ghosts held still must not.
//! * `prescribed_ghost_motion_triggers_a_rebuild`: ghosts moved by more than the skin
//!   (interior atoms at rest) make the engine rebuild its list; forces then equal those of a
//!   fresh engine at the same positions (a control with the rebuild suppressed differs).
//! * `constant_external_force_accelerates_the_centre_of_mass`: `metal` units, F on every atom
//!   → centre-of-mass acceleration F/m (Å/ps², checked against the SI value of
//!   1 eV/Å/amu too) and displacement ½ a t².
//! * `static_strain_with_ghosts_stays_at_rest`: a uniformly strained strip with ghosts held at
//!   the strained sites feels no force (issue 5's ghost-force test, engine side).
//! * `one_and_two_threads_identical_with_groups_and_external_forces`.
//! * `bad_group_and_external_force_input_is_one_clear_error`.

use atomistic::md::NeighModify;
use atomistic::{
    create_velocities, AtomisticError, Group, Lattice, LjCut, ManyBody, Md, SimBox, System, Units,
};

const RC: f64 = 2.5;
const SKIN: f64 = 0.3;
const DT: f64 = 0.005;

fn lj() -> ManyBody {
    ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, RC, false).unwrap())
}

/// The larger all-Real periodic run: hex 0.9, 10 × 24 cells, T = 0.3.
fn reference(threads: usize) -> Md {
    let lat = Lattice::from_lammps("hex", 0.9, Units::Lj).unwrap();
    let (sb, x) = lat.fill_block([0.0, 10.0, 0.0, 24.0, -0.5, 0.5]).unwrap();
    let n = x.len() / 2;
    let mut sys = System::new(
        2,
        x,
        vec![1.0; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    create_velocities(&mut sys, Units::Lj, 0.3, 4711);
    Md::new(sys, sb, Units::Lj, lj(), SKIN, DT, threads).unwrap()
}

/// Reference trajectory by id: (positions, velocities) at steps 0..=steps.
type Traj = Vec<(Vec<f64>, Vec<f64>)>;

fn trajectory(steps: usize) -> (Traj, SimBox) {
    let mut r = reference(1);
    let mut t = vec![(r.positions_by_id(), r.velocities_by_id())];
    for _ in 0..steps {
        r.step(false).unwrap();
        t.push((r.positions_by_id(), r.velocities_by_id()));
    }
    (t, r.simbox)
}

/// Band layout of the strip (y in the reference's unwrapped frame): interior
/// `[yc − H, yc + H]`, ghosts `W` beyond on both sides.
const H: f64 = 7.0;
const W: f64 = 3.2;

/// The strip: the reference atoms with `|y − yc| ≤ H + W` at step 0, ids kept; Ghost beyond
/// `H`, Boundary within the cutoff of a ghost band, Real otherwise. Box: periodic along x as
/// the reference, non-periodic along y with a margin of 2σ.
fn strip(t0: &(Vec<f64>, Vec<f64>), sb: &SimBox, threads: usize) -> Md {
    let yc = 0.5 * (sb.lo[1] + sb.hi[1]);
    let (x, v) = t0;
    let n = x.len() / 2;
    let (mut xs, mut vs, mut groups, mut ids) = (vec![], vec![], vec![], vec![]);
    for a in 0..n {
        let dy = (x[2 * a + 1] - yc).abs();
        if dy > H + W {
            continue;
        }
        xs.extend_from_slice(&x[2 * a..2 * a + 2]);
        vs.extend_from_slice(&v[2 * a..2 * a + 2]);
        groups.push(if dy > H {
            Group::Ghost
        } else if dy > H - RC {
            Group::Boundary
        } else {
            Group::Real
        });
        ids.push(a as i64 + 1);
    }
    let m = ids.len();
    let mut sys = System::new(2, xs, vec![1.0; m], groups, ids).unwrap();
    sys.v = vs;
    let b = SimBox::new(
        2,
        [sb.lo[0], yc - H - W - 2.0, -0.5],
        [sb.hi[0], yc + H + W + 2.0, 0.5],
        [true, false, true],
    )
    .unwrap();
    Md::new(sys, b, Units::Lj, lj(), SKIN, DT, threads).unwrap()
}

/// The reference entries (`dim` = 2 per atom) of the atoms with ids `ids`.
fn pick(all: &[f64], ids: &[i64]) -> Vec<f64> {
    ids.iter()
        .flat_map(|&id| {
            let a = (id - 1) as usize;
            [all[2 * a], all[2 * a + 1]]
        })
        .collect()
}

/// Largest |Δ| over the integrated atoms of `md` against the reference entries.
fn interior_error(md: &Md, x: &[f64], v: &[f64]) -> (f64, f64) {
    let ids: Vec<i64> = md.index_by_id().iter().map(|&i| md.sys.id[i]).collect();
    let g = md.groups_by_id();
    let (xm, vm) = (md.positions_by_id(), md.velocities_by_id());
    let (xr, vr) = (pick(x, &ids), pick(v, &ids));
    let (mut ex, mut ev) = (0.0f64, 0.0f64);
    for a in 0..ids.len() {
        if g[a] == Group::Ghost {
            continue;
        }
        for k in 0..2 {
            ex = ex.max((xm[2 * a + k] - xr[2 * a + k]).abs());
            ev = ev.max((vm[2 * a + k] - vr[2 * a + k]).abs());
        }
    }
    (ex, ev)
}

/// Run the strip for `steps` steps with the ghosts following the reference (or held still);
/// returns the worst interior errors over the run.
fn run_strip(traj: &Traj, sb: &SimBox, steps: usize, follow: bool) -> (f64, f64, Md) {
    let mut md = strip(&traj[0], sb, 1);
    let gids = md.ghost_ids();
    let (mut wx, mut wv) = (0.0f64, 0.0f64);
    for s in 0..steps {
        let (gx, gv) = (pick(&traj[s + 1].0, &gids), pick(&traj[s + 1].1, &gids));
        if follow {
            md.step_with(false, |m| m.set_ghost_positions(&gx, Some(&gv)))
                .unwrap();
        } else {
            md.step(false).unwrap();
        }
        let (ex, ev) = interior_error(&md, &traj[s + 1].0, &traj[s + 1].1);
        wx = wx.max(ex);
        wv = wv.max(ev);
    }
    (wx, wv, md)
}

#[test]
fn ghosts_following_a_larger_run_reproduce_its_interior() {
    let steps = 200;
    let (traj, sb) = trajectory(steps);
    let (wx, wv, md) = run_strip(&traj, &sb, steps, true);
    let g = md.groups_by_id();
    let count = |w: Group| g.iter().filter(|&&a| a == w).count();
    eprintln!(
        "strip: {} Real, {} Boundary, {} Ghost of the reference's {}; {steps} steps of {DT}: interior max |Δx| = {wx:.3e}, max |Δv| = {wv:.3e}, {} list builds",
        count(Group::Real),
        count(Group::Boundary),
        count(Group::Ghost),
        traj[0].0.len() / 2,
        md.list.builds
    );
    assert!(count(Group::Boundary) > 0 && count(Group::Real) > 0);
    assert!(md.list.builds > 1, "the run rebuilt its list");
    // the per-group accessors: the ghosts sit where they were prescribed, in ghost-id order
    let gids = md.ids_in_group(Group::Ghost);
    assert_eq!(gids, md.ghost_ids());
    let (gx, gv) = md.state_in_group(Group::Ghost);
    let close = |a: &[f64], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(p, q)| (p - q).abs() <= 1e-12)
    };
    assert!(close(&gx, &pick(&traj[steps].0, &gids)));
    assert!(close(&gv, &pick(&traj[steps].1, &gids)));
    let bids = md.ids_in_group(Group::Boundary);
    let (bx, _) = md.state_in_group(Group::Boundary);
    assert_eq!(bx.len(), 2 * bids.len());
    assert_eq!(md.ids().len(), md.sys.n_atoms());
    // displacements from the step-0 positions (the strip's x0), across periodic wraps
    let x0 = pick(&traj[0].0, &md.ids());
    let xs = pick(&traj[steps].0, &md.ids());
    let u = md.displacements_by_id();
    let g = md.groups_by_id();
    for a in 0..u.len() / 2 {
        if g[a] != Group::Ghost {
            for k in 0..2 {
                let e = (u[2 * a + k] - (xs[2 * a + k] - x0[2 * a + k])).abs();
                assert!(e <= 1e-10, "displacement of atom {a}: {e:e}");
            }
        }
    }
    assert!(
        wx <= 1e-10 && wv <= 1e-9,
        "interior differs: |Δx| {wx:e}, |Δv| {wv:e}"
    );
    // control: ghosts held at their initial positions
    let (cx, cv, _) = run_strip(&traj, &sb, steps, false);
    eprintln!("control (ghosts held still): interior max |Δx| = {cx:.3e}, max |Δv| = {cv:.3e}");
    assert!(
        cx > 1e-4,
        "held ghosts should change the interior (|Δx| {cx:e})"
    );
}

/// An engine with the interior atoms at rest on the lattice and the upper ghost band moved by
/// `dy` (through `set_ghost_positions` in the hook of one step).
fn moved_ghosts(dy: f64, neigh: NeighModify) -> Md {
    let r = reference(1);
    let zero = (r.positions_by_id(), vec![0.0; r.sys.v.len()]);
    let sb = r.simbox;
    let mut md = strip(&zero, &sb, 1);
    md.neigh = neigh;
    let yc = 0.5 * (sb.lo[1] + sb.hi[1]);
    let gids = md.ghost_ids();
    let mut gx = pick(&zero.0, &gids);
    for p in gx.chunks_exact_mut(2) {
        if p[1] > yc {
            p[1] += dy;
        }
    }
    md.step_with(false, |m| m.set_ghost_positions(&gx, None))
        .unwrap();
    md
}

#[test]
fn prescribed_ghost_motion_triggers_a_rebuild() {
    // moving the upper ghosts 0.6 σ inwards brings pairs at √7 a = 2.997 σ inside r_c = 2.5
    let md = moved_ghosts(-0.6, NeighModify::default());
    assert_eq!(md.list.builds, 2, "a ghost moved more than half the skin");
    // a fresh engine at the same positions
    let ids: Vec<i64> = md.index_by_id().iter().map(|&i| md.sys.id[i]).collect();
    let mut sys = System::new(
        2,
        md.positions_by_id(),
        vec![1.0; ids.len()],
        md.groups_by_id(),
        ids,
    )
    .unwrap();
    sys.v = md.velocities_by_id();
    let fresh = Md::new(sys, md.simbox, Units::Lj, lj(), SKIN, DT, 1).unwrap();
    let err = |a: &Md| {
        let (fa, fb) = (a.forces_by_id(), fresh.forces_by_id());
        let scale = fb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        fa.iter()
            .zip(&fb)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()))
            / scale
    };
    let e = err(&md);
    eprintln!("ghosts moved 0.6: forces vs a fresh engine, max |Δf| / max |f| = {e:.3e}");
    assert!(e <= 1e-12, "forces after the ghost move: {e:e}");
    // control: no rebuild allowed → pairs missing
    let stale = moved_ghosts(
        -0.6,
        NeighModify {
            every: 1000,
            delay: 1000,
            check: true,
        },
    );
    assert_eq!(stale.list.builds, 1);
    // between steps: set_ghost_positions + update_forces rebuilds and gives the same forces
    let r = reference(1);
    let zero = (r.positions_by_id(), vec![0.0; r.sys.v.len()]);
    let mut between = strip(&zero, &r.simbox, 1);
    let yc = 0.5 * (r.simbox.lo[1] + r.simbox.hi[1]);
    let mut gx = pick(&zero.0, &between.ghost_ids());
    for p in gx.chunks_exact_mut(2) {
        if p[1] > yc {
            p[1] -= 0.6;
        }
    }
    between.set_ghost_positions(&gx, None).unwrap();
    between.update_forces().unwrap();
    assert_eq!(between.list.builds, 2, "update_forces rebuilt the list");
    let (fa, fb) = (between.forces_by_id(), md.forces_by_id());
    let ids = between.ids();
    let g = between.groups_by_id();
    let scale = fb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut e = 0.0f64;
    for a in 0..ids.len() {
        if g[a] != Group::Ghost {
            for k in 0..2 {
                e = e.max((fa[2 * a + k] - fb[2 * a + k]).abs() / scale);
            }
        }
    }
    eprintln!("ghosts moved between steps + update_forces: interior max |Δf| / max |f| = {e:.3e}");
    assert!(e <= 1e-12, "update_forces: {e:e}");
    let e = err(&stale);
    eprintln!("control without the rebuild: max |Δf| / max |f| = {e:.3e}");
    assert!(e > 1e-6, "a stale list should miss pairs ({e:e})");
}

/// 1 eV/Å per amu in Å/ps², from the SI definitions (e, u), independent of the engine's
/// constant.
fn ev_per_angstrom_amu_in_angstrom_per_ps2() -> f64 {
    let ev = 1.602_176_634e-19; // J
    let amu = 1.660_539_066_60e-27; // kg
    ev / 1e-10 / amu * 1e10 / 1e24
}

#[test]
fn constant_external_force_accelerates_the_centre_of_mass() {
    // argon-like LJ in metal units: ε 0.0104 eV, σ 3.4 Å, r_c 8.5 Å, m 39.948 amu, fcc 5.26 Å
    let lat = Lattice::from_lammps("fcc", 5.26, Units::Metal).unwrap();
    let (sb, x) = lat.fill_block([0.0, 4.0, 0.0, 4.0, 0.0, 4.0]).unwrap();
    let n = x.len() / 3;
    let m = 39.948;
    let mut sys = System::new(
        3,
        x,
        vec![m; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    create_velocities(&mut sys, Units::Metal, 40.0, 99);
    let pot = ManyBody::LjCut(LjCut::new(1, 0.0104, 3.4, 8.5, false).unwrap());
    let dt = 0.002;
    let mut md = Md::new(sys, sb, Units::Metal, pot, 1.0, dt, 2).unwrap();
    let fe = [1e-3, -2e-3, 5e-4]; // eV/Å on every atom
    let all: Vec<f64> = (0..n).flat_map(|_| fe).collect();
    md.set_external_forces(&all).unwrap();
    md.forces(true);
    let com = |md: &Md| {
        let (x, v) = (md.positions_by_id(), md.velocities_by_id());
        let mut c = [[0.0f64; 3]; 2];
        for a in 0..n {
            for k in 0..3 {
                c[0][k] += x[3 * a + k] / n as f64;
                c[1][k] += v[3 * a + k] / n as f64;
            }
        }
        c
    };
    let c0 = com(&md);
    let steps = 100;
    for _ in 0..steps {
        md.step(false).unwrap();
    }
    let c1 = com(&md);
    let t = steps as f64 * dt;
    let si = ev_per_angstrom_amu_in_angstrom_per_ps2();
    for k in 0..3 {
        let a_expected = fe[k] / m * Units::Metal.force_to_accel();
        let a = (c1[1][k] - c0[1][k]) / t;
        let rel = ((a - a_expected) / a_expected).abs();
        let rel_si = ((a - fe[k] / m * si) / (fe[k] / m * si)).abs();
        let dx = c1[0][k] - c0[0][k] - c0[1][k] * t;
        let rel_x = ((dx - 0.5 * a_expected * t * t) / (0.5 * a_expected * t * t)).abs();
        eprintln!(
            "axis {k}: F = {} eV/Å, COM accel {a:.12e} Å/ps², F/m·ftm2v {a_expected:.12e} (rel {rel:.2e}), vs SI {rel_si:.2e}; COM displacement vs ½at² rel {rel_x:.2e}",
            fe[k]
        );
        assert!(rel <= 1e-10, "axis {k}: COM acceleration rel error {rel:e}");
        assert!(
            rel_si <= 1e-6,
            "axis {k}: units (vs SI) rel error {rel_si:e}"
        );
        assert!(
            rel_x <= 1e-8,
            "axis {k}: COM displacement rel error {rel_x:e}"
        );
    }
}

#[test]
fn one_and_two_threads_identical_with_groups_and_external_forces() {
    let steps = 100;
    let (traj, sb) = trajectory(steps);
    let run = |threads: usize| {
        let mut md = strip(&traj[0], &sb, threads);
        let n = md.sys.n_atoms();
        // a deterministic, non-uniform external force (force units)
        let fe: Vec<f64> = (0..2 * n)
            .map(|k| 0.05 * ((k as f64) * 0.37).sin())
            .collect();
        md.set_external_forces(&fe).unwrap();
        md.forces(true);
        let gids = md.ghost_ids();
        for s in 0..steps {
            let (gx, gv) = (pick(&traj[s + 1].0, &gids), pick(&traj[s + 1].1, &gids));
            md.step_with(s + 1 == steps, |m| m.set_ghost_positions(&gx, Some(&gv)))
                .unwrap();
        }
        let th = md.thermo();
        let mut bytes = Vec::new();
        for v in [
            md.positions_by_id(),
            md.velocities_by_id(),
            md.forces_by_id(),
        ] {
            for x in v {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
        for x in [th.temp, th.pe, th.ke, th.press] {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        (bytes, md.list.slabs.len(), md.list.builds)
    };
    let (a, slabs, builds) = run(1);
    let (b, _, _) = run(2);
    eprintln!(
        "strip with ghosts + external forces, {steps} steps: {} bytes compared, {slabs} slabs, {builds} list builds",
        a.len()
    );
    assert!(slabs >= 3, "the slab decomposition is exercised");
    assert!(a == b, "1 and 2 threads differ");
}

#[test]
fn bad_group_and_external_force_input_is_one_clear_error() {
    let mut md = reference(1);
    let n = md.sys.n_atoms();
    // a group vector of the wrong length
    let e = md.set_groups(&vec![Group::Real; n - 1]).unwrap_err();
    assert!(
        matches!(e, AtomisticError::LengthMismatch { name: "groups", .. }),
        "{e}"
    );
    eprintln!("set_groups(n − 1): {e}");
    let mut sys = md.sys.clone();
    sys.group.push(Group::Ghost);
    let e = Md::new(sys, md.simbox, Units::Lj, lj(), SKIN, DT, 1).unwrap_err();
    assert!(e.to_string().contains("`group`"), "{e}");
    eprintln!("Md::new with n + 1 groups: {e}");
    // non-finite external forces: refused, nothing changed
    let mut f = vec![0.5; 2 * n];
    f[7] = f64::NAN;
    let e = md.set_external_forces(&f).unwrap_err();
    assert_eq!(
        e,
        AtomisticError::NonFinite {
            name: "external forces",
            index: 7
        }
    );
    assert!(md.sys.f_ext.iter().all(|&v| v == 0.0));
    eprintln!("set_external_forces(NaN): {e}");
    let e = md.set_external_forces(&f[..5]).unwrap_err();
    assert!(e.to_string().contains("external forces"), "{e}");
    let mut sys = md.sys.clone();
    sys.f_ext[3] = f64::INFINITY;
    let e = Md::new(sys, md.simbox, Units::Lj, lj(), SKIN, DT, 1).unwrap_err();
    assert!(e.to_string().contains("`f_ext`"), "{e}");
    eprintln!("Md::new with f_ext = inf: {e}");
    // ghosts: wrong length, non-finite
    let mut g = vec![Group::Real; n];
    g[0] = Group::Ghost;
    g[5] = Group::Ghost;
    md.set_groups(&g).unwrap();
    assert_eq!(md.ghost_ids(), vec![1, 6]);
    let e = md.set_ghost_positions(&[0.0; 3], None).unwrap_err();
    assert!(e.to_string().contains("ghost x"), "{e}");
    eprintln!("set_ghost_positions(3 values for 2 ghosts): {e}");
    let e = md
        .set_ghost_positions(&[0.0; 4], Some(&[0.0, f64::INFINITY, 0.0, 0.0]))
        .unwrap_err();
    assert!(e.to_string().contains("ghost v"), "{e}");
    eprintln!("set_ghost_positions(v = inf): {e}");
}

/// Issue 5's ghost-force property at the engine level: a hex strip under a uniform static
/// strain (ε_xx = 1 %, ε_yy = −0.5 %, periodic x box strained with it), ghost bands held at the
/// strained lattice sites, stays at rest: max |f| on the integrated atoms relative to one
/// nearest-neighbour bond force, at step 0 and after 200 steps.
#[test]
fn static_strain_with_ghosts_stays_at_rest() {
    let (exx, eyy) = (0.01, -0.005);
    let r = reference(1);
    let sb0 = r.simbox;
    let yc = 0.5 * (sb0.lo[1] + sb0.hi[1]);
    let x0 = r.positions_by_id();
    let strained: Vec<f64> = x0
        .chunks_exact(2)
        .flat_map(|p| {
            [
                sb0.lo[0] + (p[0] - sb0.lo[0]) * (1.0 + exx),
                yc + (p[1] - yc) * (1.0 + eyy),
            ]
        })
        .collect();
    let mut sb = sb0;
    sb.hi[0] = sb0.lo[0] + (sb0.hi[0] - sb0.lo[0]) * (1.0 + exx);
    // the strip selection by the unstrained rows, then strained positions, at rest
    let md0 = strip(&(x0.clone(), vec![0.0; x0.len()]), &sb0, 1);
    let ids = md0.ids();
    let g = md0.groups_by_id();
    let m = ids.len();
    let sys = System::new(2, pick(&strained, &ids), vec![1.0; m], g.clone(), ids).unwrap();
    let b = SimBox::new(
        2,
        [sb.lo[0], md0.simbox.lo[1], -0.5],
        [sb.hi[0], md0.simbox.hi[1], 0.5],
        [true, false, true],
    )
    .unwrap();
    let mut md = Md::new(sys, b, Units::Lj, lj(), SKIN, DT, 2).unwrap();
    let a = Lattice::from_lammps("hex", 0.9, Units::Lj)
        .unwrap()
        .nearest_neighbour_distance()
        * (1.0 + exx);
    let bond = match &md.pot {
        ManyBody::LjCut(p) => p.eval(0, a * a).1.abs() * a,
        _ => unreachable!(),
    };
    let worst = |md: &Md| {
        let (f, v, g) = (md.forces_by_id(), md.velocities_by_id(), md.groups_by_id());
        let mut w = (0.0f64, 0.0f64);
        for i in 0..g.len() {
            if g[i] != Group::Ghost {
                for k in 0..2 {
                    w.0 = w.0.max(f[2 * i + k].abs() / bond);
                    w.1 = w.1.max(v[2 * i + k].abs());
                }
            }
        }
        w
    };
    let (f0, _) = worst(&md);
    for _ in 0..200 {
        md.step(false).unwrap();
    }
    let (f1, v1) = worst(&md);
    eprintln!("static strain (1 %, −0.5 %) with held ghosts: max |f| / bond force {f0:.3e} at step 0, {f1:.3e} after 200 steps (max |v| {v1:.3e}); bond force {bond:.4}");
    // positions carry ~1e-15 relative round-off, times the LJ stiffness (~60 ε/σ²)
    assert!(
        f0 <= 1e-11 && f1 <= 1e-11,
        "the strained strip moves: {f0:e}, {f1:e}"
    );
}
