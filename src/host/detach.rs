//! `mamstm run --detach`: starts the run in a background process of its own (new session /
//! process group, no console), waits until its session is up, and says how to attach.
//!
//! The background process is `mamstm run --host …`: once its endpoint listens and the session
//! has left "starting", it writes `READY <run dir>` on stdout, then points stdout and stderr at
//! the run's `host.log`. Anything else before EOF is the reason it did not start.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

/// The line the host writes when it is up.
pub const READY: &str = "READY ";

/// The arguments of the background process: ours with `--detach` replaced by `--host` (after
/// the subcommand, `run` or `build`).
pub fn host_args(args: impl Iterator<Item = std::ffi::OsString>) -> Vec<std::ffi::OsString> {
    let mut out: Vec<std::ffi::OsString> = args.filter(|a| a != "--detach").collect();
    if out.first().is_none_or(|a| a != "run" && a != "build") {
        out.insert(0, "run".into());
    }
    out.insert(1, "--host".into());
    out
}

/// Spawns the host, waits for it to be up; prints the run id and how to attach.
pub fn spawn() -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.args(host_args(std::env::args_os().skip(1)))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    own_session(&mut cmd);
    let mut child = cmd.spawn().map_err(|e| anyhow::anyhow!("cannot start the background run: {e}"))?;
    let mut out = BufReader::new(child.stdout.take().expect("piped"));
    let mut line = String::new();
    while out.read_line(&mut line).unwrap_or(0) > 0 {
        if let Some(dir) = line.trim_end().strip_prefix(READY) {
            let dir = PathBuf::from(dir);
            print_started(&dir, child.id());
            return Ok(ExitCode::SUCCESS);
        }
        line.clear();
    }
    let mut err = String::new();
    let _ = child.stderr.take().expect("piped").read_to_string(&mut err);
    let status = child.wait()?;
    let why = err
        .lines()
        .rev()
        .find(|l| l.starts_with("error") || l.contains("failed") || l.contains("stopped"))
        .or(err.lines().last())
        .unwrap_or("no output");
    eprintln!("error: the run did not start ({status}): {why}");
    Ok(ExitCode::FAILURE)
}

fn print_started(dir: &Path, pid: u32) {
    let id = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    println!(
        "run {id} started in the background (pid {pid}); its output goes to {}",
        dir.join(super::HOST_LOG).display()
    );
    // With --runs-dir the run is not where `attach` looks by default: say where it is.
    let given = std::env::args().any(|a| a == "--runs-dir" || a.starts_with("--runs-dir="));
    let (short, runs_flag) = (
        id.rsplit('-').next().unwrap_or(&id).to_string(),
        dir.parent()
            .filter(|_| given)
            .map(|r| format!(" --runs-dir {}", r.display()))
            .unwrap_or_default(),
    );
    println!("attach with: mamstm attach {id}{runs_flag}");
    // Any unique part of the id names the run: the short suffix is enough.
    println!("status: mamstm ctl {short} status{runs_flag}   abort: mamstm ctl {short} abort{runs_flag}");
}

/// Detaches the child from our terminal: a new session on Unix (no SIGHUP when the SSH link
/// drops), no console and a new process group on Windows.
fn own_session(cmd: &mut Command) {
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: setsid is async-signal-safe and touches no memory of the parent.
        unsafe {
            cmd.pre_exec(|| {
                libc::setsid();
                Ok(())
            });
        }
    }
    #[cfg(windows)]
    {
        use std::os::windows::process::CommandExt;
        const DETACHED_PROCESS: u32 = 0x0000_0008;
        const CREATE_NEW_PROCESS_GROUP: u32 = 0x0000_0200;
        cmd.creation_flags(DETACHED_PROCESS | CREATE_NEW_PROCESS_GROUP);
    }
}

