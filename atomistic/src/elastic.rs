//! Cauchy–Born elasticity of a monatomic cubic Bravais crystal (bcc or fcc) with an EAM
//! potential ([`Eam`]), in LAMMPS `metal` units: lengths in Å, energies in eV, stresses in eV/Å³
//! (per **reference** volume for the first Piola stress), elastic constants and pressures in GPa
//! (1 eV/Å³ = [`EV_PER_A3_IN_GPA`] GPa).
//!
//! Every atom of a Bravais lattice is a centre of inversion, so a homogeneous deformation F of
//! the perfect crystal is the exact atomic motion (no internal relaxation) and the energy per atom
//! is, with the reference bonds `R` (all lattice vectors with `0 < |F R| < r_c`), `x = F R`,
//! `r = |x|`:
//!
//! ```text
//!   W(F) = F_emb(ρ̄) + ½ Σ_R φ(r),     ρ̄ = Σ_R ρ(r)                                  (eV/atom)
//!   P_iJ = ∂W/∂F_iJ / Ω₀ = [F'_emb Σ_R ρ'(r) g_iJ + ½ Σ_R φ'(r) g_iJ] / Ω₀,  g_iJ = x_i R_J / r
//!   A_iJkL = ∂P_iJ/∂F_kL = [F''_emb (Σ ρ' g_iJ)(Σ ρ' g_kL)
//!            + Σ_R (F'_emb ρ'' + ½φ'') g_iJ g_kL + (F'_emb ρ' + ½φ')(δ_ik R_J R_L − g_iJ g_kL)/r] / Ω₀
//! ```
//!
//! with Ω₀ the reference volume per atom (a³/2 bcc, a³/4 fcc). φ, ρ, F_emb and their first
//! derivatives are [`Eam::phi_d2`], [`Eam::rho_d2`], [`Eam::embed_d2`]: the very spline cubics
//! and index arithmetic of the MD force loop (which matches LAMMPS to round-off); the second
//! derivatives are the exact second derivatives of those cubics.
//!
//! **Elastic constants — analytic.** [`EamCrystal::elastic_constants`] returns
//! `C_IJKL = A_IJKL − δ_IK S_JL` at F = I (S = P(I), the residual stress): the second derivative
//! of W per reference volume with respect to the Green strain, exact for the splined potential
//! (the only error is round-off, ~1e-13 relative), except when a neighbour distance falls
//! exactly on a spline knot, where the C¹ tables have no second derivative and the right-side
//! value is taken. At the zero-pressure lattice constant ([`EamCrystal::equilibrium`]) this is
//! also the derivative of the Cauchy stress with respect to the small strain, which is what
//! LAMMPS's finite-strain method measures.
//!
//! **Elastic constants — LAMMPS's protocol.** [`EamCrystal::elastic_constants_fd`] strains the
//! box of the reference crystal by ±ε (F = I ± ε e_k⊗e_k for xx, yy, zz; the tilts F_yz, F_xz,
//! F_xy = ±ε for yz, xz, xy, as `change_box … remap` does) and takes central differences of the
//! analytic Cauchy stress: `C_vd = [σ_v(+ε) − σ_v(−ε)]/(2ε)`. It differs from the analytic
//! constants by the Birch terms of a residual pressure p, −p(δ_ik δ_jl + δ_il δ_jk − δ_ij δ_kl)
//! (zero at the zero-pressure a), by O(ε²) from the third-order constants, by round-off
//! ~1e-16/ε, and — the dominant term for these tables — by the spline knots: the tables are
//! C¹ cubic Hermite splines, whose second derivative jumps at every knot (by up to ~1e-3
//! relative for `Fe_mm.eam.fs`, which is tabulated every 5.3e-4 Å) and whose third derivative
//! jumps too, so the central difference averages the tangent over the ±ε window of every bond.
//! Measured at the zero-pressure a (relative error of C11, `tests/elastic.rs`): Mendelev Fe
//! 1.3e-3 at ε = 1e-4, 8.5e-5 at 1e-5, 6.2e-6 at 1e-6, 2e-11 at 1e-7 (its 4th neighbour shell
//! sits 1.3e-7 relative from a knot, so the error is ~linear in ε down to there); Mishin Cu
//! 7.5e-6 at 1e-4, 9e-10 at 1e-5, 2e-12 at 1e-6. LAMMPS's numbers (same splines, same
//! protocol) carry exactly these differences: compare at ε = 1e-6.
//!
//! Voigt order everywhere: (xx, yy, zz, yz, xz, xy) with engineering shear strains
//! (γ_yz = 2ε_yz …), so `σ_v = Σ_d C_vd ε_d`.

