//! Time integration: velocity Verlet with prescribed ghosts, and the kinetic energy.

use crate::bonds::{BondList, Evaluate, Forces};
use crate::error::positive;
use crate::potential::PairPotential;
use crate::system::System;
use crate::units::Units;
use crate::Result;

/// Velocity Verlet (Swope et al. 1982) for the integrated atoms (Real and Boundary); Ghost
/// positions are set by the caller.
///
/// One step from `t` to `t + dt`, with `a = c f/m` (`c` = [`Units::force_to_accel`]):
/// 1. `v += ½ dt a(t)` (Real, Boundary);
/// 2. `x += dt v` (Real, Boundary);
/// 3. the caller sets the Ghost positions for `t + dt` (it may read the new Real positions —
///    the THK boundary needs the boundary atom's current position);
/// 4. forces at `t + dt`: `f = f_bonds + f_ext`;
/// 5. `v += ½ dt a(t + dt)` (Real, Boundary).
///
/// Precondition: `sys.f` holds the force at the current positions — call
/// [`VelocityVerlet::init_forces`] once before the first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityVerlet {
    /// Time step δt (time), > 0.
    pub dt: f64,
    /// Unit system, for the force → acceleration factor.
    pub units: Units,
}

impl VelocityVerlet {
    /// A validated integrator with time step `dt` (time).
    pub fn new(dt: f64, units: Units) -> Result<Self> {
        positive("md.dt", dt)?;
        Ok(VelocityVerlet { dt, units })
    }

    /// Evaluate the forces at the current positions into `forces` and set
    /// `sys.f = forces.all + sys.f_ext`.
    pub fn init_forces<P: PairPotential>(
        &self,
        sys: &mut System,
        bonds: &BondList<P>,
        eval: Evaluate,
        forces: &mut Forces,
    ) -> Result<()> {
        bonds.compute(sys, eval, forces)?;
        total_force(sys, forces);
        Ok(())
    }

    /// Advance one step `t → t + dt` (see the type's documentation). `substep` is passed to
    /// `set_ghosts` (the index of this step within the caller's outer step); `eval` says whether
    /// the force evaluation at `t + dt` also computes energies and virial.
    pub fn step<P: PairPotential>(
        &self,
        sys: &mut System,
        bonds: &BondList<P>,
        forces: &mut Forces,
        eval: Evaluate,
        substep: usize,
        mut set_ghosts: impl FnMut(usize, &mut System),
    ) -> Result<()> {
        let dim = sys.dim;
        let half = 0.5 * self.dt * self.units.force_to_accel();
        kick(sys, half);
        for i in 0..sys.n_atoms() {
            if sys.group[i].is_integrated() {
                for k in i * dim..(i + 1) * dim {
                    sys.x[k] += self.dt * sys.v[k];
                }
            }
        }
        set_ghosts(substep, sys);
        bonds.compute(sys, eval, forces)?;
        total_force(sys, forces);
        kick(sys, half);
        Ok(())
    }

    /// `n_steps` steps with substep indices `0..n_steps`; energies are computed (if asked) at the
    /// last step only.
    pub fn run<P: PairPotential>(
        &self,
        n_steps: usize,
        sys: &mut System,
        bonds: &BondList<P>,
        forces: &mut Forces,
        eval: Evaluate,
        mut set_ghosts: impl FnMut(usize, &mut System),
    ) -> Result<()> {
        for s in 0..n_steps {
            let e = if s + 1 == n_steps {
                eval
            } else {
                Evaluate::Forces
            };
            self.step(sys, bonds, forces, e, s, &mut set_ghosts)?;
        }
        Ok(())
    }
}

/// `v += (half / m) f` on integrated (Real and Boundary) atoms, where `half = ½ dt · force_to_accel`.
fn kick(sys: &mut System, half: f64) {
    let dim = sys.dim;
    for i in 0..sys.n_atoms() {
        if sys.group[i].is_integrated() {
            let c = half / sys.mass[i];
            for k in i * dim..(i + 1) * dim {
                sys.v[k] += c * sys.f[k];
            }
        }
    }
}

/// `sys.f = forces.all + sys.f_ext`, in atom order.
fn total_force(sys: &mut System, forces: &Forces) {
    for ((f, &fb), &fe) in sys.f.iter_mut().zip(&forces.all).zip(&sys.f_ext) {
        *f = fb + fe;
    }
}

/// Kinetic energy of the integrated (Real and Boundary) atoms, `½ Σ m |v|²` (energy), summed in atom order.
pub fn kinetic_energy(sys: &System, units: Units) -> f64 {
    let dim = sys.dim;
    let mut ke = 0.0;
    for i in 0..sys.n_atoms() {
        if sys.group[i].is_integrated() {
            let v2: f64 = sys.v[i * dim..(i + 1) * dim].iter().map(|v| v * v).sum();
            ke += 0.5 * sys.mass[i] * v2;
        }
    }
    ke * units.mvv_to_energy()
}
