//! Issue 3: 1 thread vs 2 threads give identical bytes of the final state (DESIGN §9).

use std::path::Path;
use std::process::Command;

use atp_tests::atp_bin as atp;

fn final_state(dir: &Path, pair: &str, units: &str, lattice: &str, threads: usize) -> Vec<u8> {
    let scene = dir.join(format!("s{threads}.toml"));
    std::fs::write(
        &scene,
        format!("units = \"{units}\"\n[md]\nlattice = {lattice}\nregion = [0, 8, 0, 8, 0, 8]\nvelocity = {{ temperature = 1.44, seed = 5 }}\npair = {pair}\ntimestep = 0.002\nsteps = 200\nthermo_every = 100\nthreads = {threads}\nwrite_data = \"final.data\"\n"),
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
        r#"{ style = "lj/cut", cutoff = 2.5 }"#,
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
