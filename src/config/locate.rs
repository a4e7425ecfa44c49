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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_nested_keys() {
        let t = "a:\n  b: 1\n  c:\n    d: 2\ne: 3\n";
        assert_eq!(find_key(t, &["a", "c", "d"]), Some((4, 5)));
        assert_eq!(find_key(t, &["e"]), Some((5, 1)));
        assert_eq!(find_key(t, &["a", "d"]), None);
    }
}
