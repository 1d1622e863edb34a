//! Crash test: a writer process (`dsas-gain-store-crash-writer`) is SIGKILLed
//! over and over on one store directory, after a varying number of
//! acknowledged puts, a varying delay after an acknowledgement (so the kill
//! usually lands inside a `put`), or a timer from its start (which may land
//! while sled is still opening and recovering). After every run the store is
//! reopened and checked:
//!
//! * every acknowledged record is present and byte-identical;
//! * every record the store holds verifies and is exactly the payload the
//!   writer meant for that id: nothing served is half-written.
//!
//! The kill schedule is a fixed table, so which assertions run does not
//! depend on timing; only how many runs left their unacknowledged in-flight id present does, and that
//! is printed, not asserted.
#![cfg(unix)]

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Read};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use dsas_gain_store::{GainSetId, GainStore};

#[path = "../src/bin/dsas-gain-store-crash-writer/workload.rs"]
mod workload;

const WRITER: &str = env!("CARGO_BIN_EXE_dsas-gain-store-crash-writer");

/// Number of writer runs on the same directory.
const RUNS: u64 = 28;

/// Far more records than any run lives to write; every run ends by SIGKILL.
const COUNT_PER_RUN: u64 = 100_000;

/// Give up on a writer that acknowledges nothing for this long.
const ACK_TIMEOUT: Duration = Duration::from_secs(20);

#[derive(Debug, Clone, Copy)]
enum Kill {
    /// Kill `delay` after the `acks`-th acknowledgement.
    AfterAcks { acks: usize, delay: Duration },
    /// Kill `after` the writer was started, whatever it acknowledged.
    Timer { after: Duration },
}

/// The fixed kill schedule of run `run`.
fn plan(run: u64) -> Kill {
    let acks = 1 + (run * 7 % 12) as usize;
    match run % 4 {
        0 => Kill::AfterAcks {
            acks,
            delay: Duration::ZERO,
        },
        1 | 2 => Kill::AfterAcks {
            acks,
            delay: Duration::from_micros(run * 373 % 4000),
        },
        _ => Kill::Timer {
            after: Duration::from_millis(5 + run * 41 % 200),
        },
    }
}

struct RunResult {
    acked: Vec<GainSetId>,
}

/// Starts the writer on `dir` at record `start`, kills it per `kill`, and
/// returns every acknowledgement it printed before dying.
fn run_writer(dir: &Path, start: u64, kill: Kill) -> RunResult {
    let mut child = Command::new(WRITER)
        .arg(dir)
        .arg(start.to_string())
        .arg(COUNT_PER_RUN.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn crash writer");
    let started = Instant::now();

    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel::<String>();
    let reader = thread::spawn(move || {
        let mut lines = Vec::new();
        let mut stdout = BufReader::new(stdout);
        loop {
            let mut line = String::new();
            match stdout.read_line(&mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) => {
                    lines.push(line.clone());
                    // The receiver may be gone once the kill decision is made.
                    let _ = tx.send(line);
                }
            }
        }
        lines
    });
    let mut stderr = child.stderr.take().unwrap();
    let err_reader = thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });

    match kill {
        Kill::AfterAcks { acks, delay } => {
            for n in 0..acks {
                if rx.recv_timeout(ACK_TIMEOUT).is_err() {
                    fail(&mut child, err_reader, &format!("no ACK #{n}"));
                }
            }
            if !delay.is_zero() {
                thread::sleep(delay);
            }
        }
        Kill::Timer { after } => {
            thread::sleep(after.saturating_sub(started.elapsed()));
        }
    }
    child.kill().expect("SIGKILL writer");
    let status = child.wait().expect("wait for writer");
    let lines = reader.join().unwrap();
    let stderr = err_reader.join().unwrap();
    assert_eq!(
        status.signal(),
        Some(9),
        "writer was not ended by SIGKILL: {status:?}; stderr:\n{stderr}"
    );

    // Every complete line is an acknowledgement, in order; a line cut short
    // cannot occur (one atomic pipe write per line) and would fail here.
    let acked: Vec<GainSetId> = lines
        .iter()
        .enumerate()
        .map(|(k, line)| {
            let hex = line
                .strip_prefix("ACK ")
                .and_then(|l| l.strip_suffix('\n'))
                .unwrap_or_else(|| panic!("malformed writer line {line:?}"));
            let id: GainSetId = hex.parse().expect("ACK carries a valid id");
            assert_eq!(id, workload::id(start + k as u64), "ACK #{k} out of order");
            id
        })
        .collect();
    if let Kill::AfterAcks { acks, .. } = kill {
        assert!(acked.len() >= acks);
    }
    RunResult { acked }
}

