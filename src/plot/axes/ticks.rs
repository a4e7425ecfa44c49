//! Tick labels: short decimals, scientific notation for large or small values, powers of ten
//! on log axes.

/// A linear tick label: plain decimals in a readable range, scientific notation otherwise.
pub(crate) fn number_label(v: f64, span: f64) -> String {
    if v.abs() <= 1e-9 * span.abs() {
        return "0".to_string();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{:.2e}", v);
        return trim_mantissa(&s);
    }
    trim_zeros(&format!("{:.6}", v))
}

/// "1.50e7" -> "1.5e7", "2.00e-4" -> "2e-4".
fn trim_mantissa(s: &str) -> String {
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{}", trim_zeros(m), e),
        None => s.to_string(),
    }
}

/// Strips trailing zeros of a decimal and a trailing point ("2.500" -> "2.5", "3.000" -> "3").
fn trim_zeros(s: &str) -> String {
    if !s.contains('.') {
        return s.to_string();
    }
    let t = s.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" || t.is_empty() {
        "0".to_string()
    } else {
        t.to_string()
    }
}

/// Tick label for a log10 coordinate: "10⁹", or "3.2×10⁸" between decades.
pub(crate) fn power_of_ten_label(p: f64) -> String {
    let k = p.floor();
    let mantissa = 10f64.powf(p - k);
    let exponent = superscript(k as i64);
    if (p - p.round()).abs() < 1e-6 {
        format!("10{}", superscript(p.round() as i64))
    } else if mantissa >= 9.95 {
        format!("10{}", superscript(k as i64 + 1))
    } else {
        format!("{}×10{}", trim_zeros(&format!("{:.1}", mantissa)), exponent)
    }
}

fn superscript(n: i64) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if n < 0 {
        s.push('⁻');
    }
    for c in n.unsigned_abs().to_string().chars() {
        if let Some(d) = c.to_digit(10) {
            s.push(DIGITS[d as usize]);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short_and_exact() {
        assert_eq!(number_label(0.30000000000000004, 1.0), "0.3");
        assert_eq!(number_label(25.0, 100.0), "25");
        assert_eq!(number_label(-1.5e-17, 1.0), "0");
        assert_eq!(number_label(1.5e7, 1e7), "1.5e7");
        assert_eq!(power_of_ten_label(9.0), "10⁹");
        assert_eq!(power_of_ten_label(-3.0), "10⁻³");
        assert_eq!(power_of_ten_label(8.5), "3.2×10⁸");
    }
}
