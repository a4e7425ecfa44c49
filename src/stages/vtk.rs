//! `demcal export --vtk STATE.h5 [--particle i]`: grains (radius, velocity, force, spin) and
//! the contact network (normal force) of one stored DEM state, and between rigid walls the
//! six walls as the faces of their box, as legacy ASCII VTK files that ParaView opens (use
//! its Glyph filter with `radius` for spheres).

use super::records;
use crate::dem::laws::PairGeometry;
use crate::dem::simulation::Simulation;
use crate::dem::walls::Walls;
use crate::error::{Error, Result};
use crate::store::{write_atomically, Reader};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The VTK files of particle `particle`'s state in `states`: grains, contacts and, when the
/// specimen is between rigid walls, the walls.
pub fn export(states: &Path, particle: usize, out_dir: Option<&Path>) -> Result<Vec<PathBuf>> {
    let r = Reader::open_any(states)?;
    if r.header.stage != "states" {
        return Err(Error::input(format!(
            "{}: a `{}` file; export --vtk takes a states file (stages/states/N<g>/step_<t>.h5)",
            states.display(),
            r.header.stage
        )));
    }
    let group = format!("particle_{particle:05}");
    if !r.has(&group) {
        let have: Vec<String> = r
            .members("")?
            .into_iter()
            .filter(|m| m.starts_with("particle_"))
            .collect();
        return Err(Error::input(format!(
            "{}: no state of particle {particle} (failed, or not in this file); it holds {} particle state(s){}",
            states.display(),
            have.len(),
            have.first().map(|h| format!(", e.g. {h}")).unwrap_or_default()
        )));
    }
    let snap = records::read_snapshot(&r, &group)?;
    let sim = Simulation::restore(&snap)
        .map_err(|e| Error::input(format!("{}: {group}: {e}", states.display())))?;
    let stem = states
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let dir = out_dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| states.parent().unwrap_or(Path::new(".")).to_path_buf());
    let grains_path = dir.join(format!("{stem}_particle{particle}_grains.vtk"));
    let contacts_path = dir.join(format!("{stem}_particle{particle}_contacts.vtk"));
    write_atomically(&grains_path, grains_vtk(&sim).as_bytes())?;
    write_atomically(&contacts_path, contacts_vtk(&sim).as_bytes())?;
    let mut written = vec![grains_path, contacts_path];
    if let Some(w) = sim.walls() {
        let walls_path = dir.join(format!("{stem}_particle{particle}_walls.vtk"));
        write_atomically(&walls_path, walls_vtk(w).as_bytes())?;
        written.push(walls_path);
    }
    Ok(written)
}

/// The six walls as the faces of the box between their planes, each with its index (wall
/// `w` is normal to axis `w / 2`, the lower one for even `w`) and its axis.
fn walls_vtk(w: &Walls) -> String {
    let (lo, hi) = (w.lower(), w.upper());
    // Corner k has x from bit 0, y from bit 1, z from bit 2 (0: lower plane, 1: upper).
    let corner = |k: usize, axis: usize| {
        let (a, b) = match axis {
            0 => (lo.x, hi.x),
            1 => (lo.y, hi.y),
            _ => (lo.z, hi.z),
        };
        if k >> axis & 1 == 0 {
            a
        } else {
            b
        }
    };
    let mut s = String::from(
        "# vtk DataFile Version 3.0\ndemcal rigid walls\nASCII\nDATASET POLYDATA\nPOINTS 8 double\n",
    );
    for k in 0..8 {
        let _ = writeln!(
            s,
            "{:e} {:e} {:e}",
            corner(k, 0),
            corner(k, 1),
            corner(k, 2)
        );
    }
    let _ = writeln!(s, "POLYGONS 6 30");
    for wall in 0..6 {
        let (axis, side) = (wall / 2, wall % 2);
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let at = |a: usize, b: usize| side << axis | a << u | b << v;
        let _ = writeln!(s, "4 {} {} {} {}", at(0, 0), at(1, 0), at(1, 1), at(0, 1));
    }
    let _ = writeln!(s, "CELL_DATA 6\nSCALARS wall int 1\nLOOKUP_TABLE default");
    for wall in 0..6 {
        let _ = writeln!(s, "{wall}");
    }
    let _ = writeln!(s, "SCALARS axis int 1\nLOOKUP_TABLE default");
    for wall in 0..6 {
        let _ = writeln!(s, "{}", wall / 2);
    }
    s
}

fn grains_vtk(sim: &Simulation) -> String {
    let g = sim.grains();
    let n = g.len();
    let mut s = format!(
        "# vtk DataFile Version 3.0\ndemcal grains\nASCII\nDATASET POLYDATA\nPOINTS {n} double\n"
    );
    for p in &g.pos {
        let _ = writeln!(s, "{:e} {:e} {:e}", p.x, p.y, p.z);
    }
    let _ = writeln!(s, "VERTICES {n} {}", 2 * n);
    for i in 0..n {
        let _ = writeln!(s, "1 {i}");
    }
    let _ = writeln!(
        s,
        "POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default"
    );
    for r in &g.radius {
        let _ = writeln!(s, "{r:e}");
    }
    for (name, v) in [
        ("velocity", &g.vel),
        ("force", &g.force),
        ("spin", &g.angvel),
    ] {
        let _ = writeln!(s, "VECTORS {name} double");
        for x in v.iter() {
            let _ = writeln!(s, "{:e} {:e} {:e}", x.x, x.y, x.z);
        }
    }
    s
}

/// Contacts as lines between the two centres (the second at its periodic image), with the
/// normal force of the law at the current overlap.
fn contacts_vtk(sim: &Simulation) -> String {
    let g = sim.grains();
    let cell = sim.cell();
    let contacts = sim.contacts();
    let m = contacts.len();
    let mut s = format!("# vtk DataFile Version 3.0\ndemcal contact network\nASCII\nDATASET POLYDATA\nPOINTS {} double\n", 2 * m);
    let mut forces = Vec::with_capacity(m);
    for c in &contacts {
        let (i, j) = (c.i as usize, c.j as usize);
        let a = g.pos[i];
        let b = g.pos[j] + cell.image_shift(c.image);
        let _ = writeln!(
            s,
            "{:e} {:e} {:e}\n{:e} {:e} {:e}",
            a.x, a.y, a.z, b.x, b.y, b.z
        );
        let d = b - a;
        let dist = d.norm();
        let overlap = g.radius[i] + g.radius[j] - dist;
        let law_scalar = sim
            .law()
            .pair_scalar(g.radius[i], g.radius[j], overlap.max(0.0));
        let geom = PairGeometry {
            law_scalar,
            normal: d * (1.0 / dist.max(1e-300)),
            overlap,
            r1: g.radius[i],
            r2: g.radius[j],
        };
        forces.push(if overlap > 0.0 {
            sim.law().normal_force(&geom)
        } else {
            0.0
        });
    }
    let _ = writeln!(s, "LINES {m} {}", 3 * m);
    for k in 0..m {
        let _ = writeln!(s, "2 {} {}", 2 * k, 2 * k + 1);
    }
    let _ = writeln!(
        s,
        "CELL_DATA {m}\nSCALARS normal_force double 1\nLOOKUP_TABLE default"
    );
    for f in forces {
        let _ = writeln!(s, "{f:e}");
    }
    s
}
