//! 1D chain MD: energy conservation, discrete dispersion, determinism, ghost and external-force
//! hooks. Independent checks: the velocity-Verlet modified energy, the closed-form discrete
//! frequency, constant-acceleration kinematics.

use atomistic::{
    chain_frequency, kinetic_energy, verlet_frequency, BondList, ChainSpec, Evaluate, Forces,
    Harmonic, LennardJones, PairPotential, System, Units, VelocityVerlet,
};

/// splitmix64 → uniform in [−1, 1).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// Real atoms 1..=n, one fixed ghost at each end (lattice 0 and n+1).
fn fixed_end_chain(n: i64, a: f64, mass: f64) -> System {
    System::chain_1d(&ChainSpec {
        i_min: 1,
        i_max: n,
        a,
        mass,
        ghosts_left: 1,
        ghosts_right: 1,
    })
    .expect("valid chain")
}

/// Random displacements (amplitude `du`) and velocities (amplitude `dv`) on the Real atoms.
fn excite(sys: &mut System, du: f64, dv: f64, seed: u64) {
    let mut noise = Noise(seed);
    for i in 0..sys.n_atoms() {
        if sys.is_real(i) {
            sys.x[i] += du * noise.next();
            sys.v[i] += dv * noise.next();
        }
    }
}

/// Velocity-Verlet modified energy to O(dt²) for separable H (Hairer–Lubich–Wanner, GNI §IX):
/// `H̃ = H + dt²/12 · vᵀ V'' v − dt²/24 · fᵀ M⁻¹ f`, with the chain Hessian
/// `vᵀ V'' v = Σ_bonds φ''(r) (v_j − v_i)²` (ghost velocities 0: fixed ends).
fn modified_energy<P: PairPotential>(
    sys: &System,
    bonds: &BondList<P>,
    f: &Forces,
    dt: f64,
) -> f64 {
    let ke = kinetic_energy(sys, Units::Lj);
    let vel = |i: usize| if sys.is_real(i) { sys.v[i] } else { 0.0 };
    let mut vhv = 0.0;
    for &(i, j) in bonds.pairs() {
        let r = (sys.x[j] - sys.x[i]).abs();
        let dv = vel(j) - vel(i);
        vhv += bonds.potential().curvature(r) * dv * dv;
    }
    let mut fmf = 0.0;
    for i in 0..sys.n_atoms() {
        if sys.is_real(i) {
            fmf += f.all[i] * f.all[i] / sys.mass[i];
        }
    }
    ke + f.pe_total() + dt * dt / 12.0 * vhv - dt * dt / 24.0 * fmf
}

struct EnergyRun {
    /// max |E − E0| / (E0 − E_min), raw energy KE + PE.
    raw: f64,
    /// max |Ẽ − Ẽ0| / (E0 − E_min), exact shadow energy of the linear chain.
    shadow_linear: f64,
    /// max |H̃ − H̃0| / (E0 − E_min), O(dt²) modified energy.
    modified: f64,
    /// |mean E(last 10 %) − mean E(first 10 %)| / (E0 − E_min).
    drift: f64,
}

/// NVE run with the ends fixed at their lattice sites; `e_min` is the energy at rest.
fn nve<P: PairPotential + Copy>(
    sys: &mut System,
    potential: P,
    dt: f64,
    steps: usize,
    e_min: f64,
) -> EnergyRun {
    let bonds = BondList::nearest_neighbour_chain(sys, potential).expect("valid bonds");
    let vv = VelocityVerlet::new(dt, Units::Lj).expect("valid dt");
    let mut f = Forces::new(sys);
    vv.init_forces(sys, &bonds, Evaluate::ForcesAndEnergy, &mut f)
        .expect("forces");
    let total = |sys: &System, f: &Forces| kinetic_energy(sys, Units::Lj) + f.pe_total();
    // exact invariant of velocity Verlet on a linear system: E − dt²/8 Σ f²/m
    let shadow = |sys: &System, f: &Forces| {
        let fmf: f64 = (0..sys.n_atoms())
            .filter(|&i| sys.is_real(i))
            .map(|i| f.all[i] * f.all[i] / sys.mass[i])
            .sum();
        total(sys, f) - dt * dt / 8.0 * fmf
    };
    let e0 = total(sys, &f);
    let s0 = shadow(sys, &f);
    let m0 = modified_energy(sys, &bonds, &f, dt);
    let scale = e0 - e_min;
    assert!(scale > 0.0);
    let mut run = EnergyRun {
        raw: 0.0,
        shadow_linear: 0.0,
        modified: 0.0,
        drift: 0.0,
    };
    let window = steps / 10;
    let (mut first, mut last) = (0.0, 0.0);
    for s in 0..steps {
        vv.step(sys, &bonds, &mut f, Evaluate::ForcesAndEnergy, s, |_, _| {})
            .expect("step");
        let e = total(sys, &f);
        run.raw = run.raw.max((e - e0).abs() / scale);
        run.shadow_linear = run.shadow_linear.max((shadow(sys, &f) - s0).abs() / scale);
        run.modified = run
            .modified
            .max((modified_energy(sys, &bonds, &f, dt) - m0).abs() / scale);
        if s < window {
            first += e / window as f64;
        }
        if s >= steps - window {
            last += e / window as f64;
        }
    }
    run.drift = (last - first).abs() / scale;
    run
}

