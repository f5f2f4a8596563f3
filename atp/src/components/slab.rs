//! A cubic metal (bcc or fcc, EAM) as Ω_md across the plane-strain plate (issue 11): a 3D slab, periodic
//! along x and z, a strip of the plate along x. The continuum is 2D (x, y); the atoms are 3D.
//!
//! # Geometry
//!
//! Crystal axes x = \[100\], y = \[010\], z = \[001\] (the only orientation so far). The slab is cut into
//! atomic layers normal to y, spacing d = a/2, each a periodic grid of `cells = [M, N_z]` cubic cells
//! (`md.lattice.atoms_per_row` = M along x, `md.thickness_cells` = N_z along z) with `basis` sites per
//! cell (bcc 1, fcc 2). Site s = (i0·N_z + i1)·basis + b of layer L sits at
//! basis_b + i0·a e_x + i1·a e_z + L·t, t = (a/2, a/2, a/2) (bcc) or (a/2, a/2, 0) (fcc), wrapped into
//! the box [−a/4, M·a − a/4) × [−a/4, N_z·a − a/4): every site of every layer has the same
//! neighbourhood (the sheared labelling of `atomistic::force_constants` and of the layered kernels).
//!
//! Layers L = 0..`md.rows` are the atoms of Ω_md; the R layers next to each face (L < R,
//! L ≥ rows − R) are the boundary atoms, the R layers beyond each face the ghosts. R is the range of
//! the potential's harmonic force constants in layers ([`Slab::force_constants`]: finite differences of
//! the engine's own forces), so that the ghosts complete every real atom's neighbourhood (EAM
//! included: the embedding of a ghost needs its own neighbours) and the kernels map R boundary layers
//! to R ghost layers.
//!
//! # Order of the boundary and ghost dofs
//!
//! Side by side (bottom, top), layer q = 0..R from the face outward (ghosts) or inward (boundary),
//! site s, component: `[side][q][s][c]`, the order of [`bridge::thk::ThkLayeredKernel`] (bottom side:
//! the reversed force constants). Atom ids: (L + 10⁶)·S + s + 1 (S sites per layer), the same in the
//! coupled run and in its all-atom reference.
//!
//! # Units
//!
//! Metal (Å, ps, eV, amu, K) throughout. The plate runs in the same units: its density is converted once
//! from amu/Å³ to eV·ps²/Å⁵ ([`crate::units::amu_to_metal_inertia`]) so that its forces (eV/Å) and the
//! atoms' agree without a conversion on the wire.

use super::err;
use crate::roles::md::{AtomEnergies, GhostHook, GhostUpdate, Layout, MdEngine, Snapshot};
use crate::roles::PResult;
use crate::scene::{Scene, SceneError, UnitsKey};
use atomistic::elastic::{CubicLattice, EamCrystal};
use atomistic::{
    layered_force_constants, Eam, EamStyle, Group, LayerSpec, LayeredForceConstants, ManyBody, Md,
    SimBox, Stencil, System, Units,
};
use schemas::MdEnergy;
use std::path::{Path, PathBuf};

/// FD step of the force constants, Å (EAM tables: a few grid steps; `atomistic::force_constants`).
const FC_STEP: f64 = 2e-3;
/// Verlet skin of the force-constant crystal, Å (≥ 4 × FC_STEP).
const FC_SKIN: f64 = 0.3;

/// Where a potential file named in a scene is found: the name as given (absolute, or relative to the
/// working directory), else in `$LAMMPS_POTENTIALS`, else in `/usr/share/lammps/potentials`.
pub fn potential_file(name: &str) -> Result<PathBuf, SceneError> {
    if name.is_empty() {
        return Err(err(
            "key `md.potential.file` is empty: an EAM style needs a potential file",
        ));
    }
    crate::continuum_run::find_potential(name, Path::new("")).map_err(|tried| {
        err(format!(
            "key `md.potential.file` = {name:?}: no such file (tried {}; the Debian package lammps-data installs the LAMMPS potentials)",
            tried.join(", ")
        ))
    })
}

/// The metal slab of a scene (module docs).
#[derive(Debug, Clone)]
pub struct Slab {
    /// bcc or fcc.
    pub lattice: CubicLattice,
    /// Cubic lattice constant a, Å.
    pub a: f64,
    /// Cubic cells per layer along x and z.
    pub cells: [usize; 2],
    /// Atomic layers of Ω_md (`md.rows`).
    pub layers: usize,
    /// The potential.
    pub eam: Eam,
    /// Its file.
    pub file: PathBuf,
    /// Atom mass, amu (from the potential file).
    pub mass: f64,
    /// Ghost (and boundary) layers per face, R = the range of `fc`.
    pub ghost_layers: usize,
    /// The harmonic force constants of the perfect crystal ([`Slab::force_constants`]).
    pub fc: Option<LayeredForceConstants>,
    /// Padding layers per side in an all-atom run.
    pub pad_layers: usize,
    /// A closed patch (`md.columns` > 0): its width along x in cubic cells (2·columns layers of a/2 normal
    /// to x), not periodic along x; 0 for the slab. `cells[0]` is then the period of the kernels' and
    /// force constants' computation only.
    pub columns: usize,
    packet: crate::scene::PacketKeys,
    /// `strain.gradient` [xx, xy, yx, yy] (x, y only; z is the plane-strain axis).
    strain: [f64; 4],
}

