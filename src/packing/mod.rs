//! A packing: grain radii and centres in a periodic box. Plain data shared by `prepare`, the
//! stage files and YADE's text format; the DEM engine builds its state from it.

pub mod cloud;
pub mod yade_text;

use std::f64::consts::PI;

/// How a packing was densified by the DEM after the cloud was made (absent: a loose cloud).
#[derive(Clone, Debug, PartialEq)]
pub struct Densification {
    /// Void ratio reached at the preparation stress.
    pub void_ratio: f64,
    /// Preparation stress, Pa.
    pub stress_pa: f64,
    /// Friction angle (deg) of each friction-reduction cycle, in order.
    pub friction_history_deg: Vec<f64>,
    /// DEM steps spent.
    pub dem_steps: u64,
}

/// Spheres in a periodic, rectangular cell `[0, L)^3` (positions need not be wrapped).
#[derive(Clone, Debug, PartialEq)]
pub struct Packing {
    /// Grain radii, m.
    pub radii: Vec<f64>,
    /// Grain centres, m.
    pub positions: Vec<[f64; 3]>,
    /// Cell edge lengths, m.
    pub cell_size_m: [f64; 3],
    /// Seed of the generator (0 when read from elsewhere).
    pub seed: u64,
    /// Where the packing came from, in words.
    pub origin: String,
    pub densification: Option<Densification>,
}

impl Packing {
    /// The DEM engine's view of this packing (radii, centres, cell; no provenance).
    pub fn to_engine(&self) -> crate::dem::packing::Packing {
        let [x, y, z] = self.cell_size_m;
        crate::dem::packing::Packing {
            radii: self.radii.clone(),
            positions: self
                .positions
                .iter()
                .map(|q| crate::dem::math::Vec3::new(q[0], q[1], q[2]))
                .collect(),
            cell_size: crate::dem::math::Vec3::new(x, y, z),
        }
    }

    pub fn grains(&self) -> usize {
        self.radii.len()
    }

    pub fn cell_volume_m3(&self) -> f64 {
        self.cell_size_m.iter().product()
    }

    pub fn solid_volume_m3(&self) -> f64 {
        self.radii.iter().map(|r| 4.0 / 3.0 * PI * r * r * r).sum()
    }

    /// Porosity n = 1 - V_solid / V_cell (overlaps ignored).
    pub fn porosity(&self) -> f64 {
        1.0 - self.solid_volume_m3() / self.cell_volume_m3()
    }

    /// Void ratio e = n / (1 - n).
    pub fn void_ratio(&self) -> f64 {
        let n = self.porosity();
        n / (1.0 - n)
    }

    /// Largest overlap between two grains relative to the smaller radius, with periodic
    /// images, and the pair. O(N) through a cell grid.
    pub fn max_overlap_ratio(&self) -> (f64, Option<(usize, usize)>) {
        let grid = cloud::Grid::new(
            self.cell_size_m,
            self.radii.iter().cloned().fold(0.0, f64::max),
        );
        let mut grid = grid;
        for (i, p) in self.positions.iter().enumerate() {
            grid.insert(i, *p);
        }
        let mut worst = (0.0, None);
        for i in 0..self.grains() {
            grid.for_neighbours(
                self.positions[i],
                |j, d2| {
                    if j <= i {
                        return;
                    }
                    let sum = self.radii[i] + self.radii[j];
                    if d2 < sum * sum {
                        let ratio = (sum - d2.sqrt()) / self.radii[i].min(self.radii[j]);
                        if ratio > worst.0 {
                            worst = (ratio, Some((i, j)));
                        }
                    }
                },
                &self.positions,
            );
        }
        worst
    }
}
