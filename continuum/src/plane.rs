//! The 2D plane-strain RKPM solid, total Lagrangian, explicit central difference.

use crate::essential::Essential;
use crate::integrate::ContinuumState;
use crate::material2d::{det, piola_from_cauchy, PlaneMaterial, PointState};
use crate::particles::ParticleSet;
use crate::scni::Integration;
use crate::ShapeTable;
use rayon::prelude::*;
use thiserror::Error;

/// Why a plane model could not be built or stepped.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlaneError {
    /// A parameter out of range.
    #[error("plane model: `{name}` must be positive and finite, got {value}")]
    NonPositive {
        /// Parameter.
        name: &'static str,
        /// Value.
        value: f64,
    },
    /// Lumped mass not positive.
    #[error("plane model: lumped mass of particle {particle} at {position:?} is {mass} (no integration point covers it)")]
    Mass {
        /// Particle.
        particle: usize,
        /// Position (length).
        position: [f64; 2],
        /// Mass.
        mass: f64,
    },
    /// A field became NaN or infinite.
    #[error("plane model: non-finite deformation at integration point {point} (position {position:?}) at step {step}: the run is unstable (Δt too large or the material failed)")]
    NonFinite {
        /// Integration point.
        point: usize,
        /// Its reference position (length).
        position: [f64; 2],
        /// Step.
        step: u64,
    },
    /// A [`PlaneState`] of another model (one-line message).
    #[error("plane model: state: {0}")]
    State(String),
    /// Invalid [`PlaneModel::hold_temperature`] input (one-line message).
    #[error("plane model: hold_temperature: {0}")]
    Hold(String),
    /// Inverted or crushed point: det F ≤ 0.
    #[error("plane model: det F = {jac:.3e} ≤ 0 at integration point {point} (position {position:?}) at step {step}: material inverted")]
    Inverted {
        /// Integration point.
        point: usize,
        /// Position (length).
        position: [f64; 2],
        /// det F.
        jac: f64,
        /// Step.
        step: u64,
    },
}

/// Invalid held-temperature input ([`PlaneModel::hold_temperature`]); kept apart from [`PlaneError`]'s
/// other variants by its message.
fn hold_error(msg: String) -> PlaneError {
    PlaneError::Hold(msg)
}

/// Artificial bulk viscosity (von Neumann–Richtmyer + linear term; Wilkins 1980):
/// q = ρ ℓ (c_q ℓ (tr D)² − c_l c tr D) for tr D < 0, else 0, added to the pressure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BulkViscosity {
    /// Quadratic coefficient c_q (dimensionless; 1.5 typical).
    pub quadratic: f64,
    /// Linear coefficient c_l (dimensionless; 0.06 typical).
    pub linear: f64,
}

/// Prescribed motion of one degree of freedom (2I + k, k = 0 for x, 1 for y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraint {
    /// Degree of freedom.
    pub dof: usize,
    /// Velocity (length/time) reached at `ramp` and held after (0 = fixed).
    pub velocity: f64,
    /// Ramp time (time); 0 = applied from t = 0.
    pub ramp: f64,
}

impl Constraint {
    /// Prescribed velocity at time t.
    pub fn velocity_at(&self, t: f64) -> f64 {
        if self.ramp > 0.0 {
            self.velocity * (t / self.ramp).min(1.0)
        } else {
            self.velocity
        }
    }
}

/// Integration points per parallel chunk (fixed: results do not depend on the thread count).
const CHUNK: usize = 1024;

/// Plane-strain RKPM solid (unit thickness), total Lagrangian (Chen et al. 1996; Xu, Yu & Chen 2013).
///
/// ```text
///   F_q  = I + Σ_I d_I ⊗ ∇_X N_I(X_q)
///   f_I  = −Σ_q w_q P(F_q) · ∇_X N_I(X_q)          (M a = f_int + f_ext)
///   m_I  = Σ_q w_q ρ₀ N_I(X_q)  (Gauss, row sum)    or  ρ₀ A_I  (SCNI)
/// ```
///
/// The stress update runs in parallel over fixed chunks of integration points (each point independent);
/// the force gather runs in parallel over particles, each particle summing its entries in ascending
/// point order: bytes do not depend on the thread count. Essential conditions are imposed by an
/// [`Essential`]: by default the mixed transformation method (Chen & Wang 2000), which makes the
/// prescribed velocity hold at the constrained particles' positions for any boundary data (see
/// [`crate::essential`]); the coefficient method (exact for constant/linear data only) is kept for
/// comparison.
#[derive(Debug, Clone)]
pub struct PlaneModel {
    particles: ParticleSet,
    integration: Integration,
    t_off: Vec<usize>,
    t_point: Vec<u32>,
    t_entry: Vec<u32>,
    mass: Vec<f64>,
    material: PlaneMaterial,
    density: f64,
    spacing: f64,
    viscosity: Option<BulkViscosity>,
    /// State of every integration point.
    pub states: Vec<PointState>,
    wp: Vec<[f64; 4]>,
    f_scratch: Vec<[f64; 4]>,
    /// Heat conduction: (κ thermal conductivity, c specific heat); `None` = adiabatic.
    conduction: Option<(f64, f64)>,
    /// Integration points switched off by [`PlaneModel::exclude_stiffness`].
    excluded: Vec<bool>,
    /// Particles held at a prescribed temperature by [`PlaneModel::hold_temperature`]: (particle, T).
    held: Vec<(usize, f64)>,
    /// Heat supplied through each held particle so far (energy per thickness; 0 for free particles).
    held_heat: Vec<f64>,
}

