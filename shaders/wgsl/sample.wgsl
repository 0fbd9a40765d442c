// PLACEHOLDER: replaced by the exact mirror of cas_protocol::generate.
fn generate_point(node: GpuNode, slot: u32, index: u32) -> GpuPoint {
    return GpuPoint(node.mu_p, pack4x8unorm(vec4<f32>(node_albedo(node), 1.0)), node.frame_n[2].xyz, slot);
}
