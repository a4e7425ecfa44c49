//! The specimen's boundary, the periodic cell or six rigid walls ([`Walls`]), as the rest of
//! the engine sees it: its size, volume, strain, strain rate and stress, and the placing of
//! the walls around a packing. Every measure of the triaxial test reads the boundary through
//! these, so the loading programme is the same for both.

use super::broadphase::NeighborList;
use super::cell::PeriodicCell;
use super::math::Vec3;
use super::simulation::Simulation;
use super::walls::Walls;

impl Simulation {
    /// Puts the specimen between six rigid walls (`dem.boundary: walls`, see [`Walls`]), whose
    /// platens have the parameters' `platen_friction_deg`:
    /// the grains, wrapped into the periodic cell, keep their places; the walls' planes are
    /// the cell's faces moved out by the largest radius, so no grain touches a wall yet; the
    /// periodic cell becomes a rigid container twice as large plus four radii per axis, which
    /// only the broad phase sees (no grain can meet another's image). Only before the first
    /// step: the contacts across the periodic faces are gone.
    pub fn enclose_in_walls(&mut self) -> Result<(), String> {
        if self.step_count != 0 || self.walls.is_some() {
            return Err("walls are placed around a packing before its first DEM step, once".into());
        }
        let size = self.cell.size();
        let r_max = self.grains.max_radius();
        let container = size * 2.0 + Vec3::splat(4.0 * r_max);
        let offset = (container - size) * 0.5;
        for p in self.grains.pos.iter_mut() {
            *p = self.cell.wrap(*p).0 + offset;
        }
        let walls = Walls::new(
            offset - Vec3::splat(r_max),
            offset + size + Vec3::splat(r_max),
            self.kind,
            &self.params,
            self.moment_mode,
        )?;
        self.cell = PeriodicCell::new(container)?;
        self.neighbors = NeighborList::new(self.neighbors.skin());
        self.neighbors.rebuild(&mut self.grains, &self.cell)?;
        self.walls = Some(walls);
        Ok(())
    }

    /// The rigid walls, when the specimen has them.
    pub fn walls(&self) -> Option<&Walls> {
        self.walls.as_ref()
    }

    /// Edge lengths of the specimen [m]: the wall spacing, or the periodic cell.
    pub fn specimen_size(&self) -> Vec3 {
        match &self.walls {
            Some(w) => w.size(),
            None => self.cell.size(),
        }
    }

    /// Volume of the specimen [m3]: between the walls, or the periodic cell's.
    pub fn specimen_volume(&self) -> f64 {
        match &self.walls {
            Some(w) => w.volume(),
            None => self.cell.volume(),
        }
    }

    /// Logarithmic strain of the specimen since its reference, extension positive.
    pub fn specimen_log_strain(&self) -> Vec3 {
        match &self.walls {
            Some(w) => w.log_strain(),
            None => self.cell.log_strain(),
        }
    }

    /// The specimen's current shape becomes its strain reference.
    pub fn reset_strain_reference(&mut self) {
        match self.walls.as_mut() {
            Some(w) => w.reset_reference(),
            None => self.cell.reset_reference(),
        }
    }

    /// The boundary's strain rate per axis [1/s] (walls or cell).
    pub fn boundary_vel_grad(&self) -> Vec3 {
        match &self.walls {
            Some(w) => w.vel_grad(),
            None => self.cell.vel_grad(),
        }
    }

    /// Stops the boundary (walls or cell) moving.
    pub fn stop_boundary(&mut self) {
        match self.walls.as_mut() {
            Some(w) => w.set_vel_grad(Vec3::ZERO),
            None => self.cell.set_vel_grad(Vec3::ZERO),
        }
    }

    /// Diagonal stress of the last force pass [Pa], tension positive, as the boundary
    /// measures it: on the walls, or the Love-Weber stress of the periodic cell.
    pub fn boundary_stress(&self) -> Vec3 {
        match &self.walls {
            Some(w) => w.stress(),
            None => {
                let p = &self.last_pass;
                if p.volume > 0.0 {
                    p.fd_diag * (-1.0 / p.volume)
                } else {
                    Vec3::ZERO
                }
            }
        }
    }
}
