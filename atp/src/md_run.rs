//! `atp md-run SCENE.toml` (an MD-only scene, no coupling) and `atp bench md` (ours against
//! LAMMPS, back to back, on the `in.lj` and `in.eam` bench cases).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use atomistic::{
    create_velocities, read_data, Eam, EamStyle, Lattice, LjCut, ManyBody, Md, SimBox, System,
    Thermo, Units,
};
use serde::Deserialize;

type Fail = (String, u8);

fn bad(s: impl Into<String>) -> Fail {
    (s.into(), 2)
}

/// The scene file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Scene {
    /// `lj` or `metal`.
    units: Units,
    md: MdScene,
}

/// `neigh_modify = { ... }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NeighScene {
    #[serde(default = "one_u64")]
    every: u64,
    #[serde(default)]
    delay: u64,
    #[serde(default = "yes")]
    check: bool,
}

fn one_u64() -> u64 {
    1
}

fn yes() -> bool {
    true
}

/// `[md]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MdScene {
    /// LAMMPS data file (atom style atomic), relative to the scene file.
    data_file: Option<String>,
    /// `lattice = { style = "fcc", scale = 0.8442 }` (LAMMPS `lattice` command).
    lattice: Option<LatticeScene>,
    /// Block region in lattice units `[xlo, xhi, ylo, yhi, zlo, zhi]` (z ignored in 2D).
    region: Option<[f64; 6]>,
    /// Spatial dimension, 2 or 3 (LAMMPS `dimension`); default 2 for a `hex` lattice, else 3.
    /// A 2D data file needs `dimension = 2`.
    dimension: Option<usize>,
    /// LAMMPS `boundary`, one letter per dimension: `p` periodic, `f` non-periodic (fixed
    /// walls are not applied: atoms may leave the box); default `"p p p"`. In 2D the z
    /// letter must be `p`.
    boundary: Option<String>,
    /// Mass of type 1 for lattice-built systems (mass); EAM takes masses from the file.
    mass: Option<f64>,
    /// `velocity = { temperature = T, seed = S }`.
    velocity: Option<VelocityScene>,
    pair: PairScene,
    /// Time step (time), > 0.
    timestep: f64,
    /// Number of steps.
    steps: u64,
    /// Thermo output every this many steps (0: first and last only).
    #[serde(default)]
    thermo_every: u64,
    /// Worker threads (default 1).
    #[serde(default = "one")]
    threads: usize,
    /// Neighbour skin (length); default 0.3 (lj) / 1.0 (metal) as LAMMPS.
    skin: Option<f64>,
    /// LAMMPS `neigh_modify every N delay D check yes|no` as `neigh_modify = { every = N,
    /// delay = D, check = true }`; default every 1 delay 0 check yes.
    neigh_modify: Option<NeighScene>,
    /// Write the final state as a LAMMPS data file (relative to --out).
    write_data: Option<String>,
    /// Write the final state as extended XYZ (relative to --out).
    write_xyz: Option<String>,
    /// Write the final state as a LAMMPS text dump (relative to --out).
    write_dump: Option<String>,
}

