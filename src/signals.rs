//! Termination signals: Ctrl-C everywhere; SIGTERM and SIGHUP on Unix. (On Windows, closing the
//! console or Ctrl-Break arrive as ctrl_c / ctrl_break; SIGHUP has no equivalent: run inside
//! a terminal multiplexer or as a service.)

/// Resolves with the signal's name when the process is asked to stop.
pub async fn termination() -> &'static str {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let (mut term, mut hup) = match (signal(SignalKind::terminate()), signal(SignalKind::hangup())) {
            (Ok(t), Ok(h)) => (t, h),
            _ => {
                let _ = tokio::signal::ctrl_c().await;
                return "interrupt";
            }
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => "interrupt",
            _ = term.recv() => "SIGTERM",
            _ = hup.recv() => "SIGHUP",
        }
    }
    #[cfg(windows)]
    {
        let mut brk = match tokio::signal::windows::ctrl_break() {
            Ok(b) => b,
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
                return "interrupt";
            }
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => "interrupt",
            _ = brk.recv() => "Ctrl-Break",
        }
    }
    #[cfg(not(any(unix, windows)))]
    {
        let _ = tokio::signal::ctrl_c().await;
        "interrupt"
    }
}
