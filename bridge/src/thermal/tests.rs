use super::*;

/// SplitMix64 (seeded, deterministic) with Box–Muller normals.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

fn grid2d(nodes: [usize; 2]) -> ThermalGrid {
    ThermalGrid::new(
        ThermalGridParams {
            origin: [0.0, 0.0],
            lengths: [8.0, 6.0],
            nodes,
            rho_cp: 2.0,
            kappa: 0.7,
        },
        1.0,
    )
    .expect("grid")
}

#[test]
fn grid_energy_change_equals_boundary_heat() {
    for nodes in [[9, 7], [17, 1]] {
        let mut g = grid2d(nodes);
        let mut rng = Rng(7);
        for t in g.temperature.iter_mut() {
            *t = 1.0 + rng.next();
        }
        let tb: Vec<f64> = (0..g.boundary_nodes().len())
            .map(|i| 2.0 + (i as f64 * 0.3).sin())
            .collect();
        g.set_boundary(&tb).expect("boundary");
        let (mut worst, mut worst_state) = (0.0_f64, 0.0_f64);
        let cap = 2.0 * g.cell_volume();
        for _ in 0..50 {
            let t0 = g.temperature.clone();
            let s = g.step(1.3).expect("step");
            // The grid's energy change node by node, Σ_p ρc_p V (T_p' − T_p), and the ledger the rescale uses.
            let de: f64 = (0..t0.len())
                .filter(|k| !g.boundary_nodes().contains(k))
                .map(|k| cap * (g.temperature[k] - t0[k]))
                .sum();
            let node_sum: f64 = s.node_energy_change.iter().sum();
            worst = worst.max((node_sum - s.heat_in).abs() / s.heat_in.abs());
            // T is stored in f64: each sub-step rounds T_p to eps·|T_p|, a floor ~n_sub·eps·E on ΔE.
            worst_state = worst_state.max((de - s.heat_in).abs() / g.interior_energy());
            assert!(s.substeps as f64 >= 1.3 / g.stable_substep());
        }
        println!(
            "{nodes:?} (dim {}): max |Σ_p ΔE_p − Q| / |Q| = {worst:.2e}; \
             max |Σ_p ρc_p V ΔT_p − Q| / E_interior = {worst_state:.2e}",
            g.dim()
        );
        assert!(worst < 1e-12, "{worst}");
        assert!(worst_state < 1e-14, "{worst_state}");
    }
}

#[test]
fn one_d_steady_state_is_linear() {
    let mut g = grid2d([11, 1]);
    let nb = g.boundary_nodes().len();
    assert_eq!(nb, 2);
    g.set_boundary(&[1.0, 3.0]).expect("boundary");
    for _ in 0..2000 {
        g.step(1.0).expect("step");
    }
    let err = (0..11)
        .map(|i| (g.temperature[i] - (1.0 + 0.2 * i as f64)).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-9, "{err}");
    // Steady: nothing crosses net, Q ≈ 0 over a step; the flux through each end is κ A ΔT/L.
    let s = g.step(1.0).expect("step");
    assert!(s.heat_in.abs() < 1e-9, "{}", s.heat_in);
}

fn atoms(
    n_side: usize,
    extent: [f64; 2],
    rng: &mut Rng,
    sigma_v: f64,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut x = Vec::new();
    let mut v = Vec::new();
    let mut m = Vec::new();
    for j in 0..n_side {
        for i in 0..n_side {
            x.push((i as f64 + 0.5) / n_side as f64 * extent[0]);
            x.push((j as f64 + 0.5) / n_side as f64 * extent[1]);
            let mass = 1.0 + 0.5 * rng.next();
            m.push(mass);
            v.push(0.3 + sigma_v * rng.normal() / mass.sqrt());
            v.push(-0.2 + sigma_v * rng.normal() / mass.sqrt());
        }
    }
    (x, v, m)
}

#[test]
fn rescale_ledger_and_momentum_are_exact() {
    let mut g = grid2d([9, 7]);
    let tb: Vec<f64> = (0..g.boundary_nodes().len())
        .map(|i| if i % 3 == 0 { 3.0 } else { 1.5 })
        .collect();
    g.set_boundary(&tb).expect("boundary");
    let cells = CellBinning {
        origin: [0.0, 0.0],
        lengths: [8.0, 6.0],
        cells: [4, 3],
    };
    let rescale = VelocityRescale {
        cells: cells.clone(),
        dim: 2,
    };
    let mut rng = Rng(11);
    let (x, mut v, m) = atoms(24, [8.0, 6.0], &mut rng, 1.0);
    let (mut worst_ledger, mut worst_p) = (0.0_f64, 0.0_f64);
    for _ in 0..20 {
        let s = g.step(1.0).expect("step");
        let dk = cells.targets(&g, &s).expect("targets");
        let target_sum: f64 = dk.iter().sum();
        let r = rescale.apply(&x, &m, &mut v, &dk).expect("rescale");
        let realised: f64 = r.realised.iter().sum();
        let rel = (realised - s.heat_in)
            .abs()
            .max((target_sum - s.heat_in).abs())
            / s.heat_in.abs();
        worst_ledger = worst_ledger.max(rel);
        worst_p = worst_p.max(r.momentum_change_max);
        assert!(r.lambda.iter().all(|l| l.is_finite()));
    }
    println!(
        "ledger |ΣΔK − Q|/|Q| ≤ {worst_ledger:.2e}; cell momentum change / Σm|v| ≤ {worst_p:.2e}"
    );
    assert!(worst_ledger <= 1e-12, "{worst_ledger}");
    assert!(worst_p <= 1e-12, "{worst_p}");
}

