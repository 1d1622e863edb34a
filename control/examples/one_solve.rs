//! Time one capacity and one gamma solve (development aid): wall time and this thread's CPU time (from
//! /proc/thread-self/schedstat, Linux), which is less disturbed by other processes on a shared machine.
//! `cargo run --release -p dsas-control --example one_solve [tau_1] [wind_n]`
use dsas_control::synthesis::{explicit_bounds, instance, wind_capacity, Bounds};
use dsas_control::theorem1::{solve, Objective};

fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn main() {
    let p = dsas_control::Problem::default();
    let arg = |k: usize, d: f64| {
        std::env::args()
            .nth(k)
            .map_or(d, |s| s.parse().expect("a number"))
    };
    let (tau, wind) = (arg(1, 0.5), arg(2, 100.0));
    let (t, c) = (std::time::Instant::now(), cpu_seconds());
    let (f, st, it) = wind_capacity(&p, tau).unwrap();
    println!(
        "capacity tau1={tau}: {f:.4} N {st} iters={it} wall={:.2}s cpu={:.2}s",
        t.elapsed().as_secs_f64(),
        cpu_seconds() - c
    );
    let (t, c) = (std::time::Instant::now(), cpu_seconds());
    let b = Bounds {
        wind_n: wind,
        ..explicit_bounds(&p)
    };
    let s = solve(&instance(&p, tau, &b, Objective::Gamma)).unwrap();
    println!(
        "gamma@{wind}N: {:?} {:?} iters={} setup={:.3}s solve={:.2}s wall={:.2}s cpu={:.2}s",
        s.solution.status,
        s.certificate.as_ref().and_then(|c| c.gamma),
        s.solution.iterations,
        s.setup_seconds,
        s.solution.solve_seconds,
        t.elapsed().as_secs_f64(),
        cpu_seconds() - c
    );
}
