//! `demcal merge --step t`: join the part files of a loading step (`--particles a..b` runs,
//! e.g. the tasks of a Slurm job array) into the step files, byte-identical to a run of every
//! particle at once. Every part must be present (the parts tile 0..N with no gap or overlap),
//! complete (one outcome per particle, a state for every particle that has one) and made from
//! this configuration (its input key); otherwise nothing is written and the message says
//! which particles to rerun.

use super::dem_steps::{self, StepSummary};
use super::layout;
use super::records::{self, Outcome};
use super::sample;
use super::step_files::{self, Extent, StepFiles};
use crate::config::Resolved;
use crate::error::{Error, Result};
use crate::store::{self, Expect, Reader};
use std::ops::Range;
use std::path::PathBuf;
use std::time::Instant;

/// A part of a loading step found on disk: its particles and its two files.
#[derive(Clone, Debug)]
pub struct Part {
    pub particles: Range<usize>,
    pub outcomes: PathBuf,
    pub states: PathBuf,
}

/// A part opened and checked.
struct OpenPart {
    part: Part,
    outcomes: Vec<Outcome>,
    states: Reader,
}

/// The command that writes part a..b of step t again.
pub fn rerun_command(grains: usize, step: usize, r: &Range<usize>) -> String {
    let verb = if step == 0 {
        "compact".to_string()
    } else {
        format!("shear --step {step}")
    };
    format!(
        "demcal {verb} --grains {grains} --particles {}..{}",
        r.start, r.end
    )
}

/// The parts of step t on disk, by first particle (found by their outcomes files).
pub fn list(cfg: &Resolved, grains: usize, step: usize) -> Result<Vec<Part>> {
    let whole = layout::outcomes_file(cfg, grains, step);
    let dir = whole.parent().map(|d| d.to_path_buf()).unwrap_or_default();
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(Error::failed(format!(
                "{}: cannot list the folder: {e}",
                dir.display()
            )))
        }
    };
    let mut parts = Vec::new();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(r) = layout::parse_part_name(&whole, &name) {
            let extent = Extent::Part(r.clone());
            parts.push(Part {
                outcomes: step_files::outcomes_path(cfg, grains, step, &extent),
                states: step_files::states_path(cfg, grains, step, &extent),
                particles: r,
            });
        }
    }
    parts.sort_by_key(|p| (p.particles.start, p.particles.end));
    Ok(parts)
}

