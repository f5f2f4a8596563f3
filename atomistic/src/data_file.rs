//! LAMMPS data files (atom style `atomic`, optional `Velocities`) in and out, and the two
//! trajectory formats users open elsewhere: extended XYZ (OVITO) and the LAMMPS text dump.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::AtomisticError;
use crate::simbox::SimBox;
use crate::system::{Group, System};
use crate::Result;

/// Atoms closer than this (length) are "overlapping" and rejected by [`read_data`].
pub const MIN_SEPARATION: f64 = 1e-4;

/// What a data file holds: the box, the atoms (as a [`System`] of Real atoms, in file order,
/// ids = tags, `types` 0-based, image flags, velocities if the file has them) and the masses
/// per type (`None` where the file has no `Masses` entry).
#[derive(Debug, Clone, PartialEq)]
pub struct DataFile {
    /// The box (periodic in every dimension, as LAMMPS's default `boundary p p p`).
    pub simbox: SimBox,
    /// The atoms.
    pub system: System,
    /// Mass per type (mass), index = type − 1.
    pub masses: Vec<Option<f64>>,
    /// Whether the file had a `Velocities` section.
    pub has_velocities: bool,
}

fn bad(file: &str, line: usize, reason: impl std::fmt::Display) -> AtomisticError {
    AtomisticError::BadFile {
        file: file.to_string(),
        reason: if line > 0 {
            format!("line {line}: {reason}")
        } else {
            reason.to_string()
        },
    }
}

/// Read a LAMMPS data file of atom style `atomic` in `dim` dimensions (2 or 3).
///
/// Sections read: header counts and bounds, `Masses`, `Atoms` (`id type x y z [ix iy iz]`),
/// `Velocities` (`id vx vy vz`); other sections (e.g. `Pair Coeffs`) are skipped. Errors
/// (one line, naming the file and line): malformed numbers, a triclinic box, missing atoms,
/// an atom outside the box, two atoms closer than [`MIN_SEPARATION`].
pub fn read_data(path: &Path, dim: usize) -> Result<DataFile> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| bad(&name, 0, e))?;
    parse_data(&text, &name, dim)
}