use crate::eam::Eam;
use crate::error::AtomisticError;
use crate::Result;

/// 1 eV/Å³ in GPa (CODATA 2014 elementary charge: 1.6021766208e-19 J / 1e-30 m³ = 160.21766208
/// GPa). LAMMPS's `metal` `nktv2p` uses 1.6021765e6 bar per eV/Å³ (7.5e-8 relative smaller).
pub const EV_PER_A3_IN_GPA: f64 = 160.21766208;

/// LAMMPS `metal` `nktv2p`: 1 eV/Å³ in bar as LAMMPS converts its pressures (bar; 1 bar =
/// 1e-4 GPa).
pub const LAMMPS_METAL_NKTV2P: f64 = 1.6021765e6;

/// 1 amu/Å³ in kg/m³ (1.66053906660e-27 kg / 1e-30 m³).
pub const AMU_PER_A3_IN_KG_PER_M3: f64 = 1660.5390666;

/// A 3×3 matrix, `m[i][j]` (row i, column j); for F: F_iJ = ∂x_i/∂X_J (dimensionless).
pub type Mat3 = [[f64; 3]; 3];

/// A fourth-order tensor `t[i][j][k][l]` over 3D Cartesian indices.
pub type Tensor4 = [[[[f64; 3]; 3]; 3]; 3];

const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Voigt index of the tensor pair (i, j): xx 0, yy 1, zz 2, yz 3, xz 4, xy 5.
const fn voigt(i: usize, j: usize) -> usize {
    if i == j {
        i
    } else {
        6 - i - j
    }
}

/// The (i, j) pair of a Voigt index (inverse of the order above).
const VOIGT_PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)];

/// A cubic Bravais lattice with one atom per lattice point (conventional cubic cell, edge a).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CubicLattice {
    /// Body-centred cubic: 2 atoms per cubic cell, at (0,0,0) and (½,½,½)·a.
    Bcc,
    /// Face-centred cubic: 4 atoms per cubic cell, at (0,0,0), (½,½,0), (½,0,½), (0,½,½)·a.
    Fcc,
}

impl CubicLattice {
    /// Basis of the conventional cubic cell in units of a (dimensionless fractions).
    pub fn basis(self) -> &'static [[f64; 3]] {
        match self {
            Self::Bcc => &[[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]],
            Self::Fcc => &[
                [0.0, 0.0, 0.0],
                [0.5, 0.5, 0.0],
                [0.5, 0.0, 0.5],
                [0.0, 0.5, 0.5],
            ],
        }
    }

    /// LAMMPS `lattice` style name (`bcc`, `fcc`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Bcc => "bcc",
            Self::Fcc => "fcc",
        }
    }

    /// Nearest-neighbour distance in units of a (√3/2 bcc, 1/√2 fcc; dimensionless).
    pub fn nearest_neighbour(self) -> f64 {
        match self {
            Self::Bcc => 0.75f64.sqrt(),
            Self::Fcc => 0.5f64.sqrt(),
        }
    }
}

