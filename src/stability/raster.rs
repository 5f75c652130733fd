//! Stability cases: raster.

use super::Case;

/// The raster cases.
pub fn cases() -> Vec<Case> {
    vec![]
}
