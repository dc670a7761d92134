//! One-product-node self-recurrent wavelet neural network (closed-loop.md §4).
//!
//! Weights of a network with N inputs, in this order: a_k (N), m_k (N), d_k (N), θ_k (N), w.
//!
//! ```text
//! u_k = x_k + θ_k μ_k ;  z_k = (u_k − m_k)/d_k ;  φ(z) = −z e^{−z²/2} ;  Φ = Π_k φ(z_k)
//! y   = w Φ + Σ_k a_k x_k
//! ```
//!
//! Θ = ∂y/∂W with the memories μ held constant; the products P_k = Π_{l≠k} φ(z_l) are
//! built from prefix and suffix products, never by dividing by φ_k.
//!
//! The per-slot pieces ([`slot_forward`], [`slot_theta`], [`adapt`], [`slot_memory`]) and
//! [`combine`] are what [`output_theta`] composes in one thread; the GPU kernel that spreads
//! a plant over several invocations distributes the same functions over them.

use crate::layout::{w_a, w_d, w_m, w_out, w_theta};
use crate::real::Real;

/// The forward quantities of one input slot k of a network.
#[derive(Clone, Copy, Debug)]
pub struct SlotFwd<T> {
    /// z_k = (u_k − m_k)/d_k.
    pub z: T,
    /// 1/d_k.
    pub inv_d: T,
    /// φ(z_k).
    pub phi: T,
    /// φ'(z_k).
    pub dphi: T,
    /// a_k x_k, the slot's term of the linear part.
    pub ax: T,
}

/// One input slot: u = x + θμ, z = (u − m)/d (as a product with 1/d), φ(z), φ'(z), a·x.
#[inline(always)]
pub fn slot_forward<T: Real>(x: T, mu: T, a: T, m: T, d: T, theta: T) -> SlotFwd<T> {
    T::scope(
        "srwnn_slot_forward",
        0,
        #[inline(always)]
        || {
            // z² − 1 as `Real::madd` (fused in the lanes).
            let (z, inv_d) = slot_z(x, mu, m, d, theta);
            let e = gaussian(z);
            SlotFwd {
                z,
                inv_d,
                phi: wavelet(z, e),
                dphi: z.madd(z, -T::one()) * e,
                ax: a * x,
            }
        },
    )
}

/// (z, 1/d) of one slot: u = x + θμ as `Real::madd` (fused in the lanes) and
/// z = (u − m)/d as a product with 1/d.
#[inline(always)]
fn slot_z<T: Real>(x: T, mu: T, m: T, d: T, theta: T) -> (T, T) {
    let inv_d = T::one() / d;
    ((theta.madd(mu, x) - m) * inv_d, inv_d)
}

/// (−z, 1/d) of one slot: [`slot_z`]'s −z as (m − u)·(1/d), without a negation. Rounding
/// to nearest is symmetric, so m − u = −(u − m) and (−a)·b = −(a·b) exactly: the same value
/// as −z but for the sign of a zero (+0 where u = m, where −z is −0), which changes at most
/// the sign of zero results downstream (a zero factor makes Φ and the slots' products
/// zeros of either sign); `tests/lanes.rs` holds the lanes to the f64 path.
#[inline(always)]
fn slot_neg_z<T: Real>(x: T, mu: T, m: T, d: T, theta: T) -> (T, T) {
    let inv_d = T::one() / d;
    ((m - theta.madd(mu, x)) * inv_d, inv_d)
}

/// e^{−z²/2}, the Gaussian of [`slot_forward`] and [`slot_memory`].
#[inline(always)]
fn gaussian<T: Real>(z: T) -> T {
    (-T::c(0.5) * z * z).exp_nonpositive_flushed()
}

/// φ(z) = −z e^{−z²/2}, given e = e^{−z²/2}.
#[inline(always)]
fn wavelet<T: Real>(z: T, e: T) -> T {
    -z * e
}

/// Θ of one slot given P_k = Π_{l≠k} φ(z_l): [∂y/∂a_k, ∂y/∂m_k, ∂y/∂d_k, ∂y/∂θ_k].
#[inline(always)]
pub fn slot_theta<T: Real>(x: T, mu: T, f: &SlotFwd<T>, p: T, wout: T) -> [T; 4] {
    T::scope(
        "srwnn_slot_theta",
        0,
        #[inline(always)]
        || {
            let g = (wout * p * f.dphi * f.inv_d).flush_tiny();
            [x, -g, -g * f.z, g * mu]
        },
    )
}

/// The σ-modified adaptation law of one weight: Ẇ = λ (Θ s − σ W).
#[inline(always)]
pub fn adapt<T: Real>(theta: T, s: T, lambda: T, sigma: T, w: T) -> T {
    lambda * (theta * s - sigma * w)
}

