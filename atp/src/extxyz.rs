//! Extended-XYZ trajectories of the atoms of Ω_md (OVITO, ASE): one frame per written particle step,
//! written by the md role (`output.atoms_every`) and by `atp export --to extxyz` from a recording — the
//! same function on the same values, so the two files are identical.
//!
//! Frame k (the state at t_k = k·Δt; k = 0 is `setup/md`, k ≥ 1 is `md_out(k−1)`):
//! ```text
//! N
//! Lattice="Lx 0 0 0 Ly 0 0 0 Lz" Properties=species:S:1:pos:R:3:velo:R:3:f_interior:R:3:id:I:1:group:I:1:mass:R:1:temperature:R:1 Time=t step=k pbc="T F F" kinetic=… potential_interior=… potential_boundary=… units=lj
//! S x y z vx vy vz fx fy fz id group m T      (S: the slab's element, e.g. Fe; X for the model lattices)
//! ```
//! `pos` is x0 + u, wrapped into the period along periodic axes; `f_interior` the force among real atoms;
//! `group` 1 = interior atom, 2 = boundary atom (next to the ghosts; ghosts are not written);
//! `temperature` the atom's kinetic temperature m|v|²/(d·k_B), d the dimension (metal: K, with mvv2e); the cell is the period
//! along periodic axes and the atoms' extent plus one spacing on the others (1 along unused axes).
//!
//! The md role's own file has one more column, `pe:R:1`, where its engine gives per-atom energies (ours:
//! chain, hex strip and patch, metal slab; not the LAMMPS-backed engine): LAMMPS `compute pe/atom`, the
//! atom's absolute potential energy ([`crate::roles::md::AtomEnergies`]), in eV in metal scenes and in ε in
//! lj scenes (`pe_units=eV|epsilon` on the comment line), and on the comment line `pe_ghosts` (the
//! ghosts' share) and `pe_reference` (the perfect lattice's total, the zero of the energies above), so that
//! Σ pe + pe_ghosts − pe_reference = potential_interior + potential_boundary. A recording does not carry
//! per-atom energies: `atp export --to extxyz` writes the same file without them.

use schemas::SetupMd;
use std::fmt::Write as _;

/// The atoms' fixed data for the frames.
pub struct Atoms<'a> {
    /// The `setup/md` of the run.
    pub setup: &'a SetupMd,
    /// Boltzmann's constant over the units' kinetic-energy factor ([`crate::components::kinetic_kb`]), so
    /// that m|v|²/(d·kb) is a temperature.
    pub kb: f64,
    /// The unit system's name (`lj`, `metal`).
    pub units: &'a str,
    /// The species written for every atom (the slab's element, e.g. `Fe`; `X` for the model lattices).
    pub species: &'a str,
}

/// One frame as text. `u`, `v`, `f` flat `[atom][dim]` in `setup/md` order; `energy` of the real atoms.
#[allow(clippy::too_many_arguments)]
pub fn frame(
    a: &Atoms,
    step: u64,
    time: f64,
    u: &[f64],
    v: &[f64],
    f: &[f64],
    energy: &schemas::MdEnergy,
    pe: Option<&crate::roles::md::AtomEnergies>,
) -> Result<String, String> {
    let s = a.setup;
    let d = s.dim as usize;
    let n = s.atom_id.len();
    if !(1..=3).contains(&d) {
        return Err(format!("setup/md has dim {d}"));
    }
    for (what, x) in [("x0", &s.x0), ("u", &u.to_vec()), ("v", &v.to_vec())] {
        if x.len() != n * d {
            return Err(format!(
                "{what} has {} values for {n} atoms of dim {d}",
                x.len()
            ));
        }
    }
    if let Some(p) = pe {
        if p.pe.len() != n {
            return Err(format!("{} per-atom energies for {n} atoms", p.pe.len()));
        }
    }
    let period = |k: usize| s.period.get(k).copied().unwrap_or(0.0);
    let mut boundary = vec![false; n];
    for &b in &s.boundary {
        if let Some(x) = boundary.get_mut(b as usize) {
            *x = true;
        }
    }
    let mut cell = [1.0f64; 3];
    let mut pbc = ["F"; 3];
    for k in 0..d {
        if period(k) > 0.0 {
            cell[k] = period(k);
            pbc[k] = "T";
        } else {
            let (lo, hi) = (0..n).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), i| {
                (lo.min(s.x0[i * d + k]), hi.max(s.x0[i * d + k]))
            });
            cell[k] = if n > 0 {
                hi - lo + s.lattice_constant
            } else {
                1.0
            };
        }
    }
    let mut out = String::with_capacity(160 * n + 400);
    let _ = writeln!(out, "{n}");
    let _ = write!(
        out,
        "Lattice=\"{} 0 0 0 {} 0 0 0 {}\" Properties=species:S:1:pos:R:3:velo:R:3:f_interior:R:3:id:I:1:group:I:1:mass:R:1:temperature:R:1{} \
         Time={time:?} step={step} pbc=\"{} {} {}\" kinetic={:?} potential_interior={:?} potential_boundary={:?} units={}",
        cell[0], cell[1], cell[2], if pe.is_some() { ":pe:R:1" } else { "" }, pbc[0], pbc[1], pbc[2],
        energy.kinetic, energy.potential_interior, energy.potential_boundary, a.units
    );
    if let Some(p) = pe {
        let unit = if a.units == "metal" { "eV" } else { "epsilon" };
        let _ = write!(
            out,
            " pe_ghosts={:?} pe_reference={:?} pe_units={unit}",
            p.ghosts, p.reference
        );
    }
    out.push('\n');
    let comp = |x: &[f64], i: usize, k: usize| if k < d { x[i * d + k] } else { 0.0 };
    for i in 0..n {
        let mut p = [0.0; 3];
        for k in 0..3 {
            p[k] = comp(&s.x0, i, k) + comp(u, i, k);
            if k < d && period(k) > 0.0 {
                p[k] = p[k].rem_euclid(period(k));
            }
        }
        let v2: f64 = (0..d).map(|k| v[i * d + k] * v[i * d + k]).sum();
        let m = s.mass.get(i).copied().unwrap_or(0.0);
        let t = m * v2 / (d as f64 * a.kb);
        let fi = |k: usize| if f.len() == n * d { comp(f, i, k) } else { 0.0 };
        let _ = write!(
            out,
            "{} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {} {} {:?} {:?}",
            a.species,
            p[0],
            p[1],
            p[2],
            comp(v, i, 0),
            comp(v, i, 1),
            comp(v, i, 2),
            fi(0),
            fi(1),
            fi(2),
            s.atom_id[i],
            if boundary[i] { 2 } else { 1 },
            m,
            t
        );
        if let Some(p) = pe {
            let _ = write!(out, " {:?}", p.pe[i]);
        }
        out.push('\n');
    }
    Ok(out)
}

