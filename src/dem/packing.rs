//! Packings as the engine takes them: grain radii, centre positions and the periodic cell.
//! Reading and writing packing files (YADE's text format among them) is `crate::packing`'s;
//! `crate::packing::Packing::to_engine` gives this view.

use super::math::Vec3;

/// Grains and the periodic cell of a packing.
#[derive(Clone, Debug, PartialEq)]
pub struct Packing {
    /// Radii [m].
    pub radii: Vec<f64>,
    /// Centre positions [m].
    pub positions: Vec<Vec3>,
    /// Edge lengths of the periodic box [m].
    pub cell_size: Vec3,
}

impl Packing {
    /// Checks counts, signs and finiteness.
    pub fn validate(&self) -> Result<(), String> {
        if self.radii.is_empty() {
            return Err("packing has no grains".into());
        }
        if self.radii.len() != self.positions.len() {
            return Err(format!(
                "{} radii but {} positions",
                self.radii.len(),
                self.positions.len()
            ));
        }
        let c = self.cell_size;
        if !(c.x > 0.0 && c.y > 0.0 && c.z > 0.0 && c.is_finite()) {
            return Err(format!(
                "cell lengths must be positive and finite, got {c:?}"
            ));
        }
        for (i, (&r, p)) in self.radii.iter().zip(&self.positions).enumerate() {
            if !(r > 0.0 && r.is_finite()) {
                return Err(format!("grain {i}: radius must be positive, got {r}"));
            }
            if !p.is_finite() {
                return Err(format!("grain {i}: position not finite"));
            }
        }
        Ok(())
    }

    /// Number of grains.
    pub fn len(&self) -> usize {
        self.radii.len()
    }

    /// True when the packing has no grains.
    pub fn is_empty(&self) -> bool {
        self.radii.is_empty()
    }

    /// Void ratio (cell volume over solid volume, minus one).
    pub fn void_ratio(&self) -> f64 {
        let vs: f64 = self
            .radii
            .iter()
            .map(|&r| super::grains::sphere_volume(r))
            .sum();
        self.cell_size.x * self.cell_size.y * self.cell_size.z / vs - 1.0
    }

    /// The same packing with the grains reordered along a Morton (Z-order) curve of their
    /// wrapped positions, so grains near each other in space are near each other in memory.
    /// The force loop then finds neighbours in cache; on large packings this is worth tens of
    /// percent. Returns the packing and, for each new index, the original grain index.
    pub fn spatially_sorted(&self) -> (Packing, Vec<usize>) {
        let c = self.cell_size;
        let key = |p: &Vec3| -> u64 {
            let mut k = 0u64;
            let q: Vec<u64> = (0..3)
                .map(|a| {
                    let s = p[a] / c[a];
                    let s = s - s.floor();
                    ((s * 1024.0) as u64).min(1023)
                })
                .collect();
            for bit in (0..10).rev() {
                for qa in q.iter().rev() {
                    k = (k << 1) | ((qa >> bit) & 1);
                }
            }
            k
        };
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_by_key(|&i| (key(&self.positions[i]), i));
        let p = Packing {
            radii: order.iter().map(|&i| self.radii[i]).collect(),
            positions: order.iter().map(|&i| self.positions[i]).collect(),
            cell_size: self.cell_size,
        };
        (p, order)
    }

    /// The periodic packing repeated `n[a]` times along each axis (a valid periodic packing of
    /// `n0 n1 n2` times the grains; used to test how the cost scales with the grain count).
    pub fn tile(&self, n: [usize; 3]) -> Packing {
        let mut radii = Vec::new();
        let mut positions = Vec::new();
        for kz in 0..n[2] {
            for ky in 0..n[1] {
                for kx in 0..n[0] {
                    let s = Vec3::new(
                        kx as f64 * self.cell_size.x,
                        ky as f64 * self.cell_size.y,
                        kz as f64 * self.cell_size.z,
                    );
                    for (p, &r) in self.positions.iter().zip(&self.radii) {
                        positions.push(*p + s);
                        radii.push(r);
                    }
                }
            }
        }
        Packing {
            radii,
            positions,
            cell_size: self
                .cell_size
                .mul_elem(Vec3::new(n[0] as f64, n[1] as f64, n[2] as f64)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spatial_sort_is_a_permutation_that_groups_neighbours() {
        let p = Packing {
            radii: vec![0.01; 64],
            positions: (0..64)
                .map(|k| {
                    Vec3::new(
                        (k * 37 % 64) as f64 / 64.0,
                        (k * 11 % 64) as f64 / 64.0,
                        (k * 5 % 64) as f64 / 64.0,
                    )
                })
                .collect(),
            cell_size: Vec3::splat(1.0),
        };
        p.validate().unwrap();
        let (q, order) = p.spatially_sorted();
        let mut seen = order.clone();
        seen.sort();
        assert_eq!(seen, (0..64).collect::<Vec<_>>());
        for (k, &i) in order.iter().enumerate() {
            assert_eq!(q.positions[k], p.positions[i]);
        }
        // Consecutive grains are closer on average after sorting.
        let mean_step = |pk: &Packing| -> f64 {
            pk.positions
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .sum::<f64>()
                / 63.0
        };
        assert!(mean_step(&q) < 0.7 * mean_step(&p));
    }

    #[test]
    fn tiling_keeps_void_ratio() {
        let p = Packing {
            radii: vec![0.2],
            positions: vec![Vec3::splat(0.5)],
            cell_size: Vec3::splat(1.0),
        };
        let t = p.tile([2, 1, 3]);
        assert_eq!(t.len(), 6);
        assert!((t.void_ratio() - p.void_ratio()).abs() < 1e-12);
    }
}
