//! The three processes' solvers as bus participants: glue between the scene, the numerical crates and
//! the message set. No transport here: the same participants run over Zenoh, in memory and in replay.
//!
//! Serial lock-step scheme (DESIGN §6), particle step n from t_n to t_{n+1}:
//! `correction(n)` (atoms at t_n) → continuum: projected coefficients overwrite the projected set, the
//! atomistic force enters the force set, a_n = M⁻¹(f_int + f_atoms), `coarse(n)` = (d_n, v_n, a_n), advance →
//! bridge: ghost and boundary coarse trajectories by the constant-acceleration predictor, THK history →
//! `md_bc(n)` → md: n_sub velocity-Verlet steps with ghosts = coarse + THK fine part → `md_out(n)` (atoms at
//! t_{n+1}) → bridge: history push, projection, overlap force → `correction(n+1)`. `correction(0)` is
//! built from the initial atoms in `setup/md`.

use crate::scene::{BoundaryType, FormType, KernelType, Mode, PotentialStyle, Scene, SceneError};
use atomistic::bonds::{BondList, Evaluate, Forces};
use atomistic::integrate::{kinetic_energy, VelocityVerlet};
use atomistic::potential::{Harmonic, LennardJones, Morse, PairPotential, PairStyle};
use atomistic::system::{ChainSpec, System};
use bridge::ghost::CoarseField;
use bridge::overlap::OverlapForce;
use bridge::projection::Projection;
use bridge::thk::{HalfLattice, KernelForm, NearField, ThkHistory, ThkKernel};
use bus::{Outgoing, Participant, ParticipantError};
use continuum::integrate::{accelerations, advance, ContinuumState};
use continuum::{
    GaussQuadrature, LinearElastic1d, ParticleSet, RkpmBar, ShapeFunctions, ShapeTable,
};
use schemas::{
    decode, encode, BoundaryKind, Coarse, Correction, Envelope, KernelKind, MdBc, MdEnergy, MdOut,
    Role, SetupBridge, SetupContinuum, SetupMd, Topic,
};

type PResult<T> = Result<T, ParticipantError>;

pub(crate) fn msg<T: serde::Serialize>(
    topic: Topic,
    run_id: &str,
    sender: Role,
    step: u64,
    time: f64,
    body: &T,
) -> PResult<Outgoing> {
    let env = Envelope::new(topic, run_id, sender, step, time);
    Ok(Outgoing {
        topic,
        bytes: encode(topic, &env, body)?,
    })
}

/// The chain's pair potential.
pub fn potential(scene: &Scene) -> Result<PairStyle, SceneError> {
    let p = &scene.md.potential;
    let e = |e: atomistic::AtomisticError| SceneError(format!("key `md.potential`: {e}"));
    Ok(match p.style {
        PotentialStyle::Harmonic => PairStyle::Harmonic(Harmonic::new(p.k, p.r0).map_err(e)?),
        PotentialStyle::Lj => {
            PairStyle::LennardJones(LennardJones::new(p.epsilon, p.sigma).map_err(e)?)
        }
        PotentialStyle::Morse => PairStyle::Morse(Morse::new(p.d0, p.alpha, p.r0).map_err(e)?),
    })
}

/// Linearised nearest-neighbour force constant φ''(a), energy/length².
pub fn linear_k(scene: &Scene) -> Result<f64, SceneError> {
    Ok(potential(scene)?.curvature(scene.lattice_constant()))
}

fn atomistic_units(scene: &Scene) -> atomistic::Units {
    match scene.units {
        crate::scene::UnitsKey::Lj => atomistic::Units::Lj,
        crate::scene::UnitsKey::Metal => atomistic::Units::Metal,
    }
}

