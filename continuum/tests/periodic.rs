//! x-periodic plates: shape functions across the seam, equality with tensor cubic B-splines on an
//! aligned grid, exact force balance of a uniform strain with aligned Gauss cells (and its failure with
//! shifted cells), excluded integration points, held temperatures.
//!
//! `cargo test --release -p continuum --test periodic -- --nocapture` prints the measured figures.

use continuum::integrate::ContinuumState;
use continuum::scni::Integration;
use continuum::{
    gauss_periodic_x, shape_table_periodic_x, CauchyBornHex, ElasticPlane, Essential, PairLaw,
    ParticleSet, PlaneMaterial, PlaneModel, RkKernel, ShapeTable,
};

const HX: f64 = 0.9;
const HY: f64 = 0.7;
const NX: usize = 10;
const NY: usize = 14;
const X0: f64 = 0.35;
const Y0: f64 = -1.2;

fn period() -> f64 {
    NX as f64 * HX
}

fn grid() -> ParticleSet {
    ParticleSet::grid_2d([X0, Y0], [NX, NY], [HX, HY], 2.0).expect("grid")
}

/// Deterministic pseudo-random numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Sites near and across the seam (x around X0 and X0 + L, also outside the primary cell) and random
/// ones, y in [y_lo, y_hi].
fn sites(y_lo: f64, y_hi: f64, n_random: usize) -> Vec<f64> {
    let l = period();
    let mut rng = Lcg(7);
    let mut s = Vec::new();
    for dx in [-1.3, -0.4, -1e-9, 0.0, 1e-9, 0.05, 0.6, 1.7] {
        for x in [X0 + dx, X0 + l + dx, X0 - 2.0 * l + dx] {
            let y = y_lo + (y_hi - y_lo) * rng.next();
            s.extend_from_slice(&[x, y]);
        }
    }
    for _ in 0..n_random {
        let x = X0 - l + 3.0 * l * rng.next();
        let y = y_lo + (y_hi - y_lo) * rng.next();
        s.extend_from_slice(&[x, y]);
    }
    s
}

/// Max |Σ N − 1|, |Σ N y_I − y|, |Σ ∇N|·h, |Σ ∇N y_I − ŷ| over the sites.
fn reproduction(p: &ParticleSet, s: &[f64], t: &ShapeTable) -> f64 {
    let mut worst = 0.0f64;
    for q in 0..t.n_points() {
        let (mut s0, mut sy, mut g, mut gy) = (0.0, 0.0, [0.0; 2], [0.0; 2]);
        for e in t.row(q) {
            let i = t.index[e] as usize;
            let yi = p.x[2 * i + 1];
            s0 += t.value[e];
            sy += t.value[e] * yi;
            for k in 0..2 {
                g[k] += t.grad[2 * e + k];
                gy[k] += t.grad[2 * e + k] * yi;
            }
        }
        worst = worst
            .max((s0 - 1.0).abs())
            .max((sy - s[2 * q + 1]).abs())
            .max(g[0].abs() * HX)
            .max(g[1].abs() * HY)
            .max(gy[0].abs())
            .max((gy[1] - 1.0).abs());
        let r = t.row(q);
        assert!(
            t.index[r].windows(2).all(|w| w[0] < w[1]),
            "row {q} not ascending"
        );
    }
    worst
}

#[test]
fn partition_of_unity_and_linear_in_y_reproduction_across_the_seam() {
    let p = grid();
    let y_last = Y0 + (NY - 1) as f64 * HY;
    // Everywhere in y, edges included (RK reproduces linears up to the edges).
    let s = sites(Y0, y_last, 300);
    let t = shape_table_periodic_x(&p, &s, period(), true).expect("table");
    let e = reproduction(&p, &s, &t);
    println!("periodic RK: partition of unity / linear-in-y reproduction error {e:.2e}");
    assert!(e < 1e-13, "{e}");
    // Periodicity: a site and its image one and two periods away have the same row.
    let l = period();
    let mut shifted = s.clone();
    for k in 0..s.len() / 2 {
        shifted[2 * k] += 2.0 * l;
    }
    let t2 = shape_table_periodic_x(&p, &shifted, l, true).expect("table");
    assert_eq!(t.index, t2.index);
    let d = t
        .value
        .iter()
        .zip(&t2.value)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!("periodic RK: value change under x → x + 2L {d:.2e}");
    assert!(d < 1e-13);
    // Sanity: the sites straddling the seam see particles of both ends of the primary cell.
    let row = t.row(3 * 3 + 1); // dx = 0 at X0 + L
    let idx: Vec<u32> = t.index[row].to_vec();
    assert!(
        idx.iter().any(|&i| i as usize % NX == 0) && idx.iter().any(|&i| i as usize % NX == NX - 1)
    );
}

