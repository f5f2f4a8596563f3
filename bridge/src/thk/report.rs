//! Computes the 2D THK kernels of a scene and reports them (static gain, decay, cost, time taken): the
//! library side of `atp kernel SCENE`.

use std::fmt;
use std::path::Path;
use std::time::Instant;

use super::cache::CachedKernel2d;
use super::hex::{HexLattice, Side};
use super::kernel::KernelForm;
use super::kernel2d::{Taper, ThkKernel2d};
use super::probe::{stability_probe, ProbeResult};
use crate::BridgeError;

/// Which 2D kernel to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelKind {
    /// [`ThkKernel2d::numeric`] in the given form (plain velocity form: G_j = δ_{j0}I).
    Plain(KernelForm),
    /// [`ThkKernel2d::numeric_split`]: velocity form relative to the static response (recommended when
    /// truncating).
    StaticSplit,
}

/// Everything a 2D kernel depends on (the scene keys).
#[derive(Debug, Clone, PartialEq)]
pub struct KernelSpec {
    /// The linearised lattice and potential.
    pub lattice: HexLattice,
    /// MD time step δt [time].
    pub dt: f64,
    /// Truncation time t_c [time].
    pub t_c: f64,
    /// In-plane neighbours kept J (`None` = all M offsets).
    pub neighbours: Option<usize>,
    /// Kernel kind.
    pub kind: KernelKind,
    /// Window of the dynamic part after truncation ([`ThkKernel2d::tapered`]; static-split only —
    /// anything but [`Taper::Abrupt`] with another kind is an error).
    pub taper: Taper,
    /// Sides to build (a strip has both).
    pub sides: Vec<Side>,
    /// MD steps of the [`stability_probe`] (12-row strip between the bottom and top kernels); 0 = no probe.
    /// A few thousand steps catch the growth of the unstable truncations seen so far.
    pub probe_steps: usize,
}

/// Report of one side's kernel.
#[derive(Debug, Clone, PartialEq)]
pub struct SideReport {
    /// Which side.
    pub side: Side,
    /// Uniform static gain Σ_j G_j (velocity) or Σ_k Σ_j Θ_{k,j} (displacement), 2×2 row-major
    /// [dimensionless]; I for a drift-free boundary.
    pub static_gain: [f64; 4],
    /// max |gain − I| [dimensionless].
    pub gain_error: f64,
    /// Static map at the nearest offset j = 0 (G_0, 2×2) [dimensionless].
    pub static_nearest: [f64; 4],
    /// Offsets kept |𝒥|.
    pub offsets: usize,
    /// Lags K + 1.
    pub lags: usize,
    /// Largest |coefficient| over the first 10 % of the lags [dimensionless].
    pub head: f64,
    /// Largest |coefficient| over the last 10 % of the lags (the part truncation cuts) [dimensionless].
    pub tail: f64,
    /// Envelope decay exponent p ≈ ln(env(t_c/2)/env(t_c)) / ln 2 (envelope = largest |coefficient| over
    /// the surrounding 10 % of the lags); t^{−3/2} gives 1.5, a non-decaying kernel 0.
    pub decay_exponent: f64,
    /// THK flops per MD step per boundary atom in real space ([`super::ThkHistory2d`]: 8 · lags of the
    /// effective kernel · offsets).
    pub flops_per_atom: u64,
    /// The same per Fourier mode along the row ([`super::ThkFourier2d`], all offsets only; else `None`).
    pub fourier_flops_per_atom: Option<u64>,
    /// Whether [`ThkKernel2d::validate`] accepts the kernel (else the one-line reason).
    pub accepted: Result<(), String>,
    /// Cache outcome and file, one line (`None` without a cache directory).
    pub cache: Option<String>,
    /// Wall time to obtain the kernel (compute or cache read) [s].
    pub seconds: f64,
}

/// The report of [`kernel_report`]: one [`SideReport`] per side.
#[derive(Debug, Clone, PartialEq)]
pub struct KernelReport {
    /// The request.
    pub spec: KernelSpec,
    /// Per side, in the order of `spec.sides`.
    pub sides: Vec<SideReport>,
    /// Outcome of the stability probe (`spec.probe_steps` > 0) and its wall time [s].
    pub probe: Option<(ProbeResult, f64)>,
}

