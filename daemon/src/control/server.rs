//! The control socket's server, on the supervisor's tokio runtime: it
//! accepts connections, reads request lines, and hands each parsed request
//! to the supervisor as a [`Call`], whose answer it writes back. It never
//! touches the loop itself, and nothing in it can make the supervisor
//! wait for a client:
//!
//! - each connection has its own reader and writer task, and a bounded
//!   queue of lines between them ([`QUEUE_LINES`]); the supervisor only
//!   ever `try_send`s subscription lines into it (a full queue drops the
//!   line and counts it), while a response waits for room in its own
//!   connection's queue, which stalls that connection's reader only;
//! - the supervisor answers a [`Call`] at once through a oneshot channel;
//! - a line longer than [`MAX_LINE_BYTES`] is answered with an error and
//!   the connection closed, so a client cannot make the server buffer
//!   without bound; at most [`MAX_CLIENTS`] connections are served at once.
//!
//! Lines are read with `read_until` on a `take`-limited reader rather than
//! with a codec: an invalid line (not UTF-8, not JSON) must leave the
//! connection usable, whereas tokio-util's line codecs end the stream on
//! the first decode error.

use std::io;
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use tokio::io::{AsyncBufRead, AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::unix::OwnedWriteHalf;
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{mpsc, oneshot, Semaphore};
use tracing::{info, warn};

use crate::control::protocol::{parse_request, Request, Response, MAX_LINE_BYTES};

/// Lines queued for one connection before subscription lines are dropped.
pub const QUEUE_LINES: usize = 64;
/// Connections served at once; one more is told so and closed.
pub const MAX_CLIENTS: usize = 32;
/// Calls waiting for the supervisor, across all connections.
const CALLS_QUEUED: usize = 64;
/// The socket file's mode: owner and group (`servod`) may connect.
const SOCKET_MODE: u32 = 0o660;

/// What goes to a connection's writer.
#[derive(Debug)]
pub enum Outgoing {
    /// A line (without its newline).
    Line(String),
    /// Close the connection after the lines before this.
    Close,
}

/// A connection, as the supervisor sees it: where its lines go.
#[derive(Debug, Clone)]
pub struct Client {
    /// Unique per connection while servod runs.
    pub id: u64,
    /// The connection's bounded queue.
    pub lines: mpsc::Sender<Outgoing>,
    /// Subscription lines dropped because the queue was full.
    pub dropped: Arc<AtomicU64>,
}

/// How [`Client::offer`] went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    /// Queued.
    Queued,
    /// The queue was full: dropped and counted.
    Dropped,
    /// The connection is gone.
    Gone,
}

impl Client {
    /// Queues `line` if there is room, never waiting; a line that does not
    /// fit is dropped and counted.
    pub fn offer(&self, line: String) -> Offer {
        match self.lines.try_send(Outgoing::Line(line)) {
            Ok(()) => Offer::Queued,
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.count_dropped();
                Offer::Dropped
            }
            Err(mpsc::error::TrySendError::Closed(_)) => Offer::Gone,
        }
    }

    /// Whether a line would fit the queue now.
    pub fn has_room(&self) -> bool {
        self.lines.capacity() > 0
    }

    /// Counts a line dropped.
    pub fn count_dropped(&self) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
    }

    /// Lines dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A request for the supervisor, with where to answer.
#[derive(Debug)]
pub struct Call {
    /// The connection it came from.
    pub client: Client,
    /// What it asks.
    pub request: Request,
    /// The answer (dropping it answers "servod is stopping"); `None`
    /// when the supervisor queued it itself (see [`Call::answer_first`]).
    pub reply: oneshot::Sender<Option<Response>>,
}

impl Call {
    /// Answers.
    pub fn answer(self, response: Response) {
        // A client that went away no longer waits for its answer.
        let _ = self.reply.send(Some(response));
    }

    /// Answers by queuing `response` now, ahead of any line the
    /// supervisor queues after it (a subscription's first status line);
    /// through the reply when the queue is full.
    pub fn answer_first(self, response: Response) {
        match self
            .client
            .lines
            .try_send(Outgoing::Line(response.to_line()))
        {
            Ok(()) => {
                let _ = self.reply.send(None);
            }
            Err(_) => self.answer(response),
        }
    }
}

