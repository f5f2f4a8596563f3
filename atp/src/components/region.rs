//! The geometry of Ω_md: the chain (an interval), the hex strip (periodic along x) and the closed hex
//! patch (a parallelogram). It places the atoms ([`Hex::site`], ids), starts the packet and the strain,
//! and tells the bridge its shape tables (periodic or not) and which particles' supports lie inside Ω_md
//! (the projected set).
//!
//! Hex geometry: atom i of global row r sits at x = (i + r/2 + 1/4)·a (mod L = M·a for the strip),
//! y = r·a√3/2; the MD rows are r = 0..rows−1 (rows 0 and rows−1 are the boundary rows).

use crate::roles::PResult;
use crate::scene::{Lattice, Scene, SceneError};
use bridge::thk::HexLattice;
use continuum::{shape_table_periodic_x, ParticleSet, ShapeTable};
use schemas::{SetupContinuum, SetupMd};

/// The hex lattice of a scene and its Ω_md (strip or patch).
#[derive(Debug, Clone)]
pub struct Hex {
    /// Nearest-neighbour distance a, length.
    pub a: f64,
    /// Atom mass, mass.
    pub mass: f64,
    /// Atoms per row M.
    pub atoms_per_row: usize,
    /// Rows of Ω_md.
    pub rows: usize,
    /// Patch columns (0: strip).
    pub columns: usize,
    /// LJ ε, σ, r_c.
    pub epsilon: f64,
    pub sigma: f64,
    pub cutoff: f64,
    /// The packet and strain keys.
    packet: crate::scene::PacketKeys,
    strain: [f64; 4],
    /// Run length T, time (for the all-atom padding), and `md.pad_rows`.
    run_time: f64,
    pad_rows: usize,
}

impl Hex {
    /// The hex geometry of a scene.
    pub fn new(s: &Scene) -> Hex {
        let md = s.md();
        Hex {
            a: s.lattice_constant(),
            mass: md.lattice.mass,
            atoms_per_row: md.lattice.atoms_per_row,
            rows: md.rows,
            columns: md.columns,
            epsilon: md.potential.epsilon,
            sigma: md.potential.sigma,
            cutoff: md.potential.cutoff,
            packet: s.packet.clone(),
            strain: s.strain.gradient,
            run_time: s.time.dt * s.time.steps as f64,
            pad_rows: md.pad_rows,
        }
    }

    /// The linearised lattice (nearest neighbours).
    pub fn lattice(&self) -> HexLattice {
        HexLattice::lennard_jones(
            self.epsilon,
            self.sigma,
            self.a,
            self.mass,
            self.atoms_per_row,
        )
    }

    /// Period L = M·a along x, length.
    pub fn period(&self) -> f64 {
        self.atoms_per_row as f64 * self.a
    }

    /// Row spacing a√3/2, length.
    pub fn row_spacing(&self) -> f64 {
        self.a * 3f64.sqrt() / 2.0
    }

    /// Whether Ω_md is a closed patch.
    pub fn is_patch(&self) -> bool {
        self.columns > 0
    }

    /// Reference site of atom i of global row r, length (wrapped into [0, L) for the strip).
    pub fn site(&self, i: i64, r: i64) -> [f64; 2] {
        let [x, y] = self.site_f(i as f64, r as f64);
        if self.is_patch() {
            [x, y]
        } else {
            [x.rem_euclid(self.period()), y]
        }
    }

    /// Atom id of atom i of global row r (the same id in the coupled run and in its reference).
    pub fn atom_id(&self, i: i64, r: i64) -> i64 {
        if self.is_patch() {
            (r + 1_000_000) * 4_000_000 + i + 2_000_000
        } else {
            (r + 1_000_000) * self.atoms_per_row as i64 + i + 1
        }
    }

    /// Patch: whether the lattice point (i, r) is a real atom of Ω_md, and whether it is on its edge.
    pub fn in_patch(&self, i: i64, r: i64) -> (bool, bool) {
        let (s, n) = (self.columns as i64, self.rows as i64);
        let inside = (0..s).contains(&i) && (0..n).contains(&r);
        (
            inside,
            inside && (i == 0 || i == s - 1 || r == 0 || r == n - 1),
        )
    }

    /// Patch: sheared coordinates (i, r) of a point x (real-valued; the inverse of [`Self::site`]).
    pub fn sheared(&self, x: [f64; 2]) -> [f64; 2] {
        let r = x[1] / self.row_spacing();
        [x[0] / self.a - 0.5 * r - 0.25, r]
    }

