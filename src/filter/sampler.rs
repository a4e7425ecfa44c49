//! Points in the unit cube [0, 1)^dim for the initial ensemble.
//!
//! Conventions (chosen to match SciPy's `scipy.stats.qmc`, which GrainLearning 2.0.5 uses for
//! its initial ensembles, so the two tools can be fed the same points):
//! - Halton: bases are the first `dim` primes (2, 3, 5, ...); point i is the radical inverse of
//!   i in each base, and index 0 is *not* skipped, so the first point is the origin (SciPy's
//!   `Halton(scramble=False)`). The paper (Cheng et al. 2017) used a Halton sequence without
//!   saying which convention; a point on the prior's lower corner is a valid prior sample.
//! - Scrambled Halton: each digit position of each base gets its own random permutation of
//!   {0..b-1} (random digit permutation), seeded from `seed`; ~53 bits of digits are used.
//! - Sobol: Joe-Kuo `new-joe-kuo-6.21201` direction numbers, up to 32 dimensions, points in
//!   Gray-code order starting from the origin (as SciPy's `Sobol(scramble=False)` and Joe-Kuo's
//!   own program). Balance properties hold for n a power of two. Unscrambled: `seed` is unused.
//! - Latin hypercube: each dimension split into n equal strata, one point per stratum, strata
//!   permuted at random and the point placed uniformly within its stratum.
//!
//! Halton and Sobol are deterministic sequences; the scrambled ones depend on `seed` only
//! (through [`crate::rng::Rng`]), so the same seed gives the same bits everywhere.

use serde::{Deserialize, Serialize};

use super::sobol_table::JOE_KUO;
use super::FilterError;
use crate::rng::Rng;

/// Which point set to draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplerKind {
    /// Halton sequence, first point the origin (SciPy convention).
    Halton,
    /// Halton with random digit permutations from the seed.
    ScrambledHalton,
    /// Sobol sequence with Joe-Kuo direction numbers, Gray-code order, from the origin.
    Sobol,
    /// Latin hypercube sample from the seed.
    LatinHypercube,
}

/// Largest dimension the Sobol table covers.
pub const SOBOL_MAX_DIM: usize = JOE_KUO.len() + 1;

/// `n` points of dimension `dim` in [0, 1)^dim, row i = point i.
pub fn sample_unit(
    kind: SamplerKind,
    n: usize,
    dim: usize,
    seed: u64,
) -> Result<Vec<Vec<f64>>, FilterError> {
    if dim == 0 {
        return Err(FilterError::InvalidInput(
            "sampler dimension must be at least 1".into(),
        ));
    }
    match kind {
        SamplerKind::Halton => Ok(halton(n, dim)),
        SamplerKind::ScrambledHalton => Ok(scrambled_halton(n, dim, seed)),
        SamplerKind::Sobol => sobol(n, dim),
        SamplerKind::LatinHypercube => Ok(latin_hypercube(n, dim, seed)),
    }
}

/// The first `count` primes.
pub fn first_primes(count: usize) -> Vec<u64> {
    let mut primes: Vec<u64> = Vec::with_capacity(count);
    let mut candidate = 2u64;
    while primes.len() < count {
        if primes
            .iter()
            .take_while(|&&p| p * p <= candidate)
            .all(|&p| candidate % p != 0)
        {
            primes.push(candidate);
        }
        candidate += 1;
    }
    primes
}

/// Radical inverse of `index` in `base`: digits mirrored about the radix point.
fn radical_inverse(mut index: u64, base: u64) -> f64 {
    let inv = 1.0 / base as f64;
    let mut factor = inv;
    let mut result = 0.0;
    while index > 0 {
        result += (index % base) as f64 * factor;
        index /= base;
        factor *= inv;
    }
    result
}

fn halton(n: usize, dim: usize) -> Vec<Vec<f64>> {
    let bases = first_primes(dim);
    (0..n as u64)
        .map(|i| bases.iter().map(|&b| radical_inverse(i, b)).collect())
        .collect()
}

/// A uniformly random permutation of 0..len (Fisher-Yates).
fn permutation(len: usize, rng: &mut Rng) -> Vec<usize> {
    let mut p: Vec<usize> = (0..len).collect();
    for i in (1..len).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        p.swap(i, j);
    }
    p
}

fn scrambled_halton(n: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let bases = first_primes(dim);
    // Per dimension, one permutation per digit position, enough digits for 53 bits.
    let perms: Vec<Vec<Vec<usize>>> = bases
        .iter()
        .enumerate()
        .map(|(k, &b)| {
            let digits = (53.0 / (b as f64).log2()).ceil() as usize;
            let mut rng = Rng::derive(seed, k as u64);
            (0..digits)
                .map(|_| permutation(b as usize, &mut rng))
                .collect()
        })
        .collect();
    let below_one = 1.0 - f64::EPSILON / 2.0;
    (0..n as u64)
        .map(|i| {
            bases
                .iter()
                .zip(&perms)
                .map(|(&b, digit_perms)| {
                    let inv = 1.0 / b as f64;
                    let mut factor = inv;
                    let mut rest = i;
                    let mut x = 0.0;
                    // Zero digits past the index's length are permuted too (else the tail
                    // would not be scrambled).
                    for perm in digit_perms {
                        x += perm[(rest % b) as usize] as f64 * factor;
                        rest /= b;
                        factor *= inv;
                    }
                    x.min(below_one)
                })
                .collect()
        })
        .collect()
}

