//! `servod top`: a live terminal view of a running `servod run` over its
//! control socket. It subscribes to status lines (`subscribe`,
//! `every_cycles`), keeps the last ones as traces, and draws them with
//! ratatui ([`view`]): state and fault, reference and position, the current
//! with and without the dither, latencies, overruns, bus state and
//! counters, the schedule. Keys: `r` reset, `h` hold, `q` (or Esc, Ctrl-C)
//! quit. Made for an 80x24 terminal over ssh.
//!
//! A reader thread turns the socket's lines into [`Incoming`] messages;
//! the UI thread polls the keyboard every [`FRAME`] and redraws.

mod view;

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{Context, Result};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};

use crate::control::protocol::{Response, Status, MAX_LINE_BYTES};
use crate::control::DEFAULT_SOCKET;

/// How often the screen is redrawn (and the keyboard looked at).
const FRAME: Duration = Duration::from_millis(100);
/// Status lines kept for the traces.
const HISTORY: usize = 400;

/// Arguments of `servod top`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The control socket of the servod to watch.
    #[arg(long, value_name = "PATH", default_value = DEFAULT_SOCKET)]
    socket: PathBuf,
    /// A status line every this many cycles (20: 50 a second at 1 kHz).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    every_cycles: u64,
}

/// What the reader thread hands the UI.
enum Incoming {
    /// A subscription's status line.
    Status(Box<Status>, u64),
    /// The answer to a request (subscribe, reset, hold).
    Answer(Response),
    /// The connection ended (servod stopped), with why.
    Closed(String),
}

/// What the view draws.
pub(crate) struct Model {
    socket: String,
    /// The last statuses, oldest first.
    history: VecDeque<Status>,
    dropped_lines: u64,
    /// The last answer or event, for the bottom line.
    message: String,
    closed: bool,
}

/// `servod top`.
pub fn run(args: Args) -> Result<()> {
    let stream = crate::control::client::connect(&args.socket)?;
    let mut writer = stream
        .try_clone()
        .context("cloning the control connection")?;
    let request = format!(
        "{{\"cmd\": \"subscribe\", \"every_cycles\": {}}}\n",
        args.every_cycles
    );
    writer
        .write_all(request.as_bytes())
        .with_context(|| format!("subscribing on {}", args.socket.display()))?;
    let (tx, rx) = mpsc::channel();
    std::thread::Builder::new()
        .name("servod-top-reader".into())
        .spawn(move || read_lines(stream, tx))
        .context("starting the reader thread")?;
    let mut model = Model {
        socket: args.socket.display().to_string(),
        history: VecDeque::with_capacity(HISTORY),
        dropped_lines: 0,
        message: "r reset   h hold   q quit".into(),
        closed: false,
    };
    let mut terminal = ratatui::init();
    let result = ui_loop(&mut terminal, &mut model, &rx, &mut writer);
    ratatui::restore();
    result
}

fn ui_loop(
    terminal: &mut ratatui::DefaultTerminal,
    model: &mut Model,
    rx: &mpsc::Receiver<Incoming>,
    writer: &mut UnixStream,
) -> Result<()> {
    loop {
        while let Ok(incoming) = rx.try_recv() {
            model.take(incoming);
        }
        terminal
            .draw(|frame| view::draw(frame, model))
            .context("drawing the terminal")?;
        if !event::poll(FRAME).context("reading the keyboard")? {
            continue;
        }
        let Event::Key(key) = event::read().context("reading the keyboard")? else {
            continue;
        };
        if key.kind != KeyEventKind::Press {
            continue;
        }
        let request = match key.code {
            KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
            KeyCode::Char('c') if key.modifiers.contains(KeyModifiers::CONTROL) => return Ok(()),
            KeyCode::Char('r') => "{\"cmd\": \"reset\"}\n",
            KeyCode::Char('h') => "{\"cmd\": \"hold\"}\n",
            _ => continue,
        };
        if model.closed {
            continue;
        }
        if let Err(e) = writer.write_all(request.as_bytes()) {
            model.message = format!("could not send: {e}");
        }
    }
}

impl Model {
    fn take(&mut self, incoming: Incoming) {
        match incoming {
            Incoming::Status(status, dropped) => {
                if self.history.len() == HISTORY {
                    self.history.pop_front();
                }
                self.history.push_back(*status);
                self.dropped_lines = dropped;
            }
            Incoming::Answer(r) => {
                self.message = match (r.ok, r.message, r.error) {
                    (true, Some(m), _) => m,
                    (true, None, _) => "ok".into(),
                    (false, _, e) => format!("refused: {}", e.unwrap_or_default()),
                };
            }
            Incoming::Closed(why) => {
                self.closed = true;
                self.message = format!("{why}; q quits");
            }
        }
    }
}

/// The reader thread: one [`Incoming`] per line until the connection ends.
fn read_lines(stream: UnixStream, tx: mpsc::Sender<Incoming>) {
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    loop {
        line.clear();
        let limit = 16 * MAX_LINE_BYTES as u64;
        let n = match (&mut reader).take(limit).read_line(&mut line) {
            Ok(n) => n,
            Err(e) => {
                let _ = tx.send(Incoming::Closed(format!("reading the socket: {e}")));
                return;
            }
        };
        if n == 0 {
            let _ = tx.send(Incoming::Closed("servod closed the connection".into()));
            return;
        }
        let incoming = match serde_json::from_str::<Response>(&line) {
            Ok(mut r) => match r.status.take() {
                Some(status) => Incoming::Status(status, r.dropped_lines.unwrap_or(0)),
                None => Incoming::Answer(r),
            },
            Err(e) => Incoming::Answer(Response::refused(format!(
                "servod sent a line that is no response: {e}"
            ))),
        };
        if tx.send(incoming).is_err() {
            return;
        }
    }
}
