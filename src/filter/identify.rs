//! What a recording identifies: the linearised posterior (`super::kalman::linearised`) read
//! against the prior.
//!
//! In the prior's logit coordinates the prior is logistic, of sd pi / sqrt 3 in each
//! parameter. The linearised posterior's sd over that is near 0 for a parameter the
//! recording pins down and near 1 for one it leaves to the prior. Where parameters trade
//! off against each other, no single one is identified but a combination is: the
//! eigenvectors of the posterior precision with the smallest sds. The report names them,
//! so a narrow-looking interval on a parameter the curve cannot see is not mistaken for
//! knowledge, and a wide one is explained.

use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use super::kalman::Linearised;

/// The logistic prior's sd in logit units.
pub const PRIOR_SD_LOGIT: f64 = std::f64::consts::PI / 1.732_050_807_568_877_2;

/// Above this sd ratio a parameter or combination counts as weakly identified.
pub const WEAK_RATIO: f64 = 0.5;

/// A combination of parameters the recording constrains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Combination {
    /// Coefficients on the parameters' logit coordinates (largest magnitude 1; those
    /// below 0.1 left out).
    pub coefficients: BTreeMap<String, f64>,
    /// The combination's linearised posterior sd over the prior's.
    pub sd_ratio: f64,
}

/// What the recording identifies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Identification {
    /// Per parameter: the linearised posterior sd over the prior's.
    pub sd_ratio: BTreeMap<String, f64>,
    /// The parameters with a ratio above [`WEAK_RATIO`].
    pub weak: Vec<String>,
    /// The combinations with a ratio below [`WEAK_RATIO`], best identified first.
    pub combinations: Vec<Combination>,
}

impl Identification {
    /// A line for the report: the weak parameters and the combinations identified.
    pub fn describe(&self) -> String {
        let combos: Vec<String> = self
            .combinations
            .iter()
            .map(|c| {
                let terms: Vec<String> = c
                    .coefficients
                    .iter()
                    .map(|(n, v)| format!("{v:+.2} {n}"))
                    .collect();
                format!(
                    "[{}] ({:.2} of the prior's sd)",
                    terms.join(" "),
                    c.sd_ratio
                )
            })
            .collect();
        let weak = if self.weak.is_empty() {
            "none".to_string()
        } else {
            self.weak.join(", ")
        };
        format!(
            "weakly identified (linearised sd > {WEAK_RATIO} of the prior's): {weak}; identified combinations (logit units): {}",
            if combos.is_empty() { "none".to_string() } else { combos.join(", ") }
        )
    }
}

/// Read `lin` (in logit units, parameters in `names` order) against the prior.
pub fn identify(lin: &Linearised, names: &[&str]) -> Identification {
    let d = names.len();
    let cov = DMatrix::from_row_slice(d, d, &lin.cov);
    let sd_ratio: BTreeMap<String, f64> = names
        .iter()
        .enumerate()
        .map(|(k, n)| (n.to_string(), cov[(k, k)].max(0.0).sqrt() / PRIOR_SD_LOGIT))
        .collect();
    let weak = names
        .iter()
        .filter(|n| sd_ratio[**n] > WEAK_RATIO)
        .map(|n| n.to_string())
        .collect();
    let eig = SymmetricEigen::new(cov);
    let mut combos: Vec<Combination> = (0..d)
        .filter_map(|i| {
            let ratio = eig.eigenvalues[i].max(0.0).sqrt() / PRIOR_SD_LOGIT;
            if ratio > WEAK_RATIO {
                return None;
            }
            let v = eig.eigenvectors.column(i);
            let big = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            // sign: the largest coefficient positive
            let sign = v
                .iter()
                .find(|x| x.abs() == big)
                .map_or(1.0, |x| x.signum());
            let coefficients = names
                .iter()
                .zip(v.iter())
                .map(|(n, x)| (n.to_string(), sign * x / big))
                .filter(|(_, c)| c.abs() >= 0.1)
                .collect();
            Some(Combination {
                coefficients,
                sd_ratio: ratio,
            })
        })
        .collect();
    combos.sort_by(|a, b| a.sd_ratio.total_cmp(&b.sd_ratio));
    Identification {
        sd_ratio,
        weak,
        combinations: combos,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two parameters the data see only through their sum, one seen on its own, one unseen.
    #[test]
    fn a_sum_is_identified_where_its_terms_are_not() {
        let p0 = 1.0 / (PRIOR_SD_LOGIT * PRIOR_SD_LOGIT);
        // Fisher information: 400 along (1, 1, 0, 0)/sqrt 2 and 900 on the third
        let mut f = DMatrix::zeros(4, 4);
        for a in 0..2 {
            for b in 0..2 {
                f[(a, b)] = 200.0;
            }
        }
        f[(2, 2)] = 900.0;
        let cov = (f.clone() + DMatrix::identity(4, 4) * p0)
            .try_inverse()
            .unwrap();
        let lin = Linearised {
            mean: vec![0.0; 4],
            cov: cov.iter().copied().collect(),
        };
        let id = identify(&lin, &["a", "b", "c", "d"]);
        assert_eq!(id.weak, vec!["a", "b", "d"]);
        assert!(
            id.sd_ratio["c"] < 0.03 && id.sd_ratio["d"] > 0.99,
            "{:?}",
            id.sd_ratio
        );
        assert_eq!(id.combinations.len(), 2, "{:?}", id.combinations);
        let sum = &id.combinations[1];
        assert_eq!(sum.coefficients.len(), 2);
        assert!(
            (sum.coefficients["a"] - 1.0).abs() < 1e-9
                && (sum.coefficients["b"] - 1.0).abs() < 1e-9
        );
        assert!(id.combinations[0].coefficients.keys().eq(["c"].iter()));
        assert!(
            id.describe().contains("+1.00 a +1.00 b"),
            "{}",
            id.describe()
        );
    }
}
