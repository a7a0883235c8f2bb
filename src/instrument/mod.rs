//! The instrument: one async trait the session drives, so the simulator and a real microscope are
//! interchangeable. Units are physical (nm, mV, pA, s) in the lab frame. Safety limits are enforced
//! by [`safety::Guarded`], the only way the session reaches an instrument.

pub mod createc;
pub mod erased;
pub mod ledger;
pub mod nanonis;
pub mod ramp;
pub mod recovery;
pub mod safety;
pub mod sim;
pub mod types;

pub use types::*;

use crate::image::{ScanFrame, ScanImage};
use std::future::Future;

/// Result of an instrument call.
pub type InstrumentResult<T> = Result<T, InstrumentError>;

/// What an instrument must do for imaging and both manipulation modes.
///
/// Cancellation: the session may drop any in-flight future (an abort, even mid-drag) and then
/// calls [`Instrument::safe_state`], which must succeed from whatever state the drop left.
pub trait Instrument: Send {
    /// A one-line description (kind, address) for logs and the UI.
    fn describe(&self) -> String;

    /// What this instrument can and cannot do (e.g. whether I_max is honoured in hardware).
    fn capabilities(&self) -> Capabilities;

    /// Sets the scan frame (centre, size, pixels, angle).
    fn set_frame(&mut self, frame: ScanFrame) -> impl Future<Output = InstrumentResult<()>> + Send;

    /// Acquires one frame of a channel in the current frame (topography in nm, current in pA).
    fn scan(&mut self, channel: Channel) -> impl Future<Output = InstrumentResult<ScanImage>> + Send;

    /// Imaging bias and current setpoint.
    fn imaging(&mut self) -> impl Future<Output = InstrumentResult<Imaging>> + Send;

    /// Sets imaging bias and setpoint.
    fn set_imaging(&mut self, imaging: Imaging) -> impl Future<Output = InstrumentResult<()>> + Send;

    /// Moves the tip with feedback on to a lab position at a speed.
    fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> impl Future<Output = InstrumentResult<()>> + Send;

    /// The tip's lab position (e.g. where the user pointed with the instrument's own software).
    fn tip_position(&mut self) -> impl Future<Output = InstrumentResult<(f64, f64)>> + Send;

    /// Vertical manipulation at the current tip position: feedback off, approach, bias pulse for up
    /// to the duration (ending early above I_max), back to imaging height, feedback on.
    fn pulse(&mut self, pulse: PulseSpec) -> impl Future<Output = InstrumentResult<Trace>> + Send;

    /// Lateral manipulation: tip to the start, feedback off, approach, bias, move to the end at the
    /// speed, back to imaging height and bias, feedback on.
    fn drag(&mut self, drag: DragSpec) -> impl Future<Output = InstrumentResult<Trace>> + Send;

    /// Retracts the tip fully (the last resort when feedback cannot be restored).
    fn withdraw(&mut self) -> impl Future<Output = InstrumentResult<()>> + Send;

    /// Feedback on, imaging bias and setpoint restored, tip at imaging height, motion stopped.
    fn safe_state(&mut self) -> impl Future<Output = InstrumentResult<()>> + Send;

    /// How bias and setpoint changes are stepped (the safety envelope sets it; a simulated
    /// instrument has nothing to step).
    fn set_ramp(&mut self, _ramp: ramp::Ramp) {}

    /// The scan frame the controller has of its own (read at connect, or set last), where the
    /// user left it; None for the simulator, whose frame is the session's alone.
    fn controller_frame(&self) -> Option<ScanFrame> {
        None
    }

    /// The current setpoint this drag would command, pA (a constant-current lateral manipulation);
    /// None for a drag at constant height, which commands no current.
    fn drag_current_pa(&self, _drag: &DragSpec) -> Option<f64> {
        None
    }

    /// The instrument's own clock of simulated instrument time, s (the simulator's, the same with
    /// or without waiting it out); None on a real instrument, whose calls the envelope times.
    fn clock_s(&self) -> Option<f64> {
        None
    }
}
