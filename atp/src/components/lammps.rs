//! The LAMMPS-backed MD engine (`md.engine = "lammps"`): the md role's seam ([`MdEngine`]) driving
//! LAMMPS through its C library ([`atomistic::lammps`], loaded at run time), same topics, same messages.
//!
//! The atoms start from exactly the state [`HexEngine`] builds (sites, packet, strain, seeded velocities,
//! groups, ids, box); LAMMPS tags are the atoms' ranks in ascending id (1..=N), type 1 = integrated
//! (real and boundary atoms, `fix nve`), type 2 = ghosts (never integrated).
//!
//! One particle step is one `run n_sub pre no post no`. Ghosts are prescribed from a `fix external …
//! pf/callback 1 1` callback: at post_force of MD step T the callback predicts the boundary atoms'
//! positions of step T+1 with fix nve's own arithmetic (final kick with f, next initial kick, drift:
//! `v += dtf/m·f` twice, `x += dt·v`, `dtf = ½·dt·ftm2v`), calls the md role's hook for sub-step T+1 and
//! writes the ghosts, which the pair compute of step T+1 then sees — the same order as
//! [`atomistic::Md::step_with`] (drift, hook, forces). Sub-step 1's ghosts are written before the run from
//! the state left by the previous one. `fexternal` is zeroed at every call (no external force).
//!
//! The interior (real–real) forces are the total forces minus the LJ pair forces from the ghosts, the
//! same definition and code as [`HexEngine`] ([`split_forces`]).

use super::engine::{split_forces, AtomsPair, EngineAtoms, HexEngine};
use crate::roles::md::{GhostHook, GhostUpdate, Layout, MdEngine, Snapshot};
use crate::roles::PResult;
use crate::scene::{Lattice, Scene, SceneError, UnitsKey};
use atomistic::lammps::{pack_image, unpack_image, Atoms, Lammps, LammpsError};
use atomistic::Group;
use schemas::MdEnergy;
use std::path::PathBuf;

/// What an atom is to the md role: an index into the real atoms (and the boundary atoms), or a ghost.
#[derive(Debug, Clone, Copy)]
enum Slot {
    Real {
        real: usize,
        boundary: Option<usize>,
    },
    Ghost(usize),
}

/// The hex Ω_md on LAMMPS.
pub struct LammpsEngine {
    lmp: Lammps,
    /// Per LAMMPS tag − 1.
    slots: Vec<Slot>,
    a: EngineAtoms,
    n_real: usize,
    /// ½·dt·ftm2v / m.
    dtfm: f64,
    pe_ref: f64,
    pe: f64,
    lengths: [f64; 3],
    /// `md.lammps.ghost_lag`.
    lag: bool,
    /// The input's header (units … atom_modify) and dynamics (pair … fix nve), for [`Self::standalone`].
    header: String,
    dynamics: String,
    xb: Vec<f64>,
    upd: GhostUpdate,
    map: LocalMap,
    /// Many-body potentials: the real atoms alone (the interior forces, [`Inner`]).
    inner: Option<Inner>,
}

/// The interior forces of a many-body potential on LAMMPS, defined as the atp slab engine defines them
/// ([`super::slab::SlabEngine`]): the forces on the real atoms with the ghosts removed (a second
/// instance holding the real atoms alone, same box, positions copied in after each particle step) minus
/// their value at the reference sites; the interior energy is that instance's energy from the reference
/// with the reference forces' work removed.
struct Inner {
    lmp: Lammps,
    f_ref: Vec<f64>,
    pe_ref: f64,
    /// After the last particle step: forces (ascending real id, 3 per atom) and energy.
    f_interior: Vec<f64>,
    e_interior: f64,
}

