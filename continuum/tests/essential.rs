//! Essential boundary conditions with the non-interpolating RK basis: the mixed transformation method
//! meets non-linear boundary data at the boundary particles; the coefficient method does not.
//!
//! `cargo test --release -p continuum --test essential -- --nocapture` prints the figures.

use continuum::integrate::ContinuumState;
use continuum::scni::{gauss, scni};
use continuum::{
    Constraint, ElasticPlane, Essential, EssentialMethod, GaussQuadrature, Layout, ParticleSet,
    PlaneMaterial, PlaneModel, Region, ShapeFunctions, ShapeOptions,
};
use std::f64::consts::PI;

/// SCNI (`order` 0) or Gauss order×order on cells of h.
fn plate_with(h: f64, order: usize) -> PlaneModel {
    let r = Region::rectangle([0.0, 0.0], [1.0, 1.0]).expect("region");
    let p = ParticleSet::on_region(
        &r,
        &Layout {
            spacing: h,
            support_factor: 2.0,
            jitter: 0.0,
            seed: 1,
        },
    )
    .expect("particles");
    let int = if order == 0 {
        scni(&p, &r, h, 4, &ShapeOptions::default()).expect("scni")
    } else {
        let q = GaussQuadrature::cells_2d(&r, h, order).expect("cells");
        gauss(&p, q, &ShapeOptions::default()).expect("gauss")
    };
    let mat = ElasticPlane::new(2.0, 0.3, false).expect("material");
    PlaneModel::new(p, int, PlaneMaterial::Elastic(mat), 1.0, h, None, 0.0).expect("model")
}

fn plate(h: f64) -> PlaneModel {
    plate_with(h, 0)
}

/// Bottom edge fixed; top edge v = (0, V sin(πx)), reached at `ramp` (0 = from t = 0); with `sym`, the
/// left edge is a symmetry line (u_x = 0 only).
fn constraints(m: &PlaneModel, v: f64, ramp: f64, sym: bool) -> Vec<Constraint> {
    let p = m.particles();
    let mut c = Vec::new();
    if sym {
        for i in p
            .boundary_set("left", [0.0, 0.0], [0.0, 1.0], 1e-9)
            .expect("left")
        {
            c.push(Constraint {
                dof: 2 * i,
                velocity: 0.0,
                ramp: 0.0,
            });
        }
    }
    for i in p
        .boundary_set("bottom", [0.0, 0.0], [1.0, 0.0], 1e-9)
        .expect("bottom")
    {
        for k in 0..2 {
            c.push(Constraint {
                dof: 2 * i + k,
                velocity: 0.0,
                ramp: 0.0,
            });
        }
    }
    for i in p
        .boundary_set("top", [0.0, 1.0], [1.0, 1.0], 1e-9)
        .expect("top")
    {
        let x = p.position(i)[0];
        c.push(Constraint {
            dof: 2 * i,
            velocity: 0.0,
            ramp: 0.0,
        });
        c.push(Constraint {
            dof: 2 * i + 1,
            velocity: v * (PI * x).sin(),
            ramp,
        });
    }
    c
}

/// Runs 200 steps at ½Δt_crit; returns (max |uʰ(x_I) − ū_I(t)| / max |ū(t)| over the constrained
/// components, max |u̇ʰ(x_I, t_{n+½}) − v̄_I(t_{n+½})| / V, Δt_crit). ū = ∫v̄ dt (the ramp, when longer
/// than the run, is integrated exactly by the midpoint rule).
fn run(h: f64, method: EssentialMethod, order: usize, ramp: f64, sym: bool) -> (f64, f64, f64) {
    let vel = 1e-3;
    let mut m = plate_with(h, order);
    let cons = constraints(&m, vel, ramp, sym);
    let bc = Essential::new(&m, &cons, method).expect("essential");
    let dt_crit = m.stable_dt(&bc);
    let dt = 0.5 * dt_crit;
    let n = m.particles().len();
    let mut s = ContinuumState::at_rest(2 * n);
    bc.impose_velocity(&mut s.v_half, 0.0);
    let steps = 200u64;
    for k in 0..steps {
        m.step(&mut s, dt, k as f64 * dt, k, &bc).expect("step");
    }
    let t_end = steps as f64 * dt;
    assert!(ramp == 0.0 || ramp > t_end);
    let (disp, v_now) = if ramp > 0.0 {
        (t_end * t_end / (2.0 * ramp), (t_end - 0.5 * dt) / ramp)
    } else {
        (t_end, 1.0)
    };
    // Physical values at the constrained particles, by an independent evaluation of N_J(x_I).
    let p = m.particles();
    let pts: Vec<f64> = cons
        .iter()
        .flat_map(|c| p.position(c.dof / 2).to_vec())
        .collect();
    let t = ShapeFunctions::evaluate(p, &pts, false).expect("shape at boundary");
    let (mut eu, mut ev, mut umax) = (0.0f64, 0.0f64, 0.0f64);
    for (a, c) in cons.iter().enumerate() {
        let k = c.dof % 2;
        let (mut u, mut v) = (0.0, 0.0);
        for e in t.row(a) {
            let j = t.index[e] as usize;
            u += t.value[e] * s.d[2 * j + k];
            v += t.value[e] * s.v_half[2 * j + k];
        }
        eu = eu.max((u - c.velocity * disp).abs());
        ev = ev.max((v - c.velocity * v_now).abs());
        umax = umax.max((c.velocity * disp).abs());
    }
    (eu / umax, ev / vel, dt_crit)
}

