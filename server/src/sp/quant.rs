//! Quantization parameters of a built tree (§4.2.2): the model offset and the local bounding
//! box that the 10-11-11-bit node means are quantized over.

use cas_protocol::QuantParams;

use super::SpTree;
use crate::import::PointCloud;

/// The cloud's offset and the bounding box of its points and of every node mean (a mean lies
/// inside its points' hull, but f32 rounding may put it one ulp outside; covering both keeps
/// every quantized coordinate in range). An empty input gives an empty box at the origin.
pub fn quant_params(cloud: &PointCloud, tree: &SpTree) -> QuantParams {
    let mut bbox_min = [f32::INFINITY; 3];
    let mut bbox_max = [f32::NEG_INFINITY; 3];
    let means = tree.nodes.iter().map(|n| n.mu_p.to_array());
    for p in cloud.positions.iter().copied().chain(means) {
        for k in 0..3 {
            if p[k].is_finite() {
                bbox_min[k] = bbox_min[k].min(p[k]);
                bbox_max[k] = bbox_max[k].max(p[k]);
            }
        }
    }
    for k in 0..3 {
        if bbox_min[k] > bbox_max[k] {
            bbox_min[k] = 0.0;
            bbox_max[k] = 0.0;
        }
    }
    QuantParams {
        offset: cloud.offset,
        bbox_min,
        bbox_max,
    }
}
