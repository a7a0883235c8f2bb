//! The remote session: a [`SessionHandle`] whose snapshots, events and acknowledgements come
//! from a run's endpoint, so the TUI and the headless printer drive an attached run exactly as
//! they drive an in-process one.

use super::protocol::{
    ClientHello, ClientMsg, CommandMsg, HostHello, HostMsg, MAX_HOST_LINE, PROTOCOL, check_version, decode_host, encode, read_line,
};
use super::transport::{Conn, connect};
use crate::session::record::StepRecord;
use crate::session::{Event, Request, SessionHandle, Snapshot};
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use tokio::io::{AsyncWriteExt, BufReader, ReadHalf};
use tokio::sync::{mpsc, oneshot, watch};

/// How long a host may take to greet (and, when watching, to send its snapshot).
const GREETING_DUE: std::time::Duration = std::time::Duration::from_secs(10);
/// The words of the refusal of a host that greets as another run (see [`attach_conn`]).
pub const ANOTHER_RUN: &str = "answers as run";
/// Room for the replayed events plus live ones before the front-end reads them.
const EVENTS_QUEUE: usize = 2048;

/// The state of the connection to the host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkState {
    /// Connected; updates flow.
    Connected,
    /// The run ended and the host closed the connection.
    Ended,
    /// The connection broke (host gone, or it dropped this client); why.
    Lost(String),
}

/// What a front-end shows about its attachment: the run and the link's state.
#[derive(Debug, Clone)]
pub struct Link {
    /// The run's id.
    pub run: String,
    state: Arc<Mutex<LinkState>>,
    /// This client is leaving (its front-end ended: detach, quit): the host's close that follows
    /// is its answer, not a lost connection.
    leaving: Arc<std::sync::atomic::AtomicBool>,
}