#[test]
fn transformation_meets_a_sine_edge_velocity_at_the_boundary_particles() {
    println!("essential BC: plate [0,1]², SCNI, bottom fixed, top v = (0, V sin πx), 200 steps at ½Δt_crit");
    println!(
        "  h      method          max rel |uʰ(x_I) − ū_I|   max rel |u̇ʰ(x_I) − v̄_I|   Δt_crit"
    );
    let mut coef = Vec::new();
    for h in [0.1, 0.05] {
        for method in [
            EssentialMethod::Transformation,
            EssentialMethod::Coefficient,
        ] {
            let (eu, ev, dtc) = run(h, method, 0, 0.0, false);
            println!(
                "  {h:<6} {:<15} {eu:<25.3e} {ev:<25.3e} {dtc:.4e}",
                format!("{method:?}")
            );
            match method {
                EssentialMethod::Transformation => {
                    assert!(
                        eu <= 1e-10 && ev <= 1e-10,
                        "transformation h {h}: {eu:e} {ev:e}"
                    );
                }
                EssentialMethod::Coefficient => {
                    // Visibly worse: the coefficient of a curved profile is not its value.
                    assert!(eu > 1e-4, "coefficient method h {h}: {eu:e}");
                    coef.push(eu);
                }
            }
        }
    }
    let rate = (coef[0] / coef[1]).log2();
    println!(
        "  coefficient-method error rate between h = 0.1 and 0.05: {rate:.2} (O(h²) expected)"
    );
    assert!(rate > 1.5, "coefficient error should fall as h²: {coef:?}");
    // Ramped data (ramp longer than the run), a symmetry edge (one component), and Gauss 2×2 / 4×4.
    for (order, name) in [(0usize, "SCNI"), (2, "Gauss 2x2"), (4, "Gauss 4x4")] {
        let (eu, ev, _) = run(0.1, EssentialMethod::Transformation, order, 100.0, true);
        let (cu, _, _) = run(0.1, EssentialMethod::Coefficient, order, 100.0, true);
        println!("  ramped + left symmetry, {name}, h 0.1: transformation {eu:.3e} / {ev:.3e}, coefficient {cu:.3e}");
        assert!(eu <= 1e-10 && ev <= 1e-10, "{name} ramped: {eu:e} {ev:e}");
        assert!(cu > 1e-4, "{name} ramped coefficient: {cu:e}");
    }
}

/// With homogeneous conditions (left edge fixed) the transformation's constraint forces do no work:
/// the discrete energy ½v_{n+½}ᵀMv_{n+½} + ½d_nᵀKd_{n+1} is conserved and the edge stays put.
#[test]
fn transformation_with_a_fixed_edge_conserves_energy() {
    let mut m = plate(0.1);
    let p = m.particles().clone();
    let mut cons = Vec::new();
    for i in p
        .boundary_set("left", [0.0, 0.0], [0.0, 1.0], 1e-9)
        .expect("left")
    {
        for k in 0..2 {
            cons.push(Constraint {
                dof: 2 * i + k,
                velocity: 0.0,
                ramp: 0.0,
            });
        }
    }
    let bc = Essential::new(&m, &cons, EssentialMethod::Transformation).expect("essential");
    let free_dt = m.stable_dt(&Essential::none());
    let dt_c = m.stable_dt(&bc);
    assert!(
        dt_c >= free_dt * (1.0 - 1e-6),
        "constraints cannot lower the stable step: {dt_c} < {free_dt}"
    );
    let dt = 0.9 * dt_c;
    let n = p.len();
    let mut d = vec![0.0; 2 * n];
    for i in 0..n {
        let x = p.position(i);
        d[2 * i] = 1e-3 * x[0] * x[0] * (x[1] - 0.3);
        d[2 * i + 1] = -1e-3 * x[0] * (3.0 * x[1]).sin();
    }
    let mut s = ContinuumState {
        d,
        v_half: vec![0.0; 2 * n],
        a: vec![0.0; 2 * n],
    };
    let edge0 = bc.constrained_values(&s.d);
    let mut kd = vec![0.0; 2 * n];
    let (mut h0, mut drift, mut ke_max) = (f64::NAN, 0.0f64, 0.0f64);
    for k in 0..10_000u64 {
        let d_n = s.d.clone();
        m.step(&mut s, dt, k as f64 * dt, k, &bc).expect("step");
        m.stiffness_apply(&s.d, &mut kd);
        let ke = m.kinetic_energy(&s.v_half);
        let hn = ke + 0.5 * d_n.iter().zip(&kd).map(|(a, b)| a * b).sum::<f64>();
        ke_max = ke_max.max(ke);
        if k == 0 {
            h0 = hn;
        }
        drift = drift.max((hn - h0).abs() / h0);
    }
    let moved = bc
        .constrained_values(&s.d)
        .iter()
        .zip(&edge0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!("fixed edge by transformation: Δt_crit {dt_c:.4e} (free plate {free_dt:.4e}), 10 000 steps at 0.9 Δt_crit, max |H − H₀|/H₀ = {drift:.3e}, edge moved {moved:.1e}");
    assert!(ke_max > 0.1 * h0, "the plate must vibrate");
    assert!(drift <= 1e-6, "energy drift {drift:e}");
    assert!(moved <= 1e-14, "edge moved {moved:e}");
}
