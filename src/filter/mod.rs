//! Sequential importance sampling ("particle filter") over any forward model.
//!
//! Implements "Particle filter / sequential importance sampling" of the method (Cheng et al.
//! 2017): N parameter vectors ("particles", never grains) drawn from a prior with a
//! low-discrepancy sequence, each run through a model that maps parameters to an observation
//! history; at every step the weights are multiplied by a Gaussian likelihood and renormalised,
//! and the normaliser p(y_t | y_1:t-1) accumulates into the model evidence.
//!
//! The filter knows nothing of DEM, files or configuration: it works on plain vectors, so it
//! is tested on analytic models whose posteriors are known in closed form.
//!
//! - [`prior`]: uniform / log-uniform priors, the map from the unit cube, densities.
//! - [`sampler`]: Halton, scrambled Halton, Sobol (Joe-Kuo), Latin hypercube on the unit cube.
//! - [`noise`]: the observation covariance at step t from a per-observable noise model.
//! - [`update`]: [`FilterState`] and the log-space weight update, ESS, evidence.
//! - [`summary`]: weighted mean, std, quantiles, marginal densities, top particles.
//! - [`resample`]: systematic resampling and a weighted-KDE proposal with importance weights.
//! - [`kalman`]: the ensemble-smoother update that places a pass's proposal where the particles point.
//! - [`iterate`]: passes pooled by deterministic-mixture weights, tempered proposals, pruning.
//! - [`model`]: the [`ForwardModel`] trait and [`run_filter`] for models cheap to run whole.
//!
//! Every public type derives `Serialize`/`Deserialize` so a caller can store a filter state and
//! resume it bit-for-bit. Weights of failed particles are `-inf` in log space; they are written
//! as `null` by serde (JSON has no infinity) and read back as `-inf`.

pub mod identify;
pub mod iterate;
pub mod kalman;
pub mod mixture;
pub mod model;
pub mod noise;
pub mod prior;
pub mod resample;
pub mod sampler;
pub mod summary;
pub mod update;

mod linalg;
pub(crate) mod serde_log;
mod sobol_table;

#[cfg(test)]
mod posterior_tests;
#[cfg(test)]
mod validation_tests;

pub use iterate::{
    next_proposal, pooled_posterior, Pass, PooledPosterior, PooledSample, Proposal, ProposalFit,
    ProposalRule, PruneRule,
};
pub use model::{
    filter_trajectories, run_filter, run_filter_with, simulate_ensemble, CovScale, FilterRun,
    ForwardModel, LogWeights, ParticleFailure, RunOptions,
};
pub use noise::{CovFactor, Covariance, NoiseKind, NoiseModel, ObservableNoise};
pub use prior::{ParamPrior, Prior, PriorKind};
pub use resample::{importance_log_weights, systematic, KdeProposal, ProposalOptions};
pub use sampler::{sample_unit, SamplerKind};
pub use summary::{summarize, PosteriorSummary, SummaryOptions};
pub use update::{EssTarget, FilterState, StepReport, ESS_COLLAPSE_THRESHOLD};

use serde::{Deserialize, Serialize};

/// Everything that can go wrong in the filter library. Messages say what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
pub enum FilterError {
    /// A prior bound or kind is unusable.
    #[error("prior of parameter '{name}': {reason}")]
    InvalidPrior { name: String, reason: String },
    /// A vector had the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        what: String,
        expected: usize,
        got: usize,
    },
    /// An argument outside its domain (a NaN observation, a fraction below zero, ...).
    #[error("{0}")]
    InvalidInput(String),
    /// The observation covariance at a step is unusable (zero variance, not positive definite).
    #[error("observation covariance at step {step}: {reason}")]
    Covariance { step: usize, reason: String },
    /// Every particle's model run has failed: there is nothing left to weight.
    #[error(
        "all {n_particles} particles have failed by step {step} (first failure: {first_reason}); \
         no weights can be computed"
    )]
    AllParticlesFailed {
        step: usize,
        n_particles: usize,
        first_reason: String,
    },
    /// Every surviving particle has a likelihood that is zero even in log space.
    #[error(
        "step {step}: the likelihood of every surviving particle is zero (log-likelihood -inf); \
         the observation is incompatible with the whole ensemble under this covariance"
    )]
    AllLikelihoodsZero { step: usize },
}
