//! Quantization parameters of a built tree (§4.2.2): the model offset and the local bounding
//! box that the 10-11-11-bit node means are quantized over.

use cas_protocol::QuantParams;

use super::SpTree;
use crate::import::PointCloud;

/// The cloud's offset and the bounding box of its points and of every node mean (a mean lies
/// inside its points' hull, but f32 rounding may put it one ulp outside; covering both keeps
/// every quantized coordinate in range). An empty input gives an empty box at the origin.
pub fn quant_params(cloud: &PointCloud, tree: &SpTree) -> QuantParams {
    quant_params_from(cloud.offset, points_bbox(&cloud.positions), tree)
}

/// [`quant_params`] from the points' box alone (a build that no longer holds its points).
pub fn quant_params_from(
    offset: [f64; 3],
    points_bbox: [[f32; 3]; 2],
    tree: &SpTree,
) -> QuantParams {
    quant_params_for(
        offset,
        points_bbox,
        tree.nodes.iter().map(|n| n.mu_p.to_array()),
    )
}

/// [`quant_params_from`] given the node means alone.
pub fn quant_params_for(
    offset: [f64; 3],
    points_bbox: [[f32; 3]; 2],
    means: impl IntoIterator<Item = [f32; 3]>,
) -> QuantParams {
    let [mut bbox_min, mut bbox_max] = points_bbox;
    for p in means {
        grow(&mut bbox_min, &mut bbox_max, p);
    }
    for k in 0..3 {
        if bbox_min[k] > bbox_max[k] {
            bbox_min[k] = 0.0;
            bbox_max[k] = 0.0;
        }
    }
    QuantParams {
        offset,
        bbox_min,
        bbox_max,
    }
}

/// The box of the finite coordinates of `points` (min > max where there are none).
pub fn points_bbox(points: &[[f32; 3]]) -> [[f32; 3]; 2] {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for &p in points {
        grow(&mut lo, &mut hi, p);
    }
    [lo, hi]
}

fn grow(lo: &mut [f32; 3], hi: &mut [f32; 3], p: [f32; 3]) {
    for k in 0..3 {
        if p[k].is_finite() {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
}
