//! Diagnosis of missing physics: when the calibrated model and the recording differ, locate
//! where, rank the candidate mechanisms of a catalogue, add the best one, recalibrate and
//! verify the fit improves (the method of `DISCREPANCY.md`).
//!
//! The loop ([`procedure::diagnose`]): [`gate`] (adequacy checks from the stored ensemble),
//! [`locate`] (mismatch map, change points, windowed drift, evidence loss), [`rank`] (score
//! test on signatures projected orthogonal to the base sensitivities of [`sensitivity`]),
//! [`extend`] (recalibrate, ln Bayes factor, acceptance rule), [`report`] (text and JSON).
//!
//! - [`layout`]: what a history's rows are (tests at one or more confining stresses).
//! - [`mechanisms`]: the catalogue, one file per mechanism.
//! - [`model`]: the base-model trait, the extended model (a `filter::ForwardModel`).
//! - [`calibrate`] (with [`optimise`], [`proposal`]): calibration of cheap models through the
//!   filter; [`stored`]: measurement-level extensions on stored trajectories (no rerun).
//! - [`ensemble`], [`noise`], [`stats`]: the shared data and numerics.
//! - [`standin`]: a fast stress-dilatancy **test/demo** model with the DEM-like terms;
//!   [`synth`]: twin recordings; [`twin_suite`], [`suite_report`]: the twin experiments.
//!
//! Histories are rows (loading steps) x [stress ratio sigma_a/sigma_r, eps_v], eps_v a
//! fraction, compression positive.

pub mod calibrate;
pub mod ensemble;
pub mod extend;
pub mod gate;
pub mod layout;
pub mod locate;
pub mod mechanisms;
pub mod model;
pub mod noise;
pub mod optimise;
pub mod procedure;
pub mod proposal;
pub mod rank;
pub mod report;
pub mod sensitivity;
pub mod standin;
pub mod stats;
pub mod stored;
pub mod suite_report;
pub mod synth;
pub mod twin_suite;

/// Everything that can go wrong in diagnose. Messages say what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiagnoseError {
    /// An argument is unusable (wrong length, out of range, non-finite).
    #[error("{0}")]
    InvalidInput(String),
    /// The filter refused (message from the filter).
    #[error("filter: {0}")]
    Filter(String),
    /// A model run failed.
    #[error("model run failed: {0}")]
    Model(String),
}

#[cfg(test)]
mod tests;
