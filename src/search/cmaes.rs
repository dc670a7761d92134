//! CMA-ES, the (μ/μ_w, λ) covariance matrix adaptation evolution strategy of Hansen's
//! tutorial (*The CMA Evolution Strategy: A Tutorial*, arXiv:1604.00772, 2016: the default
//! parameters of its Table 1 with positive weights only), on the unit cube [0, 1]^n of the
//! search box. Coordinates are dimensionless fractions of the box.
//!
//! - **ask**: λ points x = m + σ·B·D·z with z ~ N(0, I) from a counter-based [`Rng`], each
//!   *clipped* into the cube, so a point on a face or in a corner is evaluated exactly (worst
//!   cases of monotone objectives sit there).
//! - **tell**: the steps are taken from the clipped points, y = (x − m)/σ (the repaired
//!   points are what was evaluated, so the new mean, a weighted mean of them, stays in the
//!   cube); then the evolution paths, the rank-one and rank-μ updates of C and cumulative
//!   step-size adaptation. σ is capped at 1 (one box width).
//! - **stop**: the reasons of the tutorial's appendix B that apply here: `tolx` (σ·max √C_ii
//!   below 1e-7), `condition` (cond C above 1e14), `flat` (the best values of the last
//!   10 + ⌈30n/λ⌉ generations and the current values span less than 1e-12 relative) and
//!   `stagnation` (no improvement of the run's best over that many generations).
//!
//! It minimises. The eigendecomposition of C (cyclic Jacobi, [`jacobi_eigen`]) is redone
//! every generation; n is the number of uncertain scalars (tens), so that costs nothing next
//! to one simulated plant. Everything is sequential f64 arithmetic: the same seed gives the
//! same points on every machine and thread count.

use super::rng::Rng;

/// The default population for n dimensions: 4 + ⌊3 ln n⌋.
pub fn default_population(n: usize) -> usize {
    4 + (3.0 * (n.max(1) as f64).ln()).floor() as usize
}

/// One CMA-ES run.
#[derive(Clone, Debug)]
pub struct CmaEs {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    chi_n: f64,
    mean: Vec<f64>,
    sigma: f64,
    /// Covariance, row-major n×n.
    cov: Vec<f64>,
    /// Eigenvectors of C (columns), row-major n×n.
    b: Vec<f64>,
    /// Square roots of the eigenvalues of C.
    d: Vec<f64>,
    p_sigma: Vec<f64>,
    p_c: Vec<f64>,
    generation: usize,
    /// Best value of each generation.
    best_history: Vec<f64>,
    /// Values of the last generation.
    last: Vec<f64>,
    rng: Rng,
}

