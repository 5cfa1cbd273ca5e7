//! Tidy: the invariants of ARCHITECTURE.md, checked over the source tree
//! (in the manner of rust-analyzer's `tidy.rs`). Each check reads the files
//! as text; a failure names the file, the line and the rule, so that a
//! broken invariant cannot come back unnoticed.
//!
//! * No source file over [`MAX_LINES`] lines.
//! * `firmware-model` never allocates: no heap type or macro outside test
//!   code and outside the `std`-only TOML layer.
//! * No frame layout written twice: no literal within 1 % of a range bound
//!   of `protocol/servo.dbc` outside `firmware-model/src/protocol/`.
//! * No encode result dropped: no `.ok();` and no placeholder frame in
//!   `firmware-model/src`.
//! * The binaries do no mathematics of their own: no transcendental function
//!   in `daemon/src` or hil-sim's binary modules, except in the few places
//!   listed in [`MATHS_ALLOWED`] with the reason.
//! * Every `unsafe` block says why it is sound (`// SAFETY:` above it).

use std::fs;
use std::path::{Path, PathBuf};

/// The longest a source file may be.
const MAX_LINES: usize = 600;

/// Files of the binaries that may call a transcendental function, and why.
/// Presentation and measurement statistics only; never the paper's
/// mathematics, the schedule or the plant.
const MATHS_ALLOWED: &[(&str, &str)] = &[
    (
        "daemon/src/output.rs",
        "log10 of a printed value, to choose its significant digits",
    ),
    (
        "daemon/src/analyze/plot.rs",
        "log-spaced sample points of the figures' abscissae",
    ),
    (
        "daemon/src/figure/axis.rs",
        "axis transforms and tick positions of the figures (presentation)",
    ),
    (
        "daemon/src/figure/stroke.rs",
        "dash lengths along a drawn line (presentation)",
    ),
    (
        "daemon/src/run/telemetry.rs",
        "root mean square of the measured tracking error",
    ),
    (
        "hil-sim/src/bench.rs",
        "the benchmark's sinusoidal test currents (inputs, not results)",
    ),
];

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("firmware-model sits in the workspace root")
        .to_path_buf()
}

/// Every `.rs` file below `dir`, relative to the workspace root, sorted.
fn rust_files(root: &Path, dir: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut stack = vec![root.join(dir)];
    while let Some(d) = stack.pop() {
        let Ok(entries) = fs::read_dir(&d) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let name = entry.file_name();
            if path.is_dir() {
                if name != "target" && name != ".git" {
                    stack.push(path);
                }
            } else if path.extension().is_some_and(|e| e == "rs") {
                let rel = path
                    .strip_prefix(root)
                    .expect("walked below the root")
                    .to_string_lossy()
                    .replace('\\', "/");
                let text = fs::read_to_string(&path).expect("source files are UTF-8");
                out.push((rel, text));
            }
        }
    }
    out.sort();
    out
}

fn all_sources(root: &Path) -> Vec<(String, String)> {
    let mut files = Vec::new();
    for dir in ["firmware-model", "daemon", "hil-sim", "tests"] {
        files.extend(rust_files(root, dir));
    }
    files
}

/// The lines of `text` that are not test code, nor inside an item gated
/// by one of `skip_cfgs`: `(line number, line)`. An attribute
/// `#[cfg(...)]` naming one of them hides the next item (to its matching
/// closing brace, or to its `;`). Comment lines are dropped.
fn code_lines<'a>(text: &'a str, skip_cfgs: &[&str]) -> Vec<(usize, &'a str)> {
    let mut out = Vec::new();
    let mut skipping = false;
    let mut depth: i64 = 0;
    let mut entered = false;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if !skipping
            && trimmed.starts_with("#[cfg(")
            && skip_cfgs.iter().any(|c| trimmed.contains(c))
        {
            skipping = true;
            depth = 0;
            entered = false;
            continue;
        }
        if skipping {
            for c in line.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        entered = true;
                    }
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if (entered && depth <= 0) || (!entered && trimmed.ends_with(';')) {
                skipping = false;
            }
            continue;
        }
        if trimmed.starts_with("//") {
            continue;
        }
        out.push((i + 1, line));
    }
    out
}

