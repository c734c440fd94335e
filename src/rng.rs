//! Counter-based RNG, Philox4x32-10 (placeholder: being written).
