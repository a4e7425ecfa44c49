//! Micro-parameters in domain words, the law choice and the engine settings.

/// Which contact law a simulation uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LawKind {
    /// Classical linear law with rolling/twisting resistance (YADE `CohFrictMat` without
    /// cohesion, `Law2_ScGeom6D_CohFrictPhys_CohesionMoment`).
    Cl,
    /// Hertz-Mindlin with rolling/twisting resistance (YADE `Ip2_FrictMat_FrictMat_MindlinPhys`,
    /// `Law2_ScGeom_MindlinPhys_Mindlin(includeMoment=True)`).
    Hm,
}

impl LawKind {
    /// Short lower-case name (`cl`, `hm`), as used in pipeline.yaml and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            LawKind::Cl => "cl",
            LawKind::Hm => "hm",
        }
    }

    /// Parses `cl` / `hm` (any case).
    pub fn parse(s: &str) -> Result<LawKind, String> {
        match s.to_ascii_lowercase().as_str() {
            "cl" => Ok(LawKind::Cl),
            "hm" => Ok(LawKind::Hm),
            other => Err(format!(
                "unknown contact law '{other}': expected 'cl' or 'hm'"
            )),
        }
    }

    /// Stable integer code used in snapshots.
    pub fn code(self) -> i64 {
        match self {
            LawKind::Cl => 1,
            LawKind::Hm => 2,
        }
    }

    /// Inverse of [`LawKind::code`].
    pub fn from_code(c: i64) -> Option<LawKind> {
        match c {
            1 => Some(LawKind::Cl),
            2 => Some(LawKind::Hm),
            _ => None,
        }
    }
}

/// How the Hertz-Mindlin law turns `beta_m`/`eta_m` into a moment law. (CL has one meaning.)
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum MomentMode {
    /// demcal's default, the same definition as CL and the paper: rolling and twisting
    /// stiffness `beta_m ks R1 R2` (ks the current Mindlin tangential stiffness), both moments
    /// capped at `eta_m min(R1, R2) Fn`. `beta_m` and `eta_m` are dimensionless in both laws.
    #[default]
    Scaled,
    /// YADE's Mindlin law as the authors ran it: `krot = ktwist = beta_m` taken as absolute
    /// stiffnesses [N m/rad], bending moment capped at `eta_m (R1 + R2)/2 Fn` (no cap when
    /// `eta_m = 0`), twisting moment never capped (`Law2_ScGeom_MindlinPhys_Mindlin::go`).
    YadeCompatible,
}

impl MomentMode {
    /// Stable integer code used in snapshots.
    pub fn code(self) -> i64 {
        match self {
            MomentMode::Scaled => 1,
            MomentMode::YadeCompatible => 2,
        }
    }

    /// Inverse of [`MomentMode::code`].
    pub fn from_code(c: i64) -> Option<MomentMode> {
        match c {
            1 => Some(MomentMode::Scaled),
            2 => Some(MomentMode::YadeCompatible),
            _ => None,
        }
    }
}

/// The densest void ratio friction reduction can compact a random sphere packing to is above
/// random close packing: solid fraction 0.64 to 0.66 (e = 0.52 to 0.56) for gradings like the
/// scaled Toyoura one. Below this bound the preparation can only end short of its target.
pub const MIN_VOID_RATIO: f64 = 0.45;