/// Largest |x| of the lag window [lo, hi) over all offsets and components.
fn window_max(k: &ThkKernel2d, lo: usize, hi: usize) -> f64 {
    let no = k.n_offsets();
    let mut m = 0.0_f64;
    for lag in lo..hi.min(k.lags()) {
        for oi in 0..no {
            m = k.block(lag, oi).iter().fold(m, |m, x| m.max(x.abs()));
        }
    }
    m
}

/// The kernel of `spec` on `side` without the cache.
fn compute(spec: &KernelSpec, side: Side) -> Result<ThkKernel2d, BridgeError> {
    match spec.kind {
        KernelKind::Plain(form) => {
            ThkKernel2d::numeric(&spec.lattice, side, spec.dt, spec.t_c, form)?
                .truncated(None, spec.neighbours)
        }
        KernelKind::StaticSplit => {
            ThkKernel2d::numeric_split(&spec.lattice, side, spec.dt, spec.t_c)?
                .truncated(None, spec.neighbours)
        }
    }
}

fn side_report(
    spec: &KernelSpec,
    side: Side,
    cache_dir: Option<&Path>,
) -> Result<(SideReport, ThkKernel2d), BridgeError> {
    let t0 = Instant::now();
    let (kernel, cache) = side_kernel(spec, side, cache_dir)?;
    let seconds = t0.elapsed().as_secs_f64();
    side_summary(side, kernel, cache, seconds)
}

impl KernelSpec {
    /// The kernel of `side` through the disk cache in `dir` ([`ThkKernel2d::cached`] or
    /// [`ThkKernel2d::cached_split`] as `kind`), with the spec's taper applied.
    pub fn cached(&self, side: Side, dir: &Path) -> Result<CachedKernel2d, BridgeError> {
        let mut c = match self.kind {
            KernelKind::Plain(form) => ThkKernel2d::cached(
                dir,
                &self.lattice,
                side,
                self.dt,
                self.t_c,
                self.neighbours,
                form,
            ),
            KernelKind::StaticSplit => ThkKernel2d::cached_split(
                dir,
                &self.lattice,
                side,
                self.dt,
                self.t_c,
                self.neighbours,
            ),
        }?;
        c.kernel = self.tapered(c.kernel)?;
        Ok(c)
    }

    fn tapered(&self, k: ThkKernel2d) -> Result<ThkKernel2d, BridgeError> {
        if self.taper == Taper::Abrupt {
            Ok(k)
        } else {
            k.tapered(self.taper)
        }
    }
}

/// The kernel of one side, tapered (through the cache if given), and the cache line.
fn side_kernel(
    spec: &KernelSpec,
    side: Side,
    cache_dir: Option<&Path>,
) -> Result<(ThkKernel2d, Option<String>), BridgeError> {
    Ok(match cache_dir {
        None => (spec.tapered(compute(spec, side)?)?, None),
        Some(dir) => match spec.cached(side, dir) {
            Ok(c) => {
                let line = c.to_string();
                (c.kernel, Some(line))
            }
            // The cache path refuses a kernel that fails the gain check; report it all the same.
            Err(BridgeError::UnstableKernel { .. }) => (
                spec.tapered(compute(spec, side)?)?,
                Some("kernel cache: not used (kernel refused by the gain check)".into()),
            ),
            Err(e) => return Err(e),
        },
    })
}

