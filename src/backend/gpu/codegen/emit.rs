//! WGSL from a [`Trace`]: one function per traced root, one function per recorded
//! [`crate::real::Real::scope`] (deduplicated: the three Ξ̂r networks share one function).
//!
//! Each scope becomes `fn name(p0: f32, …) -> name_out`, whose parameters are the values it
//! uses from outside (in order of first use) and whose outputs are the values it created
//! that are used after it. Nodes used once inside the same function are written inline;
//! every other node is a `let`. Dead nodes (not reaching an output) are dropped. Nothing is
//! indexed at run time: inputs are literal-indexed array elements, everything else is a
//! named value.

use super::sym::{Bin, Op, Sym, Trace, Ty, Un};
use std::collections::HashMap;
use std::fmt::Write;

/// Longest expression written inline before a `let` is used instead.
const INLINE_CHARS: usize = 72;

/// A WGSL `f32` literal that parses to exactly `v`.
pub fn f32_lit(v: f32) -> String {
    assert!(v.is_finite(), "non-finite literal {v}");
    if v.is_sign_negative() {
        format!("(-{:?}f)", -v)
    } else {
        format!("{v:?}f")
    }
}

fn ty_name(t: Ty) -> &'static str {
    match t {
        Ty::F32 => "f32",
        Ty::Bool => "bool",
        Ty::SinCos => "SinCos",
    }
}

/// One group of a root function's outputs: a field of its result struct.
pub struct OutGroup {
    /// Field name.
    pub field: String,
    /// The values (an `array<f32, n>` field, or a scalar when `scalar`).
    pub values: Vec<Sym>,
    /// A single `f32` field rather than an array.
    pub scalar: bool,
    /// Comment for element `j` (e.g. the state slot), if any.
    pub names: Option<Box<dyn Fn(usize) -> String>>,
}

/// A root function to emit from a trace.
pub struct RootFn<'a> {
    /// Function name.
    pub name: &'a str,
    /// Parameter list, verbatim (`t: f32, xs: array<f32, 360>`).
    pub params: &'a str,
    /// Name of the result struct.
    pub out_struct: &'a str,
    /// Output groups.
    pub outputs: Vec<OutGroup>,
    /// Doc comment lines (without `//`).
    pub doc: &'a str,
    /// Bind each input to a `let` named after it (`let wr0_theta_3 = xs[27u];`) rather
    /// than writing its expression at each use.
    pub named_inputs: bool,
}

/// A WGSL identifier from an input's name (`wr0.theta[3]` → `wr0_theta_3`).
pub fn ident(name: &str) -> String {
    let mut s = String::new();
    for ch in name.chars() {
        if ch.is_ascii_alphanumeric() {
            s.push(ch);
        } else if !s.ends_with('_') {
            s.push('_');
        }
    }
    s.trim_end_matches('_').to_string()
}

struct FnRec {
    name: String,
    rust: &'static str,
    text: String,
    calls: usize,
    origin: String,
}

/// The generated functions of a kernel (shared by every traced root).
#[derive(Default)]
pub struct Module {
    fns: Vec<FnRec>,
    by_key: HashMap<String, usize>,
    roots: Vec<String>,
}

/// Per-scope analysis.
struct ScopeInfo {
    name: String,
    rust: &'static str,
    start: u32,
    end: u32,
    children: Vec<usize>,
    inputs: Vec<u32>,
    outputs: Vec<u32>,
    /// Index into Module::fns once emitted.
    func: Option<usize>,
}

/// Where a node's value comes from, seen from one function.
enum Src {
    Free,
    Param(usize),
    Direct,
    Child(usize, usize),
}

struct Ctx<'t> {
    t: &'t Trace,
    live: Vec<bool>,
    users: Vec<u32>,
    /// Innermost scope owning each node (scopes.len() = the root).
    owner: Vec<usize>,
    /// Max user id of each node (u32::MAX when a root output uses it).
    last_use: Vec<u32>,
    scopes: Vec<ScopeInfo>,
    /// Root nodes with ids from here on are emitted as early as their operands allow
    /// ([`Module::root_sunk`]).
    sink_from: u32,
}

fn operands(op: &Op) -> Vec<u32> {
    match *op {
        Op::Lit(_) | Op::BoolLit(_) | Op::Input(_) => vec![],
        Op::Un(_, a) => vec![a],
        Op::Bin(_, a, b) => vec![a, b],
        Op::Select(m, a, b) => vec![m, a, b],
    }
}

