//! Wave absorption by the THK boundary on a harmonic chain (Wagner & Liu 2003, §5 test).
//!
//! Real atoms −100..=100 (k = m = 1, δt = 0.05), one ghost at each end driven by the THK on the total
//! displacement (no coarse part), through the lock-step split (n_sub = 10): `ThkHistory` computes the history
//! terms at the start of each particle step, `NearField::ghost` adds the current step's part.

use bridge::thk::{HalfLattice, KernelForm, ThkHistory, ThkKernel};

const DT: f64 = 0.05;
const T_END: f64 = 400.0;
const N_SUB: usize = 10;
const HALF: i64 = 100;

/// Wagner–Liu packet u(x) = A/(A−u_c)·(1 + b cos(2πx/H))·(A e^{−(x/σ)²} − u_c) for |x| ≤ 5σ, else 0.
fn packet(x: f64) -> f64 {
    let (a, b, sigma) = (0.15, 0.1, 15.0);
    let h = sigma / 4.0;
    let uc = a * (-25.0_f64).exp();
    if x.abs() > 5.0 * sigma {
        return 0.0;
    }
    a / (a - uc)
        * (1.0 + b * (2.0 * std::f64::consts::PI * x / h).cos())
        * (a * (-(x / sigma).powi(2)).exp() - uc)
}

/// Chain energy: kinetic of the atoms given + potential of every bond between neighbours in `u`.
fn energy(u: &[f64], v: &[f64]) -> f64 {
    let ke: f64 = v.iter().map(|v| 0.5 * v * v).sum();
    let pe: f64 = u.windows(2).map(|w| 0.5 * (w[1] - w[0]).powi(2)).sum();
    ke + pe
}

/// Accelerations of the interior entries of `u` (k = m = 1): a_j = u_{j+1} − 2u_j + u_{j−1}; ends untouched.
fn accel(u: &[f64], a: &mut [f64]) {
    for j in 1..u.len() - 1 {
        a[j] = u[j + 1] - 2.0 * u[j] + u[j - 1];
    }
}

enum Boundary {
    Fixed,
    Thk(ThkKernel),
}

struct Run {
    /// Energy left at T_END / initial energy.
    ratio: f64,
    /// Displacements of the real atoms at every MD step, [step][atom].
    trace: Vec<Vec<f64>>,
}

/// Runs the chain with ghosts at index 0 and len−1 of `u` (real atoms 1..len−1).
fn run(boundary: &Boundary, half: i64, keep_trace: bool) -> Run {
    let n = (2 * half + 3) as usize; // ghosts + real atoms −half..=half
    let mut u: Vec<f64> = (0..n)
        .map(|i| packet((i as i64 - half - 1) as f64))
        .collect();
    u[0] = 0.0;
    u[n - 1] = 0.0;
    let mut v = vec![0.0; n];
    let mut a = vec![0.0; n];
    let (lb, rb) = (1, n - 2); // boundary atoms
    let mut hist = match boundary {
        Boundary::Fixed => None,
        Boundary::Thk(k) => {
            let left = ThkHistory::new(k, &[u[lb]]).expect("history");
            let right = ThkHistory::new(k, &[u[rb]]).expect("history");
            u[0] = left.initial_ghost()[0];
            u[n - 1] = right.initial_ghost()[0];
            let near = left.near_field(N_SUB);
            Some((left, right, near))
        }
    };
    accel(&u, &mut a);
    let e0 = energy(&u, &v[1..n - 1]);
    let steps = (T_END / DT).round() as usize;
    let mut trace = Vec::new();
    let (mut hl, mut hr) = (vec![0.0; N_SUB], vec![0.0; N_SUB]);
    let (mut cl, mut cr) = (vec![0.0; N_SUB], vec![0.0; N_SUB]);
    let mut g = [0.0];
    for n_step in 0..steps / N_SUB {
        if let Some((left, right, _)) = &hist {
            left.history_terms_into(N_SUB, &mut hl)
                .expect("history terms");
            right
                .history_terms_into(N_SUB, &mut hr)
                .expect("history terms");
        }
        for s in 1..=N_SUB {
            for j in 1..n - 1 {
                u[j] += DT * v[j] + 0.5 * DT * DT * a[j];
            }
            if let Some((_, _, near)) = &hist {
                cl[s - 1] = u[lb];
                cr[s - 1] = u[rb];
                near.ghost_into(s, &cl, &hl[s - 1..s], &mut g)
                    .expect("ghost");
                u[0] = g[0];
                near.ghost_into(s, &cr, &hr[s - 1..s], &mut g)
                    .expect("ghost");
                u[n - 1] = g[0];
            }
            let a_old = a.clone();
            accel(&u, &mut a);
            for j in 1..n - 1 {
                v[j] += 0.5 * DT * (a_old[j] + a[j]);
            }
            if keep_trace {
                trace.push(u[1..n - 1].to_vec());
            }
        }
        if let Some((left, right, _)) = &mut hist {
            left.push(&cl).expect("push");
            right.push(&cr).expect("push");
        }
        let _ = n_step;
    }
    Run {
        ratio: energy(&u, &v[1..n - 1]) / e0,
        trace,
    }
}

