//! Table 6.2 analogue on the teapot: differential points against the §6.1 context-blind
//! splats (square, rectangle, elliptical) (1) at the same primitive count, (2) at equal image
//! quality and (3) at equal frame time.
//!
//! Quality is the PSNR of the 800×600 image (the thesis' window) against the dense mesh —
//! every patch tessellated 64×64 from the exact Bezier evaluation — rendered with the same
//! camera, lights and per-pixel shading (`dp_support::raster`). The DP model is the default
//! build (70×70 samples per patch, ε = 0.01, simplified). The splats come from the same DPs
//! with the context replaced by the bounding ball, as in the thesis; for (2) and (3) their
//! count is varied by the per-patch sampling density of unsimplified builds with ε → 0 (each
//! rectangle then sized by the undersampling fix to its grid neighbourhood), and the count
//! where a primitive reaches the DP's PSNR (or frame time) is interpolated in log(count)
//! between the two bracketing builds ("≤ N" when the smallest build already reaches it).
//! Frame time: the fastest of 5 frames on the default wgpu
//! adapter (lavapipe here), 4× MSAA, render + wait, read-back excluded; software: the
//! fastest of 2.
//!
//! `cargo run --release -p cas-tests --example dp_table62`

#[path = "../tests/dp_support/mod.rs"]
mod dp_support;

use anyhow::{Context, Result};
use cas_client::render::dp::{DpHeadless, DpPrimitive, DpRenderSettings, DpSoftwareRenderer};
use cas_client::render::orbit::{OrbitCamera, UpAxis};
use cas_protocol::dp::{DpEncoder, DpNode, encode_block};
use cas_protocol::msg::Camera;
use cas_server::dp::{DpInput, DpParams, FLOAT_DP_BYTES, PatchSet, build_dp_set};
use dp_support::measure::psnr;
use dp_support::raster;

const SIZE: [u32; 2] = [800, 600];
/// Position, normal and bounding-ball radius as f32.
const SPLAT_BYTES: usize = 28;
const PRIMITIVES: [DpPrimitive; 4] = [
    DpPrimitive::Differential,
    DpPrimitive::Square,
    DpPrimitive::Rectangle,
    DpPrimitive::Ellipse,
];
const SWEEP: [u32; 10] = [10, 14, 20, 28, 40, 56, 70, 100, 140, 200];
const SWEEP_EPSILON: f32 = 1e-6;
/// (ε, δ as % of the bounding-box diagonal) of the simplified DP builds, coarse to fine.
const DP_SWEEP: [(f32, f32); 5] = [
    (0.1, 4.0),
    (0.05, 3.0),
    (0.03, 2.0),
    (0.01, 1.0),
    (0.003, 0.5),
];

#[derive(Clone, Copy, Debug)]
struct Measured {
    count: usize,
    psnr: f64,
    gpu_ms: f64,
    soft_ms: f64,
}

struct Bench {
    gpu: DpHeadless,
    soft: DpSoftwareRenderer,
    camera: Camera,
    reference: cas_client::render::RenderedImage,
}

impl Bench {
    /// Renders `dps` as `primitive`; the image is kept as `target/render-tests/NAME.png`.
    fn measure(&mut self, dps: &[DpNode], primitive: DpPrimitive, name: &str) -> Result<Measured> {
        let settings = DpRenderSettings {
            primitive,
            ..DpRenderSettings::default()
        };
        self.gpu.renderer.set_dps(dps, None)?;
        let (image, _) = self.gpu.render_image(&self.camera, SIZE, &settings)?;
        dp_support::keep(&image, &format!("table62-{name}-{}.png", primitive.label()));
        // The fastest of 5: other jobs on the shared cores only ever add time.
        let mut gpu_ms = f64::INFINITY;
        for _ in 0..5 {
            gpu_ms = gpu_ms.min(self.gpu.render(&self.camera, SIZE, &settings)?.frame_ms);
        }
        self.soft.set_dps(dps, None)?;
        let soft_ms = (0..2)
            .map(|_| self.soft.render(&self.camera, SIZE, &settings).1.frame_ms)
            .fold(f64::INFINITY, f64::min);
        Ok(Measured {
            count: dps.len(),
            psnr: psnr(&image, &self.reference),
            gpu_ms,
            soft_ms,
        })
    }
}

