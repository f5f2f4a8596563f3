//! MD engines behind the md role's seam ([`crate::roles::md::MdEngine`]) and their builders: the chain's
//! bond engine (`atomistic::bonds` + velocity Verlet, harmonic/LJ/Morse nearest-neighbour bonds) and
//! `atomistic::Md` (neighbour lists, `lj/cut`) for the hex lattice. Each builder also lays the atoms out
//! ([`Layout`]): the real atoms, the boundary atoms next to Γ_md and the ghosts beyond it.

use super::region::{chain_packet, Hex};
use crate::roles::md::{AtomEnergies, GhostHook, GhostUpdate, Layout, MdEngine, Snapshot};
use crate::roles::PResult;
use crate::scene::{Lattice, Scene, SceneError};
use atomistic::bonds::{BondList, Evaluate, Forces};
use atomistic::integrate::{kinetic_energy, VelocityVerlet};
use atomistic::potential::{Harmonic, LennardJones, Morse, PairPotential, PairStyle};
use atomistic::system::ChainSpec;
use atomistic::{Group, LjCut, ManyBody, Md, SimBox, System, Units};
use bridge::thermal::KB_LJ;
use schemas::MdEnergy;

/// Heat capacity of the classical 2D lattice: 2 k_B per atom (kinetic + potential, two dofs), energy per
/// temperature.
pub const HEAT_CAPACITY_PER_ATOM: f64 = 2.0 * KB_LJ;

fn atomistic_units(s: &Scene) -> Units {
    match s.units {
        crate::scene::UnitsKey::Lj => Units::Lj,
        crate::scene::UnitsKey::Metal => Units::Metal,
    }
}

/// The engine and layout of a scene's `[md]`.
pub fn build(s: &Scene) -> Result<(Box<dyn MdEngine>, Layout), SceneError> {
    let slab = match s.lattice()? {
        Lattice::Slab => Some(super::slab::Slab::new(s)?),
        _ => None,
    };
    build_with(s, slab.as_ref())
}