/// The particle bar: Cauchy–Born (linearised) modulus E = φ''(a)·a and density ρ = m/a from the chain,
/// stiffness quadrature outside Ω_md (the atoms supply the internal force inside), mass over the whole bar.
pub fn build_bar(scene: &Scene, exclude_md: bool) -> Result<RkpmBar<LinearElastic1d>, SceneError> {
    let c = &scene.continuum;
    let a = scene.lattice_constant();
    let e = |k: &str, e: &dyn std::fmt::Display| SceneError(format!("key `{k}`: {e}"));
    let particles = ParticleSet::uniform_1d(c.x_min, c.x_max, c.spacing, c.support_factor)
        .map_err(|x| e("continuum.spacing", &x))?;
    let (lo, hi) = (scene.md.first as f64 * a, scene.md.last as f64 * a);
    let breaks: Vec<f64> = (0..particles.len())
        .map(|i| particles.position(i)[0])
        .collect();
    let radius = c.support_factor * c.spacing;
    let breaks = GaussQuadrature::refine_near(&breaks, &[c.x_min, c.x_max, lo, hi], radius, 4);
    let exclude = if exclude_md { vec![(lo, hi)] } else { vec![] };
    let stiff = GaussQuadrature::cells_1d(&breaks, c.gauss, &exclude)
        .map_err(|x| e("continuum.gauss", &x))?;
    let mass =
        GaussQuadrature::cells_1d(&breaks, c.gauss, &[]).map_err(|x| e("continuum.gauss", &x))?;
    let k = linear_k(scene)?;
    let material = LinearElastic1d::new(k * a).map_err(|x| e("md.potential", &x))?;
    RkpmBar::new(particles, stiff, &mass, scene.md.mass / a, material)
        .map_err(|x| e("continuum", &x))
}

/// The THK kernel of the scene (for `boundary.type = "thk"`).
pub fn build_kernel(scene: &Scene) -> Result<ThkKernel, SceneError> {
    let b = &scene.boundary;
    let k = linear_k(scene)?;
    let m = scene.md.mass;
    let dt = scene.md_dt();
    let t_c = if b.t_c > 0.0 {
        b.t_c
    } else {
        scene.time.dt * scene.time.steps as f64
    };
    let form = match b.form {
        FormType::Velocity => KernelForm::Velocity,
        FormType::Displacement => KernelForm::Displacement,
    };
    let kernel = match b.kernel {
        // For anharmonic potentials both kernels are those of the linearised chain (k = φ''(a)).
        KernelType::Exact => ThkKernel::exact_chain((k / m).sqrt(), dt, t_c, form),
        KernelType::Numeric => ThkKernel::numeric(&HalfLattice::chain(m, k), dt, t_c, form),
    }
    .map_err(|e| SceneError(format!("key `boundary`: {e}")))?;
    kernel
        .validate()
        .map_err(|e| SceneError(format!("keys `boundary.form`/`boundary.t_c` = {t_c}: {e}")))?;
    Ok(kernel)
}

/// Stability checks named by key: the particle step against the bar's limit, the MD step against the
/// velocity-Verlet limit of the chain, the THK kernel's static gain.
pub fn check_stability(scene: &Scene) -> Result<(), SceneError> {
    let k = linear_k(scene)?;
    if !(k.is_finite() && k > 0.0) {
        return Err(SceneError(format!(
            "key `md.potential`: φ''(a) = {k}: the chain is not stable at a"
        )));
    }
    let md_limit = atomistic::linear::stable_dt(k, scene.md.mass)
        .map_err(|e| SceneError(format!("key `md`: {e}")))?;
    if scene.md_dt() >= md_limit {
        return Err(SceneError(format!(
            "key `md.n_sub` = {}: MD step δt = Δt/n_sub = {:.4} is not below the velocity-Verlet limit {:.4} (2/ω_max)",
            scene.md.n_sub,
            scene.md_dt(),
            md_limit
        )));
    }
    if scene.mode == Mode::Coupled {
        let bar = build_bar(scene, false)?;
        let limit = bar.stable_dt();
        if scene.time.dt > limit {
            return Err(SceneError(format!(
                "key `time.dt` = {}: above the stable limit {:.4} of the particle bar (central difference, 2/ω_max)",
                scene.time.dt, limit
            )));
        }
        // A velocity-form kernel has static gain 1 by construction; a displacement-form one must be
        // checked (the bridge builds the kernel it uses itself).
        if scene.boundary.kind == BoundaryType::Thk && scene.boundary.form == FormType::Displacement
        {
            build_kernel(scene)?;
        }
    }
    Ok(())
}

