//! Foxglove visual channels (issue 16): with `output.viz_every = 5` the recorder writes `viz/atoms` and
//! `viz/particles` as `foxglove.SceneUpdate` JSON under Foxglove's published schema
//! (`bus/src/foxglove/SceneUpdate.json`). `tests/check_foxglove.py` checks every message against that
//! schema (`jsonschema`, and no undeclared key), the spheres against the recording, the layout file
//! `foxglove/atp-layout.json` against the recording's topics, and renders the last SceneUpdates to a PNG
//! with matplotlib (kept as `<target>/foxglove-<scene>.png`). Off by default: no viz channel.
//!
//! Needs python3 with `mcap`, `numpy`, `jsonschema`, `matplotlib`; without them the test skips with a
//! message, and fails when `ATP_CI=1`.

use atp_tests::{fixture, run_ok, scene, workspace_root, TempDir};
use std::path::PathBuf;
use std::process::Command;

#[test]
fn viz_channels_are_scene_updates_foxglove_decodes() {
    let ok = Command::new("python3")
        .args(["-c", "import mcap, numpy, jsonschema, matplotlib"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(
            std::env::var("ATP_CI").as_deref() != Ok("1"),
            "ATP_CI=1 but `python3 -c 'import mcap, numpy, jsonschema, matplotlib'` fails"
        );
        eprintln!("SKIP foxglove: `python3 -c 'import mcap, numpy, jsonschema, matplotlib'` fails");
        return;
    }
    let dir = TempDir::new("foxglove");
    let cache = format!("boundary.cache_dir=\"{}\"", dir.join("kernels").display());
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target"));
    for (name, memory) in [
        ("lattice2d-thermal", false),
        ("lattice2d-patch", true),
        ("chain1d", true),
    ] {
        let out = dir.join(name);
        let mut extra = vec![
            "--set",
            "time.steps=12",
            "--set",
            "output.viz_every=5",
            "--set",
            &cache,
        ];
        if memory {
            extra.push("--memory");
        }
        run_ok(&scene(&format!("{name}.toml")), &out, &extra);
        let png = target.join(format!("foxglove-{name}.png"));
        let o = Command::new("python3")
            .arg(fixture("check_foxglove.py"))
            .arg(out.join("run.mcap"))
            .arg("5")
            .arg(workspace_root().join("bus/src/foxglove/SceneUpdate.json"))
            .arg(workspace_root().join("foxglove/atp-layout.json"))
            .arg(&png)
            .env("PYTHONPATH", workspace_root().join("python"))
            .output()
            .expect("python3");
        assert!(
            o.status.success(),
            "{name}: check_foxglove.py failed:\n{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        eprint!("{name}: {}", String::from_utf8_lossy(&o.stdout));
        let size = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
        assert!(size > 10_000, "{}: {size} bytes", png.display());
    }
}
