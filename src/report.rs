//! The text the binary prints at the end of a stage (formatting only).

use demcal::config::Executor;
use demcal::stages::assimilate::Calibration;
use demcal::stages::cluster::status::{JobLine, Status};
use demcal::stages::dem_steps::StepSummary;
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

pub fn calibration(c: &Calibration) -> String {
    let mut t = format!(
        "\nCalibration on {} grains, loading steps 1..{}: ESS {:.2}, ln evidence {:.3}, {} particle(s) failed, {:.0} s\n",
        c.grains, c.last_step, c.ess, c.log_evidence, c.failed, c.wall_s
    );
    t += &format!(
        "  {:<20} {:>12} {:>12} {:>12} {:>12}\n",
        "parameter", "mean", "std", "2.5 %", "97.5 %"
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
            "  {:<20} {:>12.4} {:>12.4} {:>12.4} {:>12.4}\n",
            p.name,
            p.mean,
            p.std,
            q(0.025),
            q(0.975)
        );
    }
    if let Some(best) = c.summary.top.first() {
        let vals: Vec<String> = best.params.iter().map(|v| format!("{v:.4}")).collect();
        t += &format!(
            "  best particle #{} (weight {:.3}): [{}]\n",
            best.index,
            best.weight,
            vals.join(", ")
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
        "{} grains, {} law, {} DEM steps in {:.2} s (dt {:.3e} s; e = {:.3} after {} compaction steps)\n  {:.3} M grain-steps/s{}\n  contacts per grain {:.2}, neighbour pairs per grain {:.2}, memory {:.0} bytes per grain, {} neighbour-list rebuilds\n  time split: broad phase {:.0} %, contact laws {:.0} %, integration {:.0} %\n",
        r.grains,
        r.law,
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
