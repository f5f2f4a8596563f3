//! The closed Fe patch's THK table of `tests/patch3d.rs` (figures, not a test):
//! `cargo run --release -p bridge --example patch_fe_table` — the radial packet's spurious energy against
//! the all-atom block and the THK's cost per MD step over the EAM forces, against J, t_c and taper (~3 min).

#[allow(dead_code, unused_imports)]
#[path = "../tests/patch3d.rs"]
mod patch3d;

fn main() {
    patch3d::patch_table();
}