#[test]
fn degenerate_cells_are_named_errors_or_skipped() {
    let cells = CellBinning {
        origin: [0.0, 0.0],
        lengths: [2.0, 1.0],
        cells: [2, 1],
    };
    let r = VelocityRescale { cells, dim: 2 };
    // Cell 0: two atoms; cell 1: one atom.
    let x = vec![0.2, 0.5, 0.7, 0.5, 1.5, 0.5];
    let m = vec![1.0, 2.0, 1.0];
    let v0 = vec![1.0, 0.0, -0.5, 0.0, 3.0, 1.0];
    let mut v = v0.clone();
    let e = r
        .apply(&x, &m, &mut v, &[0.1, 0.1])
        .expect_err("one-atom cell");
    println!("{e}");
    assert!(matches!(
        e,
        BridgeError::CellCannotAbsorb {
            cell: 1,
            atoms: 1,
            ..
        }
    ));
    assert_eq!(v, v0, "nothing changed on error");
    // Zero target in the one-atom cell: skipped, no NaN.
    let rep = r.apply(&x, &m, &mut v, &[0.1, 0.0]).expect("skip");
    assert_eq!(rep.lambda[1], 1.0);
    assert!(v.iter().all(|x| x.is_finite()));
    assert!((rep.realised[0] - 0.1).abs() < 1e-15);
    // Cooling below zero peculiar energy.
    let k0 = 0.5 * (1.0 * (1.0f64 - 0.0).powi(2) + 2.0 * (0.5f64).powi(2)); // v_cm = 0 in x
    let _ = k0;
    let e = r.apply(&x, &m, &mut v, &[-10.0, 0.0]).expect_err("deficit");
    println!("{e}");
    assert!(matches!(e, BridgeError::CellEnergyDeficit { cell: 0, .. }));
    // All atoms of a cell moving together: no peculiar energy.
    let mut vt = vec![1.0, 1.0, 1.0, 1.0, 0.0, 0.0];
    let e = r
        .apply(&x, &m, &mut vt, &[0.5, 0.0])
        .expect_err("rigid cell");
    assert!(matches!(
        e,
        BridgeError::CellCannotAbsorb {
            cell: 0,
            atoms: 2,
            ..
        }
    ));
    // Outside the grid.
    let e = r
        .apply(&[5.0, 0.5, 0.7, 0.5, 1.5, 0.5], &m, &mut v, &[0.0, 0.0])
        .expect_err("outside");
    assert!(matches!(e, BridgeError::OutsideGrid { atom: 0, .. }));
    assert!(!e.to_string().contains('\n'));
}

#[test]
fn cell_temperature_counts_peculiar_dofs() {
    let cells = CellBinning {
        origin: [0.0, 0.0],
        lengths: [1.0, 1.0],
        cells: [1, 1],
    };
    let r = VelocityRescale { cells, dim: 2 };
    // Two unit masses, v = ±(1, 0) + (5, 5): K_pec = 1, dof = 2·(2 − 1) = 2 → T = 1/k_B.
    let x = vec![0.2, 0.2, 0.8, 0.8];
    let v = vec![6.0, 5.0, 4.0, 5.0];
    let t = r.temperatures(&x, &[1.0, 1.0], &v, KB_LJ).expect("t");
    assert!((t[0].expect("two atoms") - 1.0).abs() < 1e-15);
    let t = r.temperatures(&x, &[1.0, 1.0], &v, KB_METAL).expect("t");
    assert!((t[0].expect("two atoms") - 1.0 / 8.617_333_262e-5).abs() < 1e-9);
    let one = r.temperatures(&x[..2], &[1.0], &v[..2], KB_LJ).expect("t");
    assert_eq!(one[0], None);
}

