//! The loading program of a calibration: one test, or several calibrated at once
//! (`experiment.joint`), their loading steps one after another.
//!
//! A joint calibration shares the parameters across tests and multiplies their likelihoods.
//! Each particle runs every test from the same packing: test 1's loading steps first, then,
//! at the first step of test 2, a fresh compaction from the packing at test 2's confining
//! stress and its first increment, and so on. The stages, their files, resume, the Slurm
//! executor and the iterations therefore see one sequence of loading steps, and the
//! likelihood of the whole sequence is the product over the tests. Only the steps where a
//! test starts, and what a step's loading is, come from here.

use super::Recording;
use crate::config::Experiment;
use std::ops::Range;

/// One test of the program, at its place in the sequence of loading steps.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TestSegment {
    /// The test's label: `main` for `experiment` itself, else its key in `experiment.joint`.
    pub label: String,
    /// Its recording, as configured.
    pub recording: String,
    /// Its first loading step in the sequence (1-based).
    pub first_step: usize,
    /// Its loading steps.
    pub steps: usize,
    /// Lateral stress held during its shear [Pa].
    pub confining_stress_pa: f64,
    /// Axial strain per loading step (fraction).
    pub axial_strain_per_step: f64,
}

impl TestSegment {
    /// Its loading steps in the sequence (1-based, inclusive range as a half-open one).
    pub fn step_range(&self) -> Range<usize> {
        self.first_step..self.first_step + self.steps
    }

    /// The test's own step number (1-based) of sequence step `step`.
    pub fn local_step(&self, step: usize) -> usize {
        step + 1 - self.first_step
    }
}

/// The tests in the order they run, and the masked steps of the sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadingProgram {
    pub tests: Vec<TestSegment>,
    /// Loading steps of the sequence left out of the likelihood (sorted): each test's
    /// `masked_steps` (and the steps before its first recorded point) moved to its place.
    pub masked_steps: Vec<usize>,
}

/// The label of `experiment` itself in a joint calibration.
pub const MAIN_LABEL: &str = "main";

impl LoadingProgram {
    /// The program of `experiment` (its `joint` tests after it, in label order), with each
    /// test's masked steps as resolved (the uncovered steps already added).
    pub fn of(e: &Experiment) -> LoadingProgram {
        let mut tests = Vec::new();
        let mut masked_steps = Vec::new();
        let mut first = 1;
        let all =
            std::iter::once((MAIN_LABEL, e)).chain(e.joint.iter().map(|(l, t)| (l.as_str(), t)));
        for (label, t) in all {
            masked_steps.extend(
                t.masked_steps
                    .iter()
                    .filter(|&&s| s >= 1 && s <= t.steps)
                    .map(|s| s + first - 1),
            );
            tests.push(TestSegment {
                label: label.to_string(),
                recording: t.recording.clone(),
                first_step: first,
                steps: t.steps,
                confining_stress_pa: t.confining_stress_pa,
                axial_strain_per_step: t.axial_strain_per_step,
            });
            first += t.steps;
        }
        masked_steps.sort_unstable();
        masked_steps.dedup();
        LoadingProgram {
            tests,
            masked_steps,
        }
    }

    /// Loading steps of the whole sequence.
    pub fn steps(&self) -> usize {
        self.tests.iter().map(|t| t.steps).sum()
    }

    /// Whether several tests are calibrated at once.
    pub fn is_joint(&self) -> bool {
        self.tests.len() > 1
    }

    /// Whether sequence step `step` is left out of the likelihood.
    pub fn is_masked(&self, step: usize) -> bool {
        self.masked_steps.binary_search(&step).is_ok()
    }

    /// The test sequence step `step` belongs to (step 0, the compaction, is the first test's).
    pub fn test_of(&self, step: usize) -> &TestSegment {
        &self.tests[self.test_index_of(step)]
    }

