//! The hex LJ strip of `tests/md_strip.rs` (set-up and figures described there): the real MD engine with
//! THK ghost rows, its all-atom reference, and the spurious-energy table; shared by that test and
//! `examples/md_strip_table.rs`.
#![allow(dead_code)]

use std::time::Instant;

use atomistic::{Group, LjCut, ManyBody, Md, SimBox, System, Units};
use bridge::ghost::GhostRow2d;
use bridge::thk::{HexLattice, Side, Taper, ThkFourier2d, ThkHistory2d, ThkKernel2d};
use continuum::ShapeTable;

/// Atoms per row M.
pub const M: usize = 32;
/// MD rows (global rows 0..ROWS; the outermost two are the boundary rows).
pub const ROWS: usize = 24;
/// `lj/cut` cutoff [σ].
pub const RC: f64 = 1.5;
/// Verlet skin [σ].
pub const SKIN: f64 = 0.2;
/// MD step [1/ω].
pub const DT_OMEGA: f64 = 0.2;
/// Run length [1/ω].
pub const T_OMEGA: f64 = 120.0;
/// A run stops as unstable once a boundary or ghost displacement passes this [σ]: 7× the largest packet
/// amplitude tried, far beyond the linear regime (left to run, a growing boundary drives atoms apart, and
/// the engine slows down without failing).
pub const U_LIMIT: f64 = 0.25;
/// Packet amplitude A of the default runs [a].
pub const AMPLITUDE: f64 = 1e-3;
/// Packet modulation b [dimensionless].
pub const MODULATION: f64 = 0.5;
/// Packet Gaussian width s [a].
pub const WIDTH: f64 = 3.0;
/// Packet modulation wavelength H [a].
pub const WAVELENGTH: f64 = 2.5;

/// Nearest-neighbour distance a = 2^{1/6}σ [σ].
pub fn spacing() -> f64 {
    2f64.powf(1.0 / 6.0)
}

/// The linearised lattice of the kernels (ε = σ = m = 1).
pub fn lattice() -> HexLattice {
    HexLattice::lennard_jones(1.0, 1.0, spacing(), 1.0, M)
}

/// ω = √(k_r/m) [1/τ].
pub fn omega() -> f64 {
    (lattice().k_radial / lattice().mass).sqrt()
}

/// MD step δt [τ].
pub fn dt() -> f64 {
    DT_OMEGA / omega()
}

/// MD steps of a run.
pub fn steps() -> usize {
    (T_OMEGA / DT_OMEGA).round() as usize
}

/// Lattice site of atom i of global row r [σ] (module docs).
pub fn site(i: usize, r: i64) -> [f64; 2] {
    let a = spacing();
    let l = M as f64 * a;
    [
        ((i as f64 + 0.5 * r as f64 + 0.25) * a).rem_euclid(l),
        r as f64 * a * 3f64.sqrt() / 2.0,
    ]
}

/// Initial packet displacement of atom i of global row r [σ], amplitude `amp` [a]; zero outside the rows
/// 1..ROWS−1.
pub fn packet(amp: f64, i: usize, r: i64) -> [f64; 2] {
    if r <= 0 || r >= ROWS as i64 - 1 {
        return [0.0; 2];
    }
    let a = spacing();
    let l = M as f64 * a;
    let [x, y] = site(i, r);
    let (xc, yc) = (0.5 * l, 0.5 * (ROWS as f64 - 1.0) * a * 3f64.sqrt() / 2.0);
    let dx = (x - xc + 0.5 * l).rem_euclid(l) - 0.5 * l;
    let dy = y - yc;
    let rho = (dx * dx + dy * dy).sqrt();
    if rho == 0.0 {
        return [0.0; 2];
    }
    let w = amp
        * a
        * (1.0 + MODULATION * (2.0 * std::f64::consts::PI * rho / (WAVELENGTH * a)).cos())
        * (-(rho / (WIDTH * a)).powi(2)).exp();
    [w * dx / rho, w * dy / rho]
}

