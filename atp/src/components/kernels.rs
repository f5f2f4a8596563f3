//! The boundary of Ω_md: THK kernels of every family the scene can ask for, the histories the bridge
//! keeps and the near field it sends the md role.
//!
//! * chain: the exact closed form or the numeric impulse response of the eliminated half-chain, one
//!   history per boundary atom;
//! * hex strip: static-split kernels per interface through the on-disk cache, one row history per side
//!   (real space for J kept offsets, per Fourier mode for all);
//! * hex patch: one dense displacement-form kernel over every ghost and boundary dof, assembled from the
//!   strip kernels edge by edge ([`patch_kernel`]), with a sparse history.

use super::region::{Hex, Region};
use crate::scene::{positive_key, Neighbours, Scene, SceneError};
use bridge::thk::{
    HalfLattice, KernelForm, KernelKind, KernelSpec, LayeredLattice, LayeredThk, PatchThk, RowThk,
    Side, SparseThkHistory, Taper, ThkHistory, ThkKernel, ThkKernel2d, ThkLayeredKernel,
};
use bridge::BridgeError;
use schemas::SetupMd;

fn err(s: impl Into<String>) -> SceneError {
    SceneError(s.into())
}

/// The chain's kernel (for `boundary.type = "thk"`): exact or numeric, velocity or displacement form.
pub fn chain_kernel(s: &Scene) -> Result<ThkKernel, SceneError> {
    let b = &s.boundary;
    let k = super::engine::chain_linear_k(s)?;
    let m = s.md().lattice.mass;
    let dt = s.md_dt();
    let t_c = s.t_c();
    let form = match b.form.as_str() {
        "displacement" => KernelForm::Displacement,
        _ => KernelForm::Velocity,
    };
    let kernel = match b.kernel.as_str() {
        // For anharmonic potentials both kernels are those of the linearised chain (k = φ''(a)).
        "auto" | "exact" => ThkKernel::exact_chain((k / m).sqrt(), dt, t_c, form),
        "numeric" => ThkKernel::numeric(&HalfLattice::chain(m, k), dt, t_c, form),
        other => {
            return Err(err(format!(
            "key `boundary.kernel` = {other:?}: the chain takes \"auto\", \"exact\" or \"numeric\""
        )))
        }
    }
    .map_err(|e| err(format!("key `boundary`: {e}")))?;
    kernel
        .validate()
        .map_err(|e| err(format!("keys `boundary.form`/`boundary.t_c` = {t_c}: {e}")))?;
    Ok(kernel)
}

/// `boundary.neighbours`: J, or `None` for all.
pub fn neighbours(s: &Scene) -> Result<Option<usize>, SceneError> {
    match &s.boundary.neighbours {
        Neighbours::Count(j) => Ok(Some(*j)),
        Neighbours::Word(w) if w == "all" => Ok(None),
        Neighbours::Word(w) => Err(err(format!(
            "key `boundary.neighbours` = {w:?}: expected an integer or \"all\""
        ))),
    }
}

/// `boundary.neighbours` of a closed metal patch: J cells kept along each face, an integer.
pub fn patch_neighbours(s: &Scene) -> Result<usize, SceneError> {
    neighbours(s)?.ok_or_else(|| {
        err("key `boundary.neighbours` = \"all\": a closed metal patch keeps J cells along each face (an integer)")
    })
}

/// `boundary.taper`.
pub fn taper(s: &Scene) -> Result<Taper, SceneError> {
    match s.boundary.taper.as_str() {
        "abrupt" => Ok(Taper::Abrupt),
        "bartlett" => Ok(Taper::Bartlett),
        "parzen" => Ok(Taper::Parzen),
        t => Err(err(format!(
            "key `boundary.taper` = {t:?}: expected \"abrupt\", \"bartlett\" or \"parzen\""
        ))),
    }
}