impl<'t> Ctx<'t> {
    fn new(t: &'t Trace, roots: &[u32]) -> Self {
        let n = t.nodes.len();
        let mut live = vec![false; n];
        let mut stack: Vec<u32> = roots.to_vec();
        while let Some(v) = stack.pop() {
            if !live[v as usize] {
                live[v as usize] = true;
                stack.extend(operands(&t.nodes[v as usize].0));
            }
        }
        let mut users = vec![0u32; n];
        let mut last_use = vec![0u32; n];
        for (id, (op, _)) in t.nodes.iter().enumerate() {
            if live[id] {
                for o in operands(op) {
                    users[o as usize] += 1;
                    last_use[o as usize] = last_use[o as usize].max(id as u32);
                }
            }
        }
        for &r in roots {
            users[r as usize] += 1;
            last_use[r as usize] = u32::MAX;
        }
        let root = t.scopes.len();
        let mut owner = vec![root; n];
        for (i, s) in t.scopes.iter().enumerate() {
            for v in s.start..s.end {
                owner[v as usize] = i;
            }
        }
        let mut scopes: Vec<ScopeInfo> = t
            .scopes
            .iter()
            .map(|s| ScopeInfo {
                name: if s.variant == 0 {
                    s.name.to_string()
                } else {
                    format!("{}_{}", s.name, s.variant)
                },
                rust: s.name,
                start: s.start,
                end: s.end,
                children: vec![],
                inputs: vec![],
                outputs: vec![],
                func: None,
            })
            .collect();
        scopes.push(ScopeInfo {
            name: String::new(),
            rust: "",
            start: 0,
            end: n as u32,
            children: vec![],
            inputs: vec![],
            outputs: vec![],
            func: None,
        });
        for (i, s) in t.scopes.iter().enumerate() {
            let p = s.parent.unwrap_or(root);
            scopes[p].children.push(i);
        }
        Ctx {
            t,
            live,
            users,
            owner,
            last_use,
            scopes,
            sink_from: u32::MAX,
        }
    }

    fn is_root(&self, s: usize) -> bool {
        s == self.t.scopes.len()
    }

    fn is_free(&self, s: usize, v: u32) -> bool {
        match self.t.nodes[v as usize].0 {
            Op::Lit(_) | Op::BoolLit(_) => true,
            Op::Input(_) => self.is_root(s),
            _ => false,
        }
    }

    /// The child of `s` whose range holds `v`, if any.
    fn child_of(&self, s: usize, v: u32) -> Option<usize> {
        let mut o = self.owner[v as usize];
        while o != s {
            let p = self.t.scopes[o].parent.unwrap_or(self.t.scopes.len());
            if p == s {
                return Some(o);
            }
            o = p;
        }
        None
    }

    /// Fills inputs and outputs of every scope (children before parents).
    fn analyse(&mut self, s: usize) {
        let children = self.scopes[s].children.clone();
        for &c in &children {
            self.analyse(c);
        }
        let (start, end) = (self.scopes[s].start, self.scopes[s].end);
        let mut outputs = Vec::new();
        for v in start..end {
            if self.live[v as usize]
                && !self.is_free(s, v)
                && self.last_use[v as usize] >= end
                && !self.is_root(s)
            {
                outputs.push(v);
            }
        }
        self.scopes[s].outputs = outputs;
        // Inputs, in order of first use along the body.
        let mut inputs = Vec::new();
        let mut seen = std::collections::HashSet::new();
        let mut take = |v: u32, me: &Self| {
            if v < start && !me.is_free(s, v) && seen.insert(v) {
                inputs.push(v);
            }
        };
        for item in self.body(s) {
            match item {
                Item::Node(v) => {
                    for o in operands(&self.t.nodes[v as usize].0) {
                        take(o, self);
                    }
                }
                Item::Call(c) => {
                    for &i in &self.scopes[c].inputs {
                        take(i, self);
                    }
                }
            }
        }
        self.scopes[s].inputs = inputs;
    }

