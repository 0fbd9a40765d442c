//! Streaming QSplat for one view: a client that holds a `.qs` file's groups it has fetched and
//! fetches the ones a view needs, measured in bytes of the file.
//!
//! Rules (the 1.0 viewer's traversal, `qsplat_traverse_v11.h`, with the project's view math):
//! - **Startup.** The 40-byte header and the root's group are fetched first; the root itself
//!   is never tested or drawn, its children are.
//! - **Frustum.** A node is culled when its decoded sphere lies outside the frustum
//!   ([`ViewGeometry::sphere_in_frustum`]: six planes, near and far included, where the viewer
//!   tested four side planes and the eye plane).
//! - **Back faces.** Unless its cone code is 3, with e = eye − centre, d = |e| and
//!   s = (1 + c)²/16 (the viewer's bound on the sine of the cone half-angle): a node is culled
//!   when n·e < −r and (n·e + r)² > d²·s², i.e. when even shifted by the radius the direction to
//!   the eye is more than 90° + asin(s) from the normal. Leaves have c = 0, so s = 1/16.
//! - **Refinement.** A visible node is drawn when it is a leaf or its projected diameter
//!   2·r·F/z is at most `threshold_px` (z the depth of its centre clamped to the near plane,
//!   F = [`ViewGeometry::focal_px`]); otherwise its child group is fetched, if not held, and its
//!   children are tested the same way.
//! - **Drawing.** As in the viewer, a node that ends the traversal is drawn (counts in
//!   [`QsUpdate::cut_nodes`]) only when its centre is in front of the eye and, when its cone was
//!   tested, n·e ≥ 0. This changes the cut, never the bytes.
//!
//! [`QsRules::viewer_shortcuts`] adds the viewer's speed shortcuts, which change what is
//! fetched and drawn: children of a parent wholly inside the frustum (or wholly front-facing)
//! skip that test; the children of a group with no grandchildren are drawn untested; and a
//! node refined at a diameter of at most 2.3 × `threshold_px` draws its children untested
//! without looking at their sizes. Off by default: the plain rules above are the model.
//!
//! The stream never evicts: a second update pays only for groups it does not hold yet.

use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use glam::Vec3;

use super::model::{HEADER_BYTES, QsModel};
use super::normal_code::{CONE_NEVER_CULL, cone_sin_bound};

/// The viewer's default smallest splat (its `minsize`): refine above this diameter.
pub const DEFAULT_THRESHOLD_PX: f32 = 4.0;
/// The viewer's FAST_CUTOFF, in units of the threshold.
const FAST_CUTOFF_FACTOR: f32 = 2.3;

/// Which of the viewer's tests the traversal applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QsRules {
    pub frustum_cull: bool,
    pub backface_cull: bool,
    /// The 1.0 viewer's shortcuts (module doc); off by default.
    pub viewer_shortcuts: bool,
}

impl Default for QsRules {
    fn default() -> Self {
        QsRules {
            frustum_cull: true,
            backface_cull: true,
            viewer_shortcuts: false,
        }
    }
}

/// What one [`QsStream::update`] fetched and drew.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct QsUpdate {
    /// Bytes of groups fetched by this update and not held before (startup in the first).
    pub new_bytes: u64,
    /// Groups newly fetched (the root group counts in the first update).
    pub groups_fetched: usize,
    /// Records in those groups.
    pub nodes_fetched: usize,
    /// Nodes drawn: the ends of the traversal that were not culled.
    pub cut_nodes: usize,
    /// Nodes culled by the frustum and by the back-face cone (diagnostics).
    pub frustum_culled: usize,
    pub backface_culled: usize,
    /// Bytes fetched since the stream started (or was reset).
    pub total_bytes: u64,
    /// Fetch rounds this update needed: a group's offset is known only once its parent's group
    /// has arrived, so each level of newly fetched groups is one more request–response round
    /// (the header and root group are the first round of the first update).
    pub rounds: usize,
}

/// A node drawn by the traversal, handed to [`QsStream::update_with`]'s callback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Splat {
    /// Index into [`QsModel::nodes`].
    pub node: usize,
    /// Projected diameter 2·r·F/z in pixels (the viewer's splat size).
    pub diameter_px: f32,
}

/// Which tests a parent passes down: the viewer stops testing below a node that passed one
/// with room to spare (only with [`QsRules::viewer_shortcuts`]).
#[derive(Clone, Copy)]
struct Pending {
    parent: usize,
    /// Round in which `parent`'s group arrives (0: held before this update).
    round: usize,
    frustum: bool,
    backface: bool,
    /// Draw the children without any test (the viewer's `draw_hierarchy_leaves`).
    untested: bool,
}

/// The groups a client holds, and the traversal that decides which it needs.
#[derive(Clone, Debug)]
pub struct QsStream<'a> {
    model: &'a QsModel,
    rules: QsRules,
    /// Per node: whether its child group is held.
    held: Vec<bool>,
    started: bool,
    total_bytes: u64,
}

impl<'a> QsStream<'a> {
    pub fn new(model: &'a QsModel) -> Self {
        Self::with_rules(model, QsRules::default())
    }

    pub fn with_rules(model: &'a QsModel, rules: QsRules) -> Self {
        QsStream {
            model,
            rules,
            held: vec![false; model.nodes().len()],
            started: false,
            total_bytes: 0,
        }
    }