/// The network output from its slots, in slot order: (y = wΦ + Σ a_k x_k, Φ = Π φ_k, and
/// the prefix products prefix[k] = Π_{l<k} φ_l that [`output_theta`] builds P_k from).
#[inline(always)]
pub fn combine<T: Real, const N: usize>(phi: &[T; N], ax: &[T; N], wout: T) -> (T, T, [T; N]) {
    T::scope(
        "srwnn_combine",
        N,
        #[inline(always)]
        || {
            let mut prefix = [T::one(); N];
            for k in 1..N {
                prefix[k] = prefix[k - 1] * phi[k - 1];
            }
            let big_phi = (prefix[N - 1] * phi[N - 1]).flush_tiny();
            let mut lin = T::zero();
            for a in ax {
                lin += *a;
            }
            (wout * big_phi + lin, big_phi, prefix)
        },
    )
}

/// φ(z_k) of one slot with z = (x + θμ − m)/d as a quotient: the memory after a step, and
/// the factor of [`output`].
#[inline(always)]
pub fn slot_memory<T: Real>(x: T, mu: T, m: T, d: T, theta: T) -> T {
    T::scope(
        "srwnn_slot_memory",
        0,
        #[inline(always)]
        || {
            let z = (theta.madd(mu, x) - m) / d;
            wavelet(z, gaussian(z))
        },
    )
}

/// Output of one network.
#[inline(always)]
pub fn output<T: Real, const N: usize>(w: &[T], mu: &[T], x: &[T; N]) -> T {
    T::scope(
        "srwnn_output",
        N,
        #[inline(always)]
        || {
            let mut phi_prod = T::one();
            let mut lin = T::zero();
            for k in 0..N {
                phi_prod *= slot_memory(x[k], mu[k], w[w_m(N, k)], w[w_d(N, k)], w[w_theta(N, k)]);
                lin = w[w_a(N, k)].madd(x[k], lin);
            }
            w[w_out(N)] * phi_prod + lin
        },
    )
}

/// [`slot_forward`] of slot k of a network with weights `w`, memories `mu` and inputs `x`.
#[inline(always)]
fn slot_forward_at<T: Real, const N: usize>(w: &[T], mu: &[T], x: &[T; N], k: usize) -> SlotFwd<T> {
    slot_forward(
        x[k],
        mu[k],
        w[w_a(N, k)],
        w[w_m(N, k)],
        w[w_d(N, k)],
        w[w_theta(N, k)],
    )
}

/// Every slot's [`slot_forward`], written into `slot`, with the φ_k and a_k x_k that
/// [`combine`] takes.
#[inline(always)]
fn forwards<'a, T: Real, const N: usize>(
    w: &[T],
    mu: &[T],
    x: &[T; N],
    slot: &'a mut std::mem::MaybeUninit<[SlotFwd<T>; N]>,
) -> (&'a [SlotFwd<T>; N], [T; N], [T; N]) {
    // `array_in` rather than `std::array::from_fn`, which may stay an out-of-line call
    // compiled for the baseline instruction set inside a SIMD-compiled lane loop.
    let f: &[SlotFwd<T>; N] = crate::real::array_in(
        slot,
        #[inline(always)]
        |k| slot_forward_at::<T, N>(w, mu, x, k),
    );
    let phi: [T; N] = crate::real::array(
        #[inline(always)]
        |k| f[k].phi,
    );
    let ax: [T; N] = crate::real::array(
        #[inline(always)]
        |k| f[k].ax,
    );
    (f, phi, ax)
}

/// Output of one network and Θ = ∂y/∂W, written into `theta` (length 4N+1).
#[inline(always)]
pub fn output_theta<T: Real, const N: usize>(w: &[T], mu: &[T], x: &[T; N], theta: &mut [T]) -> T {
    output_theta_with::<T, N>(
        w,
        mu,
        x,
        #[inline(always)]
        |j, v| theta[j] = v,
    )
}

/// Output of one network, handing each entry of Θ = ∂y/∂W to `put(j, Θ_j)` (j the weight's
/// offset in the network's block, each j in 0..4N+1 once) instead of storing it.
#[inline(always)]
pub fn output_theta_with<T: Real, const N: usize>(
    w: &[T],
    mu: &[T],
    x: &[T; N],
    mut put: impl FnMut(usize, T),
) -> T {
    let mut f_slot = std::mem::MaybeUninit::uninit();
    let (f, phi, ax) = forwards::<T, N>(w, mu, x, &mut f_slot);
    let wout = w[w_out(N)];
    let (y, big_phi, prefix) = combine(&phi, &ax, wout);
    // P_k = prefix[k] · suffix[k+1], without division. P_k and w enter the products g of
    // `slot_theta` flushed (`Real::flush_tiny`), so that g's factors stay normal in f32.
    let wout_g = wout.flush_tiny();
    let mut suffix = T::one();
    for k in (0..N).rev() {
        let p = (prefix[k] * suffix).flush_tiny();
        let [ta, tm, td, tt] = slot_theta(x[k], mu[k], &f[k], p, wout_g);
        put(w_a(N, k), ta);
        put(w_m(N, k), tm);
        put(w_d(N, k), td);
        put(w_theta(N, k), tt);
        suffix *= phi[k];
    }
    put(w_out(N), big_phi);
    y
}