    /// The body of scope `s`: its own live nodes and its live children, in order.
    fn body(&self, s: usize) -> Vec<Item> {
        let (start, end) = (self.scopes[s].start, self.scopes[s].end);
        let mut items = Vec::new();
        let mut v = start;
        while v < end {
            if let Some(c) = self.child_of(s, v) {
                if !self.scopes[c].outputs.is_empty() {
                    items.push(Item::Call(c));
                }
                v = self.scopes[c].end.max(v + 1);
                continue;
            }
            if self.live[v as usize] && !self.is_free(s, v) && self.owner[v as usize] == s {
                items.push(Item::Node(v));
            }
            v += 1;
        }
        if self.is_root(s) && self.sink_from != u32::MAX {
            self.schedule_sinks(s, &mut items);
        }
        items
    }

    /// Moves the root's nodes with ids from [`Ctx::sink_from`] up to just after the item
    /// that defines their latest operand (a node with free operands only goes with its
    /// first user), so that a value they consume dies there instead of staying live to the
    /// end of the function. The order stays topological: an operand's anchor is never
    /// later than its user's, and ties keep the trace order.
    fn schedule_sinks(&self, s: usize, items: &mut Vec<Item>) {
        let from = self.sink_from;
        let mut def: HashMap<u32, usize> = HashMap::new();
        for (i, it) in items.iter().enumerate() {
            match *it {
                Item::Node(v) => {
                    def.insert(v, i);
                }
                Item::Call(c) => {
                    for &o in &self.scopes[c].outputs {
                        def.insert(o, i);
                    }
                }
            }
        }
        let sinks: Vec<u32> = items
            .iter()
            .filter_map(|it| match *it {
                Item::Node(v) if v >= from => Some(v),
                _ => None,
            })
            .collect();
        let mut anchor: HashMap<u32, Option<usize>> = HashMap::new();
        let mut users: HashMap<u32, Vec<u32>> = HashMap::new();
        for &v in &sinks {
            let mut a: Option<usize> = None;
            for o in operands(&self.t.nodes[v as usize].0) {
                if self.is_free(s, o) {
                    continue;
                }
                let p = if o >= from {
                    users.entry(o).or_default().push(v);
                    anchor[&o]
                } else {
                    Some(def[&o])
                };
                a = a.max(p);
            }
            anchor.insert(v, a);
        }
        // Free-operand-only nodes: with their earliest user (the end if none).
        for &v in sinks.iter().rev() {
            if anchor[&v].is_none() {
                let a = users
                    .get(&v)
                    .map(|u| u.iter().filter_map(|w| anchor[w]).min())
                    .unwrap_or(None);
                anchor.insert(v, Some(a.unwrap_or(items.len())));
            }
        }
        let mut keyed: Vec<((usize, usize, usize), Item)> = items
            .iter()
            .enumerate()
            .map(|(i, &it)| match it {
                Item::Node(v) if v >= from => ((anchor[&v].expect("anchored"), 1, i), it),
                _ => ((i, 0, i), it),
            })
            .collect();
        keyed.sort_by_key(|k| k.0);
        *items = keyed.into_iter().map(|k| k.1).collect();
    }

    fn src(&self, s: usize, v: u32) -> Src {
        if self.is_free(s, v) {
            return Src::Free;
        }
        if v < self.scopes[s].start {
            let i = self.scopes[s]
                .inputs
                .iter()
                .position(|&x| x == v)
                .expect("an input of the scope");
            return Src::Param(i);
        }
        if let Some(c) = self.child_of(s, v) {
            let j = self.scopes[c]
                .outputs
                .iter()
                .position(|&x| x == v)
                .expect("an output of the child");
            return Src::Child(c, j);
        }
        Src::Direct
    }
}

#[derive(Clone, Copy)]
enum Item {
    Node(u32),
    Call(usize),
}

/// Writing one function body.
struct Writer<'c, 't> {
    ctx: &'c Ctx<'t>,
    s: usize,
    /// Text of each direct node: its let name or its inline expression.
    text: HashMap<u32, String>,
    /// Call variable of each child, and whether it has a single output.
    calls: HashMap<usize, (String, bool)>,
    out: String,
    n_let: usize,
    n_call: usize,
    /// Root inputs bound to named lets.
    named: HashMap<u32, String>,
    /// Root outputs written through pointer parameters: `(*field)[j] = value;` right after
    /// the value is defined.
    stores: HashMap<u32, Vec<(String, usize)>>,
}

