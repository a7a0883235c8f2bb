//! The manipulation session: the loop of the paper's Fig 11, its commands, snapshots and events.
//! Front-ends send [`Command`]s on a bounded channel and read [`Snapshot`]s from a `watch` channel
//! plus a bounded stream of [`Event`]s; they never touch the agent or the instrument.

pub mod build_view;
pub mod command;
pub mod director;
pub mod event;
pub mod goals_file;
pub mod journal;
pub mod observer;
pub mod plan;
pub mod record;
pub mod resume;
pub mod run;
pub mod setup;
pub mod simulated;
pub mod snapshot;

pub use command::{Command, Request};
pub use event::Event;
pub use snapshot::{RunStatus, Snapshot};

use std::sync::Arc;
use tokio::sync::{mpsc, oneshot, watch};

/// A front-end's side of a running session.
#[derive(Debug)]
pub struct SessionHandle {
    /// Commands in (bounded).
    pub commands: mpsc::Sender<Request>,
    /// Latest state.
    pub snapshots: watch::Receiver<Arc<Snapshot>>,
    /// Events out (bounded).
    pub events: mpsc::Receiver<Event>,
}

/// A cloneable sender of commands.
#[derive(Debug, Clone)]
pub struct Commander(pub mpsc::Sender<Request>);

impl Commander {
    /// Sends a command and waits for its acknowledgement.
    pub async fn send(&self, command: Command) -> Result<(), String> {
        let (ack, rx) = oneshot::channel();
        self.0
            .send(Request { command, ack })
            .await
            .map_err(|_| "the session has ended".to_string())?;
        rx.await.map_err(|_| "the session has ended".to_string())?
    }

    /// Sends without waiting for the acknowledgement (for UIs that must not block).
    pub fn try_send(&self, command: Command) -> Result<(), String> {
        let (ack, _rx) = oneshot::channel();
        self.0.try_send(Request { command, ack }).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => "the session is busy: command queue full".to_string(),
            mpsc::error::TrySendError::Closed(_) => "the session has ended".to_string(),
        })
    }
}

impl SessionHandle {
    /// A cloneable command sender.
    pub fn commander(&self) -> Commander {
        Commander(self.commands.clone())
    }
}
