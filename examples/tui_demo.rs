//! The TUI over the fake session: try the screen and the keys without an instrument.
//! Logs go to `$TMPDIR/mamstm-tui-demo.log` (or `MAMSTM_TUI_LOG`).

use mamstm::config::settings::Settings;
use mamstm::ui::{fake, logging, run_tui};
use std::io::Write;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let log = std::env::var_os("MAMSTM_TUI_LOG").map_or_else(|| std::env::temp_dir().join("mamstm-tui-demo.log"), Into::into);
    logging::init_file_log(&log)?;
    let (handle, _fake) = fake::spawn(fake::demo_snapshot());
    let reason = run_tui(handle, &Settings::default()).await?;
    // After a hang-up the terminal is gone: a failed write must not panic.
    let _ = writeln!(std::io::stdout(), "ui ended: {reason:?}");
    Ok(())
}
