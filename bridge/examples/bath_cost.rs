//! Cost of the GLE random ghost displacement ([`PhononBath`]) per MD step, against one step of the THK
//! convolution and of the MD it serves: the chain (k = m = 1, δt = 0.05, scenes/chain1d.toml) and the hex
//! strip (scenes/lattice2d.toml: LJ nearest neighbours, M = 32, δt = 0.132/5, t_c = 10.6, all offsets per
//! Fourier mode). Medians over repeated blocks; no assertion.
//!
//! `cargo run --release -p bridge --example bath_cost`

use std::time::Instant;

use bridge::thk::{
    BathConfig, HalfLattice, HexLattice, KernelForm, PhononBath, Side, ThkFourier2d, ThkHistory,
    ThkKernel, ThkKernel2d,
};

/// Median over `reps` blocks of `per` calls of `f`, per call [s].
fn median_time(reps: usize, per: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..per {
                f();
            }
            t0.elapsed().as_secs_f64() / per as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn main() {
    // ---- chain
    let (dt, n_atoms) = (0.05, 50);
    let lat = HalfLattice::chain(1.0, 1.0);
    println!("chain, k = m = 1, δt = {dt}, {n_atoms} MD atoms; per MD step, one boundary:");
    println!("  t_c | THK conv [µs] | bath [µs] | bath layers N_h + N_a | MD step, {n_atoms} atoms [µs] | bath / THK | bath / MD");
    for t_c in [20.0, 100.0, 400.0] {
        let kernel = ThkKernel::numeric(&lat, dt, t_c, KernelForm::Velocity).expect("kernel");
        let mut hist = ThkHistory::new(&kernel, &[0.0]).expect("history");
        let near = hist.near_field(1);
        let mut h = [0.0];
        let mut g = [0.0];
        let mut x = 0.0_f64;
        for _ in 0..kernel.lags() {
            x = (x + 0.37).sin();
            hist.push(&[x]).expect("push");
        }
        let t_thk = median_time(21, 2000, || {
            hist.history_terms_into(1, &mut h).expect("h");
            x = (x + 0.37).sin();
            near.ghost_into(1, &[x], &h, &mut g).expect("g");
            hist.push(&[x]).expect("push");
        });
        let mut bath = PhononBath::new(&lat, &BathConfig::new(1.0, dt, t_c, 1)).expect("bath");
        let t_bath = median_time(21, 2000, || bath.step());
        let mut u = vec![0.0; n_atoms];
        let mut v: Vec<f64> = (0..n_atoms).map(|i| (i as f64).sin()).collect();
        let mut a = vec![0.0; n_atoms];
        let mut an = vec![0.0; n_atoms];
        let t_md = median_time(21, 2000, || {
            for i in 0..n_atoms {
                u[i] += dt * v[i] + 0.5 * dt * dt * a[i];
            }
            for i in 0..n_atoms {
                let l = if i == 0 { 0.0 } else { u[i - 1] };
                let r = if i + 1 == n_atoms { 0.0 } else { u[i + 1] };
                an[i] = l + r - 2.0 * u[i];
            }
            for i in 0..n_atoms {
                v[i] += 0.5 * dt * (a[i] + an[i]);
            }
            std::mem::swap(&mut a, &mut an);
        });
        println!(
            "  {t_c:5} | {:12.3} | {:9.3} | {:4} + {:3} | {:10.3} | {:6.2} | {:6.2}",
            1e6 * t_thk,
            1e6 * t_bath,
            bath.layers(),
            bath.absorber_layers(),
            1e6 * t_md,
            t_bath / t_thk,
            t_bath / t_md
        );
        std::hint::black_box((&u, &v, x));
    }

    // ---- hex strip
    let a0 = 2f64.powf(1.0 / 6.0);
    let hex = HexLattice::lennard_jones(1.0, 1.0, a0, 1.0, 32);
    let dt = 0.132 / 5.0;
    let t_c = 10.6;
    let half = hex.half_lattice(Side::Top).expect("half");
    let kernel = ThkKernel2d::numeric_split(&hex, Side::Top, dt, t_c).expect("kernel");
    let mut four = ThkFourier2d::new(&kernel).expect("fourier");
    let mut row = vec![0.0; 64];
    let mut g = vec![0.0; 64];
    let mut s = 0.0_f64;
    for _ in 0..kernel.lags() {
        for r in row.iter_mut() {
            s = (s + 0.37).sin();
            *r = 1e-3 * s;
        }
        four.push(&row).expect("push");
    }
    let t_thk = median_time(11, 200, || {
        for r in row.iter_mut() {
            s = (s + 0.37).sin();
            *r = 1e-3 * s;
        }
        four.push(&row).expect("push");
        four.ghost_into(&mut g).expect("ghost");
    });
    let t0 = Instant::now();
    let mut bath = PhononBath::new(&half, &BathConfig::new(0.01, dt, t_c, 1)).expect("bath");
    let t_build = t0.elapsed().as_secs_f64();
    let t_bath = median_time(31, 200, || bath.step());
    println!(
        "hex strip (LJ, M = 32, δt = {dt:.4}, t_c = {t_c}, static-split, all offsets, Fourier), one side:\n  \
         THK conv {:.1} µs, bath {:.1} µs ({} + {} layers of 64 dofs, built in {:.2} s): bath / THK = {:.2}",
        1e6 * t_thk,
        1e6 * t_bath,
        bath.layers(),
        bath.absorber_layers(),
        t_build,
        t_bath / t_thk
    );
    for na in [4usize, 16, 34, 67] {
        let mut b = PhononBath::new(
            &half,
            &BathConfig {
                absorber_layers: Some(na),
                ..BathConfig::new(0.01, dt, t_c, 1)
            },
        )
        .expect("bath");
        let t = median_time(31, 200, || b.step());
        println!("  N_a = {na}: bath {:.1} µs", 1e6 * t);
    }
    let mut rng = bridge::thk::NormalRng::new(1);
    let mut acc = 0.0;
    let t_normal = median_time(11, 100_000, || acc += rng.normal());
    println!("  one normal: {:.1} ns", 1e9 * t_normal);
    std::hint::black_box((&g, s, acc));
}
