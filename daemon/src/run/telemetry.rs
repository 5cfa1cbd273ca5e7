//! The consumer side of the real-time thread's record ring: the `--record`
//! CSV, latency histograms, tracking error, the online model estimate
//! (`control::tracking`), state-change logs. Runs on the supervisor
//! thread, never on the real-time one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use firmware_model::control::tracking::{Estimate, Tracker};
use firmware_model::protocol::ControllerState;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::run::frame_recorder::FrameRecorder;
use crate::run::mcap_record::McapRecord;
use crate::run::rt::TimedRecord;

/// Percentiles of one latency, µs.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
    /// Samples.
    pub count: u64,
}

fn percentiles(h: &Histogram<u64>) -> Percentiles {
    let us = |ns: u64| ns as f64 / 1000.0;
    Percentiles {
        p50: us(h.value_at_quantile(0.5)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
        count: h.len(),
    }
}

/// Tracking error while active, m.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
pub struct Tracking {
    /// Root mean square of reference − position.
    pub rms_m: f64,
    /// Largest |reference − position|.
    pub max_abs_m: f64,
    /// Active cycles with a position.
    pub samples: u64,
}

/// The online model estimate (`[model_tracking]`), as status, summary and
/// metrics show it.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct ModelFigures {
    /// Estimated K_v (with dither K_v α), 1/s.
    pub kv_per_s: f64,
    /// Its standard deviation, 1/s.
    pub kv_std_per_s: f64,
    /// Estimated T_v (with dither T_v β), s; `null` where the loop rate
    /// does not resolve it.
    pub tv_s: Option<f64>,
    /// Its standard deviation, s (0 when unresolved).
    pub tv_std_s: f64,
    /// Cycles used so far.
    pub samples: u64,
    /// The estimate differs from the running schedule by more than
    /// `model_tracking.drift_fraction`.
    pub drifted: bool,
    /// Fewer than `model_tracking.min_samples` samples: the estimate is
    /// still settling (its first figures can be far off, with a standard
    /// deviation to match) and is not yet compared with the schedule.
    #[serde(default)]
    pub settling: bool,
}

impl ModelFigures {
    /// `e`, with whether it has drifted and whether it has `min_samples`.
    pub fn of(e: &Estimate, drifted: bool, min_samples: u64) -> ModelFigures {
        ModelFigures {
            kv_per_s: e.kv_per_s,
            kv_std_per_s: e.kv_std_per_s,
            tv_s: e.tv_s,
            tv_std_s: e.tv_std_s,
            samples: e.samples,
            drifted,
            settling: e.samples < min_samples,
        }
    }

    /// How `ctl status` and the summary label the estimate's samples:
    /// "N samples", or "settling, N samples" before `min_samples`.
    pub fn samples_label(&self) -> String {
        if self.settling {
            format!("settling, {} samples", self.samples)
        } else {
            format!("{} samples", self.samples)
        }
    }
}

/// A CSV record being written.
struct CsvRecord {
    writer: BufWriter<File>,
    path: PathBuf,
    rows: u64,
}

impl CsvRecord {
    /// Creates `path` (replacing a file there unless `new_only`) with the
    /// header.
    fn create(path: &Path, new_only: bool) -> Result<CsvRecord> {
        let file = if new_only {
            File::create_new(path)
        } else {
            File::create(path)
        }
        .with_context(|| format!("creating record file {}", path.display()))?;
        let mut writer = BufWriter::new(file);
        writeln!(writer, "{RECORD_HEADER}")
            .with_context(|| format!("writing record file {}", path.display()))?;
        Ok(CsvRecord {
            writer,
            path: path.to_path_buf(),
            rows: 0,
        })
    }
}

/// A record file closed by [`Telemetry::stop_record`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClosedRecord {
    /// Where it is.
    pub path: PathBuf,
    /// Rows written (one per cycle).
    pub rows: u64,
}

/// Consumes records.
pub struct Telemetry {
    records: rtrb::Consumer<TimedRecord>,
    csv: Option<CsvRecord>,
    /// `--record FILE.mcap` instead of CSV.
    mcap: Option<McapRecord>,
    /// Every frame on the CAN interface, into the MCAP record.
    frames: Option<FrameRecorder>,
    /// Frames written to the MCAP record.
    frames_recorded: u64,
    wake: Histogram<u64>,
    receive: Histogram<u64>,
    compute: Histogram<u64>,
    sum_sq: f64,
    max_abs: f64,
    samples: u64,
    /// Records consumed.
    pub consumed: u64,
    /// Cycles that overran.
    pub overruns: u64,
    last_state: Option<u8>,
    /// The last record seen.
    pub last: Option<TimedRecord>,
    /// The online model estimate, fed every record (`[model_tracking]`).
    model: Option<Tracker>,
    /// The wall clock of the loop's time 0, ns since the epoch (an MCAP
    /// record's log times count from it).
    epoch_ns: u64,
}

