//! OVITO / ParaView files (issue 16): the md role's extended-XYZ trajectory (`output.atoms_every`), `atp
//! export RECORDING --to extxyz|vtu|csv`, and the continuum-run's PVD series, each opened by a real reader
//! (`ase.io.read`, `meshio.read`) in `tests/check_outputs.py` and its values checked against the
//! recording (decoded by python/atp_mcap) or the run's summary. The role's trajectory and the export's
//! are the same bytes but for the role's per-atom energies (`pe`: Σ pe equals the reported potential
//! energy, checked in Python too), which the recording does not carry.
//!
//! Needs python3 with `mcap`, `numpy`, `ase` and `meshio` (.ci/run installs them); without them the
//! Python checks skip with a message, and fail when `ATP_CI=1`.

use atp_tests::{atp, fixture, run_ok, scene, workspace_root, TempDir};
use std::path::Path;
use std::process::Command;

fn readers_ready() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import mcap, numpy, ase, meshio"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "ATP_CI=1 but `python3 -c 'import mcap, numpy, ase, meshio'` fails: `pip install ./python ase meshio`"
        );
        eprintln!("SKIP the reader checks: `python3 -c 'import mcap, numpy, ase, meshio'` fails");
    }
    ok
}

fn check(args: &[&std::ffi::OsStr]) {
    let o = Command::new("python3")
        .arg(fixture("check_outputs.py"))
        .args(args)
        .env("PYTHONPATH", workspace_root().join("python"))
        .output()
        .unwrap_or_else(|e| panic!("cannot start python3: {e}"));
    assert!(
        o.status.success(),
        "check_outputs.py {args:?} failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    eprint!("{}", String::from_utf8_lossy(&o.stdout));
}

fn export(mcap: &Path, to: &str, out: &Path) {
    let o = atp([
        "export".as_ref(),
        mcap.as_os_str(),
        "--to".as_ref(),
        to.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(
        o.status.success(),
        "atp export --to {to}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// An extended-XYZ text with the md role's per-atom energies removed: `:pe:R:1` from `Properties`, the
/// comment line's `pe_*` keys (written last) and every atom line's last column.
fn without_pe(text: &str) -> String {
    let mut out = String::new();
    let mut lines = text.lines();
    while let Some(count) = lines.next() {
        let n: usize = count.trim().parse().expect("an atom count line");
        let header = lines.next().expect("a comment line");
        let header = header.replacen(":pe:R:1", "", 1);
        let header = header.split(" pe_ghosts=").next().unwrap_or_default();
        out += &format!("{count}\n{header}\n");
        for _ in 0..n {
            let atom = lines.next().expect("an atom line");
            out += atom.rsplit_once(' ').expect("columns").0;
            out.push('\n');
        }
    }
    out
}

#[test]
fn the_md_role_writes_the_trajectory_that_export_writes_and_ase_reads_it() {
    let dir = TempDir::new("outputs-xyz");
    let cache = format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display());
    let ready = readers_ready();
    // Through the supervisor and Zenoh (thermal strip: per-atom temperatures are not all zero), and in
    // memory (the chain, 1D); 12 and 30 steps are not multiples of `every`: the last frame is written.
    // The Fe slab (3D, metal units: per-atom temperatures in K through mvv2e), in memory, 3 steps.
    for (name, every, steps, memory) in [
        ("lattice2d-thermal", 5u64, 12u64, false),
        ("chain1d", 7, 30, true),
        ("fe-strip", 2, 3, true),
    ] {
        let out = dir.join(name);
        let (e, s) = (
            format!("output.atoms_every={every}"),
            format!("time.steps={steps}"),
        );
        let mut extra = vec!["--set", &e, "--set", &s, "--set", &cache];
        if memory {
            extra.push("--memory");
        }
        run_ok(&scene(&format!("{name}.toml")), &out, &extra);
        let xyz = out.join("atoms.xyz");
        let role = std::fs::read(&xyz).unwrap_or_else(|e| panic!("{}: {e}", xyz.display()));
        let frames = String::from_utf8_lossy(&role).matches("Lattice=").count() as u64;
        assert_eq!(
            frames,
            steps / every + 1 + u64::from(steps % every != 0),
            "{name}"
        );
        let exp = dir.join(&format!("{name}-export"));
        let mcap = out.join("run.mcap");
        export(&mcap, "extxyz", &exp);
        let exported = std::fs::read(exp.join("atoms.xyz")).expect("exported atoms.xyz");
        // The role's file has the per-atom energies the recording does not carry; without them the two
        // are the same bytes.
        let role_text = String::from_utf8_lossy(&role);
        assert!(
            role_text.contains(":temperature:R:1:pe:R:1 ") && role_text.contains(" pe_reference="),
            "{name}: the md role's atoms.xyz has no pe column"
        );
        assert!(
            without_pe(&role_text) == String::from_utf8_lossy(&exported),
            "{name}: the md role's atoms.xyz without pe and atp export's differ"
        );
        // Species: the slab's element (OVITO colours and sizes atoms by it), X for the model lattices.
        let species = if name == "fe-strip" { "Fe " } else { "X " };
        let text = String::from_utf8_lossy(&role);
        let first_atom = text.lines().nth(2).unwrap_or_default();
        assert!(first_atom.starts_with(species), "{name}: {first_atom}");
        if ready {
            let every_s = every.to_string();
            check(&[
                "extxyz".as_ref(),
                mcap.as_os_str(),
                xyz.as_os_str(),
                every_s.as_ref(),
                "pe".as_ref(),
            ]);
            check(&[
                "extxyz".as_ref(),
                mcap.as_os_str(),
                exp.join("atoms.xyz").as_os_str(),
                every_s.as_ref(),
            ]);
        }
        if name == "lattice2d-thermal" {
            export(&mcap, "vtu", &exp);
            export(&mcap, "csv", &exp);
            if ready {
                check(&["vtu".as_ref(), mcap.as_os_str(), exp.as_os_str()]);
                check(&[
                    "csv".as_ref(),
                    mcap.as_os_str(),
                    exp.join("steps.csv").as_os_str(),
                ]);
            }
        }
    }
    // Off by default: no file.
    let out = dir.join("off");
    run_ok(
        &scene("chain1d.toml"),
        &out,
        &["--set", "time.steps=3", "--memory"],
    );
    assert!(!out.join("atoms.xyz").exists());
}

#[test]
fn the_continuum_run_writes_a_pvd_series_that_meshio_follows() {
    let dir = TempDir::new("outputs-pvd");
    let (ascii, binary) = (dir.join("ascii"), dir.join("binary"));
    for (out, bin) in [(&ascii, "false"), (&binary, "true")] {
        let b = format!("output.vtu_binary={bin}");
        let o = atp([
            "continuum-run".as_ref(),
            scene("continuum/copper_wall.toml").as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--set".as_ref(),
            "time.t_end=2e-6".as_ref(),
            "--set".as_ref(),
            "output.vtu_every=10".as_ref(),
            "--set".as_ref(),
            b.as_ref(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let pvd = std::fs::read_to_string(out.join("particles.pvd")).expect("particles.pvd");
        assert_eq!(pvd.matches("<DataSet").count(), 15, "{pvd}");
    }
    if readers_ready() {
        check(&["pvd".as_ref(), ascii.as_os_str()]);
        check(&["pvd".as_ref(), binary.as_os_str()]);
        check(&["vtu-binary".as_ref(), ascii.as_os_str(), binary.as_os_str()]);
    }
}

#[test]
fn bad_export_and_output_input_is_one_line_and_exit_2() {
    let dir = TempDir::new("outputs-bad");
    let out = dir.join("run");
    run_ok(
        &scene("chain1d.toml"),
        &out,
        &["--set", "time.steps=2", "--memory"],
    );
    let mcap = out.join("run.mcap");
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (
            vec![
                "export".into(),
                mcap.clone().into(),
                "--to".into(),
                "pdb".into(),
            ],
            "--to pdb: expected extxyz, vtu or csv",
        ),
        (
            vec!["export".into(), mcap.clone().into()],
            "--to extxyz|vtu|csv is required",
        ),
        (
            vec![
                "export".into(),
                dir.join("nope.mcap").into(),
                "--to".into(),
                "csv".into(),
            ],
            "nope.mcap",
        ),
        (
            vec![
                "run".into(),
                scene("chain1d.toml").into(),
                "--out".into(),
                dir.join("x").into(),
                "--set".into(),
                "output.atoms_every=-1".into(),
            ],
            "output.atoms_every",
        ),
        (
            vec![
                "run".into(),
                scene("chain1d.toml").into(),
                "--out".into(),
                dir.join("y").into(),
                "--set".into(),
                "output.atoms_evry=1".into(),
            ],
            "atoms_evry",
        ),
    ];
    for (args, want) in cases {
        let o = atp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // An all-atom recording has no particles to export as VTU.
    let full = dir.join("full");
    run_ok(
        &scene("chain1d-fullmd.toml"),
        &full,
        &["--set", "time.steps=2", "--memory"],
    );
    let o = atp([
        "export".as_ref(),
        full.join("run.mcap").as_os_str(),
        "--to".as_ref(),
        "vtu".as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no particles"), "{err}");
}
