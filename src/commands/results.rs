use super::*;

/// The run's files (recorded configuration), the incumbent's points of `--reference` and the
/// `--with` runs, for `plot` and `report`.
fn runs_to_show(
    ctx: &Ctx,
    steps: &[u32],
    with: &[PathBuf],
    reference: &Option<PathBuf>,
) -> Result<(config::Resolved, Vec<stages::figures::RunFiles>)> {
    let cfg = ctx.read(Scope::Files)?;
    let mut runs = stages::figures::read_runs(&cfg, steps)?;
    if let Some(f) = reference {
        stages::figures_pooled::add_references(&mut runs, f)?;
    }
    for other in with {
        runs.extend(stages::figures::read_runs(&with_config(other)?, steps)?);
    }
    Ok((cfg, runs))
}

/// What `plot` and `report` write from the runs they show.
#[derive(Clone, Copy)]
pub enum Show {
    /// `demcal plot`: the figures, in `<run>/figures` unless `--out`.
    Figures,
    /// `demcal report`: one HTML page, `<run>/report.html` unless `--out`.
    Report,
}

/// `demcal plot` and `demcal report`.
pub fn show(
    ctx: &Ctx,
    what: Show,
    out: &Option<PathBuf>,
    steps: &[u32],
    with: &[PathBuf],
    reference: &Option<PathBuf>,
) -> Result<()> {
    let (cfg, runs) = runs_to_show(ctx, steps, with, reference)?;
    match what {
        Show::Figures => {
            let dir = out.clone().unwrap_or_else(|| cfg.run_dir.join("figures"));
            for p in stages::figures::plot(&runs, steps, &dir)? {
                println!("wrote {}", p.display());
            }
        }
        Show::Report => {
            let html = stages::figures::report(&cfg, runs, steps);
            let dest = out
                .clone()
                .unwrap_or_else(|| cfg.run_dir.join("report.html"));
            demcal::store::write_atomically(&dest, html.as_bytes())?;
            println!("wrote {}", dest.display());
        }
    }
    Ok(())
}

/// `demcal diagnose`.
pub fn diagnose(ctx: &Ctx, twin_suite: &bool, seeds: &Option<usize>, json: &bool) -> Result<()> {
    if !*twin_suite {
        // The diagnosis reads a finished calibration's trajectories: the run's recorded
        // configuration unless another is given (then with the same trajectories; its
        // recording, noise and `diagnose` section may differ).
        let cfg = ctx.read(Scope::Trajectories)?;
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
                    serde_json::to_string_pretty(&dd).map_err(|e| Error::failed(e.to_string()))?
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
    Ok(())
}

/// `demcal inspect`.
pub fn inspect(file: &std::path::Path, json: &bool) -> Result<()> {
    let s = stages::inspect::summarize(file)?;
    if *json {
        println!(
            "{}",
            serde_json::to_string_pretty(&s).map_err(|e| Error::failed(e.to_string()))?
        );
    } else {
        print!("{}", stages::inspect::render_text(&s));
    }
    Ok(())
}

/// `demcal export`.
pub fn export(
    yade: &Option<PathBuf>,
    vtk: &Option<PathBuf>,
    particle: &usize,
    out: &Option<PathBuf>,
) -> Result<()> {
    if let Some(y) = yade {
        let dest = stages::export::yade(y, out.as_deref())?;
        println!("wrote {}", dest.display());
    }
    if let Some(v) = vtk {
        for p in stages::vtk::export(v, *particle, out.as_deref())? {
            println!("wrote {}", p.display());
        }
    }
    Ok(())
}