impl Link {
    /// The current state.
    pub fn state(&self) -> LinkState {
        self.state.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    fn set(&self, s: LinkState) {
        *self.state.lock().unwrap_or_else(|p| p.into_inner()) = s;
    }

    fn leaving(&self) -> bool {
        self.leaving.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// An attached run.
#[derive(Debug)]
pub struct Remote {
    /// The handle the front-ends consume.
    pub handle: SessionHandle,
    /// Step records (for `attach --json`).
    pub steps: mpsc::Receiver<StepRecord>,
    /// The host's greeting.
    pub hello: HostHello,
    /// The link's state.
    pub link: Link,
}

type Pending = Arc<Mutex<HashMap<u64, oneshot::Sender<Result<(), String>>>>>;

/// Connects to the run in `run_dir` and greets it; `watch` = false for one-shot commands.
pub async fn attach(run_dir: &Path, watch: bool) -> Result<Remote, String> {
    let conn = connect(run_dir).await.map_err(|e| e.to_string())?;
    attach_conn(conn, watch, Some(&super::transport::run_id(run_dir))).await
}

/// Greets an open connection and starts the remote session over it; `expect` is the run asked
/// for, refused when the host greets as another run (a socket planted or linked into the run
/// directory would otherwise let `ctl … abort` abort the wrong run).
pub async fn attach_conn(conn: Conn, watch: bool, expect: Option<&str>) -> Result<Remote, String> {
    let (r, mut w) = tokio::io::split(conn);
    let mut r = BufReader::new(r);
    let hello = encode(&ClientMsg::Hello(ClientHello { protocol: PROTOCOL, watch }));
    // A host that refuses us (another user) may close before reading: its reason still waits.
    let sent = w.write_all(hello.as_bytes()).await;
    // The whole greeting is due at once: a host that trickles bytes must not hold `ctl` or
    // `runs` for minutes, one read timeout at a time.
    let due = tokio::time::Instant::now() + GREETING_DUE;
    let late = || format!("the host did not greet within {} s", GREETING_DUE.as_secs());
    let hello = match (tokio::time::timeout_at(due, next(&mut r)).await.map_err(|_| late())?, sent) {
        (Ok(HostMsg::Hello(h)), Ok(())) => h,
        (Ok(HostMsg::Error(e)), _) => return Err(e),
        (Ok(_) | Err(_), Err(e)) => return Err(format!("sending the greeting: {e}")),
        (Err(e), Ok(())) => return Err(e),
        (Ok(other), Ok(())) => return Err(format!("the host did not greet first (sent {other:?})")),
    };
    check_version(hello.protocol, "run's host")?;
    if let Some(want) = expect.filter(|w| *w != hello.run) {
        return Err(format!(
            "the endpoint in run {want} {ANOTHER_RUN} {} (pid {}): refused, it is another run's (a socket linked or copied into the directory?)",
            hello.run, hello.pid
        ));
    }
    let first = if watch {
        match tokio::time::timeout_at(due, next(&mut r)).await.map_err(|_| late())?? {
            HostMsg::Snapshot(s) => *s,
            other => return Err(format!("the host sent {other:?} instead of the snapshot")),
        }
    } else {
        Snapshot::default()
    };
    let (snap_tx, snapshots) = watch::channel(Arc::new(first));
    let (ev_tx, events) = mpsc::channel(EVENTS_QUEUE);
    let (st_tx, steps) = mpsc::channel(EVENTS_QUEUE);
    let (cmd_tx, cmd_rx) = mpsc::channel(64);
    let pending: Pending = Arc::default();
    let link = Link {
        run: hello.run.clone(),
        state: Arc::new(Mutex::new(LinkState::Connected)),
        leaving: Arc::default(),
    };
    tokio::spawn(read_host(r, snap_tx, ev_tx, st_tx, pending.clone(), link.clone()));
    tokio::spawn(send_commands(w, cmd_rx, pending, link.clone()));
    Ok(Remote {
        handle: SessionHandle {
            commands: cmd_tx,
            snapshots,
            events,
        },
        steps,
        hello,
        link,
    })
}

async fn next(r: &mut BufReader<ReadHalf<Conn>>) -> Result<HostMsg, String> {
    match read_line(r, MAX_HOST_LINE).await {
        Ok(Some(l)) => decode_host(&l),
        Ok(None) => Err("the host closed the connection".into()),
        Err(e) => Err(format!("reading from the host: {e}")),
    }
}

/// Applies the host's lines to the local channels until the connection ends.
async fn read_host(
    mut r: BufReader<ReadHalf<Conn>>,
    snaps: watch::Sender<Arc<Snapshot>>,
    events: mpsc::Sender<Event>,
    steps: mpsc::Sender<StepRecord>,
    pending: Pending,
    link: Link,
) {
    let mut ended_said = false;
    let why = loop {
        let line = match read_line(&mut r, MAX_HOST_LINE).await {
            Ok(Some(l)) => l,
            Ok(None) => break None,
            Err(e) => break Some(format!("reading from the host: {e}")),
        };
        match decode_host(&line) {
            Ok(HostMsg::Snapshot(s)) => {
                snaps.send_replace(Arc::new(*s));
            }
            Ok(HostMsg::Event(e)) => {
                // The session's last word: a close after it is the end, even if the final
                // snapshot did not make it out of a loaded host before it exited.
                ended_said |= matches!(e, Event::Aborted | Event::Finished);
                let _ = events.try_send(e);
            }
            Ok(HostMsg::Step(s)) => {
                let _ = steps.try_send(*s);
            }
            Ok(HostMsg::Ack(a)) => {
                if let Some(tx) = pending.lock().unwrap_or_else(|p| p.into_inner()).remove(&a.id) {
                    let _ = tx.send(a.result);
                }
            }
            Ok(HostMsg::Error(e)) => {
                let _ = events.try_send(Event::Error(format!("host: {e}")));
            }
            Ok(HostMsg::Dropped(why)) => break Some(format!("dropped by the host: {why}")),
            Ok(HostMsg::Hello(_)) => {}
            Err(e) => tracing::warn!(target: "mamstm::attach", "{e}"),
        }
    };
    let ended = ended_said || snaps.borrow().status.is_final();
    link.set(match (why, ended) {
        (None, true) => LinkState::Ended,
        // A detach: the run goes on (the host closed because this client said it was done).
        (None, false) if link.leaving() => LinkState::Connected,
        (None, false) => LinkState::Lost("the host closed the connection".into()),
        (Some(w), _) => LinkState::Lost(w),
    });
    for (_, tx) in pending.lock().unwrap_or_else(|p| p.into_inner()).drain() {
        let _ = tx.send(Err("the connection to the run was lost".into()));
    }
    // Dropping the senders tells the front-end the stream is over.
}

/// Sends the front-end's commands to the host, keeping their ack channels by id.
async fn send_commands(mut w: tokio::io::WriteHalf<Conn>, mut rx: mpsc::Receiver<Request>, pending: Pending, link: Link) {
    let mut id = 0u64;
    while let Some(req) = rx.recv().await {
        id += 1;
        pending.lock().unwrap_or_else(|p| p.into_inner()).insert(id, req.ack);
        let line = encode(&ClientMsg::Command(CommandMsg { id, command: req.command }));
        if w.write_all(line.as_bytes()).await.is_err()
            && let Some(tx) = pending.lock().unwrap_or_else(|p| p.into_inner()).remove(&id)
        {
            let _ = tx.send(Err("the connection to the run was lost".into()));
        }
    }
    // Every commander is gone: the front-end has ended. Said before the half-close, whose answer
    // (the host closing its side) can reach the reader before the front-end reads the state.
    link.leaving.store(true, std::sync::atomic::Ordering::SeqCst);
    let _ = w.shutdown().await;
}
