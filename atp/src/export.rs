//! `atp export RECORDING --to extxyz|vtu|csv [--out DIR]`: a finished (or interrupted) recording turned
//! into the files OVITO, ParaView and spreadsheets read (README "Exports").
//!
//! - `extxyz`: `DIR/atoms.xyz`, the atoms of Ω_md ([`crate::extxyz`]) at the frames the md role writes
//!   for the recording's `output.atoms_every` (every particle step when it is 0): the same bytes as the
//!   role's own `atoms.xyz`.
//! - `vtu`: `DIR/coarse_NNNNNN.vtu` per `coarse(n)` (t_n) — the particles of the coarse set (the ones the
//!   recording carries: those whose supports reach the ghosts and boundary atoms) as VTK_VERTEX cells at
//!   their reference positions, point data `d` (coefficients), `v`, `a` and, in thermal scenes,
//!   `temperature` — and `DIR/coarse.pvd`, the series with its time values.
//! - `csv`: `DIR/steps.csv`, one row per particle step k = 0..: the state at t_k — the MD region's
//!   energies (`setup/md` for k = 0, else `md_out(k−1)`) and the particles' kinetic and strain energy
//!   (`coarse(k)`; empty where the recording has none).

use bus::recorder::Recording;
use schemas::{decode, Coarse, Envelope, MdOut, SetupBridge, SetupContinuum, SetupMd, Topic};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The PVD series of `(time, file)` (ParaView: File → Open the .pvd).
pub fn pvd(entries: &[(f64, String)]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (t, f) in entries {
        let _ = writeln!(
            s,
            "    <DataSet timestep=\"{t:?}\" group=\"\" part=\"0\" file=\"{f}\"/>"
        );
    }
    s += "  </Collection>\n</VTKFile>\n";
    s
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

struct Decoded {
    setup_md: Option<SetupMd>,
    setup_c: Option<SetupContinuum>,
    setup_b: Option<SetupBridge>,
    md_out: BTreeMap<u64, (f64, MdOut)>,
    coarse: BTreeMap<u64, (f64, Coarse)>,
}

fn decoded(rec: &Recording) -> Result<Decoded, String> {
    let run = rec
        .run_id()
        .ok_or("the recording has no run id")?
        .to_string();
    let mut d = Decoded {
        setup_md: None,
        setup_c: None,
        setup_b: None,
        md_out: BTreeMap::new(),
        coarse: BTreeMap::new(),
    };
    let err = |e: schemas::CodecError| e.to_string();
    for m in &rec.messages {
        match m.topic {
            Topic::SetupMd => d.setup_md = Some(decode(m.topic, &run, &m.bytes).map_err(err)?.1),
            Topic::SetupContinuum => {
                d.setup_c = Some(decode(m.topic, &run, &m.bytes).map_err(err)?.1)
            }
            Topic::SetupBridge => d.setup_b = Some(decode(m.topic, &run, &m.bytes).map_err(err)?.1),
            Topic::MdOut => {
                let (e, b): (Envelope, MdOut) = decode(m.topic, &run, &m.bytes).map_err(err)?;
                d.md_out.insert(e.step, (e.time, b));
            }
            Topic::Coarse => {
                let (e, b): (Envelope, Coarse) = decode(m.topic, &run, &m.bytes).map_err(err)?;
                d.coarse.insert(e.step, (e.time, b));
            }
            _ => {}
        }
    }
    Ok(d)
}

/// `atp export`: writes the files of `to` into `out`; returns what it wrote, for the one line printed.
pub fn export(recording: &Path, to: &str, out: &Path) -> Result<String, (String, u8)> {
    let bad = |s: String| (s, 2u8);
    if !["extxyz", "vtu", "csv"].contains(&to) {
        return Err(bad(format!("--to {to}: expected extxyz, vtu or csv")));
    }
    let rec = bus::recorder::read_recording(recording).map_err(bad)?;
    let text = rec.scene().ok_or_else(|| {
        bad(format!(
            "{}: the recording has no scene attachment",
            recording.display()
        ))
    })?;
    let sc = crate::scene::parse_attachment(&text, "scene attachment").map_err(|e| bad(e.0))?;
    let d = decoded(&rec).map_err(|e| bad(format!("{}: {e}", recording.display())))?;
    std::fs::create_dir_all(out).map_err(|e| bad(format!("{}: {e}", out.display())))?;
    let io = |e: String| (e, 1u8);
    match to {
        "extxyz" => {
            let setup = d.setup_md.as_ref().ok_or_else(|| {
                bad(format!(
                    "{}: no setup/md (a continuum-only recording has no atoms)",
                    recording.display()
                ))
            })?;
            let every = match sc.output.atoms_every {
                0 => 1,
                k => k,
            };
            let units = match setup.units {
                schemas::Units::Lj => "lj",
                schemas::Units::Metal => "metal",
            };
            let species = crate::components::species(&sc);
            let a = crate::extxyz::Atoms {
                setup,
                kb: crate::components::kinetic_kb(&sc),
                units,
                species: &species,
            };
            let mut s = crate::extxyz::frame(
                &a,
                0,
                0.0,
                &setup.u0,
                &setup.v0,
                &setup.f0_interior,
                &setup.energy0,
                None,
            )
            .map_err(bad)?;
            let mut frames = 1;
            for (&n, (time, o)) in &d.md_out {
                if crate::extxyz::wanted(n + 1, every, sc.time.steps) {
                    s += &crate::extxyz::frame(
                        &a,
                        n + 1,
                        *time,
                        &o.u,
                        &o.v,
                        &o.f_interior,
                        &o.energy,
                        None,
                    )
                    .map_err(bad)?;
                    frames += 1;
                }
            }
            let p = out.join("atoms.xyz");
            write(&p, &s).map_err(io)?;
            Ok(format!(
                "{frames} frames of {} atoms to {}",
                setup.atom_id.len(),
                p.display()
            ))
        }
        "vtu" => {
            let (c, b) = match (&d.setup_c, &d.setup_b) {
                (Some(c), Some(b)) => (c, b),
                _ => {
                    return Err(bad(format!(
                        "{}: no setup/continuum and setup/bridge (an all-atom recording has no particles)",
                        recording.display()
                    )))
                }
            };
            let dim = c.dim as usize;
            let mut series = Vec::new();
            for (&n, (time, co)) in &d.coarse {
                let name = format!("coarse_{n:06}.vtu");
                write(&out.join(&name), &coarse_vtu(c, b, co, dim).map_err(bad)?).map_err(io)?;
                series.push((*time, name));
            }
            write(&out.join("coarse.pvd"), &pvd(&series)).map_err(io)?;
            Ok(format!(
                "{} VTU files of {} particles and {}",
                series.len(),
                b.coarse_set.len(),
                out.join("coarse.pvd").display()
            ))
        }
        _ => {
            let mut s = String::from(
                "step,time,md_kinetic,md_potential_interior,md_potential_boundary,md_total,continuum_kinetic,continuum_strain\n",
            );
            let dt = sc.time.dt;
            let last = d
                .md_out
                .keys()
                .next_back()
                .map(|n| n + 1)
                .max(d.coarse.keys().next_back().copied())
                .unwrap_or(0);
            let mut rows = 0;
            for k in 0..=last {
                let e = if k == 0 {
                    d.setup_md.as_ref().map(|s| s.energy0)
                } else {
                    d.md_out.get(&(k - 1)).map(|o| o.1.energy)
                };
                let c = d.coarse.get(&k).map(|c| &c.1);
                if e.is_none() && c.is_none() {
                    continue;
                }
                let f = |x: Option<f64>| x.map(|v| format!("{v:?}")).unwrap_or_default();
                let _ = writeln!(
                    s,
                    "{k},{:?},{},{},{},{},{},{}",
                    k as f64 * dt,
                    f(e.map(|e| e.kinetic)),
                    f(e.map(|e| e.potential_interior)),
                    f(e.map(|e| e.potential_boundary)),
                    f(e.map(|e| e.total())),
                    f(c.map(|c| c.kinetic)),
                    f(c.map(|c| c.strain)),
                );
                rows += 1;
            }
            let p = out.join("steps.csv");
            write(&p, &s).map_err(io)?;
            Ok(format!("{rows} rows to {}", p.display()))
        }
    }
}

fn coarse_vtu(
    c: &SetupContinuum,
    b: &SetupBridge,
    co: &Coarse,
    dim: usize,
) -> Result<String, String> {
    let n = b.coarse_set.len();
    for (what, v) in [("d", &co.d), ("v", &co.v), ("a", &co.a)] {
        if v.len() != n * dim {
            return Err(format!(
                "coarse.{what} has {} values for {n} particles of dim {dim}",
                v.len()
            ));
        }
    }
    let np = c.x.len() / dim.max(1);
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>\n",
    );
    let _ = writeln!(
        s,
        "<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">"
    );
    for &i in &b.coarse_set {
        let i = i as usize;
        if i >= np {
            return Err(format!("coarse set names particle {i} of {np}"));
        }
        let x: Vec<f64> = (0..3)
            .map(|k| if k < dim { c.x[i * dim + k] } else { 0.0 })
            .collect();
        let _ = writeln!(s, "{:?} {:?} {:?}", x[0], x[1], x[2]);
    }
    s += "</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
    for i in 0..n {
        let _ = write!(s, "{i} ");
    }
    s += "\n</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
    for i in 0..n {
        let _ = write!(s, "{} ", i + 1);
    }
    s += "\n</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
    for _ in 0..n {
        s += "1 ";
    }
    s += "\n</DataArray>\n</Cells>\n<PointData>\n";
    for (name, v) in [("d", &co.d), ("v", &co.v), ("a", &co.a)] {
        let _ = writeln!(
            s,
            "<DataArray type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\" format=\"ascii\">"
        );
        for i in 0..n {
            let x: Vec<f64> = (0..3)
                .map(|k| if k < dim { v[i * dim + k] } else { 0.0 })
                .collect();
            let _ = writeln!(s, "{:?} {:?} {:?}", x[0], x[1], x[2]);
        }
        s += "</DataArray>\n";
    }
    if co.temperature.len() == n {
        s += "<DataArray type=\"Float64\" Name=\"temperature\" format=\"ascii\">\n";
        for t in &co.temperature {
            let _ = write!(s, "{t:?} ");
        }
        s += "\n</DataArray>\n";
    }
    s += "</PointData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
    Ok(s)
}