/// The zero-pressure state of a crystal ([`EamCrystal::equilibrium`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// Lattice constant a₀ (Å) where the pressure vanishes.
    pub a: f64,
    /// Energy per atom W(I) at a₀ (eV; the cohesive energy with its sign, negative for a bound
    /// crystal; LAMMPS `pe/atoms`).
    pub energy_per_atom: f64,
    /// The pressure left at a₀ (GPa; round-off, ~1e-12 GPa).
    pub pressure: f64,
    /// Bulk modulus B = −V dp/dV at a₀ (GPa).
    pub bulk_modulus: f64,
    /// Newton iterations used.
    pub iterations: usize,
}

/// A Voigt 6×6 stiffness (GPa), order (xx, yy, zz, yz, xz, xy), engineering shear strains:
/// `σ_v = Σ_d c[v][d] ε_d`. The matrix is `pub`; entries `c[v][d]` = C_ijkl with (i,j) → v and
/// (k,l) → d.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stiffness {
    /// The Voigt matrix (GPa).
    pub c: [[f64; 6]; 6],
}

/// Plane-strain stiffness in the x–y plane (GPa): what a 2D plate under ε_zz = γ_xz = γ_yz = 0
/// needs. Voigt order (xx, yy, xy) with the engineering shear γ_xy = 2ε_xy:
/// `(σ_xx, σ_yy, σ_xy) = c · (ε_xx, ε_yy, γ_xy)`, `σ_zz = zz · (ε_xx, ε_yy, γ_xy)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneStrain {
    /// In-plane stiffness (GPa): rows/columns xx, yy, xy of the rotated 6×6 (indices 0, 1, 5).
    pub c: [[f64; 3]; 3],
    /// The σ_zz row (GPa): rotated C_zz,xx, C_zz,yy, C_zz,xy.
    pub zz: [f64; 3],
}

impl Stiffness {
    /// From a fourth-order tensor C_ijkl (GPa), taking the (ij)(kl) entries of the Voigt pairs.
    pub fn from_tensor(t: &Tensor4) -> Self {
        let mut c = [[0.0; 6]; 6];
        for (v, &(i, j)) in VOIGT_PAIRS.iter().enumerate() {
            for (d, &(k, l)) in VOIGT_PAIRS.iter().enumerate() {
                c[v][d] = t[i][j][k][l];
            }
        }
        Self { c }
    }

