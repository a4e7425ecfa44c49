//! Broad phase: a cell list that builds a Verlet neighbour list with a skin.
//!
//! The list holds every pair closer than `r_i + r_j + skin` (minimum image in the periodic box).
//! It is rebuilt only when the contacts it may miss could have appeared: when twice the largest
//! non-affine grain displacement since the last build, plus the affine change of the longest
//! candidate branch due to the cell strain, exceeds the skin. (YADE's InsertionSortCollider with
//! `verletDist` follows the same idea with sweep-and-prune.) The build cost is linear in the
//! number of grains (counting sort into bins at least one cutoff wide, 27-bin stencil).
//!
//! Pairs come out in canonical order, sorted by (i, j) with i < j, independent of the binning, so
//! the force summation order depends only on which pairs are near each other. Rebuilding
//! carries the history of touching pairs over by (i, j) (a merge of two sorted lists).

use super::cell::PeriodicCell;
use super::contacts::Pair;
use super::grains::Grains;
use super::math::Vec3;

/// The Verlet neighbour list and the scratch space its rebuild reuses.
#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    /// Candidate pairs with their contact history, sorted by (i, j).
    pub pairs: Vec<Pair>,
    scratch: Vec<Pair>,
    ref_pos: Vec<Vec3>,
    ref_size: Vec3,
    skin: f64,
    max_diameter: f64,
    bin_start: Vec<u32>,
    bin_items: Vec<u32>,
    bin_of: Vec<u32>,
    /// Number of rebuilds so far.
    pub rebuilds: u64,
}

impl NeighborList {
    /// An empty list with the given skin [m]; call [`NeighborList::rebuild`] before use.
    pub fn new(skin: f64) -> NeighborList {
        NeighborList {
            skin,
            ..Default::default()
        }
    }

    /// The Verlet skin [m].
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// True when the list may miss a contact and must be rebuilt before the next force pass.
    pub fn needs_rebuild(&self, grains: &Grains, cell: &PeriodicCell) -> bool {
        if self.ref_pos.len() != grains.len() {
            return true;
        }
        let ratio = cell.size().div_elem(self.ref_size);
        let affine = (ratio - Vec3::splat(1.0)).abs().max_elem() * (self.max_diameter + self.skin);
        let mut max_d2: f64 = 0.0;
        for (p, r) in grains.pos.iter().zip(&self.ref_pos) {
            let d = *p - r.mul_elem(ratio);
            max_d2 = max_d2.max(d.norm2());
        }
        // NaN positions make max_d2 NaN: rebuild then, and let the caller detect the NaN.
        !(2.0 * max_d2.sqrt() + affine < self.skin)
    }

