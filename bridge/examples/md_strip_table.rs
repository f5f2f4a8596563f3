//! The full spurious-energy table of the hex LJ strip with the real MD engine (t_c × J, real space and
//! Fourier, Bartlett taper; THK / force wall time), 30–80 s on a busy 2-core machine:
//! `cargo run --release -p bridge --example md_strip_table`. Set-up and figures: `tests/md_strip.rs`.
//! Exits non-zero if the real-space and Fourier evaluations of the all-offset kernel disagree beyond
//! round-off.

#[path = "../tests/common/md_strip.rs"]
mod md_strip;

use bridge::thk::Taper;
use md_strip::*;

fn main() {
    header();
    let case = Case::new(AMPLITUDE);
    let full = full_kernels();
    let tcs = [
        Some(5.0),
        Some(10.0),
        Some(20.0),
        Some(40.0),
        Some(80.0),
        None,
    ];
    let mut rows: Vec<(Option<usize>, bool, Taper)> = [0, 2, 4, 8, 15]
        .iter()
        .map(|&j| (Some(j), false, Taper::Abrupt))
        .collect();
    rows.push((None, false, Taper::Abrupt));
    rows.push((None, true, Taper::Abrupt));
    rows.push((None, true, Taper::Bartlett));
    let (text, cells) = table(&case, &full, &tcs, &rows);
    print!("{text}");
    // Real space and Fourier evaluation of the same all-offset kernel agree to round-off (the final
    // displacements, relative to the packet's largest; the spurious energy itself is a difference).
    let scale = AMPLITUDE * spacing();
    for &tc in &tcs {
        let (a, b) = (find(&cells, tc, None, false), find(&cells, tc, None, true));
        let d = a
            .run
            .u
            .iter()
            .zip(&b.run.u)
            .fold(0.0_f64, |w, (p, q)| w.max((p - q).abs()));
        println!(
            "t_c {tc:?}: real space vs Fourier, max |Δu| / A = {:.2e}",
            d / scale
        );
        assert!(
            d <= 1e-10 * scale,
            "t_c {tc:?}: {} vs {}",
            a.spurious,
            b.spurious
        );
    }
}
