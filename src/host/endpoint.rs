//! The run's control endpoint: accepts local connections, greets them, streams the hub's
//! lines to each through its own writer and passes their commands to the session.

use super::hub::{Hub, Line, Subscription};
use super::protocol::{Ack, ClientMsg, HostHello, HostMsg, MAX_CLIENT_LINE, PROTOCOL, check_version, decode_client, encode, read_line};
use super::transport::{Conn, Listener};
use crate::session::Request;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use tokio::io::{AsyncWriteExt, BufReader, WriteHalf};
use tokio::sync::{mpsc, oneshot, watch};

/// A write that takes longer than this drops the client (it stopped reading).
const WRITE_TIMEOUT: Duration = Duration::from_secs(5);
/// After the session ended, how long a writer waits for a client's last acks.
const LAST_LINES: Duration = Duration::from_millis(300);
/// Commands of one client on their way to the session at once; its further lines wait unread
/// (a client that sends without reading cannot grow the host).
const IN_FLIGHT: u32 = 8;
/// How long a new connection may take to say hello.
const HELLO_DUE: Duration = Duration::from_secs(10);
/// Clients served at once; more are refused in one line (each holds a descriptor).
pub const MAX_CLIENTS: usize = 64;

/// Who the host is, for the greeting.
#[derive(Debug, Clone)]
struct Identity {
    run: String,
    pid: u32,
}

/// A running endpoint; dropping it stops accepting and removes the socket.
#[derive(Debug)]
pub struct Endpoint {
    task: tokio::task::JoinHandle<()>,
    /// The socket path or pipe name.
    pub address: PathBuf,
    writers: Arc<AtomicUsize>,
}

