//! Spurious energy of the 2D hexagonal THK boundary against in-plane neighbours kept (J) and truncation time
//! (t_c), beside the THK cost per MD step relative to the force computation.
//!
//! `cargo run --release -p bridge --example thk2d_table [PROBE_STEPS]` (default 3000; 0 skips the stability
//! probe table)

#[path = "../tests/common/hex_strip.rs"]
mod hex_strip;

fn main() {
    // MD steps of the stability probe per cell (first argument; default 3000, 0 = none).
    let probe = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3000);
    print!("{}", hex_strip::table(probe, false).0);
}
