//! No function in `src/` outside tests is longer than [`MAX_LINES`] lines (issue 16: long
//! functions hid their seams). The scanner is a small lexer, not a parser: it blanks out
//! comments, strings (also raw and byte strings) and char literals, so that the braces
//! left are the code's own, then measures every `fn` item (free, method or nested) from
//! the line of its `fn` keyword to the line of its closing brace. Items behind
//! `#[cfg(test)]`, and module files declared `#[cfg(test)] mod x;`, are skipped.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The longest a function in `src/` may be, in lines (the issue's limit).
const MAX_LINES: usize = 150;

/// One `fn` item: its name, the line of its `fn` keyword (1-based) and its length in lines.
#[derive(Debug, Clone, PartialEq)]
struct FnItem {
    name: String,
    line: usize,
    lines: usize,
}

/// What one file holds: its functions outside tests and the test-only module files it
/// declares (`#[cfg(test)] mod x;`), by module name.
#[derive(Debug, Default)]
struct Scan {
    fns: Vec<FnItem>,
    test_mods: Vec<String>,
}

fn is_ident(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// Blanks `b[from..to]` except its newlines, so line numbers survive.
fn blank(out: &mut [u8], from: usize, to: usize) {
    let to = to.min(out.len());
    for c in &mut out[from..to] {
        if *c != b'\n' {
            *c = b' ';
        }
    }
}

/// The source with comments, strings and char literals blanked (newlines kept).
fn mask(src: &str) -> Vec<u8> {
    let b = src.as_bytes();
    let mut out = b.to_vec();
    let n = b.len();
    let at = |i: usize| if i < n { b[i] } else { 0 };
    let mut i = 0;
    while i < n {
        let prev_ident = i > 0 && is_ident(b[i - 1]);
        if b[i] == b'/' && at(i + 1) == b'/' {
            let end = b[i..].iter().position(|&c| c == b'\n').map_or(n, |p| i + p);
            blank(&mut out, i, end);
            i = end;
        } else if b[i] == b'/' && at(i + 1) == b'*' {
            // Block comments nest in Rust.
            let (mut j, mut depth) = (i + 2, 1);
            while j < n && depth > 0 {
                if b[j] == b'/' && at(j + 1) == b'*' {
                    depth += 1;
                    j += 2;
                } else if b[j] == b'*' && at(j + 1) == b'/' {
                    depth -= 1;
                    j += 2;
                } else {
                    j += 1;
                }
            }
            blank(&mut out, i, j);
            i = j;
        } else if !prev_ident && (b[i] == b'r' || (b[i] == b'b' && at(i + 1) == b'r')) {
            // r"..", r#".."#, br".." (a raw identifier r#name is code).
            let mut j = if b[i] == b'b' { i + 2 } else { i + 1 };
            let hashes = b[j..].iter().take_while(|&&c| c == b'#').count();
            j += hashes;
            if at(j) != b'"' {
                i += 1;
                continue;
            }
            let mut k = j + 1;
            let end = loop {
                if k >= n {
                    break n;
                }
                if b[k] == b'"' && (1..=hashes).all(|h| at(k + h) == b'#') {
                    break k + 1 + hashes;
                }
                k += 1;
            };
            blank(&mut out, i, end);
            i = end;
        } else if b[i] == b'"' {
            let mut j = i + 1;
            while j < n && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            blank(&mut out, i, j + 1);
            i = j + 1;
        } else if b[i] == b'\'' {
            // A char literal ('x', '\n', '\u{7b}', '{') or a lifetime/label ('a, 'static).
            let end = if at(i + 1) == b'\\' {
                let mut j = i + 3;
                while j < n && b[j] != b'\'' {
                    j += 1;
                }
                Some(j + 1)
            } else {
                let len = src[i + 1..].chars().next().map_or(1, char::len_utf8);
                (at(i + 1 + len) == b'\'').then_some(i + 2 + len)
            };
            match end {
                Some(e) => {
                    blank(&mut out, i, e);
                    i = e;
                }
                None => i += 1,
            }
        } else {
            i += 1;
        }
    }
    out
}

/// The index just past the brace matching the `{` at `open`.
fn close_of(m: &[u8], open: usize) -> usize {
    let mut depth = 0usize;
    for (k, &c) in m.iter().enumerate().skip(open) {
        match c {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return k + 1;
                }
            }
            _ => {}
        }
    }
    m.len()
}

/// From `from`, the end of an item's head: the first `{` or `;` outside parentheses and
/// brackets; with `in_list`, also a `,` or an unmatched `}` (the end of a field, arm or
/// statement). Angle brackets are not counted (`->` would unbalance them), so `,` ends
/// only heads that are not items.
fn head_end(m: &[u8], from: usize, in_list: bool) -> Option<(usize, u8)> {
    let mut depth = 0i32;
    for (k, &c) in m.iter().enumerate().skip(from) {
        match c {
            b'(' | b'[' => depth += 1,
            b')' | b']' => depth -= 1,
            b'{' | b';' if depth == 0 => return Some((k, c)),
            b',' | b'}' if depth == 0 && in_list => return Some((k, c)),
            _ => {}
        }
    }
    None
}