impl Endpoint {
    /// After the session ended: waits (at most `within`) until every client got its last lines
    /// (acks, the final snapshot), so a process that exits next does not cut them off.
    pub async fn finish(self, within: Duration) {
        let until = tokio::time::Instant::now() + within;
        while self.writers.load(Ordering::SeqCst) > 0 && tokio::time::Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}

/// Counts a writer while it lives.
struct Counted(Arc<AtomicUsize>);

impl Counted {
    fn new(n: &Arc<AtomicUsize>) -> Self {
        n.fetch_add(1, Ordering::SeqCst);
        Self(n.clone())
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Drop for Endpoint {
    fn drop(&mut self) {
        // Aborting the accept loop drops the listener, which removes the socket file.
        self.task.abort();
    }
}

/// Starts hosting the run in `run_dir` over `hub`.
pub async fn serve(hub: Hub, run_dir: &Path) -> std::io::Result<Endpoint> {
    let mut listener = Listener::bind(run_dir).await?;
    let address = listener.path().to_path_buf();
    let id = Identity {
        run: super::transport::run_id(run_dir),
        pid: std::process::id(),
    };
    tracing::info!(target: "mamstm::host", "endpoint at {}", address.display());
    let writers = Arc::new(AtomicUsize::new(0));
    let count = writers.clone();
    let task = tokio::spawn(async move {
        loop {
            match listener.accept().await {
                Ok(Ok(mut conn)) if count.load(Ordering::SeqCst) >= MAX_CLIENTS => {
                    tracing::warn!(target: "mamstm::host", "refused a client: {MAX_CLIENTS} are connected");
                    tokio::spawn(async move {
                        let why = format!("refused: {MAX_CLIENTS} clients are connected to this run already");
                        let _ = write(&mut conn, &encode(&HostMsg::Error(why))).await;
                        let _ = conn.shutdown().await;
                    });
                }
                Ok(Ok(conn)) => {
                    tokio::spawn(connection(hub.clone(), conn, id.clone(), Counted::new(&count)));
                }
                Ok(Err((mut conn, why))) => {
                    tracing::warn!(target: "mamstm::host", "{why}");
                    tokio::spawn(async move {
                        let _ = write(&mut conn, &encode(&HostMsg::Error(why))).await;
                        let _ = conn.shutdown().await;
                    });
                }
                Err(e) => {
                    tracing::error!(target: "mamstm::host", "accept: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        }
    });
    Ok(Endpoint { task, address, writers })
}

async fn write<W: AsyncWriteExt + Unpin>(w: &mut W, line: &str) -> Result<(), String> {
    match tokio::time::timeout(WRITE_TIMEOUT, w.write_all(line.as_bytes())).await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err(format!("no progress writing for {} s", WRITE_TIMEOUT.as_secs())),
    }
}

/// Reads the client's hello; None when it left or spoke another protocol (told so).
async fn greet<R: tokio::io::AsyncBufRead + Unpin>(r: &mut R, w: &mut WriteHalf<Conn>) -> Option<bool> {
    loop {
        let line = read_line(r, MAX_CLIENT_LINE).await.ok()??;
        let reply = match decode_client(&line) {
            Ok(ClientMsg::Hello(h)) => match check_version(h.protocol, "client") {
                Ok(()) => return Some(h.watch),
                Err(e) => {
                    let _ = write(w, &encode(&HostMsg::Error(e))).await;
                    return None;
                }
            },
            Ok(ClientMsg::Command(_)) => format!("say hello first: {{\"hello\":{{\"protocol\":{PROTOCOL}}}}}"),
            Err(e) => e,
        };
        write(w, &encode(&HostMsg::Error(reply))).await.ok()?;
    }
}

/// One client: greeting, replay, then its writer and its commands.
async fn connection(hub: Hub, conn: Conn, id: Identity, counted: Counted) {
    let (r, mut w) = tokio::io::split(conn);
    let mut r = BufReader::new(r);
    // A hello is due at once: a connection that never greets must not hold a client's place.
    let Ok(Some(watching)) = tokio::time::timeout(HELLO_DUE, greet(&mut r, &mut w)).await else {
        let _ = w.shutdown().await;
        return;
    };
    let (kill_tx, kill) = oneshot::channel();
    let sub = hub.subscribe(watching, kill_tx);
    let hello = HostHello {
        protocol: PROTOCOL,
        program: format!("mamstm {}", env!("CARGO_PKG_VERSION")),
        run: id.run,
        pid: id.pid,
        replay: sub.replay.len(),
    };
    let Subscription { replay, queue, own, .. } = sub;
    let mut encoded = hub.encoded.clone();
    encoded.mark_unchanged();
    let mut first = encode(&HostMsg::Hello(hello));
    if watching {
        // The session's current state, not the coalesced copy that may be 50 ms old.
        let now = hub.snapshots.borrow().clone();
        first.push_str(&encode(&HostMsg::Snapshot(Box::new((*now).clone()))));
    }
    if write(&mut w, &first).await.is_err() {
        return;
    }
    for l in &replay {
        if write(&mut w, l).await.is_err() {
            return;
        }
    }
    let (gone_tx, gone) = oneshot::channel();
    tokio::spawn(async move {
        writer(w, queue, watching.then_some(encoded), kill, gone).await;
        drop(counted);
    });
    let in_flight = Arc::new(tokio::sync::Semaphore::new(IN_FLIGHT as usize));
    commands(&hub, &mut r, &own, watching, &in_flight).await;
    // The client stopped sending (it left, or half-closed after its command): once its last
    // acks are queued, the writer sends them and closes, so no descriptor is kept for a client
    // that is gone until the next line fails to reach it.
    let _ = in_flight.acquire_many(IN_FLIGHT).await;
    let _ = gone_tx.send(());
}

/// Takes the client's commands to the session until it leaves.
async fn commands<R: tokio::io::AsyncBufRead + Unpin>(
    hub: &Hub,
    r: &mut R,
    own: &mpsc::Sender<Line>,
    watching: bool,
    in_flight: &Arc<tokio::sync::Semaphore>,
) {
    loop {
        // At most IN_FLIGHT commands of this client at once: the next line is read only then.
        let Ok(permit) = in_flight.clone().acquire_owned().await else {
            return;
        };
        // A client its writer gave up on (it stopped reading) is not read from either.
        let read = tokio::select! {
            l = read_line(r, MAX_CLIENT_LINE) => l,
            () = own.closed() => return,
        };
        let line = match read {
            Ok(Some(l)) => l,
            Ok(None) => return,
            Err(e) => {
                let _ = own.send(encode(&HostMsg::Error(e.to_string())).into()).await;
                return;
            }
        };
        if line.trim().is_empty() {
            continue;
        }
        let c = match decode_client(&line) {
            Ok(ClientMsg::Command(c)) => c,
            Ok(ClientMsg::Hello(_)) => {
                let _ = own.send(encode(&HostMsg::Error("already greeted".into())).into()).await;
                continue;
            }
            Err(e) => {
                let _ = own.send(encode(&HostMsg::Error(e)).into()).await;
                continue;
            }
        };
        let (ack, rx) = oneshot::channel();
        let name = c.command.name();
        tracing::debug!(target: "mamstm::host", "command from a client: {:?}", c.command);
        let sent = hub.commands.send(Request { command: c.command, ack }).await;
        let (own, snaps) = (own.clone(), hub.snapshots.clone());
        tokio::spawn(async move {
            let result = match sent {
                Ok(()) => rx.await.unwrap_or_else(|_| Err("the session has ended".into())),
                Err(_) => Err("the session has ended".into()),
            };
            if let Err(e) = &result {
                tracing::debug!(target: "mamstm::host", "{name} refused: {e}");
            }
            if watching {
                // The session published before it acknowledged: the effect travels ahead of the ack.
                let s = snaps.borrow().clone();
                let _ = own.send(encode(&HostMsg::Snapshot(Box::new((*s).clone()))).into()).await;
            }
            let _ = own.send(encode(&HostMsg::Ack(Ack { id: c.id, result })).into()).await;
            drop(permit);
        });
    }
}

/// Writes the client's lines and the latest snapshot; ends when the client is dropped (told
/// so), when the session has ended (after the last lines), or when the client stops reading.
async fn writer(
    mut w: WriteHalf<Conn>,
    mut queue: mpsc::Receiver<Line>,
    mut encoded: Option<watch::Receiver<Line>>,
    mut kill: oneshot::Receiver<String>,
    mut gone: oneshot::Receiver<()>,
) {
    loop {
        let line: Line = tokio::select! {
            biased;
            g = &mut gone, if !gone.is_terminated() => {
                if g.is_ok() {
                    // The client left: what is queued for it now (its acks), then close.
                    while let Ok(l) = queue.try_recv() {
                        if write(&mut w, &l).await.is_err() { break; }
                    }
                    break;
                }
                continue;
            }
            k = &mut kill => {
                match k {
                    Ok(why) => {
                        let _ = write(&mut w, &encode(&HostMsg::Dropped(why))).await;
                        break;
                    }
                    // The session ended: send what is queued (acks still on their way
                    // included) and the final state, then close.
                    Err(_) => {
                        while let Ok(Some(l)) = tokio::time::timeout(LAST_LINES, queue.recv()).await {
                            if write(&mut w, &l).await.is_err() { break; }
                        }
                        let last = encoded.as_ref().map(|e| e.borrow().clone());
                        if let Some(l) = last { let _ = write(&mut w, &l).await; }
                        break;
                    }
                }
            }
            l = queue.recv() => match l { Some(l) => l, None => break },
            c = async { encoded.as_mut().expect("guarded").changed().await }, if encoded.is_some() => match c {
                Ok(()) => encoded.as_mut().expect("guarded").borrow_and_update().clone(),
                Err(_) => {
                    encoded.take().expect("guarded").borrow().clone()
                }
            },
        };
        if let Err(e) = write(&mut w, &line).await {
            tracing::warn!(target: "mamstm::host", "client dropped: {e}");
            break;
        }
    }
    let _ = tokio::time::timeout(Duration::from_secs(1), w.shutdown()).await;
}