/// Direction integers V_k (k = 1..=32, scaled by 2^32) of one Sobol dimension (0-based).
fn sobol_directions(dim_index: usize) -> [u32; 32] {
    let mut v = [0u32; 32];
    if dim_index == 0 {
        for (k, vk) in v.iter_mut().enumerate() {
            *vk = 1u32 << (31 - k);
        }
        return v;
    }
    let (s, a, m) = JOE_KUO[dim_index - 1];
    let s = s as usize;
    for k in 0..32 {
        if k < s {
            v[k] = m[k] << (31 - k);
        } else {
            // V_k = V_{k-s} ^ (V_{k-s} >> s) ^ sum_l a_l V_{k-l}  (Bratley-Fox recurrence)
            let mut x = v[k - s] ^ (v[k - s] >> s);
            for l in 1..s {
                if (a >> (s - 1 - l)) & 1 == 1 {
                    x ^= v[k - l];
                }
            }
            v[k] = x;
        }
    }
    v
}

fn sobol(n: usize, dim: usize) -> Result<Vec<Vec<f64>>, FilterError> {
    if dim > SOBOL_MAX_DIM {
        return Err(FilterError::InvalidInput(format!(
            "the Sobol table covers at most {SOBOL_MAX_DIM} dimensions, {dim} asked; use Halton \
             or a Latin hypercube"
        )));
    }
    if n as u64 > 1u64 << 32 {
        return Err(FilterError::InvalidInput(format!(
            "at most 2^32 Sobol points, {n} asked"
        )));
    }
    let dirs: Vec<[u32; 32]> = (0..dim).map(sobol_directions).collect();
    let scale = 1.0 / (1u64 << 32) as f64;
    let mut x = vec![0u32; dim];
    let mut points = Vec::with_capacity(n);
    for i in 0..n as u64 {
        if i > 0 {
            // Gray code: flip the direction of the lowest zero bit of i - 1.
            let c = (!(i - 1)).trailing_zeros() as usize;
            for (xj, d) in x.iter_mut().zip(&dirs) {
                *xj ^= d[c];
            }
        }
        points.push(x.iter().map(|&xj| xj as f64 * scale).collect());
    }
    Ok(points)
}

