//! The random term of the generalized Langevin boundary: a phonon heat bath that generates the ghost
//! fine-scale displacement R^m of the eliminated lattice at temperature T, consistent with the THK kernel by
//! fluctuation–dissipation (Adelman & Doll 1976; Park, Karpov & Liu 2005; Karpov, Park & Liu 2007).
//!
//! # What R is
//!
//! For a harmonic eliminated region the ghost fine-scale displacement is exactly
//! u_g^m = Σ_k Θ_k u_b^{m−k} + R^m: the THK convolution of the boundary history ([`super::ThkHistory`]) plus
//! the motion the eliminated atoms would have at the ghost sites with the MD boundary clamped at zero fine
//! displacement, started from the canonical distribution of the clamped eliminated region at T. The caller
//! adds R^m to the THK ghost displacement of MD step m (for the lock-step split: to the history term h_s,
//! [`PhononBath::add_next_into`]), nothing else changes.
//!
//! # Construction
//!
//! An explicit reservoir: the clamped half-lattice ([`HalfLattice`], layers 1..=N, N = N_h + N_a) integrated
//! with the same velocity Verlet and the same δt as the MD, the MD side clamped (layers ≤ 0 at zero), and a
//! thermostat on the last N_a layers only. R^m is the displacement of layers 1..=R (R = the lattice's range)
//! after m steps. The thermostat is made of exact Ornstein–Uhlenbeck velocity steps after each Verlet step:
//!
//! - a ramp of relative-velocity friction between absorbing layers i and i + 1 (same site and component):
//!   w = v_a − v_b ← c w + √((1 − c²)2k_BT/m) ξ with v_a + v_b kept, c = e^{−γ_i δt},
//!   γ_i = γ_max (i/(N_a − 2))², i = 1..=N_a − 2. It damps a wave of layer wavenumber q at a rate ∝ γ q², so
//!   short waves die in the ramp while long ones cross it without reflection;
//! - the matched end: the last layer has half the mass and the friction matrix Z = √(m K) per site
//!   (K = Σ_o o² K_o, K_o the site row sums of −Φ_o: the long-wave impedance of the layer chain), exact OU
//!   per site (v ← e^{−Γδt} v + √((k_BT/m_e)(I − e^{−2Γδt})) ξ, Γ = Z/m_e, m_e = m/2). For the chain the
//!   half-mass end with the dashpot √(km) reflects r = (cos(q/2) − 1)/(cos(q/2) + 1) ≈ −q²/16: long waves
//!   leave.
//! - The far end is free: the couplings to missing layers are removed by adding the site row sums of Φ_o to
//!   the diagonal (the chain's last atom has the spring k, not 2k).
//!
//! Absolute (per-atom) friction was tried first: at any ramp length it reflects the long waves (ω below the
//! friction), and the finite reservoir then rings: its noise spectrum at the ghost was 0.3–1.6 times the
//! dissipation of the kernel for ω < 0.1ω₀ (chain, t_c = 20/ω₀), and the chain in contact settled at
//! 0.976 ± 0.008 T. With the relative ramp and the matched end (defaults) the ratio is 1 within 8.5 % at
//! every ω and within 1.9 % below 0.1ω₀ (t_c = 20/ω₀; 4.4 % and 1.5 % at t_c = 100/ω₀; the `spectrum_report`
//! test prints it).
//!
//! # What is exact, what is approximate
//!
//! - **Invariant distribution, exact.** Velocity Verlet conserves the quadratic "shadow" energy
//!   H̃ = ½vᵀMv + ½xᵀΦ̃x with Φ̃ = Φ − (δt²/4)ΦM⁻¹Φ (Φ the reservoir's force constants) and preserves volume,
//!   and the O step preserves the velocity marginal of ρ̃ ∝ exp(−H̃/k_BT) on any subset of atoms, so ρ̃ is
//!   invariant for any N_a, γ. The initial state is drawn from ρ̃ directly (banded Cholesky of Φ̃, which
//!   exists iff the reservoir is stable, ω_max δt < 2): the process is stationary from step 0, with no burn-in
//!   and no drift for arbitrarily long runs. Equal-time statistics at every step: ⟨R Rᵀ⟩ = k_BT (Φ̃⁻¹)_gg and
//!   ⟨Ṙ Ṙᵀ⟩ = (k_BT/m) I (Ṙ = the reservoir's Verlet velocity at the ghost dofs).
//! - **Equal time vs the semi-infinite lattice.** (Φ̃⁻¹)_gg = (Φ⁻¹)_gg + O((ω δt)²/4): for the chain
//!   (Φ_0 = 2k, Φ_1 = −k, free far end) Φ⁻¹ = min(i, j)/k exactly for any N (the bond stretches are
//!   independent, ⟨R_g²⟩ = k_BT g/k for layer g), and ⟨R_g²⟩ = k_BT(g/k + (δt²/4m)[(I − δt²Φ/4m)⁻¹]_gg) ≈
//!   k_BT(g/k + δt²/4m). For lattices whose layers hold several sites the free far end also changes the
//!   non-uniform static modes, by ~e^{−2κN} (κ the slowest decay rate of a static in-plane mode into the
//!   lattice, ≈ (2π/period)·(layer spacing) for the hex strip): approximate, exponentially small in N.
//! - **Time correlation, exact up to t_c.** With C_n = ⟨R^{m+n} R^{mT}⟩ and the boundary force of the random
//!   term f_b = −Φ_bg R ([`PhononBath::boundary_force_into`]), the discrete fluctuation–dissipation relation of
//!   velocity Verlet is
//!
//!   ½(C_n + C_{n+1}) (−Φ_bg)ᵀ = k_BT D_n,   D_n = S_∞ − S_n,
//!
//!   S_n the discrete step response of [`ThkKernel::numeric`] (S_∞ its static limit): D_n is the
//!   velocity-form kernel B_n of the chain (S_∞ = 1) and the dynamic part of the static-split hex kernel
//!   ([`super::ThkKernel2d::numeric_split`]). (Per mode of frequency ω, cos θ = 1 − ω²δt²/2: the step kernel
//!   is cos((n+½)θ)/cos(θ/2), the autocorrelation cos(nθ)·k_BT/(ω²(1 − ω²δt²/4)), and cos²(θ/2) =
//!   1 − ω²δt²/4 cancels the shadow factor; the half-step average is the Verlet form of the continuous
//!   ⟨R(t)R(0)⟩(−Φ_bg)ᵀ = k_BT B(t).) The reservoir reproduces the infinite clamped lattice's C_n exactly (to
//!   the front tolerance, 1e-10 relative) for n ≤ K = round(t_c/δt) when N_h ≥ the depth a disturbance at
//!   the ghost layers reaches in ⌈(K+1)/2⌉ steps plus R ([`PhononBath::required_layers`]): C_n needs the state
//!   at step m + n/2 propagated n/2 steps forward and back, which never meets the thermostat.
//! - **Approximate.** Beyond t_c the noise keeps the correlation of the finite reservoir (≈ that of the
//!   semi-infinite lattice: noise/dissipation within 8.5 % at every ω for the chain at t_c = 20/ω₀, within
//!   4.4 % at t_c = 100/ω₀; `spectrum_report` in `tests/bath.rs`), while the truncated kernel dissipates
//!   nothing beyond t_c. That tail is the residue of the contact temperature. Measured: the chain of 50 atoms
//!   holds T within its ~1 % sampling error at t_c = 20/ω₀ (velocity and displacement forms, exact_chain and
//!   numeric kernels); the hex strip (static split, all offsets, k = m = 1, δt = 0.2, 24 rows) settles at
//!   1.02–1.05 T at t_c = 40, 1.016–1.023 T at t_c = 80 and 0.998–1.004 T at t_c = 120 (the ranges span
//!   seeds and absorber sizes, each run ±0.005): the 2D kernel's tail is longer, choose t_c ≥ 80/ω, better
//!   120/ω for a 1 % temperature. The harmonic LJ strip at scenes/lattice2d.toml's lattice and δt = 0.0264:
//!   1.015 ± 0.006 T at t_c = 10.6 (≈ 80/ω), 0.992 ± 0.004 T at t_c = 39.6 (the whole 300-step run). A tapered kernel ([`super::Taper`]) dissipates less than this noise by
//!   (1 − w_n)D_n and heats more. The continuous-time kernels of [`ThkKernel::exact_chain`] differ from the
//!   discrete ones by O(δt²) (6e-4 at δt = 0.05/ω₀).
//! - **Displacement-form kernels** need a static gain G ≤ 1 with R on (not only |G − 1| ≤ 1e-3, what
//!   [`ThkKernel::validate`] checks): G > 1 makes the rigid translation of Ω_md unstable (growth rate
//!   √(2k(G − 1)/Nm) for a chain of N atoms) and R excites it (chain, t_c = 100: G = 1.00056, blew up).
//!
//! # Determinism
//!
//! Everything follows from the lattice, the [`BathConfig`] and the u64 seed: xoshiro256++ seeded by
//! splitmix64, normals by Doornik's ziggurat, fixed summation orders. The state ([`BathState`]: serde, or the
//! exact bytes of [`BathState::to_bytes`]) restores a bath bit-identically; so does re-seeding and
//! [`PhononBath::fast_forward`].

