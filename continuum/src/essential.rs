//! Essential (Dirichlet) boundary conditions with the non-interpolating RK basis.
//!
//! RK shape functions do not interpolate: N_J(x_I) ≠ δ_IJ, so the physical velocity at a boundary
//! particle is u̇ʰ(x_I) = Σ_J N_J(x_I) v_J, not its coefficient v_I. Two methods:
//!
//! * [`EssentialMethod::Transformation`] (the default): the mixed transformation of Chen & Wang (2000),
//!   where only the constrained particles are transformed, with the transformation rows
//!   Λ_IJ = N_J(x_I) for constrained I. The prescribed value is imposed on the *physical* nodal value
//!   û_I = Σ_J Λ_IJ d_J, per component. With a lumped mass M in coefficient space, the transformed
//!   equations of motion (generalised coordinates [û_B; d_interior], the mass transformed consistently)
//!   are the constrained central-difference step
//!
//!   ```text
//!     a*      = M⁻¹ f                                         (unconstrained)
//!     S λ     = v̄(t_{n+½}) − C (v_{n−½} + Δt a*),   C_aJ = N_J(x_{I_a}),  S = C M⁻¹ Cᵀ
//!     a_n     = a* + M⁻¹ Cᵀ λ / Δt
//!   ```
//!
//!   so that C v_{n+½} = v̄(t_{n+½}) to round-off and C d_{n+1} = C d_n + Δt v̄(t_{n+½}): the
//!   prescribed velocity (and its time integral, the displacement) holds *at the boundary particle
//!   positions* for any boundary data, not only constant or linear data. The correction
//!   M⁻¹Cᵀλ is M-orthogonal to the constraint null space; for homogeneous data (fixed, symmetry) the
//!   constraint forces do no work and the discrete energy ½v_{n+½}ᵀMv_{n+½} + ½d_nᵀKd_{n+1} is
//!   conserved exactly. S is sparse (constraints of one component couple through shared particles);
//!   it is ordered by reverse Cuthill–McKee and factored once by an envelope Cholesky.
//! * [`EssentialMethod::Coefficient`]: the prescribed velocity is imposed on the constrained particles'
//!   own coefficients, v_I = v̄_I. Exact only for constant and linear boundary data (which RK
//!   reproduces); for curved data it errs by O(h²). Kept for comparison.
//!
//! A degree of freedom listed by several constraints keeps the last one (e.g. a corner shared by two
//! boundary sets takes the later set's condition).

use crate::plane::{Constraint, PlaneModel};
use crate::shape::{ShapeError, ShapeFunctions, ShapeOptions};
use std::collections::BTreeMap;
use thiserror::Error;

/// How essential conditions are imposed (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EssentialMethod {
    /// Mixed transformation (Chen & Wang 2000): prescribed values hold at the boundary particles'
    /// positions. Default.
    #[default]
    Transformation,
    /// Prescribed values on the constrained coefficients (exact for constant/linear data only).
    Coefficient,
}

/// Why essential conditions could not be set up.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EssentialError {
    /// A constraint names a degree of freedom beyond the particle set.
    #[error("essential condition on dof {dof}: only {n} degrees of freedom")]
    Dof {
        /// The degree of freedom.
        dof: usize,
        /// Number of degrees of freedom.
        n: usize,
    },
    /// A prescribed velocity or ramp is not finite (or the ramp is negative).
    #[error("essential condition on particle {particle} (component {component}): velocity {velocity} / ramp {ramp} must be finite, ramp ≥ 0")]
    Value {
        /// Particle.
        particle: usize,
        /// Component (0 = x, 1 = y).
        component: usize,
        /// Velocity (length/time).
        velocity: f64,
        /// Ramp (time).
        ramp: f64,
    },
    /// The constraint matrix is rank deficient at this particle (its constraint is a combination of
    /// the others: too many constrained particles inside one support).
    #[error("essential conditions: transformation singular at particle {particle} {position:?} (component {component}, pivot {pivot:.2e}); constrained particles too dense for the support")]
    Singular {
        /// Particle.
        particle: usize,
        /// Its position (length).
        position: [f64; 2],
        /// Component.
        component: usize,
        /// Relative pivot.
        pivot: f64,
    },
    /// Shape functions at a constrained particle failed.
    #[error("essential conditions: {0}")]
    Shape(#[from] ShapeError),
}