impl Writer<'_, '_> {
    fn param_name(&self, i: usize) -> String {
        if self.ctx.is_root(self.s) {
            unreachable!("a root has no positional parameters")
        }
        format!("p{i}")
    }

    fn refer(&self, v: u32) -> String {
        let t = self.ctx.t;
        match self.ctx.src(self.s, v) {
            Src::Free => match t.nodes[v as usize].0 {
                Op::Lit(bits) => f32_lit(f32::from_bits(bits)),
                Op::BoolLit(b) => b.to_string(),
                Op::Input(i) => self
                    .named
                    .get(&i)
                    .cloned()
                    .unwrap_or_else(|| t.inputs[i as usize].expr.clone()),
                _ => unreachable!(),
            },
            Src::Param(i) => self.param_name(i),
            Src::Direct => self.text[&v].clone(),
            Src::Child(c, j) => {
                let (var, single) = &self.calls[&c];
                if *single {
                    var.clone()
                } else {
                    format!("{var}.o{j}")
                }
            }
        }
    }

    fn expr(&self, v: u32) -> String {
        let r = |x: u32| self.refer(x);
        match self.ctx.t.nodes[v as usize].0 {
            Op::Un(u, a) => match u {
                Un::Neg => format!("(-{})", r(a)),
                Un::Exp => format!("exp({})", r(a)),
                Un::Sqrt => format!("sqrt({})", r(a)),
                Un::Abs => format!("abs({})", r(a)),
                Un::Not => format!("(!{})", r(a)),
                Un::Sin => format!("{}.s", r(a)),
                Un::Cos => format!("{}.c", r(a)),
                Un::SinCos => format!("sincos({})", r(a)),
            },
            Op::Bin(b, x, y) => {
                let o = match b {
                    Bin::Add => "+",
                    Bin::Sub => "-",
                    Bin::Mul => "*",
                    Bin::Div => "/",
                    Bin::Gt => ">",
                    Bin::Lt => "<",
                    Bin::And => "&&",
                    Bin::Or => "||",
                };
                format!("({} {o} {})", r(x), r(y))
            }
            Op::Select(m, a, b) => format!("select({}, {}, {})", r(b), r(a), r(m)),
            Op::Lit(_) | Op::BoolLit(_) | Op::Input(_) => unreachable!("free nodes"),
        }
    }

    fn strip(e: &str) -> &str {
        if e.starts_with('(') && e.ends_with(')') {
            // Only when the outer parentheses enclose the whole expression.
            let mut depth = 0;
            for (i, ch) in e.char_indices() {
                match ch {
                    '(' => depth += 1,
                    ')' => {
                        depth -= 1;
                        if depth == 0 && i + 1 < e.len() {
                            return e;
                        }
                    }
                    _ => {}
                }
            }
            return &e[1..e.len() - 1];
        }
        e
    }

    /// Writes the pointer stores of value `v` (once).
    fn store(&mut self, v: u32) {
        if let Some(list) = self.stores.remove(&v) {
            let e = self.refer(v);
            for (field, j) in list {
                let _ = writeln!(self.out, "    (*{field})[{j}u] = {};", Self::strip(&e));
            }
        }
    }

    fn write_body(&mut self, module: &Module, root_outputs: &[u32]) {
        let ctx = self.ctx;
        for item in ctx.body(self.s) {
            let defined: Vec<u32> = match item {
                Item::Node(v) => vec![v],
                Item::Call(c) => ctx.scopes[c].outputs.clone(),
            };
            match item {
                Item::Node(v) => {
                    let e = self.expr(v);
                    let single_use = ctx.users[v as usize] == 1
                        && ctx.last_use[v as usize] != u32::MAX
                        && !root_outputs.contains(&v)
                        && !ctx.scopes[self.s].outputs.contains(&v);
                    if single_use && e.len() <= INLINE_CHARS {
                        self.text.insert(v, e);
                    } else {
                        let name = format!("v{}", self.n_let);
                        self.n_let += 1;
                        let _ = writeln!(self.out, "    let {name} = {};", Self::strip(&e));
                        self.text.insert(v, name);
                    }
                }
                Item::Call(c) => {
                    let f = &module.fns[ctx.scopes[c].func.expect("child emitted first")];
                    let args: Vec<String> = ctx.scopes[c]
                        .inputs
                        .iter()
                        .map(|&i| self.refer(i))
                        .collect();
                    let var = format!("c{}", self.n_call);
                    self.n_call += 1;
                    let single = ctx.scopes[c].outputs.len() == 1;
                    let _ = writeln!(
                        self.out,
                        "    let {var} = {}({});",
                        f.name,
                        wrap_args(&args, 8)
                    );
                    self.calls.insert(c, (var, single));
                }
            }
            for v in defined {
                self.store(v);
            }
        }
        // Values not defined by an item of the body (inputs, literals).
        let mut rest: Vec<u32> = self.stores.keys().copied().collect();
        rest.sort_unstable();
        for v in rest {
            self.store(v);
        }
    }
}

