//! A harmonic hexagonal strip (periodic along x) with THK ghost rows, and its all-atom reference: the test
//! harness of the 2D kernels (shared by `tests/hex_absorption.rs` and `examples/thk2d_table.rs`).
//!
//! Labelling as in `bridge::thk::HexLattice`: atom i of global row r at x = (i + r/2)a (mod M a),
//! y = r a√3/2. The strip holds rows row0..row0+rows; the ghost rows row0 − 1 (bottom) and row0 + rows
//! (top) are prescribed (THK, or zero = fixed).
#![allow(dead_code)]

use std::time::Instant;

use bridge::thk::{HexLattice, KernelForm, Side, Taper, ThkFourier2d, ThkHistory2d, ThkKernel2d};

/// Wagner–Liu-type radial packet parameters: u = A(1 + b cos(2πr/H)) e^{−(r/σ)²} r̂.
pub const AMPLITUDE: f64 = 1e-3;
/// Modulation b [dimensionless].
pub const MODULATION: f64 = 0.5;
/// Gaussian width σ [a].
pub const SIGMA: f64 = 3.0;
/// Modulation wavelength H [a].
pub const WAVELENGTH: f64 = 2.5;

/// Strip geometry and integrator.
pub const M: usize = 32;
/// MD rows (the outermost two are the boundary rows).
pub const ROWS: usize = 24;
/// MD step δt [1/ω].
pub const DT: f64 = 0.2;
/// Run length [1/ω].
pub const T_END: f64 = 120.0;

/// The lattice of the test: a = m = k = 1, small transverse stiffness (a stretched lattice).
pub fn lattice() -> HexLattice {
    HexLattice {
        k_transverse: 0.1,
        ..HexLattice::harmonic(1.0, 1.0, 1.0, M)
    }
}

/// A strip of real atoms (state as flat `[row][atom][x, y]`).
pub struct Strip {
    /// Lattice.
    pub lat: HexLattice,
    /// Global index of the first row.
    pub row0: i64,
    /// Number of rows.
    pub rows: usize,
    /// Stiffness / mass of the three bond directions (1,0), (½,√3/2), (−½,√3/2).
    kom: [[f64; 4]; 3],
    /// Stiffness of the same bonds (energy).
    k: [[f64; 4]; 3],
    /// Displacement of the periodic image one period along +x relative to the atom itself [length]: 0 for
    /// a periodic displacement field, ε·(M a, 0) for a uniform displacement gradient ε (an affine
    /// periodic strip).
    pub wrap: [f64; 2],
}

/// Bond pattern: (Δi, Δr) of the three bonds each atom owns.
const OWNED: [(i64, i64); 3] = [(1, 0), (0, 1), (-1, 1)];

impl Strip {
    /// A strip of `rows` rows starting at global row `row0`.
    pub fn new(lat: HexLattice, row0: i64, rows: usize) -> Self {
        let h = 3.0_f64.sqrt() / 2.0;
        let dirs = [[1.0, 0.0], [0.5, h], [-0.5, h]];
        let k = dirs.map(|d| lat.bond_stiffness(d));
        let kom = k.map(|b| b.map(|x| x / lat.mass));
        Self {
            lat,
            row0,
            rows,
            kom,
            k,
            wrap: [0.0; 2],
        }
    }

    /// Number of dofs.
    pub fn dofs(&self) -> usize {
        2 * self.lat.atoms_per_row * self.rows
    }

    /// Position (x, y) of atom i of local row rl [length], x in [0, M a).
    pub fn position(&self, i: usize, rl: usize) -> (f64, f64) {
        let r = self.row0 + rl as i64;
        let m = self.lat.atoms_per_row as f64;
        let x = ((i as f64 + 0.5 * r as f64) * self.lat.spacing).rem_euclid(m * self.lat.spacing);
        (x, r as f64 * self.lat.row_spacing())
    }

    /// Bonds evaluated per force call (for the flop count).
    pub fn bonds_per_call(&self) -> usize {
        // Owned bonds of rows −1..rows−1 minus the in-row bonds of the bottom ghost row and the bonds of the
        // top real row into nothing... every owned bond with at least one real atom.
        let m = self.lat.atoms_per_row;
        3 * m * self.rows // rows 0..rows−1 own 3 each (top row's go to the top ghost); row −1 owns 2 into row 0
            + 2 * m
    }

