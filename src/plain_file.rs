//! Files opened as plain files only. A run directory, a runs directory and the files a user names
//! are untrusted: a symbolic link planted at a fixed name (run.lock, events.jsonl, host.log, …)
//! must not make mamstm write through it, and a FIFO or a device must not make it hang or read
//! forever. Every open here checks, on the handle it opened (no gap between check and use), that
//! it holds a regular file.
//!
//! - [`input`]: a file the user named (`--goals`, `--overview`, a structure's `inputs`): a link
//!   the user made is followed, but only a regular file is read.
//! - [`member`] / [`member_with`]: a fixed name in a run or runs directory: a link at that name is
//!   refused (Unix `O_NOFOLLOW`, Windows `FILE_FLAG_OPEN_REPARSE_POINT`), and a file opened for
//!   writing must have no second hard link (Unix), so nothing outside the directory is written.

use std::fs::{File, OpenOptions};
use std::io;
use std::path::Path;

/// Opens a file the user named, for reading: links followed, regular files only (a FIFO is
/// refused at once instead of blocking the open).
pub fn input(path: &Path) -> io::Result<File> {
    open(path, OpenOptions::new().read(true), Links::Follow, false)
}

/// Opens a fixed name of a run directory for reading: no link, regular files only.
pub fn member(path: &Path) -> io::Result<File> {
    open(path, OpenOptions::new().read(true), Links::Refuse, false)
}

/// Opens a fixed name of a run directory as `opts` says (append, create, read-write): no link,
/// regular files only, and no second hard link (a link made to a file outside the directory).
/// `truncate` must not be in `opts`: the file is checked before anything is cut.
pub fn member_with(path: &Path, opts: &OpenOptions) -> io::Result<File> {
    open(path, &mut opts.clone(), Links::Refuse, true)
}

/// Whether the last component of a path may be a link.
#[derive(Clone, Copy, PartialEq)]
enum Links {
    Follow,
    Refuse,
}

/// The open and its checks, on the opened handle.
fn open(path: &Path, opts: &mut OpenOptions, links: Links, writes: bool) -> io::Result<File> {
    flags(opts, links);
    let f = opts
        .open(path)
        .map_err(|e| if is_link_refusal(&e) { link_error() } else { explain(path, e) })?;
    let m = f.metadata()?;
    #[cfg(windows)]
    {
        use std::os::windows::fs::MetadataExt;
        /// FILE_ATTRIBUTE_REPARSE_POINT: a symbolic link, a junction or a mount point.
        const REPARSE_POINT: u32 = 0x400;
        if links == Links::Refuse && m.file_attributes() & REPARSE_POINT != 0 {
            return Err(link_error());
        }
    }
    if !m.is_file() {
        return Err(not_regular(&m));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if writes && m.nlink() > 1 {
            return Err(io::Error::new(
                io::ErrorKind::PermissionDenied,
                "has another hard link (a link to a file elsewhere?); refused: a run directory's files are written only as files of their own",
            ));
        }
        blocking(&f)?;
    }
    let _ = writes;
    Ok(f)
}

/// The refusal of what is not a regular file.
fn not_regular(m: &std::fs::Metadata) -> io::Error {
    let what = if m.is_dir() {
        "a directory"
    } else {
        "not a regular file (a FIFO, socket or device?)"
    };
    io::Error::new(io::ErrorKind::InvalidInput, format!("is {what}; only regular files are opened"))
}

/// A failed open said plainly where the path is a directory (Windows refuses to open one with
/// "Access denied"); any other error as it is.
fn explain(path: &Path, e: io::Error) -> io::Error {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => not_regular(&m),
        _ => e,
    }
}

/// Open flags: never block on a FIFO (Unix `O_NONBLOCK`, cleared again once the file is known to
/// be regular), and no link at the last component where refused.
fn flags(opts: &mut OpenOptions, links: Links) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        let nofollow = if links == Links::Refuse { libc::O_NOFOLLOW } else { 0 };
        opts.custom_flags(libc::O_NONBLOCK | nofollow);
    }
    #[cfg(windows)]
    {
        use std::os::windows::fs::OpenOptionsExt;
        /// FILE_FLAG_OPEN_REPARSE_POINT: open a link itself, not what it points to.
        const OPEN_REPARSE_POINT: u32 = 0x0020_0000;
        if links == Links::Refuse {
            opts.custom_flags(OPEN_REPARSE_POINT);
        }
    }
}