#[test]
fn averaged_cell_temperatures_follow_the_grid() {
    // Einstein atoms (each tethered to its site, ω = 1, no interaction) under a heated boundary: the grid's
    // heat capacity ρc_p V equals the cell's n·dim·k_B, one interior node per cell, so the time-averaged cell
    // temperatures must follow the node temperatures. Bookkeeping check, not physics.
    let (nodes, h) = (9usize, 1.0);
    let per_side = 10; // atoms per cell side
    let interior = nodes - 2;
    let n_cell = per_side * per_side;
    let rho_cp = (n_cell * 2) as f64 * KB_LJ / (h * h);
    let mut g = ThermalGrid::new(
        ThermalGridParams {
            origin: [0.0, 0.0],
            lengths: [8.0, 8.0],
            nodes: [nodes, nodes],
            rho_cp,
            kappa: 0.05 * rho_cp,
        },
        1.0,
    )
    .expect("grid");
    let tb: Vec<f64> = g
        .boundary_nodes()
        .iter()
        .map(|&k| if k % nodes == 0 { 2.0 } else { 1.0 })
        .collect();
    g.set_boundary(&tb).expect("boundary");
    let cells = CellBinning {
        origin: [0.5, 0.5],
        lengths: [7.0, 7.0],
        cells: [interior, interior],
    };
    let rescale = VelocityRescale {
        cells: cells.clone(),
        dim: 2,
    };
    let mut rng = Rng(2024);
    let n_side = per_side * interior;
    let mut x0 = Vec::new();
    for j in 0..n_side {
        for i in 0..n_side {
            x0.push(0.5 + (i as f64 + 0.5) * 7.0 / n_side as f64);
            x0.push(0.5 + (j as f64 + 0.5) * 7.0 / n_side as f64);
        }
    }
    let n = x0.len() / 2;
    let m = vec![1.0; n];
    // Equipartition at T0 = 1: v ~ N(0, kT/m), displacement ~ N(0, kT/(mω²)); tiny so atoms stay in their cells.
    let amp = 1e-3; // length scale of the oscillation (ω = 1 in time units of the test, k = m ω² scaled)
    let mut v: Vec<f64> = (0..2 * n).map(|_| rng.normal()).collect();
    let mut u: Vec<f64> = (0..2 * n).map(|_| rng.normal()).collect(); // displacement in units of `amp`
    let pos =
        |u: &[f64]| -> Vec<f64> { x0.iter().zip(u).map(|(x, d)| x + amp * 1e-3 * d).collect() };
    // Remove the initial cell-to-cell energy scatter (it would persist: atoms do not exchange energy between
    // cells): peculiar kinetic energy dim(n−1)/2·k_B·T0 and potential energy dim·n/2·k_B·T0 in every cell.
    {
        let x = pos(&u);
        let t = rescale.temperatures(&x, &m, &v, KB_LJ).expect("t");
        let dk: Vec<f64> = t
            .iter()
            .map(|t| (1.0 - t.expect("atoms")) * (2 * (n_cell - 1)) as f64 / 2.0 * KB_LJ)
            .collect();
        rescale
            .apply(&x, &m, &mut v, &dk)
            .expect("initial temperature");
        let mut pe = vec![0.0; cells.len()];
        let cell: Vec<usize> = (0..n)
            .map(|a| cells.cell_of([x[2 * a], x[2 * a + 1]]).expect("inside"))
            .collect();
        for a in 0..n {
            pe[cell[a]] += 0.5 * (u[2 * a] * u[2 * a] + u[2 * a + 1] * u[2 * a + 1]);
        }
        for a in 0..n {
            let f = (n_cell as f64 * KB_LJ / pe[cell[a]]).sqrt();
            u[2 * a] *= f;
            u[2 * a + 1] *= f;
        }
    }
    let (dt_md, n_sub, steps, window) = (0.05, 20, 400, 200);
    let mut acc_cells = vec![0.0; cells.len()];
    let mut acc_nodes = vec![0.0; cells.len()];
    let mut samples = 0usize;
    let (mut worst_target, mut worst_realised) = (0.0_f64, 0.0_f64);
    for step in 0..steps {
        for _ in 0..n_sub {
            // Velocity Verlet of ü = −u (energy exact to O(δt²), no drift).
            for (ui, vi) in u.iter_mut().zip(v.iter_mut()) {
                *vi -= 0.5 * dt_md * *ui;
                *ui += dt_md * *vi;
                *vi -= 0.5 * dt_md * *ui;
            }
            if step >= steps - window {
                let t = rescale.temperatures(&pos(&u), &m, &v, KB_LJ).expect("t");
                for (a, t) in acc_cells.iter_mut().zip(&t) {
                    *a += t.expect("atoms");
                }
                for (c, a) in acc_nodes.iter_mut().enumerate() {
                    let (ci, cj) = (c % interior, c / interior);
                    *a += g.temperature[(cj + 1) * nodes + ci + 1];
                }
                samples += 1;
            }
        }
        let s = g.step(n_sub as f64 * dt_md).expect("grid step");
        let dk = cells.targets(&g, &s).expect("targets");
        let r = rescale.apply(&pos(&u), &m, &mut v, &dk).expect("rescale");
        let realised: f64 = r.realised.iter().sum();
        let target: f64 = dk.iter().sum();
        let k_total: f64 = v.iter().map(|x| 0.5 * x * x).sum();
        worst_target = worst_target.max((target - s.heat_in).abs() / s.heat_in.abs());
        worst_realised = worst_realised.max((realised - s.heat_in).abs() / s.heat_in.abs());
        // The velocities are stored in f64: the realised ΔK has a floor ~eps·K.
        assert!(
            (realised - s.heat_in).abs() <= 1e-12 * s.heat_in.abs() + 1e-14 * k_total,
            "ledger"
        );
    }
    println!(
        "ledger per particle step: |ΣΔK_c − Q|/|Q| ≤ {worst_target:.2e} (targets), ≤ {worst_realised:.2e} \
         (realised from the velocities)"
    );
    let mut worst = 0.0_f64;
    for c in 0..cells.len() {
        let (tc, tn) = (acc_cells[c] / samples as f64, acc_nodes[c] / samples as f64);
        worst = worst.max((tc - tn).abs() / tn);
    }
    let (hot, cold) = (
        acc_nodes[0] / samples as f64,
        acc_nodes[interior - 1] / samples as f64,
    );
    println!(
        "averaged over the last {window} particle steps: max |T_cell − T_grid| / T_grid = {worst:.3e} \
         (grid from {hot:.3} next to the heated edge to {cold:.3})"
    );
    assert!(hot > 1.2, "the heat reached the atoms: {hot}");
    assert!(worst <= 0.05, "{worst}");
}

/// Per-cell momentum `[cell][2]` and mass-weighted speed Σm|v| of a 2D velocity state.
fn cell_momenta(cells: &CellBinning, x: &[f64], m: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut p = vec![0.0; 2 * cells.len()];
    let mut s = vec![0.0; cells.len()];
    for a in 0..m.len() {
        let c = cells.cell_of([x[2 * a], x[2 * a + 1]]).expect("inside");
        p[2 * c] += m[a] * v[2 * a];
        p[2 * c + 1] += m[a] * v[2 * a + 1];
        s[c] += m[a] * v[2 * a].hypot(v[2 * a + 1]);
    }
    (p, s)
}

