//! Cell-centred heat diffusion on the periodic MD strip: nx × ny cells over [x0, x0 + L) × [y0, y0 + H],
//! periodic along x, Dirichlet temperatures on the bottom (y0) and top (y0 + H) faces per face segment,
//! entering through the half-cell distance h_y/2. Every cell is part of the heat capacity (no boundary nodes
//! with half control volumes outside it), so the grid's capacity is ρc_p·L·H.

use super::ThermalStep;
use crate::BridgeError;

/// Geometry and material of a [`StripGrid`].
#[derive(Debug, Clone, PartialEq)]
pub struct StripGridParams {
    /// Lower-left corner [x0, y0] (length).
    pub origin: [f64; 2],
    /// [L, H]: period along x and height of the strip (length).
    pub lengths: [f64; 2],
    /// Cells [nx, ny] (≥ 1 each; x fastest).
    pub cells: [usize; 2],
    /// Volumetric heat capacity ρc_p (energy/(length² · temperature), per unit thickness).
    pub rho_cp: f64,
    /// Conductivity κ (energy/(time · temperature), per unit thickness).
    pub kappa: f64,
}

/// Explicit (FTCS) finite-volume diffusion ρc_p Ṫ = ∇·κ∇T on a periodic strip.
#[derive(Debug, Clone)]
pub struct StripGrid {
    p: StripGridParams,
    h: [f64; 2],
    /// Temperature per cell, x fastest (temperature).
    pub temperature: Vec<f64>,
    bottom: Vec<f64>,
    top: Vec<f64>,
    flux: Vec<f64>,
}

