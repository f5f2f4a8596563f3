//! Lattice descriptions (parameters only) and their sites.

use serde::{Deserialize, Serialize};

use crate::error::{positive, AtomisticError};
use crate::Result;

/// A Bravais lattice description: the 1D chain, and the LAMMPS `lattice` styles `sc`, `bcc`,
/// `fcc` (3D) and `hex` (2D) with their LAMMPS basis order. `a` is the lattice constant (the
/// LAMMPS `xlattice`; for `hex` the cell is `a × √3 a`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
#[non_exhaustive]
pub enum Lattice {
    /// 1D chain with sites `x_i = i·a`.
    Chain1d {
        /// Lattice constant (length), > 0.
        a: f64,
    },
    /// Simple cubic, 1 basis atom.
    Sc {
        /// Lattice constant (length), > 0.
        a: f64,
    },
    /// Body-centred cubic, basis (0,0,0), (½,½,½).
    Bcc {
        /// Lattice constant (length), > 0.
        a: f64,
    },
    /// Face-centred cubic, basis (0,0,0), (½,½,0), (½,0,½), (0,½,½).
    Fcc {
        /// Lattice constant (length), > 0.
        a: f64,
    },
    /// 2D hexagonal (triangular) lattice: rectangular cell `a × √3 a`, basis (0,0), (½,½).
    Hex {
        /// Nearest-neighbour distance = lattice constant (length), > 0.
        a: f64,
    },
}

impl Lattice {
    /// A validated 1D chain with lattice constant `a` (length).
    pub fn chain_1d(a: f64) -> Result<Self> {
        let lattice = Lattice::Chain1d { a };
        lattice.validate()?;
        Ok(lattice)
    }

    /// Check the parameters (e.g. `a > 0`).
    pub fn validate(&self) -> Result<()> {
        match *self {
            Lattice::Chain1d { a } => positive("chain_1d.a", a).map(|_| ()),
            Lattice::Sc { a } | Lattice::Bcc { a } | Lattice::Fcc { a } | Lattice::Hex { a } => {
                positive("lattice.a", a).map(|_| ())
            }
        }
    }

    /// Spatial dimension of the lattice.
    pub fn dim(&self) -> usize {
        match self {
            Lattice::Chain1d { .. } => 1,
            Lattice::Hex { .. } => 2,
            _ => 3,
        }
    }

