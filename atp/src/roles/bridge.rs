//! The `bridge` role: everything between the particles and the atoms, composed from the scene's
//! components — the geometry of Ω_md ([`Region`]: shape tables, the projected set), the boundary
//! ([`Kernels`]: THK histories and the near field), the thermal coupling ([`Thermal`]). Per particle step:
//! `coarse(n)` → ghost and boundary coarse trajectories by the constant-acceleration predictor, THK
//! history terms, thermal grid step and velocity increments → `md_bc(n)`; `md_out(n)` → history push,
//! projection of the atoms onto the projected set, overlap force → `correction(n+1)`. `correction(0)` is
//! built from the initial atoms in `setup/md`.

use super::{berr, msg, put, snapshot_due, snapshot_msg, snapshot_state, PResult};
use crate::components::kernels::{Block, Kernels};
use crate::components::region::Region;
use crate::components::thermal::Thermal;
use crate::scene::Scene;
use bridge::ghost::CoarseField;
use bridge::overlap::OverlapForce;
use bridge::projection::Projection;
use bus::{Outgoing, Participant};
use continuum::{ParticleSet, ShapeTable};
use schemas::{
    decode, BoundaryKind, Coarse, Correction, Envelope, MdBc, MdOut, Role, SetupBridge,
    SetupContinuum, SetupMd, Topic,
};

struct Coupling {
    dim: usize,
    /// Components per atom of the MD messages (the slab: 3, its u_z not seen by the plate).
    mdim: usize,
    coarse_set: Vec<u32>,
    ghost_field: CoarseField,
    boundary_field: CoarseField,
    boundary_table: ShapeTable,
    a2p: AtomsToParticles,
    histories: Vec<Block>,
    kernels: Option<Kernels>,
    /// The finite-temperature boundary's baths, per history block ([`crate::components::kernels::baths`]).
    baths: Vec<Option<bridge::thk::PhononBath>>,
    /// Boltzmann's constant of the scene's units (the baths' k_BT).
    kb: f64,
    thermal: Option<Thermal>,
    masses: Vec<f64>,
    x0: Vec<f64>,
    n_sub: usize,
    md_dt: f64,
    dt: f64,
    steps: u64,
    d: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    temperature: Vec<f64>,
    u_b0: Vec<f64>,
    boundary_coarse: Vec<f64>,
}

/// What a bridge snapshot holds: the steps, the coarse field of the last `coarse`, the THK histories
/// (`None` before the first `coarse`), the phonon baths' states (reservoir and random stream, in
/// [`bridge::thk::BathState::to_bytes`]), the thermal grid. Tables, kernels and baths' matrices are
/// rebuilt from the scene and the recorded setups.
#[derive(serde::Serialize, serde::Deserialize)]
struct BridgeSnapshot {
    next_coarse: u64,
    next_out: u64,
    d: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    temperature: Vec<f64>,
    boundary_coarse: Vec<f64>,
    histories: Option<Vec<bridge::thk::HistoryState>>,
    baths: Vec<Option<Vec<u8>>>,
    thermal: Option<[Vec<f64>; 3]>,
}

/// The `bridge` process.
pub struct BridgeRole {
    run_id: String,
    scene: Scene,
    region: Region,
    /// The chain's kernel, built at construction ([`crate::components::kernels::prepare`]).
    chain_kernel: Option<bridge::thk::ThkKernel>,
    setup_c: Option<SetupContinuum>,
    setup_m: Option<SetupMd>,
    c: Option<Coupling>,
    next_coarse: u64,
    next_out: u64,
    done: bool,
    snapshot_every: u64,
}

impl BridgeRole {
    /// A bridge for the scene; its kernels are built (or checked) now, its tables when both setups are in.
    pub fn new(scene: &Scene, run_id: &str) -> Result<BridgeRole, crate::scene::SceneError> {
        let region = Region::new(scene)?;
        let chain_kernel = crate::components::kernels::prepare(scene, &region)?;
        Ok(BridgeRole {
            run_id: run_id.into(),
            scene: scene.clone(),
            region,
            chain_kernel,
            setup_c: None,
            setup_m: None,
            c: None,
            next_coarse: 0,
            next_out: 0,
            done: false,
            snapshot_every: scene.bus.snapshot_every,
        })
    }