/// Wagner–Liu packet u(x) (length) for a position x (length).
pub fn packet(scene: &Scene, x: f64) -> f64 {
    let p = &scene.packet;
    let a = scene.lattice_constant();
    let xi = x / a - p.center;
    if xi.abs() > 5.0 * p.sigma {
        return 0.0;
    }
    let h = if p.wavelength > 0.0 {
        p.wavelength
    } else {
        p.sigma / 4.0
    };
    let amp = p.amplitude;
    let uc = amp * (-25f64).exp();
    a * amp / (amp - uc)
        * (1.0 + p.modulation * (2.0 * std::f64::consts::PI * xi / h).cos())
        * (amp * (-(xi / p.sigma).powi(2)).exp() - uc)
}

// ---------------------------------------------------------------------------------------------------
// continuum

/// The `continuum` process.
pub struct ContinuumProc {
    run_id: String,
    units: schemas::Units,
    bar: RkpmBar<LinearElastic1d>,
    state: ContinuumState,
    f_ext: Vec<f64>,
    setup: Option<SetupBridge>,
    dt: f64,
    steps: u64,
    next: u64,
    done: bool,
    supports: Vec<f64>,
}

impl ContinuumProc {
    /// Builds the bar of the scene, at rest.
    pub fn new(scene: &Scene, run_id: &str) -> Result<ContinuumProc, SceneError> {
        let bar = build_bar(scene, true)?;
        let n = bar.len();
        let supports = (0..n).map(|i| bar.particles().support_of(i)[0]).collect();
        Ok(ContinuumProc {
            run_id: run_id.into(),
            units: scene.units(),
            state: ContinuumState::at_rest(n),
            f_ext: vec![0.0; n],
            bar,
            setup: None,
            dt: scene.time.dt,
            steps: scene.time.steps,
            next: 0,
            done: false,
            supports,
        })
    }
}

