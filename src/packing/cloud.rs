//! A loose, stress-free polydisperse cloud: radii drawn from a sieve curve, placed by random
//! sequential addition without overlap (periodic images included), reproducible from a seed.

use super::Packing;
use crate::rng::Rng;
use std::f64::consts::PI;

/// What the cloud generator needs (the packings section of pipeline.yaml, in plain numbers).
#[derive(Clone, Debug)]
pub struct CloudSpec {
    pub grains: usize,
    /// Sieve diameters (any unit; only ratios matter before scaling), increasing.
    pub sieve_diameters: Vec<f64>,
    /// Cumulative mass fraction passing each sieve, ending at 1.
    pub cumulative_mass_fraction: Vec<f64>,
    /// Specimen [x, y, z] (m) once at `target_void_ratio`: the radii are scaled to fill it.
    pub specimen_size_m: [f64; 3],
    pub target_void_ratio: f64,
    /// Solid fraction of the cloud's cell (the cell is the specimen scaled up).
    pub cloud_solid_fraction: f64,
    pub seed: u64,
}

/// A uniform grid of cubes over a periodic box, for O(1) neighbour queries.
pub struct Grid {
    size: [f64; 3],
    n: [usize; 3],
    cell: [f64; 3],
    buckets: Vec<Vec<usize>>,
}

impl Grid {
    /// Buckets at least `2 * max_radius` wide, so neighbours lie in the 27 around a point.
    pub fn new(size: [f64; 3], max_radius: f64) -> Grid {
        let w = (2.0 * max_radius).max(1e-300);
        let n = [0, 1, 2].map(|k| ((size[k] / w).floor() as usize).clamp(1, 256));
        let cell = [0, 1, 2].map(|k| size[k] / n[k] as f64);
        Grid {
            size,
            n,
            cell,
            buckets: vec![Vec::new(); n[0] * n[1] * n[2]],
        }
    }

    fn coords(&self, p: [f64; 3]) -> [usize; 3] {
        [0, 1, 2].map(|k| {
            let x = p[k].rem_euclid(self.size[k]);
            ((x / self.cell[k]) as usize).min(self.n[k] - 1)
        })
    }

    pub fn insert(&mut self, id: usize, p: [f64; 3]) {
        let c = self.coords(p);
        self.buckets[(c[2] * self.n[1] + c[1]) * self.n[0] + c[0]].push(id);
    }

    /// Calls `f(j, squared periodic distance)` for every stored grain near `p`.
    pub fn for_neighbours(&self, p: [f64; 3], mut f: impl FnMut(usize, f64), pos: &[[f64; 3]]) {
        let c = self.coords(p);
        let mut seen: [Vec<usize>; 3] = [vec![], vec![], vec![]];
        for k in 0..3 {
            let n = self.n[k] as isize;
            for d in -1..=1isize {
                let v = ((c[k] as isize + d).rem_euclid(n)) as usize;
                if !seen[k].contains(&v) {
                    seen[k].push(v);
                }
            }
        }
        for &z in &seen[2] {
            for &y in &seen[1] {
                for &x in &seen[0] {
                    for &j in &self.buckets[(z * self.n[1] + y) * self.n[0] + x] {
                        f(j, periodic_dist2(p, pos[j], self.size));
                    }
                }
            }
        }
    }
}

/// Squared distance between two points with the minimum-image convention.
pub fn periodic_dist2(a: [f64; 3], b: [f64; 3], size: [f64; 3]) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let mut d = (a[k] - b[k]).rem_euclid(size[k]);
        if d > 0.5 * size[k] {
            d -= size[k];
        }
        s += d * d;
    }
    s
}

/// Diameters drawn by number from a sieve curve given by mass.
///
/// The mass distribution is taken piecewise uniform in diameter between sieves (the fraction
/// below the first sieve is put in the first interval), and the number density is the mass
/// density over d^3: YADE's `makeCloud(distributeMass=True)` samples the same way.
pub fn sample_diameters(rng: &mut Rng, n: usize, sieves: &[f64], cum_mass: &[f64]) -> Vec<f64> {
    const SUB: usize = 64; // fine bins per sieve interval
    let mut bins: Vec<(f64, f64, f64)> = Vec::new(); // (d_lo, d_hi, number weight)
    for k in 0..sieves.len() - 1 {
        let lo_frac = if k == 0 { 0.0 } else { cum_mass[k] };
        let mass = cum_mass[k + 1] - lo_frac;
        let (a, b) = (sieves[k], sieves[k + 1]);
        for s in 0..SUB {
            let d0 = a + (b - a) * s as f64 / SUB as f64;
            let d1 = a + (b - a) * (s + 1) as f64 / SUB as f64;
            let dm = 0.5 * (d0 + d1);
            bins.push((d0, d1, mass / SUB as f64 / (dm * dm * dm)));
        }
    }
    let total: f64 = bins.iter().map(|b| b.2).sum();
    let mut cdf = Vec::with_capacity(bins.len());
    let mut acc = 0.0;
    for b in &bins {
        acc += b.2 / total;
        cdf.push(acc);
    }
    (0..n)
        .map(|_| {
            let u = rng.uniform();
            let k = cdf.partition_point(|&c| c < u).min(bins.len() - 1);
            let (d0, d1, _) = bins[k];
            rng.uniform_in(d0, d1)
        })
        .collect()
}

