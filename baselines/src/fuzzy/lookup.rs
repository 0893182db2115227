//! Precomputed control surface with bilinear interpolation, a faster stand-in for exact
//! inference in closed-loop simulation.

use env_core::error::ConfigError;
use serde::{Deserialize, Serialize};

use super::engine::{control_surface, MamdaniEngine};
use super::even_grid;

/// Largest grid size per axis accepted by [`LookupSurface::build`].
pub const MAX_LOOKUP_RESOLUTION: usize = 4097;

/// The engine's output tabulated on an `nx × ny` grid over the input universes
/// `[x_min, x_max] × [y_min, y_max]`, evaluated by bilinear interpolation.
///
/// Inputs outside the grid are clamped to it. That is exact for engines whose outer input terms
/// saturate (the shoulders of [`LinguisticVariable::seven_terms`](super::LinguisticVariable::seven_terms)),
/// and otherwise holds the boundary value.
///
/// **Accuracy.** The exact surface is piecewise smooth with kinks (from `min` and `max`) inside
/// the cells, so the interpolation error falls like the grid spacing (first order). Maximum
/// deviation `|eval − infer|` on `[−1, 1]²`, measured with [`max_deviation`](Self::max_deviation)
/// on 997 × 997 and 2003 × 2003 sample grids:
///
/// | engine (paper variables and rules) | 61 points | **121 (default)** | 241 points |
/// |---|---|---|---|
/// | max-min, centroid ([`MamdaniEngine::paper_default`]) | 1.13 × 10⁻² | **5.5 × 10⁻³** | 2.8 × 10⁻³ |
/// | max-min, centre of area | 1.04 × 10⁻² | 5.3 × 10⁻³ | 2.6 × 10⁻³ |
/// | sum-min, centroid | 2.9 × 10⁻² | 1.5 × 10⁻² | 7.5 × 10⁻³ |
///
/// The default resolution [`DEFAULT_RESOLUTION`](Self::DEFAULT_RESOLUTION) = 121 points per axis
/// (spacing 1/60, so every membership breakpoint k/3 lies on a grid line) keeps the paper
/// engine within **6 × 10⁻³** (0.3 % of the output range 2), which a test asserts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LookupRepr", into = "LookupRepr")]
pub struct LookupSurface {
    x_min: f64,
    x_max: f64,
    y_min: f64,
    y_max: f64,
    nx: usize,
    ny: usize,
    values: Vec<f64>,
    x_scale: f64,
    y_scale: f64,
}

impl LookupSurface {
    /// Default grid size per axis (121: spacing 1/60 of the half universe).
    pub const DEFAULT_RESOLUTION: usize = 121;

    /// Tabulates `engine.infer` on `nx × ny` evenly spaced points (each 2 to
    /// [`MAX_LOOKUP_RESOLUTION`]) spanning the universes of the engine's inputs.
    pub fn build(engine: &MamdaniEngine, nx: usize, ny: usize) -> Result<Self, ConfigError> {
        // Before tabulating: a rejected size must not cost nx·ny inferences first.
        check_resolution(nx, ny)?;
        let (x_min, x_max) = (engine.input_x().min(), engine.input_x().max());
        let (y_min, y_max) = (engine.input_y().min(), engine.input_y().max());
        let xs = even_grid(x_min, x_max, nx);
        let ys = even_grid(y_min, y_max, ny);
        let values = control_surface(engine, &xs, &ys);
        Self::from_values(x_min, x_max, y_min, y_max, nx, ny, values)
    }

    /// [`build`](Self::build) at [`DEFAULT_RESOLUTION`](Self::DEFAULT_RESOLUTION) on both axes.
    pub fn build_default(engine: &MamdaniEngine) -> Self {
        Self::build(engine, Self::DEFAULT_RESOLUTION, Self::DEFAULT_RESOLUTION)
            .expect("the default resolution is valid")
    }

