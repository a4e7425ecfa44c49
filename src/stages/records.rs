//! The engine's records and snapshots as stage-file content: one column per measured
//! quantity (one row per particle), one group per particle state.

use crate::dem::failure::DemFailure;
use crate::dem::snapshot::{ArrayData, Counter, NamedArray, Scalar, Snapshot};
use crate::dem::triaxial::LoadingStepRecord;
use crate::error::{Error, Result};
use crate::store::{Node, Reader};

/// A particle's outcome at one loading step.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Ok(LoadingStepRecord),
    /// Failed (now or at an earlier step): reason and the loading step it failed at.
    Failed {
        reason: String,
        loading_step: usize,
    },
    /// Stopped by the pruning rule after loading step `after_step` (its fit had fallen
    /// hopelessly behind): not sheared since, zero weight, its steps up to then kept.
    Pruned {
        after_step: usize,
        reason: String,
    },
}

impl Outcome {
    pub fn failure(e: &DemFailure, loading_step: usize) -> Outcome {
        Outcome::Failed {
            reason: e.to_string(),
            loading_step,
        }
    }
    pub fn record(&self) -> Option<&LoadingStepRecord> {
        match self {
            Outcome::Ok(r) => Some(r),
            Outcome::Failed { .. } | Outcome::Pruned { .. } => None,
        }
    }
}

type Getter = fn(&LoadingStepRecord) -> f64;

/// (name, units, description, getter) of every recorded quantity.
const COLUMNS: [(&str, &str, &str, Getter); 16] = [
    (
        "axial_strain",
        "1",
        "axial log strain since the start of shear, compression positive",
        |r| r.axial_strain,
    ),
    (
        "radial_strain",
        "1",
        "radial log strain (mean of x, y), compression positive",
        |r| r.radial_strain,
    ),
    (
        "volumetric_strain",
        "1",
        "volumetric log strain, contraction positive",
        |r| r.volumetric_strain,
    ),
    (
        "stress_ratio",
        "1",
        "sigma_a / sigma_r = 2 s_zz / (s_xx + s_yy)",
        |r| r.stress_ratio,
    ),
    (
        "sigma_a",
        "Pa",
        "axial stress (Love-Weber), compression positive",
        |r| r.sigma_a_pa,
    ),
    ("sigma_r", "Pa", "radial stress, mean of x and y", |r| {
        r.sigma_r_pa
    }),
    ("p", "Pa", "mean stress", |r| r.p_pa),
    ("q", "Pa", "deviator stress sigma_a - sigma_r", |r| r.q_pa),
    ("void_ratio", "1", "void ratio of the cell", |r| {
        r.void_ratio
    }),
    ("coordination", "1", "coordination number 2 Nc / N", |r| {
        r.coordination
    }),
    (
        "unbalanced_force",
        "1",
        "unbalanced force ratio (YADE unbalancedForce)",
        |r| r.unbalanced,
    ),
    (
        "mean_overlap_ratio",
        "1",
        "mean overlap / smaller radius",
        |r| r.mean_overlap_ratio,
    ),
    (
        "max_overlap_ratio",
        "1",
        "largest overlap / smaller radius",
        |r| r.max_overlap_ratio,
    ),
    ("dem_steps", "1", "DEM steps of this loading step", |r| {
        r.dem_steps as f64
    }),
    (
        "total_dem_steps",
        "1",
        "DEM steps since the simulation started",
        |r| r.total_dem_steps as f64,
    ),
    (
        "time_step",
        "s",
        "DEM time step at the end of the loading step",
        |r| r.dt_s,
    ),
];

/// Write the outcomes of every particle as columns (NaN for failed particles), with `status`
/// (0 ok, 1 failed, 2 pruned), `failure_reason` and `failed_at_step` (for a pruned one: the
/// first step it did not run).
pub fn write_outcomes(node: &Node, outcomes: &[Outcome]) -> Result<()> {
    let n = outcomes.len();
    for (name, units, desc, get) in COLUMNS {
        let v: Vec<f64> = outcomes
            .iter()
            .map(|o| o.record().map(get).unwrap_or(f64::NAN))
            .collect();
        node.f64_array(name, &[n], &v, units, desc)?;
    }
    let status: Vec<i64> = outcomes
        .iter()
        .map(|o| match o {
            Outcome::Ok(_) => 0,
            Outcome::Failed { .. } => 1,
            Outcome::Pruned { .. } => 2,
        })
        .collect();
    node.i64_array(
        "status",
        &[n],
        &status,
        "1",
        "0: ok, 1: failed, 2: pruned (weight zero from then on)",
    )?;
    let reasons: Vec<String> = outcomes
        .iter()
        .map(|o| match o {
            Outcome::Ok(_) => String::new(),
            Outcome::Failed { reason, .. } | Outcome::Pruned { reason, .. } => reason.clone(),
        })
        .collect();
    node.str_list(
        "failure_reason",
        &reasons,
        "why a particle failed (empty when ok)",
    )?;
    let at: Vec<i64> = outcomes
        .iter()
        .map(|o| match o {
            Outcome::Ok(_) => -1,
            Outcome::Failed { loading_step, .. } => *loading_step as i64,
            Outcome::Pruned { after_step, .. } => *after_step as i64 + 1,
        })
        .collect();
    node.i64_array(
        "failed_at_step",
        &[n],
        &at,
        "1",
        "loading step a particle failed at (-1 when ok)",
    )
}

