//! A regular grid `min, min + step, …, max` checked in integer units, never with float equality.

use super::error::ConfigError;

/// Integer units per physical unit (nm → pm, mV → µV, deg → millideg): grid values must be
/// multiples of 1/SCALE, which makes `6 × 0.05 == 0.3` an integer comparison.
pub const SCALE: f64 = 1000.0;

/// A validated one-dimensional grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// First value.
    pub min: f64,
    /// Spacing between neighbours.
    pub step: f64,
    /// Number of grid points.
    pub len: usize,
    /// Integer form of `min` (value × SCALE).
    min_i: i64,
    /// Integer form of `step`.
    step_i: i64,
}

/// Whether the last value of a grid is part of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Closure {
    /// `[min, max]`: max must lie on the grid and is included.
    Closed,
    /// `[min, max)`: periodic axes such as φ; max must lie on the grid and is excluded.
    HalfOpen,
}

/// Converts a physical value to integer units, refusing values finer than 1/SCALE.
pub fn to_units(key: &str, v: f64) -> Result<i64, ConfigError> {
    let scaled = v * SCALE;
    let r = scaled.round();
    if !v.is_finite() || (scaled - r).abs() > 1e-6 * r.abs().max(1.0) {
        return Err(ConfigError::field(key, v, "a finite number with at most 3 decimals in its unit"));
    }
    Ok(r as i64)
}

impl Grid {
    /// Builds a grid from `<prefix>_min<unit>`, `_max`, `_step`; `keys` names them for errors.
    pub fn new(keys: [&str; 3], min: f64, max: f64, step: f64, closure: Closure) -> Result<Self, ConfigError> {
        let [kmin, kmax, kstep] = keys;
        let (min_i, max_i, step_i) = (to_units(kmin, min)?, to_units(kmax, max)?, to_units(kstep, step)?);
        if step_i <= 0 {
            return Err(ConfigError::field(kstep, step, "> 0"));
        }
        if max_i <= min_i {
            return Err(ConfigError::field(kmax, max, &format!("> {kmin} = {min}")));
        }
        let span = max_i - min_i;
        if span % step_i != 0 {
            let n = span / step_i;
            let below = (min_i + n * step_i) as f64 / SCALE;
            let above = (min_i + (n + 1) * step_i) as f64 / SCALE;
            return Err(ConfigError::field(
                kmax,
                max,
                &format!("a value on the grid {kmin} + k × {kstep}, e.g. {below} or {above}"),
            ));
        }
        let intervals = (span / step_i) as usize;
        let len = match closure {
            Closure::Closed => intervals + 1,
            Closure::HalfOpen => intervals,
        };
        Ok(Self {
            min,
            step,
            len,
            min_i,
            step_i,
        })
    }

    /// The k-th grid value.
    pub fn value(&self, k: usize) -> f64 {
        (self.min_i + k as i64 * self.step_i) as f64 / SCALE
    }

    /// All grid values in order.
    pub fn values(&self) -> Vec<f64> {
        (0..self.len).map(|k| self.value(k)).collect()
    }

    /// The largest value in the grid.
    pub fn last(&self) -> f64 {
        self.value(self.len - 1)
    }

    /// Index of a value that lies on the grid (within 1/SCALE), or `None`.
    pub fn index_of(&self, v: f64) -> Option<usize> {
        let vi = (v * SCALE).round() as i64;
        let off = vi - self.min_i;
        if off < 0 || off % self.step_i != 0 {
            return None;
        }
        let k = (off / self.step_i) as usize;
        (k < self.len).then_some(k)
    }

    /// Index of the nearest grid value, clamped to the grid's ends.
    pub fn nearest(&self, v: f64) -> usize {
        let k = ((v - self.min) / self.step).round();
        k.clamp(0.0, (self.len - 1) as f64) as usize
    }

    /// Index of the nearest grid value, or `None` when `v` lies more than half a step outside.
    pub fn nearest_within(&self, v: f64) -> Option<usize> {
        let k = ((v - self.min) / self.step).round();
        (k >= 0.0 && k <= (self.len - 1) as f64).then_some(k as usize)
    }

    /// Canonical text used in hashes and dimension comparisons.
    pub fn describe(&self) -> String {
        format!("{}:{}:{}", self.min_i, self.step_i, self.len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(min: f64, max: f64, step: f64, c: Closure) -> Result<Grid, ConfigError> {
        Grid::new(["a_min", "a_max", "a_step"], min, max, step, c)
    }

    #[test]
    fn paper_grids_have_paper_sizes() {
        assert_eq!(g(0.0, 5.0, 0.2, Closure::Closed).unwrap().len, 26);
        assert_eq!(g(-180.0, 180.0, 1.0, Closure::HalfOpen).unwrap().len, 360);
        assert_eq!(g(-800.0, 800.0, 100.0, Closure::Closed).unwrap().len, 17);
        assert_eq!(g(0.0, 0.5, 0.05, Closure::Closed).unwrap().len, 11);
        assert_eq!(g(-1.25, 1.25, 0.25, Closure::Closed).unwrap().len, 11);
    }

    #[test]
    fn float_steps_compare_in_integer_units() {
        let z = g(0.0, 0.5, 0.05, Closure::Closed).unwrap();
        assert_eq!(z.index_of(0.3), Some(6));
        assert_eq!(z.index_of(6.0 * 0.05), Some(6));
        assert_eq!(z.index_of(0.33), None);
    }

    #[test]
    fn off_grid_max_is_an_error_naming_neighbours() {
        let e = g(0.0, 5.1, 0.2, Closure::Closed).unwrap_err().to_string();
        assert!(e.contains("a_max = 5.1"), "{e}");
        assert!(e.contains("e.g. 5 or 5.2"), "{e}");
    }
}
