//! `--record FILE.mcap`: the per-cycle records in an MCAP file (indexed,
//! zstd-compressed chunks), which Foxglove and PlotJuggler open: channel
//! `/servod/cycle` with a JSON schema, one message per cycle carrying every
//! field of the CSV record, log time the cycle's scheduled time on the
//! wall clock (ns since the Unix epoch), and the online model estimate
//! (`[model_tracking]`) as it stood after the cycle; metadata records `servod.config`
//! (the configuration file as given), `servod.schedule` and
//! `servod.reference`. On a CAN interface also channel `/servod/can`:
//! every frame on the bus, sent and received (see
//! [`crate::run::frame_recorder`]), one JSON message each, log time the
//! kernel's receive time; on `--loopback` that channel is absent. Written
//! by the supervisor, never the loop.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use firmware_model::control::tracking::Estimate;
use serde::{Deserialize, Serialize};

use crate::run::frame_recorder::SeenFrame;
use crate::run::rt::TimedRecord;

/// The wall clock now, ns since the Unix epoch (0 before it).
pub fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The per-cycle channel's topic.
pub const CYCLE_TOPIC: &str = "/servod/cycle";

/// The JSON schema of a cycle message: the CSV record's columns.
const CYCLE_SCHEMA: &str = r#"{
  "title": "servod.Cycle",
  "description": "One control cycle of servod run, as a row of its CSV record",
  "type": "object",
  "properties": {
    "time_s": {"type": "number", "description": "scheduled time since the loop started, s"},
    "cycle": {"type": "integer"},
    "sync_counter": {"type": "integer"},
    "state": {"type": "integer", "description": "controller_status.state"},
    "reference_m": {"type": "number"},
    "position_m": {"type": ["number", "null"], "description": "null: no position that cycle"},
    "spool_m": {"type": ["number", "null"]},
    "spool_demand_m": {"type": "number"},
    "current_a": {"type": "number"},
    "dither_sign": {"type": "number"},
    "gain_a_per_m": {"type": "number"},
    "wakeup_latency_us": {"type": "number"},
    "receive_latency_us": {"type": "number", "description": "negative: no feedback"},
    "compute_us": {"type": "number"},
    "model_kv_per_s": {"type": ["number", "null"], "description": "online estimate of K_v (with dither K_v alpha), 1/s; null: none yet"},
    "model_kv_std_per_s": {"type": ["number", "null"], "description": "its standard deviation, 1/s"},
    "model_tv_s": {"type": ["number", "null"], "description": "online estimate of T_v (with dither T_v beta), s; null: unresolved or none yet"},
    "model_tv_std_s": {"type": ["number", "null"], "description": "its standard deviation, s"},
    "model_samples": {"type": ["integer", "null"], "description": "samples in the estimate"}
  },
  "required": ["time_s", "cycle", "sync_counter", "state", "reference_m", "position_m", "spool_m",
               "spool_demand_m", "current_a", "dither_sign", "gain_a_per_m", "wakeup_latency_us",
               "receive_latency_us", "compute_us"]
}"#;

/// The CAN frame channel's topic.
pub const FRAME_TOPIC: &str = "/servod/can";

/// The JSON schema of a frame message.
const FRAME_SCHEMA: &str = r#"{
  "title": "servod.CanFrame",
  "description": "One CAN frame seen on the interface (sent or received)",
  "type": "object",
  "properties": {
    "id": {"type": "integer", "description": "11- or 29-bit identifier; error frame: its class bits"},
    "extended": {"type": "boolean"},
    "rtr": {"type": "boolean"},
    "error_frame": {"type": "boolean"},
    "dlc": {"type": "integer"},
    "data": {"type": "string", "description": "the data bytes, hex"},
    "t_ns": {"type": "integer", "description": "kernel receive time, ns since the Unix epoch"}
  },
  "required": ["id", "extended", "rtr", "error_frame", "dlc", "data", "t_ns"]
}"#;

/// One frame message.
#[derive(Serialize)]
struct FrameMessage<'a> {
    id: u32,
    extended: bool,
    rtr: bool,
    error_frame: bool,
    dlc: u8,
    data: &'a str,
    t_ns: u64,
}