/// [`read_data`] on text already in memory; `name` is used in errors.
pub fn parse_data(text: &str, name: &str, dim: usize) -> Result<DataFile> {
    let lines: Vec<&str> = text.lines().collect();
    let strip = |s: &str| -> String { s.split('#').next().unwrap_or("").trim().to_string() };
    let mut natoms: Option<usize> = None;
    let mut ntypes: usize = 1;
    let mut lo = [-0.5; 3];
    let mut hi = [0.5; 3];
    let num = |t: &str, ln: usize| -> Result<f64> {
        t.parse::<f64>()
            .map_err(|_| bad(name, ln, format!("`{t}` is not a number")))
    };
    let mut li = 1; // line 1 is the title
                    // header
    while li < lines.len() {
        let l = strip(lines[li]);
        if l.is_empty() {
            li += 1;
            continue;
        }
        let w: Vec<&str> = l.split_whitespace().collect();
        let ln = li + 1;
        if l.ends_with(" atoms") && w.len() == 2 {
            natoms = Some(w[0].parse().map_err(|_| bad(name, ln, "bad atom count"))?);
        } else if l.ends_with("atom types") && w.len() == 3 {
            ntypes = w[0]
                .parse()
                .map_err(|_| bad(name, ln, "bad atom type count"))?;
        } else if w.len() == 4 && ["xlo", "ylo", "zlo"].contains(&w[2]) {
            let k = ["xlo", "ylo", "zlo"]
                .iter()
                .position(|s| *s == w[2])
                .unwrap_or(0);
            lo[k] = num(w[0], ln)?;
            hi[k] = num(w[1], ln)?;
        } else if w.len() == 6 && w[3] == "xy" {
            return Err(bad(name, ln, "triclinic boxes are not supported"));
        } else if w[0].chars().next().is_some_and(|c| c.is_ascii_alphabetic()) {
            break;
        } else if w.len() >= 2
            && w[1..]
                .iter()
                .all(|s| s.chars().all(|c| c.is_ascii_alphabetic()))
        {
            // another count line (bonds, angles, ...): atom style atomic has none
            if w[0] != "0" {
                return Err(bad(
                    name,
                    ln,
                    format!("`{l}`: only atom style atomic is supported"),
                ));
            }
        } else {
            return Err(bad(name, ln, format!("unrecognised header line `{l}`")));
        }
        li += 1;
    }
    let natoms = natoms.ok_or_else(|| bad(name, 0, "no `N atoms` line in the header"))?;
    let simbox = SimBox::new(dim, lo, hi, [true, true, dim == 3]).map_err(|e| bad(name, 0, e))?;
    let mut masses = vec![None; ntypes];
    let mut x = vec![f64::NAN; natoms * dim];
    let mut v = vec![0.0; natoms * dim];
    let mut image = vec![0i32; natoms * dim];
    let mut types = vec![0u32; natoms];
    let mut ids = vec![0i64; natoms];
    let mut has_v = false;
    let mut seen_atoms = false;
    let mut index_of = std::collections::HashMap::with_capacity(natoms);
    while li < lines.len() {
        let head = strip(lines[li]);
        li += 1;
        if head.is_empty() {
            continue;
        }
        let section = head.clone();
        // body: skip blank lines, then lines until the next keyword line
        let mut body = Vec::new();
        while li < lines.len() {
            let l = strip(lines[li]);
            if l.is_empty() {
                if !body.is_empty() {
                    // a blank line ends the body only if the next non-blank is a keyword
                    let next = lines[li..].iter().map(|s| strip(s)).find(|s| !s.is_empty());
                    if next.map_or(true, |s| s.starts_with(|c: char| c.is_ascii_alphabetic())) {
                        break;
                    }
                }
                li += 1;
                continue;
            }
            if l.starts_with(|c: char| c.is_ascii_alphabetic()) {
                break;
            }
            body.push((li + 1, l));
            li += 1;
        }
        match section.as_str() {
            "Masses" => {
                for (ln, l) in &body {
                    let w: Vec<&str> = l.split_whitespace().collect();
                    let t: usize = w.first().and_then(|s| s.parse().ok()).unwrap_or(0);
                    if t == 0 || t > ntypes || w.len() < 2 {
                        return Err(bad(name, *ln, format!("bad Masses line `{l}`")));
                    }
                    masses[t - 1] = Some(num(w[1], *ln)?);
                }
            }
            "Atoms" => {
                seen_atoms = true;
                if body.len() != natoms {
                    return Err(bad(
                        name,
                        0,
                        format!(
                            "Atoms section has {} lines, header says {natoms}",
                            body.len()
                        ),
                    ));
                }
                for (a, (ln, l)) in body.iter().enumerate() {
                    let w: Vec<&str> = l.split_whitespace().collect();
                    if w.len() != 5 && w.len() != 8 {
                        return Err(bad(
                            name,
                            *ln,
                            "expected `id type x y z [ix iy iz]` (atom style atomic)",
                        ));
                    }
                    let id: i64 = w[0].parse().map_err(|_| bad(name, *ln, "bad atom id"))?;
                    let t: usize = w[1].parse().map_err(|_| bad(name, *ln, "bad atom type"))?;
                    if t == 0 || t > ntypes {
                        return Err(bad(name, *ln, format!("atom type {t} not in 1..={ntypes}")));
                    }
                    if index_of.insert(id, a).is_some() {
                        return Err(bad(name, *ln, format!("duplicate atom id {id}")));
                    }
                    ids[a] = id;
                    types[a] = (t - 1) as u32;
                    for k in 0..dim {
                        x[a * dim + k] = num(w[2 + k], *ln)?;
                        if w.len() == 8 {
                            image[a * dim + k] = w[5 + k]
                                .parse()
                                .map_err(|_| bad(name, *ln, "bad image flag"))?;
                        }
                    }
                }
            }
            "Velocities" => {
                has_v = true;
                if body.len() != natoms {
                    return Err(bad(
                        name,
                        0,
                        "Velocities section length differs from atom count",
                    ));
                }
                for (ln, l) in &body {
                    let w: Vec<&str> = l.split_whitespace().collect();
                    if w.len() != 4 {
                        return Err(bad(name, *ln, "expected `id vx vy vz`"));
                    }
                    let id: i64 = w[0].parse().map_err(|_| bad(name, *ln, "bad atom id"))?;
                    let a = *index_of
                        .get(&id)
                        .ok_or_else(|| bad(name, *ln, format!("velocity for unknown atom {id}")))?;
                    for k in 0..dim {
                        v[a * dim + k] = num(w[1 + k], *ln)?;
                    }
                }
            }
            s if s.starts_with("Atoms") => {
                return Err(bad(
                    name,
                    0,
                    format!("`{s}`: only atom style atomic is supported"),
                ))
            }
            _ => {} // Pair Coeffs etc.: not ours
        }
    }
    if !seen_atoms && natoms > 0 {
        return Err(bad(name, 0, "no Atoms section"));
    }
    for a in 0..natoms {
        let p = &x[a * dim..(a + 1) * dim];
        if !simbox.contains(p) {
            return Err(AtomisticError::AtomOutsideBox {
                id: ids[a],
                x: p[0],
                y: p[1],
                z: if dim == 3 { p[2] } else { 0.0 },
            });
        }
    }
    check_overlaps(&x, dim, &ids, &simbox, MIN_SEPARATION)?;
    let mut system = System::new(
        dim,
        x,
        types
            .iter()
            .map(|&t| masses[t as usize].unwrap_or(1.0))
            .collect(),
        vec![Group::Real; natoms],
        ids,
    )?;
    system.v = v;
    system.types = types;
    system.image = image;
    Ok(DataFile {
        simbox,
        system,
        masses,
        has_velocities: has_v,
    })
}