impl CmaEs {
    /// A run from `mean` (in the cube) with step size `sigma` and population `lambda` (≥ 2).
    pub fn new(mean: Vec<f64>, sigma: f64, lambda: usize, rng: Rng) -> CmaEs {
        let n = mean.len();
        let lambda = lambda.max(2);
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu =
            (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let mut eye = vec![0.0; n * n];
        for i in 0..n {
            eye[i * n + i] = 1.0;
        }
        CmaEs {
            n,
            lambda,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
            mean,
            sigma: sigma.min(1.0),
            cov: eye.clone(),
            b: eye,
            d: vec![1.0; n],
            p_sigma: vec![0.0; n],
            p_c: vec![0.0; n],
            generation: 0,
            best_history: Vec::new(),
            last: Vec::new(),
            rng,
        }
    }

    /// The population λ.
    pub fn lambda(&self) -> usize {
        self.lambda
    }

    /// The current step size σ (box widths).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The current mean.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The largest standard deviation of a coordinate, σ·max √C_ii (box widths).
    pub fn max_sd(&self) -> f64 {
        let n = self.n;
        self.sigma
            * (0..n)
                .map(|i| self.cov[i * n + i])
                .fold(0.0, f64::max)
                .sqrt()
    }

    /// λ new points, clipped into the unit cube.
    pub fn ask(&mut self) -> Vec<Vec<f64>> {
        let n = self.n;
        (0..self.lambda)
            .map(|_| {
                let z = self.rng.normals(n);
                (0..n)
                    .map(|i| {
                        let y: f64 = (0..n).map(|j| self.b[i * n + j] * self.d[j] * z[j]).sum();
                        (self.mean[i] + self.sigma * y).clamp(0.0, 1.0)
                    })
                    .collect()
            })
            .collect()
    }

    /// Updates the distribution from the points of [`ask`](Self::ask) and their values
    /// (lower is better; ties keep the order asked).
    pub fn tell(&mut self, points: &[Vec<f64>], values: &[f64]) {
        assert_eq!(points.len(), self.lambda, "one value per point asked");
        assert_eq!(values.len(), self.lambda, "one value per point asked");
        let n = self.n;
        let mut order: Vec<usize> = (0..self.lambda).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let steps: Vec<Vec<f64>> = order[..self.weights.len()]
            .iter()
            .map(|&k| {
                (0..n)
                    .map(|i| (points[k][i] - self.mean[i]) / self.sigma)
                    .collect()
            })
            .collect();
        let mut yw = vec![0.0; n];
        for (w, y) in self.weights.iter().zip(&steps) {
            for i in 0..n {
                yw[i] += w * y[i];
            }
        }
        for i in 0..n {
            self.mean[i] = (self.mean[i] + self.sigma * yw[i]).clamp(0.0, 1.0);
        }
        // C^{-1/2}·yw = B·D⁻¹·Bᵀ·yw.
        let bt_yw: Vec<f64> = (0..n)
            .map(|j| (0..n).map(|i| self.b[i * n + j] * yw[i]).sum::<f64>() / self.d[j])
            .collect();
        let cs = self.c_sigma;
        let k_sigma = (cs * (2.0 - cs) * self.mu_eff).sqrt();
        for i in 0..n {
            let c_inv_yw: f64 = (0..n).map(|j| self.b[i * n + j] * bt_yw[j]).sum();
            self.p_sigma[i] = (1.0 - cs) * self.p_sigma[i] + k_sigma * c_inv_yw;
        }
        let ps_norm = norm(&self.p_sigma);
        let g = (self.generation + 1) as f64;
        let h_sigma = ps_norm / (1.0 - (1.0 - cs).powf(2.0 * g)).sqrt()
            < (1.4 + 2.0 / (n as f64 + 1.0)) * self.chi_n;
        let cc = self.c_c;
        let k_c = if h_sigma {
            (cc * (2.0 - cc) * self.mu_eff).sqrt()
        } else {
            0.0
        };
        for i in 0..n {
            self.p_c[i] = (1.0 - cc) * self.p_c[i] + k_c * yw[i];
        }
        self.update_covariance(&steps, h_sigma);
        self.sigma *= ((cs / self.d_sigma) * (ps_norm / self.chi_n - 1.0)).exp();
        self.sigma = self.sigma.min(1.0);
        self.generation += 1;
        let best = order.first().map_or(f64::INFINITY, |&k| values[k]);
        self.best_history.push(best);
        self.last = values.to_vec();
    }

    /// Rank-one and rank-μ update of C, then its eigendecomposition.
    fn update_covariance(&mut self, steps: &[Vec<f64>], h_sigma: bool) {
        let n = self.n;
        let cc = self.c_c;
        let delta = if h_sigma { 0.0 } else { cc * (2.0 - cc) };
        let (c1, cmu) = (self.c_1, self.c_mu);
        for i in 0..n {
            for j in 0..=i {
                let rank_mu: f64 = self
                    .weights
                    .iter()
                    .zip(steps)
                    .map(|(w, y)| w * y[i] * y[j])
                    .sum();
                let old = self.cov[i * n + j];
                let v = (1.0 - c1 - cmu) * old
                    + c1 * (self.p_c[i] * self.p_c[j] + delta * old)
                    + cmu * rank_mu;
                self.cov[i * n + j] = v;
                self.cov[j * n + i] = v;
            }
        }
        let (values, vectors) = jacobi_eigen(&self.cov, n);
        self.b = vectors;
        self.d = values.iter().map(|v| v.max(1e-300).sqrt()).collect();
    }

    /// Why this run should end, if it should.
    pub fn stop(&self) -> Option<&'static str> {
        if self.max_sd() < 1e-7 {
            return Some("tolx");
        }
        let (dmin, dmax) = self.d.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
        if (dmax / dmin).powi(2) > 1e14 {
            return Some("condition");
        }
        let window = 10 + (30 * self.n).div_ceil(self.lambda);
        let g = self.best_history.len();
        if g <= window {
            return None;
        }
        let recent = &self.best_history[g - window..];
        let all = recent.iter().chain(&self.last);
        if all.clone().all(|v| v.is_finite()) {
            let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
            if hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(1e-300) {
                return Some("flat");
            }
        }
        let before = self.best_history[..g - window]
            .iter()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        let since = recent.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        if since >= before {
            return Some("stagnation");
        }
        None
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Eigenvalues and eigenvectors (the columns of a row-major n×n matrix) of the symmetric
/// row-major n×n matrix `a`, by cyclic Jacobi rotations (Numerical Recipes' `jacobi`), until
/// the off-diagonal part is below 1e-15 of the whole or after 60 sweeps.
pub fn jacobi_eigen(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut a = a.to_vec();
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    let total: f64 = a.iter().map(|x| x * x).sum::<f64>().max(1e-300);
    for _ in 0..60 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j].powi(2))
            .sum();
        if off <= 1e-30 * total {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                rotate(&mut a, &mut v, n, p, q);
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

/// One Jacobi rotation zeroing a[p][q].
fn rotate(a: &mut [f64], v: &mut [f64], n: usize, p: usize, q: usize) {
    let apq = a[p * n + q];
    if apq == 0.0 {
        return;
    }
    let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
    let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
    let c = 1.0 / (t * t + 1.0).sqrt();
    let s = t * c;
    a[p * n + p] -= t * apq;
    a[q * n + q] += t * apq;
    a[p * n + q] = 0.0;
    a[q * n + p] = 0.0;
    for r in 0..n {
        if r != p && r != q {
            let (arp, arq) = (a[r * n + p], a[r * n + q]);
            a[r * n + p] = c * arp - s * arq;
            a[p * n + r] = a[r * n + p];
            a[r * n + q] = s * arp + c * arq;
            a[q * n + r] = a[r * n + q];
        }
    }
    for r in 0..n {
        let (vrp, vrq) = (v[r * n + p], v[r * n + q]);
        v[r * n + p] = c * vrp - s * vrq;
        v[r * n + q] = s * vrp + c * vrq;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_diagonalises_a_symmetric_matrix() {
        let n = 6;
        let mut rng = Rng::new(3, 0);
        let r: Vec<f64> = rng.normals(n * n);
        // A = R Rᵀ + I: symmetric positive definite.
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| r[i * n + k] * r[j * n + k]).sum::<f64>()
                    + if i == j { 1.0 } else { 0.0 };
            }
        }
        let (vals, vecs) = jacobi_eigen(&a, n);
        for k in 0..n {
            for i in 0..n {
                let av: f64 = (0..n).map(|j| a[i * n + j] * vecs[j * n + k]).sum();
                let lv = vals[k] * vecs[i * n + k];
                assert!(
                    (av - lv).abs() < 1e-10 * vals[k].abs().max(1.0),
                    "eigenpair {k}, row {i}: A v = {av}, λ v = {lv}"
                );
            }
        }
    }

