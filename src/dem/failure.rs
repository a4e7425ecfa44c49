//! How a simulation fails: a reason and the DEM step, never a panic.

/// Why a simulation was declared failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FailureReason {
    /// A position, force or cell quantity became NaN or infinite.
    #[error("non-finite state: {0}")]
    NonFinite(String),
    /// The motion exploded (typically a time step above the stability limit).
    #[error("numerical blow-up: {0}")]
    BlowUp(String),
    /// The loading step did not reach equilibrium within its DEM step budget.
    #[error(
        "no equilibrium within {budget} DEM steps (last unbalanced force {unbalanced:.3e}, \
         largest relative stress error {stress_error:.3e})"
    )]
    NoEquilibrium {
        /// The budget that was exhausted.
        budget: u64,
        /// Unbalanced force ratio at the end.
        unbalanced: f64,
        /// Largest relative error of a stress-controlled axis at the end.
        stress_error: f64,
    },
    /// Grains interpenetrate more than the configured bound (physically invalid result).
    #[error(
        "mean overlap is {mean_ratio:.4} of the mean pair radius (largest {max_ratio:.4}), beyond the bound {bound:.4}"
    )]
    OverlapBeyondBound {
        /// Mean overlap / ((r1 + r2)/2).
        mean_ratio: f64,
        /// Largest overlap / ((r1 + r2)/2).
        max_ratio: f64,
        /// The bound.
        bound: f64,
    },
    /// The request itself was not valid for this simulation.
    #[error("invalid request: {0}")]
    InvalidInput(String),
}

/// A failed simulation: the reason and the DEM step at which it was detected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("DEM simulation failed at DEM step {dem_step}: {reason}")]
pub struct DemFailure {
    /// Why.
    pub reason: FailureReason,
    /// Total DEM step count when detected.
    pub dem_step: u64,
}

impl DemFailure {
    /// A failure of `reason` at `dem_step`.
    pub fn new(reason: FailureReason, dem_step: u64) -> DemFailure {
        DemFailure { reason, dem_step }
    }
}
