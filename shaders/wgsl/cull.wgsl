// Per-node culling and point count, mirroring `cas_protocol::view::ViewGeometry` operation for
// operation (same f32 formulas, same order) so a node the CPU would cull is culled here too and
// both sides ask Table 3.1 for the same count.

struct Tables {
    // points_for_extents for integer extents (a1, a2, a3) in 1..=4 at (a1-1)*16 + (a2-1)*4 + (a3-1).
    counts: array<vec4<u32>, 16>,
}

fn sphere_in_frustum(center: vec3<f32>, radius: f32) -> bool {
    for (var i = 0u; i < 6u; i++) {
        let p = frame.planes[i];
        if !(dot(p.xyz, center) + p.w >= -radius) {
            return false;
        }
    }
    return true;
}

fn cone_faces_away(node: GpuNode) -> bool {
    let to_eye = frame.eye_focal.xyz - node.mu_p;
    let dist = length(to_eye);
    let radius = node.frame_p[0].w * GAMMA;
    if !(dist > radius) {
        return false;
    }
    let sin_beta = radius / dist;
    let cos_beta = sqrt(max(1.0 - sin_beta * sin_beta, 0.0));
    let cos_sum = node.cone_cos * cos_beta - node.cone_sin * sin_beta;
    if !(cos_sum > 0.0) {
        return false;
    }
    let sin_sum = node.cone_sin * cos_beta + node.cone_cos * sin_beta;
    return dot(node.frame_n[2].xyz, to_eye) < -sin_sum * dist;
}

fn node_visible(node: GpuNode) -> bool {
    if (node.flags & NODE_OCCUPIED) == 0u {
        return false;
    }
    if !sphere_in_frustum(node.mu_p, node.frame_p[0].w * GAMMA) {
        return false;
    }
    if (frame.params.w & FLAG_BACKFACE_CULL) != 0u && cone_faces_away(node) {
        return false;
    }
    return true;
}

// alpha^i = gamma sigma_p^i F / z, with z clamped to the near plane.
fn extents_px(node: GpuNode) -> vec3<f32> {
    let z = dot(frame.forward_near.xyz, node.mu_p - frame.eye_focal.xyz);
    let px_per_unit = frame.eye_focal.w / max(z, frame.forward_near.w);
    let gamma_sigma = vec3<f32>(node.frame_p[0].w, node.frame_p[1].w, node.frame_p[2].w) * GAMMA;
    return gamma_sigma * px_per_unit;
}

fn extent_class(alpha_px: f32) -> u32 {
    return u32(clamp(ceil(alpha_px), 1.0, 4.0)) - 1u;
}

fn count_for_extents(alpha_px: vec3<f32>) -> u32 {
    let i = extent_class(alpha_px.x) * 16u + extent_class(alpha_px.y) * 4u + extent_class(alpha_px.z);
    return tables.counts[i / 4u][i % 4u];
}

// Most points of a magnified node: MAX_MAGNIFIED_POINTS of cas_protocol::point_count.
const MAX_MAGNIFIED_POINTS: f32 = 256.0;
// MAGNIFIED_DENSITY of cas_protocol::point_count: past 4 px, this many times the table's
// density (the table's own leaves pepper holes once every node is magnified).
const MAGNIFIED_DENSITY: f32 = 3.0;

// How a node is drawn, the mirror of cas_protocol::point_count::point_draw operation for
// operation: (count, point-size scale). Past Table 3.1's 4 px the count grows with the
// projected area, table(clamped) * max(1, a1 / 4) * max(1, a2 / 4) * MAGNIFIED_DENSITY
// (a1 >= a2 the two largest extents), up to MAX_MAGNIFIED_POINTS; only past that do the points grow, by the square root
// of the shortfall, capped at POINT_SCALE_MAX and never wider than the node across (2 a2).
// FLAG_TABLE_POINTS keeps the table's count at the base size, as the thesis drew them.
struct PointDraw {
    count: u32,
    size_scale: f32,
}

fn magnified_draw(alpha_px: vec3<f32>) -> PointDraw {
    let table = count_for_extents(alpha_px);
    if (frame.params.w & FLAG_TABLE_POINTS) != 0u {
        return PointDraw(table, 1.0);
    }
    // NaN extents count as 0 for the growth, as on the CPU.
    let a = select(alpha_px, vec3<f32>(0.0), alpha_px != alpha_px);
    let largest = max(max(a.x, a.y), a.z);
    let middle = max(min(a.x, a.y), min(max(a.x, a.y), a.z));
    let density = select(1.0, MAGNIFIED_DENSITY, largest > 4.0);
    let wanted = f32(table) * max(largest / 4.0, 1.0) * max(middle / 4.0, 1.0) * density;
    let count = min(ceil(wanted), MAX_MAGNIFIED_POINTS);
    let shortfall = sqrt(wanted / count);
    let node_width = max(2.0 * middle / 1.8, 1.0); // POINT_DIAMETER_PX of cas_protocol::point_count
    return PointDraw(u32(count), clamp(min(shortfall, node_width), 1.0, POINT_SCALE_MAX));
}

// Culled nodes draw nothing.
fn node_draw(node: GpuNode) -> PointDraw {
    if !node_visible(node) {
        return PointDraw(0u, 1.0);
    }
    return magnified_draw(extents_px(node));
}
