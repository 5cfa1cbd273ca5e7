//! Reading the shared rig file (TOML) with errors that name the file and
//! the key.

use std::path::Path;

use anyhow::{Context, Result};
use firmware_model::plant::Fidelity;
use firmware_model::rig_file::RigFile;

/// Reads and validates a rig file (the Fig. 11 rig when `path` is `None`),
/// with the fidelity overridden when `fidelity` is given.
pub fn load(path: Option<&Path>, fidelity: Option<Fidelity>) -> Result<RigFile> {
    let mut file = match path {
        None => RigFile::FIG11,
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading rig file {}", path.display()))?;
            parse(&text).with_context(|| format!("in rig file {}", path.display()))?
        }
    };
    if let Some(f) = fidelity {
        file.plant.fidelity = f;
        file.validate()
            .context("the rig file with the --fidelity given")?;
    }
    Ok(file)
}

/// Parses and validates rig-file text.
pub fn parse(text: &str) -> Result<RigFile> {
    Ok(RigFile::from_toml(text)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    use firmware_model::rig_file::FIG11_TOML as FIG11;

    #[test]
    fn faults_section_parses_with_defaults() {
        let text = format!(
            "{FIG11}\n[faults]\ndrop_fraction = 0.25\nsilent_after_s = 2.5\nsilent_nodes = \"sensor\"\n\
             error_frame_kind = \"bus_off\"\n"
        );
        let file = parse(&text).unwrap();
        assert_eq!(file.faults.drop_fraction, 0.25);
        assert_eq!(file.faults.silent_after_s, Some(2.5));
        assert_eq!(
            file.faults.silent_nodes,
            firmware_model::rig_file::SilentNodes::Sensor
        );
        assert_eq!(file.faults.freeze_position_after_s, None);
        assert_eq!(file.faults.delay_s, 0.0);
    }

    #[test]
    fn bad_fault_keys_are_named() {
        let text = format!("{FIG11}\n[faults]\ndrop_fracton = 0.25\n");
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(err.contains("drop_fracton"), "{err}");
        let text = format!("{FIG11}\n[faults]\ncorrupt_fraction = 2.0\n");
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(err.contains("faults.corrupt_fraction"), "{err}");
    }
}
