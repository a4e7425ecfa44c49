//! `demcal export --yade PACKING.h5`: a packing in YADE's text format.

use crate::error::{Error, Result};
use crate::packing::yade_text;
use crate::store::{packing_file, write_atomically, Reader};
use std::path::{Path, PathBuf};

/// Write `packing` as YADE text to `out` (default: beside it, `.txt`). Returns the path.
pub fn yade(packing: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let r = Reader::open_any(packing)?;
    if r.header.stage != packing_file::STAGE {
        return Err(Error::input(format!(
            "{}: a `{}` file; export --yade takes a packing (stages/prepare/packing_N*.h5)",
            packing.display(),
            r.header.stage
        )));
    }
    let p = packing_file::read_from(&r)?;
    let dest = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| packing.with_extension("txt"));
    write_atomically(&dest, yade_text::format(&p).as_bytes())?;
    Ok(dest)
}
