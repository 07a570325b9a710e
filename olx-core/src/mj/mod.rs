//! The safe MuJoCo 2.2.2 wrapper (being built).