    /// Accelerations a = M⁻¹ f of the strip atoms, with ghost rows `bottom` and `top` (2M each) [length/time²].
    /// Flops per owned bond: Δu (2), K Δu (6), two accumulations (4) = 12.
    pub fn accel(&self, u: &[f64], bottom: &[f64], top: &[f64], a: &mut [f64]) {
        let m = self.lat.atoms_per_row;
        let rows = self.rows as i64;
        a.iter_mut().for_each(|x| *x = 0.0);
        for r in -1..rows {
            for i in 0..m {
                let ui = |rr: i64, ii: usize| -> [f64; 2] {
                    if rr < 0 {
                        [bottom[2 * ii], bottom[2 * ii + 1]]
                    } else if rr >= rows {
                        [top[2 * ii], top[2 * ii + 1]]
                    } else {
                        let p = 2 * (rr as usize * m + ii);
                        [u[p], u[p + 1]]
                    }
                };
                let own = ui(r, i);
                for (b, &(di, dr)) in OWNED.iter().enumerate() {
                    let rp = r + dr;
                    if (r < 0 && rp < 0) || rp > rows {
                        continue;
                    }
                    if r < 0 && dr == 0 {
                        continue;
                    }
                    let ip = (i as i64 + di).rem_euclid(m as i64) as usize;
                    let w = (i as i64 + di).div_euclid(m as i64) as f64;
                    let up = ui(rp, ip);
                    let d = [
                        up[0] + w * self.wrap[0] - own[0],
                        up[1] + w * self.wrap[1] - own[1],
                    ];
                    let kk = &self.kom[b];
                    let f = [kk[0] * d[0] + kk[1] * d[1], kk[2] * d[0] + kk[3] * d[1]];
                    if r >= 0 {
                        let p = 2 * (r as usize * m + i);
                        a[p] += f[0];
                        a[p + 1] += f[1];
                    }
                    if rp < rows {
                        let p = 2 * (rp as usize * m + ip);
                        a[p] -= f[0];
                        a[p + 1] -= f[1];
                    }
                }
            }
        }
    }

    /// Energy of the strip: ½ m |v|² + ½ Δuᵀ K Δu over bonds with both atoms in rows `rows_from..rows_to`
    /// (local) [energy]. Periodic fields only (ignores `wrap`).
    pub fn energy(&self, u: &[f64], v: &[f64], rows_from: usize, rows_to: usize) -> f64 {
        let m = self.lat.atoms_per_row;
        let mut e = 0.0;
        for r in rows_from..rows_to {
            for i in 0..m {
                let p = 2 * (r * m + i);
                e += 0.5 * self.lat.mass * (v[p] * v[p] + v[p + 1] * v[p + 1]);
                for (b, &(di, dr)) in OWNED.iter().enumerate() {
                    let rp = r as i64 + dr;
                    if rp >= rows_to as i64 {
                        continue;
                    }
                    let ip = (i as i64 + di).rem_euclid(m as i64) as usize;
                    let q = 2 * (rp as usize * m + ip);
                    let d = [u[q] - u[p], u[q + 1] - u[p + 1]];
                    let k = &self.k[b];
                    e += 0.5
                        * (d[0] * (k[0] * d[0] + k[1] * d[1]) + d[1] * (k[2] * d[0] + k[3] * d[1]));
                }
            }
        }
        e
    }
}

/// Initial displacement of the MD rows 0..ROWS (global rows), zero in the two boundary rows: the radial
/// packet centred in the strip (periodic distance along x).
pub fn packet(strip: &Strip) -> Vec<f64> {
    let m = strip.lat.atoms_per_row;
    let mut u = vec![0.0; strip.dofs()];
    let xc = 0.5 * m as f64 * strip.lat.spacing;
    let yc = 0.5 * (ROWS as f64 - 1.0) * strip.lat.row_spacing();
    let period = m as f64 * strip.lat.spacing;
    for rl in 0..strip.rows {
        let r = strip.row0 + rl as i64;
        if r <= 0 || r >= ROWS as i64 - 1 {
            continue;
        }
        for i in 0..m {
            let (x, y) = strip.position(i, rl);
            let dx = (x - xc + 0.5 * period).rem_euclid(period) - 0.5 * period;
            let dy = y - yc;
            let rr = (dx * dx + dy * dy).sqrt();
            if rr == 0.0 {
                continue;
            }
            let amp = AMPLITUDE
                * (1.0 + MODULATION * (2.0 * std::f64::consts::PI * rr / WAVELENGTH).cos())
                * (-(rr / SIGMA).powi(2)).exp();
            let p = 2 * (rl * m + i);
            u[p] = amp * dx / rr;
            u[p + 1] = amp * dy / rr;
        }
    }
    u
}

