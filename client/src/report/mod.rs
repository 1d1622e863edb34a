//! Outputs of a run: the trace, the summary and the plots.

pub mod plot;
pub mod summary;
pub mod trace;

pub use summary::{summarize, Summary};
