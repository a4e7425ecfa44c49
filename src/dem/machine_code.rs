//! Which machine code runs the two hot loops of a DEM step (the force pass and the leapfrog):
//! the portable x86-64 baseline (SSE2), or the same source compiled for AVX2 where the
//! processor has it, chosen once per simulation at run time.
//!
//! Both give the same bytes. Rust keeps IEEE semantics: it never fuses `a * b + c` into an FMA
//! and never reassociates a sum, so AVX2 changes the instructions (three-operand VEX forms,
//! fewer register copies and spills), not the arithmetic. `dem::tests::machine_code` checks
//! it on a triaxial run; `demcal bench --portable-code` measures the difference
//! (`docs/performance.md`). FMA is deliberately not enabled: it would change results between
//! machines.

/// The machine code of the hot loops.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MachineCode {
    /// The x86-64 baseline (or whatever the target's baseline is elsewhere).
    Portable,
    /// Compiled with AVX2 enabled; only ever chosen where the processor reports AVX2.
    Avx2,
}

impl MachineCode {
    /// The best this processor runs.
    pub fn detect() -> MachineCode {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                return MachineCode::Avx2;
            }
        }
        MachineCode::Portable
    }

    /// The name in reports (`demcal bench`).
    pub fn name(self) -> &'static str {
        match self {
            MachineCode::Portable => "portable",
            MachineCode::Avx2 => "avx2",
        }
    }
}
