use super::*;

/// The law and parameters asked for, and the packing: `--packing FILE`, else `fallback`'s.
fn law_params_packing(
    cfg: &config::Resolved,
    law: &Option<String>,
    params: &[String],
    packing: &Option<PathBuf>,
    fallback: impl FnOnce(&config::Resolved) -> Result<demcal::packing::Packing>,
) -> Result<(
    demcal::dem::params::LawKind,
    demcal::dem::params::MicroParams,
    demcal::packing::Packing,
)> {
    let (law, p) = stages::triax::law_and_params(cfg, law.as_deref(), params)?;
    let pk = match packing {
        Some(f) => stages::triax::read_packing(f)?,
        None => fallback(cfg)?,
    };
    Ok((law, p, pk))
}

/// `demcal triax`.
pub fn triax(
    ctx: &Ctx,
    law: &Option<String>,
    params: &[String],
    packing: &Option<PathBuf>,
    steps: &Option<usize>,
    csv: &Option<PathBuf>,
    json: &bool,
) -> Result<()> {
    let cfg = ctx.load()?;
    let (law, p, pk) = law_params_packing(&cfg, law, params, packing, |cfg| {
        stages::prepare::load(cfg, cfg.config.packings.grains[0])
    })?;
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
    Ok(())
}

/// What `demcal bench` is asked to time (its command-line options).
pub struct BenchRequest<'a> {
    pub packing: &'a Option<PathBuf>,
    pub law: &'a Option<String>,
    pub params: &'a [String],
    pub grains: usize,
    pub steps: u64,
    pub json: bool,
    pub portable_code: bool,
}

/// `demcal bench`.
pub fn bench(ctx: &Ctx, req: &BenchRequest) -> Result<()> {
    let cfg = ctx.load()?;
    let (law, p, pk) = law_params_packing(&cfg, req.law, req.params, req.packing, |cfg| {
        stages::bench::fresh_packing(cfg, req.grains)
    })?;
    let r = stages::bench::run(&cfg, &pk, law, p, req.steps, req.portable_code)?;
    if req.json {
        println!("{}", r.to_json());
    } else {
        print!("{}", report::bench(&r));
    }
    Ok(())
}

/// What `demcal synth` is asked to make.
pub struct TwinRequest<'a> {
    /// `standin` or `dem`.
    pub model: &'a str,
    /// With `dem`: an ensemble particle, or `NAME=VALUE` parameters.
    pub particle: Option<usize>,
    pub params: &'a [String],
    pub grains: Option<usize>,
    /// Hidden mechanisms, `NAME=VALUE[,VALUE]`.
    pub mechanisms: &'a [String],
    pub noise: &'a str,
    pub seed: u64,
    pub out: &'a std::path::Path,
}

/// `demcal synth`.
pub fn synth(ctx: &Ctx, t: &TwinRequest) -> Result<()> {
    let cfg = ctx.load()?;
    if t.model == "dem" {
        let source = match (t.particle, t.params.is_empty()) {
            (Some(i), _) => stages::diagnose_cli::TwinSource::Particle(i),
            (None, false) => stages::diagnose_cli::TwinSource::Params(t.params),
            (None, true) => {
                return Err(Error::input(
                    "synth --model dem: expected --particle I (an ensemble particle) or --param NAME=VALUE ...",
                ))
            }
        };
        let g = t.grains.unwrap_or(cfg.config.packings.grains[0]);
        let msg =
            stages::diagnose_cli::synth_dem(&cfg, g, source, t.mechanisms, t.noise, t.seed, t.out)?;
        println!("{msg}");
        return Ok(());
    }
    if t.particle.is_some() || t.grains.is_some() || !t.params.is_empty() {
        return Err(Error::input(
            "synth: --particle, --param and --grains go with --model dem",
        ));
    }
    let e = &cfg.config.experiment;
    let msg = stages::diagnose_cli::synth(
        t.mechanisms,
        t.noise,
        t.seed,
        e.confining_stress_pa,
        e.axial_strain_per_step,
        e.steps,
        t.out,
    )?;
    println!("{msg}");
    Ok(())
}
