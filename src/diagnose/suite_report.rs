//! The twin suite's scores: what [`super::twin_suite::run_suite`] measures, the acceptance
//! bars of issue 6 it checks, and the tables of `docs/diagnose.md`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::twin_suite::{SuiteLayout, TwinOutcome};

/// Summary of ln Bayes factors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LnBfSummary {
    pub n: usize,
    pub min: f64,
    pub median: f64,
    pub share_above_3: f64,
}

/// The suite's scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteReport {
    pub layout: SuiteLayout,
    pub seeds: usize,
    /// hidden -> predicted (top-ranked) -> count.
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
    /// Per mechanism and `overall`.
    pub top1_accuracy: BTreeMap<String, f64>,
    /// Negative controls that ended `extended`.
    pub false_addition_rate: f64,
    pub negative_controls: usize,
    /// Mean share of the flagged cells inside the true mismatch, per mechanism and `overall`
    /// (the acceptance metric).
    pub flag_overlap: BTreeMap<String, f64>,
    /// Mean Jaccard overlap of flagged cells and true mismatch.
    pub flag_jaccard: BTreeMap<String, f64>,
    /// Mean share of the flagged cells among the directly changed ones.
    pub direct_overlap: BTreeMap<String, f64>,
    /// Mean Jaccard overlap with the directly changed cells.
    pub direct_jaccard: BTreeMap<String, f64>,
    pub ln_bayes_factor: BTreeMap<String, LnBfSummary>,
    /// Share of twins whose hidden values lie in the 95 % intervals (of those extended by it).
    pub hidden_in_95: BTreeMap<String, f64>,
    /// Share of twins whose base-parameter bias fell.
    pub bias_reduced: BTreeMap<String, f64>,
    /// Mean base-parameter bias (sum over parameters of |mean - truth| / prior width) of the
    /// base calibration and of the final model, per mechanism: [before, after].
    pub base_bias: BTreeMap<String, [f64; 2]>,
    /// Largest base-fit RMSE (noise units) per mechanism.
    pub base_rmse_max: BTreeMap<String, f64>,
    /// Confounded pair: the hidden truth and the rival one confining stress cannot tell it
    /// from.
    pub confounded_truth: String,
    pub confounded_rival: String,
    /// Confounded pair: outcome counts at one stress and at two
    /// ([`super::twin_suite::pair_key`]: `ambiguous:X|Y`, `extended:NAME`, `no_discrepancy`).
    pub confounded_one_stress: BTreeMap<String, usize>,
    pub confounded_two_stress: BTreeMap<String, usize>,
    pub outcomes: Vec<TwinOutcome>,
}

impl SuiteReport {
    /// The acceptance bars of issue 6 this report misses (empty = all met).
    pub fn missed_bars(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (m, a) in &self.top1_accuracy {
            if *a < 0.8 {
                out.push(format!(
                    "top-1 accuracy of {m} is {:.0} % (< 80 %)",
                    100.0 * a
                ));
            }
        }
        for (m, o) in &self.flag_overlap {
            if o.is_nan() || *o < 0.5 {
                out.push(format!("flag overlap of {m} is {o:.2} (< 0.5)"));
            }
        }
        for (m, b) in &self.ln_bayes_factor {
            if b.share_above_3 < 0.8 {
                out.push(format!(
                    "ln BF > 3 in only {:.0} % of {m} twins",
                    100.0 * b.share_above_3
                ));
            }
        }
        for (m, c) in &self.hidden_in_95 {
            if c.is_nan() || *c < 0.8 {
                out.push(format!(
                    "hidden value of {m} in its 95 % interval in {:.0} % of twins",
                    100.0 * c
                ));
            }
        }
        for (m, [before, after]) in &self.base_bias {
            if after.is_nan() || after >= before {
                out.push(format!(
                    "mean base bias of {m} not reduced: {before:.3} -> {after:.3}"
                ));
            }
        }
        for (m, r) in &self.base_rmse_max {
            if *r >= 2.0 {
                out.push(format!(
                    "{m}: base fit RMSE {r:.2} is not under twice the noise"
                ));
            }
        }
        if self.false_addition_rate > 0.05 {
            out.push(format!(
                "false additions {:.1} % (> 5 %)",
                100.0 * self.false_addition_rate
            ));
        }
        let (t, r) = (&self.confounded_truth, &self.confounded_rival);
        let tied = if t <= r {
            format!("ambiguous:{t}|{r}")
        } else {
            format!("ambiguous:{r}|{t}")
        };
        let one = self.confounded_one_stress.get(&tied).copied().unwrap_or(0);
        let n_one: usize = self.confounded_one_stress.values().sum();
        if n_one > 0 && one * 5 < n_one * 4 {
            out.push(format!(
                "confounded pair at one stress: {tied} in {one} of {n_one}"
            ));
        }
        let two = self
            .confounded_two_stress
            .get(&format!("extended:{t}"))
            .copied()
            .unwrap_or(0);
        let n_two: usize = self.confounded_two_stress.values().sum();
        if n_two > 0 && two * 5 < n_two * 4 {
            out.push(format!(
                "confounded pair at two stresses: extended by {t} in {two} of {n_two}"
            ));
        }
        out
    }
}

fn pct(x: f64) -> String {
    if x.is_nan() {
        "n/a".into()
    } else {
        format!("{:.0} %", 100.0 * x)
    }
}

fn num(x: f64) -> String {
    if x.is_nan() {
        "n/a".into()
    } else {
        format!("{x:.2}")
    }
}

