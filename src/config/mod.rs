//! `pipeline.yaml`: reading, `--set` overrides, validation and hashing.
//!
//! Every error names where the bad value came from: `file:line:col` for the file, or the
//! `--set` argument that supplied it, and says what was expected.

pub mod diff;
mod locate;
pub mod schema;
mod validate;

pub use schema::*;

use crate::error::{Error, Result};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// A configuration as resolved for one command: the file's values plus overrides.
#[derive(Clone, Debug)]
pub struct Resolved {
    pub config: Config,
    /// The configuration file (as given on the command line).
    pub path: PathBuf,
    /// Folder relative paths in the configuration resolve against.
    pub base_dir: PathBuf,
    /// Folder of the stage files: the run directory, or inside it the folder of one pass
    /// after the first of an iterative calibration (`iterations/N<g>/iteration_<k>`).
    pub run_dir: PathBuf,
    /// The run directory itself (after `--run-dir` and path resolution): packings, the
    /// calibration's pooled files, `run.json`.
    pub root_dir: PathBuf,
    /// The pass these stage files belong to, when it is not the first.
    pub iteration: Option<IterationScope>,
    /// The recording on the loading steps (of every test one after another in a joint
    /// calibration).
    pub recording: crate::experiment::Recording,
    /// The tests and their loading steps (`experiment` and `experiment.joint`).
    pub program: crate::experiment::LoadingProgram,
    /// This command may replace the run's files made under another configuration (a stale
    /// ensemble is drawn anew rather than refused): `--force` was given, or the run's record
    /// already names this configuration (a change forced before). Set by
    /// `stages::recorded::claim`; never for a command that only reads.
    pub replace_stale: bool,
    /// `--force` itself: what replacing a file made from other inputs than the configuration
    /// (another YADE packing imported) takes.
    pub force: bool,
    /// The file's text and the overrides, to point later errors at where a value came from.
    text: String,
    sets: Vec<String>,
    origin: Origin,
}

/// Where a configuration came from, as a run records it: the file, its hash, and every
/// override applied to it. For a configuration taken from a run's record, the record's
/// origin with this command's overrides after its own.
#[derive(Clone, Debug, PartialEq)]
pub struct Origin {
    /// The configuration file, absolute.
    pub file: PathBuf,
    /// SHA-256 (hex) of the file's bytes as read.
    pub file_sha256: String,
    /// The `--set` overrides, in the order applied.
    pub sets: Vec<String>,
    /// The folder its relative paths resolve against, absolute.
    pub base_dir: PathBuf,
}

impl Resolved {
    /// An error about configuration key `key`, located in the file or at the `--set` that gave it.
    pub fn key_error(&self, key: &str, msg: &str) -> Error {
        Error::input(locate::describe(
            &self.path, &self.text, &self.sets, key, msg,
        ))
    }

    /// The `--set` overrides this configuration was resolved with, in order (jobs handed to a
    /// scheduler are started with the same ones).
    pub fn sets(&self) -> &[String] {
        &self.sets
    }

    /// Where this configuration came from (what a run's record keeps of it).
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// SHA-256 (hex) of the sections a stage depends on, in canonical JSON.
    ///
    /// Stages hash only what shapes their output, so changing the filter's noise does not
    /// invalidate DEM states, while changing the contact law does. `run.dir` and `run.threads`
    /// never enter a hash: moving a run or changing the thread count must not change bytes.
    pub fn sections_sha256(&self, sections: &[Section]) -> String {
        let mut h = Sha256::new();
        for s in sections {
            let json = match s {
                Section::Experiment => serde_json::to_string(&self.config.experiment),
                Section::Packings => serde_json::to_string(&self.config.packings),
                Section::Dem => serde_json::to_string(&self.config.dem),
                Section::Priors => serde_json::to_string(&self.config.priors),
                Section::Filter => serde_json::to_string(&self.config.filter),
                Section::Retention => serde_json::to_string(&self.config.run.keep_state_every),
            }
            .unwrap_or_default();
            h.update(format!("{s:?}=").as_bytes());
            h.update(json.as_bytes());
            h.update(b"\n");
        }
        hex(&h.finalize())
    }

    /// The same configuration with its experiment replaced by `e` (the entry at key `key`,
    /// e.g. `diagnose.predict.<label>`) and that recording loaded; errors point at `key`.
    pub fn with_experiment(&self, key: &str, e: &Experiment) -> Result<Resolved> {
        let mut e = e.clone();
        let (recording, program) =
            load_tests(&self.base_dir, &mut e, key).map_err(|(k, m)| self.key_error(&k, &m))?;
        let mut out = self.clone();
        out.config.experiment = e;
        out.recording = recording;
        out.program = program;
        Ok(out)
    }