/// The hex kernel request of the scene, checked: one line naming the key on error.
pub fn hex_spec(s: &Scene) -> Result<KernelSpec, SceneError> {
    let dt = s.md_dt();
    let t_c = positive_key("boundary.t_c", s.t_c())?;
    let kind = match s.boundary.kernel.as_str() {
        "auto" | "static_split" => KernelKind::StaticSplit,
        "velocity" => KernelKind::Plain(KernelForm::Velocity),
        "displacement" => KernelKind::Plain(KernelForm::Displacement),
        k => {
            return Err(err(format!(
                "key `boundary.kernel` = {k:?}: the hex lattice takes \"auto\", \"static_split\", \"velocity\" or \"displacement\""
            )))
        }
    };
    let taper = taper(s)?;
    if taper != Taper::Abrupt && kind != KernelKind::StaticSplit {
        return Err(err(format!(
            "keys `boundary.taper` = {:?} / `boundary.kernel` = {:?}: a taper needs the static_split kernel",
            s.boundary.taper, s.boundary.kernel
        )));
    }
    Ok(KernelSpec {
        lattice: Hex::new(s).lattice(),
        dt,
        t_c,
        neighbours: neighbours(s)?,
        kind,
        taper,
        sides: vec![Side::Bottom, Side::Top],
        probe_steps: s.boundary.probe_steps,
    })
}

/// The two strip kernels of the scene through the disk cache (a corrupt or foreign file is reported on
/// stderr and recomputed).
pub fn hex_kernels(s: &Scene) -> Result<(ThkKernel2d, ThkKernel2d), String> {
    let spec = hex_spec(s).map_err(|e| e.0)?;
    let dir = &s.boundary.cache_dir;
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("key `boundary.cache_dir` = {}: {e}", dir.display()))?;
    let one = |side: Side| -> Result<ThkKernel2d, String> {
        if spec.kind != KernelKind::StaticSplit {
            return Err(format!(
                "key `boundary.kernel` = {:?}: the coupled run uses \"static_split\" (the plain forms are unstable when truncated in 2D; `atp kernel` reports them)",
                s.boundary.kernel
            ));
        }
        let got = spec.cached(side, dir).map_err(|e| e.to_string())?;
        if !matches!(got.status, bridge::thk::CacheStatus::Hit) {
            eprintln!("atp bridge: {got}");
        }
        Ok(got.kernel)
    };
    Ok((one(Side::Bottom)?, one(Side::Top)?))
}

/// What the bridge prepares before the setup messages arrive: the chain's kernel, built once (its errors
/// are the scene's), or the hex kernel request checked (the kernels themselves need the setups).
pub fn prepare(s: &Scene, region: &Region) -> Result<Option<ThkKernel>, SceneError> {
    if s.boundary.kind != "thk" {
        return Ok(None);
    }
    match region {
        Region::Chain => chain_kernel(s).map(Some),
        Region::Slab(_) => slab_options(s).map(|_| None),
        _ => hex_spec(s).map(|_| None),
    }
}

/// The slab's kernel options, checked: (kept in-layer offsets [J, J] or all, taper).
pub fn slab_options(s: &Scene) -> Result<(Option<[usize; 2]>, Taper), SceneError> {
    positive_key("boundary.t_c", s.t_c())?;
    if !["auto", "static_split"].contains(&s.boundary.kernel.as_str()) {
        return Err(err(format!(
            "key `boundary.kernel` = {:?}: the bcc/fcc slab takes \"auto\" or \"static_split\"",
            s.boundary.kernel
        )));
    }
    Ok((neighbours(s)?.map(|j| [j, j]), taper(s)?))
}

/// The layered half-lattice of a slab face from its FD force constants (kernels and baths alike).
fn slab_lattice(fc: &atomistic::LayeredForceConstants) -> Result<LayeredLattice, String> {
    LayeredLattice::from_blocks(fc.inertia, fc.components, fc.cells, fc.basis, &fc.blocks)
        .map_err(|e| format!("slab half-lattice: {e}"))
}

/// The slab's two kernels (bottom, top) from the potential's FD force constants
/// ([`super::slab::Slab::force_constants`]; the bottom face sees the reversed constants), static-split,
/// through the disk cache in `boundary.cache_dir`, then truncated to the kept offsets and tapered.
pub fn slab_kernels(
    s: &Scene,
    slab: &super::slab::Slab,
) -> Result<(ThkLayeredKernel, ThkLayeredKernel), String> {
    let fc = slab.force_constants().map_err(|e| e.0)?;
    Ok((slab_kernel(s, &fc.reversed())?, slab_kernel(s, fc)?))
}

/// The bottom face's kernel of [`slab_kernels`] alone (a closed patch rotates it onto all four faces).
pub fn slab_bottom_kernel(s: &Scene, slab: &super::slab::Slab) -> Result<ThkLayeredKernel, String> {
    slab_kernel(s, &slab.force_constants().map_err(|e| e.0)?.reversed())
}