/// What changes in a [`PlaneModel`] from step to step (a solver snapshot): every integration point's
/// state and the heat supplied through the held particles. The rest (particles, quadrature, tables,
/// material, masses) is rebuilt from the same inputs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlaneState {
    /// [`PlaneModel::states`].
    pub states: Vec<PointState>,
    /// [`PlaneModel::held_heat`].
    pub held_heat: Vec<f64>,
}

impl PlaneModel {
    /// The dynamic state ([`PlaneState`]).
    pub fn dynamic_state(&self) -> PlaneState {
        PlaneState {
            states: self.states.clone(),
            held_heat: self.held_heat.clone(),
        }
    }

    /// Continues from `state`, taken from a model built from the same inputs. Error: other lengths.
    pub fn restore_state(&mut self, state: PlaneState) -> Result<(), PlaneError> {
        if state.states.len() != self.states.len() || state.held_heat.len() != self.held_heat.len()
        {
            return Err(PlaneError::State(format!(
                "{} points and {} particles, the model has {} and {}",
                state.states.len(),
                state.held_heat.len(),
                self.states.len(),
                self.held_heat.len()
            )));
        }
        self.states = state.states;
        self.held_heat = state.held_heat;
        Ok(())
    }

    /// Builds the model. `density` ρ₀ (mass per volume), `spacing` h (length, for the viscosity length),
    /// `t0` initial temperature (K).
    pub fn new(
        particles: ParticleSet,
        integration: Integration,
        material: PlaneMaterial,
        density: f64,
        spacing: f64,
        viscosity: Option<BulkViscosity>,
        t0: f64,
    ) -> Result<Self, PlaneError> {
        if !(density.is_finite() && density > 0.0) {
            return Err(PlaneError::NonPositive {
                name: "density",
                value: density,
            });
        }
        let n = particles.len();
        let t = &integration.table;
        let nq = integration.quadrature.len();
        let mut mass = vec![0.0; n];
        if integration.nodal {
            for (i, m) in mass.iter_mut().enumerate() {
                *m = density * integration.quadrature.weights[i];
            }
        } else {
            for q in 0..nq {
                let w = integration.quadrature.weights[q];
                for e in t.row(q) {
                    mass[t.index[e] as usize] += w * density * t.value[e];
                }
            }
        }
        if let Some(i) = mass.iter().position(|m| !(m.is_finite() && *m > 0.0)) {
            let x = particles.position(i);
            return Err(PlaneError::Mass {
                particle: i,
                position: [x[0], x[1]],
                mass: mass[i],
            });
        }
        // Transpose: entries of each particle, ascending point.
        let mut t_off = vec![0usize; n + 1];
        for &i in &t.index {
            t_off[i as usize + 1] += 1;
        }
        for i in 0..n {
            t_off[i + 1] += t_off[i];
        }
        let mut fill = t_off.clone();
        let mut t_point = vec![0u32; t.index.len()];
        let mut t_entry = vec![0u32; t.index.len()];
        for q in 0..nq {
            for e in t.row(q) {
                let i = t.index[e] as usize;
                t_point[fill[i]] = q as u32;
                t_entry[fill[i]] = e as u32;
                fill[i] += 1;
            }
        }
        Ok(Self {
            particles,
            t_off,
            t_point,
            t_entry,
            mass,
            material,
            density,
            spacing,
            viscosity,
            states: vec![PointState::reference(t0); nq],
            wp: vec![[0.0; 4]; nq],
            f_scratch: vec![[1.0, 0.0, 0.0, 1.0]; nq],
            excluded: vec![false; nq],
            held: Vec::new(),
            held_heat: vec![0.0; n],
            integration,
            conduction: None,
        })
    }

