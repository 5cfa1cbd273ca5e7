//! Reading the shared rig file (TOML) with errors that name the file and
//! the key: firmware-model's `RigFile` (the rig and the plant) and, from the
//! same text, hil-sim's `[faults]` section.

use std::path::Path;

use anyhow::{Context, Result};
use firmware_model::plant::Fidelity;
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::{FaultConfig, FaultsSection};

/// Reads and validates a rig file (the Fig. 11 rig when `path` is `None`),
/// with the fidelity overridden when `fidelity` is given. The `[faults]`
/// section is checked too, but only [`load_with_faults`] returns it.
pub fn load(path: Option<&Path>, fidelity: Option<Fidelity>) -> Result<RigFile> {
    Ok(load_with_faults(path, fidelity)?.0)
}

/// As [`load`], with the rig file's `[faults]` section
/// ([`FaultConfig::NONE`] without a file).
pub fn load_with_faults(
    path: Option<&Path>,
    fidelity: Option<Fidelity>,
) -> Result<(RigFile, FaultConfig)> {
    let (mut file, faults) = match path {
        None => (RigFile::FIG11, FaultConfig::NONE),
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
    Ok((file, faults))
}

/// Parses and validates rig-file text: the rig and plant sections, then
/// `[faults]`.
pub fn parse(text: &str) -> Result<(RigFile, FaultConfig)> {
    let file: RigFile = toml_document(text)?;
    file.validate()?;
    let faults = toml_document::<FaultsSection>(text)?.faults;
    faults.validate()?;
    faults.validate_for(&file.hydraulics)?;
    Ok((file, faults))
}

/// `text` as a `T`, with toml's message (line, column, key) as the error.
fn toml_document<T: serde::de::DeserializeOwned>(text: &str) -> Result<T> {
    toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))
}

#[cfg(test)]
mod tests {
    use super::*;

    use firmware_model::rig_file::FIG11_TOML as FIG11;
    use hil_sim::fault_config::{ErrorFrameKind, SilentNodes};

    #[test]
    fn faults_section_parses_with_defaults() {
        let text = format!(
            "{FIG11}\n[faults]\ndrop_fraction = 0.25\nsilent_after_s = 2.5\nsilent_nodes = \"sensor\"\n\
             error_frame_kind = \"bus_off\"\n"
        );
        let (_, faults) = parse(&text).unwrap();
        assert_eq!(faults.drop_fraction, 0.25);
        assert_eq!(faults.silent_after_s, Some(2.5));
        assert_eq!(faults.silent_nodes, SilentNodes::Sensor);
        assert_eq!(faults.error_frame_kind, ErrorFrameKind::BusOff);
        assert_eq!(faults.freeze_position_after_s, None);
        assert_eq!(faults.delay_s, 0.0);
        let (_, none) = parse(FIG11).unwrap();
        assert_eq!(none, FaultConfig::NONE);
    }

    #[test]
    fn both_spellings_of_the_error_frame_kind() {
        for (text, kind) in [
            ("bus-off", ErrorFrameKind::BusOff),
            ("bus_off", ErrorFrameKind::BusOff),
            ("error-passive", ErrorFrameKind::ErrorPassive),
            ("error_passive", ErrorFrameKind::ErrorPassive),
        ] {
            let doc = format!("{FIG11}\n[faults]\nerror_frame_kind = \"{text}\"\n");
            assert_eq!(parse(&doc).unwrap().1.error_frame_kind, kind, "{text}");
        }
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

    #[test]
    fn unknown_sections_are_still_rejected() {
        let text = format!("{FIG11}\n[fault]\ndrop_fraction = 0.25\n");
        let err = format!("{:#}", parse(&text).unwrap_err());
        assert!(err.contains("fault"), "{err}");
    }
}
