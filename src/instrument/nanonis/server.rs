//! `mamstm sim-server`: the simulated instrument behind the Nanonis TCP protocol, for testing the
//! driver (and other Nanonis clients) without a controller. It listens on several ports like
//! Nanonis, answers the command subset of [`Command`] with the exact layouts, replies with a
//! Nanonis-style error section to unknown commands and bad bodies, closes a connection on a
//! malformed header, records the command stream and can inject faults.

use super::backend::Backend;
use super::codec::{HEADER_LEN, decode_header, response_frame};
use super::commands::Command;
use super::dialect::Dialect;
use super::replies::{Reply, Shape};
use crate::config::settings::SimSettings;
use crate::geom::Pose;
use crate::instrument::sim::{SimHandle, SimInstrument, SimMoiety};
use crate::sim::model::{ResponseModel, SimulationFile};
use anyhow::Context;
use serde::Serialize;
use std::io::Write;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex as StdMutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Mutex;
use tokio::task::JoinHandle;

/// Largest request body the server reads (the subset's requests are tiny).
const MAX_REQUEST: usize = 1 << 20;

/// Requests kept in memory for [`ServerHandle::records`], the most recent ones (~10 MB; a
/// session polls hundreds a second, and the server may run for days). `--record` keeps all.
pub const RECORD_KEEP: usize = 100_000;

/// One request as received.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recorded {
    /// Milliseconds since the server started.
    pub t_ms: f64,
    /// Connection number (in accept order, from 0).
    pub conn: usize,
    /// Command name from the header.
    pub name: String,
    /// The parsed command (absent for unknown commands and bad bodies).
    pub command: Option<Command>,
}

/// What an injected fault does.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultAction {
    /// Close the connection without replying.
    Drop,
    /// Reply with this Nanonis error description.
    Error(String),
    /// Never reply (the connection stays open).
    Stall,
}

/// A one-shot fault: fires on the next matching command.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// Command name it fires on.
    pub command: String,
    /// What it does.
    pub action: FaultAction,
    /// Only while a drag is in progress.
    pub while_dragging: bool,
}

impl std::str::FromStr for Fault {
    type Err = String;
    /// `drop:NAME[:drag]`, `stall:NAME[:drag]`, `error:NAME:DESCRIPTION`.
    fn from_str(s: &str) -> Result<Self, String> {
        let mut it = s.splitn(3, ':');
        let (kind, command, rest) = (it.next().unwrap_or(""), it.next().unwrap_or(""), it.next());
        if command.is_empty() {
            return Err(format!("fault {s:?}: expected KIND:COMMAND[:…]"));
        }
        let (action, while_dragging) = match kind {
            "drop" => (FaultAction::Drop, rest == Some("drag")),
            "stall" => (FaultAction::Stall, rest == Some("drag")),
            "error" => (FaultAction::Error(rest.unwrap_or("injected error").into()), false),
            _ => return Err(format!("fault {s:?}: kind must be drop, stall or error")),
        };
        Ok(Fault {
            command: command.into(),
            action,
            while_dragging,
        })
    }
}

#[derive(Debug)]
struct Shared {
    backend: Mutex<Backend>,
    world: SimHandle,
    record: StdMutex<std::collections::VecDeque<Recorded>>,
    /// How many requests `record` keeps ([`RECORD_KEEP`] unless a test sets fewer).
    record_keep: AtomicUsize,
    record_file: Option<StdMutex<std::fs::File>>,
    faults: StdMutex<Vec<Fault>>,
    t0: Instant,
    next_conn: AtomicUsize,
}

/// A handle on a running server for tests: the command stream, faults, the simulated world.
#[derive(Debug, Clone)]
pub struct ServerHandle(Arc<Shared>);

impl ServerHandle {
    /// The requests received so far, oldest first: all of them, or the last [`RECORD_KEEP`].
    pub fn records(&self) -> Vec<Recorded> {
        self.0.record.lock().unwrap_or_else(|p| p.into_inner()).iter().cloned().collect()
    }
    /// Keeps only the last `n` requests from now on (a test of the bound need not send 100 000).
    pub fn keep_records(&self, n: usize) {
        self.0.record_keep.store(n.max(1), Ordering::Relaxed);
    }
    /// Adds a one-shot fault.
    pub fn inject(&self, f: Fault) {
        self.0.faults.lock().unwrap_or_else(|p| p.into_inner()).push(f);
    }
    /// The simulated world.
    pub fn world(&self) -> SimHandle {
        self.0.world.clone()
    }
    /// From `at_s` into every pulse the current is multiplied by `factor` (None: off).
    pub async fn set_pulse_spike(&self, spike: Option<(f64, f32)>) {
        self.0.backend.lock().await.spike = spike;
    }
}