/// Essential conditions ready to apply each step (built once, after the model: it needs the lumped
/// mass). [`Essential::none`] is no condition at all.
#[derive(Debug, Clone, Default)]
pub struct Essential {
    method: EssentialMethod,
    /// Deduplicated constraints, ascending dof.
    constraints: Vec<Constraint>,
    /// Transformation only: rows of C (CSR over constraints; entries = (dof, N_J(x_I))).
    c_off: Vec<usize>,
    c_dof: Vec<u32>,
    c_val: Vec<f64>,
    /// Inverse lumped mass per dof.
    inv_mass: Vec<f64>,
    /// Factor of S in the permuted order.
    chol: Option<Envelope>,
}

impl Essential {
    /// No essential conditions.
    pub fn none() -> Self {
        Self::default()
    }

    /// Sets up `constraints` on `model` by `method`. Later entries on the same dof replace earlier ones.
    pub fn new(
        model: &PlaneModel,
        constraints: &[Constraint],
        method: EssentialMethod,
    ) -> Result<Self, EssentialError> {
        let p = model.particles();
        let n = 2 * p.len();
        let mut by_dof: BTreeMap<usize, Constraint> = BTreeMap::new();
        for c in constraints {
            if c.dof >= n {
                return Err(EssentialError::Dof { dof: c.dof, n });
            }
            if !(c.velocity.is_finite() && c.ramp.is_finite() && c.ramp >= 0.0) {
                return Err(EssentialError::Value {
                    particle: c.dof / 2,
                    component: c.dof % 2,
                    velocity: c.velocity,
                    ramp: c.ramp,
                });
            }
            by_dof.insert(c.dof, *c);
        }
        let constraints: Vec<Constraint> = by_dof.into_values().collect();
        let mut out = Self {
            method,
            constraints,
            ..Self::default()
        };
        if method == EssentialMethod::Coefficient || out.constraints.is_empty() {
            return Ok(out);
        }
        out.inv_mass = (0..n).map(|k| 1.0 / model.lumped_mass()[k / 2]).collect();
        // Rows of C: N_J(x_I) at each constrained particle (evaluated once per particle).
        let mut parts: Vec<usize> = out.constraints.iter().map(|c| c.dof / 2).collect();
        parts.dedup();
        let pts: Vec<f64> = parts.iter().flat_map(|&i| p.position(i).to_vec()).collect();
        let t = ShapeFunctions::evaluate_with(p, &pts, false, &ShapeOptions::default())?;
        out.c_off.push(0);
        for c in &out.constraints {
            let (i, k) = (c.dof / 2, c.dof % 2);
            let row = parts.binary_search(&i).unwrap_or(0);
            for e in t.row(row) {
                out.c_dof.push(2 * t.index[e] + k as u32);
                out.c_val.push(t.value[e]);
            }
            out.c_off.push(out.c_dof.len());
        }
        // S = C M⁻¹ Cᵀ, assembled over the dofs (each dof's list of rows touching it, ascending).
        let nc = out.constraints.len();
        let mut touching: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
        for a in 0..nc {
            for e in out.c_off[a]..out.c_off[a + 1] {
                touching[out.c_dof[e] as usize].push((a as u32, out.c_val[e]));
            }
        }
        let mut rows: Vec<Vec<(u32, f64)>> = vec![Vec::new(); nc];
        for (j, list) in touching.iter().enumerate() {
            let w = out.inv_mass[j];
            for &(a, ca) in list {
                for &(b, cb) in list {
                    rows[a as usize].push((b, ca * cb * w));
                }
            }
        }
        let rows: Vec<Vec<(u32, f64)>> = rows
            .into_iter()
            .map(|mut r| {
                r.sort_by_key(|e| e.0); // stable: each entry sums in ascending dof order
                let mut m: Vec<(u32, f64)> = Vec::with_capacity(r.len());
                for (b, v) in r {
                    match m.last_mut() {
                        Some(l) if l.0 == b => l.1 += v,
                        _ => m.push((b, v)),
                    }
                }
                m
            })
            .collect();
        let env = Envelope::factor(&rows).map_err(|(a, pivot)| {
            let c = out.constraints[a];
            let x = p.position(c.dof / 2);
            EssentialError::Singular {
                particle: c.dof / 2,
                position: [x[0], x[1]],
                component: c.dof % 2,
                pivot,
            }
        })?;
        out.chol = Some(env);
        Ok(out)
    }

