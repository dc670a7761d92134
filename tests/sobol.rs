//! Sobol' indices against analytic values: the Ishigami function (a = 7, b = 0.1) on the
//! campaign's own Saltelli design (`Method::Saltelli`, the sampler of `[sampling] method =
//! "saltelli"`) through the estimators that `sobol.json` comes from.

use edfj_mc::campaign::saltelli::{self, Block};
use edfj_mc::campaign::{Method, Sampler};
use edfj_mc::stats::sobol::{sobol_indices, Bootstrap, DesignOutputs, DEFAULT_REPLICATES};
use std::f64::consts::PI;

const A: f64 = 7.0;
const B: f64 = 0.1;

fn ishigami(x: &[f64]) -> f64 {
    x[0].sin() + A * x[1].sin().powi(2) + B * x[2].powi(4) * x[0].sin()
}

/// Analytic (S1, ST) of the Ishigami function with x ~ U(−π, π)³.
fn analytic() -> ([f64; 3], [f64; 3]) {
    let v1 = 0.5 * (1.0 + B * PI.powi(4) / 5.0).powi(2);
    let v2 = A * A / 8.0;
    let v13 = 8.0 * B * B * PI.powi(8) / 225.0;
    let v = v1 + v2 + v13;
    ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
}

#[test]
fn ishigami_indices_match_the_analytic_values() {
    let (s1, st) = analytic();
    // The figures, to the digits given.
    for (got, want) in s1
        .iter()
        .chain(&st)
        .zip([0.3139, 0.4424, 0.0, 0.5576, 0.4424, 0.2437])
    {
        assert!(
            (got - want).abs() < 5e-5,
            "analytic {got} vs the issue's {want}"
        );
    }
    let (n, d) = (1usize << 14, 3);
    let plants = n * saltelli::group(d);
    let sampler = Sampler::new(Method::Saltelli, 2024, plants, d).unwrap();
    let y: Vec<f64> = (0..plants)
        .map(|k| {
            let x: Vec<f64> = sampler
                .point(k)
                .iter()
                .map(|u| -PI + 2.0 * PI * u)
                .collect();
            ishigami(&x)
        })
        .collect();
    let block = |b: Block| -> Vec<f64> { (0..n).map(|j| y[saltelli::plant_of(j, b, d)]).collect() };
    let (a, b) = (block(Block::A), block(Block::B));
    let ab: Vec<Vec<f64>> = (0..d).map(|i| block(Block::AB(i))).collect();
    let boot = Bootstrap {
        replicates: DEFAULT_REPLICATES,
        seed: 7,
        confidence: 0.95,
    };
    let r = sobol_indices(
        &DesignOutputs {
            a: &a,
            b: &b,
            ab: &ab,
        },
        &boot,
    )
    .unwrap();
    for i in 0..d {
        let x = &r.indices[i];
        eprintln!(
            "x{}: S1 = {:.4} [{:.4}, {:.4}] (analytic {:.4}); ST = {:.4} [{:.4}, {:.4}] (analytic {:.4})",
            i + 1,
            x.s1,
            x.s1_interval[0],
            x.s1_interval[1],
            s1[i],
            x.st,
            x.st_interval[0],
            x.st_interval[1],
            st[i]
        );
        assert!(
            (x.s1 - s1[i]).abs() <= 0.02,
            "S1 of x{}: {} vs {}",
            i + 1,
            x.s1,
            s1[i]
        );
        assert!(
            (x.st - st[i]).abs() <= 0.02,
            "ST of x{}: {} vs {}",
            i + 1,
            x.st,
            st[i]
        );
        assert!(
            x.s1_interval[0] <= s1[i] && s1[i] <= x.s1_interval[1],
            "S1 of x{}: {:?} does not cover {}",
            i + 1,
            x.s1_interval,
            s1[i]
        );
        assert!(
            x.st_interval[0] <= st[i] && st[i] <= x.st_interval[1],
            "ST of x{}: {:?} does not cover {}",
            i + 1,
            x.st_interval,
            st[i]
        );
    }
    let sum: f64 = s1.iter().sum();
    assert!(
        r.sum_s1_interval[0] <= sum && sum <= r.sum_s1_interval[1],
        "Σ S1 {:?} does not cover {sum}",
        r.sum_s1_interval
    );
    assert_eq!(r.replicates_used, DEFAULT_REPLICATES);
}

/// Block A of a Saltelli design is the `sobol` campaign of the same seed, coordinate for
/// coordinate; B and AB_i take the promised columns; plant k does not depend on N.
#[test]
fn the_design_is_built_from_one_sobol_base() {
    let d = 4;
    let g = saltelli::group(d);
    let salt = Sampler::new(Method::Saltelli, 5, 64 * g, d).unwrap();
    let bigger = Sampler::new(Method::Saltelli, 5, 1024 * g, d).unwrap();
    let sobol = Sampler::new(Method::Sobol, 5, 64, d).unwrap();
    for j in 0..64 {
        let a = salt.point(saltelli::plant_of(j, Block::A, d));
        let b = salt.point(saltelli::plant_of(j, Block::B, d));
        assert_eq!(a, sobol.point(j), "A_{j} is sobol point {j}");
        assert!(
            a.iter().zip(&b).all(|(x, y)| x != y),
            "B_{j} differs from A_{j} in every column"
        );
        for i in 0..d {
            let k = saltelli::plant_of(j, Block::AB(i), d);
            let abi = salt.point(k);
            for c in 0..d {
                let want = if c == i { b[c] } else { a[c] };
                assert_eq!(abi[c], want, "AB_{i} row {j} column {c}");
            }
            assert_eq!(abi, bigger.point(k), "plant {k} depends on N");
        }
    }
    // 2d ≤ 128 Sobol dimensions.
    assert!(Sampler::new(Method::Saltelli, 0, 66, 64).is_ok());
    let e = Sampler::new(Method::Saltelli, 0, 67, 65).unwrap_err();
    assert!(e.contains("64"), "{e}");
}
