//! The DEM engine: spheres in a deformable periodic cell, contact laws with rolling and
//! twisting resistance, a PeriTriaxController-like servo and the drained triaxial programme.
//!
//! It knows nothing of files, filters or YAML. Physics follows YADE 2023.02a, the code the
//! paper's authors used; every formula names the YADE class it matches.
//!
//! # Library API
//! - [`math`]: `Vec3`, `Mat3`.
//! - [`grains::Grains`]: structure of arrays (position, fluctuation velocity, angular velocity,
//!   radius, mass, inertia, force, torque).
//! - [`cell::PeriodicCell`]: box cell with diagonal deformation gradient and velocity gradient.
//! - [`broadphase::NeighborList`]: cell list + Verlet skin; rebuilt only when a contact could be
//!   missed; pairs in canonical (i, j) order; carries the contact history ([`contacts`]).
//! - [`laws`]: `trait ContactLaw`; [`laws::LinearMoment`] (CL) and [`laws::HertzMindlin`] (HM),
//!   one file each; [`laws::Law`] picks one at run time.
//! - [`params`]: [`MicroParams`] (`young_pa`, `poisson`, `rolling_stiffness` = beta_m,
//!   `rolling_strength` = eta_m, `friction_deg`), [`LawKind`], [`MomentMode`], [`Settings`].
//! - [`simulation::Simulation`]: owns everything; [`Simulation::step`],
//!   [`Simulation::canonicalize`], [`Simulation::snapshot`] / [`Simulation::restore`].
//! - [`integrator`] (leapfrog + Cundall damping), [`timestep`] (GlobalStiffnessTimeStepper),
//!   [`servo`] (PeriTriaxController, dynCell), [`measures`] (Love-Weber stress, unbalanced
//!   force, coordination, porosity, void ratio, energies, overlaps).
//! - [`snapshot::Snapshot`]: the full state as named plain arrays for the HDF5 layer.
//! - [`triaxial`]: densification by friction reduction, isotropic compaction, one axial strain
//!   increment; plain records; failures as [`DemFailure`].
//! - [`walls::Walls`]: six rigid walls around the specimen (`dem.boundary: walls`), frictionless
//!   at the sides, frictional platens; stress and strain measured on the walls.
//! - [`packing::Packing`]: radii + positions + cell, YADE text format.
//! - [`bench`]: the measurement behind `demcal bench`.
//!
//! # Determinism
//! One simulation runs on one thread in a fixed order: same inputs, same bits. The contact
//! list is sorted by (i, j), forces are summed in that order, and at every loading-step boundary
//! the state is canonicalised (positions wrapped, neighbour list rebuilt) in both the straight
//! and the resumed run, so resuming from a snapshot is bit-identical to never stopping.
//!
//! # Moment law of HM: the default and the YADE-compatible mode
//! YADE's CL and HM classes define beta_m differently (RESULTS.md). [`MomentMode::Scaled`], the
//! default, gives both laws the CL meaning (kr = ktw = beta_m ks R1 R2, caps eta_m min(R1, R2)
//! Fn on rolling and twisting), so beta_m and eta_m are dimensionless and comparable across
//! laws. [`MomentMode::YadeCompatible`] reproduces the authors' HM runs: krot = ktwist = beta_m
//! in N m/rad, rolling cap eta_m (R1 + R2)/2 Fn, twisting uncapped.

// `!(a < b)` is used on purpose: it is also true when a value is NaN, which must count as
// "not safe" (rebuild, not touching, invalid input) rather than slip through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bench;
pub mod boundary;
pub mod broadphase;
pub mod cell;
pub mod contacts;
pub mod failure;
pub mod forces;
pub mod grains;
pub mod integrator;
pub mod lanes;
pub mod laws;
pub mod machine_code;
pub mod math;
pub mod measures;
pub mod packing;
pub mod params;
pub mod servo;
pub mod simulation;
pub mod snapshot;
pub mod timestep;
pub mod triaxial;
pub mod walls;

#[cfg(test)]
mod tests;

pub use failure::{DemFailure, FailureReason};
pub use math::{Mat3, Vec3};
pub use packing::Packing;
pub use params::{LawKind, MicroParams, MomentMode, Settings};
pub use simulation::Simulation;
pub use snapshot::Snapshot;