/// One face's kernel of the force constants `fc` (the top face's; reversed, the bottom's).
fn slab_kernel(
    s: &Scene,
    fc: &atomistic::LayeredForceConstants,
) -> Result<ThkLayeredKernel, String> {
    let (offsets, tap) = slab_options(s).map_err(|e| e.0)?;
    let dir = &s.boundary.cache_dir;
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("key `boundary.cache_dir` = {}: {e}", dir.display()))?;
    let lat = slab_lattice(fc)?;
    let (k, status, path) = ThkLayeredKernel::cached(dir, &lat, s.md_dt(), s.t_c())
        .map_err(|e| format!("slab kernel: {e}"))?;
    if !matches!(status, bridge::thk::CacheStatus::Hit) {
        eprintln!("atp: slab kernel {status:?}: {}", path.display());
    }
    let k = match offsets {
        Some(o) => k
            .truncated(None, Some(o))
            .map_err(|e| format!("key `boundary.neighbours`: {e}"))?,
        None => k,
    };
    Ok(k.tapered(tap))
}

/// The kernels of a coupled run.
pub enum Kernels {
    /// The chain: one kernel for each boundary atom.
    Chain(ThkKernel),
    /// Strip: bottom and top interfaces, periodic rows.
    Strip(ThkKernel2d, ThkKernel2d),
    /// Patch: one dense displacement-form kernel over every ghost and boundary dof.
    Patch(ThkKernel),
    /// The metal slab: bottom and top faces, layered kernels per Fourier mode.
    Slab(ThkLayeredKernel, ThkLayeredKernel),
    /// The closed metal patch: its four faces ([`bridge::thk::PatchThk`], the bridge's whole kernel).
    MetalPatch(Box<PatchThk>),
}

/// A THK history and the ghost and boundary dofs it maps.
pub struct Block {
    hist: BlockHist,
    /// Ghost dofs.
    pub ghosts: std::ops::Range<usize>,
    /// Boundary dofs.
    pub boundary: std::ops::Range<usize>,
}

enum BlockHist {
    Chain(ThkHistory),
    Row(RowThk),
    /// The patch: only the (ghost, boundary) pairs of each ghost's own edge are non-zero.
    Sparse(SparseThkHistory),
    /// A slab face.
    Layered(LayeredThk),
    /// The closed metal patch, all four faces.
    MetalPatch(Box<PatchThk>),
}

impl Block {
    /// History terms of the coming particle step, flat [s][ghost dof].
    pub fn terms(&mut self, n_sub: usize) -> Result<Vec<f64>, BridgeError> {
        let gk = self.ghosts.len();
        Ok(match &mut self.hist {
            BlockHist::Chain(h) => h.history_terms(n_sub),
            BlockHist::Row(h) => {
                let mut t = vec![0.0; n_sub * gk];
                h.history_terms_into(n_sub, &mut t)?;
                t
            }
            BlockHist::Sparse(h) => {
                let mut t = vec![0.0; n_sub * gk];
                h.history_terms_into(n_sub, &mut t)?;
                t
            }
            BlockHist::Layered(h) => {
                let mut t = vec![0.0; n_sub * gk];
                h.history_terms_into(n_sub, &mut t)?;
                t
            }
            BlockHist::MetalPatch(h) => {
                let mut t = vec![0.0; n_sub * gk];
                h.history_terms_into(n_sub, &mut t)?;
                t
            }
        })
    }

    /// The history's dynamic state (a snapshot).
    pub fn history_state(&self) -> bridge::thk::HistoryState {
        match &self.hist {
            BlockHist::Chain(h) => h.history_state(),
            BlockHist::Row(h) => h.history_state(),
            BlockHist::Sparse(h) => h.history_state(),
            BlockHist::Layered(h) => h.history_state(),
            BlockHist::MetalPatch(h) => h.history_state(),
        }
    }

    /// Continues from [`Block::history_state`] of the same kernel.
    pub fn restore_history(&mut self, s: &bridge::thk::HistoryState) -> Result<(), BridgeError> {
        match &mut self.hist {
            BlockHist::Chain(h) => h.restore_history(s),
            BlockHist::Row(h) => h.restore_history(s),
            BlockHist::Sparse(h) => h.restore_history(s),
            BlockHist::Layered(h) => h.restore_history(s),
            BlockHist::MetalPatch(h) => h.restore_history(s),
        }
    }

