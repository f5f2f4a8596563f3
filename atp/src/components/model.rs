//! Continuum models the continuum role integrates ([`crate::roles::continuum::ContinuumModel`]): the 1D
//! RKPM bar around a chain and the plane-strain RKPM plate around a hex Ω_md. Both take their material
//! from the MD potential (Cauchy–Born) and switch their stiffness off inside Ω_md, where the atoms supply
//! the internal force (overlap force); the mass stays everywhere.

use super::engine::{chain_linear_k, HEAT_CAPACITY_PER_ATOM};
use super::region::Hex;
use crate::roles::continuum::ContinuumModel;
use crate::roles::{berr, PResult};
use crate::scene::{Scene, SceneError};
use continuum::cauchy_born::{CauchyBornHex, PairLaw};
use continuum::essential::{Essential, EssentialMethod};
use continuum::integrate::{accelerations, ContinuumState};
use continuum::material2d::PlaneMaterial;
use continuum::{
    gauss_periodic_x, Constraint, GaussQuadrature, LinearElastic1d, ParticleSet, PlaneModel,
    RkpmBar,
};

fn scene_err(key: &str, e: impl std::fmt::Display) -> SceneError {
    SceneError(format!("key `{key}`: {e}"))
}

/// The continuum model of a scene (`continuum.model`).
pub fn build(s: &Scene) -> Result<Box<dyn ContinuumModel>, SceneError> {
    match s.continuum().model.as_str() {
        "bar" => Ok(Box::new(Bar {
            bar: build_bar(s, true)?,
        })),
        "plate" if s.lattice()? == crate::scene::Lattice::Slab => {
            Ok(Box::new(PlaneBody::around_slab(s)?))
        }
        "plate" => Ok(Box::new(PlaneBody::around_lattice(s)?)),
        m => Err(SceneError(format!(
            "key `continuum.model` = {m:?}: expected \"bar\" or \"plate\""
        ))),
    }
}

// ---------------------------------------------------------------------------------------------------
// bar

/// The particle bar: Cauchy–Born (linearised) modulus E = φ''(a)·a and density ρ = m/a from the chain,
/// stiffness quadrature outside Ω_md (`exclude_md`), mass over the whole bar.
pub fn build_bar(s: &Scene, exclude_md: bool) -> Result<RkpmBar<LinearElastic1d>, SceneError> {
    let c = s.continuum();
    let md = s.md();
    let a = s.lattice_constant();
    let e = |k: &str, e: &dyn std::fmt::Display| SceneError(format!("key `{k}`: {e}"));
    let particles = ParticleSet::uniform_1d(c.x_min, c.x_max, c.spacing, c.support_factor)
        .map_err(|x| e("continuum.spacing", &x))?;
    let (lo, hi) = (md.first as f64 * a, md.last as f64 * a);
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
    let k = chain_linear_k(s)?;
    let material = LinearElastic1d::new(k * a).map_err(|x| e("md.potential", &x))?;
    RkpmBar::new(particles, stiff, &mass, md.lattice.mass / a, material)
        .map_err(|x| e("continuum", &x))
}

struct Bar {
    bar: RkpmBar<LinearElastic1d>,
}

impl ContinuumModel for Bar {
    fn dim(&self) -> usize {
        1
    }
    fn particles(&self) -> &ParticleSet {
        self.bar.particles()
    }
    fn initial_state(&self) -> ContinuumState {
        ContinuumState::at_rest(self.bar.len())
    }
    fn accelerations(
        &mut self,
        d: &[f64],
        f_ext: &[f64],
        _dt: f64,
        _n: u64,
        a: &mut Vec<f64>,
    ) -> PResult<()> {
        accelerations(&self.bar, d, f_ext, a).map_err(berr)
    }
    fn energies(&self, d: &[f64], vn: &[f64]) -> PResult<(f64, f64)> {
        Ok((
            self.bar.kinetic_energy(vn).map_err(berr)?,
            self.bar.strain_energy(d).map_err(berr)?,
        ))
    }
}

// ---------------------------------------------------------------------------------------------------
// plate

/// The plate's layout around a hex Ω_md.
#[derive(Debug, Clone)]
pub struct PlateGeometry {
    /// Period L, length (0 around a patch).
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

impl PlateGeometry {
    /// The plate of a scene; errors name the key (an MD region the plate does not cover).
    pub fn new(s: &Scene) -> Result<PlateGeometry, SceneError> {
        match s.lattice()? {
            crate::scene::Lattice::Slab => Self::around(s, Some(&super::slab::Slab::new(s)?)),
            _ => Self::around(s, None),
        }
    }