/// Read the outcomes written by `write_outcomes`.
pub fn read_outcomes(r: &Reader) -> Result<Vec<Outcome>> {
    let cols: Vec<Vec<f64>> = COLUMNS
        .iter()
        .map(|(name, ..)| r.f64_array(name).map(|x| x.0))
        .collect::<Result<_>>()?;
    let status = r.i64_array("status")?.0;
    let reasons = r.str_list("failure_reason")?;
    let at = r.i64_array("failed_at_step")?.0;
    let n = status.len();
    if cols.iter().any(|c| c.len() != n) || reasons.len() != n || at.len() != n {
        return Err(Error::input(format!(
            "{}: columns of different lengths (damaged file)",
            r.path.display()
        )));
    }
    Ok((0..n)
        .map(|i| {
            if status[i] == 2 {
                return Outcome::Pruned {
                    after_step: (at[i] - 1).max(0) as usize,
                    reason: reasons[i].clone(),
                };
            }
            if status[i] != 0 {
                return Outcome::Failed {
                    reason: reasons[i].clone(),
                    loading_step: at[i].max(0) as usize,
                };
            }
            let c = |k: usize| cols[k][i];
            Outcome::Ok(LoadingStepRecord {
                axial_strain: c(0),
                radial_strain: c(1),
                volumetric_strain: c(2),
                stress_ratio: c(3),
                sigma_a_pa: c(4),
                sigma_r_pa: c(5),
                p_pa: c(6),
                q_pa: c(7),
                void_ratio: c(8),
                coordination: c(9),
                unbalanced: c(10),
                mean_overlap_ratio: c(11),
                max_overlap_ratio: c(12),
                dem_steps: c(13) as u64,
                total_dem_steps: c(14) as u64,
                dt_s: c(15),
            })
        })
        .collect())
}

/// Write a snapshot into `node`: arrays as datasets, counters and scalars as named lists.
pub fn write_snapshot(node: &Node, s: &Snapshot) -> Result<()> {
    for a in &s.arrays {
        let desc = "DEM state (see src/dem/snapshot.rs)";
        match &a.data {
            ArrayData::F64(v) => node.f64_array(&a.name, &a.shape, v, &a.unit, desc)?,
            ArrayData::I64(v) => node.i64_array(&a.name, &a.shape, v, &a.unit, desc)?,
        }
    }
    let names: Vec<String> = s.counters.iter().map(|c| c.name.clone()).collect();
    let values: Vec<i64> = s.counters.iter().map(|c| c.value).collect();
    node.str_list("counter_names", &names, "names of the integer counters")?;
    node.i64_array(
        "counters",
        &[values.len()],
        &values,
        "1",
        "integer counters and codes",
    )?;
    let names: Vec<String> = s.scalars.iter().map(|c| c.name.clone()).collect();
    let units: Vec<String> = s.scalars.iter().map(|c| c.unit.clone()).collect();
    let values: Vec<f64> = s.scalars.iter().map(|c| c.value).collect();
    node.str_list("scalar_names", &names, "names of the scalars")?;
    node.str_list("scalar_units", &units, "units of the scalars")?;
    node.f64_array(
        "scalars",
        &[values.len()],
        &values,
        "mixed (see scalar_units)",
        "scalar state",
    )?;
    let array_names: Vec<String> = s.arrays.iter().map(|a| a.name.clone()).collect();
    node.str_list(
        "array_names",
        &array_names,
        "the state arrays of this group, in order",
    )
}

/// Read a snapshot written by `write_snapshot` from group `group`.
pub fn read_snapshot(r: &Reader, group: &str) -> Result<Snapshot> {
    let p = |n: &str| format!("{group}/{n}");
    let mut s = Snapshot::default();
    for name in r.str_list(&p("array_names"))? {
        let full = p(&name);
        let unit = r.units(&full)?;
        let data = if r.is_float(&full)? {
            let (v, shape) = r.f64_array(&full)?;
            (ArrayData::F64(v), shape)
        } else {
            let (v, shape) = r.i64_array(&full)?;
            (ArrayData::I64(v), shape)
        };
        s.arrays.push(NamedArray {
            name,
            unit,
            shape: data.1,
            data: data.0,
        });
    }
    let names = r.str_list(&p("counter_names"))?;
    let values = r.i64_array(&p("counters"))?.0;
    s.counters = names
        .into_iter()
        .zip(values)
        .map(|(name, value)| Counter { name, value })
        .collect();
    let names = r.str_list(&p("scalar_names"))?;
    let units = r.str_list(&p("scalar_units"))?;
    let values = r.f64_array(&p("scalars"))?.0;
    s.scalars = names
        .into_iter()
        .zip(units)
        .zip(values)
        .map(|((name, unit), value)| Scalar { name, unit, value })
        .collect();
    Ok(s)
}