    /// The method in use.
    pub fn method(&self) -> EssentialMethod {
        self.method
    }

    /// The constraints after deduplication, ascending dof.
    pub fn constraints(&self) -> &[Constraint] {
        &self.constraints
    }

    /// The constrained dofs, ascending.
    pub fn dofs(&self) -> Vec<usize> {
        self.constraints.iter().map(|c| c.dof).collect()
    }

    /// The constrained quantity for each constraint: Σ_J N_J(x_I) x_{J,k} (transformation) or the
    /// coefficient x_{I,k} (coefficient method), for a coefficient vector `x` (2 per particle).
    pub fn constrained_values(&self, x: &[f64]) -> Vec<f64> {
        match self.method {
            EssentialMethod::Coefficient => self.constraints.iter().map(|c| x[c.dof]).collect(),
            EssentialMethod::Transformation => (0..self.constraints.len())
                .map(|a| self.row_dot(a, x))
                .collect(),
        }
    }

    fn row_dot(&self, a: usize, x: &[f64]) -> f64 {
        (self.c_off[a]..self.c_off[a + 1])
            .map(|e| self.c_val[e] * x[self.c_dof[e] as usize])
            .sum()
    }

    /// Adds the M-orthogonal correction M⁻¹Cᵀλ to `v` so that the constrained values of `v` equal
    /// `target[a]` (one per constraint); the coefficient method overwrites the coefficients.
    /// Returns λ (transformation; empty for the coefficient method, or without constraints).
    fn correct_to(&self, v: &mut [f64], target: impl Fn(usize) -> f64) -> Vec<f64> {
        match self.method {
            EssentialMethod::Coefficient => {
                for (a, c) in self.constraints.iter().enumerate() {
                    v[c.dof] = target(a);
                }
                Vec::new()
            }
            EssentialMethod::Transformation => {
                let Some(chol) = &self.chol else {
                    return Vec::new();
                };
                let mut r: Vec<f64> = (0..self.constraints.len())
                    .map(|a| target(a) - self.row_dot(a, v))
                    .collect();
                chol.solve(&mut r);
                for (a, l) in r.iter().enumerate() {
                    for e in self.c_off[a]..self.c_off[a + 1] {
                        let j = self.c_dof[e] as usize;
                        v[j] += self.inv_mass[j] * self.c_val[e] * l;
                    }
                }
                r
            }
        }
    }

    /// Makes the velocity coefficients `v` meet the prescribed velocities at time `t`.
    pub fn impose_velocity(&self, v: &mut [f64], t: f64) {
        self.correct_to(v, |a| self.constraints[a].velocity_at(t));
    }

    /// Projects `v` onto the homogeneous constraints (constrained values zero): the constrained
    /// subspace the stable time step is computed on.
    pub fn project_homogeneous(&self, v: &mut [f64]) {
        self.correct_to(v, |_| 0.0);
    }