/// One message (serde_json writes NaN as null).
#[derive(Serialize, Deserialize)]
struct Cycle {
    time_s: f64,
    cycle: u64,
    sync_counter: u8,
    state: u8,
    reference_m: f64,
    #[serde(deserialize_with = "null_is_nan")]
    position_m: f64,
    #[serde(deserialize_with = "null_is_nan")]
    spool_m: f64,
    spool_demand_m: f64,
    current_a: f64,
    dither_sign: f64,
    gain_a_per_m: f64,
    wakeup_latency_us: f64,
    receive_latency_us: f64,
    compute_us: f64,
    /// The model estimate (absent in records written before it was
    /// recorded: read as none).
    #[serde(default)]
    model_kv_per_s: Option<f64>,
    #[serde(default)]
    model_kv_std_per_s: Option<f64>,
    #[serde(default)]
    model_tv_s: Option<f64>,
    #[serde(default)]
    model_tv_std_s: Option<f64>,
    #[serde(default)]
    model_samples: Option<u64>,
}

impl Cycle {
    /// The estimate the message carries, if whole.
    fn model(&self) -> Option<Estimate> {
        Some(Estimate {
            kv_per_s: self.model_kv_per_s?,
            kv_std_per_s: self.model_kv_std_per_s?,
            tv_s: self.model_tv_s,
            tv_std_s: self.model_tv_std_s.unwrap_or(0.0),
            samples: self.model_samples?,
        })
    }
}

/// An MCAP record being written.
pub struct McapRecord {
    writer: mcap::Writer<BufWriter<File>>,
    channel: u16,
    sequence: u32,
    /// Wall clock of the loop's time 0, ns since the epoch.
    epoch_ns: u64,
    path: PathBuf,
    rows: u64,
    /// The frame channel, once added; its sequence.
    frames: Option<(u16, u32)>,
}

