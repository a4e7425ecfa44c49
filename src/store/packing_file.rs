//! `stages/prepare/packing_N<Ng>.h5`: one packing (radii, positions, cell, provenance).

use super::{Expect, Header, Reader, Writer};
use crate::error::{Error, Result};
use crate::packing::{Densification, Packing};
use std::path::{Path, PathBuf};

pub const STAGE: &str = "prepare";

/// Where the packing of `grains` grains lives in a run directory.
pub fn path(run_dir: &Path, grains: usize) -> PathBuf {
    run_dir
        .join("prepare")
        .join(format!("packing_N{grains}.h5"))
}

/// Write a packing file atomically.
pub fn write(
    dest: &Path,
    header: &Header,
    p: &Packing,
    grading: Option<(&[f64], &[f64])>,
) -> Result<PathBuf> {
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
    root.f64_array(
        "position",
        &[n, 3],
        &flat,
        "m",
        "grain centres (x, y, z), not necessarily wrapped into the cell",
    )?;
    root.f64_array(
        "cell_size",
        &[3],
        &p.cell_size_m,
        "m",
        "periodic cell edge lengths (x, y, z)",
    )?;
    if let Some((d, f)) = grading {
        let g = root.group("grading")?;
        g.f64_array(
            "sieve_diameter",
            &[d.len()],
            d,
            "mm",
            "sieve diameters of the grading",
        )?;
        g.f64_array(
            "cumulative_mass_fraction",
            &[f.len()],
            f,
            "1",
            "mass fraction passing each sieve",
        )?;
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
    let r = Reader::open(
        path,
        &Expect {
            stage: STAGE,
            inputs_sha256,
            rerun: "demcal prepare",
            step: None,
        },
    )?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::Header;

    fn header(inputs: &str) -> Header {
        Header {
            stage: STAGE.into(),
            config_sha256: "c".repeat(64),
            inputs_sha256: inputs.into(),
            created_utc: "2026-12-12T00:00:00Z".into(),
        }
    }

    fn packing() -> Packing {
        Packing {
            radii: (0..2000).map(|i| 1e-3 + i as f64 * 1e-7).collect(),
            positions: (0..2000)
                .map(|i| [i as f64 * 1e-4, 0.5 * i as f64 * 1e-4, 1.0 / (i + 1) as f64])
                .collect(),
            cell_size_m: [0.05, 0.06, 0.1],
            seed: 42,
            origin: "test".into(),
            densification: Some(Densification {
                void_ratio: 0.68,
                stress_pa: 2e4,
                friction_history_deg: vec![29.0, 21.75, 16.3],
                dem_steps: 12345,
            }),
        }
    }

    #[test]
    fn round_trip_every_dataset_and_attribute() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.h5");
        let p = packing();
        write(&f, &header("a"), &p, Some((&[1.0, 2.0], &[0.5, 1.0]))).unwrap();
        let q = read(&f, Some("a")).unwrap();
        assert_eq!(p, q);
        let r = Reader::open_any(&f).unwrap();
        assert_eq!(r.header, header("a"));
        assert_eq!(r.units("radius").unwrap(), "m");
        assert_eq!(
            r.f64_array("grading/sieve_diameter").unwrap().0,
            vec![1.0, 2.0]
        );
        assert!(
            dir.path().read_dir().unwrap().count() == 1,
            "no temporary file left"
        );
    }

    #[test]
    fn stale_wrong_stage_and_damaged_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.h5");
        write(&f, &header("a"), &packing(), None).unwrap();
        let e = read(&f, Some("b")).unwrap_err().to_string();
        assert!(
            e.contains("different configuration") && e.contains("rerun `demcal prepare`"),
            "{e}"
        );
        let e = Reader::open(
            &f,
            &Expect {
                stage: "shear",
                inputs_sha256: None,
                rerun: "demcal shear",
                step: None,
            },
        )
        .err()
        .unwrap()
        .to_string();
        assert!(
            e.contains("a `prepare` file where a `shear` file was expected"),
            "{e}"
        );
        let bytes = std::fs::read(&f).unwrap();
        let cut = dir.path().join("cut.h5");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = read(&cut, None).unwrap_err().to_string();
        assert!(
            e.contains("not a readable HDF5 file") && e.contains("rerun"),
            "{e}"
        );
        let txt = dir.path().join("t.h5");
        std::fs::write(&txt, "hello").unwrap();
        assert!(Reader::open_any(&txt)
            .err()
            .unwrap()
            .to_string()
            .contains("not a readable HDF5 file"));
        let foreign = dir.path().join("f.h5");
        hdf5::File::create(&foreign).unwrap();
        let e = Reader::open_any(&foreign).err().unwrap().to_string();
        assert!(e.contains("not one written by demcal"), "{e}");
    }

    #[test]
    fn same_content_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.h5"), dir.path().join("b.h5"));
        write(&a, &header("a"), &packing(), None).unwrap();
        write(&b, &header("a"), &packing(), None).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }
}