/// Harmonic chain k = m = 1, fixed ghosts, dt = 0.05, 10 000 steps: the exact discrete
/// invariant is conserved to round-off (bound 1e-6 relative), the raw energy only to
/// O((ω_max dt)²) = 1e-2 — its measured deviation is pinned below the analytic bound
/// (ω_max dt)²/4.
#[test]
fn harmonic_chain_conserves_energy() {
    let mut sys = fixed_end_chain(32, 1.0, 1.0);
    excite(&mut sys, 0.1, 0.1, 42);
    let dt = 0.05;
    let run = nve(
        &mut sys,
        Harmonic::new(1.0, 1.0).expect("valid"),
        dt,
        10_000,
        0.0,
    );
    eprintln!(
        "harmonic NVE: shadow {:e}, modified O(dt²) {:e}, raw {:e}, raw drift {:e}",
        run.shadow_linear, run.modified, run.raw, run.drift
    );
    assert!(run.shadow_linear <= 1e-6, "shadow {:e}", run.shadow_linear);
    let omega_max_dt = 2.0 * dt;
    assert!(
        run.raw <= omega_max_dt * omega_max_dt / 4.0,
        "raw {:e}",
        run.raw
    );
    assert!(run.modified <= 1e-5, "modified {:e}", run.modified);
    assert!(run.drift <= 1e-5, "drift {:e}", run.drift);
}

/// LJ chain (ε = σ = m = 1) at its equilibrium spacing, small amplitude (1 % of a),
/// dt = 0.005 (ω_max dt ≈ 0.076), 10 000 steps: the O(dt²) modified energy is conserved to
/// the measured level (7.6e-7; tolerance 1e-5), the raw energy within (ω_max dt)²/4.
#[test]
fn lj_chain_conserves_energy_at_small_amplitude() {
    let lj = LennardJones::new(1.0, 1.0).expect("valid");
    let a = lj.equilibrium().expect("LJ has a minimum");
    let n = 32;
    let mut sys = fixed_end_chain(n, a, 1.0);
    excite(&mut sys, 0.01 * a, 0.01 * a, 7);
    let e_min = -((n + 1) as f64); // n + 1 bonds at −ε
    let run = nve(&mut sys, lj, 0.005, 10_000, e_min);
    eprintln!(
        "LJ NVE: modified O(dt²) {:e}, linear shadow {:e}, raw {:e}, raw drift {:e}",
        run.modified, run.shadow_linear, run.raw, run.drift
    );
    assert!(run.modified <= 1e-5, "modified {:e}", run.modified);
    let omega_max_dt = 2.0 * lj.curvature(a).sqrt() * 0.005;
    assert!(
        run.raw <= omega_max_dt * omega_max_dt / 4.0,
        "raw {:e}",
        run.raw
    );
    assert!(run.drift <= 1e-6, "drift {:e}", run.drift);
}

