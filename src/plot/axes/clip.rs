//! Clipping of polylines to a panel's axes (plotters draws outside the plotting area otherwise).

use super::Axis;

/// Clips a polyline (plotting coordinates) to the axes' rectangle, returning the visible pieces.
pub(super) fn clip_polyline(points: &[(f64, f64)], x: &Axis, y: &Axis) -> Vec<Vec<(f64, f64)>> {
    let mut pieces = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    if points.len() == 1 {
        let p = points[0];
        if x.contains(p.0) && y.contains(p.1) {
            pieces.push(vec![p]);
        }
        return pieces;
    }
    for w in points.windows(2) {
        match clip_segment(w[0], w[1], x, y) {
            Some((a, b)) => {
                if current.last() != Some(&a) {
                    if current.len() > 1 {
                        pieces.push(std::mem::take(&mut current));
                    }
                    current.clear();
                    current.push(a);
                }
                current.push(b);
            }
            None => {
                if current.len() > 1 {
                    pieces.push(std::mem::take(&mut current));
                }
                current.clear();
            }
        }
    }
    if current.len() > 1 {
        pieces.push(current);
    }
    pieces
}

/// Liang-Barsky clipping of one segment to the axes' rectangle.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    x: &Axis,
    y: &Axis,
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0: f64 = 0.0;
    let mut t1: f64 = 1.0;
    let checks = [
        (-dx, a.0 - x.lo),
        (dx, x.hi - a.0),
        (-dy, a.1 - y.lo),
        (dy, y.hi - a.1),
    ];
    for (p, q) in checks {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    let at = |t: f64| (a.0 + t * dx, a.1 + t * dy);
    // Keep the exact endpoints when untouched so consecutive segments join.
    let start = if t0 == 0.0 { a } else { at(t0) };
    let end = if t1 == 1.0 { b } else { at(t1) };
    Some((start, end))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_inside_and_cuts_at_the_frame() {
        let x = Axis::fixed("x", 0.0, 10.0);
        let y = Axis::fixed("y", 0.0, 1.0);
        let pieces = clip_polyline(&[(1.0, 0.5), (5.0, 2.0), (9.0, 0.5)], &x, &y);
        assert_eq!(pieces.len(), 2, "{pieces:?}");
        assert!(pieces.iter().flatten().all(|p| p.1 <= 1.0 + 1e-12));
        let inside = clip_polyline(&[(1.0, 0.1), (2.0, 0.2), (3.0, 0.3)], &x, &y);
        assert_eq!(inside, vec![vec![(1.0, 0.1), (2.0, 0.2), (3.0, 0.3)]]);
    }
}
