//! Issue 5, "Strip, full kernels", with the real MD engine: the 2D hexagonal THK boundary of `bridge`
//! driving the ghost rows of `atomistic::Md` (velocity Verlet, neighbour list, Lennard-Jones), checked
//! against an all-atom run of the same engine. Pure library test, no bus.
//!
//! Units: LAMMPS `lj` (ε = σ = m = 1; length σ, energy ε, time τ = σ√(m/ε)). Numbers quoted "in 1/ω" are
//! times in units of 1/ω, ω = √(k_r/m) ≈ 7.560/τ, k_r = φ''(a) ≈ 57.15 ε/σ² the radial bond stiffness.
//!
//! Set-up.
//! - Lattice: hexagonal, nearest-neighbour distance a = 2^{1/6}σ (the LJ minimum), close-packed rows along
//!   x, row spacing a√3/2, M = 32 atoms per row, periodic along x (box length M a), free along y (`p f p`).
//!   Atom i of global row r sits at x = (i + r/2 + ¼)a (mod M a), y = r a√3/2: the sheared labelling of
//!   `bridge::thk::HexLattice` (the ¼ keeps every site off the periodic box face), atom ids row-major.
//! - Potential: `lj/cut` with r_c = 1.5σ, between a ≈ 1.122σ and the second-neighbour distance
//!   √3 a ≈ 1.944σ, unshifted (the shift changes no force). Only nearest neighbours interact, as in the
//!   THK linearisation (`HexLattice::lennard_jones`: k_r = φ''(a), k_t = φ'(a)/a = 0 at the minimum), so
//!   the comparison is about the boundary, not the potential. r_c + skin = 1.7σ < √3 a: the Verlet list
//!   holds nearest-neighbour pairs only. The lattice is stress-free (every bond at the minimum), free
//!   surfaces included.
//! - THK strip: MD rows 0..24 (global), rows 0 and 23 `Group::Boundary`, the rest `Group::Real`; one ghost
//!   row on each side (rows −1 and 24, `Group::Ghost`) — the only rows within r_c of the boundary rows.
//!   Each MD step, inside `Md::step_with`'s prescribe hook (after the drift, so the boundary rows are at
//!   t + δt), the boundary rows' displacements are pushed into the THK history and the ghosts placed at
//!   site + u_g, u_g = the THK term of the boundary history (static-split kernels,
//!   `ThkKernel2d::numeric_split`, evaluated by `ThkFourier2d` for all offsets, `ThkHistory2d` for J
//!   offsets, or through `ghost::GhostRow2d`). The coarse part is zero: there is no continuum in this test,
//!   and in the bridging-scale decomposition a packet that starts inside Ω_md with the particles at rest
//!   leaves the coarse field ū = 0 (its projection onto a particle field is not taken here), so the whole
//!   displacement is fine scale and ghost = THK term. Step 0 is pushed before the first step (u_b^0 = 0).
//! - Packet (Wagner–Liu type, radial): u = A(1 + b cos(2πρ/H)) e^{−(ρ/s)²} ρ̂, ρ the distance from the
//!   strip centre (periodic along x), b = 0.5, s = 3a, H = 2.5a, A = 1e-3 a unless stated; zero in the
//!   boundary rows and beyond; zero initial velocity.
//! - Reference: the same packet in a tall all-Real strip of the same engine, rows −pad..24 + pad with
//!   pad = steps/2 + 4. With nearest-neighbour forces one velocity-Verlet step couples adjacent rows only,
//!   so a disturbance moves at most one row per step: whatever its free ends do cannot come back into rows
//!   0..24 within the run (it needs 2·pad + 1 > steps steps). The reference is exact for the window, not
//!   an approximation of it.
//! - Time: δt = 0.2/ω ≈ 0.0265τ, T = 120/ω ≈ 15.9τ (600 steps), by which time the packet's fronts (c_l ≈
//!   1.06 aω) have travelled c_l T ≈ 127a, six times the strip's height (≈ 20a); what is left in the
//!   reference window (about a fifth of E0) travels nearly along x, through the periodic direction.
//! - A run whose boundary or ghost displacement passes `U_LIMIT` is stopped as unstable (spurious = ∞):
//!   left alone, a boundary that pumps energy in drives atoms out of the free box faces and the engine
//!   slows to a crawl instead of failing.
//! - Spurious energy = E(u − u_ref, v − v_ref)/E0 over rows 0..24 at T, where E is the linearised
//!   nearest-neighbour energy of a field (the same stiffness the kernels use):
//!   E(Δu, Δv) = Σ_i ½ m|Δv_i|² + Σ_bonds ½ [k_r (n·δ)² + k_t (|δ|² − (n·δ)²)], δ = Δu_j − Δu_i over every
//!   bond with both atoms in rows 0..24, n its unit vector at the lattice site; E0 = E(u0, 0) [ε]. The MD
//!   engine has no per-atom energy yet, and a harmonic measure of the difference field is what the
//!   issue's ratio means for small amplitudes.
//!
//! Asserted: fixed ghosts ≥ 0.5; full kernels ≤ 1e-3; t_c = 40/ω ≤ 1e-2 (all offsets) and ≤ 2e-2 (J = 8);
//! longer kernels absorb better; no asserted cell leaves more energy than E0; `GhostRow2d` with a zero coarse
//! field = `ThkFourier2d` byte for byte; 1 vs 2 engine threads byte-identical; the full kernels' spurious
//! energy grows with the amplitude as A² (A = 1e-4..3e-2 a), the signature of the quadratic part of the LJ
//! force that the linear kernels do not see.
//!
//! `cargo test --release -p bridge --test md_strip -- --nocapture` prints the figures;
//! `cargo run --release -p bridge --example md_strip_table` the full table (harness: `tests/common/md_strip.rs`).