/// The report of one side's kernel.
fn side_summary(
    side: Side,
    kernel: ThkKernel2d,
    cache: Option<String>,
    seconds: f64,
) -> Result<(SideReport, ThkKernel2d), BridgeError> {
    let g = kernel.uniform_gain();
    let gain_error = [g[0] - 1.0, g[1], g[2], g[3] - 1.0]
        .iter()
        .fold(0.0_f64, |m, x| m.max(x.abs()));
    let zero = kernel.offsets.iter().position(|&j| j == 0).unwrap_or(0);
    let static_nearest = match (&kernel.static_map, kernel.form) {
        (Some(gm), _) => [
            gm[4 * zero],
            gm[4 * zero + 1],
            gm[4 * zero + 2],
            gm[4 * zero + 3],
        ],
        (None, KernelForm::Velocity) => [1.0, 0.0, 0.0, 1.0],
        (None, KernelForm::Displacement) => {
            let mut s = [0.0; 4];
            for lag in 0..kernel.lags() {
                for (x, c) in s.iter_mut().zip(kernel.block(lag, zero)) {
                    *x += c;
                }
            }
            s
        }
    };
    let lags = kernel.lags();
    let w = (lags / 10).max(1);
    let head = window_max(&kernel, 0, w);
    let tail = window_max(&kernel, lags.saturating_sub(w), lags);
    let mid = window_max(
        &kernel,
        (lags / 2).saturating_sub(w / 2),
        lags / 2 + w.div_ceil(2),
    );
    let decay_exponent = if mid > 0.0 && tail > 0.0 {
        (mid / tail).ln() / 2.0_f64.ln()
    } else {
        0.0
    };
    let eff_lags = kernel.effective_displacement().len() / (4 * kernel.n_offsets().max(1));
    let accepted = kernel.validate().map_err(|e| e.to_string());
    let fourier_flops_per_atom = super::ThkFourier2d::new(&kernel)
        .ok()
        .map(|f| f.flops_per_step() / kernel.atoms_per_row.max(1) as u64);
    let report = SideReport {
        side,
        static_gain: g,
        gain_error,
        static_nearest,
        offsets: kernel.n_offsets(),
        lags,
        head,
        tail,
        decay_exponent,
        flops_per_atom: 8 * (eff_lags * kernel.n_offsets()) as u64,
        fourier_flops_per_atom,
        accepted,
        cache,
        seconds,
    };
    Ok((report, kernel))
}

/// Computes (or reads from the cache in `cache_dir`) the kernels of `spec` for each side and reports them:
/// static gain and its error, the static map at the nearest offset, decay (head/tail magnitudes and the
/// envelope exponent), offsets, lags, THK flops per boundary atom and MD step, acceptance by the gain check,
/// cache outcome and time taken; with `spec.probe_steps` > 0 also the [`stability_probe`] of the bottom and
/// top kernels (computed for the probe if a side was not requested). Errors: invalid lattice or parameters
/// (typed, one line).
pub fn kernel_report(
    spec: &KernelSpec,
    cache_dir: Option<&Path>,
) -> Result<KernelReport, BridgeError> {
    spec.lattice.check()?;
    if spec.sides.is_empty() {
        return Err(BridgeError::Invalid {
            what: "kernel report",
            reason: "no side requested".into(),
        });
    }
    let built = spec
        .sides
        .iter()
        .map(|&s| side_report(spec, s, cache_dir))
        .collect::<Result<Vec<_>, _>>()?;
    let probe = if spec.probe_steps > 0 {
        let kernel_of = |side: Side| -> Result<ThkKernel2d, BridgeError> {
            match built.iter().find(|(r, _)| r.side == side) {
                Some((_, k)) => Ok(k.clone()),
                None if spec.taper == Taper::Abrupt => compute(spec, side),
                None => compute(spec, side)?.tapered(spec.taper),
            }
        };
        let (b, t) = (kernel_of(Side::Bottom)?, kernel_of(Side::Top)?);
        let t0 = Instant::now();
        match stability_probe(&spec.lattice, &b, &t, 12, spec.probe_steps) {
            Ok(r) => Some((r, t0.elapsed().as_secs_f64())),
            // A kernel the gain check refuses cannot be probed; its side line says why.
            Err(BridgeError::UnstableKernel { .. }) => None,
            Err(e) => return Err(e),
        }
    } else {
        None
    };
    Ok(KernelReport {
        spec: spec.clone(),
        sides: built.into_iter().map(|(r, _)| r).collect(),
        probe,
    })
}

