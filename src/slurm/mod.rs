//! A thin client of Slurm's commands: `sbatch` to submit, `squeue` and `scontrol` to follow,
//! `scancel` to cancel. No accounting database is assumed (`sacct` is never called): a job's
//! state comes from `squeue` for as long as Slurm remembers it (its `MinJobAge`), and the
//! caller's own files are the durable record. Knows nothing of demcal's stages.

mod parse;

pub use parse::{array_spec, parse_job_record, parse_queue, JobRecord};

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// A job, or one task of a job array, as `squeue` shows it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Job {
    /// `PENDING`, `RUNNING`, `COMPLETED`, `FAILED`, `CANCELLED`, ...
    pub state: String,
    /// Why it is pending or why it ended (`Resources`, `Dependency`,
    /// `DependencyNeverSatisfied`, `NonZeroExitCode`, `None`, ...).
    pub reason: String,
    pub name: String,
}

/// Every job of this user that Slurm still knows, by id: `123`, or `123_4` for task 4 of
/// array job 123.
pub type Queue = HashMap<String, Job>;

/// The reason of a job whose dependency can never be satisfied (it never runs by itself).
pub const NEVER_SATISFIED: &str = "DependencyNeverSatisfied";

/// True when a job in `state` is over (successfully or not).
pub fn is_finished(state: &str) -> bool {
    matches!(
        state,
        "COMPLETED"
            | "FAILED"
            | "CANCELLED"
            | "TIMEOUT"
            | "NODE_FAIL"
            | "OUT_OF_MEMORY"
            | "PREEMPTED"
            | "BOOT_FAIL"
            | "DEADLINE"
            | "REVOKED"
    )
}

/// The array job of a task id (`123_4` -> `123`; a plain job id is its own).
pub fn array_of(id: &str) -> &str {
    id.split_once('_').map(|(a, _)| a).unwrap_or(id)
}

fn run(program: &str, args: &[String]) -> std::result::Result<String, String> {
    let out = Command::new(program).args(args).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            format!("`{program}` not found: is Slurm installed on this machine (its client commands on PATH)?")
        } else {
            format!("cannot run `{program}`: {e}")
        }
    })?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).to_string())
    } else {
        let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
        Err(format!(
            "`{program} {}` failed ({}): {err}",
            args.join(" "),
            out.status
        ))
    }
}

/// Messages of a controller that is briefly unreachable or busy: worth another try.
fn transient(msg: &str) -> bool {
    [
        "Unable to contact slurm controller",
        "Socket timed out",
        "Resource temporarily unavailable",
        "Slurm temporarily unable",
        "Zero Bytes were transmitted",
    ]
    .iter()
    .any(|m| msg.contains(m))
}

/// Check that the Slurm commands are here and the controller answers.
pub fn check() -> Result<()> {
    let ping = run("scontrol", &["ping".to_string()]).map_err(|e| {
        Error::input(format!(
            "{e}\n  (run.executor is slurm, or --executor slurm was given: run on a machine that submits to Slurm, or use the local executor)"
        ))
    })?;
    if !ping.contains("is UP") {
        return Err(Error::input(format!(
            "the Slurm controller does not answer (`scontrol ping`: {})",
            ping.trim()
        )));
    }
    Ok(())
}

/// True when Slurm's commands work here and the controller is up (for tests and status).
pub fn available() -> bool {
    check().is_ok()
}

/// `sbatch --parsable OPTIONS SCRIPT`: the job id (the array job id for an array).
/// A request sbatch refuses (bad partition, more CPUs than a node has...) is an input error.
pub fn submit(script: &Path, options: &[String]) -> Result<String> {
    let mut args = vec!["--parsable".to_string()];
    args.extend(options.iter().cloned());
    args.push(script.display().to_string());
    let mut tries = 0;
    loop {
        tries += 1;
        match run("sbatch", &args) {
            Ok(out) => {
                let id = out.trim().split(';').next().unwrap_or("").trim().to_string();
                if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
                    return Err(Error::failed(format!(
                        "sbatch printed {:?} where a job id was expected",
                        out.trim()
                    )));
                }
                return Ok(id);
            }
            Err(e) if transient(&e) && tries < 4 => {
                eprintln!("slurm: {e}; trying again");
                std::thread::sleep(Duration::from_secs(2 * tries));
            }
            Err(e) if transient(&e) => return Err(Error::failed(e)),
            Err(e) => {
                return Err(Error::input(format!(
                    "{e}\n  (check the run.slurm options: partition, time_limit, cpus_per_task, particles_per_task (an array larger than the cluster's MaxArraySize is refused), extra_sbatch_flags)"
                )))
            }
        }
    }
}

/// Every job of this user that Slurm still knows (pending, running, or ended less than
/// `MinJobAge` ago), one entry per array task.
pub fn queue() -> Result<Queue> {
    let mut args: Vec<String> = ["-h", "-r", "-t", "all", "-o", "%i|%T|%r|%j", "-u"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.push(user()?);
    run("squeue", &args)
        .map(|out| parse_queue(&out))
        .map_err(Error::failed)
}

/// The user whose jobs these are, as sbatch submits them (`squeue -u`; `--me` needs Slurm
/// 20.11): the effective user, not `$USER`, which `su` may leave behind.
fn user() -> Result<String> {
    static USER: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    if let Some(u) = USER.get() {
        return Ok(u.clone());
    }
    let u = run("id", &["-un".to_string()])
        .map(|u| u.trim().to_string())
        .map_err(|e| Error::failed(format!("cannot tell the user name: {e}")))?;
    Ok(USER.get_or_init(|| u).clone())
}

/// `scancel IDS` (jobs or array tasks). Ids Slurm no longer knows are not an error.
pub fn cancel(ids: &[String]) -> Result<()> {
    if ids.is_empty() {
        return Ok(());
    }
    match run("scancel", ids) {
        Ok(_) => Ok(()),
        Err(e) if e.contains("Invalid job id") || e.contains("already completing or completed") => {
            Ok(())
        }
        Err(e) => Err(Error::failed(e)),
    }
}

/// What Slurm says about how a job ended (`scontrol show job -o`): state, reason and exit
/// code, e.g. `FAILED, Reason=NonZeroExitCode, ExitCode=1:0`. None once Slurm forgot it.
pub fn describe(id: &str) -> Option<String> {
    let out = run(
        "scontrol",
        &["show".into(), "job".into(), "-o".into(), id.into()],
    )
    .ok()?;
    let r = parse_job_record(&out)?;
    Some(format!(
        "{}, Reason={}, ExitCode={}",
        r.state, r.reason, r.exit_code
    ))
}

/// Jobs by name (for adopting a submission whose id was never written down).
pub fn ids_named<'a>(q: &'a Queue, name: &str) -> Vec<&'a str> {
    let mut ids: Vec<&str> = q
        .iter()
        .filter(|(_, j)| j.name == name)
        .map(|(id, _)| id.as_str())
        .collect();
    ids.sort();
    ids
}
