//! YADE's text packing format, as written by `yade.export.text` / `SpherePack.save`:
//! an optional `##PERIODIC:: lx ly lz` header, then `x y z r` per line (a fifth column, the
//! clump id, is ignored). Lets packings travel between demcal and YADE.

use super::Packing;

/// Parse a YADE text packing; errors name the line and what was expected.
pub fn parse(text: &str, file: &str) -> Result<Packing, String> {
    let mut cell: Option<[f64; 3]> = None;
    let mut radii = Vec::new();
    let mut positions = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let at = || format!("{file}:{}", n + 1);
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(rest) = t.strip_prefix("##PERIODIC::") {
            let v: Vec<f64> = rest
                .split_whitespace()
                .map(|s| s.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| format!("{}: expected three cell sizes after ##PERIODIC::", at()))?;
            if v.len() != 3 || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                return Err(format!(
                    "{}: expected three positive cell sizes after ##PERIODIC::",
                    at()
                ));
            }
            cell = Some([v[0], v[1], v[2]]);
            continue;
        }
        if t.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = t.split_whitespace().collect();
        if cols.len() < 4 {
            return Err(format!(
                "{}: expected `x y z r`, got {} column(s)",
                at(),
                cols.len()
            ));
        }
        let mut v = [0.0; 4];
        for k in 0..4 {
            v[k] = cols[k]
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    format!(
                        "{}: column {}: expected a number, got {:?}",
                        at(),
                        k + 1,
                        cols[k]
                    )
                })?;
        }
        if v[3] <= 0.0 {
            return Err(format!(
                "{}: expected a positive radius, got {}",
                at(),
                v[3]
            ));
        }
        positions.push([v[0], v[1], v[2]]);
        radii.push(v[3]);
    }
    let cell = cell.ok_or_else(|| {
        format!("{file}: no `##PERIODIC:: lx ly lz` header; demcal needs a periodic packing")
    })?;
    if radii.is_empty() {
        return Err(format!("{file}: no spheres"));
    }
    Ok(Packing {
        radii,
        positions,
        cell_size_m: cell,
        seed: 0,
        origin: format!("YADE text packing {file}"),
        densification: None,
    })
}

/// Write a packing in YADE's text format (full precision, so a round trip is exact).
pub fn format(p: &Packing) -> String {
    let mut s = format!(
        "##PERIODIC:: {:?} {:?} {:?}\n",
        p.cell_size_m[0], p.cell_size_m[1], p.cell_size_m[2]
    );
    for (x, r) in p.positions.iter().zip(&p.radii) {
        s.push_str(&format!("{:?} {:?} {:?} {:?} -1\n", x[0], x[1], x[2], r));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let p = Packing {
            radii: vec![0.001, 0.0023456789012345],
            positions: vec![[0.1, 0.2, 0.3], [1.0 / 3.0, 2e-17, 0.05]],
            cell_size_m: [0.5, 0.6, 0.7],
            seed: 0,
            origin: String::new(),
            densification: None,
        };
        let q = parse(&format(&p), "x").unwrap();
        assert_eq!(q.radii, p.radii);
        assert_eq!(q.positions, p.positions);
        assert_eq!(q.cell_size_m, p.cell_size_m);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("##PERIODIC:: 1 1 1\n0 0 0 0.1\n0 0 zero 0.1\n", "p.txt").unwrap_err();
        assert!(e.starts_with("p.txt:3: column 3"), "{e}");
        let e = parse("0 0 0 0.1\n", "p.txt").unwrap_err();
        assert!(e.contains("PERIODIC"), "{e}");
        let e = parse("##PERIODIC:: 1 1\n", "p.txt").unwrap_err();
        assert!(e.starts_with("p.txt:1:"), "{e}");
    }

    #[test]
    fn reads_the_yade_peer_packing_format() {
        let t = "##PERIODIC:: 0.0498652 0.0501316 0.0984383\n0.0609952 0.056128 0.0318311 0.00518192 -1\n";
        let p = parse(t, "x").unwrap();
        assert_eq!(p.grains(), 1);
        assert_eq!(p.cell_size_m, [0.0498652, 0.0501316, 0.0984383]);
        assert_eq!(p.radii[0], 0.00518192);
    }
}