impl Slab {
    /// The slab of a scene: reads the potential, finds a (0: the zero-pressure value) and R.
    pub fn new(s: &Scene) -> Result<Slab, SceneError> {
        let md = s.md();
        if s.units != UnitsKey::Metal {
            return Err(err(format!(
                "key `units` = {:?}: the bcc/fcc slab runs in \"metal\" units",
                s.units
            )));
        }
        let lattice = match md.lattice.style.as_str() {
            "bcc" => CubicLattice::Bcc,
            "fcc" => CubicLattice::Fcc,
            o => return Err(err(format!("key `md.lattice.style` = {o:?}: not a slab"))),
        };
        let style = match md.potential.style.as_str() {
            "eam/fs" => EamStyle::Fs,
            "eam/alloy" => EamStyle::Alloy,
            o => {
                return Err(err(format!(
                    "key `md.potential.style` = {o:?}: the bcc/fcc slab takes \"eam/fs\" or \"eam/alloy\""
                )))
            }
        };
        // LAMMPS's naming convention: a one-element setfl file reads the same in both styles (the layouts
        // coincide), so the file name is what tells a wrong style.
        for (suffix, named) in [(".eam.fs", "eam/fs"), (".eam.alloy", "eam/alloy")] {
            if md.potential.file.ends_with(suffix) && md.potential.style != named {
                return Err(err(format!(
                    "keys `md.potential.style` = {:?} / `md.potential.file` = {:?}: the file is a {named} potential (its name ends in {suffix})",
                    md.potential.style, md.potential.file
                )));
            }
        }
        let file = potential_file(&md.potential.file)?;
        let eam =
            Eam::setfl(&file, style, std::slice::from_ref(&md.potential.element)).map_err(|e| {
                err(format!(
                    "key `md.potential.file` = {:?} (as {} with element {:?}): {}",
                    md.potential.file,
                    md.potential.style,
                    md.potential.element,
                    e.to_string().replace('\n', " ")
                ))
            })?;
        let a = if md.lattice.a > 0.0 {
            md.lattice.a
        } else {
            let x =
                EamCrystal::new(&eam, lattice, 0).map_err(|e| err(format!("md.potential: {e}")))?;
            crate::continuum_run::zero_pressure(&x, lattice, eam.cutoff)
                .map_err(|e| err(format!("key `md.lattice.a` = 0 (zero-pressure value): {e}")))?
                .a
        };
        let cells = [md.lattice.atoms_per_row, md.thickness_cells];
        let mass = eam.masses[0];
        let mut slab = Slab {
            lattice,
            a,
            cells,
            layers: md.rows,
            eam,
            file,
            mass,
            ghost_layers: 0,
            fc: None,
            pad_layers: md.pad_rows,
            columns: md.columns,
            packet: s.packet.clone(),
            strain: s.strain.gradient,
        };
        slab.check_cells(md.skin)?;
        let fc = slab.compute_force_constants()?;
        slab.ghost_layers = fc.range();
        slab.fc = Some(fc);
        if slab.pad_layers == 0 {
            // Longitudinal sound speed along [010]: √(C11/ρ) from Cauchy–Born.
            let c = slab.cubic_constants_gpa()?;
            let rho = slab.mass / slab.atomic_volume(); // amu/Å³
            let c11 = c[0] / crate::units::GPA_PER_EV_PER_A3; // eV/Å³
            let speed = (c11 / (rho * crate::units::amu_to_metal_inertia(1.0))).sqrt(); // Å/ps
            let t = s.time.dt * s.time.steps as f64;
            slab.pad_layers = (0.5 * speed * t / slab.spacing()).ceil() as usize + 4;
        }
        Ok(slab)
    }

    /// The periodic edges must hold twice the neighbour reach (cutoff + skin: minimum image).
    fn check_cells(&self, skin: f64) -> Result<(), SceneError> {
        let reach = 2.0 * (self.eam.cutoff + skin);
        let need = (reach / self.a).ceil() as usize;
        for (key, n) in [
            ("md.lattice.atoms_per_row", self.cells[0]),
            ("md.thickness_cells", self.cells[1]),
        ] {
            if n < need {
                return Err(err(format!(
                    "key `{key}` = {n}: the slab's periodic edge {n}·a = {:.3} Å must hold 2 × (cutoff {:.2} + md.skin {skin}) = {reach:.3} Å: at least {need} cubic cells",
                    n as f64 * self.a,
                    self.eam.cutoff
                )));
            }
        }
        Ok(())
    }

    /// Layer spacing d = a/2, Å.
    pub fn spacing(&self) -> f64 {
        0.5 * self.a
    }

    /// Volume per atom, Å³.
    pub fn atomic_volume(&self) -> f64 {
        self.a.powi(3) / self.lattice.basis().len() as f64
    }

    /// Layer advance t, Å.
    fn advance(&self) -> [f64; 3] {
        let h = 0.5 * self.a;
        match self.lattice {
            CubicLattice::Bcc => [h, h, h],
            CubicLattice::Fcc => [h, h, 0.0],
        }
    }

    /// In-layer basis of layer 0, Å.
    fn basis(&self) -> Vec<[f64; 3]> {
        let h = 0.5 * self.a;
        match self.lattice {
            CubicLattice::Bcc => vec![[0.0; 3]],
            CubicLattice::Fcc => vec![[0.0; 3], [h, 0.0, h]],
        }
    }

    /// Sites per layer S.
    pub fn sites(&self) -> usize {
        self.cells[0] * self.cells[1] * self.basis().len()
    }

    /// Periods along x and z, Å.
    pub fn period(&self) -> [f64; 2] {
        [self.cells[0] as f64 * self.a, self.cells[1] as f64 * self.a]
    }

    /// Reference site of site s of layer L (module docs), Å.
    pub fn site(&self, l: i64, s: usize) -> [f64; 3] {
        let nb = self.basis().len();
        let (cell, b) = (s / nb, s % nb);
        let (i0, i1) = (cell / self.cells[1], cell % self.cells[1]);
        let t = self.advance();
        let bb = self.basis()[b];
        let [px, pz] = self.period();
        let q = 0.25 * self.a;
        let wrap = |v: f64, p: f64| (v + q).rem_euclid(p) - q;
        [
            wrap(bb[0] + i0 as f64 * self.a + l as f64 * t[0], px),
            bb[1] + l as f64 * t[1],
            wrap(bb[2] + i1 as f64 * self.a + l as f64 * t[2], pz),
        ]
    }

    /// Atom id of site s of layer L.
    pub fn atom_id(&self, l: i64, s: usize) -> i64 {
        (l + 1_000_000) * self.sites() as i64 + s as i64 + 1
    }

    /// The cubic elastic constants [C11, C12, C44] of the potential at a (Cauchy–Born), GPa.
    pub fn cubic_constants_gpa(&self) -> Result<[f64; 3], SceneError> {
        let x = EamCrystal::new(&self.eam, self.lattice, 0)
            .map_err(|e| err(format!("md.potential: {e}")))?;
        let c = x
            .elastic_constants(self.a)
            .map_err(|e| err(format!("md.potential (Cauchy–Born at a = {}): {e}", self.a)))?;
        Ok([c.c11(), c.c12(), c.c44()])
    }