/// An engine over the global rows `r_lo..r_hi` (ids 1.. row-major, atom i of a row = sheared index i), the
/// packet of amplitude `amp` [a] displacing the rows 1..ROWS−1, at rest; with `ghosts`, the first and last
/// rows are Ghost and the next ones in Boundary.
pub fn engine(r_lo: i64, r_hi: i64, ghosts: bool, amp: f64, threads: usize) -> Md {
    let (mut x0, mut x, mut group) = (vec![], vec![], vec![]);
    for r in r_lo..r_hi {
        let g = if !ghosts {
            Group::Real
        } else if r == r_lo || r == r_hi - 1 {
            Group::Ghost
        } else if r == r_lo + 1 || r == r_hi - 2 {
            Group::Boundary
        } else {
            Group::Real
        };
        for i in 0..M {
            let (s, u) = (site(i, r), packet(amp, i, r));
            x0.extend_from_slice(&s);
            x.extend_from_slice(&[s[0] + u[0], s[1] + u[1]]);
            group.push(g);
        }
    }
    let n = group.len();
    let mut sys =
        System::new(2, x0, vec![1.0; n], group, (1..=n as i64).collect()).expect("system");
    sys.x = x;
    let a = spacing();
    let h = a * 3f64.sqrt() / 2.0;
    let b = SimBox::new(
        2,
        [0.0, r_lo as f64 * h - 2.0, -0.5],
        [M as f64 * a, (r_hi - 1) as f64 * h + 2.0, 0.5],
        [true, false, true],
    )
    .expect("box");
    let lj = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, RC, false).expect("lj/cut"));
    Md::new(sys, b, Units::Lj, lj, SKIN, dt(), threads).expect("engine")
}

/// Linearised nearest-neighbour energy of a field over the rows 0..ROWS (module docs) [ε]; `du`, `dv` flat
/// `[row][atom][x, y]` [σ, σ/τ].
pub fn energy(du: &[f64], dv: &[f64]) -> f64 {
    let lat = lattice();
    let mut e = 0.5 * lat.mass * dv.iter().map(|v| v * v).sum::<f64>();
    // The three bonds each atom owns: (Δi, Δr) = (1, 0), (0, 1), (−1, 1) of HexLattice::bonds().
    let owned: Vec<(i64, i64, [f64; 4])> = HexLattice::bonds()
        .into_iter()
        .filter(|&(di, dr, _)| (dr == 0 && di == 1) || dr == 1)
        .map(|(di, dr, n)| (di, dr, lat.bond_stiffness(n)))
        .collect();
    assert_eq!(owned.len(), 3);
    for r in 0..ROWS {
        for i in 0..M {
            let p = 2 * (r * M + i);
            for &(di, dr, k) in &owned {
                let rp = r + dr as usize;
                if rp >= ROWS {
                    continue;
                }
                let ip = (i as i64 + di).rem_euclid(M as i64) as usize;
                let q = 2 * (rp * M + ip);
                let d = [du[q] - du[p], du[q + 1] - du[p + 1]];
                e +=
                    0.5 * (d[0] * (k[0] * d[0] + k[1] * d[1]) + d[1] * (k[2] * d[0] + k[3] * d[1]));
            }
        }
    }
    e
}

/// The window rows 0..ROWS of a by-id array of an engine whose first row is `r_lo`.
pub fn window(all: &[f64], r_lo: i64) -> Vec<f64> {
    let from = 2 * M * (-r_lo) as usize;
    all[from..from + 2 * M * ROWS].to_vec()
}

/// The all-atom reference at T: (u, v) of the window rows.
pub fn reference(amp: f64) -> (Vec<f64>, Vec<f64>) {
    let pad = (steps() / 2 + 4) as i64;
    let mut md = engine(-pad, ROWS as i64 + pad, false, amp, 1);
    for _ in 0..steps() {
        md.step(false).expect("step");
    }
    (
        window(&md.displacements_by_id(), -pad),
        window(&md.velocities_by_id(), -pad),
    )
}

/// How the ghost rows are prescribed.
pub enum Boundary {
    /// Held at their lattice sites.
    Fixed,
    /// All offsets, per Fourier mode along the row (bottom, top).
    Fourier(ThkFourier2d, ThkFourier2d),
    /// The kept offsets, in real space.
    Real(ThkHistory2d, ThkHistory2d),
    /// The assembled ghost rows of `bridge::ghost` (coarse part from a zero particle field, one particle
    /// step spanning the run), and the next substep index.
    Row(Box<(GhostRow2d, GhostRow2d)>, usize),
}