/// Tensor cubic B-spline N_I(x) = B((x − X_I)/h_x) B((y − Y_I)/h_y), nearest periodic image in x.
fn bspline(p: &ParticleSet, i: usize, x: f64, y: f64) -> f64 {
    let l = period();
    let mut dx = (x - p.x[2 * i]).rem_euclid(l);
    if dx > 0.5 * l {
        dx -= l;
    }
    let dy = y - p.x[2 * i + 1];
    RkKernel::profile(dx.abs() / (2.0 * HX)).0 * RkKernel::profile(dy.abs() / (2.0 * HY)).0
}

fn bspline_difference(y_lo: f64, y_hi: f64) -> f64 {
    let p = grid();
    let s = sites(y_lo, y_hi, 400);
    let t = shape_table_periodic_x(&p, &s, period(), false).expect("table");
    let mut worst = 0.0f64;
    for q in 0..t.n_points() {
        let mut dense = vec![0.0; p.len()];
        for e in t.row(q) {
            dense[t.index[e] as usize] = t.value[e];
        }
        for (i, v) in dense.iter().enumerate() {
            worst = worst.max((v - bspline(&p, i, s[2 * q], s[2 * q + 1])).abs());
        }
    }
    worst
}

#[test]
fn aligned_grid_rk_functions_are_the_tensor_cubic_b_splines() {
    let y_last = Y0 + (NY - 1) as f64 * HY;
    // Sites at least one spacing inside the first and last rows: every particle within 2h exists.
    let inner = bspline_difference(Y0 + HY, y_last - HY);
    // Sites near the y-edges: the RK correction is active there (the test can fail).
    let edge = bspline_difference(Y0, Y0 + 0.8 * HY);
    println!("periodic RK − tensor cubic B-spline: interior {inner:.2e}, within h of a y-edge {edge:.2e}");
    assert!(inner < 1e-13, "{inner}");
    assert!(edge > 1e-3, "{edge}");
}

/// Gauss breaks: the particle grid lines (x over one period from X0), y from the first to the last row;
/// `shift` (fraction of a spacing) moves every interior break off the grid lines.
fn breaks(shift: f64) -> (Vec<f64>, Vec<f64>) {
    let xb: Vec<f64> = (0..=NX).map(|i| X0 + (i as f64 + shift) * HX).collect();
    let mut yb: Vec<f64> = vec![Y0];
    for j in 1..NY - 1 {
        yb.push(Y0 + (j as f64 + shift) * HY);
    }
    yb.push(Y0 + (NY - 1) as f64 * HY);
    (xb, yb)
}

fn model(p: &ParticleSet, int: Integration, material: PlaneMaterial, rho: f64) -> PlaneModel {
    PlaneModel::new(p.clone(), int, material, rho, HX.min(HY), None, 0.0).expect("model")
}

fn elastic() -> PlaneMaterial {
    PlaneMaterial::Elastic(ElasticPlane::new(2.0, 0.3, false).expect("material"))
}

/// Max |f_I| / scale over particles in rows `rows`, for d = (γ y, ε y).
fn uniform_strain_residual(
    m: &mut PlaneModel,
    gamma: f64,
    eps: f64,
    rows: std::ops::Range<usize>,
    scale: f64,
) -> f64 {
    let p = m.particles().clone();
    let d: Vec<f64> = (0..p.len())
        .flat_map(|i| [gamma * p.x[2 * i + 1], eps * p.x[2 * i + 1]])
        .collect();
    let mut f = vec![0.0; d.len()];
    m.internal_force(&d, 0.0, 0, &mut f).expect("force");
    let mut worst = 0.0f64;
    for j in rows {
        for i in 0..NX {
            let k = j * NX + i;
            worst = worst.max(f[2 * k].hypot(f[2 * k + 1]) / scale);
        }
    }
    worst
}