/// In the host: announces readiness to the parent, then sends stdout and stderr to the log.
pub fn announce(run_dir: &Path) -> std::io::Result<()> {
    use std::io::Write;
    let log = crate::plain_file::member_with(&run_dir.join(super::HOST_LOG), std::fs::OpenOptions::new().create(true).append(true))?;
    let mut out = std::io::stdout().lock();
    // A parent gone (killed, its SSH link dropped) cannot read this: the run goes on anyway.
    let _ = writeln!(out, "{READY}{}", run_dir.display()).and_then(|()| out.flush());
    redirect(&log)
}

#[cfg(unix)]
fn redirect(log: &std::fs::File) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: dup2 onto the standard descriptors; the file outlives the call (dup'ed).
    let ok = unsafe { libc::dup2(log.as_raw_fd(), 1) >= 0 && libc::dup2(log.as_raw_fd(), 2) >= 0 };
    if ok { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

#[cfg(windows)]
fn redirect(log: &std::fs::File) -> std::io::Result<()> {
    use std::os::windows::io::IntoRawHandle;
    use windows_sys::Win32::System::Console::{STD_ERROR_HANDLE, STD_OUTPUT_HANDLE, SetStdHandle};
    // Two handles of their own, never closed: they serve the process's whole life.
    let (a, b) = (log.try_clone()?.into_raw_handle(), log.try_clone()?.into_raw_handle());
    // SAFETY: the handles are valid and owned by nobody else from here on.
    let ok = unsafe { SetStdHandle(STD_OUTPUT_HANDLE, a as _) != 0 && SetStdHandle(STD_ERROR_HANDLE, b as _) != 0 };
    if ok { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// Longest wait for the session to leave "starting" before announcing anyway.
const UP_WAIT: std::time::Duration = std::time::Duration::from_secs(120);

/// The background process's front-end, which is none: announces readiness once the session is
/// up, then waits for its end; a termination signal aborts it safely.
pub async fn host(
    mut handle: crate::session::SessionHandle,
    mut task: tokio::task::JoinHandle<crate::session::run::Outcome>,
    run_dir: Option<&Path>,
) -> anyhow::Result<crate::session::run::Outcome> {
    use crate::session::{Command as C, RunStatus};
    let ended = |r: Result<_, tokio::task::JoinError>| r.map_err(|e| anyhow::anyhow!("session task: {e}"));
    let commander = handle.commander();
    let up = tokio::time::timeout(UP_WAIT, async {
        loop {
            let s = handle.snapshots.borrow_and_update().status.clone();
            if s != RunStatus::Starting {
                return s;
            }
            if handle.snapshots.changed().await.is_err() {
                return handle.snapshots.borrow().status.clone();
            }
        }
    })
    .await
    .unwrap_or(RunStatus::Starting);
    if up.is_final() {
        let why = match &up {
            RunStatus::Failed(w) => w.clone(),
            s => s.label().to_string(),
        };
        crate::util::note_line(&format!("error: the session stopped before it was up: {why}"));
        return ended(task.await);
    }
    let Some(dir) = run_dir else {
        let _ = commander.send(C::Abort).await;
        anyhow::bail!("a detached run needs a run directory");
    };
    if let Err(e) = announce(dir) {
        let _ = commander.send(C::Abort).await;
        let _ = task.await;
        anyhow::bail!("{}: {e}", dir.join(super::HOST_LOG).display());
    }
    tracing::info!(target: "mamstm::host", "detached run up in {}", dir.display());
    tokio::select! {
        sig = crate::signals::termination() => {
            crate::util::note_line(&format!("{sig}: aborting, bringing the instrument to the safe state"));
            let _ = commander.send(C::Abort).await;
            ended(task.await)
        }
        r = &mut task => ended(r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detach_becomes_host() {
        let a = host_args(["run", "--detach", "--fast"].iter().map(Into::into));
        assert_eq!(a, ["run", "--host", "--fast"].map(std::ffi::OsString::from).to_vec());
        let b = host_args(["build", "ring.toml", "--detach"].iter().map(Into::into));
        assert_eq!(b, ["build", "--host", "ring.toml"].map(std::ffi::OsString::from).to_vec());
    }
}