fn report(rule: &str, failures: &[String]) {
    assert!(
        failures.is_empty(),
        "tidy: {rule}:\n  {}",
        failures.join("\n  ")
    );
}

#[test]
fn no_source_file_is_over_the_line_limit() {
    let root = workspace_root();
    let failures: Vec<String> = all_sources(&root)
        .into_iter()
        .filter_map(|(path, text)| {
            let n = text.lines().count();
            (n > MAX_LINES).then(|| format!("{path}: {n} lines"))
        })
        .collect();
    report(
        &format!("files over {MAX_LINES} lines (split by concept)"),
        &failures,
    );
}

#[test]
fn firmware_model_never_allocates() {
    const HEAP: &[&str] = &[
        "String",
        "Vec<",
        "vec!",
        "Box<",
        "format!",
        "to_string(",
        "to_owned(",
        "alloc::",
        "Rc<",
        "Arc<",
        "BTreeMap",
        "HashMap",
    ];
    let root = workspace_root();
    let std_only = std_only_modules(&root);
    let mut failures = Vec::new();
    for (path, text) in rust_files(&root, "firmware-model/src") {
        if std_only.iter().any(|m| path.starts_with(m.as_str())) {
            continue;
        }
        for (n, line) in code_lines(&text, &["test", "feature = \"toml\"", "feature = \"std\""]) {
            if let Some(word) = HEAP.iter().find(|w| contains_word(line, w)) {
                failures.push(format!("{path}:{n}: `{word}` in `{}`", line.trim()));
            }
        }
    }
    report(
        "firmware-model names a heap type outside tests and the toml feature",
        &failures,
    );
}

/// Whether `line` has `word` where it starts a token (`String` in
/// `String::new()`, not in `VisibleString`).
fn contains_word(line: &str, word: &str) -> bool {
    line.match_indices(word).any(|(i, _)| {
        i == 0 || {
            let before = line.as_bytes()[i - 1];
            !(before.is_ascii_alphanumeric() || before == b'_')
        }
    })
}

/// The files and folders of modules that a source file declares
/// under `#[cfg(feature = "std")]`, `"toml"` or `#[cfg(test)]`: the
/// std-only layer (the EDS writer) and test modules in files of their own,
/// where allocating is allowed.
fn std_only_modules(root: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for (path, text) in rust_files(root, "firmware-model/src") {
        // Where the file's child modules live: beside a `mod.rs`/`lib.rs`,
        // in the folder named after any other file.
        let dir = match path
            .strip_suffix("mod.rs")
            .or_else(|| path.strip_suffix("lib.rs"))
        {
            Some(dir) => dir.to_string(),
            None => match path.strip_suffix(".rs") {
                Some(stem) => format!("{stem}/"),
                None => continue,
            },
        };
        let lines: Vec<&str> = text.lines().map(str::trim).collect();
        for pair in lines.windows(2) {
            let gated = pair[0].starts_with("#[cfg(feature = \"std\")]")
                || pair[0].starts_with("#[cfg(feature = \"toml\")]")
                || pair[0].starts_with("#[cfg(test)]");
            let name = pair[1]
                .strip_prefix("pub mod ")
                .or_else(|| pair[1].strip_prefix("mod "))
                .and_then(|rest| rest.strip_suffix(';'));
            if let (true, Some(name)) = (gated, name) {
                out.push(format!("{dir}{name}.rs"));
                out.push(format!("{dir}{name}/"));
            }
        }
    }
    out
}

