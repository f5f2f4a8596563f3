//! Coupling mathematics between the RKPM particle solver and molecular dynamics (DESIGN §1, §8 "Bridge").
//!
//! Pure numerical library: no transport, no I/O. Every routine is deterministic (fixed summation order).
//!
//! - [`thk`]: time-history kernels (THK) of the eliminated fine-scale lattice — the exact 1D harmonic-chain
//!   kernels and the numeric impulse response of a generic half-lattice under velocity Verlet — plus the
//!   lock-step convolution split ([`thk::ThkHistory`], [`thk::NearField`]). 2D hexagonal lattice: per-offset
//!   kernels ([`thk::ThkKernel2d`]; static-split form with the exact static response [`thk::static_response`],
//!   tapers), real-space and Fourier evaluation ([`thk::ThkHistory2d`], [`thk::ThkFourier2d`]), disk cache,
//!   stability probe and the `atp kernel` report ([`thk::kernel_report`]).
//! - [`bessel`]: Bessel functions of the first kind, integer order, for the chain kernels.
//! - [`ghost`]: coarse (particle) displacement at ghost and boundary atom sites over the MD sub-steps, and the
//!   2D ghost row (coarse part + THK fine part, [`ghost::GhostRow2d`]).
//! - [`projection`]: mass-weighted least-squares projection of atomic displacements onto particle coefficients.
//! - [`overlap`]: atomistic internal force lumped onto the particles whose support touches an atom.
//! - [`thermal`]: finite-difference heat diffusion over Ω_md and energy-exact velocity rescaling per cell
//!   (seed Eq. 4–6).
//!
//! References: G. J. Wagner, W. K. Liu, "Coupling of atomistic and continuum simulations using a bridging
//! scale decomposition", J. Comput. Phys. 190 (2003); Xu, Yu, Chen (2013), the paper in `seed/`.
#![deny(missing_docs)]

pub mod bessel;
mod error;
pub mod ghost;
pub mod overlap;
pub mod projection;
mod table;
pub mod thermal;
pub mod thk;

pub use error::BridgeError;