/// A point of `x.len()` ≤ 3 coordinates (the rest 0) wrapped into the box along its periodic axes, and
/// LAMMPS's packed image flags of the wrap.
fn wrap_point(x: &[f64], periodic: [bool; 3], lo: [f64; 3], lengths: [f64; 3]) -> ([f64; 3], i32) {
    let (mut w, mut im) = ([0.0; 3], [0i32; 3]);
    for (d, &xd) in x.iter().enumerate().take(3) {
        w[d] = xd;
        if periodic[d] {
            let m = ((xd - lo[d]) / lengths[d]).floor();
            w[d] -= m * lengths[d];
            im[d] = m as i32;
        }
    }
    (w, pack_image(im))
}

/// `pair_style` and `pair_coeff` lines of `pair` for `types` atom types (all the same element).
fn pair_commands(pair: &AtomsPair, types: usize) -> String {
    match pair {
        AtomsPair::Lj([eps, sigma, rc]) => format!(
            "pair_style lj/cut {}\npair_coeff * * {} {}",
            num(*rc),
            num(*eps),
            num(*sigma)
        ),
        AtomsPair::Eam {
            style,
            file,
            element,
        } => format!(
            "pair_style {style}\npair_coeff * * {}{}",
            file.display(),
            format!(" {element}").repeat(types)
        ),
    }
}

/// Wrapped positions, velocities and forces by tag (3 per atom; tags 1..=n).
fn local_by_tag(l: &Lammps, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (mut x, mut v, mut f) = (vec![0.0; 3 * n], vec![0.0; 3 * n], vec![0.0; 3 * n]);
    if let Ok(a) = l.local() {
        for i in 0..a.id.len() {
            let k = a.id[i] as usize - 1;
            if k < n {
                x[3 * k..3 * k + 3].copy_from_slice(&a.x[3 * i..3 * i + 3]);
                v[3 * k..3 * k + 3].copy_from_slice(&a.v[3 * i..3 * i + 3]);
                f[3 * k..3 * k + 3].copy_from_slice(&a.f[3 * i..3 * i + 3]);
            }
        }
    }
    (x, v, f)
}

impl Inner {
    /// The real atoms at `x` (unwrapped, 3 per atom, ascending id) into the instance, then its forces
    /// and energy: the interior force and energy of [`Inner`]'s definition (`x0` the reference sites).
    fn refresh(
        &mut self,
        x: &[f64],
        x0: &[f64],
        geo: ([bool; 3], [f64; 3], [f64; 3]),
    ) -> Result<(), String> {
        let (periodic, lo, lengths) = geo;
        {
            let atoms = self.lmp.atoms().map_err(|e| e.to_string())?;
            for i in 0..atoms.id.len() {
                let k = atoms.id[i] as usize - 1;
                let (w, im) = wrap_point(&x[3 * k..3 * k + 3], periodic, lo, lengths);
                atoms.x[3 * i..3 * i + 3].copy_from_slice(&w);
                atoms.image[i] = im;
            }
        }
        self.lmp
            .command("run 0 pre yes post no")
            .map_err(|e| format!("interior forces: {e}"))?;
        let n = x.len() / 3;
        let (_, _, f) = local_by_tag(&self.lmp, n);
        self.f_interior = f.iter().zip(&self.f_ref).map(|(a, b)| a - b).collect();
        let work: f64 = (0..3 * n).map(|k| (x[k] - x0[k]) * self.f_ref[k]).sum();
        let pe = self.lmp.potential_energy().map_err(|e| e.to_string())?;
        self.e_interior = pe - self.pe_ref + work;
        Ok(())
    }
}

fn lerr(e: LammpsError) -> SceneError {
    SceneError(format!("md.engine = \"lammps\": {e}"))
}

/// A setup command refused by a library with exceptions, worded as `atp`'s preflight words the same
/// refusal by a library without them ("LAMMPS refused the setup: ERROR: …").
fn refused(e: LammpsError) -> SceneError {
    let msg = e.0.strip_prefix("LAMMPS: ").unwrap_or(&e.0);
    SceneError(format!(
        "md.engine = \"lammps\": LAMMPS refused the setup: {msg}"
    ))
}