    /// Switches on explicit Fourier heat conduction with conductivity `kappa` (power per length per K)
    /// and specific heat `heat_capacity` (energy per mass per K); `kappa = 0` switches it off.
    /// Conduction is in the reference configuration (total Lagrangian, small-strain heat flux).
    pub fn set_conduction(&mut self, kappa: f64, heat_capacity: f64) -> Result<(), PlaneError> {
        if !(kappa.is_finite() && kappa >= 0.0) {
            return Err(PlaneError::NonPositive {
                name: "conductivity",
                value: kappa,
            });
        }
        if !(heat_capacity.is_finite() && heat_capacity > 0.0) {
            return Err(PlaneError::NonPositive {
                name: "heat_capacity",
                value: heat_capacity,
            });
        }
        self.conduction = (kappa > 0.0).then_some((kappa, heat_capacity));
        Ok(())
    }

    /// Stable step of the explicit conduction update, ρ₀ c h² / (4 κ) (time; the 5-point-Laplacian
    /// bound in 2D with the particle spacing h; ∞ when conduction is off).
    pub fn conduction_dt(&self) -> f64 {
        match self.conduction {
            Some((k, c)) => self.density * c * self.spacing * self.spacing / (4.0 * k),
            None => f64::INFINITY,
        }
    }

    /// Particle temperatures: the points' own for SCNI, the lumped projection for Gauss (K).
    pub fn particle_temperatures(&self) -> Vec<f64> {
        self.at_particles(|s| s.temperature)
    }

