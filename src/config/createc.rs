//! `[instrument.createc]`: the CreaTec STMAFM remote interface (a Windows COM server).

use super::error::{ConfigError, positive};
use serde::{Deserialize, Serialize};

/// Which generation of STMAFM's parameter API the driver speaks.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum CreatecApi {
    /// `getp`/`setp` with structured keys in SI units (STMAFM 4.3 and later).
    #[default]
    Getp,
    /// `getparam`/`setparam` with the `.dat` header keys (older STMAFM versions).
    Legacy,
}

/// What the CreaTec driver talks to.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum CreatecTransport {
    /// STMAFM's COM server on this Windows PC (the default).
    #[default]
    Com,
    /// The fake STMAFM over the simulator, on any OS: a rehearsal of the CreaTec flow.
    Fake,
}

/// `[instrument.createc]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct CreatecSettings {
    /// `getp` (default) or `legacy`.
    pub api: CreatecApi,
    /// `com` (default: STMAFM) or `fake` (the fake STMAFM over the simulator, any OS).
    pub transport: CreatecTransport,
    /// The COM ProgID of the STMAFM remote object.
    pub prog_id: String,
    /// Tip speed from the rest position to a manipulation point (tip-form lateral speed), nm/s.
    pub move_speed_nm_s: f64,
    /// Tunnelling decay constant κ used to turn a drag's approach z into the lateral-manipulation
    /// setpoint I = I_imaging · exp(2κz), 1/nm.
    pub kappa_per_nm: f64,
    /// Largest lateral-manipulation setpoint the driver will send, pA.
    pub max_latman_setpoint_pA: f64,
    /// Scan status poll interval, ms.
    pub poll_ms: u64,
    /// Bits of the XY/Z DACs (the `.dat` header's `DAC-Type`).
    pub dac_bits: u32,
    /// Z-limit retract distance of `withdraw` (`SLIDER.ZLIMIT.RETRACT.NM`), nm.
    pub withdraw_retract_nm: f64,
    /// Run manipulations whose pulse length, drag speed or drag feedback the API cannot write
    /// (legacy), with STMAFM's own values; default false: refused, naming them.
    pub accept_stmafm_settings: bool,
}

impl Default for CreatecSettings {
    fn default() -> Self {
        Self {
            api: CreatecApi::Getp,
            transport: CreatecTransport::Com,
            prog_id: "pstmafm.stmafmrem".into(),
            move_speed_nm_s: 20.0,
            kappa_per_nm: 10.0,
            max_latman_setpoint_pA: 50_000.0,
            poll_ms: 200,
            dac_bits: 20,
            withdraw_retract_nm: 10.0,
            accept_stmafm_settings: false,
        }
    }
}

impl CreatecSettings {
    /// Checks the ProgID, speeds, κ, setpoint cap, poll interval, DAC bits and retract distance.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let id = self.prog_id.trim();
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '_') {
            return Err(ConfigError::field(
                "instrument.createc.prog_id",
                format!("{:?}", self.prog_id),
                "a COM ProgID such as \"pstmafm.stmafmrem\" (letters, digits, '.', '_')",
            ));
        }
        super::error::within("instrument.createc.move_speed_nm_s", self.move_speed_nm_s, 0.1, 1000.0, "nm/s")?;
        if !(self.kappa_per_nm.is_finite() && (1.0..=30.0).contains(&self.kappa_per_nm)) {
            return Err(ConfigError::field("instrument.createc.kappa_per_nm", self.kappa_per_nm, "1 … 30"));
        }
        positive("instrument.createc.max_latman_setpoint_pA", self.max_latman_setpoint_pA)?;
        let hard = super::envelope::HARD_MAX_CURRENT_PA;
        if self.max_latman_setpoint_pA > hard {
            return Err(ConfigError::field(
                "instrument.createc.max_latman_setpoint_pA",
                self.max_latman_setpoint_pA,
                &format!("> 0 and <= {hard} pA, the hard bound (docs/safety.md); safety.max_drag_current_pA governs drags too"),
            ));
        }
        if !(10..=10_000).contains(&self.poll_ms) {
            return Err(ConfigError::field("instrument.createc.poll_ms", self.poll_ms, "10 … 10000"));
        }
        if !(16..=24).contains(&self.dac_bits) {
            return Err(ConfigError::field("instrument.createc.dac_bits", self.dac_bits, "16 … 24"));
        }
        if !(self.withdraw_retract_nm.is_finite() && (1.0..=100.0).contains(&self.withdraw_retract_nm)) {
            return Err(ConfigError::field(
                "instrument.createc.withdraw_retract_nm",
                self.withdraw_retract_nm,
                "1 … 100 nm",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_ranges_are_checked() {
        CreatecSettings::default().validate().unwrap();
        let bad = CreatecSettings {
            poll_ms: 5,
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().to_string().contains("instrument.createc.poll_ms"));
        let bad = CreatecSettings {
            prog_id: "a b".into(),
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().to_string().contains("prog_id"));
        let bad = CreatecSettings {
            withdraw_retract_nm: 0.0,
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().to_string().contains("withdraw_retract_nm"));
    }
}
