//! An atom that crosses a non-periodic face of the box stops the run with one error naming it (LAMMPS:
//! "Lost atoms"), instead of being binned into the edge cell while the run goes on. A padded box with the
//! same kick runs on.

use atomistic::{AtomisticError, Group, Lattice, LjCut, ManyBody, Md, System, Units};

/// A 2D hex patch, `p f p`, atoms in y ∈ [0, 6] of a box padded by `pad` (length) in y; atom 1 is given
/// velocity `kick` along −y.
fn engine(pad: f64, kick: f64) -> Md {
    let lat = Lattice::from_lammps("hex", 0.9, Units::Lj).unwrap();
    let (sb, x) = lat
        .fill_region(
            [0.0, 8.0, -pad, 6.0 + pad, -0.5, 0.5],
            Some([0.0, 8.0, 0.0, 6.0, -0.5, 0.5]),
            [true, false, true],
        )
        .unwrap();
    let n = x.len() / 2;
    let mut sys = System::new(
        2,
        x,
        vec![1.0; n],
        vec![Group::Real; n],
        (1..=n as i64).collect(),
    )
    .unwrap();
    // Atom with id 1 is the first created: on the y = 0 row.
    assert!(sys.x[1].abs() < 1e-12, "atom 1 sits on the lowest row");
    sys.v[1] = -kick;
    let lj = ManyBody::LjCut(LjCut::new(1, 1.0, 1.0, 2.5, false).unwrap());
    Md::new(sys, sb, Units::Lj, lj, 0.3, 0.005, 1).unwrap()
}

fn run(md: &mut Md, steps: usize) -> Result<(), AtomisticError> {
    for _ in 0..steps {
        md.step(false)?;
    }
    Ok(())
}

#[test]
fn an_atom_leaving_a_non_periodic_face_is_an_error_naming_it() {
    // Tight box (the lowest row on the face): the kicked atom leaves within a few steps.
    let mut md = engine(0.0, 20.0);
    match run(&mut md, 20) {
        Err(e @ AtomisticError::LostAtom { id: 1, .. }) => {
            let msg = e.to_string();
            assert!(
                msg.starts_with("lost atom 1:") && !msg.contains('\n'),
                "{msg}"
            );
        }
        other => panic!("expected LostAtom for atom 1, got {other:?}"),
    }
    // Padded by 3σ: over the same 20 steps (0.1 τ) the kicked atom travels < 2σ and stays inside.
    let mut md = engine(3.0, 20.0);
    run(&mut md, 20).expect("padded box keeps every atom");
}
