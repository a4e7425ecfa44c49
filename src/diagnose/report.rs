//! What the user reads: a plain-language report of a diagnosis (where it differs and by how
//! much in noise units, the ranked candidates with their scores, what was added, the fit
//! before and after, ln BF) and the same as JSON for scripts (keys `verdict`, `candidates`,
//! `mechanism_added`, `ln_bayes_factor`, `residual_energy_before`, `residual_energy_after`).

use serde::{Deserialize, Serialize};

use super::layout::TestLayout;
use super::locate::{Block, OBSERVABLE_NAMES};
use super::mechanisms::RATIO;
use super::procedure::{Diagnosis, Verdict};

/// A ranked candidate in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportCandidate {
    pub mechanism: String,
    pub score: f64,
    pub log_odds: f64,
    pub sign_ok: bool,
    pub pattern_match: f64,
    pub estimate: Vec<f64>,
    pub confounded_with: Option<String>,
}

/// A flagged block in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportMismatch {
    pub segment: String,
    pub observable: String,
    pub regime: String,
    /// 1-based loading steps within the segment.
    pub first_step: usize,
    pub last_step: usize,
    /// Mean (recording - simulation) in the observable's units (eps_v as a fraction).
    pub bias: f64,
    /// The same in noise standard deviations.
    pub bias_sd: f64,
    pub text: String,
}

/// An added parameter's posterior.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportParam {
    pub name: String,
    pub mean: f64,
    pub q025: f64,
    pub q975: f64,
}

/// The machine-readable report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// `no_discrepancy` | `extended` | `ambiguous`.
    pub verdict: Verdict,
    /// One-paragraph conclusion.
    pub summary: String,
    /// Gate checks flagged on the base calibration.
    pub gate_flags: Vec<String>,
    /// Flagged blocks of the first mismatch map.
    pub mismatch: Vec<ReportMismatch>,
    /// Top three candidates of the first ranking, best first.
    pub candidates: Vec<ReportCandidate>,
    /// The first mechanism added (null when none).
    pub mechanism_added: Option<String>,
    /// All mechanisms added, in order.
    pub mechanisms_added: Vec<String>,
    pub added_parameters: Vec<ReportParam>,
    /// ln Bayes factor of the final model over the base (null when nothing was added).
    pub ln_bayes_factor: Option<f64>,
    pub residual_energy_before: f64,
    pub residual_energy_after: f64,
    /// Unmasked cells (the energy of a perfect fit is about this).
    pub residual_cells: usize,
    pub ambiguous_between: Option<(String, String)>,
    /// Candidates this set of tests can neither detect nor exclude.
    pub confounded: Vec<String>,
    /// Extensions tried and rejected, with the reason.
    pub rejected: Vec<String>,
    /// Model-level candidates the model could not run here, with the reason (no finding).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub not_run: Vec<String>,
}

fn describe(b: &Block, layout: &TestLayout) -> ReportMismatch {
    let seg = &layout.segments[b.segment];
    let start = layout.rows_of(b.segment).start;
    let (first, last) = (b.start - start + 1, b.end - start);
    let text = if b.observable == RATIO {
        let (who, other) = if b.bias > 0.0 {
            ("the recording", "the simulation")
        } else {
            ("the simulation", "the recording")
        };
        format!(
            "stress ratio, steps {first}-{last} ({}, {}): {who} is {:.3} higher than {other} \
             ({:.1} sigma)",
            b.regime.label(),
            seg.label,
            b.bias.abs(),
            b.bias_sd.abs()
        )
    } else {
        let (who, other) = if b.bias < 0.0 {
            ("the recording", "the simulation")
        } else {
            ("the simulation", "the recording")
        };
        format!(
            "eps_v, steps {first}-{last} ({}, {}): {who} dilates {:.2} % more than {other} \
             ({:.1} sigma)",
            b.regime.label(),
            seg.label,
            100.0 * b.bias.abs(),
            b.bias_sd.abs()
        )
    };
    ReportMismatch {
        segment: seg.label.clone(),
        observable: OBSERVABLE_NAMES[b.observable].to_string(),
        regime: b.regime.label().to_string(),
        first_step: first,
        last_step: last,
        bias: b.bias,
        bias_sd: b.bias_sd,
        text,
    }
}

