// Point i of a node (§3.2.2), the mirror of cas_protocol::generate::NodeSampler::point: same
// f32 operations in the same order, the cos θ and sin θ/θ polynomials of its exp_map module
// included. Quasi mode reads the unit Gaussian samples the protocol computes once (in f64)
// and the renderer uploads, so both sides start from identical numbers. Pseudo mode has no
// CPU twin bit for bit: it hashes (frame seed, node id, index) into uniforms and applies the
// same transforms with WGSL's f32 log/cos; it exists to show the temporal aliasing of
// per-frame random points.

const NO_COLOR_GREY: f32 = 0.7;
const RADIAL_STD_CORRECTION: f32 = 1.224744871391589;
const PI: f32 = 3.14159265358979;

fn horner_cos(t: f32) -> f32 {
    var acc = 0.0;
    acc = acc * t + 4.7794773e-14;
    acc = acc * t + -1.1470746e-11;
    acc = acc * t + 2.0876757e-9;
    acc = acc * t + -2.755732e-7;
    acc = acc * t + 2.4801587e-5;
    acc = acc * t + -0.0013888889;
    acc = acc * t + 0.041666668;
    acc = acc * t + -0.5;
    acc = acc * t + 1.0;
    return acc;
}

fn horner_sinc(t: f32) -> f32 {
    var acc = 0.0;
    acc = acc * t + 2.8114573e-15;
    acc = acc * t + -7.647164e-13;
    acc = acc * t + 1.6059044e-10;
    acc = acc * t + -2.5052108e-8;
    acc = acc * t + 2.755732e-6;
    acc = acc * t + -0.0001984127;
    acc = acc * t + 0.008333334;
    acc = acc * t + -0.16666667;
    acc = acc * t + 1.0;
    return acc;
}

// (cos θ, sin θ / θ) for θ >= 0 (θ is a length here).
fn cos_sinc(theta: f32) -> vec2<f32> {
    if theta <= PI {
        let t = theta * theta;
        return vec2<f32>(horner_cos(t), horner_sinc(t));
    }
    var reduced = theta - TAU * floor(theta / TAU);
    var sign = 1.0;
    if reduced > PI {
        reduced = TAU - reduced;
        sign = -1.0;
    }
    let t = reduced * reduced;
    return vec2<f32>(horner_cos(t), sign * reduced * horner_sinc(t) / theta);
}

struct UnitSample {
    position: vec3<f32>,
    normal: vec2<f32>,
    color: vec3<f32>,
}

fn quasi_sample(index: u32) -> UnitSample {
    // Table 3.1 asks for at most 54 points; past the table the pattern repeats.
    let n = arrayLength(&quasi) / 2u;
    let i = (index % max(n, 1u)) * 2u;
    let a = quasi[i];
    let b = quasi[i + 1u];
    return UnitSample(a.xyz, vec2<f32>(a.w, b.x), b.yzw);
}

// PCG-style 32-bit hash (O'Neill's "pcg_hash").
fn hash_u32(x: u32) -> u32 {
    let state = x * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn unit_f32(x: u32) -> f32 {
    return f32(x >> 8u) * (1.0 / 16777216.0);
}

fn radial_3d(u0: f32, u1: f32, u2: f32) -> vec3<f32> {
    let tau = RADIAL_STD_CORRECTION * sqrt(-2.0 * log(max(1.0 - u0, 1e-30)));
    let z = 2.0 * u2 - 1.0;
    let rho = sqrt(max(1.0 - z * z, 0.0));
    let a = TAU * u1;
    return vec3<f32>(tau * rho * cos(a), tau * rho * sin(a), tau * z);
}

fn pseudo_sample(node: GpuNode, index: u32) -> UnitSample {
    var h = hash_u32(frame.seed.x ^ hash_u32(frame.seed.y ^ hash_u32(node.id_lo ^ hash_u32(node.id_hi))));
    h = hash_u32(h ^ index);
    var u: array<f32, 8>;
    for (var k = 0u; k < 8u; k++) {
        h = hash_u32(h);
        u[k] = unit_f32(h);
    }
    let tau_n = sqrt(-2.0 * log(max(1.0 - u[3], 1e-30)));
    let b = TAU * u[4];
    return UnitSample(radial_3d(u[0], u[1], u[2]), vec2<f32>(tau_n * cos(b), tau_n * sin(b)), radial_3d(u[5], u[6], u[7]));
}

// `size_scale` is the node's point-size scale (cull.wgsl's magnified_draw), stored in the
// colour's fourth byte.
fn generate_point(node: GpuNode, slot: u32, index: u32, size_scale: f32) -> GpuPoint {
    var g: UnitSample;
    if frame.params.z == 0u {
        g = quasi_sample(index);
    } else {
        g = pseudo_sample(node, index);
    }
    let a0 = node.frame_p[0].xyz * node.frame_p[0].w;
    let a1 = node.frame_p[1].xyz * node.frame_p[1].w;
    let a2 = node.frame_p[2].xyz * node.frame_p[2].w;
    let position = node.mu_p + a0 * g.position.x + a1 * g.position.y + a2 * g.position.z;
    let alpha = node.frame_n[0].w * g.normal.x;
    let beta = node.frame_n[1].w * g.normal.y;
    let cs = cos_sinc(sqrt(alpha * alpha + beta * beta));
    let normal = cs.x * node.frame_n[2].xyz + (cs.y * alpha) * node.frame_n[0].xyz + (cs.y * beta) * node.frame_n[1].xyz;
    var color = vec3<f32>(NO_COLOR_GREY);
    if (node.flags & NODE_HAS_COLOR) != 0u {
        let c0 = node.frame_c[0].xyz * node.frame_c[0].w;
        let c1 = node.frame_c[1].xyz * node.frame_c[1].w;
        let c2 = node.frame_c[2].xyz * node.frame_c[2].w;
        color = clamp(node.mu_c + c0 * g.color.x + c1 * g.color.y + c2 * g.color.z, vec3<f32>(0.0), vec3<f32>(1.0));
    }
    return GpuPoint(position, pack_point_color(color, size_scale), normal, slot);
}
