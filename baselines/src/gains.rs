//! Shared pieces of the controller gain structs: per-axis values (serde accepts a scalar for all
//! three axes) and range checks that name the offending field.

use env_core::error::ConfigError;
use env_core::params::PlantParams;
use serde::{Deserialize, Deserializer};

/// Deserializes `[f64; 3]` from either a 3-array or one number (the same value on every axis).
pub fn axes<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Axes {
        One(f64),
        Three([f64; 3]),
    }
    match Axes::deserialize(d) {
        Ok(Axes::One(v)) => Ok([v; 3]),
        Ok(Axes::Three(a)) => Ok(a),
        Err(_) => Err(serde::de::Error::custom("expected a number or an array of 3 numbers (one per axis)")),
    }
}

/// Checks that every `values[i]` is finite and in `[lo, hi]` (or `(lo, hi]` with `open_lo`),
/// naming the field `name[i]`.
pub fn check_axes(
    name: &str,
    values: &[f64; 3],
    lo: f64,
    hi: f64,
    open_lo: bool,
    unit: &str,
) -> Result<(), ConfigError> {
    for (i, &v) in values.iter().enumerate() {
        check_value(&format!("{name}[{i}]"), v, lo, hi, open_lo, unit)?;
    }
    Ok(())
}

/// Checks that `v` is finite and in `[lo, hi]` (or `(lo, hi]` with `open_lo`).
pub fn check_value(
    name: &str,
    v: f64,
    lo: f64,
    hi: f64,
    open_lo: bool,
    unit: &str,
) -> Result<(), ConfigError> {
    let ok = v.is_finite() && v <= hi && if open_lo { v > lo } else { v >= lo };
    if ok {
        Ok(())
    } else {
        let range = if open_lo { format!("({lo}, {hi}]") } else { format!("[{lo}, {hi}]") };
        Err(ConfigError::new(name, v, format!("finite, in {range} {unit}").trim_end().to_string()))
    }
}

/// Checks the control period handed to `build`, s, in (0, 0.1].
pub fn check_dt(dt_s: f64) -> Result<(), ConfigError> {
    check_value("dt_s", dt_s, 0.0, 0.1, true, "s")
}

/// Checks what every controller constructor takes besides its gains: the nominal model (errors
/// named `nominal.<field>`) and the control period `dt_s`.
pub fn check_model(nominal: &PlantParams, dt_s: f64) -> Result<(), ConfigError> {
    nominal.validate().map_err(|e| e.within("nominal"))?;
    check_dt(dt_s)
}

/// Checks the cut-off of the optional rate filter ([`crate::filter`]), Hz, in [0, 1000] (0: off).
pub fn check_rate_filter_hz(rate_filter_hz: f64) -> Result<(), ConfigError> {
    check_value("rate_filter_hz", rate_filter_hz, 0.0, 1000.0, false, "Hz")
}

/// Checks the sliding-mode gains SMC and AFLSMC share, in this order: the surface slope λ in
/// (0, 1000] 1/s, the rate filter's cut-off, the switching gain K in [0, 100] N·m and the
/// boundary layer Φ in (0, 1000] rad/s.
pub fn check_sliding_gains(
    lambda: &[f64; 3],
    rate_filter_hz: f64,
    k: &[f64; 3],
    phi: &[f64; 3],
) -> Result<(), ConfigError> {
    check_axes("lambda", lambda, 0.0, 1000.0, true, "1/s")?;
    check_rate_filter_hz(rate_filter_hz)?;
    check_axes("k", k, 0.0, 100.0, false, "N·m")?;
    check_axes("phi", phi, 0.0, 1000.0, true, "rad/s")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize, Debug)]
    struct T {
        #[serde(deserialize_with = "axes")]
        v: [f64; 3],
    }

    #[test]
    fn scalar_or_array() {
        let t: T = serde_json::from_str(r#"{"v": 2.5}"#).unwrap();
        assert_eq!(t.v, [2.5; 3]);
        let t: T = serde_json::from_str(r#"{"v": [1, 2, 3]}"#).unwrap();
        assert_eq!(t.v, [1.0, 2.0, 3.0]);
        assert!(serde_json::from_str::<T>(r#"{"v": [1, 2]}"#).is_err());
    }

    #[test]
    fn errors_name_the_axis() {
        let e = check_axes("lambda", &[1.0, -1.0, 1.0], 0.0, 10.0, true, "1/s").unwrap_err();
        assert_eq!(e.field, "lambda[1]");
        assert!(e.allowed.contains("(0, 10]"), "{}", e.allowed);
        assert!(check_axes("k", &[0.0; 3], 0.0, 10.0, false, "N·m").is_ok());
        assert_eq!(check_value("x", f64::NAN, 0.0, 1.0, false, "").unwrap_err().field, "x");
    }
}