    /// The plane-strain stiffness (x, y; GPa) and the σ_zz row of the crystal in the slab's axes.
    pub fn plane_strain_gpa(&self) -> Result<atomistic::elastic::PlaneStrain, SceneError> {
        let x = EamCrystal::new(&self.eam, self.lattice, 0)
            .map_err(|e| err(format!("md.potential: {e}")))?;
        let c = x
            .elastic_constants(self.a)
            .map_err(|e| err(format!("md.potential (Cauchy–Born at a = {}): {e}", self.a)))?;
        Ok(c.plane_strain())
    }

    /// The layer description of the force constants and kernels.
    pub fn layer_spec(&self) -> LayerSpec {
        LayerSpec {
            normal: 1,
            advance: self.advance(),
            cell: [self.a, self.a],
            cells: self.cells,
            basis: self.basis(),
        }
    }

    fn box_xz(&self, y: [f64; 2], periodic_y: bool) -> Result<SimBox, SceneError> {
        let [px, pz] = self.period();
        let q = 0.25 * self.a;
        SimBox::new(
            3,
            [-q, y[0], -q],
            [px - q, y[1], pz - q],
            [true, periodic_y, true],
        )
        .map_err(|e| err(format!("key `md`: {e}")))
    }

    /// The harmonic force constants of the perfect crystal from the engine's forces (central differences,
    /// h = 2e-3 Å, acoustic sum rule enforced), layers normal to y, in a periodic box of enough layers
    /// that the range found is at most a third of it, computed once in [`Slab::new`]. `range()` is R.
    pub fn force_constants(&self) -> Result<&LayeredForceConstants, SceneError> {
        self.fc
            .as_ref()
            .ok_or_else(|| err("md (force constants): the slab was not built by Slab::new"))
    }

    /// The computation behind [`Slab::force_constants`] (once, in [`Slab::new`]).
    fn compute_force_constants(&self) -> Result<LayeredForceConstants, SceneError> {
        let d = self.spacing();
        // Dependence reaches 2 × cutoff (EAM: the embedding of a common neighbour).
        let p = 2 * ((2.0 * self.eam.cutoff / d).ceil() as usize + 1);
        let sites = self.sites();
        let mut x = vec![];
        for l in 0..p as i64 {
            for s in 0..sites {
                x.extend_from_slice(&self.site(l, s));
            }
        }
        let n = x.len() / 3;
        let e = |x: atomistic::AtomisticError| err(format!("md (force constants): {x}"));
        let sys = System::new(
            3,
            x,
            vec![self.mass; n],
            vec![Group::Real; n],
            (1..=n as i64).collect(),
        )
        .map_err(e)?;
        let bx = self.box_xz([-0.5 * d, (p as f64 - 0.5) * d], true)?;
        let mut md = Md::new(
            sys,
            bx,
            Units::Metal,
            ManyBody::Eam(self.eam.clone()),
            FC_SKIN,
            1e-3,
            1,
        )
        .map_err(e)?;
        let mut fc =
            layered_force_constants(&mut md, &self.layer_spec(), FC_STEP, Stencil::Central4)
                .map_err(e)?;
        fc.enforce_acoustic_sum_rule();
        if fc.range() == 0 || 2 * fc.range() >= p {
            return Err(err(format!(
                "md (force constants): range {} layers found in a box of {p}",
                fc.range()
            )));
        }
        Ok(fc)
    }

