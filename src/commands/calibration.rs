use super::*;
use crate::cli::ExecutorArg;

/// `demcal run`: prepare what is missing, then the whole calibration.
pub fn run_job(ctx: &Ctx, json: &bool) -> Result<()> {
    let (_lock, cfg) = claim(&ctx.load()?, Access::Exclusive, ctx.force)?;
    for p in stages::prepare::run_missing(&cfg)? {
        let line = format!(
            "prepared {}: {} grains, void ratio {:.3}",
            p.path.display(),
            p.packing.grains(),
            p.packing.void_ratio()
        );
        // With --json, stdout is the summary alone.
        if *json {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    }
    calibrate(&cfg, None, None, *json)?;
    Ok(())
}

/// `demcal compact`.
pub fn compact(ctx: &Ctx, particles: &Option<Range<usize>>, grains: &Option<usize>) -> Result<()> {
    let (_lock, cfg) = claim(&ctx.load()?, part_access(particles), ctx.force)?;
    for g in stages::select_grains(&cfg, *grains)? {
        let cfg = pass(&cfg, g, ctx.iteration)?;
        let s = match particles {
            Some(r) => stages::dem_steps::run_part(&cfg, g, 0, r.clone())?,
            None => stages::dem_steps::run_step(&cfg, g, 0)?,
        };
        println!("{}", report::step(&s));
    }
    Ok(())
}

/// `demcal shear`.
pub fn shear(
    ctx: &Ctx,
    step: &usize,
    particles: &Option<Range<usize>>,
    grains: &Option<usize>,
) -> Result<()> {
    let cfg = ctx.load()?;
    if *step == 0 || *step > cfg.program.steps() {
        return Err(Error::input(format!(
            "--step {step}: expected 1..={} (the loading steps of the experiment); step 0 is `demcal compact`",
            cfg.program.steps()
        )));
    }
    let (_lock, cfg) = claim(&cfg, part_access(particles), ctx.force)?;
    for g in stages::select_grains(&cfg, *grains)? {
        let cfg = pass(&cfg, g, ctx.iteration)?;
        let s = match particles {
            Some(r) => stages::dem_steps::run_part(&cfg, g, *step, r.clone())?,
            None => stages::dem_steps::run_step(&cfg, g, *step)?,
        };
        println!("{}", report::step(&s));
    }
    Ok(())
}

/// `demcal merge`.
pub fn merge(ctx: &Ctx, step: &usize, grains: &Option<usize>) -> Result<()> {
    let cfg = ctx.load()?;
    if *step > cfg.program.steps() {
        return Err(Error::input(format!(
            "--step {step}: expected 0..={} (0: compaction)",
            cfg.program.steps()
        )));
    }
    let (_lock, cfg) = claim(&cfg, Access::Exclusive, ctx.force)?;
    for g in stages::select_grains(&cfg, *grains)? {
        let cfg = pass(&cfg, g, ctx.iteration)?;
        let m = stages::parts::merge(&cfg, g, *step)?;
        println!("{}", report::merged(&m));
    }
    Ok(())
}

/// `demcal filter`.
pub fn filter(ctx: &Ctx, step: &usize, grains: &Option<usize>) -> Result<()> {
    let (_lock, cfg) = claim(&ctx.load()?, Access::Exclusive, ctx.force)?;
    for g in stages::select_grains(&cfg, *grains)? {
        let cfg = pass(&cfg, g, ctx.iteration)?;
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
    Ok(())
}

/// `demcal assimilate`.
pub fn assimilate(
    ctx: &Ctx,
    from_step: &Option<usize>,
    to_step: &Option<usize>,
    executor: &Option<ExecutorArg>,
) -> Result<()> {
    let mut cfg = ctx.load()?;
    if let Some(e) = executor {
        cfg.config.run.executor = (*e).into();
    }
    let from = from_step.map(|step| stages::iterations::FromStep {
        iteration: ctx.iteration.unwrap_or(1),
        step,
    });
    if ctx.iteration.is_some() && from.is_none() {
        return Err(Error::input(
            "assimilate --iteration K goes with --from-step t (pass K from step t); without it every pass resumes from its files",
        ));
    }
    let (_lock, cfg) = claim(&cfg, Access::Exclusive, ctx.force)?;
    calibrate(&cfg, from, *to_step, false)?;
    Ok(())
}

/// `demcal sample`.
pub fn sample(ctx: &Ctx) -> Result<()> {
    let (_lock, cfg) = claim(&ctx.load()?, Access::Exclusive, ctx.force)?;
    let (path, e) = stages::sample::run(&cfg)?;
    println!(
        "wrote {}: {} particles x {} parameters",
        path.display(),
        e.parameters.len(),
        e.names.len()
    );
    Ok(())
}

/// `demcal status`.
pub fn status(ctx: &Ctx) -> Result<()> {
    let cfg = ctx.read(Scope::Files)?;
    print!(
        "{}",
        report::status(&stages::cluster::status::status(&cfg)?)
    );
    print!(
        "{}",
        report::iterations(&stages::iterations::progress(&cfg)?)
    );
    Ok(())
}

/// `demcal slurm script`: the job scripts of a step (or of all), written, not submitted.
pub fn slurm_script(
    ctx: &Ctx,
    step: &Option<usize>,
    grains: &Option<usize>,
    out: &Option<PathBuf>,
) -> Result<()> {
    let cfg = ctx.load()?;
    let steps = cfg.program.steps();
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
    let cfg = match ctx.iteration {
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
    let files =
        stages::cluster::scripts::write_scripts(&cfg, &dir, &grains, &list, step.is_none())?;
    print!("{}", report::scripts(&dir, &files));
    Ok(())
}

/// `demcal prepare`.
pub fn prepare(ctx: &Ctx, from_yade: &Option<PathBuf>) -> Result<()> {
    let (_lock, cfg) = claim(&ctx.load()?, Access::Exclusive, ctx.force)?;
    for p in stages::prepare::run(&cfg, from_yade.as_deref())? {
        println!(
            "prepared {}: {} grains, porosity {:.3}",
            p.path.display(),
            p.packing.grains(),
            p.packing.porosity()
        );
    }
    Ok(())
}
