//! Termination requests from the operating system, one name each, for the front-ends.
//!
//! Unix: SIGINT, SIGTERM, SIGHUP. Windows (console control events, tokio::signal::windows):
//! Ctrl-C (= SIGINT), Ctrl-Break (= SIGTERM), console closed (= SIGHUP: what Windows' OpenSSH
//! server delivers when the session's pseudo console goes away), log-off and shutdown (= SIGTERM).
//! For the last three Windows ends the process a few seconds after the event whatever it does
//! (tokio parks the handler thread meanwhile), so they always abort at once: docs/windows.md.

/// What a termination request asks of a running session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Stop now, safely (SIGINT, SIGTERM; on Windows also log-off, shutdown, Ctrl-Break).
    Terminate,
    /// The terminal went away (SIGHUP): `[ui] on_hangup` decides.
    Hangup,
    /// The console went away and the process will be ended shortly (Windows' close event):
    /// `on_hangup = "continue"` cannot apply, so abort at once.
    HangupFatal,
}

/// A request that came before any [`Listener`]: 0 none, else its index + 1 in [`EARLY_KINDS`].
static EARLY: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// What an early request was, by its index in [`EARLY`] − 1.
#[cfg(unix)]
const EARLY_KINDS: [(&str, Request); 3] = [
    ("interrupt", Request::Terminate),
    ("SIGTERM", Request::Terminate),
    ("SIGHUP", Request::Hangup),
];
/// What an early request was, by its index in [`EARLY`] − 1.
#[cfg(windows)]
const EARLY_KINDS: [(&str, Request); 3] = [
    ("interrupt", Request::Terminate),
    ("Ctrl-Break", Request::Terminate),
    ("console closed", Request::HangupFatal),
];

/// From now until the first [`Listener`] takes over, a termination request is recorded instead
/// of taking the default action: one that arrives while the run directory is made (before any
/// front-end listens) would otherwise end the process and leave the directory half made. The
/// first listener reports it at once. Called by `run` and `build` before their run directory.
pub fn catch_early() {
    early::catch();
}

/// The request recorded before the first listener, taken (once).
fn take_early() -> Option<(&'static str, Request)> {
    early::release();
    let k = EARLY.swap(0, std::sync::atomic::Ordering::SeqCst);
    EARLY_KINDS.get(usize::from(k).checked_sub(1)?).copied()
}

#[cfg(unix)]
mod early {
    use super::EARLY;
    use std::sync::Mutex;

    /// The recording actions, removed when a listener takes over.
    static IDS: Mutex<Vec<signal_hook_registry::SigId>> = Mutex::new(Vec::new());

    const SIGNALS: [(u8, libc::c_int); 3] = [(1, libc::SIGINT), (2, libc::SIGTERM), (3, libc::SIGHUP)];

    pub fn catch() {
        let mut ids = IDS.lock().unwrap_or_else(|p| p.into_inner());
        // signal-hook-registry installs its handler before the action is in its table: a signal
        // in between ran the previous disposition's "default" as nothing, and was lost (1 start
        // in 15 with SIGTERM at 1 ms). Held pending meanwhile, it arrives once the action is in.
        // Only the main thread runs this early, so its mask is the process's.
        let held = Held::block();
        for (k, sig) in SIGNALS {
            // SAFETY: the action stores to an atomic only, which is async-signal-safe.
            let id = unsafe { signal_hook_registry::register(sig, move || EARLY.store(k, std::sync::atomic::Ordering::SeqCst)) };
            ids.extend(id.ok());
        }
        drop(held);
    }

    /// The three signals blocked on this thread until dropped (then the previous mask again).
    struct Held(libc::sigset_t);

    impl Held {
        fn block() -> Self {
            // SAFETY: sigset_t is plain data; sigemptyset/sigaddset initialise it, and
            // pthread_sigmask only reads `set` and writes `old`.
            unsafe {
                let mut set: libc::sigset_t = std::mem::zeroed();
                let mut old: libc::sigset_t = std::mem::zeroed();
                libc::sigemptyset(&mut set);
                for (_, sig) in SIGNALS {
                    libc::sigaddset(&mut set, sig);
                }
                libc::pthread_sigmask(libc::SIG_BLOCK, &set, &mut old);
                Held(old)
            }
        }
    }

    impl Drop for Held {
        fn drop(&mut self) {
            // SAFETY: restores the mask `block` saved.
            unsafe { libc::pthread_sigmask(libc::SIG_SETMASK, &self.0, std::ptr::null_mut()) };
        }
    }

    pub fn release() {
        for id in IDS.lock().unwrap_or_else(|p| p.into_inner()).drain(..) {
            signal_hook_registry::unregister(id);
        }
    }
}