    /// This configuration with more `--set` overrides `extra` applied after its own, for the
    /// run directory `root` (e.g. a diagnosis's recalibration under `<run>/diagnose/`): a
    /// scheduler's jobs started from its [`Resolved::origin`] and `--run-dir root` resolve the
    /// same. What this command may replace (`replace_stale`, `force`) carries over.
    pub fn derived(&self, extra: &[String], root: &Path) -> Result<Resolved> {
        let mut config = self.config.clone();
        for set in extra {
            config = apply_set(config, set)?;
        }
        let mut sets = self.sets.clone();
        sets.extend(extra.iter().cloned());
        let mut origin = self.origin.clone();
        origin.sets.extend(extra.iter().cloned());
        let mut out = resolve(
            config,
            &self.path,
            self.text.clone(),
            &sets,
            self.base_dir.clone(),
            root.to_path_buf(),
            origin,
        )?;
        out.replace_stale = self.replace_stale;
        out.force = self.force;
        Ok(out)
    }

    /// The experiment section of test `i` of the loading program: 0 is `experiment`, then
    /// `experiment.joint`'s in label order.
    pub fn test_experiment(&self, i: usize) -> &Experiment {
        let e = &self.config.experiment;
        match i.checked_sub(1) {
            None => e,
            Some(j) => e.joint.values().nth(j).unwrap_or(e),
        }
    }

    /// The noise of test `i` of the loading program: `filter.noise` with the test's own
    /// terms in place.
    pub fn test_noise(&self, i: usize) -> Noise {
        self.config
            .filter
            .noise
            .for_test(self.test_experiment(i).noise.as_ref())
    }

    /// The key test `i`'s noise comes from: `filter.noise`, or the test's own
    /// (`experiment.noise`, `experiment.joint.<label>.noise`) when it states one.
    pub fn test_noise_key(&self, i: usize) -> String {
        match (i, &self.test_experiment(i).noise) {
            (_, None) => "filter.noise".into(),
            (0, Some(_)) => "experiment.noise".into(),
            _ => format!("experiment.joint.{}.noise", self.program.tests[i].label),
        }
    }

    /// SHA-256 of the whole resolved configuration (all sections but `run.dir`/`run.threads`).
    pub fn config_sha256(&self) -> String {
        self.sections_sha256(&Section::ALL)
    }
}

/// Load the recordings of experiment section `e` (at key `key`) and of its joint tests,
/// add each one's uncovered steps to its masks, and lay the tests out one after another.
/// Errors: (key, message).
fn load_tests(
    base_dir: &Path,
    e: &mut Experiment,
    key: &str,
) -> std::result::Result<
    (
        crate::experiment::Recording,
        crate::experiment::LoadingProgram,
    ),
    (String, String),
> {
    let load_one = |e: &mut Experiment, key: &str| {
        let recording =
            crate::experiment::load(&join_base(base_dir, &e.recording), e).map_err(|m| {
                let k = if m.contains("experiment.steps") {
                    format!("{key}.steps")
                } else {
                    format!("{key}.recording")
                };
                (k, m)
            })?;
        mask_uncovered(e, &recording);
        Ok::<_, (String, String)>(recording)
    };
    let main = load_one(e, key)?;
    if e.joint.is_empty() {
        return Ok((main, crate::experiment::LoadingProgram::of(e)));
    }
    let mut more = Vec::new();
    for (label, t) in e.joint.iter_mut() {
        more.push(load_one(t, &format!("{key}.joint.{label}"))?);
    }
    let program = crate::experiment::LoadingProgram::of(e);
    let parts: Vec<_> = program
        .tests
        .iter()
        .zip(std::iter::once(main).chain(more))
        .collect();
    Ok((crate::experiment::Recording::concatenate(&parts), program))
}

/// The steps before a recording's first point join `masked_steps`
/// (`experiment.before_first_point: mask`), so every stage's likelihood, key and figure
/// sees them masked.
fn mask_uncovered(e: &mut Experiment, recording: &crate::experiment::Recording) {
    if recording.uncovered_steps.is_empty() {
        return;
    }
    e.masked_steps.extend(&recording.uncovered_steps);
    e.masked_steps.sort_unstable();
    e.masked_steps.dedup();
}

/// A pass after the first of an iterative calibration: its number, its grain count (each
/// grain count iterates on its own) and the hash of its manifest (the proposal it draws
/// from), which enters the key of its ensemble and so of every file made from it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IterationScope {
    pub number: usize,
    pub grains: usize,
    pub manifest_sha256: String,
}

