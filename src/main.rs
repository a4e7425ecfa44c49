//! The `demcal` binary: parse arguments, run a stage, report. Nothing else lives here.

mod cli;

use clap::Parser;
use cli::{Cli, Command};
use demcal::error::{Error, Result};
use demcal::{config, stages};

fn run(cli: Cli) -> Result<()> {
    let load = || config::load(&cli.config, &cli.sets, cli.run_dir.as_deref());
    match &cli.command {
        Command::Run => {
            let cfg = load()?;
            for p in stages::prepare::run(&cfg, None)? {
                let s = stages::inspect::summarize(&p.path)?;
                print!("{}", stages::inspect::render_text(&s));
            }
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
