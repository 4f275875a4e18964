//! Layering of `src/`: no import cycle between files, and no folder (or top-level
//! module) importing one of a higher layer. The table below is the one statement of the
//! layers; the README's layout section mirrors it (checked here, one line per unit).
//!
//! What counts as an import: `use` trees and paths in code (`crate::…`, `super::…`,
//! `self::…`, a child module's name, `nutcracker::…` from the binary, and `crate::…`
//! paths in string attributes such as serde's `deserialize_with`), resolved to the file
//! that defines the module. Items under `#[cfg(test)]` and test-only module files are
//! left out: tests may reach up. `mod x;` declarations are structure, not imports; a
//! path through a `pub use` counts as a use of the file that defines the item.
//!
//! Cycles are counted between all files, a folder's `mod.rs` and its children included.
//! A `mod.rs` may re-export a child's item (`pub use sim::Simulation`) without that being
//! an import of the child: the re-export is an edge only if the face itself uses the name,
//! and a path through it counts as a use of the child that defines the item, not of the
//! face. So a child may use its face's own items (`super::EngineError`) as long as the
//! face does not use the child's; what both need lives in a file below them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// One layer: the units (a folder under `src/`, a top-level file, `lib` for the crate
/// root, `main` for the binary) and why they sit there. Bottom first; a unit may import
/// its own layer and any layer below, never one above.
pub struct Layer {
    pub name: &'static str,
    pub units: &'static [&'static str],
}

pub const LAYERS: &[Layer] = &[
    // State and I/O every stage shares: `Frame`, atomic writes and JSON, provenance
    // (machine, git, clock), the stop flag and the engine sessions a second signal kills;
    // `lib` holds only the module list, `VERSION` and the `interrupt` re-export.
    Layer {
        name: "base",
        units: &["lib", "base"],
    },
    // Pure numerics on series (block errors, τ_int, drift): the EDMD's automatic warm-up
    // tests stationarity, so they sit below it rather than in observe/.
    Layer {
        name: "stats",
        units: &["stats"],
    },
    // The validated scene, its limits and its initial state (a function of the scene).
    Layer {
        name: "scene",
        units: &["scene"],
    },
    Layer {
        name: "physics",
        units: &["physics"],
    },
    Layer {
        name: "edmd",
        units: &["engine"],
    },
    Layer {
        name: "observe",
        units: &["observe"],
    },
    Layer {
        name: "dem",
        units: &["engines"],
    },
    Layer {
        name: "compare",
        units: &["compare"],
    },
    // The SVG plotter is drawn on by reports only; run outputs and comparison reports.
    Layer {
        name: "report",
        units: &["plot", "report"],
    },
    // One run into a directory, and the compare harness that plans and runs them.
    Layer {
        name: "orchestration",
        units: &["run", "harness"],
    },
    Layer {
        name: "studies",
        units: &["cost", "sweep", "reproduce", "bench", "soak", "calibrate"],
    },
    Layer {
        name: "cli",
        units: &["main"],
    },
];

// ---------------------------------------------------------------------------------------
// Tokens.

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    Path, // `::`
    Punct(char),
}

