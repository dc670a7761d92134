//! Unit points u ∈ (0, 1)^d for plant k: `random`, `lhs` and `sobol` (campaign.md,
//! Determinism and shards). Every coordinate is a pure function of (method, seed, k, dim)
//! — and of the number of plants N for `lhs` only — so plant k is the same whatever the
//! backend, thread count or shard layout, and no state is carried from plant to plant.
//!
//! - `random`: a counter-based generator: coordinate (k, dim) is a 64-bit hash of
//!   (seed, k, dim) built from SplitMix64 finalisers. Plant k does not depend on N.
//! - `lhs`: Latin hypercube. Dimension `dim` uses a pseudo-random permutation π of the N
//!   strata keyed by (seed, dim): a 6-round Feistel network on the smallest even number of
//!   bits covering N, restricted to [0, N) by cycle walking. It is evaluated on demand, so
//!   memory is O(1) (nothing is stored per plant or per stratum) and a shard computes only
//!   its own plants. The point is (π(k) + jitter)/N with a jitter in (0, 1) hashed from
//!   (seed, k, dim). Depends on N by nature.
//! - `sobol`: Sobol points (Joe–Kuo `new-joe-kuo-6.21201` direction numbers, 128
//!   dimensions, 32 bits, natural order so that every power-of-two prefix is a net),
//!   Owen-scrambled per dimension by Burley's hash-based nested uniform scramble (JCGT
//!   2020) keyed by (seed, dim); the 32-bit value is extended to 52 bits with hashed low
//!   bits (uniform within its finest cell, which keeps every stratification). Plant k does
//!   not depend on N.
//!
//! - `saltelli`: the Saltelli design of [`super::saltelli`]: plant k is row j = ⌊k/(d+2)⌋
//!   of A, B or AB_i, whose coordinates are those of `sobol` point j of a 2d-dimensional
//!   sequence (A: the first d, B: the last d). Plant k does not depend on N.
//!
//! All coordinates are ((52-bit integer) + 1/2)·2⁻⁵², so never exactly 0 or 1.

use super::saltelli;
pub use crate::stats::hash::hash4;
use crate::stats::hash::{hash4_b, hash4_head, hash4_last, hash4_mid, mix64};
use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

/// Sampling method (`[sampling] method`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    /// Independent, counter-based pseudo-random points.
    Random,
    /// Latin hypercube (one point per stratum 1/N in every dimension).
    Lhs,
    /// Owen-scrambled Sobol points.
    Sobol,
    /// The Saltelli design (A, B, AB_i) over a 2d-dimensional scrambled Sobol base.
    Saltelli,
}

impl Method {
    /// The name used in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Random => "random",
            Method::Lhs => "lhs",
            Method::Sobol => "sobol",
            Method::Saltelli => "saltelli",
        }
    }

    /// Plant k does not depend on the number of plants, so a campaign of N plants is the
    /// first N of a larger one (`random`, `sobol`, `saltelli`; not `lhs`).
    pub fn prefix_stable(self) -> bool {
        !matches!(self, Method::Lhs)
    }
}

impl Method {
    /// The method names, for messages.
    pub const EXPECTED: &'static str = "\"random\", \"lhs\", \"sobol\" or \"saltelli\"";
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "random" => Ok(Method::Random),
            "lhs" => Ok(Method::Lhs),
            "sobol" => Ok(Method::Sobol),
            "saltelli" => Ok(Method::Saltelli),
            other => Err(format!(
                "unknown method `{other}` (expected {})",
                Method::EXPECTED
            )),
        }
    }
}

/// Dimensions the Sobol generator supports.
pub const SOBOL_MAX_DIMS: usize = 128;
/// Largest campaign the Sobol generator supports (32-bit indices).
pub const SOBOL_MAX_PLANTS: usize = 1 << 32;

const TAG_RANDOM: u64 = 1;
const TAG_LHS_PERM: u64 = 2;
const TAG_LHS_JITTER: u64 = 3;
const TAG_SOBOL_SCRAMBLE: u64 = 4;
const TAG_SOBOL_LOW_BITS: u64 = 5;
const FEISTEL_ROUNDS: usize = 6;

/// Maps the top 52 bits of `n` to the open interval: ((n >> 12) + 1/2)·2⁻⁵² ∈ [2⁻⁵³, 1 − 2⁻⁵³].
#[inline]
pub fn open01(n: u64) -> f64 {
    ((n >> 12) as f64 + 0.5) * (1.0 / (1u64 << 52) as f64)
}

