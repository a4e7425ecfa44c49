//! `--particles a..b` part files and `demcal merge`: the merged step files are byte-identical
//! to a run of every particle at once; a missing, overlapping, foreign or damaged part is
//! refused (exit 2) with the command to rerun. Also the job scripts of `demcal slurm script`,
//! run by bash as Slurm would run them, and the executor's errors. No Slurm needed.

mod common;
use common::*;
use std::path::Path;
use std::process::{Command, Output};

/// 200 grains, 4 particles; the run's clock pinned so two run directories match.
fn run(dir: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_demcal"))
        .current_dir(dir)
        .args([
            "--set",
            "packings.grains=[200]",
            "--set",
            "filter.particles=4",
        ])
        .args(extra)
        .env("SOURCE_DATE_EPOCH", "1700000000")
        .output()
        .expect("run demcal")
}

fn ok(dir: &Path, extra: &[&str]) -> Output {
    let o = run(dir, extra);
    assert!(
        o.status.success(),
        "demcal {extra:?}: {}{}",
        stdout(&o),
        stderr(&o)
    );
    o
}

fn refused(dir: &Path, extra: &[&str], want: &[&str]) {
    let o = run(dir, extra);
    assert_eq!(o.status.code(), Some(2), "demcal {extra:?}: {}", stderr(&o));
    let e = stderr(&o);
    for w in want {
        assert!(e.contains(w), "demcal {extra:?}: stderr lacks {w:?}:\n{e}");
    }
    assert!(!e.contains("panicked"), "{e}");
}