    fn snapshot(&self, n: u64, time: f64) -> PResult<Outgoing> {
        let c = self.c.as_ref().ok_or("snapshot before both setups")?;
        let s = BridgeSnapshot {
            next_coarse: self.next_coarse,
            next_out: self.next_out,
            d: c.d.clone(),
            v: c.v.clone(),
            a: c.a.clone(),
            temperature: c.temperature.clone(),
            boundary_coarse: c.boundary_coarse.clone(),
            histories: (!c.histories.is_empty())
                .then(|| c.histories.iter().map(|b| b.history_state()).collect()),
            baths: c
                .baths
                .iter()
                .map(|b| b.as_ref().map(|b| b.state().to_bytes()))
                .collect(),
            thermal: c.thermal.as_ref().map(|t| t.state()),
        };
        snapshot_msg(Role::Bridge, &self.run_id, n, time, Topic::MdOut, &s)
    }

    fn restore_from(&mut self, s: BridgeSnapshot) -> PResult<()> {
        let c = self
            .c
            .as_mut()
            .ok_or("snapshot: restored before both setups")?;
        if s.next_out == 0 || s.next_out != s.next_coarse || s.next_out >= c.steps {
            return Err(format!(
                "snapshot: steps {} / {} of a {}-step run",
                s.next_coarse, s.next_out, c.steps
            )
            .into());
        }
        put("d", &mut c.d, &s.d)?;
        put("v", &mut c.v, &s.v)?;
        put("a", &mut c.a, &s.a)?;
        put("temperature", &mut c.temperature, &s.temperature)?;
        put(
            "boundary_coarse",
            &mut c.boundary_coarse,
            &s.boundary_coarse,
        )?;
        match (&s.histories, &c.kernels) {
            (None, _) => c.histories.clear(),
            (Some(hs), Some(kernels)) => {
                if c.histories.is_empty() {
                    let ngd = c.mdim * c.ghost_field.n_sites();
                    c.histories = kernels
                        .histories(&vec![0.0; c.u_b0.len()], ngd)
                        .map_err(berr)?;
                }
                if hs.len() != c.histories.len() {
                    return Err(format!(
                        "snapshot: {} THK histories, this run has {}",
                        hs.len(),
                        c.histories.len()
                    )
                    .into());
                }
                for (b, h) in c.histories.iter_mut().zip(hs) {
                    b.restore_history(h).map_err(berr)?;
                }
            }
            (Some(_), None) => return Err("snapshot: THK histories, this run has none".into()),
        }
        if s.baths.len() != c.baths.len() {
            return Err("snapshot: phonon baths of another boundary".into());
        }
        for (b, st) in c.baths.iter_mut().zip(&s.baths) {
            match (b, st) {
                (Some(b), Some(st)) => {
                    let st = bridge::thk::BathState::from_bytes(st).map_err(berr)?;
                    b.restore(&st).map_err(berr)?;
                }
                (None, None) => {}
                _ => return Err("snapshot: phonon baths of another boundary".into()),
            }
        }
        match (&mut c.thermal, &s.thermal) {
            (Some(t), Some(st)) => t.restore(st)?,
            (None, None) => {}
            _ => return Err("snapshot: a thermal coupling of another scene".into()),
        }
        self.next_coarse = s.next_coarse;
        self.next_out = s.next_out;
        Ok(())
    }

