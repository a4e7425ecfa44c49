//! The HDF5 stage files: one versioned schema (documented in `stages/README.md`), atomic
//! writes, and readers that refuse a stale, foreign or damaged file with a clear message.
//!
//! Every file's root carries `demcal_version`, `schema_version`, `stage`, `config_sha256` (the
//! whole resolved configuration), `inputs_sha256` (the sections and upstream files this stage
//! depends on: the key readers check) and `created_utc`. Every dataset carries `units` and
//! `description`. HDF5 serialises its calls internally; stages that run in parallel hand their
//! results to one writer.

mod atomic;
pub mod lock;
pub mod packing_file;
mod time;

#[doc(hidden)]
pub use atomic::crash_hook;
pub use atomic::write_atomically;
pub use lock::{Access, RunLock};
pub use time::run_started_utc;

use crate::error::{Error, Result};
use hdf5::types::VarLenUnicode;
use std::path::{Path, PathBuf};

/// Version of the file layout; bumped whenever a reader of the old layout would misread.
pub const SCHEMA_VERSION: u32 = 1;

/// What every stage file says about itself.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// The stage that wrote the file (`prepare`, `compact`, `sample`, `shear`, `filter`...).
    pub stage: String,
    /// Hash of the whole resolved configuration.
    pub config_sha256: String,
    /// Hash of what this stage's output depends on (configuration sections, upstream files).
    pub inputs_sha256: String,
    /// UTC time the run was started (the same for every file of a run, so resumes are
    /// byte-identical).
    pub created_utc: String,
}

fn h5err(path: &Path, what: &str, e: hdf5::Error) -> Error {
    Error::failed(format!("{}: {what}: {e}", path.display()))
}

fn vstr(path: &Path, s: &str) -> Result<VarLenUnicode> {
    s.parse::<VarLenUnicode>()
        .map_err(|e| Error::failed(format!("{}: cannot store text {s:?}: {e}", path.display())))
}

/// A group of an HDF5 file being written: typed helpers that always attach units.
pub struct Node<'a> {
    group: hdf5::Group,
    path: &'a Path,
}

impl<'a> Node<'a> {
    /// A text attribute on this group.
    pub fn str_attr(&self, name: &str, value: &str) -> Result<()> {
        let v = vstr(self.path, value)?;
        self.group
            .new_attr::<VarLenUnicode>()
            .create(name)
            .and_then(|a| a.write_scalar(&v))
            .map_err(|e| h5err(self.path, &format!("writing attribute {name}"), e))
    }

    /// A numeric attribute on this group.
    pub fn f64_attr(&self, name: &str, value: f64) -> Result<()> {
        self.group
            .new_attr::<f64>()
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(|e| h5err(self.path, &format!("writing attribute {name}"), e))
    }

    /// An integer attribute on this group.
    pub fn u64_attr(&self, name: &str, value: u64) -> Result<()> {
        self.group
            .new_attr::<u64>()
            .create(name)
            .and_then(|a| a.write_scalar(&value))
            .map_err(|e| h5err(self.path, &format!("writing attribute {name}"), e))
    }

    fn annotate(
        &self,
        ds: &hdf5::Dataset,
        name: &str,
        units: &str,
        description: &str,
    ) -> Result<()> {
        for (k, v) in [("units", units), ("description", description)] {
            let v = vstr(self.path, v)?;
            ds.new_attr::<VarLenUnicode>()
                .create(k)
                .and_then(|a| a.write_scalar(&v))
                .map_err(|e| h5err(self.path, &format!("annotating {name}"), e))?;
        }
        Ok(())
    }

