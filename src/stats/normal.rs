//! The standard normal distribution: density φ, CDF Φ (and ln Φ without underflow), and the
//! quantile Φ⁻¹ — Wichura's AS 241 (PPND16, relative accuracy about 1e-16), the one inverse
//! normal CDF of the tool, used by the sampled distributions and by Wilson intervals.

/// ln √(2π).
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;
/// 1/√(2π).
const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;
/// Below this, Φ(x) is evaluated by the continued fraction of the Mills ratio; above −this
/// and below +this, by its power series.
const SERIES_LIMIT: f64 = 3.0;
/// Terms of the Mills-ratio continued fraction (converged to double precision for t ≥ 3).
const CF_TERMS: usize = 300;

/// Standard normal density φ(x).
pub fn norm_pdf(x: f64) -> f64 {
    INV_SQRT_2PI * (-0.5 * x * x).exp()
}

/// Mills ratio R(t) = Φ(−t)/φ(t): for t ≥ 3 by Laplace's continued fraction
/// 1/(t + 1/(t + 2/(t + 3/(t + …)))), evaluated backwards.
pub fn mills(t: f64) -> f64 {
    if t < SERIES_LIMIT {
        return norm_cdf(-t) / norm_pdf(t);
    }
    let mut f = t;
    for n in (1..=CF_TERMS).rev() {
        f = t + n as f64 / f;
    }
    1.0 / f
}

/// Φ(x) − 1/2 = φ(x) Σ x^(2n+1)/(2n+1)!!, for |x| ≤ 3.
fn cdf_series(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    for n in 1..400 {
        term *= x2 / (2 * n + 1) as f64;
        sum += term;
        if term.abs() <= 1e-17 * sum.abs() {
            break;
        }
    }
    0.5 + norm_pdf(x) * sum
}

/// Standard normal CDF Φ(x), relative accuracy about 1e-14 or better, no underflow above
/// x ≈ −38.
pub fn norm_cdf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < -SERIES_LIMIT {
        if x == f64::NEG_INFINITY {
            return 0.0;
        }
        norm_pdf(x) * mills(-x)
    } else if x > SERIES_LIMIT {
        if x == f64::INFINITY {
            return 1.0;
        }
        1.0 - norm_pdf(x) * mills(x)
    } else {
        cdf_series(x)
    }
}

/// ln Φ(x), finite for every finite x (no underflow in the lower tail).
pub fn log_norm_cdf(x: f64) -> f64 {
    if x < -SERIES_LIMIT {
        if x == f64::NEG_INFINITY {
            return f64::NEG_INFINITY;
        }
        -0.5 * x * x - LN_SQRT_2PI + mills(-x).ln()
    } else if x > SERIES_LIMIT {
        if x == f64::INFINITY {
            return 0.0;
        }
        (-norm_pdf(x) * mills(x)).ln_1p()
    } else {
        cdf_series(x).ln()
    }
}

/// AS 241 for |q| ≤ 0.425, q = p − 1/2.
fn as241_central(q: f64) -> f64 {
    let r = 0.180625 - q * q;
    q * (((((((r * 2509.0809287301227 + 33430.57558358813) * r + 67265.7709270087) * r
        + 45921.95393154987)
        * r
        + 13731.69376550946)
        * r
        + 1971.5909503065513)
        * r
        + 133.14166789178438)
        * r
        + 3.3871328727963665)
        / (((((((r * 5226.495278852854 + 28729.085735721943) * r + 39307.89580009271) * r
            + 21213.794301586597)
            * r
            + 5394.196021424751)
            * r
            + 687.1870074920579)
            * r
            + 42.31333070160091)
            * r
            + 1.0)
}

/// AS 241 in the tails: r = √(−ln m), m = min(p, 1 − p) < 0.075; returns |z|.
fn as241_tail(r: f64) -> f64 {
    if r <= 5.0 {
        let r = r - 1.6;
        (((((((r * 0.0007745450142783414 + 0.022723844989269184) * r + 0.2417807251774506) * r
            + 1.2704582524523684)
            * r
            + 3.6478483247632045)
            * r
            + 5.769497221460691)
            * r
            + 4.630337846156546)
            * r
            + 1.4234371107496835)
            / (((((((r * 1.0507500716444169e-09 + 0.0005475938084995345) * r
                + 0.015198666563616457)
                * r
                + 0.14810397642748008)
                * r
                + 0.6897673349851)
                * r
                + 1.6763848301838038)
                * r
                + 2.053191626637759)
                * r
                + 1.0)
    } else {
        let r = r - 5.0;
        (((((((r * 2.0103343992922881e-07 + 2.7115555687434876e-05) * r
            + 0.0012426609473880784)
            * r
            + 0.026532189526576124)
            * r
            + 0.29656057182850487)
            * r
            + 1.7848265399172913)
            * r
            + 5.463784911164114)
            * r
            + 6.657904643501103)
            / (((((((r * 2.0442631033899397e-15 + 1.421511758316446e-07) * r
                + 1.8463183175100548e-05)
                * r
                + 0.0007868691311456133)
                * r
                + 0.014875361290850615)
                * r
                + 0.1369298809227358)
                * r
                + 0.599832206555888)
                * r
                + 1.0)
    }
}