/// Builds the report of a diagnosis of tests `layout`.
pub fn build(d: &Diagnosis, layout: &TestLayout) -> Report {
    let first = &d.rounds[0];
    let gate_flags = first
        .gate
        .checks
        .iter()
        .filter(|c| c.flagged)
        .map(|c| match &c.segment {
            Some(s) => format!("{} ({s}): p = {:.1e}", c.name, c.p_value),
            None => format!("{}: p = {:.1e}", c.name, c.p_value),
        })
        .collect();
    // Most significant first.
    let mismatch: Vec<ReportMismatch> = first
        .map
        .as_ref()
        .map(|m| {
            let mut blocks: Vec<&Block> = m.flagged().collect();
            blocks.sort_by(|a, b| a.p_value.total_cmp(&b.p_value));
            blocks.into_iter().map(|b| describe(b, layout)).collect()
        })
        .unwrap_or_default();
    let candidates: Vec<ReportCandidate> = first
        .ranking
        .as_ref()
        .map(|r| {
            r.candidates
                .iter()
                .take(3)
                .map(|c| ReportCandidate {
                    mechanism: c.mechanism.clone(),
                    score: c.score,
                    log_odds: c.log_odds,
                    sign_ok: c.sign_ok,
                    pattern_match: c.pattern_match,
                    estimate: c.estimate.clone(),
                    confounded_with: c.confounded_with.clone(),
                })
                .collect()
        })
        .unwrap_or_default();
    let accepted: Vec<_> = d
        .rounds
        .iter()
        .flat_map(|r| r.tried.iter())
        .filter(|e| e.accepted)
        .collect();
    let rejected = d
        .rounds
        .iter()
        .flat_map(|r| r.tried.iter())
        .filter(|e| !e.accepted)
        .map(|e| format!("{}: {}", e.mechanism, e.reasons.join("; ")))
        .collect();
    let mut not_run: Vec<String> = Vec::new();
    for (m, why) in d
        .rounds
        .iter()
        .filter_map(|r| r.ranking.as_ref())
        .flat_map(|r| r.not_run.iter())
    {
        let line = format!("{m}: {why}");
        if !not_run.contains(&line) {
            not_run.push(line);
        }
    }
    let added_parameters: Vec<ReportParam> = accepted
        .iter()
        .flat_map(|e| e.added_params.iter())
        .map(|p| ReportParam {
            name: p.name.clone(),
            mean: p.mean,
            q025: p.q025,
            q975: p.q975,
        })
        .collect();
    let residual_cells = 2 * d.base.masked.iter().filter(|m| !**m).count();
    let confounded: Vec<String> = d
        .confounded
        .iter()
        .map(|c| {
            format!(
                "{} (absorbed by {}, {:.0} %)",
                c.mechanism,
                c.absorbed_by,
                100.0 * c.absorbed_fraction
            )
        })
        .collect();

    let mut s = String::new();
    match d.verdict {
        Verdict::NoDiscrepancy => {
            s.push_str(
                "No detectable discrepancy at this noise level: every adequacy check passes.",
            );
            if !confounded.is_empty() {
                s.push_str(&format!(
                    " These tests can neither detect nor exclude: {}; add a test at another \
                     confining stress to separate them from the base parameters.",
                    confounded.join(", ")
                ));
            }
        }
        Verdict::Extended | Verdict::Ambiguous | Verdict::NotConverged => {
            if let Some(m) = mismatch.first() {
                s.push_str(&format!("Where it differs: {}.", m.text));
                if mismatch.len() > 1 {
                    s.push_str(&format!(" ({} more blocks flagged.)", mismatch.len() - 1));
                }
            } else {
                s.push_str(
                    "The adequacy gate flags the fit as a whole; no single block stands out.",
                );
            }
            if let Some(c) = candidates.first() {
                s.push_str(&format!(
                    " Most likely missing: {} (score {:.1}, log-odds {:.1})",
                    c.mechanism, c.score, c.log_odds
                ));
                let rest: Vec<String> = candidates[1..]
                    .iter()
                    .map(|c| format!("{} (score {:.1})", c.mechanism, c.score))
                    .collect();
                if !rest.is_empty() {
                    s.push_str(&format!("; then {}", rest.join(", ")));
                }
                s.push('.');
            }
            for e in &accepted {
                let k = e.added_params.len();
                s.push_str(&format!(
                    " Added {} ({k} parameter{}): ln BF = {:+.1}, excess residual energy of the \
                     flagged blocks -{:.0} %, total residual energy {:.0} -> {:.0};",
                    e.mechanism,
                    if k == 1 { "" } else { "s" },
                    e.ln_bayes_factor,
                    100.0 * e.excess_energy_drop,
                    e.total_energy_before,
                    e.total_energy_after
                ));
                for p in &e.added_params {
                    s.push_str(&format!(
                        " {} = {:.3} [{:.3}, {:.3}]",
                        p.name, p.mean, p.q025, p.q975
                    ));
                }
                s.push('.');
                if e.mechanism == "end_artefact" {
                    s.push_str(
                        " This is an artefact of the recording, not physics: mask those last \
                         steps rather than model them.",
                    );
                }
            }
            if d.verdict == Verdict::Ambiguous {
                match &d.ambiguous_between {
                    Some((a, b)) if !b.is_empty() => {
                        let bf = |name: &str| {
                            d.rounds
                                .last()
                                .and_then(|r| r.tried.iter().find(|e| e.mechanism == name))
                                .filter(|e| e.accepted)
                                .map(|e| e.ln_bayes_factor)
                        };
                        if let (Some(x), Some(y)) = (bf(a), bf(b)) {
                            s.push_str(&format!(
                                " Both {a} and {b} explain the mismatch equally well \
                                 (ln BF {x:+.1} and {y:+.1})."
                            ));
                        }
                        s.push_str(&format!(
                            " Ambiguous between {a} and {b}: add a test at another confining \
                             stress."
                        ))
                    }
                    _ => s.push_str(
                        " No candidate explains the mismatch and verifies: ambiguous; add a test \
                         at another confining stress.",
                    ),
                }
            }
        }
    }
    Report {
        verdict: d.verdict,
        summary: s,
        gate_flags,
        mismatch,
        candidates,
        mechanism_added: d.added.first().cloned(),
        mechanisms_added: d.added.clone(),
        added_parameters,
        ln_bayes_factor: (!d.added.is_empty()).then_some(d.ln_bayes_factor),
        residual_energy_before: d.residual_energy_before,
        residual_energy_after: d.residual_energy_after,
        residual_cells,
        ambiguous_between: d.ambiguous_between.clone(),
        confounded: d.confounded.iter().map(|c| c.mechanism.clone()).collect(),
        rejected,
        not_run,
    }
}

