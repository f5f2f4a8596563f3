//! Visual channels for Foxglove (`output.viz_every`): the recorder turns what it records into
//! `foxglove.SceneUpdate` messages (JSON, the schema Foxglove publishes, `foxglove/SceneUpdate.json`),
//! which Foxglove's 3D panel draws without any extension:
//!
//! - `viz/atoms`: at t_k for k = 0 (`setup/md`) and every `every` particle steps (`md_out(k−1)`), entity
//!   `atoms` — one sphere per real atom of Ω_md at x0 + u, coloured by its kinetic temperature
//!   m|v|²/(d·k_B) when given k_B > 0 (the recorder does for thermal scenes) and by |u| otherwise (blue =
//!   0, red = the frame's largest; the scale is in the entity's metadata) — and entity `gamma_md`, the interface Γ_md through the boundary atoms
//!   (the strip: its two rows; a patch: a loop; the chain: a tick at each end);
//! - `viz/particles`: at t_k (`coarse(k)`), entity `particles`, the coarse-set particles at X + d coloured
//!   by temperature (thermal scenes) or |d|.
//!
//! Entities carry the simulation time as `timestamp` and `step`, `time`, `colour`, `min`, `max` as
//! metadata. Lengths are the scene's (Foxglove reads them as metres). Pure functions of the recorded
//! messages: no numerics beyond colouring.

use schemas::{decode, Coarse, Envelope, MdOut, SetupBridge, SetupContinuum, SetupMd, Topic};
use serde_json::{json, Value};

/// The JSON schema of `foxglove.SceneUpdate` (Foxglove's, vendored; see `foxglove/README`).
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("foxglove/SceneUpdate.json");

/// Topics of the visual channels.
pub const VIZ_TOPICS: [&str; 2] = ["viz/atoms", "viz/particles"];

/// Builds the visual messages from recorded ones.
#[derive(Debug, Default)]
pub struct Viz {
    every: u64,
    kb: f64,
    md: Option<SetupMd>,
    cont: Option<SetupContinuum>,
    bridge: Option<SetupBridge>,
}

fn colour(t: f64) -> Value {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    json!({"r": t, "g": 0.25 * (1.0 - (2.0 * t - 1.0).abs()), "b": 1.0 - t, "a": 1.0})
}

fn stamp(t: f64) -> Value {
    let t = if t.is_finite() { t.max(0.0) } else { 0.0 };
    let sec = t.floor();
    let nsec = (((t - sec) * 1e9).round() as u64).min(999_999_999);
    json!({"sec": sec as u64, "nsec": nsec})
}

