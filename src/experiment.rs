//! The laboratory recording, read through the experiment section of pipeline.yaml and put on
//! the loading steps: axial strain t x (strain per step), observables as fractions, compression
//! positive.

use crate::config::{
    BeforeFirstPoint, ColumnRef, Experiment, StrainUnit, StressUnit, VolumetricSign,
};
use std::path::Path;

pub mod program;
pub use program::{LoadingProgram, TestSegment};

/// The recording at the loading steps 1..=steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// Axial strain of each loading step (fraction).
    pub axial_strain: Vec<f64>,
    /// sigma_a / sigma_r.
    pub stress_ratio: Vec<f64>,
    /// Volumetric strain (fraction, contraction positive).
    pub volumetric_strain: Vec<f64>,
    /// Radial strain (fraction, compression positive), given or (eps_v - eps_a)/2.
    pub radial_strain: Vec<f64>,
    /// How the rows were put on the loading steps, in words (stated in outputs).
    pub grid: String,
    /// Loading steps (1-based) before the recording's first point, left out of the
    /// likelihood (`experiment.before_first_point: mask`); the resolved configuration adds
    /// them to `experiment.masked_steps`.
    pub uncovered_steps: Vec<usize>,
    /// Whether the recording's first point lies after the first loading step (then
    /// `grid` says how the steps before it were treated).
    pub starts_late: bool,
    /// SHA-256 of the file's bytes, so stages can tell a changed recording.
    pub sha256: String,
}

/// A row of the file: line number and its fields.
struct Row {
    line: usize,
    fields: Vec<String>,
}

fn split(line: &str) -> Vec<String> {
    let sep: &[char] = if line.contains(',') {
        &[',']
    } else {
        &[' ', '\t']
    };
    line.split(sep)
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect()
}

fn is_number(s: &str) -> bool {
    s.parse::<f64>().is_ok()
}

/// Whether a line before the first data row names the columns: a comment that is not a
/// commented-out row of numbers, or a line of names only. A line mixing numbers and other
/// text is a data row (a label column, or a bad value reported with its line), never a
/// header: taken as one, it would shift every observation by one step.
fn is_header(commented: bool, fields: &[String]) -> bool {
    if commented {
        !fields.iter().all(|f| is_number(f))
    } else {
        !fields.iter().any(|f| is_number(f))
    }
}