impl Participant for ContinuumProc {
    fn role(&self) -> Role {
        Role::Continuum
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        Some(vec![Topic::SetupBridge, Topic::Correction])
    }
    fn outputs(&self) -> Vec<Topic> {
        role_outputs(Role::Continuum)
    }
    fn start(&mut self) -> PResult<Vec<Outgoing>> {
        let p = self.bar.particles();
        let body = SetupContinuum {
            units: self.units,
            dim: 1,
            x: p.x.clone(),
            support: self.supports.clone(),
            kernel: KernelKind::CubicBSpline,
            dt: self.dt,
            steps: self.steps,
        };
        Ok(vec![msg(
            Topic::SetupContinuum,
            &self.run_id,
            Role::Continuum,
            0,
            0.0,
            &body,
        )?])
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> PResult<Vec<Outgoing>> {
        match topic {
            Topic::SetupBridge => {
                let (_, s): (Envelope, SetupBridge) = decode(topic, &self.run_id, bytes)?;
                let n = self.bar.len() as u32;
                if let Some(bad) = s
                    .projected_set
                    .iter()
                    .chain(&s.force_set)
                    .chain(&s.coarse_set)
                    .find(|&&i| i >= n)
                {
                    return Err(
                        format!("setup/bridge names particle {bad}, the bar has {n}").into(),
                    );
                }
                self.setup = Some(s);
                Ok(vec![])
            }
            Topic::Correction => {
                let (env, c): (Envelope, Correction) = decode(topic, &self.run_id, bytes)?;
                let s = self
                    .setup
                    .as_ref()
                    .ok_or("correction before setup/bridge")?;
                if env.step != self.next {
                    return Err(format!(
                        "correction for step {} while at step {}",
                        env.step, self.next
                    )
                    .into());
                }
                if c.d.len() != s.projected_set.len()
                    || c.v.len() != s.projected_set.len()
                    || c.force.len() != s.force_set.len()
                {
                    return Err("correction: array lengths do not match setup/bridge".into());
                }
                for (k, &i) in s.projected_set.iter().enumerate() {
                    self.state.d[i as usize] = c.d[k];
                }
                self.f_ext.iter_mut().for_each(|f| *f = 0.0);
                for (k, &i) in s.force_set.iter().enumerate() {
                    self.f_ext[i as usize] = c.force[k];
                }
                accelerations(&self.bar, &self.state.d, &self.f_ext, &mut self.state.a)?;
                let half = 0.5 * self.dt;
                if self.next == 0 {
                    // Start from rest: v_{−½} = v_0 − ½Δt a_0 with v_0 = 0.
                    for (v, a) in self.state.v_half.iter_mut().zip(&self.state.a) {
                        *v = -half * a;
                    }
                }
                for (k, &i) in s.projected_set.iter().enumerate() {
                    let i = i as usize;
                    self.state.v_half[i] = c.v[k] - half * self.state.a[i];
                }
                if self.next == self.steps {
                    self.done = true;
                    return Ok(vec![]);
                }
                let vn: Vec<f64> = self
                    .state
                    .v_half
                    .iter()
                    .zip(&self.state.a)
                    .map(|(v, a)| v + half * a)
                    .collect();
                let pick = |x: &[f64]| {
                    s.coarse_set
                        .iter()
                        .map(|&i| x[i as usize])
                        .collect::<Vec<f64>>()
                };
                let body = Coarse {
                    d: pick(&self.state.d),
                    v: pick(&vn),
                    a: pick(&self.state.a),
                    temperature: vec![],
                    heat_flux: vec![],
                    kinetic: self.bar.kinetic_energy(&vn)?,
                    strain: self.bar.strain_energy(&self.state.d)?,
                };
                let n = self.next;
                let out = msg(
                    Topic::Coarse,
                    &self.run_id,
                    Role::Continuum,
                    n,
                    n as f64 * self.dt,
                    &body,
                )?;
                advance(&mut self.state, self.dt);
                self.next += 1;
                Ok(vec![out])
            }
            other => Err(format!("continuum does not take {other}").into()),
        }
    }
    fn finished(&self) -> bool {
        self.done
    }
    fn steps_done(&self) -> u64 {
        self.next
    }
}

// ---------------------------------------------------------------------------------------------------
// md

/// The `md` process: the chain of Ω_md (coupled) or of the whole body (full-MD reference).
pub struct MdProc {
    run_id: String,
    schema_units: schemas::Units,
    units: atomistic::Units,
    sys: System,
    bonds: BondList<PairStyle>,
    forces: Forces,
    vv: VelocityVerlet,
    /// Atom indices of the real atoms (contiguous).
    real: std::ops::Range<usize>,
    /// Atom indices of the ghosts and of their boundary atoms (left, right).
    ghost: Vec<usize>,
    boundary: Vec<usize>,
    kind: BoundaryType,
    fullmd: bool,
    near: Option<NearField>,
    setup_sent: bool,
    have_setup: bool,
    n_sub: usize,
    dt: f64,
    steps: u64,
    next: u64,
    a: f64,
    k_lin: f64,
    /// φ(a): energy of one bond of the perfect lattice, energy.
    phi_a: f64,
}

impl MdProc {
    /// Builds the chain of the scene with the packet as initial displacement.
    pub fn new(scene: &Scene, run_id: &str) -> Result<MdProc, SceneError> {
        let a = scene.lattice_constant();
        let fullmd = scene.mode == Mode::Fullmd;
        let kind = if fullmd {
            BoundaryType::Fixed
        } else {
            scene.boundary.kind
        };
        let ng = if kind == BoundaryType::Free { 0 } else { 1 };
        let e = |x: atomistic::AtomisticError| SceneError(format!("key `md`: {x}"));
        let mut sys = System::chain_1d(&ChainSpec {
            i_min: scene.md.first,
            i_max: scene.md.last,
            a,
            mass: scene.md.mass,
            ghosts_left: ng,
            ghosts_right: ng,
        })
        .map_err(e)?;
        let n_real = (scene.md.last - scene.md.first + 1) as usize;
        let real = ng..ng + n_real;
        for i in real.clone() {
            let u = packet(scene, sys.x0[i]);
            sys.x[i] = sys.x0[i] + u;
        }
        let (ghost, boundary) = if ng == 1 {
            (vec![0, n_real + 1], vec![1, n_real])
        } else {
            (vec![], vec![])
        };
        let bonds = BondList::nearest_neighbour_chain(&sys, potential(scene)?).map_err(e)?;
        let mut forces = Forces::new(&sys);
        let units = atomistic_units(scene);
        let vv = VelocityVerlet::new(scene.md_dt(), units).map_err(e)?;
        vv.init_forces(&mut sys, &bonds, Evaluate::ForcesAndEnergy, &mut forces)
            .map_err(e)?;
        Ok(MdProc {
            run_id: run_id.into(),
            schema_units: scene.units(),
            units,
            sys,
            bonds,
            forces,
            vv,
            real,
            ghost,
            boundary,
            kind,
            fullmd,
            near: None,
            setup_sent: false,
            have_setup: false,
            n_sub: scene.md.n_sub as usize,
            dt: scene.time.dt,
            steps: scene.time.steps,
            next: 0,
            a,
            k_lin: linear_k(scene)?,
            phi_a: potential(scene)?.energy_force(a).0,
        })
    }