impl Resolved {
    /// The configuration of pass `number` >= 2 of the `grains`-grain calibration: its stage
    /// files in their own folder, its particle count, `manifest_sha256` in its keys.
    pub fn for_iteration(&self, number: usize, grains: usize, manifest_sha256: &str) -> Resolved {
        let mut out = self.clone();
        out.run_dir = iteration_dir(&self.root_dir, grains, number);
        out.config.packings.grains = vec![grains];
        out.config.filter.particles = self
            .config
            .filter
            .particles_per_iteration
            .unwrap_or(self.config.filter.particles);
        out.iteration = Some(IterationScope {
            number,
            grains,
            manifest_sha256: manifest_sha256.to_string(),
        });
        out
    }

    /// The pass these stage files belong to (1: the first, in the run directory itself).
    pub fn iteration_number(&self) -> usize {
        self.iteration.as_ref().map_or(1, |i| i.number)
    }
}

/// `<run>/iterations/N<g>/iteration_<k>`: the stage files of pass k >= 2.
pub fn iteration_dir(root: &Path, grains: usize, number: usize) -> PathBuf {
    root.join("iterations")
        .join(format!("N{grains}"))
        .join(format!("iteration_{number:02}"))
}

/// The configuration's sections, for stage input hashes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    Experiment,
    Packings,
    Dem,
    Priors,
    Filter,
    Retention,
}

impl Section {
    pub const ALL: [Section; 6] = [
        Section::Experiment,
        Section::Packings,
        Section::Dem,
        Section::Priors,
        Section::Filter,
        Section::Retention,
    ];

    /// The section's dotted key in the configuration.
    pub fn key(self) -> &'static str {
        match self {
            Section::Experiment => "experiment",
            Section::Packings => "packings",
            Section::Dem => "dem",
            Section::Priors => "priors",
            Section::Filter => "filter",
            Section::Retention => "run.keep_state_every",
        }
    }
}

/// `p` against `base` (kept as written when `base` is the current folder or `p` is absolute).
fn join_base(base: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() || base == Path::new(".") {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// Lower-case hex of a byte string.
pub use crate::digest::hex;

/// Read `path`, apply `--set` overrides in order, validate, and resolve the run directory.
pub fn load(path: &Path, sets: &[String], run_dir: Option<&Path>) -> Result<Resolved> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Error::input(format!(
            "{}: cannot read the configuration ({e}); pass --config FILE",
            path.display()
        ))
    })?;
    let mut config: Config =
        serde_saphyr::from_str(&text).map_err(|e| yaml_error(path, &text, &e))?;
    for set in sets {
        config = apply_set(config, set)?;
    }
    let base_dir = path
        .parent()
        .map(|p| {
            if p.as_os_str().is_empty() {
                Path::new(".")
            } else {
                p
            }
        })
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let origin = Origin {
        file: absolute(path),
        file_sha256: hex(&Sha256::digest(text.as_bytes())),
        sets: sets.to_vec(),
        base_dir: absolute(&base_dir),
    };
    let run_dir = match run_dir {
        Some(d) => d.to_path_buf(),
        None => join_base(&base_dir, &config.run.dir),
    };
    resolve(config, path, text, sets, base_dir, run_dir, origin)
}

/// A configuration a run recorded (`stages::recorded`), read back from the record at
/// `record_path` for the run directory `root`, with this command's `sets` applied after the
/// record's own. Errors name the record, or the `--set` that gave the value.
pub fn from_record(
    config: Config,
    origin: &Origin,
    record_path: &Path,
    sets: &[String],
    root: &Path,
) -> Result<Resolved> {
    let mut config = config;
    for set in sets {
        config = apply_set(config, set)?;
    }
    let mut origin = origin.clone();
    origin.sets.extend(sets.iter().cloned());
    resolve(
        config,
        record_path,
        String::new(),
        sets,
        origin.base_dir.clone(),
        root.to_path_buf(),
        origin,
    )
}

/// Validate `config` and load its recording: the part of `load` shared with `from_record`.
fn resolve(
    config: Config,
    path: &Path,
    text: String,
    sets: &[String],
    base_dir: PathBuf,
    run_dir: PathBuf,
    origin: Origin,
) -> Result<Resolved> {
    let problems = validate::check(&config);
    if let Some((key, msg)) = problems.into_iter().next() {
        return Err(Error::input(locate::describe(
            path, &text, sets, &key, &msg,
        )));
    }
    let mut config = config;
    let (recording, program) = load_tests(&base_dir, &mut config.experiment, "experiment")
        .map_err(|(key, m)| Error::input(locate::describe(path, &text, sets, &key, &m)))?;
    Ok(Resolved {
        config,
        path: path.to_path_buf(),
        base_dir,
        root_dir: run_dir.clone(),
        run_dir,
        iteration: None,
        recording,
        program,
        replace_stale: false,
        force: false,
        text,
        sets: sets.to_vec(),
        origin,
    })
}

