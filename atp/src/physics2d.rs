//! The three processes of a 2D hexagonal-lattice scene ([`crate::scene2d`]) as bus participants (issue 5).
//! Same lock-step scheme and message set as the 1D chain ([`crate::physics`]), with 2D layouts:
//!
//! * `continuum`: a plane-strain RKPM plate periodic along x (period L = M·a), particles on a grid whose
//!   lines include the two boundary rows, cubic B-spline supports, Gauss cells between grid lines, a
//!   Cauchy–Born material computed from the potential; inside Ω_md (between the boundary rows) the
//!   stiffness quadrature is switched off and the atoms supply the internal force (overlap force). With
//!   thermal coupling the plate conducts heat from its held bottom edge.
//! * `md`: the strip (rows 0..rows−1 real, rows 0 and rows−1 the boundary rows) between two ghost rows
//!   (−1 and rows), `lj/cut` nearest neighbours, velocity Verlet; ghosts = coarse field at the ghost
//!   sites (from `md_bc`) + THK fine part: the bridge's history term plus the near field of the current
//!   particle step applied here as soon as the boundary positions of a sub-step exist.
//! * `bridge`: shape tables (periodic) at atoms, ghost and boundary sites; ghost/boundary coarse
//!   trajectories by the constant-acceleration predictor; the static-split THK (per side, dense 2M × 2M
//!   blocks per lag) history; projection and overlap force; thermal grid and velocity factors.
//!
//! fullmd: `md` alone runs the padded strip (ghost rows at both far ends held at their initial sites).
//!
//! Orders: atoms in ascending id ([`Lattice2dScene::atom_id`]: row-major from the bottom); the boundary
//! atoms are row 0 then row rows−1 and the ghosts row −1 then row rows, each row in i order (the kernels'
//! atom order). Near field: `coeffs` holds for the bottom side then the top side n_sub blocks of
//! (2M × 2M) dofs ([x, y] per atom), lag 0 first.

use crate::physics::{berr, msg, role_outputs, AtomsToParticles};
use crate::scene::{Mode, SceneError};
use crate::scene2d::{Boundary2d, Lattice2dScene};
use atomistic::{Group, LjCut, ManyBody, Md, SimBox, System, Units};
use bridge::ghost::CoarseField;
use bridge::overlap::OverlapForce;
use bridge::projection::Projection;
use bridge::thermal::{CellBinning, StripGrid, StripGridParams, VelocityRescale, KB_LJ};
use bridge::thk::{NearField, RowThk, Side, SparseThkHistory, ThkHistory, ThkKernel, ThkKernel2d};
use bus::{Outgoing, Participant, ParticipantError};
use continuum::cauchy_born::{CauchyBornHex, PairLaw};
use continuum::essential::{Essential, EssentialMethod};
use continuum::integrate::{advance, ContinuumState};
use continuum::material2d::PlaneMaterial;
use continuum::{
    gauss_periodic_x, shape_table_periodic_x, Constraint, ParticleSet, PlaneModel, ShapeTable,
};
use schemas::{
    decode, BoundaryKind, Coarse, Correction, Envelope, KernelKind, MdBc, MdEnergy, MdOut, Role,
    SetupBridge, SetupContinuum, SetupMd, Topic,
};

type PResult<T> = Result<T, ParticipantError>;

/// Heat capacity of the classical 2D lattice: 2 k_B per atom (kinetic + potential, two dofs), energy per
/// temperature.
pub const HEAT_CAPACITY_PER_ATOM: f64 = 2.0 * KB_LJ;

/// Geometry shared by the three processes.
#[derive(Debug, Clone)]
pub struct Geometry {
    /// Period L, length.
    pub period: f64,
    /// y of the top boundary row (the bottom one is at 0), length.
    pub y_top: f64,
    /// Particle spacings [h_x, h_y], length.
    pub h: [f64; 2],
    /// Particle columns (one period) and rows.
    pub counts: [usize; 2],
    /// y of the lowest particle row, length.
    pub y_min: f64,
    /// x of the first particle column, length (0 for the strip).
    pub x_min: f64,
}

impl Geometry {
    /// The geometry of a scene; errors name the key (an MD region the plate does not cover).
    pub fn new(s: &Lattice2dScene) -> Result<Geometry, SceneError> {
        let m = s.lattice.atoms_per_row;
        let rows = s.md.rows;
        let h_r = s.row_spacing();
        let y_top = (rows - 1) as f64 * h_r;
        let n = s.continuum.atoms_per_spacing;
        let hx = n as f64 * s.lattice.a;
        let k = (y_top / hx).round().max(1.0);
        let hy = y_top / k;
        let support = s.continuum.support_factor * hy;
        let (below, above) = (s.continuum.below, s.continuum.above);
        // The ghost rows and a support radius around them must lie inside the plate.
        let need = h_r + support;
        for (key, v) in [("continuum.below", below), ("continuum.above", above)] {
            if v < need {
                return Err(SceneError(format!(
                    "key `{key}` = {v}: Ω_md is not covered by particles: the plate must reach at least {need:.3} beyond the boundary row (ghost row {h_r:.3} + one support radius {support:.3})"
                )));
            }
        }
        let j_lo = (below / hy).ceil() as usize;
        let j_hi = (above / hy).ceil() as usize;
        let (x_min, nx) = if s.is_patch() {
            // The patch's corners, the ghost columns one spacing beyond them, and a support radius.
            let c = s.md.columns as i64;
            let r = rows as i64;
            let xs = [
                s.site(0, 0)[0],
                s.site(0, r - 1)[0],
                s.site(c - 1, 0)[0],
                s.site(c - 1, r - 1)[0],
            ];
            let (lo, hi) = xs
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                    (l.min(x), h.max(x))
                });
            let beside = s.continuum.beside;
            let need = s.lattice.a + s.continuum.support_factor * hx;
            if beside < need {
                return Err(SceneError(format!(
                    "key `continuum.beside` = {beside}: Ω_md is not covered by particles: the plate must reach at least {need:.3} beyond the patch (ghost column + one support radius)"
                )));
            }
            let i_lo = ((lo - beside) / hx).floor();
            let i_hi = ((hi + beside) / hx).ceil();
            (i_lo * hx, (i_hi - i_lo) as usize + 1)
        } else {
            (0.0, m / n)
        };
        Ok(Geometry {
            period: if s.is_patch() { 0.0 } else { s.period() },
            y_top,
            h: [hx, hy],
            counts: [nx, j_lo + k as usize + j_hi + 1],
            y_min: -(j_lo as f64) * hy,
            x_min,
        })
    }

    /// The particle set (x fastest).
    pub fn particles(&self, support_factor: f64) -> Result<ParticleSet, SceneError> {
        ParticleSet::grid_2d(
            [self.x_min, self.y_min],
            self.counts,
            self.h,
            support_factor,
        )
        .map_err(|e| SceneError(format!("key `continuum`: {e}")))
    }
}

fn scene_err(key: &str, e: impl std::fmt::Display) -> SceneError {
    SceneError(format!("key `{key}`: {e}"))
}

// ---------------------------------------------------------------------------------------------------
// continuum

/// The `continuum` process of a 2D scene.
pub struct Continuum2dProc {
    run_id: String,
    model: PlaneModel,
    bc: Essential,
    state: ContinuumState,
    f_ext: Vec<f64>,
    setup: Option<SetupBridge>,
    dt: f64,
    steps: u64,
    next: u64,
    done: bool,
    thermal: bool,
    /// Worker threads of the stress update and conduction, built once.
    pool: continuum::Threads,
}

