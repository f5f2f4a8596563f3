//! Issue 11/12: the THK of a closed metal patch (`bridge::thk::PatchThk`) — a bcc Fe EAM box, finite along
//! x and y, periodic along z, with R ghost layers around its four faces, each face's kernel the bottom
//! face's layered kernel rotated onto it. Checks: a uniform translation of the boundary reaches every
//! ghost exactly (the lumping at the faces' ends and corners); the real atoms feel no force at the
//! reference (the ghost frame completes their EAM neighbourhood, corners included); the lock-step split's
//! history terms are the ghosts of a zero boundary step; a radial packet (it reaches all four faces and
//! the corners) leaves the patch with the THK and stays with held ghosts, measured as the energy of the
//! error field against an all-atom block 16 cells wider per side.
//!
//! `cargo test --release -p bridge --test patch3d -- --nocapture` prints the figures (energy left, the
//! spurious energy against an all-atom block, the THK's cost per MD step over the EAM forces). The table
//! against J and t_c is not a test: `cargo run --release -p bridge --example patch_fe_table` (~3 min).

use std::path::Path;

use atomistic::{
    layered_force_constants, Eam, EamStyle, Group, LayerSpec, LayeredForceConstants, ManyBody, Md,
    SimBox, Stencil, System, Units,
};
use bridge::thk::{FaceLattice, LayeredLattice, PatchThk, Taper, ThkLayeredKernel};

const POT: &str = "/usr/share/lammps/potentials";
const A: f64 = 2.855;
const DT: f64 = 0.002; // ps
const NZ: usize = 4;
/// Kernel period along the face, cubic cells (> 2J).
const M: usize = 12;

fn eam() -> Option<Eam> {
    let p = Path::new(POT).join("Fe_mm.eam.fs");
    if !p.exists() {
        assert!(
            std::env::var_os("ATP_CI").is_none(),
            "ATP_CI is set and {} is missing (apt install lammps-data)",
            p.display()
        );
        eprintln!(
            "skipping: {} missing (apt install lammps-data)",
            p.display()
        );
        return None;
    }
    Some(Eam::setfl(&p, EamStyle::Fs, &["Fe".to_string()]).unwrap())
}

