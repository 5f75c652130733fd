//! Stability cases: scenes.

use super::Case;

/// The scenes cases.
pub fn cases() -> Vec<Case> {
    vec![]
}
