//! A symbolic scalar: [`Sym`] implements [`Real`] by recording every operation as a node
//! of a graph in a thread-local builder, so that running the generic closed loop on `Sym`
//! traces its equations (see [`super::emit`] for the WGSL written from a trace).
//!
//! - Nodes are hash-consed: an operation on the same operands returns the same node, so a
//!   value the Rust code computes twice is computed once in WGSL.
//! - Literals (from [`Real::c`]) are the exact `f32` the CPU f32 path uses (`x as f32`);
//!   operations on literals only are folded in f32, as the CPU computes them, and so are
//!   the exact identities `1·x = x`, `x/1 = x`, `−(−x) = x` and `select(m, a, a) = a`.
//! - `sin x` and `cos x` of the same `x` are one node calling the kernel's `sincos`.
//! - [`Real::invalid`] is the finite literal [`INVALID`], which the divergence test rejects.
//! - [`Real::scope`] records the range of nodes a named piece created; the emitter turns it
//!   into a WGSL function.

use crate::real::Real;
use std::cell::RefCell;
use std::collections::HashMap;
use std::ops::{
    Add, AddAssign, BitAnd, BitOr, Div, DivAssign, Mul, MulAssign, Neg, Not, Sub, SubAssign,
};

/// What [`Real::invalid`] traces to: far beyond the divergence bound (WGSL lets compilers
/// assume that no NaN occurs, so the kernel never relies on one).
pub const INVALID: f32 = 1.0e30;

/// The type of a node's value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Ty {
    /// `f32`.
    F32,
    /// `bool`.
    Bool,
    /// The kernel's `SinCos` struct.
    SinCos,
}

/// Operations with one operand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Un {
    /// −x.
    Neg,
    /// e^x.
    Exp,
    /// √x.
    Sqrt,
    /// |x|.
    Abs,
    /// Logical not.
    Not,
    /// `.s` of a `SinCos`.
    Sin,
    /// `.c` of a `SinCos`.
    Cos,
    /// `sincos(x)`.
    SinCos,
}

/// Operations with two operands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Bin {
    /// a + b.
    Add,
    /// a − b.
    Sub,
    /// a · b.
    Mul,
    /// a / b.
    Div,
    /// a > b.
    Gt,
    /// a < b.
    Lt,
    /// Logical and.
    And,
    /// Logical or.
    Or,
}

/// One node of a trace.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Op {
    /// An `f32` literal (its bits).
    Lit(u32),
    /// A `bool` literal.
    BoolLit(bool),
    /// Input `i` of the traced function ([`Trace::inputs`]).
    Input(u32),
    /// f(a).
    Un(Un, u32),
    /// f(a, b).
    Bin(Bin, u32, u32),
    /// `select(b, a, m)`: `a` where `m` holds.
    Select(u32, u32, u32),
}

/// A named input of a traced function: how the emitter writes it at the top level.
#[derive(Clone, Debug)]
pub struct Input {
    /// WGSL expression of the input inside the traced function (`xs[17u]`, `t`, …).
    pub expr: String,
    /// What it is, for comments (`wr0.theta[2]`).
    pub name: String,
    /// Its type.
    pub ty: Ty,
    /// Read through `flush_tiny` (see [`super::Variant::flush`]).
    pub flush: bool,
}

/// A recorded [`Real::scope`]: nodes `start..end` were created inside it.
#[derive(Clone, Debug)]
pub struct ScopeRec {
    /// Name of the Rust function.
    pub name: &'static str,
    /// Its variant (0: none).
    pub variant: usize,
    /// First node created inside.
    pub start: u32,
    /// One past the last node created inside.
    pub end: u32,
    /// Enclosing scope (index into [`Trace::scopes`]).
    pub parent: Option<usize>,
}

/// A finished trace: nodes in creation order, inputs and scopes.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Nodes with their types; operands always precede their users.
    pub nodes: Vec<(Op, Ty)>,
    /// Inputs, by [`Op::Input`] index.
    pub inputs: Vec<Input>,
    /// Scopes in the order they were opened.
    pub scopes: Vec<ScopeRec>,
}

#[derive(Default)]
struct Builder {
    trace: Trace,
    cse: HashMap<Op, u32>,
    stack: Vec<usize>,
}

thread_local! {
    static BUILDER: RefCell<Option<Builder>> = const { RefCell::new(None) };
}

fn with<R>(f: impl FnOnce(&mut Builder) -> R) -> R {
    BUILDER.with(|b| {
        let mut b = b.borrow_mut();
        let b = b
            .as_mut()
            .expect("a Sym operation outside codegen::sym::trace");
        f(b)
    })
}