    fn from_values(
        x_min: f64,
        x_max: f64,
        y_min: f64,
        y_max: f64,
        nx: usize,
        ny: usize,
        values: Vec<f64>,
    ) -> Result<Self, ConfigError> {
        if !(x_min.is_finite() && x_max.is_finite() && x_max > x_min) {
            return Err(ConfigError::new("x_max", x_max, format!("finite, > x_min = {x_min}")));
        }
        if !(y_min.is_finite() && y_max.is_finite() && y_max > y_min) {
            return Err(ConfigError::new("y_max", y_max, format!("finite, > y_min = {y_min}")));
        }
        check_resolution(nx, ny)?;
        if values.len() != nx * ny {
            return Err(ConfigError::new(
                "values",
                format!("{} values", values.len()),
                format!("nx·ny = {}", nx * ny),
            ));
        }
        if let Some(p) = values.iter().position(|v| !v.is_finite()) {
            return Err(ConfigError::new(format!("values[{p}]"), values[p], "a finite number"));
        }
        Ok(LookupSurface {
            x_min,
            x_max,
            y_min,
            y_max,
            nx,
            ny,
            values,
            x_scale: (nx - 1) as f64 / (x_max - x_min),
            y_scale: (ny - 1) as f64 / (y_max - y_min),
        })
    }

    /// Bilinear interpolation of the tabulated surface; inputs are clamped to the grid, NaN gives
    /// NaN. No allocation.
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        if x.is_nan() || y.is_nan() {
            return f64::NAN;
        }
        let (i, tx) = cell(x, self.x_min, self.x_max, self.x_scale, self.nx);
        let (j, ty) = cell(y, self.y_min, self.y_max, self.y_scale, self.ny);
        let r0 = i * self.ny + j;
        let r1 = r0 + self.ny;
        let v = &self.values;
        let a = v[r0] + ty * (v[r0 + 1] - v[r0]);
        let b = v[r1] + ty * (v[r1 + 1] - v[r1]);
        a + tx * (b - a)
    }

    /// Largest `|eval − engine.infer|` over a `samples × samples` grid spanning the lookup's
    /// range (`samples ≥ 2`; choose it coprime with the lookup's cells, e.g. 601, to sample
    /// inside cells).
    pub fn max_deviation(&self, engine: &MamdaniEngine, samples: usize) -> f64 {
        let samples = samples.max(2);
        let xs = even_grid(self.x_min, self.x_max, samples);
        let ys = even_grid(self.y_min, self.y_max, samples);
        let mut worst = 0.0f64;
        for &x in &xs {
            for &y in &ys {
                worst = worst.max((self.eval(x, y) - engine.infer(x, y)).abs());
            }
        }
        worst
    }

    /// Grid size along x.
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Grid size along y.
    pub fn ny(&self) -> usize {
        self.ny
    }

    /// `(x_min, x_max, y_min, y_max)`.
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        (self.x_min, self.x_max, self.y_min, self.y_max)
    }

    /// Tabulated values, row-major (`values[i · ny + j]` at `(x_i, y_j)`).
    pub fn values(&self) -> &[f64] {
        &self.values
    }
}

/// Checks a grid size per axis, 2 to [`MAX_LOOKUP_RESOLUTION`] points.
fn check_resolution(nx: usize, ny: usize) -> Result<(), ConfigError> {
    for (field, n) in [("nx", nx), ("ny", ny)] {
        if !(2..=MAX_LOOKUP_RESOLUTION).contains(&n) {
            return Err(ConfigError::new(field, n, format!("2 to {MAX_LOOKUP_RESOLUTION} grid points")));
        }
    }
    Ok(())
}

