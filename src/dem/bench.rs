//! The measurement behind `demcal bench`: compress a packing to the confining stress, then time
//! a fixed number of DEM steps of the confined packing (servo on, as in a loading step).

use std::time::Instant;

use super::failure::DemFailure;
use super::measures;
use super::packing::Packing;
use super::params::{LawKind, MicroParams, MomentMode, Settings};
use super::simulation::Simulation;
use super::triaxial::{self, LoadingRates, Tolerances};

/// What to benchmark.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchConfig {
    /// The packing (e.g. a YADE text packing).
    pub packing: Packing,
    /// Contact law.
    pub law: LawKind,
    /// Micro-parameters.
    pub params: MicroParams,
    /// HM moment mode.
    pub moment_mode: MomentMode,
    /// Engine settings.
    pub settings: Settings,
    /// Confining stress of the compaction before timing [Pa].
    pub sigma_c_pa: f64,
    /// Compaction criteria.
    pub compaction: Tolerances,
    /// DEM steps to time.
    pub steps: u64,
    /// Time the portable machine code instead of the best this processor runs
    /// ([`super::machine_code::MachineCode`]).
    pub portable_code: bool,
}

impl BenchConfig {
    /// The case: HM with moments (YADE-compatible), the authors' posterior, 0.2 MPa.
    pub fn yade_hm(packing: Packing, steps: u64) -> BenchConfig {
        BenchConfig {
            packing,
            law: LawKind::Hm,
            params: MicroParams::YADE_HM,
            moment_mode: MomentMode::YadeCompatible,
            settings: Settings::default(),
            sigma_c_pa: 2e5,
            compaction: Tolerances::default(),
            steps,
            portable_code: false,
        }
    }
}

/// Timings and sizes of one benchmark.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchReport {
    /// Grains.
    pub grains: usize,
    /// Law name (`cl` / `hm`).
    pub law: String,
    /// Machine code of the hot loops (`portable` / `avx2`).
    pub machine_code: String,
    /// Timed DEM steps.
    pub steps: u64,
    /// Wall time of the timed steps [s].
    pub wall_s: f64,
    /// Grains times steps per second of wall time.
    pub grain_steps_per_s: f64,
    /// CPU time of the timed steps [s] (None where the OS does not report it).
    pub cpu_s: Option<f64>,
    /// Grains times steps per second of CPU time.
    pub grain_steps_per_cpu_s: Option<f64>,
    /// Mean touching contacts per grain during the timed steps.
    pub contacts_per_grain: f64,
    /// Mean candidate pairs (Verlet list) per grain.
    pub pairs_per_grain: f64,
    /// Heap bytes of the simulation per grain (grains, pairs with contact history, scratch).
    pub bytes_per_grain: f64,
    /// Neighbour-list checks and rebuilds [s].
    pub broad_phase_s: f64,
    /// Contact geometry and laws [s].
    pub laws_s: f64,
    /// Time step, servo and leapfrog [s].
    pub integration_s: f64,
    /// Neighbour-list rebuilds during the timed steps.
    pub rebuilds: u64,
    /// Mean time step [s].
    pub dt_s: f64,
    /// DEM steps of the compaction before timing.
    pub compaction_steps: u64,
    /// Wall time of the compaction [s].
    pub compaction_wall_s: f64,
    /// Void ratio at the confining stress.
    pub void_ratio: f64,
}

impl BenchReport {
    /// One JSON object (hand-written: the engine does not depend on serde).
    pub fn to_json(&self) -> String {
        format!(
            "{{\"grains\":{},\"law\":\"{}\",\"machine_code\":\"{}\",\"steps\":{},\"wall_s\":{:.6},\"grain_steps_per_s\":{:.1},\
             \"cpu_s\":{},\"grain_steps_per_cpu_s\":{},\
             \"contacts_per_grain\":{:.4},\"pairs_per_grain\":{:.4},\"bytes_per_grain\":{:.1},\
             \"broad_phase_s\":{:.6},\"laws_s\":{:.6},\"integration_s\":{:.6},\"rebuilds\":{},\
             \"dt_s\":{:.6e},\"compaction_steps\":{},\"compaction_wall_s\":{:.4},\"void_ratio\":{:.5}}}",
            self.grains,
            self.law,
            self.machine_code,
            self.steps,
            self.wall_s,
            self.grain_steps_per_s,
            self.cpu_s.map_or("null".to_string(), |v| format!("{v:.6}")),
            self.grain_steps_per_cpu_s.map_or("null".to_string(), |v| format!("{v:.1}")),
            self.contacts_per_grain,
            self.pairs_per_grain,
            self.bytes_per_grain,
            self.broad_phase_s,
            self.laws_s,
            self.integration_s,
            self.rebuilds,
            self.dt_s,
            self.compaction_steps,
            self.compaction_wall_s,
            self.void_ratio
        )
    }
}