    /// The fourth-order tensor C_ijkl (GPa) with the minor symmetries of the Voigt form.
    pub fn tensor(&self) -> Tensor4 {
        let mut t = [[[[0.0; 3]; 3]; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    for l in 0..3 {
                        t[i][j][k][l] = self.c[voigt(i, j)][voigt(k, l)];
                    }
                }
            }
        }
        t
    }

    /// Cubic C11 (GPa): the mean of C11, C22, C33.
    pub fn c11(&self) -> f64 {
        (self.c[0][0] + self.c[1][1] + self.c[2][2]) / 3.0
    }

    /// Cubic C12 (GPa): the mean of the six entries C12, C13, C23, C21, C31, C32.
    pub fn c12(&self) -> f64 {
        (self.c[0][1] + self.c[0][2] + self.c[1][2] + self.c[1][0] + self.c[2][0] + self.c[2][1])
            / 6.0
    }

    /// Cubic C44 (GPa): the mean of C44, C55, C66.
    pub fn c44(&self) -> f64 {
        (self.c[3][3] + self.c[4][4] + self.c[5][5]) / 3.0
    }

    /// Largest deviation (GPa) of the matrix from the cubic form built from [`Stiffness::c11`],
    /// [`Stiffness::c12`], [`Stiffness::c44`] in the crystal axes (0 up to round-off for a cubic
    /// crystal in its cubic axes).
    pub fn cubic_deviation(&self) -> f64 {
        let (a, b, s) = (self.c11(), self.c12(), self.c44());
        let mut m: f64 = 0.0;
        for v in 0..6 {
            for d in 0..6 {
                let want = match (v, d) {
                    (v, d) if v == d && v < 3 => a,
                    (v, d) if v < 3 && d < 3 => b,
                    (v, d) if v == d => s,
                    _ => 0.0,
                };
                m = m.max((self.c[v][d] - want).abs());
            }
        }
        m
    }

    /// Voigt-average bulk modulus (C11 + C22 + C33 + 2(C12 + C13 + C23))/9 (GPa): the response
    /// to a hydrostatic strain, invariant under rotations.
    pub fn bulk_modulus(&self) -> f64 {
        let c = &self.c;
        (c[0][0] + c[1][1] + c[2][2] + 2.0 * (c[0][1] + c[0][2] + c[1][2])) / 9.0
    }

    /// The constants in rotated axes: `C'_ijkl = Q_ia Q_jb Q_kc Q_ld C_abcd`, where row `i` of
    /// `q` is the new axis `i` in the old (crystal) frame (orthonormal, see [`orientation`]).
    pub fn rotated(&self, q: &Mat3) -> Self {
        let t = self.tensor();
        // Four successive one-index contractions (81·3 each).
        let mut a = [[[[0.0; 3]; 3]; 3]; 3];
        for i in 0..3 {
            for b in 0..3 {
                for c in 0..3 {
                    for d in 0..3 {
                        a[i][b][c][d] = (0..3).map(|x| q[i][x] * t[x][b][c][d]).sum();
                    }
                }
            }
        }
        let mut b2 = [[[[0.0; 3]; 3]; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                for c in 0..3 {
                    for d in 0..3 {
                        b2[i][j][c][d] = (0..3).map(|x| q[j][x] * a[i][x][c][d]).sum();
                    }
                }
            }
        }
        let mut c3 = [[[[0.0; 3]; 3]; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    for d in 0..3 {
                        c3[i][j][k][d] = (0..3).map(|x| q[k][x] * b2[i][j][x][d]).sum();
                    }
                }
            }
        }
        let mut out = [[[[0.0; 3]; 3]; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    for l in 0..3 {
                        out[i][j][k][l] = (0..3).map(|x| q[l][x] * c3[i][j][k][x]).sum();
                    }
                }
            }
        }
        let mut s = Self::from_tensor(&out);
        // Exact major symmetry (the rotation keeps it up to round-off).
        for v in 0..6 {
            for d in 0..v {
                let m = 0.5 * (s.c[v][d] + s.c[d][v]);
                s.c[v][d] = m;
                s.c[d][v] = m;
            }
        }
        s
    }

    /// The constants in the frame whose x, y, z axes are the crystal (Miller) directions `x`,
    /// `y`, `z` (as LAMMPS `lattice … orient x … orient y … orient z …`). Errors unless the
    /// three are non-zero, mutually orthogonal and right-handed.
    pub fn oriented(&self, x: [i32; 3], y: [i32; 3], z: [i32; 3]) -> Result<Self> {
        Ok(self.rotated(&orientation(x, y, z)?))
    }

    /// Plane-strain reduction in the x–y plane (ε_zz = γ_xz = γ_yz = 0): the xx, yy, xy rows and
    /// columns, and the σ_zz row. Rotate first ([`Stiffness::oriented`]) for a crystal
    /// orientation.
    pub fn plane_strain(&self) -> PlaneStrain {
        let idx = [0usize, 1, 5];
        let mut c = [[0.0; 3]; 3];
        for (a, &v) in idx.iter().enumerate() {
            for (b, &d) in idx.iter().enumerate() {
                c[a][b] = self.c[v][d];
            }
        }
        PlaneStrain {
            c,
            zz: [self.c[2][0], self.c[2][1], self.c[2][5]],
        }
    }
}