#[path = "common/md_strip.rs"]
mod md_strip;

use bridge::thk::Taper;
use md_strip::*;
use std::time::Instant;

#[test]
fn thk_ghost_rows_absorb_a_packet_in_the_md_engine() {
    let t_start = Instant::now();
    header();
    // Nearest neighbours only, in the forces and in the Verlet list (a < r_c, r_c + skin < √3 a).
    assert!(spacing() < RC && RC + SKIN < 3f64.sqrt() * spacing());
    let case = Case::new(AMPLITUDE);
    let t_ref = t_start.elapsed().as_secs_f64();
    let full = full_kernels();
    let t_kernel = t_start.elapsed().as_secs_f64() - t_ref;
    println!(
        "A = {AMPLITUDE} a: E0 = {:.4e} ε (reference {t_ref:.1} s, kernels {t_kernel:.1} s)",
        case.e0
    );

    // Control: ghosts held at their sites reflect the packet.
    let fixed = run(case.amp, Boundary::Fixed, 1);
    let s_fixed = case.spurious(&fixed);
    println!(
        "fixed ghosts: spurious {s_fixed:.3e}, energy left {:.3e} E0",
        case.left(&fixed)
    );
    assert!(s_fixed >= 0.5, "fixed ghosts: {s_fixed}");

    let tcs = [Some(10.0), Some(20.0), Some(40.0), Some(80.0), None];
    let rows = [
        (Some(2), false, Taper::Abrupt),
        (Some(8), false, Taper::Abrupt),
        (None, true, Taper::Abrupt),
    ];
    let (text, cells) = table(&case, &full, &tcs, &rows);
    print!("{text}");
    // Full kernels (all offsets, t_c = T): the requirement.
    let s_full = find(&cells, None, None, true).spurious;
    assert!(s_full <= 1e-3, "full kernels: {s_full}");
    // Moderate truncation t_c = 40/ω: all offsets per Fourier mode, and J = 8 in real space.
    let c40 = find(&cells, Some(40.0), None, true);
    let c40j8 = find(&cells, Some(40.0), Some(8), false);
    assert!(
        c40.spurious <= 1e-2,
        "t_c = 40, all offsets: {}",
        c40.spurious
    );
    assert!(
        c40j8.spurious <= 2e-2,
        "t_c = 40, J = 8: {}",
        c40j8.spurious
    );
    for c in [c40, c40j8, find(&cells, None, None, true)] {
        assert!(
            c.left < 1.0,
            "{:?} {:?}: energy left {}",
            c.t_c,
            c.j,
            c.left
        );
    }
    // Longer kernels absorb better (all offsets).
    let s80 = find(&cells, Some(80.0), None, true).spurious;
    assert!(
        s_full < s80 && s80 < c40.spurious,
        "{s_full} {s80} {}",
        c40.spurious
    );

    // The assembled ghost rows (bridge::ghost::GhostRow2d, zero coarse field) are the same boundary.
    let r_row = run(
        case.amp,
        Boundary::row(&truncated(&full, Some(40.0), None)),
        1,
    );
    assert!(
        r_row.bytes == c40.run.bytes,
        "GhostRow2d differs from ThkFourier2d"
    );
    println!("GhostRow2d (zero coarse field) = ThkFourier2d at t_c = 40/ω: identical bytes");

    // 1 vs 2 engine threads: identical final state.
    let r2 = run(
        case.amp,
        Boundary::real(&truncated(&full, Some(40.0), Some(8))),
        2,
    );
    assert!(r2.bytes == c40j8.run.bytes, "1 and 2 threads differ");
    println!(
        "1 vs 2 threads, t_c = 40/ω, J = 8: identical bytes ({} compared)",
        r2.bytes.len()
    );

    // Amplitude dependence of the full kernels' spurious energy: the MD is anharmonic, the THK linear.
    let mut by_amp = vec![(AMPLITUDE, s_full)];
    for amp in [1e-4, 1e-2, 3e-2] {
        let c = Case::new(amp);
        let r = run(amp, Boundary::fourier(&full), 1);
        by_amp.push((amp, c.spurious(&r)));
    }
    by_amp.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("full kernels against the packet amplitude A [a] (spurious / A² in brackets):");
    for (amp, s) in &by_amp {
        println!(
            "  A = {amp:.0e}: spurious {s:.3e} [{:.3e}]",
            s / (amp * amp)
        );
    }
    assert!(
        by_amp.windows(2).all(|w| w[0].1 < w[1].1),
        "spurious energy should grow with the amplitude: {by_amp:?}"
    );
    // ... as A²: the error displacement is second order in A (the quadratic part of the LJ force, which
    // the linear kernels do not see), not a floor of the harness (which would be A-independent).
    let per_a2: Vec<f64> = by_amp.iter().map(|(a, s)| s / (a * a)).collect();
    let (lo, hi) = per_a2
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(l, h), &x| (l.min(x), h.max(x)));
    assert!(hi <= 2.0 * lo, "spurious / A² not constant: {per_a2:?}");
    println!("total {:.1} s", t_start.elapsed().as_secs_f64());
}