/// Output of one network, with the σ-modified adaptation law written into `dw`:
/// Ẇ = λ (Θ s − σ W).
#[inline(always)]
pub fn output_adapt<T: Real, const N: usize>(
    w: &[T],
    mu: &[T],
    x: &[T; N],
    s: T,
    lambda: T,
    sigma: T,
    dw: &mut [T],
) -> T {
    T::scope(
        "srwnn_output_adapt",
        N,
        #[inline(always)]
        || {
            if T::CONTRACTS {
                return output_adapt_contracted::<T, N>(
                    w,
                    mu,
                    x,
                    s,
                    lambda,
                    sigma,
                    #[inline(always)]
                    |j, v| dw[j] = v,
                );
            }
            let y = output_theta::<T, N>(w, mu, x, dw);
            // A loop of its own, which the compiler vectorises for one plant.
            for (d, &wj) in dw.iter_mut().zip(w.iter()) {
                *d = adapt(*d, s, lambda, sigma, wj);
            }
            y
        },
    )
}

/// [`output_adapt`], handing each Ẇ_j to `put(j, Ẇ_j)` (j the weight's offset in the
/// network's block, each once) as soon as it is known: the lane path's RK4 folds it into
/// the stage sums there, instead of storing a derivative and reading it back. The same
/// values as [`output_adapt`] (which keeps the adaptation in a loop of its own: for one
/// plant that loop is vectorised across the weights).
#[inline(always)]
pub fn output_adapt_with<T: Real, const N: usize>(
    w: &[T],
    mu: &[T],
    x: &[T; N],
    s: T,
    lambda: T,
    sigma: T,
    mut put: impl FnMut(usize, T),
) -> T {
    T::scope(
        "srwnn_output_adapt",
        N,
        #[inline(always)]
        || {
            if T::CONTRACTS {
                return output_adapt_contracted::<T, N>(w, mu, x, s, lambda, sigma, put);
            }
            output_theta_with::<T, N>(
                w,
                mu,
                x,
                #[inline(always)]
                |j, theta| put(j, adapt(theta, s, lambda, sigma, w[j])),
            )
        },
    )
}

/// [`output_adapt_with`] regrouped for the lane arithmetic ([`Real::CONTRACTS`]): the
/// same Ẇ = λ (Θ s − σ W) in exact arithmetic, as Θ·(λs) − (λσ)·W with the slot's
/// common factor of Θ taken into it, G = (λ s w) P_k φ'(z_k)/d_k = λ s g:
///
/// ```text
/// ȧ_k = x_k (λs) − (λσ) a_k     ṁ_k = −G − (λσ) m_k     ḋ_k = −G z_k − (λσ) d_k
/// θ̇_k = G μ_k − (λσ) θ_k        ẇ   = Φ (λs) − (λσ) w
/// ```
///
/// each a fused multiply-add ([`Real::madd`]) after at most one product: 11 operations a
/// slot where Θ and then the law take 18. Its roundings differ from the reference's, as
/// the lane path's do anyway; `tests/lanes.rs` holds it within 1e-9 relative of the `f64`
/// path. G enters its products flushed (`Real::flush_tiny`), as g does in
/// [`slot_theta`].
#[inline(always)]
fn output_adapt_contracted_slots<T: Real, const N: usize>(
    w: &[T],
    mu: &[T],
    x: &[T; N],
    s: T,
    lambda: T,
    sigma: T,
    mut put: impl FnMut(usize, T),
) -> T {
    // One forward pass keeps per slot only what the backward pass reads (z, φ'/d, φ and the
    // prefix product), and sums the linear part and the product of the φ as it goes:
    // [`combine`]'s operations in its order, without arrays of every slot quantity
    // copied in between (docs/performance.md, "Tenth pass").
    let mut run = T::one();
    let mut lin = T::zero();
    let mut b_slot = std::mem::MaybeUninit::uninit();
    let b: &[SlotBack<T>; N] = crate::real::array_in(
        &mut b_slot,
        #[inline(always)]
        |k| {
            let f = slot_forward_at::<T, N>(w, mu, x, k);
            lin += f.ax;
            let prefix = run;
            run *= f.phi;
            SlotBack {
                z: f.z,
                dphi_d: f.dphi * f.inv_d,
                phi: f.phi,
                prefix,
            }
        },
    );
    let wout = w[w_out(N)];
    let big_phi = run.flush_tiny();
    let y = wout * big_phi + lin;
    let ls = lambda * s;
    let neg_lsig = -(lambda * sigma);
    let wls = (wout.flush_tiny() * ls).flush_tiny();
    let mut suffix = T::one();
    for k in (0..N).rev() {
        let bk = &b[k];
        let p = (bk.prefix * suffix).flush_tiny();
        let g = ((wls * p) * bk.dphi_d).flush_tiny();
        let (ja, jm, jd, jt) = (w_a(N, k), w_m(N, k), w_d(N, k), w_theta(N, k));
        put(ja, neg_lsig.madd(w[ja], x[k] * ls));
        put(jm, neg_lsig.madd(w[jm], -g));
        put(jd, neg_lsig.madd(w[jd], -(g * bk.z)));
        put(jt, neg_lsig.madd(w[jt], g * mu[k]));
        suffix *= bk.phi;
    }
    let jw = w_out(N);
    put(jw, neg_lsig.madd(w[jw], big_phi * ls));
    y
}

