//! Issue 3: per-cell temperature (peculiar velocities, dof = dim·(n − 1)) and velocity
//! rescaling about the local centre-of-mass velocity.

use atomistic::thermo_cells::{assign_grid, cell_thermo, rescale_cells};
use atomistic::{create_velocities, Group, Lattice, System, Units};

fn crystal(units: Units) -> (System, atomistic::SimBox) {
    let lat = Lattice::from_lammps("fcc", 3.615, units).unwrap();
    let (sb, x) = lat.fill_block([0.0, 6.0, 0.0, 6.0, 0.0, 6.0]).unwrap();
    let n = x.len() / 3;
    let mut sys = System::new(
        3,
        x,
        vec![63.55; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    for i in 0..n {
        sys.mass[i] = if i % 3 == 0 { 58.69 } else { 63.55 };
    }
    create_velocities(&mut sys, units, 300.0, 4711);
    // a non-uniform drift so every cell has its own centre-of-mass velocity
    for i in 0..n {
        let xi = sys.x[3 * i];
        sys.v[3 * i + 1] += 0.3 * (xi / 21.69).sin();
        sys.v[3 * i + 2] -= 0.1;
    }
    (sys, sb)
}

fn momenta(sys: &System, cell: &[usize], nc: usize) -> Vec<[f64; 3]> {
    let mut p = vec![[0.0; 3]; nc];
    for (i, &c) in cell.iter().enumerate() {
        for k in 0..3 {
            p[c][k] += sys.mass[i] * sys.v[3 * i + k];
        }
    }
    p
}

#[test]
fn cell_temperature_is_peculiar() {
    let (mut sys, sb) = crystal(Units::Metal);
    let (cell, nc) = assign_grid(&sys, &sb, [3, 2, 2]);
    assert_eq!(nc, 12);
    let a = cell_thermo(&sys, Units::Metal, &cell, nc);
    // adding a uniform velocity to one cell changes its vcm, not its temperature
    for (i, &c) in cell.iter().enumerate() {
        if c == 5 {
            sys.v[3 * i] += 7.0;
        }
    }
    let b = cell_thermo(&sys, Units::Metal, &cell, nc);
    for c in 0..nc {
        assert_eq!(a[c].n, 864 / 12);
        assert_eq!(a[c].dof, 3 * (a[c].n - 1));
        let rel = ((a[c].temp - b[c].temp) / a[c].temp).abs();
        assert!(rel < 1e-12, "cell {c}: {rel:e}");
    }
    assert!((b[5].vcm[0] - a[5].vcm[0] - 7.0).abs() < 1e-12);
    // one cell holding everything: the global temperature (dof = 3N − 3) of create_velocities
    // without the drift
    let (mut s2, _) = crystal(Units::Metal);
    create_velocities(&mut s2, Units::Metal, 300.0, 4711);
    let all = cell_thermo(&s2, Units::Metal, &vec![0; s2.n_atoms()], 1);
    assert!((all[0].temp - 300.0).abs() < 1e-9, "{}", all[0].temp);
}

#[test]
fn rescale_keeps_momentum_and_hits_target() {
    for units in [Units::Metal, Units::Lj] {
        let (mut sys, sb) = crystal(units);
        let (cell, nc) = assign_grid(&sys, &sb, [3, 3, 2]);
        let p0 = momenta(&sys, &cell, nc);
        let target: Vec<f64> = (0..nc).map(|c| 50.0 + 37.5 * c as f64).collect();
        let before = rescale_cells(&mut sys, units, &cell, nc, &target);
        let after = cell_thermo(&sys, units, &cell, nc);
        let p1 = momenta(&sys, &cell, nc);
        let (mut dp, mut dt): (f64, f64) = (0.0, 0.0);
        for c in 0..nc {
            let pm = p0[c].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for k in 0..3 {
                dp = dp.max((p1[c][k] - p0[c][k]).abs() / pm);
                assert!((after[c].vcm[k] - before[c].vcm[k]).abs() <= 1e-12 * pm / after[c].mass);
            }
            dt = dt.max(((after[c].temp - target[c]) / target[c]).abs());
        }
        eprintln!("{units:?}: {nc} cells: max relative momentum change {dp:.2e}, max relative |T − T*| {dt:.2e}");
        assert!(dp <= 1e-12, "momentum change {dp:e}");
        assert!(dt <= 1e-12, "temperature miss {dt:e}");
    }
}

#[test]
fn degenerate_cells_untouched() {
    let (mut sys, sb) = crystal(Units::Metal);
    let (mut cell, nc) = assign_grid(&sys, &sb, [2, 1, 1]);
    // cell 1 gets a single atom; the rest go to cell 0 (or no cell)
    for (i, c) in cell.iter_mut().enumerate() {
        *c = if i == 0 {
            1
        } else if i % 2 == 0 {
            0
        } else {
            atomistic::thermo_cells::NO_CELL
        };
    }
    let v0 = sys.v.clone();
    rescale_cells(&mut sys, Units::Metal, &cell, nc, &[100.0, 100.0]);
    assert_eq!(
        &sys.v[0..3],
        &v0[0..3],
        "a one-atom cell (dof 0) is not rescaled"
    );
    assert_eq!(
        &sys.v[3..6],
        &v0[3..6],
        "an atom of no cell is not rescaled"
    );
    let t = cell_thermo(&sys, Units::Metal, &cell, nc);
    assert!((t[0].temp - 100.0).abs() < 1e-10);
    assert_eq!(t[1].dof, 0);
}
