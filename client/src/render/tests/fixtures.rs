//! Synthetic nodes and cameras for renderer tests: a grid of small, randomly oriented
//! anisotropic nodes on a wavy sheet, with colour, seen from the front.

use cas_protocol::msg::Camera;
use cas_protocol::prng::Pcg32;
use cas_protocol::{NodeId, SpColor, SpNode};
use glam::{Quat, Vec2, Vec3};

use crate::render::headless::HeadlessGpu;

pub fn frame_from(q: Quat) -> [Vec3; 3] {
    [q * Vec3::X, q * Vec3::Y, q * Vec3::Z]
}

/// `n × n` nodes over [-1, 1]², σ about 1/n.
pub fn sheet(n: u32, seed: u64) -> Vec<(NodeId, SpNode)> {
    let mut rng = Pcg32::new(seed, 3);
    let mut u = move || rng.next_unit_f32();
    let mut out = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let x = (i as f32 + 0.5) / n as f32 * 2.0 - 1.0;
            let y = (j as f32 + 0.5) / n as f32 * 2.0 - 1.0;
            let z = 0.1 * (3.0 * x).sin() * (2.0 * y).cos();
            let q = Quat::from_euler(
                glam::EulerRot::XYZ,
                0.3 * (u() - 0.5),
                0.3 * (u() - 0.5),
                std::f32::consts::TAU * u(),
            );
            let s = 1.0 / n as f32;
            let mut sigma = [s * (0.3 + 0.3 * u()), s * (0.2 + 0.1 * u()), s * 0.02];
            sigma.sort_by(|a, b| b.total_cmp(a));
            let cq = Quat::from_euler(glam::EulerRot::XYZ, u(), u(), u());
            out.push((
                NodeId(1000 + u64::from(j * n + i)),
                SpNode {
                    mu_p: Vec3::new(x, y, z),
                    frame_p: frame_from(q),
                    sigma_p: Vec3::from(sigma),
                    frame_n: frame_from(q),
                    sigma_n: Vec2::new(0.2 + 0.3 * u(), 0.1 * u()),
                    color: Some(SpColor {
                        mu_c: Vec3::new(u(), u(), u()),
                        frame_c: frame_from(cq),
                        sigma_c: Vec3::new(0.05, 0.02, 0.01),
                    }),
                },
            ));
        }
    }
    out
}

pub fn front_camera() -> Camera {
    Camera {
        eye: [0.0, -0.4, 3.0],
        target: [0.0, 0.0, 0.0],
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 0.8,
        near: 0.05,
        far: 20.0,
    }
}

/// A headless GPU, or `None` (with a note) on a machine without any adapter.
pub fn gpu() -> Option<HeadlessGpu> {
    match HeadlessGpu::new() {
        Ok(g) => Some(g),
        Err(e) => {
            println!("no GPU adapter, skipping: {e}");
            None
        }
    }
}

/// `n × n` round, flat, overlapping nodes tiling the plane z = 0 over [-1, 1]² (σ¹ = σ² =
/// 0.6 × spacing, as a surface's leaves overlap), normals +z, no colour: a surface that is
/// closed wherever the points cover their nodes.
pub fn flat_tiles(n: u32) -> Vec<(NodeId, SpNode)> {
    let spacing = 2.0 / n as f32;
    let mut out = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let q = Quat::from_rotation_z(0.7 * (i * 7 + j * 3) as f32);
            out.push((
                NodeId(5000 + u64::from(j * n + i)),
                SpNode {
                    mu_p: Vec3::new(
                        (i as f32 + 0.5) * spacing - 1.0,
                        (j as f32 + 0.5) * spacing - 1.0,
                        0.0,
                    ),
                    frame_p: frame_from(q),
                    sigma_p: Vec3::new(0.6 * spacing, 0.6 * spacing, 0.01 * spacing),
                    frame_n: frame_from(q),
                    sigma_n: Vec2::new(0.05, 0.05),
                    color: None,
                },
            ));
        }
    }
    out
}
