//! Development aid: the wind capacity of a problem (JSON, missing keys take defaults) at one `tau_1`,
//! with the solver's status and the verification's verdict.
//! `cargo run -p dsas-control --example capacity_probe -- PROBLEM.json TAU_1`
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let [_, path, tau] = &args[..] else {
        eprintln!("usage: capacity_probe PROBLEM.json TAU_1");
        std::process::exit(2);
    };
    let text = std::fs::read_to_string(path).expect("read the problem");
    let p: dsas_control::Problem = serde_json::from_str(&text).expect("a problem");
    let tau: f64 = tau.parse().expect("tau_1, a number");
    let (f, st, it) = dsas_control::synthesis::wind_capacity(&p, tau).expect("capacity");
    println!("capacity tau_1 = {tau}: {f:.4} N, {st}, {it} iterations");
}
