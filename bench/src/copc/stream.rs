//! What a Potree-style viewer fetches from a COPC file for one view: the baseline of "what
//! point-cloud viewers stream today" in the bandwidth comparison. It models the byte ranges a
//! viewer requests once the view has settled (every fetch finished), not their timing.
//!
//! Rules, in the camera's model-local frame ([`super::read`]: world minus the cube centre):
//! - Startup, on the first update whatever the view: the bytes before the point data (LAS
//!   header and VLRs, needed to find the hierarchy and decode chunks), the root hierarchy page
//!   and the root node's chunk.
//! - Traversal starts at the root and pops nodes largest projected spacing first (Potree's
//!   priority queue by screen size). A node is visible when its bounding sphere, the voxel
//!   cube's circumsphere, meets the frustum; a culled node and its subtree are skipped.
//! - The first time a visible node's entry is needed, the hierarchy page holding it (and any
//!   not yet held page on the way to it) is fetched, counted at its exact byte size.
//! - If the points of the visible nodes so far plus this node's would exceed `point_budget`
//!   the traversal stops (as Potree's does, default 1,000,000 points); otherwise the node is
//!   visible for this view and its chunk is fetched unless already held.
//! - A visible node whose spacing (`info.spacing / 2^level`) projects above `threshold_px`
//!   (spacing·F/z, z the depth of the cube centre clamped to the near plane) queues its
//!   existing children, each by its own projected spacing.
//!
//! Held pages and chunks are remembered across updates, so a nearby second view costs only
//! what it adds; nothing is evicted (a viewer's cache that never fills).

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use glam::Vec3;

use super::hierarchy::Node;
use super::key::VoxelKey;
use super::read::CopcFile;

/// Potree's default point budget.
pub const POTREE_POINT_BUDGET: u64 = 1_000_000;

/// The bytes one update fetched and what it shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CopcUpdate {
    /// Sum of the three kinds below.
    pub new_bytes: u64,
    /// LAS header and VLRs (the first update only).
    pub new_header_bytes: u64,
    pub new_hierarchy_bytes: u64,
    pub new_chunk_bytes: u64,
    /// Chunks fetched by this update.
    pub nodes_fetched: u32,
    /// Nodes visible for this view within the budget (empty nodes included).
    pub nodes_visible: u32,
    pub points_visible: u64,
}

/// A viewer's cache over one file.
#[derive(Clone, Debug)]
pub struct CopcStream<'f> {
    file: &'f CopcFile,
    header_held: bool,
    pages_held: Vec<bool>,
    chunks_held: HashSet<VoxelKey>,
    held_bytes: u64,
}

/// A queued node; the heap pops the largest projected spacing, ties by key for determinism.
struct Queued {
    spacing_px: f32,
    key: VoxelKey,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> Ordering {
        let by_size = self.spacing_px.total_cmp(&other.spacing_px);
        by_size.then_with(|| other.key.cmp(&self.key))
    }
}

impl<'f> CopcStream<'f> {
    pub fn new(file: &'f CopcFile) -> Self {
        CopcStream {
            file,
            header_held: false,
            pages_held: vec![false; file.hierarchy().pages().len()],
            chunks_held: HashSet::new(),
            held_bytes: 0,
        }
    }

    /// Forgets everything held: the next update starts from scratch.
    pub fn reset(&mut self) {
        *self = CopcStream::new(self.file);
    }

    /// Bytes fetched since creation or the last reset.
    pub fn held_bytes(&self) -> u64 {
        self.held_bytes
    }

    pub fn is_chunk_held(&self, key: VoxelKey) -> bool {
        self.chunks_held.contains(&key)
    }

