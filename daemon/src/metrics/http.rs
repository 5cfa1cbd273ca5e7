//! The `/metrics` endpoint: a minimal HTTP/1.1 server on the supervisor's
//! tokio runtime, enough for a Prometheus scrape and `curl`. One request
//! per connection (`Connection: close`); `GET /metrics` (or `HEAD`) is
//! answered with the text exposition format, any other path with 404 and
//! any other method with 405. A request head over [`MAX_HEAD_BYTES`] or
//! slower than [`HEAD_TIMEOUT`] is dropped; at most [`MAX_CONNECTIONS`]
//! are served at once. It renders from the registry's handle and never
//! waits on the supervisor or the loop.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use metrics_exporter_prometheus::PrometheusHandle;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Semaphore;
use tracing::{info, warn};

/// Longest request head, bytes.
pub const MAX_HEAD_BYTES: usize = 8 * 1024;
/// How long a client may take to send its request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// Connections served at once; more wait in the listen backlog.
pub const MAX_CONNECTIONS: usize = 8;
/// The content type of the text exposition format.
pub const CONTENT_TYPE: &str = "text/plain; version=0.0.4; charset=utf-8";

/// The listening endpoint; stops serving when dropped.
pub struct MetricsEndpoint {
    addr: SocketAddr,
    task: tokio::task::JoinHandle<()>,
}

impl MetricsEndpoint {
    /// Binds `addr` and serves `handle`'s metrics; call inside the
    /// supervisor's runtime.
    pub fn bind(addr: SocketAddr, handle: PrometheusHandle) -> Result<MetricsEndpoint> {
        let std_listener = std::net::TcpListener::bind(addr).with_context(|| {
            format!(
                "binding the metrics endpoint --metrics-listen {addr} (port in use? an address of this host? \
                 under systemd the unit needs TCP: the drop-in udev/servod-metrics.conf)"
            )
        })?;
        std_listener
            .set_nonblocking(true)
            .context("making the metrics listener non-blocking")?;
        let bound = std_listener
            .local_addr()
            .context("the metrics endpoint's address")?;
        let listener =
            TcpListener::from_std(std_listener).context("registering the metrics listener")?;
        info!(listen = %bound, "metrics endpoint serving /metrics");
        let task = tokio::spawn(accept(listener, handle));
        Ok(MetricsEndpoint { addr: bound, task })
    }

    /// The address it listens on (the port chosen when 0 was asked).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for MetricsEndpoint {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn accept(listener: TcpListener, handle: PrometheusHandle) {
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    loop {
        let Ok(permit) = slots.clone().acquire_owned().await else {
            return;
        };
        match listener.accept().await {
            Ok((stream, _)) => {
                let handle = handle.clone();
                tokio::spawn(async move {
                    let _ = tokio::time::timeout(HEAD_TIMEOUT * 2, serve(stream, &handle)).await;
                    drop(permit);
                });
            }
            Err(e) => {
                // E.g. EMFILE: wait rather than spin.
                warn!("metrics endpoint: accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
}

async fn serve(mut stream: TcpStream, handle: &PrometheusHandle) {
    let Ok(Ok(Some(head))) = tokio::time::timeout(HEAD_TIMEOUT, read_head(&mut stream)).await
    else {
        return;
    };
    let response = respond(&head, || handle.render());
    let _ = stream.write_all(&response).await;
    let _ = stream.shutdown().await;
}

/// Reads until the blank line that ends the head; `None` when the client
/// closes first or the head is too long.
async fn read_head(stream: &mut TcpStream) -> std::io::Result<Option<Vec<u8>>> {
    let mut head = Vec::with_capacity(512);
    let mut buf = [0u8; 1024];
    loop {
        let n = stream.read(&mut buf).await?;
        if n == 0 {
            return Ok(None);
        }
        head.extend_from_slice(&buf[..n]);
        if head.windows(4).any(|w| w == b"\r\n\r\n") || head.windows(2).any(|w| w == b"\n\n") {
            return Ok(Some(head));
        }
        if head.len() > MAX_HEAD_BYTES {
            return Ok(None);
        }
    }
}

/// The whole response to the request whose head is `head`; `render`
/// makes the metrics text.
pub fn respond(head: &[u8], render: impl FnOnce() -> String) -> Vec<u8> {
    let line = head.split(|b| *b == b'\n').next().unwrap_or_default();
    let line = String::from_utf8_lossy(line);
    let mut parts = line.split_whitespace();
    let (method, target) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let path = target.split('?').next().unwrap_or("");
    let (status, content_type, body, allow) = match (method, path) {
        ("GET" | "HEAD", "/metrics") => ("200 OK", CONTENT_TYPE, render(), None),
        ("GET" | "HEAD", _) => (
            "404 Not Found",
            "text/plain; charset=utf-8",
            "servod serves /metrics only\n".to_string(),
            None,
        ),
        _ => (
            "405 Method Not Allowed",
            "text/plain; charset=utf-8",
            "GET /metrics\n".to_string(),
            Some("GET, HEAD"),
        ),
    };
    let mut out = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n",
        body.len()
    );
    if let Some(allow) = allow {
        out.push_str(&format!("Allow: {allow}\r\n"));
    }
    out.push_str("\r\n");
    let mut bytes = out.into_bytes();
    if method != "HEAD" {
        bytes.extend_from_slice(body.as_bytes());
    }
    bytes
}
