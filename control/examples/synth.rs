//! `cargo run --release -p dsas-control --example synth [problem.json]`: synthesise and print the gain set.
fn main() {
    let problem: dsas_control::Problem = match std::env::args().nth(1) {
        Some(f) => serde_json::from_str(&std::fs::read_to_string(f).expect("read problem"))
            .expect("parse problem"),
        None => Default::default(),
    };
    match dsas_control::synthesize(&problem) {
        Ok(g) => println!("{}", serde_json::to_string_pretty(&g).expect("serialise")),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
