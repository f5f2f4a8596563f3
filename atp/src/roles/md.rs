//! The `md` role: the atoms of Ω_md (coupled) or of the whole body (all-atom reference), whatever the
//! engine ([`MdEngine`]: the chain's bond engine, `atomistic::Md`; a LAMMPS-backed engine plugs in here).
//! One particle step: the velocity increments of the thermal coupling (if any), then n_sub MD steps with
//! the ghosts = coarse field (from `md_bc`) + THK fine part — the bridge's history term plus the near
//! field of the current particle step, applied as soon as the boundary positions of a sub-step exist —
//! then `md_out` (atoms at t_{n+1}).
//!
//! Orders: real atoms in ascending id; boundary atoms and ghosts in the engine's [`Layout`] order (the
//! kernels' order). Near field: `coeffs` holds blocks of n_sub × (n_ghost × n_boundary) coefficients that
//! tile the ghost and boundary dofs in order; a single block serves every ghost group of its size.

use super::{berr, msg, snapshot_due, snapshot_msg, snapshot_state, PResult};
use bridge::thermal::{CellBinning, VelocityRescale};
use bridge::thk::NearField;
use bus::{Outgoing, Participant};
use schemas::{
    decode, BoundaryKind, Envelope, MdBc, MdEnergy, MdOut, Role, SetupBridge, SetupMd, Topic,
};

/// What the role asks of the ghosts at one MD sub-step.
#[derive(Debug, Clone, Default)]
pub struct GhostUpdate {
    /// Whether to move the ghosts (false: they stay where they are).
    pub set: bool,
    /// Coarse-field displacement of every ghost dof, length.
    pub coarse: Vec<f64>,
    /// THK fine part of every ghost dof, length (used when `has_fine`).
    pub fine: Vec<f64>,
    /// Whether `fine` applies.
    pub has_fine: bool,
}

/// The hook an engine calls once per MD sub-step s (1..=n_sub), with the boundary atoms' positions at the
/// end of that sub-step (layout order, flat) before its forces are computed; it returns the ghosts' update
/// for the same sub-step.
pub type GhostHook<'a> = dyn FnMut(usize, &[f64], &mut GhostUpdate) -> Result<(), String> + 'a;

/// What the md role needs of an MD engine (the seam for another engine, e.g. LAMMPS).
pub trait MdEngine: Send {
    /// MD step δt, time.
    fn dt(&self) -> f64;
    /// The `n` MD steps of one particle step, calling `hook(s, …)` for each sub-step s = 1..=n with the
    /// boundary atoms' positions of that sub-step (the engine's own, or — LAMMPS — predicted with the
    /// integrator's arithmetic one step ahead) and placing the ghosts from its update before the forces of
    /// sub-step s; the potential energy is evaluated at the last sub-step.
    fn steps(&mut self, n: usize, hook: &mut GhostHook) -> PResult<()>;
    /// (displacements, velocities) of the real atoms, ascending id, flat.
    fn state(&self) -> (Vec<f64>, Vec<f64>);
    /// Sets the real atoms' velocities (ascending id, flat).
    fn set_velocities(&mut self, v: &[f64]) -> PResult<()>;
    /// The real atoms' state for `setup/md` and `md_out`, computed once.
    fn snapshot(&self) -> Snapshot;
    /// Whether [`MdEngine::save`] works (the LAMMPS-backed engine keeps none: its md role then catches
    /// up from step 0 when a run is resumed, while the other roles restore theirs).
    fn keeps_snapshots(&self) -> bool {
        false
    }
    /// The engine's whole dynamic state (atoms in their current order, neighbour lists, forces and
    /// energies of the last step), its encoding.
    fn save(&self) -> PResult<Vec<u8>> {
        Err("this md engine keeps no snapshots".into())
    }
    /// Continues from [`MdEngine::save`] of an engine built from the same scene.
    fn restore(&mut self, _state: &[u8]) -> PResult<()> {
        Err("this md engine keeps no snapshots".into())
    }
    /// Per-atom potential energies at the current positions, for the extended-XYZ `pe` column (None:
    /// the engine does not give them — LAMMPS). Computed only for written frames.
    fn energy_per_atom(&self) -> Option<AtomEnergies> {
        None
    }
}