/// Check that `parts` (sorted) cover 0..n exactly once; name the gaps and overlaps.
pub fn check_tiling(parts: &[Part], n: usize, grains: usize, step: usize) -> Result<()> {
    let mut problems = Vec::new();
    let mut next = 0;
    let mut last: Option<&Part> = None;
    for p in parts {
        if p.particles.start > next {
            let gap = next..p.particles.start;
            problems.push(format!(
                "particles {}..{} have no part: run `{}`",
                gap.start,
                gap.end,
                rerun_command(grains, step, &gap)
            ));
        } else if p.particles.start < next {
            let other = last.map(|l| l.outcomes.display().to_string());
            problems.push(format!(
                "{} overlaps {} (a stale part of another split? delete the one not wanted)",
                p.outcomes.display(),
                other.unwrap_or_default()
            ));
        }
        if p.particles.end > n {
            problems.push(format!(
                "{}: particles up to {} but the ensemble has {n}",
                p.outcomes.display(),
                p.particles.end
            ));
        }
        next = next.max(p.particles.end);
        last = Some(p);
    }
    if next < n {
        let gap = next..n;
        problems.push(format!(
            "particles {}..{} have no part: run `{}`",
            gap.start,
            gap.end,
            rerun_command(grains, step, &gap)
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(Error::input(format!(
            "loading step {step} of N{grains}: the parts do not cover the {n} particles once:\n  {}",
            problems.join("\n  ")
        )))
    }
}

fn check_attrs(r: &Reader, grains: usize, step: usize, n: usize, p: &Range<usize>) -> Result<()> {
    let want = [
        ("step", step),
        ("grains", grains),
        ("particles", n),
        ("particle_start", p.start),
        ("particle_end", p.end),
    ];
    for (name, v) in want {
        let got = r.u64_attr("", name)?;
        if got != v as u64 {
            return Err(Error::input(format!(
                "{}: {name} is {got}, expected {v} (renamed or foreign part file)",
                r.path.display()
            )));
        }
    }
    Ok(())
}

/// Open part `p` of step t and check it: stage, input key, attributes, one outcome per
/// particle, and a state for exactly the particles whose outcome is ok.
fn open(grains: usize, step: usize, key: &str, n: usize, p: &Part) -> Result<OpenPart> {
    let rerun = rerun_command(grains, step, &p.particles);
    let r = Reader::open(
        &p.outcomes,
        &Expect {
            stage: step_files::outcomes_stage(step, true),
            inputs_sha256: Some(key),
            rerun: &rerun,
            step: Some(step),
        },
    )?;
    check_attrs(&r, grains, step, n, &p.particles)?;
    let outcomes = records::read_outcomes(&r)?;
    if outcomes.len() != p.particles.len() {
        return Err(Error::input(format!(
            "{}: {} outcomes for {} particles (incomplete); rerun `{rerun}`",
            p.outcomes.display(),
            outcomes.len(),
            p.particles.len()
        )));
    }
    let states = Reader::open(
        &p.states,
        &Expect {
            stage: step_files::states_stage(true),
            inputs_sha256: Some(key),
            rerun: &rerun,
            step: Some(step),
        },
    )?;
    check_attrs(&states, grains, step, n, &p.particles)?;
    for (k, o) in outcomes.iter().enumerate() {
        let i = p.particles.start + k;
        let has = states.has(&step_files::particle_group(i));
        if has != o.record().is_some() {
            return Err(Error::input(format!(
                "{}: particle {i} {} (incomplete or mismatched part); rerun `{rerun}`",
                p.states.display(),
                if has {
                    "has a state but failed"
                } else {
                    "has no state"
                }
            )));
        }
    }
    Ok(OpenPart {
        part: p.clone(),
        outcomes,
        states,
    })
}

/// True when part `particles` of step t exists, is complete and belongs to input key `key`.
pub fn is_complete(
    cfg: &Resolved,
    grains: usize,
    step: usize,
    key: &str,
    n: usize,
    particles: &Range<usize>,
) -> bool {
    let extent = Extent::Part(particles.clone());
    let p = Part {
        particles: particles.clone(),
        outcomes: step_files::outcomes_path(cfg, grains, step, &extent),
        states: step_files::states_path(cfg, grains, step, &extent),
    };
    open(grains, step, key, n, &p).is_ok()
}

/// What `merge` did.
pub struct Merged {
    pub summary: StepSummary,
    /// Parts joined (0: the step was already merged and no parts were left).
    pub parts: usize,
}

/// Join the parts of step t of `grains` into the step files, then delete the parts. With no
/// parts left and the step files already there (an earlier merge), does nothing.
pub fn merge(cfg: &Resolved, grains: usize, step: usize) -> Result<Merged> {
    let started = Instant::now();
    let n = sample::load(cfg)?.parameters.len();
    let ckey = dem_steps::compact_key(cfg, grains)?;
    let key = dem_steps::step_key(cfg, &ckey, step);
    let parts = list(cfg, grains, step)?;
    if parts.is_empty() {
        if dem_steps::is_done(cfg, grains, &ckey, step) {
            let outcomes = dem_steps::read_outcomes(cfg, grains, &ckey, step)?;
            return Ok(Merged {
                summary: StepSummary {
                    step,
                    outcomes,
                    wall_s: started.elapsed().as_secs_f64(),
                    path: layout::outcomes_file(cfg, grains, step),
                },
                parts: 0,
            });
        }
        let whole = layout::outcomes_file(cfg, grains, step);
        return Err(Error::input(format!(
            "loading step {step} of N{grains}: no part files {}.part_*.h5 in {}; run `{}` for every chunk a..b of the {n} particles first",
            whole.file_stem().unwrap_or_default().to_string_lossy(),
            whole.parent().unwrap_or(&whole).display(),
            rerun_command(grains, step, &(0..n)).replace(&format!("0..{n}"), "a..b")
        )));
    }
    check_tiling(&parts, n, grains, step)?;
    // Check every part before writing anything.
    let opened: Vec<OpenPart> = parts
        .iter()
        .map(|p| open(grains, step, &key, n, p))
        .collect::<Result<_>>()?;
    let mut files = StepFiles::create(cfg, grains, step, &key, n, &Extent::Whole)?;
    let mut wall: Vec<serde_json::Value> = Vec::new();
    for op in &opened {
        for o in &op.outcomes {
            let i = files.next_particle();
            let state = match o.record() {
                Some(_) => Some(records::read_snapshot(
                    &op.states,
                    &step_files::particle_group(i),
                )?),
                None => None,
            };
            files.push(o.clone(), state.as_ref())?;
        }
        wall.push(part_timing(&op.part));
    }
    let (path, outcomes) = files.commit()?;
    drop(opened);
    let wall_s = started.elapsed().as_secs_f64();
    let timing = serde_json::json!({
        "stage": step_files::outcomes_stage(step, false),
        "step": step,
        "merged_from_parts": parts.len(),
        "merge_wall_s": wall_s,
        "parts": wall,
    });
    store::write_atomically(
        &layout::timing_file(&path),
        format!("{timing:#}\n").as_bytes(),
    )?;
    for p in &parts {
        for f in [&p.outcomes, &p.states, &layout::timing_file(&p.outcomes)] {
            let _ = std::fs::remove_file(f);
        }
    }
    Ok(Merged {
        summary: StepSummary {
            step,
            outcomes,
            wall_s,
            path,
        },
        parts: parts.len(),
    })
}

/// A part's timing sidecar, if readable (timings never decide anything).
fn part_timing(p: &Part) -> serde_json::Value {
    std::fs::read_to_string(layout::timing_file(&p.outcomes))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| serde_json::json!({ "particles": [p.particles.start, p.particles.end] }))
}