    /// Pushes the boundary fine displacements of one particle step, flat [s][boundary dof].
    pub fn push(&mut self, fine: &[f64]) -> Result<(), BridgeError> {
        match &mut self.hist {
            BlockHist::Chain(h) => h.push(fine),
            BlockHist::Row(h) => {
                for row in fine.chunks_exact(self.boundary.len()) {
                    h.push(row)?;
                }
                Ok(())
            }
            BlockHist::Sparse(h) => h.push(fine),
            BlockHist::Layered(h) => {
                for row in fine.chunks_exact(self.boundary.len()) {
                    h.push(row)?;
                }
                Ok(())
            }
            BlockHist::MetalPatch(h) => {
                for row in fine.chunks_exact(self.boundary.len()) {
                    h.push(row)?;
                }
                Ok(())
            }
        }
    }
}

impl Kernels {
    /// The kernels of a coupled scene (`None` unless `boundary.type = "thk"`); `chain` is the chain's
    /// kernel from [`prepare`].
    pub fn build(
        s: &Scene,
        region: &Region,
        sm: &SetupMd,
        chain: Option<ThkKernel>,
    ) -> Result<Option<Kernels>, String> {
        if s.boundary.kind != "thk" {
            return Ok(None);
        }
        Ok(Some(match region {
            Region::Chain => Kernels::Chain(match chain {
                Some(k) => k,
                None => chain_kernel(s).map_err(|e| e.0)?,
            }),
            Region::Strip(_) => {
                let (kb, kt) = hex_kernels(s)?;
                Kernels::Strip(kb, kt)
            }
            Region::Patch(h) => {
                let (kb, kt) = hex_kernels(s)?;
                Kernels::Patch(patch_kernel(h, &kb, &kt, sm)?)
            }
            Region::Slab(slab) if slab.is_patch() => {
                let b_sites: Vec<f64> = sm
                    .boundary
                    .iter()
                    .flat_map(|&b| sm.x0[3 * b as usize..3 * b as usize + 3].to_vec())
                    .collect();
                Kernels::MetalPatch(Box::new(metal_patch_thk(s, slab, &b_sites, &sm.ghost_x0)?))
            }
            Region::Slab(slab) => {
                let (kb, kt) = slab_kernels(s, slab)?;
                let n = 2 * kb.n_dofs();
                if sm.ghost_x0.len() != n || 3 * sm.boundary.len() != n {
                    return Err(format!(
                        "setup/md: {} ghost and {} boundary dofs, the slab's kernels map {n}",
                        sm.ghost_x0.len(),
                        3 * sm.boundary.len()
                    ));
                }
                Kernels::Slab(kb, kt)
            }
        }))
    }

    /// The near field for `setup/bridge` (empty without kernels).
    pub fn near_field(
        k: Option<&Kernels>,
        region: &Region,
        n_sub: usize,
    ) -> Result<schemas::NearField, bus::ParticipantError> {
        let e = crate::roles::berr;
        Ok(match k {
            Some(Kernels::Chain(k)) => {
                let h = ThkHistory::new(k, &[0.0]).map_err(e)?;
                schemas::NearField {
                    form: match k.form {
                        KernelForm::Velocity => schemas::KernelForm::Velocity,
                        KernelForm::Displacement => schemas::KernelForm::Displacement,
                    },
                    n_ghost: 1,
                    n_boundary: 1,
                    coeffs: h.near_field(n_sub).coeffs,
                }
            }
            Some(Kernels::Strip(kb, kt)) => {
                let n = 2 * kb.atoms_per_row;
                let mut coeffs = vec![];
                for k in [kb, kt] {
                    let h = ThkHistory::new(&k.to_dense(), &vec![0.0; n]).map_err(e)?;
                    coeffs.extend_from_slice(&h.near_field(n_sub).coeffs);
                }
                schemas::NearField {
                    form: schemas::KernelForm::Displacement,
                    n_ghost: n as u32,
                    n_boundary: n as u32,
                    coeffs,
                }
            }
            Some(Kernels::Slab(kb, kt)) => {
                let mut coeffs = vec![];
                for k in [kb, kt] {
                    coeffs.extend_from_slice(&k.near_field(n_sub).coeffs);
                }
                schemas::NearField {
                    form: schemas::KernelForm::Displacement,
                    n_ghost: kb.n_dofs() as u32,
                    n_boundary: kb.n_dofs() as u32,
                    coeffs,
                }
            }
            // The md role builds the patch's near field itself from the same scene and kernel cache
            // (`metal_patch_near_field`): a dense one would be n_sub × (3·ghosts) × (3·boundary atoms).
            Some(Kernels::MetalPatch(_)) => schemas::NearField {
                form: schemas::KernelForm::Displacement,
                n_ghost: 0,
                n_boundary: 0,
                coeffs: vec![],
            },
            Some(Kernels::Patch(k)) => {
                let h = ThkHistory::new(k, &vec![0.0; k.n_boundary]).map_err(e)?;
                schemas::NearField {
                    form: schemas::KernelForm::Displacement,
                    n_ghost: k.n_ghost as u32,
                    n_boundary: k.n_boundary as u32,
                    coeffs: h.near_field(n_sub).coeffs,
                }
            }
            None => schemas::NearField {
                form: match region {
                    Region::Chain => schemas::KernelForm::Velocity,
                    _ => schemas::KernelForm::Displacement,
                },
                n_ghost: 0,
                n_boundary: 0,
                coeffs: vec![],
            },
        })
    }

