//! Mass-weighted least-squares projection of atomic displacements (or velocities) onto particle coefficients
//! (Wagner & Liu 2003 §3; DESIGN §8: w = M⁻¹ Nᵀ M_A q).

use continuum::ShapeTable;
use nalgebra::{DMatrix, DVector};

use crate::table::{check_len, check_table};
use crate::BridgeError;

/// Relative pivot threshold of the Cholesky factorisation: a pivot below this × the largest diagonal entry
/// of M counts as "not positive definite".
const PIVOT_TOLERANCE: f64 = 1e-12;

/// Projection onto the coefficients w_I of a particle set P, factorised once.
///
/// Minimises Σ_α m_α |q_α − Σ_{I∈P} N_I(x_α) w_I − r_α|², where r_α = Σ_{J∉P} N_J(x_α) d_J is the given
/// contribution of the particles that are not projected: w = M⁻¹ N_Pᵀ M_A (q − r), M = N_Pᵀ M_A N_P
/// (|P| × |P|, one matrix for every component because the shape functions are scalar).
#[derive(Debug, Clone)]
pub struct Projection {
    table: ShapeTable,
    masses: Vec<f64>,
    particles: Vec<u32>,
    /// Position of particle I in P, or `u32::MAX` when I ∉ P.
    slot: Vec<u32>,
    /// Lower Cholesky factor L of M = L Lᵀ [mass^½].
    chol: DMatrix<f64>,
    rhs: DVector<f64>,
    dim: usize,
    n_atoms: usize,
    n_particles: usize,
}

impl Projection {
    /// Builds and factorises M for atoms at the points of `table` (values N_I(x_α) only; spatial dimension =
    /// number of displacement components), atomic masses `masses` [mass], projected particles `particles`
    /// (indices < `n_particles`, no repeats; their order is the order of w).
    ///
    /// Errors: malformed table, wrong lengths, non-positive mass, repeated particle, and
    /// [`BridgeError::NotPositiveDefinite`] naming the first particle whose Cholesky pivot fails (its support
    /// holds too few atoms to determine it).
    pub fn new(
        table: ShapeTable,
        masses: &[f64],
        particles: &[u32],
        n_particles: usize,
    ) -> Result<Self, BridgeError> {
        let n_atoms = check_table(&table, n_particles)?;
        check_len("atom masses", n_atoms, masses.len())?;
        if let Some(&m) = masses.iter().find(|m| !(m.is_finite() && **m > 0.0)) {
            return Err(BridgeError::InvalidParameter {
                name: "atom mass",
                value: m,
                reason: "must be finite and > 0",
            });
        }
        let mut slot = vec![u32::MAX; n_particles];
        for (s, &p) in particles.iter().enumerate() {
            let Some(entry) = slot.get_mut(p as usize) else {
                return Err(BridgeError::ParticleOutOfRange {
                    particle: p,
                    n_particles,
                });
            };
            if *entry != u32::MAX {
                return Err(BridgeError::Invalid {
                    what: "projected particle set",
                    reason: format!("particle {p} appears twice"),
                });
            }
            *entry = s as u32;
        }
        let np = particles.len();
        let mut m = DMatrix::<f64>::zeros(np, np);
        for (alpha, &mass) in masses.iter().enumerate() {
            let row = table.offsets[alpha]..table.offsets[alpha + 1];
            for e1 in row.clone() {
                let s1 = slot[table.index[e1] as usize];
                if s1 == u32::MAX {
                    continue;
                }
                for e2 in row.clone() {
                    let s2 = slot[table.index[e2] as usize];
                    if s2 != u32::MAX {
                        m[(s1 as usize, s2 as usize)] += mass * table.value[e1] * table.value[e2];
                    }
                }
            }
        }
        let chol = cholesky(m, particles)?;
        let dim = table.dim.max(1);
        Ok(Self {
            table,
            masses: masses.to_vec(),
            particles: particles.to_vec(),
            slot,
            chol,
            rhs: DVector::zeros(np),
            dim,
            n_atoms,
            n_particles,
        })
    }

    /// The projected particle set P, in the order of w.
    pub fn particles(&self) -> &[u32] {
        &self.particles
    }

