//! Serde for log weights: `-inf` (a particle with zero weight) is written as `null`, because
//! JSON cannot hold infinities, and `null` is read back as `-inf`. Finite values pass as is,
//! so a stored state round-trips bit for bit.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

pub(crate) fn serialize<S: Serializer>(values: &[f64], s: S) -> Result<S::Ok, S::Error> {
    let opts: Vec<Option<f64>> = values
        .iter()
        .map(|&v| {
            if v == f64::NEG_INFINITY {
                None
            } else {
                Some(v)
            }
        })
        .collect();
    opts.serialize(s)
}

pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    let opts: Vec<Option<f64>> = Vec::deserialize(d)?;
    Ok(opts
        .into_iter()
        .map(|o| o.unwrap_or(f64::NEG_INFINITY))
        .collect())
}

/// One log value: `-inf` as `null`.
pub(crate) mod scalar {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub(crate) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        (*v != f64::NEG_INFINITY).then_some(*v).serialize(s)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NEG_INFINITY))
    }
}