fn leaves(patches: &PatchSet, params: &DpParams) -> Result<(Vec<DpNode>, usize)> {
    let set = build_dp_set(DpInput::Patches(patches), params)?;
    let tree = &set.tree;
    let dps: Vec<DpNode> = tree.leaves().copied().collect();
    let encoder = DpEncoder::new(&set.quant, &set.codec)?;
    let encoded = encode_block(&encoder, &dps, None)?.len();
    Ok((dps, encoded))
}

/// The count where `value(m)` first reaches `target` along the sweep, interpolated in
/// log(count); with the other figure interpolated at that count. A negative count −N means
/// "≤ N": the first build already reaches the target.
fn crossing(
    sweep: &[Measured],
    target: f64,
    value: impl Fn(&Measured) -> f64,
    other: impl Fn(&Measured) -> f64,
) -> Option<(f64, f64)> {
    if let Some(first) = sweep.first()
        && value(first) >= target
    {
        return Some((-(first.count as f64), other(first)));
    }
    sweep.windows(2).find_map(|w| {
        let (a, b) = (&w[0], &w[1]);
        if !(value(a) < target && value(b) >= target) {
            return None;
        }
        let t = (target - value(a)) / (value(b) - value(a));
        let log_count = (a.count as f64).ln() + t * ((b.count as f64).ln() - (a.count as f64).ln());
        Some((log_count.exp(), other(a) + t * (other(b) - other(a))))
    })
}

fn count_label(count: f64) -> String {
    if count < 0.0 {
        format!("≤ {:.0}", -count)
    } else {
        format!("{count:.0}")
    }
}

fn mb(bytes: f64) -> f64 {
    bytes / 1e6
}

