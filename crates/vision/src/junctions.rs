//! Junctions.