/// The rotation whose rows are the unit vectors of the Miller directions `x`, `y`, `z` in the
/// cubic crystal frame (dimensionless). Errors (naming the problem) for a zero direction,
/// non-orthogonal directions, or a left-handed set (x × y must point along +z).
pub fn orientation(x: [i32; 3], y: [i32; 3], z: [i32; 3]) -> Result<Mat3> {
    let dot = |a: [i32; 3], b: [i32; 3]| -> i64 { (0..3).map(|k| a[k] as i64 * b[k] as i64).sum() };
    for (v, name) in [(x, "x"), (y, "y"), (z, "z")] {
        if dot(v, v) == 0 {
            return Err(AtomisticError::Unsupported(format!(
                "crystal orientation: direction {name} = {v:?} is the zero vector"
            )));
        }
    }
    for (a, b, na) in [(x, y, "x·y"), (y, z, "y·z"), (x, z, "x·z")] {
        let d = dot(a, b);
        if d != 0 {
            return Err(AtomisticError::Unsupported(format!(
                "crystal orientation x={x:?} y={y:?} z={z:?}: not orthogonal ({na} = {d})"
            )));
        }
    }
    let cross = [
        x[1] as i64 * y[2] as i64 - x[2] as i64 * y[1] as i64,
        x[2] as i64 * y[0] as i64 - x[0] as i64 * y[2] as i64,
        x[0] as i64 * y[1] as i64 - x[1] as i64 * y[0] as i64,
    ];
    let triple: i64 = (0..3).map(|k| cross[k] * z[k] as i64).sum();
    if triple <= 0 {
        return Err(AtomisticError::Unsupported(format!(
            "crystal orientation x={x:?} y={y:?} z={z:?}: left-handed (x × y points along −z)"
        )));
    }
    let mut q = [[0.0; 3]; 3];
    for (row, v) in q.iter_mut().zip([x, y, z]) {
        let n = (dot(v, v) as f64).sqrt();
        for k in 0..3 {
            row[k] = v[k] as f64 / n;
        }
    }
    Ok(q)
}

/// One bond of the star: reference vector R (Å), deformed x = F R (Å), |x| (Å).
struct Bond {
    rv: [f64; 3],
    x: [f64; 3],
    r: f64,
}

/// A monatomic cubic crystal of atom type `atom_type` of an [`Eam`] potential (see the module
/// documentation for the formulas and units).
#[derive(Debug, Clone, Copy)]
pub struct EamCrystal<'a> {
    eam: &'a Eam,
    lattice: CubicLattice,
    t: usize,
}

fn det3(f: &Mat3) -> f64 {
    f[0][0] * (f[1][1] * f[2][2] - f[1][2] * f[2][1])
        - f[0][1] * (f[1][0] * f[2][2] - f[1][2] * f[2][0])
        + f[0][2] * (f[1][0] * f[2][1] - f[1][1] * f[2][0])
}

fn inv3(f: &Mat3) -> Option<Mat3> {
    let d = det3(f);
    if !(d.is_finite() && d != 0.0) {
        return None;
    }
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (i1, i2) = ((j + 1) % 3, (j + 2) % 3);
            let (j1, j2) = ((i + 1) % 3, (i + 2) % 3);
            m[i][j] = (f[i1][j1] * f[i2][j2] - f[i1][j2] * f[i2][j1]) / d;
        }
    }
    Some(m)
}

impl<'a> EamCrystal<'a> {
    /// The perfect `lattice` of atoms of type `atom_type` (0-based, as the `elements` list given
    /// to [`Eam::setfl`]). Errors if the type does not exist.
    pub fn new(eam: &'a Eam, lattice: CubicLattice, atom_type: usize) -> Result<Self> {
        if atom_type >= eam.ntypes {
            return Err(AtomisticError::Unsupported(format!(
                "atom type {atom_type} of a potential with {} types",
                eam.ntypes
            )));
        }
        Ok(Self {
            eam,
            lattice,
            t: atom_type,
        })
    }

    /// The lattice.
    pub fn lattice(&self) -> CubicLattice {
        self.lattice
    }

    /// Reference volume per atom Ω₀ = a³ / (atoms per cubic cell) (Å³) at lattice constant `a`
    /// (Å).
    pub fn volume_per_atom(&self, a: f64) -> f64 {
        a * a * a / self.lattice.basis().len() as f64
    }

