//! Test helper for `tests/crash.rs`: opens the gain store in DIR and puts
//! records START, START+1, ... (ids and payloads from `workload.rs`), printing
//! `ACK <hex id>` on stdout after each `put` has returned `Ok`. The test
//! SIGKILLs it at arbitrary points.
//!
//! Usage: dsas-gain-store-crash-writer DIR START COUNT

use std::io::Write;
use std::process::ExitCode;

use dsas_gain_store::GainStore;

mod workload;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("dsas-gain-store-crash-writer: {msg}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dir, start, count] = args.as_slice() else {
        return Err("usage: dsas-gain-store-crash-writer DIR START COUNT".into());
    };
    let start: u64 = start
        .parse()
        .map_err(|e| format!("bad START {start:?}: {e}"))?;
    let count: u64 = count
        .parse()
        .map_err(|e| format!("bad COUNT {count:?}: {e}"))?;
    let store = GainStore::open(dir).map_err(|e| format!("open {dir}: {e}"))?;
    let mut stdout = std::io::stdout().lock();
    for index in start..start.saturating_add(count) {
        let id = workload::id(index);
        store
            .put(&id, &workload::payload(index))
            .map_err(|e| format!("put #{index} ({id}): {e}"))?;
        // One write of a 69-byte line: atomic on a pipe, so the reader sees
        // the whole line or nothing.
        let line = format!("ACK {id}\n");
        stdout
            .write_all(line.as_bytes())
            .and_then(|()| stdout.flush())
            .map_err(|e| format!("stdout: {e}"))?;
    }
    Ok(())
}
