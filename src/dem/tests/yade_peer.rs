//! Runs against the YADE peer's packing (ignored by default: they need the packing file and a
//! release build). The packing path comes from `DEMCAL_YADE_PACK` (YADE text format; default: the committed
//! seed-1 packing of `bench/yade/out/`), e.g.
//! `DEMCAL_YADE_PACK=<pack_N1000_seed1_e0.68.txt> cargo test --release --lib dem::tests::yade_peer -- --ignored --nocapture`.
//! Optional: `DEMCAL_BENCH_STEPS` (default 3000), `DEMCAL_BENCH_TILE` (e.g. `2,2,1`),
//! `DEMCAL_LAW` (`hm`/`cl`), `DEMCAL_INCREMENTS` (default 100).

use std::time::Instant;

use crate::dem::bench::{self, BenchConfig};
use crate::dem::packing::Packing;
use crate::dem::params::{LawKind, MicroParams, MomentMode, Settings};
use crate::dem::simulation::Simulation;
use crate::dem::triaxial::{self, LoadingRates, Tolerances};

fn packing() -> Option<Packing> {
    // Default: YADE's seed-1 packing committed under bench/yade/out, so the harness always
    // measures when it is run rather than passing on nothing.
    let path = std::env::var("DEMCAL_YADE_PACK").unwrap_or_else(|_| {
        format!(
            "{}/bench/yade/out/pack_N1000_seed1_e0.68.txt",
            env!("CARGO_MANIFEST_DIR")
        )
    });
    let text = std::fs::read_to_string(&path).expect("readable packing");
    let p = crate::packing::yade_text::parse(&text, &path)
        .expect("YADE packing")
        .to_engine();
    match std::env::var("DEMCAL_BENCH_TILE") {
        Ok(t) => {
            let v: Vec<usize> = t
                .split(',')
                .map(|x| x.trim().parse().expect("tile counts"))
                .collect();
            Some(p.tile([v[0], v[1], v[2]]))
        }
        Err(_) => Some(p),
    }
}

fn law() -> (LawKind, MicroParams, MomentMode) {
    match std::env::var("DEMCAL_LAW").as_deref() {
        Ok("cl") => (LawKind::Cl, MicroParams::YADE_CL, MomentMode::Scaled),
        _ => (
            LawKind::Hm,
            MicroParams::YADE_HM,
            MomentMode::YadeCompatible,
        ),
    }
}

#[test]
#[ignore]
fn bench_on_yade_packing() {
    let Some(p) = packing() else {
        eprintln!("DEMCAL_YADE_PACK not set: skipped");
        return;
    };
    let steps = std::env::var("DEMCAL_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    let (kind, params, mode) = law();
    let mut cfg = BenchConfig::yade_hm(p, steps);
    cfg.law = kind;
    cfg.params = params;
    cfg.moment_mode = mode;
    if let Some(k) = std::env::var("DEMCAL_DT_INTERVAL")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        cfg.settings.timestep_interval = k;
    }
    let r = bench::run(&cfg).expect("bench runs");
    println!("BENCH {}", r.to_json());
}

#[test]
#[ignore]
fn triaxial_on_yade_packing() {
    let Some(p) = packing() else {
        eprintln!("DEMCAL_YADE_PACK not set: skipped");
        return;
    };
    let (kind, mut params, mode) = law();
    if let Some(e) = std::env::var("DEMCAL_EC").ok().and_then(|s| s.parse().ok()) {
        params.young_pa = e;
    }
    let incs = std::env::var("DEMCAL_INCREMENTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let mut sim = Simulation::from_packing(&p, kind, &params, mode, Settings::default()).unwrap();
    let mut rates = LoadingRates::default();
    if let Some(f) = std::env::var("DEMCAL_CELL_MASS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        rates.cell_mass_factor = f;
    }
    let tol = Tolerances::default();
    let t0 = Instant::now();
    let c0 = bench::thread_cpu_time_s();
    let c = triaxial::compact_isotropic(&mut sim, 2e5, &rates, &tol).expect("compaction");
    let tc = t0.elapsed().as_secs_f64();
    println!(
        "COMPACTION e {:.4} steps {} wall {:.2} s dt {:.3e} coord {:.3}",
        c.void_ratio, c.dem_steps, tc, c.dt_s, c.coordination
    );
    // Optional density scaling to an inertial number (issue 8, "Speed"): DEMCAL_INERTIAL_NUMBER.
    if let Some(target) = std::env::var("DEMCAL_INERTIAL_NUMBER")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        let f = triaxial::density_scaling_for_inertial_number(&sim, target, rates.axial_per_s, 2e5)
            .unwrap();
        sim.set_density_scaling(f).unwrap();
        let c = triaxial::compact_isotropic(&mut sim, 2e5, &rates, &tol).expect("re-equilibration");
        println!(
            "DENSITY scaling {:.1} dt {:.3e} inertial number {:.2e} (re-equilibrated in {} steps)",
            f,
            c.dt_s,
            triaxial::inertial_number(&sim, rates.axial_per_s, 2e5),
            c.dem_steps
        );
    }
    println!("ROW inc,e_a,stress_ratio,e_v,e_r,void_ratio,dem_steps,dt,wall_s,unbalanced,coordination,mean_overlap,max_overlap");
    let t1 = Instant::now();
    let (mut peak, mut at_peak, mut steps, mut last_ev, mut max_contr) =
        (0.0f64, 0.0, 0u64, 0.0, 0.0f64);
    for k in 1..=incs {
        let r = triaxial::shear_increment(&mut sim, 0.001, 2e5, &rates, &tol).expect("increment");
        steps += r.dem_steps;
        if r.stress_ratio > peak {
            peak = r.stress_ratio;
            at_peak = r.axial_strain;
        }
        last_ev = r.volumetric_strain;
        max_contr = max_contr.max(r.volumetric_strain);
        println!(
            "ROW {k},{:.6},{:.5},{:.6},{:.6},{:.5},{},{:.4e},{:.2},{:.3e},{:.3},{:.4},{:.4}",
            r.axial_strain,
            r.stress_ratio,
            r.volumetric_strain,
            r.radial_strain,
            r.void_ratio,
            steps,
            r.dt_s,
            t1.elapsed().as_secs_f64(),
            r.unbalanced,
            r.coordination,
            r.mean_overlap_ratio,
            r.max_overlap_ratio
        );
    }
    let cpu = match (c0, bench::thread_cpu_time_s()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    println!(
        "SUMMARY law {} cell_mass_factor {} peak_stress_ratio {:.4} axial_strain_at_peak {:.4} max_contraction {:.5} final_ev {:.5} shear_dem_steps {} shear_wall_s {:.2} total_wall_s {:.2} total_cpu_s {:.2}",
        kind.name(), rates.cell_mass_factor, peak, at_peak, max_contr, last_ev, steps, t1.elapsed().as_secs_f64(), t0.elapsed().as_secs_f64(), cpu
    );
}
