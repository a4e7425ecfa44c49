//! The machine code of the hot loops changes no byte (`dem::machine_code`).

use super::support::*;
use crate::dem::machine_code::MachineCode;
use crate::dem::triaxial::{self, LoadingRates};
use crate::dem::Simulation;

/// Shear increments from one compacted state in the detected and in the portable machine code:
/// the records and the full states must be the same bytes. Where the processor has no AVX2 both
/// runs are portable and the test says so.
fn same_bytes_either_way(base: Simulation) {
    let rates = LoadingRates::default();
    let mut fast = base.clone();
    let mut portable = base;
    portable.use_portable_code();
    assert_eq!(portable.machine_code(), MachineCode::Portable);
    if fast.machine_code() == MachineCode::Portable {
        eprintln!("this processor has no AVX2: both runs are portable");
    }
    for _ in 0..3 {
        let a = triaxial::shear_increment(&mut fast, 0.002, 1e5, &rates, &long_budget()).unwrap();
        let b =
            triaxial::shear_increment(&mut portable, 0.002, 1e5, &rates, &long_budget()).unwrap();
        assert_eq!(a, b, "the loading-step records differ");
    }
    assert!(fast.step_count() > 100, "the increments ran DEM steps");
    assert_eq!(fast.snapshot(), portable.snapshot(), "the states differ");
}

#[test]
fn the_avx2_code_gives_the_bytes_of_the_portable_code_cl() {
    same_bytes_either_way(compacted_cl());
}

#[test]
fn the_avx2_code_gives_the_bytes_of_the_portable_code_hm() {
    same_bytes_either_way(compacted_hm());
}