/// The Cauchy–Born material of the scene's lattice and potential.
pub fn cauchy_born(s: &Lattice2dScene) -> Result<CauchyBornHex, SceneError> {
    CauchyBornHex::new(
        s.lattice.a,
        PairLaw::Lj {
            epsilon: s.potential.epsilon,
            sigma: s.potential.sigma,
            cutoff: s.potential.cutoff,
        },
    )
    .map_err(|e| scene_err("potential", e))
}

impl Continuum2dProc {
    /// The plate of the scene, at the initial uniform strain, at rest.
    pub fn new(s: &Lattice2dScene, run_id: &str) -> Result<Continuum2dProc, SceneError> {
        let g = Geometry::new(s)?;
        let c = &s.continuum;
        let particles = g.particles(c.support_factor)?;
        let yb: Vec<f64> = (0..g.counts[1])
            .map(|j| g.y_min + j as f64 * g.h[1])
            .collect();
        let integration = if s.is_patch() {
            // Tensor Gauss cells between the grid lines of the (non-periodic) plate.
            let xb: Vec<f64> = (0..g.counts[0])
                .map(|i| g.x_min + i as f64 * g.h[0])
                .collect();
            let (xi, wi) = continuum::GaussQuadrature::legendre(c.gauss)
                .map_err(|e| scene_err("continuum.gauss", e))?;
            let (mut points, mut weights) = (vec![], vec![]);
            for y in yb.windows(2) {
                for x in xb.windows(2) {
                    let (hx, hy) = (x[1] - x[0], y[1] - y[0]);
                    for (py, wy) in xi.iter().zip(&wi) {
                        for (px, wx) in xi.iter().zip(&wi) {
                            points.push(x[0] + 0.5 * hx * (px + 1.0));
                            points.push(y[0] + 0.5 * hy * (py + 1.0));
                            weights.push(0.25 * hx * hy * wx * wy);
                        }
                    }
                }
            }
            continuum::scni::gauss(
                &particles,
                continuum::Quadrature {
                    points,
                    weights,
                    dim: 2,
                },
                &continuum::ShapeOptions::default(),
            )
            .map_err(|e| scene_err("continuum", e))?
        } else {
            let xb: Vec<f64> = (0..=g.counts[0]).map(|i| i as f64 * g.h[0]).collect();
            gauss_periodic_x(&particles, &xb, &yb, c.gauss, g.period)
                .map_err(|e| scene_err("continuum", e))?
        };
        let cb = cauchy_born(s)?;
        let a = s.lattice.a;
        let density = s.lattice.mass / (a * a * 3f64.sqrt() / 2.0);
        let t0 = if s.thermal.enabled {
            s.md.temperature
        } else {
            0.0
        };
        let mut model = PlaneModel::new(
            particles,
            integration,
            PlaneMaterial::CauchyBorn(cb),
            density,
            g.h[0].min(g.h[1]),
            None,
            t0,
        )
        .map_err(|e| scene_err("continuum", e))?;
        let y_top = g.y_top;
        if s.is_patch() {
            let (cols, rows) = ((s.md.columns - 1) as f64, (s.md.rows - 1) as f64);
            model.exclude_stiffness(|x| {
                let [i, r] = s.sheared(x);
                i > 0.0 && i < cols && r > 0.0 && r < rows
            });
        } else {
            model.exclude_stiffness(|x| x[1] > 0.0 && x[1] < y_top);
        }
        let np = model.particles().len();
        let nx = g.counts[0];
        let bottom: Vec<usize> = (0..nx).collect();
        let top: Vec<usize> = (np - nx..np).collect();
        let sides: Vec<usize> = if s.is_patch() {
            (1..g.counts[1] - 1)
                .flat_map(|j| [j * nx, j * nx + nx - 1])
                .collect()
        } else {
            vec![]
        };
        if s.thermal.enabled {
            model
                .set_conduction(s.thermal.kappa, HEAT_CAPACITY_PER_ATOM / s.lattice.mass)
                .map_err(|e| scene_err("thermal.kappa", e))?;
            let mut hot = bottom.clone();
            if s.thermal.hot_edges == "both" {
                hot.extend_from_slice(&top);
            }
            model
                .hold_temperature(&hot, s.thermal.hot_temperature)
                .map_err(|e| scene_err("thermal.hot_temperature", e))?;
        }
        let constraints: Vec<Constraint> = if c.edges == "held" {
            bottom
                .iter()
                .chain(&top)
                .chain(&sides)
                .flat_map(|&p| {
                    (0..2).map(move |k| Constraint {
                        dof: 2 * p + k,
                        velocity: 0.0,
                        ramp: 0.0,
                    })
                })
                .collect()
        } else {
            vec![]
        };
        // Velocity 0 is constant data: the coefficient method is exact for it (and needs no
        // non-periodic shape evaluation at the edges).
        let bc = Essential::new(&model, &constraints, EssentialMethod::Coefficient)
            .map_err(|e| scene_err("continuum.edges", e))?;
        let limit = model.stable_dt(&bc);
        if s.time.dt > c.dt_safety * limit {
            return Err(SceneError(format!(
                "key `time.dt` = {}: above the plate's stable step {:.4} (× continuum.dt_safety = {})",
                s.time.dt, limit, c.dt_safety
            )));
        }
        let mut state = ContinuumState::at_rest(2 * np);
        for p in 0..np {
            let x = model.particles().position(p);
            let u = s.strained([x[0], x[1]]);
            state.d[2 * p] = u[0];
            state.d[2 * p + 1] = u[1];
        }
        Ok(Continuum2dProc {
            run_id: run_id.into(),
            f_ext: vec![0.0; 2 * np],
            model,
            bc,
            state,
            setup: None,
            dt: s.time.dt,
            steps: s.time.steps,
            next: 0,
            done: false,
            thermal: s.thermal.enabled,
            pool: continuum::Threads::new(s.threads).map_err(|e| scene_err("threads", e))?,
        })
    }