    /// The histories, started from the boundary atoms' fine displacements at t_0 (`fine0`, all boundary
    /// dofs); `ngd` ghost dofs.
    pub fn histories(&self, fine0: &[f64], ngd: usize) -> Result<Vec<Block>, BridgeError> {
        let nb = fine0.len();
        Ok(match self {
            Kernels::Chain(k) => fine0
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    Ok(Block {
                        hist: BlockHist::Chain(ThkHistory::new(k, &[*f])?),
                        ghosts: i..i + 1,
                        boundary: i..i + 1,
                    })
                })
                .collect::<Result<_, BridgeError>>()?,
            Kernels::Strip(kb, kt) => {
                let half = nb / 2;
                let mut v = vec![];
                for (side, k) in [kb, kt].into_iter().enumerate() {
                    let r = side * half..(side + 1) * half;
                    let mut h = RowThk::new(k)?;
                    h.push(&fine0[r.clone()])?;
                    v.push(Block {
                        hist: BlockHist::Row(h),
                        ghosts: side * half..(side + 1) * half,
                        boundary: r,
                    });
                }
                v
            }
            Kernels::Patch(k) => vec![Block {
                hist: BlockHist::Sparse(SparseThkHistory::new(k, fine0)?),
                ghosts: 0..ngd,
                boundary: 0..nb,
            }],
            Kernels::MetalPatch(k) => {
                let mut h = k.clone();
                h.push(fine0)?;
                vec![Block {
                    hist: BlockHist::MetalPatch(h),
                    ghosts: 0..ngd,
                    boundary: 0..nb,
                }]
            }
            Kernels::Slab(kb, kt) => {
                let half = nb / 2;
                let mut v = vec![];
                for (side, k) in [kb, kt].into_iter().enumerate() {
                    let r = side * half..(side + 1) * half;
                    let mut h = LayeredThk::new(k)?;
                    h.push(&fine0[r.clone()])?;
                    v.push(Block {
                        hist: BlockHist::Layered(h),
                        ghosts: side * half..(side + 1) * half,
                        boundary: r,
                    });
                }
                v
            }
        })
    }
}