/// The library named by the scene or `ATP_LAMMPS_LIBRARY` (`None`: the defaults).
pub fn library(s: &Scene) -> Option<PathBuf> {
    let k = &s.md().lammps.library;
    if !k.is_empty() {
        return Some(PathBuf::from(k));
    }
    std::env::var_os("ATP_LAMMPS_LIBRARY")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
}

/// The log file of the scene's LAMMPS instance.
pub fn log_path(s: &Scene) -> PathBuf {
    let k = &s.md().lammps.log;
    if k.is_empty() {
        std::env::temp_dir().join(format!("atp-lammps-{}.log", std::process::id()))
    } else {
        PathBuf::from(k)
    }
}

/// `v` written with every digit (LAMMPS parses it back exactly).
fn num(v: f64) -> String {
    format!("{v:?}")
}

impl LammpsEngine {
    /// The scene's Ω_md (the hex strip or patch, or the metal slab or patch; coupled or all-atom) on
    /// LAMMPS.
    pub fn new(s: &Scene) -> Result<(LammpsEngine, Layout), SceneError> {
        match s.lattice()? {
            Lattice::Slab => Self::new_with(s, Some(&super::slab::Slab::new(s)?)),
            _ => Self::new_with(s, None),
        }
    }

    /// [`LammpsEngine::new`] with the metal's slab already built (required for a bcc/fcc scene).
    pub fn new_with(
        s: &Scene,
        slab: Option<&super::slab::Slab>,
    ) -> Result<(LammpsEngine, Layout), SceneError> {
        let (a, layout) = if let Some(slab) = slab {
            let (e, layout) = super::slab::SlabEngine::with_slab(s, slab)?;
            (e.atoms(), layout)
        } else {
            let (hex, layout) = HexEngine::new(s)?;
            (hex.atoms(), layout)
        };
        let dim = a.dim;
        let log = log_path(s);
        let omp = s.md().lammps.omp_threads;
        // `package omp` is refused once the box exists: the OPENMP styles are asked for at open.
        let args: Vec<String> = if omp > 0 {
            ["-sf", "omp", "-pk", "omp", &omp.to_string()]
                .map(String::from)
                .to_vec()
        } else {
            vec![]
        };
        if omp > 0 {
            // Checked before the instance starts: `-pk omp` without the package is a LAMMPS error.
            let (yes, path) =
                atomistic::lammps::has_package(library(s).as_deref(), "OPENMP").map_err(lerr)?;
            if !yes {
                return Err(SceneError(format!(
                    "key `md.lammps.omp_threads` = {omp}: {} was built without the OPENMP package; use 0, or a library with it (e.g. the PyPI wheel `lammps`)",
                    path.display()
                )));
            }
        }
        let mut lmp = Lammps::open_with(library(s).as_deref(), &log, &args).map_err(lerr)?;
        let pair_style = match &a.pair {
            AtomsPair::Lj(_) => "lj/cut".to_string(),
            AtomsPair::Eam { style, .. } => style.clone(),
        };
        for (cat, style) in [
            ("pair", pair_style.as_str()),
            ("fix", "external"),
            ("fix", "nve"),
        ] {
            if !lmp.has_style(cat, style) {
                return Err(SceneError(format!(
                    "md.engine = \"lammps\": {} has no {cat} style `{style}`",
                    lmp.library().display()
                )));
            }
        }
        let units = match s.units {
            UnitsKey::Lj => "lj",
            UnitsKey::Metal => "metal",
        };
        let p = |k: usize| if a.periodic[k] { "p" } else { "m" };
        let (lo, hi) = (a.lo, a.hi);
        let (zlo, zhi) = if dim == 3 {
            (lo[2], hi[2])
        } else {
            (-0.5, 0.5)
        };
        let header_box = format!(
            "units {units}
dimension {dim}
boundary {} {} {}
atom_style atomic
atom_modify map array",
            p(0),
            p(1),
            if dim == 3 { p(2) } else { "p" }
        );
        // The box with `types` atom types of the one mass (the second instance of a many-body potential
        // holds the real atoms alone: one type).
        let make_box = |types: usize| {
            format!(
                "{header_box}
region box block {} {} {} {} {} {}
create_box {types} box
mass * {}",
                num(lo[0]),
                num(hi[0]),
                num(lo[1]),
                num(hi[1]),
                num(zlo),
                num(zhi),
                num(a.mass)
            )
        };
        lmp.commands(&make_box(2)).map_err(refused)?;
        let lengths = [hi[0] - lo[0], hi[1] - lo[1], zhi - zlo];
        let n = a.ids.len();
        // Reference sites first (the zero of the potential energy), then the state.
        let wrap = |x: &[f64], pick: &dyn Fn(usize) -> bool| -> (Vec<f64>, Vec<i32>) {
            let (mut w, mut img) = (Vec::with_capacity(3 * n), Vec::with_capacity(n));
            for k in (0..n).filter(|&k| pick(k)) {
                let (p, im) = wrap_point(&x[dim * k..dim * k + dim], a.periodic, lo, lengths);
                w.extend_from_slice(&p);
                img.push(im);
            }
            (w, img)
        };
        let all = |_: usize| true;
        let tags: Vec<i32> = (1..=n as i32).collect();
        let kinds: Vec<i32> = a
            .groups
            .iter()
            .map(|g| if *g == Group::Ghost { 2 } else { 1 })
            .collect();
        let (x0w, img0) = wrap(&a.x0, &all);
        let mut v3 = Vec::with_capacity(3 * n);
        for k in 0..n {
            for d in 0..3 {
                v3.push(if d < dim { a.v[dim * k + d] } else { 0.0 });
            }
        }
        let made = lmp
            .create_atoms(&tags, &kinds, &x0w, &v3, &img0)
            .map_err(lerr)?;
        if made != n {
            return Err(SceneError(format!(
                "md.engine = \"lammps\": LAMMPS created {made} of {n} atoms (see {})",
                log.display()
            )));
        }
        let pair = pair_commands(&a.pair, 2);
        let dynamics = format!(
            "{pair}
neighbor {skin} bin
neigh_modify every 1 delay 0 check yes
group mobile type 1
fix nve mobile nve",
            skin = num(a.skin),
        );
        let omp_header = if omp > 0 {
            format!("package omp {omp}\nsuffix omp\n")
        } else {
            String::new()
        };
        let header = format!("{omp_header}{header_box}");
        let e2d = if dim == 2 {
            "fix e2d all enforce2d\n"
        } else {
            ""
        };
        lmp.commands(&format!(
            "{dynamics}
fix ext all external pf/callback 1 1
fix_modify ext energy no virial no
{e2d}timestep {dt}
thermo_style custom step pe
thermo 0",
            dt = num(a.dt),
        ))
        .map_err(refused)?;
        lmp.idle_callback("ext").map_err(refused)?;
        for c in &s.md().lammps.commands {
            lmp.command(c).map_err(refused)?;
        }
        lmp.command("run 0").map_err(refused)?;
        let pe_ref = lmp.potential_energy().map_err(lerr)?;
        // The state: positions and image flags written in place, then forces (and energy) recomputed.
        let (xw, img) = wrap(&a.x, &all);
        {
            let atoms = lmp.atoms().map_err(lerr)?;
            for i in 0..atoms.id.len() {
                let k = atoms.id[i] as usize - 1;
                atoms.x[3 * i..3 * i + 3].copy_from_slice(&xw[3 * k..3 * k + 3]);
                atoms.image[i] = img[k];
            }
        }
        lmp.command("run 0").map_err(refused)?;
        let pe = lmp.potential_energy().map_err(lerr)?;
        let ftm2v = lmp.global_f64("ftm2v").unwrap_or(1.0);
        // Slots, in ascending id (= tag order); boundary atoms and ghosts by their layout index.
        let b_index: std::collections::HashMap<i64, usize> = a
            .boundary_ids
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, k))
            .collect();
        let g_index: std::collections::HashMap<i64, usize> = a
            .ghost_ids
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, k))
            .collect();
        let (mut slots, mut n_real, mut n_boundary, mut n_ghost) = (vec![], 0, 0, 0);
        for (g, id) in a.groups.iter().zip(&a.ids) {
            slots.push(match g {
                Group::Ghost => {
                    n_ghost += 1;
                    Slot::Ghost(g_index.get(id).copied().unwrap_or(n_ghost - 1))
                }
                Group::Boundary => {
                    n_real += 1;
                    n_boundary += 1;
                    Slot::Real {
                        real: n_real - 1,
                        boundary: Some(b_index.get(id).copied().unwrap_or(n_boundary - 1)),
                    }
                }
                Group::Real => {
                    n_real += 1;
                    Slot::Real {
                        real: n_real - 1,
                        boundary: None,
                    }
                }
            });
        }
        if n_ghost * dim != a.g_sites.len() && !a.alone {
            return Err(SceneError(format!(
                "md.engine = \"lammps\": {n_ghost} ghosts but {} ghost sites",
                a.g_sites.len() / dim
            )));
        }
        // A many-body potential's interior forces: the real atoms alone in a second instance.
        let inner = match &a.pair {
            AtomsPair::Lj(_) => None,
            AtomsPair::Eam { .. } => {
                let real = |k: usize| a.groups[k] != Group::Ghost;
                // Its own log beside the main one (two instances on one file would truncate each other).
                let log2 = log.with_extension("interior.log");
                let mut l2 =
                    Lammps::open_with(library(s).as_deref(), &log2, &args).map_err(lerr)?;
                l2.commands(&make_box(1)).map_err(refused)?;
                let (xr, imr) = wrap(&a.x0, &real);
                let nr = imr.len();
                let tags: Vec<i32> = (1..=nr as i32).collect();
                let made = l2
                    .create_atoms(&tags, &vec![1; nr], &xr, &vec![0.0; 3 * nr], &imr)
                    .map_err(lerr)?;
                if made != nr {
                    return Err(SceneError(format!(
                        "md.engine = \"lammps\": LAMMPS created {made} of {nr} atoms of the interior instance (see {})",
                        log2.display()
                    )));
                }
                let pair1 = pair_commands(&a.pair, 1);
                l2.commands(&format!(
                    "{pair1}
neighbor {} bin
neigh_modify every 1 delay 0 check yes
thermo_style custom step pe
thermo 0
run 0",
                    num(a.skin)
                ))
                .map_err(refused)?;
                let pe_ref = l2.potential_energy().map_err(lerr)?;
                let f_ref = local_by_tag(&l2, nr).2;
                let mut inner = Inner {
                    lmp: l2,
                    f_ref,
                    pe_ref,
                    f_interior: vec![],
                    e_interior: 0.0,
                };
                let x0r: Vec<f64> = (0..n)
                    .filter(|&k| real(k))
                    .flat_map(|k| a.x0[3 * k..3 * k + 3].to_vec())
                    .collect();
                let xr_unwrapped: Vec<f64> = (0..n)
                    .filter(|&k| real(k))
                    .flat_map(|k| a.x[3 * k..3 * k + 3].to_vec())
                    .collect();
                inner
                    .refresh(&xr_unwrapped, &x0r, (a.periodic, lo, lengths))
                    .map_err(SceneError)?;
                Some(inner)
            }
        };
        let dtfm = 0.5 * a.dt * ftm2v / a.mass;
        let map = LocalMap::new(&slots);
        Ok((
            LammpsEngine {
                lmp,
                slots,
                n_real,
                dtfm,
                pe_ref,
                pe,
                lengths,
                lag: s.md().lammps.ghost_lag == 1,
                header,
                dynamics,
                xb: vec![0.0; dim * n_boundary],
                upd: GhostUpdate::default(),
                map,
                inner,
                a,
            },
            layout,
        ))
    }
}