/// The most weights of a network that [`output_adapt_contracted`] buffers (4N + 1 for
/// N ≤ 15 inputs).
const MAX_NET_W: usize = 61;

/// [`output_adapt_contracted_slots`] with the product of the slots' Gaussians as one
/// exponential, for the f64 lane arithmetic (where [`Real::GAUSSIAN_SUM_CUT`] is positive):
/// φ(z_k) = −z_k e^{−z_k²/2} and
/// φ'(z_k) = (z_k² − 1) e^{−z_k²/2}, so with E = e^{−Σ z_l²/2} = Π_l e^{−z_l²/2}
///
/// ```text
/// Φ = E Π_l (−z_l)          P_k φ'(z_k) = E (z_k² − 1) Π_{l≠k} (−z_l)
/// ```
///
/// the same values in exact arithmetic, with one exponential a network where the slots take
/// N (the lane loop waits on exp's latency: docs/performance.md, "Eleventh pass"). Only E
/// waits for the exponential; the polynomial products proceed beside it.
///
/// A plant (lane) whose s = Σ z_l²/2 is finite but not below the bound C =
/// [`Real::GAUSSIAN_SUM_CUT`] takes Φ and every P_k φ'(z_k) as 0: there they are below
/// [`NEGLIGIBLE_PRODUCT`] in magnitude ([`negligible_product_bound`]), so that the laws
/// lose G = (λ s w) P_k φ'(z_k)/d_k below 10⁻²⁴⁵ |λ s w/d_k| and w Φ below 10⁻²⁴⁵ |w| (the
/// f32 lanes flush at 2⁻⁴⁰), while E Π (−z_l) could overflow there (docs/performance.md,
/// "Twelfth pass"). A plant whose s is infinite or NaN takes the slots' values
/// ([`output_adapt_contracted_slots`]), which carry its NaN on. Each choice is made lane by
/// lane, so that a plant's result never depends on the other plants of its vector, and every
/// lane stays bit-identical to the one-plant twin of its type.
#[inline(always)]
fn output_adapt_contracted<T: Real, const N: usize>(
    w: &[T],
    mu: &[T],
    x: &[T; N],
    s: T,
    lambda: T,
    sigma: T,
    mut put: impl FnMut(usize, T),
) -> T {
    const { assert!(4 * N < MAX_NET_W) };
    if T::GAUSSIAN_SUM_CUT <= 0.0 {
        return output_adapt_contracted_slots::<T, N>(w, mu, x, s, lambda, sigma, put);
    }
    // Forward: z_k and 1/d_k, the prefix products of the −z_l, Σ z_l² in two running sums
    // (a dependency chain half as long), and the linear part. The two sums take turns as
    // `sq_next`, the one slot k adds to (the sum of the slots of k's parity), so that they
    // stay in registers: indexed by k % 2 in the slots' loop they were kept in memory, a load
    // and a store on the chain each slot (docs/performance.md, "Thirteenth pass").
    let mut lin = T::zero();
    let (mut sq_next, mut sq_other) = (T::zero(), T::zero());
    let mut pre = T::one();
    let mut f_slot = std::mem::MaybeUninit::uninit();
    let f: &[SlotPoly<T>; N] = crate::real::array_in(
        &mut f_slot,
        #[inline(always)]
        |k| {
            let (nz, inv_d) = slot_neg_z(x[k], mu[k], w[w_m(N, k)], w[w_d(N, k)], w[w_theta(N, k)]);
            lin += w[w_a(N, k)] * x[k];
            let sum = nz.madd(nz, sq_next);
            (sq_next, sq_other) = (sq_other, sum);
            let prefix = pre;
            pre *= nz;
            SlotPoly { nz, inv_d, prefix }
        },
    );
    // The sums of the even and of the odd slots, in either order (a sum of two commutes).
    let half = T::c(0.5) * (sq_next + sq_other);
    let beyond = !half.lt(T::c(T::GAUSSIAN_SUM_CUT));
    // E of the lanes beyond the bound is not used: e^0 there keeps their discarded
    // products free of subnormal numbers.
    let e = (-T::select(beyond, T::zero(), half)).exp_nonpositive();
    let fwd = GaussianProduct {
        f,
        poly: pre,
        e,
        lin,
        beyond,
    };
    if !T::any(beyond) {
        return gaussian_product_backward::<T, N, false>(w, mu, x, s, lambda, sigma, &fwd, put);
    }
    let unbounded = !half.lt(T::c(f64::INFINITY));
    if !T::any(unbounded) {
        return gaussian_product_backward::<T, N, true>(w, mu, x, s, lambda, sigma, &fwd, put);
    }
    // Some plant has an infinite or NaN z (or z²): its lane takes the slots' values.
    let mut by_slots = [T::zero(); MAX_NET_W];
    let y_slots = output_adapt_contracted_slots::<T, N>(
        w,
        mu,
        x,
        s,
        lambda,
        sigma,
        #[inline(always)]
        |j, v| by_slots[j] = v,
    );
    let y = gaussian_product_backward::<T, N, true>(
        w,
        mu,
        x,
        s,
        lambda,
        sigma,
        &fwd,
        #[inline(always)]
        |j, v| put(j, T::select(unbounded, by_slots[j], v)),
    );
    T::select(unbounded, y_slots, y)
}