impl Boundary {
    pub fn fourier(k: &(ThkKernel2d, ThkKernel2d)) -> Self {
        Boundary::Fourier(
            ThkFourier2d::new(&k.0).expect("bottom"),
            ThkFourier2d::new(&k.1).expect("top"),
        )
    }

    pub fn real(k: &(ThkKernel2d, ThkKernel2d)) -> Self {
        Boundary::Real(
            ThkHistory2d::new(&k.0).expect("bottom"),
            ThkHistory2d::new(&k.1).expect("top"),
        )
    }

    /// Ghost rows with a zero coarse field: one particle with d = v = a = 0 and N = 1 at every site.
    pub fn row(k: &(ThkKernel2d, ThkKernel2d)) -> Self {
        let table = || ShapeTable {
            dim: 2,
            offsets: (0..=M).collect(),
            index: vec![0; M],
            value: vec![1.0; M],
            grad: vec![],
        };
        let make = |kernel: &ThkKernel2d| {
            let mut g = GhostRow2d::new(kernel, table(), table(), 1).expect("ghost row");
            g.start_step(&[0.0; 2], &[0.0; 2], &[0.0; 2], dt(), steps())
                .expect("start");
            g
        };
        let pair = (make(&k.0), make(&k.1));
        Boundary::Row(Box::new(pair), 0)
    }

    /// Pushes the boundary rows of the current step (2M values each [σ]) and writes the ghost rows'
    /// displacements.
    pub fn ghosts(&mut self, ub: &[f64], ut: &[f64], gb: &mut [f64], gt: &mut [f64]) {
        match self {
            Boundary::Fixed => {}
            Boundary::Fourier(b, t) => {
                b.push(ub).expect("push");
                t.push(ut).expect("push");
                b.ghost_into(gb).expect("ghost");
                t.ghost_into(gt).expect("ghost");
            }
            Boundary::Real(b, t) => {
                b.push(ub).expect("push");
                t.push(ut).expect("push");
                b.ghost_into(gb).expect("ghost");
                t.ghost_into(gt).expect("ghost");
            }
            Boundary::Row(rows, s) => {
                rows.0.ghost_into(*s, ub, gb).expect("ghost row");
                rows.1.ghost_into(*s, ut, gt).expect("ghost row");
                *s += 1;
            }
        }
    }
}

/// One THK-strip run.
pub struct Run {
    /// Window displacements and velocities at T [σ, σ/τ].
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    /// Mean wall time per MD step of the THK evaluation (both rows; gather and scatter excluded) and of the
    /// engine's force computation [s].
    pub thk_seconds: f64,
    pub force_seconds: f64,
    /// Positions, velocities and forces of every atom at T, little-endian bytes.
    pub bytes: Vec<u8>,
    /// The MD step at which a boundary or ghost displacement passed [`U_LIMIT`] (the run stops there).
    pub unstable_at: Option<usize>,
}

