//! CPU point generation throughput on one core (the reference the GPU path is compared with).
//!
//! Input: 1 000 synthetic nodes with varied frames and σ, with colour; each bench generates a
//! fixed number of points per node into a reused buffer. Criterion reports points/s
//! ("elements"). The Pseudo mode (uniforms → log/sqrt/sin/cos per point) is the baseline the
//! quasi table path is measured against in the same run. Also measured: SP decode throughput.
//!
//! Run: `cargo bench -p cas-protocol --bench generate`

use std::hint::black_box;

use cas_protocol::codebook::Codebooks;
use cas_protocol::generate::{SampleMode, generate_points};
use cas_protocol::quant::{ModelCodec, ModelKind, QuantParams};
use cas_protocol::sp::{SpColor, SpDecoder, SpEncoder, SpNode};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::{Quat, Vec2, Vec3};

const NODES: usize = 1000;

fn nodes() -> Vec<SpNode> {
    (0..NODES)
        .map(|i| {
            let t = i as f32;
            let rotation = Quat::from_euler(glam::EulerRot::ZYX, t * 0.37, t * 0.11, t * 0.73);
            let frame = [rotation * Vec3::X, rotation * Vec3::Y, rotation * Vec3::Z];
            let frame_n = [rotation * Vec3::Y, rotation * Vec3::Z, rotation * Vec3::X];
            SpNode {
                mu_p: Vec3::new(t.sin(), t.cos(), t * 1e-3),
                frame_p: frame,
                sigma_p: Vec3::new(0.01, 0.005, 0.001) * (1.0 + (t * 0.1).sin().abs()),
                frame_n,
                sigma_n: Vec2::new(0.2, 0.05) * (1.0 + (t * 0.3).cos().abs()),
                color: Some(SpColor {
                    mu_c: Vec3::splat(0.5),
                    frame_c: frame,
                    sigma_c: Vec3::new(0.05, 0.02, 0.01),
                }),
            }
        })
        .collect()
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".to_owned());
    format!("{cpu}, {} {}", std::env::consts::OS, std::env::consts::ARCH)
}

fn bench_generate(c: &mut Criterion) {
    let nodes = nodes();
    println!(
        "input: {NODES} nodes with colour, points into a reused Vec; machine: {}",
        machine()
    );
    let mut group = c.benchmark_group("generate");
    let mut out = Vec::with_capacity(NODES * 54);
    for (label, per_node, mode) in [
        ("quasi_4", 4u32, SampleMode::Quasi),
        ("quasi_26", 26, SampleMode::Quasi),
        ("quasi_54", 54, SampleMode::Quasi),
        ("pseudo_26", 26, SampleMode::Pseudo { seed: 1 }),
    ] {
        group.throughput(Throughput::Elements(NODES as u64 * u64::from(per_node)));
        group.bench_function(label, |b| {
            b.iter(|| {
                out.clear();
                for node in &nodes {
                    generate_points(node, per_node, mode, &mut out);
                }
                black_box(out.len())
            })
        });
    }
    group.finish();
}

fn bench_decode(c: &mut Criterion) {
    let nodes = nodes();
    let model = ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant: QuantParams {
            offset: [0.0; 3],
            bbox_min: [-1.0; 3],
            bbox_max: [1.0, 1.0, 2.0],
        },
        codebooks: Codebooks {
            sigma_p: (0..512)
                .map(|i| [0.02 / (1.0 + i as f32), 0.01 / (1.0 + i as f32), 1e-3])
                .collect(),
            sigma_n: (0..512)
                .map(|i| [0.4 / (1.0 + i as f32), 0.1 / (1.0 + i as f32)])
                .collect(),
            sigma_c: (0..64)
                .map(|i| [0.1 / (1.0 + i as f32), 0.05, 0.01])
                .collect(),
        },
        has_color: true,
    };
    let encoder = SpEncoder::new(&model);
    let mut records = Vec::new();
    for node in &nodes {
        encoder.encode_nearest(node, &mut records);
    }
    let decoder = SpDecoder::new(&model);
    let mut group = c.benchmark_group("sp_codec");
    group.throughput(Throughput::Elements(NODES as u64));
    group.bench_function("decode_17B", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for record in records.chunks_exact(decoder.record_len()) {
                if let Ok(n) = decoder.decode(black_box(record)) {
                    sum += n.mu_p.x;
                }
            }
            sum
        })
    });
    group.bench_function("encode_17B", |b| {
        b.iter(|| {
            records.clear();
            for node in &nodes {
                encoder.encode_nearest(black_box(node), &mut records);
            }
            records.len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench_generate, bench_decode);
criterion_main!(benches);