/// What the lanes beyond [`Real::GAUSSIAN_SUM_CUT`] take as 0 ([`output_adapt_contracted`]):
/// a bound on |Φ| and on every |P_k φ'(z_k)| of a network of at most 15 inputs whose
/// Σ z_l²/2 is at least 600 ([`negligible_product_bound`] computes it, and a test holds it
/// above the bound for every such N).
pub const NEGLIGIBLE_PRODUCT: f64 = 1e-245;

/// The bound of [`NEGLIGIBLE_PRODUCT`] for a network of `n` inputs whose s = Σ z_l²/2 is at
/// least `cut` (≥ (n + 1)/2): with a_l = z_l², |Φ| = e^{−s} Π_l a_l^{1/2} and
/// |P_k φ'(z_k)| = e^{−s} |a_k − 1| Π_{l≠k} a_l^{1/2}; under Σ a_l = 2s the products are
/// largest (weighted AM–GM) at a_l = 2s/n for Φ, and for P_k φ'(z_k) at a_k = 4s/(n + 1),
/// a_l = 2s/(n + 1) (where a_k ≥ 1; where a_k < 1 the bound of Φ over n − 1 slots holds, and
/// is smaller); each bound falls with s beyond (n + 1)/2, so its value at s = `cut` bounds
/// every larger s.
pub fn negligible_product_bound(n: usize, cut: f64) -> f64 {
    let nf = n as f64;
    let ln_phi = -cut + nf / 2.0 * (2.0 * cut / nf).ln();
    let ln_dphi =
        -cut + (4.0 * cut / (nf + 1.0)).ln() + (nf - 1.0) / 2.0 * (2.0 * cut / (nf + 1.0)).ln();
    ln_phi.max(ln_dphi).exp()
}

/// The forward pass of [`output_adapt_contracted`] that [`gaussian_product_backward`] reads.
struct GaussianProduct<'a, T: Real, const N: usize> {
    /// The slots.
    f: &'a [SlotPoly<T>; N],
    /// Π_l (−z_l).
    poly: T,
    /// E = e^{−Σ z_l²/2} (1 in the lanes `beyond`).
    e: T,
    /// The linear part Σ_k a_k x_k.
    lin: T,
    /// The lanes whose Σ z_l²/2 is not below [`Real::GAUSSIAN_SUM_CUT`] (or is NaN): with
    /// `FLUSH`, their Φ and G are 0.
    beyond: T::Mask,
}

/// The output and the adaptation laws of [`output_adapt_contracted`] from its forward pass:
/// the laws of [`output_adapt_contracted_slots`] with
/// G = (λ s w) E (z_k² − 1) Π_{l≠k} (−z_l) / d_k; with `FLUSH`, Φ and G are 0 in the lanes
/// `fwd.beyond`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn gaussian_product_backward<T: Real, const N: usize, const FLUSH: bool>(
    w: &[T],
    mu: &[T],
    x: &[T; N],
    s: T,
    lambda: T,
    sigma: T,
    fwd: &GaussianProduct<'_, T, N>,
    mut put: impl FnMut(usize, T),
) -> T {
    #[inline(always)]
    fn flush<T: Real, const FLUSH: bool>(beyond: T::Mask, v: T) -> T {
        if FLUSH {
            T::select(beyond, T::zero(), v)
        } else {
            v
        }
    }
    let wout = w[w_out(N)];
    let big_phi = flush::<T, FLUSH>(fwd.beyond, (fwd.e * fwd.poly).flush_tiny());
    let y = wout * big_phi + fwd.lin;
    let ls = lambda * s;
    let neg_lsig = -(lambda * sigma);
    let wls = (wout.flush_tiny() * ls).flush_tiny();
    let c = wls * fwd.e;
    let mut suffix = T::one();
    for k in (0..N).rev() {
        let fk = &fwd.f[k];
        // (E λ s w)·((Π_{l≠k} −z_l)(z_k² − 1)), then /d_k: the order keeps the magnitudes of
        // the slots' products (a small d_k cannot overflow a factor that E would cancel).
        let p = (fk.prefix * suffix).flush_tiny();
        let g = flush::<T, FLUSH>(
            fwd.beyond,
            ((c * (p * fk.nz.madd(fk.nz, -T::one()))) * fk.inv_d).flush_tiny(),
        );
        let (ja, jm, jd, jt) = (w_a(N, k), w_m(N, k), w_d(N, k), w_theta(N, k));
        put(ja, neg_lsig.madd(w[ja], x[k] * ls));
        put(jm, neg_lsig.madd(w[jm], -g));
        // −(g z_k) as g·(−z_k): the same value, without a negation.
        put(jd, neg_lsig.madd(w[jd], g * fk.nz));
        put(jt, neg_lsig.madd(w[jt], g * mu[k]));
        suffix *= fk.nz;
    }
    let jw = w_out(N);
    put(jw, neg_lsig.madd(w[jw], big_phi * ls));
    y
}

