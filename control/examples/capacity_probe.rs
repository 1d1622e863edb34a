//! Development aid: the wind capacity of a problem JSON at one tau_1, with the solver's status and the
//! verification's verdict. `cargo run -p dsas-control --example capacity_probe -- PROBLEM.json TAU_1`
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let p: dsas_control::Problem =
        serde_json::from_str(&std::fs::read_to_string(&args[1]).expect("read")).expect("problem");
    let tau: f64 = args[2].parse().expect("tau_1");
    let (f, st, it) = dsas_control::synthesis::wind_capacity(&p, tau).expect("capacity");
    println!("capacity tau1={tau}: {f:.4} N, {st}, {it} iterations");
}