/// Runs the THK strip (rows −1..=ROWS) with packet amplitude `amp` [a].
pub fn run(amp: f64, mut bnd: Boundary, threads: usize) -> Run {
    let r_lo = -1;
    let mut md = engine(r_lo, ROWS as i64 + 1, true, amp, threads);
    assert_eq!(md.ids_in_group(Group::Boundary).len(), 2 * M);
    assert_eq!(md.ghost_ids().len(), 2 * M);
    // Sites of the boundary rows (0, ROWS − 1) and ghost rows (−1, ROWS), ascending id = the kernels'
    // atom order.
    let row_sites = |r: i64| (0..M).flat_map(move |i| site(i, r)).collect::<Vec<f64>>();
    let b_sites = [row_sites(0), row_sites(ROWS as i64 - 1)].concat();
    let g_sites = [row_sites(-1), row_sites(ROWS as i64)].concat();
    let n = 2 * M;
    let mut g = vec![0.0; 2 * n];
    let mut ub = vec![0.0; 2 * n];
    let mut thk_time = 0.0;
    // Largest |u| of the boundary and ghost rows so far [σ].
    let mut u_max = 0.0_f64;
    let mut prescribe = |m: &mut Md, g: &mut [f64], thk_time: &mut f64, u_max: &mut f64| {
        let (xb, _) = m.state_in_group(Group::Boundary);
        for ((u, x), s) in ub.iter_mut().zip(&xb).zip(&b_sites) {
            *u = x - s;
            *u_max = u_max.max(u.abs());
        }
        let t0 = Instant::now();
        let (gb, gt) = g.split_at_mut(n);
        bnd.ghosts(&ub[..n], &ub[n..], gb, gt);
        *thk_time += t0.elapsed().as_secs_f64();
        *u_max = g.iter().fold(*u_max, |w, u| w.max(u.abs()));
        let gx: Vec<f64> = g_sites.iter().zip(g.iter()).map(|(s, u)| s + u).collect();
        m.set_ghost_positions(&gx, None)
    };
    // Step 0: the initial boundary rows enter the history; ghosts and forces follow.
    prescribe(&mut md, &mut g, &mut thk_time, &mut u_max).expect("step 0");
    md.update_forces().expect("forces");
    thk_time = 0.0;
    let pair0 = md.timings.pair;
    let mut unstable_at = None;
    for step in 1..=steps() {
        md.step_with(false, |m| prescribe(m, &mut g, &mut thk_time, &mut u_max))
            .expect("step");
        if u_max > U_LIMIT {
            unstable_at = Some(step);
            break;
        }
    }
    let mut bytes = Vec::new();
    for arr in [
        md.positions_by_id(),
        md.velocities_by_id(),
        md.forces_by_id(),
    ] {
        for x in arr {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    Run {
        u: window(&md.displacements_by_id(), r_lo),
        v: window(&md.velocities_by_id(), r_lo),
        thk_seconds: thk_time / steps() as f64,
        force_seconds: (md.timings.pair - pair0) / steps() as f64,
        bytes,
        unstable_at,
    }
}

/// The case: reference, initial energy and the full static-split kernels (all offsets, t_c = T).
pub struct Case {
    pub amp: f64,
    pub reference: (Vec<f64>, Vec<f64>),
    pub e0: f64,
}

impl Case {
    pub fn new(amp: f64) -> Self {
        let mut u0 = Vec::with_capacity(2 * M * ROWS);
        for r in 0..ROWS as i64 {
            for i in 0..M {
                u0.extend_from_slice(&packet(amp, i, r));
            }
        }
        let e0 = energy(&u0, &vec![0.0; u0.len()]);
        Case {
            amp,
            reference: reference(amp),
            e0,
        }
    }

    /// Spurious-energy fraction of a run (infinite for a run stopped as unstable).
    pub fn spurious(&self, r: &Run) -> f64 {
        if r.unstable_at.is_some() {
            return f64::INFINITY;
        }
        let du: Vec<f64> =
            r.u.iter()
                .zip(&self.reference.0)
                .map(|(a, b)| a - b)
                .collect();
        let dv: Vec<f64> =
            r.v.iter()
                .zip(&self.reference.1)
                .map(|(a, b)| a - b)
                .collect();
        energy(&du, &dv) / self.e0
    }

    /// Energy left in the window at T over E0 (infinite for a run stopped as unstable).
    pub fn left(&self, r: &Run) -> f64 {
        if r.unstable_at.is_some() {
            return f64::INFINITY;
        }
        energy(&r.u, &r.v) / self.e0
    }
}

/// The full static-split kernels (bottom, top): all M offsets, t_c = T.
pub fn full_kernels() -> (ThkKernel2d, ThkKernel2d) {
    let lat = lattice();
    let t_c = steps() as f64 * dt();
    (
        ThkKernel2d::numeric_split(&lat, Side::Bottom, dt(), t_c).expect("bottom"),
        ThkKernel2d::numeric_split(&lat, Side::Top, dt(), t_c).expect("top"),
    )
}

/// Truncated to t_c [1/ω] (`None` = T) and J neighbours (`None` = all; far offsets lumped).
pub fn truncated(
    k: &(ThkKernel2d, ThkKernel2d),
    t_c: Option<f64>,
    j: Option<usize>,
) -> (ThkKernel2d, ThkKernel2d) {
    let tc = t_c.map(|t| t / omega());
    (
        k.0.truncated(tc, j).expect("bottom"),
        k.1.truncated(tc, j).expect("top"),
    )
}

/// One cell of the spurious-energy table.
pub struct Cell {
    /// Truncation time [1/ω] (`None` = T).
    pub t_c: Option<f64>,
    /// In-plane neighbours kept (`None` = all M offsets).
    pub j: Option<usize>,
    /// Evaluated per Fourier mode ([`ThkFourier2d`]) instead of in real space ([`ThkHistory2d`]).
    pub fourier: bool,
    /// Window of the dynamic part.
    pub taper: Taper,
    /// E(u − u_ref)/E0 at T.
    pub spurious: f64,
    /// Energy left in the window at T over E0 (> 1: the boundary pumped energy in).
    pub left: f64,
    /// The run.
    pub run: Run,
}

impl Cell {
    pub fn new(
        case: &Case,
        full: &(ThkKernel2d, ThkKernel2d),
        t_c: Option<f64>,
        j: Option<usize>,
        fourier: bool,
        taper: Taper,
    ) -> Self {
        let mut k = truncated(full, t_c, j);
        if taper != Taper::Abrupt {
            k = (
                k.0.tapered(taper).expect("taper"),
                k.1.tapered(taper).expect("taper"),
            );
        }
        let bnd = if fourier {
            Boundary::fourier(&k)
        } else {
            Boundary::real(&k)
        };
        let run = run(case.amp, bnd, 1);
        Cell {
            t_c,
            j,
            fourier,
            taper,
            spurious: case.spurious(&run),
            left: case.left(&run),
            run,
        }
    }
}

/// The table over `tcs` × `rows` ((J, Fourier, taper) per row): spurious energy [THK time / force time per
/// MD step]; returns the text and the cells.
pub fn table(
    case: &Case,
    full: &(ThkKernel2d, ThkKernel2d),
    tcs: &[Option<f64>],
    rows: &[(Option<usize>, bool, Taper)],
) -> (String, Vec<Cell>) {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "spurious energy E(u − u_ref)/E0 at T [THK wall time / force wall time per MD step], A = {} a; \
         static-split kernels, far offsets lumped into the nearest pair; (F) = all offsets per Fourier mode",
        case.amp
    );
    let _ = write!(out, "{:>16}", "J \\ t_c·ω");
    for tc in tcs {
        let _ = write!(out, " | {:>17}", tc.map_or("T".into(), |t| format!("{t}")));
    }
    let _ = writeln!(out);
    let mut cells = Vec::new();
    for &(j, fourier, taper) in rows {
        let mut name = j.map_or("all".into(), |j| format!("{j}"));
        if fourier {
            name += " (F)";
        }
        if taper != Taper::Abrupt {
            name += &format!(" {taper:?}");
        }
        let _ = write!(out, "{name:>16}");
        for &tc in tcs {
            let c = Cell::new(case, full, tc, j, fourier, taper);
            let _ = write!(
                out,
                " | {:>8.2e} [{:>6.2}]",
                c.spurious,
                c.run.thk_seconds / c.run.force_seconds
            );
            cells.push(c);
        }
        let _ = writeln!(out);
    }
    let worst = cells.iter().fold(0.0_f64, |w, c| w.max(c.left));
    let _ = writeln!(
        out,
        "largest energy left in the window at T: {worst:.3e} E0 (reference {:.3e} E0; > 1 = energy pumped in)",
        energy(&case.reference.0, &case.reference.1) / case.e0
    );
    (out, cells)
}

/// The untapered cell of (t_c, J, Fourier).
pub fn find(cells: &[Cell], t_c: Option<f64>, j: Option<usize>, fourier: bool) -> &Cell {
    cells
        .iter()
        .find(|c| c.t_c == t_c && c.j == j && c.fourier == fourier && c.taper == Taper::Abrupt)
        .expect("cell")
}

pub fn header() {
    let lat = lattice();
    println!(
        "hex LJ strip, NN-only lj/cut {RC}: M = {M}, {ROWS} MD rows + 2 ghost rows, a = {:.6}σ, k_r = {:.4}, \
         k_t = {:.1e} ε/σ², ω = {:.4}/τ, δt = {DT_OMEGA}/ω = {:.5}τ, T = {T_OMEGA}/ω ({} steps)",
        spacing(),
        lat.k_radial,
        lat.k_transverse,
        omega(),
        dt(),
        steps()
    );
}
