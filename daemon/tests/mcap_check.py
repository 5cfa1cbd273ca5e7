"""Reads a servod MCAP record with the python `mcap` package (not servod's
code) and checks it against servod's summary: `python3 mcap_check.py
RECORD.mcap SUMMARY.json CONFIG.toml`. Prints what it found; exits 1 with
the reasons when a check fails."""

import json
import sys

from mcap.reader import make_reader

FIELDS = ["time_s", "cycle", "sync_counter", "state", "reference_m", "position_m", "spool_m", "spool_demand_m",
          "current_a", "dither_sign", "gain_a_per_m", "wakeup_latency_us", "receive_latency_us", "compute_us",
          "model_kv_per_s", "model_kv_std_per_s", "model_tv_s", "model_tv_std_s", "model_samples"]

record, summary_path, config_path = sys.argv[1:4]
summary = json.load(open(summary_path))
errs = []
with open(record, "rb") as f:
    reader = make_reader(f)
    s = reader.get_summary()
    if s is None:
        sys.exit("no summary section: the file is not indexed")
    compressions = {c.compression for c in s.chunk_indexes}
    if not s.chunk_indexes or compressions != {"zstd"}:
        errs.append(f"chunks {len(s.chunk_indexes)}, compression {compressions}")
    schemas = {x.name: x for x in s.schemas.values()}
    schema = schemas.get("servod.Cycle")
    if schema is None or schema.encoding != "jsonschema":
        errs.append(f"schemas {list(schemas)}")
    else:
        props = json.loads(schema.data)["properties"]
        if sorted(props) != sorted(FIELDS):
            errs.append(f"schema properties {sorted(props)}")
    topics = {c.topic: c for c in s.channels.values()}
    if "/servod/cycle" not in topics or topics["/servod/cycle"].message_encoding != "json":
        errs.append(f"channels {list(topics)}")
    cycles, times, last = [], [], None
    for _schema, _channel, msg in reader.iter_messages(topics=["/servod/cycle"]):
        d = json.loads(msg.data)
        missing = [k for k in FIELDS if k not in d]
        if missing:
            errs.append(f"message {msg.sequence} lacks {missing}")
            break
        cycles.append(d["cycle"])
        last = d
        times.append(msg.log_time)
    want = summary["loop_figures"]["cycles"]
    lost = summary["loop_figures"]["records_lost"]
    if len(cycles) + lost != want:
        errs.append(f"{len(cycles)} messages + {lost} lost records, the summary says {want} cycles")
    if cycles != sorted(cycles) or len(set(cycles)) != len(cycles):
        errs.append("cycles out of order or repeated")
    if times != sorted(times):
        errs.append("log times not increasing")
    # The last message's model estimate is the summary's (the estimate at the end).
    model = summary.get("model")
    if last is not None and model is not None:
        got = (last["model_kv_per_s"], last["model_kv_std_per_s"], last["model_tv_s"], last["model_samples"])
        want_model = (model["kv_per_s"], model["kv_std_per_s"], model["tv_s"], model["samples"])
        if got != want_model:
            errs.append(f"the last cycle's model estimate {got}, the summary's {want_model}")
    elif last is not None and last["model_kv_per_s"] is not None:
        errs.append("a model estimate in the record, none in the summary")
    cycle_channel = topics.get("/servod/cycle")
    counted = s.statistics.channel_message_counts.get(cycle_channel.id) if cycle_channel else None
    if counted != len(cycles):
        errs.append(f"statistics say {counted} cycle messages")
    # The frame channel: every CAN frame on an interface; absent on --loopback.
    frames = sum(1 for _ in reader.iter_messages(topics=["/servod/can"])) if "/servod/can" in topics else None
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    if sorted(meta) != ["servod.config", "servod.reference", "servod.schedule"]:
        errs.append(f"metadata {sorted(meta)}")
    elif meta["servod.config"].get("toml") != open(config_path).read():
        errs.append("servod.config's toml is not the configuration file")
    elif float(meta["servod.schedule"]["gain_a_per_m"]) != summary["scheduled_gain_a_per_m"]:
        errs.append(f"schedule gain {meta['servod.schedule']['gain_a_per_m']} vs {summary['scheduled_gain_a_per_m']}")
frames_text = "no frame channel" if frames is None else f"{frames} frame messages"
model_text = "no model estimate" if last is None or last["model_kv_per_s"] is None else \
    f"model K_v {last['model_kv_per_s']:.1f} 1/s at the end"
print(f"{len(cycles)} cycle messages in {len(s.chunk_indexes)} zstd chunks, metadata {sorted(meta)}, {frames_text}, "
      f"{model_text}")
if errs:
    print("; ".join(errs))
    sys.exit(1)