/// What [`gaussian_product_backward`] reads of one slot.
#[derive(Clone, Copy)]
struct SlotPoly<T> {
    /// −z_k (the factor of the products; z_k² and −G z_k from it, exactly).
    nz: T,
    /// 1/d_k.
    inv_d: T,
    /// Π_{l<k} (−z_l).
    prefix: T,
}

/// What [`output_adapt_contracted_slots`]'s backward pass reads of one slot.
#[derive(Clone, Copy)]
struct SlotBack<T> {
    /// z_k.
    z: T,
    /// φ'(z_k)/d_k, as the product φ'(z_k)·(1/d_k).
    dphi_d: T,
    /// φ(z_k).
    phi: T,
    /// Π_{l<k} φ(z_l).
    prefix: T,
}

/// The memory update after a step: μ_k ← φ(z_k) at the new state, with the old μ inside u_k.
#[inline(always)]
pub fn update_memory<T: Real, const N: usize>(w: &[T], mu: &mut [T], x: &[T; N]) {
    for k in 0..N {
        mu[k] = slot_memory(x[k], mu[k], w[w_m(N, k)], w[w_d(N, k)], w[w_theta(N, k)]);
    }
}

/// Initial weights of closed-loop.md §4: a = 0, m = 0, d = 1, θ = 0, w = 0.
#[inline(always)]
pub fn init_weights<T: Real>(n: usize, w: &mut [T]) {
    for (j, v) in w.iter_mut().enumerate().take(4 * n + 1) {
        *v = if (2 * n..3 * n).contains(&j) {
            T::one()
        } else {
            T::zero()
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Θ equals central finite differences of the output, for each network size.
    fn check_theta<const N: usize>() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(N as u64);
        for trial in 0..20 {
            let len = 4 * N + 1;
            let (w, mu, x) = random_net::<N>(&mut rng, 1.0);
            let mut theta = vec![0.0; len];
            let y = output_theta::<f64, N>(&w, &mu, &x, &mut theta);
            assert!((y - output::<f64, N>(&w, &mu, &x)).abs() < 1e-14);
            for j in 0..len {
                let h = 1e-6;
                let mut wp = w.clone();
                wp[j] += h;
                let mut wm = w.clone();
                wm[j] -= h;
                let fd =
                    (output::<f64, N>(&wp, &mu, &x) - output::<f64, N>(&wm, &mu, &x)) / (2.0 * h);
                // Central differences: truncation ~h² relative, round-off ~ε·|y|/h absolute.
                const REL: f64 = 1e-6;
                let round_off = 1e-9 * (1.0 + y.abs());
                let tol = REL * theta[j].abs() + round_off;
                assert!(
                    (fd - theta[j]).abs() <= tol,
                    "N={N} trial {trial} weight {j}: Θ={:e} finite difference={fd:e} (tol {tol:e})",
                    theta[j]
                );
            }
        }
    }

    /// Random weights, memories and inputs of a network; `spread` scales the inputs, so that
    /// Σ z²/2 falls below or beyond [`Real::GAUSSIAN_SUM_CUT`].
    fn random_net<const N: usize>(
        rng: &mut impl Rng,
        spread: f64,
    ) -> (Vec<f64>, Vec<f64>, [f64; N]) {
        let mut w: Vec<f64> = (0..4 * N + 1).map(|_| rng.gen_range(-0.8..0.8)).collect();
        for k in 0..N {
            w[w_d(N, k)] = rng.gen_range(0.6..1.8) * if rng.gen() { 1.0 } else { -1.0 };
        }
        w[w_out(N)] = rng.gen_range(0.5..3.0);
        let mu: Vec<f64> = (0..N).map(|_| rng.gen_range(-0.4..0.4)).collect();
        let x: [f64; N] = std::array::from_fn(|_| spread * rng.gen_range(-1.2..1.2));
        (w, mu, x)
    }

    /// `output_adapt` of networks in the type `L`, built by `build` from the plants' f64
    /// values (`build(f)` takes lane j from f(j)).
    fn adapt_in<L: Real, const N: usize>(
        nets: &[(Vec<f64>, Vec<f64>, [f64; N])],
        (s, lambda, sigma): (f64, f64, f64),
        build: impl Fn(&dyn Fn(usize) -> f64) -> L,
    ) -> (L, Vec<L>) {
        let v = |f: &dyn Fn(usize) -> f64| build(&|j| f(j % nets.len()));
        let w: Vec<L> = (0..4 * N + 1).map(|i| v(&|p| nets[p].0[i])).collect();
        let mu: Vec<L> = (0..N).map(|k| v(&|p| nets[p].1[k])).collect();
        let x: [L; N] = std::array::from_fn(|k| v(&|p| nets[p].2[k]));
        let mut dw = vec![L::zero(); 4 * N + 1];
        let y = output_adapt::<L, N>(&w, &mu, &x, L::c(s), L::c(lambda), L::c(sigma), &mut dw);
        (y, dw)
    }

    /// The lane arithmetic's networks (one exponential for the product of the Gaussians
    /// where Σ z²/2 is below the bound, Φ and G taken as 0 beyond it): within 1e-12
    /// relative of the reference in f64 on both sides of the bound; and each lane of a
    /// vector whose plants lie on different sides is bit-identical to its plant computed
    /// alone (`LaneF64`; and `LaneF32` for the f32 lanes, which take the Gaussians one by
    /// one), so that no plant depends on its neighbours.
    #[test]
    fn gaussian_product_agrees_and_keeps_lanes_apart() {
        use crate::real::lanes::portable::{F32x8, F64x4};
        use crate::real::scalar::{LaneF32, LaneF64};
        const N: usize = 12;
        const REL: f64 = 1e-12;
        let law = (0.7, 2.5, 0.01);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(99);
        let (mut below, mut beyond) = (0, 0);
        for trial in 0..40 {
            // Spreads 1 and 3 stay below 600 in f64; 40 takes some slots' z past 34.7.
            let nets: Vec<_> = [1.0, 40.0, 3.0, 40.0]
                .iter()
                .map(|&sp| random_net::<N>(&mut rng, if trial % 2 == 0 { sp } else { 1.0 }))
                .collect();
            for (p, net) in nets.iter().enumerate() {
                let sum: f64 = (0..N)
                    .map(|k| {
                        let (w, mu, x) = net;
                        let z = (w[w_theta(N, k)] * mu[k] + x[k] - w[w_m(N, k)]) / w[w_d(N, k)];
                        z * z / 2.0
                    })
                    .sum();
                if sum < LaneF64::GAUSSIAN_SUM_CUT {
                    below += 1;
                } else {
                    beyond += 1;
                }
                let mut dw = vec![0.0; 4 * N + 1];
                let y =
                    output_adapt::<f64, N>(&net.0, &net.1, &net.2, law.0, law.1, law.2, &mut dw);
                let (yl, dwl) =
                    adapt_in::<LaneF64, N>(std::slice::from_ref(net), law, |f| LaneF64(f(0)));
                let scale = dw.iter().fold(y.abs(), |m, v| m.max(v.abs()));
                for (j, (r, l)) in std::iter::once((y, yl.0))
                    .chain(dw.iter().copied().zip(dwl.iter().map(|l| l.0)))
                    .enumerate()
                {
                    assert!(
                        (r - l).abs() <= REL * scale,
                        "trial {trial} plant {p} (Σz²/2 = {sum}) value {j}: f64 {r:e}, lanes {l:e}"
                    );
                }
            }
            let (y4, dw4) =
                adapt_in::<F64x4, N>(&nets, law, |f| F64x4::from_array(std::array::from_fn(f)));
            let (y8, dw8) = adapt_in::<F32x8, N>(&nets, law, |f| {
                F32x8::from_array(std::array::from_fn(|j| f(j) as f32))
            });
            for (p, net) in nets.iter().enumerate() {
                let (y1, dw1) =
                    adapt_in::<LaneF64, N>(std::slice::from_ref(net), law, |f| LaneF64(f(0)));
                let (y1f, dw1f) =
                    adapt_in::<LaneF32, N>(
                        std::slice::from_ref(net),
                        law,
                        |f| LaneF32(f(0) as f32),
                    );
                for (j, (v, one)) in std::iter::once((y4, y1))
                    .chain(dw4.iter().copied().zip(dw1))
                    .enumerate()
                {
                    assert_eq!(
                        v.to_array()[p].to_bits(),
                        one.0.to_bits(),
                        "trial {trial} f64 lane {p} value {j}: {} alone, {} in the vector",
                        one.0,
                        v.to_array()[p]
                    );
                }
                for (j, (v, one)) in std::iter::once((y8, y1f))
                    .chain(dw8.iter().copied().zip(dw1f))
                    .enumerate()
                {
                    for lane in [p, p + 4] {
                        assert_eq!(
                            v.to_array()[lane].to_bits(),
                            one.0.to_bits(),
                            "trial {trial} f32 lane {lane} value {j}: {} alone, {} in the vector",
                            one.0,
                            v.to_array()[lane]
                        );
                    }
                }
            }
        }
        assert!(
            below > 20 && beyond > 20,
            "both sides of the bound: {below} below, {beyond} beyond"
        );
    }

    /// [`NEGLIGIBLE_PRODUCT`] bounds |Φ| and every |P_k φ'(z_k)| of the networks beyond
    /// the f64 lanes' bound: [`negligible_product_bound`] stays below it for every width the
    /// lanes run; the bound is met (within a factor 2) at its maximisers, so that its formula
    /// is not loose; and the reference's products of networks drawn beyond the bound stay
    /// below it.
    #[test]
    fn products_beyond_the_bound_are_negligible() {
        use crate::real::scalar::LaneF64;
        let cut = LaneF64::GAUSSIAN_SUM_CUT;
        // Φ and the P_k φ'(z_k) of z, one slot at a time as the reference computes them.
        let products = |z: &[f64]| {
            let phi: Vec<f64> = z.iter().map(|&z| -z * (-0.5 * z * z).exp()).collect();
            let big_phi: f64 = phi.iter().product();
            let dphi: Vec<f64> = (0..z.len())
                .map(|k| {
                    let others: f64 = (0..z.len()).filter(|&l| l != k).map(|l| phi[l]).product();
                    others * (z[k] * z[k] - 1.0) * (-0.5 * z[k] * z[k]).exp()
                })
                .collect();
            (big_phi, dphi)
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for n in 1..=(MAX_NET_W - 1) / 4 {
            let bound = negligible_product_bound(n, cut);
            assert!(
                bound <= NEGLIGIBLE_PRODUCT,
                "{n} inputs: bound {bound:e}, NEGLIGIBLE_PRODUCT {NEGLIGIBLE_PRODUCT:e}"
            );
            // The maximisers at s = cut: every a_l = 2s/n for Φ; a_0 = 4s/(n + 1) and the
            // others 2s/(n + 1) for P_0 φ'(z_0).
            let even = vec![(2.0 * cut / n as f64).sqrt(); n];
            let mut skew = vec![(2.0 * cut / (n as f64 + 1.0)).sqrt(); n];
            skew[0] = (4.0 * cut / (n as f64 + 1.0)).sqrt();
            let best = products(&even).0.abs().max(products(&skew).1[0].abs());
            assert!(
                best <= bound && best >= 0.5 * bound,
                "{n} inputs: the maximisers reach {best:e}, the bound is {bound:e}"
            );
            for _ in 0..200 {
                // Slots of random magnitudes, scaled so that Σ z²/2 lies in [cut, 1.5 cut].
                let raw: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0f64)).collect();
                let norm: f64 = raw.iter().map(|z| z * z / 2.0).sum();
                let scale = (rng.gen_range(cut..1.5 * cut) / norm).sqrt();
                let z: Vec<f64> = raw.iter().map(|z| z * scale).collect();
                let (big_phi, dphi) = products(&z);
                for (j, v) in std::iter::once(big_phi).chain(dphi).enumerate() {
                    assert!(
                        v.abs() <= bound,
                        "{n} inputs, z = {z:?}: product {j} is {v:e}, the bound {bound:e}"
                    );
                }
            }
        }
    }

    /// Plants whose z (or z²) is not finite take the slots' values in the f64 lanes, which
    /// carry a NaN as the reference does: in a vector beside plants below and beyond the
    /// bound, each lane is bit-identical to its plant alone, and NaN where the reference is.
    #[test]
    fn unbounded_lanes_take_the_slots_values() {
        use crate::real::lanes::portable::F64x4;
        use crate::real::scalar::LaneF64;
        const N: usize = 9;
        let law = (0.7, 2.5, 0.01);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let mut nets: Vec<_> = [1.0, 40.0, 1.0, 1.0]
            .iter()
            .map(|&sp| random_net::<N>(&mut rng, sp))
            .collect();
        nets[2].2[3] = f64::NAN;
        nets[3].2[5] = 1e200;
        let (y4, dw4) =
            adapt_in::<F64x4, N>(&nets, law, |f| F64x4::from_array(std::array::from_fn(f)));
        let mut nan_lanes = 0;
        for (p, net) in nets.iter().enumerate() {
            let (y1, dw1) =
                adapt_in::<LaneF64, N>(std::slice::from_ref(net), law, |f| LaneF64(f(0)));
            let mut dw = vec![0.0; 4 * N + 1];
            let y = output_adapt::<f64, N>(&net.0, &net.1, &net.2, law.0, law.1, law.2, &mut dw);
            for (j, ((v, one), r)) in std::iter::once((y4, y1))
                .chain(dw4.iter().copied().zip(dw1))
                .zip(std::iter::once(y).chain(dw))
                .enumerate()
            {
                let v = v.to_array()[p];
                assert_eq!(
                    v.to_bits(),
                    one.0.to_bits(),
                    "plant {p} value {j}: {} alone, {v} in the vector",
                    one.0
                );
                assert_eq!(
                    v.is_nan(),
                    r.is_nan(),
                    "plant {p} value {j}: lanes {v}, f64 {r}"
                );
                nan_lanes += usize::from(v.is_nan());
            }
        }
        assert!(nan_lanes > 0, "some value of the unbounded plants is NaN");
    }

    #[test]
    fn theta_matches_finite_differences_9_inputs() {
        check_theta::<9>();
    }
    #[test]
    fn theta_matches_finite_differences_12_inputs() {
        check_theta::<12>();
    }
    #[test]
    fn theta_matches_finite_differences_6_inputs() {
        check_theta::<6>();
    }
}
