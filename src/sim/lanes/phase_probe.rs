//! A measurement, not a check of the tool's results: what running each phase of a
//! right-hand-side evaluation over several packs in turn (phase-major order) saves over
//! evaluating pack after pack, on the 8 × f64 AVX2 lanes. The sixteenth pass of
//! docs/performance.md expected up to 1.2× from it, since code run a second time in a row
//! could come from the op cache; the seventeenth pass measured it with this probe.
//!
//! ```text
//! cargo test --release --lib phase_order -- --ignored --nocapture
//! ```
//!
//! The phases are what [`ClosedLoop::rhs_with`] does in turn: the signals at t, the part
//! before the networks ([`ClosedLoop::rhs_pre_with`]), the nine networks with their weights'
//! derivatives folded into a stage sum and a stage input as [`Rk4Folded`] folds them, and
//! the part after them ([`ClosedLoop::rhs_post`]) with the other states folded. Each is a
//! function of its own (`#[inline(never)]`), so that every pack runs the same code. Times
//! are time-stamp-counter ticks (`rdtsc`), whose rate need not be the core's clock: compare
//! rows of one run. The test fails only if the order changes a result.

use super::*;
use crate::control::dsc::{NetOuts, PutWeights};
use crate::real::lanes::avx2::F64x8 as V;
use crate::real::Real;
use crate::sim::closed_loop::{RhsPre, Signals};
use crate::sim::rk4::{accumulate_by_additions, stage_input};
use core::arch::x86_64::_rdtsc;

/// One pack's phase outputs.
struct Scratch {
    sig: Option<Signals<V>>,
    pre: Option<RhsPre<V>>,
    xi: Option<NetOuts<V>>,
    /// The stage sum and the next stage input, as [`Rk4Folded`] keeps them.
    acc: [V; STATE_LEN],
    next: [V; STATE_LEN],
    /// The derivatives outside the weights.
    dx: [V; STATE_LEN],
    /// Σ u over the evaluations (so that no phase's result is unused).
    u: V,
}

impl Scratch {
    fn new() -> Box<Self> {
        Box::new(Self {
            sig: None,
            pre: None,
            xi: None,
            acc: [V::zero(); STATE_LEN],
            next: [V::zero(); STATE_LEN],
            dx: [V::zero(); STATE_LEN],
            u: V::zero(),
        })
    }
}

type Phase = unsafe fn(&Pack<V>, &mut Scratch);