/// Cell index and fractional position of `v` on an `n`-point grid over `[lo, hi]`.
#[inline]
fn cell(v: f64, lo: f64, hi: f64, scale: f64, n: usize) -> (usize, f64) {
    let f = (v.clamp(lo, hi) - lo) * scale;
    let i = (f as usize).min(n - 2);
    (i, f - i as f64)
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LookupRepr {
    x_min: f64,
    x_max: f64,
    y_min: f64,
    y_max: f64,
    nx: usize,
    ny: usize,
    values: Vec<f64>,
}

impl TryFrom<LookupRepr> for LookupSurface {
    type Error = ConfigError;

    fn try_from(r: LookupRepr) -> Result<Self, ConfigError> {
        LookupSurface::from_values(r.x_min, r.x_max, r.y_min, r.y_max, r.nx, r.ny, r.values)
    }
}

impl From<LookupSurface> for LookupRepr {
    fn from(l: LookupSurface) -> Self {
        LookupRepr {
            x_min: l.x_min,
            x_max: l.x_max,
            y_min: l.y_min,
            y_max: l.y_max,
            nx: l.nx,
            ny: l.ny,
            values: l.values,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fuzzy::Aggregation;

    #[test]
    fn default_resolution_meets_the_documented_bound() {
        let e = MamdaniEngine::paper_default();
        let lut = LookupSurface::build_default(&e);
        assert_eq!((lut.nx(), lut.ny()), (121, 121));
        let dev = lut.max_deviation(&e, 997);
        assert!(dev < 6e-3, "deviation {dev}");
        assert!(dev > 1e-3, "suspiciously exact: {dev}");
        // Coarser tables deviate more (first-order convergence).
        let coarse = LookupSurface::build(&e, 61, 61).unwrap().max_deviation(&e, 601);
        assert!(coarse > dev && coarse < 1.2e-2, "{coarse}");
        let sum = e.with_aggregation(Aggregation::SumMin);
        let dev = LookupSurface::build_default(&sum).max_deviation(&sum, 601);
        assert!(dev < 1.6e-2, "sum-min deviation {dev}");
    }

    #[test]
    fn eval_is_exact_on_grid_nodes_and_clamps_outside() {
        let e = MamdaniEngine::paper_default();
        let lut = LookupSurface::build(&e, 13, 25).unwrap();
        for (i, x) in even_grid(-1.0, 1.0, 13).into_iter().enumerate() {
            for (j, y) in even_grid(-1.0, 1.0, 25).into_iter().enumerate() {
                assert!((lut.eval(x, y) - e.infer(x, y)).abs() < 1e-12);
                assert_eq!(lut.values()[i * 25 + j], e.infer(x, y));
            }
        }
        assert_eq!(lut.eval(-5.0, -5.0), lut.eval(-1.0, -1.0));
        assert!((lut.eval(-5.0, -5.0) - e.infer(-5.0, -5.0)).abs() < 1e-12);
        assert!(lut.eval(f64::NAN, 0.0).is_nan());
        assert_eq!(lut.bounds(), (-1.0, 1.0, -1.0, 1.0));
    }

    #[test]
    fn validation_and_serde() {
        let e = MamdaniEngine::paper_default();
        assert_eq!(LookupSurface::build(&e, 1, 10).unwrap_err().field, "nx");
        assert_eq!(LookupSurface::build(&e, 10, 100_000).unwrap_err().field, "ny");
        let lut = LookupSurface::build(&e, 9, 9).unwrap();
        let json = serde_json::to_string(&lut).unwrap();
        let back: LookupSurface = serde_json::from_str(&json).unwrap();
        // serde_json without its `float_roundtrip` feature may move the last bit on parsing.
        assert_eq!((back.nx(), back.ny(), back.bounds()), (9, 9, lut.bounds()));
        for (a, b) in back.values().iter().zip(lut.values()) {
            assert!((a - b).abs() <= 1e-15, "{a} {b}");
        }
        let mut v = serde_json::to_value(&lut).unwrap();
        v["values"].as_array_mut().unwrap().pop();
        let err = serde_json::from_value::<LookupSurface>(v).unwrap_err().to_string();
        assert!(err.contains("`values`"), "{err}");
    }
}
