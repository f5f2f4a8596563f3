use super::*;

fn chain_scene() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/chain1d.toml"))
        .unwrap()
}

fn load(text: &str, sets: &[&str]) -> Result<Scene, SceneError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_str(text, "t.toml", &sets)
}

#[test]
fn the_empty_scene_runs_nothing() {
    let e = load("", &[]).unwrap_err().0;
    assert!(e.contains("nothing to run"), "{e}");
    assert_eq!(parse_str("", "t", &[]).unwrap(), Scene::default());
}

#[test]
fn committed_scenes_load_without_the_migration_path() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            let t = parse_table(&text, "x").unwrap();
            if kind(&t) != SceneKind::Roles {
                continue; // `atp continuum-run` / `atp md-run` scenes (their own tests)
            }
            assert!(
                legacy::detect(&t).is_none(),
                "{}: legacy layout",
                p.display()
            );
            super::load(&p, &[]).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
    }
}

#[test]
fn every_shipped_scene_has_its_kind() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let k = |rel: &str| {
        let text = std::fs::read_to_string(dir.join(rel)).unwrap();
        kind(&parse_table(&text, rel).unwrap())
    };
    for f in [
        "chain1d.toml",
        "chain1d-fullmd.toml",
        "lattice2d.toml",
        "lattice2d-fullmd.toml",
        "lattice2d-patch-thermal.toml",
    ] {
        assert_eq!(k(f), SceneKind::Roles, "{f}");
    }
    for f in [
        "simple_shear.toml",
        "continuum/hat.toml",
        "continuum/copper_wall.toml",
    ] {
        assert_eq!(k(f), SceneKind::ContinuumOnly, "{f}");
    }
    for f in ["md/lj-bench.toml", "md/eam-bench.toml"] {
        assert_eq!(k(f), SceneKind::MdOnly, "{f}");
    }
}

#[test]
fn set_is_typed_by_the_schema() {
    let c = chain_scene();
    let s = load(
        &c,
        &[
            "time.dt=0.5",
            "md.n_sub=10",
            "boundary.type=fixed",
            "packet.sigma=12",
        ],
    )
    .unwrap();
    assert_eq!(s.time.dt, 0.5);
    assert_eq!(s.md().n_sub, 10);
    assert_eq!(s.boundary.kind, "fixed");
    assert_eq!(s.packet.sigma, 12.0);
    // An integer where a float is expected is accepted; a string where an integer is expected is not.
    assert_eq!(load(&c, &["time.dt=1"]).unwrap().time.dt, 1.0);
    let e = load(&c, &["md.n_sub=abc"]).unwrap_err().0;
    assert!(e.contains("md.n_sub") && e.contains("invalid type"), "{e}");
}

