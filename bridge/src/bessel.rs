//! Bessel functions of the first kind of integer order, and the exact harmonic-chain THK kernels.

use std::f64::consts::PI;

/// Bessel function of the first kind J_n(x), integer order n.
///
/// Bessel's integral J_n(x) = (1/π) ∫₀^π cos(nτ − x sin τ) dτ, evaluated with the trapezoid rule on N
/// intervals. The integrand extends to a smooth 2π-periodic function, so the rule converges exponentially: its
/// error is a sum of J_{2Nj±n}(x), j ≥ 1, negligible for 2N ≥ 2|x| + 2n + 80, the N used here
/// (N = ⌈|x|⌉ + n + 40). Absolute accuracy ≈ 1e-16·√N; cost O(|x| + n). Non-finite x gives NaN.
///
/// For |x| ≥ [`ASYMPTOTIC_FROM`] (where the integral costs O(|x|)) the Hankel asymptotic expansion is used
/// instead: J_n(x) = √(2/(πx)) (P cos χ − Q sin χ), χ = x − nπ/2 − π/4, summed until the terms stop
/// decreasing or fall below 1e-17; it agrees with the integral to ≈ 1e-14 absolute over the range the
/// kernels need (tested) and costs O(1), so an untruncated kernel over a long run builds in linear time.
pub fn bessel_j(n: u32, x: f64) -> f64 {
    if !x.is_finite() {
        return f64::NAN;
    }
    if x.abs() >= ASYMPTOTIC_FROM {
        let sign = if x < 0.0 && n % 2 == 1 { -1.0 } else { 1.0 };
        return sign * bessel_j_asymptotic(n, x.abs());
    }
    let nf = f64::from(n);
    let intervals = x.abs().ceil() as usize + n as usize + 40;
    let h = PI / intervals as f64;
    let end = if n % 2 == 0 { 1.0 } else { -1.0 };
    let mut sum = 0.5 * (1.0 + end);
    for i in 1..intervals {
        let tau = i as f64 * h;
        sum += (nf * tau - x * tau.sin()).cos();
    }
    sum * h / PI
}

/// Argument from which [`bessel_j`] uses the asymptotic expansion.
pub const ASYMPTOTIC_FROM: f64 = 60.0;

/// Hankel's asymptotic expansion of J_n(x), x > 0 large: a_k = Π_{j=1..k}(4n² − (2j−1)²) / (k! 8^k x^k),
/// P = Σ_even (−1)^{k/2} a_k, Q = Σ_odd (−1)^{(k−1)/2} a_k.
fn bessel_j_asymptotic(n: u32, x: f64) -> f64 {
    let mu = 4.0 * f64::from(n) * f64::from(n);
    let (mut p, mut q) = (1.0, 0.0);
    let mut term: f64 = 1.0;
    for k in 1..60 {
        let j = (2 * k - 1) as f64;
        let next = term * (mu - j * j) / (k as f64 * 8.0 * x);
        if next.abs() >= term.abs() || next.abs() < 1e-17 {
            break;
        }
        term = next;
        match k % 4 {
            1 => q += term,
            2 => p -= term,
            3 => q -= term,
            _ => p += term,
        }
    }
    let chi = x - (f64::from(n) / 2.0 + 0.25) * PI;
    (2.0 / (PI * x)).sqrt() * (p * chi.cos() - q * chi.sin())
}

/// Exact displacement kernel of the semi-infinite nearest-neighbour harmonic chain, time in units of 1/ω:
/// θ(t) = 2 J₂(2t)/t, with θ(0) = 0 and ∫₀^∞ θ dt = 1.
///
/// Laplace transform θ̂(s) = λ(s) = (s² + 2 − s√(s² + 4))/2, the decay factor per layer of u_j = λʲ u_0
/// (Wagner & Liu 2003). Series θ = t − t³/3 + t⁵/24 − t⁷/360 for t < 0.01.
pub fn chain_theta(t: f64) -> f64 {
    if t.abs() < 0.01 {
        let t2 = t * t;
        t * (1.0 - t2 / 3.0 + t2 * t2 / 24.0 - t2 * t2 * t2 / 360.0)
    } else {
        2.0 * bessel_j(2, 2.0 * t) / t
    }
}