#[test]
fn split_rescale_equals_apply_bit_for_bit() {
    let mut g = grid2d([9, 7]);
    let tb: Vec<f64> = (0..g.boundary_nodes().len())
        .map(|i| if i % 2 == 0 { 2.5 } else { 0.5 })
        .collect();
    g.set_boundary(&tb).expect("boundary");
    let cells = CellBinning {
        origin: [0.0, 0.0],
        lengths: [8.0, 6.0],
        cells: [4, 3],
    };
    let rescale = VelocityRescale {
        cells: cells.clone(),
        dim: 2,
    };
    let mut rng = Rng(5);
    let (x, v0, m) = atoms(24, [8.0, 6.0], &mut rng, 1.0);
    let (mut v_one, mut v_split) = (v0.clone(), v0.clone());
    let (mut worst_ledger, mut worst_p, mut worst_p_cell) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut skipped_cells = 0usize;
    for step in 0..20 {
        let s = g.step(1.0).expect("step");
        let mut dk = cells.targets(&g, &s).expect("targets");
        if step % 5 == 0 {
            dk[3] = 0.0; // a skipped cell: λ = 1, untouched bit for bit
        }
        let before = v_split.clone();
        let r1 = rescale.apply(&x, &m, &mut v_one, &dk).expect("apply");
        let lambda = rescale.factors(&x, &m, &v_split, &dk).expect("factors");
        assert_eq!(v_split, before, "factors mutates nothing");
        let r2 = rescale
            .apply_factors(&x, &m, &mut v_split, &lambda)
            .expect("apply_factors");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&v_one), bits(&v_split), "velocities, step {step}");
        assert_eq!(bits(&r1.lambda), bits(&r2.lambda));
        assert_eq!(bits(&r1.realised), bits(&r2.realised));
        assert_eq!(
            r1.momentum_change_max.to_bits(),
            r2.momentum_change_max.to_bits()
        );
        for c in 0..cells.len() {
            if lambda[c] == 1.0 {
                skipped_cells += 1;
                for a in 0..m.len() {
                    if cells.cell_of([x[2 * a], x[2 * a + 1]]) == Some(c) {
                        assert_eq!(
                            bits(&v_split[2 * a..2 * a + 2]),
                            bits(&before[2 * a..2 * a + 2])
                        );
                    }
                }
            }
        }
        let target: f64 = dk.iter().sum();
        let realised: f64 = r2.realised.iter().sum();
        worst_ledger = worst_ledger.max((realised - target).abs() / target.abs());
        worst_p = worst_p.max(r2.momentum_change_max);
        let (p0, s0) = cell_momenta(&cells, &x, &m, &before);
        let (p1, _) = cell_momenta(&cells, &x, &m, &v_split);
        for c in 0..cells.len() {
            let dp = (p1[2 * c] - p0[2 * c]).hypot(p1[2 * c + 1] - p0[2 * c + 1]);
            let rel = dp / p0[2 * c].hypot(p0[2 * c + 1]);
            assert!(dp <= 1e-12 * s0[c], "cell {c}: |Δp| = {dp:e}");
            worst_p_cell = worst_p_cell.max(rel);
        }
    }
    println!(
        "split rescale: identical bytes to apply over 20 steps ({skipped_cells} skipped cells untouched); \
         |ΣΔK − Σtargets|/|Σtargets| ≤ {worst_ledger:.2e}; reported momentum change ≤ {worst_p:.2e}; \
         max cell |Δp|/|p| = {worst_p_cell:.2e}"
    );
    assert!(skipped_cells >= 4);
    assert!(worst_ledger <= 1e-12, "{worst_ledger}");
    assert!(worst_p <= 1e-12, "{worst_p}");
    assert!(worst_p_cell <= 1e-12, "{worst_p_cell}");
}