/// `p` made absolute (symbolic links resolved where it exists), for records that must still
/// point at the same file from another working folder.
pub fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p)
        .or_else(|_| std::path::absolute(p))
        .unwrap_or_else(|_| p.to_path_buf())
}

fn yaml_error(path: &Path, text: &str, e: &serde_saphyr::Error) -> Error {
    let msg = e.without_snippet().to_string();
    // serde-saphyr writes "error: line L column C: message"; say it as file:line:col.
    let msg = msg.strip_prefix("error: ").unwrap_or(&msg).to_string();
    match e.location() {
        Some(loc) => {
            let tail = msg
                .split_once(": ")
                .filter(|(head, _)| head.starts_with("line "))
                .map(|(_, t)| t.to_string())
                .unwrap_or(msg.clone());
            let suffix = format!(" at line {}, column {}", loc.line(), loc.column());
            let tail = tail.strip_suffix(&suffix).unwrap_or(&tail);
            let said = plain_type_words(tail);
            let line = loc.line() as usize;
            match locate::yaml_culprit(text, line) {
                // The parser's own words stay: they say what it met where it stopped.
                Some(c) => Error::input(format!(
                    "{}:{}:{}: {} (line {line}: {said})",
                    path.display(),
                    c.line,
                    c.col,
                    c.what
                )),
                None => Error::input(format!(
                    "{}:{}:{}: {said}",
                    path.display(),
                    loc.line(),
                    loc.column()
                )),
            }
        }
        None => Error::input(format!("{}: {}", path.display(), msg)),
    }
}

/// serde's type words ("invalid u64") in a user's words.
fn plain_type_words(msg: &str) -> String {
    for (t, words) in [
        ("u64", "a whole number >= 0"),
        ("u32", "a whole number >= 0"),
        ("usize", "a whole number >= 0"),
        ("i64", "a whole number"),
        ("floating point", "a number"),
    ] {
        if msg == format!("invalid {t}") {
            return format!("expected {words}");
        }
    }
    if msg == "expected mapping start" {
        return "expected a section of `key: value` lines".into();
    }
    msg.to_string()
}

/// Apply one `key.path=value` override; the value is YAML (`64`, `hm`, `[500, 1000]`).
pub fn apply_set(config: Config, set: &str) -> Result<Config> {
    let bad = |what: String| Error::input(format!("--set {set}: {what}"));
    let (key, value) = set
        .split_once('=')
        .ok_or_else(|| bad("expected KEY=VALUE, e.g. --set filter.particles=64".into()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|k| k.is_empty()) {
        return Err(bad("expected a dotted key such as filter.particles".into()));
    }
    let parsed: serde_json::Value = if value.trim().is_empty() {
        serde_json::Value::Null
    } else {
        serde_saphyr::from_str(value).map_err(|e| {
            bad(format!(
                "the value is not valid YAML ({})",
                e.without_snippet()
            ))
        })?
    };
    let mut tree = serde_json::to_value(&config).map_err(|e| bad(e.to_string()))?;
    let mut node = &mut tree;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let here = parts[..i].join(".");
        let obj = node.as_object_mut().ok_or_else(|| {
            bad(format!(
                "'{here}' is a value, not a section, so it has no key '{part}'"
            ))
        })?;
        if !obj.contains_key(*part) && i + 1 == parts.len() {
            // A key the serialised defaults leave out (skip_serializing_if) is still a
            // field: set it and let the sections' deny_unknown_fields decide.
            let mut known: Vec<String> = obj.keys().cloned().collect();
            known.sort();
            obj.insert(part.to_string(), parsed);
            return serde_json::from_value(tree).map_err(|e| {
                let e = e.to_string();
                if e.contains("unknown field") {
                    let under = if here.is_empty() {
                        "the top level".to_string()
                    } else {
                        format!("'{here}'")
                    };
                    bad(format!(
                        "unknown key '{part}' under {under}; expected one of: {}",
                        known.join(", ")
                    ))
                } else {
                    bad(format!("wrong value for {key}: {e}"))
                }
            });
        }
        if !obj.contains_key(*part) {
            let mut known: Vec<&String> = obj.keys().collect();
            known.sort();
            let known: Vec<&str> = known.iter().map(|s| s.as_str()).collect();
            let under = if here.is_empty() {
                "the top level".to_string()
            } else {
                format!("'{here}'")
            };
            return Err(bad(format!(
                "unknown key '{part}' under {under}; expected one of: {}",
                known.join(", ")
            )));
        }
        node = obj
            .get_mut(*part)
            .ok_or_else(|| bad("unreachable key".into()))?;
    }
    *node = parsed;
    serde_json::from_value(tree).map_err(|e| bad(format!("wrong value for {key}: {e}")))
}
