//! Command-line arguments (clap derive). Parsing only; the work is in `stages`.

use clap::{Parser, Subcommand, ValueEnum};
use demcal::config::Executor;
use std::ops::Range;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "demcal",
    version,
    about = "Calibrate DEM micro-parameters against a drained triaxial test with a particle filter"
)]
pub struct Cli {
    /// The configuration file (default: pipeline.yaml; for plot, report, status and diagnose:
    /// the configuration the run recorded in <run>/config/resolved.json).
    #[arg(long, global = true)]
    pub config: Option<PathBuf>,
    /// Run directory (overrides run.dir of the configuration).
    #[arg(long, global = true)]
    pub run_dir: Option<PathBuf>,
    /// Override a configuration key, e.g. --set filter.particles=64 (repeatable).
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// The pass of an iterative calibration the stage commands work on (`compact`, `shear`,
    /// `merge`, `filter`, `status`; `assimilate --from-step`): 1 (default) is the pass from
    /// the prior, k >= 2 the one in <run>/iterations/N<g>/iteration_<k>.
    #[arg(long, global = true, value_name = "K")]
    pub iteration: Option<usize>,
    /// Go on in a run directory whose files were made under another configuration (`run`,
    /// `prepare`, `sample` and the stage commands): record the given one; the files that
    /// depend on what changed are recomputed and replaced as the stages reach them.
    #[arg(long, global = true)]
    pub force: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// The whole pipeline on the configuration: every stage in order, resuming from the files;
    /// writes <run>/summary.json.
    Run {
        /// Print the summary as JSON (the content of <run>/summary.json).
        #[arg(long)]
        json: bool,
    },
    /// Make the stress-free packings, one per grain count (or import one from YADE).
    Prepare {
        /// Import a YADE text packing (`##PERIODIC:: lx ly lz`, then `x y z r` lines).
        #[arg(long, value_name = "FILE")]
        from_yade: Option<PathBuf>,
    },
    /// Draw the ensemble of parameter vectors from the prior.
    Sample,
    /// Isotropic compaction of every particle to the confining stress (loading step 0).
    Compact {
        /// Only particles a..b (b excluded; a..=b includes b), into part files for `merge`.
        #[arg(long, value_name = "a..b", value_parser = parse_particles)]
        particles: Option<Range<usize>>,
        /// Only this grain count's packing (one of packings.grains).
        #[arg(long)]
        grains: Option<usize>,
    },
    /// One axial strain increment of every particle, from the states of the step before.
    Shear {
        #[arg(long)]
        step: usize,
        /// Only particles a..b (b excluded; a..=b includes b), into part files for `merge`.
        #[arg(long, value_name = "a..b", value_parser = parse_particles)]
        particles: Option<Range<usize>>,
        /// Only this grain count's packing (one of packings.grains).
        #[arg(long)]
        grains: Option<usize>,
    },
    /// Join the part files of a loading step (0: compaction) into the step files.
    Merge {
        #[arg(long)]
        step: usize,
        /// Only this grain count's packing (one of packings.grains).
        #[arg(long)]
        grains: Option<usize>,
    },
    /// Weights after a loading step, from its observations and the weights before.
    Filter {
        #[arg(long)]
        step: usize,
        /// Only this grain count's packing (one of packings.grains).
        #[arg(long)]
        grains: Option<usize>,
    },
    /// Compaction, then shear and filter step after step, pass after pass; resumes from the
    /// files; writes <run>/summary.json.
    Assimilate {
        /// Recompute from this loading step on (of pass --iteration, default 1).
        #[arg(long)]
        from_step: Option<usize>,
        /// Stop after this loading step (default: experiment.steps).
        #[arg(long)]
        to_step: Option<usize>,
        /// Where the particles run (default: run.executor).
        #[arg(long, value_enum)]
        executor: Option<ExecutorArg>,
    },
    /// Steps done per grain count, and the Slurm jobs queued, running and failed.
    Status,
    /// Slurm helpers.
    Slurm {
        #[command(subcommand)]
        command: SlurmCommand,
    },
    /// One drained triaxial simulation of one parameter set, one row per loading step.
    Triax {
        /// Contact law (default: dem.contact_law).
        #[arg(long, value_parser = ["cl", "hm"])]
        law: Option<String>,
        /// Parameter, e.g. --param Ec=4.12e9 --param nu=0.064 --param mu=30.387 --param beta_m=0.148
        /// --param eta_m=0.202 (unset ones: the authors' set of the law); also C (cohesion, Pa),
        /// e0 (initial void ratio), and between walls phi_p (platen friction, deg) and eta_w
        /// (rolling strength at the platens).
        #[arg(long = "param", value_name = "NAME=VALUE")]
        params: Vec<String>,
        /// Packing: a demcal packing (.h5) or a YADE text packing (default: the prepared one).
        #[arg(long)]
        packing: Option<PathBuf>,
        /// Loading steps (default: experiment.steps; more run on into experiment.joint's
        /// tests, each compacted afresh at its stress).
        #[arg(long)]
        steps: Option<usize>,
        /// Write the curve as CSV.
        #[arg(long, value_name = "OUT")]
        csv: Option<PathBuf>,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The paper's figures (and more) as PNG and SVG, from a finished or partial run.
    Plot {
        /// Points to draw beside an iterative calibration's passes (JSON: label, points of
        /// wall_s and RMSE), e.g. data/incumbent_grainlearning.json.
        #[arg(long, value_name = "FILE")]
        reference: Option<PathBuf>,
        /// Output folder (default: <run>/figures).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Draw the runs of another configuration too (repeatable), e.g. CL beside HM.
        #[arg(long = "with", value_name = "CONFIG")]
        with: Vec<PathBuf>,
        /// Loading steps of the posterior densities (Figure 2).
        #[arg(long, value_delimiter = ',', default_value = "20,40,60,80,100")]
        steps: Vec<u32>,
    },
    /// One self-contained HTML report of a finished or partial run.
    Report {
        /// Points to draw beside an iterative calibration's passes (JSON: label, points of
        /// wall_s and RMSE), e.g. data/incumbent_grainlearning.json.
        #[arg(long, value_name = "FILE")]
        reference: Option<PathBuf>,
        /// Output file (default: <run>/report.html).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Report the runs of another configuration too (repeatable).
        #[arg(long = "with", value_name = "CONFIG")]
        with: Vec<PathBuf>,
        #[arg(long, value_delimiter = ',', default_value = "20,40,60,80,100")]
        steps: Vec<u32>,
    },
    /// DEM speed: grain-steps per second on a confined packing, and where the time goes.
    Bench {
        /// Packing: a demcal packing (.h5) or a YADE text packing (default: one made now).
        #[arg(long)]
        packing: Option<PathBuf>,
        /// Contact law (default: dem.contact_law).
        #[arg(long, value_parser = ["cl", "hm"])]
        law: Option<String>,
        /// Parameter, as for `triax` (unset ones: the authors' set of the law).
        #[arg(long = "param", value_name = "NAME=VALUE")]
        params: Vec<String>,
        /// Grains of the packing made now when --packing is not given.
        #[arg(long, default_value_t = 1000)]
        grains: usize,
        /// DEM steps timed after the compaction.
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Time the portable machine code (x86-64 baseline) instead of the best this
        /// processor runs (AVX2 where present); the results are the same bytes.
        #[arg(long)]
        portable_code: bool,
    },
    /// Find where a finished calibration disagrees with the recording, which physics is
    /// missing, add it and recalibrate on the stored trajectories, predict the recordings of
    /// `diagnose.predict`; writes <run>/diagnose/N<g>/. With --twin-suite: the stand-in twin
    /// experiments instead.
    Diagnose {
        /// Rerun the stand-in twin experiments and print the confusion matrix and metrics.
        #[arg(long)]
        twin_suite: bool,
        /// Noise seeds per mechanism (default 10, the full suite; fewer: the reduced suite).
        #[arg(long)]
        seeds: Option<usize>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// A twin recording with hidden mechanisms, in the format of the real recordings.
    Synth {
        /// The model that makes the twin: the stand-in (a test and demo model, at its
        /// Toyoura-like point), or the DEM run with the parameters of an ensemble particle
        /// (`--particle`) on the run's packing and the experiment's loading program.
        #[arg(long, value_parser = ["standin", "dem"], default_value = "standin")]
        model: String,
        /// With --model dem: the ensemble particle whose parameters make the twin.
        #[arg(long, conflicts_with = "params")]
        particle: Option<usize>,
        /// With --model dem: a parameter of the twin, as for `triax` (repeatable; unset ones:
        /// the authors' set of the law), e.g. --param Ec=3e9 --param mu=27.
        #[arg(long = "param", value_name = "NAME=VALUE")]
        params: Vec<String>,
        /// With --model dem: the packing's grain count (default: the first of packings.grains).
        #[arg(long)]
        grains: Option<usize>,
        /// A hidden mechanism, NAME=VALUE[,VALUE] (repeatable), e.g. localisation=0.4,5.
        #[arg(long = "mechanism", value_name = "NAME=VALUE")]
        mechanisms: Vec<String>,
        /// Noise at the recording's resolution: gaussian or quantised.
        #[arg(long, default_value = "gaussian")]
        noise: String,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output file (whitespace columns: e_r %, stress ratio, e_v %). With --model dem on a
        /// joint program, each later test's recording beside it as <stem>_<label>.<ext>.
        #[arg(long)]
        out: PathBuf,
    },
    /// Summarise any demcal HDF5 file.
    Inspect {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Export a packing to YADE's text format, or a DEM state to VTK (ParaView).
    Export {
        /// A packing file (stages/prepare/packing_N*.h5), written in YADE's text format.
        #[arg(
            long,
            value_name = "PACKING.h5",
            conflicts_with = "vtk",
            required_unless_present = "vtk"
        )]
        yade: Option<PathBuf>,
        /// A states file (stages/states/N*/step_*.h5): grains and contact network as VTK.
        #[arg(long, value_name = "STATE.h5")]
        vtk: Option<PathBuf>,
        /// The particle (ensemble index) whose state is exported with --vtk.
        #[arg(long, default_value_t = 0)]
        particle: usize,
        /// Output file (--yade; default: the packing's name with .txt) or folder (--vtk).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Subcommand, Debug)]
pub enum SlurmCommand {
    /// Write the sbatch scripts the slurm executor would submit (and a submit script that
    /// chains them), for submitting through other tooling.
    Script {
        /// Only this loading step (0: compaction); default: every step, with the submit script.
        #[arg(long)]
        step: Option<usize>,
        /// Only this grain count's packing (one of packings.grains).
        #[arg(long)]
        grains: Option<usize>,
        /// Folder for the scripts (default: <run dir>/slurm/scripts).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ExecutorArg {
    /// This machine's cores.
    Local,
    /// Slurm job arrays (options under run.slurm).
    Slurm,
}

impl From<ExecutorArg> for Executor {
    fn from(e: ExecutorArg) -> Executor {
        match e {
            ExecutorArg::Local => Executor::Local,
            ExecutorArg::Slurm => Executor::Slurm,
        }
    }
}

/// `a..b` (b excluded) or `a..=b` (b included), as in Rust.
fn parse_particles(s: &str) -> Result<Range<usize>, String> {
    let bad = || format!("expected a..b (b excluded) or a..=b, e.g. 0..4; got {s:?}");
    let (a, b, inclusive) = if let Some((a, b)) = s.split_once("..=") {
        (a, b, true)
    } else if let Some((a, b)) = s.split_once("..") {
        (a, b, false)
    } else {
        return Err(bad());
    };
    let a: usize = a.trim().parse().map_err(|_| bad())?;
    let b: usize = b.trim().parse().map_err(|_| bad())?;
    let end = if inclusive {
        b.checked_add(1).ok_or_else(bad)?
    } else {
        b
    };
    if end <= a {
        return Err(format!("{s:?}: an empty range of particles"));
    }
    Ok(a..end)
}

#[cfg(test)]
mod tests {
    use super::parse_particles;

    #[test]
    fn particle_ranges() {
        assert_eq!(parse_particles("0..4"), Ok(0..4));
        assert_eq!(parse_particles("4..=7"), Ok(4..8));
        assert!(parse_particles("4..4").is_err());
        assert!(parse_particles("5..2").is_err());
        assert!(parse_particles("3").is_err());
        assert!(parse_particles("a..b").is_err());
    }
}