impl McapRecord {
    /// Creates `path` with its channel and schema: replacing a file there,
    /// or with `new_only` refusing to (an `AlreadyExists` I/O error).
    /// `epoch_ns` is the wall clock of the loop's time 0 ([`wall_clock_ns`]
    /// when the loop started), so that a record started later has the same
    /// log times as one started with the loop.
    pub fn create(path: &Path, new_only: bool, epoch_ns: u64) -> Result<McapRecord> {
        let context = || format!("creating record file {}", path.display());
        let file = if new_only {
            File::create_new(path)
        } else {
            File::create(path)
        }
        .with_context(context)?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("servod ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .with_context(context)?;
        let schema = writer
            .add_schema("servod.Cycle", "jsonschema", CYCLE_SCHEMA.as_bytes())
            .with_context(context)?;
        let channel = writer
            .add_channel(schema, CYCLE_TOPIC, "json", &BTreeMap::new())
            .with_context(context)?;
        Ok(McapRecord {
            writer,
            channel,
            sequence: 0,
            epoch_ns,
            path: path.to_path_buf(),
            rows: 0,
            frames: None,
        })
    }

    /// Adds a metadata record `name` (e.g. `servod.config`).
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<()> {
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: name.to_string(),
                metadata: entries,
            })
            .with_context(|| format!("writing record file {}", self.path.display()))
    }

    /// Writes one cycle and the model estimate after it.
    pub fn write(&mut self, r: &TimedRecord, model: Option<&Estimate>) -> Result<()> {
        let rec = &r.record;
        let message = Cycle {
            time_s: r.time_s,
            cycle: rec.cycle,
            sync_counter: rec.sync_counter,
            state: rec.state,
            reference_m: rec.reference_m,
            position_m: rec.position_m,
            spool_m: rec.spool_m,
            spool_demand_m: rec.spool_demand_m,
            current_a: rec.current_a,
            dither_sign: rec.dither_sign,
            gain_a_per_m: rec.gain_a_per_m,
            wakeup_latency_us: r.wakeup_latency_ns as f64 / 1000.0,
            receive_latency_us: r.receive_latency_ns as f64 / 1000.0,
            compute_us: r.compute_ns as f64 / 1000.0,
            model_kv_per_s: model.map(|e| e.kv_per_s),
            model_kv_std_per_s: model.map(|e| e.kv_std_per_s),
            model_tv_s: model.and_then(|e| e.tv_s),
            model_tv_std_s: model.and_then(|e| e.tv_s.map(|_| e.tv_std_s)),
            model_samples: model.map(|e| e.samples),
        };
        // Numbers only: serde_json cannot fail on them.
        let data = serde_json::to_vec(&message).expect("a cycle serializes");
        let log_time = self.epoch_ns + (r.time_s.max(0.0) * 1e9) as u64;
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: self.channel,
                    sequence: self.sequence,
                    log_time,
                    publish_time: log_time,
                },
                &data,
            )
            .with_context(|| format!("writing record file {}", self.path.display()))?;
        self.rows += 1;
        Ok(())
    }

    /// Adds the frame channel [`FRAME_TOPIC`].
    pub fn add_frame_channel(&mut self) -> Result<()> {
        let context = || format!("writing record file {}", self.path.display());
        let schema = self
            .writer
            .add_schema("servod.CanFrame", "jsonschema", FRAME_SCHEMA.as_bytes())
            .with_context(context)?;
        let channel = self
            .writer
            .add_channel(schema, FRAME_TOPIC, "json", &BTreeMap::new())
            .with_context(context)?;
        self.frames = Some((channel, 0));
        Ok(())
    }

    /// Writes one frame (nothing before [`add_frame_channel`](Self::add_frame_channel)).
    pub fn write_frame(&mut self, f: &SeenFrame) -> Result<()> {
        let Some((channel, sequence)) = self.frames.as_mut() else {
            return Ok(());
        };
        *sequence = sequence.wrapping_add(1);
        let mut hex = String::with_capacity(16);
        for b in &f.data[..usize::from(f.dlc.min(8))] {
            use std::fmt::Write as _;
            // Writing into a String cannot fail.
            let _ = write!(hex, "{b:02x}");
        }
        let message = FrameMessage {
            id: f.id,
            extended: f.extended,
            rtr: f.rtr,
            error_frame: f.error_frame,
            dlc: f.dlc,
            data: &hex,
            t_ns: f.t_ns,
        };
        // Numbers, booleans and a hex string: serde_json cannot fail.
        let data = serde_json::to_vec(&message).expect("a frame serializes");
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: *channel,
                    sequence: *sequence,
                    log_time: f.t_ns,
                    publish_time: f.t_ns,
                },
                &data,
            )
            .with_context(|| format!("writing record file {}", self.path.display()))
    }

    /// Ends the current chunk, so that what is written is on disk.
    pub fn flush(&mut self) -> Result<()> {
        self.writer
            .flush()
            .with_context(|| format!("flushing record file {}", self.path.display()))
    }

    /// Writes the summary and index and closes the file; the rows written.
    pub fn finish(mut self) -> Result<(PathBuf, u64)> {
        self.writer
            .finish()
            .with_context(|| format!("finishing record file {}", self.path.display()))?;
        Ok((self.path, self.rows))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether `path` names an MCAP record (by its extension).
    pub fn is_mcap(path: &Path) -> bool {
        path.extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
    }
}

/// `null` (how NaN was written) read back as NaN.
fn null_is_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The cycles of the MCAP record at `path` (channel [`CYCLE_TOPIC`]), in
/// file order, each with the model estimate recorded after it.
pub fn read_cycles(path: &Path) -> Result<Vec<(TimedRecord, Option<Estimate>)>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut cycles = Vec::new();
    for message in mcap::MessageStream::new(&bytes)
        .with_context(|| format!("{}: not an MCAP file", path.display()))?
    {
        let message = message
            .with_context(|| format!("{}: not an MCAP file, or a broken one", path.display()))?;
        if message.channel.topic != CYCLE_TOPIC {
            continue;
        }
        let c: Cycle = serde_json::from_slice(&message.data).with_context(|| {
            format!(
                "{}: message {} on {CYCLE_TOPIC} is not a servod cycle",
                path.display(),
                message.sequence
            )
        })?;
        let us_to_ns = |us: f64| (us * 1000.0).round() as i64;
        let model = c.model();
        let record = TimedRecord {
            record: firmware_model::control::cycle::CycleRecord {
                cycle: c.cycle,
                sync_counter: c.sync_counter,
                state: c.state,
                reference_m: c.reference_m,
                position_m: c.position_m,
                spool_m: c.spool_m,
                spool_demand_m: c.spool_demand_m,
                current_a: c.current_a,
                dither_sign: c.dither_sign,
                gain_a_per_m: c.gain_a_per_m,
            },
            time_s: c.time_s,
            wakeup_latency_ns: us_to_ns(c.wakeup_latency_us),
            receive_latency_ns: us_to_ns(c.receive_latency_us),
            compute_ns: us_to_ns(c.compute_us).max(0) as u64,
            overrun: false,
        };
        cycles.push((record, model));
    }
    if cycles.is_empty() {
        anyhow::bail!(
            "{}: no {CYCLE_TOPIC} messages (not a servod record?)",
            path.display()
        );
    }
    Ok(cycles)
}

