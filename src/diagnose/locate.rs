//! Locating a mismatch: the map of observable x loading regime (I small strain, II
//! contraction, III dilation to peak, IV post-peak) with the signed bias in noise units,
//! regime edges refined by change-point detection on the residuals, the drift of each
//! parameter when the ensemble is reweighted on one regime's steps only, and the per-step
//! evidence loss.

use serde::{Deserialize, Serialize};

use super::ensemble::Ensemble;
use super::layout::TestLayout;
use super::mechanisms::{EPS_V, RATIO};
use super::noise::FrozenNoise;
use super::stats::{chi2_sf, ess, normal_sf, normalise_log_weights, weighted_mean};
use super::DiagnoseError;

/// A loading regime of a drained triaxial test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    /// I: the stiff start, up to half the peak mobilisation.
    SmallStrain,
    /// II: contraction, up to the maximum contraction.
    Contraction,
    /// III: dilation up to the peak stress ratio.
    DilationToPeak,
    /// IV: after the peak.
    PostPeak,
}

impl Regime {
    /// All four, in loading order.
    pub const ALL: [Regime; 4] = [
        Regime::SmallStrain,
        Regime::Contraction,
        Regime::DilationToPeak,
        Regime::PostPeak,
    ];

    /// Roman numeral and name, for reports.
    pub fn label(&self) -> &'static str {
        match self {
            Regime::SmallStrain => "I small strain",
            Regime::Contraction => "II contraction",
            Regime::DilationToPeak => "III dilation to peak",
            Regime::PostPeak => "IV post-peak",
        }
    }
}

/// Observable names of the two columns, for reports.
pub const OBSERVABLE_NAMES: [&str; 2] = ["stress_ratio", "eps_v"];

/// Options of [`locate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocateOptions {
    /// Probability that any block of a well-specified model is flagged (Bonferroni).
    pub family_alpha: f64,
    /// How far (steps) a regime edge may move to a residual change point.
    pub max_edge_shift: usize,
    /// Shortest segment between change points (steps).
    pub min_change_segment: usize,
}

impl Default for LocateOptions {
    fn default() -> Self {
        LocateOptions {
            family_alpha: 0.01,
            max_edge_shift: 10,
            min_change_segment: 4,
        }
    }
}

/// One cell of the map: an observable over a piece of one regime of one segment (regimes are
/// cut further at the residuals' change points, so a block is where the misfit is uniform).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Block {
    pub segment: usize,
    pub regime: Regime,
    /// Column: 0 stress ratio, 1 eps_v.
    pub observable: usize,
    /// Global rows [start, end) of the regime.
    pub start: usize,
    pub end: usize,
    /// Unmasked rows used.
    pub n: usize,
    /// Mean of (recording - simulation)/sd: the signed bias in noise units.
    pub bias_sd: f64,
    /// Mean of (recording - simulation) in the observable's units.
    pub bias: f64,
    /// Sum of squared standardised residuals (the block's residual energy).
    pub energy: f64,
    pub p_value: f64,
    pub flagged: bool,
}

/// Which parameters move when the ensemble sees one window of steps only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowDrift {
    pub segment: usize,
    pub regime: Regime,
    /// (windowed mean - posterior mean) / posterior sd, per parameter.
    pub drift_sd: Vec<f64>,
    /// ESS of the windowed weights (a small one means the ensemble cannot represent it).
    pub ess: f64,
}

/// The mismatch map and the other location evidence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MismatchMap {
    /// Per segment, the first global row of regimes II, III, IV (regime I starts the segment).
    pub edges: Vec<[usize; 3]>,
    /// Change points found in the standardised residuals (global rows starting a new piece).
    pub change_points: Vec<usize>,
    pub blocks: Vec<Block>,
    pub drift: Vec<WindowDrift>,
    pub param_names: Vec<String>,
    /// Per row: expected minus actual ln p(y_t | y_1:t-1), nats (0 for masked rows).
    pub evidence_loss: Vec<f64>,
    /// Bonferroni level of each block.
    pub alpha_per_block: f64,
}