/// The CSV header of `--record`.
pub const RECORD_HEADER: &str = "time_s,cycle,sync_counter,state,reference_m,position_m,spool_m,spool_demand_m,current_a,dither_sign,gain_a_per_m,wakeup_latency_us,receive_latency_us,compute_us,model_kv_per_s,model_kv_std_per_s,model_tv_s";

/// One record as a row of the CSV (the columns of [`RECORD_HEADER`]); the
/// model estimate after this record (empty columns without one, and T_v
/// empty where unresolved).
pub fn write_csv_row(
    w: &mut impl Write,
    r: &TimedRecord,
    model: Option<&Estimate>,
) -> std::io::Result<()> {
    let rec = &r.record;
    write!(
        w,
        "{:.6},{},{},{},{:.9},{:.9},{:.10},{:.10},{:.9},{},{:.4},{:.3},{:.3},{:.3}",
        r.time_s,
        rec.cycle,
        rec.sync_counter,
        rec.state,
        rec.reference_m,
        rec.position_m,
        rec.spool_m,
        rec.spool_demand_m,
        rec.current_a,
        rec.dither_sign,
        rec.gain_a_per_m,
        r.wakeup_latency_ns as f64 / 1000.0,
        r.receive_latency_ns as f64 / 1000.0,
        r.compute_ns as f64 / 1000.0,
    )?;
    match model {
        Some(e) => match e.tv_s {
            Some(tv) => writeln!(w, ",{:.4},{:.4},{:.7}", e.kv_per_s, e.kv_std_per_s, tv),
            None => writeln!(w, ",{:.4},{:.4},", e.kv_per_s, e.kv_std_per_s),
        },
        None => writeln!(w, ",,,"),
    }
}

impl Telemetry {
    /// Wraps the ring; `record` is the optional record path (MCAP when
    /// it ends in `.mcap`, else CSV); `model` the tracker to feed.
    pub fn new(
        records: rtrb::Consumer<TimedRecord>,
        record: Option<&Path>,
        model: Option<Tracker>,
    ) -> Result<Self> {
        // The loop starts right after: its time 0 on the wall clock.
        let epoch_ns = crate::run::mcap_record::wall_clock_ns();
        let (mcap, csv) = match record {
            Some(p) if McapRecord::is_mcap(p) => {
                (Some(McapRecord::create(p, false, epoch_ns)?), None)
            }
            Some(p) => (None, Some(CsvRecord::create(p, false)?)),
            None => (None, None),
        };
        // Constant bounds (1 ns to 10 s, 3 significant digits): the
        // constructor fails only for low < 1, high < 2 low or more than 5
        // digits, none of which holds.
        let hist = || {
            Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("valid histogram bounds")
        };
        Ok(Telemetry {
            records,
            csv,
            mcap,
            frames: None,
            frames_recorded: 0,
            wake: hist(),
            receive: hist(),
            compute: hist(),
            sum_sq: 0.0,
            max_abs: 0.0,
            samples: 0,
            consumed: 0,
            overruns: 0,
            last_state: None,
            last: None,
            model,
            epoch_ns,
        })
    }

    /// Drains every record available; calls `on_record(record, change)`
    /// on each, `change` being `Some(the state before)` when the state
    /// changed with this record (`Some(None)` for the first one).
    pub fn drain(
        &mut self,
        mut on_record: impl FnMut(&TimedRecord, Option<Option<u8>>),
    ) -> Result<usize> {
        let mut n = 0;
        while let Ok(r) = self.records.pop() {
            n += 1;
            self.consumed += 1;
            let rec = &r.record;
            let change = (self.last_state != Some(rec.state)).then_some(self.last_state);
            self.last_state = Some(rec.state);
            on_record(&r, change);
            self.wake
                .saturating_record(r.wakeup_latency_ns.max(1) as u64);
            if r.receive_latency_ns >= 0 {
                self.receive
                    .saturating_record(r.receive_latency_ns.max(1) as u64);
            }
            self.compute.saturating_record(r.compute_ns.max(1));
            if r.overrun {
                self.overruns += 1;
            }
            if rec.state == ControllerState::Active.raw() && rec.position_m.is_finite() {
                let e = rec.reference_m - rec.position_m;
                self.sum_sq += e * e;
                self.max_abs = self.max_abs.max(e.abs());
                self.samples += 1;
            }
            if let Some(t) = self.model.as_mut() {
                // A record the ring lost is a gap: the estimate's filter
                // starts again.
                if self.last.is_some_and(|l| l.record.cycle + 1 != rec.cycle) {
                    t.add(f64::NAN, 0.0, false);
                }
                let active = rec.state == ControllerState::Active.raw();
                t.add(rec.position_m, rec.spool_demand_m, active);
            }
            // The estimate goes into a record file only: not computed
            // for every cycle when there is none.
            let recording = self.mcap.is_some() || self.csv.is_some();
            let model = recording
                .then(|| self.model.as_ref().and_then(Tracker::estimate))
                .flatten();
            if let Some(m) = self.mcap.as_mut() {
                m.write(&r, model.as_ref())?;
            }
            if let Some(csv) = self.csv.as_mut() {
                csv.rows += 1;
                write_csv_row(&mut csv.writer, &r, model.as_ref())
                    .with_context(|| format!("writing record file {}", csv.path.display()))?;
            }
            self.last = Some(r);
        }
        self.drain_frames()?;
        Ok(n)
    }