/// [`build`] with the metal's slab already built (`Slab::new`: its force constants take seconds; the md
/// role needs it again for the closed patch's near field). `slab` is required for a bcc/fcc scene.
pub fn build_with(
    s: &Scene,
    slab: Option<&super::slab::Slab>,
) -> Result<(Box<dyn MdEngine>, Layout), SceneError> {
    let lattice = s.lattice()?;
    let slab =
        || slab.ok_or_else(|| SceneError("md: a bcc/fcc scene's engine needs its slab".into()));
    match lattice {
        Lattice::Chain => {
            let (e, l) = ChainEngine::new(s)?;
            Ok((Box::new(e), l))
        }
        Lattice::Hex | Lattice::Slab if s.md().engine == "lammps" => {
            let slab = if lattice == Lattice::Slab {
                Some(slab()?)
            } else {
                None
            };
            let (e, l) = super::lammps::LammpsEngine::new_with(s, slab)?;
            Ok((Box::new(e), l))
        }
        Lattice::Hex => {
            let (e, l) = HexEngine::new(s)?;
            Ok((Box::new(e), l))
        }
        Lattice::Slab => {
            let (e, l) = super::slab::SlabEngine::with_slab(s, slab()?)?;
            Ok((Box::new(e), l))
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// chain

/// The chain's nearest-neighbour pair potential (`md.potential`).
pub fn chain_potential(s: &Scene) -> Result<PairStyle, SceneError> {
    let p = &s.md().potential;
    let e = |e: atomistic::AtomisticError| SceneError(format!("key `md.potential`: {e}"));
    Ok(match p.style.as_str() {
        "harmonic" => PairStyle::Harmonic(Harmonic::new(p.k, p.r0).map_err(e)?),
        "lj" => PairStyle::LennardJones(LennardJones::new(p.epsilon, p.sigma).map_err(e)?),
        "morse" => PairStyle::Morse(Morse::new(p.d0, p.alpha, p.r0).map_err(e)?),
        other => {
            return Err(SceneError(format!(
                "key `md.potential.style` = {other:?}: the chain takes \"harmonic\", \"lj\" or \"morse\""
            )))
        }
    })
}

/// Linearised nearest-neighbour force constant φ''(a) of the chain, energy/length².
pub fn chain_linear_k(s: &Scene) -> Result<f64, SceneError> {
    Ok(chain_potential(s)?.curvature(s.lattice_constant()))
}

/// The chain of Ω_md (coupled) or of the whole body: System + bond list + velocity Verlet.
pub struct ChainEngine {
    units: Units,
    sys: System,
    bonds: BondList<PairStyle>,
    forces: Forces,
    vv: VelocityVerlet,
    /// Atom indices of the real atoms (contiguous).
    real: std::ops::Range<usize>,
    ghost: Vec<usize>,
    boundary: Vec<usize>,
    /// φ(a): energy of one bond of the perfect lattice, energy.
    phi_a: f64,
    /// Scratch of `step`: the boundary positions and the hook's ghost update.
    xb: Vec<f64>,
    upd: GhostUpdate,
}

impl ChainEngine {
    /// The chain of the scene with the packet as initial displacement; ghosts at both ends unless
    /// `boundary.type = "free"` (an all-atom chain keeps them, held).
    pub fn new(s: &Scene) -> Result<(ChainEngine, Layout), SceneError> {
        let md = s.md();
        let a = s.lattice_constant();
        let ng = if s.coupled() && s.boundary.kind == "free" {
            0
        } else {
            1
        };
        let e = |x: atomistic::AtomisticError| SceneError(format!("key `md`: {x}"));
        let mut sys = System::chain_1d(&ChainSpec {
            i_min: md.first,
            i_max: md.last,
            a,
            mass: md.lattice.mass,
            ghosts_left: ng,
            ghosts_right: ng,
        })
        .map_err(e)?;
        let n_real = (md.last - md.first + 1) as usize;
        let real = ng..ng + n_real;
        for i in real.clone() {
            let u = chain_packet(s, sys.x0[i]);
            sys.x[i] = sys.x0[i] + u;
        }
        let (ghost, boundary) = if ng == 1 {
            (vec![0, n_real + 1], vec![1, n_real])
        } else {
            (vec![], vec![])
        };
        let pot = chain_potential(s)?;
        let bonds = BondList::nearest_neighbour_chain(&sys, pot).map_err(e)?;
        let mut forces = Forces::new(&sys);
        let units = atomistic_units(s);
        let vv = VelocityVerlet::new(s.md_dt(), units).map_err(e)?;
        vv.init_forces(&mut sys, &bonds, Evaluate::ForcesAndEnergy, &mut forces)
            .map_err(e)?;
        let flat = |f: &dyn Fn(usize) -> f64| real.clone().map(f).collect::<Vec<f64>>();
        let layout = Layout {
            dim: 1,
            a,
            ids: real.clone().map(|i| sys.id[i]).collect(),
            x0: flat(&|i| sys.x0[i]),
            masses: flat(&|i| sys.mass[i]),
            boundary: boundary.iter().map(|&b| (b - real.start) as u32).collect(),
            b_sites: boundary.iter().map(|&b| sys.x0[b]).collect(),
            g_sites: ghost.iter().map(|&g| sys.x0[g]).collect(),
            period: vec![0.0],
            linear_k: pot.curvature(a),
        };
        Ok((
            ChainEngine {
                units,
                sys,
                bonds,
                forces,
                vv,
                real,
                ghost,
                boundary,
                phi_a: pot.energy_force(a).0,
                xb: vec![],
                upd: GhostUpdate::default(),
            },
            layout,
        ))
    }

    /// One MD step (sub-step `s`), calling the hook after the drift.
    fn step(&mut self, s: usize, energy: bool, hook: &mut GhostHook) -> PResult<()> {
        let eval = if energy {
            Evaluate::ForcesAndEnergy
        } else {
            Evaluate::Forces
        };
        let (ghost, boundary) = (&self.ghost, &self.boundary);
        let mut failure: Option<String> = None;
        let (xb, upd) = (&mut self.xb, &mut self.upd);
        xb.resize(boundary.len(), 0.0);
        self.vv
            .step(
                &mut self.sys,
                &self.bonds,
                &mut self.forces,
                eval,
                s,
                |_, sys| {
                    for (x, &b) in xb.iter_mut().zip(boundary) {
                        *x = sys.x[b];
                    }
                    if let Err(e) = hook(s, xb, upd) {
                        failure = Some(e);
                        return;
                    }
                    if upd.set {
                        for (i, &g) in ghost.iter().enumerate() {
                            let u_g = if upd.has_fine {
                                upd.coarse[i] + upd.fine[i]
                            } else {
                                upd.coarse[i]
                            };
                            sys.x[g] = sys.x0[g] + u_g;
                        }
                    }
                },
            )
            .map_err(|e| e.to_string())?;
        match failure {
            Some(f) => Err(f.into()),
            None => Ok(()),
        }
    }
    fn flat(&self, f: impl Fn(usize) -> f64) -> Vec<f64> {
        self.real.clone().map(f).collect()
    }
}

impl MdEngine for ChainEngine {
    fn dt(&self) -> f64 {
        self.vv.dt
    }
    fn keeps_snapshots(&self) -> bool {
        true
    }
    fn save(&self) -> PResult<Vec<u8>> {
        schemas::to_bytes(&(&self.sys, &self.forces)).map_err(|e| e.into())
    }
    fn restore(&mut self, state: &[u8]) -> PResult<()> {
        let (sys, forces): (System, Forces) = schemas::from_bytes(state)
            .map_err(|e| format!("snapshot: the chain's state is malformed: {e}"))?;
        sys.validate().map_err(|e| format!("snapshot: {e}"))?;
        if sys.n_atoms() != self.sys.n_atoms()
            || sys.id != self.sys.id
            || sys.group != self.sys.group
            || forces.all.len() != self.forces.all.len()
            || forces.interior.len() != self.forces.interior.len()
        {
            return Err("snapshot: the chain's state is of another chain".into());
        }
        self.sys = sys;
        self.forces = forces;
        Ok(())
    }
    fn steps(&mut self, n: usize, hook: &mut GhostHook) -> PResult<()> {
        for s in 1..=n {
            self.step(s, s == n, hook)?;
        }
        Ok(())
    }
    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.flat(|i| self.sys.x[i] - self.sys.x0[i]),
            self.flat(|i| self.sys.v[i]),
        )
    }
    fn set_velocities(&mut self, v: &[f64]) -> PResult<()> {
        for (k, i) in self.real.clone().enumerate() {
            self.sys.v[i] = v[k];
        }
        Ok(())
    }
    /// Potential energies are measured from the perfect lattice at rest (φ(a) per bond subtracted), so
    /// that an anharmonic chain's binding energy does not swamp the wave.
    fn snapshot(&self) -> Snapshot {
        let (u, v) = self.state();
        let n_interior = (self.real.len() - 1) as f64;
        let n_boundary = self.ghost.len() as f64;
        Snapshot {
            u,
            v,
            f_interior: self.flat(|i| self.forces.interior[i]),
            accel_max: self
                .real
                .clone()
                .map(|i| {
                    (self.forces.all[i] / self.sys.mass[i] * self.units.force_to_accel()).abs()
                })
                .fold(0.0, f64::max),
            energy: MdEnergy {
                kinetic: kinetic_energy(&self.sys, self.units),
                potential_interior: self.forces.pe_interior - n_interior * self.phi_a,
                potential_boundary: self.forces.pe_boundary - n_boundary * self.phi_a,
            },
        }
    }
    /// Half of each bond's φ to each of its atoms; the reference is φ(a) per bond.
    fn energy_per_atom(&self) -> Option<AtomEnergies> {
        let e = self.bonds.energy_per_atom(&self.sys);
        Some(AtomEnergies {
            pe: self.flat(|i| e[i]),
            ghosts: self.ghost.iter().map(|&g| e[g]).sum(),
            reference: self.bonds.len() as f64 * self.phi_a,
        })
    }
}

// ---------------------------------------------------------------------------------------------------
// hex

/// The lattice points (i, r) of the hex Ω_md and their groups: the strip (rows −1..=rows, ghosts at the
/// ends) or the patch (its atoms and the ring of ghosts around it), or in an all-atom run the padded
/// region with a held outer ring.
pub fn hex_layout(h: &Hex, alone: bool) -> Vec<(i64, i64, Group)> {
    let rows = h.rows as i64;
    let p = if alone { h.pad_rows() as i64 } else { 0 };
    let mut pts = vec![];
    if h.is_patch() {
        let c = h.columns as i64;
        if alone {
            for r in -p - 1..=rows + p {
                for i in -p - 1..=c + p {
                    let ring = r == -p - 1 || r == rows + p || i == -p - 1 || i == c + p;
                    pts.push((i, r, if ring { Group::Ghost } else { Group::Real }));
                }
            }
        } else {
            for r in 0..rows {
                for i in 0..c {
                    let (_, edge) = h.in_patch(i, r);
                    pts.push((i, r, if edge { Group::Boundary } else { Group::Real }));
                }
            }
            // Ghosts: every outside site within a bond of an atom (NN bonds (±1, 0), (0, ±1), (−1, 1),
            // (1, −1) in the sheared labelling).
            for i in 0..=c {
                pts.push((i, -1, Group::Ghost));
            }
            for i in -1..c {
                pts.push((i, rows, Group::Ghost));
            }
            for r in 0..rows {
                pts.push((-1, r, Group::Ghost));
                pts.push((c, r, Group::Ghost));
            }
        }
    } else {
        let m = h.atoms_per_row as i64;
        let (r_lo, r_hi) = (-p - 1, rows + p);
        for r in r_lo..=r_hi {
            let g = if r == r_lo || r == r_hi {
                Group::Ghost
            } else if !alone && (r == 0 || r == rows - 1) {
                Group::Boundary
            } else {
                Group::Real
            };
            for i in 0..m {
                pts.push((i, r, g));
            }
        }
    }
    pts
}

fn lj_pair_force(eps: f64, sigma: f64, d: [f64; 2]) -> [f64; 2] {
    let r2 = d[0] * d[0] + d[1] * d[1];
    let s6 = (sigma * sigma / r2).powi(3);
    // f on the first atom of d = x_1 − x_2: 24ε(2s¹² − s⁶)/r² · d.
    let f = 24.0 * eps * (2.0 * s6 * s6 - s6) / r2;
    [f * d[0], f * d[1]]
}

/// The hex Ω_md on `atomistic::Md` (`lj/cut`, neighbour lists, threads).
pub struct HexEngine {
    md: Md,
    period: f64,
    alone: bool,
    masses: Vec<f64>,
    g_sites: Vec<f64>,
    /// Scratch of `step`: the ghost positions and the hook's ghost update.
    gx: Vec<f64>,
    upd: GhostUpdate,
    pe_ref: f64,
    eps: f64,
    sigma: f64,
    rc: f64,
    skin: f64,
}

impl HexEngine {
    /// The strip or patch of the scene with the packet (and strain) as initial displacement.
    pub fn new(s: &Scene) -> Result<(HexEngine, Layout), SceneError> {
        let h = Hex::new(s);
        let md_keys = s.md();
        let alone = !s.coupled();
        let pts = hex_layout(&h, alone);
        let periodic = !h.is_patch();
        let (mut x0, mut x, mut group, mut ids) = (vec![], vec![], vec![], vec![]);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &(i, r, g) in &pts {
            let site = h.site(i, r);
            let e = h.strained(site);
            let p = h.packet(i, r);
            x0.extend_from_slice(&site);
            let xx = site[0] + e[0] + p[0];
            x.extend_from_slice(&[
                if periodic {
                    xx.rem_euclid(h.period())
                } else {
                    xx
                },
                site[1] + e[1] + p[1],
            ]);
            for d in 0..2 {
                lo[d] = lo[d].min(site[d]);
                hi[d] = hi[d].max(site[d]);
            }
            group.push(g);
            ids.push(h.atom_id(i, r));
        }
        let n = group.len();
        let e = |x: atomistic::AtomisticError| SceneError(format!("key `md`: {x}"));
        let bx = if periodic {
            SimBox::new(
                2,
                [0.0, lo[1] - 2.0, -0.5],
                [h.period(), hi[1] + 2.0, 0.5],
                [true, false, true],
            )
        } else {
            SimBox::new(
                2,
                [lo[0] - 2.0, lo[1] - 2.0, -0.5],
                [hi[0] + 2.0, hi[1] + 2.0, 0.5],
                [false, false, true],
            )
        }
        .map_err(e)?;
        let pot = || -> Result<ManyBody, SceneError> {
            Ok(ManyBody::LjCut(
                LjCut::new(1, h.epsilon, h.sigma, h.cutoff, false).map_err(e)?,
            ))
        };
        let units = atomistic_units(s);
        // Energy of the perfect lattice (the zero of the potential energies reported).
        let reference = System::new(
            2,
            x0.clone(),
            vec![h.mass; n],
            vec![Group::Real; n],
            ids.clone(),
        )
        .map_err(e)?;
        let mut md_ref =
            Md::new(reference, bx, units, pot()?, md_keys.skin, s.md_dt(), 1).map_err(e)?;
        md_ref.forces(true);
        let pe_ref = md_ref.pe;
        let mut sys = System::new(2, x0, vec![h.mass; n], group.clone(), ids).map_err(e)?;
        sys.x = x;
        if md_keys.temperature > 0.0 {
            // Velocities at 2T (equipartition with the potential energy brings the lattice near T), drawn
            // over the integrated atoms only.
            let real: Vec<usize> = (0..n).filter(|&i| group[i] != Group::Ghost).collect();
            let mut sub = System::new(
                2,
                real.iter()
                    .flat_map(|&i| [sys.x0[2 * i], sys.x0[2 * i + 1]])
                    .collect(),
                vec![h.mass; real.len()],
                vec![Group::Real; real.len()],
                real.iter().map(|&i| sys.id[i]).collect(),
            )
            .map_err(e)?;
            atomistic::create_velocities(&mut sub, units, 2.0 * md_keys.temperature, md_keys.seed);
            for (k, &i) in real.iter().enumerate() {
                sys.v[2 * i] = sub.v[2 * k];
                sys.v[2 * i + 1] = sub.v[2 * k + 1];
            }
        }
        let md = Md::new(
            sys,
            bx,
            units,
            pot()?,
            md_keys.skin,
            s.md_dt(),
            s.worker_threads(),
        )
        .map_err(e)?;
        let groups = md.groups_by_id();
        let all_ids = md.ids();
        let mut real_ids = vec![];
        let mut x0r = vec![];
        let x0_all: Vec<f64> = {
            let pos = md.positions_by_id();
            let u = md.displacements_by_id();
            pos.iter().zip(&u).map(|(p, u)| p - u).collect()
        };
        let mut boundary = vec![];
        for (k, g) in groups.iter().enumerate() {
            if *g == Group::Ghost {
                continue;
            }
            if *g == Group::Boundary {
                boundary.push(real_ids.len() as u32);
            }
            real_ids.push(all_ids[k]);
            x0r.extend_from_slice(&x0_all[2 * k..2 * k + 2]);
        }
        let (b_sites, g_sites) = if alone {
            (vec![], vec![])
        } else {
            let sorted = |want: Group| {
                let mut v: Vec<(i64, [f64; 2])> = pts
                    .iter()
                    .filter(|p| p.2 == want)
                    .map(|&(i, r, _)| (h.atom_id(i, r), h.site(i, r)))
                    .collect();
                v.sort_by_key(|p| p.0);
                v.into_iter().flat_map(|p| p.1).collect::<Vec<f64>>()
            };
            (sorted(Group::Boundary), sorted(Group::Ghost))
        };
        let nr = real_ids.len();
        let period = if periodic { h.period() } else { 0.0 };
        let layout = Layout {
            dim: 2,
            a: h.a,
            ids: real_ids,
            x0: x0r,
            masses: vec![h.mass; nr],
            boundary,
            b_sites,
            g_sites: g_sites.clone(),
            period: vec![period, 0.0],
            linear_k: 0.0,
        };
        Ok((
            HexEngine {
                md,
                period,
                alone,
                masses: vec![h.mass; nr],
                gx: vec![0.0; g_sites.len()],
                g_sites,
                upd: GhostUpdate::default(),
                pe_ref,
                eps: h.epsilon,
                sigma: h.sigma,
                rc: h.cutoff,
                skin: md_keys.skin,
            },
            layout,
        ))
    }

    /// Median wall time of one force computation over `repeats` evaluations, seconds (for `atp bench
    /// thk2d`: the cost the THK is compared with).
    pub fn force_seconds(&mut self, repeats: usize) -> f64 {
        let mut t: Vec<f64> = (0..repeats.max(1))
            .map(|_| {
                let t0 = std::time::Instant::now();
                self.md.forces(false);
                t0.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    }

    /// One MD step (sub-step `s`), calling the hook after the drift.
    fn step(&mut self, s: usize, energy: bool, hook: &mut GhostHook) -> PResult<()> {
        let (g_sites, gx, upd) = (&self.g_sites, &mut self.gx, &mut self.upd);
        let result = self.md.step_with(energy, |md| {
            let (xb, _) = md.state_in_group(Group::Boundary);
            hook(s, &xb, upd).map_err(atomistic::AtomisticError::Unsupported)?;
            if !upd.set {
                return Ok(());
            }
            for ((o, s0), c) in gx.iter_mut().zip(g_sites).zip(&upd.coarse) {
                *o = s0 + c;
            }
            if upd.has_fine {
                for (o, f) in gx.iter_mut().zip(&upd.fine) {
                    *o += f;
                }
            }
            md.set_ghost_positions(gx, None)
        });
        result.map_err(|e| e.to_string().into())
    }
    /// Total forces on the real atoms and the real–real part, ascending id, force.
    fn real_forces(&self) -> (Vec<f64>, Vec<f64>) {
        split_forces(
            &self.md.groups_by_id(),
            &self.md.forces_by_id(),
            &self.md.positions_by_id(),
            self.period,
            self.alone,
            [self.eps, self.sigma, self.rc],
        )
    }

    /// Ids of the atoms of group `g`, ascending.
    fn ids_of(&self, g: Group) -> Vec<i64> {
        self.md
            .ids()
            .into_iter()
            .zip(self.md.groups_by_id())
            .filter(|(_, x)| *x == g)
            .map(|(i, _)| i)
            .collect()
    }

    /// What a LAMMPS instance needs to hold the same atoms: ids, groups, unwrapped positions and
    /// velocities (ascending id, 2 per atom), reference sites, the box, the mass, the LJ parameters.
    pub fn atoms(&self) -> EngineAtoms {
        let pos = self.md.positions_by_id();
        let u = self.md.displacements_by_id();
        EngineAtoms {
            dim: 2,
            pair: AtomsPair::Lj([self.eps, self.sigma, self.rc]),
            ids: self.md.ids(),
            groups: self.md.groups_by_id(),
            x0: pos.iter().zip(&u).map(|(p, u)| p - u).collect(),
            x: pos,
            v: self.md.velocities_by_id(),
            lo: self.md.simbox.lo,
            hi: self.md.simbox.hi,
            periodic: self.md.simbox.periodic,
            mass: self.masses.first().copied().unwrap_or(1.0),
            skin: self.skin,
            dt: self.md.dt,
            alone: self.alone,
            period: self.period,
            g_sites: self.g_sites.clone(),
            boundary_ids: self.ids_of(Group::Boundary),
            ghost_ids: self.ids_of(Group::Ghost),
        }
    }
}

/// The potential of [`EngineAtoms`], as LAMMPS names it.
#[derive(Debug, Clone)]
pub enum AtomsPair {
    /// `lj/cut`: ε (energy), σ (length), cutoff (length).
    Lj([f64; 3]),
    /// `eam/fs` or `eam/alloy` (`style`) from `file`, one element.
    Eam {
        style: String,
        file: std::path::PathBuf,
        element: String,
    },
}

/// Ω_md's atoms as our engine builds them — the hex strip or patch ([`HexEngine`]), the metal slab or
/// patch ([`super::slab::SlabEngine`]) — for another engine to start from the same state.
#[derive(Debug, Clone)]
pub struct EngineAtoms {
    /// Components per atom (2: hex; 3: the metal).
    pub dim: usize,
    /// The potential.
    pub pair: AtomsPair,
    /// Every atom's id (ghosts too), ascending.
    pub ids: Vec<i64>,
    /// Their groups.
    pub groups: Vec<Group>,
    /// Reference sites, `dim` per atom, length.
    pub x0: Vec<f64>,
    /// Unwrapped positions, `dim` per atom, length.
    pub x: Vec<f64>,
    /// Velocities, `dim` per atom, length/time.
    pub v: Vec<f64>,
    /// Box corners, length.
    pub lo: [f64; 3],
    /// Box corners, length.
    pub hi: [f64; 3],
    /// Periodic axes.
    pub periodic: [bool; 3],
    /// Atom mass, mass.
    pub mass: f64,
    /// Verlet skin, length.
    pub skin: f64,
    /// MD step, time.
    pub dt: f64,
    /// All-atom run.
    pub alone: bool,
    /// Period along x (0 = none), length.
    pub period: f64,
    /// Ghost reference sites in layout order, flat, length.
    pub g_sites: Vec<f64>,
    /// Ids of the boundary atoms and of the ghosts in layout order (the md role's hook and ghost update).
    pub boundary_ids: Vec<i64>,
    pub ghost_ids: Vec<i64>,
}

impl EngineAtoms {
    /// LJ ε, σ, cutoff, if the potential is `lj/cut`.
    pub fn lj(&self) -> Option<[f64; 3]> {
        match self.pair {
            AtomsPair::Lj(p) => Some(p),
            AtomsPair::Eam { .. } => None,
        }
    }
}

/// Total forces on the real atoms and their real–real part: the total minus the LJ pair forces from the
/// ghosts (boundary atoms; every atom in an all-atom run, where the held ring plays the ghosts), ascending
/// id. `groups`, `f_all` (force) and `x_all` (unwrapped, length) over all atoms, 2 per atom; `period`
/// along x (0 = none); `lj` = [ε, σ, cutoff].
pub fn split_forces(
    groups: &[Group],
    f_all: &[f64],
    x_all: &[f64],
    period: f64,
    alone: bool,
    lj: [f64; 3],
) -> (Vec<f64>, Vec<f64>) {
    let ghosts: Vec<usize> = (0..groups.len())
        .filter(|&k| groups[k] == Group::Ghost)
        .collect();
    let (mut total, mut interior) = (vec![], vec![]);
    let (l, rc2) = (period, lj[2] * lj[2]);
    for (k, g) in groups.iter().enumerate() {
        if *g == Group::Ghost {
            continue;
        }
        let f = [f_all[2 * k], f_all[2 * k + 1]];
        total.extend_from_slice(&f);
        let mut fi = f;
        if *g == Group::Boundary || alone {
            for &q in &ghosts {
                let mut d = [
                    x_all[2 * k] - x_all[2 * q],
                    x_all[2 * k + 1] - x_all[2 * q + 1],
                ];
                if l > 0.0 {
                    d[0] -= l * (d[0] / l).round();
                }
                if d[0] * d[0] + d[1] * d[1] < rc2 {
                    let p = lj_pair_force(lj[0], lj[1], d);
                    fi[0] -= p[0];
                    fi[1] -= p[1];
                }
            }
        }
        interior.extend_from_slice(&fi);
    }
    (total, interior)
}

impl MdEngine for HexEngine {
    fn dt(&self) -> f64 {
        self.md.dt
    }
    fn keeps_snapshots(&self) -> bool {
        true
    }
    fn save(&self) -> PResult<Vec<u8>> {
        schemas::to_bytes(&self.md.state()).map_err(|e| e.into())
    }
    fn restore(&mut self, state: &[u8]) -> PResult<()> {
        let s: atomistic::MdState = schemas::from_bytes(state)
            .map_err(|e| format!("snapshot: the MD state is malformed: {e}"))?;
        self.md
            .restore(s)
            .map_err(|e| format!("snapshot: {e}").into())
    }
    fn steps(&mut self, n: usize, hook: &mut GhostHook) -> PResult<()> {
        for s in 1..=n {
            self.step(s, s == n, hook)?;
        }
        Ok(())
    }
    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        let groups = self.md.groups_by_id();
        let (u_all, v_all) = (self.md.displacements_by_id(), self.md.velocities_by_id());
        let (mut u, mut v) = (vec![], vec![]);
        for (k, g) in groups.iter().enumerate() {
            if *g == Group::Ghost {
                continue;
            }
            u.extend_from_slice(&u_all[2 * k..2 * k + 2]);
            v.extend_from_slice(&v_all[2 * k..2 * k + 2]);
        }
        (u, v)
    }
    fn set_velocities(&mut self, v: &[f64]) -> PResult<()> {
        // Ascending id → internal index.
        let groups = self.md.groups_by_id();
        let by_id = self.md.index_by_id().to_vec();
        let mut k = 0;
        for (j, g) in groups.iter().enumerate() {
            if *g == Group::Ghost {
                continue;
            }
            let i = by_id[j];
            self.md.sys.v[2 * i] = v[2 * k];
            self.md.sys.v[2 * i + 1] = v[2 * k + 1];
            k += 1;
        }
        Ok(())
    }
    fn snapshot(&self) -> Snapshot {
        let (u, v) = self.state();
        let (total, f_interior) = self.real_forces();
        let accel_max = total
            .chunks_exact(2)
            .zip(&self.masses)
            .map(|(f, m)| (f[0] * f[0] + f[1] * f[1]).sqrt() / m)
            .fold(0.0, f64::max);
        let kinetic = 0.5
            * v.chunks_exact(2)
                .zip(&self.masses)
                .map(|(v, m)| m * (v[0] * v[0] + v[1] * v[1]))
                .sum::<f64>();
        Snapshot {
            u,
            v,
            f_interior,
            accel_max,
            energy: MdEnergy {
                kinetic,
                potential_interior: self.md.pe - self.pe_ref,
                potential_boundary: 0.0,
            },
        }
    }
    fn energy_per_atom(&self) -> Option<AtomEnergies> {
        let e = self.md.energy_per_atom();
        let (mut pe, mut ghosts) = (vec![], 0.0);
        for (&i, g) in self.md.index_by_id().iter().zip(self.md.groups_by_id()) {
            if g == Group::Ghost {
                ghosts += e[i];
            } else {
                pe.push(e[i]);
            }
        }
        Some(AtomEnergies {
            pe,
            ghosts,
            reference: self.pe_ref,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// The interior force is defined as the force on the real atoms with the ghosts removed; for a pair
    /// potential `split_forces` computes it as the total minus the pair forces from the ghosts. Checked
    /// against that definition directly: an `Md` of the real atoms alone, at the same positions, in the
    /// same box (a strained strip, and a patch after its packet has reached the edges, so that the ghost
    /// pairs carry forces).
    #[test]
    fn interior_force_is_the_force_with_the_ghosts_removed() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        for (name, sets) in [
            (
                "scenes/lattice2d.toml",
                vec!["strain.gradient=[0.0, 0.01, 0.0, 0.006]"],
            ),
            // The patch takes no strain: its packet (amplitude ×10) reaches the edge atoms first.
            ("scenes/lattice2d-patch.toml", vec!["packet.amplitude=0.01"]),
        ] {
            let sets: Vec<String> = sets.into_iter().map(String::from).collect();
            let s = crate::scene::load(&root.join(name), &sets).expect("scene");
            let (mut e, _) = HexEngine::new(&s).expect("engine");
            let mut held = |_s: usize, _x: &[f64], g: &mut GhostUpdate| -> Result<(), String> {
                g.set = false;
                Ok(())
            };
            for _ in 0..20 {
                e.steps(5, &mut held).expect("steps");
            }
            let snap = e.snapshot();
            let a = e.atoms();
            let real: Vec<usize> = (0..a.groups.len())
                .filter(|&k| a.groups[k] != Group::Ghost)
                .collect();
            let x: Vec<f64> = real
                .iter()
                .flat_map(|&k| [a.x[2 * k], a.x[2 * k + 1]])
                .collect();
            let ids: Vec<i64> = real.iter().map(|&k| a.ids[k]).collect();
            let n = real.len();
            let mut sys =
                System::new(2, x.clone(), vec![a.mass; n], vec![Group::Real; n], ids).unwrap();
            sys.x = x;
            let bx = SimBox::new(2, a.lo, a.hi, a.periodic).unwrap();
            let lj = a.lj().unwrap();
            let pot = ManyBody::LjCut(LjCut::new(1, lj[0], lj[1], lj[2], false).unwrap());
            let mut alone = Md::new(sys, bx, Units::Lj, pot, a.skin, a.dt, 1).unwrap();
            alone.forces(false);
            let f = alone.forces_by_id();
            let scale = f.iter().map(|v| v.abs()).fold(0.0, f64::max);
            let ghost_part = snap
                .f_interior
                .iter()
                .zip(&e.real_forces().0)
                .map(|(i, t)| (i - t).abs())
                .fold(0.0, f64::max);
            let d = f
                .iter()
                .zip(&snap.f_interior)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                ghost_part > 1e3 * d && d <= 1e-12 * scale.max(1.0),
                "{name}: interior vs ghosts-removed force differ by {d:.2e} (force scale {scale:.2e}, ghost part {ghost_part:.2e})"
            );
        }
    }
}