/// Mode `j` of the fixed-end chain, `u_i = A sin(q i)`, `q = jπ/(N+1)`, started at rest,
/// oscillates at the velocity-Verlet frequency `sin(ω_h dt/2) = ω dt/2`,
/// `ω = 2√(k/m) sin(q/2)`. The period is measured from the zero crossings of the mode
/// amplitude over ~100 periods.
#[test]
fn normal_mode_oscillates_at_discrete_verlet_frequency() {
    let (n, k, m, dt) = (31i64, 1.0, 1.0, 0.05);
    let p = Harmonic::new(k, 1.0).expect("valid");
    for j in [5, 16, 30] {
        let q = j as f64 * std::f64::consts::PI / (n + 1) as f64;
        let omega = chain_frequency(k, m, q);
        let omega_h = verlet_frequency(omega, dt).expect("stable");
        let period_expected = 2.0 * std::f64::consts::PI / omega_h;
        let mut sys = fixed_end_chain(n, 1.0, m);
        for i in 0..sys.n_atoms() {
            let li = sys.id[i] as f64;
            sys.x[i] = sys.x0[i] + 0.01 * (q * li).sin();
        }
        let bonds = BondList::nearest_neighbour_chain(&sys, p).expect("valid");
        let vv = VelocityVerlet::new(dt, Units::Lj).expect("valid");
        let mut f = Forces::new(&sys);
        vv.init_forces(&mut sys, &bonds, Evaluate::Forces, &mut f)
            .expect("forces");
        let amplitude = |sys: &System| -> f64 {
            (0..sys.n_atoms())
                .map(|i| sys.displacement(i)[0] * (q * sys.id[i] as f64).sin())
                .sum()
        };
        let steps = (100.0 * period_expected / dt) as usize;
        let mut prev = amplitude(&sys);
        let mut crossings = Vec::new();
        for s in 0..steps {
            vv.step(&mut sys, &bonds, &mut f, Evaluate::Forces, s, |_, _| {})
                .expect("step");
            let cur = amplitude(&sys);
            if prev.signum() != cur.signum() {
                // linear interpolation between samples s and s + 1 (times s·dt, (s+1)·dt)
                crossings.push((s as f64 + prev / (prev - cur)) * dt);
            }
            prev = cur;
        }
        let half_periods = (crossings.len() - 1) as f64;
        let period = 2.0 * (crossings[crossings.len() - 1] - crossings[0]) / half_periods;
        let rel = (period - period_expected).abs() / period_expected;
        let rel_continuous =
            (2.0 * std::f64::consts::PI / omega - period_expected).abs() / period_expected;
        eprintln!(
            "mode j={j}: ω dt = {:.4}, measured period {period:.10}, expected {period_expected:.10}, \
             rel err {rel:e} (continuous-time ω would be off by {rel_continuous:e})",
            omega * dt
        );
        assert!(rel <= 1e-6, "mode {j}: relative period error {rel:e}");
        // the check discriminates: the continuous-time period would fail it
        assert!(rel_continuous > 10.0 * 1e-6);
    }
}

/// Runs an LJ chain with moving ghosts (driven from the boundary atoms' current positions) and
/// an external force; returns every state array's bits.
fn driven_lj_run(eval: Evaluate) -> Vec<u64> {
    let lj = LennardJones::new(1.0, 1.0).expect("valid");
    let a = lj.equilibrium().expect("minimum");
    let mut sys = System::chain_1d(&ChainSpec {
        i_min: 0,
        i_max: 40,
        a,
        mass: 1.0,
        ghosts_left: 1,
        ghosts_right: 1,
    })
    .expect("valid");
    excite(&mut sys, 0.05 * a, 0.05, 99);
    let n = sys.n_atoms();
    sys.f_ext[n / 2] = 0.3;
    let bonds = BondList::nearest_neighbour_chain(&sys, lj).expect("valid");
    let vv = VelocityVerlet::new(0.002, Units::Lj).expect("valid");
    let mut f = Forces::new(&sys);
    vv.init_forces(&mut sys, &bonds, eval, &mut f).expect("ok");
    vv.run(
        5000,
        &mut sys,
        &bonds,
        &mut f,
        eval,
        |s, sys: &mut System| {
            let t = s as f64 * 0.002;
            let u1 = sys.displacement(1)[0];
            sys.set_displacement(0, &[0.5 * u1 + 0.01 * t.sin()]);
            let un = sys.displacement(n - 2)[0];
            sys.set_displacement(n - 1, &[0.5 * un]);
        },
    )
    .expect("run");
    sys.x
        .iter()
        .chain(&sys.v)
        .chain(&sys.f)
        .chain(&f.interior)
        .map(|x| x.to_bits())
        .collect()
}