    /// Replaces the unconstrained accelerations `a` (= M⁻¹f) so that v_{n+½} = v_{n−½} + Δt a meets
    /// the prescribed velocity at t_{n+½} = `t_half`.
    pub fn apply(&self, a: &mut [f64], v_half: &[f64], t_half: f64, dt: f64) {
        self.apply_reactions(a, v_half, t_half, dt, &[]);
    }

    /// [`Essential::apply`], returning the force each constraint puts on the body (one per constraint,
    /// in the order of [`Essential::constraints`]; mass·length/time², per unit thickness in plane
    /// strain): transformation, the share Σ_J N_J(x_I) λ_a/Δt of the reaction Cᵀλ/Δt that the
    /// constraint's row carries; coefficient, m_I Δa on its dof (`mass`: the lumped mass per particle;
    /// empty: no reactions computed). The sum over the constraints of a component is the whole force
    /// the conditions add in that component: Σ_J M_J Δa_J, the momentum they give per step over Δt.
    pub fn apply_reactions(
        &self,
        a: &mut [f64],
        v_half: &[f64],
        t_half: f64,
        dt: f64,
        mass: &[f64],
    ) -> Vec<f64> {
        if self.constraints.is_empty() {
            return Vec::new();
        }
        match self.method {
            EssentialMethod::Coefficient => {
                let mut r = Vec::new();
                for c in &self.constraints {
                    let before = a[c.dof];
                    a[c.dof] = (c.velocity_at(t_half) - v_half[c.dof]) / dt;
                    if let Some(m) = mass.get(c.dof / 2) {
                        r.push(m * (a[c.dof] - before));
                    }
                }
                r
            }
            EssentialMethod::Transformation => {
                let mut v: Vec<f64> = v_half
                    .iter()
                    .zip(a.iter())
                    .map(|(v, a)| v + dt * a)
                    .collect();
                let before = v.clone();
                let lambda = self.correct_to(&mut v, |a| self.constraints[a].velocity_at(t_half));
                for k in 0..a.len() {
                    if v[k] != before[k] {
                        a[k] += (v[k] - before[k]) / dt;
                    }
                }
                if mass.is_empty() {
                    return Vec::new();
                }
                lambda
                    .iter()
                    .enumerate()
                    .map(|(c, l)| {
                        let row: f64 = self.c_val[self.c_off[c]..self.c_off[c + 1]].iter().sum();
                        row * l / dt
                    })
                    .collect()
            }
        }
    }
}

/// Envelope (profile) Cholesky of a sparse SPD matrix in reverse Cuthill–McKee order.
#[derive(Debug, Clone)]
struct Envelope {
    /// perm[new] = old.
    perm: Vec<usize>,
    /// First column of each (new) row's envelope.
    first: Vec<usize>,
    /// Offsets of each row's entries first..=i in `l`.
    off: Vec<usize>,
    l: Vec<f64>,
}

