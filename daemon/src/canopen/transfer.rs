//! SDO transfers over a [`Link`]: the sans-IO client of
//! `firmware_model::canopen::sdo` driven with the link's clock, one node or
//! many at once.

use std::time::Duration;

use anyhow::{Context, Result};
use firmware_model::canopen::od::ObjectAddress;
use firmware_model::canopen::sdo::{
    ClientOutput, Completed, DownloadMode, Response, SdoClient, SdoError,
};
use firmware_model::canopen::{function_code, node_of, Frame, NodeId};

use crate::canopen::link::{Link, Received};

/// Bytes one upload may carry (a device name, a domain).
pub const SDO_BUFFER_BYTES: usize = 256;

/// Nodes with a transfer in flight at once (every CANopen node id).
pub const SDO_NODES: usize = 127;

/// The client the tools use.
pub type Client = SdoClient<SDO_NODES, SDO_BUFFER_BYTES>;

/// A new client whose transfers time out after `timeout`.
pub fn client(timeout: Duration) -> Box<Client> {
    Box::new(Client::new(timeout))
}

/// SDO requests sent and responses seen per node id: more responses than
/// requests means two devices answer to one node id.
#[derive(Debug, Clone)]
pub struct Tally {
    /// Requests (0x600 + node) sent, by node id.
    pub requests: [u32; 128],
    /// Responses (0x580 + node) seen, by node id.
    pub responses: [u32; 128],
}

impl Default for Tally {
    fn default() -> Self {
        Tally {
            requests: [0; 128],
            responses: [0; 128],
        }
    }
}

impl Tally {
    fn sent(&mut self, frame: &Frame) {
        if let Some(node) = node_of(frame.id(), function_code::SDO_RX) {
            self.requests[usize::from(node.get())] += 1;
        }
    }

    fn seen(&mut self, frame: &Frame) {
        if let Some(node) = node_of(frame.id(), function_code::SDO_TX) {
            self.responses[usize::from(node.get())] += 1;
        }
    }

    /// Sends `frame` on `link`, counting it.
    pub fn send(&mut self, link: &Link, frame: &Frame) -> Result<()> {
        self.sent(frame);
        link.send(frame)
    }

    /// Whether `node` answered more often than it was asked.
    pub fn answered_twice(&self, node: NodeId) -> bool {
        let n = usize::from(node.get());
        self.responses[n] > self.requests[n]
    }
}

/// Runs the client until every transfer in flight has completed, sending
/// what it asks to send; the completions in the order they came. Every
/// SDO frame sent and seen is counted in `tally`.
pub fn finish(
    link: &mut Link,
    client: &mut Client,
    tally: &mut Tally,
) -> Result<Vec<Completed<SDO_BUFFER_BYTES>>> {
    let mut done = Vec::new();
    while let Some(deadline) = client.poll_timeout() {
        let output = match link.recv_until(deadline)? {
            Some(Received::Frame(frame)) => {
                tally.seen(&frame);
                client.on_frame(link.now(), &frame)
            }
            Some(Received::Error) => continue,
            None => client.poll(link.now()),
        };
        handle(link, output, tally, &mut done)?;
    }
    Ok(done)
}

/// Listens until `deadline` and counts the SDO responses that come when
/// no transfer is in flight: a second device's late answers.
pub fn listen_for_strays(link: &mut Link, deadline: Duration, tally: &mut Tally) -> Result<()> {
    while let Some(received) = link.recv_until(deadline)? {
        if let Received::Frame(frame) = received {
            tally.seen(&frame);
        }
    }
    Ok(())
}

fn handle(
    link: &Link,
    output: ClientOutput<SDO_BUFFER_BYTES>,
    tally: &mut Tally,
    done: &mut Vec<Completed<SDO_BUFFER_BYTES>>,
) -> Result<()> {
    if let Some(frame) = output.frame {
        tally.send(link, &frame)?;
    }
    done.extend(output.completed);
    Ok(())
}

/// Reads `address` of `node`: its bytes, or the abort naming node, object
/// and code.
pub fn upload(
    link: &mut Link,
    node: NodeId,
    address: ObjectAddress,
    timeout: Duration,
) -> Result<std::result::Result<Vec<u8>, SdoError>> {
    let mut client = client(timeout);
    let first = client
        .start_upload(link.now(), node, address)
        .with_context(|| format!("starting the SDO upload of {address} from node {node}"))?;
    let mut tally = Tally::default();
    tally.send(link, &first)?;
    let done = finish(link, &mut client, &mut tally)?;
    Ok(only(done).map(|response| match response {
        Response::Uploaded(data) => data.as_bytes().to_vec(),
        Response::Downloaded => Vec::new(),
    }))
}

/// Writes `bytes` to `address` of `node`.
pub fn download(
    link: &mut Link,
    node: NodeId,
    address: ObjectAddress,
    bytes: &[u8],
    timeout: Duration,
) -> Result<std::result::Result<(), SdoError>> {
    let mut client = client(timeout);
    let first = client
        .start_download(link.now(), node, address, bytes, DownloadMode::Auto)
        .with_context(|| format!("starting the SDO download of {address} to node {node}"))?;
    let mut tally = Tally::default();
    tally.send(link, &first)?;
    let done = finish(link, &mut client, &mut tally)?;
    Ok(only(done).map(|_| ()))
}

fn only(
    done: Vec<Completed<SDO_BUFFER_BYTES>>,
) -> std::result::Result<Response<SDO_BUFFER_BYTES>, SdoError> {
    // Invariant: one transfer was started and `finish` runs until none is
    // in flight, so exactly one completion came back.
    done.into_iter()
        .next()
        .expect("one transfer started, one completed")
        .result
}