/// Read and map the recording. Errors name the file, and the line where there is one.
pub fn load(path: &Path, e: &Experiment) -> Result<Recording, String> {
    let file = path.display().to_string();
    let bytes =
        std::fs::read(path).map_err(|err| format!("{file}: cannot read the recording: {err}"))?;
    if bytes.starts_with(&[0xFF, 0xFE]) || bytes.starts_with(&[0xFE, 0xFF]) {
        return Err(format!(
            "{file}: UTF-16 text; expected UTF-8 or ASCII (save the recording as UTF-8)"
        ));
    }
    // A UTF-8 byte-order mark (spreadsheets write one) is not part of the first field: kept,
    // it made the first data row a header and shifted every observation by one step.
    let body = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes);
    let text = String::from_utf8_lossy(body);
    let mut header: Option<Vec<String>> = None;
    let mut rows = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let t = raw.trim();
        if t.is_empty() {
            continue;
        }
        let commented = t.starts_with('#');
        let fields = split(t.trim_start_matches('#'));
        if fields.is_empty() {
            continue;
        }
        if rows.is_empty() && header.is_none() && is_header(commented, &fields) {
            header = Some(fields);
            continue;
        }
        if commented {
            continue;
        }
        rows.push(Row {
            line: n + 1,
            fields,
        });
    }
    let col_index = |c: &ColumnRef, what: &str| -> Result<usize, String> {
        match c {
            ColumnRef::Index(i) if *i >= 1 => Ok(i - 1),
            ColumnRef::Index(_) => Err(format!("experiment.columns.{what}: column numbers start at 1")),
            ColumnRef::Name(name) => header
                .as_ref()
                .and_then(|h| h.iter().position(|x| x == name))
                .ok_or_else(|| match &header {
                    Some(h) => format!("{file}: no column named {name:?} (for {what}); the header has {h:?}"),
                    None => format!("{file}: no header line, so column {name:?} (for {what}) cannot be found; use a column number"),
                }),
        }
    };
    let select = match &e.select {
        Some(s) => Some((col_index(&s.column, "select")?, s.equals.clone())),
        None => None,
    };
    let rows: Vec<&Row> = rows
        .iter()
        .filter(|r| {
            select
                .as_ref()
                .is_none_or(|(c, v)| r.fields.get(*c) == Some(v))
        })
        .collect();
    if rows.is_empty() {
        return Err(match &e.select {
            Some(s) => format!(
                "{file}: no row has {} = {:?} (experiment.select)",
                match &s.column {
                    ColumnRef::Index(i) => format!("column {i}"),
                    ColumnRef::Name(n) => format!("column {n:?}"),
                },
                s.equals
            ),
            None => format!("{file}: no data rows"),
        });
    }
    let number = |r: &Row, c: usize, what: &str| -> Result<f64, String> {
        let s = r.fields.get(c).ok_or_else(|| {
            format!(
                "{file}:{}: no column {} (for {what}); the row has {}",
                r.line,
                c + 1,
                r.fields.len()
            )
        })?;
        s.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                format!(
                    "{file}:{}: column {} (for {what}): expected a finite number, got {s:?}",
                    r.line,
                    c + 1
                )
            })
    };
    let column = |c: &Option<ColumnRef>, what: &str| -> Result<Option<Vec<f64>>, String> {
        match c {
            None => Ok(None),
            Some(c) => {
                let i = col_index(c, what)?;
                rows.iter()
                    .map(|r| number(r, i, what))
                    .collect::<Result<Vec<_>, _>>()
                    .map(Some)
            }
        }
    };
    let strain = match e.strain_unit {
        StrainUnit::Percent => 0.01,
        StrainUnit::Fraction => 1.0,
    };
    let cols = &e.columns;
    let eps_v = column(&cols.volumetric_strain, "volumetric_strain")?
        .ok_or_else(|| "experiment.columns.volumetric_strain: required".to_string())?;
    let sign = match e.volumetric_sign {
        VolumetricSign::ContractionPositive => 1.0,
        VolumetricSign::DilationPositive => -1.0,
    };
    let eps_v: Vec<f64> = eps_v.iter().map(|v| sign * strain * v).collect();
    let ratio = match (
        column(&cols.stress_ratio, "stress_ratio")?,
        column(&cols.deviator_stress, "deviator_stress")?,
    ) {
        (Some(r), _) => r,
        (None, Some(q)) => {
            let unit = match e.stress_unit {
                StressUnit::Pa => 1.0,
                StressUnit::Kpa => 1e3,
                StressUnit::Mpa => 1e6,
            };
            q.iter()
                .map(|q| 1.0 + q * unit / e.confining_stress_pa)
                .collect()
        }
        (None, None) => {
            return Err("experiment.columns: expected stress_ratio or deviator_stress".into())
        }
    };
    let axial = column(&cols.axial_strain, "axial_strain")?
        .map(|a| a.iter().map(|x| x * strain).collect::<Vec<_>>());
    let radial = column(&cols.radial_strain, "radial_strain")?
        .map(|a| a.iter().map(|x| x * strain).collect::<Vec<_>>());
    let steps = e.steps;
    let targets: Vec<f64> = (1..=steps)
        .map(|t| t as f64 * e.axial_strain_per_step)
        .collect();
    let mut uncovered_steps = Vec::new();
    let mut starts_late = false;
    let (axial_strain, stress_ratio, volumetric_strain, radial_given, grid) = match &axial {
        None => {
            if rows.len() < steps {
                return Err(format!(
                    "{file}: has {} data rows but experiment.steps = {steps}; lower experiment.steps or give an axial_strain column",
                    rows.len()
                ));
            }
            let take = |v: &[f64]| v[..steps].to_vec();
            (
                targets.clone(),
                take(&ratio),
                take(&eps_v),
                radial.as_ref().map(|r| take(r)),
                format!(
                    "row t is loading step t at axial strain t x {}",
                    e.axial_strain_per_step
                ),
            )
        }
        Some(a) => {
            // The loading variable must not decrease: rows below the largest strain before
            // them are refused, naming the line, or left out (experiment.axial_strain_decreases).
            let shown = |i: usize| format!("{} %", 100.0 * a[i]);
            let mut keep = Vec::with_capacity(a.len());
            let mut top = 0;
            for i in 0..a.len() {
                if i > 0 && a[i] < a[top] {
                    if e.axial_strain_decreases.is_refuse() {
                        return Err(format!(
                            "{file}:{}: axial strain {} below the {} of line {}: the axial strain is the loading variable and must not decrease; correct the recording, or set experiment.axial_strain_decreases: drop to leave out such rows",
                            rows[i].line,
                            shown(i),
                            shown(top),
                            rows[top].line
                        ));
                    }
                    continue;
                }
                top = i;
                keep.push(i);
            }
            let dropped = a.len() - keep.len();
            let pick = |v: &[f64]| keep.iter().map(|&i| v[i]).collect::<Vec<_>>();
            let (a, ratio, eps_v, radial) = (
                pick(a),
                pick(&ratio),
                pick(&eps_v),
                radial.as_deref().map(pick),
            );
            let dropped = if dropped == 0 {
                String::new()
            } else {
                format!("; {dropped} row(s) whose axial strain fell below an earlier row's left out (experiment.axial_strain_decreases: drop)")
            };
            let last = *a.last().unwrap_or(&0.0);
            let need = *targets.last().unwrap_or(&0.0);
            if need > last * (1.0 + 1e-9) {
                return Err(format!(
                    "{file}: the recording reaches axial strain {:.4} %, but {steps} steps of {} need {:.4} %; lower experiment.steps",
                    100.0 * last,
                    e.axial_strain_per_step,
                    100.0 * need
                ));
            }
            // A curve starting after the first loading step (digitised curves do).
            let (mut a, mut ratio, mut eps_v, mut radial) = (a, ratio, eps_v, radial);
            let mut start = dropped;
            if a[0] > targets[0] {
                starts_late = true;
                let first = 100.0 * a[0];
                match e.before_first_point {
                    BeforeFirstPoint::Mask => {
                        uncovered_steps = (1..=steps).filter(|t| targets[t - 1] < a[0]).collect();
                        if (1..=steps)
                            .all(|t| uncovered_steps.contains(&t) || e.masked_steps.contains(&t))
                        {
                            return Err(format!(
                                "{file}: the recording starts at axial strain {first:.4} %, after every loading step not masked; raise experiment.steps or experiment.axial_strain_per_step, or set experiment.before_first_point: anchor"
                            ));
                        }
                        start = format!(
                            "; steps 1-{} lie before its first point ({first:.4} %) and are masked (experiment.before_first_point: mask)",
                            uncovered_steps.len()
                        );
                    }
                    BeforeFirstPoint::Anchor => {
                        a.insert(0, 0.0);
                        ratio.insert(0, 1.0);
                        eps_v.insert(0, 0.0);
                        if let Some(r) = radial.as_mut() {
                            r.insert(0, 0.0);
                        }
                        start = format!(
                            "; anchored at the isotropic state (0 %, stress ratio 1) before its first point ({first:.4} %) (experiment.before_first_point: anchor)"
                        );
                    }
                }
            }
            let a = &a;
            let interp = |v: &[f64]| {
                targets
                    .iter()
                    .map(|&x| interpolate(a, v, x))
                    .collect::<Vec<_>>()
            };
            (
                targets.clone(),
                interp(&ratio),
                interp(&eps_v),
                radial.as_ref().map(|r| interp(r)),
                format!(
                    "linearly interpolated from {} recorded points onto {steps} steps{start}",
                    keep.len()
                ),
            )
        }
    };
    let radial_strain = radial_given.unwrap_or_else(|| {
        axial_strain
            .iter()
            .zip(&volumetric_strain)
            .map(|(a, v)| 0.5 * (v - a))
            .collect()
    });
    Ok(Recording {
        axial_strain,
        stress_ratio,
        volumetric_strain,
        radial_strain,
        grid,
        uncovered_steps,
        starts_late,
        sha256: crate::digest::sha256_hex(&bytes),
    })
}

