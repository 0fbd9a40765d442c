//! Point-generation throughput (run: `cargo bench -p cas-client --bench generation`).
//!
//! 1. CPU generation (the protocol's reference generator) on one core and on all cores,
//!    points per second.
//! 2. The thesis' memory-wall comparison on whatever adapter wgpu finds (lavapipe here):
//!    frames of the same synthetic cut drawn with GPU generation (compute pass + indirect
//!    draw; only node records ever cross the bus) against CPU generation + upload of every
//!    point every frame. Reports time per frame, points per second and bytes uploaded per
//!    frame for both.
//!
//! 3. Full frames (generation, 4× MSAA drawing, read-back) for compute expansion, vertex
//!    pulling (points generated in the vertex shader) and CPU generation + upload.
//!
//! The cut: a wavy sheet of `SIDE²` nodes seen from the front so most nodes get 3–12 points.

use std::time::Instant;

use cas_client::render::cpu_gen::generate_gpu_points;
use cas_client::render::headless::HeadlessGpu;
use cas_client::render::{Generation, NodeStore, RenderSettings};
use cas_protocol::generate::{SampleMode, generate_points};
use cas_protocol::msg::Camera;
use cas_protocol::{NodeId, SpNode};
use glam::{Quat, Vec2, Vec3};
use rayon::prelude::*;

const SIDE: u32 = 400;
const VIEWPORT: [u32; 2] = [1024, 1024];

fn sheet() -> Vec<(NodeId, SpNode)> {
    let mut out = Vec::new();
    for j in 0..SIDE {
        for i in 0..SIDE {
            let x = (i as f32 + 0.5) / SIDE as f32 * 2.0 - 1.0;
            let y = (j as f32 + 0.5) / SIDE as f32 * 2.0 - 1.0;
            let q = Quat::from_rotation_z((i * 7 + j * 13) as f32 * 0.1);
            let s = 1.0 / SIDE as f32;
            let frame = [q * Vec3::X, q * Vec3::Y, q * Vec3::Z];
            out.push((
                NodeId(u64::from(SIDE * SIDE + j * SIDE + i)),
                SpNode {
                    mu_p: Vec3::new(x, y, 0.05 * (4.0 * x).sin()),
                    frame_p: frame,
                    sigma_p: Vec3::new(0.55 * s, 0.35 * s, 0.02 * s),
                    frame_n: frame,
                    sigma_n: Vec2::new(0.2, 0.1),
                    color: None,
                },
            ));
        }
    }
    out
}

fn camera() -> Camera {
    Camera {
        eye: [0.0, 0.0, 2.6],
        target: [0.0; 3],
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 0.8,
        near: 0.01,
        far: 10.0,
    }
}

fn cpu_generation(nodes: &[(NodeId, SpNode)], count: u32) {
    let total = nodes.len() as f64 * f64::from(count);
    let mut out = Vec::with_capacity(count as usize);
    let t = Instant::now();
    for (_, n) in nodes {
        out.clear();
        generate_points(n, count, SampleMode::Quasi, &mut out);
        std::hint::black_box(&out);
    }
    let one = t.elapsed().as_secs_f64();
    let t = Instant::now();
    nodes.par_chunks(1024).for_each(|chunk| {
        let mut out = Vec::with_capacity(count as usize);
        for (_, n) in chunk {
            out.clear();
            generate_points(n, count, SampleMode::Quasi, &mut out);
            std::hint::black_box(&out);
        }
    });
    let all = t.elapsed().as_secs_f64();
    let threads = rayon::current_num_threads();
    println!(
        "cpu generation, {count} points/node: 1 core {:.1} M points/s; {threads} threads {:.1} M points/s ({:.1} M/s per thread)",
        total / one / 1e6,
        total / all / 1e6,
        total / all / 1e6 / threads as f64
    );
}