/// Comma-separated arguments, broken into lines of about 96 characters.
fn wrap_args(args: &[String], indent: usize) -> String {
    let mut s = String::new();
    let mut line = 0;
    for (i, a) in args.iter().enumerate() {
        if i > 0 {
            s.push(',');
            if line + a.len() > 88 {
                s.push('\n');
                s.push_str(&" ".repeat(indent));
                line = indent;
            } else {
                s.push(' ');
                line += 1;
            }
        }
        s.push_str(a);
        line += a.len();
    }
    s
}

impl Module {
    /// Emits every scope of `ctx` below `s` (children first), deduplicating identical
    /// functions.
    fn emit_scopes(&mut self, ctx: &mut Ctx, s: usize, origin: &str) {
        for c in ctx.scopes[s].children.clone() {
            self.emit_scopes(ctx, c, origin);
        }
        if ctx.is_root(s) || ctx.scopes[s].outputs.is_empty() {
            return;
        }
        let mut w = Writer {
            ctx,
            s,
            text: HashMap::new(),
            calls: HashMap::new(),
            out: String::new(),
            n_let: 0,
            n_call: 0,
            named: HashMap::new(),
            stores: HashMap::new(),
        };
        w.write_body(self, &[]);
        let sc = &ctx.scopes[s];
        let params: Vec<String> = sc
            .inputs
            .iter()
            .enumerate()
            .map(|(i, &v)| format!("p{i}: {}", ty_name(ctx.t.nodes[v as usize].1)))
            .collect();
        let outs: Vec<String> = sc.outputs.iter().map(|&v| w.refer(v)).collect();
        let mut text = String::new();
        let single = sc.outputs.len() == 1;
        if !single {
            let _ = writeln!(text, "struct @_out {{");
            for (j, &v) in sc.outputs.iter().enumerate() {
                let _ = writeln!(text, "    o{j}: {},", ty_name(ctx.t.nodes[v as usize].1));
            }
            let _ = writeln!(text, "}}\n");
        }
        let ret = if single {
            ty_name(ctx.t.nodes[sc.outputs[0] as usize].1).to_string()
        } else {
            "@_out".to_string()
        };
        let _ = writeln!(text, "fn @({}) -> {ret} {{", wrap_args(&params, 4));
        text.push_str(&w.out);
        if single {
            let _ = writeln!(text, "    return {};", Writer::strip(&outs[0]));
        } else {
            let _ = writeln!(text, "    return @_out({});", wrap_args(&outs, 8));
        }
        text.push_str("}\n");
        let idx = match self.by_key.get(&text) {
            Some(&i) => i,
            None => {
                let base = sc.name.clone();
                let mut name = base.clone();
                let mut k = 2;
                while self.fns.iter().any(|f| f.name == name) {
                    name = format!("{base}_v{k}");
                    k += 1;
                }
                self.fns.push(FnRec {
                    name,
                    rust: sc.rust,
                    text: text.clone(),
                    calls: 0,
                    origin: origin.to_string(),
                });
                self.by_key.insert(text, self.fns.len() - 1);
                self.fns.len() - 1
            }
        };
        self.fns[idx].calls += 1;
        ctx.scopes[s].func = Some(idx);
    }

    /// Emits the root function of `t` (and the functions of its scopes).
    pub fn root(&mut self, t: &Trace, f: RootFn) {
        self.root_sunk(t, f, u32::MAX, &[]);
    }