/// A generator of unit points for one campaign.
#[derive(Clone, Debug)]
pub struct Sampler {
    method: Method,
    seed: u64,
    plants: usize,
    dims: usize,
    /// LHS: one permutation per dimension.
    perms: Vec<FeistelPerm>,
    /// Sobol: one 32-bit scramble seed per dimension.
    scramble: Vec<u32>,
    /// Sobol: per dimension, the XOR of the direction numbers of each byte of the point's
    /// index ([`SobolTable`]).
    tables: Vec<SobolTable>,
    /// Sobol: the low bits' hash of (seed, tag), and of each dimension ([`hash4_head`]).
    low_head: u64,
    low_dims: Vec<u64>,
}

/// The XORs of a dimension's direction numbers selected by each byte of a 32-bit index:
/// `t[b][x]` for the bits of `x` at byte `b`. Four lookups give the XOR over every set bit
/// of the index (the unscrambled point) exactly.
type SobolTable = [[u32; 256]; 4];

fn sobol_table(dim: usize) -> Box<SobolTable> {
    let v = &directions()[dim];
    let mut t = Box::new([[0u32; 256]; 4]);
    for (b, row) in t.iter_mut().enumerate() {
        for x in 1..256usize {
            row[x] = row[x & (x - 1)] ^ v[8 * b + x.trailing_zeros() as usize];
        }
    }
    t
}

impl Sampler {
    /// A sampler of `dims` coordinates for plants 0..`plants`; `Err` with a reason when the
    /// method cannot serve that many dimensions or plants.
    pub fn new(method: Method, seed: u64, plants: usize, dims: usize) -> Result<Self, String> {
        if plants == 0 {
            return Err("the number of plants must be positive".into());
        }
        let mut perms = Vec::new();
        let mut scramble = Vec::new();
        let mut tables = Vec::new();
        let mut low_dims = Vec::new();
        match method {
            Method::Random => {}
            Method::Lhs => {
                perms = (0..dims)
                    .map(|d| FeistelPerm::new(plants as u64, seed, d as u64))
                    .collect();
            }
            Method::Sobol | Method::Saltelli => {
                let (base_dims, points) = if method == Method::Sobol {
                    (dims, plants)
                } else {
                    (2 * dims, plants.div_ceil(saltelli::group(dims)))
                };
                if base_dims > SOBOL_MAX_DIMS {
                    return Err(format!(
                        "{method} supports at most {} dimensions, and [uncertainty] draws {dims}: use \"random\" or \"lhs\", or share draws (shared = true)",
                        if method == Method::Sobol { SOBOL_MAX_DIMS } else { SOBOL_MAX_DIMS / 2 }
                    ));
                }
                if points > SOBOL_MAX_PLANTS {
                    return Err(format!(
                        "{method} supports at most 2^32 Sobol points (got {points})"
                    ));
                }
                scramble = (0..base_dims)
                    .map(|d| (hash4(seed, TAG_SOBOL_SCRAMBLE, d as u64, 0) >> 32) as u32)
                    .collect();
                tables = (0..base_dims).map(|d| *sobol_table(d)).collect();
                low_dims = (0..base_dims).map(|d| hash4_b(d as u64)).collect();
            }
        }
        Ok(Self {
            method,
            seed,
            plants,
            dims,
            perms,
            scramble,
            tables,
            low_head: hash4_head(seed, TAG_SOBOL_LOW_BITS),
            low_dims,
        })
    }

    /// Number of coordinates per point.
    pub fn dims(&self) -> usize {
        self.dims
    }

    /// Coordinate `dim` of plant `k`'s point, in (0, 1).
    ///
    /// # Panics
    /// If `k ≥ plants` or `dim ≥ dims` (a caller bug: plants outside the campaign have no
    /// `lhs` stratum, and the other methods are held to the same contract).
    pub fn coord(&self, k: usize, dim: usize) -> f64 {
        assert!(
            k < self.plants,
            "plant {k} outside the campaign of {} plants",
            self.plants
        );
        assert!(dim < self.dims, "dimension {dim} of {}", self.dims);
        let (k64, d64) = (k as u64, dim as u64);
        match self.method {
            Method::Random => open01(hash4(self.seed, TAG_RANDOM, k64, d64)),
            Method::Lhs => {
                let n = self.plants as f64;
                let s = self.perms[dim].apply(k64) as f64;
                let j = open01(hash4(self.seed, TAG_LHS_JITTER, k64, d64));
                let hi = (s + 1.0) / n;
                let u = (s + j) / n;
                // Rounding must not carry the point into the next stratum (or onto 1).
                if u >= hi {
                    hi.next_down()
                } else {
                    u
                }
            }
            Method::Sobol => self.sobol_coord(k, dim),
            Method::Saltelli => {
                let (j, block) = saltelli::locate(k, self.dims);
                self.sobol_coord(j, saltelli::source_dim(block, dim, self.dims))
            }
        }
    }

