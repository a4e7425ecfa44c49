//! The `demcal` binary: parse arguments, run a stage, report. Nothing else lives here.

mod cli;
mod report;

use clap::Parser;
use cli::{Cli, Command, SlurmCommand};
use demcal::error::{Error, Result};
use demcal::stages::recorded::Scope;
use demcal::store::{Access, RunLock};
use demcal::{config, stages};
use std::ops::Range;
use std::path::PathBuf;

/// Take the run directory's lock for a writing command (inspect, status, plot, report and the
/// other read-only commands never do), recording this command line for a refused writer.
fn lock(cfg: &config::Resolved, access: Access) -> Result<Option<RunLock>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    stages::lock_run_dir(cfg, access, &format!("demcal {}", args.join(" ")))
}

/// Take the lock for a command that writes stage files, then hold its configuration to the one
/// the run recorded (another is refused unless `--force`) and claim the record for it. Returns
/// the configuration the command goes on with: `stages::recorded::claim` says what it may
/// replace.
fn claim(
    cfg: &config::Resolved,
    access: Access,
    force: bool,
) -> Result<(Option<RunLock>, config::Resolved)> {
    let lock = lock(cfg, access)?;
    let cfg = stages::recorded::claim(cfg, force)?;
    Ok((lock, cfg))
}

/// A part writer (`--particles a..b`) writes only its own part files: it shares the lock with
/// the other part writers of the run.
fn part_access(particles: &Option<Range<usize>>) -> Access {
    if particles.is_some() {
        Access::Shared
    } else {
        Access::Exclusive
    }
}