/// Result of one run.
pub struct Run {
    /// Final displacements of the MD rows [length].
    pub u: Vec<f64>,
    /// Final velocities [length/time].
    pub v: Vec<f64>,
    /// Median wall time of the force computation per MD step [s].
    pub force_seconds: f64,
    /// Median wall time of the THK (push + ghost rows, both sides) per MD step [s].
    pub thk_seconds: f64,
    /// Flops of the force computation per MD step.
    pub force_flops: u64,
    /// Flops of the THK per MD step (full history, both sides).
    pub thk_flops: u64,
}

fn median(mut x: Vec<f64>) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    x.sort_by(f64::total_cmp);
    x[x.len() / 2]
}

/// The THK evaluation of both boundary rows.
enum Histories {
    /// Real space, kept offsets only ([`ThkHistory2d`]).
    Real(ThkHistory2d, ThkHistory2d),
    /// Per Fourier mode along the row, all offsets ([`ThkFourier2d`]).
    Fourier(ThkFourier2d, ThkFourier2d),
}

impl Histories {
    fn step(&mut self, bottom: &[f64], top: &[f64], gb: &mut [f64], gt: &mut [f64]) {
        match self {
            Histories::Real(hb, ht) => {
                hb.push(bottom).expect("push");
                ht.push(top).expect("push");
                hb.ghost_into(gb).expect("ghost");
                ht.ghost_into(gt).expect("ghost");
            }
            Histories::Fourier(hb, ht) => {
                hb.push(bottom).expect("push");
                ht.push(top).expect("push");
                hb.ghost_into(gb).expect("ghost");
                ht.ghost_into(gt).expect("ghost");
            }
        }
    }

    fn flops(&self) -> u64 {
        match self {
            Histories::Real(b, t) => b.flops_per_step() + t.flops_per_step(),
            Histories::Fourier(b, t) => b.flops_per_step() + t.flops_per_step(),
        }
    }
}

/// Runs `strip` from `u0` at rest for `steps` MD steps (velocity Verlet, the kernels' convention: ghosts at
/// step m from the boundary rows at steps ≤ m, then forces). `kernels` = (bottom, top) THK, or fixed ghosts.
pub fn run(
    strip: &Strip,
    u0: &[f64],
    steps: usize,
    kernels: Option<(&ThkKernel2d, &ThkKernel2d)>,
) -> Run {
    run_with(strip, u0, steps, kernels, false)
}