/// The phonon baths of the finite-temperature boundary (`boundary.random_force`), one per history block
/// (`None` where there is none): a hex strip with THK kernels at `md.temperature` T0 > 0 gets one per
/// interface, from the same half-lattice as its kernel, at k_B·T0, with the kernel's t_c, seeded from
/// `md.seed` per side. Patches and the chain have none yet.
pub fn baths(
    s: &Scene,
    region: &Region,
    kernels: Option<&Kernels>,
) -> Result<Vec<Option<bridge::thk::PhononBath>>, String> {
    use bridge::thk::{stream_seed, BathConfig, PhononBath};
    let md = s.md();
    if let (Region::Slab(slab), Some(Kernels::Slab(kb, kt))) = (region, kernels) {
        if !s.boundary.random_force || md.temperature <= 0.0 {
            return Ok(vec![None, None]);
        }
        // The same half-lattices as the kernels: the FD force constants, reversed for the bottom face.
        let fc = slab.force_constants().map_err(|e| e.0)?;
        let reversed = fc.reversed();
        let kt_energy = super::kb(s) * md.temperature;
        // The two faces' reservoirs (a banded Cholesky each, seconds) are built side by side; each
        // depends only on its own lattice and seed, so the bytes do not depend on the order.
        let build = |k: usize, fc: &atomistic::LayeredForceConstants, kernel: &ThkLayeredKernel| {
            let lat = slab_lattice(fc)?;
            let cfg = BathConfig::new(
                kt_energy,
                s.md_dt(),
                kernel.t_c(),
                stream_seed(md.seed, k as u64),
            );
            PhononBath::new(&lat.half, &cfg)
                .map(Some)
                .map_err(|e| format!("boundary.random_force (slab face {k}): {e}"))
        };
        let (bottom, top) = std::thread::scope(|sc| {
            let b = sc.spawn(|| build(0, &reversed, kb));
            let t = build(1, fc, kt);
            (b.join(), t)
        });
        let bottom = bottom.map_err(|_| "boundary.random_force: the bath builder panicked")?;
        return Ok(vec![bottom?, top?]);
    }
    let (Region::Strip(h), Some(Kernels::Strip(kb, kt))) = (region, kernels) else {
        return Ok(vec![]);
    };
    if !s.boundary.random_force || md.temperature <= 0.0 {
        return Ok(vec![None, None]);
    }
    let kt_energy = super::kb(s) * md.temperature;
    [(Side::Bottom, kb), (Side::Top, kt)]
        .into_iter()
        .enumerate()
        .map(|(k, (side, kernel))| {
            let lat = h.lattice().half_lattice(side).map_err(|e| e.to_string())?;
            let cfg = BathConfig::new(
                kt_energy,
                s.md_dt(),
                kernel.t_c(),
                stream_seed(md.seed, k as u64),
            );
            PhononBath::new(&lat, &cfg)
                .map(Some)
                .map_err(|e| format!("boundary.random_force ({side:?} interface): {e}"))
        })
        .collect()
}

/// The closed metal patch's THK (`bridge::thk::PatchThk`) over its boundary atoms and ghosts (reference
/// sites, flat [x, y, z], in setup/md's order): the bottom face's kernel of [`slab_kernels`] (cached,
/// tapered) on all four faces, `boundary.neighbours` = J cells along each face.
pub fn metal_patch_thk(
    s: &Scene,
    slab: &super::slab::Slab,
    boundary: &[f64],
    ghosts: &[f64],
) -> Result<PatchThk, String> {
    metal_patch(s, slab, boundary, ghosts, false)
}

/// The md side's near field of the metal patch: the first n_sub lags of the bridge's kernel (the same
/// scene, the same cache), as a [`PatchThk`] whose history the md role clears at every particle step.
pub fn metal_patch_near_field(
    s: &Scene,
    slab: &super::slab::Slab,
    boundary: &[f64],
    ghosts: &[f64],
) -> Result<PatchThk, String> {
    metal_patch(s, slab, boundary, ghosts, true)
}

fn metal_patch(
    s: &Scene,
    slab: &super::slab::Slab,
    boundary: &[f64],
    ghosts: &[f64],
    near: bool,
) -> Result<PatchThk, String> {
    let what = if near {
        "metal patch near field"
    } else {
        "metal patch THK"
    };
    let j = patch_neighbours(s).map_err(|e| e.0)?;
    let mut kb = slab_bottom_kernel(s, slab)?;
    if near {
        // Lags B_0..B_{n_sub−1} and the static map: E_k of the near field unchanged for k < n_sub.
        let n_sub = s.md().n_sub as usize;
        kb = kb
            .truncated(Some((n_sub.max(2) - 1) as f64 * kb.dt), None)
            .map_err(|e| format!("{what}: {e}"))?;
    }
    let sites =
        |x: &[f64]| -> Vec<[f64; 3]> { x.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect() };
    PatchThk::new(
        &kb,
        &slab.face_lattice(),
        j,
        &sites(boundary),
        &sites(ghosts),
    )
    .map_err(|e| format!("{what}: {e}"))
}