fn latin_hypercube(n: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng::seed_from(seed);
    let mut points = vec![vec![0.0; dim]; n];
    let below_one = 1.0 - f64::EPSILON / 2.0;
    for k in 0..dim {
        let strata = permutation(n, &mut rng);
        for (point, &stratum) in points.iter_mut().zip(&strata) {
            point[k] = ((stratum as f64 + rng.uniform()) / n as f64).min(below_one);
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halton_first_points_match_published_values() {
        // Radical inverses in bases 2, 3, 5 (Halton 1960; SciPy qmc.Halton(scramble=False)).
        let p = sample_unit(SamplerKind::Halton, 6, 3, 0).unwrap();
        let expect = [
            [0.0, 0.0, 0.0],
            [0.5, 1.0 / 3.0, 0.2],
            [0.25, 2.0 / 3.0, 0.4],
            [0.75, 1.0 / 9.0, 0.6],
            [0.125, 4.0 / 9.0, 0.8],
            [0.625, 7.0 / 9.0, 0.04],
        ];
        for (row, e) in p.iter().zip(expect) {
            for (x, y) in row.iter().zip(e) {
                assert!((x - y).abs() < 1e-15, "{row:?} vs {e:?}");
            }
        }
        assert_eq!(first_primes(8), vec![2, 3, 5, 7, 11, 13, 17, 19]);
    }

    #[test]
    fn sobol_first_points_match_joe_kuo() {
        // Joe-Kuo 6.21201, 8 dimensions, Gray-code order from the origin (the values Joe and
        // Kuo's sobol.cc and SciPy's Sobol(8, scramble=False) print).
        let expect: [[f64; 8]; 10] = [
            [0.0; 8],
            [0.5; 8],
            [0.75, 0.25, 0.25, 0.25, 0.75, 0.75, 0.25, 0.75],
            [0.25, 0.75, 0.75, 0.75, 0.25, 0.25, 0.75, 0.25],
            [0.375, 0.375, 0.625, 0.875, 0.375, 0.125, 0.375, 0.875],
            [0.875, 0.875, 0.125, 0.375, 0.875, 0.625, 0.875, 0.375],
            [0.625, 0.125, 0.875, 0.625, 0.625, 0.875, 0.125, 0.125],
            [0.125, 0.625, 0.375, 0.125, 0.125, 0.375, 0.625, 0.625],
            [
                0.1875, 0.3125, 0.9375, 0.4375, 0.5625, 0.3125, 0.4375, 0.9375,
            ],
            [
                0.6875, 0.8125, 0.4375, 0.9375, 0.0625, 0.8125, 0.9375, 0.4375,
            ],
        ];
        let p = sample_unit(SamplerKind::Sobol, 10, 8, 0).unwrap();
        for (row, e) in p.iter().zip(expect) {
            assert_eq!(row.as_slice(), e.as_slice());
        }
    }

    #[test]
    fn sobol_first_power_of_two_points_are_stratified() {
        // The first 2^m Sobol points have exactly one point in each of the 2^m intervals of
        // every single coordinate, for every dimension of the table (a (0, m, 1)-net check).
        let m = 10;
        let n = 1usize << m;
        let p = sample_unit(SamplerKind::Sobol, n, SOBOL_MAX_DIM, 0).unwrap();
        for k in 0..SOBOL_MAX_DIM {
            let mut seen = vec![false; n];
            for row in &p {
                let cell = (row[k] * n as f64) as usize;
                assert!(!seen[cell], "dimension {k}: stratum {cell} hit twice");
                seen[cell] = true;
            }
        }
        // and each pair of the first dimensions puts 4 points in each 16 x 16 cell of a 2^10 set
        for (a, b) in [(0, 1), (1, 2), (3, 4), (5, 6)] {
            let mut counts = [0usize; 256];
            for row in &p {
                counts[(row[a] * 16.0) as usize * 16 + (row[b] * 16.0) as usize] += 1;
            }
            assert!(counts.iter().all(|&c| c == 4), "dims {a},{b}: {counts:?}");
        }
    }

    #[test]
    fn latin_hypercube_is_stratified_in_range_and_deterministic() {
        let n = 37;
        let p = sample_unit(SamplerKind::LatinHypercube, n, 5, 11).unwrap();
        for k in 0..5 {
            let mut strata: Vec<usize> = p.iter().map(|r| (r[k] * n as f64) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..n).collect::<Vec<_>>(), "dimension {k}");
        }
        let q = sample_unit(SamplerKind::LatinHypercube, n, 5, 11).unwrap();
        let r = sample_unit(SamplerKind::LatinHypercube, n, 5, 12).unwrap();
        assert_eq!(p, q);
        assert_ne!(p, r);
    }

    #[test]
    fn scrambled_halton_is_stratified_in_range_and_deterministic() {
        // Digit permutation keeps the Halton stratification: 2^4 points of base 2 fill each
        // interval of width 1/16 once; 3^3 points of base 3 fill each 1/27 once.
        let p = sample_unit(SamplerKind::ScrambledHalton, 27, 2, 5).unwrap();
        let mut s: Vec<usize> = p.iter().map(|r| (r[1] * 27.0) as usize).collect();
        s.sort();
        assert_eq!(s, (0..27).collect::<Vec<_>>());
        let mut s: Vec<usize> = p[..16].iter().map(|r| (r[0] * 16.0) as usize).collect();
        s.sort();
        assert_eq!(s, (0..16).collect::<Vec<_>>());
        assert_eq!(
            p,
            sample_unit(SamplerKind::ScrambledHalton, 27, 2, 5).unwrap()
        );
        assert_ne!(
            p,
            sample_unit(SamplerKind::ScrambledHalton, 27, 2, 6).unwrap()
        );
        assert_ne!(p[0], vec![0.0, 0.0], "the origin must be scrambled away");
    }

    #[test]
    fn all_kinds_stay_in_the_half_open_cube_with_uniform_means() {
        let kinds = [
            SamplerKind::Halton,
            SamplerKind::ScrambledHalton,
            SamplerKind::Sobol,
            SamplerKind::LatinHypercube,
        ];
        for kind in kinds {
            let p = sample_unit(kind, 1024, 7, 3).unwrap();
            assert_eq!(p.len(), 1024);
            for k in 0..7 {
                assert!(p.iter().all(|r| r.len() == 7 && (0.0..1.0).contains(&r[k])));
                let mean = p.iter().map(|r| r[k]).sum::<f64>() / 1024.0;
                assert!((mean - 0.5).abs() < 0.01, "{kind:?} dim {k}: mean {mean}");
            }
        }
    }

    #[test]
    fn bad_requests_are_errors() {
        assert!(sample_unit(SamplerKind::Halton, 4, 0, 0).is_err());
        assert!(sample_unit(SamplerKind::Sobol, 4, SOBOL_MAX_DIM + 1, 0).is_err());
        assert!(sample_unit(SamplerKind::Sobol, 0, 3, 0).unwrap().is_empty());
    }
}