/// The id the next new node of the current trace gets: nodes created after this call
/// (and not found by common-subexpression elimination) have ids from here on.
pub fn mark() -> u32 {
    with(|b| b.trace.nodes.len() as u32)
}

/// Runs `f` with a fresh builder on this thread and returns the trace with `f`'s result.
/// Traces do not nest.
pub fn trace<R>(f: impl FnOnce() -> R) -> (Trace, R) {
    BUILDER.with(|b| {
        let mut b = b.borrow_mut();
        assert!(b.is_none(), "codegen::sym::trace does not nest");
        *b = Some(Builder::default());
    });
    // Take the builder back even if `f` panics, so that a later trace can start.
    struct Reset;
    impl Drop for Reset {
        fn drop(&mut self) {
            BUILDER.with(|b| b.borrow_mut().take());
        }
    }
    let reset = Reset;
    let r = f();
    let t = BUILDER.with(|b| b.borrow_mut().take().expect("builder").trace);
    drop(reset);
    (t, r)
}

fn node(op: Op, ty: Ty) -> u32 {
    with(|b| {
        if let Some(&id) = b.cse.get(&op) {
            return id;
        }
        let id = b.trace.nodes.len() as u32;
        b.trace.nodes.push((op, ty));
        b.cse.insert(op, id);
        id
    })
}

fn op_of(id: u32) -> Op {
    with(|b| b.trace.nodes[id as usize].0)
}

fn lit_of(id: u32) -> Option<f32> {
    match op_of(id) {
        Op::Lit(bits) => Some(f32::from_bits(bits)),
        _ => None,
    }
}

/// A symbolic `f32` (a node of the current trace).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sym(pub u32);

/// A symbolic `bool`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SymMask(pub u32);

impl Sym {
    /// A new input of the traced function, written `expr` in WGSL.
    pub fn input(expr: impl Into<String>, name: impl Into<String>) -> Sym {
        Self::input_with(expr, name, false)
    }

    /// A new input, read through `flush_tiny` when `flush` (and the root binds its
    /// inputs to named lets).
    pub fn input_with(expr: impl Into<String>, name: impl Into<String>, flush: bool) -> Sym {
        let idx = with(|b| {
            b.trace.inputs.push(Input {
                expr: expr.into(),
                name: name.into(),
                ty: Ty::F32,
                flush,
            });
            b.trace.inputs.len() as u32 - 1
        });
        Sym(node(Op::Input(idx), Ty::F32))
    }

    /// The literal `v`.
    pub fn lit(v: f32) -> Sym {
        Sym(node(Op::Lit(v.to_bits()), Ty::F32))
    }

    fn un(op: Un, a: Sym) -> Sym {
        if let Some(x) = lit_of(a.0) {
            let folded = match op {
                Un::Neg => Some(-x),
                Un::Abs => Some(x.abs()),
                _ => None,
            };
            if let Some(v) = folded {
                return Sym::lit(v);
            }
        }
        if op == Un::Neg {
            if let Op::Un(Un::Neg, inner) = op_of(a.0) {
                return Sym(inner);
            }
        }
        Sym(node(Op::Un(op, a.0), Ty::F32))
    }

    fn bin(op: Bin, a: Sym, b: Sym) -> Sym {
        if let (Some(x), Some(y)) = (lit_of(a.0), lit_of(b.0)) {
            return Sym::lit(match op {
                Bin::Add => x + y,
                Bin::Sub => x - y,
                Bin::Mul => x * y,
                Bin::Div => x / y,
                _ => unreachable!("comparisons are SymMask"),
            });
        }
        match op {
            Bin::Mul if lit_of(a.0) == Some(1.0) => return b,
            Bin::Mul | Bin::Div if lit_of(b.0) == Some(1.0) => return a,
            _ => {}
        }
        Sym(node(Op::Bin(op, a.0, b.0), Ty::F32))
    }

    fn sincos(self) -> u32 {
        node(Op::Un(Un::SinCos, self.0), Ty::SinCos)
    }
}

fn mask_bin(op: Bin, a: u32, b: u32) -> SymMask {
    SymMask(node(Op::Bin(op, a, b), Ty::Bool))
}