    fn array<T: hdf5::H5Type + Clone>(
        &self,
        name: &str,
        shape: &[usize],
        data: &[T],
        units: &str,
        description: &str,
    ) -> Result<()> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::failed(format!(
                "{}: dataset {name}: shape {shape:?} holds {n} values, got {}",
                self.path.display(),
                data.len()
            )));
        }
        let arr = ndarray::ArrayView::from_shape(ndarray::IxDyn(shape), data)
            .map_err(|e| Error::failed(format!("{}: dataset {name}: {e}", self.path.display())))?;
        let builder = self.group.new_dataset_builder();
        // Compression pays only for bulk arrays; shuffle must come before deflate. Level 1: the
        // states are rewritten every loading step, so speed matters more than the last bytes.
        let ds = if n >= 1024 {
            builder.shuffle().deflate(1).with_data(&arr).create(name)
        } else {
            builder.with_data(&arr).create(name)
        }
        .map_err(|e| h5err(self.path, &format!("writing dataset {name}"), e))?;
        self.annotate(&ds, name, units, description)
    }

    /// A float dataset of the given shape (row-major data).
    pub fn f64_array(
        &self,
        name: &str,
        shape: &[usize],
        data: &[f64],
        units: &str,
        description: &str,
    ) -> Result<()> {
        self.array(name, shape, data, units, description)
    }

    /// An integer dataset of the given shape (row-major data).
    pub fn i64_array(
        &self,
        name: &str,
        shape: &[usize],
        data: &[i64],
        units: &str,
        description: &str,
    ) -> Result<()> {
        self.array(name, shape, data, units, description)
    }

    /// A list of strings (one per row), e.g. parameter names or failure reasons.
    pub fn str_list(&self, name: &str, values: &[String], description: &str) -> Result<()> {
        let v: Vec<VarLenUnicode> = values
            .iter()
            .map(|s| vstr(self.path, s))
            .collect::<Result<_>>()?;
        self.array(name, &[v.len()], &v, "", description)
    }

    /// A subgroup, created without time stamps so files stay byte-reproducible.
    pub fn group(&self, name: &str) -> Result<Node<'a>> {
        let g = self
            .group
            .create_group_builder()
            .obj_track_times(false)
            .create(name)
            .map_err(|e| h5err(self.path, &format!("creating group {name}"), e))?;
        Ok(Node {
            group: g,
            path: self.path,
        })
    }
}

/// A stage file being written to a temporary name; `commit` renames it into place.
pub struct Writer {
    file: Option<hdf5::File>,
    /// The root group opened as a group: a clone of the file's own handle (what
    /// `File::as_group` gives) would keep the file open past `commit`'s close.
    root: hdf5::Group,
    tmp: PathBuf,
    dest: PathBuf,
}

impl Writer {
    /// Start writing `dest` (through `dest.tmp.<pid>.<host>` in the same folder) with the header.
    pub fn create(dest: &Path, header: &Header) -> Result<Writer> {
        let dir = dest.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| {
            Error::failed(format!("{}: cannot create the folder: {e}", dir.display()))
        })?;
        let tmp = atomic::temp_name(dest);
        // Strong close: when `commit` closes the file's last handle, every group and dataset
        // still open in it (a caller's `Node` outlives the commit) is closed and written out
        // first. The default (weak) close keeps the file open, half written, until they are
        // dropped: after the rename.
        let file = hdf5::File::with_options()
            .with_fapl(|p| p.fclose_degree(hdf5::file::FileCloseDegree::Strong))
            .with_fcpl(|p| p.obj_track_times(false))
            .create(&tmp)
            .map_err(|e| h5err(&tmp, "creating", e))?;
        let root = file
            .group("/")
            .map_err(|e| h5err(&tmp, "opening the root group", e))?;
        let w = Writer {
            file: Some(file),
            root,
            tmp,
            dest: dest.to_path_buf(),
        };
        let root = w.root();
        root.str_attr("demcal_version", env!("CARGO_PKG_VERSION"))?;
        root.u64_attr("schema_version", SCHEMA_VERSION as u64)?;
        root.str_attr("stage", &header.stage)?;
        root.str_attr("config_sha256", &header.config_sha256)?;
        root.str_attr("inputs_sha256", &header.inputs_sha256)?;
        root.str_attr("created_utc", &header.created_utc)?;
        Ok(w)
    }

    /// The file's root group.
    pub fn root(&self) -> Node<'_> {
        Node {
            group: self.root.clone(),
            path: &self.dest,
        }
    }

    /// [`Writer::commit`], but a file already at the final name with the same bytes is kept
    /// as it is (its modification time too), and the new one dropped: for a file recomputed
    /// from other stage files on every resume, which must not look rewritten.
    pub fn commit_unless_unchanged(mut self) -> Result<PathBuf> {
        if let Some(f) = self.file.take() {
            close_fully(&self.tmp, f)?;
        }
        if let (Ok(old), Ok(new)) = (std::fs::read(&self.dest), std::fs::read(&self.tmp)) {
            if old == new {
                std::fs::remove_file(&self.tmp).map_err(|e| {
                    Error::failed(format!("{}: cannot remove: {e}", self.tmp.display()))
                })?;
                return Ok(self.dest.clone());
            }
        }
        self.commit()
    }

    /// Close, flush to disk and rename into place: readers see the old file or the new one,
    /// and the new one only once it is complete.
    pub fn commit(mut self) -> Result<PathBuf> {
        if let Some(f) = self.file.take() {
            close_fully(&self.tmp, f)?;
        }
        // Read back under the temporary name: a file that does not open whole never gets the
        // final name, where a resume or a second process would take it for a finished stage.
        Reader::open_any(&self.tmp).map_err(|e| {
            Error::failed(format!(
                "{}: the file just written does not read back ({e}); nothing was renamed into place",
                self.dest.display()
            ))
        })?;
        atomic::publish(&self.tmp, &self.dest)?;
        Ok(self.dest.clone())
    }
}

