//! Windows: the endpoint as a named pipe (tokio's `named_pipe`), with a security descriptor
//! whose DACL grants access to the user running the host only; remote clients are rejected.

use std::ffi::c_void;
use std::io;
use std::path::{Path, PathBuf};
use tokio::net::windows::named_pipe::{ClientOptions, NamedPipeClient, NamedPipeServer, ServerOptions};
use windows_sys::Win32::Foundation::{CloseHandle, HANDLE, LocalFree};
use windows_sys::Win32::Security::Authorization::{ConvertSidToStringSidW, ConvertStringSecurityDescriptorToSecurityDescriptorW, SDDL_REVISION_1};
use windows_sys::Win32::Security::{GetTokenInformation, SECURITY_ATTRIBUTES, TOKEN_QUERY, TOKEN_USER, TokenUser};
use windows_sys::Win32::System::Threading::{GetCurrentProcess, OpenProcessToken};

/// ERROR_PIPE_BUSY: every instance is taken; the server makes a new one right after a connect.
const PIPE_BUSY: i32 = 231;

/// The pipe name of a run directory: its id and a hash of its full path (run ids can repeat
/// across runs directories).
pub fn name(run_dir: &Path) -> PathBuf {
    let full = std::fs::canonicalize(run_dir).unwrap_or_else(|_| run_dir.to_path_buf());
    let h = crate::learn::qfile::fnv1a(full.to_string_lossy().to_lowercase().as_bytes());
    let id = run_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    PathBuf::from(format!(r"\\.\pipe\mamstm-{id}-{:08x}", h as u32))
}

/// A security descriptor from `ConvertStringSecurityDescriptorToSecurityDescriptorW`.
#[derive(Debug)]
struct Descriptor(*mut c_void);

// SAFETY: the descriptor is an immutable buffer owned by this value alone.
unsafe impl Send for Descriptor {}

impl Drop for Descriptor {
    fn drop(&mut self) {
        // SAFETY: allocated by the conversion with LocalAlloc; freed once.
        unsafe { LocalFree(self.0) };
    }
}

/// The current user's SID as a string (`S-1-5-21-…`).
fn user_sid() -> io::Result<String> {
    // SAFETY: standard token query; every buffer is sized by the first call, freed below.
    unsafe {
        let mut token: HANDLE = std::ptr::null_mut();
        if OpenProcessToken(GetCurrentProcess(), TOKEN_QUERY, &mut token) == 0 {
            return Err(io::Error::last_os_error());
        }
        let mut len = 0u32;
        GetTokenInformation(token, TokenUser, std::ptr::null_mut(), 0, &mut len);
        let mut buf = vec![0u64; (len as usize).div_ceil(8)];
        let ok = GetTokenInformation(token, TokenUser, buf.as_mut_ptr().cast(), len, &mut len);
        CloseHandle(token);
        if ok == 0 {
            return Err(io::Error::last_os_error());
        }
        let user = &*(buf.as_ptr() as *const TOKEN_USER);
        let mut s: *mut u16 = std::ptr::null_mut();
        if ConvertSidToStringSidW(user.User.Sid, &mut s) == 0 {
            return Err(io::Error::last_os_error());
        }
        let n = (0..).take_while(|&i| *s.add(i) != 0).count();
        let sid = String::from_utf16_lossy(std::slice::from_raw_parts(s, n));
        LocalFree(s.cast());
        Ok(sid)
    }
}

/// A protected DACL with one entry: full access for the current user.
fn owner_only() -> io::Result<Descriptor> {
    let sddl: Vec<u16> = format!("D:P(A;;GA;;;{})", user_sid()?).encode_utf16().chain([0]).collect();
    let mut sd: *mut c_void = std::ptr::null_mut();
    // SAFETY: a NUL-terminated wide string in, an allocated descriptor out.
    let ok = unsafe { ConvertStringSecurityDescriptorToSecurityDescriptorW(sddl.as_ptr(), SDDL_REVISION_1, &mut sd, std::ptr::null_mut()) };
    if ok == 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(Descriptor(sd))
}

/// The listening side: one waiting pipe instance at a time.
#[derive(Debug)]
pub struct PipeListener {
    name: PathBuf,
    next: NamedPipeServer,
    sd: Descriptor,
}

fn instance(name: &Path, sd: &Descriptor, first: bool) -> io::Result<NamedPipeServer> {
    let mut sa = SECURITY_ATTRIBUTES {
        nLength: std::mem::size_of::<SECURITY_ATTRIBUTES>() as u32,
        lpSecurityDescriptor: sd.0,
        bInheritHandle: 0,
    };
    // SAFETY: `sa` and the descriptor it points to live through the call.
    unsafe {
        ServerOptions::new()
            .first_pipe_instance(first)
            .reject_remote_clients(true)
            .create_with_security_attributes_raw(name, (&mut sa as *mut SECURITY_ATTRIBUTES).cast())
    }
}

impl PipeListener {
    /// Creates the first instance; fails when another process already serves this name.
    pub fn bind(name: &Path) -> io::Result<Self> {
        let sd = owner_only()?;
        let next =
            instance(name, &sd, true).map_err(|e| io::Error::new(e.kind(), format!("{}: {e} (another process hosts this run?)", name.display())))?;
        Ok(Self {
            name: name.to_path_buf(),
            next,
            sd,
        })
    }

    /// Waits for a client; the next instance is ready before this one is handed out.
    pub async fn accept(&mut self) -> io::Result<NamedPipeServer> {
        self.next.connect().await?;
        let fresh = instance(&self.name, &self.sd, false)?;
        Ok(std::mem::replace(&mut self.next, fresh))
    }
}

/// Connects to a pipe, waiting briefly while every instance is busy.
pub async fn connect(name: &Path) -> io::Result<NamedPipeClient> {
    for _ in 0..50 {
        match ClientOptions::new().open(name) {
            Err(e) if e.raw_os_error() == Some(PIPE_BUSY) => tokio::time::sleep(std::time::Duration::from_millis(20)).await,
            r => return r,
        }
    }
    ClientOptions::new().open(name)
}