    /// With an MCAP record, records every frame on `iface` into it (a
    /// thread of its own with its own socket); without one, nothing.
    pub fn record_frames(&mut self, iface: &str) -> Result<()> {
        if let Some(m) = self.mcap.as_mut() {
            m.add_frame_channel()?;
            self.frames = Some(FrameRecorder::start(iface)?);
        }
        Ok(())
    }

    /// The frames seen since the last call, into the MCAP record.
    fn drain_frames(&mut self) -> Result<()> {
        let (Some(frames), Some(m)) = (self.frames.as_ref(), self.mcap.as_mut()) else {
            return Ok(());
        };
        let recorded = &mut self.frames_recorded;
        frames.drain(|f| {
            *recorded += 1;
            m.write_frame(f)
        })
    }

    /// Flushes the CSV.
    pub fn flush(&mut self) -> Result<()> {
        if let Some(csv) = self.csv.as_mut() {
            csv.writer
                .flush()
                .with_context(|| format!("flushing record file {}", csv.path.display()))?;
        }
        Ok(())
    }

    /// Starts a record into `path` (MCAP when it ends in `.mcap`, else
    /// CSV), a file that must not exist yet (the control socket's `record
    /// start`); refused while one is written. An MCAP record's metadata and
    /// frame channel are the caller's to add.
    pub fn start_record(&mut self, path: &Path) -> Result<()> {
        if let Some(p) = self.recording() {
            anyhow::bail!("already recording into {}", p.display());
        }
        if McapRecord::is_mcap(path) {
            self.mcap = Some(McapRecord::create(path, true, self.epoch_ns)?);
        } else {
            self.csv = Some(CsvRecord::create(path, true)?);
        }
        Ok(())
    }

    /// Ends the CSV record being written (from `--record` or `record
    /// start`), flushed; `None` when there is none.
    pub fn stop_record(&mut self) -> Result<Option<ClosedRecord>> {
        self.flush()?;
        if let Some(mut frames) = self.frames.take() {
            frames.stop();
            self.frames = Some(frames);
            self.drain_frames()?;
            let dropped = self.frames.take().map_or(0, |f| f.dropped());
            tracing::info!(
                "recorded {} CAN frames ({dropped} dropped: the recorder's queue was full)",
                self.frames_recorded
            );
        }
        if let Some(m) = self.mcap.take() {
            let (path, rows) = m.finish()?;
            return Ok(Some(ClosedRecord { path, rows }));
        }
        Ok(self.csv.take().map(|csv| ClosedRecord {
            path: csv.path,
            rows: csv.rows,
        }))
    }

    /// The record being written, if any.
    pub fn recording(&self) -> Option<&Path> {
        self.csv
            .as_ref()
            .map(|csv| csv.path.as_path())
            .or_else(|| self.mcap.as_ref().map(McapRecord::path))
    }

    /// A metadata record in the MCAP record, if one is written.
    pub fn mcap_metadata(
        &mut self,
        name: &str,
        entries: std::collections::BTreeMap<String, String>,
    ) -> Result<()> {
        match self.mcap.as_mut() {
            Some(m) => m.metadata(name, entries),
            None => Ok(()),
        }
    }

    /// Wake-up latency (actual − scheduled wake time).
    pub fn wakeup(&self) -> Percentiles {
        percentiles(&self.wake)
    }

    /// SYNC → last feedback frame.
    pub fn receive(&self) -> Percentiles {
        percentiles(&self.receive)
    }

    /// Controller + sends.
    pub fn compute(&self) -> Percentiles {
        percentiles(&self.compute)
    }

    /// The online model estimate so far (none without `[model_tracking]`
    /// or before the piston moved while active).
    pub fn model(&self) -> Option<Estimate> {
        self.model.as_ref().and_then(Tracker::estimate)
    }

    /// Tracking error while active.
    pub fn tracking(&self) -> Tracking {
        Tracking {
            rms_m: if self.samples > 0 {
                (self.sum_sq / self.samples as f64).sqrt()
            } else {
                0.0
            },
            max_abs_m: self.max_abs,
            samples: self.samples,
        }
    }
}
