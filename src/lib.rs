//! demcal: calibrate DEM micro-parameters against a drained triaxial test with a particle
//! filter, and find the physics the model leaves out.
//!
//! Modules, arrows pointing one way (see `docs/architecture.md`):
//! `dem` (the engine) and `filter` (sequential importance sampling) know nothing of each other
//! or of files; `store` owns the HDF5 schema; `stages` glues them into subcommands;
//! `diagnose` works on any forward model through the filter's trait; `plot` draws figures.

pub mod config;
pub mod dem;
pub mod diagnose;
pub mod digest;
pub mod error;
pub mod experiment;
pub mod filter;
pub mod packing;
pub mod plot;
pub mod rng;
pub mod slurm;
pub mod stages;
pub mod store;