/// The listening socket; removes its file when dropped.
pub struct ControlSocket {
    path: PathBuf,
    calls: mpsc::Receiver<Call>,
    accept: tokio::task::JoinHandle<()>,
}

impl ControlSocket {
    /// Binds `path` (mode 0660; the file appears listening) and starts
    /// accepting; call inside the
    /// supervisor's runtime. A stale socket file (nothing listening) is
    /// replaced; a live one, or any other file, is an error.
    pub fn bind(path: &Path) -> Result<ControlSocket> {
        clear_stale(path)?;
        // Bound and given its mode under a temporary name, then renamed
        // into place: a client that sees the file finds it listening, and
        // never with another mode.
        let mut staging = path.as_os_str().to_owned();
        staging.push(".new");
        let staging = PathBuf::from(staging);
        // A staging socket left by a servod that died binding (never any
        // other file).
        if std::fs::symlink_metadata(&staging).is_ok_and(|m| m.file_type().is_socket()) {
            let _ = std::fs::remove_file(&staging);
        }
        let listener = UnixListener::bind(&staging).with_context(|| {
            format!(
                "binding the control socket {} (does its directory exist and is it writable?)",
                staging.display()
            )
        })?;
        let placed =
            std::fs::set_permissions(&staging, std::fs::Permissions::from_mode(SOCKET_MODE))
                .with_context(|| format!("setting mode 0660 on {}", staging.display()))
                .and_then(|()| {
                    std::fs::rename(&staging, path).with_context(|| {
                        format!("renaming {} to {}", staging.display(), path.display())
                    })
                });
        if let Err(e) = placed {
            let _ = std::fs::remove_file(&staging);
            return Err(e);
        }
        let (calls_tx, calls) = mpsc::channel(CALLS_QUEUED);
        let accept = tokio::spawn(accept(listener, calls_tx));
        info!(socket = %path.display(), "control socket listening");
        Ok(ControlSocket {
            path: path.to_path_buf(),
            calls,
            accept,
        })
    }

    /// The next request of any client.
    pub async fn next(&mut self) -> Option<Call> {
        self.calls.recv().await
    }

    /// The socket's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        self.accept.abort();
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Removes a socket file nobody listens on; refuses anything else.
fn clear_stale(path: &Path) -> Result<()> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("looking at {}", path.display())),
    };
    if !meta.file_type().is_socket() {
        bail!(
            "{} exists and is not a socket: refusing to replace it (choose another --control-socket)",
            path.display()
        );
    }
    match std::os::unix::net::UnixStream::connect(path) {
        Ok(_) => bail!(
            "another process (a servod still running?) listens on {}",
            path.display()
        ),
        Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => std::fs::remove_file(path)
            .with_context(|| format!("removing the stale socket {}", path.display())),
        Err(e) => Err(e).with_context(|| format!("checking the socket {}", path.display())),
    }
}

async fn accept(listener: UnixListener, calls: mpsc::Sender<Call>) {
    let slots = Arc::new(Semaphore::new(MAX_CLIENTS));
    let mut next_id = 0u64;
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                // E.g. EMFILE: wait rather than spin.
                warn!("control socket: accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        next_id += 1;
        match slots.clone().try_acquire_owned() {
            Ok(permit) => {
                let calls = calls.clone();
                tokio::spawn(async move {
                    serve(stream, next_id, calls).await;
                    drop(permit);
                });
            }
            Err(_) => {
                tokio::spawn(turn_away(stream));
            }
        }
    }
}

async fn turn_away(mut stream: UnixStream) {
    let line = Response::refused(format!(
        "servod serves {MAX_CLIENTS} control connections at once; try again later"
    ))
    .to_line();
    let _ = stream.write_all(format!("{line}\n").as_bytes()).await;
    let _ = stream.shutdown().await;
}