/// The micro-parameters: the paper's five, the cohesion of the bonds, and the initial state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MicroParams {
    /// Particle Young's modulus Ec [Pa].
    pub young_pa: f64,
    /// CL: ratio ks/kn (YADE `FrictMat.poisson` as CL reads it); HM: true Poisson ratio.
    pub poisson: f64,
    /// Rolling/twisting stiffness factor beta_m (meaning per law and [`MomentMode`]).
    pub rolling_stiffness: f64,
    /// Rolling/twisting strength factor eta_m (meaning per law and [`MomentMode`]).
    pub rolling_strength: f64,
    /// Intergranular friction angle mu [deg]; |Ft| <= tan(mu) Fn.
    pub friction_deg: f64,
    /// Cohesion C [Pa] of the fragile bonds formed on the contacts present at the end of the
    /// isotropic compaction ([`crate::dem::contacts::Bond`]); 0: none (the paper's model).
    pub cohesion_pa: f64,
    /// Void ratio the specimen is prepared to before its isotropic compaction, from the
    /// packing by the authors' friction reduction with this material
    /// ([`crate::dem::triaxial::prepare_void_ratio`]); None: the packing as it is (the paper's
    /// model).
    pub initial_void_ratio: Option<f64>,
    /// Friction angle between the grains and the platens [deg] when the specimen stands
    /// between rigid walls ([`crate::dem::walls::Walls`]); 0: smooth platens.
    pub platen_friction_deg: f64,
    /// Rolling strength eta_w of the grains against the platens between rigid walls (the
    /// meaning of eta_m, with the grains' beta_m as the rolling stiffness): angular grains
    /// resist rolling on a flat platen too. 0: no rolling resistance at the walls.
    pub wall_rolling_strength: f64,
}

impl MicroParams {
    /// The authors' HM posterior at 0.2 MPa, 1000 grains (`TriaxHM.py`, RESULTS.md).
    pub const YADE_HM: MicroParams = MicroParams {
        young_pa: 4.12e9,
        poisson: 0.064,
        rolling_stiffness: 0.148,
        rolling_strength: 0.202,
        friction_deg: 30.387,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    };

    /// The defaults of the authors' CL script (`mcTriaxCL.py`, RESULTS.md).
    pub const YADE_CL: MicroParams = MicroParams {
        young_pa: 4.0e9,
        poisson: 0.33,
        rolling_stiffness: 0.13,
        rolling_strength: 0.13,
        friction_deg: 29.0,
        cohesion_pa: 0.0,
        initial_void_ratio: None,
        platen_friction_deg: 0.0,
        wall_rolling_strength: 0.0,
    };

    /// Checks the ranges each law accepts; the message names the parameter and the range.
    pub fn validate(&self, law: LawKind) -> Result<(), String> {
        let finite = [
            ("young_pa", self.young_pa),
            ("poisson", self.poisson),
            ("rolling_stiffness", self.rolling_stiffness),
            ("rolling_strength", self.rolling_strength),
            ("friction_deg", self.friction_deg),
            ("cohesion_pa", self.cohesion_pa),
        ];
        for (name, v) in finite {
            if !v.is_finite() {
                return Err(format!("{name} must be finite, got {v}"));
            }
        }
        if self.young_pa <= 0.0 {
            return Err(format!("young_pa must be > 0, got {}", self.young_pa));
        }
        match law {
            LawKind::Cl => {
                if self.poisson < 0.0 {
                    return Err(format!(
                        "CL poisson (ks/kn) must be >= 0, got {}",
                        self.poisson
                    ));
                }
            }
            LawKind::Hm => {
                if !(0.0..0.5).contains(&self.poisson) {
                    return Err(format!(
                        "HM poisson ratio must be in [0, 0.5), got {}",
                        self.poisson
                    ));
                }
            }
        }
        if self.rolling_stiffness < 0.0 {
            return Err(format!(
                "rolling_stiffness (beta_m) must be >= 0, got {}",
                self.rolling_stiffness
            ));
        }
        if self.rolling_strength < 0.0 {
            return Err(format!(
                "rolling_strength (eta_m) must be >= 0, got {}",
                self.rolling_strength
            ));
        }
        if self.cohesion_pa < 0.0 {
            return Err(format!(
                "cohesion_pa must be >= 0, got {}",
                self.cohesion_pa
            ));
        }
        if let Some(e) = self.initial_void_ratio {
            if !(e.is_finite() && e >= MIN_VOID_RATIO) {
                return Err(format!(
                    "initial_void_ratio must be a void ratio of at least {MIN_VOID_RATIO}, got {e}"
                ));
            }
        }
        if !(self.wall_rolling_strength.is_finite() && self.wall_rolling_strength >= 0.0) {
            return Err(format!(
                "wall_rolling_strength (eta_w) must be >= 0, got {}",
                self.wall_rolling_strength
            ));
        }
        if !(0.0..90.0).contains(&self.platen_friction_deg) {
            return Err(format!(
                "platen_friction_deg must be in [0, 90), got {}",
                self.platen_friction_deg
            ));
        }
        if !(0.0..90.0).contains(&self.friction_deg) {
            return Err(format!(
                "friction_deg must be in [0, 90), got {}",
                self.friction_deg
            ));
        }
        Ok(())
    }
}