/// Exact velocity kernel of the semi-infinite harmonic chain, time in units of 1/ω: β̃(t) = J₁(2t)/t,
/// β̃(0) = 1.
///
/// It relates to θ by θ = −dβ̃/dt, i.e. β̃(t) = ∫_t^∞ θ(τ) dτ: in Laplace space β̂ = (1 − θ̂)/s, so
/// u_g = ∫θ(t−τ)u_b(τ)dτ ⇔ u_g = u_b(t) − β̃(t)u_b(0) − ∫₀^t β̃(t−τ) u̇_b(τ) dτ.
/// Series β̃ = 1 − t²/2 + t⁴/12 − t⁶/144 for t < 0.01.
pub fn chain_beta(t: f64) -> f64 {
    if t.abs() < 0.01 {
        let t2 = t * t;
        1.0 - t2 / 2.0 + t2 * t2 / 12.0 - t2 * t2 * t2 / 144.0
    } else {
        bessel_j(1, 2.0 * t) / t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asymptotic_expansion_agrees_with_the_integral() {
        for n in [0u32, 1, 2] {
            for x in [60.0, 61.5, 100.0, 333.3, 1000.0, 4000.0, 16000.0] {
                // The integral directly (the public function switches to the expansion here).
                let intervals = (x as f64).ceil() as usize + n as usize + 40;
                let h = PI / intervals as f64;
                let end = if n % 2 == 0 { 1.0 } else { -1.0 };
                let mut sum = 0.5 * (1.0 + end);
                for i in 1..intervals {
                    let tau = i as f64 * h;
                    sum += (f64::from(n) * tau - x * tau.sin()).cos();
                }
                let integral = sum * h / PI;
                let asym = bessel_j(n, x);
                assert!(
                    (integral - asym).abs() < 2e-14,
                    "J_{n}({x}): integral {integral}, asymptotic {asym}"
                );
            }
        }
        assert!((bessel_j(1, -100.0) + bessel_j(1, 100.0)).abs() < 1e-18);
    }

    #[test]
    fn bessel_reference_values() {
        let cases = [
            (1, 1.0, 0.440_050_585_744_933_55),
            (2, 1.0, 0.114_903_484_931_900_48),
            (1, 20.0, 0.066_833_124_175_849_93),
            (0, 20.0, 0.167_024_664_340_583_16),
            (0, 0.0, 1.0),
            (1, 0.0, 0.0),
        ];
        for (n, x, want) in cases {
            let got = bessel_j(n, x);
            assert!(
                (got - want).abs() < 1e-15,
                "J_{n}({x}) = {got}, want {want}"
            );
        }
        // J₂(20) from the recurrence J₂ = (2/x)J₁ − J₀ = −0.16034135192299815 (the brief's +0.16551… is not
        // J₂(20)).
        let j2 = 0.1 * 0.066_833_124_175_849_93 - 0.167_024_664_340_583_16;
        assert!(
            (bessel_j(2, 20.0) - j2).abs() < 1e-15,
            "J_2(20) = {}",
            bessel_j(2, 20.0)
        );
        // Recurrence at other arguments (independent of tabulated values).
        for &x in &[0.3, 2.0, 7.5, 33.0, 150.0] {
            let r = 2.0 / x * bessel_j(1, x) - bessel_j(0, x) - bessel_j(2, x);
            assert!(r.abs() < 1e-14, "recurrence at {x}: {r}");
        }
        // First zero of J₁.
        assert!(bessel_j(1, 3.831_705_970_207_512_5).abs() < 1e-15);
        // Odd symmetry J₁(−x) = −J₁(x).
        assert!((bessel_j(1, -7.3) + bessel_j(1, 7.3)).abs() < 1e-15);
        assert!(bessel_j(1, f64::NAN).is_nan());
    }

    #[test]
    fn series_matches_bessel_at_switch() {
        let t = 0.01;
        assert!((chain_theta(t) - 2.0 * bessel_j(2, 2.0 * t) / t).abs() < 1e-13);
        assert!((chain_beta(t) - bessel_j(1, 2.0 * t) / t).abs() < 1e-13);
    }

    /// Composite Simpson of `f` on [a, b] with `n` (even) intervals.
    fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let h = (b - a) / n as f64;
        let mut s = f(a) + f(b);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(a + i as f64 * h);
        }
        s * h / 3.0
    }

    #[test]
    fn theta_integrals() {
        let i3 = simpson(chain_theta, 0.0, 3.0, 600);
        println!("∫₀³ θ = {i3:.6}");
        assert!((i3 - 1.092_2).abs() < 1e-3, "∫₀³θ = {i3}");
        // ∫₀^T θ → 1; the tail is β̃(T) = O(T^-3/2).
        let t_end = 400.0;
        let i_inf = simpson(chain_theta, 0.0, t_end, 40_000);
        println!(
            "∫₀^400 θ = {i_inf:.9}, 1 − β̃(400) = {:.9}",
            1.0 - chain_beta(t_end)
        );
        assert!((i_inf - 1.0).abs() < 2.0 * t_end.powf(-1.5));
    }

    #[test]
    fn beta_is_tail_integral_of_theta() {
        // β̃(t) = ∫_t^∞ θ  ⇔  β̃(0) − β̃(t) = ∫₀^t θ, and θ = −dβ̃/dt.
        for &t in &[0.5, 1.7, 3.0, 8.25, 20.0] {
            let lhs = 1.0 - chain_beta(t);
            let rhs = simpson(chain_theta, 0.0, t, 4000);
            assert!((lhs - rhs).abs() < 1e-11, "t = {t}: {lhs} vs {rhs}");
            let h = 1e-4;
            let d = (chain_beta(t + h) - chain_beta(t - h)) / (2.0 * h);
            assert!(
                (d + chain_theta(t)).abs() < 1e-8,
                "t = {t}: dβ̃/dt = {d}, θ = {}",
                chain_theta(t)
            );
        }
    }

    #[test]
    fn velocity_and_displacement_forms_agree_in_continuous_time() {
        // u_g = ∫₀^t θ(t−τ)u_b(τ)dτ  vs  u_b(t) − β̃(t)u_b(0) − ∫₀^t β̃(t−τ)u̇_b(τ)dτ, with u_b(0) ≠ 0.
        let ub = |t: f64| 0.3 + (0.7 * t).sin() + t * t * (-t).exp();
        let dub = |t: f64| 0.7 * (0.7 * t).cos() + (2.0 * t - t * t) * (-t).exp();
        for &t in &[0.8, 2.5, 6.0, 15.0] {
            let disp = simpson(|tau| chain_theta(t - tau) * ub(tau), 0.0, t, 6000);
            let vel = ub(t)
                - chain_beta(t) * ub(0.0)
                - simpson(|tau| chain_beta(t - tau) * dub(tau), 0.0, t, 6000);
            assert!((disp - vel).abs() < 1e-10, "t = {t}: {disp} vs {vel}");
        }
    }
}
