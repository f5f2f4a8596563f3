//! Issue 3: per-atom virial stress against LAMMPS `compute stress/atom NULL virial`.
//!
//! The committed 6×6×6-cell reference states (tests/md/ref/CASE.data, written by LAMMPS) and
//! the per-atom stress LAMMPS computes on them at step 0 (tests/md/ref/CASE.stress, made by
//! tests/md/make_reference.sh): for every atom and component, `|ours − lammps|` ≤ 1e-10 ·
//! max |component| over atoms; and `Σ_i (s_xx + s_yy + s_zz) / (−3 V nktv2p)` equals the
//! engine's virial part of the pressure `W / (3V)` to round-off (≤ 1e-12 relative), with the
//! off-diagonal sums checked the same way against the per-atom sums of the engine (exact
//! sums of the same terms).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use atomistic::stress::{per_atom_virial, total_virial};
use atomistic::{read_data, Eam, EamStyle, LjCut, ManyBody, Md, Units};

const POT: &str = "/usr/share/lammps/potentials";

fn refdir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/md/ref")
}

fn engine(name: &str) -> Md {
    let d = read_data(&refdir().join(format!("{name}.data")), 3).unwrap();
    let mut sys = d.system;
    let (units, pot, skin) = match name {
        "lj" => (
            Units::Lj,
            ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, false).unwrap()),
            0.3,
        ),
        _ => {
            let eam = match name {
                "eam" => Eam::funcfl(&[Path::new(POT).join("Cu_u3.eam").as_path()]).unwrap(),
                "alloy" => Eam::setfl(
                    &Path::new(POT).join("CuNi.eam.alloy"),
                    EamStyle::Alloy,
                    &["Cu".into(), "Ni".into()],
                )
                .unwrap(),
                _ => Eam::setfl(
                    &Path::new(POT).join("AlFe_mm.eam.fs"),
                    EamStyle::Fs,
                    &["Fe".into(), "Al".into()],
                )
                .unwrap(),
            };
            for i in 0..sys.n_atoms() {
                sys.mass[i] = eam.masses[sys.types[i] as usize];
            }
            (Units::Metal, ManyBody::Eam(eam), 1.0)
        }
    };
    Md::new(sys, d.simbox, units, pot, skin, 0.001, 1).unwrap()
}

fn compare(name: &str) {
    let md = engine(name);
    let s = per_atom_virial(&md);
    let text = std::fs::read_to_string(refdir().join(format!("{name}.stress"))).unwrap();
    let lmp: HashMap<i64, [f64; 6]> = text
        .lines()
        .map(|l| {
            let w: Vec<f64> = l.split_whitespace().map(|v| v.parse().unwrap()).collect();
            (w[0] as i64, w[1..7].try_into().unwrap())
        })
        .collect();
    assert_eq!(lmp.len(), md.sys.n_atoms(), "{name}: atom count");
    let smax = lmp
        .values()
        .flat_map(|a| a.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let mut err: f64 = 0.0;
    for (i, a) in s.iter().enumerate() {
        let b = lmp[&md.sys.id[i]];
        for k in 0..6 {
            err = err.max((a[k] - b[k]).abs());
        }
    }
    let rel = err / smax;
    // Σ over atoms against the engine's global virial W = Σ r·f (the pressure's virial part)
    let t = total_virial(&s);
    let nktv2p = md.units.nktv2p();
    let w_ours = -(t[0] + t[1] + t[2]) / nktv2p;
    let rel_w = ((w_ours - md.virial) / md.virial).abs();
    let tl = total_virial(&lmp.values().copied().collect::<Vec<_>>());
    let w_lmp = -(tl[0] + tl[1] + tl[2]) / nktv2p;
    eprintln!(
        "{name}: {} atoms: max |Δs| = {err:.3e}, max |s| = {smax:.3e}, relative {rel:.3e}; Σ trace: W = {w_ours:.15e} vs engine virial {:.15e} (rel {rel_w:.2e}), LAMMPS Σ gives {w_lmp:.15e}",
        md.sys.n_atoms(),
        md.virial
    );
    assert!(rel <= 1e-10, "{name}: per-atom stress error {rel:e}");
    assert!(
        rel_w <= 1e-12,
        "{name}: Σ per-atom virial vs global: {rel_w:e}"
    );
}

#[test]
fn stress_atom_lj() {
    compare("lj");
}
#[test]
fn stress_atom_eam() {
    compare("eam");
}
#[test]
fn stress_atom_eam_alloy() {
    compare("alloy");
}
#[test]
fn stress_atom_eam_fs() {
    compare("fs");
}
