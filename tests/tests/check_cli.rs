//! `atp check` (issue 10): every shipped scene resolves, names the roles and components it composes, and
//! lists every key with its value, unit and doc line (`(default)` where it is the default, `(unused)` where
//! the scene's components do not read it); a bad scene is one line on stderr and exit 2.

use atp_tests::{atp, workspace_root};

fn shipped_scenes() -> Vec<std::path::PathBuf> {
    let mut v = vec![];
    let mut dirs = vec![workspace_root().join("scenes")];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

#[test]
fn every_shipped_scene_checks() {
    let scenes = shipped_scenes();
    assert!(scenes.len() >= 18, "{} scenes", scenes.len());
    for p in scenes {
        let o = atp(["check".as_ref(), p.as_os_str()]);
        let out = String::from_utf8_lossy(&o.stdout);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{}: {err}", p.display());
        assert!(err.is_empty(), "{}: stderr {err}", p.display());
        assert!(
            out.contains("scene resolved") && out.contains("roles: "),
            "{}: {out}",
            p.display()
        );
        assert!(out.contains("(default)"), "{}: {out}", p.display());
        // Every key line has a unit column and a doc: at least 10 keys listed.
        assert!(
            out.lines().filter(|l| l.contains("  ")).count() >= 10,
            "{out}"
        );
    }
}

#[test]
fn check_names_the_components_a_scene_composes() {
    let check = |scene: &str, sets: &[&str]| {
        let mut args: Vec<String> = vec![
            "check".into(),
            workspace_root()
                .join("scenes")
                .join(scene)
                .display()
                .to_string(),
        ];
        for s in sets {
            args.push("--set".into());
            args.push(s.to_string());
        }
        let o = atp(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let l = check("lattice2d.toml", &[]);
    assert!(l.contains("roles: continuum, md, bridge"), "{l}");
    assert!(
        l.contains("hex strip") && l.contains("static-split") && l.contains("thermal: off"),
        "{l}"
    );
    // The bar's keys are not read by a hex plate.
    assert!(
        l.lines()
            .any(|x| x.starts_with("continuum.x_min") && x.contains("(unused)")),
        "{l}"
    );
    let r = check("lattice2d-fullmd.toml", &[]);
    assert!(
        r.contains("roles: md\n") && r.contains("all-atom run"),
        "{r}"
    );
    let t = check("lattice2d-patch-thermal.toml", &[]);
    assert!(
        t.contains("closed patch") && t.contains("rescaling cells") && t.contains("coarse field"),
        "{t}"
    );
    let c = check("chain1d.toml", &["boundary.kernel=numeric"]);
    assert!(
        c.contains("THK numeric kernel") && c.contains("1D RKPM bar"),
        "{c}"
    );
    assert!(
        c.lines().any(|x| x.starts_with("boundary.kernel")
            && x.contains("\"numeric\"")
            && !x.contains("(default)")),
        "{c}"
    );
    let h = check("continuum/hat.toml", &[]);
    assert!(
        h.contains("continuum alone")
            && h.contains("johnson_cook")
            && h.contains("punch (velocity)"),
        "{h}"
    );
}

#[test]
fn a_bad_scene_is_one_line_and_exit_2() {
    let scene = workspace_root().join("scenes/lattice2d.toml");
    for set in [
        "md.rows=2",
        "md.colour=1",
        "boundary.type=absorbing",
        "continuum.model=bar",
    ] {
        let o = atp([
            "check".as_ref(),
            scene.as_os_str(),
            "--set".as_ref(),
            set.as_ref(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{set}: {err}");
        assert!(o.stdout.is_empty(), "{set}");
    }
}
