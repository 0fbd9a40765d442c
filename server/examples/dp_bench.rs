//! Table 6.1 analogue for differential points: per model, DPs before and after simplification,
//! bytes without encoding (f32 fields) and with the §4.1 code, and preprocessing time.
//!
//! `cargo run --release -p cas-server --example dp_bench [-- [--epsilon E] [--delta-rel D]
//! [--patch-samples N] [MODEL ...]]` with MODEL among teapot, bunny, venus, armadillo
//! (default: all four). δ is given relative to the bounding-box diagonal.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use cas_protocol::dp::{DpEncoder, encode_block};
use cas_server::dp::{
    DpInput, DpParams, DpSet, FLOAT_DP_BYTES, build_dp_set, encode_dp_set, read_bpt,
};
use cas_server::import::{ImportOptions, PointCloud, import_paths};

const MODELS: [(&str, &str); 4] = [
    ("teapot", "patches/teapot.bpt"),
    ("bunny", "meshes/bunny.obj"),
    ("venus", "meshes/venus.off"),
    ("armadillo", "meshes/armadillo.obj"),
];

fn main() -> Result<()> {
    let mut params = DpParams::default();
    let mut delta_rel = 0.01f32;
    let mut names = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().context("missing value");
        match arg.as_str() {
            "--epsilon" => params.epsilon = value()?.parse()?,
            "--delta-rel" => delta_rel = value()?.parse()?,
            "--patch-samples" => params.patch_samples = value()?.parse()?,
            name if MODELS.iter().any(|(m, _)| *m == name) => names.push(name.to_string()),
            other => bail!("unknown argument {other:?}"),
        }
    }
    if names.is_empty() {
        names = MODELS.iter().map(|(m, _)| m.to_string()).collect();
    }
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    println!(
        "machine: {} cores, {}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        cpu_name()
    );
    println!(
        "parameters: ε = {}, δ = {} × bbox diagonal, {} samples per patch side, shrink {}",
        params.epsilon, delta_rel, params.patch_samples, params.shrink
    );
    println!();
    println!(
        "| model | input | DPs sampled | DPs simplified | MB float (all / simplified) | MB encoded (all / simplified) | B/DP enc. | tree MB enc. | time s (no simpl. / simpl.) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for name in names {
        let (_, rel) = MODELS.iter().find(|(m, _)| *m == name).context("model")?;
        let path = data.join(rel);
        if !path.exists() {
            println!("| {name} | missing: {} | | | | | | | |", path.display());
            continue;
        }
        run(&name, &path, &params, delta_rel)?;
    }
    Ok(())
}

enum Loaded {
    Mesh(PointCloud),
    Patches(cas_server::dp::PatchSet),
}

fn run(name: &str, path: &PathBuf, params: &DpParams, delta_rel: f32) -> Result<()> {
    let loaded = if path.extension().is_some_and(|e| e == "bpt") {
        Loaded::Patches(read_bpt(path)?)
    } else {
        let opts = ImportOptions {
            compute_normals: false,
            ..ImportOptions::default()
        };
        Loaded::Mesh(import_paths(std::slice::from_ref(path), &opts)?)
    };
    let input = match &loaded {
        Loaded::Mesh(cloud) => DpInput::Mesh(cloud),
        Loaded::Patches(set) => DpInput::Patches(set),
    };
    let described = match &loaded {
        Loaded::Mesh(cloud) => format!(
            "{} v, {} f",
            cloud.positions.len(),
            cloud.faces.as_ref().map_or(0, Vec::len)
        ),
        Loaded::Patches(set) => format!("{} patches", set.patches.len()),
    };
    // Without δ the builder takes 1 % of the diagonal; scale that to the requested fraction.
    let t0 = Instant::now();
    let mut full = build_dp_set(
        input,
        &DpParams {
            simplify: false,
            ..params.clone()
        },
    )?;
    let mut full_s = t0.elapsed().as_secs_f64();
    let delta = full.stats.delta / 0.01 * delta_rel;
    if delta_rel != 0.01 {
        let t0 = Instant::now();
        full = build_dp_set(
            input,
            &DpParams {
                simplify: false,
                delta: Some(delta),
                ..params.clone()
            },
        )?;
        full_s = t0.elapsed().as_secs_f64();
    }
    let params = DpParams {
        delta: Some(delta),
        ..params.clone()
    };
    let t0 = Instant::now();
    let simplified = build_dp_set(input, &params)?;
    let simplified_s = t0.elapsed().as_secs_f64();
    let mb = |bytes: usize| bytes as f64 / (1024.0 * 1024.0);
    let (full_enc, simp_enc) = (leaf_bytes(&full)?, leaf_bytes(&simplified)?);
    let tree_bytes = encode_dp_set(&simplified)?.len();
    let color = if simplified.tree.colors.is_some() {
        3
    } else {
        0
    };
    println!(
        "| {name} | {described} | {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} | {:.2} | {:.2} / {:.2} |",
        full.stats.simplified,
        simplified.stats.simplified,
        mb(full.stats.simplified * (FLOAT_DP_BYTES + color)),
        mb(simplified.stats.simplified * (FLOAT_DP_BYTES + color)),
        mb(full_enc),
        mb(simp_enc),
        simp_enc as f64 / simplified.stats.simplified as f64,
        mb(tree_bytes),
        full_s,
        simplified_s,
    );
    let s = &simplified.stats;
    eprintln!(
        "  {name}: δ = {:.4}, umbilics {}, rectangles enlarged (§3.1.2) {}, skipped vertices {}, degenerate faces {}, sampling {:.2} s, simplify {:.2} s, tree {:.2} s",
        s.delta,
        s.umbilics,
        s.enlarged,
        s.skipped_vertices,
        s.degenerate_faces,
        s.sampling_s,
        s.simplify_s,
        s.tree_s
    );
    Ok(())
}

/// Encoded bytes of the leaf DPs alone (the simplified set, without the coarse tree nodes).
fn leaf_bytes(set: &DpSet) -> Result<usize> {
    let encoder = DpEncoder::new(&set.quant, &set.codec)?;
    let (leaves, colors): (Vec<_>, Vec<_>) = (0..set.tree.nodes.len())
        .filter(|&i| set.tree.is_leaf(i))
        .map(|i| (set.tree.nodes[i], set.tree.colors.as_ref().map(|c| c[i])))
        .unzip();
    let colors: Option<Vec<[u8; 3]>> = colors.into_iter().collect();
    Ok(encode_block(&encoder, &leaves, colors.as_deref())?.len())
}

fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}