    /// w = M⁻¹ N_Pᵀ M_A (q − r): `q` atomic displacements (or velocities), `r` the non-projected particles'
    /// contribution at the atoms ([`Projection::unprojected`]), both flat [atom][dim]; `w` flat [slot in P][dim]
    /// [same unit as q]. Allocation-free; sums in atom order.
    pub fn project(&mut self, q: &[f64], r: &[f64], w: &mut [f64]) -> Result<(), BridgeError> {
        let dim = self.dim;
        check_len("atomic displacements q", self.n_atoms * dim, q.len())?;
        check_len("non-projected contribution r", self.n_atoms * dim, r.len())?;
        check_len(
            "projected coefficients w",
            self.particles.len() * dim,
            w.len(),
        )?;
        for c in 0..dim {
            self.rhs.fill(0.0);
            for alpha in 0..self.n_atoms {
                let y = self.masses[alpha] * (q[alpha * dim + c] - r[alpha * dim + c]);
                for e in self.table.offsets[alpha]..self.table.offsets[alpha + 1] {
                    let s = self.slot[self.table.index[e] as usize];
                    if s != u32::MAX {
                        self.rhs[s as usize] += self.table.value[e] * y;
                    }
                }
            }
            // M = L Lᵀ: solve L y = b, then Lᵀ w = y (in place; pivots are > 0 by construction).
            self.chol.solve_lower_triangular_mut(&mut self.rhs);
            self.chol.tr_solve_lower_triangular_mut(&mut self.rhs);
            for (s, x) in self.rhs.iter().enumerate() {
                w[s * dim + c] = *x;
            }
        }
        Ok(())
    }

    /// r_α = Σ_{J∉P} N_J(x_α) d_J from the full coefficient array `d` (flat [particle][dim]); `r` flat
    /// [atom][dim]. Allocation-free.
    pub fn unprojected(&self, d: &[f64], r: &mut [f64]) -> Result<(), BridgeError> {
        let dim = self.dim;
        check_len("particle coefficients d", self.n_particles * dim, d.len())?;
        check_len("non-projected contribution r", self.n_atoms * dim, r.len())?;
        for alpha in 0..self.n_atoms {
            for c in 0..dim {
                let mut s = 0.0;
                for e in self.table.offsets[alpha]..self.table.offsets[alpha + 1] {
                    let p = self.table.index[e] as usize;
                    if self.slot[p] == u32::MAX {
                        s += self.table.value[e] * d[p * dim + c];
                    }
                }
                r[alpha * dim + c] = s;
            }
        }
        Ok(())
    }
}

/// Cholesky M = L Lᵀ (column by column, fixed order), naming the particle of the first failed pivot.
fn cholesky(mut m: DMatrix<f64>, particles: &[u32]) -> Result<DMatrix<f64>, BridgeError> {
    let n = m.nrows();
    let scale = (0..n).map(|i| m[(i, i)]).fold(0.0_f64, f64::max);
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        if d.is_nan() || d <= PIVOT_TOLERANCE * scale {
            return Err(BridgeError::NotPositiveDefinite {
                particle: particles[j],
                pivot: d,
            });
        }
        let l = d.sqrt();
        m[(j, j)] = l;
        for i in j + 1..n {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = s / l;
        }
    }
    m.fill_upper_triangle(0.0, 1);
    Ok(m)
}