    /// The plate around the scene's hex Ω_md (`slab` = None) or around the given metal slab.
    pub fn around(
        s: &Scene,
        slab: Option<&super::slab::Slab>,
    ) -> Result<PlateGeometry, SceneError> {
        let hx_ = Hex::new(s);
        let c = s.continuum();
        // Along x: the atoms' spacing unit and count per period; along y: the top boundary row (or layer)
        // and how far the ghosts reach beyond it.
        let (a_x, m_x, y_top, reach) = match slab {
            Some(slab) => {
                let d = slab.spacing();
                (
                    slab.a,
                    slab.cells[0],
                    (slab.layers - 1) as f64 * d,
                    slab.ghost_layers as f64 * d,
                )
            }
            None => {
                let h_r = hx_.row_spacing();
                (hx_.a, hx_.atoms_per_row, (hx_.rows - 1) as f64 * h_r, h_r)
            }
        };
        let n = c.atoms_per_spacing;
        let hx = n as f64 * a_x;
        let k = (y_top / hx).round().max(1.0);
        let hy = y_top / k;
        let support = c.support_factor * hy;
        let (below, above) = (c.below, c.above);
        // The ghost rows and a support radius around them must lie inside the plate.
        let need = reach + support;
        for (key, v) in [("continuum.below", below), ("continuum.above", above)] {
            if v < need {
                return Err(SceneError(format!(
                    "key `{key}` = {v}: Ω_md is not covered by particles: the plate must reach at least {need:.3} beyond the boundary row (ghosts {reach:.3} + one support radius {support:.3})"
                )));
            }
        }
        let j_lo = (below / hy).ceil() as usize;
        let j_hi = (above / hy).ceil() as usize;
        let rows = hx_.rows;
        // A closed Ω_md: its x extent and how far its ghosts reach beyond it.
        let closed = match slab {
            Some(slab) if slab.is_patch() => Some((
                0.0,
                slab.patch_x_max(),
                slab.ghost_layers as f64 * slab.spacing(),
            )),
            Some(_) => None,
            None if hx_.is_patch() => {
                // The patch's corners; the ghost columns one spacing beyond them.
                let cc = hx_.columns as i64;
                let r = rows as i64;
                let xs = [
                    hx_.site(0, 0)[0],
                    hx_.site(0, r - 1)[0],
                    hx_.site(cc - 1, 0)[0],
                    hx_.site(cc - 1, r - 1)[0],
                ];
                let (lo, hi) = xs
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                        (l.min(x), h.max(x))
                    });
                Some((lo, hi, hx_.a))
            }
            None => None,
        };
        let (x_min, nx) = if let Some((lo, hi, reach_x)) = closed {
            let beside = c.beside;
            let need = reach_x + c.support_factor * hx;
            if beside < need {
                return Err(SceneError(format!(
                    "key `continuum.beside` = {beside}: Ω_md is not covered by particles: the plate must reach at least {need:.3} beyond the patch (ghost column + one support radius)"
                )));
            }
            let i_lo = ((lo - beside) / hx).floor();
            let i_hi = ((hi + beside) / hx).ceil();
            (i_lo * hx, (i_hi - i_lo) as usize + 1)
        } else {
            (0.0, m_x / n)
        };
        Ok(PlateGeometry {
            period: if closed.is_some() {
                0.0
            } else {
                m_x as f64 * a_x
            },
            y_top,
            h: [hx, hy],
            counts: [nx, j_lo + k as usize + j_hi + 1],
            y_min: -(j_lo as f64) * hy,
            x_min,
        })
    }

    /// Tensor Gauss cells between the grid lines of a non-periodic plate (around a closed Ω_md), `gauss`
    /// points per direction.
    pub fn gauss_cells(
        &self,
        particles: &ParticleSet,
        gauss: usize,
    ) -> Result<continuum::Integration, SceneError> {
        let xb: Vec<f64> = (0..self.counts[0])
            .map(|i| self.x_min + i as f64 * self.h[0])
            .collect();
        let yb: Vec<f64> = (0..self.counts[1])
            .map(|j| self.y_min + j as f64 * self.h[1])
            .collect();
        let (xi, wi) =
            GaussQuadrature::legendre(gauss).map_err(|e| scene_err("continuum.gauss", e))?;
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
            particles,
            continuum::Quadrature {
                points,
                weights,
                dim: 2,
            },
            &continuum::ShapeOptions::default(),
        )
        .map_err(|e| scene_err("continuum", e))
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