    fn build(&mut self) -> PResult<Vec<Outgoing>> {
        let (Some(sc), Some(sm)) = (self.setup_c.as_ref(), self.setup_m.as_ref()) else {
            return Ok(vec![]);
        };
        let (dim, mdim) = (self.region.dim(), self.region.md_dim());
        if sc.dim as usize != dim || sm.dim as usize != mdim {
            return Err(format!(
                "the bridge of this scene needs continuum dim = {dim} and md dim = {mdim} setups (got continuum {}, md {})",
                sc.dim, sm.dim
            )
            .into());
        }
        let period = sm.period.first().copied().unwrap_or(0.0);
        let particles = ParticleSet::new(dim, sc.x.clone(), sc.support.clone()).map_err(berr)?;
        let n_particles = particles.len();
        let table = |x: &[f64]| self.region.table(&particles, &self.region.plane(x), period);
        let atoms = table(&sm.x0)?;
        let ghost_table = table(&sm.ghost_x0)?;
        let bx: Vec<f64> = sm
            .boundary
            .iter()
            .flat_map(|&b| (0..mdim).map(move |d| sm.x0[mdim * b as usize + d]))
            .collect();
        let boundary_table = table(&bx)?;
        let projected = self.region.projected(sc, sm);
        let projection =
            Projection::new(atoms.clone(), &sm.mass, &projected, n_particles).map_err(berr)?;
        let overlap = OverlapForce::new(atoms.clone()).map_err(berr)?;
        let n_sub = sm.n_sub as usize;
        let s = &self.scene;
        // The thermal grid's faces are points of the plane already.
        let plane_table = |x: &[f64]| self.region.table(&particles, x, period);
        let thermal = Thermal::new(s, &self.region, sm, &plane_table)?;
        let coarse_extra: &[u32] = thermal
            .as_ref()
            .map(|t| t.coarse_particles())
            .unwrap_or(&[]);
        let mut coarse_set: Vec<u32> = atoms
            .index
            .iter()
            .chain(&ghost_table.index)
            .chain(&boundary_table.index)
            .chain(coarse_extra)
            .copied()
            .collect();
        coarse_set.sort_unstable();
        coarse_set.dedup();
        let kernels =
            Kernels::build(s, &self.region, sm, self.chain_kernel.take()).map_err(berr)?;
        let baths =
            crate::components::kernels::baths(s, &self.region, kernels.as_ref()).map_err(berr)?;
        let u_b0: Vec<f64> = sm
            .boundary
            .iter()
            .flat_map(|&b| (0..mdim).map(move |d| sm.u0[mdim * b as usize + d]))
            .collect();
        let near_field = Kernels::near_field(kernels.as_ref(), &self.region, n_sub)?;
        let setup = SetupBridge {
            coarse_set: coarse_set.clone(),
            projected_set: projected.clone(),
            force_set: overlap.particles().to_vec(),
            boundary: match s.boundary.kind.as_str() {
                "thk" => BoundaryKind::Thk,
                "free" => BoundaryKind::Free,
                // "coarse" and "fixed": no fine part on the wire.
                _ => BoundaryKind::Fixed,
            },
            near_field,
            thermal_grid: thermal
                .as_ref()
                .map(|t| t.grid_message())
                .unwrap_or_default(),
        };
        let nb = u_b0.len();
        let mut c = Coupling {
            dim,
            mdim,
            coarse_set,
            ghost_field: CoarseField::new(ghost_table, n_particles).map_err(berr)?,
            boundary_field: CoarseField::new(boundary_table.clone(), n_particles).map_err(berr)?,
            boundary_table,
            a2p: AtomsToParticles::new(projection, overlap, dim, dim * sm.mass.len()),
            histories: vec![],
            kernels,
            baths,
            kb: crate::components::kb(s),
            thermal,
            masses: sm.mass.clone(),
            x0: sm.x0.clone(),
            n_sub,
            md_dt: sm.dt,
            dt: sc.dt,
            steps: sc.steps,
            d: vec![0.0; dim * n_particles],
            v: vec![0.0; dim * n_particles],
            a: vec![0.0; dim * n_particles],
            temperature: vec![0.0; n_particles],
            u_b0,
            boundary_coarse: vec![0.0; n_sub * nb],
        };
        let plane = |x: &[f64]| self.region.plane(x);
        let (u0, v0, f0) = (plane(&sm.u0), plane(&sm.v0), plane(&sm.f0_interior));
        let corr = c.correction(&u0, &v0, &f0, false)?;
        self.c = Some(c);
        Ok(vec![
            msg(
                Topic::SetupBridge,
                &self.run_id,
                Role::Bridge,
                0,
                0.0,
                &setup,
            )?,
            msg(Topic::Correction, &self.run_id, Role::Bridge, 0, 0.0, &corr)?,
        ])
    }
}

