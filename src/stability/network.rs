//! Stability cases: network.

use super::Case;

/// The network cases.
pub fn cases() -> Vec<Case> {
    vec![]
}
