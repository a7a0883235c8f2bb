//! The Q-table memory limit: a table that cannot be allocated is refused, in `check` and at every
//! start, with its size and the input.json keys that drive it — never found out by the kernel's
//! OOM killer or an allocation abort hours into a run.

use super::error::ConfigError;

/// Share of physical memory one Q-table may take by default: two modes' tables plus the sweep's
/// working set then stay within two thirds of the machine.
pub const DEFAULT_SHARE: f64 = 1.0 / 3.0;

/// Physical memory assumed when the platform does not tell (bytes).
const ASSUMED_PHYSICAL: u64 = 8 << 30;

const MIB: f64 = 1024.0 * 1024.0;

/// The input.json keys whose values set the table's size.
pub const SIZE_KEYS: &str = "state_space.d_max_nm / d_step_nm, state_space.phi_*_deg / phi_step_deg, \
action_space.v_*_mV / v_step_mV, z_*_nm / z_step_nm, x_*_nm / x_step_nm, y_*_nm / y_step_nm, mask";

/// Total physical memory of this machine, bytes (None when the platform does not tell).
pub fn physical_bytes() -> Option<u64> {
    #[cfg(target_os = "linux")]
    {
        let text = std::fs::read_to_string("/proc/meminfo").ok()?;
        let kib: u64 = text
            .lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))?
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()?;
        Some(kib * 1024)
    }
    #[cfg(windows)]
    {
        use windows_sys::Win32::System::SystemInformation::{GlobalMemoryStatusEx, MEMORYSTATUSEX};
        let mut m = MEMORYSTATUSEX {
            dwLength: std::mem::size_of::<MEMORYSTATUSEX>() as u32,
            ..Default::default()
        };
        // SAFETY: `m` is a properly sized, initialised MEMORYSTATUSEX with dwLength set.
        let ok = unsafe { GlobalMemoryStatusEx(&mut m) } != 0;
        ok.then_some(m.ullTotalPhys)
    }
    #[cfg(not(any(target_os = "linux", windows)))]
    {
        None
    }
}

/// Physical memory, or the assumed 8 GiB when unknown, MiB. A reading below 64 MiB counts as
/// unknown (seen under wine: GlobalMemoryStatusEx succeeding with ullTotalPhys = 0).
pub fn physical_mib() -> f64 {
    physical_bytes().filter(|&b| b >= 64 << 20).unwrap_or(ASSUMED_PHYSICAL) as f64 / MIB
}

/// The limit in force, MiB: `configured` (`[memory] max_qtable_mib`), or 0 for the default share
/// of physical memory.
pub fn limit_mib(configured: u64) -> f64 {
    if configured == 0 {
        (physical_mib() * DEFAULT_SHARE).floor()
    } else {
        configured as f64
    }
}

/// Bytes of one f32 Q-table of |S| × |A| entries (u128: the product of absurd grids must not wrap).
pub fn table_bytes(n_states: u128, n_actions: u128) -> u128 {
    n_states.saturating_mul(n_actions).saturating_mul(4)
}

/// MiB of one f32 Q-table of |S| × |A| entries.
pub fn table_mib(n_states: usize, n_actions: usize) -> f64 {
    table_bytes(n_states as u128, n_actions as u128) as f64 / MIB
}

/// Refuses a table of `bytes` above `limit_mib`; `why` names where the limit comes from.
pub fn check_table(n_states: u128, n_actions: u128, limit_mib: f64, why: &str) -> Result<(), ConfigError> {
    let mib = table_bytes(n_states, n_actions) as f64 / MIB;
    if mib <= limit_mib {
        return Ok(());
    }
    Err(ConfigError::message(
        "",
        format!(
            "the Q-table would need {mib:.1} MiB per mode (|S| = {n_states} × |A| = {n_actions} × 4 bytes), more than {why} = {limit_mib:.0} MiB; \
             its size is set by {SIZE_KEYS}"
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_over_the_limit_is_refused_with_its_size_and_keys() {
        assert!(check_table(9360, 4235, 1024.0, "x").is_ok());
        let e = check_table(9360, 4235, 100.0, "[memory] max_qtable_mib").unwrap_err().to_string();
        assert!(
            e.contains("151.2 MiB") && e.contains("max_qtable_mib = 100 MiB") && e.contains("d_step_nm"),
            "{e}"
        );
        // Products beyond u64 do not wrap to a small number.
        assert!(check_table(u64::MAX as u128, u64::MAX as u128, 1e12, "x").is_err());
    }

    #[test]
    fn the_default_limit_is_a_share_of_physical_memory() {
        let l = limit_mib(0);
        assert!(l > 0.0 && l <= physical_mib() * DEFAULT_SHARE, "{l}");
        assert_eq!(limit_mib(512), 512.0);
    }
}