impl Coupling {
    /// Projection of the atoms onto the projected set and the overlap force, the other particles'
    /// coefficients predicted to the end of the step (`advance`) or as they are.
    fn correction(
        &mut self,
        u: &[f64],
        v: &[f64],
        f: &[f64],
        advance: bool,
    ) -> PResult<Correction> {
        self.a2p
            .correction((&self.d, &self.v, &self.a), self.dt, u, v, f, advance)
    }

    fn coarse(&mut self, m: Coarse) -> PResult<MdBc> {
        let (n, dim) = (self.coarse_set.len(), self.dim);
        let thermal = self.thermal.is_some();
        if m.d.len() != dim * n
            || m.v.len() != dim * n
            || m.a.len() != dim * n
            || (thermal && m.temperature.len() != n)
        {
            return Err(
                format!("coarse: arrays must hold the {n} particles of the coarse set").into(),
            );
        }
        for (k, &i) in self.coarse_set.iter().enumerate() {
            let i = i as usize;
            for d in 0..dim {
                self.d[dim * i + d] = m.d[dim * k + d];
                self.v[dim * i + d] = m.v[dim * k + d];
                self.a[dim * i + d] = m.a[dim * k + d];
            }
            if thermal {
                self.temperature[i] = m.temperature[k];
            }
        }
        let nb = self.u_b0.len();
        let n_sub = self.n_sub;
        let mut ghost_coarse = vec![0.0; n_sub * dim * self.ghost_field.n_sites()];
        let mut boundary_plane = vec![0.0; n_sub * dim * self.boundary_field.n_sites()];
        self.ghost_field
            .trajectory_into(
                &self.d,
                &self.v,
                &self.a,
                self.md_dt,
                n_sub,
                &mut ghost_coarse,
            )
            .map_err(berr)?;
        self.boundary_field
            .trajectory_into(
                &self.d,
                &self.v,
                &self.a,
                self.md_dt,
                n_sub,
                &mut boundary_plane,
            )
            .map_err(berr)?;
        // The slab's atoms: u_z of the coarse field = 0 (plane strain).
        let ghost_coarse = lift(dim, self.mdim, ghost_coarse);
        self.boundary_coarse = lift(dim, self.mdim, boundary_plane);
        // The phonon baths at the continuum's temperature on their face of Γ_md (thermal coupling on).
        if let Some(t) = &self.thermal {
            if let Some(faces) = t.face_temperatures(&self.temperature)? {
                for (bath, tf) in self.baths.iter_mut().zip(faces) {
                    if let Some(bath) = bath {
                        bath.set_kt(self.kb * tf).map_err(berr)?;
                    }
                }
            }
        }
        let mut thk_history = vec![];
        if let Some(kernels) = &self.kernels {
            let ngd = ghost_coarse.len() / n_sub;
            if self.histories.is_empty() {
                // Fine-scale part of the boundary atoms at t_0.
                let mut ubar = vec![0.0; nb / self.mdim * dim];
                self.boundary_table
                    .interpolate(&self.d, dim, &mut ubar)
                    .ok_or("boundary table")?;
                let ubar = lift(dim, self.mdim, ubar);
                let fine0: Vec<f64> = self.u_b0.iter().zip(&ubar).map(|(u, b)| u - b).collect();
                self.histories = kernels.histories(&fine0, ngd).map_err(berr)?;
            }
            thk_history = vec![0.0; n_sub * ngd];
            for (k, b) in self.histories.iter_mut().enumerate() {
                let gk = b.ghosts.len();
                let mut terms = b.terms(n_sub).map_err(berr)?;
                if let Some(Some(bath)) = self.baths.get_mut(k) {
                    // u_g = THK convolution + R: the bath's ghost displacements of the coming sub-steps.
                    bath.add_next_into(&mut terms).map_err(berr)?;
                }
                for s in 0..n_sub {
                    thk_history[s * ngd + b.ghosts.start..s * ngd + b.ghosts.end]
                        .copy_from_slice(&terms[s * gk..(s + 1) * gk]);
                }
            }
        }
        let (lambda, heat_in, grid_cell_temperature) = match self.thermal.as_mut() {
            Some(t) => t.step(&self.temperature, self.dt)?,
            None => (vec![], 0.0, vec![]),
        };
        Ok(MdBc {
            ghost_coarse,
            boundary_coarse: self.boundary_coarse.clone(),
            thk_history,
            lambda,
            heat_in,
            grid_cell_temperature,
        })
    }