#[test]
fn uniform_strain_is_in_exact_force_balance_with_aligned_cells_only() {
    let p = grid();
    let (gamma, eps) = (1.5e-3, 2e-3);
    let scale = 2.0 * eps * HX; // E ε h
    let l = period();
    let (xb, yb) = breaks(0.0);
    let int = gauss_periodic_x(&p, &xb, &yb, 2, l).expect("gauss");
    let n_points = int.quadrature.len();
    let area: f64 = int.quadrature.total_weight();
    assert_eq!(n_points, 4 * NX * (NY - 1));
    assert!((area - l * (NY - 1) as f64 * HY).abs() < 1e-12 * area);
    let mut m = model(&p, int, elastic(), 1.0);
    // Mass: total = ρ × area (partition of unity, folded images included).
    let mass: f64 = m.lumped_mass().iter().sum();
    assert!((mass - area).abs() < 1e-12 * area, "{mass} vs {area}");
    // Rows whose support stays ≥ h from the y-edges (3 ≤ j ≤ NY − 4), and the rows 2, NY − 3 whose
    // support touches the last cell row (where the RK functions are rational).
    let inner = uniform_strain_residual(&mut m, gamma, eps, 3..NY - 3, scale);
    let touching = uniform_strain_residual(&mut m, gamma, eps, 2..3, scale).max(
        uniform_strain_residual(&mut m, gamma, eps, NY - 3..NY - 2, scale),
    );
    let (xs, ys) = breaks(0.37);
    let ints = gauss_periodic_x(&p, &xs, &ys, 2, l).expect("gauss");
    let mut ms = model(&p, ints, elastic(), 1.0);
    let shifted = uniform_strain_residual(&mut ms, gamma, eps, 3..NY - 3, scale);
    let ints3 = gauss_periodic_x(&p, &xs, &ys, 3, l).expect("gauss");
    let mut ms3 = model(&p, ints3, elastic(), 1.0);
    let shifted3 = uniform_strain_residual(&mut ms3, gamma, eps, 3..NY - 3, scale);
    println!(
        "uniform strain |f|/(E ε h): aligned 2×2 interior rows {inner:.2e}, rows touching the edge cells {touching:.2e}; shifted cells 2×2 {shifted:.2e}, 3×3 {shifted3:.2e}"
    );
    assert!(inner < 1e-12, "{inner}");
    assert!(shifted > 1e-6, "{shifted}");
    // The Cauchy–Born lattice material in the same plate (reduced LJ units, density m/A0).
    let a = 2f64.powf(1.0 / 6.0);
    let cb = CauchyBornHex::new(
        a,
        PairLaw::Lj {
            epsilon: 1.0,
            sigma: 1.0,
            cutoff: 2.5,
        },
    )
    .expect("cb");
    let rho = 1.0 / cb.area();
    let int = gauss_periodic_x(&p, &xb, &yb, 2, l).expect("gauss");
    let mut mc = model(&p, int, PlaneMaterial::CauchyBorn(cb), rho);
    let c11 = cb.elastic_constants()[0];
    let inner_cb = uniform_strain_residual(&mut mc, gamma, eps, 3..NY - 3, c11 * eps * HX);
    println!("uniform strain, Cauchy–Born LJ plate: |f|/(C11 ε h) interior rows {inner_cb:.2e}");
    assert!(inner_cb < 1e-12, "{inner_cb}");
    let dt = mc.stable_dt(&Essential::none());
    println!("Cauchy–Born LJ plate: stable dt {dt:.4}");
    assert!(dt.is_finite() && dt > 0.0);
}

/// A smooth non-uniform displacement field.
fn wavy(p: &ParticleSet) -> Vec<f64> {
    let l = period();
    (0..p.len())
        .flat_map(|i| {
            let (x, y) = (p.x[2 * i], p.x[2 * i + 1]);
            let ph = 2.0 * std::f64::consts::PI * x / l;
            [
                1e-3 * (ph.sin() + 0.3 * y),
                2e-3 * (ph.cos() * (0.2 * y).sin()),
            ]
        })
        .collect()
}