fn read(dir: &Path, rel: &str) -> Vec<u8> {
    std::fs::read(dir.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

const STEP_FILES: [&str; 4] = [
    "stages/compact/N200/step_000.h5",
    "stages/states/N200/step_000.h5",
    "stages/shear/N200/step_001.h5",
    "stages/states/N200/step_001.h5",
];

fn part_files(dir: &Path) -> Vec<String> {
    let mut v = Vec::new();
    for s in ["compact", "shear", "states"] {
        if let Ok(rd) = std::fs::read_dir(dir.join("stages").join(s).join("N200")) {
            for e in rd.flatten() {
                let n = e.file_name().to_string_lossy().to_string();
                if n.contains(".part_") && n.ends_with(".h5") {
                    v.push(n);
                }
            }
        }
    }
    v
}

#[test]
fn merged_parts_are_byte_identical_to_a_whole_step() {
    let whole = scratch(|y| y);
    let split = scratch(|y| y);
    for d in [whole.path(), split.path()] {
        ok(d, &["prepare"]);
        ok(d, &["sample"]);
    }
    ok(whole.path(), &["compact"]);
    ok(whole.path(), &["shear", "--step", "1"]);

    ok(split.path(), &["compact", "--particles", "0..1"]);
    ok(
        split.path(),
        &["compact", "--grains", "200", "--particles", "1..=3"],
    );
    let o = ok(split.path(), &["merge", "--step", "0"]);
    assert!(stdout(&o).contains("(from 2 parts)"), "{}", stdout(&o));
    for r in ["2..4", "0..2"] {
        ok(split.path(), &["shear", "--step", "1", "--particles", r]);
    }
    ok(split.path(), &["merge", "--step", "1", "--grains", "200"]);
    for f in STEP_FILES {
        assert!(
            read(whole.path(), f) == read(split.path(), f),
            "{f} differs"
        );
    }
    assert!(
        part_files(split.path()).is_empty(),
        "{:?}",
        part_files(split.path())
    );
    // Merging again with no parts left is a no-op; the weights follow as usual.
    let o = ok(split.path(), &["merge", "--step", "1"]);
    assert!(stdout(&o).contains("already merged"), "{}", stdout(&o));
    ok(whole.path(), &["filter", "--step", "1"]);
    ok(split.path(), &["filter", "--step", "1", "--grains", "200"]);
    let f = "stages/filter/N200/step_001.h5";
    assert!(
        read(whole.path(), f) == read(split.path(), f),
        "{f} differs"
    );
}

#[test]
fn merge_refuses_missing_overlapping_foreign_and_damaged_parts() {
    let dir = scratch(|y| y);
    let d = dir.path();
    ok(d, &["prepare"]);
    ok(d, &["sample"]);
    ok(d, &["compact", "--particles", "0..2"]);
    let merge = ["merge", "--step", "0"];
    refused(
        d,
        &merge,
        &[
            "particles 2..4 have no part",
            "demcal compact --grains 200 --particles 2..4",
        ],
    );
    assert!(!d.join("stages/compact/N200/step_000.h5").exists());

    ok(d, &["compact", "--particles", "1..3"]);
    refused(d, &merge, &["step_000.part_00001-00003.h5 overlaps"]);
    for dir in ["compact", "states"] {
        std::fs::remove_file(d.join(format!("stages/{dir}/N200/step_000.part_00001-00003.h5")))
            .unwrap();
    }

    // A part made under another configuration (other DEM damping, forced past the run's
    // record), then merged under the run's own (forced back).
    ok(
        d,
        &[
            "--force",
            "--set",
            "dem.damping=0.3",
            "compact",
            "--particles",
            "2..4",
        ],
    );
    refused(
        d,
        &["merge", "--step", "0"],
        &["dem.damping: recorded 0.3, given 0.2", "--force"],
    );
    refused(
        d,
        &["--force", "merge", "--step", "0"],
        &[
            "step_000.part_00002-00004.h5",
            "made under a different configuration",
        ],
    );

    // A damaged (truncated) part. (The refused merge wrote nothing, so the run's record
    // still says 0.3: the part is remade under --force.)
    ok(d, &["--force", "compact", "--particles", "2..4"]);
    let p = d.join("stages/compact/N200/step_000.part_00002-00004.h5");
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
    refused(d, &merge, &["step_000.part_00002-00004.h5"]);

    // A part under the name of another (particles 0..2 copied over the part 2..4).
    ok(d, &["compact", "--particles", "2..4"]);
    for dir in ["compact", "states"] {
        let from = d.join(format!("stages/{dir}/N200/step_000.part_00000-00002.h5"));
        let to = d.join(format!("stages/{dir}/N200/step_000.part_00002-00004.h5"));
        std::fs::copy(from, to).unwrap();
    }
    refused(d, &merge, &["particle_start is 0, expected 2"]);
    ok(d, &["compact", "--particles", "2..4"]);
    ok(d, &merge);
    assert!(d.join("stages/compact/N200/step_000.h5").exists());
}

#[test]
fn bad_particle_ranges_grain_counts_and_missing_parts_exit_2() {
    let dir = scratch(|y| y);
    let d = dir.path();
    ok(d, &["prepare"]);
    ok(d, &["sample"]);
    refused(
        d,
        &["compact", "--particles", "3..9"],
        &["--particles 3..9", "b <= 4"],
    );
    refused(d, &["compact", "--particles", "4..2"], &["empty range"]);
    refused(d, &["compact", "--particles", "7"], &["expected a..b"]);
    refused(
        d,
        &["compact", "--grains", "999"],
        &["--grains 999", "packings.grains"],
    );
    refused(d, &["merge", "--step", "0"], &["no part files", "a..b"]);
    refused(d, &["merge", "--step", "101"], &["--step 101"]);
}

#[test]
fn the_slurm_executor_without_slurm_is_a_clear_error() {
    let dir = scratch(|y| y);
    let d = dir.path();
    ok(d, &["prepare"]);
    let empty = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_demcal"))
        .current_dir(d)
        .args([
            "--set",
            "packings.grains=[200]",
            "--set",
            "filter.particles=4",
        ])
        .args(["assimilate", "--executor", "slurm", "--to-step", "1"])
        .env("PATH", empty.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`scontrol` not found") && stderr(&o).contains("local executor"),
        "{}",
        stderr(&o)
    );
    refused(
        d,
        &["--set", "run.slurm.time_limit=1h", "status"],
        &["run.slurm.time_limit: expected a Slurm time limit"],
    );
    refused(
        d,
        &[
            "--set",
            "run.slurm.extra_sbatch_flags=[account=geo]",
            "status",
        ],
        &["run.slurm.extra_sbatch_flags"],
    );
    refused(
        d,
        &["--set", "run.executor=cluster", "status"],
        &["run.executor"],
    );
}

/// The scripts `demcal slurm script` writes, run by bash with the variables Slurm sets: the
/// array tasks' part files merge into the bytes of a local compaction.
#[test]
fn slurm_scripts_run_by_bash_reproduce_a_local_step() {
    let local = scratch(|y| y);
    let dir = scratch(|y| {
        y.replace("# partition: compute", "partition: debug")
            .replace(
                "extra_sbatch_flags: []",
                "extra_sbatch_flags: [\"--account=geo\"]",
            )
            .replace("time_limit: \"01:00:00\"", "time_limit: \"00:30:00\"")
            .replace("particles_per_task: 4", "particles_per_task: 3")
    });
    let d = dir.path();
    for x in [local.path(), d] {
        ok(x, &["prepare"]);
        ok(x, &["sample"]);
    }
    ok(local.path(), &["compact"]);

    let out = d.join("scripts");
    let o = ok(d, &["slurm", "script", "--step", "0", "--out", "scripts"]);
    assert!(stdout(&o).contains("wrote 2 files"), "{}", stdout(&o));
    let array = std::fs::read_to_string(out.join("N200_step_000_compact.sbatch")).unwrap();
    for want in [
        "#SBATCH --array=0-1\n",
        "#SBATCH --partition=debug\n",
        "#SBATCH --account=geo\n",
        "#SBATCH --time=00:30:00\n",
        "#SBATCH --cpus-per-task=1\n",
        "'packings.grains=[200]'",
        "compact --grains 200 --particles \"$first..$last\"",
    ] {
        assert!(
            array.contains(want),
            "array script lacks {want:?}:\n{array}"
        );
    }
    let merge = std::fs::read_to_string(out.join("N200_step_000_merge.sbatch")).unwrap();
    assert!(merge.contains("merge --step 0 --grains 200"), "{merge}");
    assert!(
        !merge.contains(" filter "),
        "no weights at step 0:\n{merge}"
    );
    for task in ["0", "1"] {
        let s = Command::new("bash")
            .arg(out.join("N200_step_000_compact.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", task)
            .env("SOURCE_DATE_EPOCH", "1700000000")
            .output()
            .unwrap();
        assert!(s.status.success(), "task {task}: {}", stderr(&s));
    }
    assert_eq!(part_files(d).len(), 4, "{:?}", part_files(d));
    let s = Command::new("bash")
        .arg(out.join("N200_step_000_merge.sbatch"))
        .output()
        .unwrap();
    assert!(s.status.success(), "merge: {}", stderr(&s));
    for f in &STEP_FILES[..2] {
        assert!(read(local.path(), f) == read(d, f), "{f} differs");
    }

    // Every step, with a submit script chaining them; all valid bash.
    let o = ok(
        d,
        &[
            "--set",
            "experiment.steps=3",
            "slurm",
            "script",
            "--out",
            "all",
        ],
    );
    assert!(stdout(&o).contains("wrote 9 files"), "{}", stdout(&o));
    let submit = std::fs::read_to_string(d.join("all/submit_N200.sh")).unwrap();
    assert!(
        submit.contains("--dependency=afterok:${a%%;*} N200_step_003_merge.sbatch"),
        "{submit}"
    );
    let shear = std::fs::read_to_string(d.join("all/N200_step_002_shear.sbatch")).unwrap();
    assert!(shear.contains("shear --step 2 --grains 200"), "{shear}");
    for e in std::fs::read_dir(d.join("all")).unwrap().flatten() {
        let s = Command::new("bash")
            .arg("-n")
            .arg(e.path())
            .output()
            .unwrap();
        assert!(s.status.success(), "{}: {}", e.path().display(), stderr(&s));
    }
}
