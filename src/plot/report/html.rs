//! HTML building blocks: escaping, number formats and tables.

/// Escapes text for HTML element content and quoted attribute values.
pub(crate) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

/// A value with 4 significant digits: plain decimals between 0.001 and 10^6, scientific
/// notation outside ("2.512e9"); trailing zeros dropped; "n/a" for NaN.
pub(crate) fn num(v: f64) -> String {
    if v.is_nan() {
        return "n/a".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "inf".into() } else { "-inf".into() };
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e6).contains(&a) {
        let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
        trim(&format!("{v:.decimals$}"))
    } else {
        let s = format!("{v:.3e}");
        match s.split_once('e') {
            Some((m, e)) => format!("{}e{e}", trim(m)),
            None => s,
        }
    }
}

/// A value with a fixed number of decimals (log evidences compare by differences).
pub(crate) fn fixed(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        num(v)
    }
}

/// Seconds, with hours/minutes beside when long: "7384 s (2 h 3 min)".
pub(crate) fn seconds(s: f64) -> String {
    if !s.is_finite() {
        return num(s);
    }
    let base = format!("{} s", num(s));
    if s >= 3600.0 {
        let m = (s / 60.0).round() as u64;
        format!("{base} ({} h {} min)", m / 60, m % 60)
    } else if s >= 120.0 {
        format!("{base} ({:.1} min)", s / 60.0)
    } else {
        base
    }
}

fn trim(s: &str) -> String {
    if !s.contains('.') {
        return s.to_string();
    }
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// An HTML table: header cells and rows of already-escaped cell HTML.
pub(crate) fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut out = String::from("<table>\n<thead><tr>");
    for h in header {
        out.push_str(&format!("<th>{}</th>", escape(h)));
    }
    out.push_str("</tr></thead>\n<tbody>\n");
    for row in rows {
        out.push_str("<tr>");
        for cell in row {
            out.push_str(&format!("<td>{cell}</td>"));
        }
        out.push_str("</tr>\n");
    }
    out.push_str("</tbody>\n</table>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn number_formats() {
        assert_eq!(num(0.3127), "0.3127");
        assert_eq!(num(28.43), "28.43");
        assert_eq!(num(2.512e9), "2.512e9");
        assert_eq!(num(2.5e9), "2.5e9");
        assert_eq!(num(-1.0e-5), "-1e-5");
        assert_eq!(num(1500.0), "1500");
        assert_eq!(num(0.1), "0.1");
        assert_eq!(num(f64::NAN), "n/a");
        assert_eq!(fixed(-1234.5678, 2), "-1234.57");
        assert_eq!(seconds(7384.0), "7384 s (2 h 3 min)");
        assert_eq!(seconds(30.0), "30 s");
        assert_eq!(
            escape("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }
}