/// Close `f` for good: the last handle of the file, closed strongly (every object inside
/// closed and written out, the file descriptor released).
fn close_fully(tmp: &Path, f: hdf5::File) -> Result<()> {
    // Another `File` of the same file (e.g. from `Group::file`) would keep it open.
    let handles = f.refcount();
    if handles != 1 {
        return Err(Error::failed(format!(
            "{}: internal: {handles} handles of the file are open at commit; it would stay open",
            tmp.display()
        )));
    }
    f.close().map_err(|e| h5err(tmp, "closing", e))
}

impl Drop for Writer {
    fn drop(&mut self) {
        // An abandoned write leaves no temporary file behind.
        if let Some(f) = self.file.take() {
            drop(f);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// A stage file opened for reading, its header checked.
pub struct Reader {
    file: hdf5::File,
    pub path: PathBuf,
    pub header: Header,
    pub demcal_version: String,
}

/// What a reader expects of a file, to refuse a stale one with the stage to rerun.
pub struct Expect<'a> {
    pub stage: &'a str,
    /// `None`: any configuration (e.g. `inspect`).
    pub inputs_sha256: Option<&'a str>,
    /// The command that writes this file afresh.
    pub rerun: &'a str,
    /// The loading step of a step file (its root `step` attribute), to name a file copied
    /// from another step as such rather than as one of another configuration.
    pub step: Option<usize>,
}

impl Reader {
    /// Open any demcal file (for `inspect`): checks it is ours and of a known schema.
    pub fn open_any(path: &Path) -> Result<Reader> {
        let bad = |what: String| Error::input(format!("{}: {what}", path.display()));
        if !path.exists() {
            return Err(bad("no such file".into()));
        }
        if path.is_dir() {
            return Err(bad("is a directory, not a demcal file".into()));
        }
        let file = hdf5::File::open(path).map_err(|e| bad(unreadable(path, &e)))?;
        let root = file
            .as_group()
            .map_err(|e| h5err(path, "opening the root group", e))?;
        let get = |name: &str| -> Option<String> {
            root.attr(name)
                .ok()?
                .read_scalar::<VarLenUnicode>()
                .ok()
                .map(|s| s.as_str().to_string())
        };
        let demcal_version = get("demcal_version").ok_or_else(|| {
            bad("an HDF5 file, but not one written by demcal (no demcal_version attribute)".into())
        })?;
        let schema = root
            .attr("schema_version")
            .and_then(|a| a.read_scalar::<u64>())
            .map_err(|_| bad("a demcal file without a schema_version attribute".into()))?;
        if schema != SCHEMA_VERSION as u64 {
            return Err(bad(format!(
                "written with schema version {schema} by demcal {demcal_version}; this demcal reads version {SCHEMA_VERSION}"
            )));
        }
        let header = Header {
            stage: get("stage").ok_or_else(|| bad("no stage attribute".into()))?,
            config_sha256: get("config_sha256").unwrap_or_default(),
            inputs_sha256: get("inputs_sha256").unwrap_or_default(),
            created_utc: get("created_utc").unwrap_or_default(),
        };
        Ok(Reader {
            file,
            path: path.to_path_buf(),
            header,
            demcal_version,
        })
    }

    /// Open a file a stage depends on, refusing a wrong stage or a stale configuration.
    pub fn open(path: &Path, expect: &Expect) -> Result<Reader> {
        if !path.exists() {
            return Err(Error::input(format!(
                "{}: missing; run `{}` first",
                path.display(),
                expect.rerun
            )));
        }
        let r = Reader::open_any(path)
            .map_err(|e| Error::input(format!("{e}; rerun `{}`", expect.rerun)))?;
        if r.header.stage != expect.stage {
            return Err(Error::input(format!(
                "{}: a `{}` file where a `{}` file was expected",
                path.display(),
                r.header.stage,
                expect.stage
            )));
        }
        if let Some(want) = expect.inputs_sha256 {
            if r.header.inputs_sha256 != want {
                let got_step = r.u64_attr("", "step").ok();
                if let (Some(want_step), Some(got)) = (expect.step, got_step) {
                    if got != want_step as u64 {
                        return Err(Error::input(format!(
                            "{}: the `{}` file of loading step {got}, not of step {want_step} (copied or renamed from another step?); rerun `{}`",
                            path.display(),
                            r.header.stage,
                            expect.rerun
                        )));
                    }
                }
                return Err(Error::input(format!(
                    "{}: made under a different configuration (inputs {} here, {} now); rerun `{}`",
                    path.display(),
                    short(&r.header.inputs_sha256),
                    short(want),
                    expect.rerun
                )));
            }
        }
        Ok(r)
    }

    fn root(&self) -> Result<hdf5::Group> {
        self.file
            .as_group()
            .map_err(|e| h5err(&self.path, "opening the root group", e))
    }

    fn resolve(&self, name: &str) -> Result<hdf5::Dataset> {
        self.root()?.dataset(name).map_err(|_| {
            Error::input(format!(
                "{}: has no dataset {name} (damaged or older file?)",
                self.path.display()
            ))
        })
    }

    /// True when `name` (a dataset or group path) exists.
    pub fn has(&self, name: &str) -> bool {
        self.root().map(|g| g.link_exists(name)).unwrap_or(false)
    }

    /// True when dataset `name` holds floating-point numbers (HDF5 would convert silently).
    pub fn is_float(&self, name: &str) -> Result<bool> {
        let ds = self.resolve(name)?;
        let d = ds
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| h5err(&self.path, &format!("reading the type of {name}"), e))?;
        Ok(matches!(d, hdf5::types::TypeDescriptor::Float(_)))
    }

    /// A float dataset: values (row-major) and shape.
    pub fn f64_array(&self, name: &str) -> Result<(Vec<f64>, Vec<usize>)> {
        let ds = self.resolve(name)?;
        let shape = ds.shape();
        let v = ds
            .read_raw::<f64>()
            .map_err(|e| h5err(&self.path, &format!("reading {name}"), e))?;
        Ok((v, shape))
    }

    /// An integer dataset: values (row-major) and shape.
    pub fn i64_array(&self, name: &str) -> Result<(Vec<i64>, Vec<usize>)> {
        let ds = self.resolve(name)?;
        let shape = ds.shape();
        let v = ds
            .read_raw::<i64>()
            .map_err(|e| h5err(&self.path, &format!("reading {name}"), e))?;
        Ok((v, shape))
    }

    /// A list of strings.
    pub fn str_list(&self, name: &str) -> Result<Vec<String>> {
        let ds = self.resolve(name)?;
        let v = ds
            .read_raw::<VarLenUnicode>()
            .map_err(|e| h5err(&self.path, &format!("reading {name}"), e))?;
        Ok(v.into_iter().map(|s| s.as_str().to_string()).collect())
    }

    /// The `units` attribute of a dataset.
    pub fn units(&self, name: &str) -> Result<String> {
        let ds = self.resolve(name)?;
        ds.attr("units")
            .and_then(|a| a.read_scalar::<VarLenUnicode>())
            .map(|s| s.as_str().to_string())
            .map_err(|e| h5err(&self.path, &format!("reading the units of {name}"), e))
    }

    fn group_at(&self, group: &str) -> Result<hdf5::Group> {
        if group.is_empty() || group == "/" {
            self.root()
        } else {
            self.root()?
                .group(group)
                .map_err(|_| Error::input(format!("{}: has no group {group}", self.path.display())))
        }
    }

    /// A text attribute of a group ("" or "/" for the root).
    pub fn str_attr(&self, group: &str, name: &str) -> Result<String> {
        self.group_at(group)?
            .attr(name)
            .and_then(|a| a.read_scalar::<VarLenUnicode>())
            .map(|s| s.as_str().to_string())
            .map_err(|_| {
                Error::input(format!(
                    "{}: {group}/{name}: missing text attribute",
                    self.path.display()
                ))
            })
    }

    /// A numeric attribute of a group.
    pub fn f64_attr(&self, group: &str, name: &str) -> Result<f64> {
        self.group_at(group)?
            .attr(name)
            .and_then(|a| a.read_scalar::<f64>())
            .map_err(|_| {
                Error::input(format!(
                    "{}: {group}/{name}: missing numeric attribute",
                    self.path.display()
                ))
            })
    }

    /// An integer attribute of a group.
    pub fn u64_attr(&self, group: &str, name: &str) -> Result<u64> {
        self.group_at(group)?
            .attr(name)
            .and_then(|a| a.read_scalar::<u64>())
            .map_err(|_| {
                Error::input(format!(
                    "{}: {group}/{name}: missing integer attribute",
                    self.path.display()
                ))
            })
    }

    /// Names of the members of a group, sorted.
    pub fn members(&self, group: &str) -> Result<Vec<String>> {
        let mut m = self
            .group_at(group)?
            .member_names()
            .map_err(|e| h5err(&self.path, "listing members", e))?;
        m.sort();
        Ok(m)
    }
}

/// Why `path` does not open as HDF5, in words, with HDF5's own cause kept: a file the OS
/// refuses, one of another format (no HDF5 signature), or a damaged or truncated HDF5 file.
fn unreadable(path: &Path, e: &hdf5::Error) -> String {
    const SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";
    let mut head = Vec::new();
    let read = std::fs::File::open(path).and_then(|f| {
        use std::io::Read;
        f.take(1 << 16).read_to_end(&mut head)
    });
    let what = match read {
        Err(io) => return format!("cannot read the file: {io}"),
        // HDF5 looks for its signature at 0, 512, 1024, 2048... (after a user block).
        Ok(_)
            if ![0usize, 512, 1024, 2048, 4096, 8192, 16384, 32768]
                .iter()
                .any(|&at| head.get(at..at + 8) == Some(&SIGNATURE[..])) =>
        {
            "not a readable HDF5 file: no HDF5 signature, so another format"
        }
        Ok(_) => "not a readable HDF5 file: an HDF5 file, but damaged or truncated",
    };
    format!("{what} (HDF5: {e})")
}

/// The first 12 hex digits of a hash, for messages.
pub fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(inputs: &str) -> Header {
        Header {
            stage: "test".into(),
            config_sha256: "c".repeat(64),
            inputs_sha256: inputs.into(),
            created_utc: "2026-12-12T00:00:00Z".into(),
        }
    }

    #[test]
    fn a_commit_of_unchanged_bytes_keeps_the_file_there() {
        use std::os::unix::fs::MetadataExt;
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.h5");
        let write_with = |inputs: &str| {
            let w = Writer::create(&f, &header(inputs)).unwrap();
            w.root().u64_attr("grains", 7).unwrap();
            w.commit_unless_unchanged().unwrap();
        };
        write_with("a");
        let inode = std::fs::metadata(&f).unwrap().ino();
        write_with("a");
        assert_eq!(std::fs::metadata(&f).unwrap().ino(), inode, "rewritten");
        assert_eq!(
            dir.path().read_dir().unwrap().count(),
            1,
            "a temporary left"
        );
        write_with("b");
        assert_ne!(std::fs::metadata(&f).unwrap().ino(), inode, "not replaced");
        assert_eq!(Reader::open_any(&f).unwrap().header, header("b"));
    }
}