    /// Name of the lattice as in a scene file.
    pub fn name(&self) -> &'static str {
        match self {
            Lattice::Chain1d { .. } => "chain_1d",
            Lattice::Sc { .. } => "sc",
            Lattice::Bcc { .. } => "bcc",
            Lattice::Fcc { .. } => "fcc",
            Lattice::Hex { .. } => "hex",
        }
    }

    /// The sites `(i, x_i = i·a)` for `i ∈ [i_min, i_max]` of a 1D lattice, ascending.
    ///
    /// Errors: an empty range. (Only 1D lattices exist yet; 2D/3D lattices will get their own
    /// site enumeration.)
    pub fn sites_in_range(&self, i_min: i64, i_max: i64) -> Result<Vec<(i64, f64)>> {
        if i_min > i_max {
            return Err(AtomisticError::EmptyRange { i_min, i_max });
        }
        match *self {
            Lattice::Chain1d { a } => Ok((i_min..=i_max).map(|i| (i, i as f64 * a)).collect()),
            other => Err(AtomisticError::Unsupported(format!(
                "sites_in_range is for 1D lattices, not `{}`",
                other.name()
            ))),
        }
    }

    /// Nearest-neighbour distance (length).
    pub fn nearest_neighbour_distance(&self) -> f64 {
        match *self {
            Lattice::Chain1d { a } | Lattice::Sc { a } | Lattice::Hex { a } => a,
            Lattice::Bcc { a } => a * 3f64.sqrt() / 2.0,
            Lattice::Fcc { a } => a / 2f64.sqrt(),
        }
    }

    /// A lattice from the LAMMPS command `lattice STYLE SCALE` in `units`: in `lj` the scale is
    /// the reduced density ρ* and `a = (n_basis / (ρ* V_cell))^{1/dim}` (V_cell = 1, √3 for
    /// `hex`); otherwise the scale is the lattice constant.
    pub fn from_lammps(style: &str, scale: f64, units: crate::Units) -> Result<Self> {
        positive("lattice.scale", scale)?;
        let (nb, vol, dim) = match style {
            "sc" => (1.0, 1.0, 3.0),
            "bcc" => (2.0, 1.0, 3.0),
            "fcc" => (4.0, 1.0, 3.0),
            "hex" => (2.0, 3f64.sqrt(), 2.0),
            other => {
                return Err(AtomisticError::Unsupported(format!(
                    "lattice style `{other}` (expected sc, bcc, fcc or hex)"
                )))
            }
        };
        let a = match units {
            crate::Units::Lj => (nb / vol / scale).powf(1.0 / dim),
            _ => scale,
        };
        let l = match style {
            "sc" => Lattice::Sc { a },
            "bcc" => Lattice::Bcc { a },
            "fcc" => Lattice::Fcc { a },
            _ => Lattice::Hex { a },
        };
        l.validate()?;
        Ok(l)
    }

    /// Unit-cell edge lengths `(xlattice, ylattice, zlattice)` (length).
    pub fn cell(&self) -> [f64; 3] {
        match *self {
            Lattice::Hex { a } => [a, 3f64.sqrt() * a, a],
            Lattice::Chain1d { a }
            | Lattice::Sc { a }
            | Lattice::Bcc { a }
            | Lattice::Fcc { a } => [a, a, a],
        }
    }

    /// Basis atoms in fractions of the unit cell, in LAMMPS order.
    pub fn basis(&self) -> &'static [[f64; 3]] {
        match self {
            Lattice::Chain1d { .. } | Lattice::Sc { .. } => &[[0.0, 0.0, 0.0]],
            Lattice::Bcc { .. } => &[[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]],
            Lattice::Fcc { .. } => &[
                [0.0, 0.0, 0.0],
                [0.5, 0.5, 0.0],
                [0.5, 0.0, 0.5],
                [0.0, 0.5, 0.5],
            ],
            Lattice::Hex { .. } => &[[0.0, 0.0, 0.0], [0.5, 0.5, 0.0]],
        }
    }

    /// `region box block lo hi ...` (in lattice units) + `create_box` + `create_atoms 1 box`,
    /// periodic everywhere: [`Lattice::fill_region`] with the atom region = the box.
    ///
    /// `region` is `[xlo, xhi, ylo, yhi, zlo, zhi]` in lattice units (z ignored in 2D).
    pub fn fill_block(&self, region: [f64; 6]) -> Result<(crate::SimBox, Vec<f64>)> {
        self.fill_region(region, None, [true; 3])
    }

    /// LAMMPS `boundary` + `region box block ...` + `create_box 1 box` + `create_atoms 1 box`
    /// (`atoms = None`) or `create_atoms 1 region R` with `R` a block (`atoms = Some(..)`), all
    /// in lattice units `[xlo, xhi, ylo, yhi, zlo, zhi]` (x, y, z lattice spacings = [`Lattice::cell`]).
    ///
    /// Returns the box and the sites (`dim` components each, flat), in LAMMPS's creation order
    /// (k, j, i, basis; serial LAMMPS gives them ids 1, 2, … in this order). A site is kept when
    /// it lies in the closed atom region and in `[lo', hi')` with, along periodic dimensions,
    /// `lo' = lo − ε`, `hi' = hi − 2ε`, `ε = 1e-6·L` (LAMMPS `CreateAtoms`; so an atom on a
    /// periodic upper face is not created twice) and `lo' = lo`, `hi' = hi` along the others.
    ///
    /// In 2D (`hex`) the z extent is ±½ z-lattice spacing (LAMMPS's `-0.5 0.5` convention),
    /// z entries of the regions and `periodic[2]` are ignored.
    ///
    /// Errors: a 1D lattice; an empty or non-finite box.
    pub fn fill_region(
        &self,
        box_region: [f64; 6],
        atoms: Option<[f64; 6]>,
        periodic: [bool; 3],
    ) -> Result<(crate::SimBox, Vec<f64>)> {
        let dim = self.dim();
        if dim < 2 {
            return Err(AtomisticError::Unsupported(
                "fill_block / fill_region are for 2D/3D lattices".into(),
            ));
        }
        let c = self.cell();
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for k in 0..dim {
            lo[k] = box_region[2 * k] * c[k];
            hi[k] = box_region[2 * k + 1] * c[k];
        }
        let mut per = periodic;
        if dim == 2 {
            lo[2] = -0.5 * c[2];
            hi[2] = 0.5 * c[2];
            per[2] = true;
        }
        let sb = crate::SimBox::new(dim, lo, hi, per)?;
        let ar = atoms.unwrap_or(box_region);
        let mut rlo = [0.0; 3];
        let mut rhi = [0.0; 3];
        for k in 0..dim {
            rlo[k] = ar[2 * k] * c[k];
            rhi[k] = ar[2 * k + 1] * c[k];
            if !(rlo[k].is_finite() && rhi[k].is_finite()) {
                return Err(AtomisticError::InvalidParameter {
                    name: "region",
                    value: rhi[k] - rlo[k],
                    reason: "every region bound must be finite",
                });
            }
        }
        let l = sb.lengths();
        let mut sublo = lo;
        let mut subhi = hi;
        for k in 0..dim {
            if per[k] {
                let eps = l[k] * 1e-6;
                sublo[k] -= eps;
                subhi[k] -= 2.0 * eps;
            }
        }
        // lattice-index bounds: the box's, one cell wider on each side
        let bound = |k: usize| -> (i64, i64) {
            (
                (box_region[2 * k]).floor() as i64 - 1,
                (box_region[2 * k + 1]).ceil() as i64 + 1,
            )
        };
        let (ilo, ihi) = bound(0);
        let (jlo, jhi) = bound(1);
        let (klo, khi) = if dim == 3 { bound(2) } else { (0, 0) };
        let a = c[0];
        let prim_y = if dim == 2 { 3f64.sqrt() } else { 1.0 };
        let mut x = Vec::new();
        for kk in klo..=khi {
            for j in jlo..=jhi {
                for i in ilo..=ihi {
                    for b in self.basis() {
                        // LAMMPS lattice2box: (primitive · (i + b)) · scale
                        let p = [
                            (i as f64 + b[0]) * a,
                            ((j as f64 + b[1]) * prim_y) * a,
                            if dim == 3 {
                                (kk as f64 + b[2]) * a
                            } else {
                                0.0
                            },
                        ];
                        let inside = (0..dim).all(|k| {
                            p[k] >= rlo[k] && p[k] <= rhi[k] && p[k] >= sublo[k] && p[k] < subhi[k]
                        });
                        if inside {
                            x.extend_from_slice(&p[..dim]);
                        }
                    }
                }
            }
        }
        Ok((sb, x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_sites_are_i_times_a() {
        let l = Lattice::chain_1d(1.5).expect("valid");
        let s = l.sites_in_range(-2, 1).expect("non-empty");
        assert_eq!(s, vec![(-2, -3.0), (-1, -1.5), (0, 0.0), (1, 1.5)]);
        assert_eq!(l.dim(), 1);
    }

    #[test]
    fn bad_lattice_constant_is_named() {
        let e = Lattice::chain_1d(-1.0).expect_err("a < 0 is invalid");
        assert!(e.to_string().contains("chain_1d.a"), "{e}");
        let e = Lattice::chain_1d(1.0).expect("valid").sites_in_range(3, 2);
        assert!(matches!(e, Err(AtomisticError::EmptyRange { .. })));
    }
}
