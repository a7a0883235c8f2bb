//! The local transport of the endpoint: a Unix domain socket in the run directory (mode 0600,
//! peer uid checked) on Unix, a named pipe limited to the owner on Windows (see pipe.rs).
//! Nothing listens on the network.

use std::io;
use std::path::{Path, PathBuf};
use tokio::io::{AsyncRead, AsyncWrite};

/// The id a run's host greets with: its directory's name (of the canonical path, so `.` or a
/// trailing separator names the same run).
pub fn run_id(run_dir: &Path) -> String {
    let full = std::fs::canonicalize(run_dir).unwrap_or_else(|_| run_dir.to_path_buf());
    full.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// Whether the run's endpoint answers a connection now.
pub fn attachable(run_dir: &Path) -> bool {
    present(run_dir) && answers(run_dir)
}

/// A connected byte stream, either side.
pub trait Stream: AsyncRead + AsyncWrite + Unpin + Send {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send> Stream for T {}

/// A boxed connection.
pub type Conn = Box<dyn Stream>;

/// The file name of the control socket in a run directory.
pub const SOCKET: &str = "control.sock";

/// Where a run's endpoint is: the socket path (Unix) or the pipe name (Windows).
pub fn address(run_dir: &Path) -> PathBuf {
    #[cfg(unix)]
    {
        run_dir.join(SOCKET)
    }
    #[cfg(windows)]
    {
        super::pipe::name(run_dir)
    }
}

/// Whether the run directory shows an endpoint (the socket file exists; on Windows, always
/// unknown until a connection is tried).
pub fn present(run_dir: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        // A socket of its own: a link planted at the name would lead to another run's host.
        std::fs::symlink_metadata(address(run_dir)).is_ok_and(|m| m.file_type().is_socket())
    }
    #[cfg(windows)]
    {
        let _ = run_dir;
        true
    }
}

/// Refuses a symbolic link at the socket's name (Unix): the host would refuse to serve through
/// it and a client would reach whatever run it points to.
#[cfg(unix)]
fn refuse_link(path: &Path) -> io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{}: is a symbolic link; refused: a run's socket is never reached through a link (remove the link)",
                path.display()
            ),
        )),
        _ => Ok(()),
    }
}

/// The listening side.
#[derive(Debug)]
pub struct Listener {
    #[cfg(unix)]
    inner: tokio::net::UnixListener,
    #[cfg(windows)]
    inner: super::pipe::PipeListener,
    path: PathBuf,
}

/// Refuses a socket path the kernel cannot take (sun_path has 108 bytes).
#[cfg(unix)]
fn check_len(path: &Path) -> io::Result<()> {
    let n = path.as_os_str().len();
    if n > 107 {
        return Err(io::Error::other(format!(
            "{}: {n} bytes, Unix sockets allow 107: use a shorter runs_dir (a relative one counts from the working directory)",
            path.display()
        )));
    }
    Ok(())
}

impl Listener {
    /// Binds the run's endpoint; a stale socket left by a dead process is replaced, a live
    /// one is an error. Must be called inside a tokio runtime.
    pub async fn bind(run_dir: &Path) -> io::Result<Self> {
        let path = address(run_dir);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            check_len(&path)?;
            refuse_link(&path)?;
            if path.exists() {
                if tokio::net::UnixStream::connect(&path).await.is_ok() {
                    return Err(io::Error::new(
                        io::ErrorKind::AddrInUse,
                        format!("{}: another process hosts this run", path.display()),
                    ));
                }
                std::fs::remove_file(&path)?;
            }
            let inner = tokio::net::UnixListener::bind(&path)?;
            // Owner only; a connection in the instant before this is still refused by the uid check.
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))?;
            Ok(Self { inner, path })
        }
        #[cfg(windows)]
        {
            let inner = super::pipe::PipeListener::bind(&path)?;
            Ok(Self { inner, path })
        }
    }

    /// The next connection from the run's owner; others are answered with `refused` and closed.
    pub async fn accept(&mut self) -> io::Result<Result<Conn, (Conn, String)>> {
        #[cfg(unix)]
        {
            let (s, _) = self.inner.accept().await?;
            let mine = euid();
            match s.peer_cred() {
                Ok(c) if c.uid() == mine => Ok(Ok(Box::new(s))),
                Ok(c) => Ok(Err((
                    Box::new(s),
                    format!("refused: uid {} is not the run's owner (uid {mine})", c.uid()),
                ))),
                Err(e) => Ok(Err((Box::new(s), format!("refused: peer credentials unknown ({e})")))),
            }
        }
        #[cfg(windows)]
        {
            // The pipe's security descriptor admits the owner only; the system enforces it.
            self.inner.accept().await.map(|c| Ok(Box::new(c) as Conn))
        }
    }

    /// The socket path or pipe name.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(unix)]
fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

#[cfg(unix)]
impl Drop for Listener {
    fn drop(&mut self) {
        // The socket file says "a host may be here"; a clean end removes it.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Connects to a run's endpoint.
pub async fn connect(run_dir: &Path) -> io::Result<Conn> {
    let path = address(run_dir);
    #[cfg(unix)]
    {
        check_len(&path)?;
        refuse_link(&path)?;
        Ok(Box::new(tokio::net::UnixStream::connect(&path).await?))
    }
    #[cfg(windows)]
    {
        Ok(Box::new(super::pipe::connect(&path).await?))
    }
}

/// Whether the socket at `path` answers a greeting as run `id` within a second or two (a socket
/// hard-linked in from another run answers as that run).
#[cfg(unix)]
fn greets_as(path: &Path, id: &str) -> bool {
    use super::protocol::{ClientHello, ClientMsg, HostMsg, PROTOCOL, decode_host, encode};
    use std::io::{BufRead, Read, Write};
    let Ok(mut s) = std::os::unix::net::UnixStream::connect(path) else {
        return false;
    };
    let limit = Some(std::time::Duration::from_secs(2));
    let hello = encode(&ClientMsg::Hello(ClientHello {
        protocol: PROTOCOL,
        watch: false,
    }));
    if s.set_read_timeout(limit)
        .and_then(|()| s.set_write_timeout(limit))
        .and_then(|()| s.write_all(hello.as_bytes()))
        .is_err()
    {
        return false;
    }
    let mut line = String::new();
    let read = std::io::BufReader::new(s.take(64 * 1024)).read_line(&mut line);
    read.is_ok() && matches!(decode_host(line.trim_end()), Ok(HostMsg::Hello(h)) if h.run == id)
}

/// Whether the run's endpoint accepts a connection now (blocking, no runtime needed).
pub fn answers(run_dir: &Path) -> bool {
    let path = address(run_dir);
    #[cfg(unix)]
    {
        check_len(&path).is_ok() && refuse_link(&path).is_ok() && greets_as(&path, &run_id(run_dir))
    }
    #[cfg(windows)]
    {
        std::fs::OpenOptions::new().read(true).write(true).open(&path).is_ok()
    }
}