impl Envelope {
    /// Factors the symmetric matrix given by sparse rows (column, value), both triangles present.
    /// Error: (old row, relative pivot) at a non-positive or vanishing pivot.
    fn factor(rows: &[Vec<(u32, f64)>]) -> Result<Self, (usize, f64)> {
        let n = rows.len();
        // Reverse Cuthill–McKee, each component from its lowest-degree unvisited node (ties: index).
        let deg: Vec<usize> = rows.iter().map(|r| r.len()).collect();
        let mut order = Vec::with_capacity(n);
        let mut seen = vec![false; n];
        let mut starts: Vec<usize> = (0..n).collect();
        starts.sort_by_key(|&i| (deg[i], i));
        for &s in &starts {
            if seen[s] {
                continue;
            }
            seen[s] = true;
            let mut head = order.len();
            order.push(s);
            while head < order.len() {
                let u = order[head];
                head += 1;
                let mut nb: Vec<usize> = rows[u]
                    .iter()
                    .map(|e| e.0 as usize)
                    .filter(|&v| !seen[v])
                    .collect();
                nb.sort_by_key(|&v| (deg[v], v));
                for v in nb {
                    if !seen[v] {
                        seen[v] = true;
                        order.push(v);
                    }
                }
            }
        }
        order.reverse();
        let mut inv = vec![0usize; n];
        for (new, &old) in order.iter().enumerate() {
            inv[old] = new;
        }
        let mut first: Vec<usize> = (0..n).collect();
        for (old, r) in rows.iter().enumerate() {
            let i = inv[old];
            for &(c, _) in r {
                let j = inv[c as usize];
                if j < i {
                    first[i] = first[i].min(j);
                }
            }
        }
        let mut off = vec![0usize; n + 1];
        for i in 0..n {
            off[i + 1] = off[i] + (i - first[i] + 1);
        }
        let mut l = vec![0.0; off[n]];
        for (old, r) in rows.iter().enumerate() {
            let i = inv[old];
            for &(c, v) in r {
                let j = inv[c as usize];
                if j <= i {
                    l[off[i] + j - first[i]] = v;
                }
            }
        }
        for i in 0..n {
            let diag0 = l[off[i + 1] - 1];
            for j in first[i]..=i {
                let k0 = first[i].max(first[j]);
                let mut s = l[off[i] + j - first[i]];
                for k in k0..j {
                    s -= l[off[i] + k - first[i]] * l[off[j] + k - first[j]];
                }
                if j < i {
                    l[off[i] + j - first[i]] = s / l[off[j + 1] - 1];
                } else {
                    if s.is_nan() || s <= 1e-12 * diag0 || !s.is_finite() {
                        return Err((order[i], s / diag0));
                    }
                    l[off[i + 1] - 1] = s.sqrt();
                }
            }
        }
        Ok(Self {
            perm: order,
            first,
            off,
            l,
        })
    }

    /// Solves S x = b in place (b in the original order).
    fn solve(&self, b: &mut [f64]) {
        let n = self.perm.len();
        let mut y: Vec<f64> = self.perm.iter().map(|&o| b[o]).collect();
        for i in 0..n {
            let mut s = y[i];
            for k in self.first[i]..i {
                s -= self.l[self.off[i] + k - self.first[i]] * y[k];
            }
            y[i] = s / self.l[self.off[i + 1] - 1];
        }
        for i in (0..n).rev() {
            y[i] /= self.l[self.off[i + 1] - 1];
            let yi = y[i];
            for k in self.first[i]..i {
                y[k] -= self.l[self.off[i] + k - self.first[i]] * yi;
            }
        }
        for (new, &old) in self.perm.iter().enumerate() {
            b[old] = y[new];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_cholesky_solves_a_sparse_spd_system() {
        // Tridiagonal + one long-range coupling, scrambled order.
        let n = 9;
        let mut dense = vec![vec![0.0; n]; n];
        for i in 0..n {
            dense[i][i] = 4.0 + i as f64 * 0.1;
            if i + 1 < n {
                dense[i][i + 1] = -1.0;
                dense[i + 1][i] = -1.0;
            }
        }
        dense[0][8] = 0.5;
        dense[8][0] = 0.5;
        let rows: Vec<Vec<(u32, f64)>> = dense
            .iter()
            .map(|r| {
                r.iter()
                    .enumerate()
                    .filter(|(_, v)| **v != 0.0)
                    .map(|(j, v)| (j as u32, *v))
                    .collect()
            })
            .collect();
        let f = Envelope::factor(&rows).expect("spd");
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| dense[i][j] * x[j]).sum())
            .collect();
        f.solve(&mut b);
        let err = b
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-14, "{err}");
        // Singular: a zero row.
        let mut bad = rows.clone();
        bad[3] = vec![(3, 0.0)];
        bad[2].retain(|e| e.0 != 3);
        bad[4].retain(|e| e.0 != 3);
        assert!(Envelope::factor(&bad).is_err());
    }
}
