//! The shape of the code in `src/`, checked on every `cargo test`:
//!
//! - **No function is longer than [`MAX_FN_LINES`] lines**, counted from the line of its `fn`
//!   keyword to the line of its closing brace (both included). Functions still too long in
//!   files being rewritten are listed in [`LONG_FN_EXEMPTIONS`]; an entry that no longer
//!   applies fails the test, so that it is removed with the rewrite.
//! - **The module import graph has no cycles**: neither among the top-level modules
//!   (`crate::campaign` → `crate::report` → … back to `crate::campaign`) nor among the files
//!   of one module (`campaign/aggregate.rs` ↔ `campaign/engine.rs`), at every level of
//!   nesting. An edge A → B means a file of A names a path into B: `use crate::b::…`,
//!   `use super::b::…`, `self::`/child-module paths, and the same paths written inline in
//!   code (`crate::b::f()`). A module's own `mod.rs` is a node of its level like its
//!   children (a child that uses `super::Item` depends on `mod.rs`; `mod.rs` that uses or
//!   re-exports `child::Item` depends on the child); `mod x;` declarations are not edges.
//!   Known edges owned by other work are listed in [`CYCLE_EXEMPTIONS`].
//!
//! Both checks read the source as text: comments, string and character literals are blanked
//! first, then braces are matched and `crate::`/`super::`/`self::` paths (with `use` groups
//! `{a, b::{c}}`) are parsed. `src/main.rs` (the binary, which names the library by its crate
//! name) is outside the graph. Run one check alone with `cargo test --release --test
//! structure -- --nocapture` to see the graph it found.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The longest function allowed, in lines.
const MAX_FN_LINES: usize = 120;

/// Functions allowed to be longer than [`MAX_FN_LINES`] for now: (file, function, why).
/// Remove an entry when its function is split; a stale entry fails the test.
const LONG_FN_EXEMPTIONS: &[(&str, &str, &str)] = &[];

/// Edges of the import graph ignored for now: (level, from, to, why), where level is the
/// module whose children they connect (`""` for the crate root). A stale entry fails.
const CYCLE_EXEMPTIONS: &[(&str, &str, &str, &str)] = &[];

// ---------------------------------------------------------------------------------------
// Source text

/// `src/**/*.rs`, sorted.
fn source_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|e| e == "rs") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new("src"), &mut out);
    out
}

