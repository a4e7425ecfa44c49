//! Find where a key was written, to point a validation error at `file:line:col` or `--set`.

use std::path::Path;

/// "FILE:LINE:COL: KEY: MSG", or "--set ARG: KEY: MSG" when an override supplied the value.
pub fn describe(path: &Path, text: &str, sets: &[String], key: &str, msg: &str) -> String {
    // The last --set that wrote this key or a section above or below it wins.
    if let Some(set) = sets.iter().rev().find(|s| {
        let k = s.split_once('=').map(|(k, _)| k.trim()).unwrap_or("");
        k == key || key.starts_with(&format!("{k}.")) || k.starts_with(&format!("{key}."))
    }) {
        return format!("--set {set}: {key}: {msg}");
    }
    // A configuration read back from a run's record has no text of its own to point into.
    if text.is_empty() {
        return format!("{}: {key}: {msg}", path.display());
    }
    let parts: Vec<&str> = key.split('.').collect();
    // Point at the deepest part of the key that is written in the file.
    for depth in (1..=parts.len()).rev() {
        if let Some((line, col)) = find_key(text, &parts[..depth]) {
            return format!("{}:{line}:{col}: {key}: {msg}", path.display());
        }
    }
    format!(
        "{}: {key}: {msg} (the value is a default; set it in the file)",
        path.display()
    )
}

/// Line and column (1-based) of the block-style mapping key at `path`, if written.
fn find_key(text: &str, path: &[&str]) -> Option<(usize, usize)> {
    let mut stack: Vec<(usize, String)> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split(" #").next().unwrap_or(raw);
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') || trimmed.starts_with('-') {
            continue;
        }
        let indent = line.len() - trimmed.len();
        let Some((k, _)) = trimmed.split_once(':') else {
            continue;
        };
        let k = k.trim().trim_matches('"').trim_matches('\'');
        while stack.last().is_some_and(|(i, _)| *i >= indent) {
            stack.pop();
        }
        stack.push((indent, k.to_string()));
        if stack.len() == path.len() && stack.iter().zip(path).all(|((_, a), b)| a == b) {
            return Some((n + 1, indent + 1));
        }
    }
    None
}

/// Where a YAML mistake really is, when the parser noticed it on another line.
#[derive(Debug, PartialEq)]
pub struct Culprit {
    /// 1-based line and column.
    pub line: usize,
    pub col: usize,
    /// What is wrong there, in words.
    pub what: String,
}

/// A line without its comment (a `#` at the start or after a blank, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut prev = ' ';
    for (i, c) in line.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            // A quote opens a quoted scalar only where a scalar starts ("it's" is plain).
            None if (c == '\'' || c == '"') && (prev.is_whitespace() || ":[{,".contains(prev)) => {
                quote = Some(c)
            }
            None if c == '#' && prev.is_whitespace() => return &line[..i],
            None => {}
        }
        prev = c;
    }
    line
}

/// The YAML parser stops where the text stops making sense, which is often a line after the
/// mistake: an unclosed `[` is noticed at the next `key:`, a line indented too far is read as
/// more of the value above it. Given the line the parser (or the schema) reported, find the
/// line to fix: a flow collection still open there, a more indented line after a `key: value`
/// line, or the keys of a `key:` line that are not indented under it.
pub fn yaml_culprit(text: &str, reported: usize) -> Option<Culprit> {
    let lines: Vec<&str> = text.lines().collect();
    unclosed(&lines, reported).or_else(|| misindented(&lines, reported))
}

/// A `[` or `{` opened before line `reported` and never closed, or a quote opened before it
/// that runs over lines which look like `key:` lines (YAML lets both span lines, so the
/// parser only stops at what follows). A list that spans lines and closes is not one.
fn unclosed(lines: &[&str], reported: usize) -> Option<Culprit> {
    let mut open: Vec<(char, usize, usize)> = Vec::new();
    // The open quote: its character, line and column, and whether it swallowed a `key:` line.
    let mut quote: Option<(char, usize, usize, bool)> = None;
    for (n, raw) in lines.iter().enumerate() {
        if n + 1 == reported {
            if let Some((q, line, col, true)) = quote {
                return Some(Culprit {
                    line,
                    col,
                    what: format!(
                        "unclosed {q}: the quoted text opened here runs on to line {reported}"
                    ),
                });
            }
        }
        if let Some((_, _, _, swallowed)) = &mut quote {
            *swallowed |= looks_like_key(raw);
        }
        let mut prev = ' ';
        for (col, c) in raw.chars().enumerate() {
            match quote {
                Some((q, ..)) if c == q => quote = None,
                Some(_) => {}
                // A quote opens a quoted scalar only where a scalar starts ("it's" is plain).
                None if (c == '\'' || c == '"')
                    && (prev.is_whitespace() || ":[{,".contains(prev)) =>
                {
                    quote = Some((c, n + 1, col + 1, false))
                }
                None if c == '#' && prev.is_whitespace() => break,
                None if c == '[' || c == '{' => open.push((c, n + 1, col + 1)),
                None if c == ']' || c == '}' => {
                    open.pop();
                }
                None => {}
            }
            prev = c;
        }
    }
    let (c, line, col) = *open.first().filter(|(_, line, _)| *line < reported)?;
    let (what, close) = if c == '[' {
        ("list", ']')
    } else {
        ("mapping", '}')
    };
    Some(Culprit {
        line,
        col,
        what: format!("unclosed '{c}': this {what} has no closing '{close}'"),
    })
}