/// Make the cloud. Fails (with advice) only if random addition cannot place a grain.
pub fn make_cloud(spec: &CloudSpec) -> Result<Packing, String> {
    let mut rng = Rng::derive(spec.seed, spec.grains as u64);
    let mut d = sample_diameters(
        &mut rng,
        spec.grains,
        &spec.sieve_diameters,
        &spec.cumulative_mass_fraction,
    );
    // Scale so the grains fill the specimen at the target void ratio.
    let specimen_volume: f64 = spec.specimen_size_m.iter().product();
    let solid_target = specimen_volume / (1.0 + spec.target_void_ratio);
    let solid: f64 = d.iter().map(|d| PI / 6.0 * d * d * d).sum();
    let scale = (solid_target / solid).cbrt();
    for x in d.iter_mut() {
        *x *= scale;
    }
    let mut radii: Vec<f64> = d.iter().map(|d| 0.5 * d).collect();
    // Largest first: big grains are the hard ones to fit.
    radii.sort_by(|a, b| b.total_cmp(a));
    let stretch = (solid_target / specimen_volume / spec.cloud_solid_fraction).cbrt();
    let size = spec.specimen_size_m.map(|s| s * stretch);
    let max_r = radii.first().cloned().unwrap_or(0.0);
    let mut grid = Grid::new(size, max_r);
    let mut positions: Vec<[f64; 3]> = Vec::with_capacity(radii.len());
    const ATTEMPTS: usize = 100_000;
    for (i, &r) in radii.iter().enumerate() {
        let mut placed = false;
        for _ in 0..ATTEMPTS {
            let p = [0, 1, 2].map(|k| rng.uniform() * size[k]);
            let mut free = true;
            grid.for_neighbours(
                p,
                |j, d2| {
                    let s = r + radii[j];
                    if d2 < s * s {
                        free = false;
                    }
                },
                &positions,
            );
            if free {
                positions.push(p);
                grid.insert(i, p);
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(format!(
                "random sequential addition could not place grain {} of {} after {ATTEMPTS} tries; \
                 lower packings.cloud_solid_fraction (now {})",
                i + 1,
                radii.len(),
                spec.cloud_solid_fraction
            ));
        }
    }
    Ok(Packing {
        radii,
        positions,
        cell_size_m: size,
        seed: spec.seed,
        origin: "random sequential addition (demcal prepare)".into(),
        densification: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(n: usize, seed: u64) -> CloudSpec {
        CloudSpec {
            grains: n,
            sieve_diameters: vec![5.75, 6.85, 8.16, 9.69, 11.50, 13.69, 16.26],
            cumulative_mass_fraction: vec![0.013, 0.021, 0.058, 0.174, 0.811, 0.927, 1.0],
            specimen_size_m: [0.05, 0.05, 0.10],
            target_void_ratio: 0.68,
            cloud_solid_fraction: 0.3,
            seed,
        }
    }

    #[test]
    fn cloud_has_count_no_overlap_and_target_solid_volume() {
        let p = make_cloud(&spec(1000, 1)).unwrap();
        assert_eq!(p.grains(), 1000);
        let (ov, pair) = p.max_overlap_ratio();
        assert_eq!(ov, 0.0, "overlap between {pair:?}");
        // Solid volume equals the specimen's at e0 = 0.68.
        let want = 0.05 * 0.05 * 0.10 / 1.68;
        assert!((p.solid_volume_m3() - want).abs() / want < 1e-12);
        assert!((1.0 - p.porosity() - 0.3).abs() < 1e-9);
        // Radii of the authors' scaled Toyoura grading for 1000 grains: 1.85 to 5.18 mm (YADE).
        let rmin = p.radii.iter().cloned().fold(f64::MAX, f64::min);
        let rmax = p.radii.iter().cloned().fold(0.0, f64::max);
        assert!(rmin > 1.6e-3 && rmin < 2.2e-3, "rmin {rmin}");
        assert!(rmax > 4.5e-3 && rmax < 5.6e-3, "rmax {rmax}");
    }

    #[test]
    fn same_seed_same_cloud_other_seed_other_cloud() {
        let a = make_cloud(&spec(300, 4)).unwrap();
        let b = make_cloud(&spec(300, 4)).unwrap();
        let c = make_cloud(&spec(300, 5)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.positions, c.positions);
    }

    #[test]
    fn mass_distribution_follows_the_sieve_curve() {
        let mut rng = Rng::seed_from(9);
        let sieves = [1.0, 2.0, 3.0];
        let cum = [0.0, 0.25, 1.0];
        let d = sample_diameters(&mut rng, 200_000, &sieves, &cum);
        let mass: f64 = d.iter().map(|x| x * x * x).sum();
        let below2: f64 = d.iter().filter(|&&x| x < 2.0).map(|x| x * x * x).sum();
        assert!(d.iter().all(|&x| (1.0..=3.0).contains(&x)));
        assert!(
            (below2 / mass - 0.25).abs() < 0.01,
            "mass fraction below 2: {}",
            below2 / mass
        );
    }

    #[test]
    fn impossible_density_is_an_error_not_a_hang() {
        let mut s = spec(200, 1);
        s.cloud_solid_fraction = 0.6;
        // Random sequential addition jams well below 0.6.
        let e = make_cloud(&s).unwrap_err();
        assert!(e.contains("cloud_solid_fraction"), "{e}");
    }
}