impl Report {
    /// The plain-language text: verdict, summary, then the details.
    pub fn text(&self) -> String {
        let mut out = format!("verdict: {}\n{}\n", self.verdict.as_str(), self.summary);
        if !self.gate_flags.is_empty() {
            out.push_str(&format!(
                "adequacy checks flagged: {}\n",
                self.gate_flags.join("; ")
            ));
        }
        for m in &self.mismatch {
            out.push_str(&format!("  mismatch: {}\n", m.text));
        }
        for (i, c) in self.candidates.iter().enumerate() {
            out.push_str(&format!(
                "  candidate {}: {} score {:.1} log-odds {:.1}{}{}\n",
                i + 1,
                c.mechanism,
                c.score,
                c.log_odds,
                if c.sign_ok {
                    ""
                } else {
                    " (sign outside its range)"
                },
                c.confounded_with
                    .as_ref()
                    .map(|p| format!(" (mostly absorbed by {p})"))
                    .unwrap_or_default()
            ));
        }
        for r in &self.rejected {
            out.push_str(&format!("  rejected: {r}\n"));
        }
        for r in &self.not_run {
            out.push_str(&format!("  not run: {r}\n"));
        }
        out.push_str(&format!(
            "residual energy: {:.1} before, {:.1} after ({} cells)\n",
            self.residual_energy_before, self.residual_energy_after, self.residual_cells
        ));
        out
    }

    /// The JSON form.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }
}
