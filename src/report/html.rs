//! HTML pages from minijinja templates with escaping on by default: text from runs,
//! scenes and claims cannot break the page; only the plot module's SVG (which escapes
//! its own text) is marked safe in the templates.

use crate::base::io::OutputError;
use serde::Serialize;

/// The style every report shares.
pub const STYLE: &str = include_str!("templates/style.css");

/// Macros every template may call: `spans(s)` and `block(b)` for [`Span`]s and
/// [`Block`]s.
const MACROS: &str = include_str!("templates/macros.html");

/// Render `template` (HTML, after [`MACROS`]) with `ctx`; `name` for error messages.
pub fn render<S: Serialize>(name: &str, template: &str, ctx: S) -> Result<String, OutputError> {
    let mut env = minijinja::Environment::new();
    // The macros' definitions leave no blank lines before the doctype.
    env.set_trim_blocks(true);
    env.set_lstrip_blocks(true);
    // Names ending in .html are auto-escaped.
    let file = format!("{name}.html");
    let bad = |e: minijinja::Error| OutputError::Invalid {
        path: file.clone(),
        msg: format!("template: {e:#}"),
    };
    let text = format!("{MACROS}{template}");
    env.add_template_owned(file.clone(), text).map_err(bad)?;
    env.add_global("style", minijinja::Value::from_safe_string(STYLE.into()));
    env.get_template(&file)
        .map_err(bad)?
        .render(ctx)
        .map_err(bad)
}

/// Inline Markdown: `**bold**` and `` `code` `` runs of a line.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Span {
    pub text: String,
    pub bold: bool,
    pub code: bool,
}

/// A block of the Markdown reports, for the templates.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Block {
    H2 {
        text: Vec<Span>,
    },
    H3 {
        text: Vec<Span>,
    },
    P {
        text: Vec<Span>,
    },
    Ul {
        items: Vec<Vec<Span>>,
    },
    /// `bad` rows hold a "**beyond**" cell.
    Table {
        head: Vec<Vec<Span>>,
        rows: Vec<Row>,
    },
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Row {
    pub cells: Vec<Vec<Span>>,
    pub bad: bool,
}

pub fn spans(t: &str) -> Vec<Span> {
    let mut out = vec![];
    let (mut bold, mut code) = (false, false);
    let mut cur = String::new();
    let mut it = t.chars().peekable();
    let mut flush = |cur: &mut String, bold: bool, code: bool| {
        if !cur.is_empty() {
            out.push(Span {
                text: std::mem::take(cur),
                bold,
                code,
            });
        }
    };
    while let Some(ch) = it.next() {
        if ch == '*' && it.peek() == Some(&'*') && !code {
            it.next();
            flush(&mut cur, bold, code);
            bold = !bold;
        } else if ch == '`' {
            flush(&mut cur, bold, code);
            code = !code;
        } else {
            cur.push(ch);
        }
    }
    flush(&mut cur, bold, code);
    out
}

/// The subset of Markdown the reports write (headings, paragraphs, `- ` lists, pipe
/// tables) as blocks. The `# ` title is left out: the page has its own.
pub fn blocks(md: &str) -> Vec<Block> {
    let mut out: Vec<Block> = vec![];
    let mut table: Option<(Vec<Vec<Span>>, Vec<Row>)> = None;
    let mut list: Option<Vec<Vec<Span>>> = None;
    for line in md.lines() {
        let l = line.trim();
        if l.starts_with('|') {
            if l.starts_with("|---") {
                continue;
            }
            let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            match &mut table {
                None => table = Some((cells.iter().map(|c| spans(c)).collect(), vec![])),
                Some((_, rows)) => rows.push(Row {
                    bad: cells.iter().any(|c| c.contains("**beyond**")),
                    cells: cells.iter().map(|c| spans(c)).collect(),
                }),
            }
            continue;
        }
        if let Some((head, rows)) = table.take() {
            out.push(Block::Table { head, rows });
        }
        if let Some(item) = l.strip_prefix("- ") {
            list.get_or_insert_with(Vec::new).push(spans(item));
            continue;
        }
        if let Some(items) = list.take() {
            out.push(Block::Ul { items });
        }
        if let Some(h) = l.strip_prefix("### ") {
            out.push(Block::H3 { text: spans(h) });
        } else if let Some(h) = l.strip_prefix("## ") {
            out.push(Block::H2 { text: spans(h) });
        } else if l.starts_with("# ") || l.is_empty() {
        } else {
            out.push(Block::P { text: spans(l) });
        }
    }
    if let Some((head, rows)) = table {
        out.push(Block::Table { head, rows });
    }
    if let Some(items) = list {
        out.push(Block::Ul { items });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_blocks_keep_tables_lists_and_inline_marks() {
        let b = blocks("# t\n\n## A `x`\n\n| a | b |\n|---|---|\n| **beyond** | <i> |\n\n- one\n- two\n\ntext\n");
        assert_eq!(b.len(), 4);
        assert!(matches!(&b[1], Block::Table { rows, .. } if rows.len() == 1 && rows[0].bad));
        assert!(matches!(&b[2], Block::Ul { items } if items.len() == 2));
        let Block::H2 { text } = &b[0] else { panic!() };
        assert!(text[1].code && text[1].text == "x");
    }

    #[test]
    fn templates_escape_by_default() {
        let h = render(
            "t",
            "<p>{{ x }}</p>{{ svg|safe }}",
            serde_json::json!({"x": "<script>", "svg": "<svg></svg>"}),
        )
        .unwrap();
        assert_eq!(h, "<p>&lt;script&gt;</p><svg></svg>");
    }
}