/// Clears `O_NONBLOCK` (set only so that opening a FIFO could not hang).
#[cfg(unix)]
fn blocking(f: &File) -> io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: fcntl on a descriptor this function's caller owns; no memory is passed.
    let fl = unsafe { libc::fcntl(f.as_raw_fd(), libc::F_GETFL) };
    // SAFETY: as above.
    if fl < 0 || unsafe { libc::fcntl(f.as_raw_fd(), libc::F_SETFL, fl & !libc::O_NONBLOCK) } < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Whether an open failed because the last component is a link (`ELOOP` under `O_NOFOLLOW`;
/// FreeBSD says `EMLINK`).
fn is_link_refusal(e: &io::Error) -> bool {
    #[cfg(unix)]
    {
        matches!(e.raw_os_error(), Some(libc::ELOOP | libc::EMLINK))
    }
    #[cfg(not(unix))]
    {
        let _ = e;
        false
    }
}

/// The one-line refusal of a link.
fn link_error() -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidInput,
        "is a symbolic link; refused: a run directory's files are opened only as files of their own, never through a link (remove the link)",
    )
}

/// Whether `meta` (of a runs or run directory) lets other users write into it: group or world
/// writable, unless it is sticky and owned by this user (then others cannot rename or remove
/// what this user made in it). Always false on Windows, where ACLs decide (docs/journal.md).
pub fn writable_by_others(meta: &std::fs::Metadata) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        // SAFETY: geteuid has no preconditions.
        let me = unsafe { libc::geteuid() };
        let sticky_mine = meta.mode() & 0o1000 != 0 && meta.uid() == me;
        meta.mode() & 0o022 != 0 && !sticky_mine
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        false
    }
}

/// Refuses a directory other users can write (see [`writable_by_others`]), naming `what` it is
/// and how to fix it.
pub fn check_private_dir(dir: &Path, what: &str) -> Result<(), String> {
    match std::fs::metadata(dir) {
        Ok(m) if writable_by_others(&m) => Err(format!(
            "{what} {}: other users can write into it, so they could plant files mamstm would write through; \
             allowed: a directory only you can write (chmod go-w), or one that is sticky and yours (chmod +t)",
            dir.display()
        )),
        _ => Ok(()),
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;

    #[test]
    fn links_fifos_and_hard_links_are_refused_where_they_must_be() {
        let t = tempfile::tempdir().unwrap();
        let target = t.path().join("target");
        std::fs::write(&target, b"precious").unwrap();
        let link = t.path().join("run.lock");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let append = OpenOptions::new().append(true).create(true).clone();
        let e = member_with(&link, &append).unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(member(&link).unwrap_err().to_string().contains("symbolic link"));
        assert!(input(&link).is_ok(), "a link the user names is followed");
        let hard = t.path().join("events.jsonl");
        std::fs::hard_link(&target, &hard).unwrap();
        assert!(member_with(&hard, &append).unwrap_err().to_string().contains("hard link"));
        assert!(member(&hard).is_ok(), "reading a hard-linked file writes nothing");
        let fifo = t.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert!(input(&fifo).unwrap_err().to_string().contains("not a regular file"));
        assert!(member_with(&fifo, &OpenOptions::new().read(true).write(true).clone()).is_err());
        assert!(input(t.path()).unwrap_err().to_string().contains("a directory"));
        assert_eq!(std::fs::read(&target).unwrap(), b"precious", "nothing written through a link");
        let plain = t.path().join("journal.jsonl");
        std::io::Write::write_all(&mut member_with(&plain, &append).unwrap(), b"x\n").unwrap();
        assert_eq!(std::fs::read(&plain).unwrap(), b"x\n");
    }

    #[test]
    fn a_directory_others_can_write_is_refused_unless_sticky_and_mine() {
        use std::os::unix::fs::PermissionsExt;
        let t = tempfile::tempdir().unwrap();
        let set = |mode| std::fs::set_permissions(t.path(), std::fs::Permissions::from_mode(mode)).unwrap();
        set(0o700);
        assert!(check_private_dir(t.path(), "runs directory").is_ok());
        set(0o777);
        let e = check_private_dir(t.path(), "runs directory").unwrap_err();
        assert!(e.contains("other users can write") && e.contains("chmod go-w"), "{e}");
        set(0o775);
        assert!(check_private_dir(t.path(), "run directory").is_err());
        set(0o1777);
        assert!(check_private_dir(t.path(), "runs directory").is_ok(), "sticky and mine");
        set(0o700);
    }
}
