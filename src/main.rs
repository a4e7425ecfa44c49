//! The `demcal` binary: parse arguments, run a stage, report. Nothing else lives here.

mod cli;
mod commands;
mod report;

use clap::Parser;
use cli::{Cli, Command, SlurmCommand};
use commands::{calibration, results, tools, Ctx};
use demcal::error::{Error, Result};
use demcal::stages;

fn run(cli: Cli) -> Result<()> {
    if cli.iteration.is_some() && !takes_iteration(&cli.command) {
        return Err(Error::input(
            "--iteration goes with compact, shear, merge, filter, assimilate, status and slurm script",
        ));
    }
    if cli.force && !takes_force(&cli.command) {
        return Err(Error::input(
            "--force goes with run, prepare, sample, compact, shear, merge, filter and assimilate (the commands that make a calibration's files)",
        ));
    }
    let ctx = Ctx::new(&cli);
    match &cli.command {
        Command::Run { json } => calibration::run_job(&ctx, json),
        Command::Compact { particles, grains } => calibration::compact(&ctx, particles, grains),
        Command::Shear {
            step,
            particles,
            grains,
        } => calibration::shear(&ctx, step, particles, grains),
        Command::Merge { step, grains } => calibration::merge(&ctx, step, grains),
        Command::Filter { step, grains } => calibration::filter(&ctx, step, grains),
        Command::Assimilate {
            from_step,
            to_step,
            executor,
        } => calibration::assimilate(&ctx, from_step, to_step, executor),
        Command::Sample => calibration::sample(&ctx),
        Command::Status => calibration::status(&ctx),
        Command::Slurm {
            command: SlurmCommand::Script { step, grains, out },
        } => calibration::slurm_script(&ctx, step, grains, out),
        Command::Prepare { from_yade } => calibration::prepare(&ctx, from_yade),
        Command::Triax {
            law,
            params,
            packing,
            steps,
            csv,
            json,
        } => tools::triax(&ctx, law, params, packing, steps, csv, json),
        Command::Plot {
            out,
            steps,
            with,
            reference,
        } => results::show(&ctx, results::Show::Figures, out, steps, with, reference),
        Command::Report {
            out,
            steps,
            with,
            reference,
        } => results::show(&ctx, results::Show::Report, out, steps, with, reference),
        Command::Bench {
            packing,
            law,
            params,
            grains,
            steps,
            json,
            portable_code,
        } => tools::bench(
            &ctx,
            &tools::BenchRequest {
                packing,
                law,
                params,
                grains: *grains,
                steps: *steps,
                json: *json,
                portable_code: *portable_code,
            },
        ),
        Command::Diagnose {
            twin_suite,
            seeds,
            json,
        } => results::diagnose(&ctx, twin_suite, seeds, json),
        Command::Synth {
            model,
            particle,
            params,
            grains,
            mechanisms,
            noise,
            seed,
            out,
        } => tools::synth(
            &ctx,
            &tools::TwinRequest {
                model,
                particle: *particle,
                params,
                grains: *grains,
                mechanisms,
                noise,
                seed: *seed,
                out,
            },
        ),
        Command::Inspect { file, json } => results::inspect(file, json),
        Command::Export {
            yade,
            vtk,
            particle,
            out,
        } => results::export(yade, vtk, particle, out),
    }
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
