//! The Slurm executor against a real Slurm (CI starts one with `ci/slurm/start-local-slurm.sh`):
//! a small assimilation through job arrays gives the bytes of a local run, survives its
//! driver being killed without submitting twice, retries a killed array task and records its
//! particles as failed once the retries are spent. Without Slurm these tests print a note and
//! pass, unless DEMCAL_REQUIRE_SLURM is set (CI sets it).

mod common;
use common::*;
use demcal::stages::records::Outcome;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The tests share one small cluster: run them one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

const EPOCH: &str = "1700000000";

fn slurm_here(test: &str) -> bool {
    if demcal::slurm::available() {
        return true;
    }
    if std::env::var_os("DEMCAL_REQUIRE_SLURM").is_some() {
        panic!("DEMCAL_REQUIRE_SLURM is set but no Slurm controller answers `scontrol ping`");
    }
    // Straight to the stderr handle: the test harness captures print! but not this.
    let _ = writeln!(
        std::io::stderr(),
        "note: {test} skipped: no Slurm here (start one with `bash ci/slurm/start-local-slurm.sh`)"
    );
    false
}

/// `--set` arguments of each of `sets`, then `extra`.
fn overrides(sets: &[&str], extra: &[&str]) -> Vec<String> {
    sets.iter()
        .flat_map(|s| ["--set", s])
        .chain(extra.iter().copied())
        .map(String::from)
        .collect()
}

/// 200 grains, 4 particles, as the issue's small assimilation.
fn small() -> Vec<String> {
    ["packings.grains=[200]", "filter.particles=4"]
        .iter()
        .flat_map(|s| ["--set".to_string(), s.to_string()])
        .collect()
}

fn cmd(dir: &Path, args: &[String]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_demcal"));
    c.current_dir(dir)
        .args(args)
        .env("SOURCE_DATE_EPOCH", EPOCH);
    c
}

fn run_ok(dir: &Path, args: &[String]) -> Output {
    let o = cmd(dir, args).output().expect("run demcal");
    assert!(
        o.status.success(),
        "demcal {args:?} failed:\n{}{}",
        stdout(&o),
        stderr(&o)
    );
    o
}

/// The driver in the background, its stderr in `<dir>/<log>`.
fn spawn(dir: &Path, args: &[String], log: &str) -> Child {
    let err = std::fs::File::create(dir.join(log)).expect("log file");
    cmd(dir, args)
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .expect("start the driver")
}

