//! Accuracy of the chain1d vertical slice (in-memory transport): the numbers README.md promises.

use atp_tests::{atp, metric, run_ok, scene, TempDir};

fn reflected(name: &str, sets: &[&str]) -> f64 {
    let dir = TempDir::new(name);
    let mut extra = vec!["--memory"];
    for s in sets {
        extra.extend(["--set", s]);
    }
    let s = run_ok(&scene("chain1d.toml"), dir.path(), &extra);
    assert_eq!(
        s["steps"].as_u64(),
        Some(400),
        "chain1d runs 400 steps: {s}"
    );
    let r = metric(&s, "reflected_energy_fraction");
    eprintln!("{name}: reflected_energy_fraction = {r:e}");
    // The bus's share of the run: a fraction, measured over the rounds.
    let share = s["bus_share"].as_f64().expect("bus_share");
    let rounds = s["bus_rounds_measured"].as_u64().unwrap_or(0);
    eprintln!("{name}: bus_share = {share:.3} over {rounds} rounds");
    assert!(rounds > 0 && (0.0..1.0).contains(&share), "{s}");
    r
}

#[test]
fn exact_thk_kernel_reflects_at_most_1e_4_of_the_energy() {
    let r = reflected("metrics-exact", &[]);
    assert!(
        r <= 1e-4,
        "exact THK kernel: reflected energy fraction {r:e} > 1e-4"
    );
}

#[test]
fn fixed_boundary_reflects_at_least_99_percent_of_the_energy() {
    let r = reflected("metrics-fixed", &["boundary.type=fixed"]);
    assert!(r >= 0.99, "fixed boundary: reflected energy fraction {r:e} < 0.99 (the metric does not see reflections)");
}

#[test]
fn numeric_velocity_kernel_truncated_at_t_c_10_reflects_at_most_1e_3() {
    let r = reflected(
        "metrics-numeric",
        &[
            "boundary.kernel=numeric",
            "boundary.form=velocity",
            "boundary.t_c=10",
        ],
    );
    assert!(
        r <= 1e-3,
        "numeric velocity-form kernel, t_c = 10: reflected energy fraction {r:e} > 1e-3"
    );
}

#[test]
fn displacement_form_truncated_at_t_c_3_is_refused_naming_boundary_t_c() {
    let dir = TempDir::new("metrics-displacement");
    let o = atp([
        "run".as_ref(),
        scene("chain1d.toml").as_os_str(),
        "--out".as_ref(),
        dir.path().as_os_str(),
        "--memory".as_ref(),
        "--set".as_ref(),
        "boundary.form=displacement".as_ref(),
        "--set".as_ref(),
        "boundary.t_c=3".as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "expected exit 2 (bad input), got {}; stderr: {err}",
        o.status
    );
    assert!(
        err.contains("boundary.t_c"),
        "the error should name `boundary.t_c`: {err}"
    );
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "expected one line on stderr: {err}"
    );
    assert!(
        !dir.join("summary.json").exists(),
        "a refused scene must not write summary.json"
    );
}

#[test]
fn coupled_md_displacements_match_full_md_within_1_percent() {
    let reference = TempDir::new("metrics-fullmd");
    run_ok(
        &scene("chain1d-fullmd.toml"),
        reference.path(),
        &["--memory"],
    );
    let dir = TempDir::new("metrics-coupled-vs-fullmd");
    let refdir = reference.path().to_str().expect("utf-8 temp dir");
    let s = run_ok(
        &scene("chain1d.toml"),
        dir.path(),
        &["--memory", "--reference", refdir],
    );
    let e = metric(&s, "md_displacement_rel_l2");
    eprintln!("md_displacement_rel_l2 = {e:e}");
    assert!(
        e.is_finite() && e <= 0.01,
        "coupled vs full MD: md displacement rel L2 {e:e} > 0.01"
    );
}
