//! P-matrix test (being written).
