//! The statistical point hierarchy as occluders (§7.3): per node its mean, its Mahalanobis
//! matrix M_n (rows f_p^i / σ_p^i), the confidence metric c(n) and the topology, with the two
//! geometric tests of the chapter — statistical point against light ray (eq 7.1) and against
//! the light cylinder (Fig 7.4).

use cas_protocol::SpNode;
use glam::Vec3;

use super::ShadowError;
use crate::archive::{Archive, ArchiveKind};
use crate::cut::ServedModel;
use crate::sp::SpTree;

/// A hierarchy ready for shadow queries. Node indices are the archive's breadth-first ones.
#[derive(Clone, Debug)]
pub struct OccluderTree {
    mean: Vec<Vec3>,
    /// Rows of M_n: `f_p^i / σ_p^i`, so `M_n (q − μ_n)` is `q` in units of the node's σ.
    metric: Vec<[Vec3; 3]>,
    /// c(n) = σ_p³ / the model's extent: the flatness of the node in the unit cube (§7.3).
    confidence: Vec<f32>,
    /// The conservative reach of each node ([`Self::reach`]).
    reach: Vec<f32>,
    /// ‖σ_p‖ in model units, what the query cut is chosen by.
    sigma_norm: Vec<f32>,
    /// σ_p¹ in model units.
    sigma1: Vec<f32>,
    /// The mean normal f_n³, for back-face culling of query points.
    normal: Vec<Vec3>,
    first_child: Vec<u32>,
    parent: Vec<u32>,
    depth: Vec<u32>,
    extent_m: f32,
    centre: Vec3,
    radius_m: f32,
}

/// A node whose σ_p³ is this small relative to the model's extent still gets a metric: a
/// perfectly flat node (σ³ at the builder's floor) would otherwise overflow f32.
const MIN_SIGMA_REL: f32 = 1e-6;

