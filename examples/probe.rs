use edfj_mc::scenario::load_file;
use edfj_mc::sim::run::simulate;
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let p = load_file(std::path::Path::new(&args[0]), &args[1..].to_vec())
        .unwrap()
        .run;
    let t = std::time::Instant::now();
    let m = simulate::<f64>(&p, None).metrics;
    let el = t.elapsed().as_secs_f64();
    let m32 = simulate::<f32>(&p, None).metrics;
    println!(
        "f64 {:?}\nf32 e_rms {:?}\n{:.0} steps/s",
        m,
        m32.e_rms,
        m.steps as f64 / el
    );
}