    /// Packet displacement at a site (x, y), Å: the radial Wagner–Liu packet of the hex strip in the
    /// x–y plane (uniform along z, periodic along x), in units of a (`packet.*`).
    fn packet(&self, x: [f64; 3]) -> [f64; 3] {
        let p = &self.packet;
        if p.amplitude == 0.0 {
            return [0.0; 3];
        }
        let a = self.a;
        let l = self.period()[0];
        let x_mid = if self.is_patch() {
            0.5 * self.patch_x_max()
        } else {
            0.5 * l
        };
        let (xc, yc) = match p.center.as_slice() {
            [x, y] => (*x, *y),
            _ => (x_mid, 0.5 * (self.layers as f64 - 1.0) * self.spacing()),
        };
        let dx = if self.is_patch() {
            x[0] - xc
        } else {
            (x[0] - xc + 0.5 * l).rem_euclid(l) - 0.5 * l
        };
        let dy = x[1] - yc;
        let rho = (dx * dx + dy * dy).sqrt();
        if rho == 0.0 {
            return [0.0; 3];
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
        [w * dx / rho, w * dy / rho, 0.0]
    }

    /// Uniform-strain displacement at a site (x, y in the plane; u_z = 0), Å.
    pub fn strained(&self, x: [f64; 3]) -> [f64; 3] {
        let g = &self.strain;
        [g[0] * x[0] + g[1] * x[1], g[2] * x[0] + g[3] * x[1], 0.0]
    }

    /// Layers of the MD system and their groups: coupled, Ω_md's layers (boundary at the faces) and R
    /// ghost layers per face; all-atom, Ω_md padded by `pad_layers` per side, the outer R layers held.
    fn layers_and_groups(&self, alone: bool) -> Vec<(i64, Group)> {
        let (n, r) = (self.layers as i64, self.ghost_layers as i64);
        let p = if alone { self.pad_layers as i64 } else { 0 };
        (-p - r..n + p + r)
            .map(|l| {
                let g = if l < -p || l >= n + p {
                    Group::Ghost
                } else if !alone && (l < r || l >= n - r) {
                    Group::Boundary
                } else {
                    Group::Real
                };
                (l, g)
            })
            .collect()
    }

    /// An upper bound of the lattice's largest angular frequency, 1/ps: Gershgorin on the dynamical
    /// matrix, ω_max² ≤ max over rows of Σ |Φ| / m.
    pub fn omega_max_bound(&self) -> Result<f64, SceneError> {
        let fc = self.force_constants()?;
        let n = fc.dofs_per_layer();
        let mut rows = vec![0.0; n];
        for (o, b) in &fc.blocks {
            let w = if *o == 0 { 1.0 } else { 2.0 };
            for (i, r) in rows.iter_mut().enumerate() {
                *r += w * b[i * n..(i + 1) * n].iter().map(|x| x.abs()).sum::<f64>();
            }
        }
        let m = rows.iter().cloned().fold(0.0, f64::max);
        Ok((m / fc.inertia).sqrt())
    }

    /// One line for `atp check`.
    pub fn describe(&self) -> String {
        let [m, nz] = self.cells;
        if self.is_patch() {
            return format!(
                "{} closed patch, {} cubic cells along x × {} layers of d = a/2 along y × {nz} cells along z (periodic) ({} atoms), a = {:.5} Å, a frame of R = {} ghost layers around its four faces (the force constants' range; kernels on a period of {m} cells), EAM from {}",
                self.lattice.name(),
                self.columns,
                self.layers,
                self.layers * self.columns * nz * self.basis().len(),
                self.a,
                self.ghost_layers,
                self.file.display()
            );
        }
        format!(
            "{} slab, {m} × {nz} cubic cells (x × z, periodic) × {} layers of d = a/2 along y ({} atoms), a = {:.5} Å, R = {} boundary and ghost layers per face (the force constants' range), EAM from {}",
            self.lattice.name(),
            self.layers,
            self.layers * self.sites(),
            self.a,
            self.ghost_layers,
            self.file.display()
        )
    }

    /// The crystal as the bottom face's kernel labels it (for `bridge::thk::PatchThk`).
    pub fn face_lattice(&self) -> bridge::thk::FaceLattice {
        bridge::thk::FaceLattice {
            spacing: self.spacing(),
            advance: self.advance(),
            cell: [self.a, self.a],
            basis: self.basis(),
            cells_z: self.cells[1],
        }
    }

    /// Whether Ω_md is a closed patch (`md.columns` > 0).
    pub fn is_patch(&self) -> bool {
        self.columns > 0
    }

    /// Patch: x of its last layer normal to x (the first is at 0), Å: (2·columns − 1)·a/2.
    pub fn patch_x_max(&self) -> f64 {
        (2 * self.columns - 1) as f64 * self.spacing()
    }

    /// Patch: reference position of site (L, i0, i1, b) — cell i0 not wrapped along x, z wrapped as the
    /// slab's — Å.
    pub fn patch_site(&self, l: i64, i0: i64, i1: usize, b: usize) -> [f64; 3] {
        let t = self.advance();
        let bb = self.basis()[b];
        let pz = self.period()[1];
        let q = 0.25 * self.a;
        [
            bb[0] + i0 as f64 * self.a + l as f64 * t[0],
            bb[1] + l as f64 * t[1],
            (bb[2] + i1 as f64 * self.a + l as f64 * t[2] + q).rem_euclid(pz) - q,
        ]
    }

    /// Patch: atom id of site (L, i0, i1, b), ascending in (L, i0, i1, b); the same in the coupled run and
    /// in its all-atom reference.
    pub fn patch_atom_id(&self, l: i64, i0: i64, i1: usize, b: usize) -> i64 {
        let nb = self.basis().len();
        ((l + 1_000_000) * 200_000 + i0 + 100_000) * (self.cells[1] * nb) as i64
            + (i1 * nb + b) as i64
            + 1
    }

    /// Patch: the (layer, site of the force constants' period-`cells[0]` layer) of an atom id, for the
    /// harmonic energy (the patch's row wraps onto the period; `Slab::new` checks that no pair within the
    /// force constants' reach wraps).
    pub fn patch_layer_site(&self, id: i64) -> (i64, usize) {
        let nb = self.basis().len();
        let per = (self.cells[1] * nb) as i64;
        let (row, rest) = ((id - 1).div_euclid(per), (id - 1).rem_euclid(per) as usize);
        let l = row.div_euclid(200_000) - 1_000_000;
        let i0 = row.rem_euclid(200_000) - 100_000;
        let (i1, b) = (rest / nb, rest % nb);
        let cell = (i0.rem_euclid(self.cells[0] as i64) as usize) * self.cells[1] + i1;
        (l, cell * nb + b)
    }

    /// Patch: every site with its group and id, ascending id. Coupled: Ω_md is layers 0..rows along y and
    /// x in [0, x_max]; the boundary atoms are those within R layers of a face, the ghosts the frame of R
    /// layers around it. All-atom: Ω_md padded by `pad_layers` per side along x and y, its outer R
    /// layers held.
    pub fn patch_sites(&self, alone: bool) -> Vec<([f64; 3], Group, i64)> {
        let (n, r) = (self.layers as i64, self.ghost_layers as i64);
        let d = self.spacing();
        let p = if alone { self.pad_layers as i64 } else { 0 };
        let x_max = self.patch_x_max();
        let eps = 0.25 * d;
        let (x_lo, x_hi) = (-((p + r) as f64) * d, x_max + (p + r) as f64 * d);
        let nb = self.basis().len();
        let t = self.advance();
        let mut out = vec![];
        for l in -p - r..n + p + r {
            let i_lo = ((x_lo - l as f64 * t[0] - 0.5 * self.a) / self.a).floor() as i64 - 1;
            let i_hi = ((x_hi - l as f64 * t[0]) / self.a).ceil() as i64 + 1;
            for i0 in i_lo..=i_hi {
                for i1 in 0..self.cells[1] {
                    for b in 0..nb {
                        let x = self.patch_site(l, i0, i1, b);
                        if x[0] < x_lo - eps || x[0] > x_hi + eps {
                            continue;
                        }
                        // Layers out from Ω_md (padded in an all-atom run) along x and y.
                        let out_x =
                            x[0] < -(p as f64) * d - eps || x[0] > x_max + p as f64 * d + eps;
                        let out_y = l < -p || l >= n + p;
                        let g = if out_x || out_y {
                            Group::Ghost
                        } else if !alone
                            && (l < r
                                || l >= n - r
                                || x[0] < r as f64 * d - eps
                                || x[0] > x_max - r as f64 * d + eps)
                        {
                            Group::Boundary
                        } else {
                            Group::Real
                        };
                        out.push((x, g, self.patch_atom_id(l, i0, i1, b)));
                    }
                }
            }
        }
        out
    }

    /// Layer of the boundary (ghost: `ghost`) layer q of a side (0 bottom, 1 top).
    pub fn face_layer(&self, side: usize, q: usize, ghost: bool) -> i64 {
        let (n, q) = (self.layers as i64, q as i64);
        match (side, ghost) {
            (0, false) => q,
            (0, true) => -1 - q,
            (_, false) => n - 1 - q,
            (_, true) => n + q,
        }
    }
}

/// The slab Ω_md on `atomistic::Md` (EAM, 3D, neighbour lists, threads).
pub struct SlabEngine {
    md: Md,
    /// The real atoms alone (the interior forces), positions copied in after each particle step.
    inner: Md,
    /// Total and interior forces on the real atoms (ascending id) after the last particle step.
    f_total: Vec<f64>,
    f_interior: Vec<f64>,
    /// The real atoms alone at their reference sites: the cut crystal's surface forces (subtracted from
    /// the interior force) and energy.
    f_inner_ref: Vec<f64>,
    pe_inner_ref: f64,
    /// Interior potential energy (the real atoms alone, from the reference, the surface forces' work
    /// removed: −∂/∂u of it is the interior force), eV.
    e_interior: f64,
    units: Units,
    mass: f64,
    /// Rank (in the ascending-id order of all atoms) of each boundary atom, layout order.
    b_rank: Vec<usize>,
    /// Rank among the ghosts (ascending id) of each layout ghost.
    g_slot: Vec<usize>,
    g_sites: Vec<f64>,
    /// Ranks of the real atoms among all atoms (ascending id).
    real_rank: Vec<usize>,
    xb: Vec<f64>,
    gx: Vec<f64>,
    upd: GhostUpdate,
    pe_ref: f64,
    /// For another engine to start from the same state ([`SlabEngine::atoms`]).
    pair: super::engine::AtomsPair,
    skin: f64,
    alone: bool,
    b_ids: Vec<i64>,
    g_ids: Vec<i64>,
}

impl SlabEngine {
    /// The slab of the scene with the packet as initial displacement (and `md.temperature`); the roles
    /// build it through [`super::engine::build_with`].
    #[cfg(test)]
    pub fn new(s: &Scene) -> Result<(SlabEngine, Layout), SceneError> {
        Self::with_slab(s, &Slab::new(s)?)
    }

