//! The `N > 1` mapping (placeholder).

use super::Variant;

/// Header constants of the lanes mapping.
pub fn header(_v: Variant) -> String {
    String::new()
}

/// Generated functions of the lanes mapping.
pub fn generate(_v: Variant) -> String {
    String::new()
}

/// The slot table of the lanes mapping (uniform words).
pub fn slot_table() -> Vec<u32> {
    vec![0; 4]
}
