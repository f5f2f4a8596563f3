//! The phonon bath's tables of `tests/bath.rs` (figures, not tests):
//! `cargo run --release -p bridge --example bath_tables -- probe|spectrum`
//! (`probe`: the hex strip's ⟨T⟩/T with THK + R, `TC`, `NH`, `NA`, `GAMMA`, `STEPS`, `LJ=1`;
//! `spectrum`: the chain's noise/dissipation ratio per frequency).

#[allow(dead_code, unused_imports)]
#[path = "../tests/bath.rs"]
mod bath;

fn main() {
    match std::env::args().nth(1).as_deref() {
        Some("probe") => bath::hex_strip_probe(),
        Some("spectrum") => bath::spectrum_report(),
        _ => {
            eprintln!("usage: bath_tables probe|spectrum");
            std::process::exit(2);
        }
    }
}