/// FD force constants of bcc Fe, layers normal to y, M × NZ cubic cells per layer, 16 layers.
fn fc(eam: &Eam) -> LayeredForceConstants {
    let mass = eam.masses[0];
    let ny = 8;
    let mut x = vec![];
    for k in 0..NZ {
        for j in 0..ny {
            for i in 0..M {
                for b in [0.0, 0.5] {
                    x.extend_from_slice(&[
                        (i as f64 + b) * A,
                        (j as f64 + b) * A,
                        (k as f64 + b) * A,
                    ]);
                }
            }
        }
    }
    let n = x.len() / 3;
    let sys = System::new(
        3,
        x,
        vec![mass; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    let bx = SimBox::new(
        3,
        [-0.25 * A; 3],
        [
            (M as f64 - 0.25) * A,
            (ny as f64 - 0.25) * A,
            (NZ as f64 - 0.25) * A,
        ],
        [true; 3],
    )
    .unwrap();
    let mut md = Md::new(
        sys,
        bx,
        Units::Metal,
        ManyBody::Eam(eam.clone()),
        0.3,
        DT,
        1,
    )
    .unwrap();
    let spec = LayerSpec {
        normal: 1,
        advance: [0.5 * A; 3],
        cell: [A, A],
        cells: [M, NZ],
        basis: vec![[0.0, 0.0, 0.0]],
    };
    let mut fc = layered_force_constants(&mut md, &spec, 2e-3, Stencil::Central4).unwrap();
    fc.enforce_acoustic_sum_rule();
    fc
}

fn lattice() -> FaceLattice {
    FaceLattice {
        spacing: 0.5 * A,
        advance: [0.5 * A; 3],
        cell: [A, A],
        basis: vec![[0.0; 3]],
        cells_z: NZ,
    }
}

/// The patch: bcc sites (i, j, k)·a/2 (i, j, k all even or all odd), i, j in 0..2W (the MD), k in
/// 0..2NZ (periodic z), a frame of R ghost layers around; boundary atoms within R layers of a face.
/// Atom ids in site order.
struct Patch {
    md: Md,
    /// Reference sites by id.
    x0: Vec<[f64; 3]>,
    /// Ids − 1 of the boundary atoms and of the ghosts (ascending).
    boundary: Vec<usize>,
    ghosts: Vec<usize>,
    pe_ref: f64,
    width: usize,
    frame: usize,
}

impl Patch {
    fn new(eam: &Eam, w: usize, r: usize) -> Patch {
        let (n, r) = (2 * w as i64, r as i64);
        let mut x0 = vec![];
        let mut group = vec![];
        for i in -r..n + r {
            for j in -r..n + r {
                for k in 0..2 * NZ as i64 {
                    if (i - j).rem_euclid(2) != 0 || (i - k).rem_euclid(2) != 0 {
                        continue;
                    }
                    let inside = (0..n).contains(&i) && (0..n).contains(&j);
                    let g = if !inside {
                        Group::Ghost
                    } else if i < r || i >= n - r || j < r || j >= n - r {
                        Group::Boundary
                    } else {
                        Group::Real
                    };
                    x0.push([i as f64 * 0.5 * A, j as f64 * 0.5 * A, k as f64 * 0.5 * A]);
                    group.push(g);
                }
            }
        }
        let na = x0.len();
        let boundary = (0..na).filter(|&k| group[k] == Group::Boundary).collect();
        let ghosts = (0..na).filter(|&k| group[k] == Group::Ghost).collect();
        let sys = System::new(
            3,
            x0.iter().flatten().copied().collect(),
            vec![eam.masses[0]; na],
            group,
            (1..=na as i64).collect(),
        )
        .unwrap();
        let ext = (n + r) as f64 * 0.5 * A + 3.0;
        let lo = -(r as f64) * 0.5 * A - 3.0;
        let bx = SimBox::new(
            3,
            [lo, lo, -0.25 * A],
            [ext, ext, (NZ as f64 - 0.25) * A],
            [false, false, true],
        )
        .unwrap();
        let mut md = Md::new(
            sys,
            bx,
            Units::Metal,
            ManyBody::Eam(eam.clone()),
            0.3,
            DT,
            2,
        )
        .unwrap();
        md.forces(true);
        let pe_ref = md.pe;
        Patch {
            md,
            x0,
            boundary,
            ghosts,
            pe_ref,
            width: w,
            frame: r as usize,
        }
    }

    fn sites(&self, which: &[usize]) -> Vec<[f64; 3]> {
        which.iter().map(|&k| self.x0[k]).collect()
    }

    fn reference_force(&self) -> f64 {
        let f = self.md.forces_by_id();
        let g = self.md.groups_by_id();
        let mut m = 0.0_f64;
        for (k, gr) in g.iter().enumerate() {
            if *gr != Group::Ghost {
                m = m.max(
                    f[3 * k..3 * k + 3]
                        .iter()
                        .fold(0.0_f64, |a, x| a.max(x.abs())),
                );
            }
        }
        m
    }

    /// u = A exp(−(ρ/s)²) cos(2πρ/λ) along `dir` (a unit vector in x–y; None: radial), centred.
    fn set_packet(&mut self, dir: Option<[f64; 2]>, amp: f64, s: f64, lambda: f64) {
        let c = 0.5 * (2 * self.width - 1) as f64 * 0.5 * A;
        let idx = self.md.index_by_id().to_vec();
        let g = self.md.groups_by_id();
        for (k, &i) in idx.iter().enumerate() {
            if g[k] == Group::Ghost {
                continue;
            }
            let (dx, dy) = (self.x0[k][0] - c, self.x0[k][1] - c);
            let (rho, e) = match dir {
                None => {
                    let rho = (dx * dx + dy * dy).sqrt();
                    if rho == 0.0 {
                        continue;
                    }
                    (rho, [dx / rho, dy / rho])
                }
                Some(d) => ((dx * d[0] + dy * d[1]).abs(), d),
            };
            let u = amp
                * (-(rho / s).powi(2)).exp()
                * (2.0 * std::f64::consts::PI * rho / lambda).cos();
            self.md.sys.x[3 * i] += u * e[0];
            self.md.sys.x[3 * i + 1] += u * e[1];
        }
        self.md.update_forces().unwrap();
    }

    /// Kinetic + potential energy of the MD atoms above the reference [eV], the potential energy with the
    /// ghosts at their reference sites: the cut crystal's ghosts carry surface forces, so their own
    /// motion would add a first-order term to the energy of the whole system (the packet's is second order).
    fn energy(&mut self) -> f64 {
        let idx = self.md.index_by_id().to_vec();
        let now: Vec<f64> = self
            .ghosts
            .iter()
            .flat_map(|&k| self.md.sys.x[3 * idx[k]..3 * idx[k] + 3].to_vec())
            .collect();
        let refs: Vec<f64> = self.ghosts.iter().flat_map(|&k| self.x0[k]).collect();
        self.md.set_ghost_positions(&refs, None).unwrap();
        self.md.forces(true);
        let pe = self.md.pe;
        self.md.set_ghost_positions(&now, None).unwrap();
        self.md.forces(true);
        let conv = self.md.units.mvv_to_energy();
        let g = &self.md.sys.group;
        let mut ke = 0.0;
        for i in 0..self.md.sys.n_atoms() {
            if g[i] == Group::Ghost {
                continue;
            }
            let v = &self.md.sys.v[3 * i..3 * i + 3];
            ke += 0.5 * self.md.sys.mass[i] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) * conv;
        }
        ke + pe - self.pe_ref
    }

    /// Energy of the error field against `reference` (a block `pad` cubic cells wider per side, run from
    /// the same packet) on this patch's MD atoms [eV]: ½ m |v − v_ref|² plus the potential energy of the
    /// positions x0 + (u − u_ref) with the ghosts at their sites, above the reference (a fresh patch).
    /// With `self` fresh (at rest, at its sites) it is the energy the block still has in the patch's
    /// region (as a displacement field).
    fn error_energy(&self, eam: &Eam, reference: &Patch, pad: usize) -> f64 {
        let shift = pad as f64 * A;
        let res = 0.5 * A; // sites are integer multiples of a/2
        let key = |p: [f64; 3]| {
            (
                (p[0] / res).round() as i64,
                (p[1] / res).round() as i64,
                (p[2] / res).round() as i64,
            )
        };
        let at: std::collections::HashMap<_, usize> = reference
            .x0
            .iter()
            .enumerate()
            .map(|(k, p)| (key(*p), k))
            .collect();
        let (u, v) = (self.md.displacements_by_id(), self.md.velocities_by_id());
        let (ur, vr) = (
            reference.md.displacements_by_id(),
            reference.md.velocities_by_id(),
        );
        let g = self.md.groups_by_id();
        let mut e = Patch::new(eam, self.width, self.frame);
        let idx = e.md.index_by_id().to_vec();
        let conv = e.md.units.mvv_to_energy();
        let mut ke = 0.0;
        for (k, x) in self.x0.iter().enumerate() {
            if g[k] == Group::Ghost {
                continue;
            }
            let kr = at[&key([x[0] + shift, x[1] + shift, x[2]])];
            for c in 0..3 {
                e.md.sys.x[3 * idx[k] + c] += u[3 * k + c] - ur[3 * kr + c];
                let dv = v[3 * k + c] - vr[3 * kr + c];
                ke += 0.5 * e.md.sys.mass[idx[k]] * dv * dv * conv;
            }
        }
        e.md.forces(true);
        ke + e.md.pe - e.pe_ref
    }

    /// `steps` MD steps with the patch THK on the ghosts (or held ghosts); (energy left fraction, median
    /// THK seconds per step, median EAM force seconds per step).
    fn run(&mut self, steps: usize, mut thk: Option<PatchThk>) -> (f64, f64, f64) {
        let e0 = self.energy();
        let (bnd, gh) = (self.boundary.clone(), self.ghosts.clone());
        let x0 = self.x0.clone();
        let mut ub = vec![0.0; 3 * bnd.len()];
        let mut ug = vec![0.0; 3 * gh.len()];
        let mut gx = vec![0.0; 3 * gh.len()];
        let gather = |u: &[f64], ub: &mut [f64]| {
            for (j, &k) in bnd.iter().enumerate() {
                ub[3 * j..3 * j + 3].copy_from_slice(&u[3 * k..3 * k + 3]);
            }
        };
        if let Some(h) = thk.as_mut() {
            gather(&self.md.displacements_by_id(), &mut ub);
            h.push(&ub).unwrap();
        }
        let (mut ts, mut fs) = (vec![], vec![]);
        for _ in 0..steps {
            let p0 = self.md.timings.pair;
            let mut t = 0.0;
            self.md
                .step_with(false, |md| {
                    let Some(h) = thk.as_mut() else {
                        return Ok(());
                    };
                    let t0 = std::time::Instant::now();
                    gather(&md.displacements_by_id(), &mut ub);
                    h.push(&ub).unwrap();
                    h.ghost_into(&mut ug).unwrap();
                    for (j, &k) in gh.iter().enumerate() {
                        for c in 0..3 {
                            gx[3 * j + c] = x0[k][c] + ug[3 * j + c];
                        }
                    }
                    t = t0.elapsed().as_secs_f64();
                    md.set_ghost_positions(&gx, None)
                })
                .unwrap();
            ts.push(t);
            fs.push(self.md.timings.pair - p0);
        }
        let med = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        (self.energy() / e0, med(ts), med(fs))
    }
}

fn kernel(fc: &LayeredForceConstants, t_c: f64) -> ThkLayeredKernel {
    let rev = fc.reversed();
    let lat = LayeredLattice::from_blocks(
        rev.inertia,
        rev.components,
        rev.cells,
        rev.basis,
        &rev.blocks,
    )
    .unwrap();
    ThkLayeredKernel::numeric_split(&lat, DT, t_c).unwrap()
}

const W: usize = 12;
const J: usize = 4;
const STEPS: usize = 800; // 1.6 ps
/// Padding of the all-atom reference, cubic cells per side.
const PAD: usize = 16;

#[test]
fn fe_patch_thk_transmits_translations_and_absorbs() {
    let Some(eam) = eam() else { return };
    let fc = fc(&eam);
    let r = fc.range();
    let t0 = std::time::Instant::now();
    let k = kernel(&fc, 1.0);
    println!(
        "bottom kernel: R = {r}, {} × {} cells, K = {}, built in {:.1} s",
        k.cells[0],
        k.cells[1],
        k.lags() - 1,
        t0.elapsed().as_secs_f64()
    );
    let patch = Patch::new(&eam, W, r);
    let f_ref = patch.reference_force();
    println!(
        "patch: {} × {} cubic cells × {NZ} (z periodic): {} atoms, {} boundary, {} ghosts; max |f| at the reference {f_ref:.1e} eV/Å",
        W,
        W,
        patch.x0.len() - patch.ghosts.len(),
        patch.boundary.len(),
        patch.ghosts.len()
    );
    assert!(f_ref < 1e-9, "{f_ref}");
    let build = || {
        PatchThk::new(
            &k,
            &lattice(),
            J,
            &patch.sites(&patch.boundary),
            &patch.sites(&patch.ghosts),
        )
        .unwrap()
    };
    // A uniform translation held: every ghost follows it once the history is full.
    let mut h = build();
    println!(
        "face kernel period {} cells, {:.1} Mflop per MD step",
        h.period(),
        h.flops_per_step() as f64 * 1e-6
    );
    let u: Vec<f64> = (0..3 * h.n_boundary())
        .map(|i| [0.3, -0.7, 0.2][i % 3] * 1e-2)
        .collect();
    for _ in 0..k.lags() + 2 {
        h.push(&u).unwrap();
    }
    let mut g = vec![0.0; 3 * h.n_ghost()];
    h.ghost_into(&mut g).unwrap();
    let e = g
        .iter()
        .enumerate()
        .map(|(i, x)| (x - [0.3, -0.7, 0.2][i % 3] * 1e-2).abs())
        .fold(0.0, f64::max);
    println!("uniform translation 1e-2 Å: max |u_g − u_b| = {e:.2e} Å");
    assert!(e < 1e-10, "{e}");
    // The lock-step split: after a random history, the history term of the next step is what the ghosts
    // are when that step's boundary displacement is zero (E_0 · 0 = 0).
    let mut h = build();
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for _ in 0..40 {
        let u: Vec<f64> = (0..3 * h.n_boundary()).map(|_| 1e-3 * rnd()).collect();
        h.push(&u).unwrap();
    }
    let mut terms = vec![0.0; 3 * h.n_ghost()];
    h.history_terms_into(1, &mut terms).unwrap();
    h.push(&vec![0.0; 3 * h.n_boundary()]).unwrap();
    h.ghost_into(&mut g).unwrap();
    let scale = g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let d = g
        .iter()
        .zip(&terms)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    println!("history term against the ghosts of a zero step: {d:.1e} of {scale:.1e} Å");
    assert!(
        scale > 0.0 && d < 1e-12 * scale.max(1e-300) + 1e-18,
        "{d} {scale}"
    );

    // The all-atom reference: the patch inside a block PAD cubic cells wider on each side (its held frame
    // reflects nothing back into the patch within the run).
    let mut reference = Patch::new(&eam, W + 2 * PAD, r);
    reference.set_packet(None, 1e-3, 6.0, 16.0);
    reference.run(STEPS, None);
    let mut left = vec![];
    let mut spurious = vec![];
    for thk in [false, true] {
        let mut p = Patch::new(&eam, W, r);
        p.set_packet(None, 1e-3, 6.0, 16.0);
        let e0 = p.energy();
        let (l, ts, fs) = p.run(STEPS, thk.then(build));
        let sp = p.error_energy(&eam, &reference, PAD) / e0;
        println!(
            "radial packet, {}: after {:.1} ps energy left {l:.3e}, spurious energy (error field against the all-atom block) {sp:.3e}{}",
            if thk { "patch THK" } else { "held ghosts" },
            STEPS as f64 * DT,
            if thk {
                format!(" (per MD step: THK {:.2} ms, EAM forces {:.2} ms, ratio {:.1})", ts * 1e3, fs * 1e3, ts / fs)
            } else {
                String::new()
            }
        );
        left.push(l);
        spurious.push(sp);
    }
    let mut rl = Patch::new(&eam, W, r);
    println!(
        "all-atom block ({} atoms): energy left in the patch's region {:.3e}",
        reference.x0.len(),
        rl.error_energy(&eam, &reference, PAD) / {
            rl.set_packet(None, 1e-3, 6.0, 16.0);
            rl.energy()
        }
    );
    assert!(
        left[0] > 0.5 && spurious[0] > 0.5,
        "held ghosts keep the packet: {left:?} {spurious:?}"
    );
    assert!(spurious[1] < 3e-2, "patch THK: spurious {}", spurious[1]);
}

/// A table, not a test (module docs): spurious energy of the radial packet against the all-atom block and
/// the THK's cost per MD step over the EAM forces, against J, t_c and the taper.
#[allow(dead_code)]
pub fn patch_table() {
    let Some(eam) = eam() else { return };
    let fc = fc(&eam);
    let r = fc.range();
    let full = kernel(&fc, 1.0);
    let mut reference = Patch::new(&eam, W + 2 * PAD, r);
    reference.set_packet(None, 1e-3, 6.0, 16.0);
    reference.run(STEPS, None);
    println!("| J | t_c ps | taper | spurious energy | energy left | THK ms/step | EAM ms/step | ratio | Mflop/step |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (j, t_c, taper) in [
        (1, 1.0, Taper::Abrupt),
        (2, 1.0, Taper::Abrupt),
        (4, 1.0, Taper::Abrupt),
        (5, 1.0, Taper::Abrupt),
        (4, 0.5, Taper::Abrupt),
        (4, 0.25, Taper::Abrupt),
        (4, 1.0, Taper::Parzen),
    ] {
        let k = full.truncated(Some(t_c), None).unwrap().tapered(taper);
        let mut p = Patch::new(&eam, W, r);
        let h = PatchThk::new(
            &k,
            &lattice(),
            j,
            &p.sites(&p.boundary),
            &p.sites(&p.ghosts),
        )
        .unwrap();
        let mf = h.flops_per_step() as f64 * 1e-6;
        p.set_packet(None, 1e-3, 6.0, 16.0);
        let e0 = p.energy();
        let (l, ts, fs) = p.run(STEPS, Some(h));
        let sp = p.error_energy(&eam, &reference, PAD) / e0;
        println!(
            "| {j} | {t_c} | {taper:?} | {sp:.2e} | {l:.2e} | {:.2} | {:.2} | {:.1} | {mf:.0} |",
            ts * 1e3,
            fs * 1e3,
            ts / fs
        );
    }
}