#[test]
fn bad_factors_are_refused_with_velocities_untouched() {
    let cells = CellBinning {
        origin: [0.0, 0.0],
        lengths: [2.0, 1.0],
        cells: [2, 1],
    };
    let r = VelocityRescale { cells, dim: 2 };
    let x = vec![0.2, 0.5, 0.7, 0.5, 1.5, 0.5, 1.8, 0.2];
    let m = vec![1.0, 2.0, 1.0, 1.5];
    let v0 = vec![1.0, 0.0, -0.5, 0.3, 3.0, 1.0, -1.0, 0.5];
    let mut v = v0.clone();
    for bad in [
        vec![1.1],
        vec![1.1, 0.9, 1.0],
        vec![1.1, f64::NAN],
        vec![f64::INFINITY, 1.0],
        vec![1.0, -0.5],
    ] {
        let e = r.apply_factors(&x, &m, &mut v, &bad).expect_err("refused");
        println!("λ = {bad:?}: {e}");
        assert!(!e.to_string().contains('\n'));
        assert_eq!(
            v.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            v0.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }
    let e = r
        .apply_factors(&x, &m, &mut v, &[1.0, -0.5])
        .expect_err("negative");
    assert!(e.to_string().contains("cell 1"), "{e}");
    // Mismatched velocities, atom outside the cells: refused, nothing changed.
    assert!(r.apply_factors(&x, &m, &mut v[..6], &[1.1, 1.1]).is_err());
    let mut xo = x.clone();
    xo[0] = 5.0;
    assert!(matches!(
        r.apply_factors(&xo, &m, &mut v, &[1.1, 1.1]),
        Err(BridgeError::OutsideGrid { atom: 0, .. })
    ));
    assert_eq!(v, v0);
    // λ = 0 is allowed: the cell is brought to rest about its centre of mass; K drops by K_peculiar.
    let rep = r.apply_factors(&x, &m, &mut v, &[0.0, 1.0]).expect("λ = 0");
    assert!((v[0] - v[2]).abs() < 1e-15 && (v[1] - v[3]).abs() < 1e-15);
    assert_eq!(&v[4..], &v0[4..]);
    assert_eq!(rep.realised[1], 0.0);
    // factors errs as apply does and leaves the input alone.
    let e = r.factors(&x, &m, &v0, &[-100.0, 0.0]).expect_err("deficit");
    assert!(matches!(e, BridgeError::CellEnergyDeficit { cell: 0, .. }));
    assert!(r.factors(&x, &m, &v0, &[0.1]).is_err());
}

/// Exact ½ Σ m (|v'|² − |v|²) of the stored velocities in double-double (TwoSum / fma TwoProduct), as the
/// reference for the realised ΔK (energy).
fn exact_kinetic_change(m: &[f64], v0: &[f64], v1: &[f64], dim: usize) -> f64 {
    // (hi, lo) accumulator with Neumaier-style two-sums.
    let two_sum = |a: f64, b: f64| {
        let s = a + b;
        let bb = s - a;
        (s, (a - (s - bb)) + (b - bb))
    };
    let (mut hi, mut lo) = (0.0_f64, 0.0_f64);
    let mut add = |x: f64| {
        let (s, e) = two_sum(hi, x);
        hi = s;
        lo += e;
    };
    for a in 0..m.len() {
        for x in 0..dim {
            let (o, n) = (v0[a * dim + x], v1[a * dim + x]);
            // m (n² − o²)/2 exactly as a sum of f64 terms: each square by TwoProduct, each product by m too.
            for (val, sign) in [(n, 1.0), (o, -1.0)] {
                let p = val * val;
                let pe = val.mul_add(val, -p);
                for t in [p, pe] {
                    let q = 0.5 * m[a] * t;
                    let qe = (0.5 * m[a]).mul_add(t, -q);
                    add(sign * q);
                    add(sign * qe);
                }
            }
        }
    }
    hi + lo
}

#[test]
fn realised_change_is_free_of_cancellation_for_tiny_targets() {
    // One cell, 400 atoms with a drift (v_cm ≠ 0, K_total ≈ 2 K_peculiar); targets ΔK/K_pec down to 1e-8.
    let cells = CellBinning {
        origin: [0.0, 0.0],
        lengths: [8.0, 6.0],
        cells: [1, 1],
    };
    let r = VelocityRescale {
        cells: cells.clone(),
        dim: 2,
    };
    let mut rng = Rng(99);
    let (x, v0, m) = atoms(20, [8.0, 6.0], &mut rng, 1.0);
    let k_pec = r.temperatures(&x, &m, &v0, KB_LJ).expect("t")[0].expect("atoms")
        * (2 * (m.len() - 1)) as f64
        / 2.0;
    println!("cell: {} atoms, K_peculiar = {k_pec:.3}", m.len());
    for xrel in [1e-4, 1e-6, 1e-8] {
        let target = [xrel * k_pec];
        // λ path (factors / apply_factors, what the MD does today).
        let lam = r.factors(&x, &m, &v0, &target).expect("λ");
        let mut v_l = v0.clone();
        let rep_l = r.apply_factors(&x, &m, &mut v_l, &lam).expect("apply λ");
        // The former form, per atom ½ m (|v'|² − |v|²) summed.
        let old: f64 = (0..m.len())
            .map(|a| {
                let n2 = v_l[2 * a].powi(2) + v_l[2 * a + 1].powi(2);
                let o2 = v0[2 * a].powi(2) + v0[2 * a + 1].powi(2);
                0.5 * m[a] * (n2 - o2)
            })
            .sum();
        let exact_l = exact_kinetic_change(&m, &v0, &v_l, 2);
        let err_new = (rep_l.realised[0] - exact_l).abs() / exact_l.abs();
        let err_old = (old - exact_l).abs() / exact_l.abs();
        // μ path (increments / apply_increments).
        let mu = r.increments(&x, &m, &v0, &target).expect("μ");
        let mut v_m = v0.clone();
        let rep_m = r.apply_increments(&x, &m, &mut v_m, &mu).expect("apply μ");
        let exact_m = exact_kinetic_change(&m, &v0, &v_m, 2);
        let err_new_m = (rep_m.realised[0] - exact_m).abs() / exact_m.abs();
        let ledger_l = (exact_l - target[0]).abs() / target[0];
        let ledger_m = (exact_m - target[0]).abs() / target[0];
        println!(
            "ΔK/K = {xrel:.0e}: |realised − exact|/|ΔK|: new form {err_new:.1e} (μ path {err_new_m:.1e}), \
             former form {err_old:.1e}; |exact − target|/target: λ path {ledger_l:.1e}, μ path {ledger_m:.1e}"
        );
        assert!(
            err_new <= 1e-14 && err_new_m <= 1e-14,
            "{err_new} {err_new_m}"
        );
        if xrel <= 1e-6 {
            assert!(err_old > 1e-12, "the former form would pass: {err_old}");
        }
        // λ = 1 + μ is what apply_factors does: same bytes when λ − 1 = μ exactly.
        let lam_m: Vec<f64> = mu.iter().map(|m| 1.0 + m).collect();
        if lam_m[0] - 1.0 == mu[0] {
            let mut v_c = v0.clone();
            r.apply_factors(&x, &m, &mut v_c, &lam_m)
                .expect("λ = 1 + μ");
            assert_eq!(v_c, v_m);
        }
        assert!(ledger_m <= ledger_l.max(1e-12) * 2.0);
    }
    // Bad increments are refused, velocities untouched.
    let mut v = v0.clone();
    for bad in [vec![], vec![f64::NAN], vec![-1.5]] {
        let e = r
            .apply_increments(&x, &m, &mut v, &bad)
            .expect_err("refused");
        println!("μ = {bad:?}: {e}");
        assert!(!e.to_string().contains('\n'));
    }
    assert_eq!(v, v0);
}

fn strip(cells: [usize; 2]) -> StripGrid {
    StripGrid::new(
        StripGridParams {
            origin: [0.0, 2.0],
            lengths: [8.0, 6.0],
            cells,
            rho_cp: 2.0,
            kappa: 0.7,
        },
        1.0,
    )
    .expect("strip")
}

#[test]
fn strip_energy_ledger_per_step() {
    for cells in [[12, 5], [1, 4], [2, 1], [16, 9]] {
        let mut g = strip(cells);
        let mut rng = Rng(3);
        for t in g.temperature.iter_mut() {
            *t = 1.0 + rng.next();
        }
        let nx = cells[0];
        let bottom: Vec<f64> = (0..nx).map(|i| 2.0 + (i as f64 * 0.7).sin()).collect();
        let top: Vec<f64> = (0..nx).map(|i| 0.5 + 0.3 * (i as f64).cos()).collect();
        g.set_boundary(&bottom, &top).expect("boundary");
        let binning = CellBinning {
            origin: [0.0, 2.0],
            lengths: [8.0, 6.0],
            cells: [nx.min(4), cells[1].min(3)],
        };
        let cap = 2.0 * g.cell_area();
        let (mut worst, mut worst_state, mut worst_targets) = (0.0_f64, 0.0_f64, 0.0_f64);
        for _ in 0..50 {
            let t0 = g.temperature.clone();
            let e0 = g.total_energy();
            let s = g.step(1.3).expect("step");
            assert!(s.substeps as f64 * g.stable_substep() >= 1.3);
            let sum: f64 = s.node_energy_change.iter().sum();
            worst = worst.max((sum - s.heat_in).abs() / s.heat_in.abs());
            let de: f64 = (0..t0.len())
                .map(|k| cap * (g.temperature[k] - t0[k]))
                .sum();
            worst_state = worst_state.max((de - s.heat_in).abs() / e0);
            let dk = binning.targets_strip(&g, &s).expect("targets");
            let tsum: f64 = dk.iter().sum();
            worst_targets = worst_targets.max((tsum - s.heat_in).abs() / s.heat_in.abs());
        }
        println!(
            "strip {cells:?}: max |Σ_p ΔE_p − Q|/|Q| = {worst:.1e}; |Σ_c ΔK_c − Q|/|Q| = {worst_targets:.1e}; \
             |Σ_p ρc_p A ΔT_p − Q|/E = {worst_state:.1e}"
        );
        assert!(worst <= 1e-13, "{worst}");
        assert!(worst_targets <= 1e-13, "{worst_targets}");
        assert!(worst_state <= 1e-14, "{worst_state}");
    }
}

#[test]
fn strip_steady_state_is_linear_in_y_and_uniform_in_x() {
    let mut g = strip([12, 5]);
    g.set_boundary(&[1.0; 12], &[3.0; 12]).expect("boundary");
    let (y0, h) = (2.0, 6.0);
    for _ in 0..800 {
        g.step(1.0).expect("step");
    }
    let mut err = 0.0_f64;
    let mut spread = 0.0_f64;
    for j in 0..5 {
        let row = &g.temperature[12 * j..12 * (j + 1)];
        let (lo, hi) = row
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &t| {
                (l.min(t), h.max(t))
            });
        spread = spread.max(hi - lo);
        for (i, t) in row.iter().enumerate() {
            let y = g.cell_centre(12 * j + i)[1];
            err = err.max((t - (1.0 + 2.0 * (y - y0) / h)).abs());
        }
    }
    let s = g.step(1.0).expect("step");
    println!(
        "steady: max |T − (T_b + ΔT (y − y0)/H)| = {err:.1e}; max spread along x = {spread:.1e}; Q = {:.1e}",
        s.heat_in
    );
    assert!(err < 1e-12, "{err}");
    assert!(spread < 1e-13, "{spread}");
    assert!(s.heat_in.abs() < 1e-12);
    // Face midpoints: the nx bottom ones at y0, then the top ones at y0 + H, at the cell x centres.
    let f = g.face_midpoints();
    assert_eq!(f.len(), 24);
    assert_eq!(f[0], [g.cell_centre(0)[0], 2.0]);
    assert_eq!(f[12 + 11], [g.cell_centre(11)[0], 8.0]);
    assert!((g.heat_capacity() - 2.0 * 48.0).abs() < 1e-12);
}