    /// Centre of Ω_md, length.
    pub fn md_centre(&self) -> [f64; 2] {
        let (rows, h) = (self.rows as f64, self.row_spacing());
        if self.is_patch() {
            let c = self.columns as f64;
            self.site_f(0.5 * (c - 1.0), 0.5 * (rows - 1.0))
        } else {
            [0.5 * self.period(), 0.5 * (rows - 1.0) * h]
        }
    }

    /// The unwrapped site of real-valued sheared coordinates (i, r), length.
    pub fn site_f(&self, i: f64, r: f64) -> [f64; 2] {
        [(i + 0.5 * r + 0.25) * self.a, r * self.row_spacing()]
    }

    /// Longitudinal sound speed of the linearised lattice, length/time: c_l = √(3μ/ρ), μ = √3 k_r/4,
    /// ρ = m/A0, A0 = a²√3/2.
    pub fn sound_speed(&self) -> f64 {
        let k = self.lattice().k_radial;
        let a = self.a;
        let mu = 3f64.sqrt() * k / 4.0;
        let rho = self.mass / (a * a * 3f64.sqrt() / 2.0);
        (3.0 * mu / rho).sqrt()
    }

    /// All-atom runs: the padding rows on each side (`md.pad_rows`, 0 = from the sound speed).
    pub fn pad_rows(&self) -> usize {
        if self.pad_rows > 0 {
            return self.pad_rows;
        }
        (0.5 * self.sound_speed() * self.run_time / self.row_spacing()).ceil() as usize + 4
    }

    /// Packet displacement of atom i of global row r, length (zero on the boundary rows and outside Ω_md).
    pub fn packet(&self, i: i64, r: i64) -> [f64; 2] {
        let p = &self.packet;
        if p.amplitude == 0.0 {
            return [0.0; 2];
        }
        if self.is_patch() {
            let (inside, edge) = self.in_patch(i, r);
            if !inside || edge {
                return [0.0; 2];
            }
        } else if r <= 0 || r >= self.rows as i64 - 1 {
            return [0.0; 2];
        }
        let a = self.a;
        let l = self.period();
        let [x, y] = self.site(i, r);
        let (xc, yc) = match p.center.as_slice() {
            [x, y] => (*x, *y),
            _ => {
                let c = self.md_centre();
                (c[0], c[1])
            }
        };
        let dx = if self.is_patch() {
            x - xc
        } else {
            (x - xc + 0.5 * l).rem_euclid(l) - 0.5 * l
        };
        let dy = y - yc;
        let rho = (dx * dx + dy * dy).sqrt();
        if rho == 0.0 {
            return [0.0; 2];
        }
        let h = if p.wavelength > 0.0 {
            p.wavelength
        } else {
            p.sigma / 4.0
        };
        let w = p.amplitude
            * a
            * (1.0 + p.modulation * (2.0 * std::f64::consts::PI * rho / (h * a)).cos())
            * (-(rho / (p.sigma * a)).powi(2)).exp();
        [w * dx / rho, w * dy / rho]
    }

    /// Uniform-strain displacement at x, length.
    pub fn strained(&self, x: [f64; 2]) -> [f64; 2] {
        let g = &self.strain;
        [g[0] * x[0] + g[1] * x[1], g[2] * x[0] + g[3] * x[1]]
    }
}

/// Wagner–Liu packet of the chain u(x), length, for a position x, length.
pub fn chain_packet(s: &Scene, x: f64) -> f64 {
    let p = &s.packet;
    if p.amplitude == 0.0 {
        return 0.0;
    }
    let a = s.lattice_constant();
    let c = chain_centre(s);
    let xi = (x - c) / a;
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

/// Centre of the chain's packet, length (`packet.center`, or the middle of Ω_md).
pub fn chain_centre(s: &Scene) -> f64 {
    match s.packet.center.as_slice() {
        [c] => *c,
        _ => 0.5 * (s.md().first + s.md().last) as f64 * s.lattice_constant(),
    }
}

/// The first `to` of every `from` components of `x` (flat `[site][from]` → `[site][to]`).
pub fn leading(x: &[f64], from: usize, to: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.len() / from * to);
    for p in x.chunks_exact(from) {
        out.extend_from_slice(&p[..to]);
    }
    out
}

/// Ω_md as the bridge sees it.
#[derive(Debug, Clone)]
pub enum Region {
    /// The chain: an interval of the bar.
    Chain,
    /// The hex strip, periodic along x.
    Strip(Hex),
    /// The closed hex patch.
    Patch(Hex),
    /// The 3D metal slab, periodic along x (and z): a strip of the plate; its atoms carry 3 components,
    /// the plate 2 ([`Region::plane`]).
    Slab(Box<super::slab::Slab>),
}