    /// [`SlabEngine::new`] on the scene's slab, already built.
    pub fn with_slab(s: &Scene, slab: &Slab) -> Result<(SlabEngine, Layout), SceneError> {
        let md_keys = s.md();
        let alone = !s.coupled();
        let sites = slab.sites();
        let e = |x: atomistic::AtomisticError| err(format!("key `md`: {x}"));
        let (mut x0, mut x, mut group, mut ids) = (vec![], vec![], vec![], vec![]);
        let atoms: Vec<([f64; 3], Group, i64)> = if slab.is_patch() {
            slab.patch_sites(alone)
        } else {
            slab.layers_and_groups(alone)
                .iter()
                .flat_map(|&(l, g)| (0..sites).map(move |k| (l, k, g)))
                .map(|(l, k, g)| (slab.site(l, k), g, slab.atom_id(l, k)))
                .collect()
        };
        for &(site, g, id) in &atoms {
            // The strain on every atom (ghosts too: the plate carries it to them), the packet on the
            // integrated interior.
            let e = slab.strained(site);
            let p = if g == Group::Real {
                slab.packet(site)
            } else {
                [0.0; 3]
            };
            let u = [e[0] + p[0], e[1] + p[1], e[2] + p[2]];
            x0.extend_from_slice(&site);
            x.extend_from_slice(&[site[0] + u[0], site[1] + u[1], site[2] + u[2]]);
            group.push(g);
            ids.push(id);
        }
        let n = group.len();
        let (lo, hi) =
            x0.chunks_exact(3)
                .fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(l, h), p| {
                    (
                        [l[0].min(p[0]), l[1].min(p[1])],
                        [h[0].max(p[0]), h[1].max(p[1])],
                    )
                });
        let [px, pz] = slab.period();
        let q = 0.25 * slab.a;
        let bx = if slab.is_patch() {
            SimBox::new(
                3,
                [lo[0] - 3.0, lo[1] - 3.0, -q],
                [hi[0] + 3.0, hi[1] + 3.0, pz - q],
                [false, false, true],
            )
            .map_err(|e| err(format!("key `md`: {e}")))?
        } else {
            slab.box_xz([lo[1] - 3.0, hi[1] + 3.0], false)?
        };
        // Wrap the displaced positions into the periodic directions of the box.
        for p in x.chunks_exact_mut(3) {
            if !slab.is_patch() {
                p[0] = (p[0] + q).rem_euclid(px) - q;
            }
            p[2] = (p[2] + q).rem_euclid(pz) - q;
        }
        let pot = || ManyBody::Eam(slab.eam.clone());
        let reference = System::new(
            3,
            x0.clone(),
            vec![slab.mass; n],
            vec![Group::Real; n],
            ids.clone(),
        )
        .map_err(e)?;
        let mut md_ref = Md::new(
            reference,
            bx,
            Units::Metal,
            pot(),
            md_keys.skin,
            s.md_dt(),
            1,
        )
        .map_err(e)?;
        md_ref.forces(true);
        let pe_ref = md_ref.pe;
        let mut sys = System::new(
            3,
            x0.clone(),
            vec![slab.mass; n],
            group.clone(),
            ids.clone(),
        )
        .map_err(e)?;
        sys.x = x.clone();
        let real: Vec<usize> = (0..n).filter(|&i| group[i] != Group::Ghost).collect();
        // The real atoms alone at their reference sites (velocities are drawn over them; the interior
        // forces are theirs).
        let real_system = || {
            System::new(
                3,
                real.iter()
                    .flat_map(|&i| [x0[3 * i], x0[3 * i + 1], x0[3 * i + 2]])
                    .collect(),
                vec![slab.mass; real.len()],
                vec![Group::Real; real.len()],
                real.iter().map(|&i| ids[i]).collect(),
            )
            .map_err(e)
        };
        if md_keys.temperature > 0.0 {
            let mut sub = real_system()?;
            atomistic::create_velocities(
                &mut sub,
                Units::Metal,
                2.0 * md_keys.temperature,
                md_keys.seed,
            );
            for (k, &i) in real.iter().enumerate() {
                sys.v[3 * i..3 * i + 3].copy_from_slice(&sub.v[3 * k..3 * k + 3]);
            }
        }
        let md = Md::new(
            sys,
            bx,
            Units::Metal,
            pot(),
            md_keys.skin,
            s.md_dt(),
            s.worker_threads(),
        )
        .map_err(e)?;
        let mut inner = Md::new(
            real_system()?,
            bx,
            Units::Metal,
            pot(),
            md_keys.skin,
            s.md_dt(),
            s.worker_threads(),
        )
        .map_err(e)?;
        inner.forces(true);
        let (f_inner_ref, pe_inner_ref) = (inner.forces_by_id(), inner.pe);
        // Ranks by id (ids ascend with the build order: layer, then site).
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| ids[i]);
        let rank_of: std::collections::HashMap<i64, usize> = order
            .iter()
            .enumerate()
            .map(|(r, &i)| (ids[i], r))
            .collect();
        let ghost_ids: Vec<i64> = order
            .iter()
            .filter(|&&i| group[i] == Group::Ghost)
            .map(|&i| ids[i])
            .collect();
        let ghost_slot: std::collections::HashMap<i64, usize> = ghost_ids
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, k))
            .collect();
        let real_ids: Vec<i64> = order
            .iter()
            .filter(|&&i| group[i] != Group::Ghost)
            .map(|&i| ids[i])
            .collect();
        let real_pos: std::collections::HashMap<i64, usize> = real_ids
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, k))
            .collect();
        let real_rank: Vec<usize> = real_ids.iter().map(|id| rank_of[id]).collect();
        let x0r: Vec<f64> = order
            .iter()
            .filter(|&&i| group[i] != Group::Ghost)
            .flat_map(|&i| [x0[3 * i], x0[3 * i + 1], x0[3 * i + 2]])
            .collect();
        let (mut boundary, mut b_rank, mut b_sites, mut g_slot, mut g_sites) =
            (vec![], vec![], vec![], vec![], vec![]);
        if !alone && slab.is_patch() {
            // The patch: boundary atoms and ghosts in ascending id (bridge::thk::PatchThk takes any order).
            for &i in &order {
                match group[i] {
                    Group::Boundary => {
                        boundary.push(real_pos[&ids[i]] as u32);
                        b_rank.push(rank_of[&ids[i]]);
                        b_sites.extend_from_slice(&x0[3 * i..3 * i + 3]);
                    }
                    Group::Ghost => {
                        g_slot.push(ghost_slot[&ids[i]]);
                        g_sites.extend_from_slice(&x0[3 * i..3 * i + 3]);
                    }
                    Group::Real => {}
                }
            }
        } else if !alone {
            for side in 0..2 {
                for q in 0..slab.ghost_layers {
                    let lb = slab.face_layer(side, q, false);
                    for k in 0..sites {
                        let id = slab.atom_id(lb, k);
                        boundary.push(real_pos[&id] as u32);
                        b_rank.push(rank_of[&id]);
                        b_sites.extend_from_slice(&slab.site(lb, k));
                    }
                }
            }
            for side in 0..2 {
                for q in 0..slab.ghost_layers {
                    let lgh = slab.face_layer(side, q, true);
                    for k in 0..sites {
                        let id = slab.atom_id(lgh, k);
                        g_slot.push(ghost_slot[&id]);
                        g_sites.extend_from_slice(&slab.site(lgh, k));
                    }
                }
            }
        }
        let nr = real_ids.len();
        let b_ids: Vec<i64> = b_rank.iter().map(|&r| ids[order[r]]).collect();
        let g_ids: Vec<i64> = g_slot.iter().map(|&k| ghost_ids[k]).collect();
        let layout = Layout {
            dim: 3,
            a: slab.a,
            ids: real_ids,
            x0: x0r,
            masses: vec![slab.mass; nr],
            boundary,
            b_sites,
            g_sites: g_sites.clone(),
            period: vec![if slab.is_patch() { 0.0 } else { px }, 0.0, pz],
            linear_k: 0.0,
        };
        let mut engine = SlabEngine {
            md,
            inner,
            f_total: vec![],
            f_interior: vec![],
            f_inner_ref,
            pe_inner_ref,
            e_interior: 0.0,
            units: Units::Metal,
            mass: slab.mass,
            gx: vec![0.0; 3 * ghost_ids.len()],
            xb: vec![],
            b_rank,
            g_slot,
            g_sites,
            real_rank,
            upd: GhostUpdate::default(),
            pe_ref,
            pair: super::engine::AtomsPair::Eam {
                style: md_keys.potential.style.clone(),
                file: slab.file.clone(),
                element: md_keys.potential.element.clone(),
            },
            skin: md_keys.skin,
            alone,
            b_ids,
            g_ids,
        };
        engine.md.update_forces().map_err(e)?;
        engine
            .refresh_forces()
            .map_err(|x| err(format!("key `md`: {x}")))?;
        Ok((engine, layout))
    }

    /// Every atom as this engine starts (positions unwrapped, 3 per atom), for the LAMMPS-backed engine.
    pub fn atoms(&self) -> super::engine::EngineAtoms {
        let pos = self.md.positions_by_id();
        let u = self.md.displacements_by_id();
        let b = &self.md.simbox;
        super::engine::EngineAtoms {
            dim: 3,
            pair: self.pair.clone(),
            ids: self.md.ids(),
            groups: self.md.groups_by_id(),
            x0: pos.iter().zip(&u).map(|(p, u)| p - u).collect(),
            x: pos,
            v: self.md.velocities_by_id(),
            lo: b.lo,
            hi: b.hi,
            periodic: b.periodic,
            mass: self.mass,
            skin: self.skin,
            dt: self.md.dt,
            alone: self.alone,
            period: if b.periodic[0] { b.lengths()[0] } else { 0.0 },
            g_sites: self.g_sites.clone(),
            boundary_ids: self.b_ids.clone(),
            ghost_ids: self.g_ids.clone(),
        }
    }

    /// Unwrapped position of the atom of rank `r` (ascending id), Å.
    fn unwrapped(md: &Md, l: [f64; 3], r: usize, out: &mut [f64]) {
        let i = md.index_by_id()[r];
        for k in 0..3 {
            let mut p = md.sys.x[3 * i + k];
            if md.simbox.periodic[k] {
                p += md.sys.image[3 * i + k] as f64 * l[k];
            }
            out[k] = p;
        }
    }

    fn step(&mut self, s: usize, energy: bool, hook: &mut GhostHook) -> PResult<()> {
        let (b_rank, g_slot, g_sites) = (&self.b_rank, &self.g_slot, &self.g_sites);
        let (xb, gx, upd) = (&mut self.xb, &mut self.gx, &mut self.upd);
        xb.resize(3 * b_rank.len(), 0.0);
        let result = self.md.step_with(energy, |md| {
            let l = md.simbox.lengths();
            for (k, &r) in b_rank.iter().enumerate() {
                Self::unwrapped(md, l, r, &mut xb[3 * k..3 * k + 3]);
            }
            hook(s, xb, upd).map_err(atomistic::AtomisticError::Unsupported)?;
            if !upd.set {
                return Ok(());
            }
            for (k, &slot) in g_slot.iter().enumerate() {
                for c in 0..3 {
                    let j = 3 * k + c;
                    let f = if upd.has_fine { upd.fine[j] } else { 0.0 };
                    gx[3 * slot + c] = g_sites[j] + upd.coarse[j] + f;
                }
            }
            md.set_ghost_positions(gx, None)
        });
        result.map_err(|e| e.to_string().into())
    }

    /// Total and interior forces on the real atoms, ascending id, into `f_total` and `f_interior`. The
    /// interior force of a many-body potential: the force on the real atoms with the ghosts removed (the
    /// real atoms alone, same positions, same box) minus its value at the reference sites — the cut
    /// crystal's surface forces, which the ghosts balance in the perfect lattice; so it vanishes in the
    /// undeformed crystal, as the Cauchy–Born plate's stress does (for the nearest-neighbour LJ hexagon at
    /// its minimum the reference value is 0 and the definition is the hex engine's).
    fn refresh_forces(&mut self) -> PResult<()> {
        let f_all = self.md.forces_by_id();
        self.f_total = self
            .real_rank
            .iter()
            .flat_map(|&r| [f_all[3 * r], f_all[3 * r + 1], f_all[3 * r + 2]])
            .collect();
        let by_id: Vec<usize> = self.inner.index_by_id().to_vec();
        let main = self.md.index_by_id();
        for (k, &r) in self.real_rank.iter().enumerate() {
            let (i, j) = (main[r], by_id[k]);
            for c in 0..3 {
                self.inner.sys.x[3 * j + c] = self.md.sys.x[3 * i + c];
                self.inner.sys.image[3 * j + c] = self.md.sys.image[3 * i + c];
            }
        }
        self.inner
            .update_forces()
            .map_err(|e| format!("interior forces: {e}"))?;
        self.f_interior = self.inner.forces_by_id();
        for (f, r) in self.f_interior.iter_mut().zip(&self.f_inner_ref) {
            *f -= r;
        }
        let u = self.inner.displacements_by_id();
        let work: f64 = u.iter().zip(&self.f_inner_ref).map(|(u, f)| u * f).sum();
        self.e_interior = self.inner.pe - self.pe_inner_ref + work;
        Ok(())
    }
}

