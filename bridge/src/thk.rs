//! Time-history kernels (THK): the generalised Langevin boundary that absorbs fine-scale waves at Γ_md.
//!
//! Discrete convention (MD steps of length δt, global MD step index m): boundary fine-scale displacement
//! history u_b^m (n_boundary numbers per step), ghost fine-scale displacement u_g^m (n_ghost numbers),
//! u_b^m = 0 for m < 0.
//!
//! - velocity form:     u_g^m = u_b^m − Σ_{k=0}^{K} B_k (u_b^{m−k} − u_b^{m−k−1})
//! - displacement form: u_g^m = Σ_{k=0}^{K} Θ_k u_b^{m−k}
//!
//! (for matrix kernels "u_b^m" in the velocity form maps ghost dof i to boundary dof i, the rigid-translation
//! response; see [`ThkKernel`]).

mod half_lattice;
mod history;
mod kernel;

pub use half_lattice::{HalfLattice, LayerCoupling};
pub use history::{NearField, ThkHistory};
pub use kernel::{KernelForm, ThkKernel, GAIN_TOLERANCE};
