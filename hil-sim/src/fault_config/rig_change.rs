//! `[[faults.rig_changes]]` and `--rig-change KEY=VALUE@S`: the rig itself
//! changes at a plant time: a load of another mass is coupled on, the
//! supply pressure sags or recovers. The plant keeps its state (position,
//! velocity, spool); only the parameter changes. What servod's online
//! model tracking (`[model_tracking]`) must follow.

use firmware_model::rig::Rig;
use firmware_model::rig_file::KeyError;

use super::FaultConfigError;

/// Which rig parameter changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigKey {
    /// `hydraulics.load_mass_kg`.
    LoadMassKg,
    /// `hydraulics.supply_pressure_pa`.
    SupplyPressurePa,
}

impl RigKey {
    /// As the rig file writes it.
    pub fn name(self) -> &'static str {
        match self {
            RigKey::LoadMassKg => "load_mass_kg",
            RigKey::SupplyPressurePa => "supply_pressure_pa",
        }
    }
}

/// One change: `[[faults.rig_changes]]` of the rig file, `--rig-change
/// KEY=VALUE@S` on the command line.
///
/// ```toml
/// [[faults.rig_changes]]
/// key = "load_mass_kg"   # or "supply_pressure_pa"
/// value = 40.0           # the new value, in the key's unit
/// at_s = 3.0             # simulated time
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigChange {
    /// What changes.
    pub key: RigKey,
    /// Its new value (kg or Pa).
    pub value: f64,
    /// Simulated time of the change, s.
    pub at_s: f64,
}

impl RigChange {
    /// `rig` with this change.
    pub fn applied_to(&self, rig: &Rig) -> Rig {
        let mut r = *rig;
        match self.key {
            RigKey::LoadMassKg => r.load_mass_kg = self.value,
            RigKey::SupplyPressurePa => r.supply_pressure_pa = self.value,
        }
        r
    }

    /// Checks the time, and the value against `rig` (the changed rig must
    /// be valid: positive mass, a supply above the friction pressure …).
    pub fn validate(&self, rig: &Rig) -> Result<(), FaultConfigError> {
        KeyError::non_negative("faults.rig_changes.at_s", self.at_s)?;
        self.applied_to(rig)
            .validate()
            .map_err(|e| FaultConfigError::RigChange {
                key: self.key.name(),
                value: self.value,
                why: e.to_string(),
            })
    }
}

impl std::str::FromStr for RigChange {
    type Err = String;

    /// `KEY=VALUE@S`: `load_mass_kg=40@3`, `supply_pressure_pa=1.4e6@5.5`.
    fn from_str(text: &str) -> Result<Self, String> {
        let expected = || format!("`{text}`: expected KEY=VALUE@S, e.g. load_mass_kg=40@3");
        let (assignment, at) = text.split_once('@').ok_or_else(expected)?;
        let (key, value) = assignment.split_once('=').ok_or_else(expected)?;
        let key = match key {
            "load_mass_kg" => RigKey::LoadMassKg,
            "supply_pressure_pa" => RigKey::SupplyPressurePa,
            other => {
                return Err(format!(
                    "`{text}`: `{other}` is not a rig key that can change (load_mass_kg, supply_pressure_pa)"
                ))
            }
        };
        let value: f64 = value
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v > 0.0)
            .ok_or_else(|| format!("`{text}`: the value `{value}` is not a number > 0"))?;
        let at_s: f64 = at
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| format!("`{text}`: the time `{at}` is not a number of seconds >= 0"))?;
        Ok(RigChange { key, value, at_s })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_applies() {
        let c: RigChange = "load_mass_kg=40@3".parse().unwrap();
        assert_eq!(
            c,
            RigChange {
                key: RigKey::LoadMassKg,
                value: 40.0,
                at_s: 3.0
            }
        );
        assert_eq!(c.applied_to(&Rig::FIG11).load_mass_kg, 40.0);
        assert!(c.validate(&Rig::FIG11).is_ok());
        for bad in [
            "mass=40@3",
            "load_mass_kg=-1@3",
            "load_mass_kg=40",
            "load_mass_kg=40@x",
        ] {
            assert!(bad.parse::<RigChange>().is_err(), "{bad}");
        }
        // A supply below the friction pressure is no rig.
        let low: RigChange = "supply_pressure_pa=1e3@1".parse().unwrap();
        let e = low.validate(&Rig::FIG11).unwrap_err().to_string();
        assert!(e.contains("supply_pressure_pa"), "{e}");
    }
}
