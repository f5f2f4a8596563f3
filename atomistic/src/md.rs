//! The many-body MD engine: a periodic [`SimBox`], a [`ManyBody`] potential over a
//! [`NeighborList`], velocity Verlet (NVE) for the whole system, and thermo output in LAMMPS's
//! conventions ([`Thermo`]).
//!
//! One step (LAMMPS `fix nve` + `Verlet::run`): `v += ½dt·f/m·ftm2v`, `x += dt·v`; rebuild the
//! list if an atom moved more than half the skin; forces; `v += ½dt·f/m·ftm2v`.
//!
//! # Groups, ghosts, external forces (coupling)
//!
//! Every atom has a [`Group`] (`sys.group`). `Real` and `Boundary` atoms are integrated;
//! `Ghost` atoms are not: their positions (and velocities) are prescribed by the caller in
//! [`Md::step_with`]'s hook, after the drift and before the neighbour check, so a ghost that
//! moved more than half the skin since the last build triggers a rebuild like any atom. Forces
//! on ghosts are computed (`sys.f`) but never applied. Per-atom external forces
//! ([`Md::set_external_forces`], force units: ε/σ in `lj`, eV/Å in `metal`) are added to the
//! interatomic force before each kick.
//!
//! Atoms are reordered (sorted by cell) at every list build, so every per-atom array the
//! caller passes in or gets out is in **ascending-id order** ([`Md::index_by_id`]); the ghost
//! arrays are in ascending-id order of the ghosts ([`Md::ghost_ids`]). Positions passed in or
//! out are unwrapped (`x + image·L`, the frame of the initial positions).
//!
//! With all atoms `Real` and no external force the step is the LAMMPS path unchanged: the
//! group tests live in the integrator only (never in the pair loops) and are skipped when there
//! is no ghost.

use std::time::Instant;

use serde::Serialize;

use crate::eam::{Eam, PairCache};
use crate::lj_cut::LjCut;
use crate::neighbor::{slab_phases, NeighborList};
use crate::par::Exec;
use crate::simbox::SimBox;
use crate::system::{Group, System};
use crate::units::Units;
use crate::Result;

/// A potential for the neighbour-list engine.
#[derive(Debug, Clone)]
pub enum ManyBody {
    /// `lj/cut`.
    LjCut(LjCut),
    /// `eam`, `eam/alloy`, `eam/fs`.
    Eam(Eam),
}

impl ManyBody {
    /// Interaction cutoff (length).
    pub fn cutoff(&self) -> f64 {
        match self {
            ManyBody::LjCut(p) => p.cutoff,
            ManyBody::Eam(p) => p.cutoff,
        }
    }
}

/// One thermo line, LAMMPS `thermo_style custom step temp pe ke etotal press` (pe, ke, etotal
/// divided by N in `lj` units, as LAMMPS's default `thermo_modify norm yes` there).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Thermo {
    /// Step number.
    pub step: u64,
    /// Temperature `2 KE / (dof k_B)`, dof = dim·N − dim (temperature).
    pub temp: f64,
    /// Potential energy (energy, per atom in `lj`).
    pub pe: f64,
    /// Kinetic energy (energy, per atom in `lj`).
    pub ke: f64,
    /// pe + ke.
    pub etotal: f64,
    /// Pressure `(dof k_B T + W) / (dim V) · nktv2p` with the pair virial `W = Σ r·f`
    /// (pressure).
    pub press: f64,
}

/// Wall time per phase of the step (seconds).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Force evaluation.
    pub pair: f64,
    /// Neighbour checks and builds.
    pub neigh: f64,
    /// Integration.
    pub integrate: f64,
}