use serde::{Deserialize, Serialize};

use super::half_lattice::HalfLattice;
#[cfg(doc)]
use super::kernel::ThkKernel;
use super::kernel::{positive, truncation};
use crate::BridgeError;

/// Relative amplitude below which a disturbance counts as not having arrived ([`PhononBath::required_layers`]).
pub const FRONT_TOLERANCE: f64 = 1e-10;

// ---------------------------------------------------------------------------------------------------------
// Random numbers.

/// One step of splitmix64 (Steele, Lea & Flood 2014): advances `state` and returns the next output.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed for stream `stream` of a run seeded `seed` (e.g. one bath per boundary side): two rounds of
/// splitmix64 over both words, so neighbouring streams and neighbouring seeds give unrelated generators.
pub fn stream_seed(seed: u64, stream: u64) -> u64 {
    let mut s = seed;
    let a = splitmix64(&mut s);
    let mut t = stream ^ a.rotate_left(17);
    splitmix64(&mut t) ^ splitmix64(&mut t)
}

/// Deterministic normal random numbers: xoshiro256++ (Blackman & Vigna 2019) seeded through splitmix64, and
/// Doornik's ziggurat (ZIGNOR, 128 blocks; J. A. Doornik 2005, "An improved ziggurat method to generate
/// normal random samples"): one 64-bit draw per normal in 98.8 % of the calls (53 bits for the abscissa, the
/// low 7 for the block), exp/ln only in the wedges and the tail. Its tables are built once from exp, ln and
/// sqrt, so a given seed gives the same sequence on every run of the same build. The whole state is the four
/// words (serializable).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NormalRng {
    /// xoshiro256++ state (never all zero).
    s: [u64; 4],
}

/// Ziggurat constants of ZIGNOR: the tail start R and the block area V for 128 blocks.
const ZIG_R: f64 = 3.442_619_855_899;
const ZIG_V: f64 = 9.912_563_035_262_17e-3;

struct Zig {
    /// Block edges x_0 = V/f(R), x_1 = R, …, x_128 = 0.
    x: [f64; 129],
    /// x_{i+1}/x_i: the fraction of block i inside the density.
    r: [f64; 128],
}

fn ziggurat() -> &'static Zig {
    static ZIG: std::sync::OnceLock<Zig> = std::sync::OnceLock::new();
    ZIG.get_or_init(|| {
        let mut x = [0.0; 129];
        let mut f = (-0.5 * ZIG_R * ZIG_R).exp();
        x[0] = ZIG_V / f;
        x[1] = ZIG_R;
        for i in 2..128 {
            x[i] = (-2.0 * (ZIG_V / x[i - 1] + f).ln()).sqrt();
            f = (-0.5 * x[i] * x[i]).exp();
        }
        let mut r = [0.0; 128];
        for i in 0..128 {
            r[i] = x[i + 1] / x[i];
        }
        Zig { x, r }
    })
}

