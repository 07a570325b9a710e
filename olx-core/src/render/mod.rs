//! Offscreen rendering (being built).
