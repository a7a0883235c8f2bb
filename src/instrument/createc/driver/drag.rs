//! The lateral manipulation's parts: the latman setpoint for its approach, the `latmanip` call
//! and the trace `latmandata` returns (its frame: `manip_frame.rs`).

use super::{CreatecInstrument, names, refused, units};
use crate::config::createc::CreatecApi;
use crate::instrument::createc::transport::{Transport, Value};
use crate::instrument::{DragSpec, InstrumentError, InstrumentResult, Trace};

impl<T: Transport> CreatecInstrument<T> {
    /// The lateral-manipulation setpoint for a drag's approach, refused above the cap (the
    /// envelope's `safety.max_drag_current_pA` is checked before, by `Guarded`).
    pub(super) fn latman_setpoint(&self, d: &DragSpec) -> InstrumentResult<f64> {
        let sp = units::latman_setpoint_pa(self.imaging.setpoint_pa, d.approach_nm, self.s.kappa_per_nm);
        if sp.is_finite() && sp <= self.s.max_latman_setpoint_pA.min(crate::config::envelope::HARD_MAX_CURRENT_PA) {
            return Ok(sp);
        }
        Err(InstrumentError::OutOfLimits(format!(
            "approach {} nm needs a lateral-manipulation setpoint of {sp:.0} pA (I_imaging · exp(2κz), κ = {} /nm) > instrument.createc.max_latman_setpoint_pA = {}",
            d.approach_nm, self.s.kappa_per_nm, self.s.max_latman_setpoint_pA
        )))
    }

    pub(super) async fn drag_body(&mut self, d: DragSpec, sp: f64) -> InstrumentResult<Trace> {
        let (a, b) = (self.pixel("drag start", d.start_nm)?, self.pixel("drag end", d.end_nm)?);
        match self.api() {
            CreatecApi::Getp => {
                self.set(&names::LAT_BIAS, Value::Float(d.bias_mv * 1e-3)).await?;
                self.set(&names::LAT_SETPOINT, Value::Float(sp * 1e-12)).await?;
                self.set(&names::LAT_SPEED, Value::Float(d.speed_nm_s)).await?;
                self.set(&names::LAT_FEEDBACK, Value::Str("ON".into())).await?;
            }
            CreatecApi::Legacy => {
                self.set(&names::LAT_BIAS, Value::Float(d.bias_mv)).await?;
                let v = units::logiset_from_pa(sp, self.cal.lat_preamp);
                self.set(&names::LAT_SETPOINT, Value::Float(v)).await?;
            }
        }
        let px = [a.0, a.1, b.0, b.1].map(|v| Value::Int(v as i32)).to_vec();
        self.act(&names::LAT_DRAG, px).await?;
        Ok(self.drag_trace().await.unwrap_or_else(|e| {
            tracing::warn!("createc: drag done, its trace could not be read: {e}");
            Trace::default()
        }))
    }

    pub(super) async fn series(&mut self, channel: i32, unit: i32) -> InstrumentResult<Vec<f64>> {
        let v = self.act(&names::LAT_DATA, vec![Value::Int(channel), Value::Int(unit)]).await?;
        Ok(match v {
            Value::List(xs) => xs.iter().filter_map(Value::as_f64).collect(),
            Value::Matrix { data, .. } => data,
            Value::Empty => vec![],
            other => return Err(refused("latmandata", format!("expected an array, got {other}"))),
        })
    }

    /// The drag trace from `latmandata`: time (s), current (A → pA), topography (nm, relative).
    pub(super) async fn drag_trace(&mut self) -> InstrumentResult<Trace> {
        let t = self.series(0, 0).await?;
        let i = self.series(3, 3).await?;
        let z = self.series(15, 4).await?;
        let z0 = z.first().copied().unwrap_or(0.0);
        Ok(Trace {
            t_s: t.iter().map(|v| *v as f32).collect(),
            current_pa: i.iter().map(|v| (v * 1e12) as f32).collect(),
            z_nm: z.iter().map(|v| (v - z0) as f32).collect(),
            stopped_early: false,
        })
    }
}
