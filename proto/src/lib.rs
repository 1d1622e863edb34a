//! dsas-proto