/// Engine settings that are not calibrated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Cundall local non-viscous damping coefficient (YADE `NewtonIntegrator.damping`).
    pub damping: f64,
    /// Grain material density [kg/m3] before scaling.
    pub grain_density_kg_m3: f64,
    /// Density scaling factor applied to the masses (the authors: 1000).
    pub density_scaling: f64,
    /// Safety factor on the critical time step (YADE `timestepSafetyCoefficient`).
    pub timestep_safety: f64,
    /// Time step update interval in steps (YADE `timeStepUpdateInterval`).
    pub timestep_interval: u32,
    /// Verlet skin as a fraction of the mean grain radius.
    pub skin_ratio: f64,
    /// YADE's `avoidGranularRatcheting` relative velocity (on by default in YADE).
    pub prevent_ratcheting: bool,
    /// Track the energy terms (kinetic, elastic, dissipated, boundary work) at every step.
    pub track_energy: bool,
    /// Measure the time spent in broad phase, contact laws and integration.
    pub profile: bool,
}

impl Default for Settings {
    fn default() -> Settings {
        Settings {
            damping: 0.2,
            grain_density_kg_m3: 2650.0,
            density_scaling: 1000.0,
            timestep_safety: 0.8,
            timestep_interval: 1,
            skin_ratio: 0.1,
            prevent_ratcheting: true,
            track_energy: false,
            profile: false,
        }
    }
}

impl Settings {
    /// Checks the settings; the message names the setting and the range.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..1.0).contains(&self.damping) {
            return Err(format!("damping must be in [0, 1), got {}", self.damping));
        }
        if !(self.grain_density_kg_m3 > 0.0 && self.grain_density_kg_m3.is_finite()) {
            return Err(format!(
                "grain density must be > 0, got {}",
                self.grain_density_kg_m3
            ));
        }
        if !(self.density_scaling > 0.0 && self.density_scaling.is_finite()) {
            return Err(format!(
                "density scaling must be > 0, got {}",
                self.density_scaling
            ));
        }
        if !(self.timestep_safety > 0.0 && self.timestep_safety.is_finite()) {
            return Err(format!(
                "time step safety factor must be > 0, got {}",
                self.timestep_safety
            ));
        }
        if self.timestep_interval == 0 {
            return Err("time step update interval must be >= 1".into());
        }
        if !(self.skin_ratio > 0.0 && self.skin_ratio <= 1.0) {
            return Err(format!(
                "skin ratio must be in (0, 1], got {}",
                self.skin_ratio
            ));
        }
        Ok(())
    }

    /// Scaled density actually given to the grains [kg/m3].
    pub fn scaled_density(&self) -> f64 {
        self.grain_density_kg_m3 * self.density_scaling
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_parameter_sets_are_valid_and_bad_ones_are_named() {
        assert!(MicroParams::YADE_HM.validate(LawKind::Hm).is_ok());
        assert!(MicroParams::YADE_CL.validate(LawKind::Cl).is_ok());
        let mut p = MicroParams::YADE_HM;
        p.poisson = 0.6;
        assert!(p.validate(LawKind::Hm).unwrap_err().contains("poisson"));
        assert!(p.validate(LawKind::Cl).is_ok(), "CL reads poisson as ks/kn");
        p.friction_deg = f64::NAN;
        assert!(p
            .validate(LawKind::Cl)
            .unwrap_err()
            .contains("friction_deg"));
        assert!(LawKind::parse("HM").is_ok() && LawKind::parse("xx").is_err());
        assert!(Settings::default().validate().is_ok());
    }
}