fn fail(child: &mut Child, err_reader: thread::JoinHandle<String>, what: &str) -> ! {
    let _ = child.kill();
    let status = child.wait();
    let stderr = err_reader.join().unwrap_or_default();
    panic!("crash writer: {what} within {ACK_TIMEOUT:?}; status {status:?}; stderr:\n{stderr}");
}

/// Reopens the store and checks everything acknowledged so far and every
/// record present. Returns the number of records present and whether the
/// put that was in flight when the writer died landed.
fn verify(
    dir: &Path,
    acked: &BTreeSet<GainSetId>,
    index_of: &BTreeMap<GainSetId, u64>,
    in_flight: &GainSetId,
) -> (usize, bool) {
    let store = GainStore::open(dir).expect("reopen store after crash");
    for id in acked {
        let index = index_of[id];
        match store.get(id) {
            Ok(Some(bytes)) => assert!(
                bytes == workload::payload(index),
                "acknowledged record #{index} ({id}) differs from what was written"
            ),
            other => panic!("acknowledged record #{index} ({id}) lost: {other:?}"),
        }
    }
    let entries = store.list().expect("list");
    for entry in &entries {
        let id = entry
            .key
            .id()
            .unwrap_or_else(|| panic!("foreign key in store: {:?}", entry.key));
        let info = entry
            .status
            .as_ref()
            .unwrap_or_else(|e| panic!("store holds a record that does not verify: {e}"));
        let index = *index_of
            .get(id)
            .unwrap_or_else(|| panic!("store holds an id nobody wrote: {id}"));
        let expected = workload::payload(index);
        assert!((workload::MIN_PAYLOAD..=workload::MAX_PAYLOAD).contains(&expected.len()));
        assert_eq!(info.payload_len, expected.len() as u64);
        let served = store.get(id).expect("listed record verifies").unwrap();
        assert!(
            served == expected,
            "record #{index} ({id}) served with wrong bytes"
        );
    }
    assert_eq!(store.len(), entries.len());
    let landed = !acked.contains(in_flight) && store.contains(in_flight).expect("contains");
    (entries.len(), landed)
}

#[test]
fn sigkilled_writer_never_loses_acknowledged_or_serves_torn_records() {
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let store_dir = dir.path().join("store");

    // Every id the writer could have written in this test, with its index.
    let mut index_of = BTreeMap::new();
    let mut acked = BTreeSet::new();
    let mut unacked_landed = 0usize;
    let mut start = 0u64;
    for run in 0..RUNS {
        let kill = plan(run);
        let result = run_writer(&store_dir, start, kill);
        // Every index this run could have reached: those acknowledged, plus
        // the one in flight when it died.
        for index in start..=start + result.acked.len() as u64 {
            index_of.insert(workload::id(index), index);
        }
        let in_flight = workload::id(start + result.acked.len() as u64);
        acked.extend(result.acked.iter().copied());
        let (present, in_flight_landed) = verify(&store_dir, &acked, &index_of, &in_flight);
        // The next run starts two records before the in-flight one, so it
        // first re-puts records that this run acknowledged or was killed
        // writing, then writes new ones.
        start = (start + result.acked.len() as u64).saturating_sub(2);
        unacked_landed += usize::from(in_flight_landed);
        eprintln!(
            "run {run:2}: {kill:?}: {} acks, {present} records present, \
             unacknowledged in-flight id present: {in_flight_landed}",
            result.acked.len()
        );
    }
    assert!(!acked.is_empty());
    eprintln!(
        "{RUNS} runs, {} acknowledged ids, {unacked_landed} runs left their unacknowledged in-flight id present, {:?}",
        acked.len(),
        t0.elapsed()
    );
}