/// Per-atom potential energies of Ω_md, LAMMPS `compute pe/atom` (energy: eV in metal scenes, ε in lj):
/// pair potentials ½ Σ_j φ(r_ij), EAM F_i(ρ_i) + ½ Σ_j φ(r_ij), ghosts included in the sums. Absolute,
/// not from the perfect lattice as [`MdEnergy`]: Σ `pe` + `ghosts` − `reference` =
/// `potential_interior` + `potential_boundary`.
#[derive(Debug, Clone, PartialEq)]
pub struct AtomEnergies {
    /// The real atoms' energies, ascending id.
    pub pe: Vec<f64>,
    /// The ghosts' energies, summed.
    pub ghosts: f64,
    /// The engine's total potential energy of the perfect lattice at rest (all atoms), the zero of
    /// [`MdEnergy`].
    pub reference: f64,
}

/// What an md snapshot holds: the step and the engine's state. The near field and the rescaling cells
/// come from `setup/bridge`, handled again from the recording.
#[derive(serde::Serialize, serde::Deserialize)]
struct MdSnapshot {
    next: u64,
    engine: Vec<u8>,
}

/// What the md role publishes of the atoms after a particle step.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Displacements and velocities of the real atoms, ascending id, flat.
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    /// Real–real (interior) forces on the real atoms, ascending id, flat, force.
    pub f_interior: Vec<f64>,
    /// Largest acceleration |a| of a real atom, length/time².
    pub accel_max: f64,
    /// Energies of the real atoms, from the perfect lattice at rest.
    pub energy: MdEnergy,
}

/// The atoms' layout for `setup/md`, fixed by the engine's builder.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Spatial dimension of the messages.
    pub dim: usize,
    /// Nearest-neighbour distance a, length.
    pub a: f64,
    /// Ids of the real atoms, ascending.
    pub ids: Vec<i64>,
    /// Their reference sites, flat, length.
    pub x0: Vec<f64>,
    /// Their masses, mass.
    pub masses: Vec<f64>,
    /// Positions (into the real atoms) of the boundary atoms, layout order.
    pub boundary: Vec<u32>,
    /// The boundary atoms' reference sites, flat, length.
    pub b_sites: Vec<f64>,
    /// The ghosts' reference sites, flat, length.
    pub g_sites: Vec<f64>,
    /// Periods per axis (0 = not periodic), length.
    pub period: Vec<f64>,
    /// φ''(a) of the chain, energy/length² (0 where not used).
    pub linear_k: f64,
}

impl Layout {
    /// Positions x0 + u of the real atoms, wrapped into the period along x: the same arithmetic as the
    /// bridge's, so that both bin every atom into the same rescaling cell, bit for bit.
    pub fn wrapped(&self, u: &[f64]) -> Vec<f64> {
        let l = self.period.first().copied().unwrap_or(0.0);
        self.x0
            .iter()
            .zip(u)
            .enumerate()
            .map(|(k, (x0, u))| {
                let p = x0 + u;
                if k % self.dim == 0 && l > 0.0 {
                    p.rem_euclid(l)
                } else {
                    p
                }
            })
            .collect()
    }
}

/// How the ghosts move (`boundary.type`; all-atom runs hold them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GhostMode {
    /// Coarse field + THK fine part.
    Thk,
    /// Coarse field only.
    Coarse,
    /// Held where they start.
    Fixed,
}

/// The extended-XYZ trajectory the md role writes (`output.atoms_every`, [`crate::extxyz`]).
pub struct AtomsOut {
    /// The file (flushed after every frame, so that an interrupted run keeps its frames).
    pub file: std::io::BufWriter<std::fs::File>,
    /// Its path, for messages.
    pub path: std::path::PathBuf,
    /// A frame every this many particle steps (and step 0 and the last).
    pub every: u64,
    /// The run's `setup/md`, once sent.
    pub setup: Option<SetupMd>,
    /// k_B over the units' kinetic-energy factor ([`crate::components::kinetic_kb`]).
    pub kb: f64,
    /// The species written ([`crate::components::species`]).
    pub species: String,
    /// Resuming: the interrupted run's trajectory (`atoms.interrupted.xyz`), whose frames of the steps a
    /// snapshot skips are copied (their `pe` column is in no recording) after a check against `md_out`.
    pub previous: Option<crate::extxyz::Frames>,
}