    pub fn model(&self) -> &'a QsModel {
        self.model
    }

    pub fn rules(&self) -> QsRules {
        self.rules
    }

    /// Forgets every group: the next update pays the startup again.
    pub fn reset(&mut self) {
        self.held.fill(false);
        self.started = false;
        self.total_bytes = 0;
    }

    /// Bytes fetched since the start (or the last reset).
    pub fn total_bytes(&self) -> u64 {
        self.total_bytes
    }

    /// Whether the child group of `node` is held.
    pub fn holds_group(&self, node: usize) -> bool {
        self.held.get(node).copied().unwrap_or(false)
    }

    /// Traverses for one view, fetching the groups it needs.
    pub fn update(&mut self, view: &ViewGeometry, threshold_px: f32) -> QsUpdate {
        self.update_with(view, threshold_px, |_| {})
    }

    /// [`Self::update`], handing each drawn node to `draw`.
    pub fn update_with(
        &mut self,
        view: &ViewGeometry,
        threshold_px: f32,
        mut draw: impl FnMut(Splat),
    ) -> QsUpdate {
        let mut out = QsUpdate::default();
        let header = !self.started;
        if header {
            self.started = true;
            self.total_bytes += HEADER_BYTES as u64;
            out.new_bytes += HEADER_BYTES as u64;
        }
        let root_fetched = self.fetch(0, &mut out);
        // The header and the root group travel in one round.
        let root_round = usize::from(header || root_fetched);
        out.rounds = root_round;
        let nodes = self.model.nodes();
        let eye = view.eye();
        let focal_px = view.focal_px();
        let near = view.near();
        let shortcuts = self.rules.viewer_shortcuts;
        let mut stack = vec![Pending {
            parent: 0,
            round: root_round,
            frustum: self.rules.frustum_cull,
            backface: self.rules.backface_cull,
            untested: false,
        }];
        while let Some(p) = stack.pop() {
            let Some(parent) = nodes.get(p.parent) else {
                continue;
            };
            for c in parent.children() {
                let Some(node) = nodes.get(c) else { continue };
                let center = node.center_vec();
                let r = node.radius;
                let z = view.depth(center);
                let diameter_px = 2.0 * r * focal_px / z.max(near);
                if p.untested {
                    out.cut_nodes += 1;
                    draw(Splat {
                        node: c,
                        diameter_px,
                    });
                    continue;
                }
                let mut frustum = p.frustum;
                if p.frustum {
                    let nearest = view.nearest_plane_distance(center);
                    if !view.sphere_in_frustum(center, r) {
                        out.frustum_culled += 1;
                        continue;
                    }
                    frustum = !(shortcuts && nearest >= r);
                }
                let mut backface = p.backface;
                // Left at 0 when untested, which draws (the viewer's "safe value").
                let mut eye_dot_normal = 0.0;
                if p.backface && node.cone_code != CONE_NEVER_CULL {
                    let to_eye = eye - center;
                    eye_dot_normal = node.normal_vec().dot(to_eye);
                    let bound_sq = to_eye.length_squared() * cone_sin_bound(node.cone_code).powi(2);
                    if eye_dot_normal < -r && (eye_dot_normal + r).powi(2) > bound_sq {
                        out.backface_culled += 1;
                        continue;
                    }
                    let wholly_front =
                        eye_dot_normal > r && (eye_dot_normal - r).powi(2) > bound_sq;
                    backface = !(shortcuts && wholly_front);
                }
                if node.is_leaf() || diameter_px <= threshold_px {
                    if z > 0.0 && eye_dot_normal >= 0.0 {
                        out.cut_nodes += 1;
                        draw(Splat {
                            node: c,
                            diameter_px,
                        });
                    }
                    continue;
                }
                let round = if self.fetch(c, &mut out) {
                    p.round + 1
                } else {
                    p.round
                };
                out.rounds = out.rounds.max(round);
                let untested = shortcuts
                    && (!node.group_has_offset
                        || (z > 0.0 && diameter_px <= FAST_CUTOFF_FACTOR * threshold_px));
                stack.push(Pending {
                    parent: c,
                    round,
                    frustum,
                    backface,
                    untested,
                });
            }
        }
        out.total_bytes = self.total_bytes;
        out
    }

    /// Fetches the child group of `node` unless held; whether it was fetched now.
    fn fetch(&mut self, node: usize, out: &mut QsUpdate) -> bool {
        let Some(held) = self.held.get_mut(node) else {
            return false;
        };
        if *held {
            return false;
        }
        *held = true;
        if let Some(n) = self.model.nodes().get(node) {
            let bytes = u64::from(n.group_bytes);
            self.total_bytes += bytes;
            out.new_bytes += bytes;
            out.groups_fetched += 1;
            out.nodes_fetched += usize::from(n.child_count);
        }
        true
    }
}

impl QsModel {
    /// What a view costs from scratch (a fresh [`QsStream`] with the default rules).
    pub fn bytes_for_view(&self, view: &ViewGeometry, threshold_px: f32) -> QsUpdate {
        QsStream::new(self).update(view, threshold_px)
    }
}

/// The camera the tests and measurements use: at `center + direction · distance_radii ·
/// radius`, looking at `center`, fov_y 45°, up +y (+z when looking along y), near 10⁻³ of the
/// distance, far at the distance plus two radii.
pub fn framing_camera(center: Vec3, radius: f32, distance_radii: f32, direction: Vec3) -> Camera {
    let dir = direction.try_normalize().unwrap_or(Vec3::Z);
    let distance = distance_radii * radius;
    let up = if dir.cross(Vec3::Y).length_squared() < 1e-6 {
        Vec3::Z
    } else {
        Vec3::Y
    };
    Camera {
        eye: (center + dir * distance).to_array(),
        target: center.to_array(),
        up: up.to_array(),
        fov_y_rad: 45f32.to_radians(),
        near: 1e-3 * distance,
        far: distance + 2.0 * radius,
    }
}