impl NormalRng {
    /// Generator seeded with `seed` (any value, 0 included).
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let mut s = [0u64; 4];
        for w in s.iter_mut() {
            *w = splitmix64(&mut sm);
        }
        if s == [0; 4] {
            s[0] = 1;
        }
        Self { s }
    }

    /// Next 64 random bits (xoshiro256++).
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// The raw state: the four xoshiro256++ words.
    pub fn to_parts(&self) -> [u64; 4] {
        self.s
    }

    /// A generator from [`NormalRng::to_parts`]. Errors: all words zero (not a xoshiro state).
    pub fn from_parts(s: [u64; 4]) -> Result<Self, BridgeError> {
        if s == [0; 4] {
            return Err(invalid("random state of four zero words".into()));
        }
        Ok(Self { s })
    }

    /// Uniform on (0, 1) [dimensionless].
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal number (mean 0, variance 1) [dimensionless].
    pub fn normal(&mut self) -> f64 {
        let z = ziggurat();
        loop {
            let bits = self.next_u64();
            let i = (bits & 0x7F) as usize;
            let u = (bits >> 11) as f64 * (1.0 / (1u64 << 52) as f64) - 1.0;
            if u.abs() < z.r[i] {
                return u * z.x[i];
            }
            if i == 0 {
                // Tail beyond R (Marsaglia 1964).
                loop {
                    let x = self.uniform().ln() / ZIG_R;
                    let y = self.uniform().ln();
                    if -2.0 * y >= x * x {
                        return if u < 0.0 { x - ZIG_R } else { ZIG_R - x };
                    }
                }
            }
            // Wedge between blocks i and i + 1.
            let x = u * z.x[i];
            let f0 = (-0.5 * (z.x[i] * z.x[i] - x * x)).exp();
            let f1 = (-0.5 * (z.x[i + 1] * z.x[i + 1] - x * x)).exp();
            if f1 + self.uniform() * (f0 - f1) < 1.0 {
                return x;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// The reservoir's force constants.

/// Symmetric sparse matrix in compressed rows (columns ascending within a row).
#[derive(Debug, Clone)]
struct Csr {
    start: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
}

impl Csr {
    fn rows(&self) -> usize {
        self.start.len() - 1
    }

    /// out_i = scale · Σ_j A_ij x_j for rows 0..rows (ascending j).
    fn mul_into(&self, x: &[f64], scale: f64, rows: usize, out: &mut [f64]) {
        for (o, w) in out[..rows].iter_mut().zip(self.start.windows(2)) {
            let (a, b) = (w[0], w[1]);
            let s = self.val[a..b]
                .iter()
                .zip(&self.col[a..b])
                .fold(0.0, |s, (v, &c)| s + v * x[c]);
            *o = scale * s;
        }
    }
}

fn invalid(reason: String) -> BridgeError {
    BridgeError::Invalid {
        what: "phonon bath",
        reason,
    }
}

/// Shape, finiteness, symmetry of Φ_0, mass > 0, range ≥ 1 (the checks of [`ThkKernel::numeric`]).
fn check_lattice(lat: &HalfLattice) -> Result<(), BridgeError> {
    positive("mass", lat.mass)?;
    let n = lat.dofs_per_layer;
    if n == 0 || lat.components == 0 || n % lat.components != 0 {
        return Err(invalid(format!(
            "dofs_per_layer = {n} with components = {}",
            lat.components
        )));
    }
    if lat.range() == 0 {
        return Err(invalid(
            "the lattice has no coupling with layer_offset ≥ 1".into(),
        ));
    }
    for c in &lat.couplings {
        if c.matrix.len() != n * n || c.matrix.iter().any(|x| !x.is_finite()) {
            return Err(invalid(format!(
                "coupling at offset {} has {} entries (want {}) or is not finite",
                c.layer_offset,
                c.matrix.len(),
                n * n
            )));
        }
        if c.layer_offset == 0 {
            for i in 0..n {
                for j in 0..i {
                    let (a, b) = (c.matrix[i * n + j], c.matrix[j * n + i]);
                    if (a - b).abs() > 1e-12 * (a.abs() + b.abs()).max(1e-300) {
                        return Err(invalid(format!(
                            "on-layer block Φ_0 not symmetric at ({i}, {j})"
                        )));
                    }
                }
            }
        }
    }
    Ok(())
}

/// Force constants of layers 1..=`layers` of `lat` with layers ≤ 0 clamped (their couplings kept, their
/// displacement zero) and a free far end: for a coupling Φ_o from layer j to a missing layer j + o > N, the
/// site row sums Σ_t Φ_o[(s, α), (t, β)] (symmetrized) are added to the diagonal site block of (j, s), which
/// removes the bonds to the missing layers for pair-type force constants (the chain's last atom gets k, not
/// 2k). Dof (j, p) ↦ row (j − 1)·n + p.
fn reservoir_matrix(lat: &HalfLattice, layers: usize) -> Csr {
    let n = lat.dofs_per_layer;
    let nc = lat.components;
    let r = lat.range();
    let rows = layers * n;
    let width = (2 * r + 1) * n;
    let mut start = vec![0];
    let mut col = Vec::new();
    let mut val = Vec::new();
    let mut acc = vec![0.0; width];
    for j in 1..=layers {
        // Columns of layers j − r..=j + r ↦ acc index (layer − (j − r))·n + q; layers outside 1..=N dropped.
        for p in 0..n {
            acc.iter_mut().for_each(|x| *x = 0.0);
            for c in &lat.couplings {
                let o = c.layer_offset;
                let phi = &c.matrix;
                if o == 0 {
                    for q in 0..n {
                        acc[r * n + q] += phi[p * n + q];
                    }
                    continue;
                }
                // −Φ_o u_{j+o} (row p of Φ_o) and −Φ_oᵀ u_{j−o} (column p of Φ_o).
                if j + o <= layers {
                    for q in 0..n {
                        acc[(r + o) * n + q] += phi[p * n + q];
                    }
                } else {
                    let (s, alpha) = (p / nc, p % nc);
                    for beta in 0..nc {
                        let mut sum = 0.0;
                        for t in 0..n / nc {
                            sum += 0.5
                                * (phi[(s * nc + alpha) * n + t * nc + beta]
                                    + phi[(s * nc + beta) * n + t * nc + alpha]);
                        }
                        acc[r * n + s * nc + beta] += sum;
                    }
                }
                if j > o {
                    for q in 0..n {
                        acc[(r - o) * n + q] += phi[q * n + p];
                    }
                }
            }
            for (idx, &a) in acc.iter().enumerate() {
                if a != 0.0 {
                    let layer = j + idx / n - r; // ≥ 1 by construction of the nonzeros
                    col.push((layer - 1) * n + idx % n);
                    val.push(a);
                }
            }
            start.push(col.len());
        }
    }
    debug_assert_eq!(start.len(), rows + 1);
    Csr { start, col, val }
}

/// Lower band of a symmetric positive definite matrix and its Cholesky factor: `a[i·(w+1) + d]` = A_{i,i−d}.
struct Band {
    n: usize,
    w: usize,
    a: Vec<f64>,
}

impl Band {
    /// Φ̃ = Φ − (δt²/4) Φ M⁻¹ Φ from Φ and M⁻¹Φ (`dt = 0`: Φ itself); half-bandwidth from the sparsity.
    fn shadow(phi: &Csr, mphi: &Csr, dt: f64) -> Self {
        let n = phi.rows();
        let eps = dt * dt / 4.0;
        let w1 = (0..n)
            .flat_map(|i| {
                phi.col[phi.start[i]..phi.start[i + 1]]
                    .iter()
                    .map(move |&j| i.abs_diff(j))
            })
            .max()
            .unwrap_or(0);
        let w = if eps != 0.0 { 2 * w1 } else { w1 };
        let mut a = vec![0.0; n * (w + 1)];
        let mut row = vec![0.0; 2 * w + 1]; // columns i − w..=i + w
        for i in 0..n {
            row.iter_mut().for_each(|x| *x = 0.0);
            for p in phi.start[i]..phi.start[i + 1] {
                let (k, v) = (phi.col[p], phi.val[p]);
                row[k + w - i] += v;
                if eps != 0.0 {
                    for q in mphi.start[k]..mphi.start[k + 1] {
                        row[mphi.col[q] + w - i] -= eps * v * mphi.val[q];
                    }
                }
            }
            for d in 0..=w.min(i) {
                a[i * (w + 1) + d] = row[w - d];
            }
        }
        Self { n, w, a }
    }

    /// In-place Cholesky A = L Lᵀ (L in the same storage). Err(row) at the first non-positive pivot.
    fn factor(&mut self) -> Result<(), usize> {
        let (n, w) = (self.n, self.w);
        let s = w + 1;
        for i in 0..n {
            let j0 = i.saturating_sub(w);
            for j in j0..=i {
                let k0 = j0.max(j.saturating_sub(w));
                let mut sum = self.a[i * s + (i - j)];
                for k in k0..j {
                    sum -= self.a[i * s + (i - k)] * self.a[j * s + (j - k)];
                }
                if j < i {
                    self.a[i * s + (i - j)] = sum / self.a[j * s];
                } else if sum > 0.0 && sum.is_finite() {
                    self.a[i * s] = sum.sqrt();
                } else {
                    return Err(i);
                }
            }
        }
        Ok(())
    }

    /// Solves Lᵀ x = b in place.
    fn solve_upper(&self, x: &mut [f64]) {
        let (n, w) = (self.n, self.w);
        let s = w + 1;
        for i in (0..n).rev() {
            let mut sum = x[i];
            for k in i + 1..n.min(i + w + 1) {
                sum -= self.a[k * s + (k - i)] * x[k];
            }
            x[i] = sum / self.a[i * s];
        }
    }

    /// Solves L y = b in place.
    fn solve_lower(&self, x: &mut [f64]) {
        let (n, w) = (self.n, self.w);
        let s = w + 1;
        for i in 0..n {
            let mut sum = x[i];
            for k in i.saturating_sub(w)..i {
                sum -= self.a[i * s + (i - k)] * x[k];
            }
            x[i] = sum / self.a[i * s];
        }
    }
}

fn factor_band(mut band: Band, dt: f64) -> Result<Band, BridgeError> {
    band.factor().map_err(|row| {
        invalid(format!(
            "Φ − (δt²/4m)Φ² of the clamped reservoir is not positive definite at dof {row}: δt = {dt} is \
             beyond the Verlet stability limit (ω_max δt < 2) or the force constants are not stable"
        ))
    })?;
    Ok(band)
}

/// Equal-time ghost covariance k_BT [(Φ − (δt²/4m)Φ²)⁻¹]_gg of the clamped, free-ended reservoir of `layers`
/// layers of `lat` (n_ghost × n_ghost row-major, ghost dofs = layers 1..=R as in [`ThkKernel::numeric`])
/// [length²]. `dt = 0` gives the continuum value k_BT (Φ⁻¹)_gg, the closed form of the seed's canonical
/// statistics (for large `layers`: the semi-infinite clamped lattice); `dt` = the MD step gives exactly what
/// [`PhononBath`] samples. `kt` = k_BT [energy] ≥ 0, `dt` [time] ≥ 0. Cost O(N n w²), w = (2R+1)n.
pub fn clamped_covariance(
    lat: &HalfLattice,
    kt: f64,
    dt: f64,
    layers: usize,
) -> Result<Vec<f64>, BridgeError> {
    check_lattice(lat)?;
    if !(kt.is_finite() && kt >= 0.0) {
        return Err(BridgeError::InvalidParameter {
            name: "kt",
            value: kt,
            reason: "k_B T must be finite and ≥ 0",
        });
    }
    if !(dt.is_finite() && dt >= 0.0) {
        return Err(BridgeError::InvalidParameter {
            name: "dt",
            value: dt,
            reason: "must be finite and ≥ 0",
        });
    }
    let ng = lat.range() * lat.dofs_per_layer;
    if layers < lat.range() {
        return Err(invalid(format!(
            "{layers} layers hold fewer than the {} ghost layers",
            lat.range()
        )));
    }
    let phi = reservoir_matrix(lat, layers);
    let mut mphi = phi.clone();
    mphi.val.iter_mut().for_each(|v| *v /= lat.mass);
    let band = factor_band(Band::shadow(&phi, &mphi, dt), dt)?;
    Ok(ghost_covariance(&band, ng, kt))
}

fn ghost_covariance(band: &Band, ng: usize, kt: f64) -> Vec<f64> {
    let mut out = vec![0.0; ng * ng];
    let mut x = vec![0.0; band.n];
    for j in 0..ng {
        x.iter_mut().for_each(|v| *v = 0.0);
        x[j] = 1.0;
        band.solve_lower(&mut x);
        band.solve_upper(&mut x);
        for i in 0..ng {
            out[i * ng + j] = kt * x[i];
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------------------
// The bath.

/// Parameters of a [`PhononBath`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BathConfig {
    /// k_B T [energy, the scene's energy unit]: the continuum temperature on Γ_md times Boltzmann's constant.
    /// ≥ 0 (0 gives R ≡ 0).
    pub kt: f64,
    /// MD time step δt [time]: must be the step of the MD and of the kernel.
    pub dt: f64,
    /// Memory t_c [time] over which R's correlations must be exact: the kernel's truncation time.
    pub t_c: f64,
    /// Seed of the random stream (see [`stream_seed`] for one bath per boundary).
    pub seed: u64,
    /// Thermostat-free layers N_h next to the clamp; `None`: [`PhononBath::required_layers`]. A value below
    /// that minimum is refused.
    pub layers: Option<usize>,
    /// Absorbing layers N_a ≥ 1 beyond (a relative-velocity friction ramp, then the matched end as the last
    /// layer; module docs); `None`: max(16, ⌈N_h/2⌉).
    pub absorber_layers: Option<usize>,
    /// Relative-velocity decay rate γ_max at the end of the ramp [1/time]; `None`: c/2, c the measured front
    /// speed [layers/time] of [`PhononBath::required_layers`] (≈ ω₀ for the chain at t_c = 20/ω₀).
    pub gamma: Option<f64>,
}

impl BathConfig {
    /// Automatic layers and friction for temperature `kt` [energy], MD step `dt` [time], kernel memory `t_c`
    /// [time], seed `seed`.
    pub fn new(kt: f64, dt: f64, t_c: f64, seed: u64) -> Self {
        Self {
            kt,
            dt,
            t_c,
            seed,
            layers: None,
            absorber_layers: None,
            gamma: None,
        }
    }
}

/// Serializable state of a [`PhononBath`] (what resume needs besides the lattice and the config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BathState {
    /// MD steps taken since the initial state.
    pub step: u64,
    /// k_B T the bath is at [energy] ([`PhononBath::set_kt`] changes it during a run).
    pub kt: f64,
    /// Reservoir displacements, layers 1..=N × dofs_per_layer [length].
    pub x: Vec<f64>,
    /// Reservoir velocities (same layout) [length/time].
    pub v: Vec<f64>,
    /// Random stream.
    pub rng: NormalRng,
}

const STATE_MAGIC: &[u8; 8] = b"ATPBATH2";

impl BathState {
    /// Exact little-endian encoding: "ATPBATH2", step (u64), k_BT (f64 bits), dof count (u64), x and v as f64
    /// bit patterns, the four random words. Decoding it gives the same state bit for bit.
    pub fn to_bytes(&self) -> Vec<u8> {
        let words = self.rng.to_parts();
        let mut out = Vec::with_capacity(8 * (2 * self.x.len() + 7));
        out.extend_from_slice(STATE_MAGIC);
        out.extend_from_slice(&self.step.to_le_bytes());
        out.extend_from_slice(&self.kt.to_bits().to_le_bytes());
        out.extend_from_slice(&(self.x.len() as u64).to_le_bytes());
        for x in self.x.iter().chain(&self.v) {
            out.extend_from_slice(&x.to_bits().to_le_bytes());
        }
        for w in words {
            out.extend_from_slice(&w.to_le_bytes());
        }
        out
    }

    /// Decodes [`BathState::to_bytes`]. Errors: wrong magic, truncated or trailing bytes, zero random state.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, BridgeError> {
        let bad = |why: &str| invalid(format!("bath state bytes: {why}"));
        if bytes.len() < 32 || &bytes[..8] != STATE_MAGIC {
            return Err(bad("not an ATPBATH2 record"));
        }
        let word = |i: usize| -> u64 {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[i..i + 8]);
            u64::from_le_bytes(b)
        };
        let step = word(8);
        let kt = f64::from_bits(word(16));
        if !(kt.is_finite() && kt >= 0.0) {
            return Err(bad("k_B T is not finite and ≥ 0"));
        }
        let dofs = usize::try_from(word(24)).map_err(|_| bad("dof count"))?;
        let want = dofs
            .checked_mul(16)
            .and_then(|x| x.checked_add(32 + 32))
            .ok_or_else(|| bad("dof count"))?;
        if bytes.len() != want {
            return Err(bad(&format!("{} bytes, want {want}", bytes.len())));
        }
        let f = |k: usize| f64::from_bits(word(32 + 8 * k));
        let x = (0..dofs).map(f).collect();
        let v = (dofs..2 * dofs).map(f).collect();
        let base = 32 + 16 * dofs;
        let words = [word(base), word(base + 8), word(base + 16), word(base + 24)];
        Ok(Self {
            step,
            kt,
            x,
            v,
            rng: NormalRng::from_parts(words)?,
        })
    }
}

/// One exact Ornstein–Uhlenbeck velocity step.
#[derive(Debug, Clone)]
enum Ou {
    /// v_site ← E v_site + L ξ on the `nc` dofs of one site (E, L symmetric nc × nc; the matched end).
    Site {
        first: usize,
        e: Vec<f64>,
        l: Vec<f64>,
    },
    /// Relative velocities w = v_a − v_{a+n} of the dofs a = first..first+n and the same dofs one layer
    /// further (equal masses): w ← c w + s ξ, v_a + v_{a+n} kept.
    Pairs {
        first: usize,
        n: usize,
        c: f64,
        s: f64,
    },
}

/// The reservoir: force constants, masses and thermostat.
#[derive(Debug, Clone)]
struct Reservoir {
    /// Φ of layers 1..=N (clamped, free far end).
    phi: Csr,
    /// M⁻¹Φ (rows scaled by the inverse mass of their dof): a = −(M⁻¹Φ) x.
    mphi: Csr,
    /// Inverse mass per dof [1/mass].
    inv_m: Vec<f64>,
    ou: Vec<Ou>,
    /// Components per site.
    nc: usize,
    dt: f64,
}

impl Reservoir {
    /// One Verlet step + the O steps (noise from `rng`, or none: the deterministic part only).
    fn step(
        &self,
        x: &mut [f64],
        v: &mut [f64],
        a: &mut Vec<f64>,
        a_new: &mut Vec<f64>,
        rng: Option<&mut NormalRng>,
    ) {
        let dt = self.dt;
        let h = 0.5 * dt * dt;
        for ((x, v), a) in x.iter_mut().zip(v.iter()).zip(a.iter()) {
            *x += dt * v + h * a;
        }
        let rows = x.len();
        self.mphi.mul_into(x, -1.0, rows, a_new);
        for ((v, a), an) in v.iter_mut().zip(a.iter()).zip(a_new.iter()) {
            *v += 0.5 * dt * (a + an);
        }
        std::mem::swap(a, a_new);
        let nc = self.nc;
        let mut xi = [0.0; 8];
        match rng {
            Some(rng) => {
                for ou in &self.ou {
                    match ou {
                        Ou::Site { first, e, l } => {
                            for z in xi[..nc].iter_mut() {
                                *z = rng.normal();
                            }
                            site_ou(&mut v[*first..first + nc], e, l, &xi[..nc]);
                        }
                        Ou::Pairs { first, n, c, s } => {
                            let (lo, hi) = v[*first..first + 2 * n].split_at_mut(*n);
                            for (va, vb) in lo.iter_mut().zip(hi.iter_mut()) {
                                let (u, w) = (0.5 * (*va + *vb), *va - *vb);
                                let w = c * w + s * rng.normal();
                                *va = u + 0.5 * w;
                                *vb = u - 0.5 * w;
                            }
                        }
                    }
                }
            }
            None => {
                for ou in &self.ou {
                    match ou {
                        Ou::Site { first, e, .. } => {
                            site_ou(&mut v[*first..first + nc], e, &[], &[]);
                        }
                        Ou::Pairs { first, n, c, .. } => {
                            let (lo, hi) = v[*first..first + 2 * n].split_at_mut(*n);
                            for (va, vb) in lo.iter_mut().zip(hi.iter_mut()) {
                                let (u, w) = (0.5 * (*va + *vb), *va - *vb);
                                *va = u + 0.5 * c * w;
                                *vb = u - 0.5 * c * w;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// v ← E v + L ξ for one site (`l` empty: E v only).
fn site_ou(v: &mut [f64], e: &[f64], l: &[f64], xi: &[f64]) {
    let nc = v.len();
    let mut out = [0.0; 8];
    for i in 0..nc {
        let mut s = 0.0;
        for j in 0..nc {
            s += e[i * nc + j] * v[j];
        }
        if !l.is_empty() {
            for j in 0..nc {
                s += l[i * nc + j] * xi[j];
            }
        }
        out[i] = s;
    }
    v.copy_from_slice(&out[..nc]);
}

/// f(A) = Q f(λ) Qᵀ for a symmetric nc × nc matrix (row-major).
fn sym_fn(a: &[f64], nc: usize, f: impl Fn(f64) -> f64) -> Vec<f64> {
    let m = nalgebra::DMatrix::from_row_slice(nc, nc, a);
    let eig = nalgebra::SymmetricEigen::new(m);
    let mut out = vec![0.0; nc * nc];
    for k in 0..nc {
        let fk = f(eig.eigenvalues[k]);
        for i in 0..nc {
            for j in 0..nc {
                out[i * nc + j] += eig.eigenvectors[(i, k)] * fk * eig.eigenvectors[(j, k)];
            }
        }
    }
    out
}

/// Long-wave layer stiffness K = Σ_{o≥1} o² K_o of site `s` (nc × nc), K_o = −(site row sum of Φ_o),
/// symmetrized [energy/length²].
fn long_wave_stiffness(lat: &HalfLattice, s: usize) -> Vec<f64> {
    let (n, nc) = (lat.dofs_per_layer, lat.components);
    let mut k = vec![0.0; nc * nc];
    for c in lat.couplings.iter().filter(|c| c.layer_offset >= 1) {
        let o2 = (c.layer_offset * c.layer_offset) as f64;
        for a in 0..nc {
            for b in 0..nc {
                let mut sum = 0.0;
                for t in 0..n / nc {
                    sum += 0.5
                        * (c.matrix[(s * nc + a) * n + t * nc + b]
                            + c.matrix[(s * nc + b) * n + t * nc + a]);
                }
                k[a * nc + b] -= o2 * sum;
            }
        }
    }
    k
}

/// Generator of the GLE random ghost displacement R^m (module docs): a clamped, thermostatted reservoir of
/// the eliminated half-lattice, integrated with the MD's velocity Verlet.
#[derive(Debug, Clone)]
pub struct PhononBath {
    config: BathConfig,
    n: usize,
    range: usize,
    layers: usize,
    absorber: usize,
    gamma: f64,
    res: Reservoir,
    /// Boundary-force rows: for boundary dof b, (ghost dof, Φ entry) with f_b = −Σ Φ u_g.
    coupling: Vec<Vec<(usize, f64)>>,
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    a_new: Vec<f64>,
    rng: NormalRng,
    step: u64,
    /// The state at step 0 (for `reset`).
    initial: BathState,
    /// The thermostat as built, at `config.kt` of [`PhononBath::new`] (`kt_built`).
    ou_built: Vec<Ou>,
    kt_built: f64,
}

impl PhononBath {
    /// Minimum thermostat-free layers N_h for memory `t_c` [time] at step `dt` [time]: the depth beyond which
    /// a random displacement of the ghost layers has not arrived (amplitude < [`FRONT_TOLERANCE`] of its
    /// maximum) within ⌈(K+1)/2⌉ Verlet steps, K = round(t_c/δt), plus R. Cost O(K² R n) once.
    pub fn required_layers(lat: &HalfLattice, dt: f64, t_c: f64) -> Result<usize, BridgeError> {
        Ok(front(lat, dt, t_c)?.0)
    }

    /// A bath for `lat` at `config` (module docs). The initial state is drawn from the invariant distribution.
    ///
    /// Errors, one line each: k_BT < 0 or not finite ([`BridgeError::InvalidParameter`] `kt`); δt, t_c not
    /// finite and > 0 or t_c < δt (`dt`, `t_c`); mass ≤ 0 (`mass`); γ_max not finite and > 0 (`gamma`); an
    /// inconsistent lattice, fewer layers than [`PhononBath::required_layers`] for t_c, fewer than 2 absorbing
    /// layers, or a reservoir that is unstable under Verlet at δt ([`BridgeError::Invalid`]).
    pub fn new(lat: &HalfLattice, config: &BathConfig) -> Result<Self, BridgeError> {
        if !(config.kt.is_finite() && config.kt >= 0.0) {
            return Err(BridgeError::InvalidParameter {
                name: "kt",
                value: config.kt,
                reason: "k_B T must be finite and ≥ 0",
            });
        }
        check_lattice(lat)?;
        let dt = config.dt;
        let (required, speed) = front(lat, dt, config.t_c)?;
        let layers = match config.layers {
            None => required,
            Some(l) if l >= required => l,
            Some(l) => {
                return Err(invalid(format!(
                    "layers = {l} is too few for t_c = {}: a disturbance at the ghosts reaches the absorber \
                     and returns within the kernel memory; need ≥ {required}",
                    config.t_c
                )))
            }
        };
        let absorber = config.absorber_layers.unwrap_or(layers.div_ceil(2).max(16));
        if absorber == 0 {
            return Err(invalid(
                "absorber_layers = 0: the reservoir needs a thermostat (at least its matched end)"
                    .into(),
            ));
        }
        let gamma = config.gamma.unwrap_or(0.5 * speed);
        positive("gamma", gamma)?;
        let total = layers + absorber;
        let (n, nc) = (lat.dofs_per_layer, lat.components);
        let r = lat.range();
        let dofs = total * n;
        let kt = config.kt;
        let mut inv_m = vec![1.0 / lat.mass; dofs];
        let mut ou = Vec::new();
        // Ramp: relative-velocity friction between absorbing layers i and i + 1 (same site, same component),
        // i = 1..=N_a − 2 (the full-mass layers), rate γ_i = γ_max (i/(N_a − 2))² on w = v_a − v_b.
        let pairs = absorber.saturating_sub(2);
        for i in 1..=pairs {
            let g = gamma * (i as f64 / pairs as f64).powi(2);
            let c = (-g * dt).exp();
            let s = ((1.0 - c * c) * 2.0 * kt / lat.mass).sqrt();
            ou.push(Ou::Pairs {
                first: (layers + i - 1) * n,
                n,
                c,
                s,
            });
        }
        // Matched end: last layer of mass m/2 with the friction matrix Γ = Z/(m/2), Z = √(m K) per site.
        let m_end = 0.5 * lat.mass;
        let first = (total - 1) * n;
        inv_m[first..].iter_mut().for_each(|w| *w = 1.0 / m_end);
        for s in 0..n / nc {
            let k = long_wave_stiffness(lat, s);
            let mk: Vec<f64> = k.iter().map(|x| lat.mass * x).collect();
            let z = sym_fn(&mk, nc, |l| l.max(0.0).sqrt());
            let g: Vec<f64> = z.iter().map(|x| x / m_end).collect();
            let e = sym_fn(&g, nc, |l| (-l * dt).exp());
            let l = sym_fn(&g, nc, |l| {
                ((1.0 - (-2.0 * l * dt).exp()) * kt / m_end).sqrt()
            });
            ou.push(Ou::Site {
                first: first + s * nc,
                e,
                l,
            });
        }
        let phi = reservoir_matrix(lat, total);
        let mut mphi = phi.clone();
        for i in 0..dofs {
            for p in mphi.start[i]..mphi.start[i + 1] {
                mphi.val[p] *= inv_m[i];
            }
        }
        let res_ou_clone = ou.clone();
        let res = Reservoir {
            phi,
            mphi,
            inv_m,
            ou,
            nc,
            dt,
        };
        let band = res.factor_shadow()?;
        // Boundary layer −rb, dof i: f = −Σ_{o ≥ rb+1} Φ_o u_{o−rb}; ghost layer o − rb ↦ index (o−rb−1)·n.
        let mut coupling = vec![Vec::new(); r * n];
        for (b, row) in coupling.iter_mut().enumerate() {
            let (rb, i) = (b / n, b % n);
            let mut acc = vec![0.0; r * n];
            for c in lat.couplings.iter().filter(|c| c.layer_offset > rb) {
                let g0 = (c.layer_offset - rb - 1) * n;
                for q in 0..n {
                    acc[g0 + q] += c.matrix[i * n + q];
                }
            }
            *row = acc
                .iter()
                .enumerate()
                .filter(|(_, &v)| v != 0.0)
                .map(|(g, &v)| (g, v))
                .collect();
        }
        // Initial state from ρ̃: x = √(k_BT) L⁻ᵀ z, v_i = √(k_BT/m_i) z'_i.
        let mut rng = NormalRng::new(config.seed);
        let mut x: Vec<f64> = (0..dofs).map(|_| kt.sqrt() * rng.normal()).collect();
        band.solve_upper(&mut x);
        drop(band);
        let v: Vec<f64> = res
            .inv_m
            .iter()
            .map(|w| (kt * w).sqrt() * rng.normal())
            .collect();
        let mut a = vec![0.0; dofs];
        res.mphi.mul_into(&x, -1.0, dofs, &mut a);
        let initial = BathState {
            step: 0,
            kt,
            x: x.clone(),
            v: v.clone(),
            rng: rng.clone(),
        };
        Ok(Self {
            config: config.clone(),
            n,
            range: r,
            layers,
            absorber,
            gamma,
            res,
            coupling,
            x,
            v,
            a,
            a_new: vec![0.0; dofs],
            rng,
            step: 0,
            initial,
            ou_built: res_ou_clone,
            kt_built: kt,
        })
    }

    /// Moves the bath to a new temperature k_BT = `kt` [energy] (the continuum's temperature on Γ_md as it
    /// changes): the reservoir's state is scaled by √(kt/kt_now) — for a harmonic reservoir that maps its
    /// canonical distribution at kt_now onto the one at kt exactly — and the thermostat's noise amplitudes
    /// become √(kt/kt_built) of those it was built with (from the built ones, so the coefficients depend on
    /// kt only, not on the history of changes). No random numbers are drawn. Errors: kt not finite and
    /// ≥ 0, or a bath built at k_BT = 0 (no scale to start from).
    pub fn set_kt(&mut self, kt: f64) -> Result<(), BridgeError> {
        if !(kt.is_finite() && kt >= 0.0) {
            return Err(BridgeError::InvalidParameter {
                name: "kt",
                value: kt,
                reason: "k_B T must be finite and ≥ 0",
            });
        }
        if kt == self.config.kt {
            return Ok(());
        }
        if self.kt_built <= 0.0 || self.config.kt <= 0.0 {
            return Err(invalid(
                "a bath at k_B T = 0 cannot change its temperature (build it at T > 0)".into(),
            ));
        }
        let f = (kt / self.config.kt).sqrt();
        for z in self
            .x
            .iter_mut()
            .chain(self.v.iter_mut())
            .chain(self.a.iter_mut())
        {
            *z *= f;
        }
        self.retarget(kt);
        Ok(())
    }

    /// Thermostat coefficients and config at k_BT = `kt` (from the built ones).
    fn retarget(&mut self, kt: f64) {
        let g = if self.kt_built > 0.0 {
            (kt / self.kt_built).sqrt()
        } else {
            1.0
        };
        self.res.ou = self
            .ou_built
            .iter()
            .map(|o| match o {
                Ou::Site { first, e, l } => Ou::Site {
                    first: *first,
                    e: e.clone(),
                    l: l.iter().map(|x| x * g).collect(),
                },
                Ou::Pairs { first, n, c, s } => Ou::Pairs {
                    first: *first,
                    n: *n,
                    c: *c,
                    s: s * g,
                },
            })
            .collect();
        self.config.kt = kt;
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &BathConfig {
        &self.config
    }

    /// Thermostat-free layers N_h.
    pub fn layers(&self) -> usize {
        self.layers
    }

    /// Absorbing layers N_a.
    pub fn absorber_layers(&self) -> usize {
        self.absorber
    }

    /// Relative-velocity decay rate at the end of the ramp γ_max [1/time].
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Number of ghost dofs R·n (layout of [`ThkKernel::numeric`]'s ghost dofs).
    pub fn n_ghost(&self) -> usize {
        self.range * self.n
    }

    /// MD steps taken since the initial state.
    pub fn step_index(&self) -> u64 {
        self.step
    }

    /// R^m at the current step m: the ghost fine-scale displacement to add to the THK's [length].
    pub fn current(&self) -> &[f64] {
        &self.x[..self.n_ghost()]
    }

    /// Verlet velocity of the reservoir at the ghost dofs, Ṙ^m [length/time].
    pub fn current_velocity(&self) -> &[f64] {
        &self.v[..self.n_ghost()]
    }

    /// Displacements of all reservoir layers 1..=N_h + N_a (layer-major, dofs_per_layer each) [length].
    pub fn displacements(&self) -> &[f64] {
        &self.x
    }

    /// Advances one MD step: velocity Verlet of the clamped reservoir, then the O steps of the absorbing
    /// layers (in layer, site and dof order, one normal per dof). Allocation-free; cost O(nonzeros of Φ +
    /// N_a n).
    pub fn step(&mut self) {
        self.res.step(
            &mut self.x,
            &mut self.v,
            &mut self.a,
            &mut self.a_new,
            Some(&mut self.rng),
        );
        self.step += 1;
    }

    /// Advances `out.len() / n_ghost` steps and writes R^{m+1}, R^{m+2}, … into `out` (flat [s−1][ghost
    /// dof]) [length]: the random part of the ghost displacement for MD steps m0 + 1..=m0 + n_sub.
    pub fn next_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        let ng = self.n_ghost();
        check_multiple(out.len(), ng)?;
        for chunk in out.chunks_exact_mut(ng) {
            self.step();
            chunk.copy_from_slice(&self.x[..ng]);
        }
        Ok(())
    }

    /// [`PhononBath::next_into`], adding instead of writing: with `out` the THK history terms h_s of
    /// [`super::ThkHistory::history_terms_into`] (n_sub × n_ghost) the MD's near field then yields
    /// u_g = THK + R with no change on the MD side.
    pub fn add_next_into(&mut self, out: &mut [f64]) -> Result<(), BridgeError> {
        let ng = self.n_ghost();
        check_multiple(out.len(), ng)?;
        for chunk in out.chunks_exact_mut(ng) {
            self.step();
            for (o, x) in chunk.iter_mut().zip(&self.x[..ng]) {
                *o += x;
            }
        }
        Ok(())
    }

    /// Takes `steps` steps without output (resume by re-seeding and fast-forwarding; O(steps)).
    pub fn fast_forward(&mut self, steps: u64) {
        for _ in 0..steps {
            self.step();
        }
    }

    /// Back to the initial state of step 0 (as freshly built).
    pub fn reset(&mut self) {
        let init = self.initial.clone();
        self.restore(&init).unwrap_or(());
    }

    /// The state (for a checkpoint).
    pub fn state(&self) -> BathState {
        BathState {
            step: self.step,
            kt: self.config.kt,
            x: self.x.clone(),
            v: self.v.clone(),
            rng: self.rng.clone(),
        }
    }

    /// Continues from `state` (taken from a bath built with the same lattice and config): the sequence goes
    /// on bit-identically. Errors: wrong lengths or non-finite values.
    pub fn restore(&mut self, state: &BathState) -> Result<(), BridgeError> {
        let dofs = self.x.len();
        for (what, len) in [
            ("phonon bath state x", state.x.len()),
            ("phonon bath state v", state.v.len()),
        ] {
            if len != dofs {
                return Err(BridgeError::LengthMismatch {
                    what,
                    expected: dofs,
                    got: len,
                });
            }
        }
        if state.x.iter().chain(&state.v).any(|x| !x.is_finite()) {
            return Err(invalid("state holds non-finite values".into()));
        }
        if !(state.kt.is_finite() && state.kt >= 0.0) || (state.kt > 0.0 && self.kt_built <= 0.0) {
            return Err(invalid(format!(
                "state at k_B T = {} does not fit a bath built at {}",
                state.kt, self.kt_built
            )));
        }
        self.retarget(state.kt);
        self.x.copy_from_slice(&state.x);
        self.v.copy_from_slice(&state.v);
        self.res.mphi.mul_into(&self.x, -1.0, dofs, &mut self.a);
        self.rng = state.rng.clone();
        self.step = state.step;
        Ok(())
    }

    /// Force on the boundary dofs of a ghost displacement `ghost` (n_ghost [length]): f_b = −Φ_bg u_g
    /// [energy/length], boundary dofs ordered as [`ThkKernel::numeric`]'s (layers 0, −1, …, −(R−1)).
    pub fn boundary_force_into(&self, ghost: &[f64], out: &mut [f64]) -> Result<(), BridgeError> {
        let ng = self.n_ghost();
        check_len("ghost displacement", ng, ghost.len())?;
        check_len("boundary force", ng, out.len())?;
        for (o, row) in out.iter_mut().zip(&self.coupling) {
            *o = -row.iter().map(|&(g, phi)| phi * ghost[g]).sum::<f64>();
        }
        Ok(())
    }

    /// Exact stationary ghost covariance k_BT (Φ̃⁻¹)_gg of what this bath samples (n_ghost × n_ghost
    /// row-major) [length²]; recomputes the factorization.
    pub fn exact_covariance(&self) -> Result<Vec<f64>, BridgeError> {
        let band = self.res.factor_shadow()?;
        Ok(ghost_covariance(&band, self.n_ghost(), self.config.kt))
    }

    /// Exact autocorrelation of the generated process without sampling: C_n[i][j] = ⟨R_i^{m+n} R_j^m⟩ for
    /// lags n = 0..=`lags` and the ghost dofs j in `columns`, flat [n][i][column index] [length²]. Propagates
    /// the covariance columns k_BT Φ̃⁻¹ e_j (zero velocity part) through the noise-free reservoir (Verlet and
    /// the deterministic part of the O steps). Cost O(lags · columns · nonzeros of Φ).
    pub fn exact_correlation(
        &self,
        lags: usize,
        columns: &[usize],
    ) -> Result<Vec<f64>, BridgeError> {
        let ng = self.n_ghost();
        if let Some(&c) = columns.iter().find(|&&c| c >= ng) {
            return Err(invalid(format!("column {c} is not a ghost dof (< {ng})")));
        }
        let band = self.res.factor_shadow()?;
        let dofs = self.x.len();
        let nc = columns.len();
        let mut out = vec![0.0; (lags + 1) * ng * nc];
        for (ci, &j) in columns.iter().enumerate() {
            let mut x = vec![0.0; dofs];
            x[j] = 1.0;
            band.solve_lower(&mut x);
            band.solve_upper(&mut x);
            x.iter_mut().for_each(|v| *v *= self.config.kt);
            let mut v = vec![0.0; dofs];
            let mut a = vec![0.0; dofs];
            let mut an = vec![0.0; dofs];
            self.res.mphi.mul_into(&x, -1.0, dofs, &mut a);
            for n in 0..=lags {
                if n > 0 {
                    self.res.step(&mut x, &mut v, &mut a, &mut an, None);
                }
                for i in 0..ng {
                    out[(n * ng + i) * nc + ci] = x[i];
                }
            }
        }
        Ok(out)
    }
}

impl Reservoir {
    fn factor_shadow(&self) -> Result<Band, BridgeError> {
        factor_band(Band::shadow(&self.phi, &self.mphi, self.dt), self.dt)
    }
}

/// (N_h required, front speed [layers/time]) for memory t_c (see [`PhononBath::required_layers`]).
fn front(lat: &HalfLattice, dt: f64, t_c: f64) -> Result<(usize, f64), BridgeError> {
    check_lattice(lat)?;
    let k_max = truncation(dt, t_c)?;
    let steps = (k_max + 1).div_ceil(2);
    let n = lat.dofs_per_layer;
    let r = lat.range();
    // Light cone: R layers per step; one more layer keeps the far end out of reach.
    let total = r * (steps + 1) + 1;
    let phi = reservoir_matrix(lat, total);
    let dofs = total * n;
    let mut rng = NormalRng::new(0x5EED_F00D);
    let mut x = vec![0.0; dofs];
    for p in x[..r * n].iter_mut() {
        *p = rng.normal();
    }
    let mut v = vec![0.0; dofs];
    let mut a = vec![0.0; dofs];
    let mut an = vec![0.0; dofs];
    let inv_m = 1.0 / lat.mass;
    phi.mul_into(&x, -inv_m, r * 2 * n, &mut a);
    let mut amp = vec![0.0_f64; total];
    let h = 0.5 * dt * dt;
    for m in 1..=steps {
        let active = (r * (m + 1)).min(total) * n;
        for p in 0..active {
            x[p] += dt * v[p] + h * a[p];
        }
        let active_f = (r * (m + 2)).min(total) * n;
        phi.mul_into(&x, -inv_m, active_f, &mut an);
        for p in 0..active_f {
            v[p] += 0.5 * dt * (a[p] + an[p]);
        }
        std::mem::swap(&mut a, &mut an);
        for (l, am) in amp.iter_mut().enumerate().take(active / n) {
            for p in &x[l * n..(l + 1) * n] {
                *am = am.max(p.abs());
            }
        }
        if !x[..active].iter().all(|v| v.is_finite()) || x[..active].iter().any(|v| v.abs() > 1e100)
        {
            return Err(invalid(format!(
                "the clamped lattice blows up under velocity Verlet at δt = {dt}: unstable step or force \
                 constants"
            )));
        }
    }
    let peak = amp.iter().fold(0.0_f64, |m, a| m.max(*a));
    let depth = amp
        .iter()
        .rposition(|&a| a > FRONT_TOLERANCE * peak)
        .map_or(0, |l| l + 1);
    let speed =
        (depth.saturating_sub(r) as f64 / (steps as f64 * dt)).max(1.0 / (steps as f64 * dt));
    Ok((depth + r, speed))
}

fn check_multiple(len: usize, ng: usize) -> Result<(), BridgeError> {
    if len % ng == 0 {
        Ok(())
    } else {
        Err(BridgeError::LengthMismatch {
            what: "phonon bath output (a multiple of n_ghost)",
            expected: (len / ng + 1) * ng,
            got: len,
        })
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), BridgeError> {
    if expected == got {
        Ok(())
    } else {
        Err(BridgeError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::thk::{HexLattice, KernelForm, Side};

    #[test]
    fn chain_reservoir_matrix_is_clamped_and_free() {
        let phi = reservoir_matrix(&HalfLattice::chain(1.0, 2.0), 4);
        let dense: Vec<Vec<f64>> = (0..4)
            .map(|i| {
                let mut r = vec![0.0; 4];
                for p in phi.start[i]..phi.start[i + 1] {
                    r[phi.col[p]] = phi.val[p];
                }
                r
            })
            .collect();
        assert_eq!(
            dense,
            vec![
                vec![4.0, -2.0, 0.0, 0.0],
                vec![-2.0, 4.0, -2.0, 0.0],
                vec![0.0, -2.0, 4.0, -2.0],
                vec![0.0, 0.0, -2.0, 2.0]
            ]
        );
    }

    #[test]
    fn chain_continuum_covariance_is_g_over_k() {
        let lat = HalfLattice::chain(1.0, 2.0);
        for layers in [1, 3, 40] {
            let c = clamped_covariance(&lat, 0.5, 0.0, layers).expect("cov");
            assert!((c[0] - 0.25).abs() < 1e-14, "{layers}: {}", c[0]);
        }
    }

    #[test]
    fn hex_free_end_leaves_uniform_translation_force_free() {
        let hex = HexLattice::harmonic(1.0, 1.0, 1.0, 6);
        let lat = hex.half_lattice(Side::Top).expect("half");
        let phi = reservoir_matrix(&lat, 5);
        // Translating layers 3..=5 rigidly costs no force on layers 4, 5 (only layer 2–3 bonds stretch).
        let n = lat.dofs_per_layer;
        let mut x = vec![0.0; 5 * n];
        for p in 2 * n..5 * n {
            x[p] = if p % 2 == 0 { 0.3 } else { -0.7 };
        }
        let mut f = vec![0.0; 5 * n];
        phi.mul_into(&x, 1.0, 5 * n, &mut f);
        let worst = f[3 * n..].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(worst < 1e-14, "{worst}");
        let _ = KernelForm::Velocity;
    }

    #[test]
    fn rng_is_reproducible_and_normal() {
        let n = 4_000_000;
        let mut a = NormalRng::new(42);
        let mut b = NormalRng::new(42);
        let xs: Vec<f64> = (0..n).map(|_| a.normal()).collect();
        assert!((0..1000).all(|i| b.normal().to_bits() == xs[i].to_bits()));
        let nf = n as f64;
        let moment = |k: i32| xs.iter().map(|x| x.powi(k)).sum::<f64>() / nf;
        // Moments 1..6 = 0, 1, 0, 3, 0, 15; standard errors √(m_2k − m_k²)/√n.
        for (k, want, var) in [
            (1, 0.0, 1.0),
            (2, 1.0, 2.0),
            (3, 0.0, 15.0),
            (4, 3.0, 96.0),
            (6, 15.0, 10395.0 - 225.0),
        ] {
            let m = moment(k);
            assert!(
                (m - want).abs() < 5.0 * (var / nf).sqrt(),
                "moment {k}: {m}"
            );
        }
        // CDF at points inside the blocks, in a wedge region and beyond the tail start R = 3.4426.
        for (x, p) in [
            (-2.5, 0.006_209_665_325_776),
            (-1.0, 0.158_655_253_931_457),
            (0.3, 0.617_911_422_188_953),
            (1.7, 0.955_434_537_241_457),
            (3.442_619_855_899, 0.999_711_912_574_658),
            (4.0, 0.999_968_328_758_167),
        ] {
            let f = xs.iter().filter(|&&z| z < x).count() as f64 / nf;
            assert!(
                (f - p).abs() < 5.0 * (p * (1.0 - p) / nf).sqrt(),
                "P(z < {x}) = {f}, want {p}"
            );
        }
        assert_ne!(NormalRng::new(1).next_u64(), NormalRng::new(2).next_u64());
        assert_ne!(stream_seed(7, 0), stream_seed(7, 1));
        assert!(NormalRng::from_parts([0; 4]).is_err());
    }
}