/// The MCAP record at `path` as the CSV `--record FILE.csv` writes.
pub fn to_csv(path: &Path) -> Result<String> {
    let mut out = Vec::new();
    std::io::Write::write_all(&mut out, crate::run::telemetry::RECORD_HEADER.as_bytes())?;
    out.push(b'\n');
    for (r, model) in read_cycles(path)? {
        crate::run::telemetry::write_csv_row(&mut out, &r, model.as_ref())?;
    }
    // Only ASCII digits, signs, points and commas were written.
    Ok(String::from_utf8(out).expect("ASCII"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_estimate_is_read_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.mcap");
        let mut m = McapRecord::create(&path, false, 0).unwrap();
        let row = |cycle| TimedRecord {
            record: firmware_model::control::cycle::CycleRecord {
                cycle,
                position_m: 1e-3,
                spool_m: 0.0,
                ..Default::default()
            },
            time_s: cycle as f64 * 1e-3,
            ..Default::default()
        };
        let resolved = Estimate {
            kv_per_s: 32.5,
            kv_std_per_s: 0.25,
            tv_s: Some(2.5e-3),
            tv_std_s: 0.125e-3,
            samples: 700,
        };
        let unresolved = Estimate {
            tv_s: None,
            tv_std_s: 0.0,
            ..resolved
        };
        m.write(&row(0), None).unwrap();
        m.write(&row(1), Some(&unresolved)).unwrap();
        m.write(&row(2), Some(&resolved)).unwrap();
        m.finish().unwrap();
        let models: Vec<_> = read_cycles(&path)
            .unwrap()
            .into_iter()
            .map(|(_, e)| e)
            .collect();
        assert_eq!(models, [None, Some(unresolved), Some(resolved)]);
        // The CSV export carries them in its three model columns.
        let csv = to_csv(&path).unwrap();
        let ends: Vec<_> = csv
            .lines()
            .skip(1)
            .map(|l| l.splitn(15, ',').nth(14).unwrap().to_string())
            .collect();
        assert_eq!(ends, [",,", "32.5000,0.2500,", "32.5000,0.2500,0.0025000"]);
    }

    #[test]
    fn a_frame_is_written_as_its_json_on_the_frame_channel() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.mcap");
        let mut m = McapRecord::create(&path, false, 0).unwrap();
        m.add_frame_channel().unwrap();
        let frame = SeenFrame {
            id: 0x190,
            extended: false,
            rtr: false,
            error_frame: false,
            dlc: 3,
            data: [0xde, 0xad, 0x01, 9, 9, 9, 9, 9],
            t_ns: 1_700_000_000_123_456_789,
        };
        m.write_frame(&frame).unwrap();
        m.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let messages: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(Result::unwrap)
            .filter(|msg| msg.channel.topic == FRAME_TOPIC)
            .collect();
        assert_eq!(messages.len(), 1);
        assert_eq!(messages[0].log_time, frame.t_ns);
        let v: serde_json::Value = serde_json::from_slice(&messages[0].data).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"id": 0x190, "extended": false, "rtr": false, "error_frame": false,
                               "dlc": 3, "data": "dead01", "t_ns": 1_700_000_000_123_456_789_u64})
        );
    }
}
