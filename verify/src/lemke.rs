//! Lemke (being written).