    /// Coordinate `dim` of scrambled Sobol point `k`.
    fn sobol_coord(&self, k: usize, dim: usize) -> f64 {
        self.sobol_coord_mid(k, hash4_mid(self.low_head, k as u64), dim)
    }

    /// [`sobol_coord`](Self::sobol_coord) given `mid`, the part of the low bits' hash
    /// that depends on `k` only: the same bits as the XOR of the direction numbers of the
    /// set bits of `k`, its scramble and
    /// `hash4(seed, TAG_SOBOL_LOW_BITS, k, dim)`.
    #[inline]
    fn sobol_coord_mid(&self, k: usize, mid: u64, dim: usize) -> f64 {
        let t = &self.tables[dim];
        let k32 = k as u32;
        let x = t[0][(k32 & 0xff) as usize]
            ^ t[1][(k32 >> 8 & 0xff) as usize]
            ^ t[2][(k32 >> 16 & 0xff) as usize]
            ^ t[3][(k32 >> 24) as usize];
        let y = nested_uniform_scramble(x, self.scramble[dim]);
        let low = hash4_last(mid, self.low_dims[dim]) >> 32;
        open01(((y as u64) << 32) | low)
    }

    /// Plant `k`'s point (the coordinates of [`coord`](Self::coord); a Sobol point's
    /// index hashed once for all of them).
    pub fn point(&self, k: usize) -> Vec<f64> {
        match self.method {
            Method::Sobol => {
                assert!(
                    k < self.plants,
                    "plant {k} outside the campaign of {} plants",
                    self.plants
                );
                let mid = hash4_mid(self.low_head, k as u64);
                (0..self.dims)
                    .map(|d| self.sobol_coord_mid(k, mid, d))
                    .collect()
            }
            _ => (0..self.dims).map(|d| self.coord(k, d)).collect(),
        }
    }
}

/// A keyed pseudo-random permutation of [0, n): a balanced Feistel network on 2h bits
/// (4^h ≥ n), restricted to [0, n) by cycle walking (at most 4n/n = 4 steps expected).
#[derive(Clone, Debug)]
struct FeistelPerm {
    n: u64,
    half_bits: u32,
    keys: [u64; FEISTEL_ROUNDS],
}

impl FeistelPerm {
    fn new(n: u64, seed: u64, dim: u64) -> Self {
        let mut half_bits = 1;
        while half_bits < 32 && (1u64 << (2 * half_bits)) < n {
            half_bits += 1;
        }
        let mut keys = [0; FEISTEL_ROUNDS];
        for (r, k) in keys.iter_mut().enumerate() {
            *k = hash4(seed, TAG_LHS_PERM, dim, r as u64);
        }
        Self { n, half_bits, keys }
    }

    #[inline]
    fn round_trip(&self, x: u64) -> u64 {
        let mask = (1u64 << self.half_bits) - 1;
        let (mut l, mut r) = (x >> self.half_bits, x & mask);
        for key in &self.keys {
            let f = mix64(r ^ key) & mask;
            (l, r) = (r, l ^ f);
        }
        (l << self.half_bits) | r
    }

    fn apply(&self, x: u64) -> u64 {
        debug_assert!(x < self.n);
        let mut y = self.round_trip(x);
        while y >= self.n {
            y = self.round_trip(y);
        }
        y
    }
}

/// Burley's nested uniform scramble: a Laine–Karras permutation on the reversed bits, so
/// that each output bit depends only on the more significant input bits (an Owen scramble
/// in base 2).
#[inline]
fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    let mut v = x.reverse_bits();
    v = v.wrapping_add(seed);
    v ^= v.wrapping_mul(0x6c50_b47c);
    v ^= v.wrapping_mul(0xb82f_1e52);
    v ^= v.wrapping_mul(0xc7af_e638);
    v ^= v.wrapping_mul(0x8d22_f6e6);
    v.reverse_bits()
}

