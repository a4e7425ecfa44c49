//! The text the binary prints at the end of a stage (formatting only).

use demcal::config::{Executor, Weighting};
use demcal::stages::cluster::status::{JobLine, Status};
use demcal::stages::dem_steps::StepSummary;
use demcal::stages::iterations::{CalibrationResult, PassProgress};
use demcal::stages::parts::Merged;
use std::path::{Path, PathBuf};

pub fn step(s: &StepSummary) -> String {
    let failed = s.outcomes.iter().filter(|o| o.record().is_none()).count();
    format!(
        "wrote {}: {} particles, {failed} failed, {:.1} s",
        s.path.display(),
        s.outcomes.len(),
        s.wall_s
    )
}

/// The closing summary of an iterative calibration: the passes, the best particle, the
/// posterior at the stated noise.
pub fn calibration_result(
    c: &CalibrationResult,
    stop_ess: Option<f64>,
    stop_shift: Option<f64>,
) -> String {
    let tempered = match c.weighting {
        Weighting::Posterior => String::new(),
        Weighting::Tempered => format!(
            " (TEMPERED: GrainLearning's weights, beta {:.3e}; not a posterior at the stated noise)",
            c.tempering_exponent
        ),
    };
    let mut t = format!(
        "\nCalibration on {} grains: {} passes, {} DEM runs, {} DEM steps, {:.0} s; ESS {:.1}, ln evidence {:.2}{tempered}{}\n",
        c.grains,
        c.iterations.len(),
        c.dem_runs,
        c.dem_steps,
        c.wall_s,
        c.ess,
        c.log_evidence,
        if c.converged { "; stop rule met" } else { "" },
    );
    if let (Some(stop), false) = (stop_ess, c.converged) {
        // The passes ran out before the stop rule: the intervals are not yet a posterior's.
        t += &format!(
            "  NOT CONVERGED: after {} passes the pooled posterior's ESS is {:.1} (filter.stop_ess {stop}) and the last pass moved it by {} (filter.stop_shift {}), so its means and intervals are not settled. Raise filter.iterations and go on (`demcal --set filter.iterations={} --force assimilate` reuses every finished pass).\n",
            c.iterations.len(),
            c.ess,
            c.iterations.last().and_then(|r| r.shift).map_or("-".into(), |s| format!("{s:.2}")),
            stop_shift.map_or("none".into(), |s| s.to_string()),
            c.iterations.len() + 4
        );
    }
    t += &format!(
        "  {:>4} {:>9} {:>10} {:>8} {:>6} {:>12} {:>10} {:>10} {:>7} {:>7} {:>8}\n",
        "pass",
        "particles",
        "beta",
        "ESS",
        "shift",
        "ln evidence",
        "RMSE q",
        "RMSE ev %",
        "failed",
        "pruned",
        "wall s"
    );
    for r in &c.iterations {
        t += &format!(
            "  {:>4} {:>9} {:>10.3e} {:>8.1} {:>6} {:>12.2} {:>10.4} {:>10.4} {:>7} {:>7} {:>8.0}\n",
            r.iteration,
            r.particles,
            r.proposal_beta,
            r.ess,
            r.shift.map_or("-".into(), |s| format!("{s:.2}")),
            r.log_evidence,
            r.best_rmse_stress_ratio,
            100.0 * r.best_rmse_volumetric_strain,
            r.failed,
            r.pruned,
            r.cumulative_wall_s
        );
    }
    t += &format!(
        "  {:<20} {:>12} {:>12} {:>12} {:>12} {:>12}\n",
        "parameter", "mean", "sd", "5 %", "95 %", "best"
    );
    for p in &c.summary.params {
        let q = |prob: f64| {
            p.quantiles
                .iter()
                .find(|q| (q.probability - prob).abs() < 1e-9)
                .map(|q| q.value)
                .unwrap_or(f64::NAN)
        };
        t += &format!(
            "  {:<20} {:>12.4} {:>12.4} {:>12.4} {:>12.4} {:>12.4}\n",
            p.name,
            p.mean,
            p.std,
            q(0.05),
            q(0.95),
            c.best.parameters.get(&p.name).copied().unwrap_or(f64::NAN)
        );
    }
    t += &format!(
        "  best particle: iteration {} particle {}: RMSE {:.4} in stress ratio, {:.4} % in eps_v (unmasked steps)\n  posterior: {}\n",
        c.best.iteration,
        c.best.particle,
        c.best.rmse_stress_ratio,
        100.0 * c.best.rmse_volumetric_strain,
        c.posterior_file.display()
    );
    if let Some(id) = &c.identification {
        t += &format!(
            "  {}
",
            id.describe()
        );
    }
    t
}

pub fn merged(m: &Merged) -> String {
    if m.parts == 0 {
        format!(
            "{}: already merged (no part files left)",
            m.summary.path.display()
        )
    } else {
        format!("{} (from {} parts)", step(&m.summary), m.parts)
    }
}

