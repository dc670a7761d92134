//! Counter-based hashing: a 64-bit value per (seed, tag, a, b) built from SplitMix64
//! finalisers, for random numbers that are pure functions of their indices (the `random`
//! sampler, scrambles, bootstrap resamples) and so do not depend on order or threads.

const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// The SplitMix64 finaliser (a bijection of u64 with full avalanche).
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A 64-bit hash of (seed, tag, a, b): each input goes through the finaliser before it is
/// chained, so neighbouring counters give unrelated outputs.
#[inline]
pub fn hash4(seed: u64, tag: u64, a: u64, b: u64) -> u64 {
    hash4_last(hash4_mid(hash4_head(seed, tag), a), hash4_b(b))
}

/// [`hash4`] in parts, for callers that hash many (a, b) of one (seed, tag), or many b of
/// one a: `hash4(seed, tag, a, b) == hash4_last(hash4_mid(hash4_head(seed, tag), a),
/// hash4_b(b))`, the same operations.
#[inline]
pub fn hash4_head(seed: u64, tag: u64) -> u64 {
    mix64(seed ^ mix64(tag.wrapping_mul(GOLDEN)))
}

/// See [`hash4_head`].
#[inline]
pub fn hash4_mid(head: u64, a: u64) -> u64 {
    mix64(head ^ mix64(a.wrapping_add(GOLDEN)))
}

/// See [`hash4_head`].
#[inline]
pub fn hash4_b(b: u64) -> u64 {
    mix64(b.wrapping_add(0x632b_e59b_d9b4_e019))
}

/// See [`hash4_head`].
#[inline]
pub fn hash4_last(mid: u64, b: u64) -> u64 {
    mix64(mid ^ b)
}

/// A number in (0, 1) from (seed, a, b): ((top 52 bits) + 1/2)·2⁻⁵².
#[inline]
pub fn unit(seed: u64, a: u64, b: u64) -> f64 {
    ((hash4(seed, 0x756e_6974, a, b) >> 12) as f64 + 0.5) * (1.0 / (1u64 << 52) as f64)
}