macro_rules! bin_ops {
    ($($tr:ident $f:ident $atr:ident $af:ident $op:ident),*) => {$(
        impl $tr for Sym {
            type Output = Sym;
            fn $f(self, o: Sym) -> Sym {
                Sym::bin(Bin::$op, self, o)
            }
        }
        impl $atr for Sym {
            fn $af(&mut self, o: Sym) {
                *self = Sym::bin(Bin::$op, *self, o);
            }
        }
    )*};
}
bin_ops!(
    Add add AddAssign add_assign Add,
    Sub sub SubAssign sub_assign Sub,
    Mul mul MulAssign mul_assign Mul,
    Div div DivAssign div_assign Div
);

impl Neg for Sym {
    type Output = Sym;
    fn neg(self) -> Sym {
        Sym::un(Un::Neg, self)
    }
}

impl BitAnd for SymMask {
    type Output = SymMask;
    fn bitand(self, o: SymMask) -> SymMask {
        mask_bin(Bin::And, self.0, o.0)
    }
}

impl BitOr for SymMask {
    type Output = SymMask;
    fn bitor(self, o: SymMask) -> SymMask {
        mask_bin(Bin::Or, self.0, o.0)
    }
}

impl Not for SymMask {
    type Output = SymMask;
    fn not(self) -> SymMask {
        SymMask(node(Op::Un(Un::Not, self.0), Ty::Bool))
    }
}

impl Real for Sym {
    type Mask = SymMask;

    fn c(x: f64) -> Self {
        Sym::lit(x as f32)
    }
    fn invalid() -> Self {
        Sym::lit(INVALID)
    }
    fn exp(self) -> Self {
        Sym::un(Un::Exp, self)
    }
    fn sin(self) -> Self {
        let sc = self.sincos();
        Sym(node(Op::Un(Un::Sin, sc), Ty::F32))
    }
    fn cos(self) -> Self {
        let sc = self.sincos();
        Sym(node(Op::Un(Un::Cos, sc), Ty::F32))
    }
    fn sqrt(self) -> Self {
        Sym::un(Un::Sqrt, self)
    }
    fn abs(self) -> Self {
        Sym::un(Un::Abs, self)
    }
    fn gt(self, other: Self) -> SymMask {
        mask_bin(Bin::Gt, self.0, other.0)
    }
    fn lt(self, other: Self) -> SymMask {
        mask_bin(Bin::Lt, self.0, other.0)
    }
    fn select(m: SymMask, a: Self, b: Self) -> Self {
        if a == b {
            return a;
        }
        Sym(node(Op::Select(m.0, a.0, b.0), Ty::F32))
    }
    fn any(_: SymMask) -> bool {
        true
    }
    fn scope<R>(name: &'static str, variant: usize, f: impl FnOnce() -> R) -> R {
        let idx = with(|b| {
            let parent = b.stack.last().copied();
            let start = b.trace.nodes.len() as u32;
            b.trace.scopes.push(ScopeRec {
                name,
                variant,
                start,
                end: start,
                parent,
            });
            let idx = b.trace.scopes.len() - 1;
            b.stack.push(idx);
            idx
        });
        let r = f();
        with(|b| {
            let top = b.stack.pop();
            debug_assert_eq!(top, Some(idx));
            b.trace.scopes[idx].end = b.trace.nodes.len() as u32;
        });
        r
    }
}

// The trait requires Send + Sync: a Sym is a plain index.
const _: () = {
    const fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Sym>();
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_consing_folding_and_sincos_sharing() {
        let (t, (a, b, s, c)) = trace(|| {
            let x = Sym::input("x", "x");
            let a = x * Sym::c(2.0) + Sym::one() * x;
            let b = x * Sym::c(2.0) + x;
            (a, b, x.sin(), x.cos())
        });
        assert_eq!(a, b, "the same expression is one node");
        let (Op::Un(Un::Sin, sa), Op::Un(Un::Cos, ca)) =
            (t.nodes[s.0 as usize].0, t.nodes[c.0 as usize].0)
        else {
            panic!("sin/cos nodes");
        };
        assert_eq!(sa, ca, "sin and cos of one argument share one sincos");
        let (_, v) = trace(|| -(Sym::c(0.5)) * Sym::c(3.0));
        let (t2, _) = trace(|| ());
        assert!(t2.nodes.is_empty());
        let _ = v;
    }

    #[test]
    fn literals_are_the_f32_the_cpu_uses() {
        let (t, v) = trace(|| Sym::c(0.1) * Sym::c(3.0));
        assert_eq!(
            t.nodes[v.0 as usize].0,
            Op::Lit((0.1f32 * 3.0f32).to_bits())
        );
    }
}