impl AtomsOut {
    fn write(
        &mut self,
        k: u64,
        time: f64,
        u: &[f64],
        v: &[f64],
        f: &[f64],
        e: &schemas::MdEnergy,
        pe: Option<&AtomEnergies>,
    ) -> PResult<()> {
        match self.frame(k, time, u, v, f, e, pe)? {
            Some(text) => self.write_text(&text),
            None => Ok(()),
        }
    }

    /// Frame `k` as text ([`crate::extxyz::frame`]); None before `setup/md` is known.
    #[allow(clippy::too_many_arguments)]
    fn frame(
        &self,
        k: u64,
        time: f64,
        u: &[f64],
        v: &[f64],
        f: &[f64],
        e: &schemas::MdEnergy,
        pe: Option<&AtomEnergies>,
    ) -> PResult<Option<String>> {
        let Some(setup) = &self.setup else {
            return Ok(None);
        };
        let units = match setup.units {
            schemas::Units::Lj => "lj",
            schemas::Units::Metal => "metal",
        };
        let a = crate::extxyz::Atoms {
            setup,
            kb: self.kb,
            units,
            species: &self.species,
        };
        Ok(Some(crate::extxyz::frame(&a, k, time, u, v, f, e, pe)?))
    }

    fn write_text(&mut self, text: &str) -> PResult<()> {
        use std::io::Write;
        self.file
            .write_all(text.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|e| format!("{}: {e}", self.path.display()))?;
        Ok(())
    }

    /// The frame of step `k` that a restored snapshot skipped: the interrupted run's own frame (with the
    /// `pe` column no recording carries), checked against the one made from the recorded `md_out`.
    #[allow(clippy::too_many_arguments)]
    fn write_skipped(
        &mut self,
        k: u64,
        time: f64,
        u: &[f64],
        v: &[f64],
        f: &[f64],
        e: &schemas::MdEnergy,
    ) -> PResult<()> {
        let Some(recorded) = self.frame(k, time, u, v, f, e, None)? else {
            return Ok(());
        };
        let Some(prev) = &mut self.previous else {
            return Err(format!(
                "the snapshot skips the trajectory frame of step {k}, and there is no interrupted {} to take it from",
                self.path.display()
            )
            .into());
        };
        let old = prev.frame(k)?;
        if crate::extxyz::without_pe(&old) != recorded {
            return Err(format!(
                "{}: its frame of step {k} is not the recording's (a snapshot cannot restore the trajectory)",
                prev.path().display()
            )
            .into());
        }
        self.write_text(&old)
    }
}

/// The md side of the THK's lock-step split: the near field, lags 0..n_sub−1, applied to the boundary
/// atoms' fine displacements of the current particle step; the bridge sends the rest (the history term).
enum Near {
    /// Dense blocks from setup/bridge: block k maps boundary dofs [k·nb_k, (k+1)·nb_k) to ghost dofs
    /// [k·ng_k, (k+1)·ng_k) (none before setup/bridge, or without the THK).
    Blocks(Vec<NearField>),
    /// The closed metal patch's, over every boundary and ghost dof, built from the scene
    /// ([`MdRole::set_patch_near`]): its history is cleared at every particle step.
    Patch(bridge::thk::PatchThk),
}

impl Near {
    /// Per block, the boundary fine displacements of the current particle step, flat [s][dof] (the
    /// patch keeps its own history: one step's).
    fn buffers(&self, n_sub: usize) -> Vec<Vec<f64>> {
        match self {
            Near::Blocks(b) => b
                .iter()
                .map(|nf| vec![0.0; n_sub * nf.n_boundary])
                .collect(),
            Near::Patch(p) => vec![vec![0.0; 3 * p.n_boundary()]],
        }
    }

