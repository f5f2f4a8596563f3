//! Overlap force.
