//! The `demcal` binary: parse arguments, run a stage, report. Nothing else lives here.

mod cli;
mod report;

use clap::Parser;
use cli::{Cli, Command, SlurmCommand};
use demcal::error::{Error, Result};
use demcal::{config, stages};

fn run(cli: Cli) -> Result<()> {
    let load = || config::load(&cli.config, &cli.sets, cli.run_dir.as_deref());
    match &cli.command {
        Command::Run => {
            let cfg = load()?;
            for p in stages::prepare::run_missing(&cfg)? {
                println!(
                    "prepared {}: {} grains, void ratio {:.3}",
                    p.path.display(),
                    p.packing.grains(),
                    p.packing.void_ratio()
                );
            }
            for c in stages::assimilate::run(&cfg, None, None)? {
                print!("{}", report::calibration(&c));
            }
        }
        Command::Sample => {
            let cfg = load()?;
            let (path, e) = stages::sample::run(&cfg)?;
            println!(
                "wrote {}: {} particles x {} parameters",
                path.display(),
                e.parameters.len(),
                e.names.len()
            );
        }
        Command::Compact { particles, grains } => {
            let cfg = load()?;
            for g in stages::select_grains(&cfg, *grains)? {
                let s = match particles {
                    Some(r) => stages::dem_steps::run_part(&cfg, g, 0, r.clone())?,
                    None => stages::dem_steps::run_step(&cfg, g, 0)?,
                };
                println!("{}", report::step(&s));
            }
        }
        Command::Shear {
            step,
            particles,
            grains,
        } => {
            let cfg = load()?;
            if *step == 0 || *step > cfg.config.experiment.steps {
                return Err(Error::input(format!(
                    "--step {step}: expected 1..={} (experiment.steps); step 0 is `demcal compact`",
                    cfg.config.experiment.steps
                )));
            }
            for g in stages::select_grains(&cfg, *grains)? {
                let s = match particles {
                    Some(r) => stages::dem_steps::run_part(&cfg, g, *step, r.clone())?,
                    None => stages::dem_steps::run_step(&cfg, g, *step)?,
                };
                println!("{}", report::step(&s));
            }
        }
        Command::Merge { step, grains } => {
            let cfg = load()?;
            if *step > cfg.config.experiment.steps {
                return Err(Error::input(format!(
                    "--step {step}: expected 0..={} (0: compaction)",
                    cfg.config.experiment.steps
                )));
            }
            for g in stages::select_grains(&cfg, *grains)? {
                let m = stages::parts::merge(&cfg, g, *step)?;
                println!("{}", report::merged(&m));
            }
        }
        Command::Filter { step, grains } => {
            let cfg = load()?;
            for g in stages::select_grains(&cfg, *grains)? {
                let f = stages::filter_step::run(&cfg, g, *step)?;
                println!(
                    "wrote {}: ESS {:.2}, ln evidence {:.3}, failed {}",
                    f.path.display(),
                    f.report.ess,
                    f.report.log_evidence,
                    f.report.n_failed
                );
            }
        }
        Command::Assimilate {
            from_step,
            to_step,
            executor,
        } => {
            let mut cfg = load()?;
            if let Some(e) = executor {
                cfg.config.run.executor = (*e).into();
            }
            for c in stages::assimilate::run(&cfg, *from_step, *to_step)? {
                print!("{}", report::calibration(&c));
            }
        }
        Command::Status => {
            let cfg = load()?;
            print!(
                "{}",
                report::status(&stages::cluster::status::status(&cfg)?)
            );
        }
        Command::Slurm {
            command: SlurmCommand::Script { step, grains, out },
        } => {
            let cfg = load()?;
            let steps = cfg.config.experiment.steps;
            let list: Vec<usize> = match step {
                Some(s) if *s > steps => {
                    return Err(Error::input(format!(
                        "--step {s}: expected 0..={steps} (0: compaction)"
                    )))
                }
                Some(s) => vec![*s],
                None => (0..=steps).collect(),
            };
            let dir = out
                .clone()
                .unwrap_or_else(|| stages::cluster::scripts::default_dir(&cfg));
            let files = stages::cluster::scripts::write_scripts(
                &cfg,
                &dir,
                &stages::select_grains(&cfg, *grains)?,
                &list,
                step.is_none(),
            )?;
            print!("{}", report::scripts(&dir, &files));
        }
        Command::Prepare { from_yade } => {
            let cfg = load()?;
            for p in stages::prepare::run(&cfg, from_yade.as_deref())? {
                println!(
                    "prepared {}: {} grains, porosity {:.3}",
                    p.path.display(),
                    p.packing.grains(),
                    p.packing.porosity()
                );
            }
        }
        Command::Inspect { file, json } => {
            let s = stages::inspect::summarize(file)?;
            if *json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&s).map_err(|e| Error::failed(e.to_string()))?
                );
            } else {
                print!("{}", stages::inspect::render_text(&s));
            }
        }
        Command::Export { yade, out } => {
            let dest = stages::export::yade(yade, out.as_deref())?;
            println!("wrote {}", dest.display());
        }
    }
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("demcal: error: {e}");
        std::process::exit(e.exit_code());
    }
}
