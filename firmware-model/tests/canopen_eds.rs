//! The shipped EDS files are what the object tables render, and an
//! independent CiA 306 reader (the python `canopen` package) imports them
//! and finds every object of the table in them, and nothing else
//! (`protocol/check_canopen_eds.py`).
//!
//! `UPDATE_EDS=1 cargo test -p firmware-model --test canopen_eds`
//! rewrites the shipped files from the tables.
//!
//! The python check FAILS, rather than skips, when python3 or `canopen`
//! is missing: `python3 -m pip install canopen` (tools/ensure-deps does).
//! Set `PYTHON` to use another interpreter than `python3`.

use firmware_model::canopen::eds::{DeviceFile, SENSOR, VALVE};
use firmware_model::canopen::od::{ObjectKind, Value};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command;

fn shipped(file: &DeviceFile) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("protocol")
        .join(file.file_name)
}

#[test]
fn shipped_files_are_the_tables() {
    for file in [VALVE, SENSOR] {
        let path = shipped(&file);
        let rendered = file.render();
        if std::env::var_os("UPDATE_EDS").is_some() {
            std::fs::write(&path, &rendered).expect("write the EDS");
        }
        let on_disk = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        assert!(
            on_disk == rendered,
            "{} differs from the table's EDS; regenerate it with \
             `UPDATE_EDS=1 cargo test -p firmware-model --test canopen_eds`",
            path.display()
        );
    }
}

/// A value as the python side expects it (decimal, text as is).
fn text(v: &Value, node_id: u8, relative: bool) -> String {
    match *v {
        Value::Str(s) => s.to_string(),
        Value::F32(_) | Value::Domain(_) => panic!("no REAL32 or DOMAIN in the tables"),
        v => {
            let n = v.as_i64().expect("integer");
            (if relative { n + i64::from(node_id) } else { n }).to_string()
        }
    }
}

fn expected(file: &DeviceFile, node_id: u8) -> String {
    let mut out = String::new();
    for o in file.objects {
        let kind = match o.kind {
            ObjectKind::Var => "var",
            ObjectKind::Array => "array",
            ObjectKind::Record => "record",
        };
        for s in o.subs {
            let limit = |l: Option<Value>| l.map_or("-".to_string(), |l| text(&l, node_id, false));
            writeln!(
                out,
                "{}\t{}\t{kind}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
                o.index,
                s.sub,
                o.name,
                s.name,
                s.data_type().code(),
                s.access.eds(),
                u8::from(s.pdo_mappable),
                text(&s.default, node_id, s.node_relative),
                limit(s.low),
                limit(s.high),
            )
            .unwrap();
        }
    }
    out
}

#[test]
fn python_canopen_imports_them_and_agrees() {
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("protocol/check_canopen_eds.py");
    let dir = std::env::temp_dir().join(format!("canopen-eds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (file, node_id) in [(VALVE, 0x10u8), (SENSOR, 0x20)] {
        // The rendered text, so that this test checks the tables even
        // before the shipped files are regenerated.
        let eds = dir.join(file.file_name);
        std::fs::write(&eds, file.render()).unwrap();
        let tsv = dir.join(format!("{}.tsv", file.file_name));
        std::fs::write(&tsv, expected(&file, node_id)).unwrap();
        let out = Command::new(&python)
            .arg(&script)
            .arg(&eds)
            .arg(node_id.to_string())
            .arg(&tsv)
            .output()
            .unwrap_or_else(|e| {
                panic!("cannot run {python}: {e}; install python3 and `pip install canopen`")
            });
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.success(),
            "python canopen check of {} failed (is `canopen` installed? \
             `python3 -m pip install canopen`):\n{stdout}\n{stderr}",
            file.file_name
        );
        assert!(stdout.contains("0 mismatches"), "{stdout}");
        println!("{stdout}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
