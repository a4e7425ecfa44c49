//! The sbatch scripts of the Slurm executor: per loading step, an array script (task k runs
//! `demcal shear --step t --particles a..b` on chunk k; `compact` at step 0) and a merge
//! script (`demcal merge --step t`, then `demcal filter --step t`). The driver submits these
//! very files; `demcal slurm script` writes them for other tooling, with a submit script that
//! chains them. Array ranges and dependencies are given on the sbatch command line.

use crate::config::Resolved;
use crate::error::{Error, Result};
use crate::stages::layout;
use crate::store;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// How a job starts demcal on the same configuration as the driver: the command, the
/// configuration file and run directory (absolute), and the `--set` overrides.
#[derive(Clone, Debug)]
pub struct Launch {
    /// Shell text that runs demcal (already quoted).
    pub demcal: String,
    pub config: PathBuf,
    /// The run directory the jobs are given (`--run-dir`).
    pub run_dir: PathBuf,
    /// The folder of this pass's stage files (the run directory for pass 1), which holds
    /// the executor's own files.
    pub stage_dir: PathBuf,
    /// The pass the jobs work on (`--iteration`; none for pass 1).
    pub iteration: Option<usize>,
    pub sets: Vec<String>,
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(p)
        .map_err(|e| Error::input(format!("{}: cannot resolve the path: {e}", p.display())))
}