/// A running sim-server; stops when dropped.
#[derive(Debug)]
pub struct SimServer {
    addrs: Vec<SocketAddr>,
    handle: ServerHandle,
    tasks: Vec<JoinHandle<()>>,
}

impl SimServer {
    /// Listens on `ports` (0 = ephemeral) of `ip`, all backed by the same simulated instrument.
    pub async fn start(ip: IpAddr, ports: &[u16], sim: SimInstrument, dialect: Dialect, record: Option<PathBuf>) -> anyhow::Result<Self> {
        let record_file = match record {
            Some(p) => Some(StdMutex::new(
                // A new file only, as `run --record`: an earlier transcript is never lost.
                std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(&p)
                    .with_context(|| format!("--record {}: a new file is needed (an existing one is never overwritten)", p.display()))?,
            )),
            None => None,
        };
        let world = sim.handle();
        let shared = Arc::new(Shared {
            backend: Mutex::new(Backend::new(sim, dialect)),
            world,
            record: StdMutex::new(std::collections::VecDeque::new()),
            record_keep: AtomicUsize::new(RECORD_KEEP),
            record_file,
            faults: StdMutex::new(Vec::new()),
            t0: Instant::now(),
            next_conn: AtomicUsize::new(0),
        });
        let (mut addrs, mut tasks) = (Vec::new(), Vec::new());
        for &port in ports {
            let l = TcpListener::bind((ip, port)).await.with_context(|| format!("bind {ip}:{port}"))?;
            addrs.push(l.local_addr()?);
            tasks.push(tokio::spawn(accept_loop(l, shared.clone())));
        }
        Ok(Self {
            addrs,
            handle: ServerHandle(shared),
            tasks,
        })
    }

    /// The bound addresses, in the order of the ports given.
    pub fn addrs(&self) -> &[SocketAddr] {
        &self.addrs
    }

    /// Client settings that reach this server: its first port as the main connection, its second
    /// (or the first again) as the control connection, the rest default.
    pub fn nanonis_settings(&self) -> crate::config::settings::NanonisSettings {
        let port = |k: usize| self.addrs.get(k).or(self.addrs.first()).map_or(0, |a| a.port());
        crate::config::settings::NanonisSettings {
            port: port(0),
            control_port: port(1),
            ..Default::default()
        }
    }

    /// The test handle.
    pub fn handle(&self) -> ServerHandle {
        self.handle.clone()
    }
}

impl Drop for SimServer {
    fn drop(&mut self) {
        self.tasks.iter().for_each(|t| t.abort());
    }
}

/// Longest pause of the accept loop after failed accepts.
const ACCEPT_BACKOFF_MAX: Duration = Duration::from_secs(1);

async fn accept_loop(l: TcpListener, shared: Arc<Shared>) {
    let mut conns = tokio::task::JoinSet::new();
    let mut backoff = Duration::ZERO;
    loop {
        match l.accept().await {
            Ok((s, peer)) => {
                backoff = Duration::ZERO;
                let id = shared.next_conn.fetch_add(1, Ordering::SeqCst);
                tracing::info!("connection {id} from {peer}");
                let _ = s.set_nodelay(true);
                conns.spawn(serve(id, s, shared.clone()));
            }
            Err(e) => {
                // Out of file descriptors (EMFILE) the pending connection stays queued and accept
                // fails at once again: without a pause the loop spins a core.
                backoff = (backoff * 2).clamp(Duration::from_millis(5), ACCEPT_BACKOFF_MAX);
                tracing::warn!("accept: {e}; retrying in {} ms", backoff.as_millis());
                tokio::time::sleep(backoff).await;
            }
        }
        while conns.try_join_next().is_some() {}
    }
}

/// Serves one connection until it closes or sends a malformed header.
async fn serve(id: usize, mut s: TcpStream, shared: Arc<Shared>) {
    loop {
        let mut h = [0u8; HEADER_LEN];
        if s.read_exact(&mut h).await.is_err() {
            return;
        }
        let header = match decode_header(&h, MAX_REQUEST) {
            Ok(h) => h,
            Err(e) => {
                // Framing is lost: nothing after this can be trusted.
                tracing::warn!("connection {id}: {e}; closing");
                return;
            }
        };
        let mut body = vec![0u8; header.body_size];
        if s.read_exact(&mut body).await.is_err() {
            return;
        }
        let Some(reply) = answer(id, &header.name, &body, &shared).await else {
            return;
        };
        if header.respond != 0 && s.write_all(&response_frame(&header.name, &reply)).await.is_err() {
            return;
        }
    }
}