/// Unscrambled Sobol point k in dimension `dim` (natural order), as a 32-bit fraction
/// (what the [`SobolTable`]s give; the tests' reference).
#[cfg(test)]
fn sobol_u32(k: u32, dim: usize) -> u32 {
    let v = &directions()[dim];
    let mut x = 0u32;
    let mut i = k;
    let mut j = 0;
    while i != 0 {
        if i & 1 == 1 {
            x ^= v[j];
        }
        i >>= 1;
        j += 1;
    }
    x
}

/// Joe & Kuo (2008) `new-joe-kuo-6.21201`, dimensions 2 to 128, one row each as
/// `s a m_1 … m_s` (degree of the primitive polynomial, its inner coefficients as bits,
/// the initial direction numbers). Dimension 1 is van der Corput.
const JOE_KUO: &str = "1 0 1|2 1 1 3|3 1 1 3 1|3 2 1 1 1|4 1 1 1 3 3|4 4 1 3 5 13|5 2 1 1 5 5 17|\
5 4 1 1 5 5 5|5 7 1 1 7 11 19|5 11 1 1 5 1 1|5 13 1 1 1 3 11|5 14 1 3 5 5 31|6 1 1 3 3 9 7 49|\
6 13 1 1 1 15 21 21|6 16 1 3 1 13 27 49|6 19 1 1 1 15 7 5|6 22 1 3 1 15 13 25|6 25 1 1 5 5 19 61|\
7 1 1 3 7 11 23 15 103|7 4 1 3 7 13 13 15 69|7 7 1 1 3 13 7 35 63|7 8 1 3 5 9 1 25 53|\
7 14 1 3 1 13 9 35 107|7 19 1 3 1 5 27 61 31|7 21 1 1 5 11 19 41 61|7 28 1 3 5 3 3 13 69|\
7 31 1 1 7 13 1 19 1|7 32 1 3 7 5 13 19 59|7 37 1 1 3 9 25 29 41|7 41 1 3 5 13 23 1 55|\
7 42 1 3 7 3 13 59 17|7 50 1 3 1 3 5 53 69|7 55 1 1 5 5 23 33 13|7 56 1 1 7 7 1 61 123|\
7 59 1 1 7 9 13 61 49|7 62 1 3 3 5 3 55 33|8 14 1 3 1 15 31 13 49 245|8 21 1 3 5 15 31 59 63 97|\
8 22 1 3 1 11 11 11 77 249|8 38 1 3 1 11 27 43 71 9|8 47 1 1 7 15 21 11 81 45|\
8 49 1 3 7 3 25 31 65 79|8 50 1 3 1 1 19 11 3 205|8 52 1 1 5 9 19 21 29 157|\
8 56 1 3 7 11 1 33 89 185|8 67 1 3 3 3 15 9 79 71|8 70 1 3 7 11 15 39 119 27|\
8 84 1 1 3 1 11 31 97 225|8 97 1 1 1 3 23 43 57 177|8 103 1 3 7 7 17 17 37 71|\
8 115 1 3 1 5 27 63 123 213|8 122 1 1 3 5 11 43 53 133|9 8 1 3 5 5 29 17 47 173 479|\
9 13 1 3 3 11 3 1 109 9 69|9 16 1 1 1 5 17 39 23 5 343|9 22 1 3 1 5 25 15 31 103 499|\
9 25 1 1 1 11 11 17 63 105 183|9 44 1 1 5 11 9 29 97 231 363|9 47 1 1 5 15 19 45 41 7 383|\
9 52 1 3 7 7 31 19 83 137 221|9 55 1 1 1 3 23 15 111 223 83|9 59 1 1 5 13 31 15 55 25 161|\
9 62 1 1 3 13 25 47 39 87 257|9 67 1 1 1 11 21 53 125 249 293|9 74 1 1 7 11 11 7 57 79 323|\
9 81 1 1 5 5 17 13 81 3 131|9 82 1 1 7 13 23 7 65 251 475|9 87 1 3 5 1 9 43 3 149 11|\
9 91 1 1 3 13 31 13 13 255 487|9 94 1 3 3 1 5 63 89 91 127|9 103 1 1 3 3 1 19 123 127 237|\
9 104 1 1 5 7 23 31 37 243 289|9 109 1 1 5 11 17 53 117 183 491|9 122 1 1 1 5 1 13 13 209 345|\
9 124 1 1 3 15 1 57 115 7 33|9 137 1 3 1 11 7 43 81 207 175|9 138 1 3 1 1 15 27 63 255 49|\
9 143 1 3 5 3 27 61 105 171 305|9 145 1 1 5 3 1 3 57 249 149|9 152 1 1 3 5 5 57 15 13 159|\
9 157 1 1 1 11 7 11 105 141 225|9 167 1 3 3 5 27 59 121 101 271|9 173 1 3 5 9 11 49 51 59 115|\
9 176 1 1 7 1 23 45 125 71 419|9 181 1 1 3 5 23 5 105 109 75|9 182 1 1 7 15 7 11 67 121 453|\
9 185 1 3 7 3 9 13 31 27 449|9 191 1 3 1 15 19 39 39 89 15|9 194 1 1 1 1 1 33 73 145 379|\
9 199 1 3 1 15 15 43 29 13 483|9 218 1 1 7 3 19 27 85 131 431|9 220 1 3 3 3 5 35 23 195 349|\
9 227 1 3 3 7 9 27 39 59 297|9 229 1 1 3 9 11 17 13 241 157|9 230 1 3 7 15 25 57 33 189 213|\
9 234 1 1 7 1 9 55 73 83 217|9 236 1 3 3 13 19 27 23 113 249|9 241 1 3 5 3 23 43 3 253 479|\
9 244 1 1 5 5 11 5 45 117 217|9 253 1 3 3 7 29 37 33 123 147|\
10 4 1 3 1 15 5 5 37 227 223 459|10 13 1 1 7 5 5 39 63 255 135 487|\
10 19 1 3 1 7 9 7 87 249 217 599|10 22 1 1 3 13 9 47 7 225 363 247|\
10 50 1 3 7 13 19 13 9 67 9 737|10 55 1 3 5 5 19 59 7 41 319 677|\
10 64 1 1 5 3 31 63 15 43 207 789|10 69 1 1 7 9 13 39 3 47 497 169|\
10 98 1 3 1 7 21 17 97 19 415 905|10 107 1 3 7 1 3 31 71 111 165 127|\
10 115 1 1 5 11 1 61 83 119 203 847|10 121 1 3 3 13 9 61 19 97 47 35|\
10 127 1 1 7 7 15 29 63 95 417 469|10 134 1 3 1 9 25 9 71 57 213 385|\
10 140 1 3 5 13 31 47 101 57 39 341|10 145 1 1 3 3 31 57 125 173 365 551|\
10 152 1 3 7 1 13 57 67 157 451 707|10 158 1 1 1 7 21 13 105 89 429 965|\
10 161 1 1 5 9 17 51 45 119 157 141|10 171 1 3 7 7 13 45 91 9 129 741|\
10 181 1 3 7 1 23 57 67 141 151 571|10 194 1 1 3 11 17 47 93 107 375 157|\
10 199 1 3 3 5 11 21 43 51 169 915|10 203 1 1 5 3 15 55 101 67 455 625|\
10 208 1 3 5 9 1 23 29 47 345 595|10 227 1 3 7 7 5 49 29 155 323 589|\
10 242 1 3 3 7 5 41 127 61 261 717";

