//! Spurious energy of the 2D hexagonal THK boundary against in-plane neighbours kept (J) and truncation time
//! (t_c), beside the THK cost per MD step relative to the force computation.
//!
//! `cargo run --release -p bridge --example thk2d_table`

#[path = "../tests/common/hex_strip.rs"]
mod hex_strip;

fn main() {
    print!("{}", hex_strip::table().0);
}