fn sphere(p: [f64; 3], size: f64, c: Value) -> Value {
    json!({
        "pose": {"position": {"x": p[0], "y": p[1], "z": p[2]}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "size": {"x": size, "y": size, "z": size},
        "color": c,
    })
}

fn point(p: [f64; 3]) -> Value {
    json!({"x": p[0], "y": p[1], "z": p[2]})
}

fn meta(step: u64, time: f64, what: &str, lo: f64, hi: f64) -> Value {
    json!([
        {"key": "step", "value": step.to_string()},
        {"key": "time", "value": format!("{time:?}")},
        {"key": "colour", "value": what},
        {"key": "min", "value": format!("{lo:?}")},
        {"key": "max", "value": format!("{hi:?}")},
    ])
}

/// Values mapped to colours over their range [min, max] (min = 0 for magnitudes).
fn coloured(values: &[f64], from_zero: bool) -> (Vec<Value>, f64, f64) {
    let hi = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let lo = if from_zero {
        0.0
    } else {
        values.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let span = if hi > lo { hi - lo } else { 1.0 };
    (
        values.iter().map(|v| colour((v - lo) / span)).collect(),
        lo,
        if hi.is_finite() { hi } else { 0.0 },
    )
}

fn p3(x: &[f64], i: usize, d: usize) -> [f64; 3] {
    let mut p = [0.0; 3];
    for k in 0..d.min(3) {
        p[k] = x[i * d + k];
    }
    p
}

impl Viz {
    /// Visual messages every `every` particle steps; `kb` is Boltzmann's constant in the scene's units
    /// (0: the atoms are coloured by |u|).
    pub fn new(every: u64, kb: f64) -> Viz {
        Viz {
            every,
            kb,
            ..Viz::default()
        }
    }

    /// The visual messages `(topic, JSON)` a recorded message gives (none for most).
    pub fn on(
        &mut self,
        run: &str,
        topic: Topic,
        bytes: &[u8],
    ) -> Result<Vec<(&'static str, String)>, String> {
        let e = |e: schemas::CodecError| e.to_string();
        if self.every == 0 {
            return Ok(vec![]);
        }
        Ok(match topic {
            Topic::SetupMd => {
                let (_, s): (Envelope, SetupMd) = decode(topic, run, bytes).map_err(e)?;
                let msg = self.atoms(&s, 0, 0.0, &s.u0, &s.v0)?;
                self.md = Some(s);
                vec![("viz/atoms", msg)]
            }
            Topic::MdOut => {
                let (env, o): (Envelope, MdOut) = decode(topic, run, bytes).map_err(e)?;
                let k = env.step + 1;
                match &self.md {
                    Some(s) if k % self.every == 0 => {
                        vec![("viz/atoms", self.atoms(s, k, env.time, &o.u, &o.v)?)]
                    }
                    _ => vec![],
                }
            }
            Topic::SetupContinuum => {
                self.cont = Some(decode::<SetupContinuum>(topic, run, bytes).map_err(e)?.1);
                vec![]
            }
            Topic::SetupBridge => {
                self.bridge = Some(decode::<SetupBridge>(topic, run, bytes).map_err(e)?.1);
                vec![]
            }
            Topic::Coarse => {
                let (env, c): (Envelope, Coarse) = decode(topic, run, bytes).map_err(e)?;
                match (&self.cont, &self.bridge) {
                    (Some(s), Some(b)) if env.step % self.every == 0 => {
                        vec![("viz/particles", particles(s, b, &c, env.step, env.time)?)]
                    }
                    _ => vec![],
                }
            }
            _ => vec![],
        })
    }

    fn atoms(
        &self,
        s: &SetupMd,
        step: u64,
        time: f64,
        u: &[f64],
        v: &[f64],
    ) -> Result<String, String> {
        let d = s.dim as usize;
        let n = s.atom_id.len();
        if d == 0 || s.x0.len() != n * d || u.len() != n * d || v.len() != n * d {
            return Err(format!("setup/md or md_out({step}) has inconsistent sizes"));
        }
        let thermal = self.kb > 0.0;
        let values: Vec<f64> = (0..n)
            .map(|i| {
                if thermal {
                    let v2: f64 = (0..d).map(|k| v[i * d + k] * v[i * d + k]).sum();
                    s.mass.get(i).copied().unwrap_or(0.0) * v2 / (d as f64 * self.kb)
                } else {
                    (0..d)
                        .map(|k| u[i * d + k] * u[i * d + k])
                        .sum::<f64>()
                        .sqrt()
                }
            })
            .collect();
        let (colours, lo, hi) = coloured(&values, true);
        let a = s.lattice_constant;
        let pos = |i: usize| {
            let mut p = p3(&s.x0, i, d);
            let q = p3(u, i, d);
            for k in 0..3 {
                p[k] += q[k];
            }
            p
        };
        let spheres: Vec<Value> = (0..n)
            .zip(colours)
            .map(|(i, c)| sphere(pos(i), 0.6 * a, c))
            .collect();
        let what = if thermal {
            "kinetic temperature"
        } else {
            "|u|"
        };
        let lines = gamma_lines(s, &pos);
        let t = stamp(time);
        Ok(json!({
            "deletions": [],
            "entities": [
                {"timestamp": t, "frame_id": "atp", "id": "atoms", "lifetime": {"sec": 0, "nsec": 0},
                 "frame_locked": false, "metadata": meta(step, time, what, lo, hi), "spheres": spheres},
                {"timestamp": t, "frame_id": "atp", "id": "gamma_md", "lifetime": {"sec": 0, "nsec": 0},
                 "frame_locked": false, "metadata": meta(step, time, "Γ_md", 0.0, 0.0), "lines": lines},
            ]
        })
        .to_string())
    }
}

/// Γ_md through the boundary atoms: the strip's two rows (line strips along x), a patch's loop (by angle
/// about the centroid), the chain's two ends (ticks across).
fn gamma_lines(s: &SetupMd, pos: &dyn Fn(usize) -> [f64; 3]) -> Vec<Value> {
    let pts: Vec<[f64; 3]> = s.boundary.iter().map(|&b| pos(b as usize)).collect();
    if pts.is_empty() {
        return vec![];
    }
    let a = s.lattice_constant;
    let line = |kind: u8, p: Vec<[f64; 3]>| {
        json!({
            "type": kind, "pose": {"position": point([0.0; 3]), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "thickness": 0.15 * a, "scale_invariant": false,
            "points": p.into_iter().map(point).collect::<Vec<_>>(),
            "color": {"r": 0.1, "g": 0.8, "b": 0.2, "a": 1.0}, "colors": [], "indices": [],
        })
    };
    if s.dim == 1 {
        let ticks: Vec<[f64; 3]> = pts
            .iter()
            .flat_map(|p| [[p[0], -2.0 * a, 0.0], [p[0], 2.0 * a, 0.0]])
            .collect();
        return vec![line(2, ticks)];
    }
    let n = pts.len() as f64;
    let c = [
        pts.iter().map(|p| p[0]).sum::<f64>() / n,
        pts.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    if s.period.first().is_some_and(|&l| l > 0.0) {
        let mut rows: [Vec<[f64; 3]>; 2] = [vec![], vec![]];
        for p in pts {
            rows[usize::from(p[1] > c[1])].push(p);
        }
        rows.into_iter()
            .filter(|r| !r.is_empty())
            .map(|mut r| {
                r.sort_by(|a, b| a[0].total_cmp(&b[0]));
                line(0, r)
            })
            .collect()
    } else {
        let mut p = pts;
        p.sort_by(|a, b| {
            let ang = |q: &[f64; 3]| (q[1] - c[1]).atan2(q[0] - c[0]);
            ang(a).total_cmp(&ang(b))
        });
        vec![line(1, p)]
    }
}

fn particles(
    s: &SetupContinuum,
    b: &SetupBridge,
    c: &Coarse,
    step: u64,
    time: f64,
) -> Result<String, String> {
    let d = s.dim as usize;
    let n = b.coarse_set.len();
    if d == 0 || c.d.len() != n * d {
        return Err(format!(
            "coarse({step}) has {} values for {n} particles",
            c.d.len()
        ));
    }
    let np = s.x.len() / d;
    let thermal = c.temperature.len() == n;
    let values: Vec<f64> = if thermal {
        c.temperature.clone()
    } else {
        (0..n)
            .map(|i| (0..d).map(|k| c.d[i * d + k].powi(2)).sum::<f64>().sqrt())
            .collect()
    };
    let (colours, lo, hi) = coloured(&values, !thermal);
    let size = (0..d)
        .map(|k| s.support.get(k).copied().unwrap_or(1.0))
        .fold(f64::INFINITY, f64::min)
        * 0.25;
    let mut spheres = Vec::with_capacity(n);
    for (i, col) in b.coarse_set.iter().zip(colours) {
        let i = *i as usize;
        if i >= np {
            return Err(format!("the coarse set names particle {i} of {np}"));
        }
        let k = spheres.len();
        let mut p = p3(&s.x, i, d);
        let q = p3(&c.d, k, d);
        for j in 0..3 {
            p[j] += q[j];
        }
        spheres.push(sphere(p, size, col));
    }
    let what = if thermal { "temperature" } else { "|d|" };
    Ok(json!({
        "deletions": [],
        "entities": [
            {"timestamp": stamp(time), "frame_id": "atp", "id": "particles", "lifetime": {"sec": 0, "nsec": 0},
             "frame_locked": false, "metadata": meta(step, time, what, lo, hi), "spheres": spheres},
        ]
    })
    .to_string())
}