    /// [`Module::root`], with the root's nodes of id `sink_from` and above (work appended
    /// to a traced function, such as the RK4 stage update after the right-hand side)
    /// emitted as soon as their operands exist rather than in trace order. The output
    /// groups named in `stores` are not returned but written through the pointer
    /// parameters of those names (`acc: ptr<function, State>` in `f.params`), each
    /// element right after its value is computed: the caller's variable is then updated
    /// there, and its old value and the operands die there.
    pub fn root_sunk(&mut self, t: &Trace, f: RootFn, sink_from: u32, stores: &[&str]) {
        let roots: Vec<u32> = f
            .outputs
            .iter()
            .flat_map(|g| g.values.iter().map(|v| v.0))
            .collect();
        let mut ctx = Ctx::new(t, &roots);
        ctx.sink_from = sink_from;
        let root = t.scopes.len();
        ctx.analyse(root);
        self.emit_scopes(&mut ctx, root, f.name);
        let mut w = Writer {
            ctx: &ctx,
            s: root,
            text: HashMap::new(),
            calls: HashMap::new(),
            out: String::new(),
            n_let: 0,
            n_call: 0,
            named: HashMap::new(),
            stores: HashMap::new(),
        };
        for g in f
            .outputs
            .iter()
            .filter(|g| stores.contains(&g.field.as_str()))
        {
            for (j, v) in g.values.iter().enumerate() {
                w.stores.entry(v.0).or_default().push((g.field.clone(), j));
            }
        }
        if f.named_inputs {
            for (id, (op, _)) in t.nodes.iter().enumerate() {
                if let (Op::Input(i), true) = (op, ctx.live[id]) {
                    let inp = &t.inputs[*i as usize];
                    let mut name = ident(&inp.name);
                    if inp.flush && name == inp.expr {
                        name.push_str("_f");
                    }
                    if inp.flush {
                        let _ = writeln!(w.out, "    let {name} = flush_tiny({});", inp.expr);
                    } else if name != inp.expr {
                        let _ = writeln!(w.out, "    let {name} = {};", inp.expr);
                    }
                    w.named.insert(*i, name);
                }
            }
        }
        w.write_body(self, &roots);
        let mut text = String::new();
        let returned: Vec<&OutGroup> = f
            .outputs
            .iter()
            .filter(|g| !stores.contains(&g.field.as_str()))
            .collect();
        let _ = writeln!(text, "struct {} {{", f.out_struct);
        for g in &returned {
            if g.scalar {
                let _ = writeln!(text, "    {}: f32,", g.field);
            } else {
                let _ = writeln!(text, "    {}: array<f32, {}>,", g.field, g.values.len());
            }
        }
        let _ = writeln!(text, "}}\n");
        for line in f.doc.lines() {
            let _ = writeln!(text, "//{}{line}", if line.is_empty() { "" } else { " " });
        }
        let _ = writeln!(text, "fn {}({}) -> {} {{", f.name, f.params, f.out_struct);
        text.push_str(&w.out);
        let _ = writeln!(text, "    return {}(", f.out_struct);
        for g in &returned {
            if g.scalar {
                let _ = writeln!(text, "        {},", Writer::strip(&w.refer(g.values[0].0)));
                continue;
            }
            let _ = writeln!(text, "        array<f32, {}>(", g.values.len());
            for (j, v) in g.values.iter().enumerate() {
                let e = w.refer(v.0);
                match &g.names {
                    Some(n) => {
                        let _ = writeln!(text, "            {}, // {}", Writer::strip(&e), n(j));
                    }
                    None => {
                        let _ = writeln!(text, "            {},", Writer::strip(&e));
                    }
                }
            }
            let _ = writeln!(text, "        ),");
        }
        let _ = writeln!(text, "    );\n}}");
        self.roots.push(text);
    }

    /// Number of generated scope functions (after deduplication).
    pub fn function_count(&self) -> usize {
        self.fns.len()
    }

    /// The WGSL of every scope function, then every root.
    pub fn finish(&self) -> String {
        let mut s = String::new();
        for f in &self.fns {
            let _ = writeln!(
                s,
                "// Traced from `{}` (Rust): {} call site{} (first in {}).",
                f.rust,
                f.calls,
                if f.calls == 1 { "" } else { "s" },
                f.origin
            );
            s.push_str(&f.text.replace('@', &f.name));
            s.push('\n');
        }
        for r in &self.roots {
            s.push_str(r);
            s.push('\n');
        }
        s
    }
}