impl MismatchMap {
    /// Flagged blocks.
    pub fn flagged(&self) -> impl Iterator<Item = &Block> {
        self.blocks.iter().filter(|b| b.flagged)
    }

    /// Per row and observable: inside a flagged block?
    pub fn flagged_cells(&self, n_rows: usize) -> Vec<[bool; 2]> {
        let mut cells = vec![[false; 2]; n_rows];
        for b in self.flagged() {
            for c in cells.iter_mut().take(b.end).skip(b.start) {
                c[b.observable] = true;
            }
        }
        cells
    }

    /// The cells the verification's energy rule looks at: the flagged blocks, or where none
    /// is flagged (the gate flagged globally), the blocks with unadjusted p < 0.05, or else the
    /// single block of smallest p.
    pub fn focus_cells(&self, n_rows: usize) -> Vec<[bool; 2]> {
        if self.flagged().next().is_some() {
            return self.flagged_cells(n_rows);
        }
        let mut chosen: Vec<&Block> = self.blocks.iter().filter(|b| b.p_value < 0.05).collect();
        if chosen.is_empty() {
            chosen.extend(
                self.blocks
                    .iter()
                    .min_by(|a, b| a.p_value.total_cmp(&b.p_value)),
            );
        }
        let mut cells = vec![[false; 2]; n_rows];
        for b in chosen {
            for c in cells.iter_mut().take(b.end).skip(b.start) {
                c[b.observable] = true;
            }
        }
        cells
    }

    /// Key (segment, regime, observable) of each flagged block.
    pub fn flagged_keys(&self) -> Vec<(usize, Regime, usize)> {
        self.flagged()
            .map(|b| (b.segment, b.regime, b.observable))
            .collect()
    }
}

/// Change points of a multivariate series by binary segmentation on the mean, with a BIC
/// penalty of 3 ln n per change (unit variance: the residuals are standardised). Returns the
/// indices that start a new piece, sorted.
pub fn change_points(series: &[[f64; 2]], min_len: usize) -> Vec<usize> {
    let n = series.len();
    let penalty = 3.0 * (n.max(2) as f64).ln();
    let mut found = Vec::new();
    let mut stack = vec![(0usize, n)];
    while let Some((a, b)) = stack.pop() {
        if b - a < 2 * min_len.max(1) {
            continue;
        }
        let total = [
            series[a..b].iter().map(|r| r[0]).sum::<f64>(),
            series[a..b].iter().map(|r| r[1]).sum::<f64>(),
        ];
        let mut left = [0.0; 2];
        let mut best = (0.0, 0);
        for k in a + 1..b {
            left[0] += series[k - 1][0];
            left[1] += series[k - 1][1];
            let (n1, n2) = ((k - a) as f64, (b - k) as f64);
            if (k - a) < min_len || (b - k) < min_len {
                continue;
            }
            // Drop in the sum of squares from splitting at k: n1 n2 / n |mean1 - mean2|^2.
            let gain: f64 = (0..2)
                .map(|c| {
                    let d = left[c] / n1 - (total[c] - left[c]) / n2;
                    n1 * n2 / (n1 + n2) * d * d
                })
                .sum();
            if gain > best.0 {
                best = (gain, k);
            }
        }
        if best.0 > penalty {
            found.push(best.1);
            stack.push((a, best.1));
            stack.push((best.1, b));
        }
    }
    found.sort_unstable();
    found
}

