//! Builder throughput on real models (bunny, lion-takanawa, armadillo): wall time of the tree
//! build and of the codebooks, best of three, in points per second. Run with
//! `cargo bench -p cas-server --bench build`; needs `../shared/data`.

use std::path::Path;
use std::time::{Duration, Instant};

use cas_server::import::{ImportOptions, import_paths};
use cas_server::sp::{BuildParams, build_codebooks, build_tree};

const MODELS: [&str; 3] = [
    "meshes/bunny.obj",
    "lidar/lion-takanawa.copc.laz",
    "meshes/armadillo.obj",
];
const RUNS: usize = 3;

fn main() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    let threads = rayon::current_num_threads();
    println!("builder benchmark, {threads} threads, best of {RUNS}");
    println!(
        "{:<32} {:>9} {:>9} {:>10} {:>12} {:>10}",
        "model", "points", "nodes", "build s", "points/s", "codebook s"
    );
    for model in MODELS {
        let path = data.join(model);
        if !path.exists() {
            println!("{model}: not found, skipped");
            continue;
        }
        let cloud = match import_paths(&[path], &ImportOptions::default()) {
            Ok(cloud) => cloud,
            Err(e) => {
                println!("{model}: {e}");
                continue;
            }
        };
        let params = BuildParams::default();
        let mut best_build = Duration::MAX;
        let mut best_books = Duration::MAX;
        let mut nodes = 0;
        for _ in 0..RUNS {
            let start = Instant::now();
            let tree = match build_tree(&cloud, &params, &|_| {}) {
                Ok(tree) => tree,
                Err(e) => {
                    println!("{model}: {e}");
                    break;
                }
            };
            best_build = best_build.min(start.elapsed());
            let start = Instant::now();
            let books = build_codebooks(&tree.nodes, params.codebook_sizes);
            best_books = best_books.min(start.elapsed());
            nodes = tree.len();
            std::hint::black_box(books);
        }
        let n = cloud.positions.len();
        println!(
            "{model:<32} {n:>9} {nodes:>9} {:>10.3} {:>12.0} {:>10.3}",
            best_build.as_secs_f64(),
            n as f64 / best_build.as_secs_f64(),
            best_books.as_secs_f64()
        );
    }
}