#[test]
fn strip_periodic_mode_decays_at_the_discrete_rate() {
    // T = T_f + A cos(2π m (i+½)/nx) sin(kπ (j+½)/ny) is an eigenvector of the scheme (faces at T_f; the
    // half-cell Dirichlet face is the antisymmetric ghost; T_f = 0 so that round-off scales with A): per sub-step A ← A (1 − δt_s r),
    // r = (κ/ρc_p) (4 sin²(π m/nx)/h_x² + 4 sin²(kπ/(2 ny))/h_y²).
    let (nx, ny) = (16usize, 6usize);
    for (m, k) in [(1usize, 1usize), (3, 1), (2, 3)] {
        let mut g = strip([nx, ny]);
        g.set_boundary(&vec![0.0; nx], &vec![0.0; nx]).expect("b");
        let [hx, hy] = g.spacing();
        let phi: Vec<f64> = (0..nx * ny)
            .map(|p| {
                let (i, j) = ((p % nx) as f64, (p / nx) as f64);
                (2.0 * std::f64::consts::PI * m as f64 * (i + 0.5) / nx as f64).cos()
                    * (k as f64 * std::f64::consts::PI * (j + 0.5) / ny as f64).sin()
            })
            .collect();
        let a0 = 0.1;
        for (t, f) in g.temperature.iter_mut().zip(&phi) {
            *t = a0 * f;
        }
        let sn = |x: f64| x.sin().powi(2);
        let r = 0.7 / 2.0
            * (4.0 * sn(std::f64::consts::PI * m as f64 / nx as f64) / (hx * hx)
                + 4.0 * sn(k as f64 * std::f64::consts::PI / (2.0 * ny as f64)) / (hy * hy));
        let (dt, steps) = (1.0, 3);
        let mut n_total = 0;
        let mut ds = 0.0;
        for _ in 0..steps {
            let s = g.step(dt).expect("step");
            n_total += s.substeps;
            ds = dt / s.substeps as f64;
        }
        let a_pred = a0 * (1.0 - ds * r).powi(n_total as i32);
        let resid = g
            .temperature
            .iter()
            .zip(&phi)
            .map(|(t, f)| (t - a_pred * f).abs())
            .fold(0.0, f64::max);
        let a_cont = a0 * (-r * dt * steps as f64).exp();
        println!(
            "mode (m={m}, k={k}): r = {r:.4}, A/A0 = {:.6e} predicted (FTCS, {n_total} sub-steps of {ds:.3}), \
             max |T − A φ| / A = {:.1e}; exp(−r t) = {:.6e}",
            a_pred / a0,
            resid / a_pred.abs(),
            a_cont / a0
        );
        // Round-off (eps·A0) in the slower modes grows relative to a fast mode: ~4e-13 for (3, 1).
        assert!(resid / a_pred.abs() < 1e-11, "{resid}");
    }
}