/// One connection: reads requests until the client closes its side (or
/// sends an over-long line); subscription lines continue after a
/// half-close until the client closes or stops being writable.
async fn serve(stream: UnixStream, id: u64, calls: mpsc::Sender<Call>) {
    let (read, write) = stream.into_split();
    let (lines, queue) = mpsc::channel(QUEUE_LINES);
    let writer = tokio::spawn(write_lines(write, queue));
    let client = Client {
        id,
        lines,
        dropped: Arc::new(AtomicU64::new(0)),
    };
    let mut reader = BufReader::new(read);
    let mut line = Vec::new();
    loop {
        line.clear();
        let response = match read_line(&mut reader, &mut line).await {
            Ok(Line::Complete) => match parse_request(&line) {
                Ok(request) => match call(&calls, &client, request).await {
                    Some(response) => response,
                    None => continue,
                },
                Err(e) => Response::refused(e),
            },
            Ok(Line::TooLong) => {
                let e = format!(
                    "request line longer than {MAX_LINE_BYTES} bytes: closing the connection"
                );
                let _ = client
                    .lines
                    .send(Outgoing::Line(Response::refused(e).to_line()))
                    .await;
                let _ = client.lines.send(Outgoing::Close).await;
                break;
            }
            Ok(Line::End) | Err(_) => break,
        };
        if client
            .lines
            .send(Outgoing::Line(response.to_line()))
            .await
            .is_err()
        {
            break;
        }
    }
    drop(client);
    let _ = writer.await;
}

/// The supervisor's answer to `request` (`None`: it queued it itself).
async fn call(calls: &mpsc::Sender<Call>, client: &Client, request: Request) -> Option<Response> {
    let stopping = || Some(Response::refused("servod is stopping"));
    let (reply, answer) = oneshot::channel();
    let call = Call {
        client: client.clone(),
        request,
        reply,
    };
    if calls.send(call).await.is_err() {
        return stopping();
    }
    answer.await.unwrap_or_else(|_| stopping())
}

async fn write_lines(mut write: OwnedWriteHalf, mut queue: mpsc::Receiver<Outgoing>) {
    while let Some(out) = queue.recv().await {
        match out {
            Outgoing::Line(mut line) => {
                line.push('\n');
                if write.write_all(line.as_bytes()).await.is_err() {
                    return;
                }
            }
            Outgoing::Close => break,
        }
    }
    let _ = write.shutdown().await;
}

/// How reading a line ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Line {
    /// A line (its newline, and a CR before it, removed), or the last
    /// bytes before the end of the stream.
    Complete,
    /// The client closed its side.
    End,
    /// More than [`MAX_LINE_BYTES`] without a newline.
    TooLong,
}

async fn read_line<R: AsyncBufRead + Unpin>(
    reader: &mut R,
    line: &mut Vec<u8>,
) -> io::Result<Line> {
    let limit = MAX_LINE_BYTES as u64 + 1;
    let n = (&mut *reader).take(limit).read_until(b'\n', line).await?;
    if n == 0 {
        return Ok(Line::End);
    }
    if line.last() == Some(&b'\n') {
        line.pop();
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        return Ok(Line::Complete);
    }
    if line.len() > MAX_LINE_BYTES {
        return Ok(Line::TooLong);
    }
    Ok(Line::Complete)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn lines_are_cut_at_newlines_and_the_limit() {
        let mut input = b"{\"cmd\":\"status\"}\r\nsecond\n".to_vec();
        input.extend_from_slice(&vec![b'x'; MAX_LINE_BYTES]);
        input.push(b'\n');
        input.extend_from_slice(b"last");
        let mut reader = BufReader::new(&input[..]);
        let mut lines = Vec::new();
        loop {
            let mut line = Vec::new();
            match read_line(&mut reader, &mut line).await.unwrap() {
                Line::End => break,
                how => lines.push((how, line)),
            }
        }
        let lengths: Vec<(Line, usize)> = lines.iter().map(|(h, l)| (*h, l.len())).collect();
        assert_eq!(
            lengths,
            [
                (Line::Complete, 16),
                (Line::Complete, 6),
                (Line::Complete, MAX_LINE_BYTES),
                (Line::Complete, 4)
            ]
        );
        assert_eq!(lines[0].1, b"{\"cmd\":\"status\"}");
        let long = vec![b'y'; MAX_LINE_BYTES + 1];
        let mut reader = BufReader::new(&long[..]);
        let mut line = Vec::new();
        assert_eq!(
            read_line(&mut reader, &mut line).await.unwrap(),
            Line::TooLong
        );
    }
}