/// The engine state: atoms, box, potential, list, scratch.
#[derive(Debug)]
pub struct Md {
    /// Atoms (reordered by cell at every list build; use `id` to identify them).
    pub sys: System,
    /// The box.
    pub simbox: SimBox,
    /// Units.
    pub units: Units,
    /// Potential.
    pub pot: ManyBody,
    /// Neighbour list.
    pub list: NeighborList,
    /// Time step (time), > 0.
    pub dt: f64,
    /// Steps done.
    pub step: u64,
    /// Potential energy at the last energy evaluation (energy, total).
    pub pe: f64,
    /// Pair virial `Σ r·f` at the last energy evaluation (energy).
    pub virial: f64,
    /// Time spent per phase.
    pub timings: Timings,
    /// LAMMPS `neigh_modify every N delay D check yes|no` (default `every 1 delay 0 check
    /// yes`: rebuild as soon as an atom moved more than half the skin).
    pub neigh: NeighModify,
    /// Steps since the last list build (LAMMPS `ago`).
    ago: u64,
    /// Atom index of every atom in ascending-id order (refreshed at every list build).
    by_id: Vec<usize>,
    /// Atom indices of the Ghost atoms in ascending-id order (refreshed at every list build).
    ghosts: Vec<usize>,
    exec: Exec,
    rho: Vec<f64>,
    fp: Vec<f64>,
    /// EAM density-pass pairs per slab, reused by the force pass.
    pair_cache: Vec<std::sync::Mutex<PairCache>>,
}

/// When the list is rebuilt, as LAMMPS `Neighbor::decide`: on steps with `ago ≥ delay` and
/// `ago % every == 0`, and then (with `check`) only if an atom moved more than half the skin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NeighModify {
    /// Consider a rebuild every this many steps (≥ 1).
    pub every: u64,
    /// Not before this many steps since the last build.
    pub delay: u64,
    /// Rebuild only when some atom moved more than half the skin.
    pub check: bool,
}

impl Default for NeighModify {
    fn default() -> Self {
        NeighModify {
            every: 1,
            delay: 0,
            check: true,
        }
    }
}

/// The dynamic state of an [`Md`] (a solver snapshot): the atoms in their current order, the neighbour
/// list as built, the step and rebuild counters, the last energies and the EAM per-atom arrays. The box,
/// potential, units, step size and threads are the engine's own and not in here: [`Md::restore`] takes
/// the state into an engine built from the same inputs, which then continues bit for bit as the one it
/// was taken from.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct MdState {
    sys: System,
    list: NeighborList,
    step: u64,
    pe: f64,
    virial: f64,
    ago: u64,
    by_id: Vec<usize>,
    ghosts: Vec<usize>,
    rho: Vec<f64>,
    fp: Vec<f64>,
}

impl Md {
    /// The dynamic state (see [`MdState`]).
    pub fn state(&self) -> MdState {
        MdState {
            sys: self.sys.clone(),
            list: self.list.clone(),
            step: self.step,
            pe: self.pe,
            virial: self.virial,
            ago: self.ago,
            by_id: self.by_id.clone(),
            ghosts: self.ghosts.clone(),
            rho: self.rho.clone(),
            fp: self.fp.clone(),
        }
    }

    /// Continues from `state`, taken from an engine built from the same inputs. Errors (one line): a
    /// state of another system (atom count, dimension, ids or groups), or inconsistent arrays.
    pub fn restore(&mut self, state: MdState) -> Result<()> {
        let bad = |why: &str| crate::AtomisticError::Unsupported(format!("MD state: {why}"));
        state.sys.validate()?;
        let n = self.sys.n_atoms();
        if state.sys.dim != self.sys.dim || state.sys.n_atoms() != n {
            return Err(bad("another system (dimension or atom count)"));
        }
        let mut a = self.sys.id.clone();
        let mut b = state.sys.id.clone();
        a.sort_unstable();
        b.sort_unstable();
        if a != b {
            return Err(bad("other atom ids"));
        }
        if state.by_id.len() != n
            || state.by_id.iter().any(|&i| i >= n)
            || state.ghosts.iter().any(|&i| i >= n)
            || state.rho.len() != self.rho.len()
            || state.fp.len() != self.fp.len()
            || !state.list.fits(n, self.sys.dim)
            || state.list.cutoff != self.list.cutoff
            || state.list.skin != self.list.skin
        {
            return Err(bad("inconsistent order, per-atom arrays or neighbour list"));
        }
        for (k, &i) in state.by_id.iter().enumerate() {
            let j = self.by_id[k];
            if state.sys.id[i] != self.sys.id[j] || state.sys.group[i] != self.sys.group[j] {
                return Err(bad("atom ids or groups differ"));
            }
        }
        self.sys = state.sys;
        self.list = state.list;
        self.step = state.step;
        self.pe = state.pe;
        self.virial = state.virial;
        self.ago = state.ago;
        self.by_id = state.by_id;
        self.ghosts = state.ghosts;
        self.rho = state.rho;
        self.fp = state.fp;
        Ok(())
    }

