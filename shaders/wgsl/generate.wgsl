// Compute expansion (§3.2.2–3.2.4 on the GPU): one invocation per node slot culls the node,
// looks up its Table 3.1 count (grown past 4 px, cull.wgsl's magnified_draw), reserves that many entries of the point buffer with one
// atomic add and writes the generated points there. The atomic counter is the instance count
// of the indirect draw that follows; `cs_finalize` clamps it to the buffer's capacity.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> tables: Tables;
@group(0) @binding(2) var<storage, read> nodes: array<GpuNode>;
@group(0) @binding(3) var<storage, read_write> draws: array<NodeDraw>;
@group(0) @binding(4) var<storage, read_write> points: array<GpuPoint>;
@group(0) @binding(5) var<storage, read_write> state: DrawState;
// cas_protocol's quasi_unit_samples, two vec4 per point index (see sample.wgsl).
@group(0) @binding(6) var<storage, read> quasi: array<vec4<f32>>;

// The indirect draw arguments followed by this frame's counters.
struct DrawState {
    vertex_count: u32,
    instance_count: u32,
    first_vertex: u32,
    first_instance: u32,
    // Points asked for by all visible nodes (may exceed the capacity).
    requested: atomic<u32>,
    visible_nodes: atomic<u32>,
    pad0: u32,
    pad1: u32,
}

const WORKGROUP: u32 = 64u;

@compute @workgroup_size(64)
fn cs_generate(@builtin(workgroup_id) group: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>,
               @builtin(local_invocation_index) local: u32) {
    let slot = (group.y * groups.x + group.x) * WORKGROUP + local;
    if slot >= frame.params.x {
        return;
    }
    let node = nodes[slot];
    let draw = node_draw(node);
    let count = draw.count;
    if count == 0u {
        draws[slot] = NodeDraw(0u, 0u);
        return;
    }
    atomicAdd(&state.visible_nodes, 1u);
    let offset = atomicAdd(&state.requested, count);
    if (frame.params.w & FLAG_WRITE_POINTS) == 0u {
        draws[slot] = NodeDraw(offset, count);
        return;
    }
    let capacity = frame.params.y;
    // Write whatever fits so [0, min(requested, capacity)) is always fully written.
    let fits = select(0u, min(count, capacity - offset), offset < capacity);
    draws[slot] = NodeDraw(offset, fits);
    for (var i = 0u; i < fits; i++) {
        points[offset + i] = generate_point(node, slot, i, draw.size_scale);
    }
}

@compute @workgroup_size(1)
fn cs_finalize() {
    state.vertex_count = 4u;
    state.instance_count = min(atomicLoad(&state.requested), frame.params.y);
    state.first_vertex = 0u;
    state.first_instance = 0u;
}
