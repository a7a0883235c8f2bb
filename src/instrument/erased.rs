//! Any instrument behind one vtable, so that the session, the mask sweep and the build are
//! compiled once instead of once per instrument type in every crate that starts them.
//!
//! Why: [`Instrument`]'s methods return `impl Future`, so each generic caller is copied for each
//! instrument it is used with — the whole session loop at opt-level 3, in the library and again
//! in the test binary for each instrument and observer the tests use. One boxed future per
//! instrument call costs ~50 ns against a scan or a pulse that takes milliseconds to minutes.

use super::{Capabilities, Channel, DragSpec, Imaging, Instrument, InstrumentResult, PulseSpec, Trace, ramp};
use crate::image::{ScanFrame, ScanImage};
use std::future::Future;
use std::pin::Pin;

/// A boxed instrument call.
type Call<'a, T> = Pin<Box<dyn Future<Output = InstrumentResult<T>> + Send + 'a>>;

/// [`Instrument`] with boxed futures: the object-safe form of it.
trait Dyn: Send {
    fn describe(&self) -> String;
    fn capabilities(&self) -> Capabilities;
    fn set_frame(&mut self, frame: ScanFrame) -> Call<'_, ()>;
    fn scan(&mut self, channel: Channel) -> Call<'_, ScanImage>;
    fn imaging(&mut self) -> Call<'_, Imaging>;
    fn set_imaging(&mut self, imaging: Imaging) -> Call<'_, ()>;
    fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> Call<'_, ()>;
    fn tip_position(&mut self) -> Call<'_, (f64, f64)>;
    fn pulse(&mut self, pulse: PulseSpec) -> Call<'_, Trace>;
    fn drag(&mut self, drag: DragSpec) -> Call<'_, Trace>;
    fn withdraw(&mut self) -> Call<'_, ()>;
    fn safe_state(&mut self) -> Call<'_, ()>;
    fn set_ramp(&mut self, ramp: ramp::Ramp);
    fn controller_frame(&self) -> Option<ScanFrame>;
    fn drag_current_pa(&self, drag: &DragSpec) -> Option<f64>;
    fn clock_s(&self) -> Option<f64>;
}

impl<I: Instrument> Dyn for I {
    fn describe(&self) -> String {
        Instrument::describe(self)
    }
    fn capabilities(&self) -> Capabilities {
        Instrument::capabilities(self)
    }
    fn set_frame(&mut self, frame: ScanFrame) -> Call<'_, ()> {
        Box::pin(Instrument::set_frame(self, frame))
    }
    fn scan(&mut self, channel: Channel) -> Call<'_, ScanImage> {
        Box::pin(Instrument::scan(self, channel))
    }
    fn imaging(&mut self) -> Call<'_, Imaging> {
        Box::pin(Instrument::imaging(self))
    }
    fn set_imaging(&mut self, imaging: Imaging) -> Call<'_, ()> {
        Box::pin(Instrument::set_imaging(self, imaging))
    }
    fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> Call<'_, ()> {
        Box::pin(Instrument::move_tip(self, to_nm, speed_nm_s))
    }
    fn tip_position(&mut self) -> Call<'_, (f64, f64)> {
        Box::pin(Instrument::tip_position(self))
    }
    fn pulse(&mut self, pulse: PulseSpec) -> Call<'_, Trace> {
        Box::pin(Instrument::pulse(self, pulse))
    }
    fn drag(&mut self, drag: DragSpec) -> Call<'_, Trace> {
        Box::pin(Instrument::drag(self, drag))
    }
    fn withdraw(&mut self) -> Call<'_, ()> {
        Box::pin(Instrument::withdraw(self))
    }
    fn safe_state(&mut self) -> Call<'_, ()> {
        Box::pin(Instrument::safe_state(self))
    }
    fn set_ramp(&mut self, ramp: ramp::Ramp) {
        Instrument::set_ramp(self, ramp)
    }
    fn controller_frame(&self) -> Option<ScanFrame> {
        Instrument::controller_frame(self)
    }
    fn drag_current_pa(&self, drag: &DragSpec) -> Option<f64> {
        Instrument::drag_current_pa(self, drag)
    }
    fn clock_s(&self) -> Option<f64> {
        Instrument::clock_s(self)
    }
}

/// Any instrument, type-erased; behaves exactly as the one it holds (cancellation included:
/// dropping a call drops the instrument's own future).
pub struct AnyInstrument(Box<dyn Dyn>);

impl AnyInstrument {
    /// Erases an instrument's type.
    pub fn new<I: Instrument + 'static>(inner: I) -> Self {
        Self(Box::new(inner))
    }
}

impl std::fmt::Debug for AnyInstrument {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_tuple("AnyInstrument").field(&self.0.describe()).finish()
    }
}

impl Instrument for AnyInstrument {
    fn describe(&self) -> String {
        self.0.describe()
    }
    fn capabilities(&self) -> Capabilities {
        self.0.capabilities()
    }
    fn set_frame(&mut self, frame: ScanFrame) -> impl Future<Output = InstrumentResult<()>> + Send {
        self.0.set_frame(frame)
    }
    fn scan(&mut self, channel: Channel) -> impl Future<Output = InstrumentResult<ScanImage>> + Send {
        self.0.scan(channel)
    }
    fn imaging(&mut self) -> impl Future<Output = InstrumentResult<Imaging>> + Send {
        self.0.imaging()
    }
    fn set_imaging(&mut self, imaging: Imaging) -> impl Future<Output = InstrumentResult<()>> + Send {
        self.0.set_imaging(imaging)
    }
    fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> impl Future<Output = InstrumentResult<()>> + Send {
        self.0.move_tip(to_nm, speed_nm_s)
    }
    fn tip_position(&mut self) -> impl Future<Output = InstrumentResult<(f64, f64)>> + Send {
        self.0.tip_position()
    }
    fn pulse(&mut self, pulse: PulseSpec) -> impl Future<Output = InstrumentResult<Trace>> + Send {
        self.0.pulse(pulse)
    }
    fn drag(&mut self, drag: DragSpec) -> impl Future<Output = InstrumentResult<Trace>> + Send {
        self.0.drag(drag)
    }
    fn withdraw(&mut self) -> impl Future<Output = InstrumentResult<()>> + Send {
        self.0.withdraw()
    }
    fn safe_state(&mut self) -> impl Future<Output = InstrumentResult<()>> + Send {
        self.0.safe_state()
    }
    fn set_ramp(&mut self, ramp: ramp::Ramp) {
        self.0.set_ramp(ramp)
    }
    fn controller_frame(&self) -> Option<ScanFrame> {
        self.0.controller_frame()
    }
    fn drag_current_pa(&self, drag: &DragSpec) -> Option<f64> {
        self.0.drag_current_pa(drag)
    }
    fn clock_s(&self) -> Option<f64> {
        self.0.clock_s()
    }
}