fn main() {
    let nodes = sheet();
    println!(
        "machine: {} rayon threads; cut: {} nodes",
        rayon::current_num_threads(),
        nodes.len()
    );
    for count in [4, 26, 54] {
        cpu_generation(&nodes, count);
    }
    let mut store = NodeStore::new();
    for (id, n) in &nodes {
        let _ = store.insert(*id, n);
    }
    let settings = RenderSettings::default();
    let t = Instant::now();
    let points = generate_gpu_points(&store, &camera(), VIEWPORT, &settings);
    println!(
        "cpu generation of the whole cut for the camera (counts + points + packing, all threads): {} points in {:.1} ms",
        points.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    let mut gpu = match HeadlessGpu::new() {
        Ok(g) => g,
        Err(e) => {
            println!("no GPU adapter ({e}); GPU comparison skipped");
            return;
        }
    };
    println!(
        "adapter: {}, MSAA {}x",
        gpu.context.describe(),
        gpu.renderer.msaa()
    );
    for (id, n) in &nodes {
        let _ = gpu.renderer.nodes().insert(*id, n);
    }
    // `cargo bench` passes --bench; under `cargo test --all-targets` (CI) one frame per path
    // shows the bench still runs without spending minutes of lavapipe time.
    let frames: u32 = if std::env::args().any(|a| a == "--bench") {
        8
    } else {
        1
    };
    // Generation alone (no drawing): the compute pass against CPU generation + upload.
    for generation in [Generation::Gpu, Generation::Cpu] {
        let s = RenderSettings {
            generation,
            ..settings
        };
        let device = gpu.context.device.clone();
        let queue = gpu.context.queue.clone();
        let frame = |renderer: &mut cas_client::render::Renderer| {
            let mut encoder = device.create_command_encoder(&Default::default());
            renderer.generate(&mut encoder, &camera(), VIEWPORT, &s);
            queue.submit([encoder.finish()]);
            renderer.after_submit();
            renderer
                .poll_stats(true)
                .expect("stats")
                .unwrap_or_default()
        };
        // Warm-up: node upload and point-buffer growth.
        for _ in 0..2 {
            frame(&mut gpu.renderer);
        }
        let (mut upload, mut points) = (0, 0);
        let t = Instant::now();
        for _ in 0..frames {
            let st = frame(&mut gpu.renderer);
            upload += st.uploaded_node_bytes + st.uploaded_point_bytes;
            points = st.generated_points.unwrap_or(0);
        }
        let dt = t.elapsed().as_secs_f64() / f64::from(frames);
        println!(
            "{generation:?} generation only: {:.1} ms/frame, {:.1} M points/s, {points} points, upload {} B/frame",
            dt * 1e3,
            points as f64 / dt / 1e6,
            upload / u64::from(frames)
        );
    }
    for generation in [Generation::Gpu, Generation::VertexPulling, Generation::Cpu] {
        let s = RenderSettings {
            generation,
            ..settings
        };
        // Warm-up: first upload of the node records, pipeline creation, buffer growth.
        let (_, first) = gpu.render_image(&camera(), VIEWPORT, &s).expect("render");
        let mut upload = 0;
        let mut drawn = 0;
        let t = Instant::now();
        for _ in 0..frames {
            let (_, st) = gpu.render_image(&camera(), VIEWPORT, &s).expect("render");
            upload += st.uploaded_node_bytes + st.uploaded_point_bytes;
            drawn = st.generated_points.unwrap_or(0);
        }
        let dt = t.elapsed().as_secs_f64() / f64::from(frames);
        println!(
            "{generation:?} generation at {}x{}: {:.1} ms/frame (incl. read-back), {:.1} M points/s, {} points, upload {} B/frame (first frame {} B of node records)",
            VIEWPORT[0],
            VIEWPORT[1],
            dt * 1e3,
            drawn as f64 / dt / 1e6,
            drawn,
            upload / u64::from(frames),
            first.uploaded_node_bytes
        );
    }
}
