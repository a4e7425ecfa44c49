//! What differs between two configurations, key by key: the words of the messages that refuse
//! a configuration other than the one a run was made under (`stages::recorded`).

use super::{Config, Section};
use serde_json::Value;
use std::fmt;

/// One key whose value differs, with both values as a message shows them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Difference {
    /// Dotted key, e.g. `filter.particles`.
    pub key: String,
    pub recorded: String,
    pub given: String,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: recorded {}, given {}",
            self.key, self.recorded, self.given
        )
    }
}

/// The keys of the sections every stage file depends on (`Section::ALL`: what
/// `config_sha256` hashes) whose values differ. Empty: the files made under `recorded` are
/// the files of `given`.
pub fn in_files(recorded: &Config, given: &Config) -> Vec<Difference> {
    let mut out = Vec::new();
    for s in Section::ALL {
        walk(s.key(), &section(recorded, s), &section(given, s), &mut out);
    }
    out
}

/// Every key that differs but `run.dir` and `run.threads`, which say where and how fast a run
/// goes and never change a byte of it.
pub fn in_any_but_placement(recorded: &Config, given: &Config) -> Vec<Difference> {
    let mut out = Vec::new();
    walk("", &placed(recorded), &placed(given), &mut out);
    out
}

/// The keys the DEM trajectories depend on (the ensemble's, the compaction's and the loading
/// steps' input keys in `stages::layout`), whose values differ: what `diagnose` reads of a
/// calibration, which it may weigh against another recording, mask or noise.
pub fn in_trajectories(recorded: &Config, given: &Config) -> Vec<Difference> {
    const KEYS: [&str; 9] = [
        "experiment.confining_stress_pa",
        "experiment.axial_strain_per_step",
        "packings",
        "dem",
        "priors",
        "filter.particles",
        "filter.sampler",
        "filter.seed",
        "filter.pruning",
    ];
    let mut out = Vec::new();
    walk("", &placed(recorded), &placed(given), &mut out);
    out.retain(|d| {
        KEYS.iter()
            .any(|k| d.key == *k || d.key.starts_with(&format!("{k}.")))
    });
    out
}

fn section(c: &Config, s: Section) -> Value {
    let v = match s {
        Section::Experiment => serde_json::to_value(&c.experiment),
        Section::Packings => serde_json::to_value(&c.packings),
        Section::Dem => serde_json::to_value(&c.dem),
        Section::Priors => serde_json::to_value(&c.priors),
        Section::Filter => serde_json::to_value(&c.filter),
        Section::Retention => serde_json::to_value(c.run.keep_state_every),
    };
    v.unwrap_or(Value::Null)
}

fn placed(c: &Config) -> Value {
    let mut v = serde_json::to_value(c).unwrap_or(Value::Null);
    if let Some(run) = v.get_mut("run").and_then(Value::as_object_mut) {
        run.remove("dir");
        run.remove("threads");
    }
    v
}

/// Push every leaf (or list, compared whole) under `key` that differs.
fn walk(key: &str, a: &Value, b: &Value, out: &mut Vec<Difference>) {
    if let (Value::Object(x), Value::Object(y)) = (a, b) {
        let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
        keys.sort();
        keys.dedup();
        for k in keys {
            let sub = if key.is_empty() {
                k.clone()
            } else {
                format!("{key}.{k}")
            };
            let none = Value::Null;
            walk(
                &sub,
                x.get(k).unwrap_or(&none),
                y.get(k).unwrap_or(&none),
                out,
            );
        }
    } else if a != b {
        out.push(Difference {
            key: key.to_string(),
            recorded: shown(a),
            given: shown(b),
        });
    }
}

/// A value as the configuration file would write it: text bare, nothing as `none`.
fn shown(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Null => "none".into(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_each_key_with_both_values() {
        let a = Config::default();
        let mut b = a.clone();
        b.filter.particles = 8;
        b.dem.contact_law = crate::config::ContactLawChoice::Cl;
        b.packings.grains = vec![200, 500];
        b.run.threads = 3;
        b.run.dir = "elsewhere".into();
        let d: Vec<String> = in_files(&a, &b).iter().map(|d| d.to_string()).collect();
        assert_eq!(
            d,
            [
                "packings.grains: recorded [1000], given [200,500]",
                "dem.contact_law: recorded hm, given cl",
                "filter.particles: recorded 64, given 8",
            ]
        );
        // Where and how fast a run goes is no difference at all.
        let mut c = a.clone();
        c.run.threads = 3;
        c.run.dir = "elsewhere".into();
        assert!(in_any_but_placement(&a, &c).is_empty());
        c.run.executor = crate::config::Executor::Slurm;
        assert_eq!(in_any_but_placement(&a, &c).len(), 1);
        assert!(in_files(&a, &c).is_empty());
        // Another recording is another calibration, but the same DEM trajectories.
        c.experiment.recording = "twin.dat".into();
        assert_eq!(in_files(&a, &c).len(), 1);
        assert!(in_trajectories(&a, &c).is_empty());
        c.filter.seed = 2;
        let d = in_trajectories(&a, &c);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].to_string(), "filter.seed: recorded 1, given 2");
    }
}
