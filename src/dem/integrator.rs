//! Leapfrog integration with Cundall's local non-viscous damping (YADE `NewtonIntegrator`,
//! pkg/dem/NewtonIntegrator.cpp, spherical grains, no gravity).
//!
//! Per grain and per component: `a = F/m`, damped as `a *= 1 - d sign(a (u + dt a/2))`
//! (`cundallDamp2nd`, applied to the fluctuation velocity u), then `u += dt a`; the same for the
//! angular velocity with `T/I`. Positions move with the fluctuation velocity plus the mean field
//! of the cell, `x += dt (u + L x)`, which is the same affine map the cell undergoes
//! (`H += dt L H`), so a grain at rest in the deforming frame stays at fixed cell coordinates.
//! (YADE reaches the same motion by adding `dL x` and the convective `L v` term to absolute
//! velocities, `homoDeform = 2`.)

use super::cell::PeriodicCell;
use super::grains::Grains;
use super::machine_code::MachineCode;
use super::math::Vec3;

/// YADE's `math::sign`: -1, 0 or +1 (`f64::signum` would give +1 at zero). Written without
/// branches: the sign of the power changes at random from grain to grain.
#[inline(always)]
fn sign(x: f64) -> f64 {
    ((x > 0.0) as u8 as f64) - ((x < 0.0) as u8 as f64)
}

#[inline(always)]
fn damp(a: Vec3, u: Vec3, dt: f64, d: f64) -> Vec3 {
    Vec3::new(
        a.x * (1.0 - d * sign(a.x * (u.x + 0.5 * dt * a.x))),
        a.y * (1.0 - d * sign(a.y * (u.y + 0.5 * dt * a.y))),
        a.z * (1.0 - d * sign(a.z * (u.z + 0.5 * dt * a.z))),
    )
}

/// One leapfrog step of all grains. With `ENERGY`, returns the energy removed by damping in the
/// step, `-sum f_damp . (u_old + u_new)/2 dt` (translation and rotation); otherwise 0.
/// `code` picks the machine code ([`MachineCode`]); the results are the same bytes.
pub fn leapfrog<const ENERGY: bool>(
    code: MachineCode,
    grains: &mut Grains,
    cell: &PeriodicCell,
    dt: f64,
    damping: f64,
) -> f64 {
    match code {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `MachineCode::Avx2` is only chosen where the processor reports AVX2.
        MachineCode::Avx2 => unsafe { leapfrog_avx2::<ENERGY>(grains, cell, dt, damping) },
        _ => leapfrog_body::<ENERGY>(grains, cell, dt, damping),
    }
}

/// [`leapfrog_body`] compiled with AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn leapfrog_avx2<const ENERGY: bool>(
    grains: &mut Grains,
    cell: &PeriodicCell,
    dt: f64,
    damping: f64,
) -> f64 {
    leapfrog_body::<ENERGY>(grains, cell, dt, damping)
}

#[inline(always)]
fn leapfrog_body<const ENERGY: bool>(
    grains: &mut Grains,
    cell: &PeriodicCell,
    dt: f64,
    damping: f64,
) -> f64 {
    let lg = cell.vel_grad();
    let mut damp_loss = 0.0;
    let Grains {
        pos,
        vel,
        angvel,
        mass,
        inertia,
        force,
        torque,
        inv_mass,
        inv_inertia,
        ..
    } = grains;
    for k in 0..pos.len() {
        let inv_m = inv_mass[k];
        let a0 = force[k] * inv_m;
        let u0 = vel[k];
        let a = damp(a0, u0, dt, damping);
        let u1 = u0 + a * dt;
        vel[k] = u1;
        let inv_i = inv_inertia[k];
        let b0 = torque[k] * inv_i;
        let w0 = angvel[k];
        let b = damp(b0, w0, dt, damping);
        let w1 = w0 + b * dt;
        angvel[k] = w1;
        let x = pos[k];
        pos[k] = x + (u1 + lg.mul_elem(x)) * dt;
        if ENERGY {
            // Work of the damping force (m (a - a0)) over the mean velocity of the step.
            damp_loss -= (a - a0).dot(u0 + u1) * (0.5 * dt * mass[k]);
            damp_loss -= (b - b0).dot(w0 + w1) * (0.5 * dt * inertia[k]);
        }
    }
    damp_loss
}

/// Kinetic energy of the fluctuating motion, translation plus rotation [J].
pub fn kinetic_energy(grains: &Grains) -> f64 {
    let mut e = 0.0;
    for k in 0..grains.len() {
        e += 0.5 * grains.mass[k] * grains.vel[k].norm2()
            + 0.5 * grains.inertia[k] * grains.angvel[k].norm2();
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damping_opposes_motion_and_zero_sign_is_zero() {
        assert_eq!(sign(0.0), 0.0);
        // Force along the velocity: reduced by (1 - d); against it: increased by (1 + d).
        let a = damp(
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 1.0),
            1e-3,
            0.2,
        );
        assert!((a.x - 0.8).abs() < 1e-15);
        assert!((a.y + 1.2).abs() < 1e-15);
        assert_eq!(a.z, 0.0);
    }

    #[test]
    fn free_grain_moves_with_the_cell_mean_field() {
        let mut g = Grains::new(&[0.1], &[Vec3::new(0.5, 0.5, 0.5)], 1000.0).unwrap();
        let mut c = PeriodicCell::new(Vec3::splat(1.0)).unwrap();
        c.set_vel_grad(Vec3::new(0.0, 0.0, -0.1));
        for _ in 0..100 {
            leapfrog::<false>(MachineCode::detect(), &mut g, &c, 1e-3, 0.2);
            c.advance(1e-3);
        }
        // Cell coordinates are preserved: z / Lz stays 0.5.
        assert!((g.pos[0].z / c.size().z - 0.5).abs() < 1e-14);
        assert_eq!(g.vel[0], Vec3::ZERO);
    }
}
