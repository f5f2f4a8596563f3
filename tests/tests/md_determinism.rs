//! Issue 3: 1 thread vs 2 threads give identical bytes of the final state (DESIGN §9).

use std::path::Path;
use std::process::Command;

use atp_tests::atp_bin as atp;

fn final_state(dir: &Path, pair: &str, units: &str, lattice: &str, threads: usize) -> Vec<u8> {
    let scene = dir.join(format!("s{threads}.toml"));
    std::fs::write(
        &scene,
        format!("units = \"{units}\"\nthreads = {threads}\n[time]\ndt = 0.002\nsteps = 200\n[output]\nthermo_every = 100\nwrite_data = \"final.data\"\n[md]\nregion = [0, 8, 0, 8, 0, 8]\ntemperature = 1.44\nseed = 5\nlattice = {lattice}\npotential = {pair}\n"),
    )
    .unwrap();
    let out = dir.join(format!("o{threads}"));
    let o = Command::new(atp())
        .arg("md-run")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
        .output()
        .expect("run atp");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out.join("final.data")).unwrap()
}

fn check(name: &str, pair: &str, units: &str, lattice: &str) {
    let d = std::env::temp_dir().join(format!("atp-md-det-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let a = final_state(&d, pair, units, lattice, 1);
    let b = final_state(&d, pair, units, lattice, 2);
    assert!(a == b, "{name}: 1 and 2 threads differ");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn lj_one_vs_two_threads_identical_bytes() {
    check(
        "lj",
        r#"{ style = "lj", cutoff = 2.5 }"#,
        "lj",
        r#"{ style = "fcc", scale = 0.8442 }"#,
    );
}

#[test]
fn eam_one_vs_two_threads_identical_bytes() {
    if !Path::new("/usr/share/lammps/potentials/Cu_u3.eam").exists() {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "lammps-data missing in CI"
        );
        eprintln!("SKIP: /usr/share/lammps/potentials/Cu_u3.eam missing (install lammps-data)");
        return;
    }
    check(
        "eam",
        r#"{ style = "eam", file = "Cu_u3.eam" }"#,
        "metal",
        r#"{ style = "fcc", scale = 3.615 }"#,
    );
}

/// The summary of each shipped md-run bench scene (issue-10 layout) equals, in every field but the
/// timings, the one the 1d231e2 binary wrote on the pre-issue-10 file (tests/legacy/md, made by
/// tests/legacy/make.sh solo).
#[test]
fn bench_scenes_give_the_1d231e2_summaries() {
    let root = atp_tests::workspace_root();
    for name in ["lj-bench", "eam-bench"] {
        if name == "eam-bench" && !Path::new("/usr/share/lammps/potentials/Cu_u3.eam").exists() {
            assert!(
                std::env::var("ATP_CI").as_deref() != Ok("1"),
                "lammps-data missing in CI"
            );
            eprintln!("SKIP: {name}: /usr/share/lammps/potentials/Cu_u3.eam missing (install lammps-data)");
            continue;
        }
        let d = std::env::temp_dir().join(format!("atp-md-legacy-{name}-{}", std::process::id()));
        let o = Command::new(atp())
            .arg("md-run")
            .arg(root.join(format!("scenes/md/{name}.toml")))
            .arg("--out")
            .arg(&d)
            .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
            .output()
            .expect("run atp");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{name}: {err}");
        assert!(!err.contains("pre-issue-10"), "{name}: {err}");
        let read = |p: &Path| -> serde_json::Value {
            let mut v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
            for k in ["wall_s", "atom_steps_per_s", "timings"] {
                v.as_object_mut().map(|o| o.remove(k));
            }
            v
        };
        let new = read(&d.join("summary.json"));
        let old = read(&root.join(format!("tests/legacy/md/{name}.json")));
        assert_eq!(new, old, "{name}: summary differs from 1d231e2's");
        eprintln!(
            "{name}: atoms, steps, threads, list_builds and {} thermo rows equal to 1d231e2's",
            new["thermo"].as_array().map_or(0, Vec::len)
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