#[test]
fn excluded_band_removes_exactly_its_own_contribution() {
    let p = grid();
    let (xb, yb) = breaks(0.0);
    let int = gauss_periodic_x(&p, &xb, &yb, 2, period()).expect("gauss");
    let nq = int.quadrature.len();
    let d = wavy(&p);
    let yc = Y0 + 6.5 * HY;
    let band = move |x: [f64; 2]| (x[1] - yc).abs() < 1.5 * HY;
    let mut full = model(&p, int.clone(), elastic(), 1.0);
    let mut rest = model(&p, int.clone(), elastic(), 1.0);
    let mut only = model(&p, int, elastic(), 1.0);
    let n_band = rest.exclude_stiffness(band);
    let n_rest = only.exclude_stiffness(move |x| !band(x));
    assert_eq!(n_band, 4 * NX * 3, "three cell rows of 2×2 points");
    assert_eq!(n_band + n_rest, nq);
    assert_eq!(full.lumped_mass(), rest.lumped_mass());
    assert_eq!(full.lumped_mass(), only.lumped_mass());
    let n = d.len();
    let (mut ff, mut fr, mut fo) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    full.internal_force(&d, 0.0, 0, &mut ff).expect("f");
    rest.internal_force(&d, 0.0, 0, &mut fr).expect("f");
    only.internal_force(&d, 0.0, 0, &mut fo).expect("f");
    let fmax = ff.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let split = (0..n)
        .map(|k| (ff[k] - fr[k] - fo[k]).abs())
        .fold(0.0, f64::max)
        / fmax;
    let band_part = fo.iter().fold(0.0f64, |a, v| a.max(v.abs())) / fmax;
    let w_split =
        (full.stress_work() - rest.stress_work() - only.stress_work()).abs() / full.stress_work();
    println!(
        "exclude_stiffness: |f_full − f_rest − f_band|/|f| {split:.2e}, |f_band|/|f| {band_part:.2e}, strain-energy split {w_split:.2e}"
    );
    assert!(split < 1e-13, "{split}");
    assert!(band_part > 1e-2);
    assert!(w_split < 1e-13);
    // Excluded points stay at the reference; particles far from the band feel no change.
    for q in 0..nq {
        if rest.is_excluded(q) {
            assert_eq!(rest.states[q].f, [1.0, 0.0, 0.0, 1.0]);
            assert_eq!(rest.states[q].work, 0.0);
        }
    }
    // K v: same split.
    let (mut kf, mut kr, mut ko) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    full.stiffness_apply(&d, &mut kf);
    rest.stiffness_apply(&d, &mut kr);
    only.stiffness_apply(&d, &mut ko);
    let kmax = kf.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let ksplit = (0..n)
        .map(|k| (kf[k] - kr[k] - ko[k]).abs())
        .fold(0.0, f64::max)
        / kmax;
    assert!(ksplit < 1e-13, "{ksplit}");
    // A stiffness removed from the band cannot make the critical step smaller.
    let bc = Essential::none();
    let (dt_full, dt_rest) = (full.stable_dt(&bc), rest.stable_dt(&bc));
    println!("stable dt: full {dt_full:.5}, band excluded {dt_rest:.5}");
    assert!(dt_rest >= dt_full * (1.0 - 1e-6));
    // Re-including every point restores the full force bit for bit.
    assert_eq!(rest.exclude_stiffness(|_| false), 0);
    rest.internal_force(&d, 0.0, 0, &mut fr).expect("f");
    assert_eq!(ff, fr);
}

