//! The search's random numbers: counter-based, so that every draw is a pure function of
//! (seed, stream, counter) and the search is reproducible bit for bit whatever the backend
//! or thread count. Uniforms are the campaign sampler's 64-bit hash
//! ([`crate::campaign::sampling::hash4`]) mapped into (0, 1); normals go through the tool's
//! one inverse normal CDF ([`crate::stats::normal::norm_quantile`]).

use crate::campaign::sampling::{hash4, open01};
use crate::stats::normal::norm_quantile;

/// Tags that keep the search's streams apart from the campaign sampler's (which uses 1–5).
const TAG_SEARCH: u64 = 0x5ea4_c400;

/// A stream of uniform and standard normal numbers.
#[derive(Clone, Debug)]
pub struct Rng {
    seed: u64,
    stream: u64,
    counter: u64,
}

impl Rng {
    /// Stream `stream` of seed `seed` (different streams are independent).
    pub fn new(seed: u64, stream: u64) -> Rng {
        Rng {
            seed,
            stream,
            counter: 0,
        }
    }

    /// A uniform number in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        let u = open01(hash4(self.seed, TAG_SEARCH, self.stream, self.counter));
        self.counter += 1;
        u
    }

    /// A standard normal number.
    pub fn normal(&mut self) -> f64 {
        norm_quantile(self.uniform())
    }

    /// `n` standard normal numbers.
    pub fn normals(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.normal()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_normal() {
        let a: Vec<f64> = Rng::new(7, 1).normals(20_000);
        let b: Vec<f64> = Rng::new(7, 1).normals(20_000);
        assert_eq!(a, b, "same seed and stream, same numbers");
        let c = Rng::new(7, 2).normal();
        assert_ne!(a[0], c, "streams differ");
        let n = a.len() as f64;
        let mean = a.iter().sum::<f64>() / n;
        let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.03, "mean {mean} of 20000 normals");
        assert!((var - 1.0).abs() < 0.04, "variance {var} of 20000 normals");
    }
}