    /// Energies of the real atoms; potential energies are measured from the perfect lattice at rest
    /// (φ(a) per bond subtracted), so that an anharmonic chain's binding energy does not swamp the wave.
    fn energy(&self) -> MdEnergy {
        let n_interior = (self.real.len() - 1) as f64;
        let n_boundary = self.ghost.len() as f64;
        MdEnergy {
            kinetic: kinetic_energy(&self.sys, self.units),
            potential_interior: self.forces.pe_interior - n_interior * self.phi_a,
            potential_boundary: self.forces.pe_boundary - n_boundary * self.phi_a,
        }
    }

    fn flat(&self, f: impl Fn(usize) -> f64) -> Vec<f64> {
        self.real.clone().map(f).collect()
    }

    /// Runs the n_sub MD steps of particle step `self.next` with the boundary condition `bc`
    /// (`None`: ghosts fixed — the full-MD reference). Returns u_b at every sub-step.
    fn run_step(&mut self, bc: Option<&MdBc>) -> PResult<Vec<f64>> {
        let nb = self.boundary.len();
        let n_sub = self.n_sub;
        let mut u_boundary = vec![0.0; n_sub * nb];
        let mut current = vec![vec![0.0; n_sub]; nb];
        let mut fine = [0.0];
        let mut failure: Option<String> = None;
        for s in 1..=n_sub {
            let eval = if s == n_sub {
                Evaluate::ForcesAndEnergy
            } else {
                Evaluate::Forces
            };
            let (ghost, boundary, kind, near) =
                (&self.ghost, &self.boundary, self.kind, self.near.as_ref());
            let ub = &mut u_boundary;
            let cur = &mut current;
            let fail = &mut failure;
            self.vv
                .step(
                    &mut self.sys,
                    &self.bonds,
                    &mut self.forces,
                    eval,
                    s,
                    |_, sys| {
                        for (i, (&g, &b)) in ghost.iter().zip(boundary).enumerate() {
                            let u_b = sys.x[b] - sys.x0[b];
                            ub[(s - 1) * nb + i] = u_b;
                            let u_g = match (kind, bc, near) {
                                (BoundaryType::Thk, Some(bc), Some(near)) => {
                                    cur[i][s - 1] = u_b - bc.boundary_coarse[(s - 1) * nb + i];
                                    let h = [bc.thk_history[(s - 1) * nb + i]];
                                    if let Err(e) = near.ghost_into(s, &cur[i], &h, &mut fine) {
                                        *fail = Some(e.to_string());
                                    }
                                    bc.ghost_coarse[(s - 1) * nb + i] + fine[0]
                                }
                                _ => 0.0,
                            };
                            sys.x[g] = sys.x0[g] + u_g;
                        }
                    },
                )
                .map_err(|e| e.to_string())?;
            if let Some(f) = failure.take() {
                return Err(f.into());
            }
        }
        Ok(u_boundary)
    }

