//! The run's start time, recorded once in `<run_dir>/run.json` and stamped on every file of
//! the run: a per-file clock would make a resumed run differ in bytes from a straight one.

use crate::error::{Error, Result};
use std::path::Path;

/// "YYYY-MM-DDTHH:MM:SSZ" for seconds since the Unix epoch (proleptic Gregorian, UTC).
pub fn format_utc(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

/// The start time of the run in `run_dir`, created on first use.
pub fn run_started_utc(run_dir: &Path) -> Result<String> {
    let path = run_dir.join("run.json");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            Error::input(format!(
                "{}: not valid JSON ({e}); delete it to start a new run",
                path.display()
            ))
        })?;
        if let Some(s) = v.get("started_utc").and_then(|s| s.as_str()) {
            return Ok(s.to_string());
        }
        return Err(Error::input(format!(
            "{}: has no started_utc; delete it to start a new run",
            path.display()
        )));
    }
    // SOURCE_DATE_EPOCH (the reproducible-builds convention) pins the clock for byte-identical
    // reruns across run directories.
    let secs = std::env::var("SOURCE_DATE_EPOCH")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0)
        });
    let started = format_utc(secs);
    let json =
        serde_json::json!({ "started_utc": started, "demcal_version": env!("CARGO_PKG_VERSION") });
    super::write_atomically(&path, format!("{json:#}\n").as_bytes())?;
    Ok(started)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        assert_eq!(format_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(format_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(format_utc(1_797_033_600 + 3661), "2026-12-12T01:01:01Z");
    }
}
