//! `stages/prepare/packing_N<Ng>.h5`: one packing (radii, positions, cell, provenance).

use super::{Expect, Header, Reader, Writer};
use crate::error::{Error, Result};
use crate::packing::{Densification, Packing};
use std::path::{Path, PathBuf};

pub const STAGE: &str = "prepare";

/// Where the packing of `grains` grains lives in a run directory.
pub fn path(run_dir: &Path, grains: usize) -> PathBuf {
    run_dir.join("prepare").join(format!("packing_N{grains}.h5"))
}

/// Write a packing file atomically.
pub fn write(dest: &Path, header: &Header, p: &Packing, grading: Option<(&[f64], &[f64])>) -> Result<PathBuf> {
    let w = Writer::create(dest, header)?;
    let root = w.root();
    let n = p.grains();
    root.u64_attr("grains", n as u64)?;
    root.u64_attr("seed", p.seed)?;
    root.str_attr("origin", &p.origin)?;
    root.f64_attr("porosity", p.porosity())?;
    root.f64_attr("void_ratio", p.void_ratio())?;
    root.f64_array("radius", &[n], &p.radii, "m", "grain radii")?;
    let flat: Vec<f64> = p.positions.iter().flat_map(|x| x.iter().cloned()).collect();
    root.f64_array("position", &[n, 3], &flat, "m", "grain centres (x, y, z), not necessarily wrapped into the cell")?;
    root.f64_array("cell_size", &[3], &p.cell_size_m, "m", "periodic cell edge lengths (x, y, z)")?;
    if let Some((d, f)) = grading {
        let g = root.group("grading")?;
        g.f64_array("sieve_diameter", &[d.len()], d, "mm", "sieve diameters of the grading")?;
        g.f64_array("cumulative_mass_fraction", &[f.len()], f, "1", "mass fraction passing each sieve")?;
    }
    if let Some(dz) = &p.densification {
        let g = root.group("densification")?;
        g.f64_attr("void_ratio", dz.void_ratio)?;
        g.f64_attr("stress_pa", dz.stress_pa)?;
        g.u64_attr("dem_steps", dz.dem_steps)?;
        g.f64_array(
            "friction_history",
            &[dz.friction_history_deg.len()],
            &dz.friction_history_deg,
            "deg",
            "friction angle of each friction-reduction cycle",
        )?;
    }
    w.commit()
}

/// Read a packing file, checking its stage and (when given) its inputs hash.
pub fn read(path: &Path, inputs_sha256: Option<&str>) -> Result<Packing> {
    let r = Reader::open(path, &Expect { stage: STAGE, inputs_sha256, rerun: "demcal prepare" })?;
    read_from(&r)
}

/// Read the packing out of an opened file.
pub fn read_from(r: &Reader) -> Result<Packing> {
    let (radii, rs) = r.f64_array("radius")?;
    let (pos, ps) = r.f64_array("position")?;
    let (cell, cs) = r.f64_array("cell_size")?;
    let n = radii.len();
    if rs != [n] || ps != [n, 3] || cs != [3] {
        return Err(Error::input(format!(
            "{}: radius/position/cell_size have inconsistent shapes {rs:?} {ps:?} {cs:?}",
            r.path.display()
        )));
    }
    let densification = if r.has("densification") {
        Some(Densification {
            void_ratio: r.f64_attr("densification", "void_ratio")?,
            stress_pa: r.f64_attr("densification", "stress_pa")?,
            dem_steps: r.u64_attr("densification", "dem_steps")?,
            friction_history_deg: r.f64_array("densification/friction_history")?.0,
        })
    } else {
        None
    };
    Ok(Packing {
        radii,
        positions: pos.chunks(3).map(|c| [c[0], c[1], c[2]]).collect(),
        cell_size_m: [cell[0], cell[1], cell[2]],
        seed: r.u64_attr("", "seed")?,
        origin: r.str_attr("", "origin")?,
        densification,
    })
}
