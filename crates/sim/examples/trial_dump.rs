//! Prints trial N of a default batch as TOML (debugging).
fn main() {
    let n: u64 = std::env::args().nth(1).unwrap().parse().unwrap();
    let base = sim::scenario::Scenario::default();
    let t = sim::batch::draw_trial(&base, &sim::batch::Perturbation::default(), 1, n, 50).unwrap();
    println!("{}", toml::to_string(&t.scenario).unwrap());
}