fn one() -> usize {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LatticeScene {
    style: String,
    scale: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VelocityScene {
    temperature: f64,
    seed: u64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PairScene {
    /// `lj/cut`, `eam`, `eam/alloy`, `eam/fs`.
    style: String,
    /// Potential file (EAM): relative to the scene, else in $LAMMPS_POTENTIALS or
    /// /usr/share/lammps/potentials.
    file: Option<String>,
    /// Element of every atom type (eam/alloy, eam/fs).
    #[serde(default)]
    elements: Vec<String>,
    /// Cutoff (length) for lj/cut.
    cutoff: Option<f64>,
    /// ε (energy), default 1.
    epsilon: Option<f64>,
    /// σ (length), default 1.
    sigma: Option<f64>,
    /// Energy shift at the cutoff (`pair_modify shift yes`).
    #[serde(default)]
    shift: bool,
}

fn resolve(base: &Path, f: &str) -> PathBuf {
    let p = base.join(f);
    if p.exists() || Path::new(f).is_absolute() {
        return p;
    }
    let dirs = [
        std::env::var("LAMMPS_POTENTIALS").unwrap_or_default(),
        "/usr/share/lammps/potentials".to_string(),
    ];
    for d in dirs {
        if !d.is_empty() && Path::new(&d).join(f).exists() {
            return Path::new(&d).join(f);
        }
    }
    p
}

/// Build the engine from a scene text; `base` is the scene's directory.
fn build(sc: &Scene, base: &Path, threads: Option<usize>) -> Result<Md, Fail> {
    let md = &sc.md;
    if !(md.timestep.is_finite() && md.timestep > 0.0) {
        return Err(bad(format!("md.timestep = {}: must be > 0", md.timestep)));
    }
    let hex = md.lattice.as_ref().is_some_and(|l| l.style == "hex");
    let dim = match (md.dimension, hex, md.data_file.is_some()) {
        (None | Some(2), true, _) => 2,
        (None | Some(3), false, _) => 3,
        (Some(2), false, true) => 2,
        (Some(d), _, _) => {
            return Err(bad(format!(
                "md.dimension = {d}: expected 2 (hex lattice or a 2D data file) or 3 (sc, bcc, fcc)"
            )))
        }
    };
    let periodic = match &md.boundary {
        None => [true; 3],
        Some(b) => {
            let w: Vec<&str> = b.split_whitespace().collect();
            let mut p = [true; 3];
            if w.len() != 3 || w.iter().any(|c| *c != "p" && *c != "f") {
                return Err(bad(format!(
                    "md.boundary = \"{b}\": expected three letters p|f, e.g. \"p f p\""
                )));
            }
            for k in 0..3 {
                p[k] = w[k] == "p";
            }
            if dim == 2 && !p[2] {
                return Err(bad(format!(
                    "md.boundary = \"{b}\": the z boundary must be p in 2D"
                )));
            }
            p
        }
    };
    let (mut sys, sb, masses): (System, SimBox, Vec<Option<f64>>) =
        match (&md.data_file, &md.lattice) {
            (Some(f), None) => {
                let mut d = read_data(&base.join(f), dim).map_err(|e| bad(e.to_string()))?;
                d.simbox.periodic = periodic;
                (d.system, d.simbox, d.masses)
            }
            (None, Some(l)) => {
                let region = md
                    .region
                    .ok_or_else(|| bad("md.region is required with md.lattice"))?;
                let lat = Lattice::from_lammps(&l.style, l.scale, sc.units)
                    .map_err(|e| bad(format!("md.lattice: {e}")))?;
                let (sb, x) = lat
                    .fill_region(region, None, periodic)
                    .map_err(|e| bad(format!("md.region: {e}")))?;
                let n = x.len() / dim;
                if n == 0 {
                    return Err(bad("md.region holds no lattice sites"));
                }
                let m = md.mass.unwrap_or(1.0);
                let sys = System::new(
                    dim,
                    x,
                    vec![m; n],
                    vec![atomistic::Group::Real; n],
                    (1..=n as i64).collect(),
                )
                .map_err(|e| bad(format!("md: {e}")))?;
                (sys, sb, vec![Some(m)])
            }
            _ => {
                return Err(bad(
                    "md: give exactly one of `data_file` or `lattice` (+ `region`)",
                ))
            }
        };
    let ntypes = masses.len().max(1);
    let p = &md.pair;
    let pot = match p.style.as_str() {
        "lj/cut" => {
            let rc = p
                .cutoff
                .ok_or_else(|| bad("md.pair.cutoff is required for lj/cut"))?;
            ManyBody::LjCut(
                LjCut::new(
                    ntypes,
                    p.epsilon.unwrap_or(1.0),
                    p.sigma.unwrap_or(1.0),
                    rc,
                    p.shift,
                )
                .map_err(|e| bad(e.to_string()))?,
            )
        }
        "eam" | "eam/alloy" | "eam/fs" => {
            let f = p
                .file
                .as_ref()
                .ok_or_else(|| bad(format!("md.pair.file is required for {}", p.style)))?;
            let path = resolve(base, f);
            let eam = if p.style == "eam" {
                let files = vec![path.as_path(); ntypes];
                Eam::funcfl(&files)
            } else {
                if p.elements.len() != ntypes {
                    return Err(bad(format!(
                        "md.pair.elements: {} given, the system has {ntypes} atom types",
                        p.elements.len()
                    )));
                }
                let st = if p.style == "eam/fs" {
                    EamStyle::Fs
                } else {
                    EamStyle::Alloy
                };
                Eam::setfl(&path, st, &p.elements)
            }
            .map_err(|e| bad(e.to_string()))?;
            for i in 0..sys.n_atoms() {
                sys.mass[i] = eam.masses[sys.types[i] as usize];
            }
            ManyBody::Eam(eam)
        }
        other => {
            return Err(bad(format!(
                "md.pair.style `{other}`: expected lj/cut, eam, eam/alloy or eam/fs"
            )))
        }
    };
    if let Some(v) = &md.velocity {
        if md.data_file.is_some() {
            return Err(bad(
                "md.velocity: only with md.lattice (a data file brings its velocities)",
            ));
        }
        create_velocities(&mut sys, sc.units, v.temperature, v.seed);
    }
    let skin = md.skin.unwrap_or(match sc.units {
        Units::Lj => 0.3,
        Units::Metal => 1.0,
    });
    let mut m = Md::new(
        sys,
        sb,
        sc.units,
        pot,
        skin,
        md.timestep,
        threads.unwrap_or(md.threads),
    )
    .map_err(|e| bad(e.to_string()))?;
    if let Some(n) = &md.neigh_modify {
        if n.every == 0 {
            return Err(bad("md.neigh_modify.every must be >= 1"));
        }
        m.neigh = atomistic::md::NeighModify {
            every: n.every,
            delay: n.delay,
            check: n.check,
        };
    }
    Ok(m)
}

fn load(path: &str) -> Result<Scene, Fail> {
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("{path}: {e}")))?;
    let de =
        toml::Deserializer::parse(&text).map_err(|e| bad(format!("{path}: {}", e.message())))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let inner = e.inner().message().to_string();
        bad(format!("{path}: {}: {inner}", e.path()))
    })
}