#[test]
fn thk_absorbs_the_wagner_liu_packet() {
    let chain = HalfLattice::chain(1.0, 1.0);
    let full = ThkKernel::numeric(&chain, DT, T_END, KernelForm::Velocity).expect("numeric");
    let r_num = run(&Boundary::Thk(full), HALF, true);
    let exact_v = ThkKernel::exact_chain(1.0, DT, T_END, KernelForm::Velocity).expect("exact");
    let r_exact_v = run(&Boundary::Thk(exact_v), HALF, false);
    let exact_d = ThkKernel::exact_chain(1.0, DT, T_END, KernelForm::Displacement).expect("exact");
    let r_exact_d = run(&Boundary::Thk(exact_d), HALF, false);
    let short = ThkKernel::numeric(&chain, DT, 10.0, KernelForm::Velocity).expect("numeric");
    let r_short = run(&Boundary::Thk(short), HALF, false);
    let r_fixed = run(&Boundary::Fixed, HALF, false);
    println!("energy left at t = {T_END} / initial energy:");
    println!(
        "  numeric velocity kernel, full length (t_c = {T_END}): {:.3e}",
        r_num.ratio
    );
    println!(
        "  exact chain kernel, velocity form, t_c = {T_END}:     {:.3e}",
        r_exact_v.ratio
    );
    println!(
        "  exact chain kernel, displacement form, t_c = {T_END}: {:.3e}",
        r_exact_d.ratio
    );
    println!(
        "  numeric velocity kernel truncated at t_c = 10:     {:.3e}",
        r_short.ratio
    );
    println!(
        "  fixed ghosts:                                       {:.6}",
        r_fixed.ratio
    );
    assert!(r_num.ratio <= 1e-10, "{}", r_num.ratio);
    assert!(r_exact_v.ratio <= 1e-4, "{}", r_exact_v.ratio);
    assert!(r_exact_d.ratio <= 1e-4, "{}", r_exact_d.ratio);
    assert!(r_short.ratio <= 1e-3, "{}", r_short.ratio);
    assert!(r_fixed.ratio >= 0.99, "{}", r_fixed.ratio);

    // Reference: the same packet on a long chain −700..=700 (fixed far ends, not reached by t = 400).
    let r_long = run(&Boundary::Fixed, 700, true);
    let off = (700 - HALF) as usize;
    let mut worst = 0.0_f64;
    for (a, b) in r_num.trace.iter().zip(&r_long.trace) {
        for (j, x) in a.iter().enumerate() {
            worst = worst.max((x - b[j + off]).abs());
        }
    }
    println!(
        "  max |u_THK − u_long chain| over atoms −100..100 and all steps: {worst:.3e} (A = 0.15)"
    );
    assert!(worst < 1e-12, "{worst}");
}