impl SuiteReport {
    /// The report's tables in Markdown (for `docs/diagnose.md` and the CLI).
    pub fn tables_markdown(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "Layout: {:?}, {} noise seeds per mechanism, {} negative controls.\n\n",
            self.layout, self.seeds, self.negative_controls
        ));
        out.push_str(
            "| hidden mechanism | top-1 | flag overlap (share of F in M) | Jaccard F/M | \
             share of F directly changed | ln BF min / median | ln BF > 3 | hidden in 95 % | \
             mean base bias before -> after (twins reduced) | max base RMSE |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for (m, a) in &self.top1_accuracy {
            if m == "overall" {
                continue;
            }
            let bf = &self.ln_bayes_factor[m];
            let bias = format!(
                "{:.3} -> {:.3} ({})",
                self.base_bias[m][0],
                self.base_bias[m][1],
                pct(self.bias_reduced[m])
            );
            out.push_str(&format!(
                "| {m} | {} | {} | {} | {} | {} / {} | {} | {} | {} | {} |\n",
                pct(*a),
                num(self.flag_overlap[m]),
                num(self.flag_jaccard[m]),
                num(self.direct_overlap[m]),
                num(bf.min),
                num(bf.median),
                pct(bf.share_above_3),
                pct(self.hidden_in_95[m]),
                bias,
                num(self.base_rmse_max[m]),
            ));
        }
        out.push_str(&format!(
            "| **overall** | {} | {} | {} | {} | | | | | |\n\n",
            pct(self.top1_accuracy["overall"]),
            num(self.flag_overlap["overall"]),
            num(self.flag_jaccard["overall"]),
            num(self.direct_overlap["overall"]),
        ));
        out.push_str(&format!(
            "Negative controls: false additions {} of {} ({}).\n\n",
            (self.false_addition_rate * self.negative_controls as f64).round(),
            self.negative_controls,
            pct(self.false_addition_rate)
        ));
        let predicted: std::collections::BTreeSet<&String> =
            self.confusion.values().flat_map(|m| m.keys()).collect();
        out.push_str(
            "Confusion matrix (rows: hidden; columns: top-ranked candidate):\n\n| hidden |",
        );
        for p in &predicted {
            out.push_str(&format!(" {p} |"));
        }
        out.push_str("\n|---|");
        for _ in &predicted {
            out.push_str("---|");
        }
        out.push('\n');
        for (h, row) in &self.confusion {
            out.push_str(&format!("| {h} |"));
            for p in &predicted {
                out.push_str(&format!(" {} |", row.get(*p).copied().unwrap_or(0)));
            }
            out.push('\n');
        }
        out.push_str(&format!(
            "\nConfounded pair (hidden {} vs {}): one stress {:?}; two stresses {:?}.\n",
            self.confounded_truth,
            self.confounded_rival,
            self.confounded_one_stress,
            self.confounded_two_stress
        ));
        out.push_str(&self.confounded_table());
        out
    }

    /// The confounded pair's twins per layout: outcome counts, gate flags, ln BF of the truth
    /// when tried, the largest |ln BF truth - ln BF rival| where both were tried, hidden values
    /// in their 95 % interval (when added), largest base-fit RMSE.
    fn confounded_table(&self) -> String {
        let mut out = String::from(
            "\n| layout | outcomes | gate flagged | ln BF of the truth min / median | \
             max abs ln BF truth - rival (both tried) | hidden in 95 % | max base RMSE |\n\
             |---|---|---|---|---|---|---|\n",
        );
        for (layout, counts) in [
            (SuiteLayout::OneStress, &self.confounded_one_stress),
            (SuiteLayout::TwoStress, &self.confounded_two_stress),
        ] {
            let os: Vec<&TwinOutcome> = self
                .outcomes
                .iter()
                .filter(|o| o.layout == layout && o.hidden == self.confounded_truth)
                .collect();
            if os.is_empty() {
                continue;
            }
            let bf_of = |o: &TwinOutcome, name: &str| {
                o.tried.iter().find(|(m, _)| m == name).map(|(_, b)| *b)
            };
            let mut bfs: Vec<f64> = os
                .iter()
                .filter_map(|o| bf_of(o, &self.confounded_truth))
                .collect();
            bfs.sort_by(f64::total_cmp);
            let gaps: Vec<f64> = os
                .iter()
                .filter_map(|o| {
                    Some(
                        (bf_of(o, &self.confounded_truth)? - bf_of(o, &self.confounded_rival)?)
                            .abs(),
                    )
                })
                .collect();
            let gap = if gaps.is_empty() {
                "not tried".to_string()
            } else {
                format!(
                    "{} ({} twins)",
                    num(gaps.iter().copied().fold(0.0, f64::max)),
                    gaps.len()
                )
            };
            let in95: Vec<bool> = os.iter().filter_map(|o| o.hidden_in_95).collect();
            // A `|` inside a key would end the Markdown cell.
            let counts: Vec<String> = counts
                .iter()
                .map(|(k, v)| format!("{v} `{}`", k.replace('|', "\\|")))
                .collect();
            out.push_str(&format!(
                "| {layout:?} | {} | {} of {} | {} / {} | {gap} | {} | {} |\n",
                counts.join(", "),
                os.iter().filter(|o| !o.gate_passed).count(),
                os.len(),
                num(bfs.first().copied().unwrap_or(f64::NAN)),
                num(bfs.get(bfs.len() / 2).copied().unwrap_or(f64::NAN)),
                if in95.is_empty() {
                    "n/a".to_string()
                } else {
                    format!("{} of {}", in95.iter().filter(|b| **b).count(), in95.len())
                },
                num(os.iter().map(|o| o.base_rmse).fold(0.0, f64::max)),
            ));
        }
        out
    }
}