impl Region {
    /// The region of a scene.
    pub fn new(s: &Scene) -> Result<Region, SceneError> {
        Ok(match s.lattice()? {
            Lattice::Chain => Region::Chain,
            Lattice::Hex => {
                let h = Hex::new(s);
                if h.is_patch() {
                    Region::Patch(h)
                } else {
                    Region::Strip(h)
                }
            }
            Lattice::Slab => Region::Slab(Box::new(super::slab::Slab::new(s)?)),
        })
    }

    /// Components per atom of the MD messages (the slab: 3; else the plate's dimension).
    pub fn md_dim(&self) -> usize {
        match self {
            Region::Slab(_) => 3,
            r => r.dim(),
        }
    }

    /// The in-plane part of MD vectors (`md_dim` components per atom → `dim`): x, y of the slab's atoms
    /// (z is the plane-strain axis: the particles do not see it); other regions as they are.
    pub fn plane(&self, x: &[f64]) -> Vec<f64> {
        match self {
            Region::Slab(_) => leading(x, 3, 2),
            _ => x.to_vec(),
        }
    }

    /// Spatial dimension of the messages.
    pub fn dim(&self) -> usize {
        match self {
            Region::Chain => 1,
            _ => 2,
        }
    }

    /// Shape table of the particles at points `x` (flat): periodic along x with `period` for the strip.
    pub fn table(&self, particles: &ParticleSet, x: &[f64], period: f64) -> PResult<ShapeTable> {
        match self {
            Region::Slab(slab) if slab.is_patch() => {
                continuum::ShapeFunctions::evaluate(particles, x, false).map_err(crate::roles::berr)
            }
            Region::Strip(_) | Region::Slab(_) => {
                shape_table_periodic_x(particles, x, period, false).map_err(crate::roles::berr)
            }
            _ => {
                continuum::ShapeFunctions::evaluate(particles, x, false).map_err(crate::roles::berr)
            }
        }
    }

    /// The projected set: particles whose whole support lies inside Ω_md (chain: the atoms' interval;
    /// strip: between the boundary rows; patch: the support box inside the parallelogram; metal patch:
    /// the support box inside the atoms' rectangle).
    pub fn projected(&self, sc: &SetupContinuum, sm: &SetupMd) -> Vec<u32> {
        let n = sc.x.len() / self.dim();
        match self {
            Region::Slab(slab) if slab.is_patch() => {
                let (lo, hi) = sm.x0.chunks_exact(3).fold(
                    ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
                    |(l, h), p| {
                        (
                            [l[0].min(p[0]), l[1].min(p[1])],
                            [h[0].max(p[0]), h[1].max(p[1])],
                        )
                    },
                );
                (0..n)
                    .filter(|&i| {
                        (0..2).all(|c| {
                            let (x, r) = (sc.x[2 * i + c], sc.support[2 * i + c]);
                            x - r >= lo[c] && x + r <= hi[c]
                        })
                    })
                    .map(|i| i as u32)
                    .collect()
            }
            Region::Chain => {
                let (lo, hi) = sm
                    .x0
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                        (l.min(x), h.max(x))
                    });
                (0..n)
                    .filter(|&i| sc.x[i] - sc.support[i] >= lo && sc.x[i] + sc.support[i] <= hi)
                    .map(|i| i as u32)
                    .collect()
            }
            Region::Strip(_) | Region::Slab(_) => {
                let (lo, hi) = sm
                    .x0
                    .chunks_exact(self.md_dim())
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                        (l.min(x[1]), h.max(x[1]))
                    });
                (0..n)
                    .filter(|&i| {
                        let (y, sy) = (sc.x[2 * i + 1], sc.support[2 * i + 1]);
                        y - sy >= lo && y + sy <= hi
                    })
                    .map(|i| i as u32)
                    .collect()
            }
            Region::Patch(h) => {
                let (cols, rows) = ((h.columns as f64) - 1.0, (h.rows as f64) - 1.0);
                (0..n)
                    .filter(|&i| {
                        let (x, y) = (sc.x[2 * i], sc.x[2 * i + 1]);
                        let (sx, sy) = (sc.support[2 * i], sc.support[2 * i + 1]);
                        // Support box inside the patch's parallelogram (all four corners).
                        [[-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]]
                            .iter()
                            .all(|c: &[f64; 2]| {
                                let [u, r] = h.sheared([x + c[0] * sx, y + c[1] * sy]);
                                (0.0..=cols).contains(&u) && (0.0..=rows).contains(&r)
                            })
                    })
                    .map(|i| i as u32)
                    .collect()
            }
        }
    }
}
