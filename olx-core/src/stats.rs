//! Success statistics (being built).