/// The Cauchy–Born material of the scene's hex lattice and potential.
pub fn cauchy_born(s: &Scene) -> Result<CauchyBornHex, SceneError> {
    let h = Hex::new(s);
    CauchyBornHex::new(
        h.a,
        PairLaw::Lj {
            epsilon: h.epsilon,
            sigma: h.sigma,
            cutoff: h.cutoff,
        },
    )
    .map_err(|e| scene_err("md.potential", e))
}

/// The plate's essential conditions: the particles `edges` held (velocity 0) when `continuum.edges =
/// "held"`, none when free; then Δt checked against the plate's stable step (× `continuum.dt_safety`).
/// Velocity 0 is constant data: the coefficient method is exact for it (and needs no non-periodic shape
/// evaluation at the edges).
fn held_edges(s: &Scene, model: &mut PlaneModel, edges: &[usize]) -> Result<Essential, SceneError> {
    let c = s.continuum();
    let constraints: Vec<Constraint> = if c.edges == "held" {
        edges
            .iter()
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
    let bc = Essential::new(&*model, &constraints, EssentialMethod::Coefficient)
        .map_err(|e| scene_err("continuum.edges", e))?;
    let limit = model.stable_dt(&bc);
    if s.time.dt > c.dt_safety * limit {
        return Err(SceneError(format!(
            "key `time.dt` = {}: above the plate's stable step {:.4} (× continuum.dt_safety = {})",
            s.time.dt, limit, c.dt_safety
        )));
    }
    Ok(bc)
}

/// The initial displacement of every particle, `u(x)` at its position (2 per particle).
fn initial_strain(model: &PlaneModel, u: impl Fn([f64; 2]) -> [f64; 2]) -> Vec<f64> {
    let np = model.particles().len();
    let mut initial = vec![0.0; 2 * np];
    for p in 0..np {
        let x = model.particles().position(p);
        let d = u([x[0], x[1]]);
        initial[2 * p] = d[0];
        initial[2 * p + 1] = d[1];
    }
    initial
}

/// A plane-strain particle body as the continuum role integrates it: a [`PlaneModel`] (particles,
/// quadrature, material, stiffness exclusion, conduction) under its essential boundaries, with an initial
/// displacement. Built today around a hex Ω_md ([`PlaneBody::around_lattice`]); any `PlaneModel` with its
/// [`Essential`] conditions fits (the polygon bodies of `atp continuum-run`, Johnson–Cook with heating, are
/// the next builder: issue 12's coupled hat).
pub struct PlaneBody {
    model: PlaneModel,
    bc: Essential,
    conduct: bool,
    initial: Vec<f64>,
    /// Worker threads of the stress update and conduction, built once.
    pool: continuum::Threads,
}

impl PlaneBody {
    /// A body from its parts: `conduct` runs the model's explicit conduction after every particle step
    /// (sub-cycled below its stable step); `initial` is the initial displacement (2 per particle).
    pub fn new(
        model: PlaneModel,
        bc: Essential,
        conduct: bool,
        initial: Vec<f64>,
        threads: usize,
    ) -> Result<PlaneBody, SceneError> {
        if initial.len() != 2 * model.particles().len() {
            return Err(SceneError(format!(
                "continuum: {} initial displacement values for {} particles",
                initial.len(),
                model.particles().len()
            )));
        }
        Ok(PlaneBody {
            model,
            bc,
            conduct,
            initial,
            pool: continuum::Threads::new(threads).map_err(|e| scene_err("threads", e))?,
        })
    }

    /// The plate around the metal slab (periodic along x with the slab's period): the anisotropic
    /// plane-strain Cauchy–Born stiffness of the slab's potential at its lattice constant (computed, in
    /// the slab's axes), density from the crystal, both in metal units ([`crate::units`]: eV/Å³ and
    /// eV·ps²/Å⁵), stiffness off between the two boundary faces, outer edges held or free. The plate is
    /// as thick along z as the slab (t_z = N_z·a): its stiffness and density are per unit area of the
    /// x–y plane (C·t_z, ρ·t_z), so that the atoms' summed forces and masses and the plate's agree. No
    /// conduction (the thermal coupling runs on the hex lattice so far); the initial displacement is the
    /// uniform strain of `strain.gradient`, as the atoms'.
    pub fn around_slab(s: &Scene) -> Result<PlaneBody, SceneError> {
        let slab = super::slab::Slab::new(s)?;
        let g = PlateGeometry::around(s, Some(&slab))?;
        let c = s.continuum();
        let particles = g.particles(c.support_factor)?;
        let yb: Vec<f64> = (0..g.counts[1])
            .map(|j| g.y_min + j as f64 * g.h[1])
            .collect();
        let integration = if slab.is_patch() {
            g.gauss_cells(&particles, c.gauss)?
        } else {
            let xb: Vec<f64> = (0..=g.counts[0]).map(|i| i as f64 * g.h[0]).collect();
            gauss_periodic_x(&particles, &xb, &yb, c.gauss, g.period)
                .map_err(|e| scene_err("continuum", e))?
        };
        let ps = slab.plane_strain_gpa()?;
        let t_z = slab.period()[1];
        let per_area = |x: f64| x / crate::units::GPA_PER_EV_PER_A3 * t_z;
        let law =
            continuum::anisotropic::AnisotropicPlane::new(ps.c.map(|r| r.map(per_area)), false)
                .and_then(|l| l.with_zz(ps.zz.map(per_area)))
                .map_err(|e| scene_err("md.potential (Cauchy–Born plate)", e))?;
        let density = crate::units::amu_to_metal_inertia(slab.mass / slab.atomic_volume()) * t_z;
        let t0 = if s.thermal.enabled {
            s.md().temperature
        } else {
            0.0
        };
        let mut model = PlaneModel::new(
            particles,
            integration,
            PlaneMaterial::Anisotropic(law),
            density,
            g.h[0].min(g.h[1]),
            None,
            t0,
        )
        .map_err(|e| scene_err("continuum", e))?;
        let y_top = g.y_top;
        if slab.is_patch() {
            let x_max = slab.patch_x_max();
            model.exclude_stiffness(|x| x[1] > 0.0 && x[1] < y_top && x[0] > 0.0 && x[0] < x_max);
        } else {
            model.exclude_stiffness(|x| x[1] > 0.0 && x[1] < y_top);
        }
        let np = model.particles().len();
        let nx = g.counts[0];
        let (bottom, mut top): (Vec<usize>, Vec<usize>) =
            ((0..nx).collect(), (np - nx..np).collect());
        if slab.is_patch() {
            // The plate's side edges are held with the top (at its temperature with the thermal coupling).
            top.extend((1..g.counts[1] - 1).flat_map(|j| [j * nx, j * nx + nx - 1]));
        }
        if s.thermal.enabled {
            // 3 k_B per atom (per mass: the plate's ρc is the atoms' per unit area), κ × thickness.
            let c = super::thermal::slab_heat_capacity_per_atom(s)
                / crate::units::amu_to_metal_inertia(slab.mass);
            model
                .set_conduction(super::thermal_kappa(s) * t_z, c)
                .map_err(|e| scene_err("thermal.kappa", e))?;
            hold_edge_temperatures(s, &mut model, &bottom, &top)?;
        }
        let edges: Vec<usize> = bottom.iter().chain(&top).copied().collect();
        let bc = held_edges(s, &mut model, &edges)?;
        let initial = initial_strain(&model, |x| {
            let u = slab.strained([x[0], x[1], 0.0]);
            [u[0], u[1]]
        });
        PlaneBody::new(model, bc, s.thermal.enabled, initial, s.worker_threads())
    }

    /// The plate around a hex Ω_md: Cauchy–Born of the potential, stiffness off inside Ω_md, held or
    /// free outer edges, conduction from held hot edges with the thermal coupling.
    pub fn around_lattice(s: &Scene) -> Result<PlaneBody, SceneError> {
        let g = PlateGeometry::new(s)?;
        let hex = Hex::new(s);
        let c = s.continuum();
        let particles = g.particles(c.support_factor)?;
        let yb: Vec<f64> = (0..g.counts[1])
            .map(|j| g.y_min + j as f64 * g.h[1])
            .collect();
        let integration = if hex.is_patch() {
            g.gauss_cells(&particles, c.gauss)?
        } else {
            let xb: Vec<f64> = (0..=g.counts[0]).map(|i| i as f64 * g.h[0]).collect();
            gauss_periodic_x(&particles, &xb, &yb, c.gauss, g.period)
                .map_err(|e| scene_err("continuum", e))?
        };
        let cb = cauchy_born(s)?;
        let a = hex.a;
        let density = hex.mass / (a * a * 3f64.sqrt() / 2.0);
        let t0 = if s.thermal.enabled {
            s.md().temperature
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
        if hex.is_patch() {
            let (cols, rows) = ((hex.columns - 1) as f64, (hex.rows - 1) as f64);
            model.exclude_stiffness(|x| {
                let [i, r] = hex.sheared(x);
                i > 0.0 && i < cols && r > 0.0 && r < rows
            });
        } else {
            model.exclude_stiffness(|x| x[1] > 0.0 && x[1] < y_top);
        }
        let np = model.particles().len();
        let nx = g.counts[0];
        let bottom: Vec<usize> = (0..nx).collect();
        let top: Vec<usize> = (np - nx..np).collect();
        let sides: Vec<usize> = if hex.is_patch() {
            (1..g.counts[1] - 1)
                .flat_map(|j| [j * nx, j * nx + nx - 1])
                .collect()
        } else {
            vec![]
        };
        if s.thermal.enabled {
            model
                .set_conduction(super::thermal_kappa(s), HEAT_CAPACITY_PER_ATOM / hex.mass)
                .map_err(|e| scene_err("thermal.kappa", e))?;
            // A patch's plate: its sides at the hot temperature, its top at `top_temperature`.
            let mut bottom_sides = bottom.clone();
            bottom_sides.extend_from_slice(&sides);
            let held = if s.thermal.hot_edges == "both" {
                &bottom_sides
            } else {
                &bottom
            };
            hold_edge_temperatures(s, &mut model, held, &top)?;
        }
        let edges: Vec<usize> = bottom.iter().chain(&top).chain(&sides).copied().collect();
        let bc = held_edges(s, &mut model, &edges)?;
        let initial = initial_strain(&model, |x| hex.strained([x[0], x[1]]));
        PlaneBody::new(model, bc, s.thermal.enabled, initial, s.worker_threads())
    }
}

/// The plate's held temperatures: `hot` at `thermal.hot_temperature`; with `hot_edges = "both"` also
/// `top` at `thermal.top_temperature` (0: the hot one).
fn hold_edge_temperatures(
    s: &Scene,
    model: &mut PlaneModel,
    hot: &[usize],
    top: &[usize],
) -> Result<(), SceneError> {
    // One correction for both edges: the bytes of one hold of their union (the hex plate's before
    // `thermal.top_temperature`; tests/tests/legacy.rs replays them).
    let mut sets = vec![(hot, s.thermal.hot_temperature)];
    if s.thermal.hot_edges == "both" {
        sets.push((top, super::top_temperature(s)));
    }
    // The keys are checked as scene keys before (check_thermal_keys); what is left is an index error.
    model
        .hold_temperatures(&sets)
        .map_err(|e| scene_err("thermal.hot_temperature", e))?;
    Ok(())
}

impl ContinuumModel for PlaneBody {
    fn dim(&self) -> usize {
        2
    }
    fn particles(&self) -> &ParticleSet {
        self.model.particles()
    }
    fn initial_state(&self) -> ContinuumState {
        let mut s = ContinuumState::at_rest(self.initial.len());
        s.d.copy_from_slice(&self.initial);
        s
    }
    fn accelerations(
        &mut self,
        d: &[f64],
        f_ext: &[f64],
        dt: f64,
        n: u64,
        a: &mut Vec<f64>,
    ) -> PResult<()> {
        let model = &mut self.model;
        self.pool
            .install(|| model.internal_force(d, dt, n, a))
            .map_err(berr)?;
        let mass = self.model.lumped_mass();
        for (k, ak) in a.iter_mut().enumerate() {
            *ak = (*ak + f_ext[k]) / mass[k / 2];
        }
        Ok(())
    }
    fn start(&self, v_half: &mut [f64]) {
        for c in self.bc.constraints() {
            v_half[c.dof] = 0.0;
        }
    }
    fn constrain(&self, a: &mut [f64], v_half: &[f64], t: f64, dt: f64) {
        self.bc.apply(a, v_half, t, dt);
    }
    fn temperatures(&self) -> Option<Vec<f64>> {
        self.conduct
            .then(|| self.model.particle_temperatures().to_vec())
    }
    fn energies(&self, _d: &[f64], vn: &[f64]) -> PResult<(f64, f64)> {
        Ok((self.model.kinetic_energy(vn), self.model.stress_work()))
    }
    fn save_state(&self) -> PResult<Vec<u8>> {
        schemas::to_bytes(&self.model.dynamic_state()).map_err(berr)
    }
    fn restore_state(&mut self, state: &[u8]) -> PResult<()> {
        let s: continuum::PlaneState = schemas::from_bytes(state)
            .map_err(|e| format!("snapshot: the plate's state is malformed: {e}"))?;
        self.model.restore_state(s).map_err(berr)
    }
    fn after_step(&mut self, dt: f64) {
        if self.conduct {
            // Explicit conduction, sub-cycled below its stable step.
            let model = &mut self.model;
            let sub = (dt / (0.9 * model.conduction_dt())).ceil().max(1.0) as usize;
            self.pool.install(|| {
                for _ in 0..sub {
                    model.conduct(dt / sub as f64);
                }
            });
        }
    }
}
