//! Atomistic internal force lumped onto the particles in the overlap (Xu, Yu, Chen 2013 §2.3).

use continuum::ShapeTable;

use crate::table::{check_len, check_table, particle_count};
use crate::BridgeError;

/// f_I = Σ_α N_I(x_α) f_α over the particles whose support touches an atom.
///
/// f_α are the atoms' interior forces (from bonds inside Ω_md only) [force]; the shape table is evaluated at
/// the atom sites in the reference configuration (values only).
#[derive(Debug, Clone)]
pub struct OverlapForce {
    table: ShapeTable,
    particles: Vec<u32>,
    /// Slot in `particles` of each table entry.
    entry_slot: Vec<u32>,
    dim: usize,
    n_atoms: usize,
}

impl OverlapForce {
    /// Collects the particles that appear in `table` (ascending). Errors: malformed table.
    pub fn new(table: ShapeTable) -> Result<Self, BridgeError> {
        let n_particles = particle_count(&table);
        let n_atoms = check_table(&table, n_particles)?;
        let mut slot = vec![u32::MAX; n_particles];
        for &p in &table.index {
            slot[p as usize] = 0;
        }
        let mut particles = Vec::new();
        for (p, s) in slot.iter_mut().enumerate() {
            if *s == 0 {
                *s = particles.len() as u32;
                particles.push(p as u32);
            }
        }
        let entry_slot = table.index.iter().map(|&p| slot[p as usize]).collect();
        let dim = table.dim.max(1);
        Ok(Self {
            table,
            particles,
            entry_slot,
            dim,
            n_atoms,
        })
    }

    /// Particles that receive a force, ascending; the order of [`OverlapForce::apply`]'s output.
    pub fn particles(&self) -> &[u32] {
        &self.particles
    }

    /// f_I = Σ_α N_I(x_α) f_α: `f_atoms` flat [atom][dim] [force], `out` flat [slot][dim] [force].
    /// Sums in atom order (deterministic); allocation-free.
    pub fn apply(&self, f_atoms: &[f64], out: &mut [f64]) -> Result<(), BridgeError> {
        let dim = self.dim;
        check_len("atom forces", self.n_atoms * dim, f_atoms.len())?;
        check_len(
            "overlap particle forces",
            self.particles.len() * dim,
            out.len(),
        )?;
        out.iter_mut().for_each(|x| *x = 0.0);
        for a in 0..self.n_atoms {
            for e in self.table.offsets[a]..self.table.offsets[a + 1] {
                let s = self.entry_slot[e] as usize;
                let w = self.table.value[e];
                for c in 0..dim {
                    out[s * dim + c] += w * f_atoms[a * dim + c];
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::hat_table;

    #[test]
    fn total_force_and_moment_are_preserved() {
        // Hats are a partition of unity with linear completeness: Σ_I f_I = Σ_α f_α and
        // Σ_I X_I f_I = Σ_α x_α f_α.
        let xs: Vec<f64> = (0..17).map(|i| 2.1 + 0.37 * i as f64).collect();
        let f: Vec<f64> = xs.iter().map(|x| (3.0 * x).sin() - 0.2).collect();
        let ov = OverlapForce::new(hat_table(&xs, 1.0, 12)).expect("overlap");
        assert_eq!(ov.particles(), &[2, 3, 4, 5, 6, 7, 8, 9]);
        let mut out = vec![0.0; ov.particles().len()];
        ov.apply(&f, &mut out).expect("apply");
        let total: f64 = f.iter().sum();
        let moment: f64 = xs.iter().zip(&f).map(|(x, f)| x * f).sum();
        let t2: f64 = out.iter().sum();
        let m2: f64 = ov
            .particles()
            .iter()
            .zip(&out)
            .map(|(&p, f)| p as f64 * f)
            .sum();
        assert!(
            (total - t2).abs() < 1e-13 && (moment - m2).abs() < 1e-12,
            "{total} {t2} {moment} {m2}"
        );
        assert!(ov.apply(&f[1..], &mut out).is_err());
    }
}
