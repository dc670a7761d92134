//! Where f32 arithmetic meets subnormal numbers in the closed loop: the groundwork for f32
//! SIMD lanes, where one subnormal lane costs a microcode assist for the whole vector and
//! flush-to-zero modes are not available to Rust code (docs/performance.md).
//!
//! `cargo run --release --example subnormal_probe [lanes] [STEPS...]` runs the paper
//! scenario in f32 through a wrapper type that counts, per source location of the operation (the line in
//! the model that wrote `a * b`, `x.exp()`, …), the results that are subnormal and the
//! operations with a subnormal operand; for each horizon (default 100, 1000 and 10 000 steps)
//! it prints the total and the sites, most frequent first. The values are exactly those of
//! `f32` (the wrapper only looks at them), so the run is the CPU f32 path's own; with
//! `lanes` they are those of `LaneF32`, the f32 lanes' arithmetic (their exp, sin and cos).

use edfj_mc::real::scalar::LaneF32;
use edfj_mc::real::{kernels, Real, Scalar};
use edfj_mc::scenario::{load_str, PAPER_TOML};
use std::cell::RefCell;
use std::collections::HashMap;
use std::panic::Location;

/// Counts of one site: (subnormal results, operations with a subnormal operand, operations).
type Counts = (u64, u64, u64);