fn is_ident_start(c: char) -> bool {
    c.is_alphabetic() || c == '_'
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// A string literal's content that is itself a path (serde's `deserialize_with`).
fn path_in_string(s: &str) -> Option<Vec<Tok>> {
    let first = s.split("::").next()?;
    if !(s.contains("::") && matches!(first, "crate" | "super" | "self")) {
        return None;
    }
    if !s.chars().all(|c| is_ident(c) || c == ':') {
        return None;
    }
    let mut out = Vec::new();
    for (i, seg) in s.split("::").enumerate() {
        if i > 0 {
            out.push(Tok::Path);
        }
        out.push(Tok::Ident(seg.to_string()));
    }
    Some(out)
}

/// Rust source to tokens: comments dropped, string and char literals dropped (unless a
/// string is a path), lifetimes dropped.
fn tokenize(src: &str) -> Vec<Tok> {
    let c: Vec<char> = src.chars().collect();
    let mut t: Vec<Tok> = Vec::new();
    let mut i = 0;
    let at = |k: usize| c.get(k).copied().unwrap_or('\0');
    // Bracket depth inside an attribute: strings there may name paths.
    let mut attr = 0;
    while i < c.len() {
        let ch = c[i];
        if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if ch == '"'
            || (matches!(ch, 'r' | 'b')
                && (at(i + 1) == '"' || (at(i + 1) == '#' && matches!(at(i + 2), '"' | '#'))))
            || (ch == 'b' && at(i + 1) == 'r' && matches!(at(i + 2), '"' | '#'))
        {
            // Ordinary, raw (r#"…"#), byte and raw byte strings.
            let mut raw = false;
            while c[i] != '"' && c[i] != '#' {
                raw |= c[i] == 'r';
                i += 1;
            }
            let mut hashes = 0;
            while c[i] == '#' {
                hashes += 1;
                i += 1;
            }
            raw |= hashes > 0;
            i += 1; // opening quote
            let start = i;
            loop {
                if i >= c.len() {
                    break;
                }
                if !raw && c[i] == '\\' {
                    i += 2;
                    continue;
                }
                if c[i] == '"' && (0..hashes).all(|h| at(i + 1 + h) == '#') {
                    break;
                }
                i += 1;
            }
            let s: String = c[start..i.min(c.len())].iter().collect();
            i += 1 + hashes;
            if let Some(p) = path_in_string(&s).filter(|_| attr > 0) {
                t.extend(p);
            }
        } else if ch == '\'' {
            if at(i + 1) == '\\' {
                // Escaped char literal.
                i += 2;
                while i < c.len() && c[i] != '\'' {
                    i += 1;
                }
                i += 1;
            } else if at(i + 2) == '\'' {
                i += 3; // 'x'
            } else {
                i += 1; // lifetime: its name follows as an identifier, harmless
                while i < c.len() && is_ident(c[i]) {
                    i += 1;
                }
            }
        } else if ch == 'r' && at(i + 1) == '#' && is_ident_start(at(i + 2)) {
            i += 2; // raw identifier
        } else if is_ident_start(ch) {
            let s = i;
            while i < c.len() && is_ident(c[i]) {
                i += 1;
            }
            t.push(Tok::Ident(c[s..i].iter().collect()));
        } else if ch.is_ascii_digit() {
            while i < c.len() && (is_ident(c[i])) {
                i += 1;
            }
        } else if ch == ':' && at(i + 1) == ':' {
            t.push(Tok::Path);
            i += 2;
        } else {
            if ch == '[' {
                let n = t.len();
                let after_hash = is_p(t.last(), '#')
                    || (is_p(t.last(), '!') && n >= 2 && is_p(t.get(n - 2), '#'));
                if attr > 0 || after_hash {
                    attr += 1;
                }
            } else if ch == ']' && attr > 0 {
                attr -= 1;
            }
            t.push(Tok::Punct(ch));
            i += 1;
        }
    }
    t
}

fn is_p(t: Option<&Tok>, ch: char) -> bool {
    t == Some(&Tok::Punct(ch))
}

fn ident(t: Option<&Tok>) -> Option<&str> {
    match t {
        Some(Tok::Ident(s)) => Some(s),
        _ => None,
    }
}

/// End (exclusive) of the attribute `#[…]` or `#![…]` starting at `i`, if one starts there.
fn attr_end(t: &[Tok], i: usize) -> Option<usize> {
    if !is_p(t.get(i), '#') {
        return None;
    }
    let mut j = i + 1;
    if is_p(t.get(j), '!') {
        j += 1;
    }
    if !is_p(t.get(j), '[') {
        return None;
    }
    let mut depth = 0;
    while j < t.len() {
        match t[j] {
            Tok::Punct('[') => depth += 1,
            Tok::Punct(']') => {
                depth -= 1;
                if depth == 0 {
                    return Some(j + 1);
                }
            }
            _ => {}
        }
        j += 1;
    }
    None
}

fn is_cfg_test(attr: &[Tok]) -> bool {
    let words: Vec<&Tok> = attr.iter().filter(|t| !is_p(Some(t), '!')).collect();
    words.len() == 7
        && ident(Some(words[2])) == Some("cfg")
        && ident(Some(words[4])) == Some("test")
}

/// End (exclusive) of the item, statement, field or expression starting at `i`: a `;`
/// or `,` at depth 0, a closer that would leave it, or a braced block closing at depth 0
/// (unless `else` follows).
fn item_end(t: &[Tok], mut i: usize) -> usize {
    let mut depth = 0i32;
    while i < t.len() {
        match t[i] {
            Tok::Punct('(' | '[' | '{') => depth += 1,
            Tok::Punct(')' | ']') if depth == 0 => return i,
            Tok::Punct('}') if depth == 0 => return i,
            Tok::Punct(')' | ']') => depth -= 1,
            Tok::Punct('}') => {
                depth -= 1;
                if depth == 0 && ident(t.get(i + 1)) != Some("else") {
                    return i + 1;
                }
            }
            Tok::Punct(';' | ',') if depth == 0 => return i + 1,
            _ => {}
        }
        i += 1;
    }
    i
}

/// Tokens with every `#[cfg(test)]` item removed, and the names of test-only child
/// modules declared as `mod x;`. `None` if the whole file is `#![cfg(test)]`.
fn strip_tests(t: &[Tok]) -> Option<(Vec<Tok>, BTreeSet<String>)> {
    let mut out = Vec::new();
    let mut test_mods = BTreeSet::new();
    let mut i = 0;
    while i < t.len() {
        let Some(e) = attr_end(t, i) else {
            out.push(t[i].clone());
            i += 1;
            continue;
        };
        if !is_cfg_test(&t[i..e]) {
            out.extend_from_slice(&t[i..e]);
            i = e;
            continue;
        }
        if is_p(t.get(i + 1), '!') {
            return None;
        }
        let mut j = e;
        while let Some(e2) = attr_end(t, j) {
            j = e2;
        }
        let end = item_end(t, j);
        // `mod name;` possibly behind `pub` / `pub(crate)`.
        let item: Vec<&Tok> = t[j..end].iter().collect();
        if let Some(k) = item.iter().position(|x| ident(Some(x)) == Some("mod")) {
            if let (Some(name), true) = (
                ident(item.get(k + 1).copied()),
                is_p(item.get(k + 2).copied(), ';'),
            ) {
                test_mods.insert(name.to_string());
            }
        }
        i = end;
    }
    Some((out, test_mods))
}

// ---------------------------------------------------------------------------------------
// Modules and references.

/// Module path from the crate root; the binary's modules live under `main`.
type ModPath = Vec<String>;

fn show(m: &[String]) -> String {
    if m.is_empty() {
        "lib".into()
    } else {
        m.join("::")
    }
}

/// Expand a `use` tree (the tokens between `use` and `;`, without `::`) into its paths,
/// each with the name it binds (`as` honoured; `x::{self}` is `x`; a glob binds `*`).
fn expand_use(t: &[Tok], prefix: &[String], out: &mut Vec<(Vec<String>, String)>) {
    // Split at top-level commas.
    let mut parts: Vec<&[Tok]> = Vec::new();
    let (mut depth, mut s) = (0, 0);
    for (k, x) in t.iter().enumerate() {
        match x {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => depth -= 1,
            Tok::Punct(',') if depth == 0 => {
                parts.push(&t[s..k]);
                s = k + 1;
            }
            _ => {}
        }
    }
    parts.push(&t[s..]);
    for part in parts {
        let mut path = prefix.to_vec();
        let mut alias = None;
        let mut braced = false;
        let mut k = 0;
        while k < part.len() {
            match &part[k] {
                Tok::Ident(w) if w == "as" => {
                    alias = ident(part.get(k + 1)).map(str::to_string);
                    break;
                }
                Tok::Ident(w) if w == "self" && k + 1 == part.len() && !path.is_empty() => {}
                Tok::Ident(w) => path.push(w.clone()),
                Tok::Punct('*') => alias = Some("*".into()),
                Tok::Punct('{') => {
                    let inner = &part[k + 1..part.len() - 1];
                    expand_use(inner, &path, out);
                    braced = true;
                    break;
                }
                _ => {}
            }
            k += 1;
        }
        if !braced
            && !path.is_empty()
            && (path.len() > prefix.len()
                || alias.is_some()
                || part.iter().any(|x| ident(Some(x)) == Some("self")))
        {
            let name = alias.unwrap_or_else(|| path.last().unwrap().clone());
            out.push((path, name));
        }
    }
}

/// One source file as a module.
struct FileMod {
    path: ModPath,
    file: PathBuf,
    /// Tokens without test items.
    toks: Vec<Tok>,
}

/// The crate's file modules, found by following `mod x;` from `lib.rs` and `main.rs`.
/// `files` maps a path relative to the source root to its text. Returns the modules and
/// the files reached only as test modules.
fn modules(files: &BTreeMap<PathBuf, String>) -> (Vec<FileMod>, BTreeSet<PathBuf>) {
    let mut mods = Vec::new();
    let mut tests = BTreeSet::new();
    let mut todo: Vec<(ModPath, PathBuf, bool)> = vec![
        (vec![], PathBuf::from("lib.rs"), false),
        (vec!["main".into()], PathBuf::from("main.rs"), false),
    ];
    while let Some((mp, file, test_only)) = todo.pop() {
        let Some(text) = files.get(&file) else {
            continue;
        };
        let toks = tokenize(text);
        let stripped = strip_tests(&toks);
        let test_only = test_only || stripped.is_none();
        let (live, test_mods) = stripped.unwrap_or_default();
        // Children of a mod.rs / lib.rs / main.rs live beside it; of x.rs, in x/.
        let stem = file.file_stem().unwrap().to_string_lossy().to_string();
        let dir = if matches!(stem.as_str(), "mod" | "lib" | "main") {
            file.parent().unwrap().to_path_buf()
        } else {
            file.with_extension("")
        };
        let all = if test_only { &toks } else { &live };
        let mut depth = 0;
        for (k, x) in all.iter().enumerate() {
            match x {
                Tok::Punct('{') => depth += 1,
                Tok::Punct('}') => depth -= 1,
                Tok::Ident(w) if w == "mod" && depth == 0 => {
                    if let (Some(name), true) = (ident(all.get(k + 1)), is_p(all.get(k + 2), ';')) {
                        let mut child = mp.clone();
                        child.push(name.to_string());
                        let a = dir.join(format!("{name}.rs"));
                        let f = if files.contains_key(&a) {
                            a
                        } else {
                            dir.join(name).join("mod.rs")
                        };
                        todo.push((child, f, test_only));
                    }
                }
                _ => {}
            }
        }
        for name in &test_mods {
            let a = dir.join(format!("{name}.rs"));
            let f = if files.contains_key(&a) {
                a
            } else {
                dir.join(name).join("mod.rs")
            };
            let mut child = mp.clone();
            child.push(name.clone());
            todo.push((child, f, true));
        }
        if test_only {
            tests.insert(file);
        } else {
            mods.push(FileMod {
                path: mp,
                file,
                toks: live,
            });
        }
    }
    (mods, tests)
}

/// A reference found in a file: the scope it sits in, the path as written, and for a
/// `pub use` the name it re-exports.
struct Ref {
    here: ModPath,
    path: Vec<String>,
    reexport: Option<String>,
}

/// The references of one file (inline `mod x { … }` nest the scope).
fn refs(m: &FileMod) -> Vec<Ref> {
    let mut scope: Vec<(ModPath, i32)> = vec![(m.path.clone(), 0)];
    let mut depth = 0;
    let t = &m.toks;
    let mut out = Vec::new();
    let mut i = 0;
    while i < t.len() {
        let here = scope.last().unwrap().0.clone();
        match &t[i] {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => {
                depth -= 1;
                if scope.len() > 1 && scope.last().unwrap().1 == depth {
                    scope.pop();
                }
            }
            Tok::Ident(w) if w == "mod" => {
                if let (Some(name), true) = (ident(t.get(i + 1)), is_p(t.get(i + 2), '{')) {
                    let mut p = here.clone();
                    p.push(name.to_string());
                    scope.push((p, depth));
                }
            }
            Tok::Ident(w) if w == "use" => {
                // `pub use` or `pub(…) use` re-exports.
                let public = ident(t.get(i.wrapping_sub(1))) == Some("pub")
                    || (is_p(t.get(i.wrapping_sub(1)), ')')
                        && (2..6).any(|k| ident(t.get(i.wrapping_sub(k))) == Some("pub")));
                let s = i + 1;
                let mut e = s;
                while e < t.len() && !is_p(t.get(e), ';') {
                    e += 1;
                }
                let body: Vec<Tok> = t[s..e]
                    .iter()
                    .filter(|x| **x != Tok::Path)
                    .cloned()
                    .collect();
                let mut paths = Vec::new();
                expand_use(&body, &[], &mut paths);
                for (p, name) in paths {
                    out.push(Ref {
                        here: here.clone(),
                        path: p,
                        reexport: public.then_some(name),
                    });
                }
                i = e;
                continue;
            }
            Tok::Ident(_)
                if t.get(i + 1) == Some(&Tok::Path) && (i == 0 || t[i - 1] != Tok::Path) =>
            {
                let mut p = Vec::new();
                let mut k = i;
                while let Some(s) = ident(t.get(k)) {
                    p.push(s.to_string());
                    if t.get(k + 1) != Some(&Tok::Path) {
                        break;
                    }
                    k += 2;
                }
                out.push(Ref {
                    here,
                    path: p,
                    reexport: None,
                });
                i = k + 1;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    out
}

/// Import edges between file modules (`from → {to}`), self edges left out. A path through
/// a `pub use` is followed to the file that defines the item; a `pub use` line itself is
/// an edge only if the file also uses the name it binds (not counting fields and
/// bindings of that name).
fn edges(mods: &[FileMod]) -> BTreeMap<ModPath, BTreeSet<ModPath>> {
    let files: BTreeSet<ModPath> = mods.iter().map(|m| m.path.clone()).collect();
    let absolute = |m: &FileMod, r: &Ref| -> Option<ModPath> {
        let bin = m.path.first().map(String::as_str) == Some("main");
        let p = &r.path;
        let here = &r.here;
        match p[0].as_str() {
            "crate" if bin => Some(
                ["main".to_string()]
                    .into_iter()
                    .chain(p[1..].iter().cloned())
                    .collect(),
            ),
            "crate" => Some(p[1..].to_vec()),
            "nutcracker" if bin => Some(p[1..].to_vec()),
            "self" => Some(here.iter().cloned().chain(p[1..].iter().cloned()).collect()),
            "super" => {
                let mut base = here.clone();
                let mut k = 0;
                while p.get(k).map(String::as_str) == Some("super") {
                    base.pop();
                    k += 1;
                }
                Some(base.into_iter().chain(p[k..].iter().cloned()).collect())
            }
            first => {
                // A child module of the current scope.
                let mut c = here.clone();
                c.push(first.to_string());
                files
                    .iter()
                    .any(|f| f.starts_with(&c))
                    .then(|| here.iter().cloned().chain(p.iter().cloned()).collect())
            }
        }
    };
    let file_of = |abs: &[String]| {
        (0..=abs.len())
            .rev()
            .map(|n| abs[..n].to_vec())
            .find(|q| files.contains(q))
    };
    let all: Vec<(usize, Ref, ModPath)> = mods
        .iter()
        .enumerate()
        .flat_map(|(k, m)| {
            refs(m)
                .into_iter()
                .filter_map(move |r| absolute(m, &r).map(|a| (k, r, a)))
        })
        .collect();
    // Re-exports: (file, name) → the path it stands for. Globs are left as plain edges.
    let mut reexports: BTreeMap<(ModPath, String), ModPath> = BTreeMap::new();
    for (k, r, abs) in &all {
        if let Some(name) = r.reexport.as_ref().filter(|n| *n != "*") {
            if r.here == mods[*k].path {
                reexports.insert((r.here.clone(), name.clone()), abs.clone());
            }
        }
    }
    let resolve = |abs: &ModPath| -> Option<ModPath> {
        let mut abs = abs.clone();
        for _ in 0..16 {
            let f = file_of(&abs)?;
            match abs
                .get(f.len())
                .and_then(|n| reexports.get(&(f.clone(), n.clone())))
            {
                Some(to) if to != &abs[..f.len() + 1] => {
                    abs = to
                        .iter()
                        .cloned()
                        .chain(abs[f.len() + 1..].iter().cloned())
                        .collect();
                }
                _ => return Some(f),
            }
        }
        file_of(&abs)
    };
    let mut g: BTreeMap<ModPath, BTreeSet<ModPath>> =
        files.iter().map(|f| (f.clone(), BTreeSet::new())).collect();
    for (k, r, abs) in &all {
        let m = &mods[*k];
        if let Some(name) = r.reexport.as_ref().filter(|n| *n != "*") {
            // Besides the `pub use` itself; a name before `:` (a field or binding being
            // declared) or after `.` (a field or method) is not the item.
            let t = &m.toks;
            let used = (0..t.len())
                .filter(|&k| {
                    ident(t.get(k)) == Some(name)
                        && !is_p(t.get(k + 1), ':')
                        && !(k > 0 && is_p(t.get(k - 1), '.'))
                })
                .count()
                > 1;
            if !used {
                continue;
            }
        }
        if let Some(to) = resolve(abs) {
            if to != m.path {
                g.get_mut(&m.path).unwrap().insert(to);
            }
        }
    }
    g
}

/// Strongly connected components with more than one member (Tarjan).
fn cycles<N: Ord + Clone>(g: &BTreeMap<N, BTreeSet<N>>) -> Vec<Vec<N>> {
    struct St<N> {
        idx: BTreeMap<N, usize>,
        low: BTreeMap<N, usize>,
        on: BTreeSet<N>,
        stack: Vec<N>,
        out: Vec<Vec<N>>,
    }
    fn visit<N: Ord + Clone>(v: &N, g: &BTreeMap<N, BTreeSet<N>>, s: &mut St<N>) {
        let n = s.idx.len();
        s.idx.insert(v.clone(), n);
        s.low.insert(v.clone(), n);
        s.stack.push(v.clone());
        s.on.insert(v.clone());
        for w in g.get(v).into_iter().flatten() {
            if !s.idx.contains_key(w) {
                visit(w, g, s);
                let l = s.low[w].min(s.low[v]);
                s.low.insert(v.clone(), l);
            } else if s.on.contains(w) {
                let l = s.idx[w].min(s.low[v]);
                s.low.insert(v.clone(), l);
            }
        }
        if s.low[v] == s.idx[v] {
            let mut comp = Vec::new();
            loop {
                let w = s.stack.pop().unwrap();
                s.on.remove(&w);
                comp.push(w.clone());
                if &w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = St {
        idx: BTreeMap::new(),
        low: BTreeMap::new(),
        on: BTreeSet::new(),
        stack: vec![],
        out: vec![],
    };
    for v in g.keys() {
        if !s.idx.contains_key(v) {
            visit(v, g, &mut s);
        }
    }
    s.out
}

/// The unit of a module: its top-level folder or file, `lib` for the root, `main` for
/// everything in the binary.
fn unit(m: &[String]) -> String {
    m.first().cloned().unwrap_or_else(|| "lib".into())
}

/// Everything wrong with the layering of these sources, one line each.
fn problems(files: &BTreeMap<PathBuf, String>, layers: &[Layer]) -> Vec<String> {
    let mut bad = Vec::new();
    let (mods, tests) = modules(files);
    for f in files.keys() {
        if !tests.contains(f) && !mods.iter().any(|m| &m.file == f) {
            bad.push(format!(
                "{}: not reached from lib.rs or main.rs",
                f.display()
            ));
        }
    }
    let g = edges(&mods);
    for c in cycles(&g) {
        let names: Vec<String> = c.iter().map(|m| show(m)).collect();
        let arrows: Vec<String> = c
            .iter()
            .flat_map(|a| {
                g[a].iter()
                    .filter(|b| c.contains(b))
                    .map(move |b| format!("{} → {}", show(a), show(b)))
            })
            .collect();
        bad.push(format!(
            "import cycle between files: {} ({})",
            names.join(" ↔ "),
            arrows.join(", ")
        ));
    }
    let layer_of: BTreeMap<&str, usize> = layers
        .iter()
        .enumerate()
        .flat_map(|(k, l)| l.units.iter().map(move |u| (*u, k)))
        .collect();
    let mut ug: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut seen = BTreeSet::new();
    for (from, tos) in &g {
        let uf = unit(from);
        seen.insert(uf.clone());
        ug.entry(uf.clone()).or_default();
        for to in tos {
            let ut = unit(to);
            if ut != uf {
                ug.get_mut(&uf).unwrap().insert(ut.clone());
            }
            if let (Some(&lf), Some(&lt)) = (layer_of.get(uf.as_str()), layer_of.get(ut.as_str())) {
                if lt > lf {
                    bad.push(format!(
                        "upward import: {} ({}) uses {} ({})",
                        show(from),
                        layers[lf].name,
                        show(to),
                        layers[lt].name
                    ));
                }
            }
        }
    }
    for u in &seen {
        if !layer_of.contains_key(u.as_str()) {
            bad.push(format!("unit `{u}` is in no layer of the table"));
        }
    }
    for u in layer_of.keys() {
        if !seen.contains(*u) {
            bad.push(format!("layer table names `{u}`, which is not in src/"));
        }
    }
    for c in cycles(&ug) {
        bad.push(format!("import cycle between units: {}", c.join(" ↔ ")));
    }
    bad
}

fn read_src(dir: &Path, root: &Path, out: &mut BTreeMap<PathBuf, String>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            read_src(&p, root, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.insert(
                p.strip_prefix(root).unwrap().to_path_buf(),
                std::fs::read_to_string(&p).unwrap(),
            );
        }
    }
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(option_env!("CARGO_MANIFEST_DIR").unwrap_or("."))
}

#[test]
fn layers_point_down_and_files_have_no_cycles() {
    let src = manifest_dir().join("src");
    let mut files = BTreeMap::new();
    read_src(&src, &src, &mut files);
    let bad = problems(&files, LAYERS);
    assert!(
        bad.is_empty(),
        "{} layering problems:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// The README's layout block has one line per unit, starting with the unit's layer.
#[test]
fn readme_layout_mirrors_the_layer_table() {
    let readme = std::fs::read_to_string(manifest_dir().join("README.md")).unwrap();
    let start = readme
        .find("## Layout")
        .expect("README has a Layout section");
    let section = &readme[start..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |e| e + 3)];
    let mut bad = Vec::new();
    for l in LAYERS {
        for u in l.units {
            let tag = match *u {
                "lib" => "src/lib.rs".to_string(),
                "main" => "src/main.rs".to_string(),
                u => format!("src/{u}"),
            };
            let lines: Vec<&str> = section
                .lines()
                .filter(|x| {
                    x.split_whitespace().nth(1).is_some_and(|w| {
                        w == tag || w == format!("{tag}/") || w == format!("{tag}.rs")
                    })
                })
                .collect();
            match lines.as_slice() {
                [one] if one.split_whitespace().next() == Some(l.name) => {}
                [one] => bad.push(format!(
                    "README line for {tag} does not start with its layer `{}`: {one}",
                    l.name
                )),
                [] => bad.push(format!("README layout has no line `{} {tag}…`", l.name)),
                _ => bad.push(format!("README layout has {} lines for {tag}", lines.len())),
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

// ---------------------------------------------------------------------------------------
// The checker on synthetic crates.

fn crate_of(files: &[(&str, &str)]) -> BTreeMap<PathBuf, String> {
    files
        .iter()
        .map(|(p, s)| (PathBuf::from(p), s.to_string()))
        .collect()
}

const TWO: &[Layer] = &[
    Layer {
        name: "low",
        units: &["lib", "a"],
    },
    Layer {
        name: "high",
        units: &["b", "main"],
    },
];

#[test]
fn checker_finds_a_cycle_through_super_and_a_child_path() {
    let files = crate_of(&[
        ("lib.rs", "pub mod a; pub mod b;"),
        ("main.rs", "fn main() { nutcracker::b::go() }"),
        ("a/mod.rs", "pub mod x; pub mod y; pub fn f() { y::g() }"),
        ("a/x.rs", "use super::y::G; // crate::b::not_a_ref\n"),
        (
            "a/y.rs",
            "pub fn g() { let _ = \"crate::b\"; super::x::h(); super::f() }",
        ),
        ("b.rs", "use crate::a::{self, x::H}; pub fn go() {}"),
    ]);
    let bad = problems(&files, TWO);
    // The face and its child, then the siblings, in one strongly connected component.
    assert_eq!(
        bad,
        vec!["import cycle between files: a ↔ a::x ↔ a::y (a → a::y, a::x → a::y, a::y → a, a::y → a::x)".to_string()]
    );
}

#[test]
fn checker_takes_a_faces_reexport_for_no_import_of_the_child() {
    // a/mod.rs re-exports y's items and holds E, which y uses; b and x reach Y through
    // the face. No cycle: the face never uses Y or f itself (E's field `f` is not f).
    let files = crate_of(&[
        ("lib.rs", "pub mod a; pub mod b;"),
        ("main.rs", ""),
        (
            "a/mod.rs",
            "pub mod x; pub mod y; pub use y::{f, Y}; pub struct E { f: u8 } fn g(e: E) -> u8 { e.f }",
        ),
        ("a/x.rs", "use super::Y; fn f(_: Y) {}"),
        ("a/y.rs", "pub struct Y(super::E); pub fn f() {}"),
        ("b.rs", "fn g(_: crate::a::Y) {}"),
    ]);
    let one: &[Layer] = &[Layer {
        name: "all",
        units: &["lib", "a", "b", "main"],
    }];
    assert_eq!(problems(&files, one), Vec::<String>::new());
    // Once the face uses what it re-exports, face and child import each other.
    let mut files = files;
    files.insert(
        "a/mod.rs".into(),
        "pub mod x; pub mod y; pub use y::{f, Y}; pub struct E { f: u8 } fn h() { f() }".into(),
    );
    assert_eq!(
        problems(&files, one),
        vec!["import cycle between files: a ↔ a::y (a → a::y, a::y → a)".to_string()]
    );
}

#[test]
fn checker_finds_an_upward_import_and_skips_test_code() {
    let files = crate_of(&[
        ("lib.rs", "pub mod a; pub mod b;"),
        ("main.rs", "fn main() {}"),
        (
            "a.rs",
            "#[serde(deserialize_with = \"crate::b::de\")] struct S { #[cfg(test)] t: crate::b::T, u: u8 }\n\
             #[cfg(test)] mod tests { use crate::b::*; }\n#[cfg(test)] mod more;",
        ),
        ("a/more.rs", "use crate::b::Z;"),
        ("b.rs", "pub struct Z;"),
    ]);
    let bad = problems(&files, TWO);
    assert_eq!(
        bad,
        vec!["upward import: a (low) uses b (high)".to_string()],
        "{bad:?}"
    );
    // Without the serde path the only reference left is test code: nothing to report.
    let mut files = files;
    files.insert(
        "a.rs".into(),
        "#[cfg(test)] mod tests { use crate::b::*; }\n#[cfg(test)] mod more;".into(),
    );
    assert_eq!(problems(&files, TWO), Vec::<String>::new());
}

#[test]
fn checker_names_stale_table_entries_and_unlisted_units() {
    let files = crate_of(&[
        ("lib.rs", "pub mod a; pub mod c;"),
        ("a.rs", ""),
        ("c.rs", ""),
        ("stray.rs", ""),
    ]);
    let mut bad = problems(&files, TWO);
    bad.sort();
    assert_eq!(
        bad,
        vec![
            "layer table names `b`, which is not in src/".to_string(),
            "layer table names `main`, which is not in src/".to_string(),
            "stray.rs: not reached from lib.rs or main.rs".to_string(),
            "unit `c` is in no layer of the table".to_string(),
        ]
    );
}

#[test]
fn checker_finds_a_cycle_between_units_of_one_layer() {
    let files = crate_of(&[
        ("lib.rs", "pub mod a; pub mod b;"),
        ("main.rs", ""),
        ("a/mod.rs", "pub mod p; pub mod q;"),
        ("a/p.rs", "use crate::lib_only;"),
        ("a/q.rs", "fn f() { crate::b::g() }"),
        ("b.rs", "fn g() { crate::a::p::h() }"),
    ]);
    let one: &[Layer] = &[Layer {
        name: "all",
        units: &["lib", "a", "b", "main"],
    }];
    // a::q → b → a::p: no file cycle, but a ↔ b as units.
    assert_eq!(
        problems(&files, one),
        vec!["import cycle between units: a ↔ b".to_string()]
    );
}