fn run(cli: Cli) -> Result<()> {
    let file = cli
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from(stages::recorded::DEFAULT_CONFIG));
    let load = || config::load(&file, &cli.sets, cli.run_dir.as_deref());
    // The commands that only read a run take the configuration it recorded when given none.
    let read = |scope| {
        stages::recorded::for_reading(
            cli.config.as_deref(),
            &cli.sets,
            cli.run_dir.as_deref(),
            scope,
        )
    };
    let iteration = cli.iteration;
    let force = cli.force;
    if iteration.is_some() && !takes_iteration(&cli.command) {
        return Err(Error::input(
            "--iteration goes with compact, shear, merge, filter, assimilate, status and slurm script",
        ));
    }
    if force && !takes_force(&cli.command) {
        return Err(Error::input(
            "--force goes with run, prepare, sample, compact, shear, merge, filter and assimilate (the commands that make a calibration's files)",
        ));
    }
    match &cli.command {
        Command::Run { json } => {
            let (_lock, cfg) = claim(&load()?, Access::Exclusive, force)?;
            for p in stages::prepare::run_missing(&cfg)? {
                println!(
                    "prepared {}: {} grains, void ratio {:.3}",
                    p.path.display(),
                    p.packing.grains(),
                    p.packing.void_ratio()
                );
            }
            calibrate(&cfg, None, None, *json)?;
        }
        Command::Compact { particles, grains } => {
            let (_lock, cfg) = claim(&load()?, part_access(particles), force)?;
            for g in stages::select_grains(&cfg, *grains)? {
                let cfg = pass(&cfg, g, iteration)?;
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
            let (_lock, cfg) = claim(&cfg, part_access(particles), force)?;
            for g in stages::select_grains(&cfg, *grains)? {
                let cfg = pass(&cfg, g, iteration)?;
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
            let (_lock, cfg) = claim(&cfg, Access::Exclusive, force)?;
            for g in stages::select_grains(&cfg, *grains)? {
                let cfg = pass(&cfg, g, iteration)?;
                let m = stages::parts::merge(&cfg, g, *step)?;
                println!("{}", report::merged(&m));
            }
        }
        Command::Filter { step, grains } => {
            let (_lock, cfg) = claim(&load()?, Access::Exclusive, force)?;
            for g in stages::select_grains(&cfg, *grains)? {
                let cfg = pass(&cfg, g, iteration)?;
                let f = stages::filter_step::run(&cfg, g, *step)?;
                println!(
                    "wrote {}: ESS {:.2}, ln evidence {:.3}, failed {}{}",
                    f.path.display(),
                    f.report.ess,
                    f.report.log_evidence,
                    f.report.n_failed,
                    match f.pruned.len() {
                        0 => String::new(),
                        p => format!(", {p} pruned after this step"),
                    }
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
            let from = from_step.map(|step| stages::iterations::FromStep {
                iteration: iteration.unwrap_or(1),
                step,
            });
            if iteration.is_some() && from.is_none() {
                return Err(Error::input(
                    "assimilate --iteration K goes with --from-step t (pass K from step t); without it every pass resumes from its files",
                ));
            }
            let (_lock, cfg) = claim(&cfg, Access::Exclusive, force)?;
            calibrate(&cfg, from, *to_step, false)?;
        }
        Command::Sample => {
            let (_lock, cfg) = claim(&load()?, Access::Exclusive, force)?;
            let (path, e) = stages::sample::run(&cfg)?;
            println!(
                "wrote {}: {} particles x {} parameters",
                path.display(),
                e.parameters.len(),
                e.names.len()
            );
        }
        Command::Status => {
            let cfg = read(Scope::Files)?;
            print!(
                "{}",
                report::status(&stages::cluster::status::status(&cfg)?)
            );
            print!(
                "{}",
                report::iterations(&stages::iterations::progress(&cfg)?)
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
            let _lock = lock(&cfg, Access::Exclusive)?;
            let grains = stages::select_grains(&cfg, *grains)?;
            let cfg = match iteration {
                Some(k) if k > 1 => match grains.as_slice() {
                    [g] => pass(&cfg, *g, Some(k))?,
                    _ => {
                        return Err(Error::input(
                            "--iteration K with several packings: add --grains G (each grain count iterates on its own)",
                        ))
                    }
                },
                _ => cfg,
            };
            let dir = out
                .clone()
                .unwrap_or_else(|| stages::cluster::scripts::default_dir(&cfg));
            let files = stages::cluster::scripts::write_scripts(
                &cfg,
                &dir,
                &grains,
                &list,
                step.is_none(),
            )?;
            print!("{}", report::scripts(&dir, &files));
        }
        Command::Prepare { from_yade } => {
            let (_lock, cfg) = claim(&load()?, Access::Exclusive, force)?;
            for p in stages::prepare::run(&cfg, from_yade.as_deref())? {
                println!(
                    "prepared {}: {} grains, porosity {:.3}",
                    p.path.display(),
                    p.packing.grains(),
                    p.packing.porosity()
                );
            }
        }
        Command::Triax {
            law,
            params,
            packing,
            steps,
            csv,
            json,
        } => {
            let cfg = load()?;
            let (law, p) = stages::triax::law_and_params(&cfg, law.as_deref(), params)?;
            let pk = match packing {
                Some(f) => stages::triax::read_packing(f)?,
                None => stages::prepare::load(&cfg, cfg.config.packings.grains[0])?,
            };
            let n = steps.unwrap_or(cfg.config.experiment.steps);
            let r = stages::triax::run(&cfg, &pk, law, stages::setup::moment_mode(&cfg), &p, n)?;
            if let Some(f) = csv {
                stages::triax::write_csv(f, &r)?;
            }
            let s = stages::triax::summary(&r);
            if *json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&s).map_err(|e| Error::failed(e.to_string()))?
                );
            } else {
                print!("{}", report::triax(&s));
            }
            if let Some((t, why)) = &r.failure {
                return Err(Error::failed(format!(
                    "the simulation failed at loading step {t}: {why}"
                )));
            }
        }
        Command::Plot {
            out,
            steps,
            with,
            reference,
        } => {
            let cfg = read(Scope::Files)?;
            let mut runs = stages::figures::read_runs(&cfg, steps)?;
            if let Some(f) = reference {
                stages::figures_pooled::add_references(&mut runs, f)?;
            }
            for other in with {
                runs.extend(stages::figures::read_runs(&with_config(other)?, steps)?);
            }
            let dir = out.clone().unwrap_or_else(|| cfg.run_dir.join("figures"));
            for p in stages::figures::plot(&runs, steps, &dir)? {
                println!("wrote {}", p.display());
            }
        }
        Command::Report {
            out,
            steps,
            with,
            reference,
        } => {
            let cfg = read(Scope::Files)?;
            let mut runs = stages::figures::read_runs(&cfg, steps)?;
            if let Some(f) = reference {
                stages::figures_pooled::add_references(&mut runs, f)?;
            }
            for other in with {
                runs.extend(stages::figures::read_runs(&with_config(other)?, steps)?);
            }
            let html = stages::figures::report(&cfg, runs, steps);
            let dest = out
                .clone()
                .unwrap_or_else(|| cfg.run_dir.join("report.html"));
            demcal::store::write_atomically(&dest, html.as_bytes())?;
            println!("wrote {}", dest.display());
        }
        Command::Bench {
            packing,
            law,
            params,
            grains,
            steps,
            json,
        } => {
            let cfg = load()?;
            let (law, p) = stages::triax::law_and_params(&cfg, law.as_deref(), params)?;
            let pk = match packing {
                Some(f) => stages::triax::read_packing(f)?,
                None => stages::bench::fresh_packing(&cfg, *grains)?,
            };
            let r = stages::bench::run(&cfg, &pk, law, p, *steps)?;
            if *json {
                println!("{}", r.to_json());
            } else {
                print!("{}", report::bench(&r));
            }
        }
        Command::Diagnose {
            twin_suite,
            seeds,
            json,
        } => {
            if !*twin_suite {
                // The diagnosis reads a finished calibration's trajectories: the run's recorded
                // configuration unless another is given (then with the same trajectories; its
                // recording, noise and `diagnose` section may differ).
                let cfg = read(Scope::Trajectories)?;
                let _lock = lock(&cfg, Access::Exclusive)?;
                stages::recorded::claim_diagnosis(&cfg)?;
                for &g in &cfg.config.packings.grains {
                    let (dd, files) = stages::diagnose_dem::run_and_write(&cfg, g)?;
                    eprintln!(
                        "N{g}: wrote {} files to {}",
                        files.len(),
                        stages::diagnose_dem::out_dir(&cfg, g).display()
                    );
                    if *json {
                        println!(
                            "{}",
                            serde_json::to_string_pretty(&dd)
                                .map_err(|e| Error::failed(e.to_string()))?
                        );
                    } else {
                        println!("{}", stages::diagnose_dem::text(&dd));
                    }
                }
                return Ok(());
            }
            let (tables, js, missed) = stages::diagnose_cli::twin_suite(*seeds)?;
            if *json {
                println!("{js}");
            } else {
                println!("{tables}");
                for m in &missed {
                    println!("below the bar: {m}");
                }
            }
        }
        Command::Synth {
            model,
            particle,
            params,
            grains,
            mechanisms,
            noise,
            seed,
            out,
        } => {
            let cfg = load()?;
            if model == "dem" {
                let source = match (particle, params.is_empty()) {
                    (Some(i), _) => stages::diagnose_cli::TwinSource::Particle(*i),
                    (None, false) => stages::diagnose_cli::TwinSource::Params(params),
                    (None, true) => {
                        return Err(Error::input(
                            "synth --model dem: expected --particle I (an ensemble particle) or --param NAME=VALUE ...",
                        ))
                    }
                };
                let g = grains.unwrap_or(cfg.config.packings.grains[0]);
                let msg = stages::diagnose_cli::synth_dem(
                    &cfg, g, source, mechanisms, noise, *seed, out,
                )?;
                println!("{msg}");
                return Ok(());
            }
            if particle.is_some() || grains.is_some() || !params.is_empty() {
                return Err(Error::input(
                    "synth: --particle, --param and --grains go with --model dem",
                ));
            }
            let e = &cfg.config.experiment;
            let msg = stages::diagnose_cli::synth(
                mechanisms,
                noise,
                *seed,
                e.confining_stress_pa,
                e.axial_strain_per_step,
                e.steps,
                out,
            )?;
            println!("{msg}");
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
        Command::Export {
            yade,
            vtk,
            particle,
            out,
        } => {
            if let Some(y) = yade {
                let dest = stages::export::yade(y, out.as_deref())?;
                println!("wrote {}", dest.display());
            }
            if let Some(v) = vtk {
                for p in stages::vtk::export(v, *particle, out.as_deref())? {
                    println!("wrote {}", p.display());
                }
            }
        }
    }
    Ok(())
}

/// The configuration of a `--with` run of `plot` or `report`, held to the one that run recorded.
fn with_config(file: &std::path::Path) -> Result<config::Resolved> {
    let cfg = config::load(file, &[], None)?;
    stages::recorded::check_given(
        &cfg,
        Scope::Files,
        &format!(
            "--with {}: give the configuration that run was made under",
            file.display()
        ),
    )?;
    Ok(cfg)
}

/// Run (or resume) the calibration, print its summary and write `<run>/summary.json`.
fn calibrate(
    cfg: &config::Resolved,
    from: Option<stages::iterations::FromStep>,
    to_step: Option<usize>,
    json: bool,
) -> Result<()> {
    let results = stages::iterations::run(cfg, from, to_step)?;
    if results.is_empty() {
        return Ok(());
    }
    let path = stages::iterations::summary::write(cfg, &results)?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&stages::iterations::summary::to_json(cfg, &results))
                .map_err(|e| Error::failed(e.to_string()))?
        );
    } else {
        for c in &results {
            print!("{}", report::calibration_result(c));
        }
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The configuration of pass `iteration` (default 1) of the `grains`-grain calibration.
fn pass(
    cfg: &config::Resolved,
    grains: usize,
    iteration: Option<usize>,
) -> Result<config::Resolved> {
    stages::iterations::manifest::pass_config(cfg, grains, iteration.unwrap_or(1))
}

fn takes_iteration(c: &Command) -> bool {
    matches!(
        c,
        Command::Compact { .. }
            | Command::Shear { .. }
            | Command::Merge { .. }
            | Command::Filter { .. }
            | Command::Assimilate { .. }
            | Command::Status
            | Command::Slurm { .. }
    )
}

/// The commands that make a calibration's files, which `--force` lets go on under another
/// configuration than the one their run recorded.
fn takes_force(c: &Command) -> bool {
    matches!(
        c,
        Command::Run { .. }
            | Command::Prepare { .. }
            | Command::Sample
            | Command::Compact { .. }
            | Command::Shear { .. }
            | Command::Merge { .. }
            | Command::Filter { .. }
            | Command::Assimilate { .. }
    )
}

fn main() {
    let cli = Cli::parse();
    // A command that ends well records the configuration it claimed even if it wrote no
    // stage file (e.g. a finished run resumed with another executor).
    if let Err(e) = run(cli).and_then(|()| stages::recorded::flush()) {
        eprintln!("demcal: error: {e}");
        std::process::exit(e.exit_code());
    }
}
