//! The calibration report: one self-contained HTML page (inline CSS, figures as PNG data URIs,
//! no script, no external reference) that opens in a browser with no network.

pub mod base64;
mod html;

use html::{escape, fixed, num, seconds, table};

use super::data::{DiagnosisReport, ReportData, RunReport};
use super::figures::{self, NamedFigure, DEFAULT_DENSITY_STEPS};
use super::Format;

const STYLE: &str = "
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #111; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #999; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: .8em 0; }
th, td { border: 1px solid #bbb; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #eee; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: .95em; color: #333; margin-top: .3em; }
.note { color: #555; } .error { color: #a00; font-weight: bold; } .partial { color: #a60; font-weight: bold; }
nav a { margin-right: 1em; }
";

/// Renders the report. Never fails: a figure that cannot be drawn is replaced by a visible
/// note saying why, and values that are NaN print as "n/a".
pub fn render_html(data: &ReportData) -> String {
    let mut page = String::new();
    page.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    page.push_str(&format!("<title>{}</title>\n", escape(&data.title)));
    page.push_str(&format!("<style>{STYLE}</style>\n</head>\n<body>\n"));
    page.push_str(&format!("<h1>{}</h1>\n", escape(&data.title)));
    if let Some(g) = &data.generated {
        page.push_str(&format!("<p class=\"note\">{}</p>\n", escape(g)));
    }
    page.push_str(
        "<nav><a href=\"#summary\">Summary</a><a href=\"#runs\">Identified parameters</a>\
         <a href=\"#figures\">Figures</a>",
    );
    if data.diagnosis.is_some() {
        page.push_str("<a href=\"#diagnosis\">Diagnosis</a>");
    }
    page.push_str("<a href=\"#settings\">Settings</a><a href=\"#sources\">Files</a></nav>\n");

    page.push_str(&summary(data));
    page.push_str("<h2 id=\"runs\">Identified parameters, fit and cost</h2>\n");
    if data.runs.is_empty() {
        page.push_str("<p class=\"note\">No run given.</p>\n");
    }
    for run in &data.runs {
        page.push_str(&run_section(run));
    }
    page.push_str(&figures_section(data));
    if let Some(d) = &data.diagnosis {
        page.push_str(&diagnosis_section(d));
    }
    page.push_str(&settings_section(data));
    page.push_str(&sources_section(data));
    page.push_str("</body>\n</html>\n");
    page
}

fn summary(data: &ReportData) -> String {
    let mut rows = Vec::new();
    for r in &data.runs {
        let d = &r.data;
        let done = d.steps.last().map_or(0, |s| s.step);
        let progress = match r.steps_planned {
            Some(p) if done < p => {
                format!("{done} of {p} <span class=\"partial\">(partial)</span>")
            }
            Some(p) => format!("{done} of {p}"),
            None => done.to_string(),
        };
        let ess = d.steps.last().map_or("n/a".to_string(), |s| num(s.ess));
        let dem: Option<u64> = r
            .stage_costs
            .iter()
            .filter_map(|c| c.dem_steps)
            .reduce(|a, b| a + b);
        let wall: Option<f64> = r
            .stage_costs
            .iter()
            .filter_map(|c| c.wall_time_s)
            .reduce(|a, b| a + b);
        rows.push(vec![
            escape(&d.name),
            progress,
            d.n_particles.to_string(),
            ess,
            fixed(r.log_evidence, 2),
            dem.map_or("n/a".into(), |n| n.to_string()),
            wall.map_or("n/a".into(), seconds),
        ]);
    }
    let mut out = String::from("<h2 id=\"summary\">Summary</h2>\n");
    out.push_str(&table(
        &[
            "run",
            "loading steps done",
            "particles",
            "ESS at last step",
            "ln evidence ln p(y_1:t)",
            "DEM steps (all stages)",
            "wall time (all stages)",
        ],
        &rows,
    ));
    for r in &data.runs {
        let done = r.data.steps.last().map_or(0, |s| s.step);
        if let Some(p) = r.steps_planned.filter(|&p| done < p) {
            out.push_str(&format!(
                "<p class=\"partial\">{}: partial run (still running or stopped) at step {done} \
                 of {p}; its numbers and figures are those of the steps reached.</p>\n",
                escape(&r.data.name)
            ));
        }
    }
    if data.runs.len() > 1 {
        out.push_str(
            "<p class=\"note\">Evidences compare runs only when they share the recording, the \
             steps and the noise model.</p>\n",
        );
    }
    out
}

fn run_section(r: &RunReport) -> String {
    let d = &r.data;
    let mut out = format!("<h3>{}</h3>\n", escape(&d.name));
    if let Some(b) = &r.best_particle {
        out.push_str(&format!(
            "<p>Best particle: {} (weight {}).</p>\n",
            b.index,
            num(b.weight)
        ));
    }
    let rows: Vec<Vec<String>> = r
        .identified
        .iter()
        .map(|p| {
            vec![
                escape(&p.name),
                escape(&p.unit),
                num(p.best),
                format!("{} ± {}", num(p.mean), num(p.std)),
                format!("[{}, {}]", num(p.q025), num(p.q975)),
            ]
        })
        .collect();
    if rows.is_empty() {
        out.push_str("<p class=\"note\">No identified parameters given.</p>\n");
    } else {
        out.push_str(&table(
            &[
                "parameter",
                "unit",
                "best particle",
                "weighted mean ± std",
                "95 % interval",
            ],
            &rows,
        ));
    }
    if !r.fit_quality.is_empty() {
        let rows: Vec<Vec<String>> = r
            .fit_quality
            .iter()
            .map(|f| {
                vec![
                    escape(&f.observable),
                    num(f.rmse_noise_units),
                    f.n_points.to_string(),
                ]
            })
            .collect();
        out.push_str(&table(&["observable", "RMSE [noise std]", "steps"], &rows));
    }
    if !r.stage_costs.is_empty() {
        let rows: Vec<Vec<String>> = r
            .stage_costs
            .iter()
            .map(|c| {
                vec![
                    escape(&c.stage),
                    c.dem_steps.map_or("-".into(), |n| n.to_string()),
                    c.wall_time_s.map_or("-".into(), seconds),
                ]
            })
            .collect();
        out.push_str(&table(&["stage", "DEM steps", "wall time"], &rows));
    }
    out
}

fn figure_html(fig: &NamedFigure) -> String {
    match &fig.result {
        Ok(png) => format!(
            "<figure id=\"{id}\"><img alt=\"{t}\" src=\"data:image/png;base64,{b}\">\
             <figcaption>{t}</figcaption></figure>\n",
            id = escape(&fig.file_stem),
            t = escape(&fig.title),
            b = base64::encode(png)
        ),
        Err(e) => format!(
            "<p class=\"error\">{}: not drawn ({}).</p>\n",
            escape(&fig.title),
            escape(&e.to_string())
        ),
    }
}

fn figures_section(data: &ReportData) -> String {
    let mut out = String::from("<h2 id=\"figures\">Figures</h2>\n");
    if data.runs.is_empty() {
        out.push_str("<p class=\"note\">No run, no figure.</p>\n");
        return out;
    }
    let steps: &[u32] = if data.density_steps.is_empty() {
        &DEFAULT_DENSITY_STEPS
    } else {
        &data.density_steps
    };
    let runs: Vec<_> = data.runs.iter().map(|r| r.data.clone()).collect();
    for fig in figures::standard_set(&runs, steps, Format::Png) {
        out.push_str(&figure_html(&fig));
    }
    out
}

fn diagnosis_section(d: &DiagnosisReport) -> String {
    let mut out = String::from("<h2 id=\"diagnosis\">Diagnosis</h2>\n");
    out.push_str(&format!("<p><strong>{}</strong></p>\n", escape(&d.verdict)));
    if !d.findings.is_empty() {
        out.push_str("<ul>\n");
        for f in &d.findings {
            out.push_str(&format!("<li>{}</li>\n", escape(f)));
        }
        out.push_str("</ul>\n");
    }
    if !d.candidates.is_empty() {
        let rows: Vec<Vec<String>> = d
            .candidates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                vec![
                    (i + 1).to_string(),
                    escape(&c.name),
                    num(c.score),
                    num(c.log_odds),
                    escape(&c.parameters),
                ]
            })
            .collect();
        out.push_str(&table(
            &[
                "rank",
                "missing physics",
                "score",
                "log-odds",
                "added parameters",
            ],
            &rows,
        ));
    }
    if let Some(bf) = d.ln_bayes_factor {
        out.push_str(&format!(
            "<p>ln Bayes factor, extended over base model: {}</p>\n",
            fixed(bf, 2)
        ));
    }
    for (k, o) in d.overlays.iter().enumerate() {
        out.push_str(&figure_html(&NamedFigure {
            file_stem: if k == 0 {
                "diagnose_overlay".into()
            } else {
                format!("diagnose_overlay_{k}")
            },
            title: format!("Diagnosis: {}", o.title),
            result: figures::diagnose_overlay(o, Format::Png),
        }));
    }
    if !d.residual_maps.is_empty() {
        out.push_str(&figure_html(&NamedFigure {
            file_stem: "residual_maps".into(),
            title: "Residual maps: signed bias in noise units per observable and loading regime"
                .into(),
            result: figures::residual_maps(&d.residual_maps, Format::Png),
        }));
    }
    out
}

fn settings_section(data: &ReportData) -> String {
    let mut out = String::from("<h2 id=\"settings\">Settings</h2>\n");
    if data.settings.is_empty() {
        out.push_str("<p class=\"note\">No settings given.</p>\n");
        return out;
    }
    let rows: Vec<Vec<String>> = data
        .settings
        .iter()
        .map(|s| vec![escape(&s.key), escape(&s.value)])
        .collect();
    out.push_str(&table(&["setting", "value"], &rows));
    out
}

fn sources_section(data: &ReportData) -> String {
    let mut out = String::from("<h2 id=\"sources\">Files this report was made from</h2>\n");
    if data.sources.is_empty() {
        out.push_str("<p class=\"note\">No file listed.</p>\n");
        return out;
    }
    let rows: Vec<Vec<String>> = data
        .sources
        .iter()
        .map(|s| {
            vec![
                format!("<code>{}</code>", escape(&s.path)),
                escape(&s.stage),
                escape(&s.detail),
            ]
        })
        .collect();
    out.push_str(&table(&["file", "stage", "detail"], &rows));
    out
}

#[cfg(test)]
mod tests;