/// Standard normal quantile Φ⁻¹(p), p ∈ (0, 1) (Wichura 1988, AS 241).
pub fn norm_quantile(p: f64) -> f64 {
    let q = p - 0.5;
    if q.abs() <= 0.425 {
        return as241_central(q);
    }
    let m = if q < 0.0 { p } else { 1.0 - p };
    let z = as241_tail((-m.ln()).sqrt());
    if q < 0.0 {
        -z
    } else {
        z
    }
}

/// Φ⁻¹(exp(lp)) for a lower-tail log-probability lp < 0, exact where exp(lp) underflows.
pub fn norm_quantile_log(lp: f64) -> f64 {
    let p = lp.exp();
    let q = p - 0.5;
    if q.abs() <= 0.425 {
        as241_central(q)
    } else if q < 0.0 {
        -as241_tail((-lp).sqrt())
    } else {
        // 1 − p = −expm1(lp), accurate near p = 1.
        as241_tail((-(-lp.exp_m1()).ln()).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_rel(what: &str, got: f64, want: f64, tol: f64) {
        let rel = ((got - want) / want).abs();
        assert!(
            rel <= tol,
            "{what}: got {got:.17e}, want {want:.17e}, relative error {rel:.2e} > {tol:.0e}"
        );
    }

    #[test]
    fn quantile_matches_reference_values() {
        const TOL: f64 = 1e-14;
        for (p, z) in [
            (0.975, 1.959_963_984_540_054),
            (0.9, 1.281_551_565_544_600_4),
            (0.995, 2.575_829_303_548_900_4),
            (1e-10, -6.361_340_902_404_056),
        ] {
            assert_rel(&format!("Φ⁻¹({p})"), norm_quantile(p), z, TOL);
        }
        assert_eq!(norm_quantile(0.5), 0.0);
    }

    #[test]
    fn cdf_matches_reference_values() {
        const TOL: f64 = 1e-13;
        for (x, p) in [
            (-1.0, 0.158_655_253_931_457_05),
            (-2.0, 0.022_750_131_948_179_21),
            (-3.0, 0.001_349_898_031_630_094_6),
            (-5.0, 2.866_515_718_791_939e-7),
            (-10.0, 7.619_853_024_160_527e-24),
        ] {
            assert_rel(&format!("Φ({x})"), norm_cdf(x), p, TOL);
            let upper = norm_cdf(-x);
            assert!(
                (upper - (1.0 - p)).abs() <= 2e-16,
                "Φ({}) = {upper:.17e}, want {:.17e}",
                -x,
                1.0 - p
            );
        }
    }

    #[test]
    fn series_and_continued_fraction_agree_at_the_crossover() {
        const TOL: f64 = 1e-13;
        for x in [-2.0, -2.5, -3.0] {
            let t: f64 = -x;
            let mut f = t;
            for n in (1..=CF_TERMS).rev() {
                f = t + n as f64 / f;
            }
            let cf = norm_pdf(x) / f;
            assert_rel(&format!("Φ({x}) series vs CF"), cdf_series(x), cf, TOL);
        }
    }

    #[test]
    fn quantile_inverts_cdf_across_the_range() {
        // dp/p = |z| dz: a relative error of 1e-15 in z allows about 1e-15·z² in p.
        let mut p = 1e-300_f64;
        while p < 0.5 {
            let z = norm_quantile(p);
            let tol = 1e-13_f64.max(2e-15 * z * z);
            assert_rel(&format!("Φ(Φ⁻¹({p:e}))"), norm_cdf(z), p, tol);
            let zl = norm_quantile_log(p.ln());
            assert_rel(&format!("log form at {p:e}"), zl, z, 1e-14);
            if p > 1e-15 {
                // 1 − p is exact only to 2⁻⁵³, which moves z by about 1e-16/φ(z).
                let sym = -norm_quantile(1.0 - p);
                assert!(
                    (sym - z).abs() <= 1e-14 + 2e-16 / norm_pdf(z),
                    "symmetry at {p:e}: {sym} vs {z}"
                );
            }
            p *= 3.7;
        }
    }
}