/// Linear interpolation of (xs, ys) at x, xs non-decreasing and covering x.
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let k = xs.partition_point(|&v| v < x);
    if k == 0 {
        return ys[0];
    }
    if k >= xs.len() {
        return ys[ys.len() - 1];
    }
    let (x0, x1) = (xs[k - 1], xs[k]);
    if x1 == x0 {
        return ys[k];
    }
    ys[k - 1] + (ys[k] - ys[k - 1]) * (x - x0) / (x1 - x0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Columns, Experiment, RowSelect};

    fn data(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("data")
            .join(name)
    }

    #[test]
    fn toyoura_obs100_on_the_step_grid() {
        let r = load(
            &data("toyoura_dtc_0.2MPa_obs100_HM.dat"),
            &Experiment::default(),
        )
        .unwrap();
        assert_eq!(r.stress_ratio.len(), 100);
        assert!((r.stress_ratio[0] - 1.30559).abs() < 1e-12);
        assert!((r.volumetric_strain[0] - 1.78023e-4).abs() < 1e-15);
        assert!((r.radial_strain[0] + 6.10237e-4).abs() < 1e-15);
        assert!((r.axial_strain[99] - 0.085).abs() < 1e-12);
    }

    /// The digitised Toyoura curve's columns, `steps` steps of 0.1 %.
    fn digitised(steps: usize) -> Experiment {
        Experiment {
            recording: String::new(),
            columns: Columns {
                axial_strain: Some(ColumnRef::Name("e_z".into())),
                stress_ratio: Some(ColumnRef::Name("s33_over_s11".into())),
                volumetric_strain: Some(ColumnRef::Name("e_v".into())),
                radial_strain: Some(ColumnRef::Name("e_x".into())),
                deviator_stress: None,
            },
            steps,
            axial_strain_per_step: 0.001,
            masked_steps: vec![],
            ..Experiment::default()
        }
    }

    #[test]
    fn digitised_curve_interpolated_with_named_columns() {
        let e = digitised(50);
        let r = load(&data("toyoura_dtc_0.2MPa_digitised.data"), &e).unwrap();
        assert_eq!(r.stress_ratio.len(), 50);
        assert!(r.grid.contains("interpolated") && !r.starts_late);
        // Between the origin (0, ratio 1) and (0.367 %, 2.08): at 0.1 % the ratio is on the chord.
        let want = 1.0 + (2.08 - 1.0) * 0.1 / 0.366972477;
        assert!(
            (r.stress_ratio[0] - want).abs() < 1e-9,
            "{}",
            r.stress_ratio[0]
        );
        // Too many steps for the curve's length is an error naming the reach.
        let e2 = Experiment { steps: 500, ..e };
        let err = load(&data("toyoura_dtc_0.2MPa_digitised.data"), &e2).unwrap_err();
        assert!(err.contains("lower experiment.steps"), "{err}");
    }

    #[test]
    fn a_curve_starting_after_zero_strain_is_masked_or_anchored_as_told() {
        // The digitised curve without its first two points starts at 0.4587 % axial strain.
        let name = "toyoura_dtc_0.2MPa_digitised.data";
        let dir = edited_copy(name, |b| {
            let t = String::from_utf8(b).unwrap();
            let lines: Vec<&str> = t.lines().collect();
            let kept: Vec<&str> = [&lines[..1], &lines[3..]].concat();
            kept.join("\n").into_bytes()
        });
        let e = digitised(20);
        let p = dir.path().join(name);
        // Mask (the default): steps at 0.1-0.4 % lie before the first point.
        let r = load(&p, &e).unwrap();
        assert_eq!(r.uncovered_steps, vec![1, 2, 3, 4]);
        assert!(r.starts_late);
        assert!(
            r.grid.contains("steps 1-4") && r.grid.contains("masked"),
            "{}",
            r.grid
        );
        assert!((r.stress_ratio[4] - (2.32 + 0.2 * 0.041284404 / 0.091743120)).abs() < 1e-6);
        // Anchor: step 1 is on the chord from the isotropic state to the first point.
        let anchored = Experiment {
            before_first_point: BeforeFirstPoint::Anchor,
            ..e.clone()
        };
        let r = load(&p, &anchored).unwrap();
        assert!(r.uncovered_steps.is_empty() && r.starts_late);
        assert!(r.grid.contains("anchored"), "{}", r.grid);
        let want = 1.0 + (2.32 - 1.0) * 0.1 / 0.458715596;
        assert!(
            (r.stress_ratio[0] - want).abs() < 1e-9,
            "{}",
            r.stress_ratio[0]
        );
        assert!((r.volumetric_strain[0] - 0.0016 * 0.1 / 0.458715596).abs() < 1e-12);
        // A curve beginning after every step is an error naming the keys to change.
        let late = Experiment { steps: 4, ..e };
        let err = load(&p, &late).unwrap_err();
        assert!(err.contains("after every loading step"), "{err}");
    }

    /// Test `test_id` of the Dobrany file (named columns, deviator in kPa), `steps` of 0.2 %.
    fn dobrany(test_id: &str, confining_stress_pa: f64, steps: usize) -> Experiment {
        Experiment {
            recording: String::new(),
            columns: Columns {
                axial_strain: Some(ColumnRef::Name("axial_strain_pct".into())),
                deviator_stress: Some(ColumnRef::Name("q_kPa".into())),
                volumetric_strain: Some(ColumnRef::Name("vol_strain_pct_dilation_negative".into())),
                stress_ratio: None,
                radial_strain: None,
            },
            select: Some(RowSelect {
                column: ColumnRef::Name("test_id".into()),
                equals: test_id.into(),
            }),
            confining_stress_pa,
            stress_unit: StressUnit::Kpa,
            steps,
            axial_strain_per_step: 0.002,
            masked_steps: vec![],
            ..Experiment::default()
        }
    }

    #[test]
    fn dobrany_deviator_with_row_selection() {
        let e = dobrany("CID-REC-2", 1e5, 100);
        let r = load(&data("dobrany_sand_CID_drained_triaxial.csv"), &e).unwrap();
        let peak = r.stress_ratio.iter().cloned().fold(0.0, f64::max);
        // Peak q = 468.9 kPa at 100 kPa: ratio 5.69 (SOURCES.md).
        assert!((peak - 5.689).abs() < 0.05, "peak {peak}");
        // Dilation negative in the file = contraction positive: kept as is, in fractions.
        assert!(r.volumetric_strain[99] < 0.0);
    }

    /// The 200 kPa Dobrany test's axial strain steps back once (0.1408 % then 0.1395 %, a
    /// logger's jitter): refused by default, naming that line and the one before it; with
    /// `drop` the recording is the one without that line.
    #[test]
    fn an_axial_strain_that_steps_back_is_refused_by_line_or_its_row_dropped() {
        let csv = "dobrany_sand_CID_drained_triaxial.csv";
        let text = std::fs::read_to_string(data(csv)).unwrap();
        let line = 1 + text
            .lines()
            .position(|l| l.contains(",0.13947368421052631,"))
            .unwrap();
        let e = dobrany("CID-REC-3", 2e5, 40);
        let err = load(&data(csv), &e).unwrap_err();
        assert!(
            err.contains(&format!("{csv}:{line}: axial strain"))
                && err.contains(&format!("of line {}", line - 1))
                && err.contains("experiment.axial_strain_decreases: drop"),
            "{err}"
        );
        let dropped = Experiment {
            axial_strain_decreases: crate::config::AxialStrainDecreases::Drop,
            ..e.clone()
        };
        let r = load(&data(csv), &dropped).unwrap();
        assert!(r.grid.contains("1 row(s)"), "{}", r.grid);
        let dir = edited_copy(csv, |b| {
            let t = String::from_utf8(b).unwrap();
            let kept: Vec<&str> = t
                .lines()
                .enumerate()
                .filter(|(k, _)| k + 1 != line)
                .map(|(_, l)| l)
                .collect();
            (kept.join("\n") + "\n").into_bytes()
        });
        let without = load(&dir.path().join(csv), &dropped).unwrap();
        assert_eq!(
            (&r.stress_ratio, &r.volumetric_strain, &r.radial_strain),
            (
                &without.stress_ratio,
                &without.volumetric_strain,
                &without.radial_strain
            )
        );
    }

    /// `name` from data/ copied into a temporary folder with `edit` applied to its bytes.
    fn edited_copy(name: &str, edit: impl Fn(Vec<u8>) -> Vec<u8>) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        let bytes = std::fs::read(data(name)).unwrap();
        std::fs::write(dir.path().join(name), edit(bytes)).unwrap();
        dir
    }

    /// Everything but the file's hash (the bytes differ) is the same.
    fn same_observations(a: &Recording, b: &Recording) {
        let unhashed = |r: &Recording| Recording {
            sha256: String::new(),
            ..r.clone()
        };
        assert_eq!(unhashed(a), unhashed(b));
    }

    #[test]
    fn a_utf8_byte_order_mark_changes_no_observation() {
        let bom = |b: Vec<u8>| [b"\xEF\xBB\xBF".to_vec(), b].concat();
        let name = "toyoura_dtc_0.2MPa_obs100_HM.dat";
        let e = Experiment::default();
        let plain = load(&data(name), &e).unwrap();
        let dir = edited_copy(name, bom);
        let marked = load(&dir.path().join(name), &e).unwrap();
        same_observations(&plain, &marked);
        // And a header line after the mark still names its columns.
        let csv = "dobrany_sand_CID_drained_triaxial.csv";
        let e = dobrany("CID-REC-1", 5e4, 20);
        let plain = load(&data(csv), &e).unwrap();
        let dir = edited_copy(csv, bom);
        same_observations(&plain, &load(&dir.path().join(csv), &e).unwrap());
        // UTF-16 is refused, not read as noise.
        let dir = edited_copy(name, |b| [vec![0xFF, 0xFE], b].concat());
        let err = load(&dir.path().join(name), &Experiment::default()).unwrap_err();
        assert!(err.contains("UTF-16"), "{err}");
    }

    #[test]
    fn a_first_row_with_a_bad_value_is_reported_not_taken_for_a_header() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.dat");
        let e = Experiment {
            steps: 2,
            masked_steps: vec![],
            ..Experiment::default()
        };
        std::fs::write(&p, "1 2.5x 3\n1 2 3\n1 2 3\n").unwrap();
        let err = load(&p, &e).unwrap_err();
        assert!(err.contains("r.dat:1: column 2"), "{err}");
        // A commented-out row of numbers is skipped, not taken for the column names.
        std::fs::write(&p, "# 9 9 9\n1 2 3\n4 5 6\n").unwrap();
        let r = load(&p, &e).unwrap();
        assert_eq!(r.stress_ratio, vec![2.0, 5.0]);
    }

    #[test]
    fn bad_values_name_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.dat");
        std::fs::write(&p, "1 2 3\n1 nan 3\n").unwrap();
        let e = Experiment {
            steps: 2,
            masked_steps: vec![],
            ..Experiment::default()
        };
        let err = load(&p, &e).unwrap_err();
        assert!(err.contains("r.dat:2: column 2"), "{err}");
        std::fs::write(&p, "1 2\n").unwrap();
        let err = load(
            &p,
            &Experiment {
                steps: 1,
                masked_steps: vec![],
                ..Experiment::default()
            },
        )
        .unwrap_err();
        assert!(err.contains("r.dat:1: no column 3"), "{err}");
    }
}