impl OccluderTree {
    /// The tree from nodes in breadth-first order with their first children (0 = leaf).
    /// `extent_m` is the model's largest bounding-box side, the unit cube's scale.
    pub fn new(nodes: &[SpNode], first_child: &[u32], extent_m: f32) -> Result<Self, ShadowError> {
        if nodes.is_empty() {
            return Err(ShadowError::EmptyTree);
        }
        if first_child.len() != nodes.len() {
            return Err(ShadowError::Topology(
                "first-child array and nodes differ in length",
            ));
        }
        if !(extent_m.is_finite() && extent_m > 0.0) {
            return Err(ShadowError::Topology("the model has no extent"));
        }
        let n = nodes.len();
        let mut parent = vec![u32::MAX; n];
        let mut depth = vec![0u32; n];
        for (i, &c) in first_child.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let c = c as usize;
            if c <= i || c + 1 >= n {
                return Err(ShadowError::Topology(
                    "a first child is out of order or range",
                ));
            }
            for child in [c, c + 1] {
                if parent[child] != u32::MAX {
                    return Err(ShadowError::Topology("a node has two parents"));
                }
                parent[child] = i as u32;
                depth[child] = depth[i] + 1;
            }
        }
        if parent.iter().skip(1).any(|&p| p == u32::MAX) {
            return Err(ShadowError::Topology(
                "a node other than the root has no parent",
            ));
        }
        let floor = extent_m * MIN_SIGMA_REL;
        let metric: Vec<[Vec3; 3]> = nodes
            .iter()
            .map(|node| {
                let s = node.sigma_p.max(Vec3::splat(floor));
                [
                    node.frame_p[0] / s.x,
                    node.frame_p[1] / s.y,
                    node.frame_p[2] / s.z,
                ]
            })
            .collect();
        let root = &nodes[0];
        let reach = conservative_reach(nodes, &parent, &metric, floor);
        Ok(Self {
            reach,
            mean: nodes.iter().map(|n| n.mu_p).collect(),
            metric,
            confidence: nodes.iter().map(|n| n.sigma_p.z / extent_m).collect(),
            sigma_norm: nodes.iter().map(|n| n.sigma_p.length()).collect(),
            sigma1: nodes.iter().map(|n| n.sigma_p.x).collect(),
            normal: nodes.iter().map(|n| n.frame_n[2]).collect(),
            first_child: first_child.to_vec(),
            parent,
            depth,
            extent_m,
            centre: root.mu_p,
            radius_m: super::TAU_D * root.sigma_p.x,
        })
    }

    /// The decoded nodes of a statistical archive (what a client holds, and what the server
    /// streams).
    pub fn from_archive(archive: &Archive) -> Result<Self, ShadowError> {
        if archive.kind() != ArchiveKind::Statistical {
            return Err(ShadowError::NotStatistical);
        }
        let decoder = cas_protocol::sp::SpDecoder::new(archive.codec());
        let nodes = (0..archive.node_count())
            .map(|i| {
                decoder
                    .decode(archive.record(i))
                    .map_err(|error| ShadowError::Decode { index: i, error })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let quant = &archive.codec().quant;
        Self::new(
            &nodes,
            archive.first_child_array(),
            extent(quant.bbox_min, quant.bbox_max),
        )
    }

    /// The decoded nodes of a model the server streams.
    pub fn from_served(model: &ServedModel) -> Result<Self, ShadowError> {
        let codec = model.codec();
        if codec.kind != cas_protocol::quant::ModelKind::Statistical {
            return Err(ShadowError::NotStatistical);
        }
        let decoder = cas_protocol::sp::SpDecoder::new(codec);
        let n = model.node_count();
        let nodes = (0..n as u32)
            .map(|i| {
                decoder
                    .decode(model.record(i))
                    .map_err(|error| ShadowError::Decode {
                        index: i as usize,
                        error,
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let first_child: Vec<u32> = (0..n as u32)
            .map(|i| model.first_child(i).unwrap_or(0))
            .collect();
        Self::new(
            &nodes,
            &first_child,
            extent(codec.quant.bbox_min, codec.quant.bbox_max),
        )
    }

    /// The builder's unquantized nodes.
    pub fn from_sp_tree(
        tree: &SpTree,
        bbox_min: [f32; 3],
        bbox_max: [f32; 3],
    ) -> Result<Self, ShadowError> {
        Self::new(&tree.nodes, &tree.first_child, extent(bbox_min, bbox_max))
    }

    pub fn len(&self) -> usize {
        self.mean.len()
    }

    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    pub fn is_leaf(&self, node: u32) -> bool {
        self.first_child[node as usize] == 0
    }

    pub fn children(&self, node: u32) -> Option<[u32; 2]> {
        let c = self.first_child[node as usize];
        (c != 0).then_some([c, c + 1])
    }

    pub fn parent(&self, node: u32) -> Option<u32> {
        let p = self.parent[node as usize];
        (p != u32::MAX).then_some(p)
    }

    /// The other child of `node`'s parent.
    pub fn sibling(&self, node: u32) -> Option<u32> {
        let [a, b] = self.children(self.parent(node)?)?;
        Some(if a == node { b } else { a })
    }

    pub fn depth(&self, node: u32) -> u32 {
        self.depth[node as usize]
    }

    pub fn max_depth(&self) -> u32 {
        self.depth.iter().copied().max().unwrap_or(0)
    }

    pub fn mean(&self, node: u32) -> Vec3 {
        self.mean[node as usize]
    }

    pub fn normal(&self, node: u32) -> Vec3 {
        self.normal[node as usize]
    }

    pub fn sigma_norm(&self, node: u32) -> f32 {
        self.sigma_norm[node as usize]
    }

    pub fn sigma1(&self, node: u32) -> f32 {
        self.sigma1[node as usize]
    }

    /// c(n) of §7.3.
    pub fn confidence(&self, node: u32) -> f32 {
        self.confidence[node as usize]
    }

    pub fn extent_m(&self) -> f32 {
        self.extent_m
    }

    /// A distance beyond which nothing of the model lies, from any point of it.
    pub fn far_m(&self) -> f32 {
        4.0 * self.radius_m.max(self.extent_m)
    }

    /// The root's 3.5σ sphere: centre and radius.
    pub fn bounds(&self) -> (Vec3, f32) {
        (self.centre, self.radius_m)
    }

    /// Whether `a` is `b` or one of its ancestors, or the other way round.
    pub fn related(&self, a: u32, b: u32) -> bool {
        let (mut deep, shallow) = if self.depth(a) >= self.depth(b) {
            (a, b)
        } else {
            (b, a)
        };
        while self.depth(deep) > self.depth(shallow) {
            match self.parent(deep) {
                Some(p) => deep = p,
                None => return false,
            }
        }
        deep == shallow
    }

    fn whiten(&self, node: u32, v: Vec3) -> Vec3 {
        let m = &self.metric[node as usize];
        Vec3::new(m[0].dot(v), m[1].dot(v), m[2].dot(v))
    }

    /// ‖M_n (p − μ_n)‖: `p`'s Mahalanobis distance from the node.
    pub fn mahalanobis(&self, node: u32, p: Vec3) -> f32 {
        self.whiten(node, p - self.mean(node)).length()
    }

    /// How far (in the node's σ) the node's subtree reaches: τ_d for a leaf; for an inner
    /// node τ_d under [`SubtreeBound::Gaussian`] (the thesis), or under
    /// [`SubtreeBound::Conservative`] the smallest radius whose ellipsoid holds every child's
    /// reach ellipsoid (a mixed cluster's Gaussian, say floor and a little of a lid above it,
    /// can leave part of its subtree beyond 3.5σ, and pruning there loses occluders).
    pub fn reach(&self, node: u32, bound: SubtreeBound) -> f32 {
        match bound {
            SubtreeBound::Gaussian => super::TAU_D,
            SubtreeBound::Conservative => self.reach[node as usize],
        }
    }

    /// The distance metric d(p, n, l) of §7.3: the Mahalanobis distance of the node to the
    /// segment from the query point `p` to the light point `l`, at the nearest point q_min of
    /// eq 7.1, with the chapter's cases (`reach` is τ_d in the thesis, see [`Self::reach`]):
    /// * `p` within `reach` of the node: 0 for an inner node (look inside it), ∞ for a leaf
    ///   (the query point's own surface does not shadow it);
    /// * t ∉ [0, 1]: ∞ — except that an inner node holding `l` itself within `reach` is 0,
    ///   since the segment then ends inside it (the thesis' lights are outside the model; ours
    ///   may be inside a coarse node's ellipsoid, and pruning that subtree would lose
    ///   occluders).
    pub fn ray_metric(&self, node: u32, p: Vec3, l: Vec3, reach: f32) -> f32 {
        let leaf = self.is_leaf(node);
        let pp = self.whiten(node, p - self.mean(node));
        let reach2 = reach * reach;
        if pp.length_squared() <= reach2 {
            return if leaf { f32::INFINITY } else { 0.0 };
        }
        let v = self.whiten(node, l - p);
        let vv = v.length_squared();
        if !(vv > 0.0) {
            return f32::INFINITY;
        }
        let t = -pp.dot(v) / vv;
        if !(0.0..=1.0).contains(&t) {
            if !leaf && t > 1.0 && (pp + v).length_squared() <= reach2 {
                return 0.0;
            }
            return f32::INFINITY;
        }
        (pp + v * t).length()
    }

    /// Whether `p` is within `reach` of the node (on its own surface, for a leaf).
    pub fn contains(&self, node: u32, p: Vec3, reach: f32) -> bool {
        self.whiten(node, p - self.mean(node)).length_squared() <= reach * reach
    }

    /// The statistical-point–light-cone test of Fig 7.4: whether any ray from `p` to the
    /// spherical light (centre `l`, radius `r`) may pass within `reach` of the node: (a) the
    /// mean inside the cone of those rays (apex `p`, radius `r` at `l`, closed by the light's
    /// far half), else (b) the distance metric of the cone's side line nearest the mean, in
    /// the plane of `p`, μ_n and `l`. The thesis replaces the cone by the cylinder around it;
    /// that is the same near the light but as wide at `p` as at the light, so for a light
    /// larger than the model's details nearly every node near the query passed it and the
    /// hierarchical test cost more than one hard query per ray. Like the thesis, (b) looks in
    /// that plane only; the Mahalanobis nearest point of an elongated node can lie off it, so
    /// this is an approximation.
    pub fn cone_hits(&self, node: u32, p: Vec3, l: Vec3, r: f32, reach: f32) -> bool {
        let mu = self.mean(node);
        let axis = l - p;
        let length = axis.length();
        if !(length > 0.0) {
            return false;
        }
        let u = axis / length;
        let rel = mu - p;
        let along = rel.dot(u);
        let across = rel - u * along;
        let across_len = across.length();
        if (0.0..=length + r).contains(&along) && across_len <= r * (along / length).min(1.0) {
            return true;
        }
        let side = if across_len > 0.0 {
            across / across_len * r
        } else {
            u.any_orthonormal_vector() * r
        };
        self.segment_metric(node, p, l + side + u * r) <= reach
    }

    /// The Mahalanobis distance of the node to the segment `a`–`b` (the nearest point clamped
    /// to the segment).
    fn segment_metric(&self, node: u32, a: Vec3, b: Vec3) -> f32 {
        let aa = self.whiten(node, a - self.mean(node));
        let v = self.whiten(node, b - a);
        let vv = v.length_squared();
        let t = if vv > 0.0 {
            (-aa.dot(v) / vv).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (aa + v * t).length()
    }
}

/// How the pruning test bounds an inner node's subtree.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SubtreeBound {
    /// The node's own 3.5σ ellipsoid (§7.3).
    Gaussian,
    /// An ellipsoid of the node's shape grown to hold its children's (bottom-up).
    #[default]
    Conservative,
}

/// The reach of a leaf is τ_d; an inner node's is the largest distance, in its own metric,
/// of any point of a descendant's occluding ellipsoid (τ_d for a leaf, τ_flat at most for a
/// flat inner node, so τ_d bounds both): for each descendant d, ‖M_n (μ_d − μ_n)‖ +
/// τ_d ‖M_n M_d⁻¹‖_F by the triangle inequality (the Frobenius norm bounds the spectral one
/// from above, so the bound stays conservative). Every node is charged to each of its
/// ancestors directly, O(n · depth), rather than child by child, where the slack would compound
/// level after level.
fn conservative_reach(
    nodes: &[SpNode],
    parent: &[u32],
    metric: &[[Vec3; 3]],
    floor: f32,
) -> Vec<f32> {
    let mut reach = vec![super::TAU_D; nodes.len()];
    for (d, node) in nodes.iter().enumerate().skip(1) {
        let s = node.sigma_p.max(Vec3::splat(floor));
        let axes = [
            node.frame_p[0] * s.x,
            node.frame_p[1] * s.y,
            node.frame_p[2] * s.z,
        ];
        let mut a = parent[d];
        while a != u32::MAX {
            let m = &metric[a as usize];
            let whiten = |v: Vec3| Vec3::new(m[0].dot(v), m[1].dot(v), m[2].dot(v));
            let spread = axes
                .iter()
                .map(|&v| whiten(v).length_squared())
                .sum::<f32>()
                .sqrt();
            let offset = whiten(node.mu_p - nodes[a as usize].mu_p).length();
            let r = offset + super::TAU_D * spread;
            let slot = &mut reach[a as usize];
            *slot = slot.max(if r.is_finite() { r } else { f32::MAX });
            a = parent[a as usize];
        }
    }
    reach
}

/// The largest side of a bounding box.
fn extent(min: [f32; 3], max: [f32; 3]) -> f32 {
    (Vec3::from(max) - Vec3::from(min)).max_element()
}