/// [`run`], with the THK evaluated per Fourier mode along the row when `fourier` (kernels with all offsets).
pub fn run_with(
    strip: &Strip,
    u0: &[f64],
    steps: usize,
    kernels: Option<(&ThkKernel2d, &ThkKernel2d)>,
    fourier: bool,
) -> Run {
    let m = strip.lat.atoms_per_row;
    let n = 2 * m;
    let nd = strip.dofs();
    let top_row = (strip.rows - 1) * n;
    let mut hist = kernels.map(|(b, t)| {
        if fourier {
            Histories::Fourier(
                ThkFourier2d::new(b).expect("bottom kernel"),
                ThkFourier2d::new(t).expect("top kernel"),
            )
        } else {
            Histories::Real(
                ThkHistory2d::new(b).expect("bottom kernel"),
                ThkHistory2d::new(t).expect("top kernel"),
            )
        }
    });
    let thk_flops = hist.as_ref().map_or(0, Histories::flops);
    let (mut gb, mut gt) = (vec![0.0; n], vec![0.0; n]);
    let mut u = u0.to_vec();
    let mut v = vec![0.0; nd];
    let mut a = vec![0.0; nd];
    let mut a_new = vec![0.0; nd];
    let (mut t_force, mut t_thk) = (Vec::new(), Vec::new());
    let mut thk = |u: &[f64], gb: &mut [f64], gt: &mut [f64]| -> f64 {
        let t0 = Instant::now();
        if let Some(h) = hist.as_mut() {
            h.step(&u[..n], &u[top_row..top_row + n], gb, gt);
        }
        t0.elapsed().as_secs_f64()
    };
    thk(&u, &mut gb, &mut gt);
    strip.accel(&u, &gb, &gt, &mut a);
    let h = 0.5 * DT * DT;
    for _ in 1..=steps {
        for p in 0..nd {
            u[p] += DT * v[p] + h * a[p];
        }
        t_thk.push(thk(&u, &mut gb, &mut gt));
        let t0 = Instant::now();
        strip.accel(&u, &gb, &gt, &mut a_new);
        t_force.push(t0.elapsed().as_secs_f64());
        for p in 0..nd {
            v[p] += 0.5 * DT * (a[p] + a_new[p]);
        }
        std::mem::swap(&mut a, &mut a_new);
    }
    Run {
        u,
        v,
        force_seconds: median(t_force),
        thk_seconds: median(t_thk),
        force_flops: 12 * strip.bonds_per_call() as u64,
        thk_flops,
    }
}

/// The all-atom reference: the MD rows padded by `pad` rows on each side (fixed far ends, pad > steps/2 + 2
/// so nothing reflects back in time); returns the MD rows' final state.
pub fn reference(steps: usize) -> (Vec<f64>, Vec<f64>) {
    let pad = steps / 2 + 4;
    let big = Strip::new(lattice(), -(pad as i64), ROWS + 2 * pad);
    let u0 = packet(&big);
    let n = 2 * M;
    let r = run(&big, &u0, steps, None);
    let from = pad * n;
    let to = (pad + ROWS) * n;
    (r.u[from..to].to_vec(), r.v[from..to].to_vec())
}

/// The full kernels (bottom, top) for the whole run, velocity form.
pub fn full_kernels(steps: usize, form: KernelForm) -> (ThkKernel2d, ThkKernel2d) {
    let t_c = steps as f64 * DT;
    let lat = lattice();
    (
        ThkKernel2d::numeric(&lat, Side::Bottom, DT, t_c, form).expect("bottom"),
        ThkKernel2d::numeric(&lat, Side::Top, DT, t_c, form).expect("top"),
    )
}

/// Spurious-energy fraction: energy of (u − u_ref, v − v_ref) in the MD rows over the initial energy.
pub fn spurious(strip: &Strip, run: &Run, reference: &(Vec<f64>, Vec<f64>), e0: f64) -> f64 {
    let du: Vec<f64> = run.u.iter().zip(&reference.0).map(|(a, b)| a - b).collect();
    let dv: Vec<f64> = run.v.iter().zip(&reference.1).map(|(a, b)| a - b).collect();
    strip.energy(&du, &dv, 0, strip.rows) / e0
}

/// The (bottom, top) kernels truncated to t_c and J, then tapered (`Abrupt` = no taper; the plain form is
/// never tapered).
fn truncate(
    k: &(ThkKernel2d, ThkKernel2d),
    tc: Option<f64>,
    j: Option<usize>,
    taper: Taper,
) -> (ThkKernel2d, ThkKernel2d) {
    let b = k.0.truncated(tc, j).expect("trunc");
    let t = k.1.truncated(tc, j).expect("trunc");
    if taper == Taper::Abrupt {
        (b, t)
    } else {
        (
            b.tapered(taper).expect("taper"),
            t.tapered(taper).expect("taper"),
        )
    }
}

/// One cell of the spurious-energy table.
pub struct Cell {
    /// In-plane neighbours kept (`None` = all M offsets).
    pub j: Option<usize>,
    /// Truncation time (`None` = the whole run).
    pub t_c: Option<f64>,
    /// Evaluated per Fourier mode along the row ([`ThkFourier2d`]) instead of in real space.
    pub fourier: bool,
    /// Window of the dynamic part ([`ThkKernel2d::tapered`]).
    pub taper: Taper,
    /// Spurious-energy fraction E(u − u_ref)/E0.
    pub spurious: f64,
    /// Energy left in the MD rows at T over E0 (reference: about 0.2; growth past 1 would flag instability).
    pub energy_left: f64,
    /// THK flops per MD step over force flops.
    pub flops_ratio: f64,
    /// THK wall time per MD step over force wall time (medians).
    pub wall_ratio: f64,
}