/// True for a line that starts like a block mapping key (`name:` then a blank or the end).
fn looks_like_key(line: &str) -> bool {
    let t = line.trim_start();
    let key_len = t
        .find(|c: char| !(c.is_ascii_alphanumeric() || "_.-".contains(c)))
        .unwrap_or(t.len());
    key_len > 0
        && t[key_len..].starts_with(':')
        && t[key_len + 1..]
            .chars()
            .next()
            .is_none_or(|c| c.is_whitespace())
}

/// The line after `reported` when its indentation is what went wrong.
fn misindented(lines: &[&str], reported: usize) -> Option<Culprit> {
    let at = strip_comment(lines.get(reported.checked_sub(1)?)?);
    let content = at.trim_start();
    let indent = at.len() - content.len();
    let (key, value) = content.split_once(':')?;
    let (key, value) = (key.trim(), value.trim());
    if key.is_empty() || key.starts_with('-') || value.starts_with(['|', '>']) {
        return None;
    }
    let (n, next) = lines
        .iter()
        .enumerate()
        .skip(reported)
        .map(|(n, l)| (n, strip_comment(l)))
        .find(|(_, l)| !l.trim().is_empty())?;
    let next_indent = next.len() - next.trim_start().len();
    // A tab in the indentation is its own mistake, which the parser names on its line.
    if at[..indent].contains('\t') || next[..next_indent].contains('\t') {
        return None;
    }
    let next_key = next.trim().split(':').next().unwrap_or("").trim();
    let what = if !value.is_empty() && next_indent > indent {
        format!(
            "indented more than `{key}` on line {reported}, so YAML reads it as more of that key's value; indent `{next_key}` like the keys beside it"
        )
    } else if value.is_empty() && next_indent <= indent {
        format!(
            "the keys of `{key}:` (line {reported}) go on the lines after it, indented more; `{next_key}` is not, so `{key}` is left empty"
        )
    } else {
        return None;
    };
    Some(Culprit {
        line: n + 1,
        col: next_indent + 1,
        what,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_mistakes_are_found_where_they_are() {
        let t = "a:\n  b: [1, 2\n  c: 3\n";
        let c = yaml_culprit(t, 3).unwrap();
        assert_eq!((c.line, c.col), (2, 6), "{c:?}");
        assert!(c.what.starts_with("unclosed '['"), "{c:?}");
        let t = "a:\n  b: 1 # note\n   c: 3\nd: 4\n";
        let c = yaml_culprit(t, 2).unwrap();
        assert_eq!((c.line, c.col), (3, 4), "{c:?}");
        assert!(c.what.contains("indented more than `b`"), "{c:?}");
        let t = "a:\nb: 1\n  c: 2\n";
        let c = yaml_culprit(t, 1).unwrap();
        assert_eq!((c.line, c.col), (2, 1), "{c:?}");
        assert!(c.what.contains("`a` is left empty"), "{c:?}");
        let t = "a:\n  b: \"x\n  c: 3\n  d: \"y\"\n";
        let c = yaml_culprit(t, 4).unwrap();
        assert_eq!((c.line, c.col), (2, 6), "{c:?}");
        assert!(c.what.starts_with("unclosed \""), "{c:?}");
        // Nothing to add where the parser is right: a bad value on a well-indented line, a
        // list closed on its line or on a later one, a '#' inside quotes, a quoted text over
        // two lines, a tab.
        assert_eq!(yaml_culprit("a: [1,\n  x]\nb: 3\n", 2), None);
        assert_eq!(yaml_culprit("a: \"one\n  two\"\nb: [\n", 3), None);
        assert_eq!(yaml_culprit("a:\n\tb: 1\n  c: 2\n", 2), None);
        assert_eq!(yaml_culprit("a:\n  b: x\n  c: 3\n", 2), None);
        assert_eq!(yaml_culprit("a: [1, 2]\nb: 3\n", 2), None);
        assert_eq!(yaml_culprit("a: \"x # [\"\nb: 3\n", 2), None);
    }

    #[test]
    fn finds_nested_keys() {
        let t = "a:\n  b: 1\n  c:\n    d: 2\ne: 3\n";
        assert_eq!(find_key(t, &["a", "c", "d"]), Some((4, 5)));
        assert_eq!(find_key(t, &["e"]), Some((5, 1)));
        assert_eq!(find_key(t, &["a", "d"]), None);
    }
}