    fn out_message(&mut self, u_boundary: Vec<f64>) -> PResult<Outgoing> {
        let body = MdOut {
            u_boundary,
            u: self.flat(|i| self.sys.x[i] - self.sys.x0[i]),
            v: self.flat(|i| self.sys.v[i]),
            f_interior: self.flat(|i| self.forces.interior[i]),
            energy: self.energy(),
            cell_temperature: vec![],
            accel_max: self
                .real
                .clone()
                .map(|i| {
                    (self.forces.all[i] / self.sys.mass[i] * self.units.force_to_accel()).abs()
                })
                .fold(0.0, f64::max),
            rescale_kinetic: 0.0,
            rescale_momentum_change: 0.0,
        };
        let n = self.next;
        self.next += 1;
        msg(
            Topic::MdOut,
            &self.run_id,
            Role::Md,
            n,
            (n + 1) as f64 * self.dt,
            &body,
        )
    }
}

impl Participant for MdProc {
    fn role(&self) -> Role {
        Role::Md
    }
    fn inputs(&self) -> Option<Vec<Topic>> {
        Some(if self.fullmd {
            vec![]
        } else {
            vec![Topic::SetupBridge, Topic::MdBc]
        })
    }
    fn outputs(&self) -> Vec<Topic> {
        role_outputs(Role::Md)
    }
    fn start(&mut self) -> PResult<Vec<Outgoing>> {
        self.setup_sent = true;
        let body = SetupMd {
            units: self.schema_units,
            dim: 1,
            lattice_constant: self.a,
            atom_id: self.real.clone().map(|i| self.sys.id[i]).collect(),
            x0: self.flat(|i| self.sys.x0[i]),
            mass: self.flat(|i| self.sys.mass[i]),
            boundary: self
                .boundary
                .iter()
                .map(|&b| (b - self.real.start) as u32)
                .collect(),
            ghost_x0: self.ghost.iter().map(|&g| self.sys.x0[g]).collect(),
            dt: self.vv.dt,
            n_sub: self.n_sub as u32,
            linear_k: self.k_lin,
            energy0: self.energy(),
            u0: self.flat(|i| self.sys.x[i] - self.sys.x0[i]),
            v0: self.flat(|i| self.sys.v[i]),
            f0_interior: self.flat(|i| self.forces.interior[i]),
            period: vec![0.0],
        };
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
        if !self.fullmd || !self.setup_sent || self.next >= self.steps {
            return Ok(None);
        }
        self.run_step(None)?;
        Ok(Some(vec![self.out_message(vec![])?]))
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> PResult<Vec<Outgoing>> {
        match topic {
            Topic::SetupBridge => {
                let (_, s): (Envelope, SetupBridge) = decode(topic, &self.run_id, bytes)?;
                if s.boundary == BoundaryKind::Thk {
                    let nf = &s.near_field;
                    if nf.n_ghost != 1 || nf.n_boundary != 1 || nf.coeffs.len() != self.n_sub {
                        return Err(
                            "setup/bridge: the near field does not match n_sub or the chain".into(),
                        );
                    }
                    self.near = Some(NearField {
                        n_ghost: 1,
                        n_boundary: 1,
                        n_sub: self.n_sub,
                        coeffs: nf.coeffs.clone(),
                    });
                }
                self.have_setup = true;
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
                let want = self.n_sub * self.ghost.len();
                if self.kind == BoundaryType::Thk
                    && (bc.ghost_coarse.len() != want
                        || bc.boundary_coarse.len() != want
                        || bc.thk_history.len() != want)
                {
                    return Err(
                        format!("md_bc: arrays must hold n_sub × ghosts = {want} values").into(),
                    );
                }
                let ub = self.run_step(Some(&bc))?;
                Ok(vec![self.out_message(ub)?])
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
}

// ---------------------------------------------------------------------------------------------------
// bridge

struct Coupling {
    coarse_set: Vec<u32>,
    ghost_field: CoarseField,
    boundary_field: CoarseField,
    boundary_table: ShapeTable,
    a2p: AtomsToParticles,
    histories: Vec<ThkHistory>,
    n_sub: usize,
    md_dt: f64,
    dt: f64,
    steps: u64,
    d: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    u_b0: Vec<f64>,
    boundary_coarse: Vec<f64>,
}

/// The `bridge` process.
pub struct BridgeProc {
    run_id: String,
    kind: BoundaryType,
    kernel: Option<ThkKernel>,
    setup_c: Option<SetupContinuum>,
    setup_m: Option<SetupMd>,
    c: Option<Coupling>,
    next_coarse: u64,
    next_out: u64,
    done: bool,
}

pub(crate) fn berr(e: impl std::fmt::Display) -> ParticipantError {
    e.to_string().into()
}

impl BridgeProc {
    /// A bridge for the scene's boundary condition.
    pub fn new(scene: &Scene, run_id: &str) -> Result<BridgeProc, SceneError> {
        let kernel = if scene.boundary.kind == BoundaryType::Thk {
            Some(build_kernel(scene)?)
        } else {
            None
        };
        Ok(BridgeProc {
            run_id: run_id.into(),
            kind: scene.boundary.kind,
            kernel,
            setup_c: None,
            setup_m: None,
            c: None,
            next_coarse: 0,
            next_out: 0,
            done: false,
        })
    }

    fn build(&mut self) -> PResult<Vec<Outgoing>> {
        let (Some(sc), Some(sm)) = (self.setup_c.as_ref(), self.setup_m.as_ref()) else {
            return Ok(vec![]);
        };
        if sc.dim != 1 || sm.dim != 1 {
            return Err("the bridge handles dim = 1 in this version".into());
        }
        let particles = ParticleSet::new(1, sc.x.clone(), sc.support.clone()).map_err(berr)?;
        let n_particles = particles.len();
        let atoms = ShapeFunctions::evaluate(&particles, &sm.x0, false).map_err(berr)?;
        let ghost_table =
            ShapeFunctions::evaluate(&particles, &sm.ghost_x0, false).map_err(berr)?;
        let bx: Vec<f64> = sm.boundary.iter().map(|&b| sm.x0[b as usize]).collect();
        let boundary_table = ShapeFunctions::evaluate(&particles, &bx, false).map_err(berr)?;
        let (lo, hi) = sm
            .x0
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            });
        let projected: Vec<u32> = (0..n_particles)
            .filter(|&i| sc.x[i] - sc.support[i] >= lo && sc.x[i] + sc.support[i] <= hi)
            .map(|i| i as u32)
            .collect();
        let projection =
            Projection::new(atoms.clone(), &sm.mass, &projected, n_particles).map_err(berr)?;
        let overlap = OverlapForce::new(atoms.clone()).map_err(berr)?;
        let mut coarse_set: Vec<u32> = atoms
            .index
            .iter()
            .chain(&ghost_table.index)
            .chain(&boundary_table.index)
            .copied()
            .collect();
        coarse_set.sort_unstable();
        coarse_set.dedup();
        let n_sub = sm.n_sub as usize;
        let near = match (&self.kernel, self.kind) {
            (Some(k), BoundaryType::Thk) => {
                let h = ThkHistory::new(k, &[0.0]).map_err(berr)?;
                let nf = h.near_field(n_sub);
                schemas::NearField {
                    form: match k.form {
                        KernelForm::Velocity => schemas::KernelForm::Velocity,
                        KernelForm::Displacement => schemas::KernelForm::Displacement,
                    },
                    n_ghost: 1,
                    n_boundary: 1,
                    coeffs: nf.coeffs,
                }
            }
            _ => schemas::NearField {
                form: schemas::KernelForm::Velocity,
                n_ghost: 0,
                n_boundary: 0,
                coeffs: vec![],
            },
        };
        let setup = SetupBridge {
            coarse_set: coarse_set.clone(),
            projected_set: projected.clone(),
            force_set: overlap.particles().to_vec(),
            boundary: match self.kind {
                BoundaryType::Thk => BoundaryKind::Thk,
                BoundaryType::Fixed => BoundaryKind::Fixed,
                BoundaryType::Free => BoundaryKind::Free,
            },
            near_field: near,
            thermal_grid: vec![],
        };
        let u_b0 = sm.boundary.iter().map(|&b| sm.u0[b as usize]).collect();
        let nb = sm.boundary.len();
        let mut c = Coupling {
            coarse_set,
            ghost_field: CoarseField::new(ghost_table, n_particles).map_err(berr)?,
            boundary_field: CoarseField::new(boundary_table.clone(), n_particles).map_err(berr)?,
            boundary_table,
            a2p: AtomsToParticles::new(projection, overlap, 1, sm.x0.len()),
            histories: vec![],
            n_sub,
            md_dt: sm.dt,
            dt: sc.dt,
            steps: sc.steps,
            d: vec![0.0; n_particles],
            v: vec![0.0; n_particles],
            a: vec![0.0; n_particles],
            u_b0,
            boundary_coarse: vec![0.0; n_sub * nb],
        };
        let (u0, v0, f0) = (sm.u0.clone(), sm.v0.clone(), sm.f0_interior.clone());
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
    /// Projection of the atoms onto the projected set and the overlap force, with the non-projected
    /// particles' coefficients predicted to the end of the step (`advance`) or as they are.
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
}

impl Participant for BridgeProc {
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
        role_outputs(Role::Bridge)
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
                let n = c.coarse_set.len();
                if m.d.len() != n || m.v.len() != n || m.a.len() != n {
                    return Err(format!(
                        "coarse: arrays must hold the {n} particles of the coarse set"
                    )
                    .into());
                }
                for (k, &i) in c.coarse_set.iter().enumerate() {
                    let i = i as usize;
                    c.d[i] = m.d[k];
                    c.v[i] = m.v[k];
                    c.a[i] = m.a[k];
                }
                let nb = c.u_b0.len();
                let n_sub = c.n_sub;
                let mut ghost_coarse = vec![0.0; n_sub * nb];
                c.ghost_field
                    .trajectory_into(&c.d, &c.v, &c.a, c.md_dt, n_sub, &mut ghost_coarse)
                    .map_err(berr)?;
                c.boundary_field
                    .trajectory_into(&c.d, &c.v, &c.a, c.md_dt, n_sub, &mut c.boundary_coarse)
                    .map_err(berr)?;
                let mut thk_history = vec![0.0; n_sub * nb];
                if let Some(k) = &self.kernel {
                    if c.histories.is_empty() {
                        // Fine-scale part of the boundary atoms at t_0.
                        let mut ubar = vec![0.0; nb];
                        c.boundary_table
                            .interpolate(&c.d, 1, &mut ubar)
                            .ok_or("boundary table")?;
                        for (u0, ub) in c.u_b0.iter().zip(&ubar) {
                            c.histories
                                .push(ThkHistory::new(k, &[u0 - ub]).map_err(berr)?);
                        }
                    }
                    for (i, h) in c.histories.iter().enumerate() {
                        let terms = h.history_terms(n_sub);
                        for s in 0..n_sub {
                            thk_history[s * nb + i] = terms[s];
                        }
                    }
                }
                self.next_coarse += 1;
                let body = MdBc {
                    ghost_coarse,
                    boundary_coarse: c.boundary_coarse.clone(),
                    thk_history,
                    lambda: vec![],
                    heat_in: 0.0,
                    grid_cell_temperature: vec![],
                };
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
                let nb = c.u_b0.len();
                if m.u_boundary.len() != c.n_sub * nb {
                    return Err("md_out: u_boundary must hold n_sub × boundary atoms values".into());
                }
                if !c.histories.is_empty() {
                    let mut fine = vec![0.0; c.n_sub];
                    for (i, h) in c.histories.iter_mut().enumerate() {
                        for (s, f) in fine.iter_mut().enumerate() {
                            *f = m.u_boundary[s * nb + i] - c.boundary_coarse[s * nb + i];
                        }
                        h.push(&fine).map_err(berr)?;
                    }
                }
                let corr = c.correction(&m.u, &m.v, &m.f_interior, true)?;
                self.next_out += 1;
                if self.next_out >= c.steps {
                    self.done = true;
                }
                let n = self.next_out;
                Ok(vec![msg(
                    Topic::Correction,
                    &self.run_id,
                    Role::Bridge,
                    n,
                    n as f64 * c.dt,
                    &corr,
                )?])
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
}

/// What the atoms say about the particles, shared by the 1D and 2D bridges: the mass-weighted projection
/// of the atoms' displacements and velocities onto the projected set and the overlap force.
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

/// The data topics a solver role publishes (without building it).
pub fn role_outputs(role: Role) -> Vec<Topic> {
    match role {
        Role::Continuum => vec![Topic::SetupContinuum, Topic::Coarse],
        Role::Md => vec![Topic::SetupMd, Topic::MdOut],
        Role::Bridge => vec![Topic::SetupBridge, Topic::MdBc, Topic::Correction],
        _ => vec![],
    }
}

/// The participant of `role` for a scene.
pub fn participant(
    scene: &Scene,
    role: Role,
    run_id: &str,
) -> Result<Box<dyn Participant + Send>, SceneError> {
    if let Some(l) = &scene.lattice2d {
        return crate::physics2d::participant(l, role, run_id);
    }
    Ok(match role {
        Role::Continuum => Box::new(ContinuumProc::new(scene, run_id)?),
        Role::Md => Box::new(MdProc::new(scene, run_id)?),
        Role::Bridge => Box::new(BridgeProc::new(scene, run_id)?),
        other => return Err(SceneError(format!("role `{other}` has no solver"))),
    })
}
