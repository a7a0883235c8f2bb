//! A separate `mamstm sim-server` process for tests that drive the binary over loopback: two
//! consecutive free ports, every request recorded, killed when dropped.
#![allow(dead_code)]

use super::spawn_common::Retry;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The running server; killed and reaped on drop.
pub struct Server(pub Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `bin sim-server --port P --ports 2 --record FILE EXTRA…` on the first free port pair
/// from `base` (spread by this process's id, so parallel tests never race for the same ports);
/// returns it with the first port once it accepts connections.
pub fn start(bin: &str, extra: &[&str], record: &Path, base: u16) -> (Server, u16) {
    for attempt in 0..20u16 {
        let port = base + ((std::process::id() as u16).wrapping_mul(7) % 800) * 2 + attempt * 2;
        let free = |p| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok();
        if !(free(port) && free(port + 1)) {
            continue;
        }
        let mut child = Command::new(bin)
            .args(["sim-server", "--port", &port.to_string(), "--ports", "2", "--record"])
            .arg(record)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn_retry()
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(Instant::now() < deadline, "sim-server did not start on {port}");
            std::thread::sleep(Duration::from_millis(20));
        }
        // Another test's server may have taken the port between the check and the bind: then
        // the connection went to it, and this one has exited on its failed bind. Next pair.
        std::thread::sleep(Duration::from_millis(200));
        if child.try_wait().ok().flatten().is_some() {
            continue;
        }
        return (Server(child), port);
    }
    panic!("no free port pair found from {base}");
}

/// The requests a sim-server `--record` file holds, in order: each command's name and its `on`
/// argument (ZCtrl.OnOffSet's), unreadable lines skipped.
pub fn recorded_commands(record: &Path) -> Vec<(String, Option<u64>)> {
    std::fs::read_to_string(record)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .map(|v| (v["name"].as_str().unwrap_or("").to_string(), v["command"]["on"].as_u64()))
        .collect()
}