/// CPU time of the calling thread [s] from `/proc/thread-self/schedstat` (Linux), if readable:
/// on a shared machine it is the fairer measure of work than wall time.
pub fn thread_cpu_time_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// `count` per CPU second; none where the CPU time is unknown or below the clock's resolution
/// (a zero would print an infinity, which JSON does not have).
fn rate_per_cpu_s(count: f64, cpu_s: Option<f64>) -> Option<f64> {
    cpu_s.filter(|&c| c > 0.0).map(|c| count / c)
}

/// Builds the simulation (grains in spatial order, [`Packing::spatially_sorted`]), compresses it
/// to `sigma_c_pa`, and times `steps` DEM steps.
/// The phase split comes from a second, profiled run of the same steps from the same state
/// (timer calls would otherwise perturb the headline figure).
pub fn run(cfg: &BenchConfig) -> Result<BenchReport, DemFailure> {
    let bad = |e: String| DemFailure::new(super::failure::FailureReason::InvalidInput(e), 0);
    let (packing, _) = cfg.packing.spatially_sorted();
    let mut sim = Simulation::from_packing(
        &packing,
        cfg.law,
        &cfg.params,
        cfg.moment_mode,
        cfg.settings,
    )
    .map_err(bad)?;
    if cfg.portable_code {
        sim.use_portable_code();
    }
    let t0 = Instant::now();
    let rec = triaxial::compact_isotropic(
        &mut sim,
        cfg.sigma_c_pa,
        &LoadingRates::default(),
        &cfg.compaction,
    )?;
    let compaction_wall_s = t0.elapsed().as_secs_f64();
    sim.set_profile(false);
    let mut profiled = sim.clone();
    let rebuilds0 = sim.rebuilds();
    let step0 = sim.step_count();
    let time0 = sim.time();
    let mut contacts = 0u64;
    let mut pairs = 0u64;
    let t1 = Instant::now();
    let c1 = thread_cpu_time_s();
    for _ in 0..cfg.steps {
        sim.step()?;
        contacts += sim.last_pass().contacts as u64;
        pairs += sim.pair_count() as u64;
    }
    let wall_s = t1.elapsed().as_secs_f64();
    let cpu_s = match (c1, thread_cpu_time_s()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    profiled.set_profile(true);
    profiled.run(cfg.steps)?;
    let pt = *profiled.phase_times();
    let n = sim.grains().len();
    let steps = sim.step_count() - step0;
    Ok(BenchReport {
        grains: n,
        law: cfg.law.name().to_string(),
        machine_code: sim.machine_code().name().to_string(),
        steps,
        wall_s,
        grain_steps_per_s: n as f64 * steps as f64 / wall_s,
        cpu_s,
        grain_steps_per_cpu_s: rate_per_cpu_s(n as f64 * steps as f64, cpu_s),
        contacts_per_grain: contacts as f64 / (steps.max(1) * n as u64) as f64,
        pairs_per_grain: pairs as f64 / (steps.max(1) * n as u64) as f64,
        bytes_per_grain: sim.heap_bytes() as f64 / n as f64,
        broad_phase_s: pt.broad_phase_s,
        laws_s: pt.laws_s,
        integration_s: pt.integration_s,
        rebuilds: sim.rebuilds() - rebuilds0,
        dt_s: (sim.time() - time0) / steps.max(1) as f64,
        compaction_steps: rec.dem_steps,
        compaction_wall_s,
        void_ratio: measures::void_ratio(&sim),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cpu_time_below_the_clock_resolution_gives_no_rate_and_valid_json() {
        assert_eq!(rate_per_cpu_s(1e6, Some(0.0)), None);
        assert_eq!(rate_per_cpu_s(1e6, None), None);
        assert_eq!(rate_per_cpu_s(1e6, Some(0.5)), Some(2e6));
        let r = BenchReport {
            grains: 10,
            law: "hm".into(),
            machine_code: "portable".into(),
            steps: 1,
            wall_s: 1e-6,
            grain_steps_per_s: 1e7,
            cpu_s: Some(0.0),
            grain_steps_per_cpu_s: rate_per_cpu_s(10.0, Some(0.0)),
            contacts_per_grain: 0.0,
            pairs_per_grain: 0.0,
            bytes_per_grain: 0.0,
            broad_phase_s: 0.0,
            laws_s: 0.0,
            integration_s: 0.0,
            rebuilds: 0,
            dt_s: 1e-4,
            compaction_steps: 0,
            compaction_wall_s: 0.0,
            void_ratio: 0.6,
        };
        let v: serde_json::Value = serde_json::from_str(&r.to_json()).expect("valid JSON");
        assert!(v["grain_steps_per_cpu_s"].is_null());
    }
}