    /// A validated engine; computes the step-0 list and forces (with energies).
    pub fn new(
        sys: System,
        simbox: SimBox,
        units: Units,
        pot: ManyBody,
        skin: f64,
        dt: f64,
        threads: usize,
    ) -> Result<Self> {
        crate::error::positive("md.timestep", dt)?;
        sys.validate()?;
        if sys.dim != simbox.dim || !(2..=3).contains(&sys.dim) {
            return Err(crate::AtomisticError::Unsupported(format!(
                "system dim {} with box dim {}",
                sys.dim, simbox.dim
            )));
        }
        let list = NeighborList::new(pot.cutoff(), skin)?;
        let n = sys.n_atoms();
        let mut md = Md {
            sys,
            simbox,
            units,
            pot,
            list,
            dt,
            step: 0,
            pe: f64::NAN,
            virial: f64::NAN,
            timings: Timings::default(),
            neigh: NeighModify::default(),
            ago: 0,
            by_id: Vec::new(),
            ghosts: Vec::new(),
            exec: Exec::new(threads)?,
            rho: vec![0.0; n],
            fp: vec![0.0; n],
            pair_cache: Vec::new(),
        };
        md.build_list()?;
        md.forces(true);
        Ok(md)
    }

    /// Build the neighbour list (reorders the atoms) and refresh the id order.
    fn build_list(&mut self) -> Result<()> {
        self.list.build(&mut self.sys, &self.simbox, &self.exec)?;
        self.refresh_order();
        Ok(())
    }