    fn correction(&mut self, c: Correction) -> PResult<Vec<Outgoing>> {
        let s = self
            .setup
            .as_ref()
            .ok_or("correction before setup/bridge")?;
        let (np, nf) = (s.projected_set.len(), s.force_set.len());
        if c.d.len() != 2 * np || c.v.len() != 2 * np || c.force.len() != 2 * nf {
            return Err("correction: array lengths do not match setup/bridge".into());
        }
        for (k, &i) in s.projected_set.iter().enumerate() {
            let i = i as usize;
            self.state.d[2 * i] = c.d[2 * k];
            self.state.d[2 * i + 1] = c.d[2 * k + 1];
        }
        self.f_ext.iter_mut().for_each(|f| *f = 0.0);
        for (k, &i) in s.force_set.iter().enumerate() {
            let i = i as usize;
            self.f_ext[2 * i] = c.force[2 * k];
            self.f_ext[2 * i + 1] = c.force[2 * k + 1];
        }
        let (dt, n) = (self.dt, self.next);
        let half = 0.5 * dt;
        let mut a = std::mem::take(&mut self.state.a);
        let (model, d) = (&mut self.model, &self.state.d);
        self.pool
            .install(|| model.internal_force(d, dt, n, &mut a))
            .map_err(berr)?;
        let mass = self.model.lumped_mass();
        for (k, ak) in a.iter_mut().enumerate() {
            *ak = (*ak + self.f_ext[k]) / mass[k / 2];
        }
        if n == 0 {
            // Start from rest: v_{−½} = v_0 − ½Δt a_0 with v_0 = 0.
            for (v, ak) in self.state.v_half.iter_mut().zip(&a) {
                *v = -half * ak;
            }
            for c in self.bc.constraints() {
                self.state.v_half[c.dof] = 0.0;
            }
        }
        self.bc
            .apply(&mut a, &self.state.v_half, n as f64 * dt + half, dt);
        for (k, &i) in s.projected_set.iter().enumerate() {
            let i = i as usize;
            for d in 0..2 {
                self.state.v_half[2 * i + d] = c.v[2 * k + d] - half * a[2 * i + d];
            }
        }
        self.state.a = a;
        if n == self.steps {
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
        let pick = |x: &[f64]| -> Vec<f64> {
            s.coarse_set
                .iter()
                .flat_map(|&i| [x[2 * i as usize], x[2 * i as usize + 1]])
                .collect()
        };
        let temperature = if self.thermal {
            let t = self.model.particle_temperatures();
            s.coarse_set.iter().map(|&i| t[i as usize]).collect()
        } else {
            vec![]
        };
        let body = Coarse {
            d: pick(&self.state.d),
            v: pick(&vn),
            a: pick(&self.state.a),
            temperature,
            heat_flux: vec![],
            kinetic: self.model.kinetic_energy(&vn),
            strain: self.model.stress_work(),
        };
        let out = msg(
            Topic::Coarse,
            &self.run_id,
            Role::Continuum,
            n,
            n as f64 * dt,
            &body,
        )?;
        advance(&mut self.state, dt);
        if self.thermal {
            // Explicit conduction, sub-cycled below its stable step.
            let model = &mut self.model;
            let sub = (dt / (0.9 * model.conduction_dt())).ceil().max(1.0) as usize;
            self.pool.install(|| {
                for _ in 0..sub {
                    model.conduct(dt / sub as f64);
                }
            });
        }
        self.next += 1;
        Ok(vec![out])
    }
}

impl Participant for Continuum2dProc {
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
        let p = self.model.particles();
        let body = SetupContinuum {
            units: schemas::Units::Lj,
            dim: 2,
            x: p.x.clone(),
            support: p.support.clone(),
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
                let n = self.model.particles().len() as u32;
                if let Some(bad) = s
                    .projected_set
                    .iter()
                    .chain(&s.force_set)
                    .chain(&s.coarse_set)
                    .find(|&&i| i >= n)
                {
                    return Err(
                        format!("setup/bridge names particle {bad}, the plate has {n}").into(),
                    );
                }
                self.setup = Some(s);
                Ok(vec![])
            }
            Topic::Correction => {
                let (env, c): (Envelope, Correction) = decode(topic, &self.run_id, bytes)?;
                if env.step != self.next {
                    return Err(format!(
                        "correction for step {} while at step {}",
                        env.step, self.next
                    )
                    .into());
                }
                self.correction(c)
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

/// The lattice points (i, r) of the MD process and their groups: the strip (rows −1..=rows, ghosts at the
/// ends) or the patch (its atoms and the ring of ghosts around it), or in fullmd the padded region with a
/// held outer ring.
pub fn layout(s: &Lattice2dScene) -> Vec<(i64, i64, Group)> {
    let rows = s.md.rows as i64;
    let fullmd = s.mode == Mode::Fullmd;
    let p = if fullmd { s.pad_rows() as i64 } else { 0 };
    let mut pts = vec![];
    if s.is_patch() {
        let c = s.md.columns as i64;
        if fullmd {
            for r in -p - 1..=rows + p {
                for i in -p - 1..=c + p {
                    let ring = r == -p - 1 || r == rows + p || i == -p - 1 || i == c + p;
                    pts.push((i, r, if ring { Group::Ghost } else { Group::Real }));
                }
            }
        } else {
            for r in 0..rows {
                for i in 0..c {
                    let (_, edge) = s.in_patch(i, r);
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
        let m = s.lattice.atoms_per_row as i64;
        let (r_lo, r_hi) = (-p - 1, rows + p);
        for r in r_lo..=r_hi {
            let g = if r == r_lo || r == r_hi {
                Group::Ghost
            } else if !fullmd && (r == 0 || r == rows - 1) {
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

/// The `md` process of a 2D scene: the coupled strip or the padded reference.
pub struct Md2dProc {
    run_id: String,
    md: Md,
    a: f64,
    period: f64,
    fullmd: bool,
    kind: Boundary2d,
    /// Ids of the real atoms (Real and Boundary), ascending; their reference sites.
    real_ids: Vec<i64>,
    x0: Vec<f64>,
    masses: Vec<f64>,
    /// Positions (into the real atoms) of the boundary atoms, bottom row then top row.
    boundary: Vec<u32>,
    b_sites: Vec<f64>,
    g_sites: Vec<f64>,
    /// Ghost displacement held in fullmd / the strain's ghost displacement at MD step 0.
    near: Vec<NearField>,
    cells: Option<VelocityRescale>,
    have_setup: bool,
    setup_sent: bool,
    n_sub: usize,
    dt: f64,
    steps: u64,
    next: u64,
    pe_ref: f64,
    eps: f64,
    sigma: f64,
    rc: f64,
}

fn lj_pair_force(eps: f64, sigma: f64, d: [f64; 2]) -> [f64; 2] {
    let r2 = d[0] * d[0] + d[1] * d[1];
    let s6 = (sigma * sigma / r2).powi(3);
    // f on the first atom of d = x_1 − x_2: 24ε(2s¹² − s⁶)/r² · d.
    let f = 24.0 * eps * (2.0 * s6 * s6 - s6) / r2;
    [f * d[0], f * d[1]]
}

impl Md2dProc {
    /// The strip of the scene with the packet (and strain) as initial displacement.
    pub fn new(s: &Lattice2dScene, run_id: &str) -> Result<Md2dProc, SceneError> {
        let fullmd = s.mode == Mode::Fullmd;
        let pts = layout(s);
        let periodic = !s.is_patch();
        let (mut x0, mut x, mut group, mut ids) = (vec![], vec![], vec![], vec![]);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &(i, r, g) in &pts {
            let site = s.site(i, r);
            let e = s.strained(site);
            let p = s.packet(i, r);
            x0.extend_from_slice(&site);
            let xx = site[0] + e[0] + p[0];
            x.extend_from_slice(&[
                if periodic {
                    xx.rem_euclid(s.period())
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
            ids.push(s.atom_id(i, r));
        }
        let n = group.len();
        let e = |x: atomistic::AtomisticError| SceneError(format!("key `md`: {x}"));
        let bx = if periodic {
            SimBox::new(
                2,
                [0.0, lo[1] - 2.0, -0.5],
                [s.period(), hi[1] + 2.0, 0.5],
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
                LjCut::new(
                    1,
                    s.potential.epsilon,
                    s.potential.sigma,
                    s.potential.cutoff,
                    false,
                )
                .map_err(e)?,
            ))
        };
        // Energy of the perfect lattice (the zero of the potential energies reported).
        let reference = System::new(
            2,
            x0.clone(),
            vec![s.lattice.mass; n],
            vec![Group::Real; n],
            ids.clone(),
        )
        .map_err(e)?;
        let mut md_ref =
            Md::new(reference, bx, Units::Lj, pot()?, s.md.skin, s.md_dt(), 1).map_err(e)?;
        md_ref.forces(true);
        let pe_ref = md_ref.pe;
        let mut sys = System::new(2, x0, vec![s.lattice.mass; n], group.clone(), ids).map_err(e)?;
        sys.x = x;
        if s.md.temperature > 0.0 {
            // Velocities at 2T (equipartition with the potential energy brings the lattice near T), drawn
            // over the integrated atoms only.
            let real: Vec<usize> = (0..n).filter(|&i| group[i] != Group::Ghost).collect();
            let mut sub = System::new(
                2,
                real.iter()
                    .flat_map(|&i| [sys.x0[2 * i], sys.x0[2 * i + 1]])
                    .collect(),
                vec![s.lattice.mass; real.len()],
                vec![Group::Real; real.len()],
                real.iter().map(|&i| sys.id[i]).collect(),
            )
            .map_err(e)?;
            atomistic::create_velocities(&mut sub, Units::Lj, 2.0 * s.md.temperature, s.md.seed);
            for (k, &i) in real.iter().enumerate() {
                sys.v[2 * i] = sub.v[2 * k];
                sys.v[2 * i + 1] = sub.v[2 * k + 1];
            }
        }
        let md = Md::new(sys, bx, Units::Lj, pot()?, s.md.skin, s.md_dt(), s.threads).map_err(e)?;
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
        let (b_sites, g_sites) = if fullmd {
            (vec![], vec![])
        } else {
            let sorted = |want: Group| {
                let mut v: Vec<(i64, [f64; 2])> = pts
                    .iter()
                    .filter(|p| p.2 == want)
                    .map(|&(i, r, _)| (s.atom_id(i, r), s.site(i, r)))
                    .collect();
                v.sort_by_key(|p| p.0);
                v.into_iter().flat_map(|p| p.1).collect::<Vec<f64>>()
            };
            (sorted(Group::Boundary), sorted(Group::Ghost))
        };
        let nr = real_ids.len();
        Ok(Md2dProc {
            run_id: run_id.into(),
            md,
            a: s.lattice.a,
            period: if periodic { s.period() } else { 0.0 },
            fullmd,
            kind: s.boundary_kind()?,
            real_ids,
            x0: x0r,
            masses: vec![s.lattice.mass; nr],
            boundary,
            b_sites,
            g_sites,
            near: vec![],
            cells: None,
            have_setup: false,
            setup_sent: false,
            n_sub: s.md.n_sub as usize,
            dt: s.time.dt,
            steps: s.time.steps,
            next: 0,
            pe_ref,
            eps: s.potential.epsilon,
            sigma: s.potential.sigma,
            rc: s.potential.cutoff,
        })
    }

    /// Median wall time of one force computation of the strip over `repeats` evaluations, seconds (for
    /// `atp bench thk2d`: the cost the THK is compared with).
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

    /// (u, v, wrapped positions) of the real atoms, ascending id.
    fn real_state(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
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
        // Positions as the bridge forms them from setup/md and md_out (x0 + u, wrapped), so that both
        // processes bin every atom into the same rescaling cell, bit for bit.
        let x = self
            .x0
            .iter()
            .zip(&u)
            .enumerate()
            .map(|(k, (x0, u))| {
                let p = x0 + u;
                if k % 2 == 0 && self.period > 0.0 {
                    p.rem_euclid(self.period)
                } else {
                    p
                }
            })
            .collect();
        (u, v, x)
    }

    /// Total forces on the real atoms and the real–real part (total minus the pair forces from ghosts),
    /// ascending id, force.
    fn real_forces(&self) -> (Vec<f64>, Vec<f64>) {
        let groups = self.md.groups_by_id();
        let f_all = self.md.forces_by_id();
        let x_all = self.md.positions_by_id();
        let ghosts: Vec<usize> = (0..groups.len())
            .filter(|&k| groups[k] == Group::Ghost)
            .collect();
        let (mut total, mut interior) = (vec![], vec![]);
        let (l, rc2) = (self.period, self.rc * self.rc);
        for (k, g) in groups.iter().enumerate() {
            if *g == Group::Ghost {
                continue;
            }
            let f = [f_all[2 * k], f_all[2 * k + 1]];
            total.extend_from_slice(&f);
            let mut fi = f;
            if *g == Group::Boundary || self.fullmd {
                for &q in &ghosts {
                    let mut d = [
                        x_all[2 * k] - x_all[2 * q],
                        x_all[2 * k + 1] - x_all[2 * q + 1],
                    ];
                    if l > 0.0 {
                        d[0] -= l * (d[0] / l).round();
                    }
                    if d[0] * d[0] + d[1] * d[1] < rc2 {
                        let p = lj_pair_force(self.eps, self.sigma, d);
                        fi[0] -= p[0];
                        fi[1] -= p[1];
                    }
                }
            }
            interior.extend_from_slice(&fi);
        }
        (total, interior)
    }

    fn energy(&self, v: &[f64]) -> MdEnergy {
        let kinetic = 0.5
            * v.chunks_exact(2)
                .zip(&self.masses)
                .map(|(v, m)| m * (v[0] * v[0] + v[1] * v[1]))
                .sum::<f64>();
        MdEnergy {
            kinetic,
            potential_interior: self.md.pe - self.pe_ref,
            potential_boundary: 0.0,
        }
    }

    /// Runs the n_sub MD steps of the current particle step with `bc` (`None`: fullmd, ghosts held).
    /// Returns the boundary atoms' total displacements at every sub-step, `[s][boundary][x, y]`.
    fn run_step(&mut self, bc: Option<&MdBc>) -> PResult<Vec<f64>> {
        let n_sub = self.n_sub;
        let nb = self.b_sites.len();
        let ng = self.g_sites.len();
        let mut u_boundary = vec![0.0; n_sub * nb];
        // Per near-field block: the boundary fine history of the current step, flat [s][dof].
        let mut current: Vec<Vec<f64>> = self
            .near
            .iter()
            .map(|nf| vec![0.0; n_sub * nf.n_boundary])
            .collect();
        let mut fine = vec![0.0; ng];
        let mut gx = vec![0.0; ng];
        let (kind, near) = (self.kind, &self.near);
        let (b_sites, g_sites) = (&self.b_sites, &self.g_sites);
        for s in 1..=n_sub {
            let eflag = s == n_sub;
            let ub = &mut u_boundary;
            let cur = &mut current;
            let fine = &mut fine;
            let gx = &mut gx;
            let result = self.md.step_with(eflag, |md| {
                let Some(bc) = bc else { return Ok(()) };
                let (xb, _) = md.state_in_group(Group::Boundary);
                let row = &mut ub[(s - 1) * nb..s * nb];
                for ((u, x), s0) in row.iter_mut().zip(&xb).zip(b_sites) {
                    *u = x - s0;
                }
                let coarse_g = &bc.ghost_coarse[(s - 1) * ng..s * ng];
                for ((o, s0), c) in gx.iter_mut().zip(g_sites).zip(coarse_g) {
                    *o = s0 + c;
                }
                if kind == Boundary2d::Thk {
                    // Block k maps boundary dofs [k·nb_k, (k+1)·nb_k) to ghost dofs [k·ng_k, (k+1)·ng_k).
                    for (k, nf) in near.iter().enumerate() {
                        let (gk, bk) = (nf.n_ghost, nf.n_boundary);
                        let br = k * bk..(k + 1) * bk;
                        let cb =
                            &bc.boundary_coarse[(s - 1) * nb + br.start..(s - 1) * nb + br.end];
                        let c = &mut cur[k][(s - 1) * bk..s * bk];
                        for ((f, u), cb) in c.iter_mut().zip(&row[br.clone()]).zip(cb) {
                            *f = u - cb;
                        }
                        let gr = k * gk..(k + 1) * gk;
                        let h = &bc.thk_history[(s - 1) * ng + gr.start..(s - 1) * ng + gr.end];
                        nf.ghost_into(s, &cur[k], h, &mut fine[..gk]).map_err(|e| {
                            atomistic::AtomisticError::Unsupported(format!("THK near field: {e}"))
                        })?;
                        for (o, f) in gx[gr].iter_mut().zip(fine.iter()) {
                            *o += f;
                        }
                    }
                }
                md.set_ghost_positions(gx, None)
            });
            result.map_err(|e| e.to_string())?;
        }
        Ok(u_boundary)
    }

    fn out_message(&mut self, u_boundary: Vec<f64>, rescale: (f64, f64)) -> PResult<Outgoing> {
        let (u, v, x) = self.real_state();
        let (total, interior) = self.real_forces();
        let accel_max = total
            .chunks_exact(2)
            .zip(&self.masses)
            .map(|(f, m)| (f[0] * f[0] + f[1] * f[1]).sqrt() / m)
            .fold(0.0, f64::max);
        let cell_temperature = match &self.cells {
            Some(c) => c
                .temperatures(&x, &self.masses, &v, KB_LJ)
                .map_err(berr)?
                .into_iter()
                .map(|t| t.unwrap_or(0.0))
                .collect(),
            None => vec![],
        };
        let body = MdOut {
            u_boundary,
            energy: self.energy(&v),
            u,
            v,
            f_interior: interior,
            cell_temperature,
            accel_max,
            rescale_kinetic: rescale.0,
            rescale_momentum_change: rescale.1,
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

    /// Applies the cells' velocity factors; returns (ΔK realised, largest cell momentum change).
    fn rescale(&mut self, lambda: &[f64]) -> PResult<(f64, f64)> {
        let Some(cells) = &self.cells else {
            return if lambda.is_empty() {
                Ok((0.0, 0.0))
            } else {
                Err("md_bc carries velocity factors but setup/bridge has no thermal cells".into())
            };
        };
        let (_, mut v, x) = self.real_state();
        let report = cells
            .apply_increments(&x, &self.masses, &mut v, lambda)
            .map_err(berr)?;
        // Write back into the engine (ascending id → internal index).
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
        Ok((report.realised.iter().sum(), report.momentum_change_max))
    }
}

impl Participant for Md2dProc {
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
        let (u, v, _) = self.real_state();
        let (_, interior) = self.real_forces();
        let ghost_x0 = self.g_sites.clone();
        let body = SetupMd {
            units: schemas::Units::Lj,
            dim: 2,
            lattice_constant: self.a,
            atom_id: self.real_ids.clone(),
            x0: self.x0.clone(),
            mass: self.masses.clone(),
            boundary: self.boundary.clone(),
            ghost_x0,
            dt: self.md.dt,
            n_sub: self.n_sub as u32,
            linear_k: 0.0,
            energy0: self.energy(&v),
            u0: u,
            v0: v,
            f0_interior: interior,
            period: vec![self.period, 0.0],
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
        Ok(Some(vec![self.out_message(vec![], (0.0, 0.0))?]))
    }
    fn handle(&mut self, topic: Topic, bytes: &[u8]) -> PResult<Vec<Outgoing>> {
        match topic {
            Topic::SetupBridge => {
                let (_, s): (Envelope, SetupBridge) = decode(topic, &self.run_id, bytes)?;
                if s.boundary == BoundaryKind::Thk {
                    // Blocks of n_sub × (n_ghost × n_boundary) coefficients that tile the ghost and
                    // boundary dofs in order (the strip: bottom and top; the patch: one block).
                    let nf = &s.near_field;
                    let (gk, bk) = (nf.n_ghost as usize, nf.n_boundary as usize);
                    let block = self.n_sub * gk * bk;
                    let blocks = nf.coeffs.len().checked_div(block).unwrap_or(0);
                    if block == 0
                        || blocks * block != nf.coeffs.len()
                        || blocks * gk != self.g_sites.len()
                        || blocks * bk != self.b_sites.len()
                    {
                        return Err(format!(
                            "setup/bridge: the near field ({} coefficients of {gk} × {bk} blocks) does not tile the {} ghost and {} boundary dofs over n_sub = {}",
                            nf.coeffs.len(),
                            self.g_sites.len(),
                            self.b_sites.len(),
                            self.n_sub
                        )
                        .into());
                    }
                    self.near = (0..blocks)
                        .map(|k| NearField {
                            n_ghost: gk,
                            n_boundary: bk,
                            n_sub: self.n_sub,
                            coeffs: nf.coeffs[k * block..(k + 1) * block].to_vec(),
                        })
                        .collect();
                }
                if !s.thermal_grid.is_empty() {
                    let g = &s.thermal_grid;
                    if g.len() != 6 || g[4] < 1.0 || g[5] < 1.0 {
                        return Err(
                            "setup/bridge: thermal_grid must be [x0, y0, lx, ly, nx, ny]".into(),
                        );
                    }
                    self.cells = Some(VelocityRescale {
                        cells: CellBinning {
                            origin: [g[0], g[1]],
                            lengths: [g[2], g[3]],
                            cells: [g[4] as usize, g[5] as usize],
                        },
                        dim: 2,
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
                let (wg, wb) = (
                    self.n_sub * self.g_sites.len(),
                    self.n_sub * self.b_sites.len(),
                );
                if bc.ghost_coarse.len() != wg
                    || bc.boundary_coarse.len() != wb
                    || (self.kind == Boundary2d::Thk && bc.thk_history.len() != wg)
                {
                    return Err(format!(
                        "md_bc: arrays must hold n_sub × ghosts × 2 = {wg} (ghost) and n_sub × boundary atoms × 2 = {wb} (boundary) values"
                    )
                    .into());
                }
                let rescale = self.rescale(&bc.lambda)?;
                let ub = self.run_step(Some(&bc))?;
                Ok(vec![self.out_message(ub, rescale)?])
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

/// The kernels of the scene's boundary.
enum Kernels {
    /// Strip: bottom and top interfaces, periodic rows.
    Strip(ThkKernel2d, ThkKernel2d),
    /// Patch: one dense displacement-form kernel over every ghost and boundary dof.
    Patch(ThkKernel),
}

/// A THK history and the ghost and boundary dofs it maps.
struct Block {
    hist: BlockHist,
    ghosts: std::ops::Range<usize>,
    boundary: std::ops::Range<usize>,
}

enum BlockHist {
    Row(RowThk),
    /// The patch: only the (ghost, boundary) pairs of each ghost's own edge are non-zero.
    Sparse(SparseThkHistory),
}

/// The closed patch's THK kernel (displacement form, all ghosts × all boundary atoms, ascending id as in
/// setup/md): each edge uses the strip's kernel of its orientation — bottom edge (ghost row −1) the bottom
/// kernel, top edge the top kernel, the left 60° edge (ghost column i = −1) the top kernel and the right
/// edge (i = S) the bottom kernel, rotated by −60° (the lattice maps to itself; sheared labels
/// (i, r) → (i + r, −i)). Offsets that run past an edge's end are lumped onto its end atom, so every
/// ghost's static gain stays I. Corner ghosts (S, −1) and (−1, rows) belong to the bottom and top edges.
pub(crate) fn patch_kernel(
    s: &Lattice2dScene,
    kb: &ThkKernel2d,
    kt: &ThkKernel2d,
    sm: &SetupMd,
) -> Result<ThkKernel, String> {
    let label = |x: &[f64]| {
        let [i, r] = s.sheared([x[0], x[1]]);
        (i.round() as i64, r.round() as i64)
    };
    let ghosts: Vec<(i64, i64)> = sm.ghost_x0.chunks_exact(2).map(label).collect();
    let boundary: Vec<(i64, i64)> = sm
        .boundary
        .iter()
        .map(|&b| label(&sm.x0[2 * b as usize..2 * b as usize + 2]))
        .collect();
    let index: std::collections::BTreeMap<(i64, i64), usize> =
        boundary.iter().enumerate().map(|(k, &p)| (p, k)).collect();
    let (c, rows) = (s.md.columns as i64, s.md.rows as i64);
    let (eb, et) = (kb.effective_displacement(), kt.effective_displacement());
    let lags = eb.len() / (4 * kb.n_offsets());
    if et.len() / (4 * kt.n_offsets()) != lags {
        return Err("patch kernel: the bottom and top kernels have different lags".into());
    }
    let (ng, nb) = (2 * ghosts.len(), 2 * boundary.len());
    let mut coeffs = vec![0.0; lags * ng * nb];
    // Q = R(−60°): u' = Q u; a block E in the rotated frame acts as Qᵀ E Q.
    let (c6, s6) = (0.5, 3f64.sqrt() / 2.0);
    let q = [c6, s6, -s6, c6];
    let rotate = |e: &[f64]| -> [f64; 4] {
        // Qᵀ E Q.
        let eq = [
            e[0] * q[0] + e[1] * q[2],
            e[0] * q[1] + e[1] * q[3],
            e[2] * q[0] + e[3] * q[2],
            e[2] * q[1] + e[3] * q[3],
        ];
        [
            q[0] * eq[0] + q[2] * eq[2],
            q[0] * eq[1] + q[2] * eq[3],
            q[1] * eq[0] + q[3] * eq[2],
            q[1] * eq[1] + q[3] * eq[3],
        ]
    };
    for (g, &(i, r)) in ghosts.iter().enumerate() {
        // (kernel, rotated, along-edge position of the ghost, boundary atom of along-edge position t).
        let (k, e, rot, tg, len): (&ThkKernel2d, &[f64], bool, i64, i64) = if r == -1 {
            (kb, &eb, false, i, c)
        } else if r == rows {
            (kt, &et, false, i, c)
        } else if i == -1 {
            (kt, &et, true, r - 1, rows)
        } else if i == c {
            (kb, &eb, true, c + r, rows)
        } else {
            return Err(format!("patch kernel: ghost ({i}, {r}) is on no edge"));
        };
        let atom = |t: i64| -> (i64, i64) {
            let t = t.clamp(0, len - 1);
            if r == -1 {
                (t, 0)
            } else if r == rows {
                (t, rows - 1)
            } else if i == -1 {
                (0, t)
            } else {
                (c - 1, t)
            }
        };
        let no = k.n_offsets();
        for (oi, &j) in k.offsets.iter().enumerate() {
            // Boundary along-edge position: t_g − j (right edge: i'_b = S − 1 + r_b).
            let t = if r == -1 || r == rows || i == -1 {
                tg - j
            } else {
                tg - j - (c - 1)
            };
            let bk = *index
                .get(&atom(t))
                .ok_or_else(|| format!("patch kernel: no boundary atom at {:?}", atom(t)))?;
            for lag in 0..lags {
                let blk = &e[(lag * no + oi) * 4..(lag * no + oi) * 4 + 4];
                let b4 = if rot {
                    rotate(blk)
                } else {
                    [blk[0], blk[1], blk[2], blk[3]]
                };
                let base = lag * ng * nb;
                for a in 0..2 {
                    for d in 0..2 {
                        coeffs[base + (2 * g + a) * nb + 2 * bk + d] += b4[2 * a + d];
                    }
                }
            }
        }
    }
    let k = ThkKernel {
        form: bridge::thk::KernelForm::Displacement,
        dt: kb.dt,
        coeffs,
        n_ghost: ng,
        n_boundary: nb,
        components: 2,
    };
    k.validate().map_err(|e| format!("patch kernel: {e}"))?;
    Ok(k)
}

/// Thermal side of the bridge.
struct Thermal {
    grid: StripGrid,
    cells: CellBinning,
    rescale: VelocityRescale,
    /// Shape table at the grid's boundary nodes.
    table: ShapeTable,
    /// Atoms' wrapped positions and velocities at t_n (from setup/md or the last md_out).
    x: Vec<f64>,
    v: Vec<f64>,
}

struct Coupling2d {
    coarse_set: Vec<u32>,
    ghost_field: CoarseField,
    boundary_field: CoarseField,
    boundary_table: ShapeTable,
    a2p: AtomsToParticles,
    histories: Vec<Block>,
    kernels: Option<Kernels>,
    thermal: Option<Thermal>,
    masses: Vec<f64>,
    x0: Vec<f64>,
    period: f64,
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

/// The `bridge` process of a 2D scene.
pub struct Bridge2dProc {
    run_id: String,
    scene: Lattice2dScene,
    kind: Boundary2d,
    setup_c: Option<SetupContinuum>,
    setup_m: Option<SetupMd>,
    c: Option<Coupling2d>,
    next_coarse: u64,
    next_out: u64,
    done: bool,
}

impl Bridge2dProc {
    /// A bridge for the scene (kernels are built when both setups have arrived).
    pub fn new(s: &Lattice2dScene, run_id: &str) -> Result<Bridge2dProc, SceneError> {
        Ok(Bridge2dProc {
            run_id: run_id.into(),
            scene: s.clone(),
            kind: s.boundary_kind()?,
            setup_c: None,
            setup_m: None,
            c: None,
            next_coarse: 0,
            next_out: 0,
            done: false,
        })
    }

    /// The two kernels of the scene through the disk cache (a corrupt or foreign file is reported on
    /// stderr and recomputed).
    pub fn kernels(s: &Lattice2dScene) -> Result<(ThkKernel2d, ThkKernel2d), String> {
        let spec = s.spec().map_err(|e| e.0)?;
        let dir = &s.boundary.cache_dir;
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("key `boundary.cache_dir` = {}: {e}", dir.display()))?;
        let one = |side: Side| -> Result<ThkKernel2d, String> {
            if spec.kind != bridge::thk::KernelKind::StaticSplit {
                return Err(format!(
                    "key `boundary.kernel` = {:?}: the coupled run uses \"static_split\" (the plain forms are unstable when truncated in 2D; `atp kernel` reports them)",
                    s.boundary.kernel
                ));
            }
            let got = spec.cached(side, dir).map_err(|e| e.to_string())?;
            if !matches!(got.status, bridge::thk::CacheStatus::Hit) {
                eprintln!("atp bridge: {got}");
            }
            Ok(got.kernel)
        };
        Ok((one(Side::Bottom)?, one(Side::Top)?))
    }

    fn build(&mut self) -> PResult<Vec<Outgoing>> {
        let (Some(sc), Some(sm)) = (self.setup_c.as_ref(), self.setup_m.as_ref()) else {
            return Ok(vec![]);
        };
        let patch = self.scene.is_patch();
        if sc.dim != 2 || sm.dim != 2 || sm.period.len() != 2 || (!patch && sm.period[0] <= 0.0) {
            return Err("the 2D bridge needs dim = 2 setups (and an x-periodic strip)".into());
        }
        let period = sm.period[0];
        let particles = ParticleSet::new(2, sc.x.clone(), sc.support.clone()).map_err(berr)?;
        let n_particles = particles.len();
        let table = |x: &[f64]| {
            if patch {
                continuum::ShapeFunctions::evaluate(&particles, x, false).map_err(berr)
            } else {
                shape_table_periodic_x(&particles, x, period, false).map_err(berr)
            }
        };
        let atoms = table(&sm.x0)?;
        let ghost_table = table(&sm.ghost_x0)?;
        let bx: Vec<f64> = sm
            .boundary
            .iter()
            .flat_map(|&b| [sm.x0[2 * b as usize], sm.x0[2 * b as usize + 1]])
            .collect();
        let boundary_table = table(&bx)?;
        let (lo, hi) = sm
            .x0
            .chunks_exact(2)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                (l.min(x[1]), h.max(x[1]))
            });
        let sc2 = &self.scene;
        let (cols, rows) = ((sc2.md.columns as f64) - 1.0, (sc2.md.rows as f64) - 1.0);
        let projected: Vec<u32> = (0..n_particles)
            .filter(|&i| {
                let (x, y) = (sc.x[2 * i], sc.x[2 * i + 1]);
                let (sx, sy) = (sc.support[2 * i], sc.support[2 * i + 1]);
                if patch {
                    // Support box inside the patch's parallelogram (all four corners).
                    [[-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]]
                        .iter()
                        .all(|c: &[f64; 2]| {
                            let [u, r] = sc2.sheared([x + c[0] * sx, y + c[1] * sy]);
                            (0.0..=cols).contains(&u) && (0.0..=rows).contains(&r)
                        })
                } else {
                    y - sy >= lo && y + sy <= hi
                }
            })
            .map(|i| i as u32)
            .collect();
        let projection =
            Projection::new(atoms.clone(), &sm.mass, &projected, n_particles).map_err(berr)?;
        let overlap = OverlapForce::new(atoms.clone()).map_err(berr)?;
        let n_sub = sm.n_sub as usize;
        let s = &self.scene;
        let mut thermal = None;
        let mut coarse_extra: Vec<u32> = vec![];
        if s.thermal.enabled {
            // Ω_md as the atoms' area: rows·h_r high, from half a row below the bottom boundary row;
            // periodic along x, the plate's temperature on the bottom and top faces.
            let t = &s.thermal;
            let h_r = s.row_spacing();
            let origin = [0.0, lo - 0.5 * h_r];
            let lengths = [period, hi - lo + h_r];
            let area = 3f64.sqrt() / 2.0 * s.lattice.a * s.lattice.a;
            let grid = StripGrid::new(
                StripGridParams {
                    origin,
                    lengths,
                    cells: [
                        t.cells[0] * t.nodes_per_cell[0],
                        t.cells[1] * t.nodes_per_cell[1],
                    ],
                    rho_cp: HEAT_CAPACITY_PER_ATOM / area,
                    kappa: if t.grid_kappa > 0.0 {
                        t.grid_kappa
                    } else {
                        t.kappa
                    },
                },
                s.md.temperature,
            )
            .map_err(berr)?;
            let cells = CellBinning {
                origin,
                lengths,
                cells: t.cells,
            };
            let faces: Vec<f64> = grid.face_midpoints().into_iter().flatten().collect();
            let table = table(&faces)?;
            coarse_extra.extend_from_slice(&table.index);
            let x = sm
                .x0
                .chunks_exact(2)
                .zip(sm.u0.chunks_exact(2))
                .flat_map(|(x, u)| [(x[0] + u[0]).rem_euclid(period), x[1] + u[1]])
                .collect();
            thermal = Some(Thermal {
                grid,
                rescale: VelocityRescale {
                    cells: cells.clone(),
                    dim: 2,
                },
                cells,
                table,
                x,
                v: sm.v0.clone(),
            });
        }
        let mut coarse_set: Vec<u32> = atoms
            .index
            .iter()
            .chain(&ghost_table.index)
            .chain(&boundary_table.index)
            .chain(&coarse_extra)
            .copied()
            .collect();
        coarse_set.sort_unstable();
        coarse_set.dedup();
        let kernels = match (self.kind, patch) {
            (Boundary2d::Thk, false) => {
                let (kb, kt) = Self::kernels(s)?;
                Some(Kernels::Strip(kb, kt))
            }
            (Boundary2d::Thk, true) => {
                let (kb, kt) = Self::kernels(s)?;
                Some(Kernels::Patch(patch_kernel(s, &kb, &kt, sm)?))
            }
            (Boundary2d::Fixed, _) => None,
        };
        let u_b0: Vec<f64> = sm
            .boundary
            .iter()
            .flat_map(|&b| [sm.u0[2 * b as usize], sm.u0[2 * b as usize + 1]])
            .collect();
        let near_field = match &kernels {
            Some(Kernels::Strip(kb, kt)) => {
                let n = 2 * s.lattice.atoms_per_row;
                let mut coeffs = vec![];
                for k in [kb, kt] {
                    let h = ThkHistory::new(&k.to_dense(), &vec![0.0; n]).map_err(berr)?;
                    coeffs.extend_from_slice(&h.near_field(n_sub).coeffs);
                }
                schemas::NearField {
                    form: schemas::KernelForm::Displacement,
                    n_ghost: n as u32,
                    n_boundary: n as u32,
                    coeffs,
                }
            }
            Some(Kernels::Patch(k)) => {
                let h = ThkHistory::new(k, &vec![0.0; k.n_boundary]).map_err(berr)?;
                schemas::NearField {
                    form: schemas::KernelForm::Displacement,
                    n_ghost: k.n_ghost as u32,
                    n_boundary: k.n_boundary as u32,
                    coeffs: h.near_field(n_sub).coeffs,
                }
            }
            None => schemas::NearField {
                form: schemas::KernelForm::Displacement,
                n_ghost: 0,
                n_boundary: 0,
                coeffs: vec![],
            },
        };
        let thermal_grid = match &thermal {
            Some(t) => vec![
                t.cells.origin[0],
                t.cells.origin[1],
                t.cells.lengths[0],
                t.cells.lengths[1],
                t.cells.cells[0] as f64,
                t.cells.cells[1] as f64,
            ],
            None => vec![],
        };
        let setup = SetupBridge {
            coarse_set: coarse_set.clone(),
            projected_set: projected.clone(),
            force_set: overlap.particles().to_vec(),
            boundary: match self.kind {
                Boundary2d::Thk => BoundaryKind::Thk,
                Boundary2d::Fixed => BoundaryKind::Fixed,
            },
            near_field,
            thermal_grid,
        };
        let nb = u_b0.len();
        let mut c = Coupling2d {
            coarse_set,
            ghost_field: CoarseField::new(ghost_table, n_particles).map_err(berr)?,
            boundary_field: CoarseField::new(boundary_table.clone(), n_particles).map_err(berr)?,
            boundary_table,
            a2p: AtomsToParticles::new(projection, overlap, 2, sm.x0.len()),
            histories: vec![],
            kernels,
            thermal,
            masses: sm.mass.clone(),
            x0: sm.x0.clone(),
            period,
            n_sub,
            md_dt: sm.dt,
            dt: sc.dt,
            steps: sc.steps,
            d: vec![0.0; 2 * n_particles],
            v: vec![0.0; 2 * n_particles],
            a: vec![0.0; 2 * n_particles],
            temperature: vec![0.0; n_particles],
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

impl Coupling2d {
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

    /// The thermal grid over the particle step starting at t_n: boundary temperatures from the plate,
    /// diffusion, cell energy targets, velocity factors from the atoms at t_n. Returns (λ, Q, grid cell
    /// temperatures).
    fn thermal_step(&mut self) -> PResult<(Vec<f64>, f64, Vec<f64>)> {
        let Some(t) = self.thermal.as_mut() else {
            return Ok((vec![], 0.0, vec![]));
        };
        let mut tb = vec![0.0; t.table.n_points()];
        t.table
            .interpolate(&self.temperature, 1, &mut tb)
            .ok_or("thermal boundary table")?;
        let nx = tb.len() / 2;
        t.grid.set_boundary(&tb[..nx], &tb[nx..]).map_err(berr)?;
        let step = t.grid.step(self.dt).map_err(berr)?;
        let targets = t.cells.targets_strip(&t.grid, &step).map_err(berr)?;
        // μ_c = λ_c − 1: small heat inputs keep their precision (bridge::thermal).
        let lambda = t
            .rescale
            .increments(&t.x, &self.masses, &t.v, &targets)
            .map_err(berr)?;
        let nc = t.cells.len();
        let (mut sum, mut count) = (vec![0.0; nc], vec![0usize; nc]);
        for (k, temp) in t.grid.temperature.iter().enumerate() {
            if let Some(c) = t.cells.cell_of(t.grid.cell_centre(k)) {
                sum[c] += temp;
                count[c] += 1;
            }
        }
        let cell_t = sum
            .iter()
            .zip(&count)
            .map(|(s, &c)| if c > 0 { s / c as f64 } else { 0.0 })
            .collect();
        Ok((lambda, step.heat_in, cell_t))
    }
}

impl Participant for Bridge2dProc {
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
                let thermal = c.thermal.is_some();
                if m.d.len() != 2 * n
                    || m.v.len() != 2 * n
                    || m.a.len() != 2 * n
                    || (thermal && m.temperature.len() != n)
                {
                    return Err(format!(
                        "coarse: arrays must hold the {n} particles of the coarse set"
                    )
                    .into());
                }
                for (k, &i) in c.coarse_set.iter().enumerate() {
                    let i = i as usize;
                    for d in 0..2 {
                        c.d[2 * i + d] = m.d[2 * k + d];
                        c.v[2 * i + d] = m.v[2 * k + d];
                        c.a[2 * i + d] = m.a[2 * k + d];
                    }
                    if thermal {
                        c.temperature[i] = m.temperature[k];
                    }
                }
                let nb = c.u_b0.len();
                let n_sub = c.n_sub;
                let mut ghost_coarse = vec![0.0; n_sub * 2 * c.ghost_field.n_sites()];
                c.ghost_field
                    .trajectory_into(&c.d, &c.v, &c.a, c.md_dt, n_sub, &mut ghost_coarse)
                    .map_err(berr)?;
                c.boundary_field
                    .trajectory_into(&c.d, &c.v, &c.a, c.md_dt, n_sub, &mut c.boundary_coarse)
                    .map_err(berr)?;
                let mut thk_history = vec![];
                if let Some(kernels) = &c.kernels {
                    let ngd = ghost_coarse.len() / n_sub;
                    if c.histories.is_empty() {
                        // Fine-scale part of the boundary atoms at t_0.
                        let mut ubar = vec![0.0; nb];
                        c.boundary_table
                            .interpolate(&c.d, 2, &mut ubar)
                            .ok_or("boundary table")?;
                        let fine0: Vec<f64> =
                            c.u_b0.iter().zip(&ubar).map(|(u, b)| u - b).collect();
                        match kernels {
                            Kernels::Strip(kb, kt) => {
                                let half = nb / 2;
                                for (side, k) in [kb, kt].into_iter().enumerate() {
                                    let r = side * half..(side + 1) * half;
                                    c.histories.push(Block {
                                        hist: BlockHist::Row({
                                            let mut h = RowThk::new(k).map_err(berr)?;
                                            h.push(&fine0[r.clone()]).map_err(berr)?;
                                            h
                                        }),
                                        ghosts: side * half..(side + 1) * half,
                                        boundary: r,
                                    });
                                }
                            }
                            Kernels::Patch(k) => c.histories.push(Block {
                                hist: BlockHist::Sparse(
                                    SparseThkHistory::new(k, &fine0).map_err(berr)?,
                                ),
                                ghosts: 0..ngd,
                                boundary: 0..nb,
                            }),
                        }
                    }
                    thk_history = vec![0.0; n_sub * ngd];
                    for b in c.histories.iter_mut() {
                        let gk = b.ghosts.len();
                        let terms = match &mut b.hist {
                            BlockHist::Row(h) => {
                                let mut t = vec![0.0; n_sub * gk];
                                h.history_terms_into(n_sub, &mut t).map_err(berr)?;
                                t
                            }
                            BlockHist::Sparse(h) => {
                                let mut t = vec![0.0; n_sub * gk];
                                h.history_terms_into(n_sub, &mut t).map_err(berr)?;
                                t
                            }
                        };
                        for s in 0..n_sub {
                            thk_history[s * ngd + b.ghosts.start..s * ngd + b.ghosts.end]
                                .copy_from_slice(&terms[s * gk..(s + 1) * gk]);
                        }
                    }
                }
                let (lambda, heat_in, grid_cell_temperature) = c.thermal_step()?;
                self.next_coarse += 1;
                let body = MdBc {
                    ghost_coarse,
                    boundary_coarse: c.boundary_coarse.clone(),
                    thk_history,
                    lambda,
                    heat_in,
                    grid_cell_temperature,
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
                let na = c.masses.len();
                if m.u_boundary.len() != c.n_sub * nb
                    || m.u.len() != 2 * na
                    || m.v.len() != 2 * na
                    || m.f_interior.len() != 2 * na
                {
                    return Err(
                        "md_out: arrays do not match the atoms and boundary of setup/md".into(),
                    );
                }
                for b in c.histories.iter_mut() {
                    let bk = b.boundary.len();
                    let mut fine = vec![0.0; c.n_sub * bk];
                    for s in 0..c.n_sub {
                        for k in 0..bk {
                            let j = s * nb + b.boundary.start + k;
                            fine[s * bk + k] = m.u_boundary[j] - c.boundary_coarse[j];
                        }
                    }
                    match &mut b.hist {
                        BlockHist::Row(h) => {
                            for row in fine.chunks_exact(bk) {
                                h.push(row).map_err(berr)?;
                            }
                        }
                        BlockHist::Sparse(h) => h.push(&fine).map_err(berr)?,
                    }
                }
                if let Some(t) = c.thermal.as_mut() {
                    for (k, (x, u)) in c.x0.chunks_exact(2).zip(m.u.chunks_exact(2)).enumerate() {
                        t.x[2 * k] = (x[0] + u[0]).rem_euclid(c.period);
                        t.x[2 * k + 1] = x[1] + u[1];
                    }
                    t.v.copy_from_slice(&m.v);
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

/// The participant of `role` for a 2D scene.
pub fn participant(
    scene: &Lattice2dScene,
    role: Role,
    run_id: &str,
) -> Result<Box<dyn Participant + Send>, SceneError> {
    Ok(match role {
        Role::Continuum => Box::new(Continuum2dProc::new(scene, run_id)?),
        Role::Md => Box::new(Md2dProc::new(scene, run_id)?),
        Role::Bridge => Box::new(Bridge2dProc::new(scene, run_id)?),
        other => return Err(SceneError(format!("role `{other}` has no solver"))),
    })
}