impl LammpsEngine {
    /// The same atoms for LAMMPS alone: writes them to `data` (`write_data`, the current state) and
    /// returns an `lmp` input that reads them and runs `steps` MD steps with the ghosts held (no
    /// callback): what the coupling costs LAMMPS is this input against the coupled engine.
    pub fn standalone(&mut self, data: &std::path::Path, steps: usize) -> Result<String, String> {
        self.lmp
            .command(&format!("write_data {} nocoeff", data.display()))
            .map_err(|e| e.to_string())?;
        let e2d = if self.a.dim == 2 {
            "fix e2d all enforce2d\n"
        } else {
            ""
        };
        Ok(format!(
            "{}\nread_data {}\n{}\n{e2d}timestep {}\nthermo 0\nrun {steps}\n",
            self.header,
            data.display(),
            self.dynamics,
            num(self.a.dt)
        ))
    }
}

/// Local indices of the boundary atoms and the ghosts, in layout order: valid until LAMMPS reorders its
/// atoms (a sort or an exchange at reneighbouring), checked against the tags at every use (O(boundary +
/// ghosts)) and rebuilt by one scan over the local atoms when stale.
#[derive(Debug, Default)]
struct LocalMap {
    b_tag: Vec<i32>,
    g_tag: Vec<i32>,
    b: Vec<usize>,
    g: Vec<usize>,
}