/// What a slab snapshot holds besides the two engines' states.
#[derive(serde::Serialize, serde::Deserialize)]
struct SlabState {
    md: atomistic::MdState,
    inner: atomistic::MdState,
    f_total: Vec<f64>,
    f_interior: Vec<f64>,
    e_interior: f64,
}

impl MdEngine for SlabEngine {
    fn keeps_snapshots(&self) -> bool {
        true
    }
    fn save(&self) -> PResult<Vec<u8>> {
        let s = SlabState {
            md: self.md.state(),
            inner: self.inner.state(),
            f_total: self.f_total.clone(),
            f_interior: self.f_interior.clone(),
            e_interior: self.e_interior,
        };
        schemas::to_bytes(&s).map_err(|e| e.into())
    }
    fn restore(&mut self, state: &[u8]) -> PResult<()> {
        let s: SlabState = schemas::from_bytes(state)
            .map_err(|e| format!("snapshot: the slab's state is malformed: {e}"))?;
        crate::roles::put("slab f_total", &mut self.f_total, &s.f_total)?;
        crate::roles::put("slab f_interior", &mut self.f_interior, &s.f_interior)?;
        self.md
            .restore(s.md)
            .map_err(|e| format!("snapshot: {e}"))?;
        self.inner
            .restore(s.inner)
            .map_err(|e| format!("snapshot: {e}"))?;
        self.e_interior = s.e_interior;
        Ok(())
    }
    fn dt(&self) -> f64 {
        self.md.dt
    }
    fn steps(&mut self, n: usize, hook: &mut GhostHook) -> PResult<()> {
        for s in 1..=n {
            self.step(s, s == n, hook)?;
        }
        self.refresh_forces()
    }
    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        let (u_all, v_all) = (self.md.displacements_by_id(), self.md.velocities_by_id());
        let pick = |a: &[f64]| -> Vec<f64> {
            self.real_rank
                .iter()
                .flat_map(|&r| [a[3 * r], a[3 * r + 1], a[3 * r + 2]])
                .collect()
        };
        (pick(&u_all), pick(&v_all))
    }
    fn set_velocities(&mut self, v: &[f64]) -> PResult<()> {
        let by_id = self.md.index_by_id().to_vec();
        for (k, &r) in self.real_rank.iter().enumerate() {
            let i = by_id[r];
            self.md.sys.v[3 * i..3 * i + 3].copy_from_slice(&v[3 * k..3 * k + 3]);
        }
        Ok(())
    }
    fn snapshot(&self) -> Snapshot {
        let (u, v) = self.state();
        let (total, f_interior) = (&self.f_total, self.f_interior.clone());
        let (conv_a, conv_e) = (self.units.force_to_accel(), self.units.mvv_to_energy());
        let accel_max = total
            .chunks_exact(3)
            .map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() / self.mass * conv_a)
            .fold(0.0, f64::max);
        let kinetic = 0.5
            * self.mass
            * conv_e
            * v.chunks_exact(3)
                .map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                .sum::<f64>();
        Snapshot {
            u,
            v,
            f_interior,
            accel_max,
            energy: MdEnergy {
                kinetic,
                potential_interior: self.e_interior,
                potential_boundary: self.md.pe - self.pe_ref - self.e_interior,
            },
        }
    }
    fn energy_per_atom(&self) -> Option<AtomEnergies> {
        let e = self.md.energy_per_atom();
        let by_id = self.md.index_by_id();
        let pe: Vec<f64> = self.real_rank.iter().map(|&r| e[by_id[r]]).collect();
        let mut real = vec![false; by_id.len()];
        for &r in &self.real_rank {
            real[r] = true;
        }
        let ghosts = (0..by_id.len())
            .filter(|&r| !real[r])
            .map(|r| e[by_id[r]])
            .sum();
        Some(AtomEnergies {
            pe,
            ghosts,
            reference: self.pe_ref,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn fe_scene(sets: &[&str]) -> Option<Scene> {
        if !Path::new("/usr/share/lammps/potentials/Fe_mm.eam.fs").is_file()
            && std::env::var("LAMMPS_POTENTIALS").is_err()
        {
            assert!(
                std::env::var("ATP_CI").is_err(),
                "ATP_CI is set and Fe_mm.eam.fs is missing (apt install lammps-data)"
            );
            eprintln!("skipping: Fe_mm.eam.fs is missing (apt install lammps-data)");
            return None;
        }
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Some(crate::scene::load(&root.join("scenes/fe-strip.toml"), &sets).expect("scene"))
    }

    /// The ghosts complete the bulk: at the reference every real atom's total force vanishes (the
    /// ghost layers R cover the potential's whole reach), and the interior force is exactly 0.
    #[test]
    fn at_the_reference_the_ghosts_complete_the_bulk() {
        let Some(s) = fe_scene(&["packet.amplitude=0.0"]) else {
            return;
        };
        let (e, layout) = SlabEngine::new(&s).expect("engine");
        let f = e.f_total.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let fi = e.f_interior.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let surface = e.f_inner_ref.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        println!(
            "{} real atoms, {} boundary atoms: max |f| {f:.2e} eV/Å, interior {fi:.2e}, the cut crystal's surface force {surface:.3} eV/Å",
            layout.ids.len(),
            layout.b_sites.len() / 3
        );
        assert!(f < 1e-9, "{f}");
        assert_eq!(fi, 0.0);
        // What the reference subtraction removes is not small: the test could fail without it.
        assert!(surface > 1e-3, "{surface}");
    }

    /// The closed patch: the ghost frame completes every real atom's EAM neighbourhood, corners
    /// included (total force at the reference ≈ 0), the interior force is 0 there, and the boundary atoms
    /// are exactly the atoms within R layers of a face.
    #[test]
    fn the_patch_frame_completes_the_bulk() {
        if fe_scene(&[]).is_none() {
            return;
        }
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let s = crate::scene::load(
            &root.join("scenes/fe-patch.toml"),
            &["packet.amplitude=0.0".to_string()],
        )
        .expect("scene");
        let slab = Slab::new(&s).expect("slab");
        let (e, layout) = SlabEngine::new(&s).expect("engine");
        let f = e.f_total.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let fi = e.f_interior.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let (nr, nb, ng) = (
            layout.ids.len(),
            layout.b_sites.len() / 3,
            layout.g_sites.len() / 3,
        );
        println!("patch: {nr} atoms, {nb} boundary, {ng} ghosts: max |f| {f:.2e} eV/Å, interior {fi:.2e}");
        assert!(f < 1e-9, "{f}");
        assert_eq!(fi, 0.0);
        let (w, rows, r) = (slab.columns, slab.layers, slab.ghost_layers);
        let nz = slab.cells[1];
        assert_eq!(nr, w * rows * nz);
        // Boundary: the patch minus its interior of (2w − 2R) × (rows − 2R) layers.
        assert_eq!(nb, nr - (2 * w - 2 * r) * (rows - 2 * r) * nz / 2);
        // Ghosts: the frame of R layers around, corners included.
        assert_eq!(
            ng,
            ((2 * w + 2 * r) * (rows + 2 * r) - 2 * w * rows) * nz / 2
        );
    }

    /// The interior force is −∂/∂u of the interior energy (the real atoms alone from the reference, the
    /// surface forces' work removed): central differences along a seeded random direction, after the
    /// packet (amplitude ×20) has moved the atoms for 20 MD steps with held ghosts.
    #[test]
    fn interior_force_is_minus_the_gradient_of_the_interior_energy() {
        let Some(s) = fe_scene(&["packet.amplitude=0.02"]) else {
            return;
        };
        let (mut e, _) = SlabEngine::new(&s).expect("engine");
        let mut held = |_s: usize, _x: &[f64], g: &mut GhostUpdate| -> Result<(), String> {
            g.set = false;
            Ok(())
        };
        for _ in 0..4 {
            e.steps(5, &mut held).expect("steps");
        }
        let f = e.f_interior.clone();
        let n = f.len();
        // xorshift direction, unit length.
        let mut r = 0x9E37_79B9_7F4A_7C15_u64;
        let mut dir: Vec<f64> = (0..n)
            .map(|_| {
                r ^= r << 13;
                r ^= r >> 7;
                r ^= r << 17;
                (r >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt();
        dir.iter_mut().for_each(|x| *x /= norm);
        let x0: Vec<f64> = e.inner.sys.x.clone();
        let by_id = e.inner.index_by_id().to_vec();
        let mut energy = |h: f64| -> f64 {
            for (k, &j) in by_id.iter().enumerate() {
                for c in 0..3 {
                    e.inner.sys.x[3 * j + c] = x0[3 * j + c] + h * dir[3 * k + c];
                }
            }
            e.inner.update_forces().expect("forces");
            let u = e.inner.displacements_by_id();
            let work: f64 = u.iter().zip(&e.f_inner_ref).map(|(u, f)| u * f).sum();
            e.inner.pe - e.pe_inner_ref + work
        };
        let h = 2e-3;
        let fd = -(-energy(2.0 * h) + 8.0 * energy(h) - 8.0 * energy(-h) + energy(-2.0 * h))
            / (12.0 * h);
        let analytic: f64 = f.iter().zip(&dir).map(|(f, d)| f * d).sum();
        let scale = f.iter().map(|x| x * x).sum::<f64>().sqrt();
        println!(
            "directional interior force: analytic {analytic:.6e} eV/Å, central differences {fd:.6e} (|f| = {scale:.3e})"
        );
        assert!(scale > 1e-3, "the packet moved nothing: {scale}");
        assert!(
            (fd - analytic).abs() <= 1e-5 * scale,
            "{fd} vs {analytic} (|f| {scale})"
        );
    }
}