/// Whether the code from `from` (after an attribute) is an item (`fn`, `mod`, `impl`…,
/// maybe behind further attributes and qualifiers) rather than a field or a statement.
fn is_item(m: &[u8], from: usize) -> bool {
    const QUALIFIERS: [&str; 6] = ["pub", "crate", "const", "async", "unsafe", "extern"];
    const ITEMS: [&str; 11] = [
        "fn",
        "mod",
        "impl",
        "struct",
        "enum",
        "trait",
        "use",
        "static",
        "type",
        "union",
        "macro_rules",
    ];
    let mut i = from;
    loop {
        while i < m.len() && (m[i].is_ascii_whitespace() || m[i] == b')' || m[i] == b'(') {
            i += 1;
        }
        if m[i..].starts_with(b"#[") {
            i += m[i..]
                .iter()
                .position(|&c| c == b']')
                .map_or(m.len() - i, |p| p + 1);
            continue;
        }
        let Some((word, end)) = ident_at(m, i) else {
            return false;
        };
        if ITEMS.contains(&word.as_str()) {
            return true;
        }
        // `const X: T = …;` is an item too, and so is `const fn`.
        if word == "const" && !ident_at(m, end).is_some_and(|(w, _)| w == "fn") {
            return true;
        }
        if !QUALIFIERS.contains(&word.as_str()) {
            return false;
        }
        i = end;
    }
}

fn line_of(m: &[u8], at: usize) -> usize {
    1 + m[..at].iter().filter(|&&c| c == b'\n').count()
}

/// The identifier starting at or after `from` (skipping white space), and its end.
fn ident_at(m: &[u8], from: usize) -> Option<(String, usize)> {
    let mut i = from;
    while i < m.len() && m[i].is_ascii_whitespace() {
        i += 1;
    }
    if m[i..].starts_with(b"r#") {
        i += 2;
    }
    let start = i;
    if i >= m.len() || !(m[i].is_ascii_alphabetic() || m[i] == b'_') {
        return None;
    }
    while i < m.len() && is_ident(m[i]) {
        i += 1;
    }
    Some((String::from_utf8_lossy(&m[start..i]).into_owned(), i))
}

/// Every `fn` item of `src` outside `#[cfg(test)]` items, and its test-only module files.
fn scan(src: &str) -> Scan {
    let m = mask(src);
    let mut scan = Scan::default();
    // Byte ranges of `#[cfg(test)]` items.
    let mut skipped: Vec<(usize, usize)> = Vec::new();
    let attr = b"#[cfg(test)]";
    let mut i = 0;
    while let Some(p) = m[i..].windows(attr.len()).position(|w| w == attr) {
        let start = i + p;
        let after = start + attr.len();
        match head_end(&m, after, !is_item(&m, after)) {
            Some((k, b'{')) => skipped.push((start, close_of(&m, k))),
            Some((k, b';')) => {
                // `#[cfg(test)] mod name;`: the module's file is test code.
                let head = String::from_utf8_lossy(&m[after..k]).into_owned();
                let words: Vec<&str> = head.split_whitespace().collect();
                if let Some(w) = words.iter().position(|&w| w == "mod") {
                    if let Some(name) = words.get(w + 1) {
                        scan.test_mods.push(name.to_string());
                    }
                }
            }
            _ => {}
        }
        i = after;
    }
    let mut i = 0;
    while let Some(p) = m[i..].windows(2).position(|w| w == b"fn") {
        let at = i + p;
        i = at + 2;
        let bounded = (at == 0 || !is_ident(m[at - 1])) && !is_ident(*m.get(at + 2).unwrap_or(&0));
        if !bounded || skipped.iter().any(|&(a, b)| a <= at && at < b) {
            continue;
        }
        // `fn(u8) -> u8` is a type, `fn $name` a macro pattern: neither has a name here.
        let Some((name, after)) = ident_at(&m, at + 2) else {
            continue;
        };
        if let Some((k, b'{')) = head_end(&m, after, false) {
            let end = close_of(&m, k);
            let line = line_of(&m, at);
            scan.fns.push(FnItem {
                name,
                line,
                lines: line_of(&m, end - 1) - line + 1,
            });
        }
    }
    scan
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// Every function of `src/` outside tests, with its file.
fn src_functions() -> Vec<(PathBuf, FnItem)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    let mut scans = Vec::new();
    let mut test_files = BTreeSet::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let s = scan(&text);
        // A module declared in `a/mod.rs` or `a/lib.rs`/`main.rs` lives beside it; one
        // declared in `a/b.rs` lives in `a/b/`.
        let stem = f.file_stem().unwrap().to_string_lossy();
        let dir = if ["mod", "lib", "main"].contains(&stem.as_ref()) {
            f.parent().unwrap().to_path_buf()
        } else {
            f.with_extension("")
        };
        for name in &s.test_mods {
            test_files.insert(dir.join(format!("{name}.rs")));
            test_files.insert(dir.join(name).join("mod.rs"));
        }
        scans.push((f.clone(), s));
    }
    let mut out = Vec::new();
    for (f, s) in scans {
        if test_files.contains(&f) {
            continue;
        }
        let rel = f.strip_prefix(&root).unwrap().to_path_buf();
        out.extend(s.fns.into_iter().map(|item| (rel.clone(), item)));
    }
    out
}