/// Named phases, in the order of an evaluation.
type Phases<'a> = &'a [(&'a str, Phase)];

#[inline(never)]
#[target_feature(enable = "avx2,fma")]
unsafe fn signals(pk: &Pack<V>, s: &mut Scratch) {
    s.sig = Some(pk.cl.signals(pk.n * pk.h));
}

#[inline(never)]
#[target_feature(enable = "avx2,fma")]
unsafe fn pre(pk: &Pack<V>, s: &mut Scratch) {
    s.pre = Some(pk.cl.rhs_pre_with(s.sig.as_ref().unwrap(), pk.rk.x()));
}

/// The networks, folding weight j into `acc[fold(j)]` and `next[fold(j)]`.
#[inline(always)]
fn networks_folded(pk: &Pack<V>, s: &mut Scratch, fold: impl Fn(usize) -> usize) {
    let x = pk.rk.x();
    let half = V::c(0.5) * pk.h;
    let (acc, next) = (&mut s.acc, &mut s.next);
    s.xi = Some(pk.cl.ctrl.networks_into(
        x,
        &pk.mu,
        &s.pre.as_ref().unwrap().surfaces,
        PutWeights(
            #[inline(always)]
            |j: usize, v: V| {
                let i = fold(j);
                acc[i] = accumulate_by_additions(acc[i], v);
                next[i] = stage_input(x[i], half, v);
            },
        ),
    ));
}

#[inline(never)]
#[target_feature(enable = "avx2,fma")]
unsafe fn networks(pk: &Pack<V>, s: &mut Scratch) {
    networks_folded(pk, s, |j| j)
}

/// [`networks`] with every fold into the first 32 entries (2 KB, which stay in the L1
/// cache): what the stage sums' and stage inputs' traffic to the L2 cache costs.
#[inline(never)]
#[target_feature(enable = "avx2,fma")]
unsafe fn networks_in_l1(pk: &Pack<V>, s: &mut Scratch) {
    networks_folded(pk, s, |j| j & 31)
}

#[inline(never)]
#[target_feature(enable = "avx2,fma")]
unsafe fn post(pk: &Pack<V>, s: &mut Scratch) {
    let x = pk.rk.x();
    let half = V::c(0.5) * pk.h;
    let out = pk.cl.rhs_post(
        s.pre.as_ref().unwrap(),
        x,
        s.xi.as_ref().unwrap(),
        &mut s.dx,
    );
    for j in (0..OFF_WR).chain(OFF_GHAT..STATE_LEN) {
        s.acc[j] = accumulate_by_additions(s.acc[j], s.dx[j]);
        s.next[j] = stage_input(x[j], half, s.dx[j]);
    }
    s.u = s.u + out.ctrl.u[0] + out.ctrl.u[1] + out.ctrl.u[2];
}

/// `n` packs of the paper scenario, pack k advanced 200 + 37k steps (so that they differ
/// and their networks have left their initial weights).
fn packs(n: usize) -> Vec<Box<Pack<V>>> {
    let p = crate::scenario::load_str(crate::scenario::PAPER_TOML, "paper", &[])
        .unwrap()
        .run;
    let nd = p.disturbances.len();
    (0..n)
        .map(|k| {
            let mut pk = Pack::<V>::new(nd);
            let mut buf = Vec::new();
            for j in 0..8 {
                pk.load(j, &mut scalar_loop::<LaneF64>(&p, nd), &mut buf);
            }
            // SAFETY: the caller checked AVX2 and FMA.
            unsafe { initial_avx2(&mut pk) };
            for j in 0..8 {
                pk.restart(j, p.simulation.dt);
            }
            for _ in 0..200 + 37 * k {
                unsafe {
                    top_avx2(&mut pk);
                    advance_avx2(&mut pk);
                }
            }
            pk
        })
        .collect()
}

/// Ticks of `rounds` evaluations of every pack in `pks`, in `order` ("pack": all phases of
/// a pack, then the next pack; "phase": a phase for every pack, then the next phase): the
/// total per pack and evaluation, and each phase's mean for the first pack of a round and
/// for the others.
fn measure(
    pks: &[Box<Pack<V>>],
    scr: &mut [Box<Scratch>],
    phases: Phases,
    order: &str,
    rounds: usize,
) -> (f64, Vec<(f64, f64)>) {
    let n = pks.len();
    let mut ticks = vec![vec![0u64; n]; phases.len()];
    let mut total = 0;
    let mut run = |ph: usize, k: usize, counted: bool| {
        // SAFETY: the caller checked AVX2 and FMA.
        let a = unsafe { _rdtsc() };
        unsafe { phases[ph].1(&pks[k], &mut scr[k]) };
        let b = unsafe { _rdtsc() };
        if counted {
            ticks[ph][k] += b - a;
        }
    };
    const WARM_UP: usize = 50;
    for round in 0..WARM_UP + rounds {
        let counted = round >= WARM_UP;
        let a = unsafe { _rdtsc() };
        if order == "phase" {
            for ph in 0..phases.len() {
                for k in 0..n {
                    run(ph, k, counted);
                }
            }
        } else {
            for k in 0..n {
                for ph in 0..phases.len() {
                    run(ph, k, counted);
                }
            }
        }
        if counted {
            total += unsafe { _rdtsc() } - a;
        }
    }
    let per_phase = ticks
        .iter()
        .map(|t| {
            let first = t[0] as f64 / rounds as f64;
            let others = t[1..].iter().sum::<u64>() as f64 / ((n.max(2) - 1) * rounds) as f64;
            (first, if n > 1 { others } else { f64::NAN })
        })
        .collect();
    (total as f64 / (rounds * n) as f64, per_phase)
}

#[test]
#[ignore = "a measurement: run it alone, in release, with --nocapture"]
fn phase_order_against_pack_order() {
    if !Isa::Avx2.available() {
        eprintln!("no AVX2 and FMA: nothing to measure");
        return;
    }
    const ROUNDS: usize = 2000;
    const REPEATS: usize = 6;
    let pks = packs(4);
    let full: [(&str, Phase); 4] = [
        ("signals", signals),
        ("pre", pre),
        ("networks", networks),
        ("post", post),
    ];
    let in_l1: [(&str, Phase); 4] = [
        ("signals", signals),
        ("pre", pre),
        ("networks in L1", networks_in_l1),
        ("post", post),
    ];
    let rows: [(&str, usize, Phases); 6] = [
        ("pack", 1, &full),
        ("phase", 2, &full),
        ("phase", 4, &full),
        ("pack", 2, &full),
        ("pack", 4, &full),
        ("pack", 1, &in_l1),
    ];
    let mut totals = vec![Vec::new(); rows.len()];
    let mut split = vec![String::new(); rows.len()];
    let mut step = Vec::new();
    let mut whole = packs(1).pop().unwrap();
    for _ in 0..REPEATS {
        for (r, (order, n, phases)) in rows.iter().enumerate() {
            let mut scr: Vec<_> = (0..*n).map(|_| Scratch::new()).collect();
            let (t, per) = measure(&pks[..*n], &mut scr, phases, order, ROUNDS);
            totals[r].push(t);
            split[r] = phases
                .iter()
                .zip(per)
                .map(|((name, _), (a, b))| format!("{name} {a:.0}/{b:.0}"))
                .collect::<Vec<_>>()
                .join(", ");
        }
        // The whole step as the lane loop runs it, for scale.
        let a = unsafe { _rdtsc() };
        for _ in 0..ROUNDS / 4 {
            unsafe {
                top_avx2(&mut whole);
                advance_avx2(&mut whole);
            }
        }
        step.push((unsafe { _rdtsc() } - a) as f64 / (ROUNDS / 4) as f64 / 4.0);
    }
    println!(
        "ticks a pack and evaluation, {REPEATS} repeats (phases: first pack/others, last repeat)"
    );
    for (r, (order, n, _)) in rows.iter().enumerate() {
        let mut t = totals[r].clone();
        t.sort_by(f64::total_cmp);
        let t: Vec<String> = t.iter().map(|v| format!("{v:.0}")).collect();
        println!(
            "{order:>5} order, {n} pack(s): {}  [{}]",
            t.join(" "),
            split[r]
        );
    }
    step.sort_by(f64::total_cmp);
    let step: Vec<String> = step.iter().map(|v| format!("{v:.0}")).collect();
    println!(
        "the lane loop's step (top + advance) / 4: {}",
        step.join(" ")
    );

    // The order is only an order: the same evaluations of each pack (a round and its warm-up,
    // summed into the stage sums) give the same bits either way.
    let mut by_pack: Vec<_> = (0..4).map(|_| Scratch::new()).collect();
    let mut by_phase: Vec<_> = (0..4).map(|_| Scratch::new()).collect();
    measure(&pks, &mut by_pack, &full, "pack", 1);
    measure(&pks, &mut by_phase, &full, "phase", 1);
    for k in 0..4 {
        let (a, b) = (&by_pack[k], &by_phase[k]);
        for j in 0..STATE_LEN {
            for l in 0..8 {
                let (x, y) = (a.acc[j].lane(l), b.acc[j].lane(l));
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "pack {k}, acc[{j}] lane {l}: {x} vs {y}"
                );
                let (x, y) = (a.next[j].lane(l), b.next[j].lane(l));
                assert_eq!(
                    x.to_bits(),
                    y.to_bits(),
                    "pack {k}, next[{j}] lane {l}: {x} vs {y}"
                );
            }
        }
    }
}