    /// The ghosts' fine displacements of sub-step `s` into `out`: the history term `h` plus the near field
    /// of the boundary fine displacements `row − coarse` of sub-steps 1..=s (kept in `cur`).
    fn ghost_into(
        &mut self,
        s: usize,
        row: &[f64],
        coarse: &[f64],
        h: &[f64],
        cur: &mut [Vec<f64>],
        out: &mut [f64],
    ) -> Result<(), bridge::BridgeError> {
        match self {
            Near::Blocks(blocks) => {
                for (k, nf) in blocks.iter().enumerate() {
                    let (gk, bk) = (nf.n_ghost, nf.n_boundary);
                    let br = k * bk..(k + 1) * bk;
                    let c = &mut cur[k][(s - 1) * bk..s * bk];
                    for ((f, u), cb) in c.iter_mut().zip(&row[br.clone()]).zip(&coarse[br]) {
                        *f = u - cb;
                    }
                    let gr = k * gk..(k + 1) * gk;
                    nf.ghost_into(s, &cur[k], &h[gr.clone()], &mut out[gr])?;
                }
            }
            Near::Patch(pn) => {
                if s == 1 {
                    pn.reset();
                }
                let fine = &mut cur[0];
                for ((f, u), c) in fine.iter_mut().zip(row).zip(coarse) {
                    *f = u - c;
                }
                pn.push(fine)?;
                pn.ghost_into(out)?;
                for (f, h) in out.iter_mut().zip(h) {
                    *f += h;
                }
            }
        }
        Ok(())
    }
}

/// The `md` process.
pub struct MdRole {
    run_id: String,
    units: schemas::Units,
    engine: Box<dyn MdEngine>,
    layout: Layout,
    /// All-atom run: no bridge, ghosts held.
    alone: bool,
    mode: GhostMode,
    near: Near,
    cells: Option<VelocityRescale>,
    kb: f64,
    have_setup: bool,
    setup_sent: bool,
    n_sub: usize,
    dt: f64,
    steps: u64,
    next: u64,
    atoms: Option<AtomsOut>,
    snapshot_every: u64,
    /// The layout's masses × mvv2e (energy·time²/length²): the thermal cells' ΔK in the grid's unit.
    inertia: Vec<f64>,
}

impl MdRole {
    /// Writes an extended-XYZ frame of the atoms to `path` every `every` particle steps (and at step 0
    /// and the last); `every` = 0 writes nothing and creates no file.
    pub fn write_atoms(
        &mut self,
        path: &std::path::Path,
        every: u64,
        species: &str,
        previous: Option<&std::path::Path>,
    ) -> Result<(), String> {
        if every == 0 {
            return Ok(());
        }
        let previous = previous.map(crate::extxyz::Frames::open).transpose()?;
        let file = std::fs::File::create(path)
            .map_err(|e| format!("output.atoms_every: cannot create {}: {e}", path.display()))?;
        self.atoms = Some(AtomsOut {
            file: std::io::BufWriter::new(file),
            path: path.to_path_buf(),
            every,
            setup: None,
            kb: self.kb / crate::components::units_mvv(self.units),
            species: species.to_string(),
            previous,
        });
        Ok(())
    }