impl LocalMap {
    fn new(slots: &[Slot]) -> LocalMap {
        let mut m = LocalMap::default();
        for (k, s) in slots.iter().enumerate() {
            match s {
                Slot::Real {
                    boundary: Some(_), ..
                } => m.b_tag.push(k as i32 + 1),
                Slot::Ghost(_) => m.g_tag.push(k as i32 + 1),
                _ => {}
            }
        }
        m.b = vec![usize::MAX; m.b_tag.len()];
        m.g = vec![usize::MAX; m.g_tag.len()];
        m
    }

    fn refresh(&mut self, ids: &[i32], slots: &[Slot]) {
        let ok = |idx: &[usize], tags: &[i32]| {
            idx.iter()
                .zip(tags)
                .all(|(&i, &t)| ids.get(i).is_some_and(|&x| x == t))
        };
        if ok(&self.b, &self.b_tag) && ok(&self.g, &self.g_tag) {
            return;
        }
        for (i, &t) in ids.iter().enumerate() {
            match slots[t as usize - 1] {
                Slot::Real {
                    boundary: Some(b), ..
                } => self.b[b] = i,
                Slot::Ghost(g) => self.g[g] = i,
                _ => {}
            }
        }
    }
}

/// Predicted boundary positions of the next MD step into `xb` (`dim` per boundary atom, layout order,
/// unwrapped); `kicks`: 1 between runs (the final kick is done), 2 in the post_force callback (final
/// kick still to come).
fn predict(
    atoms: &Atoms,
    map: &LocalMap,
    geo: ([bool; 3], [f64; 3], usize),
    dtfm: f64,
    dt: f64,
    kicks: usize,
    xb: &mut [f64],
) {
    let (periodic, lengths, dim) = geo;
    for (b, &i) in map.b.iter().enumerate() {
        let im = unpack_image(atoms.image[i]);
        for d in 0..dim {
            let f = atoms.f[3 * i + d] + atoms.fext.get(3 * i + d).copied().unwrap_or(0.0);
            let mut v = atoms.v[3 * i + d];
            for _ in 0..kicks {
                v += dtfm * f;
            }
            let mut x = atoms.x[3 * i + d] + dt * v;
            if periodic[d] {
                x += im[d] as f64 * lengths[d];
            }
            xb[dim * b + d] = x;
        }
    }
}