    /// Wraps the positions into the cell and rebuilds the list, carrying contact history over.
    pub fn rebuild(&mut self, grains: &mut Grains, cell: &PeriodicCell) -> Result<(), String> {
        let n = grains.len();
        if n > u32::MAX as usize {
            return Err(format!("{n} grains exceed the supported count"));
        }
        let size = cell.size();
        for p in grains.pos.iter_mut() {
            if !p.is_finite() {
                return Err(format!("non-finite grain position {p:?}"));
            }
            *p = cell.wrap(*p).0;
        }
        self.max_diameter = 2.0 * grains.max_radius();
        let cutoff = self.max_diameter + self.skin;
        for a in 0..3 {
            if size[a] < 2.0 * cutoff {
                return Err(format!(
                    "periodic cell edge {a} ({:.4e} m) is shorter than twice the largest grain diameter plus skin \
                     ({:.4e} m): a grain would touch two images of another",
                    size[a],
                    2.0 * cutoff
                ));
            }
        }
        // Bins at least one cutoff wide along each axis, and not many more bins than grains
        // (a dilute cloud in a large cell would otherwise allocate a huge empty grid).
        let width = cutoff.max((size.x * size.y * size.z / n.max(1) as f64).cbrt());
        let nb = [
            ((size.x / width).floor() as usize).max(1),
            ((size.y / width).floor() as usize).max(1),
            ((size.z / width).floor() as usize).max(1),
        ];
        let nbins = nb[0] * nb[1] * nb[2];
        let bin_coord = |p: Vec3| -> [usize; 3] {
            let mut c = [0usize; 3];
            for a in 0..3 {
                let s = (p[a] / size[a] * nb[a] as f64).floor();
                c[a] = (s.max(0.0) as usize).min(nb[a] - 1);
            }
            c
        };
        let flat = |c: [usize; 3]| (c[2] * nb[1] + c[1]) * nb[0] + c[0];
        // Counting sort of grains into bins (stable: each bin lists grains by increasing index).
        self.bin_of.clear();
        self.bin_of
            .extend(grains.pos.iter().map(|&p| flat(bin_coord(p)) as u32));
        self.bin_start.clear();
        self.bin_start.resize(nbins + 1, 0);
        for &b in &self.bin_of {
            self.bin_start[b as usize + 1] += 1;
        }
        for b in 0..nbins {
            self.bin_start[b + 1] += self.bin_start[b];
        }
        self.bin_items.clear();
        self.bin_items.resize(n, 0);
        {
            let mut fill: Vec<u32> = self.bin_start[..nbins].to_vec();
            for (g, &b) in self.bin_of.iter().enumerate() {
                self.bin_items[fill[b as usize] as usize] = g as u32;
                fill[b as usize] += 1;
            }
        }
        // Distinct neighbour offsets per axis (fewer than three bins would repeat a bin).
        let offsets = |m: usize| -> &'static [isize] {
            match m {
                1 => &[0],
                2 => &[0, 1],
                _ => &[-1, 0, 1],
            }
        };
        let mut new_pairs = std::mem::take(&mut self.scratch);
        new_pairs.clear();
        for i in 0..n {
            let pi = grains.pos[i];
            let ri = grains.radius[i];
            let c = bin_coord(pi);
            let seg_start = new_pairs.len();
            for &oz in offsets(nb[2]) {
                let bz = (c[2] as isize + oz).rem_euclid(nb[2] as isize) as usize;
                for &oy in offsets(nb[1]) {
                    let by = (c[1] as isize + oy).rem_euclid(nb[1] as isize) as usize;
                    for &ox in offsets(nb[0]) {
                        let bx = (c[0] as isize + ox).rem_euclid(nb[0] as isize) as usize;
                        let b = flat([bx, by, bz]);
                        let (s, e) = (self.bin_start[b] as usize, self.bin_start[b + 1] as usize);
                        for &j in &self.bin_items[s..e] {
                            let j = j as usize;
                            if j <= i {
                                continue;
                            }
                            let (d, k) = cell.min_image(grains.pos[j] - pi);
                            let reach = ri + grains.radius[j] + self.skin;
                            if d.norm2() < reach * reach {
                                new_pairs.push(Pair::new(i as u32, j as u32, k));
                            }
                        }
                    }
                }
            }
            new_pairs[seg_start..].sort_unstable_by_key(|p| p.j);
        }
        // Carry the history of touching pairs over (both lists sorted by (i, j)).
        let mut o = 0usize;
        let old = &self.pairs;
        for p in new_pairs.iter_mut() {
            while o < old.len() && old[o].key() < p.key() {
                o += 1;
            }
            if o < old.len() && old[o].key() == p.key() {
                p.touching = old[o].touching;
                p.hist = old[o].hist;
            }
        }
        // Touching pairs cannot vanish from the list (they are closer than r_i + r_j).
        self.scratch = std::mem::replace(&mut self.pairs, new_pairs);
        self.ref_pos.clear();
        self.ref_pos.extend_from_slice(&grains.pos);
        self.ref_size = size;
        self.rebuilds += 1;
        Ok(())
    }

    /// Number of pairs currently touching.
    pub fn touching_count(&self) -> usize {
        self.pairs.iter().filter(|p| p.touching).count()
    }

    /// Heap bytes held by the list and its scratch space.
    pub fn heap_bytes(&self) -> usize {
        (self.pairs.capacity() + self.scratch.capacity()) * std::mem::size_of::<Pair>()
            + self.ref_pos.capacity() * std::mem::size_of::<Vec3>()
            + (self.bin_start.capacity() + self.bin_items.capacity() + self.bin_of.capacity()) * 4
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn random_grains(n: usize, l: f64, seed: u64) -> (Grains, PeriodicCell) {
        let mut rng = Rng::seed_from(seed);
        let radii: Vec<f64> = (0..n).map(|_| rng.uniform_in(0.02, 0.05)).collect();
        let pos: Vec<Vec3> = (0..n)
            .map(|_| {
                Vec3::new(
                    rng.uniform_in(-0.2, l + 0.2),
                    rng.uniform() * l,
                    rng.uniform() * l,
                )
            })
            .collect();
        let g = Grains::new(&radii, &pos, 1000.0).unwrap();
        (g, PeriodicCell::new(Vec3::new(l, l, 0.9 * l)).unwrap())
    }

    /// Brute force: every pair closer than r_i + r_j + skin through any of the 27 images.
    fn brute(g: &Grains, c: &PeriodicCell, skin: f64) -> Vec<(u32, u32, [i8; 3])> {
        let mut out = vec![];
        for i in 0..g.len() {
            for j in i + 1..g.len() {
                for kx in -1..=1i8 {
                    for ky in -1..=1i8 {
                        for kz in -1..=1i8 {
                            let k = [kx, ky, kz];
                            let d = g.pos[j] + c.image_shift(k) - g.pos[i];
                            let reach = g.radius[i] + g.radius[j] + skin;
                            if d.norm2() < reach * reach {
                                out.push((i as u32, j as u32, k));
                            }
                        }
                    }
                }
            }
        }
        out
    }

    #[test]
    fn cell_list_finds_exactly_the_brute_force_pairs_in_canonical_order() {
        let (mut g, c) = random_grains(400, 1.0, 3);
        let mut nl = NeighborList::new(0.01);
        nl.rebuild(&mut g, &c).unwrap();
        for p in &g.pos {
            assert!(p.x >= 0.0 && p.x < 1.0, "wrapped");
        }
        let got: Vec<(u32, u32, [i8; 3])> = nl.pairs.iter().map(|p| (p.i, p.j, p.image)).collect();
        let want = brute(&g, &c, 0.01);
        assert_eq!(got, want);
        assert!(got.windows(2).all(|w| (w[0].0, w[0].1) < (w[1].0, w[1].1)));
    }

    #[test]
    fn rebuild_keeps_history_of_touching_pairs() {
        let (mut g, c) = random_grains(300, 1.0, 5);
        let mut nl = NeighborList::new(0.02);
        nl.rebuild(&mut g, &c).unwrap();
        let mut marked = 0;
        for (k, p) in nl.pairs.iter_mut().enumerate() {
            if k % 3 == 0 {
                p.touching = true;
                p.hist.twist_moment = k as f64;
                marked += 1;
            }
        }
        let before: Vec<Pair> = nl.pairs.clone();
        nl.rebuild(&mut g, &c).unwrap();
        assert_eq!(nl.pairs, before);
        assert_eq!(nl.touching_count(), marked);
    }

    #[test]
    fn small_displacements_do_not_trigger_rebuild_large_ones_do() {
        let (mut g, c) = random_grains(200, 1.0, 9);
        let mut nl = NeighborList::new(0.02);
        nl.rebuild(&mut g, &c).unwrap();
        assert!(!nl.needs_rebuild(&g, &c));
        g.pos[7].x += 0.004;
        assert!(!nl.needs_rebuild(&g, &c));
        g.pos[7].x += 0.007;
        assert!(nl.needs_rebuild(&g, &c));
    }

    #[test]
    fn too_small_cell_is_an_error() {
        let mut g = Grains::new(&[0.3, 0.3], &[Vec3::ZERO, Vec3::new(0.5, 0.5, 0.5)], 1.0).unwrap();
        let c = PeriodicCell::new(Vec3::splat(1.0)).unwrap();
        assert!(NeighborList::new(0.01).rebuild(&mut g, &c).is_err());
    }
}