    /// One explicit conduction step of `dt` (no-op when off). Lumped heat capacity C_I = m_I c:
    /// ```text
    ///   C_I ΔT_I / Δt = −Σ_q w_q κ ∇_X T(X_q) · ∇_X N_I(X_q),  ∇_X T(X_q) = Σ_J ∇_X N_J(X_q) T_J
    /// ```
    /// (zero flux on every boundary, the natural condition). SCNI points take ΔT_I; Gauss points
    /// ΔT(X_q) = Σ_I N_I(X_q) ΔT_I. Fixed reduction order: bytes do not depend on the thread count.
    pub fn conduct(&mut self, dt: f64) {
        let Some((kappa, c)) = self.conduction else {
            return;
        };
        let tp = self.particle_temperatures();
        let table = &self.integration.table;
        let weights = &self.integration.quadrature.weights;
        self.wp
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(ch, wp)| {
                for (k, o) in wp.iter_mut().enumerate() {
                    let q = ch * CHUNK + k;
                    let (mut gx, mut gy) = (0.0, 0.0);
                    for e in table.row(q) {
                        let ti = tp[table.index[e] as usize];
                        gx += table.grad[2 * e] * ti;
                        gy += table.grad[2 * e + 1] * ti;
                    }
                    let w = weights[q] * kappa;
                    *o = [w * gx, w * gy, 0.0, 0.0];
                }
            });
        let mut r = vec![0.0; 2 * self.particles.len()];
        self.gather(&mut r);
        // gather gives −Σ (wκ∇T)·∇N in the even slots.
        let dti: Vec<f64> = (0..self.particles.len())
            .map(|i| dt * r[2 * i] / (self.mass[i] * c))
            .collect();
        if self.integration.nodal {
            for (s, d) in self.states.iter_mut().zip(&dti) {
                s.temperature += d;
            }
        } else {
            let t = &self.integration.table;
            for (q, s) in self.states.iter_mut().enumerate() {
                s.temperature += t
                    .row(q)
                    .map(|e| t.value[e] * dti[t.index[e] as usize])
                    .sum::<f64>();
            }
        }
        self.apply_held();
    }

    /// Holds `particles` at temperature `t` (K): a Dirichlet condition on the particle temperatures
    /// ([`PlaneModel::particle_temperatures`]) applied now and after every [`PlaneModel::conduct`] step.
    /// Calls accumulate (a particle held again takes the new `t`). The shape functions do not
    /// interpolate, so for Gauss points the condition is met by a correction of the particle
    /// coefficients of the held set, δ, with G δ = m ⊙ (t − T_held), G_IJ = Σ_q w_q ρ₀ N_I N_J (I, J
    /// held; solved by conjugate gradients to ~1e-15 relative): after it the lumped projection of the
    /// point temperatures equals `t` at every held particle. Free particles near the held ones change
    /// too (their shape functions overlap). The heat this supplies, c m_J δ_J per held particle J, is
    /// counted in [`PlaneModel::held_heat`] (only while conduction is on, c from
    /// [`PlaneModel::set_conduction`]). Errors on an index out of range or a non-finite `t`.
    pub fn hold_temperature(&mut self, particles: &[usize], t: f64) -> Result<(), PlaneError> {
        self.hold_temperatures(&[(particles, t)])
    }

    /// [`PlaneModel::hold_temperature`] of several sets at once (later sets win on a shared particle),
    /// with one correction for all of them: the same result as one call with their union when they
    /// share a temperature (a correction per call would differ from it by round-off).
    pub fn hold_temperatures(&mut self, sets: &[(&[usize], f64)]) -> Result<(), PlaneError> {
        let n = self.particles.len();
        for &(particles, t) in sets {
            if !t.is_finite() {
                return Err(hold_error(format!("temperature must be finite, got {t}")));
            }
            if let Some(&i) = particles.iter().find(|&&i| i >= n) {
                return Err(hold_error(format!(
                    "particle index {i} out of range ({n} particles)"
                )));
            }
        }
        for &(particles, t) in sets {
            for &i in particles {
                match self.held.iter_mut().find(|h| h.0 == i) {
                    Some(h) => h.1 = t,
                    None => self.held.push((i, t)),
                }
            }
        }
        self.held.sort_by_key(|h| h.0);
        self.apply_held();
        Ok(())
    }

    /// Heat supplied so far through each particle by [`PlaneModel::hold_temperature`] (energy per
    /// thickness, positive into the body; 0 for free particles). With zero-flux boundaries elsewhere,
    /// the change of [`PlaneModel::thermal_energy`] equals the sum of these to round-off.
    pub fn held_heat(&self) -> &[f64] {
        &self.held_heat
    }

    /// Thermal energy c Σ_q w_q ρ₀ T_q (= c Σ_I m_I T_I for Gauss points; energy per thickness, with
    /// the specific heat of [`PlaneModel::set_conduction`]); `None` while conduction is off.
    pub fn thermal_energy(&self) -> Option<f64> {
        let (_, c) = self.conduction?;
        let w = &self.integration.quadrature.weights;
        Some(if self.integration.nodal {
            (0..self.states.len())
                .map(|i| c * self.mass[i] * self.states[i].temperature)
                .sum()
        } else {
            self.states
                .iter()
                .zip(w)
                .map(|(s, w)| c * w * self.density * s.temperature)
                .sum()
        })
    }

    /// Brings the held particles to their prescribed temperatures (see [`PlaneModel::hold_temperature`]).
    fn apply_held(&mut self) {
        if self.held.is_empty() {
            return;
        }
        let c = self.conduction.map(|(_, c)| c).unwrap_or(0.0);
        if self.integration.nodal {
            for &(i, t) in &self.held {
                let d = t - self.states[i].temperature;
                self.states[i].temperature = t;
                self.held_heat[i] += c * self.mass[i] * d;
            }
            return;
        }
        let tp = self.particle_temperatures();
        let nh = self.held.len();
        let mut pos = vec![usize::MAX; self.particles.len()];
        for (k, &(i, _)) in self.held.iter().enumerate() {
            pos[i] = k;
        }
        let rhs: Vec<f64> = self
            .held
            .iter()
            .map(|&(i, t)| self.mass[i] * (t - tp[i]))
            .collect();
        let table = &self.integration.table;
        let w = &self.integration.quadrature.weights;
        let rho = self.density;
        // Point values of Σ_J∈H N_J v_J.
        let at_points = |v: &[f64]| -> Vec<f64> {
            (0..w.len())
                .map(|q| {
                    table
                        .row(q)
                        .filter(|&e| pos[table.index[e] as usize] != usize::MAX)
                        .map(|e| table.value[e] * v[pos[table.index[e] as usize]])
                        .sum()
                })
                .collect()
        };
        let gram = |v: &[f64]| -> Vec<f64> {
            let u = at_points(v);
            self.held
                .iter()
                .map(|&(i, _)| {
                    (self.t_off[i]..self.t_off[i + 1])
                        .map(|r| {
                            let q = self.t_point[r] as usize;
                            w[q] * rho * table.value[self.t_entry[r] as usize] * u[q]
                        })
                        .sum()
                })
                .collect()
        };
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        // Conjugate gradients on the SPD Gram matrix of the held set.
        let mut x = vec![0.0; nh];
        let mut r = rhs.clone();
        let mut p = r.clone();
        let mut rr = dot(&r, &r);
        let stop = 1e-30 * rr;
        for _ in 0..(10 * nh + 100) {
            if rr <= stop || rr == 0.0 {
                break;
            }
            let gp = gram(&p);
            let alpha = rr / dot(&p, &gp);
            for k in 0..nh {
                x[k] += alpha * p[k];
                r[k] -= alpha * gp[k];
            }
            let rr_new = dot(&r, &r);
            let beta = rr_new / rr;
            rr = rr_new;
            for k in 0..nh {
                p[k] = r[k] + beta * p[k];
            }
        }
        let u = at_points(&x);
        for (s, du) in self.states.iter_mut().zip(&u) {
            s.temperature += du;
        }
        for (k, &(i, _)) in self.held.iter().enumerate() {
            self.held_heat[i] += c * self.mass[i] * x[k];
        }
    }

    /// Particles (reference configuration).
    pub fn particles(&self) -> &ParticleSet {
        &self.particles
    }

    /// Integration points and gradient table.
    pub fn integration(&self) -> &Integration {
        &self.integration
    }

    /// Lumped mass per particle (mass per unit thickness).
    pub fn lumped_mass(&self) -> &[f64] {
        &self.mass
    }

    /// The material.
    pub fn material(&self) -> &PlaneMaterial {
        &self.material
    }

    /// Number of integration points.
    pub fn n_points(&self) -> usize {
        self.states.len()
    }

    fn gradient(table: &ShapeTable, q: usize, d: &[f64]) -> [f64; 4] {
        let mut f = [1.0, 0.0, 0.0, 1.0];
        for e in table.row(q) {
            let i = table.index[e] as usize;
            let (gx, gy) = (table.grad[2 * e], table.grad[2 * e + 1]);
            let (ux, uy) = (d[2 * i], d[2 * i + 1]);
            f[0] += ux * gx;
            f[1] += ux * gy;
            f[2] += uy * gx;
            f[3] += uy * gy;
        }
        f
    }

    /// Deformation gradients at every integration point for coefficients `d` (2 per particle).
    pub fn deformation_gradients(&self, d: &[f64]) -> Vec<[f64; 4]> {
        let t = &self.integration.table;
        (0..self.n_points())
            .map(|q| Self::gradient(t, q, d))
            .collect()
    }

    /// Updates every integration point to the deformation of `d` (time step `dt` since the last update)
    /// and writes the internal force into `out` (2 per particle, force per thickness). `step` only names
    /// the step in errors.
    pub fn internal_force(
        &mut self,
        d: &[f64],
        dt: f64,
        step: u64,
        out: &mut [f64],
    ) -> Result<(), PlaneError> {
        let table = &self.integration.table;
        let weights = &self.integration.quadrature.weights;
        let material = self.material;
        let visc = self.viscosity;
        // Sound speed of the bulk viscosity: the largest longitudinal one (anisotropic: over all
        // directions).
        let c = (material.longitudinal_modulus() / self.density).sqrt();
        let (rho0, ell) = (self.density, self.spacing);
        let fs = &mut self.f_scratch;
        fs.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(ch, chunk)| {
                for (k, f) in chunk.iter_mut().enumerate() {
                    *f = Self::gradient(table, ch * CHUNK + k, d);
                }
            });
        // Check before the material sees it.
        for (q, f) in self.f_scratch.iter().enumerate() {
            if self.excluded[q] {
                continue;
            }
            let j = det(f);
            let x = &self.integration.quadrature.points[2 * q..2 * q + 2];
            if !j.is_finite() || f.iter().any(|v| !v.is_finite()) {
                return Err(PlaneError::NonFinite {
                    point: q,
                    position: [x[0], x[1]],
                    step,
                });
            }
            if j <= 0.0 {
                return Err(PlaneError::Inverted {
                    point: q,
                    position: [x[0], x[1]],
                    jac: j,
                    step,
                });
            }
        }
        let fs = &self.f_scratch;
        let excluded = &self.excluded;
        self.states
            .par_chunks_mut(CHUNK)
            .zip(self.wp.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ch, (st, wp))| {
                for k in 0..st.len() {
                    let q = ch * CHUNK + k;
                    if excluded[q] {
                        wp[k] = [0.0; 4];
                        continue;
                    }
                    let f = &fs[q];
                    let j_old = det(&st[k].f);
                    let mut p = material.update(&mut st[k], f, dt);
                    let mut qv = 0.0;
                    if let Some(v) = visc {
                        let j = det(f);
                        let trd = if dt > 0.0 {
                            (j - j_old) / (dt * 0.5 * (j + j_old))
                        } else {
                            0.0
                        };
                        if trd < 0.0 {
                            let rho = rho0 / j;
                            qv = rho * ell * (v.quadratic * ell * trd * trd - v.linear * c * trd);
                            let pv = piola_from_cauchy(&[0.0; 4], f, qv);
                            for (a, b) in p.iter_mut().zip(pv) {
                                *a += b;
                            }
                        }
                    }
                    st[k].q_visc = qv;
                    let w = weights[q];
                    wp[k] = [w * p[0], w * p[1], w * p[2], w * p[3]];
                }
            });
        self.gather(out);
        Ok(())
    }

    /// f_I = −Σ_q (w P)_q · ∇N_I(X_q), parallel over particles, ascending q within each.
    fn gather(&self, out: &mut [f64]) {
        let t = &self.integration.table;
        let wp = &self.wp;
        out.par_chunks_mut(2 * CHUNK)
            .enumerate()
            .for_each(|(ch, o)| {
                for k in 0..o.len() / 2 {
                    let i = ch * CHUNK + k;
                    let (mut fx, mut fy) = (0.0, 0.0);
                    for r in self.t_off[i]..self.t_off[i + 1] {
                        let q = self.t_point[r] as usize;
                        let e = self.t_entry[r] as usize;
                        let (gx, gy) = (t.grad[2 * e], t.grad[2 * e + 1]);
                        let p = &wp[q];
                        fx -= p[0] * gx + p[1] * gy;
                        fy -= p[2] * gx + p[3] * gy;
                    }
                    o[2 * k] = fx;
                    o[2 * k + 1] = fy;
                }
            });
    }

    /// K v with the small-strain elastic tangent of the material at the reference state (force):
    /// isotropic laws through their Lamé (λ, μ), [`PlaneMaterial::Anisotropic`] through its full
    /// Voigt stiffness (so the [`PlaneModel::stable_dt`] limit is set by the fastest direction).
    pub fn stiffness_apply(&mut self, v: &[f64], out: &mut [f64]) {
        let (lam, mu) = self.material.lame();
        let aniso = match &self.material {
            PlaneMaterial::Anisotropic(a) => Some(a.c),
            _ => None,
        };
        let table = &self.integration.table;
        let weights = &self.integration.quadrature.weights;
        let excluded = &self.excluded;
        self.wp
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(ch, wp)| {
                for (k, o) in wp.iter_mut().enumerate() {
                    let q = ch * CHUNK + k;
                    if excluded[q] {
                        *o = [0.0; 4];
                        continue;
                    }
                    let f = Self::gradient(table, q, v);
                    let (exx, eyy, exy) = (f[0] - 1.0, f[3] - 1.0, 0.5 * (f[1] + f[2]));
                    let tr = exx + eyy;
                    let w = weights[q];
                    let (sxx, syy, sxy) = match &aniso {
                        Some(c) => {
                            let e = [exx, eyy, 2.0 * exy];
                            let row = |r: &[f64; 3]| r[0] * e[0] + r[1] * e[1] + r[2] * e[2];
                            (row(&c[0]), row(&c[1]), row(&c[2]))
                        }
                        None => (
                            lam * tr + 2.0 * mu * exx,
                            lam * tr + 2.0 * mu * eyy,
                            2.0 * mu * exy,
                        ),
                    };
                    *o = [w * sxx, w * sxy, w * sxy, w * syy];
                }
            });
        self.gather(out);
        for o in out.iter_mut() {
            *o = -*o;
        }
    }

    /// Critical central-difference step 2/ω_max (time), ω²_max of M⁻¹K: the largest eigenvalue of
    /// M^{-½}KM^{-½} by the Lanczos process (deterministic sawtooth start, no reorthogonalisation:
    /// the extreme Ritz value is unaffected by ghost copies), the largest eigenvalue of the tridiagonal
    /// by Sturm bisection every 10 steps, stopped when it changes by ≤ 1e-7 relative over 10 steps (at
    /// most 3 000 steps). Like power iteration the Ritz value approaches ω²_max from below, but the
    /// clustered top of the spectrum costs ~√ the iterations (the power iteration this replaces needed
    /// ~10⁴ operator applications at 20 000 particles). The operator is restricted to the homogeneous
    /// constraints of `bc` (coefficient method: constrained dofs held at zero; transformation: the
    /// M-orthogonal projection onto C v = 0, Q M^{-½}KM^{-½} Q with Q = I − M^{-½}CᵀS⁻¹CM^{-½}).
    pub fn stable_dt(&mut self, bc: &Essential) -> f64 {
        let n = 2 * self.particles.len();
        let sqm: Vec<f64> = (0..n).map(|k| self.mass[k / 2].sqrt()).collect();
        let mut fixed = vec![false; n];
        let coefficient = bc.method() == crate::essential::EssentialMethod::Coefficient;
        if coefficient {
            for c in bc.dofs() {
                if c < n {
                    fixed[c] = true;
                }
            }
        }
        let transform = !coefficient && !bc.constraints().is_empty();
        // q ↦ Q q through v = M^{-½} q.
        let project = |q: &mut [f64]| {
            if transform {
                let mut v: Vec<f64> = q.iter().zip(&sqm).map(|(a, m)| a / m).collect();
                bc.project_homogeneous(&mut v);
                for k in 0..q.len() {
                    q[k] = v[k] * sqm[k];
                }
            }
        };
        let mut q: Vec<f64> = (0..n)
            .map(|k| {
                let i = k / 2;
                let x = self.particles.position(i);
                let s = ((x[0] / self.spacing).round() + (x[1] / self.spacing).round()) as i64;
                let sign = if (s + k as i64) % 2 == 0 { 1.0 } else { -1.0 };
                if fixed[k] {
                    0.0
                } else {
                    sign * (1.0 + (k % 7) as f64 / 14.0)
                }
            })
            .collect();
        project(&mut q);
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let nq = norm(&q);
        if nq == 0.0 {
            return f64::INFINITY;
        }
        q.iter_mut().for_each(|v| *v /= nq);
        let mut q_prev = vec![0.0; n];
        let mut v = vec![0.0; n];
        let mut w = vec![0.0; n];
        let (mut alpha, mut beta): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
        let mut theta_old = f64::NAN;
        let mut theta = 0.0;
        for j in 0..3000 {
            for k in 0..n {
                v[k] = q[k] / sqm[k];
            }
            self.stiffness_apply(&v, &mut w);
            for k in 0..n {
                w[k] = if fixed[k] { 0.0 } else { w[k] / sqm[k] };
            }
            project(&mut w);
            let a: f64 = q.iter().zip(&w).map(|(x, y)| x * y).sum();
            let b_prev = beta.last().copied().unwrap_or(0.0);
            for k in 0..n {
                w[k] -= a * q[k] + b_prev * q_prev[k];
            }
            alpha.push(a);
            let b = norm(&w);
            let done = b <= 1e-14 * a.abs().max(f64::MIN_POSITIVE);
            if (j + 1) % 10 == 0 || done {
                theta = tridiagonal_max_eigenvalue(&alpha, &beta);
                if done || (theta - theta_old).abs() <= 1e-7 * theta.abs() {
                    break;
                }
                theta_old = theta;
            }
            beta.push(b);
            std::mem::swap(&mut q_prev, &mut q);
            for k in 0..n {
                q[k] = w[k] / b;
            }
        }
        if theta > 0.0 {
            2.0 / theta.sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// A point field seen at the particles: SCNI points are the particles; for Gauss points the
    /// lumped projection Σ_q w_q N_I(X_q) f_q / Σ_q w_q N_I(X_q).
    pub fn at_particles(&self, f: impl Fn(&PointState) -> f64) -> Vec<f64> {
        if self.integration.nodal {
            return self.states.iter().map(f).collect();
        }
        let t = &self.integration.table;
        let w = &self.integration.quadrature.weights;
        (0..self.particles.len())
            .map(|i| {
                let (mut num, mut den) = (0.0, 0.0);
                for r in self.t_off[i]..self.t_off[i + 1] {
                    let q = self.t_point[r] as usize;
                    let c = w[q] * t.value[self.t_entry[r] as usize];
                    num += c * f(&self.states[q]);
                    den += c;
                }
                num / den
            })
            .collect()
    }

    /// Kinetic energy ½ Σ m_I |v_I|² (energy per thickness).
    pub fn kinetic_energy(&self, v: &[f64]) -> f64 {
        0.5 * v
            .iter()
            .enumerate()
            .map(|(k, v)| self.mass[k / 2] * v * v)
            .sum::<f64>()
    }

    /// Σ_q w_q W_q: strain energy (elastic) or stress work (plastic), energy per thickness; points
    /// excluded by [`PlaneModel::exclude_stiffness`] contribute nothing.
    pub fn stress_work(&self) -> f64 {
        self.states
            .iter()
            .zip(&self.integration.quadrature.weights)
            .zip(&self.excluded)
            .map(|((s, w), &x)| if x { 0.0 } else { w * s.work })
            .sum()
    }

    /// Switches off the integration points whose reference position (length) satisfies `exclude`
    /// (inside the MD region, where the atoms supply the internal force), and switches every other point
    /// back on: each call replaces the previous exclusion. Excluded points contribute nothing to
    /// [`PlaneModel::internal_force`], [`PlaneModel::stiffness_apply`] (hence the [`PlaneModel::stable_dt`]
    /// estimate) and [`PlaneModel::stress_work`]; their state is reset to the reference (F = I, no
    /// stress, no plastic strain, no work; the temperature is kept) and stays there. The lumped mass
    /// and heat conduction ([`PlaneModel::conduct`]) are unchanged. Returns the number of points excluded.
    pub fn exclude_stiffness(&mut self, exclude: impl Fn([f64; 2]) -> bool) -> usize {
        let pts = &self.integration.quadrature.points;
        let mut count = 0;
        for q in 0..self.states.len() {
            let x = exclude([pts[2 * q], pts[2 * q + 1]]);
            self.excluded[q] = x;
            if x {
                count += 1;
                let t = self.states[q].temperature;
                self.states[q] = PointState::reference(t);
            }
        }
        count
    }

    /// Whether integration point `q` is excluded by [`PlaneModel::exclude_stiffness`].
    pub fn is_excluded(&self, q: usize) -> bool {
        self.excluded[q]
    }

    /// One central-difference step from t_n = `t`: a_n = M⁻¹(f_int(d_n) + f_ext), corrected by `bc`
    /// ([`Essential::apply`]) so that v_{n+½} meets the prescribed velocity at t_n + ½Δt, then
    /// v_{n+½}, d_{n+1}.
    pub fn step(
        &mut self,
        s: &mut ContinuumState,
        dt: f64,
        t: f64,
        step: u64,
        bc: &Essential,
    ) -> Result<(), PlaneError> {
        self.step_inner(s, dt, t, step, bc, false).map(|_| ())
    }

    /// [`PlaneModel::step`], returning the force each essential constraint put on the body in this
    /// step ([`Essential::apply_reactions`], in the order of [`Essential::constraints`]): the same
    /// arithmetic, the same state.
    pub fn step_reactions(
        &mut self,
        s: &mut ContinuumState,
        dt: f64,
        t: f64,
        step: u64,
        bc: &Essential,
    ) -> Result<Vec<f64>, PlaneError> {
        self.step_inner(s, dt, t, step, bc, true)
    }

    fn step_inner(
        &mut self,
        s: &mut ContinuumState,
        dt: f64,
        t: f64,
        step: u64,
        bc: &Essential,
        reactions: bool,
    ) -> Result<Vec<f64>, PlaneError> {
        let mut a = std::mem::take(&mut s.a);
        let r = self.internal_force(&s.d, dt, step, &mut a);
        if let Err(e) = r {
            s.a = a;
            return Err(e);
        }
        for (k, ak) in a.iter_mut().enumerate() {
            *ak /= self.mass[k / 2];
        }
        let mass: &[f64] = if reactions { &self.mass } else { &[] };
        let f = bc.apply_reactions(&mut a, &s.v_half, t + 0.5 * dt, dt, mass);
        s.a = a;
        crate::integrate::advance(s, dt);
        self.conduct(dt);
        Ok(f)
    }
}

/// Largest eigenvalue of the symmetric tridiagonal with diagonal `a` and off-diagonal `b` (b[i] joins
/// rows i and i+1; extra entries ignored), by Sturm-count bisection on the Gershgorin interval.
fn tridiagonal_max_eigenvalue(a: &[f64], b: &[f64]) -> f64 {
    let m = a.len();
    let off = |i: usize| if i < m - 1 { b[i].abs() } else { 0.0 };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..m {
        let r = off(i) + if i > 0 { off(i - 1) } else { 0.0 };
        lo = lo.min(a[i] - r);
        hi = hi.max(a[i] + r);
    }
    // Number of eigenvalues below x.
    let below = |x: f64| {
        let mut c = 0usize;
        let mut d = 1.0;
        for i in 0..m {
            let bb = if i > 0 { off(i - 1) } else { 0.0 };
            d = a[i] - x - if i > 0 { bb * bb / d } else { 0.0 };
            if d == 0.0 {
                d = -f64::EPSILON * (x.abs() + f64::MIN_POSITIVE);
            }
            if d < 0.0 {
                c += 1;
            }
        }
        c
    };
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if below(mid) >= m {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}
