//! Turns a decoded [`SpNode`] into the [`GpuNode`] record the shaders read: frames as vec4
//! columns with the σ in `w`, the precomputed normal-cone sin/cos that
//! `cas_protocol::view::NodeBounds` uses (so GPU culling repeats the CPU test exactly), and
//! the node id for per-node pseudo-random streams.

use cas_protocol::view::NodeBounds;
use cas_protocol::{NodeId, SpNode};
use cas_shaders::types::{GpuNode, NODE_HAS_COLOR, NODE_OCCUPIED};
use glam::Vec3;

fn axis(v: Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

/// The record of `node`, or `None` when one of its numbers is not finite (such a node has
/// no place on screen and would poison the shaders' arithmetic).
pub fn encode_node(id: NodeId, node: &SpNode) -> Option<GpuNode> {
    let bounds = NodeBounds::from_node(node);
    let finite = node.mu_p.is_finite()
        && node.sigma_p.is_finite()
        && node.sigma_n.is_finite()
        && node
            .frame_p
            .iter()
            .chain(&node.frame_n)
            .all(|v| v.is_finite())
        && node.color.is_none_or(|c| {
            c.mu_c.is_finite() && c.sigma_c.is_finite() && c.frame_c.iter().all(|v| v.is_finite())
        });
    if !finite {
        return None;
    }
    let mut flags = NODE_OCCUPIED;
    let (mu_c, frame_c) = match &node.color {
        Some(c) => {
            flags |= NODE_HAS_COLOR;
            (
                c.mu_c.to_array(),
                [
                    axis(c.frame_c[0], c.sigma_c.x),
                    axis(c.frame_c[1], c.sigma_c.y),
                    axis(c.frame_c[2], c.sigma_c.z),
                ],
            )
        }
        None => ([0.0; 3], [[0.0; 4]; 3]),
    };
    Some(GpuNode {
        mu_p: node.mu_p.to_array(),
        flags,
        frame_p: [
            axis(node.frame_p[0], node.sigma_p.x),
            axis(node.frame_p[1], node.sigma_p.y),
            axis(node.frame_p[2], node.sigma_p.z),
        ],
        frame_n: [
            axis(node.frame_n[0], node.sigma_n.x),
            axis(node.frame_n[1], node.sigma_n.y),
            axis(node.frame_n[2], 0.0),
        ],
        mu_c,
        id_lo: id.0 as u32,
        frame_c,
        cone_sin: bounds.cone_sin,
        cone_cos: bounds.cone_cos,
        id_hi: (id.0 >> 32) as u32,
        visibility: 1.0,
    })
}