fn line(t: &Thermo) -> String {
    format!(
        "{:>8} {:>22.15e} {:>22.15e} {:>22.15e} {:>22.15e} {:>22.15e}",
        t.step, t.temp, t.pe, t.ke, t.etotal, t.press
    )
}

/// `atp md-run SCENE.toml [--out DIR]`.
pub fn run(positional: &[String], out: Option<&str>) -> Result<(), Fail> {
    let [scene] = positional else {
        return Err(bad("expected exactly one SCENE.toml"));
    };
    let sc = load(scene)?;
    let base = Path::new(scene)
        .parent()
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let mut md = build(&sc, &base, None)?;
    let out = PathBuf::from(out.unwrap_or("."));
    std::fs::create_dir_all(&out).map_err(|e| (format!("{}: {e}", out.display()), 1))?;
    println!(
        "atp md-run: {} atoms, {} threads, {} steps",
        md.sys.n_atoms(),
        md.threads(),
        sc.md.steps
    );
    println!(
        "{:>8} {:>22} {:>22} {:>22} {:>22} {:>22}",
        "Step", "Temp", "PotEng", "KinEng", "TotEng", "Press"
    );
    let mut thermo = Vec::new();
    let t0 = Instant::now();
    md.run(sc.md.steps, sc.md.thermo_every, |t| {
        println!("{}", line(t));
        thermo.push(*t);
    })
    .map_err(|e| (e.to_string(), 1))?;
    let wall = t0.elapsed().as_secs_f64();
    let n = md.sys.n_atoms();
    let rate = n as f64 * sc.md.steps as f64 / wall;
    println!(
        "wall {wall:.3} s, {rate:.4e} atom-steps/s (pair {:.3} s, neigh {:.3} s, integrate {:.3} s, {} list builds)",
        md.timings.pair, md.timings.neigh, md.timings.integrate, md.list.builds
    );
    let summary = serde_json::json!({
        "atoms": n,
        "steps": sc.md.steps,
        "threads": md.threads(),
        "thermo": thermo,
        "atom_steps_per_s": rate,
        "wall_s": wall,
        "timings": md.timings,
        "list_builds": md.list.builds,
    });
    let w = |name: &str, text: String| -> Result<(), Fail> {
        std::fs::write(out.join(name), text).map_err(|e| (format!("{name}: {e}"), 1))
    };
    w(
        "summary.json",
        serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n",
    )?;
    let masses: Vec<f64> = {
        let nt = md.sys.types.iter().max().map_or(1, |&t| t as usize + 1);
        let mut m = vec![1.0; nt];
        for i in 0..n {
            m[md.sys.types[i] as usize] = md.sys.mass[i];
        }
        m
    };
    if let Some(f) = &sc.md.write_data {
        w(
            f,
            atomistic::data_file::format_data(&md.sys, &md.simbox, &masses, "atp md-run"),
        )?;
    }
    if let Some(f) = &sc.md.write_xyz {
        w(
            f,
            atomistic::data_file::format_xyz(&md.sys, &md.simbox, md.step),
        )?;
    }
    if let Some(f) = &sc.md.write_dump {
        w(
            f,
            atomistic::data_file::format_dump(&md.sys, &md.simbox, md.step),
        )?;
    }
    Ok(())
}