pub fn scripts(dir: &Path, files: &[PathBuf]) -> String {
    let mut t = format!("wrote {} files in {}:\n", files.len(), dir.display());
    for f in files.iter().take(6) {
        t += &format!(
            "  {}\n",
            f.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    if files.len() > 6 {
        t += &format!("  ... and {} more\n", files.len() - 6);
    }
    if let Some(s) = files
        .iter()
        .find(|f| f.extension().is_some_and(|e| e == "sh"))
    {
        t += &format!("submit them all, chained: bash {}\n", s.display());
    }
    t
}

fn job_lines(t: &mut String, title: &str, lines: &[JobLine]) {
    for l in lines {
        let step = if l.step == 0 {
            "compaction".to_string()
        } else {
            format!("step {}", l.step)
        };
        let job = if l.job.is_empty() {
            String::new()
        } else {
            format!(" job {}", l.job)
        };
        *t += &format!(
            "    {title} N{} {step} {}{job}: {}\n",
            l.grains, l.what, l.detail
        );
    }
}

pub fn status(s: &Status) -> String {
    let executor = match s.executor {
        Executor::Local => "local",
        Executor::Slurm => "slurm",
    };
    let mut t = format!(
        "run directory {} (run.executor: {executor})\n",
        s.run_dir.display()
    );
    for c in &s.chains {
        let done = match c.done_through {
            None => "compaction not done".to_string(),
            Some(0) => format!("compaction done, loading steps done: none of {}", c.steps),
            Some(k) => format!(
                "compaction done, loading steps done: 1..={k} of {} (shear and weights)",
                c.steps
            ),
        };
        t += &format!(
            "N{}: {done}; {} of {} particles failed\n",
            c.grains, c.failed, c.particles
        );
    }
    if let Some(j) = &s.slurm {
        t += &format!(
            "Slurm jobs ({}{}): {} queued, {} running, {} failed, {} chunk(s) recorded as failed\n",
            j.ledger.display(),
            if j.reachable {
                ""
            } else {
                "; Slurm not reachable, states as last recorded"
            },
            j.queued.len(),
            j.running.len(),
            j.failed.len(),
            j.recorded.len()
        );
        job_lines(&mut t, "queued", &j.queued);
        job_lines(&mut t, "running", &j.running);
        job_lines(&mut t, "failed", &j.failed);
        job_lines(&mut t, "recorded as failed", &j.recorded);
    }
    t
}

/// The passes after the first of an iterative calibration, for `demcal status`.
pub fn iterations(passes: &[PassProgress]) -> String {
    let mut t = String::new();
    for p in passes {
        let c = &p.chain;
        let done = match c.done_through {
            None => "compaction not done".to_string(),
            Some(k) => format!("loading steps done: {k} of {}", c.steps),
        };
        t += &format!(
            "N{} iteration {}: {done}; {} of {} particles failed or pruned\n",
            c.grains, p.iteration, c.failed, c.particles
        );
    }
    t
}

pub fn triax(s: &serde_json::Value) -> String {
    let f = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    format!(
        "compaction: e = {:.4} in {} DEM steps ({:.1} s)\nshear: {} loading steps, {} DEM steps, {:.1} s\npeak stress ratio {:.3} at axial strain {:.2} %; max contraction {:.3} %; eps_v {:.3} % at {:.2} %\n",
        f("void_ratio_after_compaction"),
        s["compaction_dem_steps"],
        f("compaction_wall_s"),
        s["loading_steps"],
        s["shear_dem_steps"],
        f("shear_wall_s"),
        f("peak_stress_ratio"),
        100.0 * f("axial_strain_at_peak"),
        100.0 * f("max_contraction"),
        100.0 * f("final_volumetric_strain"),
        100.0 * f("final_axial_strain"),
    )
}

pub fn bench(r: &demcal::dem::bench::BenchReport) -> String {
    let total = (r.broad_phase_s + r.laws_s + r.integration_s).max(1e-12);
    format!(
        "{} grains, {} law ({} machine code), {} DEM steps in {:.2} s (dt {:.3e} s; e = {:.3} after {} compaction steps)\n  {:.3} M grain-steps/s{}\n  contacts per grain {:.2}, neighbour pairs per grain {:.2}, memory {:.0} bytes per grain, {} neighbour-list rebuilds\n  time split: broad phase {:.0} %, contact laws {:.0} %, integration {:.0} %\n",
        r.grains,
        r.law,
        r.machine_code,
        r.steps,
        r.wall_s,
        r.dt_s,
        r.void_ratio,
        r.compaction_steps,
        r.grain_steps_per_s / 1e6,
        r.grain_steps_per_cpu_s.map(|c| format!(" ({:.3} M per CPU second)", c / 1e6)).unwrap_or_default(),
        r.contacts_per_grain,
        r.pairs_per_grain,
        r.bytes_per_grain,
        r.rebuilds,
        100.0 * r.broad_phase_s / total,
        100.0 * r.laws_s / total,
        100.0 * r.integration_s / total,
    )
}
