//! `idr inspect DATASET`: loads a scene and prints what it holds and what looks wrong.

use std::time::Instant;

use idr::data::{inspect::inspect, load_scene};

use super::SceneArgs;

pub fn run(args: SceneArgs) -> idr::Result<()> {
    let start = Instant::now();
    let scene = load_scene(&args.dataset, &args.options())?;
    let loaded = start.elapsed();
    print!("{}", inspect(&scene));
    println!("loaded in       {:.2} s", loaded.as_secs_f64());
    Ok(())
}