    /// Mass density at lattice constant `a` (Å): the potential file's mass per Ω₀ (amu/Å³;
    /// × [`AMU_PER_A3_IN_KG_PER_M3`] for kg/m³).
    pub fn density(&self, a: f64) -> f64 {
        self.eam.masses[self.t] / self.volume_per_atom(a)
    }

    /// The bonds of one atom of the lattice with constant `a` (Å) deformed by `f`: every
    /// lattice vector R ≠ 0 with |F R| < cutoff, in a fixed order. Errors for a singular or
    /// non-finite F.
    fn bonds(&self, a: f64, f: &Mat3) -> Result<Vec<Bond>> {
        let fi = inv3(f).ok_or_else(|| {
            AtomisticError::Unsupported(format!("deformation gradient {f:?} is singular"))
        })?;
        if !(a.is_finite() && a > 0.0) {
            return Err(AtomisticError::InvalidParameter {
                name: "lattice_constant",
                value: a,
                reason: "must be finite and > 0",
            });
        }
        let fro: f64 = fi.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
        // |R| = |F⁻¹ x| ≤ ‖F⁻¹‖_F |x| < ‖F⁻¹‖_F r_c.
        let rmax = self.eam.cutoff * fro;
        let n = (rmax / a).ceil() as i64 + 1;
        let cut = self.eam.cutoff;
        let mut out = Vec::new();
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    for b in self.lattice.basis() {
                        let rv = [
                            a * (i as f64 + b[0]),
                            a * (j as f64 + b[1]),
                            a * (k as f64 + b[2]),
                        ];
                        if rv == [0.0; 3] {
                            continue;
                        }
                        let mut x = [0.0; 3];
                        for (p, xp) in x.iter_mut().enumerate() {
                            *xp = f[p][0] * rv[0] + f[p][1] * rv[1] + f[p][2] * rv[2];
                        }
                        let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                        if r < cut {
                            out.push(Bond { rv, x, r });
                        }
                    }
                }
            }
        }
        Ok(out)
    }

    /// Energy per atom W(F) (eV) of the crystal with lattice constant `a` (Å) under the
    /// homogeneous deformation gradient `f` (dimensionless, F_iJ = ∂x_i/∂X_J).
    pub fn energy(&self, a: f64, f: &Mat3) -> Result<f64> {
        let t = self.t;
        let bonds = self.bonds(a, f)?;
        let (mut rho, mut pair) = (0.0, 0.0);
        for b in &bonds {
            rho += self.eam.rho_d2(t, t, b.r)[0];
            pair += self.eam.phi_d2(t, t, b.r)[0];
        }
        Ok(self.eam.embed_d2(t, rho)[0] + 0.5 * pair)
    }

    /// First Piola–Kirchhoff stress P = ∂W/∂F / Ω₀ (eV/Å³, force per reference area) at
    /// lattice constant `a` (Å) and deformation gradient `f`.
    pub fn piola(&self, a: f64, f: &Mat3) -> Result<Mat3> {
        Ok(self.derivatives(a, f, false)?.0)
    }

    /// Cauchy stress σ = P Fᵀ / det F (eV/Å³, force per current area) at lattice constant `a`
    /// (Å) and deformation gradient `f`; tension positive (LAMMPS `pxx` = −σ_xx · nktv2p).
    pub fn cauchy(&self, a: f64, f: &Mat3) -> Result<Mat3> {
        let p = self.piola(a, f)?;
        let j = det3(f);
        let mut s = [[0.0; 3]; 3];
        for i in 0..3 {
            for k in 0..3 {
                s[i][k] = (0..3).map(|m| p[i][m] * f[k][m]).sum::<f64>() / j;
            }
        }
        Ok(s)
    }

    /// Tangent A_iJkL = ∂P_iJ/∂F_kL (eV/Å³) at lattice constant `a` (Å) and deformation
    /// gradient `f`: the analytic second derivative (module documentation).
    pub fn tangent(&self, a: f64, f: &Mat3) -> Result<Tensor4> {
        Ok(self.derivatives(a, f, true)?.1)
    }

    fn derivatives(&self, a: f64, f: &Mat3, second: bool) -> Result<(Mat3, Tensor4)> {
        let t = self.t;
        let bonds = self.bonds(a, f)?;
        let omega = self.volume_per_atom(a);
        let mut rho = 0.0;
        let mut d_rho = [[0.0; 3]; 3]; // Σ ρ' g
        let mut d_phi = [[0.0; 3]; 3]; // ½ Σ φ' g
        let ev: Vec<([f64; 3], [f64; 3])> = bonds
            .iter()
            .map(|b| (self.eam.rho_d2(t, t, b.r), self.eam.phi_d2(t, t, b.r)))
            .collect();
        for (b, (er, ep)) in bonds.iter().zip(&ev) {
            rho += er[0];
            for i in 0..3 {
                for jj in 0..3 {
                    let g = b.x[i] * b.rv[jj] / b.r;
                    d_rho[i][jj] += er[1] * g;
                    d_phi[i][jj] += 0.5 * ep[1] * g;
                }
            }
        }
        let [_, fp, fpp] = self.eam.embed_d2(t, rho);
        let mut p = [[0.0; 3]; 3];
        for i in 0..3 {
            for jj in 0..3 {
                p[i][jj] = (fp * d_rho[i][jj] + d_phi[i][jj]) / omega;
            }
        }
        let mut h = [[[[0.0; 3]; 3]; 3]; 3];
        if second {
            for (b, (er, ep)) in bonds.iter().zip(&ev) {
                let c2 = fp * er[2] + 0.5 * ep[2];
                let c1 = (fp * er[1] + 0.5 * ep[1]) / b.r;
                let mut g = [[0.0; 3]; 3];
                for i in 0..3 {
                    for jj in 0..3 {
                        g[i][jj] = b.x[i] * b.rv[jj] / b.r;
                    }
                }
                for i in 0..3 {
                    for jj in 0..3 {
                        for k in 0..3 {
                            for l in 0..3 {
                                let rr = if i == k { b.rv[jj] * b.rv[l] } else { 0.0 };
                                h[i][jj][k][l] += (c2 - c1) * g[i][jj] * g[k][l] + c1 * rr;
                            }
                        }
                    }
                }
            }
            for i in 0..3 {
                for jj in 0..3 {
                    for k in 0..3 {
                        for l in 0..3 {
                            h[i][jj][k][l] =
                                (h[i][jj][k][l] + fpp * d_rho[i][jj] * d_rho[k][l]) / omega;
                        }
                    }
                }
            }
        }
        Ok((p, h))
    }

    /// Pressure p = −tr σ / 3 (GPa) of the undeformed crystal with lattice constant `a` (Å).
    pub fn pressure(&self, a: f64) -> Result<f64> {
        let s = self.piola(a, &IDENTITY)?;
        Ok(-(s[0][0] + s[1][1] + s[2][2]) / 3.0 * EV_PER_A3_IN_GPA)
    }

    /// Elastic constants (GPa) of the crystal with lattice constant `a` (Å), analytic:
    /// `C_IJKL = A_IJKL − δ_IK S_JL` at F = I (module documentation). At the zero-pressure `a`
    /// these are the small-strain elastic constants.
    pub fn elastic_constants(&self, a: f64) -> Result<Stiffness> {
        let (s, mut h) = self.derivatives(a, &IDENTITY, true)?;
        for i in 0..3 {
            for jj in 0..3 {
                for l in 0..3 {
                    h[i][jj][i][l] -= s[jj][l];
                }
            }
        }
        for row in h.iter_mut().flatten().flatten().flatten() {
            *row *= EV_PER_A3_IN_GPA;
        }
        Ok(Stiffness::from_tensor(&h))
    }

    /// Elastic constants (GPa) by LAMMPS's finite-strain protocol: central differences of the
    /// analytic Cauchy stress under the box strains ±`eps` (dimensionless; module
    /// documentation), `C_vd = [σ_v(+ε) − σ_v(−ε)]/(2ε)`. Not symmetrised.
    pub fn elastic_constants_fd(&self, a: f64, eps: f64) -> Result<Stiffness> {
        let mut c = [[0.0; 6]; 6];
        for (d, &(k, l)) in VOIGT_PAIRS.iter().enumerate() {
            let mut s = [[[0.0; 3]; 3]; 2];
            for (side, sg) in [1.0, -1.0].into_iter().enumerate() {
                let mut f = IDENTITY;
                f[k][l] += sg * eps;
                s[side] = self.cauchy(a, &f)?;
            }
            for (v, &(i, j)) in VOIGT_PAIRS.iter().enumerate() {
                c[v][d] = (s[0][i][j] - s[1][i][j]) / (2.0 * eps) * EV_PER_A3_IN_GPA;
            }
        }
        Ok(Stiffness { c })
    }

    /// The zero-pressure lattice constant by Newton's method on p(a) from `a_guess` (Å), with the
    /// analytic dp/da = −(Σ_ik A_iikk − 2 tr P)/(3a). Converges to round-off (|Δa| ≤ 1e-15 a,
    /// p ~ 1e-12 GPa). Errors if the guess is not in the basin of a stable zero (dp/da ≥ 0) or
    /// the iteration does not settle in 100 steps.
    pub fn equilibrium(&self, a_guess: f64) -> Result<Equilibrium> {
        let mut a = a_guess;
        let mut best: Option<(f64, f64)> = None;
        for it in 1..=100 {
            let (s, h) = self.derivatives(a, &IDENTITY, true)?;
            let tr_p: f64 = (0..3).map(|i| s[i][i]).sum();
            let tr_a: f64 = (0..3)
                .flat_map(|i| (0..3).map(move |k| (i, k)))
                .map(|(i, k)| h[i][i][k][k])
                .sum();
            let p = -tr_p / 3.0;
            let dpda = -(tr_a - 2.0 * tr_p) / (3.0 * a);
            if best.is_none_or(|(_, bp)| p.abs() < bp.abs()) {
                best = Some((a, p));
            }
            if dpda.is_nan() || dpda >= 0.0 {
                return Err(AtomisticError::InvalidParameter {
                    name: "lattice_constant",
                    value: a,
                    reason: "the crystal is not stable here (dp/da >= 0): give a guess nearer the equilibrium",
                });
            }
            let step = (-p / dpda).clamp(-0.05 * a, 0.05 * a);
            a += step;
            if step.abs() <= 1e-15 * a || p == 0.0 {
                let (a, _) = best.unwrap_or((a, p));
                let pressure = self.pressure(a)?;
                let bulk_modulus = self.elastic_constants(a)?.bulk_modulus();
                return Ok(Equilibrium {
                    a,
                    energy_per_atom: self.energy(a, &IDENTITY)?,
                    pressure,
                    bulk_modulus,
                    iterations: it,
                });
            }
            // Oscillation between two round-off neighbours: accept the better one.
            if it > 20 && step.abs() <= 1e-13 * a {
                let (a, _) = best.unwrap_or((a, p));
                return Ok(Equilibrium {
                    a,
                    energy_per_atom: self.energy(a, &IDENTITY)?,
                    pressure: self.pressure(a)?,
                    bulk_modulus: self.elastic_constants(a)?.bulk_modulus(),
                    iterations: it,
                });
            }
        }
        Err(AtomisticError::InvalidParameter {
            name: "lattice_constant",
            value: a,
            reason: "zero-pressure Newton iteration did not converge in 100 steps",
        })
    }
}