    fn md_out(&mut self, m: MdOut) -> PResult<Correction> {
        let nb = self.u_b0.len();
        let na = self.masses.len() * self.mdim;
        if m.u_boundary.len() != self.n_sub * nb
            || m.u.len() != na
            || m.v.len() != na
            || m.f_interior.len() != na
        {
            return Err("md_out: arrays do not match the atoms and boundary of setup/md".into());
        }
        for b in self.histories.iter_mut() {
            let bk = b.boundary.len();
            let mut fine = vec![0.0; self.n_sub * bk];
            for s in 0..self.n_sub {
                for k in 0..bk {
                    let j = s * nb + b.boundary.start + k;
                    fine[s * bk + k] = m.u_boundary[j] - self.boundary_coarse[j];
                }
            }
            b.push(&fine).map_err(berr)?;
        }
        if let Some(t) = self.thermal.as_mut() {
            t.atoms_moved(&self.x0, &m.u, &m.v);
        }
        if self.mdim == self.dim {
            return self.correction(&m.u, &m.v, &m.f_interior, true);
        }
        let plane = |x: &[f64]| crate::components::region::leading(x, self.mdim, self.dim);
        let (u, v, f) = (plane(&m.u), plane(&m.v), plane(&m.f_interior));
        self.correction(&u, &v, &f, true)
    }
}

/// Vectors of `dim` components per site lifted to `mdim` (the extra components 0: the slab's u_z).
fn lift(dim: usize, mdim: usize, x: Vec<f64>) -> Vec<f64> {
    if dim == mdim {
        return x;
    }
    let mut out = vec![0.0; x.len() / dim * mdim];
    for (o, p) in out.chunks_exact_mut(mdim).zip(x.chunks_exact(dim)) {
        o[..dim].copy_from_slice(p);
    }
    out
}