/// `text` with comments, string literals and character literals replaced by spaces (line
/// breaks kept, so line numbers stay), leaving code and lifetimes.
fn blank_non_code(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let mut out: Vec<char> = Vec::with_capacity(c.len());
    let blank = |out: &mut Vec<char>, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    let ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    let mut i = 0;
    while i < c.len() {
        let prev_ident = i > 0 && ident(c[i - 1]);
        if c[i] == '/' && c.get(i + 1) == Some(&'/') {
            while i < c.len() && c[i] != '\n' {
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '/' && c.get(i + 1) == Some(&'*') {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    blank(&mut out, c[i]);
                    blank(&mut out, c[i + 1]);
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    blank(&mut out, c[i]);
                    blank(&mut out, c[i + 1]);
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            }
        } else if (c[i] == 'r' || (c[i] == 'b' && c.get(i + 1) == Some(&'r'))) && !prev_ident && {
            let mut j = i + if c[i] == 'b' { 2 } else { 1 };
            while c.get(j) == Some(&'#') {
                j += 1;
            }
            c.get(j) == Some(&'"')
        } {
            // Raw string: r"…", r#"…"#, br"…".
            let mut j = i + if c[i] == 'b' { 2 } else { 1 };
            let mut hashes = 0;
            while c[j] == '#' {
                hashes += 1;
                j += 1;
            }
            j += 1;
            loop {
                if j >= c.len() {
                    break;
                }
                if c[j] == '"' && (0..hashes).all(|h| c.get(j + 1 + h) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            for &ch in &c[i..j.min(c.len())] {
                blank(&mut out, ch);
            }
            i = j;
        } else if c[i] == '"' {
            blank(&mut out, c[i]);
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    blank(&mut out, c[i]);
                    i += 1;
                }
                if i < c.len() {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            }
            if i < c.len() {
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '\'' {
            // A character literal ('x', '\n', '\''), or a lifetime ('a), left as is.
            let end = if c.get(i + 1) == Some(&'\\') {
                (i + 3..(i + 14).min(c.len())).find(|&j| c[j] == '\'')
            } else if c.get(i + 2) == Some(&'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) if c[e] == '\'' => {
                    for &ch in &c[i..=e] {
                        blank(&mut out, ch);
                    }
                    i = e + 1;
                }
                _ => {
                    out.push(c[i]);
                    i += 1;
                }
            }
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out.into_iter().collect()
}

/// Line number (1-based) of each char index.
fn line_of(code: &[char]) -> Vec<usize> {
    let mut line = 1;
    code.iter()
        .map(|&ch| {
            let l = line;
            if ch == '\n' {
                line += 1;
            }
            l
        })
        .collect()
}

fn is_ident(ch: char) -> bool {
    ch.is_alphanumeric() || ch == '_'
}

/// The identifier starting at `i`, if any.
fn ident_at(code: &[char], i: usize) -> Option<String> {
    if i < code.len() && is_ident(code[i]) && (i == 0 || !is_ident(code[i - 1])) {
        let end = (i..code.len())
            .find(|&j| !is_ident(code[j]))
            .unwrap_or(code.len());
        Some(code[i..end].iter().collect())
    } else {
        None
    }
}

fn skip_ws(code: &[char], mut i: usize) -> usize {
    while i < code.len() && code[i].is_whitespace() {
        i += 1;
    }
    i
}

/// Index of the brace that closes the one at `open`.
fn matching_brace(code: &[char], open: usize) -> Option<usize> {
    let mut depth = 0usize;
    for (j, &ch) in code.iter().enumerate().skip(open) {
        match ch {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(j);
                }
            }
            _ => {}
        }
    }
    None
}

// ---------------------------------------------------------------------------------------
// Function lengths

/// (name, first line, last line) of every function with a body.
fn functions(code: &[char]) -> Vec<(String, usize, usize)> {
    let lines = line_of(code);
    let mut out = Vec::new();
    for i in 0..code.len() {
        if ident_at(code, i).as_deref() != Some("fn") {
            continue;
        }
        let j = skip_ws(code, i + 2);
        let Some(name) = ident_at(code, j) else {
            continue; // a `fn(…)` pointer type
        };
        // The body is the first `{` outside parentheses and brackets; a `;` there first
        // means a declaration without a body.
        let mut depth = 0i32;
        let mut k = j + name.chars().count();
        let body = loop {
            match code.get(k) {
                None => break None,
                Some('(' | '[') => depth += 1,
                Some(')' | ']') => depth -= 1,
                Some('{') if depth == 0 => break Some(k),
                Some(';') if depth == 0 => break None,
                _ => {}
            }
            k += 1;
        };
        if let Some(open) = body {
            let close = matching_brace(code, open).expect("unbalanced braces");
            out.push((name, lines[i], lines[close]));
        }
    }
    out
}

#[test]
fn no_function_is_longer_than_the_limit() {
    let mut long = Vec::new();
    let mut seen_exempt = BTreeSet::new();
    for file in source_files() {
        let code: Vec<char> = blank_non_code(&std::fs::read_to_string(&file).unwrap())
            .chars()
            .collect();
        let path = file.display().to_string();
        for (name, first, last) in functions(&code) {
            let n = last - first + 1;
            if n <= MAX_FN_LINES {
                continue;
            }
            if LONG_FN_EXEMPTIONS
                .iter()
                .any(|(f, fun, _)| *f == path && *fun == name)
            {
                eprintln!("exempt: {path}:{first} {name} is {n} lines");
                seen_exempt.insert((path.clone(), name.clone()));
                continue;
            }
            long.push(format!("{path}:{first}: fn {name} is {n} lines"));
        }
    }
    let stale: Vec<String> = LONG_FN_EXEMPTIONS
        .iter()
        .filter(|(f, fun, _)| !seen_exempt.contains(&(f.to_string(), fun.to_string())))
        .map(|(f, fun, _)| format!("{f}: fn {fun}"))
        .collect();
    assert!(
        long.is_empty(),
        "functions longer than {MAX_FN_LINES} lines (split them):\n{}",
        long.join("\n")
    );
    assert!(
        stale.is_empty(),
        "LONG_FN_EXEMPTIONS lists functions that are no longer too long (or gone); remove:\n{}",
        stale.join("\n")
    );
}

#[test]
fn the_length_scanner_counts_what_it_should() {
    let text = r##"
fn short() -> [f64; 3] { [0.0; 3] }
trait T { fn decl(&self) -> u8; }
fn tricky(x: &str) -> usize {
    let s = "}{ fn fake() {";
    let r = r#"}"#;
    let c = '}';
    let (q, b) = ('\'', '\\');
    let l: &'static str = "x";
    // }
    /* } /* nested } */ */
    let f: fn(u8) -> u8 = |v| v;
    s.len() + r.len() + x.len() + l.len() + f(c as u8) as usize + (q == b) as usize
}
"##;
    let code: Vec<char> = blank_non_code(text).chars().collect();
    let found = functions(&code);
    assert_eq!(
        found,
        vec![("short".to_string(), 2, 2), ("tricky".to_string(), 4, 14)]
    );
}

// ---------------------------------------------------------------------------------------
// Import graph

/// Module path of a source file: `src/a/b.rs` → `[a, b]`, `src/a/mod.rs` → `[a]`,
/// `src/lib.rs` → `[]`.
fn module_path(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix("src").unwrap();
    let mut segs: Vec<String> = rel
        .iter()
        .map(|s| s.to_string_lossy().to_string())
        .collect();
    let last = segs.pop().unwrap();
    match last.as_str() {
        "mod.rs" | "lib.rs" => {}
        other => segs.push(other.trim_end_matches(".rs").to_string()),
    }
    segs
}

/// The paths a file names: each as absolute module segments (after `crate`), with the line.
fn named_paths(
    code: &[char],
    module: &[String],
    children: &BTreeSet<String>,
) -> Vec<(Vec<String>, usize)> {
    let lines = line_of(code);
    // Inline `mod name { … }` blocks shift what `super` and `self` mean inside them.
    let mut inline: Vec<(usize, usize, String)> = Vec::new();
    for i in 0..code.len() {
        if ident_at(code, i).as_deref() == Some("mod") {
            let j = skip_ws(code, i + 3);
            if let Some(name) = ident_at(code, j) {
                let k = skip_ws(code, j + name.chars().count());
                if code.get(k) == Some(&'{') {
                    let end = matching_brace(code, k).expect("unbalanced braces");
                    inline.push((k, end, name));
                }
            }
        }
    }
    let scope = |i: usize| -> Vec<String> {
        let mut m = module.to_vec();
        for (s, e, name) in &inline {
            if *s < i && i < *e {
                m.push(name.clone());
            }
        }
        m
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < code.len() {
        let Some(first) = ident_at(code, i) else {
            i += 1;
            continue;
        };
        let after = i + first.chars().count();
        let preceded_by_path = i >= 2 && code[i - 1] == ':' && code[i - 2] == ':';
        let starts_path = code.get(after) == Some(&':') && code.get(after + 1) == Some(&':');
        let base: Option<Vec<String>> = if preceded_by_path || !starts_path {
            None
        } else {
            match first.as_str() {
                "crate" => Some(Vec::new()),
                "self" => Some(scope(i)),
                "super" => {
                    let mut m = scope(i);
                    m.pop();
                    Some(m)
                }
                // A child module named without a prefix (in `mod.rs` or `lib.rs`).
                c if scope(i) == module && children.contains(c) => {
                    let mut m = module.to_vec();
                    m.push(c.to_string());
                    Some(m)
                }
                _ => None,
            }
        };
        match base {
            Some(base) => {
                let (paths, end) = parse_use_tree(code, after + 2, base);
                for p in paths {
                    out.push((p, lines[i]));
                }
                i = end.max(after);
            }
            None => i = after,
        }
    }
    out
}

/// Parses the rest of a path after `prefix::` at `i`: segments, `super` steps and `{…}`
/// groups. Returns every leaf path and the index after the tree.
fn parse_use_tree(
    code: &[char],
    mut i: usize,
    mut prefix: Vec<String>,
) -> (Vec<Vec<String>>, usize) {
    loop {
        i = skip_ws(code, i);
        if code.get(i) == Some(&'{') {
            let mut out = Vec::new();
            i += 1;
            loop {
                i = skip_ws(code, i);
                match code.get(i) {
                    Some('}') => return (out, i + 1),
                    Some(',') => i += 1,
                    None => return (out, i),
                    _ => {
                        let (paths, end) = parse_use_tree(code, i, prefix.clone());
                        out.extend(paths);
                        if end == i {
                            i += 1;
                        } else {
                            i = end;
                        }
                    }
                }
            }
        }
        let Some(seg) = ident_at(code, i) else {
            return (vec![prefix], i); // `*` or the end of the path
        };
        i += seg.chars().count();
        match seg.as_str() {
            "super" => {
                prefix.pop();
            }
            "self" => {}
            _ => prefix.push(seg),
        }
        if code.get(i) == Some(&':') && code.get(i + 1) == Some(&':') {
            i += 2;
        } else {
            return (vec![prefix], i);
        }
    }
}

/// The source file a module path resolves to: its longest prefix that is a module file.
fn resolve<'a>(
    path: &[String],
    files: &'a BTreeMap<Vec<String>, String>,
) -> Option<&'a Vec<String>> {
    (0..=path.len())
        .rev()
        .find_map(|n| files.get_key_value(&path[..n]).map(|(k, _)| k))
}

/// Edges between the children of each module: level → (from, to) → where (file:line).
type Levels = BTreeMap<String, BTreeMap<(String, String), String>>;

fn import_graph() -> Levels {
    let files: BTreeMap<Vec<String>, String> = source_files()
        .into_iter()
        .filter(|f| f != Path::new("src/main.rs"))
        .map(|f| (module_path(&f), f.display().to_string()))
        .collect();
    let mut levels: Levels = BTreeMap::new();
    for (module, file) in &files {
        let children: BTreeSet<String> = files
            .keys()
            .filter(|k| k.len() == module.len() + 1 && k.starts_with(module))
            .map(|k| k[module.len()].clone())
            .collect();
        let code: Vec<char> = blank_non_code(&std::fs::read_to_string(file).unwrap())
            .chars()
            .collect();
        for (path, line) in named_paths(&code, module, &children) {
            let Some(target) = resolve(&path, &files) else {
                continue; // an external crate item or a re-export at the root
            };
            // The edge at every level both files are under, between their children there.
            for depth in 0..=module.len().min(target.len()) {
                if module[..depth] != target[..depth] {
                    break;
                }
                let node =
                    |m: &Vec<String>| m.get(depth).cloned().unwrap_or_else(|| "mod.rs".into());
                let (a, b) = (node(module), node(target));
                if a != b {
                    levels
                        .entry(module[..depth].join("::"))
                        .or_default()
                        .entry((a, b))
                        .or_insert_with(|| format!("{file}:{line}"));
                }
            }
        }
    }
    levels
}

/// Strongly connected components with more than one node (Tarjan).
fn cycles(edges: &BTreeSet<(String, String)>) -> Vec<Vec<String>> {
    let nodes: BTreeSet<&String> = edges.iter().flat_map(|(a, b)| [a, b]).collect();
    let nodes: Vec<&String> = nodes.into_iter().collect();
    let idx = |n: &String| nodes.iter().position(|m| *m == n).unwrap();
    let adj: Vec<Vec<usize>> = nodes
        .iter()
        .map(|n| {
            edges
                .iter()
                .filter(|(a, _)| a == *n)
                .map(|(_, b)| idx(b))
                .collect()
        })
        .collect();
    struct T<'a> {
        adj: &'a [Vec<usize>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn visit(t: &mut T, v: usize) {
        t.index[v] = Some(t.next);
        t.low[v] = t.next;
        t.next += 1;
        t.stack.push(v);
        t.on[v] = true;
        for &w in &t.adj[v].clone() {
            match t.index[w] {
                None => {
                    visit(t, w);
                    t.low[v] = t.low[v].min(t.low[w]);
                }
                Some(iw) if t.on[w] => t.low[v] = t.low[v].min(iw),
                _ => {}
            }
        }
        if Some(t.low[v]) == t.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = t.stack.pop().unwrap();
                t.on[w] = false;
                comp.push(w);
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                t.out.push(comp);
            }
        }
    }
    let n = nodes.len();
    let mut t = T {
        adj: &adj,
        index: vec![None; n],
        low: vec![0; n],
        on: vec![false; n],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..n {
        if t.index[v].is_none() {
            visit(&mut t, v);
        }
    }
    t.out
        .into_iter()
        .map(|c| {
            let mut names: Vec<String> = c.into_iter().map(|v| nodes[v].clone()).collect();
            names.sort();
            names
        })
        .collect()
}

#[test]
fn the_module_import_graph_has_no_cycles() {
    let levels = import_graph();
    let mut found = Vec::new();
    let mut used = BTreeSet::new();
    for (level, edges) in &levels {
        let name = if level.is_empty() { "crate" } else { level };
        let mut kept = BTreeSet::new();
        for ((a, b), at) in edges {
            let exempt = CYCLE_EXEMPTIONS
                .iter()
                .position(|(l, f, t, _)| l == level && f == a && t == b);
            eprintln!(
                "{name}: {a} → {b}  ({at}){}",
                if exempt.is_some() { "  [exempt]" } else { "" }
            );
            match exempt {
                Some(e) => {
                    used.insert(e);
                }
                None => {
                    kept.insert((a.clone(), b.clone()));
                }
            }
        }
        for cycle in cycles(&kept) {
            let detail: Vec<String> = edges
                .iter()
                .filter(|((a, b), _)| cycle.contains(a) && cycle.contains(b))
                .filter(|((a, b), _)| kept.contains(&(a.clone(), b.clone())))
                .map(|((a, b), at)| format!("    {a} → {b} at {at}"))
                .collect();
            found.push(format!(
                "in {name}: {}\n{}",
                cycle.join(", "),
                detail.join("\n")
            ));
        }
    }
    assert!(found.is_empty(), "import cycles:\n{}", found.join("\n"));
    let stale: Vec<String> = CYCLE_EXEMPTIONS
        .iter()
        .enumerate()
        .filter(|(i, _)| !used.contains(i))
        .map(|(_, (l, f, t, _))| format!("level `{l}`: {f} → {t}"))
        .collect();
    assert!(
        stale.is_empty(),
        "CYCLE_EXEMPTIONS lists edges that no longer exist; remove:\n{}",
        stale.join("\n")
    );
}

#[test]
fn the_path_parser_finds_groups_super_and_children() {
    let text = "use super::spec::{Metric, Spec};\nuse crate::{a::b, c::{self, d}};\nfn f() { crate::e::g(); x::y(); }\nmod tests { use super::*; }\n";
    let code: Vec<char> = blank_non_code(text).chars().collect();
    let module = vec!["m".to_string(), "n".to_string()];
    let children: BTreeSet<String> = ["x".to_string()].into();
    let got: Vec<String> = named_paths(&code, &module, &children)
        .into_iter()
        .map(|(p, line)| format!("{line}:{}", p.join("::")))
        .collect();
    assert_eq!(
        got,
        [
            "1:m::spec::Metric",
            "1:m::spec::Spec",
            "2:a::b",
            "2:c",
            "2:c::d",
            "3:e::g",
            "3:m::n::x::y",
            "4:m::n",
        ]
    );
}

#[test]
fn cycles_are_found() {
    let e = |v: &[(&str, &str)]| -> BTreeSet<(String, String)> {
        v.iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
    };
    assert!(cycles(&e(&[("a", "b"), ("b", "c")])).is_empty());
    assert_eq!(
        cycles(&e(&[("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")])),
        vec![vec!["a".to_string(), "b".into(), "c".into()]]
    );
}