/// The spurious-energy table of the static-split velocity kernels ([`ThkKernel2d::numeric_split`], J
/// truncation lumped into the nearest pair): rows J ∈ {0, 2, 4, 8, full}, columns
/// t_c ∈ {5, 10, 20, 40, 80, full}; below it the plain velocity form (G_j = δ_{j0}I) at full J,
/// t_c = 10 and 40, for comparison. Returns the printed table and the cells (split, then plain).
///
/// With `probe_steps` > 0 a second table gives, per static-split cell, the energy left after
/// `probe_steps` MD steps of [`bridge::thk::stability_probe`] (12-row strip; > 1 = the truncation pumps
/// energy in), and the plain form's for comparison.
///
/// `quick` skips the two costliest rows — the real-space full-J row (the Fourier row carries the same
/// numbers, equal to round-off: unit-tested in `bridge::thk` and checked here when both run) and the
/// Bartlett J = 8 row — for the test; the example runs everything.
pub fn table(probe_steps: usize, quick: bool) -> (String, Vec<Cell>, Vec<Cell>) {
    use std::fmt::Write;
    let steps = (T_END / DT).round() as usize;
    let strip = Strip::new(lattice(), 0, ROWS);
    let u0 = packet(&strip);
    let e0 = strip.energy(&u0, &vec![0.0; u0.len()], 0, ROWS);
    let reference = reference(steps);
    let t_full = steps as f64 * DT;
    let lat = lattice();
    let split = (
        ThkKernel2d::numeric_split(&lat, Side::Bottom, DT, t_full).expect("bottom"),
        ThkKernel2d::numeric_split(&lat, Side::Top, DT, t_full).expect("top"),
    );
    let plain = full_kernels(steps, KernelForm::Velocity);
    let fixed = run(&strip, &u0, steps, None);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "2D hex strip M = {M}, {ROWS} rows, δt = {DT}, T = {T_END}; spurious energy = E(u − u_ref)/E0 \
         [THK cost per MD step / force cost: flops (wall-time median)]"
    );
    let _ = writeln!(
        out,
        "energy left in the MD rows at T: reference {:.3e}; fixed ghosts: spurious {:.3e}, energy left {:.3e}",
        strip.energy(&reference.0, &reference.1, 0, ROWS) / e0,
        spurious(&strip, &fixed, &reference, e0),
        strip.energy(&fixed.u, &fixed.v, 0, ROWS) / e0
    );
    let cell_with = |k: &(ThkKernel2d, ThkKernel2d),
                     j: Option<usize>,
                     tc: Option<f64>,
                     fourier: bool,
                     taper: Taper|
     -> Cell {
        let (b, t) = truncate(k, tc, j, taper);
        let r = run_with(&strip, &u0, steps, Some((&b, &t)), fourier);
        Cell {
            j,
            t_c: tc,
            fourier,
            taper,
            spurious: spurious(&strip, &r, &reference, e0),
            energy_left: strip.energy(&r.u, &r.v, 0, ROWS) / e0,
            flops_ratio: r.thk_flops as f64 / r.force_flops as f64,
            wall_ratio: r.thk_seconds / r.force_seconds,
        }
    };
    let cell = |k: &(ThkKernel2d, ThkKernel2d), j: Option<usize>, tc: Option<f64>| {
        cell_with(k, j, tc, false, Taper::Abrupt)
    };
    let tcs: [Option<f64>; 6] = [
        Some(5.0),
        Some(10.0),
        Some(20.0),
        Some(40.0),
        Some(80.0),
        None,
    ];
    let js: [Option<usize>; 5] = [Some(0), Some(2), Some(4), Some(8), None];
    let header = |out: &mut String, title: &str| {
        let _ = writeln!(out, "{title}");
        let _ = write!(out, "{:>8}", "J \\ t_c");
        for tc in tcs {
            let _ = write!(
                out,
                " | {:>26}",
                tc.map_or("full".into(), |t| format!("{t}"))
            );
        }
        let _ = writeln!(out);
    };
    let row = |out: &mut String, cells: &[Cell]| {
        let label = match (cells[0].fourier, cells[0].j) {
            (true, _) => "full (F)".to_string(),
            (false, None) => "full".to_string(),
            (false, Some(j)) => format!("{j}"),
        };
        let _ = write!(out, "{label:>8}");
        for c in cells {
            let _ = write!(
                out,
                " | {:>9.2e} [{:>6.2} ({:>6.2})]",
                c.spurious, c.flops_ratio, c.wall_ratio
            );
        }
        let _ = writeln!(out);
    };
    header(
        &mut out,
        "static-split velocity form (G_j = S_∞,j; far offsets lumped into the nearest pair):",
    );
    let mut split_cells = Vec::new();
    for j in js {
        if quick && j.is_none() {
            continue;
        }
        let cells: Vec<Cell> = tcs.iter().map(|&tc| cell(&split, j, tc)).collect();
        row(&mut out, &cells);
        split_cells.extend(cells);
    }
    let fourier_cells: Vec<Cell> = tcs
        .iter()
        .map(|&tc| cell_with(&split, None, tc, true, Taper::Abrupt))
        .collect();
    let _ = writeln!(
        out,
        "all M offsets, evaluated per Fourier mode along the row (ThkFourier2d):"
    );
    row(&mut out, &fourier_cells);
    split_cells.extend(fourier_cells);
    let _ = writeln!(
        out,
        "static-split, dynamic part Bartlett-tapered to zero at t_c (ThkKernel2d::tapered; passive window):"
    );
    for (j, fourier) in [(Some(8), false), (None, true)] {
        if quick && !fourier {
            continue;
        }
        let cells: Vec<Cell> = tcs
            .iter()
            .map(|&tc| cell_with(&split, j, tc, fourier, Taper::Bartlett))
            .collect();
        row(&mut out, &cells);
        split_cells.extend(cells);
    }
    let plain_cells: Vec<Cell> = [Some(10.0), Some(40.0)]
        .iter()
        .map(|&tc| cell(&plain, None, tc))
        .collect();
    let _ = writeln!(
        out,
        "plain velocity form (G_j = δ_j0 I), full J, for comparison: t_c = 10: {:.2e}, t_c = 40: {:.2e}",
        plain_cells[0].spurious, plain_cells[1].spurious
    );
    if probe_steps > 0 {
        let probe =
            |k: &(ThkKernel2d, ThkKernel2d), j: Option<usize>, tc: Option<f64>, taper: Taper| {
                let (b, t) = truncate(k, tc, j, taper);
                bridge::thk::stability_probe(&lat, &b, &t, 12, probe_steps)
                    .expect("probe")
                    .energy_end
            };
        let _ = writeln!(
            out,
            "stability probe: energy left / E0 after {probe_steps} MD steps (12-row strip, packet at rest; \
             > 1 = the truncated boundary pumps energy in):"
        );
        let _ = write!(out, "{:>13}", "J \\ t_c");
        for tc in tcs {
            let _ = write!(
                out,
                " | {:>9}",
                tc.map_or("full".into(), |t| format!("{t}"))
            );
        }
        let _ = writeln!(out);
        for (name, k, jj, taper) in [
            ("split", &split, js.to_vec(), Taper::Abrupt),
            ("Bartlett", &split, vec![Some(8), None], Taper::Bartlett),
            ("plain", &plain, vec![None], Taper::Abrupt),
        ] {
            for j in jj {
                let label = format!("{name} {}", j.map_or("full".into(), |j| format!("{j}")));
                let _ = write!(out, "{label:>13}");
                for tc in tcs {
                    let _ = write!(out, " | {:>9.2e}", probe(k, j, tc, taper));
                }
                let _ = writeln!(out);
            }
        }
    }
    let left = |cells: &[Cell]| cells.iter().fold(0.0_f64, |w, c| w.max(c.energy_left));
    let _ = writeln!(
        out,
        "largest energy left in the MD rows at T (of E0; > 1 means the boundary pumped energy in): \
         static-split {:.3e}, plain {:.3e}",
        left(&split_cells),
        left(&plain_cells)
    );
    (out, split_cells, plain_cells)
}