fn main() -> Result<()> {
    let patches = dp_support::load_teapot_patches().context("../shared/data is missing")?;
    let surface = raster::tessellate_patches(&patches, 64);
    let (lo, hi) = surface.positions.iter().fold(
        (glam::Vec3::INFINITY, glam::Vec3::NEG_INFINITY),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let camera = OrbitCamera::fit(lo, hi, UpAxis::Z).camera();
    let shading = DpRenderSettings::default().shading;
    let reference = raster::rasterize(&surface, &camera, SIZE, &shading);
    dp_support::keep(&reference, "table62-reference.png");
    let gpu = DpHeadless::new(None)?;
    println!(
        "teapot, {}×{}, reference: {} triangles; adapter {} (MSAA {}); {} CPU threads",
        SIZE[0],
        SIZE[1],
        surface.triangles.len(),
        gpu.context.describe(),
        gpu.renderer.msaa(),
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let mut bench = Bench {
        gpu,
        soft: DpSoftwareRenderer::new(4),
        camera,
        reference,
    };
    let (dps, dp_encoded) = leaves(&patches, &DpParams::default())?;
    println!(
        "\nTest 1: the default DP set ({} DPs) drawn as each primitive",
        dps.len()
    );
    println!("| primitive | count | MB (float) | PSNR dB | lavapipe ms | software ms |");
    println!("|---|---|---|---|---|---|");
    let mut test1 = Vec::new();
    for primitive in PRIMITIVES {
        let m = bench.measure(&dps, primitive, "default")?;
        let bytes = if primitive == DpPrimitive::Differential {
            format!(
                "{:.2} ({:.2} encoded)",
                mb((m.count * FLOAT_DP_BYTES) as f64),
                mb(dp_encoded as f64)
            )
        } else {
            format!("{:.2}", mb((m.count * SPLAT_BYTES) as f64))
        };
        println!(
            "| {} | {} | {bytes} | {:.2} | {:.0} | {:.0} |",
            primitive.label(),
            m.count,
            m.psnr,
            m.gpu_ms,
            m.soft_ms
        );
        test1.push(m);
    }
    println!("\nSweep: unsimplified builds, n×n samples per patch, ε = {SWEEP_EPSILON}");
    println!("| n | count | primitive | PSNR dB | lavapipe ms | software ms |");
    println!("|---|---|---|---|---|---|");
    let mut sweeps: Vec<Vec<Measured>> = vec![Vec::new(); PRIMITIVES.len()];
    // `dp_table62 N,N,…` restricts the sweep (for looking at images).
    let sweep: Vec<u32> = match std::env::args().nth(1) {
        Some(list) => list
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .context("sweep list: comma-separated samples per patch side")?,
        None => SWEEP.to_vec(),
    };
    for n in sweep {
        // ε so small that the curvature bound never limits a rectangle: the undersampling
        // fix (§3.1.2) then sizes each to cover its grid neighbourhood, so denser sampling
        // gives smaller DPs and smaller bounding balls.
        let params = DpParams {
            patch_samples: n,
            epsilon: SWEEP_EPSILON,
            simplify: false,
            ..DpParams::default()
        };
        let (set, _) = leaves(&patches, &params)?;
        for (k, primitive) in PRIMITIVES.iter().enumerate() {
            let m = bench.measure(&set, *primitive, &format!("n{n}"))?;
            println!(
                "| {n} | {} | {} | {:.2} | {:.0} | {:.0} |",
                m.count,
                primitive.label(),
                m.psnr,
                m.gpu_ms,
                m.soft_ms
            );
            sweeps[k].push(m);
        }
    }
    let dp = test1[0];
    println!(
        "\nTest 2: count each primitive needs for the DP's PSNR ({:.2} dB) and test 3: count at the DP's lavapipe frame time ({:.0} ms)",
        dp.psnr, dp.gpu_ms
    );
    println!("| primitive | test 2 count | MB (float) | lavapipe ms | test 3 count | PSNR dB |");
    println!("|---|---|---|---|---|---|");
    for (k, primitive) in PRIMITIVES.iter().enumerate().skip(1) {
        let sweep = &sweeps[k];
        let quality = crossing(sweep, dp.psnr, |m| m.psnr, |m| m.gpu_ms);
        let speed = crossing(sweep, dp.gpu_ms, |m| m.gpu_ms, |m| m.psnr);
        let best = sweep
            .iter()
            .map(|m| m.psnr)
            .fold(f64::NEG_INFINITY, f64::max);
        let test2 = match quality {
            Some((count, ms)) => format!(
                "{} | {:.2} | {ms:.0}",
                count_label(count),
                mb(count.abs() * SPLAT_BYTES as f64)
            ),
            None => format!("not reached (best {best:.2} dB) | – | –"),
        };
        let test3 = match speed {
            Some((count, psnr)) => format!("{} | {psnr:.2}", count_label(count)),
            None => "beyond the sweep | –".to_string(),
        };
        println!("| {} | {test2} | {test3} |", primitive.label());
    }
    // The other way round: how few DPs give the best quality each splat reached.
    let diagonal = (hi - lo).length();
    println!("\nDP sweep: simplified builds, 40×40 samples per patch");
    println!("| ε | δ (% of diagonal) | DPs | PSNR dB | lavapipe ms | software ms |");
    println!("|---|---|---|---|---|---|");
    let mut dp_sweep = Vec::new();
    for (epsilon, delta_percent) in DP_SWEEP {
        let params = DpParams {
            patch_samples: 40,
            epsilon,
            delta: Some(diagonal * delta_percent / 100.0),
            ..DpParams::default()
        };
        let (set, _) = leaves(&patches, &params)?;
        let m = bench.measure(&set, DpPrimitive::Differential, &format!("eps{epsilon}"))?;
        println!(
            "| {epsilon} | {delta_percent} | {} | {:.2} | {:.0} | {:.0} |",
            m.count, m.psnr, m.gpu_ms, m.soft_ms
        );
        dp_sweep.push(m);
    }
    // By count, so the crossing is the fewest DPs reaching a quality.
    dp_sweep.sort_by_key(|m| m.count);
    println!("\n| primitive | best PSNR dB (count) | DPs for that PSNR |");
    println!("|---|---|---|");
    for (k, primitive) in PRIMITIVES.iter().enumerate().skip(1) {
        let Some(best) = sweeps[k].iter().max_by(|a, b| a.psnr.total_cmp(&b.psnr)) else {
            continue;
        };
        let dps = crossing(&dp_sweep, best.psnr, |m| m.psnr, |m| m.gpu_ms)
            .map_or("above the sweep".to_string(), |(count, _)| {
                count_label(count)
            });
        println!(
            "| {} | {:.2} ({}) | {dps} |",
            primitive.label(),
            best.psnr,
            best.count
        );
    }
    Ok(())
}
