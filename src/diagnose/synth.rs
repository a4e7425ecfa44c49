//! Twin recordings: the base model at known parameters with one (or more) hidden mechanisms
//! switched on, plus noise at the recording's resolution, Gaussian or quantised like a
//! digitised curve. The twin remembers the truth and which cells the hidden mechanism changes
//! by more than one noise standard deviation (the "truly affected" region).

use serde::{Deserialize, Serialize};

use super::layout::TestLayout;
use super::mechanisms::{EPS_V, RATIO};
use super::model::{DiagnosableModel, ExtendedModel};
use super::noise::FrozenNoise;
use super::DiagnoseError;
use crate::rng::Rng;

/// How noise is added.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseShape {
    /// Gaussian with standard deviation equal to the resolution.
    Gaussian,
    /// Gaussian jitter of one resolution, then rounded to the resolution grid (a digitised
    /// curve): total standard deviation sqrt(1 + 1/12) resolutions.
    Quantised,
}

/// Noise of a twin recording.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwinNoise {
    pub shape: NoiseShape,
    /// Resolution of the stress ratio (0.04 for the digitised Toyoura curve).
    pub ratio_resolution: f64,
    /// Resolution of eps_v as a fraction (0.0009 = 0.09 %).
    pub strain_resolution: f64,
}

impl TwinNoise {
    /// Gaussian noise at the Toyoura recording's resolution.
    pub fn recording_gaussian() -> Self {
        TwinNoise {
            shape: NoiseShape::Gaussian,
            ratio_resolution: 0.04,
            strain_resolution: 0.0009,
        }
    }

    /// The frozen noise model matching this noise (what a calibration should assume).
    pub fn frozen(&self) -> FrozenNoise {
        let f = match self.shape {
            NoiseShape::Gaussian => 1.0,
            NoiseShape::Quantised => (1.0f64 + 1.0 / 12.0).sqrt(),
        };
        FrozenNoise {
            ratio_sd: f * self.ratio_resolution,
            eps_v_sd: f * self.strain_resolution,
        }
    }

    fn perturb(&self, value: f64, resolution: f64, rng: &mut Rng) -> f64 {
        let noisy = value + resolution * rng.normal();
        match self.shape {
            NoiseShape::Gaussian => noisy,
            NoiseShape::Quantised => (noisy / resolution).round() * resolution,
        }
    }
}

/// A hidden mechanism and its true values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hidden {
    pub mechanism: String,
    pub values: Vec<f64>,
}

impl Hidden {
    /// Parses `NAME=V1[,V2]` (the CLI's `--mechanism`), checked against the catalogue.
    pub fn parse(spec: &str) -> Result<Hidden, DiagnoseError> {
        let (name, values) = spec.split_once('=').ok_or_else(|| {
            DiagnoseError::InvalidInput(format!(
                "mechanism '{spec}': expected NAME=VALUE[,VALUE], e.g. localisation=0.4,5"
            ))
        })?;
        let mech = super::mechanisms::find(name.trim())?;
        let values = values
            .split(',')
            .map(|v| {
                v.trim().parse::<f64>().map_err(|_| {
                    DiagnoseError::InvalidInput(format!(
                        "mechanism '{spec}': '{v}' is not a number"
                    ))
                })
            })
            .collect::<Result<Vec<f64>, _>>()?;
        super::mechanisms::check_values(mech, &values)?;
        Ok(Hidden {
            mechanism: mech.name().to_string(),
            values,
        })
    }
}

/// A twin recording and its truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Twin {
    pub layout: TestLayout,
    /// True base parameters.
    pub theta: Vec<f64>,
    /// Hidden mechanisms (empty for a negative control).
    pub hidden: Vec<Hidden>,
    /// Truth without noise (base + hidden mechanisms).
    pub noise_free: Vec<Vec<f64>>,
    /// The base model at the true parameters, without the hidden mechanisms.
    pub base_noise_free: Vec<Vec<f64>>,
    /// The noisy recording (rows x [ratio, eps_v]).
    pub observed: Vec<Vec<f64>>,
    /// Cells where the hidden mechanisms change the truth by more than one noise sd.
    pub affected: Vec<[bool; 2]>,
    pub noise: TwinNoise,
    pub seed: u64,
}

/// Builds a twin: `model` at `theta` with `hidden` switched on, noise from `seed`.
pub fn make_twin(
    model: &dyn DiagnosableModel,
    theta: &[f64],
    hidden: &[Hidden],
    noise: &TwinNoise,
    seed: u64,
) -> Result<Twin, DiagnoseError> {
    noise.frozen().validate()?;
    let names: Vec<&str> = hidden.iter().map(|h| h.mechanism.as_str()).collect();
    let ext = ExtendedModel::new(model, &names)?;
    let mut full = theta.to_vec();
    for m in ext.mechanisms() {
        let h = hidden
            .iter()
            .find(|h| h.mechanism == m.name())
            .ok_or_else(|| DiagnoseError::InvalidInput(format!("no values for {}", m.name())))?;
        full.extend_from_slice(&h.values);
    }
    let noise_free = ext.simulate(&full)?;
    let base_noise_free = model.simulate_model(theta, &[])?;
    let sd = noise.frozen();
    let affected = noise_free
        .iter()
        .zip(&base_noise_free)
        .map(|(t, b)| {
            [
                (t[RATIO] - b[RATIO]).abs() > sd.ratio_sd,
                (t[EPS_V] - b[EPS_V]).abs() > sd.eps_v_sd,
            ]
        })
        .collect();
    let mut rng = Rng::seed_from(seed);
    let observed = noise_free
        .iter()
        .map(|row| {
            let r = noise.perturb(row[RATIO], noise.ratio_resolution, &mut rng);
            let v = noise.perturb(row[EPS_V], noise.strain_resolution, &mut rng);
            vec![r, v]
        })
        .collect();
    Ok(Twin {
        layout: model.layout().clone(),
        theta: theta.to_vec(),
        hidden: hidden.to_vec(),
        noise_free,
        base_noise_free,
        observed,
        affected,
        noise: *noise,
        seed,
    })
}