/// Physical regime edges of one segment (local 0-based rows starting II, III, IV) from a
/// smooth history: half of the peak mobilisation, maximum contraction, peak ratio.
fn physical_edges(rows: &[Vec<f64>]) -> [usize; 3] {
    let n = rows.len();
    let k_peak = (0..n)
        .max_by(|&a, &b| rows[a][RATIO].total_cmp(&rows[b][RATIO]))
        .unwrap_or(n - 1);
    let k_maxc = (0..=k_peak)
        .max_by(|&a, &b| rows[a][EPS_V].total_cmp(&rows[b][EPS_V]))
        .unwrap_or(0);
    let half = 1.0 + 0.5 * (rows[k_peak][RATIO] - 1.0);
    let k_half = (0..=k_maxc)
        .find(|&k| rows[k][RATIO] >= half)
        .unwrap_or(k_maxc);
    [
        (k_half + 1).min(n),
        (k_maxc + 1).min(n),
        (k_peak + 1).min(n),
    ]
}

/// Builds the mismatch map of a calibrated ensemble against the recording.
pub fn locate(
    ensemble: &Ensemble,
    observed: &[Vec<f64>],
    noise: &FrozenNoise,
    layout: &TestLayout,
    opts: &LocateOptions,
) -> Result<MismatchMap, DiagnoseError> {
    let n_rows = layout.n_rows();
    super::layout::check_history(observed, layout, 2, "recording")?;
    ensemble.validate(n_rows)?;
    let masked = &ensemble.masked;
    let mean = ensemble.mean_history();
    let z = noise.standardise(observed, &mean);

    let mut edges = Vec::new();
    let mut all_changes = Vec::new();
    for s in 0..layout.segments.len() {
        let range = layout.rows_of(s);
        let start = range.start;
        let mut e = physical_edges(&mean[range.clone()]);
        // Change points of the residuals, on unmasked rows (mapped back to rows).
        let used: Vec<usize> = range.clone().filter(|&t| !masked[t]).collect();
        let series: Vec<[f64; 2]> = used.iter().map(|&t| z[t]).collect();
        let changes: Vec<usize> = change_points(&series, opts.min_change_segment)
            .into_iter()
            .map(|k| used[k] - start)
            .collect();
        for edge in e.iter_mut() {
            let nearest = changes
                .iter()
                .copied()
                .min_by_key(|&c| (c as i64 - *edge as i64).unsigned_abs());
            if let Some(c) = nearest {
                if (c as i64 - *edge as i64).unsigned_abs() as usize <= opts.max_edge_shift {
                    *edge = c;
                }
            }
        }
        // Keep the edges ordered after refinement.
        e[1] = e[1].max(e[0]);
        e[2] = e[2].max(e[1]);
        all_changes.extend(changes.iter().map(|c| c + start));
        edges.push([e[0] + start, e[1] + start, e[2] + start]);
    }

    // Blocks: regimes cut at the change points.
    let mut blocks = Vec::new();
    for (s, e) in edges.iter().enumerate() {
        let range = layout.rows_of(s);
        let regime_bounds = [range.start, e[0], e[1], e[2], range.end];
        let mut cuts: Vec<usize> = regime_bounds.to_vec();
        cuts.extend(all_changes.iter().copied().filter(|c| range.contains(c)));
        cuts.sort_unstable();
        cuts.dedup();
        for piece in cuts.windows(2) {
            let (a, b) = (piece[0], piece[1]);
            let ri = (0..4).rev().find(|&r| regime_bounds[r] <= a).unwrap_or(0);
            let regime = &Regime::ALL[ri];
            for c in 0..2 {
                let rows: Vec<usize> = (a..b).filter(|&t| !masked[t]).collect();
                if rows.len() < 2 {
                    continue;
                }
                let n = rows.len() as f64;
                let sum_z: f64 = rows.iter().map(|&t| z[t][c]).sum();
                let energy: f64 = rows.iter().map(|&t| z[t][c].powi(2)).sum();
                let bias: f64 = rows
                    .iter()
                    .map(|&t| observed[t][c] - mean[t][c])
                    .sum::<f64>()
                    / n;
                let p_energy = chi2_sf(energy, n);
                let p_mean = 2.0 * normal_sf((sum_z / n.sqrt()).abs());
                blocks.push(Block {
                    segment: s,
                    regime: *regime,
                    observable: c,
                    start: a,
                    end: b,
                    n: rows.len(),
                    bias_sd: sum_z / n,
                    bias,
                    energy,
                    // Two tests per block: Bonferroni within the block.
                    p_value: (2.0 * p_energy.min(p_mean)).min(1.0),
                    flagged: false,
                });
            }
        }
    }
    let alpha = opts.family_alpha / blocks.len().max(1) as f64;
    for b in blocks.iter_mut() {
        b.flagged = b.p_value < alpha;
    }

    // Windowed-posterior drift.
    let row_ll = ensemble.row_log_likelihoods(observed, noise);
    let post_mean = ensemble.mean();
    let post_sd = ensemble.sd();
    let mut drift = Vec::new();
    for (s, e) in edges.iter().enumerate() {
        let range = layout.rows_of(s);
        let bounds = [range.start, e[0], e[1], e[2], range.end];
        for (ri, regime) in Regime::ALL.iter().enumerate() {
            let rows: Vec<usize> = (bounds[ri]..bounds[ri + 1])
                .filter(|&t| !masked[t])
                .collect();
            if rows.is_empty() {
                continue;
            }
            let w = normalise_log_weights(&ensemble.window_log_weights(&row_ll, &rows));
            let drift_sd = (0..post_mean.len())
                .map(|j| {
                    let m = weighted_mean(&ensemble.param_column(j), &w);
                    if post_sd[j] > 0.0 {
                        (m - post_mean[j]) / post_sd[j]
                    } else {
                        0.0
                    }
                })
                .collect();
            drift.push(WindowDrift {
                segment: s,
                regime: *regime,
                drift_sd,
                ess: ess(&w),
            });
        }
    }

    // Evidence loss: a perfect model expects ln N per row of -ln(2 pi sd_r sd_v) - 1.
    let expected = -noise.ln_norm() - 1.0;
    let evidence_loss = (0..n_rows)
        .map(|t| {
            if masked[t] {
                0.0
            } else {
                expected
                    - ensemble
                        .step_log_evidence
                        .get(t)
                        .copied()
                        .unwrap_or(expected)
            }
        })
        .collect();

    Ok(MismatchMap {
        edges,
        change_points: all_changes,
        blocks,
        drift,
        param_names: ensemble.param_names.clone(),
        evidence_loss,
        alpha_per_block: alpha,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn change_points_find_a_mean_shift_and_nothing_in_noise() {
        let mut rng = crate::rng::Rng::seed_from(9);
        let noise: Vec<[f64; 2]> = (0..100).map(|_| [rng.normal(), rng.normal()]).collect();
        assert!(change_points(&noise, 4).is_empty());
        let shifted: Vec<[f64; 2]> = noise
            .iter()
            .enumerate()
            .map(|(t, r)| if t >= 60 { [r[0], r[1] + 1.5] } else { *r })
            .collect();
        let cp = change_points(&shifted, 4);
        assert_eq!(cp.len(), 1, "{cp:?}");
        assert!((cp[0] as i64 - 60).abs() <= 3, "{cp:?}");
    }

    #[test]
    fn physical_edges_follow_the_curve() {
        use crate::diagnose::layout::TestLayout;
        use crate::diagnose::model::DiagnosableModel;
        use crate::diagnose::standin::{StandinModel, StandinParams};
        let m = StandinModel::new(TestLayout::toyoura_02()).unwrap();
        let h = m
            .simulate_model(&StandinParams::toyoura_like().to_vec(), &[])
            .unwrap();
        let e = physical_edges(&h);
        assert!(e[0] < e[1] && e[1] < e[2] && e[2] < 100, "{e:?}");
        // II starts past half mobilisation, III at the maximum contraction, IV after the peak.
        assert!(h[e[0]][RATIO] - 1.0 >= 0.5 * (h[e[2] - 1][RATIO] - 1.0));
        assert!(h[e[1] - 1][EPS_V] >= h[e[1]][EPS_V]);
        assert!(h[e[2] - 1][RATIO] >= h[e[2]][RATIO]);
    }
}