/// The range bounds of the DBC that are specific enough to recognise when
/// copied: those written with four or more significant digits (655.35,
/// 65.535, 65435000 …), not round figures such as 0.01 or 100000.
fn dbc_bounds(root: &Path) -> Vec<f64> {
    let dbc = fs::read_to_string(root.join("firmware-model/protocol/servo.dbc"))
        .expect("the DBC is in the repository");
    let mut bounds = Vec::new();
    for line in dbc.lines().filter(|l| l.trim_start().starts_with("SG_ ")) {
        let (Some(open), Some(close)) = (line.find('['), line.find(']')) else {
            continue;
        };
        for part in line[open + 1..close].split('|') {
            let token = part.trim();
            let v: f64 = token.parse().expect("DBC bounds are numbers");
            let significant = token
                .trim_start_matches('-')
                .trim_start_matches(['0', '.'])
                .trim_end_matches('0')
                .chars()
                .filter(char::is_ascii_digit)
                .count();
            // Raw integer maxima (2^n − 1: 255, 65535, 2^40 − 1) are the
            // width of a field, not a scaled range.
            let all_ones = v.fract() == 0.0 && v > 0.0 && ((v + 1.0).log2().fract() == 0.0);
            let specific = significant >= 4 && !all_ones;
            if specific && v != 0.0 && !bounds.contains(&v.abs()) {
                bounds.push(v.abs());
            }
        }
    }
    assert!(
        bounds.len() >= 3,
        "expected the DBC's scaled ranges, found {bounds:?}"
    );
    bounds
}

/// The float literals of one line of code, and its integer literals beyond
/// 16 bits (rough, but it reads `65.0e6`, `655.35`, `65_435_000` and
/// `1e-7` as numbers, and leaves `65` or `1000` alone).
fn numeric_literals(line: &str) -> Vec<(String, f64)> {
    let bytes = line.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_'));
        if !starts {
            i += 1;
            continue;
        }
        let start = i;
        while i < bytes.len()
            && (bytes[i].is_ascii_alphanumeric()
                || bytes[i] == b'_'
                || (bytes[i] == b'.' && i + 1 < bytes.len() && bytes[i + 1].is_ascii_digit())
                || ((bytes[i] == b'-' || bytes[i] == b'+') && matches!(bytes[i - 1], b'e' | b'E')))
        {
            i += 1;
        }
        let token = &line[start..i];
        let digits: String = token
            .trim_end_matches("f64")
            .trim_end_matches("f32")
            .chars()
            .filter(|c| *c != '_')
            .collect();
        let float = digits.contains(['.', 'e', 'E']) || token.ends_with("f64");
        if let Ok(v) = digits.parse::<f64>() {
            if float || v > 65_535.0 {
                out.push((token.to_string(), v));
            }
        }
    }
    out
}

#[test]
fn no_frame_layout_is_written_twice() {
    let root = workspace_root();
    let bounds = dbc_bounds(&root);
    let mut failures = Vec::new();
    for (path, text) in all_sources(&root) {
        if path.starts_with("firmware-model/src/protocol/")
            || path == "firmware-model/tests/tidy.rs"
        {
            continue;
        }
        for (n, line) in code_lines(&text, &[]) {
            for (token, v) in numeric_literals(line) {
                if let Some(b) = bounds
                    .iter()
                    .find(|b| v != 0.0 && ((v - **b) / **b).abs() < 0.01)
                {
                    failures.push(format!(
                        "{path}:{n}: `{token}` is the DBC range bound {b} (take it from protocol::layout)"
                    ));
                }
            }
        }
    }
    report("frame ranges copied outside protocol::layout", &failures);
}

#[test]
fn no_encode_result_is_dropped() {
    let root = workspace_root();
    let mut failures = Vec::new();
    for (path, text) in rust_files(&root, "firmware-model/src") {
        for (n, line) in code_lines(&text, &["test"]) {
            let t = line.trim();
            if t == ".ok();" || t.ends_with(").ok();") || t.contains("unreachable_frame") {
                failures.push(format!("{path}:{n}: `{t}`"));
            }
        }
    }
    report(
        "a Result dropped with .ok() or a placeholder frame in firmware-model",
        &failures,
    );
}

