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

use super::engine::{split_forces, HexAtoms, HexEngine};
use crate::roles::md::{GhostHook, GhostUpdate, Layout, MdEngine, Snapshot};
use crate::roles::PResult;
use crate::scene::{Scene, SceneError, UnitsKey};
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
    a: HexAtoms,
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
    /// The scene's hex Ω_md (strip or patch, coupled or all-atom) on LAMMPS.
    pub fn new(s: &Scene) -> Result<(LammpsEngine, Layout), SceneError> {
        let (hex, layout) = HexEngine::new(s)?;
        let a = hex.atoms();
        drop(hex);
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
        for (cat, style) in [("pair", "lj/cut"), ("fix", "external"), ("fix", "nve")] {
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
        lmp.commands(&format!(
            "units {units}
dimension 2
boundary {} {} p
atom_style atomic
atom_modify map array
region box block {} {} {} {} -0.5 0.5
create_box 2 box
mass * {}",
            p(0),
            p(1),
            num(lo[0]),
            num(hi[0]),
            num(lo[1]),
            num(hi[1]),
            num(a.mass)
        ))
        .map_err(refused)?;
        let lengths = [hi[0] - lo[0], hi[1] - lo[1], 1.0];
        let n = a.ids.len();
        // Reference sites first (the zero of the potential energy), then the state.
        let wrap = |x: &[f64]| -> (Vec<f64>, Vec<i32>) {
            let (mut w, mut img) = (Vec::with_capacity(3 * n), Vec::with_capacity(n));
            for k in 0..n {
                let mut im = [0i32; 3];
                for d in 0..2 {
                    let mut xd = x[2 * k + d];
                    if a.periodic[d] {
                        let m = ((xd - lo[d]) / lengths[d]).floor();
                        xd -= m * lengths[d];
                        im[d] = m as i32;
                    }
                    w.push(xd);
                }
                w.push(0.0);
                img.push(pack_image(im));
            }
            (w, img)
        };
        let tags: Vec<i32> = (1..=n as i32).collect();
        let kinds: Vec<i32> = a
            .groups
            .iter()
            .map(|g| if *g == Group::Ghost { 2 } else { 1 })
            .collect();
        let (x0w, img0) = wrap(&a.x0);
        let mut v3 = Vec::with_capacity(3 * n);
        for k in 0..n {
            v3.extend_from_slice(&[a.v[2 * k], a.v[2 * k + 1], 0.0]);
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
        let [eps, sigma, rc] = a.lj;
        let dynamics = format!(
            "pair_style lj/cut {rc}
pair_coeff * * {eps} {sigma}
neighbor {skin} bin
neigh_modify every 1 delay 0 check yes
group mobile type 1
fix nve mobile nve",
            rc = num(rc),
            eps = num(eps),
            sigma = num(sigma),
            skin = num(a.skin),
        );
        let omp_header = if omp > 0 {
            format!("package omp {omp}\nsuffix omp\n")
        } else {
            String::new()
        };
        let header = format!(
            "{omp_header}units {units}
dimension 2
boundary {} {} p
atom_style atomic
atom_modify map array",
            p(0),
            p(1)
        );
        lmp.commands(&format!(
            "{dynamics}
fix ext all external pf/callback 1 1
fix_modify ext energy no virial no
fix e2d all enforce2d
timestep {dt}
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
        let (xw, img) = wrap(&a.x);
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
        // Slots, in ascending id (= tag order).
        let (mut slots, mut n_real, mut n_boundary, mut n_ghost) = (vec![], 0, 0, 0);
        for g in &a.groups {
            slots.push(match g {
                Group::Ghost => {
                    n_ghost += 1;
                    Slot::Ghost(n_ghost - 1)
                }
                Group::Boundary => {
                    n_real += 1;
                    n_boundary += 1;
                    Slot::Real {
                        real: n_real - 1,
                        boundary: Some(n_boundary - 1),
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
        if n_ghost * 2 != a.g_sites.len() && !a.alone {
            return Err(SceneError(format!(
                "md.engine = \"lammps\": {n_ghost} ghosts but {} ghost sites",
                a.g_sites.len() / 2
            )));
        }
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
                xb: vec![0.0; 2 * n_boundary],
                upd: GhostUpdate::default(),
                map,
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
        Ok(format!(
            "{}\nread_data {}\n{}\nfix e2d all enforce2d\ntimestep {}\nthermo 0\nrun {steps}\n",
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

/// Predicted boundary positions of the next MD step into `xb` (2 per boundary atom, unwrapped); `kicks`:
/// 1 between runs (the final kick is done), 2 in the post_force callback (final kick still to come).
fn predict(
    atoms: &Atoms,
    map: &LocalMap,
    geo: ([bool; 3], [f64; 3]),
    dtfm: f64,
    dt: f64,
    kicks: usize,
    xb: &mut [f64],
) {
    let (periodic, lengths) = geo;
    for (b, &i) in map.b.iter().enumerate() {
        let im = unpack_image(atoms.image[i]);
        for d in 0..2 {
            let f = atoms.f[3 * i + d] + atoms.fext.get(3 * i + d).copied().unwrap_or(0.0);
            let mut v = atoms.v[3 * i + d];
            for _ in 0..kicks {
                v += dtfm * f;
            }
            let mut x = atoms.x[3 * i + d] + dt * v;
            if periodic[d] {
                x += im[d] as f64 * lengths[d];
            }
            xb[2 * b + d] = x;
        }
    }
}

/// Writes the ghosts of `upd` (site + coarse [+ fine], unwrapped) into the local positions, in the frame
/// of each ghost's image flags.
fn place_ghosts(
    atoms: &mut Atoms,
    map: &LocalMap,
    g_sites: &[f64],
    geo: ([bool; 3], [f64; 3]),
    upd: &GhostUpdate,
) {
    if !upd.set {
        return;
    }
    let (periodic, lengths) = geo;
    for (g, &i) in map.g.iter().enumerate() {
        let im = unpack_image(atoms.image[i]);
        for d in 0..2 {
            let k = 2 * g + d;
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
        let geo = (self.a.periodic, self.lengths);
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
        Ok(())
    }
    fn state(&self) -> (Vec<f64>, Vec<f64>) {
        let (x, v, _) = self.by_id();
        self.real_state(&x, &v)
    }
    fn set_velocities(&mut self, v: &[f64]) -> PResult<()> {
        if v.len() != 2 * self.n_real {
            return Err(format!(
                "velocities: {} values for {} real atoms in 2D",
                v.len(),
                self.n_real
            )
            .into());
        }
        let atoms = self.lmp.atoms().map_err(|e| e.to_string())?;
        for i in 0..atoms.id.len() {
            if let Slot::Real { real, .. } = self.slots[atoms.id[i] as usize - 1] {
                atoms.v[3 * i] = v[2 * real];
                atoms.v[3 * i + 1] = v[2 * real + 1];
            }
        }
        Ok(())
    }
    fn snapshot(&self) -> Snapshot {
        let (x, vall, f) = self.by_id();
        let (u, v) = self.real_state(&x, &vall);
        let (total, f_interior) = split_forces(
            &self.a.groups,
            &f,
            &x,
            self.a.period,
            self.a.alone,
            self.a.lj,
        );
        let m = self.a.mass;
        let accel_max = total
            .chunks_exact(2)
            .map(|f| (f[0] * f[0] + f[1] * f[1]).sqrt() / m)
            .fold(0.0, f64::max);
        let kinetic = 0.5
            * m
            * v.chunks_exact(2)
                .map(|v| v[0] * v[0] + v[1] * v[1])
                .sum::<f64>();
        Snapshot {
            u,
            v,
            f_interior,
            accel_max,
            energy: MdEnergy {
                kinetic,
                potential_interior: self.pe - self.pe_ref,
                potential_boundary: 0.0,
            },
        }
    }
}

impl LammpsEngine {
    /// (displacements, velocities) of the real atoms, ascending id, from every atom's unwrapped positions
    /// and velocities ([`Self::by_id`]).
    fn real_state(&self, x: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (mut u, mut vr) = (vec![], vec![]);
        for (k, g) in self.a.groups.iter().enumerate() {
            if *g == Group::Ghost {
                continue;
            }
            u.extend_from_slice(&[
                x[2 * k] - self.a.x0[2 * k],
                x[2 * k + 1] - self.a.x0[2 * k + 1],
            ]);
            vr.extend_from_slice(&v[2 * k..2 * k + 2]);
        }
        (u, vr)
    }

    /// Unwrapped positions, velocities and forces of every atom, ascending id, 2 per atom.
    fn by_id(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = self.slots.len();
        let (mut x, mut v, mut f) = (vec![0.0; 2 * n], vec![0.0; 2 * n], vec![0.0; 2 * n]);
        let Ok(l) = self.lmp.local() else {
            return (x, v, f);
        };
        for i in 0..l.id.len() {
            let k = l.id[i] as usize - 1;
            let im = unpack_image(l.image[i]);
            for d in 0..2 {
                let mut p = l.x[3 * i + d];
                if self.a.periodic[d] {
                    p += im[d] as f64 * self.lengths[d];
                }
                x[2 * k + d] = p;
                v[2 * k + d] = l.v[3 * i + d];
                f[2 * k + d] = l.f[3 * i + d];
            }
        }
        (x, v, f)
    }
}
