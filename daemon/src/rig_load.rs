//! Loading the shared rig file (TOML) with errors that name the file, the
//! key and the allowed range.

use std::path::Path;

use anyhow::{Context, Result};
use firmware_model::rig_file::RigFile;

/// Reads and validates a rig file, or returns the built-in Fig. 11 rig when
/// `path` is `None`.
pub fn load(path: Option<&Path>) -> Result<RigFile> {
    let Some(path) = path else {
        return Ok(RigFile::FIG11);
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading rig file {}", path.display()))?;
    parse(&text).with_context(|| format!("in rig file {}", path.display()))
}

/// Parses and validates rig-file text. A `[faults]` section (hil-sim's) is
/// accepted and ignored, so one file serves both binaries.
pub fn parse(text: &str) -> Result<RigFile> {
    let file: RigFile =
        toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))?;
    file.validate()?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    use firmware_model::rig_file::FIG11_TOML as FIG11;

    #[test]
    fn parses_the_documented_example() {
        let rig = parse(FIG11).unwrap();
        assert!((rig.hydraulics.supply_pressure_pa - 1.96133e6).abs() < 1.0);
    }

    #[test]
    fn a_faults_section_is_accepted_unread() {
        let text = format!("{FIG11}\n[faults]\ndrop_fraction = 0.25\nsilent_nodes = \"sensor\"\n");
        assert_eq!(parse(&text).unwrap(), parse(FIG11).unwrap());
    }

    #[test]
    fn unknown_key_is_named() {
        let text = FIG11.replace("friction_n", "fricton_n");
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(err.contains("fricton_n"), "{err}");
    }

    #[test]
    fn out_of_range_value_is_named() {
        let text = FIG11.replace("piston_area_m2 = 1.374e-4", "piston_area_m2 = -1.0");
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(err.contains("piston_area_m2"), "{err}");
    }
}