    /// The index in `tests` of the test sequence step `step` belongs to.
    pub fn test_index_of(&self, step: usize) -> usize {
        self.tests
            .iter()
            .rposition(|t| t.first_step <= step)
            .unwrap_or(0)
    }

    /// The test whose first loading step is `step`, when it is not the first test: its DEM
    /// starts again from the packing.
    pub fn starts_later_test(&self, step: usize) -> Option<&TestSegment> {
        self.tests.iter().skip(1).find(|t| t.first_step == step)
    }

    /// For 0-based row `row` of the sequence, the rows of its test and its row within them
    /// (a noise relative to a test's maximum is relative to that test's).
    pub fn rows_of(&self, row: usize) -> (Range<usize>, usize) {
        let t = self.test_of(row + 1);
        let r = t.first_step - 1..t.first_step - 1 + t.steps;
        (r.clone(), row - r.start)
    }
}

impl Recording {
    /// The recordings of a program's tests one after another (steps, uncovered steps moved
    /// to their place); its hash covers every file.
    pub fn concatenate(parts: &[(&TestSegment, Recording)]) -> Recording {
        let mut out = Recording {
            axial_strain: Vec::new(),
            stress_ratio: Vec::new(),
            volumetric_strain: Vec::new(),
            radial_strain: Vec::new(),
            grid: String::new(),
            uncovered_steps: Vec::new(),
            starts_late: false,
            sha256: String::new(),
        };
        let mut grids = Vec::new();
        let mut hashes = Vec::new();
        for (t, r) in parts {
            out.axial_strain.extend(&r.axial_strain);
            out.stress_ratio.extend(&r.stress_ratio);
            out.volumetric_strain.extend(&r.volumetric_strain);
            out.radial_strain.extend(&r.radial_strain);
            out.uncovered_steps
                .extend(r.uncovered_steps.iter().map(|s| s + t.first_step - 1));
            out.starts_late |= r.starts_late;
            grids.push(format!(
                "{} (steps {}-{}): {}",
                t.label,
                t.first_step,
                t.first_step + t.steps - 1,
                r.grid
            ));
            hashes.push(format!("{}={}", t.label, r.sha256));
        }
        out.grid = grids.join("; ");
        out.sha256 = crate::digest::sha256_hex(hashes.join("\n").as_bytes());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joint() -> Experiment {
        let mut e = Experiment {
            steps: 4,
            masked_steps: vec![4, 9],
            ..Experiment::default()
        };
        e.joint.insert(
            "high".into(),
            Experiment {
                steps: 3,
                masked_steps: vec![1],
                confining_stress_pa: 5e5,
                axial_strain_per_step: 0.001,
                ..Experiment::default()
            },
        );
        e
    }

    #[test]
    fn the_tests_follow_each_other_with_their_masks_moved() {
        let p = LoadingProgram::of(&joint());
        assert_eq!(p.steps(), 7);
        assert!(p.is_joint());
        // Step 9 of the first test is beyond its 4 steps: not carried into the second test.
        assert_eq!(p.masked_steps, vec![4, 5]);
        assert_eq!(p.test_of(0).label, MAIN_LABEL);
        assert_eq!(p.test_of(4).label, MAIN_LABEL);
        assert_eq!(p.test_of(5).label, "high");
        assert_eq!(p.test_of(5).local_step(7), 3);
        assert_eq!(p.test_of(7).confining_stress_pa, 5e5);
        assert!(p.starts_later_test(1).is_none());
        assert_eq!(p.starts_later_test(5).map(|t| t.steps), Some(3));
        assert_eq!(p.rows_of(3), (0..4, 3));
        assert_eq!(p.rows_of(4), (4..7, 0));
    }

    #[test]
    fn a_single_test_is_its_experiment() {
        let e = Experiment::default();
        let p = LoadingProgram::of(&e);
        assert!(!p.is_joint());
        assert_eq!(p.steps(), e.steps);
        assert_eq!(p.masked_steps, e.masked_steps);
        assert_eq!(p.rows_of(10), (0..e.steps, 10));
    }
}