/// Same inputs → same bytes; and asking for energies does not perturb the trajectory.
#[test]
fn runs_are_bit_identical() {
    let a = driven_lj_run(Evaluate::ForcesAndEnergy);
    let b = driven_lj_run(Evaluate::ForcesAndEnergy);
    let c = driven_lj_run(Evaluate::Forces);
    assert_eq!(a, b);
    assert_eq!(a, c);
}

/// The ghost callback runs after the drift (it sees the new Real positions) and before the
/// force evaluation (the forces use the ghost positions it set), once per step with the
/// substep index.
#[test]
fn ghost_callback_sees_drifted_positions() {
    let mut sys = fixed_end_chain(4, 1.0, 1.0);
    sys.v[1] = 0.3; // first real atom
    let p = Harmonic::new(1.0, 1.0).expect("valid");
    let bonds = BondList::nearest_neighbour_chain(&sys, p).expect("valid");
    let dt = 0.1;
    let vv = VelocityVerlet::new(dt, Units::Lj).expect("valid");
    let mut f = Forces::new(&sys);
    vv.init_forces(&mut sys, &bonds, Evaluate::Forces, &mut f)
        .expect("ok");
    let mut seen = Vec::new();
    vv.run(3, &mut sys, &bonds, &mut f, Evaluate::Forces, |s, sys| {
        seen.push((s, sys.x[1]));
        // ghost rigidly follows the boundary atom at one lattice spacing: bond at rest length
        let x1 = sys.x[1];
        sys.x[0] = x1 - 1.0;
    })
    .expect("run");
    assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), vec![0, 1, 2]);
    // first step: x1 = 1 + dt·v (force at rest is 0, so the half kick does nothing)
    assert_eq!(seen[0].1, 1.0 + dt * 0.3);
    // the left bond is at rest length after the callback, so atom 1 feels only its right bond
    let right_only = -(sys.x[1] - sys.x[2] + 1.0);
    assert!(
        (f.all[1] - right_only).abs() < 1e-15,
        "{} vs {right_only}",
        f.all[1]
    );
    assert_eq!(sys.x[1], seen[2].1);
}

/// A lone atom under a constant external force moves as x = ½ (c f/m) t², exactly for
/// velocity Verlet; `metal` applies c = 1/1.0364269e-4 and the KE factor 1.0364269e-4 eV.
#[test]
fn external_force_and_metal_units() {
    for (units, c) in [(Units::Lj, 1.0), (Units::Metal, 1.0 / 1.0364269e-4)] {
        let mut sys = System::new(
            2,
            vec![0.0, 0.0],
            vec![2.0],
            vec![atomistic::Group::Real],
            vec![0],
        )
        .expect("valid");
        sys.f_ext = vec![1e-3, -2e-3];
        let bonds =
            BondList::new(&sys, vec![], Harmonic::new(1.0, 1.0).expect("valid")).expect("valid");
        let dt = 1e-3;
        let vv = VelocityVerlet::new(dt, units).expect("valid");
        let mut f = Forces::new(&sys);
        vv.init_forces(&mut sys, &bonds, Evaluate::Forces, &mut f)
            .expect("ok");
        vv.run(1000, &mut sys, &bonds, &mut f, Evaluate::Forces, |_, _| {})
            .expect("run");
        let t = 1000.0 * dt;
        for k in 0..2 {
            let acc = c * sys.f_ext[k] / 2.0;
            let expect = 0.5 * acc * t * t;
            assert!(
                (sys.x[k] - expect).abs() <= 1e-12 * expect.abs(),
                "{units:?} x[{k}]"
            );
            assert!((sys.v[k] - acc * t).abs() <= 1e-12 * (acc * t).abs());
        }
        let ke = kinetic_energy(&sys, units);
        let v2 = sys.v[0] * sys.v[0] + sys.v[1] * sys.v[1];
        assert!((ke - 0.5 * 2.0 * v2 / c).abs() <= 1e-14 * ke);
    }
}