impl Participant for BridgeRole {
    fn role(&self) -> Role {
        Role::Bridge
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        Some(vec![
            Topic::SetupContinuum,
            Topic::SetupMd,
            Topic::Coarse,
            Topic::MdOut,
        ])
    }
    fn outputs(&self) -> Vec<Topic> {
        super::outputs_with_snapshots(Role::Bridge, self.snapshot_every)
    }
    fn start(&mut self) -> PResult<Vec<Outgoing>> {
        Ok(vec![])
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> PResult<Vec<Outgoing>> {
        match topic {
            Topic::SetupContinuum => {
                let (_, s): (Envelope, SetupContinuum) = decode(topic, &self.run_id, bytes)?;
                self.setup_c = Some(s);
                self.build()
            }
            Topic::SetupMd => {
                let (_, s): (Envelope, SetupMd) = decode(topic, &self.run_id, bytes)?;
                self.setup_m = Some(s);
                self.build()
            }
            Topic::Coarse => {
                let (env, m): (Envelope, Coarse) = decode(topic, &self.run_id, bytes)?;
                let c = self.c.as_mut().ok_or("coarse before both setups")?;
                if env.step != self.next_coarse {
                    return Err(format!(
                        "coarse for step {} while at step {}",
                        env.step, self.next_coarse
                    )
                    .into());
                }
                let body = c.coarse(m)?;
                self.next_coarse += 1;
                Ok(vec![msg(
                    Topic::MdBc,
                    &self.run_id,
                    Role::Bridge,
                    env.step,
                    env.time,
                    &body,
                )?])
            }
            Topic::MdOut => {
                let (env, m): (Envelope, MdOut) = decode(topic, &self.run_id, bytes)?;
                let c = self.c.as_mut().ok_or("md_out before both setups")?;
                if env.step != self.next_out || self.next_out >= self.next_coarse {
                    return Err(format!("md_out for step {} out of order", env.step).into());
                }
                let corr = c.md_out(m)?;
                self.next_out += 1;
                if self.next_out >= c.steps {
                    self.done = true;
                }
                let n = self.next_out;
                let out = msg(
                    Topic::Correction,
                    &self.run_id,
                    Role::Bridge,
                    n,
                    n as f64 * c.dt,
                    &corr,
                )?;
                if !self.done && snapshot_due(self.snapshot_every, env.step) {
                    return Ok(vec![out, self.snapshot(env.step, env.time)?]);
                }
                Ok(vec![out])
            }
            other => Err(format!("bridge does not take {other}").into()),
        }
    }
    fn finished(&self) -> bool {
        self.done
    }
    fn steps_done(&self) -> u64 {
        self.next_out
    }
    fn restore(&mut self, bytes: &[u8]) -> PResult<()> {
        let s: BridgeSnapshot = snapshot_state(Role::Bridge, &self.run_id, bytes)?;
        self.restore_from(s)
    }
}

/// What the atoms say about the particles: the mass-weighted projection of the atoms' displacements and
/// velocities onto the projected set and the overlap force.
pub(crate) struct AtomsToParticles {
    pub(crate) projection: Projection,
    pub(crate) overlap: OverlapForce,
    dim: usize,
    scratch_r: Vec<f64>,
}

impl AtomsToParticles {
    /// `atom_dofs` = atoms × dim.
    pub(crate) fn new(
        projection: Projection,
        overlap: OverlapForce,
        dim: usize,
        atom_dofs: usize,
    ) -> Self {
        AtomsToParticles {
            projection,
            overlap,
            dim,
            scratch_r: vec![0.0; atom_dofs],
        }
    }

    /// `correction`: projection of the atoms (u, v_atoms, flat [atom][dim]) onto the projected set and the
    /// overlap force from their interior forces `f`, the other particles' coefficients (d, v, a, all dofs)
    /// predicted to the end of the step by Δt = `dt` (`advance`) or taken as they are.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn correction(
        &mut self,
        (d, v, a): (&[f64], &[f64], &[f64]),
        dt: f64,
        u: &[f64],
        v_atoms: &[f64],
        f: &[f64],
        advance: bool,
    ) -> PResult<Correction> {
        let (d_pred, v_pred): (Vec<f64>, Vec<f64>) = if advance {
            (0..d.len())
                .map(|i| (d[i] + dt * v[i] + 0.5 * dt * dt * a[i], v[i] + dt * a[i]))
                .unzip()
        } else {
            (d.to_vec(), v.to_vec())
        };
        let np = self.dim * self.projection.particles().len();
        let mut wd = vec![0.0; np];
        let mut wv = vec![0.0; np];
        self.projection
            .unprojected(&d_pred, &mut self.scratch_r)
            .map_err(berr)?;
        self.projection
            .project(u, &self.scratch_r, &mut wd)
            .map_err(berr)?;
        self.projection
            .unprojected(&v_pred, &mut self.scratch_r)
            .map_err(berr)?;
        self.projection
            .project(v_atoms, &self.scratch_r, &mut wv)
            .map_err(berr)?;
        let mut force = vec![0.0; self.dim * self.overlap.particles().len()];
        self.overlap.apply(f, &mut force).map_err(berr)?;
        Ok(Correction {
            d: wd,
            v: wv,
            force,
        })
    }
}