impl StripGrid {
    /// A grid at uniform temperature `t0`, faces at `t0` too. Errors (one line): a zero cell count,
    /// non-positive or non-finite lengths, ρc_p, κ; a non-finite origin or `t0`.
    pub fn new(p: StripGridParams, t0: f64) -> Result<Self, BridgeError> {
        for (name, v) in [
            ("strip lengths[0]", p.lengths[0]),
            ("strip lengths[1]", p.lengths[1]),
            ("strip rho_cp", p.rho_cp),
            ("strip kappa", p.kappa),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(BridgeError::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite and > 0",
                });
            }
        }
        for (name, v) in [
            ("strip origin[0]", p.origin[0]),
            ("strip origin[1]", p.origin[1]),
            ("strip initial temperature", t0),
        ] {
            if !v.is_finite() {
                return Err(BridgeError::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        if p.cells[0] == 0 || p.cells[1] == 0 {
            return Err(BridgeError::Invalid {
                what: "strip grid",
                reason: format!("{:?} cells: need ≥ 1 per direction", p.cells),
            });
        }
        let h = [
            p.lengths[0] / p.cells[0] as f64,
            p.lengths[1] / p.cells[1] as f64,
        ];
        let (nx, n) = (p.cells[0], p.cells[0] * p.cells[1]);
        Ok(Self {
            h,
            temperature: vec![t0; n],
            bottom: vec![t0; nx],
            top: vec![t0; nx],
            flux: vec![0.0; n],
            p,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &StripGridParams {
        &self.p
    }

    /// Cells [nx, ny].
    pub fn cells(&self) -> [usize; 2] {
        self.p.cells
    }

    /// Number of cells nx·ny.
    pub fn len(&self) -> usize {
        self.temperature.len()
    }

    /// Whether there are no cells (never: the constructor refuses it).
    pub fn is_empty(&self) -> bool {
        self.temperature.is_empty()
    }

    /// Cell size [h_x, h_y] (length).
    pub fn spacing(&self) -> [f64; 2] {
        self.h
    }

    /// Cell area h_x h_y (length²).
    pub fn cell_area(&self) -> f64 {
        self.h[0] * self.h[1]
    }

    /// Centre of cell k = j·nx + i (length).
    pub fn cell_centre(&self, k: usize) -> [f64; 2] {
        let (i, j) = (k % self.p.cells[0], k / self.p.cells[0]);
        [
            self.p.origin[0] + (i as f64 + 0.5) * self.h[0],
            self.p.origin[1] + (j as f64 + 0.5) * self.h[1],
        ]
    }

    /// All cell centres in cell order (length).
    pub fn cell_centres(&self) -> Vec<[f64; 2]> {
        (0..self.len()).map(|k| self.cell_centre(k)).collect()
    }

    /// Midpoints of the face segments in the order of [`StripGrid::set_boundary`]: the nx bottom segments
    /// (y = y0) then the nx top segments (y = y0 + H), each [x, y] (length).
    pub fn face_midpoints(&self) -> Vec<[f64; 2]> {
        let nx = self.p.cells[0];
        let x = |i: usize| self.p.origin[0] + (i as f64 + 0.5) * self.h[0];
        let (y_b, y_t) = (self.p.origin[1], self.p.origin[1] + self.p.lengths[1]);
        (0..nx)
            .map(|i| [x(i), y_b])
            .chain((0..nx).map(|i| [x(i), y_t]))
            .collect()
    }

    /// Sets the face temperatures, nx values each (bottom, top) (temperature). Errors: wrong lengths,
    /// non-finite values; nothing changed on error.
    pub fn set_boundary(&mut self, bottom: &[f64], top: &[f64]) -> Result<(), BridgeError> {
        let nx = self.p.cells[0];
        for (what, t) in [
            ("strip bottom face temperatures", bottom),
            ("strip top face temperatures", top),
        ] {
            if t.len() != nx {
                return Err(BridgeError::LengthMismatch {
                    what,
                    expected: nx,
                    got: t.len(),
                });
            }
            if let Some((i, v)) = t.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(BridgeError::Invalid {
                    what,
                    reason: format!("segment {i}: T = {v} (must be finite)"),
                });
            }
        }
        self.bottom.copy_from_slice(bottom);
        self.top.copy_from_slice(top);
        Ok(())
    }

    /// The face temperatures (bottom, top) (temperature).
    pub fn boundary(&self) -> (&[f64], &[f64]) {
        (&self.bottom, &self.top)
    }

    /// Largest stable (and positivity-preserving) FTCS sub-step, δt_s = ρc_p / max_p Σ_q a_pq with
    /// a = κ/h_x² per x neighbour (none if nx = 1), κ/h_y² per y neighbour and 2κ/h_y² per Dirichlet face
    /// (3κ/h_y² in the y direction for a row next to one face, 4κ/h_y² when ny = 1) (time).
    pub fn stable_substep(&self) -> f64 {
        let ax = if self.p.cells[0] >= 2 {
            2.0 / (self.h[0] * self.h[0])
        } else {
            0.0
        };
        let cy = if self.p.cells[1] == 1 { 4.0 } else { 3.0 };
        self.p.rho_cp / (self.p.kappa * (ax + cy / (self.h[1] * self.h[1])))
    }

    /// Advances over `dt` (time) in n = ⌈dt / δt_s⌉ equal sub-steps of the finite-volume FTCS scheme
    /// ρc_p h_x h_y (T_p' − T_p) = δt Σ_faces F, with F = κ h_y/h_x (T_q − T_p) on an x face (periodic),
    /// κ h_x/h_y (T_q − T_p) on an interior y face and κ h_x/(h_y/2) (T_face − T_p) on a Dirichlet face
    /// segment. Each interior face flux is added to one cell and subtracted from the other (the same f64),
    /// so Σ_p ΔE_p = Q up to the summation round-off. `heat_in` = Q, the heat through the two faces;
    /// `node_energy_change` = ΔE per cell (energy).
    pub fn step(&mut self, dt: f64) -> Result<ThermalStep, BridgeError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(BridgeError::InvalidParameter {
                name: "strip dt",
                value: dt,
                reason: "must be finite and > 0",
            });
        }
        let n_sub = (dt / self.stable_substep()).ceil().max(1.0) as usize;
        let ds = dt / n_sub as f64;
        let [nx, ny] = self.p.cells;
        let k = self.p.kappa;
        let cx = k * self.h[1] / self.h[0] * ds;
        let cy = k * self.h[0] / self.h[1] * ds;
        let cf = 2.0 * cy;
        let cap = self.p.rho_cp * self.cell_area();
        let mut de = vec![0.0; nx * ny];
        let mut q = 0.0;
        for _ in 0..n_sub {
            let t = &self.temperature;
            let f = &mut self.flux;
            f.iter_mut().for_each(|x| *x = 0.0);
            if nx >= 2 {
                for j in 0..ny {
                    for i in 0..nx {
                        let p = j * nx + i;
                        let r = j * nx + (i + 1) % nx;
                        let face = cx * (t[r] - t[p]);
                        f[p] += face;
                        f[r] -= face;
                    }
                }
            }
            for j in 0..ny - 1 {
                for i in 0..nx {
                    let p = j * nx + i;
                    let u = p + nx;
                    let face = cy * (t[u] - t[p]);
                    f[p] += face;
                    f[u] -= face;
                }
            }
            for i in 0..nx {
                let b = cf * (self.bottom[i] - t[i]);
                let pt = (ny - 1) * nx + i;
                let u = cf * (self.top[i] - t[pt]);
                f[i] += b;
                f[pt] += u;
                q += b + u;
            }
            for p in 0..nx * ny {
                self.temperature[p] += self.flux[p] / cap;
                de[p] += self.flux[p];
            }
        }
        Ok(ThermalStep {
            heat_in: q,
            substeps: n_sub,
            node_energy_change: de,
        })
    }

    /// Thermal energy Σ_p ρc_p h_x h_y T_p (energy, relative to T = 0).
    pub fn total_energy(&self) -> f64 {
        self.p.rho_cp * self.cell_area() * self.temperature.iter().sum::<f64>()
    }

    /// Heat capacity of the whole grid ρc_p L H (energy/temperature).
    pub fn heat_capacity(&self) -> f64 {
        self.p.rho_cp * self.p.lengths[0] * self.p.lengths[1]
    }
}