/// The response body, or None to drop the connection.
async fn answer(id: usize, name: &str, body: &[u8], shared: &Shared) -> Option<Vec<u8>> {
    let parsed = Command::parse(name, body);
    record(shared, id, name, parsed.as_ref().ok().and_then(|c| c.clone()));
    // Like the controller, a failed command still carries its (zero-valued) return values
    // before the error section; an unknown command has none to carry.
    let error = |d: &str| Shape::of_name(name).map_or(Reply::Empty, Shape::zero).body(Some(d));
    match take_fault(shared, name).await {
        Some(FaultAction::Drop) => return None,
        Some(FaultAction::Stall) => {
            tokio::time::sleep(Duration::from_secs(3600)).await;
            return None;
        }
        Some(FaultAction::Error(d)) => return Some(error(&d)),
        None => {}
    }
    let cmd = match parsed {
        Ok(Some(c)) => c,
        Ok(None) => return Some(error(&format!("Unknown command: {name}"))),
        Err(e) => return Some(error(&format!("Error in command: {name}: invalid arguments: {e}"))),
    };
    if let Some(bad) = cmd.non_finite() {
        return Some(error(&format!("Error in command: {name}: invalid argument {bad} (not a finite number)")));
    }
    let result = shared.backend.lock().await.handle(&cmd).await;
    Some(match result {
        Ok((reply, wait)) => {
            if let Some(w) = wait {
                tokio::time::sleep(w).await;
            }
            reply.body(None)
        }
        Err(d) => error(&format!("Error in command: {name}: {d}")),
    })
}

fn record(shared: &Shared, conn: usize, name: &str, command: Option<Command>) {
    let r = Recorded {
        t_ms: shared.t0.elapsed().as_secs_f64() * 1e3,
        conn,
        name: name.into(),
        command,
    };
    if let Some(f) = &shared.record_file
        && let Ok(line) = serde_json::to_string(&r)
    {
        let _ = writeln!(f.lock().unwrap_or_else(|p| p.into_inner()), "{line}");
    }
    let mut kept = shared.record.lock().unwrap_or_else(|p| p.into_inner());
    let keep = shared.record_keep.load(Ordering::Relaxed);
    while kept.len() >= keep {
        kept.pop_front();
    }
    kept.push_back(r);
}

async fn take_fault(shared: &Shared, name: &str) -> Option<FaultAction> {
    let candidates: Vec<(usize, Fault)> = {
        let f = shared.faults.lock().unwrap_or_else(|p| p.into_inner());
        f.iter().cloned().enumerate().filter(|(_, f)| f.command == name).collect()
    };
    if candidates.is_empty() {
        return None;
    }
    let dragging = shared.backend.lock().await.is_dragging();
    let (i, f) = candidates.into_iter().find(|(_, f)| !f.while_dragging || dragging)?;
    shared.faults.lock().unwrap_or_else(|p| p.into_inner()).remove(i);
    Some(f.action)
}

/// A simulated instrument with one molecule at the origin and default settings.
pub fn default_sim(seed: u64) -> SimInstrument {
    sim_with(seed, &[(0.0, 0.0)])
}

/// A simulated instrument with a molecule at each position (lab nm) and default settings.
pub fn sim_with(seed: u64, molecules: &[(f64, f64)]) -> SimInstrument {
    let m = |&(x, y): &(f64, f64)| SimMoiety {
        pose: Pose { x, y, theta_deg: 0.0 },
        length_nm: 1.2,
        width_nm: 0.6,
        isotropic: false,
        on_surface: true,
        species: 0,
    };
    SimInstrument::new(
        SimSettings::default(),
        ResponseModel::new(SimulationFile::default(), false),
        molecules.iter().map(m).collect(),
        seed,
    )
}

/// The ports `first`, `first + 1`, … (`count` of them), all in 1 … 65535; port 0 alone means one
/// ephemeral port (tests), never several.
pub fn port_range(first: u16, count: u16) -> anyhow::Result<Vec<u16>> {
    if first == 0 && count == 1 {
        return Ok(vec![0]);
    }
    let last = first as u32 + count as u32 - 1;
    if first == 0 || last > 65535 {
        anyhow::bail!(
            "--port {first} --ports {count}: the ports {first} … {last} must lie in 1 … 65535 (--port 0 picks one free port, with --ports 1 only)"
        );
    }
    Ok((first..=last as u16).collect())
}