#[test]
fn strip_is_stable_and_bounded_at_its_sub_step() {
    // The highest mode (checkerboard in x, k = ny in y) has the largest |1 − δt_s r|; with δt_s ≤ ρc_p/Σa the
    // update is a convex combination, so T stays within the initial and face temperatures (max principle).
    let (nx, ny) = (16usize, 6usize);
    let mut g = strip([nx, ny]);
    let [hx, hy] = g.spacing();
    let mut rng = Rng(17);
    for t in g.temperature.iter_mut() {
        *t = rng.next();
    }
    let b: Vec<f64> = (0..nx).map(|_| rng.next()).collect();
    let tt: Vec<f64> = (0..nx).map(|_| rng.next()).collect();
    g.set_boundary(&b, &tt).expect("b");
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &t in g.temperature.iter().chain(&b).chain(&tt) {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let mut substeps = 0;
    for _ in 0..200 {
        let s = g.step(0.77).expect("step");
        substeps = s.substeps;
        for &t in &g.temperature {
            assert!(
                t >= lo - 1e-15 && t <= hi + 1e-15,
                "{t} outside [{lo}, {hi}]"
            );
        }
    }
    let ds = 0.77 / substeps as f64;
    let r_max = 0.7 / 2.0 * (4.0 / (hx * hx) + 4.0 / (hy * hy));
    // A pure checkerboard (no face) perturbation: growth factor per sub-step.
    let g_max = 1.0 - ds * r_max;
    println!(
        "sub-step {ds:.4} ≤ stable {:.4} ({substeps} per step of 0.77); |1 − δt_s r_max| = {:.3}; \
         T stayed within [{lo:.3}, {hi:.3}] over 200 steps",
        g.stable_substep(),
        g_max.abs()
    );
    assert!(ds <= g.stable_substep());
    assert!(g_max.abs() < 1.0);
}

#[test]
fn strip_bad_params_are_one_line_errors() {
    let ok = StripGridParams {
        origin: [0.0, 0.0],
        lengths: [8.0, 6.0],
        cells: [4, 3],
        rho_cp: 1.0,
        kappa: 1.0,
    };
    let mut cases: Vec<(StripGridParams, f64)> = vec![];
    let mut p = ok.clone();
    p.cells = [0, 3];
    cases.push((p, 1.0));
    let mut p = ok.clone();
    p.cells = [4, 0];
    cases.push((p, 1.0));
    let mut p = ok.clone();
    p.lengths = [-8.0, 6.0];
    cases.push((p, 1.0));
    let mut p = ok.clone();
    p.lengths = [8.0, f64::INFINITY];
    cases.push((p, 1.0));
    let mut p = ok.clone();
    p.rho_cp = 0.0;
    cases.push((p, 1.0));
    let mut p = ok.clone();
    p.kappa = f64::NAN;
    cases.push((p, 1.0));
    let mut p = ok.clone();
    p.origin = [f64::NAN, 0.0];
    cases.push((p, 1.0));
    cases.push((ok.clone(), f64::NAN));
    for (p, t0) in cases {
        let e = StripGrid::new(p, t0).expect_err("refused");
        println!("{e}");
        assert!(!e.to_string().contains('\n'));
    }
    let mut g = StripGrid::new(ok, 1.0).expect("ok");
    for (b, t) in [
        (vec![1.0; 3], vec![1.0; 4]),
        (vec![1.0; 4], vec![1.0; 5]),
        (vec![1.0; 4], vec![1.0, f64::NAN, 1.0, 1.0]),
    ] {
        let e = g.set_boundary(&b, &t).expect_err("refused");
        println!("{e}");
        assert!(!e.to_string().contains('\n'));
    }
    assert_eq!(g.boundary().0, &[1.0; 4]);
    for dt in [0.0, -1.0, f64::NAN] {
        let e = g.step(dt).expect_err("dt");
        println!("{e}");
    }
    let binning = CellBinning {
        origin: [0.0, 0.0],
        lengths: [8.0, 6.0],
        cells: [2, 2],
    };
    assert!(binning.targets_at(&[[1.0, 1.0]], &[1.0, 2.0], 3.0).is_err());
    assert!(matches!(
        binning.targets_at(&[[9.0, 1.0]], &[1.0], 1.0),
        Err(BridgeError::OutsideGrid { atom: 0, .. })
    ));
}

/// Einstein atoms (ω = 1, unit masses, no interaction, 2 k_B of heat capacity each) filling the strip
/// [0, 8] × [0, 6], heated through the bottom and top faces (T = 2, start T = 1), rescaled every particle step
/// (increments path). Returns the ratio of the atoms' mean kinetic-temperature rise to the grid's mean rise,
/// averaged over the last 10 of 60 particle steps, and the worst per-step ledger |Σ realised − Q|/|Q|.
fn einstein_strip(strip_grid: bool) -> (f64, f64) {
    let (lx, ly, nxa, nya) = (8.0, 6.0, 40usize, 30usize);
    let n = nxa * nya;
    let rho_cp = (2 * n) as f64 * KB_LJ / (lx * ly);
    let kappa = 0.05 * rho_cp;
    enum G {
        Strip(StripGrid),
        Nodes(ThermalGrid),
    }
    let mut grid = if strip_grid {
        let mut g = StripGrid::new(
            StripGridParams {
                origin: [0.0, 0.0],
                lengths: [lx, ly],
                cells: [8, 6],
                rho_cp,
                kappa,
            },
            1.0,
        )
        .expect("strip");
        g.set_boundary(&[2.0; 8], &[2.0; 8]).expect("b");
        G::Strip(g)
    } else {
        // The node-centred grid as the run used it: Dirichlet nodes on the x = 0, L columns too, held at the
        // initial temperature there (a periodic strip has no side faces), the faces at 2.
        let mut g = ThermalGrid::new(
            ThermalGridParams {
                origin: [0.0, 0.0],
                lengths: [lx, ly],
                nodes: [9, 7],
                rho_cp,
                kappa,
            },
            1.0,
        )
        .expect("grid");
        let tb: Vec<f64> = g
            .boundary_nodes()
            .iter()
            .map(|&k| {
                let j = k / 9;
                if j == 0 || j == 6 {
                    2.0
                } else {
                    1.0
                }
            })
            .collect();
        g.set_boundary(&tb).expect("b");
        G::Nodes(g)
    };
    let cells = CellBinning {
        origin: [0.0, 0.0],
        lengths: [lx, ly],
        cells: [4, 3],
    };
    let rescale = VelocityRescale {
        cells: cells.clone(),
        dim: 2,
    };
    let mut x0 = Vec::with_capacity(2 * n);
    for j in 0..nya {
        for i in 0..nxa {
            x0.push((i as f64 + 0.5) * lx / nxa as f64);
            x0.push((j as f64 + 0.5) * ly / nya as f64);
        }
    }
    let m = vec![1.0; n];
    let mut rng = Rng(4242);
    let mut v: Vec<f64> = (0..2 * n).map(|_| rng.normal()).collect();
    let mut u: Vec<f64> = (0..2 * n).map(|_| rng.normal()).collect();
    let x = x0.clone(); // displacements are far below the cell size: bin at the sites
                        // Start at T = 1 exactly: kinetic energy k_B T per atom, potential ½|u|² = k_B T per atom, per cell.
    let n_cell = n / cells.len();
    let t = rescale.temperatures(&x, &m, &v, KB_LJ).expect("t");
    let dk: Vec<f64> = t
        .iter()
        .map(|t| (1.0 - t.expect("atoms")) * (n_cell - 1) as f64 * KB_LJ)
        .collect();
    rescale.apply(&x, &m, &mut v, &dk).expect("T0");
    let pe: f64 = u.iter().map(|d| 0.5 * d * d).sum();
    let f = (n as f64 * KB_LJ / pe).sqrt();
    u.iter_mut().for_each(|d| *d *= f);
    let kinetic_t = |v: &[f64]| v.iter().map(|x| 0.5 * x * x).sum::<f64>() / (n as f64 * KB_LJ);
    let t_atoms0 = kinetic_t(&v);
    let (dt_md, n_sub, steps, window) = (0.05, 20, 60, 10);
    let (mut acc_a, mut acc_g, mut worst) = (0.0, 0.0, 0.0_f64);
    for step in 0..steps {
        let mut t_a = 0.0;
        for _ in 0..n_sub {
            for (ui, vi) in u.iter_mut().zip(v.iter_mut()) {
                *vi -= 0.5 * dt_md * *ui;
                *ui += dt_md * *vi;
                *vi -= 0.5 * dt_md * *ui;
            }
            t_a += kinetic_t(&v) / n_sub as f64;
        }
        let (q, dk, t_g) = match &mut grid {
            G::Strip(g) => {
                let s = g.step(n_sub as f64 * dt_md).expect("step");
                let dk = cells.targets_strip(g, &s).expect("targets");
                let t = g.temperature.iter().sum::<f64>() / g.len() as f64;
                (s.heat_in, dk, t)
            }
            G::Nodes(g) => {
                let s = g.step(n_sub as f64 * dt_md).expect("step");
                let dk = cells.targets(g, &s).expect("targets");
                let b = g.boundary_nodes();
                let inner: Vec<f64> = (0..g.temperature.len())
                    .filter(|k| !b.contains(k))
                    .map(|k| g.temperature[k])
                    .collect();
                (
                    s.heat_in,
                    dk,
                    inner.iter().sum::<f64>() / inner.len() as f64,
                )
            }
        };
        let mu = rescale.increments(&x, &m, &v, &dk).expect("μ");
        let r = rescale
            .apply_increments(&x, &m, &mut v, &mu)
            .expect("rescale");
        let realised: f64 = r.realised.iter().sum();
        worst = worst.max((realised - q).abs() / q.abs());
        if step >= steps - window {
            acc_a += t_a - t_atoms0;
            acc_g += t_g - 1.0;
        }
    }
    (acc_a / acc_g, worst)
}

#[test]
fn atoms_follow_the_strip_grid_not_two_thirds_of_it() {
    let (ratio_strip, ledger_strip) = einstein_strip(true);
    let (ratio_nodes, ledger_nodes) = einstein_strip(false);
    println!(
        "mean kinetic-temperature rise of the atoms / mean rise of the grid: strip grid {ratio_strip:.3} \
         (ledger ≤ {ledger_strip:.1e}), node grid with Dirichlet nodes {ratio_nodes:.3} (ledger ≤ {ledger_nodes:.1e}); \
         node-grid interior capacity / atoms' = {:.3}",
        35.0 / 48.0
    );
    assert!((ratio_strip - 1.0).abs() < 0.05, "{ratio_strip}");
    assert!(ratio_nodes < 0.85, "{ratio_nodes}");
    assert!(ledger_strip < 1e-13 && ledger_nodes < 1e-12);
}

/// An atom that thermal motion carried past the domain's edge by less than half a cell is binned into the
/// edge cell (its cell's temperature and rescale include it); half a cell or more out is refused.
#[test]
fn atoms_just_past_the_edge_belong_to_the_edge_cell() {
    let r = VelocityRescale {
        cells: CellBinning {
            origin: [0.0, 0.0],
            lengths: [4.0, 4.0],
            cells: [2, 2],
        },
        dim: 3,
    };
    let m = [1.0; 3];
    let v = [1.0, 0.0, 0.5, -1.0, 0.0, 0.0, 0.0, 1.0, -0.5];
    // y = −0.3 (slack 1.0): the bottom-left cell; y = 4.6: the top-right; z is ignored.
    let x = [0.5, -0.3, 7.0, 1.5, 0.5, 0.0, 3.5, 4.6, -2.0];
    let t = r.temperatures(&x, &m, &v, 1.0).expect("binned");
    assert!(t[0].is_some(), "two atoms in cell 0: {t:?}");
    assert!(t[1].is_none() && t[3].is_none(), "{t:?}");
    let mut far = x;
    far[1] = -1.5;
    assert!(matches!(
        r.temperatures(&far, &m, &v, 1.0),
        Err(BridgeError::OutsideGrid { atom: 0, .. })
    ));
}