const IN_LJ: &str = "units lj\natom_style atomic\nlattice fcc 0.8442\nregion box block 0 20 0 20 0 20\ncreate_box 1 box\ncreate_atoms 1 box\nmass 1 1.0\nvelocity all create 1.44 87287 loop geom\npair_style lj/cut 2.5\npair_coeff 1 1 1.0 1.0 2.5\nneighbor 0.3 bin\nneigh_modify delay 0 every 20 check no\nfix 1 all nve\n";
const IN_EAM: &str = "units metal\natom_style atomic\nlattice fcc 3.615\nregion box block 0 20 0 20 0 20\ncreate_box 1 box\ncreate_atoms 1 box\npair_style eam\npair_coeff 1 1 Cu_u3.eam\nvelocity all create 1600.0 376847 loop geom\nneighbor 1.0 bin\nneigh_modify every 1 delay 5 check yes\nfix 1 all nve\ntimestep 0.005\n";

fn lmp_rate(dir: &Path, input: &str, np: usize, steps: u64) -> Result<f64, Fail> {
    let f = dir.join(format!("in.bench{np}"));
    std::fs::write(&f, format!("{input}thermo 50\nrun {steps}\n"))
        .map_err(|e| (e.to_string(), 1))?;
    let mut cmd = if np > 1 {
        let mut c = Command::new("mpirun");
        c.args([
            "-np",
            &np.to_string(),
            "--allow-run-as-root",
            "--oversubscribe",
            "lmp",
        ]);
        c
    } else {
        Command::new("lmp")
    };
    let o = cmd
        .args(["-in", f.to_str().unwrap_or(""), "-log", "none"])
        .current_dir(dir)
        .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
        .output()
        .map_err(|e| (format!("cannot run lmp: {e}"), 1))?;
    let s = String::from_utf8_lossy(&o.stdout);
    // "Loop time of 1.23 on 1 procs for 100 steps with 32000 atoms"
    for l in s.lines() {
        if let Some(rest) = l.strip_prefix("Loop time of ") {
            let w: Vec<&str> = rest.split_whitespace().collect();
            let t: f64 = w[0].parse().unwrap_or(f64::NAN);
            let atoms: f64 = w
                .last()
                .and_then(|_| w.get(w.len() - 2))
                .and_then(|a| a.parse().ok())
                .unwrap_or(f64::NAN);
            return Ok(atoms * steps as f64 / t);
        }
    }
    Err((
        format!(
            "lmp gave no loop time: {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        1,
    ))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// `atp bench md [REPEAT] [ours]`: LAMMPS serial / `mpirun -np 2` and ours (1 and 2 threads) back
/// to back on in.lj and in.eam (32 000 atoms, 100 steps), same initial state (LAMMPS's
/// `write_data` after `velocity create`), median of `repeat` (default 3) runs each.
pub fn bench(args: &[String]) -> Result<(), Fail> {
    let repeat: usize = args.iter().find_map(|s| s.parse().ok()).unwrap_or(3).max(1);
    // `ours`: skip the LAMMPS runs (quick iteration on our engine; ratios print as NaN)
    let ours_only = args.iter().any(|a| a == "ours");
    let dir = std::env::temp_dir().join(format!("atp-bench-md-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| (e.to_string(), 1))?;
    let steps = 100u64;
    println!("atp bench md: 32000 atoms, {steps} steps, median of {repeat} runs (atom-steps/s)");
    println!(
        "{:<6} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10}",
        "case", "lmp 1", "lmp -np 2", "atp 1 thr", "atp 2 thr", "1thr/lmp1", "2thr/np2"
    );
    for (name, input, units, pair) in [
        (
            "lj",
            IN_LJ,
            "lj",
            "pair = { style = \"lj/cut\", cutoff = 2.5 }\nskin = 0.3\nneigh_modify = { every = 20, delay = 0, check = false }\ntimestep = 0.005",
        ),
        (
            "eam",
            IN_EAM,
            "metal",
            "pair = { style = \"eam\", file = \"Cu_u3.eam\" }\nskin = 1.0\nneigh_modify = { every = 1, delay = 5, check = true }\ntimestep = 0.005",
        ),
    ] {
        // the common initial state
        let f = dir.join("in.state");
        std::fs::write(&f, format!("{input}write_data state_{name}.data\n"))
            .map_err(|e| (e.to_string(), 1))?;
        let o = Command::new("lmp")
            .args(["-in", "in.state", "-log", "none", "-screen", "none"])
            .current_dir(&dir)
            .env("LAMMPS_POTENTIALS", "/usr/share/lammps/potentials")
            .status()
            .map_err(|e| (format!("cannot run lmp: {e}"), 1))?;
        if !o.success() {
            return Err(("lmp failed writing the initial state".into(), 1));
        }
        let scene = dir.join(format!("{name}.toml"));
        std::fs::write(
            &scene,
            format!("units = \"{units}\"\n[md]\ndata_file = \"state_{name}.data\"\n{pair}\nsteps = {steps}\nthermo_every = 0\n"),
        )
        .map_err(|e| (e.to_string(), 1))?;
        let sc = load(scene.to_str().unwrap_or(""))?;
        let mut r = [vec![], vec![], vec![], vec![]];
        let mut timings = Vec::new();
        for _ in 0..repeat {
            if ours_only {
                r[0].push(f64::NAN);
                r[1].push(f64::NAN);
            } else {
                r[0].push(lmp_rate(&dir, input, 1, steps)?);
                r[1].push(lmp_rate(&dir, input, 2, steps)?);
            }
            for (k, th) in [(2usize, 1usize), (3, 2)] {
                let mut md = build(&sc, &dir, Some(th))?;
                let t0 = Instant::now();
                md.run(steps, 0, |_| {}).map_err(|e| (e.to_string(), 1))?;
                let wall = t0.elapsed().as_secs_f64();
                r[k].push(md.sys.n_atoms() as f64 * steps as f64 / wall);
                timings.push((th, wall, md.timings, md.list.builds));
            }
        }
        let m: Vec<f64> = r.into_iter().map(median).collect();
        println!(
            "{:<6} {:>12.3e} {:>12.3e} {:>12.3e} {:>12.3e} {:>10.2} {:>10.2}",
            name,
            m[0],
            m[1],
            m[2],
            m[3],
            m[2] / m[0],
            m[3] / m[1]
        );
        for th in [1, 2] {
            // the run of median wall time for this thread count
            let mut runs: Vec<_> = timings.iter().filter(|t| t.0 == th).collect();
            runs.sort_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((th, wall, t, b)) = runs.get(runs.len() / 2) {
                println!(
                    "       ours {th} thr, median run: wall {wall:.3} s = pair {:.3} + neigh {:.3} + integrate {:.3} s, {b} list builds",
                    t.pair, t.neigh, t.integrate
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