/// The closed patch's THK kernel (displacement form, all ghosts × all boundary atoms, ascending id as in
/// setup/md): each edge uses the strip's kernel of its orientation — bottom edge (ghost row −1) the bottom
/// kernel, top edge the top kernel, the left 60° edge (ghost column i = −1) the top kernel and the right
/// edge (i = S) the bottom kernel, rotated by −60° (the lattice maps to itself; sheared labels
/// (i, r) → (i + r, −i)). Offsets that run past an edge's end are lumped onto its end atom, so every
/// ghost's static gain stays I. Corner ghosts (S, −1) and (−1, rows) belong to the bottom and top edges.
pub fn patch_kernel(
    s: &Hex,
    kb: &ThkKernel2d,
    kt: &ThkKernel2d,
    sm: &SetupMd,
) -> Result<ThkKernel, String> {
    let label = |x: &[f64]| {
        let [i, r] = s.sheared([x[0], x[1]]);
        (i.round() as i64, r.round() as i64)
    };
    let ghosts: Vec<(i64, i64)> = sm.ghost_x0.chunks_exact(2).map(label).collect();
    let boundary: Vec<(i64, i64)> = sm
        .boundary
        .iter()
        .map(|&b| label(&sm.x0[2 * b as usize..2 * b as usize + 2]))
        .collect();
    let index: std::collections::BTreeMap<(i64, i64), usize> =
        boundary.iter().enumerate().map(|(k, &p)| (p, k)).collect();
    let (c, rows) = (s.columns as i64, s.rows as i64);
    let (eb, et) = (kb.effective_displacement(), kt.effective_displacement());
    let lags = eb.len() / (4 * kb.n_offsets());
    if et.len() / (4 * kt.n_offsets()) != lags {
        return Err("patch kernel: the bottom and top kernels have different lags".into());
    }
    let (ng, nb) = (2 * ghosts.len(), 2 * boundary.len());
    let mut coeffs = vec![0.0; lags * ng * nb];
    // Q = R(−60°): u' = Q u; a block E in the rotated frame acts as Qᵀ E Q.
    let (c6, s6) = (0.5, 3f64.sqrt() / 2.0);
    let q = [c6, s6, -s6, c6];
    let rotate = |e: &[f64]| -> [f64; 4] {
        // Qᵀ E Q.
        let eq = [
            e[0] * q[0] + e[1] * q[2],
            e[0] * q[1] + e[1] * q[3],
            e[2] * q[0] + e[3] * q[2],
            e[2] * q[1] + e[3] * q[3],
        ];
        [
            q[0] * eq[0] + q[2] * eq[2],
            q[0] * eq[1] + q[2] * eq[3],
            q[1] * eq[0] + q[3] * eq[2],
            q[1] * eq[1] + q[3] * eq[3],
        ]
    };
    for (g, &(i, r)) in ghosts.iter().enumerate() {
        // (kernel, rotated, along-edge position of the ghost, edge length).
        let (k, e, rot, tg, len): (&ThkKernel2d, &[f64], bool, i64, i64) = if r == -1 {
            (kb, &eb, false, i, c)
        } else if r == rows {
            (kt, &et, false, i, c)
        } else if i == -1 {
            (kt, &et, true, r - 1, rows)
        } else if i == c {
            (kb, &eb, true, c + r, rows)
        } else {
            return Err(format!("patch kernel: ghost ({i}, {r}) is on no edge"));
        };
        let atom = |t: i64| -> (i64, i64) {
            let t = t.clamp(0, len - 1);
            if r == -1 {
                (t, 0)
            } else if r == rows {
                (t, rows - 1)
            } else if i == -1 {
                (0, t)
            } else {
                (c - 1, t)
            }
        };
        let no = k.n_offsets();
        for (oi, &j) in k.offsets.iter().enumerate() {
            // Boundary along-edge position: t_g − j (right edge: i'_b = S − 1 + r_b).
            let t = if r == -1 || r == rows || i == -1 {
                tg - j
            } else {
                tg - j - (c - 1)
            };
            let bk = *index
                .get(&atom(t))
                .ok_or_else(|| format!("patch kernel: no boundary atom at {:?}", atom(t)))?;
            for lag in 0..lags {
                let blk = &e[(lag * no + oi) * 4..(lag * no + oi) * 4 + 4];
                let b4 = if rot {
                    rotate(blk)
                } else {
                    [blk[0], blk[1], blk[2], blk[3]]
                };
                let base = lag * ng * nb;
                for a in 0..2 {
                    for d in 0..2 {
                        coeffs[base + (2 * g + a) * nb + 2 * bk + d] += b4[2 * a + d];
                    }
                }
            }
        }
    }
    let k = ThkKernel {
        form: KernelForm::Displacement,
        dt: kb.dt,
        coeffs,
        n_ghost: ng,
        n_boundary: nb,
        components: 2,
    };
    k.validate().map_err(|e| format!("patch kernel: {e}"))?;
    Ok(k)
}
