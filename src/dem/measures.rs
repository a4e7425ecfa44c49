//! Measures of the state: stress, unbalanced force, coordination, porosity, energies, overlaps.
//!
//! Signs follow YADE: stress tension positive (`Shop::getStress`); soil-mechanics quantities
//! (compression positive) are formed in `triaxial`.

use super::integrator;
use super::math::{Mat3, Vec3};
use super::simulation::Simulation;

/// Diagonal of the Love-Weber stress of the last force pass [Pa], tension positive:
/// `s_aa = -(1/V) sum_c F_a d_a` (YADE `Shop::getStress`, branch from grain 2 to grain 1).
/// Between rigid walls, the stress on the walls instead ([`crate::dem::walls::Walls::stress`]).
pub fn stress_diagonal(sim: &Simulation) -> Vec3 {
    sim.boundary_stress()
}

/// Full Love-Weber stress tensor [Pa], tension positive, from the contacts at the current
/// positions (normal force re-evaluated there, tangential force from the history), over the
/// specimen's volume. Between walls it leaves out the grain-wall contacts.
pub fn stress_tensor(sim: &Simulation) -> Mat3 {
    let mut s = Mat3::ZERO;
    for p in sim.pairs().iter().filter(|p| p.touching) {
        if let Some((g, d)) = sim.pair_geometry(p) {
            let f = g.normal * sim.law().normal_force(&g) + p.hist.shear_force;
            s += Mat3::outer(f, d);
        }
    }
    s * (-1.0 / sim.specimen_volume())
}

/// YADE `Shop::unbalancedForce(useMaxForce=false)`: mean resultant force on the grains over the
/// mean contact force, from the last force pass. Infinite without contacts.
pub fn unbalanced_force(sim: &Simulation) -> f64 {
    let p = sim.last_pass();
    // Grain-wall contacts count as YADE counts its wall interactions.
    let (mut contacts, mut sum_f) = (p.contacts, p.sum_contact_force);
    if let Some(w) = sim.walls() {
        contacts += w.last_pass().contacts;
        sum_f += w.last_pass().sum_contact_force;
    }
    if contacts == 0 || sum_f <= 0.0 {
        return f64::INFINITY;
    }
    let g = sim.grains();
    let sum_body: f64 = g.force.iter().map(|f| f.norm()).sum();
    (sum_body / g.len() as f64) / (sum_f / contacts as f64)
}

/// Coordination number 2 Nc / N over all grains (YADE `avgNumInteractions`).
pub fn coordination_number(sim: &Simulation) -> f64 {
    2.0 * sim.last_pass().contacts as f64 / sim.grains().len() as f64
}

/// Porosity 1 - Vs / V with Vs the sum of sphere volumes and V the specimen's volume (YADE
/// `porosity` for a periodic cell; between walls, the box between them, as
/// `TriaxialStressController` has it).
pub fn porosity(sim: &Simulation) -> f64 {
    1.0 - sim.grains().solid_volume() / sim.specimen_volume()
}

/// Void ratio V / Vs - 1.
pub fn void_ratio(sim: &Simulation) -> f64 {
    sim.specimen_volume() / sim.grains().solid_volume() - 1.0
}

/// Kinetic energy of the fluctuating motion [J] (translation and rotation, half-step velocities).
pub fn kinetic_energy(sim: &Simulation) -> f64 {
    integrator::kinetic_energy(sim.grains())
}

/// Elastic energy stored in the contacts [J].
pub fn elastic_energy(sim: &Simulation) -> f64 {
    sim.elastic_energy()
}

/// Mean and largest overlap / ((r1 + r2)/2) over the touching contacts at the current positions.
pub fn overlap_ratios(sim: &Simulation) -> (f64, f64) {
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for p in sim.pairs().iter().filter(|p| p.touching) {
        // A bonded pair pulled apart has no overlap to count.
        if let Some((g, _)) = sim.pair_geometry(p).filter(|(g, _)| g.overlap > 0.0) {
            let r = 2.0 * g.overlap / (g.r1 + g.r2);
            sum += r;
            max = max.max(r);
            n += 1;
        }
    }
    if n == 0 {
        (0.0, 0.0)
    } else {
        (sum / n as f64, max)
    }
}

/// Total linear momentum of the fluctuating motion [kg m/s].
pub fn linear_momentum(sim: &Simulation) -> Vec3 {
    let g = sim.grains();
    let mut m = Vec3::ZERO;
    for k in 0..g.len() {
        m += g.vel[k] * g.mass[k];
    }
    m
}

/// Total angular momentum about the origin, orbital plus spin [kg m^2/s] (meaningful for a
/// rigid cell and grains that do not cross the boundary).
pub fn angular_momentum(sim: &Simulation) -> Vec3 {
    let g = sim.grains();
    let mut l = Vec3::ZERO;
    for k in 0..g.len() {
        l += g.pos[k].cross(g.vel[k] * g.mass[k]) + g.angvel[k] * g.inertia[k];
    }
    l
}
