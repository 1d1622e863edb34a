//! `trace.csv`: one row per recorded step, every signal of [`Sample`].

use std::io::Write;
use std::path::Path;

use crate::sim::Sample;

pub fn write_csv(path: &Path, trace: &[Sample], every: usize) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut w = csv::Writer::from_writer(std::io::BufWriter::with_capacity(1 << 20, file));
    for s in trace.iter().step_by(every.max(1)) {
        w.serialize(s).map_err(std::io::Error::other)?;
    }
    w.flush()?;
    let mut inner = w
        .into_inner()
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    inner.flush()
}