    pub fn held_chunks(&self) -> impl Iterator<Item = VoxelKey> + '_ {
        self.chunks_held.iter().copied()
    }

    pub fn is_page_held(&self, page: usize) -> bool {
        self.pages_held.get(page).copied().unwrap_or(false)
    }

    /// Fetches what `view` needs and is not held yet.
    pub fn update(
        &mut self,
        view: &ViewGeometry,
        threshold_px: f32,
        point_budget: u64,
    ) -> CopcUpdate {
        let mut up = CopcUpdate::default();
        self.startup(&mut up);
        let hierarchy = self.file.hierarchy();
        let mut queue = BinaryHeap::new();
        if hierarchy.node(VoxelKey::ROOT).is_some() {
            queue.push(Queued {
                spacing_px: self.spacing_px(view, VoxelKey::ROOT),
                key: VoxelKey::ROOT,
            });
        }
        while let Some(Queued { spacing_px, key }) = queue.pop() {
            let cube = self.file.node_cube(key);
            let Some(node) = hierarchy.node(key) else {
                continue;
            };
            if !view.sphere_in_frustum(cube.center, cube.radius()) {
                continue;
            }
            self.fetch_page(node.page, &mut up);
            let points = u64::from(node.point_count);
            if up.points_visible.saturating_add(points) > point_budget {
                break;
            }
            up.points_visible += points;
            up.nodes_visible += 1;
            self.fetch_chunk(key, node, &mut up);
            if spacing_px > threshold_px {
                for child in key.children() {
                    if hierarchy.node(child).is_some() {
                        let spacing_px = self.spacing_px(view, child);
                        queue.push(Queued {
                            spacing_px,
                            key: child,
                        });
                    }
                }
            }
        }
        up.new_bytes = up.new_header_bytes + up.new_hierarchy_bytes + up.new_chunk_bytes;
        self.held_bytes += up.new_bytes;
        up
    }

    /// Projected spacing of a node's level at its cube centre (px).
    fn spacing_px(&self, view: &ViewGeometry, key: VoxelKey) -> f32 {
        let centre = self.file.node_cube(key).center;
        let depth = view.depth(centre).max(view.near());
        self.file.spacing_at(key.level) as f32 * view.focal_px() / depth
    }

    fn startup(&mut self, up: &mut CopcUpdate) {
        if !self.header_held {
            self.header_held = true;
            up.new_header_bytes += self.file.header_bytes();
        }
        self.fetch_page(0, up);
        if let Some(root) = self.file.hierarchy().node(VoxelKey::ROOT) {
            let root = *root;
            self.fetch_page(root.page, up);
            self.fetch_chunk(VoxelKey::ROOT, &root, up);
        }
    }

    /// Fetches page `index` and every page on the way to it from the root page.
    fn fetch_page(&mut self, index: usize, up: &mut CopcUpdate) {
        let pages = self.file.hierarchy().pages();
        let mut next = Some(index);
        while let Some(i) = next {
            let Some(held) = self.pages_held.get_mut(i) else {
                return;
            };
            if *held {
                return;
            }
            *held = true;
            let page = pages.get(i);
            up.new_hierarchy_bytes += page.map_or(0, |p| p.byte_size);
            next = page.and_then(|p| p.parent);
        }
    }

    fn fetch_chunk(&mut self, key: VoxelKey, node: &Node, up: &mut CopcUpdate) {
        if node.has_chunk() && self.chunks_held.insert(key) {
            up.new_chunk_bytes += node.byte_size;
            up.nodes_fetched += 1;
        }
    }
}

/// The comparison's standard view of a z-up scan: the eye `distance_radii` ×
/// [`CopcFile::local_radius`] from [`CopcFile::local_center`] along −y, looking at the centre,
/// up +z, 45° vertical field of view, near 10⁻³ × distance, far distance + 2 radii.
pub fn front_view(file: &CopcFile, distance_radii: f32, viewport_px: [u32; 2]) -> ViewGeometry {
    let centre = file.local_center();
    let radius = file.local_radius();
    let distance = distance_radii * radius;
    let camera = Camera {
        eye: (centre - Vec3::Y * distance).to_array(),
        target: centre.to_array(),
        up: Vec3::Z.to_array(),
        fov_y_rad: 45f32.to_radians(),
        near: 1e-3 * distance,
        far: distance + 2.0 * radius,
    };
    ViewGeometry::new(&camera, viewport_px)
}