/// Particles whose support lies entirely within the atom region: they appear in `atoms` (a table at the
/// atom sites) and in no row of `outside` (a table at points that sample the body outside Ω_md densely
/// enough to hit every support that leaves it, e.g. the continuum quadrature points outside Ω_md). Ascending.
pub fn fully_covered(atoms: &ShapeTable, outside: &ShapeTable) -> Vec<u32> {
    let n = atoms
        .index
        .iter()
        .chain(&outside.index)
        .map(|&p| p as usize + 1)
        .max()
        .unwrap_or(0);
    let mut state = vec![0u8; n]; // bit 0: touches an atom; bit 1: touches an outside point
    for (&p, &v) in atoms.index.iter().zip(&atoms.value) {
        if v != 0.0 {
            state[p as usize] |= 1;
        }
    }
    for (&p, &v) in outside.index.iter().zip(&outside.value) {
        if v != 0.0 {
            state[p as usize] |= 2;
        }
    }
    (0..n as u32).filter(|&p| state[p as usize] == 1).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::hat_table;

    /// 11 hat particles at 0..=10 (h = 1), atoms on [2, 8] with spacing 0.3.
    fn setup() -> (ShapeTable, Vec<f64>, Vec<u32>) {
        let atoms: Vec<f64> = (0..=20).map(|i| 2.0 + 0.3 * i as f64).collect();
        let outside: Vec<f64> = (0..=100)
            .map(|i| 0.1 * i as f64)
            .filter(|x| *x < 2.0 || *x > 8.0)
            .collect();
        let at = hat_table(&atoms, 1.0, 11);
        let p = fully_covered(&at, &hat_table(&outside, 1.0, 11));
        let masses: Vec<f64> = (0..atoms.len())
            .map(|i| 1.0 + 0.5 * (i as f64).sin())
            .collect();
        (at, masses, p)
    }

    #[test]
    fn fully_covered_particles_are_the_interior_ones() {
        let (_, _, p) = setup();
        assert_eq!(p, vec![3, 4, 5, 6, 7]);
    }

    #[test]
    fn exact_reproduction_in_the_span() {
        let (at, masses, p) = setup();
        let mut proj = Projection::new(at.clone(), &masses, &p, 11).expect("projection");
        // Full coefficients d; the projected ones are replaced by w*.
        let d: Vec<f64> = (0..11)
            .map(|i| 0.3 * i as f64 - 0.02 * (i * i) as f64)
            .collect();
        let w_star = [0.7, -1.1, 0.25, 3.0, -0.4];
        let mut d_full = d.clone();
        for (s, &i) in p.iter().enumerate() {
            d_full[i as usize] = w_star[s];
        }
        let q: Vec<f64> = (0..masses.len())
            .map(|a| {
                (at.offsets[a]..at.offsets[a + 1])
                    .map(|e| at.value[e] * d_full[at.index[e] as usize])
                    .sum()
            })
            .collect();
        let mut r = vec![0.0; masses.len()];
        proj.unprojected(&d, &mut r).expect("r");
        let mut w = vec![0.0; p.len()];
        proj.project(&q, &r, &mut w).expect("project");
        for (a, b) in w.iter().zip(&w_star) {
            assert!((a - b).abs() < 1e-13, "{a} vs {b}");
        }
    }

    #[test]
    fn residual_is_mass_orthogonal_to_the_span() {
        let (at, masses, p) = setup();
        let mut proj = Projection::new(at.clone(), &masses, &p, 11).expect("projection");
        let q: Vec<f64> = (0..masses.len())
            .map(|a| (1.7 * a as f64).sin() + 0.1 * a as f64)
            .collect();
        let r: Vec<f64> = (0..masses.len())
            .map(|a| 0.05 * (0.3 * a as f64).cos())
            .collect();
        let mut w = vec![0.0; p.len()];
        proj.project(&q, &r, &mut w).expect("project");
        let slot = |i: u32| p.iter().position(|&x| x == i);
        let mut ortho = vec![0.0; p.len()];
        for a in 0..masses.len() {
            let rows = at.offsets[a]..at.offsets[a + 1];
            let fit: f64 = rows
                .clone()
                .filter_map(|e| slot(at.index[e]).map(|s| at.value[e] * w[s]))
                .sum();
            let e = q[a] - r[a] - fit;
            for k in rows {
                if let Some(s) = slot(at.index[k]) {
                    ortho[s] += masses[a] * at.value[k] * e;
                }
            }
        }
        for o in &ortho {
            assert!(o.abs() < 1e-13, "{ortho:?}");
        }
        // Optimality: perturbing w increases the weighted residual.
        let cost = |w: &[f64]| -> f64 {
            (0..masses.len())
                .map(|a| {
                    let fit: f64 = (at.offsets[a]..at.offsets[a + 1])
                        .filter_map(|e| slot(at.index[e]).map(|s| at.value[e] * w[s]))
                        .sum();
                    masses[a] * (q[a] - r[a] - fit).powi(2)
                })
                .sum()
        };
        let c0 = cost(&w);
        for s in 0..w.len() {
            let mut w2 = w.clone();
            w2[s] += 1e-3;
            assert!(cost(&w2) > c0);
        }
    }

    #[test]
    fn uncovered_particle_is_named() {
        let (at, masses, _) = setup();
        let err =
            Projection::new(at, &masses, &[4, 0, 5], 11).expect_err("particle 0 has no atoms");
        assert!(
            matches!(err, BridgeError::NotPositiveDefinite { particle: 0, .. }),
            "{err}"
        );
        println!("{err}");
    }
}