#[cfg(windows)]
mod early {
    use super::EARLY;
    use std::sync::atomic::Ordering;
    use windows_sys::Win32::System::Console::{CTRL_C_EVENT, CTRL_CLOSE_EVENT, SetConsoleCtrlHandler};

    unsafe extern "system" fn record(kind: u32) -> windows_sys::core::BOOL {
        let k = match kind {
            CTRL_C_EVENT => 1,
            CTRL_CLOSE_EVENT => 3,
            _ => 2, // Ctrl-Break, log-off, shutdown
        };
        EARLY.store(k, Ordering::SeqCst);
        1
    }

    pub fn catch() {
        // SAFETY: registers a handler that only stores to an atomic.
        unsafe { SetConsoleCtrlHandler(Some(record), 1) };
    }

    pub fn release() {
        // SAFETY: removes the handler `catch` added (a no-op when it was never added).
        unsafe { SetConsoleCtrlHandler(Some(record), 0) };
    }
}

/// Resolves with the signal's name when the process is asked to stop (headless front-end).
pub async fn termination() -> &'static str {
    match Listener::new(true) {
        Ok(mut l) => l.next().await.0,
        Err(_) => {
            let _ = tokio::signal::ctrl_c().await;
            "interrupt"
        }
    }
}

/// Handlers installed (at construction, so nothing arriving later takes the default action).
#[derive(Debug)]
pub struct Listener {
    #[cfg(unix)]
    int: Option<tokio::signal::unix::Signal>,
    #[cfg(unix)]
    term: tokio::signal::unix::Signal,
    #[cfg(unix)]
    hup: tokio::signal::unix::Signal,
    #[cfg(windows)]
    c: Option<tokio::signal::windows::CtrlC>,
    #[cfg(windows)]
    brk: tokio::signal::windows::CtrlBreak,
    #[cfg(windows)]
    close: tokio::signal::windows::CtrlClose,
    #[cfg(windows)]
    logoff: tokio::signal::windows::CtrlLogoff,
    #[cfg(windows)]
    shutdown: tokio::signal::windows::CtrlShutdown,
    /// A request from before this listener ([`catch_early`]), reported first.
    early: Option<(&'static str, Request)>,
}

impl Listener {
    /// Installs the handlers; `with_ctrl_c`: also Ctrl-C / SIGINT (a TUI in raw mode reads
    /// Ctrl-C as a key instead). Needs a tokio runtime.
    #[cfg(unix)]
    pub fn new(with_ctrl_c: bool) -> std::io::Result<Self> {
        use tokio::signal::unix::{SignalKind, signal};
        Ok(Self {
            int: if with_ctrl_c { Some(signal(SignalKind::interrupt())?) } else { None },
            term: signal(SignalKind::terminate())?,
            hup: signal(SignalKind::hangup())?,
            early: take_early(),
        })
    }

    /// Installs the handlers; `with_ctrl_c`: also Ctrl-C. Needs a tokio runtime.
    #[cfg(windows)]
    pub fn new(with_ctrl_c: bool) -> std::io::Result<Self> {
        use tokio::signal::windows::{ctrl_break, ctrl_c, ctrl_close, ctrl_logoff, ctrl_shutdown};
        Ok(Self {
            c: if with_ctrl_c { Some(ctrl_c()?) } else { None },
            brk: ctrl_break()?,
            close: ctrl_close()?,
            logoff: ctrl_logoff()?,
            shutdown: ctrl_shutdown()?,
            early: take_early(),
        })
    }

    /// The next termination request and its name.
    #[cfg(unix)]
    pub async fn next(&mut self) -> (&'static str, Request) {
        if let Some(e) = self.early.take() {
            return e;
        }
        let int = async {
            match &mut self.int {
                Some(s) => s.recv().await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = int => ("interrupt", Request::Terminate),
            _ = self.term.recv() => ("SIGTERM", Request::Terminate),
            _ = self.hup.recv() => ("SIGHUP", Request::Hangup),
        }
    }

    /// The next termination request and its name.
    #[cfg(windows)]
    pub async fn next(&mut self) -> (&'static str, Request) {
        if let Some(e) = self.early.take() {
            return e;
        }
        let c = async {
            match &mut self.c {
                Some(s) => s.recv().await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = c => ("interrupt", Request::Terminate),
            _ = self.brk.recv() => ("Ctrl-Break", Request::Terminate),
            _ = self.close.recv() => ("console closed", Request::HangupFatal),
            _ = self.logoff.recv() => ("log-off", Request::Terminate),
            _ = self.shutdown.recv() => ("shutdown", Request::Terminate),
        }
    }
}