#[test]
fn errors_name_the_key_in_one_line() {
    let c = chain_scene();
    let with = |extra: &str| format!("{c}\n{extra}");
    let cases: Vec<(String, Vec<&str>, &str)> = vec![
        (
            c.replace("n_sub = 20", "n_sub = 20\nmasss = 1.0"),
            vec![],
            "key `md.masss`: unknown field `masss`",
        ),
        (c.clone(), vec!["nosuch.key=1"], "unknown field `nosuch`"),
        (c.clone(), vec!["time.dt"], "expected key=value"),
        (c.clone(), vec!["=3"], "malformed key"),
        (
            c.clone(),
            vec!["md.lattice.mass=-1"],
            "key `md.lattice.mass` = -1",
        ),
        (
            c.clone(),
            vec!["time.dt=8"],
            "key `time.dt` = 8: above the stable limit",
        ),
        (c.clone(), vec!["md.n_sub=1"], "key `md.n_sub` = 1"),
        (
            c.clone(),
            vec!["boundary.form=displacement", "boundary.t_c=3"],
            "boundary.t_c",
        ),
        (c.clone(), vec!["packet.sigma=30"], "outside Ω_md"),
        (c.clone(), vec!["md.first=-99"], "must lie on particles"),
        (
            c.clone(),
            vec!["boundary.type=absorbing"],
            "key `boundary.type`",
        ),
        (
            c.clone(),
            vec!["continuum.model=plate"],
            "key `continuum.model`",
        ),
        (with("[thermal]\nenabled = true"), vec![], "thermal"),
        ("time = [\n".into(), vec![], "t.toml:1:"),
        // An old key in a file of the new language is an unknown key, with its line.
        (
            format!("mode = \"fullmd\"\n{c}"),
            vec![],
            "t.toml:1: key `mode`: unknown field `mode`",
        ),
    ];
    for (text, sets, want) in cases {
        let e = load(&text, &sets).unwrap_err().0;
        assert!(e.contains(want), "{sets:?}: {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
fn the_resolved_scene_round_trips() {
    let s = load(
        &chain_scene(),
        &["boundary.kernel=numeric", "boundary.t_c=10"],
    )
    .unwrap();
    assert_eq!(load(&to_toml(&s), &[]).unwrap(), s);
}

#[test]
fn every_key_has_a_doc_line_and_a_unit_and_no_doc_is_stale() {
    let full = Scene {
        md: Some(MdKeys::default()),
        continuum: Some(ContinuumKeys::default()),
        ..Scene::default()
    };
    let t: toml::Table = to_toml(&full).parse().unwrap();
    let leaves: Vec<String> = keys::leaves(&t).into_iter().map(|(k, _)| k).collect();
    for k in &leaves {
        assert!(
            keys::KEY_DOCS.iter().any(|d| d.0 == k),
            "key `{k}` has no doc line"
        );
    }
    for d in keys::KEY_DOCS {
        assert!(
            leaves.iter().any(|k| k == d.0),
            "doc line for `{}` names no key",
            d.0
        );
        assert!(
            !d.1.is_empty() && !d.2.is_empty(),
            "{}: empty unit or doc",
            d.0
        );
    }
}

#[test]
fn legacy_chain_files_migrate_to_the_same_scene() {
    // The 1D file before issue 10 and its new form resolve to the same scene.
    let old = r#"
units = "lj"
mode = "coupled"
[time]
dt = 1.0
steps = 400
[continuum]
gauss = 5
[md]
n_sub = 20
[md.potential]
style = "harmonic"
[packet]
amplitude = 0.15
sigma = 15.0
modulation = 0.1
"#;
    let mut a = load(old, &[]).unwrap();
    let b = load(&chain_scene(), &[]).unwrap();
    // The old LJ σ default (2^{−1/6}, unused by the harmonic chain) is the one key that differs.
    assert_eq!(a.md().potential.sigma, 2f64.powf(-1.0 / 6.0));
    a.md.as_mut().unwrap().potential.sigma = 1.0;
    assert_eq!(a, b);
    // Old keys the old dialect did not know stay errors, named.
    let e = load(&old.replace("[md]\n", "[md]\nmasss = 1\n"), &[])
        .unwrap_err()
        .0;
    assert!(e.contains("md.masss"), "{e}");
    // fullmd is a scene without a continuum.
    let f = load(
        &old.replace("\"coupled\"", "\"fullmd\"")
            .replace("gauss = 5", ""),
        &["md.first=-150"],
    )
    .unwrap();
    assert!(f.continuum.is_none());
}

#[test]
fn legacy_lattice_files_migrate_to_the_same_scene() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let new = super::load(&dir.join("lattice2d-thermal.toml"), &[]).unwrap();
    let old = r#"
units = "lj"
mode = "coupled"
[lattice]
style = "hex"
[time]
steps = 300
[md]
temperature = 0.01
[continuum]
below = 12.0
above = 12.0
[boundary]
type = "fixed"
[packet]
amplitude = 0.0
[thermal]
enabled = true
cells = [2, 2]
nodes_per_cell = [4, 4]
hot_temperature = 0.1
"#;
    let mut a = load(old, &[]).unwrap();
    // The old 2D "fixed" is "coarse"; kernel keys unused by it keep the old defaults.
    assert_eq!(a.boundary.kind, "coarse");
    assert_eq!(
        (a.boundary.kernel.as_str(), a.boundary.t_c),
        ("static_split", 10.6)
    );
    a.boundary = new.boundary.clone();
    assert_eq!(a, new);
}

/// Issue 15: the scene parser (with the migration path and `--set`) on mutated scene texts and random
/// `--set` strings never panics, and every refusal is one line. Seeded xorshift; 20 000 executions.
#[test]
fn fuzzed_scene_texts_and_sets_are_refused_in_one_line() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let seeds: Vec<String> = [
        "chain1d.toml",
        "lattice2d.toml",
        "lattice2d-patch-thermal.toml",
    ]
    .iter()
    .map(|f| std::fs::read_to_string(dir.join(f)).unwrap())
    .chain([legacy_chain_text()])
    .collect();
    let mut x: u64 = 0x2545_F491_4F6C_DD1D;
    let mut next = move || {
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    };
    let keys = [
        "time.dt",
        "md.n_sub",
        "md.lattice",
        "boundary.neighbours",
        "packet.center",
        "continuum",
        "x",
        "md.potential.style",
        "thermal.cells",
        "strain.gradient",
    ];
    let values = [
        "1", "-1", "1e309", "\"\"", "[1, 2", "[]", "{a = 1}", "nan", "\"all\"", "true", "0x10", "'",
    ];
    for k in 0..20_000u64 {
        let mut text: Vec<u8> = seeds[(k % seeds.len() as u64) as usize]
            .clone()
            .into_bytes();
        for _ in 0..1 + next() % 3 {
            let i = (next() as usize) % text.len().max(1);
            match next() % 4 {
                0 if !text.is_empty() => text[i] = b" =[]\"'{},.\n#0a-"[(next() % 15) as usize],
                1 => {
                    text.truncate(i);
                }
                2 | 0 => text.insert(i.min(text.len()), (next() % 128) as u8),
                _ => {
                    if !text.is_empty() {
                        text.remove(i.min(text.len() - 1));
                    }
                }
            };
        }
        let text = String::from_utf8_lossy(&text).to_string();
        let sets: Vec<String> = (0..next() % 3)
            .map(|_| {
                format!(
                    "{}={}",
                    keys[(next() % keys.len() as u64) as usize],
                    values[(next() % values.len() as u64) as usize]
                )
            })
            .collect();
        let r = std::panic::catch_unwind(|| parse_str(&text, "f.toml", &sets));
        match r {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => assert_eq!(e.0.lines().count(), 1, "{sets:?} on {text:?}: {}", e.0),
            Err(_) => panic!("the scene parser panicked on {sets:?} / {text:?}"),
        }
    }
}

fn legacy_chain_text() -> String {
    "units = \"lj\"\nmode = \"coupled\"\n[time]\ndt = 1.0\n[md]\nfirst = -100\nlast = 100\n[md.potential]\nstyle = \"harmonic\"\n[packet]\ncenter = 0.0\n".into()
}