#[test]
fn no_function_in_src_is_over_the_limit() {
    let all = src_functions();
    // The scanner must see the code base, not an empty set (a broken walk would pass).
    assert!(
        all.len() > 500,
        "only {} functions found in src/",
        all.len()
    );
    let mut long: Vec<_> = all.iter().filter(|(_, f)| f.lines > MAX_LINES).collect();
    long.sort_by_key(|(_, f)| std::cmp::Reverse(f.lines));
    let list: Vec<String> = long
        .iter()
        .map(|(p, f)| format!("{}:{} {} {} lines", p.display(), f.line, f.name, f.lines))
        .collect();
    assert!(
        list.is_empty(),
        "{} function(s) in src/ over {MAX_LINES} lines:\n{}",
        list.len(),
        list.join("\n")
    );
}

/// A synthetic source: `long_one` spans exactly `body + 2` lines and holds every literal
/// that could fool a brace counter; a longer function in a `#[cfg(test)]` module and a
/// `#[cfg(test)]` method are skipped.
fn synthetic(body: usize) -> String {
    let tricky = [
        r#"    let s = "{ \" {";"#,
        r##"    let r = r#"} "{ "#;"##,
        "    let c = '{'; let d = '\\''; let e = '\\u{7b}';",
        "    let l: &'static str = \"}\"; // }",
        "    /* { /* nested } */ { */",
        "    let b = b'}'; let bs = b\"{\"; let br = br\"{{\";",
        "    let f: fn(u8) -> u8 = |x| x; 'outer: loop { break 'outer; }",
    ];
    let mut s = String::from("//! fn in a comment {\nstruct S;\n");
    s.push_str("pub fn long_one<'a>(x: &'a [u8; 4]) -> usize {\n");
    for k in 0..body {
        s.push_str(tricky.get(k).copied().unwrap_or("    let _ = 1;"));
        s.push('\n');
    }
    s.push_str("}\n");
    s.push_str("impl S {\n    fn short(&self) -> Result<(), Vec<u8>> {\n");
    s.push_str("        fn inner() {}\n        Ok(())\n    }\n");
    s.push_str("    #[cfg(test)]\n    fn test_only(&self) {\n    }\n}\n");
    s.push_str("trait T {\n    fn declared(&self);\n}\n");
    s.push_str("struct F {\n    #[cfg(test)]\n    x: Vec<u8>,\n    y: u8,\n}\n");
    s.push_str("fn after_field(a: u8, b: u8) -> (u8, u8) {\n    (a, b)\n}\n");
    s.push_str("#[cfg(test)]\nmod helpers;\n");
    s.push_str("#[cfg(test)]\nmod tests {\n    fn huge() {\n");
    s.push_str(&"        let _ = 2;\n".repeat(300));
    s.push_str("    }\n}\n");
    s
}

#[test]
fn scanner_measures_functions_through_literals_and_skips_tests() {
    let s = scan(&synthetic(149));
    let names: Vec<(&str, usize, usize)> = s
        .fns
        .iter()
        .map(|f| (f.name.as_str(), f.line, f.lines))
        .collect();
    assert_eq!(
        names,
        [
            ("long_one", 3, 151),
            ("short", 155, 4),
            ("inner", 156, 1),
            ("after_field", 171, 3)
        ],
        "functions found"
    );
    assert_eq!(s.test_mods, ["helpers"]);
    // 150 lines is allowed, 151 is not: the limit is inclusive.
    let at_limit = scan(&synthetic(148));
    assert_eq!(at_limit.fns[0].lines, 150);
    assert!(at_limit.fns[0].lines <= MAX_LINES && s.fns[0].lines > MAX_LINES);
}

#[test]
fn scanner_masks_literals_but_keeps_lines() {
    let src = "let a = \"{\n}\"; let c = '\"'; let l = 'a; /* \" */ x";
    let m = String::from_utf8(mask(src)).unwrap();
    assert_eq!(
        m.matches('\n').count(),
        1,
        "newline inside the string kept: {m:?}"
    );
    assert!(
        !m.contains('{') && !m.contains('}') && !m.contains('"'),
        "{m:?}"
    );
    assert!(m.contains("'a;") && m.ends_with(" x"), "{m:?}");
}
