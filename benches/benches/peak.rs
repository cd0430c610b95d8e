//! Roofline peaks of the device: f32 FMA throughput and copy bandwidth.

fn main() {
    let ctx = lasvk_benches::context();
    let info = ctx.info().clone();
    match lasvk_engine::ops::peak::measure(&ctx) {
        Ok(p) => {
            println!("device: {} ({})", info.name, info.kind.name());
            println!("peak f32 FMA throughput: {:8.1} GFLOP/s", p.fma_gflops);
            println!("peak copy bandwidth:     {:8.1} GB/s", p.bandwidth_gbs);
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