fn wait_child(mut c: Child, secs: u64, what: &str) -> std::process::ExitStatus {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(s) = c.try_wait().expect("wait") {
            return s;
        }
        if Instant::now() > end {
            let _ = c.kill();
            let _ = c.wait();
            panic!("{what}: still running after {secs} s");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn wait_until(secs: u64, what: &str, mut ok: impl FnMut() -> bool) {
    let end = Instant::now() + Duration::from_secs(secs);
    while !ok() {
        assert!(
            Instant::now() < end,
            "timed out after {secs} s waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn ledger(dir: &Path) -> serde_json::Value {
    std::fs::read_to_string(dir.join("stages/slurm/ledger.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default()
}

/// `squeue` state of a job or array task (None once Slurm forgot it).
fn job_state(id: &str) -> Option<String> {
    let o = Command::new("squeue")
        .args(["-h", "-r", "-t", "all", "-j", id, "-o", "%T"])
        .output()
        .ok()?;
    let s = String::from_utf8_lossy(&o.stdout).trim().to_string();
    (!s.is_empty()).then_some(s)
}

/// Every .h5 file under `root` (the executor's own folder aside), by relative path.
fn h5_files(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(base: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).expect("read dir").flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.file_name().is_some_and(|n| n != "slurm") {
                    walk(base, &p, out);
                }
            } else if p.extension().is_some_and(|x| x == "h5") {
                let rel = p.strip_prefix(base).expect("prefix").to_path_buf();
                out.insert(rel, std::fs::read(&p).expect("read"));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

/// A wrapper the jobs run demcal through (`run.slurm.demcal`) that holds some tasks back,
/// so that the tests can act while jobs are queued or running.
fn slow_wrapper(dir: &Path, pattern: &str, secs: u32) -> String {
    let path = dir.join("slow-demcal.sh");
    std::fs::write(
        &path,
        format!(
            "#!/bin/bash\ncase \" $* \" in {pattern}) sleep {secs} ;; esac\nexec '{}' \"$@\"\n",
            env!("CARGO_BIN_EXE_demcal")
        ),
    )
    .expect("wrapper");
    format!("run.slurm.demcal=bash {}", path.display())
}

fn outcomes(path: &Path) -> Vec<Outcome> {
    let r = demcal::store::Reader::open_any(path).expect("open");
    demcal::stages::records::read_outcomes(&r).expect("outcomes")
}

#[test]
fn slurm_run_matches_a_local_run_byte_for_byte_and_resumes_without_duplicates() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !slurm_here("slurm_run_matches_a_local_run_byte_for_byte_and_resumes_without_duplicates") {
        return;
    }
    let t0 = Instant::now();
    let local = scratch(|y| y);
    let cluster = scratch(|y| y);
    let mut prepare = small();
    prepare.push("prepare".into());
    run_ok(local.path(), &prepare);
    run_ok(cluster.path(), &prepare);

    let mut args = small();
    args.extend(["assimilate", "--to-step", "3", "--executor", "local"].map(String::from));
    run_ok(local.path(), &args);

    // Two array tasks per step; the driver is killed once it has queued steps 0..=2 (Slurm
    // takes seconds per step, so they are still queued or running then).
    let mut args = small();
    for s in [
        "run.slurm.particles_per_task=2".to_string(),
        "run.slurm.poll_seconds=0.3".into(),
        "run.slurm.steps_ahead=2".into(),
    ] {
        args.extend(["--set".to_string(), s]);
    }
    args.extend(["assimilate", "--to-step", "3", "--executor", "slurm"].map(String::from));
    let driver = spawn(cluster.path(), &args, "driver1.log");
    wait_until(60, "the driver to queue steps 0..=2", || {
        ledger(cluster.path())["chains"]["200"]["2"]["merges"]
            .as_array()
            .is_some_and(|m| !m.is_empty())
    });
    let mut driver = driver;
    driver.kill().expect("kill the driver");
    let _ = driver.wait();

    let mut status = small();
    status.push("status".into());
    let st = stdout(&run_ok(cluster.path(), &status));
    let queued_or_running = st.contains(" queued, ") && !st.contains(" 0 queued, 0 running");
    assert!(
        queued_or_running,
        "no job queued or running after the driver died:\n{st}"
    );

    let driver = spawn(cluster.path(), &args, "driver2.log");
    let rc = wait_child(driver, 120, "the restarted driver");
    let log2 = std::fs::read_to_string(cluster.path().join("driver2.log")).unwrap_or_default();
    assert!(rc.success(), "restarted driver failed:\n{log2}");

    // Every chunk and every merge ran exactly once: nothing was submitted twice.
    let l = ledger(cluster.path());
    for t in 0..=3 {
        let s = &l["chains"]["200"][t.to_string()];
        let chunks = s["chunks"].as_array().expect("chunks");
        assert_eq!(chunks.len(), 2, "step {t}: {s}");
        for c in chunks {
            let a = c["attempts"].as_array().expect("attempts");
            assert_eq!(a.len(), 1, "step {t}: a chunk ran more than once: {c}");
            assert_eq!(a[0]["state"], "completed", "step {t}: {c}");
        }
        let m = s["merges"].as_array().expect("merges");
        assert_eq!(m.len(), 1, "step {t}: merged more than once: {s}");
    }
    let tag = l["tag"].as_str().expect("tag").to_string();
    let listed = Command::new("squeue")
        .args(["-h", "-r", "-t", "all", "-o", "%j"])
        .output()
        .expect("squeue");
    let ours = String::from_utf8_lossy(&listed.stdout)
        .lines()
        .filter(|n| n.starts_with(&format!("demcal-{tag}-")))
        .count();
    assert_eq!(ours, 4 * (2 + 1), "jobs known to Slurm for this run");

    let a = h5_files(&local.path().join("stages"));
    let b = h5_files(&cluster.path().join("stages"));
    assert!(
        b.keys().all(|k| !k.to_string_lossy().contains(".part_")),
        "parts left: {:?}",
        b.keys()
    );
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "the two runs left different files"
    );
    for (k, v) in &a {
        assert!(
            v == &b[k],
            "{} differs between the local and the Slurm run",
            k.display()
        );
    }
    let st = stdout(&run_ok(cluster.path(), &status));
    assert!(st.contains("0 queued, 0 running, 0 failed"), "{st}");

    // --from-step recomputes through Slurm (one array, one merge) to the same bytes.
    let at = args
        .iter()
        .position(|a| a == "--to-step")
        .expect("--to-step");
    let mut again = args[..at].to_vec();
    again.extend(["--from-step", "1", "--to-step", "1", "--executor", "slurm"].map(String::from));
    let o = run_ok(cluster.path(), &again);
    assert!(
        stderr(&o).contains("N200 step 1: submitted array job"),
        "{}",
        stderr(&o)
    );
    let s = &ledger(cluster.path())["chains"]["200"]["1"];
    assert_eq!(s["merges"].as_array().map(|m| m.len()), Some(1), "{s}");
    // (It also leaves the states of step 1, the latest it ran, as a local run would.)
    let after = h5_files(&cluster.path().join("stages"));
    for (k, v) in &b {
        assert!(
            after.get(k) == Some(v),
            "--from-step changed {}",
            k.display()
        );
    }
    let _ = writeln!(
        std::io::stderr(),
        "slurm byte-identity test: {} files identical, {:.0} s",
        a.len(),
        t0.elapsed().as_secs_f64()
    );
}

/// The job of the `n`-th attempt of chunk `k` of step 0, once it is running.
fn running_attempt(dir: &Path, k: usize, n: usize) -> Option<String> {
    let l = ledger(dir);
    let a = l["chains"]["200"]["0"]["chunks"][k]["attempts"]
        .as_array()?
        .clone();
    let last = a.last()?;
    if a.len() != n || last["state"] != "active" {
        return None;
    }
    let job = last["job"].as_str()?.to_string();
    (job_state(&job).as_deref() == Some("RUNNING")).then_some(job)
}

#[test]
fn a_killed_array_task_is_retried_then_recorded_as_failed_and_the_run_goes_on() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !slurm_here("a_killed_array_task_is_retried_then_recorded_as_failed_and_the_run_goes_on") {
        return;
    }
    let dir = scratch(|y| y);
    let mut prepare = small();
    prepare.push("prepare".into());
    run_ok(dir.path(), &prepare);
    // The compaction of particles 0..2 (chunk 0) hangs until it is killed.
    let mut args = small();
    for s in [
        "run.slurm.particles_per_task=2".to_string(),
        "run.slurm.max_retries=1".into(),
        "run.slurm.poll_seconds=0.3".into(),
        "run.slurm.steps_ahead=1".into(),
        slow_wrapper(dir.path(), "*\" compact \"*\" --particles 0..2 \"*", 300),
    ] {
        args.extend(["--set".to_string(), s]);
    }
    args.extend(["assimilate", "--to-step", "2", "--executor", "slurm"].map(String::from));
    let t0 = Instant::now();
    let phase = |what: &str| {
        let _ = writeln!(
            std::io::stderr(),
            "slurm kill test: {what} after {:.0} s",
            t0.elapsed().as_secs_f64()
        );
    };

    // First kill while the driver is stopped: on its return it finds the task cancelled and
    // the merge job left with DependencyNeverSatisfied.
    let mut driver = spawn(dir.path(), &args, "driver1.log");
    let mut job = None;
    wait_until(60, "chunk 0 of the compaction to run", || {
        job = running_attempt(dir.path(), 0, 1);
        job.is_some()
    });
    driver.kill().expect("kill the driver");
    let _ = driver.wait();
    let first = job.expect("job");
    assert!(Command::new("scancel")
        .arg(&first)
        .status()
        .expect("scancel")
        .success());
    let merge = ledger(dir.path())["chains"]["200"]["0"]["merges"][0]["job"]
        .as_str()
        .expect("merge job")
        .to_string();
    wait_until(
        90,
        "Slurm to flag the merge job DependencyNeverSatisfied",
        || {
            let o = Command::new("squeue")
                .args(["-h", "-t", "all", "-j", &merge, "-o", "%r"])
                .output()
                .expect("squeue");
            String::from_utf8_lossy(&o.stdout).contains("DependencyNeverSatisfied")
        },
    );
    phase("first kill, merge job flagged DependencyNeverSatisfied");

    // Second kill while the driver runs: the retry is killed too; the retries are spent.
    let driver = spawn(dir.path(), &args, "driver2.log");
    let mut retry = None;
    wait_until(60, "the retry of chunk 0 to run", || {
        retry = running_attempt(dir.path(), 0, 2);
        retry.is_some()
    });
    let retry = retry.expect("retry");
    assert_ne!(retry, first);
    assert!(Command::new("scancel")
        .arg(&retry)
        .status()
        .expect("scancel")
        .success());
    phase("second kill");
    let rc = wait_child(driver, 120, "the driver");
    let log = std::fs::read_to_string(dir.path().join("driver2.log")).unwrap_or_default();
    assert!(rc.success(), "driver failed:\n{log}");
    phase("run done");
    for want in [
        "was left pending with DependencyNeverSatisfied: cancelled",
        "resubmitted as array job",
        "particles 0..2 recorded as failed after 2 attempts",
    ] {
        assert!(log.contains(want), "driver log lacks {want:?}:\n{log}");
    }

    let l = ledger(dir.path());
    let c = &l["chains"]["200"]["0"]["chunks"][0];
    let attempts = c["attempts"].as_array().expect("attempts");
    assert_eq!(attempts.len(), 2, "{c}");
    for (a, id) in attempts.iter().zip([&first, &retry]) {
        assert_eq!(a["job"], id.as_str());
        assert_eq!(a["state"], "failed", "{a}");
        assert!(
            a["reason"].as_str().unwrap_or("").contains("CANCELLED"),
            "{a}"
        );
    }
    let failure = c["failure"].as_str().expect("failure record");
    assert!(
        failure.contains("CANCELLED") && failure.contains(&retry),
        "{failure}"
    );

    // The failure record is in the step files, carried to the last step; the rest ran.
    let step0 = outcomes(&dir.path().join("stages/compact/N200/step_000.h5"));
    for o in &step0[..2] {
        match o {
            Outcome::Failed {
                reason,
                loading_step,
            } => {
                assert_eq!(*loading_step, 0);
                assert!(
                    reason.starts_with("Slurm: task ") && reason.contains("CANCELLED"),
                    "{reason}"
                );
            }
            o => panic!("particles 0 and 1 should have failed: {o:?}"),
        }
    }
    let step2 = outcomes(&dir.path().join("stages/shear/N200/step_002.h5"));
    assert_eq!(step2[..2], step0[..2], "the failure is carried on");
    assert!(
        step2[3].record().is_some(),
        "particle 3 went on: {:?}",
        step2[3]
    );
    assert!(dir.path().join("stages/filter/N200/step_002.h5").exists());

    let mut status = small();
    status.push("status".into());
    let st = stdout(&run_ok(dir.path(), &status));
    assert!(
        st.contains("loading steps done: 1..=2")
            && st.contains("0 queued, 0 running, 2 failed, 1 chunk(s) recorded as failed")
            && st.contains("recorded as failed N200 compaction particles 0..2"),
        "{st}"
    );
}

/// `demcal diagnose` with no `--config` reads the run's record; its refinement pass (the
/// adequacy check) then runs through the run's Slurm executor as jobs that load the recorded
/// file with every override, the refinement's own included, and gives the bytes of the same
/// pass run locally.
#[test]
fn a_diagnosis_from_the_record_runs_its_refinement_pass_through_slurm() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !slurm_here("a_diagnosis_from_the_record_runs_its_refinement_pass_through_slurm") {
        return;
    }
    let sets = [
        "packings.grains=[200]",
        "filter.particles=16",
        "experiment.steps=4",
        "experiment.axial_strain_per_step=0.005",
        "experiment.masked_steps=[]",
        "diagnose.predict={}",
        "diagnose.refine_particles=4",
        "filter.pruning=null",
        "run.slurm.poll_seconds=0.3",
    ];
    let with = |extra: &[&str]| overrides(&sets, extra);
    let cluster = scratch(|y| y);
    let local = scratch(|y| y);
    run_ok(
        cluster.path(),
        &with(&["--set", "run.executor=slurm", "run"]),
    );
    run_ok(local.path(), &with(&["run"]));
    // The record only: no --config, no --set.
    let out = run_ok(cluster.path(), &["diagnose".to_string()]);
    assert!(stdout(&out).contains("iteration 2"), "{}", stdout(&out));
    let slurm_logs = cluster
        .path()
        .join("stages/iterations/N200/iteration_02/slurm");
    assert!(slurm_logs.exists(), "the refinement pass ran as Slurm jobs");
    run_ok(local.path(), &with(&["diagnose"]));
    let pass = |root: &Path| h5_files(&root.join("stages/iterations/N200/iteration_02"));
    let (a, b) = (pass(cluster.path()), pass(local.path()));
    assert!(a.len() >= 6, "{:?}", a.keys().collect::<Vec<_>>());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (p, bytes) in &a {
        assert!(
            b[p] == *bytes,
            "{} differs from the local pass",
            p.display()
        );
    }
}

#[test]
fn a_joint_calibration_through_slurm_gives_the_bytes_of_a_local_one() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !slurm_here("a_joint_calibration_through_slurm_gives_the_bytes_of_a_local_one") {
        return;
    }
    // Two tests; the second's loading, recording and noise reach the jobs through the
    // override the driver was given (braces, spaces and a colon in one argument).
    let sets = [
        "packings.grains=[200]",
        "filter.particles=4",
        "experiment.steps=3",
        "experiment.masked_steps=[]",
        "experiment.joint={high: {recording: data/toyoura_dtc_0.5MPa_obs100.dat, \
         confining_stress_pa: 5.0e5, axial_strain_per_step: 0.001, steps: 3, masked_steps: [], \
         noise: {stress_ratio: {kind: absolute, value: 0.08, model_error: 0.35}}}}",
        "filter.pruning=null",
        "diagnose.predict={}",
        "run.slurm.poll_seconds=0.3",
    ];
    let with = |extra: &[&str]| overrides(&sets, extra);
    let cluster = scratch(|y| y);
    let local = scratch(|y| y);
    for d in [&cluster, &local] {
        run_ok(d.path(), &with(&["prepare"]));
    }
    run_ok(
        cluster.path(),
        &with(&["--set", "run.executor=slurm", "assimilate"]),
    );
    run_ok(local.path(), &with(&["assimilate"]));
    // The second test's steps ran as Slurm jobs.
    let l = ledger(cluster.path());
    assert!(
        l["chains"]["200"]["6"]["merges"]
            .as_array()
            .is_some_and(|m| !m.is_empty()),
        "step 6 has no Slurm merge job: {l}"
    );
    let (a, b) = (
        h5_files(&cluster.path().join("stages")),
        h5_files(&local.path().join("stages")),
    );
    // Both tests' shear and filter files, step 6 the second test's last.
    for f in ["shear/N200/step_006.h5", "filter/N200/step_006.h5"] {
        assert!(
            a.keys().any(|p| p.ends_with(f)),
            "{f} missing: {:?}",
            a.keys().collect::<Vec<_>>()
        );
    }
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (p, bytes) in &a {
        assert!(b[p] == *bytes, "{} differs from the local run", p.display());
    }
}

/// Copies every file under `from` into `to` (a calibrated run directory, so that two
/// diagnoses start from the same files).
fn copy_tree(from: &Path, to: &Path) {
    for (rel, bytes) in files(from) {
        let p = to.join(rel);
        std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
        std::fs::write(p, bytes).expect("copy");
    }
}

/// A DEM-level extension is a calibration of its own through the stage pipeline
/// (`<run>/diagnose/N<g>/extend_bonds/`): under the Slurm executor its loading steps run as
/// job arrays from that folder's record, and it gives the bytes, and the diagnosis the
/// extension, of the same recalibration run locally.
#[test]
fn a_dem_level_extension_recalibrates_through_slurm_with_the_bytes_of_a_local_one() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if !slurm_here("a_dem_level_extension_recalibrates_through_slurm_with_the_bytes_of_a_local_one")
    {
        return;
    }
    let base: Vec<String> = DEM_TWIN_RUN.iter().map(|s| s.to_string()).collect();
    let local = scratch(|y| y);
    let d = local.path();
    run_ok(d, &[base.clone(), vec!["run".into()]].concat());
    // A twin of the best particle with bonds of 1 MPa hidden (as tests/diagnose_dem.rs).
    let out = run_ok(
        d,
        &[
            "inspect".into(),
            "stages/filter/N200/step_020.h5".into(),
            "--json".into(),
        ],
    );
    let filt: serde_json::Value = serde_json::from_str(&stdout(&out)).expect("JSON");
    let best = filt["filter"]["top_particles"][0]["particle"].to_string();
    let synth = [
        "synth",
        "--model",
        "dem",
        "--particle",
        &best,
        "--seed",
        "3",
        "--out",
        "twin_b.dat",
        "--mechanism",
        "bonds=1",
    ];
    run_ok(
        d,
        &[base.clone(), synth.iter().map(|s| s.to_string()).collect()].concat(),
    );
    let cluster = tempfile::tempdir().expect("temp dir");
    copy_tree(d, cluster.path());

    let diagnose = |dir: &Path, extra: &[&str]| -> serde_json::Value {
        let sets = [
            "experiment.recording=twin_b.dat",
            "diagnose.refine_particles=0",
            "run.slurm.poll_seconds=0.3",
        ];
        let args = [
            base.clone(),
            overrides(&sets, extra),
            vec!["diagnose".into(), "--json".into()],
        ]
        .concat();
        serde_json::from_str(&stdout(&run_ok(dir, &args))).expect("diagnose --json prints JSON")
    };
    let a = diagnose(cluster.path(), &["--set", "run.executor=slurm"]);
    let b = diagnose(d, &[]);
    let sub = Path::new("stages/diagnose/N200/extend_bonds");
    assert!(
        b["extensions"]
            .as_array()
            .is_some_and(|x| x.iter().any(|e| e["mechanism"] == "bonds")),
        "bonds not tried: {:#}",
        b["extensions"]
    );
    let jobs = files(&cluster.path().join(sub))
        .into_keys()
        .filter(|p| p.components().any(|c| c.as_os_str() == "slurm"))
        .count();
    assert!(jobs > 0, "the recalibration ran no Slurm job");
    let (x, y) = (h5_files(&cluster.path().join(sub)), h5_files(&d.join(sub)));
    assert!(x.len() > 5, "{:?}", x.keys().collect::<Vec<_>>());
    assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>());
    for (p, bytes) in &x {
        assert!(
            y[p] == *bytes,
            "{} differs from the local recalibration",
            p.display()
        );
    }
    assert_eq!(a["extensions"], b["extensions"]);
}
