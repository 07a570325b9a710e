//! Episode datasets (being built).