#[test]
fn held_hot_and_cold_edges_reach_the_linear_profile_with_sane_heat_bookkeeping() {
    // A narrow periodic strip, tall in y: 1D conduction between row 0 (hot) and the last row (cold).
    let (nx, ny, h) = (4usize, 21usize, 1.0);
    let p = ParticleSet::grid_2d([0.0, 0.0], [nx, ny], [h, h], 2.0).expect("grid");
    let l = nx as f64 * h;
    let xb: Vec<f64> = (0..=nx).map(|i| i as f64 * h).collect();
    let yb: Vec<f64> = (0..ny).map(|j| j as f64 * h).collect();
    let int = gauss_periodic_x(&p, &xb, &yb, 2, l).expect("gauss");
    let mut m = PlaneModel::new(p.clone(), int, elastic(), 1.0, h, None, 0.5).expect("model");
    m.set_conduction(1.0, 1.0).expect("conduction");
    let e0 = m.thermal_energy().expect("on");
    let hot: Vec<usize> = (0..nx).collect();
    let cold: Vec<usize> = ((ny - 1) * nx..ny * nx).collect();
    m.hold_temperature(&hot, 1.0).expect("hold");
    m.hold_temperature(&cold, 0.0).expect("hold");
    assert!(m.hold_temperature(&[ny * nx], 0.0).is_err());
    assert!(m.hold_temperature(&[0], f64::NAN).is_err());
    let held_err = |m: &PlaneModel| {
        let t = m.particle_temperatures();
        hot.iter()
            .map(|&i| (t[i] - 1.0).abs())
            .chain(cold.iter().map(|&i| t[i].abs()))
            .fold(0.0, f64::max)
    };
    let e_hold = held_err(&m);
    let dt = 0.5 * m.conduction_dt();
    let (mut q_hot, mut q_cold) = (0.0, 0.0);
    let steps = 6000;
    let window = 200;
    for s in 0..steps {
        if s == steps - window {
            q_hot = hot.iter().map(|&i| m.held_heat()[i]).sum::<f64>();
            q_cold = cold.iter().map(|&i| m.held_heat()[i]).sum::<f64>();
        }
        m.conduct(dt);
    }
    let e_held_end = held_err(&m);
    let rate_hot =
        (hot.iter().map(|&i| m.held_heat()[i]).sum::<f64>() - q_hot) / (window as f64 * dt);
    let rate_cold =
        (cold.iter().map(|&i| m.held_heat()[i]).sum::<f64>() - q_cold) / (window as f64 * dt);
    let t = m.particle_temperatures();
    let span = (ny - 1) as f64 * h;
    let mut dev = 0.0f64;
    for j in 0..ny {
        let expect = 1.0 - j as f64 * h / span;
        for i in 0..nx {
            dev = dev.max((t[j * nx + i] - expect).abs());
        }
    }
    // Heat in = change of thermal energy (zero flux elsewhere).
    let supplied: f64 = m.held_heat().iter().sum();
    let e1 = m.thermal_energy().expect("on");
    let book = (e1 - e0 - supplied).abs() / e0;
    // Fourier: flux κ ΔT / span across the period width L.
    let fourier = 1.0 * 1.0 / span * l;
    println!(
        "held conduction: held-particle error after hold {e_hold:.2e}, after {steps} steps {e_held_end:.2e}; max |T − linear| {dev:.3e}; heat rate hot {rate_hot:.5}, cold {rate_cold:.5}, Fourier κΔT/H·L {fourier:.5}; bookkeeping |ΔE − Σ held heat|/E0 {book:.2e}"
    );
    assert!(
        e_hold < 1e-12 && e_held_end < 1e-12,
        "{e_hold} {e_held_end}"
    );
    assert!(dev < 0.05, "{dev}");
    assert!(book < 1e-12, "{book}");
    assert!(
        (rate_hot + rate_cold).abs() < 1e-3 * rate_hot.abs(),
        "{rate_hot} {rate_cold}"
    );
    assert!(
        (rate_hot - fourier).abs() < 0.1 * fourier,
        "{rate_hot} vs {fourier}"
    );
}

#[test]
fn continuum_state_helper_is_reexported() {
    // Keeps the integrate::ContinuumState import honest for readers: a periodic model steps.
    let p = grid();
    let (xb, yb) = breaks(0.0);
    let int = gauss_periodic_x(&p, &xb, &yb, 2, period()).expect("gauss");
    let mut m = model(&p, int, elastic(), 1.0);
    let n = 2 * p.len();
    let bc = Essential::none();
    let dt = 0.5 * m.stable_dt(&bc);
    let mut s = ContinuumState::at_rest(n);
    s.d = wavy(&p);
    for k in 0..10 {
        m.step(&mut s, dt, k as f64 * dt, k, &bc).expect("step");
    }
    assert!(s.d.iter().all(|v| v.is_finite()));
}