impl fmt::Display for KernelReport {
    /// A header line with the lattice and truncation, then one line per side.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.spec;
        let l = &s.lattice;
        writeln!(
            f,
            "THK kernels: hex NN lattice a = {}, m = {}, k_r = {:.6e}, k_t = {:.6e}, M = {}; δt = {}, t_c = {}, \
             J = {}, {}{}",
            l.spacing,
            l.mass,
            l.k_radial,
            l.k_transverse,
            l.atoms_per_row,
            s.dt,
            s.t_c,
            s.neighbours.map_or("all".into(), |j| j.to_string()),
            match s.kind {
                KernelKind::Plain(KernelForm::Velocity) => "plain velocity form",
                KernelKind::Plain(KernelForm::Displacement) => "displacement form",
                KernelKind::StaticSplit => "static-split velocity form",
            },
            match s.taper {
                Taper::Abrupt => "",
                Taper::Bartlett => ", Bartlett taper",
                Taper::Parzen => ", Parzen taper",
            }
        )?;
        for r in &self.sides {
            write!(
                f,
                "  {:?}: {} offsets × {} lags; static gain [{:.6}, {:.2e}; {:.2e}, {:.6}] (|gain − I| = {:.1e}), \
                 G_0 = [{:.4}, {:.4}; {:.4}, {:.4}]; decay max|coef| {:.2e} (first 10 %) → {:.2e} (last 10 %), \
                 envelope ~ t^-{:.2}; {} flops/atom/step{}; {}; {:.3} s",
                r.side,
                r.offsets,
                r.lags,
                r.static_gain[0],
                r.static_gain[1],
                r.static_gain[2],
                r.static_gain[3],
                r.gain_error,
                r.static_nearest[0],
                r.static_nearest[1],
                r.static_nearest[2],
                r.static_nearest[3],
                r.head,
                r.tail,
                r.decay_exponent,
                r.flops_per_atom,
                r.fourier_flops_per_atom
                    .map_or(String::new(), |f| format!(" ({f} per Fourier mode along the row)")),
                match &r.accepted {
                    Ok(()) => "accepted".to_string(),
                    Err(e) => format!("REFUSED: {e}"),
                },
                r.seconds
            )?;
            if let Some(c) = &r.cache {
                write!(f, "; {c}")?;
            }
            writeln!(f)?;
        }
        if let Some((p, secs)) = &self.probe {
            writeln!(
                f,
                "  stability probe ({} MD steps, 12-row strip, packet at rest): energy at the end {:.3e} E0, \
                 largest {:.3e} E0 — {}; {secs:.3} s",
                p.steps,
                p.energy_end,
                p.energy_max,
                if p.grew() {
                    "WARNING: the boundary pumped energy in (unstable truncation)"
                } else {
                    "no growth"
                }
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: KernelKind, t_c: f64, neighbours: Option<usize>) -> KernelSpec {
        KernelSpec {
            lattice: HexLattice {
                k_transverse: 0.1,
                ..HexLattice::harmonic(1.0, 1.0, 1.0, 8)
            },
            dt: 0.2,
            t_c,
            neighbours,
            kind,
            sides: vec![Side::Bottom, Side::Top],
            probe_steps: 0,
            taper: Taper::Abrupt,
        }
    }

    #[test]
    fn report_shows_gain_decay_and_refusal() {
        let r = kernel_report(&spec(KernelKind::StaticSplit, 40.0, Some(2)), None).expect("report");
        let text = r.to_string();
        print!("{text}");
        assert_eq!(text.lines().count(), 3);
        for s in &r.sides {
            assert!(s.gain_error < 1e-12, "{}", s.gain_error);
            assert!(s.accepted.is_ok());
            assert_eq!(s.offsets, 6);
            assert_eq!(s.lags, 201);
            // The static-split kernel decays; the plain one does not (its j ≠ 0 coefficients settle at −S_∞).
            assert!(s.tail < 0.2 * s.head, "{} vs {}", s.tail, s.head);
        }
        let plain = kernel_report(
            &spec(KernelKind::Plain(KernelForm::Velocity), 40.0, Some(2)),
            None,
        )
        .expect("plain");
        // All offsets: the Fourier evaluation is offered and cheaper.
        let all = kernel_report(&spec(KernelKind::StaticSplit, 40.0, None), None).expect("all");
        for s in &all.sides {
            let f = s.fourier_flops_per_atom.expect("fourier cost");
            assert!(f < s.flops_per_atom, "{f} vs {}", s.flops_per_atom);
        }
        assert!(r.sides.iter().all(|s| s.fourier_flops_per_atom.is_none()));
        for (p, s) in plain.sides.iter().zip(&r.sides) {
            assert!(p.tail > 3.0 * s.tail, "{} vs {}", p.tail, s.tail);
            assert!(p.decay_exponent < s.decay_exponent);
        }
        // A short displacement kernel loses static gain: reported as refused, not an error.
        let d = kernel_report(
            &spec(KernelKind::Plain(KernelForm::Displacement), 2.0, Some(0)),
            None,
        )
        .expect("displacement");
        print!("{d}");
        assert!(d
            .sides
            .iter()
            .all(|s| s.accepted.is_err() && s.gain_error > 1e-3));
        // Bad input is a typed error.
        let mut bad = spec(KernelKind::StaticSplit, 4.0, None);
        bad.dt = -1.0;
        assert!(matches!(
            kernel_report(&bad, None),
            Err(BridgeError::InvalidParameter { name: "dt", .. })
        ));
        // With the probe: the plain form truncated at t_c = 20 grows, the static split does not.
        let mut ps = spec(KernelKind::StaticSplit, 20.0, None);
        ps.probe_steps = 1500;
        ps.sides = vec![Side::Top];
        let good = kernel_report(&ps, None).expect("probe split");
        ps.kind = KernelKind::Plain(KernelForm::Velocity);
        let bad = kernel_report(&ps, None).expect("probe plain");
        print!("{good}{bad}");
        assert!(good.probe.is_some_and(|(p, _)| !p.grew()));
        assert!(bad.probe.is_some_and(|(p, _)| p.grew()));
        assert!(bad.to_string().contains("WARNING"));
        // A Bartlett taper on a short, wide truncation: the abrupt cut grows, the tapered one does not.
        let mut short = spec(KernelKind::StaticSplit, 10.0, None);
        short.lattice.atoms_per_row = 16;
        short.probe_steps = 3000;
        let abrupt = kernel_report(&short, None).expect("abrupt");
        short.taper = Taper::Bartlett;
        let tapered = kernel_report(&short, None).expect("tapered");
        print!("{abrupt}{tapered}");
        assert!(abrupt.probe.is_some_and(|(p, _)| p.grew()));
        assert!(tapered.probe.is_some_and(|(p, _)| !p.grew()));
        assert!(tapered.sides.iter().all(|s| s.gain_error < 1e-12));
        let mut wrong = spec(KernelKind::Plain(KernelForm::Velocity), 4.0, None);
        wrong.taper = Taper::Parzen;
        assert!(matches!(
            kernel_report(&wrong, None),
            Err(BridgeError::Invalid { .. })
        ));
        let mut none = spec(KernelKind::StaticSplit, 4.0, None);
        none.sides.clear();
        assert!(kernel_report(&none, None).is_err());
    }

    #[test]
    fn report_through_the_cache_says_missing_then_hit() {
        let dir = std::env::temp_dir().join(format!("atp-thk-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let sp = spec(KernelKind::StaticSplit, 4.0, Some(1));
        let first = kernel_report(&sp, Some(&dir)).expect("first");
        let second = kernel_report(&sp, Some(&dir)).expect("second");
        print!("{first}{second}");
        for (a, b) in first.sides.iter().zip(&second.sides) {
            assert!(a.cache.as_deref().is_some_and(|c| c.contains("missing")));
            assert!(b.cache.as_deref().is_some_and(|c| c.ends_with(": hit")));
            assert_eq!(a.static_gain, b.static_gain);
            assert_eq!(a.head, b.head);
        }
        // A displacement kernel refused by the gain check through the cache path is reported, not an error.
        let d = kernel_report(
            &spec(KernelKind::Plain(KernelForm::Displacement), 2.0, Some(0)),
            Some(&dir),
        )
        .expect("refused kernel reported");
        assert!(d.sides.iter().all(|s| s.accepted.is_err()));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