#[test]
fn the_binaries_do_no_mathematics() {
    const MATHS: &[&str] = &[
        ".sqrt(", ".cbrt(", ".exp(", ".exp_m1(", ".ln(", ".ln_1p(", ".log10(", ".log2(", ".powf(",
        ".powi(", ".sin(", ".cos(", ".tan(", ".asin(", ".acos(", ".atan(", ".atan2(", ".sinh(",
        ".cosh(", ".tanh(", ".atanh(", ".hypot(", "libm::",
    ];
    let root = workspace_root();
    let mut files = rust_files(&root, "daemon/src");
    files.extend(
        rust_files(&root, "hil-sim/src")
            .into_iter()
            .filter(|(p, _)| {
                ["main.rs", "cli.rs", "can.rs", "bench.rs", "rig_load.rs"]
                    .iter()
                    .any(|f| p.ends_with(&format!("hil-sim/src/{f}")))
            }),
    );
    let mut failures = Vec::new();
    for (path, text) in files {
        if MATHS_ALLOWED.iter().any(|(p, _)| *p == path) {
            continue;
        }
        for (n, line) in code_lines(&text, &["test"]) {
            if let Some(f) = MATHS.iter().find(|f| line.contains(*f)) {
                failures.push(format!("{path}:{n}: `{f}` in `{}`", line.trim()));
            }
        }
    }
    report(
        "mathematics in a binary (move it to firmware-model, or list the file in MATHS_ALLOWED with the reason)",
        &failures,
    );
}

#[test]
fn every_unsafe_block_says_why_it_is_sound() {
    let root = workspace_root();
    let mut failures = Vec::new();
    for (path, text) in all_sources(&root) {
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            let opens_unsafe = t.starts_with("unsafe {")
                || t.contains(" unsafe {")
                || t.contains("= unsafe {")
                || t.starts_with("unsafe impl");
            if t.starts_with("//") || t.contains('"') || !opens_unsafe {
                continue;
            }
            let justified = lines[..i]
                .iter()
                .rev()
                .take(6)
                .take_while(|l| {
                    let l = l.trim_start();
                    l.starts_with("//") || l.starts_with("#[") || !l.ends_with(';')
                })
                .any(|l| l.contains("SAFETY:"))
                || line.contains("SAFETY:");
            if !justified {
                failures.push(format!("{path}:{}: `{}`", i + 1, t));
            }
        }
    }
    report("unsafe without a `// SAFETY:` comment", &failures);
}

#[test]
fn the_scanner_reads_what_it_checks() {
    // The checks above are only as good as the scanner: prove it on text
    // with a known answer.
    let lits = numeric_literals("let x = 65.0e6 + 655.35 * y1 - 1_000.5f64; z(2e-7, 65, 70_000)");
    let values: Vec<f64> = lits.iter().map(|(_, v)| *v).collect();
    assert_eq!(values, vec![65.0e6, 655.35, 1000.5, 2e-7, 70_000.0]);
    assert_eq!(
        dbc_bounds(&workspace_root())
            .iter()
            .filter(|b| [655.35, 65.535, 65_435_000.0].contains(*b))
            .count(),
        3
    );
    let text = "fn a() {}\n#[cfg(test)]\nmod tests {\n    let v = Vec::new();\n}\nfn b() { String::new() }\n";
    let kept: Vec<usize> = code_lines(text, &["test"])
        .iter()
        .map(|(n, _)| *n)
        .collect();
    assert_eq!(kept, vec![1, 6]);
    let gated = "#[cfg(feature = \"toml\")]\nuse std::string::String;\nfn c() {}\n";
    let kept: Vec<usize> = code_lines(gated, &["feature = \"toml\""])
        .iter()
        .map(|(n, _)| *n)
        .collect();
    assert_eq!(kept, vec![3]);
    assert!(contains_word("let s = String::new();", "String"));
    assert!(!contains_word("DataType::VisibleString", "String"));
    let gated = std_only_modules(&workspace_root());
    assert!(
        gated.iter().any(|m| m.ends_with("canopen/eds.rs")),
        "the std-only EDS writer is recognised: {gated:?}"
    );
}