    /// The role over an engine and its layout. `alone`: an all-atom run (no bridge).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        engine: Box<dyn MdEngine>,
        layout: Layout,
        units: schemas::Units,
        mode: GhostMode,
        alone: bool,
        n_sub: usize,
        dt: f64,
        steps: u64,
        kb: f64,
        run_id: &str,
    ) -> MdRole {
        let inertia = crate::components::inertia(&layout.masses, units);
        MdRole {
            inertia,
            run_id: run_id.into(),
            units,
            engine,
            layout,
            alone,
            mode,
            near: Near::Blocks(vec![]),
            cells: None,
            kb,
            have_setup: false,
            setup_sent: false,
            n_sub,
            dt,
            steps,
            next: 0,
            atoms: None,
            snapshot_every: 0,
        }
    }

    /// The layout of Ω_md's atoms.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The closed metal patch's near field (lags 0..n_sub−1 of the bridge's kernel, over every boundary
    /// and ghost dof of the layout), used instead of setup/bridge's (which carries none for it).
    pub fn set_patch_near(&mut self, near: bridge::thk::PatchThk) {
        self.near = Near::Patch(near);
    }

    /// Publishes a snapshot every `every` particle steps (0: none; also none when the engine keeps no
    /// snapshots).
    pub fn set_snapshot_every(&mut self, every: u64) {
        self.snapshot_every = if self.engine.keeps_snapshots() {
            every
        } else {
            0
        };
    }

    /// Runs the n_sub MD steps of the current particle step with `bc` (`None`: all-atom, ghosts held).
    /// Returns the boundary atoms' total displacements at every sub-step, `[s][boundary dof]`.
    fn run_step(&mut self, bc: Option<&MdBc>) -> PResult<Vec<f64>> {
        let n_sub = self.n_sub;
        let nb = self.layout.b_sites.len();
        let ng = self.layout.g_sites.len();
        let mut u_boundary = vec![0.0; n_sub * nb];
        let mut current = self.near.buffers(n_sub);
        let (mode, near, b_sites) = (self.mode, &mut self.near, &self.layout.b_sites);
        let ub = &mut u_boundary;
        let cur = &mut current;
        let mut hook = |s: usize, xb: &[f64], g: &mut GhostUpdate| -> Result<(), String> {
            g.set = false;
            if s == 0 || s > n_sub {
                return Err(format!("engine asked for sub-step {s} of 1..={n_sub}"));
            }
            let row = &mut ub[(s - 1) * nb..s * nb];
            for ((u, x), s0) in row.iter_mut().zip(xb).zip(b_sites) {
                *u = x - s0;
            }
            let Some(bc) = bc else { return Ok(()) };
            if mode == GhostMode::Fixed {
                return Ok(());
            }
            g.set = true;
            g.coarse.clear();
            g.coarse
                .extend_from_slice(&bc.ghost_coarse[(s - 1) * ng..s * ng]);
            g.has_fine = mode == GhostMode::Thk;
            if g.has_fine {
                g.fine.resize(ng, 0.0);
                let coarse = &bc.boundary_coarse[(s - 1) * nb..s * nb];
                let h = &bc.thk_history[(s - 1) * ng..s * ng];
                near.ghost_into(s, row, coarse, h, cur, &mut g.fine)
                    .map_err(|e| format!("THK near field: {e}"))?;
            }
            Ok(())
        };
        self.engine.steps(n_sub, &mut hook)?;
        Ok(u_boundary)
    }

    fn out_message(&mut self, u_boundary: Vec<f64>, rescale: (f64, f64)) -> PResult<Outgoing> {
        let Snapshot {
            u,
            v,
            f_interior,
            accel_max,
            energy,
        } = self.engine.snapshot();
        let cell_temperature = match &self.cells {
            Some(c) => c
                .temperatures(
                    &self.layout.wrapped(&u),
                    &self.layout.masses,
                    &v,
                    self.kb / crate::components::units_mvv(self.units),
                )
                .map_err(berr)?
                .into_iter()
                .map(|t| t.unwrap_or(0.0))
                .collect(),
            None => vec![],
        };
        let body = MdOut {
            u_boundary,
            energy,
            u,
            v,
            f_interior,
            cell_temperature,
            accel_max,
            rescale_kinetic: rescale.0,
            rescale_momentum_change: rescale.1,
        };
        let n = self.next;
        self.next += 1;
        if let Some(a) = &mut self.atoms {
            if crate::extxyz::wanted(n + 1, a.every, self.steps) {
                let t = (n + 1) as f64 * self.dt;
                let pe = self.engine.energy_per_atom();
                a.write(
                    n + 1,
                    t,
                    &body.u,
                    &body.v,
                    &body.f_interior,
                    &body.energy,
                    pe.as_ref(),
                )?;
            }
        }
        msg(
            Topic::MdOut,
            &self.run_id,
            Role::Md,
            n,
            (n + 1) as f64 * self.dt,
            &body,
        )
    }

    /// Applies the cells' velocity increments; returns (ΔK realised, largest cell momentum change).
    fn rescale(&mut self, lambda: &[f64]) -> PResult<(f64, f64)> {
        let Some(cells) = &self.cells else {
            return if lambda.is_empty() {
                Ok((0.0, 0.0))
            } else {
                Err("md_bc carries velocity factors but setup/bridge has no thermal cells".into())
            };
        };
        let (u, mut v) = self.engine.state();
        let report = cells
            .apply_increments(&self.layout.wrapped(&u), &self.inertia, &mut v, lambda)
            .map_err(berr)?;
        self.engine.set_velocities(&v)?;
        Ok((report.realised.iter().sum(), report.momentum_change_max))
    }

    fn setup_bridge(&mut self, s: SetupBridge) -> PResult<()> {
        let (ng, nb) = (self.layout.g_sites.len(), self.layout.b_sites.len());
        if s.boundary == BoundaryKind::Thk && matches!(self.near, Near::Blocks(_)) {
            let nf = &s.near_field;
            let (gk, bk) = (nf.n_ghost as usize, nf.n_boundary as usize);
            let block = self.n_sub * gk * bk;
            let blocks = nf.coeffs.len().checked_div(block).unwrap_or(0);
            let tiles =
                |n: usize| blocks * gk == ng && blocks * bk == nb && n * block == nf.coeffs.len();
            let shared = blocks == 1 && gk > 0 && ng % gk == 0 && bk > 0 && nb == (ng / gk) * bk;
            if block == 0 || !(tiles(blocks) || shared) {
                return Err(format!(
                    "setup/bridge: the near field ({} coefficients of {gk} × {bk} blocks) does not tile the {ng} ghost and {nb} boundary dofs over n_sub = {}",
                    nf.coeffs.len(),
                    self.n_sub
                )
                .into());
            }
            let count = if blocks * gk == ng { blocks } else { ng / gk };
            self.near = Near::Blocks(
                (0..count)
                    .map(|k| {
                        let k = k.min(blocks - 1);
                        NearField {
                            n_ghost: gk,
                            n_boundary: bk,
                            n_sub: self.n_sub,
                            coeffs: nf.coeffs[k * block..(k + 1) * block].to_vec(),
                        }
                    })
                    .collect(),
            );
        }
        if !s.thermal_grid.is_empty() {
            let g = &s.thermal_grid;
            if g.len() != 6 || g[4] < 1.0 || g[5] < 1.0 {
                return Err("setup/bridge: thermal_grid must be [x0, y0, lx, ly, nx, ny]".into());
            }
            self.cells = Some(VelocityRescale {
                cells: CellBinning {
                    origin: [g[0], g[1]],
                    lengths: [g[2], g[3]],
                    cells: [g[4] as usize, g[5] as usize],
                },
                dim: self.layout.dim,
            });
        }
        self.have_setup = true;
        Ok(())
    }
}