/// The 32 direction numbers of every dimension, built once.
fn directions() -> &'static [[u32; 32]] {
    static DIRS: OnceLock<Vec<[u32; 32]>> = OnceLock::new();
    DIRS.get_or_init(|| {
        let mut all = Vec::with_capacity(SOBOL_MAX_DIMS);
        let mut first = [0u32; 32];
        for (j, v) in first.iter_mut().enumerate() {
            *v = 1 << (31 - j);
        }
        all.push(first);
        for row in JOE_KUO.split('|') {
            let nums: Vec<u32> = row
                .split_whitespace()
                .map(|t| t.parse().expect("direction table"))
                .collect();
            let (s, a, m) = (nums[0] as usize, nums[1], &nums[2..]);
            assert_eq!(m.len(), s, "direction row `{row}`");
            let mut v = [0u32; 32];
            for j in 0..32 {
                v[j] = if j < s {
                    m[j] << (31 - j)
                } else {
                    let mut x = v[j - s] ^ (v[j - s] >> s);
                    for k in 1..s {
                        if (a >> (s - 1 - k)) & 1 == 1 {
                            x ^= v[j - k];
                        }
                    }
                    x
                };
            }
            all.push(v);
        }
        assert_eq!(all.len(), SOBOL_MAX_DIMS);
        all
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table lookups and the hash in parts give the bits of the direct definitions:
    /// the XOR over the set bits of k and `hash4(seed, TAG_SOBOL_LOW_BITS, k, dim)`.
    #[test]
    fn sobol_tables_and_split_hash_are_the_direct_formulas() {
        let s = Sampler::new(Method::Sobol, 7, 1 << 31, 40).unwrap();
        let mut x = 0x1234_5678_9abc_def1_u64;
        for i in 0..20_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let k = if i < 300 {
                i as usize
            } else {
                (x % (1 << 31)) as usize
            };
            let p = s.point(k);
            for d in 0..40 {
                let y = nested_uniform_scramble(sobol_u32(k as u32, d), s.scramble[d]);
                let low = hash4(7, TAG_SOBOL_LOW_BITS, k as u64, d as u64) >> 32;
                let want = open01(((y as u64) << 32) | low);
                assert_eq!(p[d].to_bits(), want.to_bits(), "plant {k}, dim {d}");
                assert_eq!(
                    s.coord(k, d).to_bits(),
                    want.to_bits(),
                    "plant {k}, dim {d}"
                );
            }
        }
    }

    #[test]
    fn direction_numbers_are_well_formed() {
        for row in JOE_KUO.split('|') {
            let nums: Vec<u32> = row.split_whitespace().map(|t| t.parse().unwrap()).collect();
            let (s, a) = (nums[0], nums[1]);
            assert!(a < (1 << (s - 1)).max(1), "row `{row}`: a = {a} too wide");
            for (i, &m) in nums[2..].iter().enumerate() {
                assert!(m % 2 == 1 && m < (2 << i), "row `{row}`: m_{} = {m}", i + 1);
            }
        }
        assert_eq!(directions().len(), SOBOL_MAX_DIMS);
    }

    #[test]
    fn unscrambled_sobol_starts_like_the_reference() {
        // The first points of Joe–Kuo's generator in 3 dimensions.
        let want = [
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.75, 0.25, 0.25],
            [0.25, 0.75, 0.75],
            [0.375, 0.375, 0.625],
            [0.875, 0.875, 0.125],
            [0.625, 0.125, 0.875],
            [0.125, 0.625, 0.375],
        ];
        // The reference is in Gray-code order; natural order visits the same sets of 2^m.
        for m in 0..=3 {
            let n = 1usize << m;
            let mut got: Vec<[u64; 3]> = (0..n)
                .map(|k| {
                    [0, 1, 2].map(|d| (sobol_u32(k as u32, d) as f64 / 2f64.powi(32) * 8.0) as u64)
                })
                .collect();
            let mut exp: Vec<[u64; 3]> = want[..n]
                .iter()
                .map(|p| p.map(|x| (x * 8.0) as u64))
                .collect();
            got.sort();
            exp.sort();
            assert_eq!(got, exp, "first {n} points");
        }
    }

    #[test]
    fn feistel_is_a_permutation() {
        for n in [1u64, 2, 3, 5, 16, 17, 1000, 4097] {
            let p = FeistelPerm::new(n, 42, 3);
            let mut seen = vec![false; n as usize];
            for x in 0..n {
                let y = p.apply(x);
                assert!(y < n && !seen[y as usize], "n = {n}: {x} -> {y} repeated");
                seen[y as usize] = true;
            }
        }
    }

    #[test]
    fn scramble_is_a_bijection_on_prefixes() {
        // Top j bits of the output depend only on the top j bits of the input.
        let seed = 0x1234_5678;
        for x in [0u32, 1, 0x8000_0000, 0xdead_beef, 0xffff_ffff] {
            for j in 1..32 {
                let mask = !((1u32 << (32 - j)) - 1);
                let a = nested_uniform_scramble(x, seed) & mask;
                let b = nested_uniform_scramble((x & mask) | (!mask & 0x5555_5555), seed) & mask;
                assert_eq!(a, b, "x = {x:#x}, j = {j}");
            }
        }
    }

    #[test]
    fn open01_never_reaches_the_ends() {
        assert!(open01(0) > 0.0);
        assert!(open01(u64::MAX) < 1.0);
    }
}
