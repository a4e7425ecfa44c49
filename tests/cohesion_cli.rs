//! Cohesive bonds through the command line: `triax --param C=...` reports its bonds, and a
//! calibration with `priors.cohesion_pa` carries a sixth parameter by name through the
//! stages, the summary and the figures.

mod common;
use common::*;

use common::SMALL_RUN as SMALL;

fn with_small<'a>(args: &[&'a str]) -> Vec<&'a str> {
    SMALL.iter().copied().chain(args.iter().copied()).collect()
}

#[test]
fn a_calibrated_cohesion_is_a_named_parameter_of_the_run() {
    let dir = assert_a_calibrated_parameter(
        &["priors.cohesion_pa={kind: uniform, lower: 0.0, upper: 1.0e6}"],
        "cohesion_pa",
        0.0..=1e6,
    );

    // One simulation with bonds: their count after the compaction and after each step.
    let out = demcal(
        dir.path(),
        &with_small(&["triax", "--param", "C=5e5", "--steps", "2", "--json"]),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let t: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let bonds: Vec<u64> = t["bonds"]
        .as_array()
        .unwrap_or_else(|| panic!("no bonds in {t}"))
        .iter()
        .map(|b| b.as_u64().unwrap())
        .collect();
    assert_eq!(bonds.len(), 3, "{bonds:?}");
    assert!(bonds[0] > 200, "bonds on the contacts: {bonds:?}");
    assert!(bonds.windows(2).all(|w| w[1] <= w[0]), "{bonds:?}");
    let out = demcal(
        dir.path(),
        &with_small(&["triax", "--steps", "1", "--json"]),
    );
    let t: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert!(t["bonds"].is_null(), "no cohesion, no bonds: {t}");
}