    /// `by_id` and `ghosts` for the current atom order: a direct scatter when the ids are a
    /// dense range (the usual `1..=N`), else a sort.
    fn refresh_order(&mut self) {
        let id = &self.sys.id;
        let n = id.len();
        self.by_id.clear();
        let (lo, hi) = id
            .iter()
            .fold((i64::MAX, i64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let dense = n > 0 && (hi - lo) as u128 + 1 == n as u128 && {
            self.by_id.resize(n, usize::MAX);
            let mut ok = true;
            for (i, &v) in id.iter().enumerate() {
                let slot = &mut self.by_id[(v - lo) as usize];
                ok &= *slot == usize::MAX;
                *slot = i;
            }
            ok
        };
        if !dense {
            self.by_id.clear();
            self.by_id.extend(0..n);
            self.by_id.sort_by_key(|&i| id[i]);
        }
        self.ghosts.clear();
        let g = &self.sys.group;
        self.ghosts
            .extend(self.by_id.iter().copied().filter(|&i| g[i] == Group::Ghost));
    }

    /// Atom index (into `sys` arrays, valid until the next list build) of every atom, in
    /// ascending-id order.
    pub fn index_by_id(&self) -> &[usize] {
        &self.by_id
    }

    /// Number of Ghost atoms.
    pub fn n_ghost(&self) -> usize {
        self.ghosts.len()
    }

    /// Ids of the Ghost atoms, ascending: the order of [`Md::set_ghost_positions`].
    pub fn ghost_ids(&self) -> Vec<i64> {
        self.ghosts.iter().map(|&i| self.sys.id[i]).collect()
    }

    /// Set the group of every atom; `groups` in ascending-id order (`n_atoms` entries).
    /// Errors: wrong length.
    pub fn set_groups(&mut self, groups: &[Group]) -> Result<()> {
        let n = self.sys.n_atoms();
        if groups.len() != n {
            return Err(crate::AtomisticError::LengthMismatch {
                name: "groups",
                got: groups.len(),
                expected: n,
            });
        }
        for (k, &i) in self.by_id.iter().enumerate() {
            self.sys.group[i] = groups[k];
        }
        self.refresh_order();
        Ok(())
    }

    /// Prescribe the Ghost atoms: unwrapped positions `x` (length) and, if given, velocities `v`
    /// (length/time), `n_ghost × dim` each, interleaved, in the order of [`Md::ghost_ids`].
    /// Call it from the hook of [`Md::step_with`] for the positions at the end of the step, or
    /// between steps (then call [`Md::update_forces`] so that the list and the forces follow).
    /// Errors: wrong length, non-finite entry; nothing is changed then.
    pub fn set_ghost_positions(&mut self, x: &[f64], v: Option<&[f64]>) -> Result<()> {
        let d = self.sys.dim;
        let ng = self.ghosts.len();
        for (name, a) in [("ghost x", Some(x)), ("ghost v", v)] {
            let Some(a) = a else { continue };
            if a.len() != ng * d {
                return Err(crate::AtomisticError::LengthMismatch {
                    name,
                    got: a.len(),
                    expected: ng * d,
                });
            }
            if let Some(index) = a.iter().position(|t| !t.is_finite()) {
                return Err(crate::AtomisticError::NonFinite { name, index });
            }
        }
        let l = self.simbox.lengths();
        let per = self.simbox.periodic;
        for (g, &i) in self.ghosts.iter().enumerate() {
            for k in 0..d {
                let shift = if per[k] {
                    self.sys.image[i * d + k] as f64 * l[k]
                } else {
                    0.0
                };
                self.sys.x[i * d + k] = x[g * d + k] - shift;
                if let Some(v) = v {
                    self.sys.v[i * d + k] = v[g * d + k];
                }
            }
        }
        Ok(())
    }

    /// Set the external force on every atom (force: ε/σ in `lj`, eV/Å in `metal`),
    /// `n_atoms × dim` interleaved in ascending-id order; added to the interatomic force from
    /// the next force evaluation on (call [`Md::update_forces`] to apply it to the current
    /// step's forces). Errors: wrong length, non-finite entry; nothing is changed then.
    pub fn set_external_forces(&mut self, f: &[f64]) -> Result<()> {
        let d = self.sys.dim;
        let n = self.sys.n_atoms();
        if f.len() != n * d {
            return Err(crate::AtomisticError::LengthMismatch {
                name: "external forces",
                got: f.len(),
                expected: n * d,
            });
        }
        if let Some(index) = f.iter().position(|t| !t.is_finite()) {
            return Err(crate::AtomisticError::NonFinite {
                name: "external forces",
                index,
            });
        }
        for (k, &i) in self.by_id.iter().enumerate() {
            self.sys.f_ext[i * d..(i + 1) * d].copy_from_slice(&f[k * d..(k + 1) * d]);
        }
        Ok(())
    }

    /// Bring the list and the forces (with energies) up to date with the current positions
    /// and external forces, outside a step: rebuild the list if some atom (ghosts included)
    /// moved more than half the skin since the last build, then evaluate the forces. Use it
    /// after [`Md::set_ghost_positions`] / [`Md::set_external_forces`] between steps.
    pub fn update_forces(&mut self) -> Result<()> {
        let t0 = Instant::now();
        if self.list.needs_rebuild(&self.sys.x) {
            self.build_list()?;
            self.ago = 0;
        }
        self.timings.neigh += t0.elapsed().as_secs_f64();
        self.forces(true);
        Ok(())
    }

    /// `values` (`w` per atom, atom order) gathered into ascending-id order.
    fn gather<T: Copy>(&self, values: &[T], w: usize) -> Vec<T> {
        let mut out = Vec::with_capacity(values.len());
        for &i in &self.by_id {
            out.extend_from_slice(&values[i * w..(i + 1) * w]);
        }
        out
    }

    /// Unwrapped positions `x + image·L` (length), `n_atoms × dim`, ascending-id order.
    pub fn positions_by_id(&self) -> Vec<f64> {
        let d = self.sys.dim;
        let l = self.simbox.lengths();
        let mut out = Vec::with_capacity(self.sys.x.len());
        for &i in &self.by_id {
            for k in 0..d {
                let mut p = self.sys.x[i * d + k];
                if self.simbox.periodic[k] {
                    p += self.sys.image[i * d + k] as f64 * l[k];
                }
                out.push(p);
            }
        }
        out
    }

    /// Displacements `x + image·L − x0` from the reference positions `sys.x0` (length),
    /// `n_atoms × dim`, ascending-id order (what the bridge projects onto the particles).
    pub fn displacements_by_id(&self) -> Vec<f64> {
        let x0 = self.gather(&self.sys.x0, self.sys.dim);
        let mut u = self.positions_by_id();
        for (a, b) in u.iter_mut().zip(&x0) {
            *a -= b;
        }
        u
    }

    /// Velocities (length/time), `n_atoms × dim`, ascending-id order.
    pub fn velocities_by_id(&self) -> Vec<f64> {
        self.gather(&self.sys.v, self.sys.dim)
    }

    /// Total forces of the last evaluation, interatomic + external (force), `n_atoms × dim`,
    /// ascending-id order (on ghosts: computed, not applied).
    pub fn forces_by_id(&self) -> Vec<f64> {
        self.gather(&self.sys.f, self.sys.dim)
    }

    /// Groups, ascending-id order.
    pub fn groups_by_id(&self) -> Vec<Group> {
        self.gather(&self.sys.group, 1)
    }

    /// All atom ids, ascending: the order of every `*_by_id` array.
    pub fn ids(&self) -> Vec<i64> {
        self.by_id.iter().map(|&i| self.sys.id[i]).collect()
    }

    /// Ids of the atoms of group `g`, ascending (e.g. the Boundary atoms whose history the
    /// THK boundary reads).
    pub fn ids_in_group(&self, g: Group) -> Vec<i64> {
        self.by_id
            .iter()
            .filter(|&&i| self.sys.group[i] == g)
            .map(|&i| self.sys.id[i])
            .collect()
    }

    /// Unwrapped positions (length) and velocities (length/time) of the atoms of group `g`,
    /// `dim` per atom, in the order of [`Md::ids_in_group`]. O(N) per call, no full-size copy.
    pub fn state_in_group(&self, g: Group) -> (Vec<f64>, Vec<f64>) {
        let d = self.sys.dim;
        let l = self.simbox.lengths();
        let (mut x, mut v) = (Vec::new(), Vec::new());
        for &i in &self.by_id {
            if self.sys.group[i] != g {
                continue;
            }
            for k in 0..d {
                let mut p = self.sys.x[i * d + k];
                if self.simbox.periodic[k] {
                    p += self.sys.image[i * d + k] as f64 * l[k];
                }
                x.push(p);
                v.push(self.sys.v[i * d + k]);
            }
        }
        (x, v)
    }

    /// Number of threads.
    pub fn threads(&self) -> usize {
        self.exec.threads()
    }

    /// Forces at the current positions into `sys.f` (+ `f_ext`); energy and virial too when
    /// `eflag`.
    pub fn forces(&mut self, eflag: bool) {
        match self.sys.dim {
            2 => self.forces_d::<2>(eflag),
            _ => self.forces_d::<3>(eflag),
        }
    }

    fn forces_d<const D: usize>(&mut self, eflag: bool) {
        let t0 = Instant::now();
        let bounds = self.list.bounds();
        let wrap = self.list.wrap;
        let sys = &mut self.sys;
        let list = &self.list;
        let exec = &self.exec;
        let chunk = 4096 * D;
        exec.for_chunks(&mut sys.f, chunk, |_, c| c.fill(0.0));
        let x = &sys.x;
        let types = &sys.types;
        let (mut pe, mut w) = (0.0, 0.0);
        match &self.pot {
            ManyBody::LjCut(lj) => {
                let r = slab_phases(exec, &bounds, wrap, D, &mut sys.f, |s, out| {
                    lj.slab::<D>(x, types, &list.slabs[s], &list.shifts, out, eflag)
                });
                for (e, v) in r {
                    pe += e;
                    w += v;
                }
            }
            ManyBody::Eam(eam) => {
                let rho = &mut self.rho;
                rho.resize(types.len(), 0.0);
                exec.for_chunks(rho, 4096, |_, c| c.fill(0.0));
                let cache = &mut self.pair_cache;
                cache.resize_with(list.slabs.len(), Default::default);
                let cache = &*cache;
                slab_phases(exec, &bounds, wrap, 1, rho, |s, out| {
                    let mut c = cache[s].lock().unwrap_or_else(|e| e.into_inner());
                    eam.rho_slab_cached::<D>(x, types, &list.slabs[s], &list.shifts, out, &mut c)
                });
                let fp = &mut self.fp;
                fp.resize(types.len(), 0.0);
                let rho = &*rho;
                exec.for_chunks(fp, 4096, |c, out| {
                    for (a, o) in out.iter_mut().enumerate() {
                        let i = c * 4096 + a;
                        *o = eam.embed(types[i] as usize, rho[i]).0;
                    }
                });
                if eflag {
                    for (i, &t) in types.iter().enumerate() {
                        pe += eam.embed(t as usize, rho[i]).1;
                    }
                }
                let fp = &*fp;
                let r = slab_phases(exec, &bounds, wrap, D, &mut sys.f, |s, out| {
                    let c = cache[s].lock().unwrap_or_else(|e| e.into_inner());
                    eam.force_slab_cached::<D>(
                        x,
                        types,
                        fp,
                        &list.slabs[s],
                        &list.shifts,
                        out,
                        eflag,
                        &c,
                    )
                });
                for (e, v) in r {
                    pe += e;
                    w += v;
                }
            }
        }
        if sys.f_ext.iter().any(|&v| v != 0.0) {
            for (f, &e) in sys.f.iter_mut().zip(&sys.f_ext) {
                *f += e;
            }
        }
        if eflag {
            self.pe = pe;
            self.virial = w;
        } else {
            self.pe = f64::NAN;
            self.virial = f64::NAN;
        }
        self.timings.pair += t0.elapsed().as_secs_f64();
    }

    /// Potential energy of every atom at the current positions, in atom-index order (energy), as
    /// LAMMPS `compute pe/atom`: lj/cut e_i = ½ Σ_j φ(r_ij); EAM e_i = F_i(ρ_i) + ½ Σ_j φ(r_ij), with
    /// ρ_i = Σ_j ρ_j(r_ij). Ghost atoms get theirs too, so that Σ_i e_i is the engine's total [`Md::pe`]
    /// (to rounding: the sums run in another order). One serial pass over the current neighbour list,
    /// for output frames, not the hot loop; valid while the list is (between builds, as `pe`).
    pub fn energy_per_atom(&self) -> Vec<f64> {
        let d = self.sys.dim;
        let (x, types) = (&self.sys.x, &self.sys.types);
        let n = types.len();
        let shifts = &self.list.shifts;
        let pairs = |f: &mut dyn FnMut(usize, usize, f64)| {
            for sl in &self.list.slabs {
                for i in sl.lo..sl.hi {
                    let a = i - sl.lo;
                    for &pk in &sl.neigh[sl.offsets[a] as usize..sl.offsets[a + 1] as usize] {
                        let j = (pk >> 5) as usize;
                        let sh = &shifts[(pk & 31) as usize];
                        let mut rsq = 0.0;
                        for k in 0..d {
                            let del = x[i * d + k] - (x[j * d + k] + sh[k]);
                            rsq += del * del;
                        }
                        f(i, j, rsq);
                    }
                }
            }
        };
        let mut e = vec![0.0; n];
        match &self.pot {
            ManyBody::LjCut(lj) => pairs(&mut |i, j, rsq| {
                if let Some(ep) = lj.pair_energy(types[i] as usize, types[j] as usize, rsq) {
                    e[i] += 0.5 * ep;
                    e[j] += 0.5 * ep;
                }
            }),
            ManyBody::Eam(eam) => {
                let cutsq = eam.cutoff * eam.cutoff;
                let mut rho = vec![0.0; n];
                pairs(&mut |i, j, rsq| {
                    if rsq < cutsq {
                        let (ti, tj) = (types[i] as usize, types[j] as usize);
                        let (ri, rj, phi) = eam.pair_terms(ti, tj, rsq.sqrt());
                        rho[i] += ri;
                        rho[j] += rj;
                        e[i] += 0.5 * phi;
                        e[j] += 0.5 * phi;
                    }
                });
                for (i, ei) in e.iter_mut().enumerate() {
                    *ei += eam.embed(types[i] as usize, rho[i]).1;
                }
            }
        }
        e
    }

    /// `v += ½dt·f/m·ftm2v` on the integrated atoms (all atoms when there is no ghost).
    fn kick(&mut self) {
        let dtf = 0.5 * self.dt * self.units.force_to_accel();
        let d = self.sys.dim;
        let mass = &self.sys.mass;
        let f = &self.sys.f;
        let group = (!self.ghosts.is_empty()).then_some(&self.sys.group);
        let chunk = 4096;
        self.exec
            .for_chunks(&mut self.sys.v, chunk * d, |c, v| match group {
                None => {
                    for (a, va) in v.chunks_exact_mut(d).enumerate() {
                        let i = c * chunk + a;
                        let dtfm = dtf / mass[i];
                        for k in 0..d {
                            va[k] += dtfm * f[i * d + k];
                        }
                    }
                }
                Some(g) => {
                    for (a, va) in v.chunks_exact_mut(d).enumerate() {
                        let i = c * chunk + a;
                        if g[i] == Group::Ghost {
                            continue;
                        }
                        let dtfm = dtf / mass[i];
                        for k in 0..d {
                            va[k] += dtfm * f[i * d + k];
                        }
                    }
                }
            });
    }

    /// `x += dt·v` on the integrated atoms (all atoms when there is no ghost).
    fn drift(&mut self) {
        let dt = self.dt;
        let v = &self.sys.v;
        if self.ghosts.is_empty() {
            self.exec.for_chunks(&mut self.sys.x, 4096 * 3, |c, x| {
                let o = c * 4096 * 3;
                for (a, xa) in x.iter_mut().enumerate() {
                    *xa += dt * v[o + a];
                }
            });
        } else {
            let d = self.sys.dim;
            let g = &self.sys.group;
            let chunk = 4096;
            self.exec.for_chunks(&mut self.sys.x, chunk * d, |c, x| {
                for (a, xa) in x.chunks_exact_mut(d).enumerate() {
                    let i = c * chunk + a;
                    if g[i] == Group::Ghost {
                        continue;
                    }
                    for k in 0..d {
                        xa[k] += dt * v[i * d + k];
                    }
                }
            });
        }
    }

    /// One velocity-Verlet step; energies and virial evaluated at the end when `eflag`. Ghost
    /// atoms stay where they are (use [`Md::step_with`] to move them).
    pub fn step(&mut self, eflag: bool) -> Result<()> {
        self.step_with(eflag, |_| Ok(()))
    }

    /// One velocity-Verlet step with a hook that prescribes the ghosts: `kick`, `drift` (the
    /// integrated atoms now at `t + dt`), then `prescribe(self)` — which sets the ghost
    /// positions for `t + dt` with [`Md::set_ghost_positions`] and may read the new positions of
    /// the other atoms ([`Md::positions_by_id`]) — then the neighbour check (ghosts included),
    /// forces at `t + dt`, `kick`. An error from the hook aborts the step (the state is then
    /// mid-step: positions advanced, velocities half-kicked).
    pub fn step_with(
        &mut self,
        eflag: bool,
        mut prescribe: impl FnMut(&mut Md) -> Result<()>,
    ) -> Result<()> {
        let t0 = Instant::now();
        self.kick();
        self.drift();
        self.timings.integrate += t0.elapsed().as_secs_f64();
        prescribe(self)?;
        let t1 = Instant::now();
        self.ago += 1;
        let nm = self.neigh;
        if self.ago >= nm.delay
            && self.ago % nm.every.max(1) == 0
            && (!nm.check || self.list.needs_rebuild(&self.sys.x))
        {
            let n = self.sys.n_atoms();
            self.build_list()?;
            self.ago = 0;
            debug_assert_eq!(n, self.sys.n_atoms());
        }
        self.timings.neigh += t1.elapsed().as_secs_f64();
        self.forces(eflag);
        let t2 = Instant::now();
        self.kick();
        self.timings.integrate += t2.elapsed().as_secs_f64();
        self.step += 1;
        Ok(())
    }

    /// Thermo of the current state (needs the energies of the last evaluation).
    ///
    /// With ghosts, temp and ke are over the integrated atoms only (N = their number, dof =
    /// dim·N − dim) and pe, press include every pair (ghost pairs too); the normalisation in
    /// `lj` divides by that N.
    pub fn thermo(&self) -> Thermo {
        let d = self.sys.dim;
        let ghost = !self.ghosts.is_empty();
        let n = self.sys.n_atoms() - self.ghosts.len();
        let mut t = 0.0;
        for i in 0..self.sys.n_atoms() {
            if ghost && self.sys.group[i] == Group::Ghost {
                continue;
            }
            let v = &self.sys.v[i * d..(i + 1) * d];
            let v2: f64 = match d {
                3 => v[0] * v[0] + v[1] * v[1] + v[2] * v[2],
                _ => v.iter().map(|a| a * a).sum(),
            };
            t += v2 * self.sys.mass[i];
        }
        let dof = (d * n).saturating_sub(d) as f64;
        let boltz = self.units.boltz();
        let temp = if dof > 0.0 {
            t * (self.units.mvv_to_energy() / (dof * boltz))
        } else {
            0.0
        };
        let mut ke = temp * 0.5 * dof * boltz;
        let mut pe = self.pe;
        let press = (dof * boltz * temp + self.virial) / d as f64 / self.simbox.volume()
            * self.units.nktv2p();
        if self.units.thermo_norm() && n > 0 {
            ke /= n as f64;
            pe /= n as f64;
        }
        Thermo {
            step: self.step,
            temp,
            pe,
            ke,
            etotal: pe + ke,
            press,
        }
    }

    /// Run `steps` steps, calling `on_thermo` at step 0 and every `thermo_every` steps and at
    /// the last step (energies are computed only on those steps).
    pub fn run(
        &mut self,
        steps: u64,
        thermo_every: u64,
        mut on_thermo: impl FnMut(&Thermo),
    ) -> Result<()> {
        let first = self.step;
        if self.pe.is_nan() {
            self.forces(true);
        }
        on_thermo(&self.thermo());
        for s in 1..=steps {
            let eflag = s == steps || (thermo_every > 0 && (first + s) % thermo_every == 0);
            self.step(eflag)?;
            if eflag {
                on_thermo(&self.thermo());
            }
        }
        Ok(())
    }
}

/// `velocity all create T SEED` (dist uniform, mom yes): uniform components in [−½, ½] from a
/// SplitMix64 stream seeded with `seed` (not LAMMPS's generator: same statistics, different
/// numbers), then the centre-of-mass velocity removed and the temperature scaled to `t`
/// exactly (dof = dim·N − dim).
pub fn create_velocities(sys: &mut System, units: Units, t: f64, seed: u64) {
    let d = sys.dim;
    let n = sys.n_atoms();
    let mut s = seed;
    let mut next = || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    // in id order so the velocities do not depend on the atom order
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| sys.id[i]);
    for &i in &order {
        for k in 0..d {
            sys.v[i * d + k] = next() / sys.mass[i].sqrt();
        }
    }
    let mut p = [0.0; 3];
    let mut m = 0.0;
    for i in 0..n {
        for k in 0..d {
            p[k] += sys.mass[i] * sys.v[i * d + k];
        }
        m += sys.mass[i];
    }
    for i in 0..n {
        for k in 0..d {
            sys.v[i * d + k] -= p[k] / m;
        }
    }
    let mut t2 = 0.0;
    for i in 0..n {
        for k in 0..d {
            t2 += sys.mass[i] * sys.v[i * d + k] * sys.v[i * d + k];
        }
    }
    let dof = (d * n - d) as f64;
    let cur = t2 * units.mvv_to_energy() / (dof * units.boltz());
    if cur > 0.0 {
        let f = (t / cur).sqrt();
        sys.v.iter_mut().for_each(|v| *v *= f);
    }
}