thread_local! {
    static SITES: RefCell<HashMap<(&'static Location<'static>, &'static str), Counts>> =
        RefCell::new(HashMap::new());
}

fn sub(x: f32) -> bool {
    x.is_subnormal()
}

/// Records one operation `op` at `at` with operands `args` and result `r`.
fn record(at: &'static Location<'static>, op: &'static str, args: &[f32], r: f32) {
    SITES.with(|s| {
        let mut s = s.borrow_mut();
        let e = s.entry((at, op)).or_insert((0, 0, 0));
        e.0 += sub(r) as u64;
        e.1 += args.iter().any(|&a| sub(a)) as u64;
        e.2 += 1;
    });
}

/// An f32 that records where its operations produce or consume subnormal numbers, computing
/// as `LaneF32` (the f32 lanes: fused `madd`, the regrouped adaptation laws, their exp, sin
/// and cos) when `L`, else as `f32`.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Default)]
struct P<const L: bool>(f32);

macro_rules! binop {
    ($tr:ident, $f:ident, $tra:ident, $fa:ident, $op:tt, $name:literal) => {
        impl<const L: bool> std::ops::$tr for P<L> {
            type Output = P<L>;
            #[track_caller]
            fn $f(self, b: P<L>) -> P<L> {
                let r = self.0 $op b.0;
                record(Location::caller(), $name, &[self.0, b.0], r);
                P(r)
            }
        }
        impl<const L: bool> std::ops::$tra for P<L> {
            #[track_caller]
            fn $fa(&mut self, b: P<L>) {
                let r = self.0 $op b.0;
                record(Location::caller(), $name, &[self.0, b.0], r);
                self.0 = r;
            }
        }
    };
}
binop!(Add, add, AddAssign, add_assign, +, "+");
binop!(Sub, sub, SubAssign, sub_assign, -, "-");
binop!(Mul, mul, MulAssign, mul_assign, *, "*");
binop!(Div, div, DivAssign, div_assign, /, "/");

impl<const L: bool> std::ops::Neg for P<L> {
    type Output = P<L>;
    fn neg(self) -> P<L> {
        P(-self.0)
    }
}

/// A unary function of f32, recorded.
#[track_caller]
fn unary<const L: bool>(x: P<L>, op: &'static str, f: fn(f32) -> f32) -> P<L> {
    let r = f(x.0);
    record(Location::caller(), op, &[x.0], r);
    P(r)
}

impl<const L: bool> Real for P<L> {
    type Mask = bool;
    const CONTRACTS: bool = L;
    fn c(x: f64) -> P<L> {
        P(x as f32)
    }
    fn invalid() -> P<L> {
        P(f32::NAN)
    }
    #[track_caller]
    fn madd(self, a: P<L>, b: P<L>) -> P<L> {
        if L {
            let r = f32::mul_add(self.0, a.0, b.0);
            record(Location::caller(), "fma", &[self.0, a.0, b.0], r);
            P(r)
        } else {
            self * a + b
        }
    }
    #[track_caller]
    fn exp(self) -> P<L> {
        if L {
            unary(self, "exp", kernels::exp_f32::<f32>)
        } else {
            unary(self, "exp", f32::exp)
        }
    }
    #[track_caller]
    fn exp_nonpositive_flushed(self) -> P<L> {
        if L {
            unary(self, "exp", kernels::exp_f32_cut::<f32>)
        } else {
            unary(self, "exp", f32::exp)
        }
    }
    fn flush_tiny(self) -> P<L> {
        if L {
            P(edfj_mc::real::Real::flush_tiny(LaneF32(self.0)).0)
        } else {
            self
        }
    }
    #[track_caller]
    fn sin(self) -> P<L> {
        if L {
            unary(self, "sin", |x| Real::sin(LaneF32(x)).0)
        } else {
            unary(self, "sin", f32::sin)
        }
    }
    #[track_caller]
    fn cos(self) -> P<L> {
        if L {
            unary(self, "cos", |x| Real::cos(LaneF32(x)).0)
        } else {
            unary(self, "cos", f32::cos)
        }
    }
    #[track_caller]
    fn sqrt(self) -> P<L> {
        unary(self, "sqrt", f32::sqrt)
    }
    fn abs(self) -> P<L> {
        P(self.0.abs())
    }
    fn gt(self, o: P<L>) -> bool {
        self.0 > o.0
    }
    fn lt(self, o: P<L>) -> bool {
        self.0 < o.0
    }
    fn select(m: bool, a: P<L>, b: P<L>) -> P<L> {
        if m {
            a
        } else {
            b
        }
    }
    fn any(m: bool) -> bool {
        m
    }
}

impl<const L: bool> Scalar for P<L> {
    const NAME: &'static str = "f32";
    fn f64(self) -> f64 {
        self.0 as f64
    }
    fn from_index(n: usize) -> P<L> {
        P(n as f32)
    }
    fn is_finite(self) -> bool {
        self.0.is_finite()
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let lanes = args.first().map(String::as_str) == Some("lanes");
    if lanes {
        args.remove(0);
    }
    let args: Vec<usize> = args
        .iter()
        .map(|s| s.parse().expect("a number of steps"))
        .collect();
    let horizons = if args.is_empty() {
        vec![100, 1000, 10_000]
    } else {
        args
    };
    let base = load_str(PAPER_TOML, "paper", &[]).unwrap().run;
    for steps in horizons {
        SITES.with(|s| s.borrow_mut().clear());
        let mut p = base.clone();
        p.simulation.t_end = steps as f64 * p.simulation.dt;
        p.simulation.t_settle = 0.0;
        // The wrapped run, and the same run in plain f32 (or LaneF32): the wrapper must not
        // change a value.
        let (out, plain) = if lanes {
            (
                edfj_mc::sim::run::simulate::<P<true>>(&p, None),
                edfj_mc::sim::run::simulate::<LaneF32>(&p, None),
            )
        } else {
            (
                edfj_mc::sim::run::simulate::<P<false>>(&p, None),
                edfj_mc::sim::run::simulate::<f32>(&p, None),
            )
        };
        assert_eq!(
            format!("{:?}", out.metrics),
            format!("{:?}", plain.metrics),
            "the probe changed the f32 run"
        );
        let mut sites: Vec<_> = SITES.with(|s| s.borrow().clone()).into_iter().collect();
        let (res, inp, ops) = sites
            .iter()
            .fold((0, 0, 0), |a, (_, c)| (a.0 + c.0, a.1 + c.1, a.2 + c.2));
        println!(
            "{steps} steps (diverged: {}): {ops} operations, {res} subnormal results ({:.3} %), {inp} with a subnormal operand ({:.3} %)",
            out.metrics.diverged,
            100.0 * res as f64 / ops as f64,
            100.0 * inp as f64 / ops as f64
        );
        sites.sort_by_key(|(_, c)| std::cmp::Reverse(c.0 + c.1));
        for ((at, op), (r, i, n)) in sites.iter().take(25) {
            if r + i == 0 {
                break;
            }
            println!(
                "  {:>9} results {:>9} operands of {:>10}  {op:>4}  {}:{}",
                r,
                i,
                n,
                at.file(),
                at.line()
            );
        }
    }
}