/// Quote for a POSIX shell.
pub fn sh(s: &str) -> String {
    if !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+@%".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

impl Launch {
    /// The launch of this configuration (creates the run directory if needed).
    pub fn new(cfg: &Resolved) -> Result<Launch> {
        std::fs::create_dir_all(&cfg.run_dir)
            .map_err(|e| Error::failed(format!("{}: cannot create: {e}", cfg.run_dir.display())))?;
        let demcal = match &cfg.config.run.slurm.demcal {
            Some(cmd) => cmd.trim().to_string(),
            None => {
                let exe = std::env::current_exe().map_err(|e| {
                    Error::failed(format!("cannot find the running demcal binary: {e}"))
                })?;
                sh(&exe.display().to_string())
            }
        };
        // The jobs load the file the configuration came from with every override since (for
        // one read from the run's record, e.g. `diagnose` given no --config, the record's own
        // path is no configuration file), so the file must still be the one read.
        let o = cfg.origin();
        let bytes = std::fs::read(&o.file).map_err(|e| {
            Error::input(format!(
                "{}: the configuration file, which the Slurm jobs load, cannot be read ({e}); pass --config FILE",
                o.file.display()
            ))
        })?;
        if crate::digest::sha256_hex(&bytes) != o.file_sha256 {
            return Err(Error::input(format!(
                "{}: changed since it was read, so the Slurm jobs would load another configuration; pass --config FILE",
                o.file.display()
            )));
        }
        let (config, sets) = (absolute(&o.file)?, o.sets.clone());
        Ok(Launch {
            demcal,
            config,
            run_dir: absolute(&cfg.root_dir)?,
            stage_dir: absolute(&cfg.run_dir)?,
            iteration: cfg.iteration.as_ref().map(|i| i.number),
            sets,
        })
    }

    /// `demcal --config C --run-dir R --set ... --set run.threads=<cpus>` (then the subcommand).
    fn command(&self, threads: usize) -> String {
        let mut words = vec![
            self.demcal.clone(),
            "--config".into(),
            sh(&self.config.display().to_string()),
            "--run-dir".into(),
            sh(&self.run_dir.display().to_string()),
        ];
        if let Some(k) = self.iteration {
            words.push("--iteration".into());
            words.push(k.to_string());
        }
        for s in &self.sets {
            words.push("--set".into());
            words.push(sh(s));
        }
        words.push("--set".into());
        words.push(format!("run.threads={threads}"));
        words.join(" ")
    }

    /// The executor's folder of this run.
    pub fn slurm_dir(&self) -> PathBuf {
        self.stage_dir.join("slurm")
    }
    pub fn scripts_dir(&self) -> PathBuf {
        self.slurm_dir().join("scripts")
    }
    pub fn logs_dir(&self) -> PathBuf {
        self.slurm_dir().join("logs")
    }
}

/// The tag in this run's job names: a short hash of the run directory, so that two runs of
/// one user never mix up their jobs.
pub fn tag(launch: &Launch) -> String {
    match launch.iteration {
        // Passes after the first get their own names: their steps run in other folders.
        Some(k) => format!("{}-i{k}", dir_tag(&launch.run_dir)),
        None => dir_tag(&launch.run_dir),
    }
}

/// The tag of an absolute run directory.
fn dir_tag(run_dir: &Path) -> String {
    let h = Sha256::digest(run_dir.display().to_string().as_bytes());
    crate::config::hex(&h)[..8].to_string()
}

/// True when this process is a job of this run's Slurm chain: its job name (set by
/// `array_script`/`merge_script`, which the driver and the submit scripts both use) carries the
/// run directory's tag.
pub fn in_own_job(cfg: &Resolved) -> bool {
    let Ok(name) = std::env::var("SLURM_JOB_NAME") else {
        return false;
    };
    std::fs::canonicalize(&cfg.root_dir)
        .map(|d| name.starts_with(&format!("demcal-{}-", dir_tag(&d))))
        .unwrap_or(false)
}

/// Chunks of a step of `n` particles: ceil(n / per_task).
pub fn chunk_count(n: usize, per_task: usize) -> usize {
    n.div_ceil(per_task.max(1))
}

fn step_name(grains: usize, step: usize) -> String {
    format!("N{grains}_step_{step:03}")
}

/// The array script and the merge script of step t (file names in `dir`).
pub fn script_paths(dir: &Path, grains: usize, step: usize) -> (PathBuf, PathBuf) {
    let verb = if step == 0 { "compact" } else { "shear" };
    let base = step_name(grains, step);
    (
        dir.join(format!("{base}_{verb}.sbatch")),
        dir.join(format!("{base}_merge.sbatch")),
    )
}

fn directives(cfg: &Resolved, name: &str, cpus: usize, output: &Path) -> String {
    let s = &cfg.config.run.slurm;
    let mut t = format!("#SBATCH --job-name={name}\n");
    t += &format!("#SBATCH --cpus-per-task={cpus}\n");
    t += &format!("#SBATCH --time={}\n", s.time_limit);
    if let Some(p) = &s.partition {
        t += &format!("#SBATCH --partition={p}\n");
    }
    t += &format!("#SBATCH --output={}\n", output.display());
    for f in &s.extra_sbatch_flags {
        t += &format!("#SBATCH {f}\n");
    }
    t
}

/// The array script of step t: task k runs particles k*c .. min((k+1)*c, n).
pub fn array_script(
    cfg: &Resolved,
    launch: &Launch,
    grains: usize,
    step: usize,
    n: usize,
) -> String {
    let s = &cfg.config.run.slurm;
    let per = s.particles_per_task.max(1);
    let k = chunk_count(n, per);
    let (what, verb) = if step == 0 {
        (
            "isotropic compaction (loading step 0)".to_string(),
            "compact".to_string(),
        )
    } else {
        (
            format!("loading step {step}"),
            format!("shear --step {step}"),
        )
    };
    let name = format!("demcal-{}-N{grains}-s{step:03}", tag(launch));
    let out = launch
        .logs_dir()
        .join(format!("{}_%A_%a.out", step_name(grains, step)));
    let mut t = String::from("#!/bin/bash\n");
    t += &format!(
        "# demcal {}: {what} of the {grains}-grain packing as a job array.\n",
        env!("CARGO_PKG_VERSION")
    );
    t += &format!(
        "# Task k runs particles k*{per} .. min((k+1)*{per}, {n}) into its own part file;\n# `demcal merge --step {step}` joins the parts (the merge script of this step).\n"
    );
    t += &format!("#SBATCH --array=0-{}\n", k.saturating_sub(1));
    t += &directives(cfg, &name, s.cpus_per_task, &out);
    t += "set -euo pipefail\n";
    t += &format!("n={n}\nper_task={per}\n");
    t += "first=$(( SLURM_ARRAY_TASK_ID * per_task ))\n";
    t += "last=$(( first + per_task < n ? first + per_task : n ))\n";
    t += &format!(
        "exec {} {verb} --grains {grains} --particles \"$first..$last\"\n",
        launch.command(s.cpus_per_task)
    );
    t
}

/// The merge script of step t: join the parts, then weight the step (t >= 1).
pub fn merge_script(cfg: &Resolved, launch: &Launch, grains: usize, step: usize) -> String {
    let name = format!("demcal-{}-N{grains}-s{step:03}-merge", tag(launch));
    let out = launch
        .logs_dir()
        .join(format!("{}_merge_%j.out", step_name(grains, step)));
    let mut t = String::from("#!/bin/bash\n");
    t += &format!(
        "# demcal {}: join the part files of loading step {step} of the {grains}-grain packing{}.\n# Runs after every task of the step's array job (sbatch --dependency=afterok:<array job>).\n",
        env!("CARGO_PKG_VERSION"),
        if step == 0 { "" } else { ", then weight the step" }
    );
    t += &directives(cfg, &name, 1, &out);
    t += "set -euo pipefail\n";
    t += &format!(
        "{} merge --step {step} --grains {grains}\n",
        launch.command(1)
    );
    if step > 0 {
        t += &format!(
            "{} filter --step {step} --grains {grains}\n",
            launch.command(1)
        );
    }
    t
}

/// Write (atomically) the two scripts of step t into `dir`; returns their paths.
pub fn write_step(
    cfg: &Resolved,
    launch: &Launch,
    dir: &Path,
    grains: usize,
    step: usize,
    n: usize,
) -> Result<(PathBuf, PathBuf)> {
    let (a, m) = script_paths(dir, grains, step);
    store::write_atomically(&a, array_script(cfg, launch, grains, step, n).as_bytes())?;
    store::write_atomically(&m, merge_script(cfg, launch, grains, step).as_bytes())?;
    Ok((a, m))
}

/// A script that submits every step of `grains` chained as the driver would, without it
/// (and without its retries).
pub fn submit_script(grains: usize, steps: &[usize], dir: &Path) -> String {
    let mut t = String::from("#!/bin/bash\n");
    t += &format!(
        "# Submits the calibration of the {grains}-grain packing as demcal's Slurm driver would:\n\
         # each step's array job waits for the merge job of the step before, each merge job for\n\
         # its array (afterok). Without the driver nothing is retried: a failed task leaves the\n\
         # rest of the chain pending with Reason=DependencyNeverSatisfied (scancel it, fix, rerun\n\
         # `demcal assimilate --executor slurm`, which resumes from the files).\n"
    );
    t += "set -euo pipefail\ncd \"$(dirname \"$0\")\"\ndep=\"\"\n";
    for &s in steps {
        let (a, m) = script_paths(dir, grains, s);
        let name = |p: &Path| sh(&p.file_name().unwrap_or_default().to_string_lossy());
        t += &format!(
            "a=$(sbatch --parsable $dep {})\nm=$(sbatch --parsable --dependency=afterok:${{a%%;*}} {})\ndep=\"--dependency=afterok:${{m%%;*}}\"\necho \"step {s}: array job ${{a%%;*}}, merge job ${{m%%;*}}\"\n",
            name(&a),
            name(&m)
        );
    }
    t
}

/// `demcal slurm script`: write the scripts of `steps` for each grain count in `grains` to
/// `dir` (and, for every step, a submit script per grain count). Returns the files written.
pub fn write_scripts(
    cfg: &Resolved,
    dir: &Path,
    grains: &[usize],
    steps: &[usize],
    whole_run: bool,
) -> Result<Vec<PathBuf>> {
    let launch = Launch::new(cfg)?;
    let n = cfg.config.filter.particles;
    std::fs::create_dir_all(launch.logs_dir()).map_err(|e| {
        Error::failed(format!(
            "{}: cannot create: {e}",
            launch.logs_dir().display()
        ))
    })?;
    let mut written = Vec::new();
    for &g in grains {
        for &s in steps {
            let (a, m) = write_step(cfg, &launch, dir, g, s, n)?;
            written.push(a);
            written.push(m);
        }
        if whole_run {
            let p = dir.join(format!("submit_N{g}.sh"));
            store::write_atomically(&p, submit_script(g, steps, dir).as_bytes())?;
            written.push(p);
        }
    }
    Ok(written)
}

/// The default folder of the scripts.
pub fn default_dir(cfg: &Resolved) -> PathBuf {
    layout::slurm_dir(cfg).join("scripts")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_quoting() {
        assert_eq!(sh("packings.grains=[200]"), "'packings.grains=[200]'");
        assert_eq!(sh("run.threads=2"), "run.threads=2");
        assert_eq!(sh("it's"), r"'it'\''s'");
        assert_eq!(sh(""), "''");
        assert_eq!(chunk_count(10, 4), 3);
        assert_eq!(chunk_count(8, 4), 2);
    }
}