/// Error when two atoms are closer than `min` (length), with minimum image on periodic
/// dimensions. Buckets of edge `min` in a hash map: O(N).
pub fn check_overlaps(x: &[f64], dim: usize, ids: &[i64], sb: &SimBox, min: f64) -> Result<()> {
    use std::collections::HashMap;
    let n = ids.len();
    let l = sb.lengths();
    let nb: Vec<i64> = (0..dim).map(|d| (l[d] / min).ceil() as i64).collect();
    // Bucket keys wrap on periodic dimensions (an atom exactly at `hi` shares bucket 0's neighbours).
    let key = |p: &[f64]| -> [i64; 3] {
        let mut k = [0i64; 3];
        for d in 0..dim {
            k[d] = ((p[d] - sb.lo[d]) / min).floor() as i64;
            if sb.periodic[d] {
                k[d] = k[d].rem_euclid(nb[d].max(1));
            }
        }
        k
    };
    let mut map: HashMap<[i64; 3], Vec<usize>> = HashMap::with_capacity(n);
    for a in 0..n {
        map.entry(key(&x[a * dim..(a + 1) * dim]))
            .or_default()
            .push(a);
    }
    for a in 0..n {
        let pa = &x[a * dim..(a + 1) * dim];
        let ka = key(pa);
        let range = |d: usize| if d < dim { -1..=1 } else { 0..=0 };
        for dx in range(0) {
            for dy in range(1) {
                for dz in range(2) {
                    let mut k = [ka[0] + dx, ka[1] + dy, ka[2] + dz];
                    for d in 0..dim {
                        if sb.periodic[d] {
                            k[d] = k[d].rem_euclid(nb[d].max(1));
                        }
                    }
                    let Some(list) = map.get(&k) else { continue };
                    for &b in list {
                        if b <= a {
                            continue;
                        }
                        let mut r2 = 0.0;
                        for d in 0..dim {
                            let mut dd = pa[d] - x[b * dim + d];
                            if sb.periodic[d] {
                                dd -= l[d] * (dd / l[d]).round();
                            }
                            r2 += dd * dd;
                        }
                        if r2 < min * min {
                            return Err(AtomisticError::OverlappingAtoms {
                                id1: ids[a],
                                id2: ids[b],
                                r: r2.sqrt(),
                                min,
                            });
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// Atom indices ordered by id (for output in LAMMPS's `sort id` order).
fn by_id(sys: &System) -> Vec<usize> {
    let mut o: Vec<usize> = (0..sys.n_atoms()).collect();
    o.sort_by_key(|&i| sys.id[i]);
    o
}

/// A LAMMPS data file (atom style atomic, with image flags and `Velocities`), atoms sorted by
/// id, numbers written with 17 significant digits (round trip exact).
pub fn format_data(sys: &System, sb: &SimBox, masses: &[f64], title: &str) -> String {
    let dim = sys.dim;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{title}\n\n{} atoms\n{} atom types\n",
        sys.n_atoms(),
        masses.len()
    );
    let ax = ["x", "y", "z"];
    for k in 0..3 {
        let (lo, hi) = if k < dim {
            (sb.lo[k], sb.hi[k])
        } else {
            (-0.5, 0.5)
        };
        let _ = writeln!(s, "{lo:.16e} {hi:.16e} {}lo {}hi", ax[k], ax[k]);
    }
    let _ = writeln!(s, "\nMasses\n");
    for (t, m) in masses.iter().enumerate() {
        let _ = writeln!(s, "{} {m:.16e}", t + 1);
    }
    let _ = writeln!(s, "\nAtoms # atomic\n");
    let order = by_id(sys);
    for &i in &order {
        let _ = write!(s, "{} {}", sys.id[i], sys.types[i] + 1);
        for k in 0..3 {
            let xk = if k < dim { sys.x[i * dim + k] } else { 0.0 };
            let _ = write!(s, " {xk:.16e}");
        }
        for k in 0..3 {
            let ik = if k < dim { sys.image[i * dim + k] } else { 0 };
            let _ = write!(s, " {ik}");
        }
        s.push('\n');
    }
    let _ = writeln!(s, "\nVelocities\n");
    for &i in &order {
        let _ = write!(s, "{}", sys.id[i]);
        for k in 0..3 {
            let vk = if k < dim { sys.v[i * dim + k] } else { 0.0 };
            let _ = write!(s, " {vk:.16e}");
        }
        s.push('\n');
    }
    s
}

/// One extended-XYZ frame (OVITO): `Lattice`, `Origin`, `pbc`, `Properties` =
/// species (type number), pos, velo, force, id; atoms sorted by id.
pub fn format_xyz(sys: &System, sb: &SimBox, step: u64) -> String {
    let dim = sys.dim;
    let l = sb.lengths();
    let mut s = String::new();
    let _ = writeln!(s, "{}", sys.n_atoms());
    let pbc: Vec<&str> = (0..3)
        .map(|k| if k < dim && sb.periodic[k] { "T" } else { "F" })
        .collect();
    let _ = writeln!(
        s,
        "Lattice=\"{} 0 0 0 {} 0 0 0 {}\" Origin=\"{} {} {}\" pbc=\"{}\" Time={step} Properties=species:S:1:pos:R:3:velo:R:3:force:R:3:id:I:1",
        l[0], l[1], if dim == 3 { l[2] } else { 1.0 },
        sb.lo[0], sb.lo[1], if dim == 3 { sb.lo[2] } else { 0.0 },
        pbc.join(" ")
    );
    for i in by_id(sys) {
        let _ = write!(s, "{}", sys.types[i] + 1);
        for arr in [&sys.x, &sys.v, &sys.f] {
            for k in 0..3 {
                let a = if k < dim { arr[i * dim + k] } else { 0.0 };
                let _ = write!(s, " {a:.10e}");
            }
        }
        let _ = writeln!(s, " {}", sys.id[i]);
    }
    s
}

/// One LAMMPS text dump frame (`dump custom ... id type x y z vx vy vz fx fy fz`), atoms sorted
/// by id, 17 significant digits.
pub fn format_dump(sys: &System, sb: &SimBox, step: u64) -> String {
    let dim = sys.dim;
    let mut s = String::new();
    let bc: Vec<&str> = (0..3)
        .map(|k| {
            if k < dim && sb.periodic[k] {
                "pp"
            } else {
                "ff"
            }
        })
        .collect();
    let _ = writeln!(
        s,
        "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS {}",
        sys.n_atoms(),
        bc.join(" ")
    );
    for k in 0..3 {
        let (lo, hi) = if k < dim {
            (sb.lo[k], sb.hi[k])
        } else {
            (-0.5, 0.5)
        };
        let _ = writeln!(s, "{lo:.16e} {hi:.16e}");
    }
    let _ = writeln!(s, "ITEM: ATOMS id type x y z vx vy vz fx fy fz");
    for i in by_id(sys) {
        let _ = write!(s, "{} {}", sys.id[i], sys.types[i] + 1);
        for arr in [&sys.x, &sys.v, &sys.f] {
            for k in 0..3 {
                let a = if k < dim { arr[i * dim + k] } else { 0.0 };
                let _ = write!(s, " {a:.16e}");
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "LAMMPS data file\n\n2 atoms\n1 atom types\n\n0 10 xlo xhi\n0 10 ylo yhi\n0 10 zlo zhi\n\nMasses\n\n1 2.5\n\nAtoms # atomic\n\n1 1 1.0 1.0 1.0 0 0 0\n2 1 2.0 1.0 1.0 1 0 -1\n\nVelocities\n\n2 0.5 0 0\n1 -0.5 0 0\n";

    #[test]
    fn round_trip() {
        let d = parse_data(SMALL, "small", 3).expect("valid");
        assert_eq!(d.system.n_atoms(), 2);
        assert_eq!(d.system.mass, vec![2.5, 2.5]);
        assert_eq!(d.system.v[0], -0.5);
        assert_eq!(d.system.image[3..6], [1, 0, -1]);
        let text = format_data(&d.system, &d.simbox, &[2.5], "t");
        let e = parse_data(&text, "again", 3).expect("valid");
        assert_eq!(e.system, d.system);
    }

    #[test]
    fn outside_and_overlap_are_errors() {
        let out = SMALL.replace("2 1 2.0 1.0 1.0", "2 1 12.0 1.0 1.0");
        let e = parse_data(&out, "o", 3).expect_err("outside");
        assert!(
            e.to_string().contains("atom 2") && e.to_string().contains("outside"),
            "{e}"
        );
        let ov = SMALL.replace("2 1 2.0 1.0 1.0", "2 1 1.0 1.0 1.00000001");
        let e = parse_data(&ov, "o", 3).expect_err("overlap");
        assert!(e.to_string().contains("overlap"), "{e}");
        // overlap through the periodic boundary
        let ov = SMALL
            .replace("1 1 1.0 1.0 1.0", "1 1 0.0 1.0 1.0")
            .replace("2 1 2.0 1.0 1.0", "2 1 10.0 1.0 1.0");
        assert!(parse_data(&ov, "o", 3).is_err());
        let bad = SMALL.replace("1 1 1.0 1.0 1.0", "1 1 x 1.0 1.0");
        let e = parse_data(&bad, "b", 3).expect_err("number");
        assert!(e.to_string().contains("line"), "{e}");
    }
}