    /// Runs CMA-ES on `f` from the cube's centre and returns the best value found.
    fn minimise(f: impl Fn(&[f64]) -> f64, n: usize, generations: usize) -> f64 {
        let mut es = CmaEs::new(vec![0.5; n], 0.3, default_population(n), Rng::new(1, 0));
        let mut best = f64::INFINITY;
        for _ in 0..generations {
            let pts = es.ask();
            let vals: Vec<f64> = pts.iter().map(|x| f(x)).collect();
            best = vals.iter().copied().fold(best, f64::min);
            es.tell(&pts, &vals);
        }
        best
    }

    #[test]
    fn finds_an_interior_minimum_and_a_corner() {
        // A rotated, badly scaled ellipsoid centred at 0.3 in 8 dimensions.
        let n = 8;
        let ellipsoid = |x: &[f64]| -> f64 {
            (0..n)
                .map(|i| {
                    let s: f64 = x[..=i].iter().map(|v| v - 0.3).sum();
                    10f64.powf(3.0 * i as f64 / (n - 1) as f64) * s * s
                })
                .sum()
        };
        let best = minimise(ellipsoid, n, 400);
        assert!(best < 1e-8, "ellipsoid minimum 0, found {best}");
        // A linear objective: its minimum is the corner x = 1. Clipped samples around a mean
        // on the corner reach it in every coordinate only with probability 2⁻ⁿ, so the best
        // sample approaches it as σ shrinks (the local phase of the search then lands on it).
        let linear = |x: &[f64]| -> f64 { -x.iter().sum::<f64>() };
        let best = minimise(linear, 20, 150);
        assert!(best <= -20.0 + 1e-3, "corner value −20, found {best}");
    }
}
