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
//!
//! 2D hexagonal lattice: [`HexLattice`] builds the layered half-lattice, [`ThkKernel2d`] holds one 2×2 kernel
//! per in-plane neighbour offset (truncated in time and in neighbours), [`ThkHistory2d`] evaluates the
//! circulant convolution per MD step; [`ThkFourier2d`] evaluates the same convolution per Fourier mode along a
//! periodic interface (all offsets at the cost of a few).
//!
//! Any layered lattice periodic along the interface (force constants from any potential, e.g. by finite
//! differences of the MD engine's forces): [`LayeredLattice`], [`ThkLayeredKernel`] (static-split kernels
//! per Fourier mode along the interface directions) and [`LayeredThk`] (the per-step convolution).

mod bath;
pub mod cache;
pub(crate) mod fourier;
mod half_lattice;
mod hex;
mod history;
mod kernel;
mod kernel2d;
mod layered;
mod patch;
mod probe;
mod report;
mod sparse;
mod statics;

pub use bath::{
    clamped_covariance, splitmix64, stream_seed, BathConfig, BathState, NormalRng, PhononBath,
    FRONT_TOLERANCE,
};
pub use cache::{CacheProblem, CacheStatus, CachedKernel2d, KernelCache, KernelKey};
pub use fourier::{RowThk, ThkFourier2d};
pub use half_lattice::{HalfLattice, LayerCoupling};
pub use hex::{HexLattice, Side};
pub use history::{HistoryState, NearField, ThkHistory};
pub(crate) use kernel::positive as positive_param;
pub use kernel::{KernelForm, ThkKernel, GAIN_TOLERANCE};
pub use kernel2d::{Taper, ThkHistory2d, ThkKernel2d};
pub use layered::{LayeredFourier, LayeredLattice, LayeredReal, LayeredThk, ThkLayeredKernel};
pub use patch::{FaceLattice, PatchThk, FACE_NAMES};
pub use probe::{stability_probe, ProbeResult};
pub use report::{kernel_report, KernelKind, KernelReport, KernelSpec, SideReport};
pub use sparse::SparseThkHistory;
pub use statics::static_response;
