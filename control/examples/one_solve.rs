//! Time one capacity and one gamma solve (development aid).
use dsas_control::synthesis::{instance, wind_capacity};
use dsas_control::theorem1::{solve, Objective};
fn main() {
    let p = dsas_control::Problem::default();
    let tau: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(0.5);
    let t = std::time::Instant::now();
    let (f, st, it) = wind_capacity(&p, tau).unwrap();
    println!(
        "capacity tau1={tau}: {f:.3} N {st} iters={it} in {:.2}s",
        t.elapsed().as_secs_f64()
    );
    let t = std::time::Instant::now();
    let s = solve(&instance(&p, tau, 100.0, Objective::Gamma)).unwrap();
    println!(
        "gamma@100N: {:?} {:?} iters={} setup={:.3}s solve={:.2}s wall={:.2}s",
        s.solution.status,
        s.certificate.as_ref().and_then(|c| c.gamma),
        s.solution.iterations,
        s.setup_seconds,
        s.solution.solve_seconds,
        t.elapsed().as_secs_f64()
    );
}
