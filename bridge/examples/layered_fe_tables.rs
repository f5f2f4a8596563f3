//! The Fe EAM tables of `tests/layered.rs` (figures, not tests):
//! `cargo run --release -p bridge --example layered_fe_tables -- absorption|harmonic|decay`
//! (`absorption`: energy left against t_c, taper and offsets kept, THK/EAM cost per MD step, ~5 min;
//! `harmonic`: the same packet on the harmonic chain of the FD constants (`FE_TC`, `FE_TAPER`, `FE_STEPS`);
//! `decay`: how the kernel's dynamic part decays).

#[allow(dead_code, unused_imports)]
#[path = "../tests/layered.rs"]
mod layered;

fn main() {
    match std::env::args().nth(1).as_deref() {
        Some("absorption") => layered::fe_absorption_table(),
        Some("harmonic") => layered::fe_harmonic_check(),
        Some("decay") => layered::fe_kernel_decay(),
        _ => {
            eprintln!("usage: layered_fe_tables absorption|harmonic|decay");
            std::process::exit(2);
        }
    }
}