impl Participant for MdRole {
    fn role(&self) -> Role {
        Role::Md
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        Some(if self.alone {
            vec![]
        } else {
            vec![Topic::SetupBridge, Topic::MdBc]
        })
    }
    fn outputs(&self) -> Vec<Topic> {
        super::outputs_with_snapshots(Role::Md, self.snapshot_every)
    }
    fn start(&mut self) -> PResult<Vec<Outgoing>> {
        self.setup_sent = true;
        let snap = self.engine.snapshot();
        let l = &self.layout;
        let body = SetupMd {
            units: self.units,
            dim: l.dim as u8,
            lattice_constant: l.a,
            atom_id: l.ids.clone(),
            x0: l.x0.clone(),
            mass: l.masses.clone(),
            boundary: l.boundary.clone(),
            ghost_x0: l.g_sites.clone(),
            dt: self.engine.dt(),
            n_sub: self.n_sub as u32,
            linear_k: l.linear_k,
            energy0: snap.energy,
            u0: snap.u,
            v0: snap.v,
            f0_interior: snap.f_interior,
            period: l.period.clone(),
        };
        if let Some(a) = &mut self.atoms {
            a.setup = Some(body.clone());
            let pe = self.engine.energy_per_atom();
            a.write(
                0,
                0.0,
                &body.u0,
                &body.v0,
                &body.f0_interior,
                &body.energy0,
                pe.as_ref(),
            )?;
        }
        Ok(vec![msg(
            Topic::SetupMd,
            &self.run_id,
            Role::Md,
            0,
            0.0,
            &body,
        )?])
    }
    fn tick(&mut self) -> PResult<Option<Vec<Outgoing>>> {
        if !self.alone || !self.setup_sent || self.next >= self.steps {
            return Ok(None);
        }
        self.run_step(None)?;
        Ok(Some(vec![self.out_message(vec![], (0.0, 0.0))?]))
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> PResult<Vec<Outgoing>> {
        match topic {
            Topic::SetupBridge => {
                let (_, s): (Envelope, SetupBridge) = decode(topic, &self.run_id, bytes)?;
                self.setup_bridge(s)?;
                Ok(vec![])
            }
            Topic::MdBc => {
                let (env, bc): (Envelope, MdBc) = decode(topic, &self.run_id, bytes)?;
                if !self.have_setup {
                    return Err("md_bc before setup/bridge".into());
                }
                if env.step != self.next {
                    return Err(
                        format!("md_bc for step {} while at step {}", env.step, self.next).into(),
                    );
                }
                let (wg, wb) = (
                    self.n_sub * self.layout.g_sites.len(),
                    self.n_sub * self.layout.b_sites.len(),
                );
                if bc.ghost_coarse.len() != wg
                    || bc.boundary_coarse.len() != wb
                    || (self.mode == GhostMode::Thk && bc.thk_history.len() != wg)
                {
                    return Err(format!(
                        "md_bc: arrays must hold n_sub × ghost dofs = {wg} (ghost) and n_sub × boundary dofs = {wb} (boundary) values"
                    )
                    .into());
                }
                let rescale = self.rescale(&bc.lambda)?;
                let ub = self.run_step(Some(&bc))?;
                let out = self.out_message(ub, rescale)?;
                if snapshot_due(self.snapshot_every, env.step) {
                    let s = MdSnapshot {
                        next: self.next,
                        engine: self.engine.save()?,
                    };
                    let snap =
                        snapshot_msg(Role::Md, &self.run_id, env.step, env.time, Topic::MdBc, &s)?;
                    return Ok(vec![out, snap]);
                }
                Ok(vec![out])
            }
            other => Err(format!("md does not take {other}").into()),
        }
    }
    fn finished(&self) -> bool {
        self.next >= self.steps
    }
    fn steps_done(&self) -> u64 {
        self.next
    }
    fn restore(&mut self, bytes: &[u8]) -> PResult<()> {
        if !self.engine.keeps_snapshots() {
            return Err("this md engine keeps no snapshots".into());
        }
        let s: MdSnapshot = snapshot_state(Role::Md, &self.run_id, bytes)?;
        if s.next == 0 || s.next > self.steps {
            return Err(format!("snapshot: step {} of a {}-step run", s.next, self.steps).into());
        }
        self.engine.restore(&s.engine)?;
        self.next = s.next;
        Ok(())
    }
    /// The trajectory frames of the steps a restore skipped: the interrupted run's frames, checked
    /// against the recorded `md_out` ([`AtomsOut::write_skipped`]).
    fn skipped_output(&mut self, topic: Topic, bytes: &[u8]) -> PResult<()> {
        let Some(a) = &mut self.atoms else {
            return Ok(());
        };
        if topic != Topic::MdOut {
            return Ok(());
        }
        let (env, m): (Envelope, MdOut) = decode(topic, &self.run_id, bytes)?;
        let n = env.step;
        if crate::extxyz::wanted(n + 1, a.every, self.steps) {
            let t = (n + 1) as f64 * self.dt;
            a.write_skipped(n + 1, t, &m.u, &m.v, &m.f_interior, &m.energy)?;
        }
        Ok(())
    }
}