/// Whether frame k of a run of `steps` particle steps is written for `every`: k = 0, every `every`
/// particle steps, and the last (none when `every` = 0).
pub fn wanted(k: u64, every: u64, steps: u64) -> bool {
    every > 0 && (k % every == 0 || k == steps)
}

/// An extended-XYZ trajectory read frame by frame in file order (an interrupted run's `atoms.xyz`, whose
/// frames a resume from a snapshot copies).
pub struct Frames {
    path: std::path::PathBuf,
    r: std::io::BufReader<std::fs::File>,
}

impl Frames {
    /// Opens `path` (one line on error).
    pub fn open(path: &std::path::Path) -> Result<Frames, String> {
        let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Frames {
            path: path.to_path_buf(),
            r: std::io::BufReader::new(f),
        })
    }

    /// The file read.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// The text of the frame of step `k` (`step=k` on its comment line), passing over earlier frames;
    /// an error when the file ends, is cut inside a frame, or has no such frame.
    pub fn frame(&mut self, k: u64) -> Result<String, String> {
        use std::io::BufRead;
        let p = self.path.display();
        loop {
            let mut text = String::new();
            let line = |r: &mut std::io::BufReader<std::fs::File>, t: &mut String| {
                r.read_line(t)
                    .map_err(|e| format!("{p}: {e}"))
                    .and_then(|n| {
                        if n == 0 || !t.ends_with('\n') {
                            Err(format!("{p} ends before the frame of step {k}"))
                        } else {
                            Ok(())
                        }
                    })
            };
            line(&mut self.r, &mut text)?;
            let n: usize = text
                .trim()
                .parse()
                .map_err(|_| format!("{p}: `{}` is not an atom count", text.trim()))?;
            let head = text.len();
            line(&mut self.r, &mut text)?;
            let step = text[head..]
                .split_whitespace()
                .find_map(|w| w.strip_prefix("step="))
                .and_then(|s| s.parse::<u64>().ok())
                .ok_or_else(|| format!("{p}: a frame's comment line has no step=N"))?;
            for _ in 0..n {
                line(&mut self.r, &mut text)?;
            }
            match step.cmp(&k) {
                std::cmp::Ordering::Less => continue,
                std::cmp::Ordering::Equal => return Ok(text),
                std::cmp::Ordering::Greater => {
                    return Err(format!(
                        "{p} has no frame of step {k} (the next is step {step})"
                    ))
                }
            }
        }
    }
}

/// A frame of the md role's file without its `pe` column (what [`frame`] writes with `pe = None`, as
/// `atp export` does from a recording); a frame without the column is returned as it is.
pub fn without_pe(frame: &str) -> String {
    let mut lines = frame.split_inclusive('\n');
    let (Some(n), Some(comment)) = (lines.next(), lines.next()) else {
        return frame.to_string();
    };
    if !comment.contains(":pe:R:1 ") {
        return frame.to_string();
    }
    let mut out = String::with_capacity(frame.len());
    out.push_str(n);
    let c = comment.replacen(":pe:R:1 ", " ", 1);
    let c = match c.find(" pe_ghosts=") {
        Some(i) => &c[..i],
        None => c.trim_end_matches('\n'),
    };
    out.push_str(c);
    out.push('\n');
    for l in lines {
        let body = l.trim_end_matches('\n');
        match body.rfind(' ') {
            Some(i) => out.push_str(&body[..i]),
            None => out.push_str(body),
        }
        out.push('\n');
    }
    out
}