/// Writes the ghosts of `upd` (site + coarse [+ fine], unwrapped) into the local positions, in the frame
/// of each ghost's image flags.
fn place_ghosts(
    atoms: &mut Atoms,
    map: &LocalMap,
    g_sites: &[f64],
    geo: ([bool; 3], [f64; 3], usize),
    upd: &GhostUpdate,
) {
    if !upd.set {
        return;
    }
    let (periodic, lengths, dim) = geo;
    for (g, &i) in map.g.iter().enumerate() {
        let im = unpack_image(atoms.image[i]);
        for d in 0..dim {
            let k = dim * g + d;
            let mut x = g_sites[k] + upd.coarse[k];
            if upd.has_fine {
                x += upd.fine[k];
            }
            if periodic[d] {
                x -= im[d] as f64 * lengths[d];
            }
            atoms.x[3 * i + d] = x;
        }
    }
}

impl MdEngine for LammpsEngine {
    fn dt(&self) -> f64 {
        self.a.dt
    }
    fn steps(&mut self, n: usize, hook: &mut GhostHook) -> PResult<()> {
        // The negative control (`ghost_lag = 1`): boundary positions of the current step, no prediction.
        let (slots, dtfm) = (&self.slots, self.dtfm);
        let geo = (self.a.periodic, self.lengths, self.a.dim);
        let (dt, k1, k2) = if self.lag {
            (0.0, 0, 0)
        } else {
            (self.a.dt, 1, 2)
        };
        let g_sites = &self.a.g_sites;
        let (xb, upd, map) = (&mut self.xb, &mut self.upd, &mut self.map);
        {
            let mut atoms = self.lmp.atoms().map_err(|e| e.to_string())?;
            map.refresh(atoms.id, slots);
            predict(&atoms, map, geo, dtfm, dt, k1, xb);
            hook(1, xb, upd)?;
            place_ghosts(&mut atoms, map, g_sites, geo, upd);
        }
        let t0 = self.lmp.timestep();
        let mut cb = |step: i64, atoms: &mut Atoms| -> Result<(), String> {
            let s = (step - t0) as usize;
            if s == 0 || s >= n {
                return Ok(());
            }
            map.refresh(atoms.id, slots);
            predict(atoms, map, geo, dtfm, dt, k2, xb);
            hook(s + 1, xb, upd)?;
            place_ghosts(atoms, map, g_sites, geo, upd);
            Ok(())
        };
        // A LAMMPS error (a library with exceptions; "LAMMPS: ERROR: …") names the log holding the rest
        // of LAMMPS's output; a callback error is the hook's own message.
        self.lmp.run_with(n, "ext", &mut cb).map_err(|e| {
            if e.0.starts_with("LAMMPS: ") {
                format!("{e} (LAMMPS log {})", self.lmp.log().display())
            } else {
                e.0
            }
        })?;
        self.pe = self.lmp.potential_energy().map_err(|e| e.to_string())?;
        if self.inner.is_some() {
            let (x, _, _) = self.by_id();
            let dim = self.a.dim;
            let pick = |v: &[f64]| -> Vec<f64> {
                (0..self.a.groups.len())
                    .filter(|&k| self.a.groups[k] != Group::Ghost)
                    .flat_map(|k| v[dim * k..dim * k + dim].to_vec())
                    .collect()
            };
            let (xr, x0r) = (pick(&x), pick(&self.a.x0));
            let geo = (self.a.periodic, self.a.lo, self.lengths);
            if let Some(inner) = self.inner.as_mut() {
                inner.refresh(&xr, &x0r, geo)?;
            }
        }
        Ok(())
    }
    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        let (x, v, _) = self.by_id();
        self.real_state(&x, &v)
    }
    fn set_velocities(&mut self, v: &[f64]) -> PResult<()> {
        let dim = self.a.dim;
        if v.len() != dim * self.n_real {
            return Err(format!(
                "velocities: {} values for {} real atoms in {dim}D",
                v.len(),
                self.n_real
            )
            .into());
        }
        let atoms = self.lmp.atoms().map_err(|e| e.to_string())?;
        for i in 0..atoms.id.len() {
            if let Slot::Real { real, .. } = self.slots[atoms.id[i] as usize - 1] {
                for d in 0..dim {
                    atoms.v[3 * i + d] = v[dim * real + d];
                }
            }
        }
        Ok(())
    }
    fn snapshot(&self) -> Snapshot {
        let (x, vall, f) = self.by_id();
        let (u, v) = self.real_state(&x, &vall);
        let dim = self.a.dim;
        let (total, f_interior, potential_interior, potential_boundary) =
            match (&self.inner, self.a.lj()) {
                (Some(inner), _) => {
                    let total: Vec<f64> = (0..self.a.groups.len())
                        .filter(|&k| self.a.groups[k] != Group::Ghost)
                        .flat_map(|k| f[dim * k..dim * k + dim].to_vec())
                        .collect();
                    let e = inner.e_interior;
                    (
                        total,
                        inner.f_interior.clone(),
                        e,
                        self.pe - self.pe_ref - e,
                    )
                }
                (None, Some(lj)) => {
                    let (t, i) =
                        split_forces(&self.a.groups, &f, &x, self.a.period, self.a.alone, lj);
                    (t, i, self.pe - self.pe_ref, 0.0)
                }
                (None, None) => (vec![], vec![], self.pe - self.pe_ref, 0.0),
            };
        let m = self.a.mass;
        // Accelerations and kinetic energy in the units' conventions (ftm2v, mvv2e: 1 in lj).
        let (ftm2v, mvv2e) = (
            self.lmp.global_f64("ftm2v").unwrap_or(1.0),
            self.lmp.global_f64("mvv2e").unwrap_or(1.0),
        );
        let accel_max = total
            .chunks_exact(dim)
            .map(|f| f.iter().map(|x| x * x).sum::<f64>().sqrt() / m * ftm2v)
            .fold(0.0, f64::max);
        let kinetic = 0.5
            * m
            * mvv2e
            * v.chunks_exact(dim)
                .map(|v| v.iter().map(|x| x * x).sum::<f64>())
                .sum::<f64>();
        Snapshot {
            u,
            v,
            f_interior,
            accel_max,
            energy: MdEnergy {
                kinetic,
                potential_interior,
                potential_boundary,
            },
        }
    }
}