impl Twin {
    /// Segment `i` in the format of the obs100 recordings: one row per loading step,
    /// whitespace-separated `e_r [%]  sigma_a/sigma_r  e_v [%]` (e_v contraction positive,
    /// e_r = (e_v - e_a)/2 from the kinematics of a cylindrical specimen).
    pub fn to_recording_text(&self, i: usize) -> Result<String, DiagnoseError> {
        let seg = self.layout.segments.get(i).ok_or_else(|| {
            DiagnoseError::InvalidInput(format!(
                "segment {i} asked, the twin has {}",
                self.layout.segments.len()
            ))
        })?;
        let mut out = String::new();
        for (j, row) in self.observed[self.layout.rows_of(i)].iter().enumerate() {
            let eps_a = seg.axial_strain(j + 1);
            let eps_r = 0.5 * (row[EPS_V] - eps_a);
            out.push_str(&format!(
                "{:15.5E} {:14.5E} {:14.5E}\n",
                100.0 * eps_r,
                row[RATIO],
                100.0 * row[EPS_V]
            ));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnose::standin::{StandinModel, StandinParams};

    fn model() -> StandinModel {
        StandinModel::new(TestLayout::toyoura_02()).unwrap()
    }

    #[test]
    fn twin_noise_has_the_stated_size_and_is_seeded() {
        let m = model();
        let theta = StandinParams::toyoura_like().to_vec();
        let t = make_twin(&m, &theta, &[], &TwinNoise::recording_gaussian(), 3).unwrap();
        assert_eq!(t.noise_free, t.base_noise_free);
        assert!(t.affected.iter().all(|a| !a[0] && !a[1]));
        let z = t.noise.frozen().standardise(&t.observed, &t.noise_free);
        let var: f64 = z.iter().map(|r| r[0] * r[0] + r[1] * r[1]).sum::<f64>() / 200.0;
        assert!((var - 1.0).abs() < 0.25, "variance in noise units {var}");
        let again = make_twin(&m, &theta, &[], &TwinNoise::recording_gaussian(), 3).unwrap();
        assert_eq!(t, again);
        let other = make_twin(&m, &theta, &[], &TwinNoise::recording_gaussian(), 4).unwrap();
        assert_ne!(t.observed, other.observed);
    }

    #[test]
    fn mechanism_specs_parse_or_are_refused() {
        let h = Hidden::parse("localisation=0.4,5").unwrap();
        assert_eq!(h.mechanism, "localisation");
        assert_eq!(h.values, vec![0.4, 5.0]);
        assert_eq!(Hidden::parse(" membrane = 0.2").unwrap().values, vec![0.2]);
        for bad in [
            "localisation",
            "nope=1",
            "membrane=x",
            "membrane=9",
            "localisation=0.4",
        ] {
            assert!(Hidden::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn quantised_twin_lies_on_the_resolution_grid() {
        let m = model();
        let theta = StandinParams::toyoura_like().to_vec();
        let noise = TwinNoise {
            shape: NoiseShape::Quantised,
            ..TwinNoise::recording_gaussian()
        };
        let t = make_twin(&m, &theta, &[], &noise, 1).unwrap();
        for row in &t.observed {
            let q = row[RATIO] / 0.04;
            assert!((q - q.round()).abs() < 1e-9);
            let q = row[EPS_V] / 0.0009;
            assert!((q - q.round()).abs() < 1e-9);
        }
        assert!(noise.frozen().ratio_sd > 0.04);
    }

    #[test]
    fn hidden_mechanism_marks_the_cells_it_changes() {
        let m = model();
        let theta = StandinParams::toyoura_like().to_vec();
        let hidden = [Hidden {
            mechanism: "localisation".into(),
            values: vec![0.5, 5.0],
        }];
        let t = make_twin(&m, &theta, &hidden, &TwinNoise::recording_gaussian(), 1).unwrap();
        // Nothing before the onset (step 58), eps_v clearly after.
        assert!(t.affected[..58].iter().all(|a| !a[0] && !a[1]));
        assert!(t.affected[80..].iter().all(|a| a[1]));
        let text = t.to_recording_text(0).unwrap();
        assert_eq!(text.lines().count(), 100);
        let first: Vec<f64> = text
            .lines()
            .next()
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(first.len(), 3);
        assert!((first[1] - t.observed[0][RATIO]).abs() < 1e-4);
        assert!(t.to_recording_text(1).is_err());
        let bad = [Hidden {
            mechanism: "localisation".into(),
            values: vec![0.5],
        }];
        assert!(make_twin(&m, &theta, &bad, &TwinNoise::recording_gaussian(), 1).is_err());
    }
}
