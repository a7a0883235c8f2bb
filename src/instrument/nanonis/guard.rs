//! "Never leave the Z controller off": [`with_feedback_off`] runs a manipulation with feedback off
//! and always restores it (motion stopped, bias back, feedback on) over the control connection,
//! on success, error, timeout and cancellation; when restoring fails it withdraws the tip.
//!
//! There is no async `Drop`, so a dropped (aborted) manipulation is repaired twice over: the
//! guard's `Drop` spawns the restore on the tokio runtime at once, and a shared `dirty` flag stays
//! set until a restore has succeeded, so `safe_state` (which the session calls after every abort)
//! and the next manipulation know to repair first. The control connection is a separate TCP
//! connection, so the restore is never queued behind the command the main connection was blocked in.

use super::client::Connection;
use super::commands::Command;
use crate::instrument::InstrumentResult;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::Mutex;

/// The control connection, shared with restore tasks.
pub type Control = Arc<Mutex<Connection>>;

/// A boxed, sendable manipulation body borrowing the main connection.
pub type BoxFut<'a, T> = Pin<Box<dyn Future<Output = InstrumentResult<T>> + Send + 'a>>;

/// Where a restore goes and what it restores.
#[derive(Debug, Clone)]
pub struct Safety {
    /// The control connection.
    pub control: Control,
    /// Set while feedback may be off without a completed restore.
    pub dirty: Arc<AtomicBool>,
    /// Withdraw timeout, ms.
    pub withdraw_timeout_ms: i32,
}

impl Safety {
    /// Whether a restore is outstanding.
    pub fn is_dirty(&self) -> bool {
        self.dirty.load(Ordering::SeqCst)
    }

    /// Stops motion, sets the bias, switches feedback on; withdraws the tip if that fails.
    pub async fn restore(&self, bias_v: f32) -> InstrumentResult<()> {
        let mut c = self.control.lock().await;
        let r = restore_on(&mut c, bias_v).await;
        match &r {
            Ok(()) => self.dirty.store(false, Ordering::SeqCst),
            Err(e) => {
                tracing::error!("feedback restore failed ({e}); withdrawing the tip");
                let _ = c
                    .call(&Command::ZCtrlWithdraw {
                        wait: 0,
                        timeout_ms: self.withdraw_timeout_ms,
                    })
                    .await;
            }
        }
        r
    }
}

async fn restore_on(c: &mut Connection, bias_v: f32) -> InstrumentResult<()> {
    c.call(&Command::FolMeStop).await?;
    c.call(&Command::BiasSet { v: bias_v }).await?;
    c.call(&Command::ZCtrlOnOffSet { on: 1 }).await?;
    Ok(())
}

/// Armed while feedback may be off; restores on drop when not released.
#[derive(Debug)]
pub struct FeedbackGuard {
    safety: Safety,
    bias_v: f32,
    armed: bool,
}

impl FeedbackGuard {
    /// Arms before feedback goes off, so a cancellation between the two still restores.
    pub fn arm(safety: &Safety, bias_v: f32) -> Self {
        safety.dirty.store(true, Ordering::SeqCst);
        Self {
            safety: safety.clone(),
            bias_v,
            armed: true,
        }
    }

    /// Restores now and disarms (if this future is itself dropped, `dirty` stays set).
    pub async fn release(mut self) -> InstrumentResult<()> {
        self.armed = false;
        self.safety.restore(self.bias_v).await
    }
}

impl Drop for FeedbackGuard {
    fn drop(&mut self) {
        if !self.armed {
            return;
        }
        match tokio::runtime::Handle::try_current() {
            Ok(rt) => {
                let (s, v) = (self.safety.clone(), self.bias_v);
                rt.spawn(async move {
                    if let Err(e) = s.restore(v).await {
                        tracing::error!("restore after cancellation failed: {e}");
                    }
                });
            }
            Err(_) => tracing::error!("manipulation dropped outside a runtime: feedback restore left to safe_state"),
        }
    }
}

/// Runs `body` with feedback off on `main`; always restores (bias `bias_v`, feedback on).
///
/// The body's error wins over a restore error (both are logged); a restore error fails a
/// successful body.
pub async fn with_feedback_off<T, F>(main: &mut Connection, safety: &Safety, bias_v: f32, body: F) -> InstrumentResult<T>
where
    F: for<'a> FnOnce(&'a mut Connection) -> BoxFut<'a, T> + Send,
{
    let guard = FeedbackGuard::arm(safety, bias_v);
    let r = match main.call(&Command::ZCtrlOnOffSet { on: 0 }).await {
        Ok(_) => body(main).await,
        Err(e) => Err(e),
    };
    let restored = guard.release().await;
    match (r, restored) {
        (Ok(v), Ok(())) => Ok(v),
        (Err(e), _) => Err(e),
        (Ok(_), Err(e)) => Err(e),
    }
}