impl LammpsEngine {
    /// (displacements, velocities) of the real atoms, ascending id, from every atom's unwrapped positions
    /// and velocities ([`Self::by_id`]).
    fn real_state(&self, x: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (mut u, mut vr) = (vec![], vec![]);
        let dim = self.a.dim;
        for (k, g) in self.a.groups.iter().enumerate() {
            if *g == Group::Ghost {
                continue;
            }
            for d in 0..dim {
                u.push(x[dim * k + d] - self.a.x0[dim * k + d]);
            }
            vr.extend_from_slice(&v[dim * k..dim * k + dim]);
        }
        (u, vr)
    }

    /// Unwrapped positions, velocities and forces of every atom, ascending id, `dim` per atom.
    fn by_id(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = self.slots.len();
        let dim = self.a.dim;
        let (mut x, mut v, mut f) = (vec![0.0; dim * n], vec![0.0; dim * n], vec![0.0; dim * n]);
        let Ok(l) = self.lmp.local() else {
            return (x, v, f);
        };
        for i in 0..l.id.len() {
            let k = l.id[i] as usize - 1;
            let im = unpack_image(l.image[i]);
            for d in 0..dim {
                let mut p = l.x[3 * i + d];
                if self.a.periodic[d] {
                    p += im[d] as f64 * self.lengths[d];
                }
                x[dim * k + d] = p;
                v[dim * k + d] = l.v[3 * i + d];
                f[dim * k + d] = l.f[3 * i + d];
            }
        }
        (x, v, f)
    }
}
