//! Messages a client sends: handshake, model selection, its camera (a [`View`]), a Resume naming
//! the cut it already holds, keep-alive and goodbye. `View::validate` is the single place that
//! decides whether a camera and viewport can be refined against.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::node_id::NodeId;

/// Largest viewport side accepted, in pixels.
pub const MAX_VIEWPORT_PX: u32 = 16_384;
/// Longest client or model name a server takes (names are logged and echoed in errors).
pub const MAX_NAME_BYTES: usize = 256;

/// Everything a client can say to the server.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ClientMsg {
    Hello {
        version: u32,
        client_name: String,
        /// The client reads packed Updates (`crate::msg::packed`); the server then sends them
        /// whenever they are smaller.
        packed_updates: bool,
        /// An access token (`cas-server token`), for a server that needs one. It travels
        /// here and never in a URL, so it stays out of proxy and server logs.
        token: Option<String>,
    },
    OpenModel {
        name: String,
    },
    View(View),
    /// Reconnect: the client names the cut it holds (it also holds every ancestor), so the
    /// server rebuilds its mirror without re-sending any of those nodes.
    Resume {
        model: String,
        /// Travels sorted, as id gaps (`super::id_list`).
        #[serde(with = "super::id_list")]
        cut: Vec<NodeId>,
        /// The ancestors of the cut the client holds without a record (see
        /// [`crate::msg::DeltaOp`]'s elided records), sorted the same way.
        #[serde(with = "super::id_list")]
        hollow: Vec<NodeId>,
    },
    Ping {
        nonce: u64,
    },
    Bye,
    /// Shadows of the open model from this light (`None`: off). The server answers with
    /// `ServerMsg::Shadows` carrying `seq`, now and after every Update.
    SetLight {
        seq: u32,
        light: Option<super::LightRequest>,
    },
}

impl ClientMsg {
    /// The Hello of this protocol version, asking for packed Updates, without a token.
    pub fn hello(client_name: impl Into<String>) -> Self {
        Self::hello_with_token(client_name, None)
    }

    /// The Hello of this protocol version, asking for packed Updates.
    pub fn hello_with_token(client_name: impl Into<String>, token: Option<String>) -> Self {
        ClientMsg::Hello {
            version: crate::msg::PROTOCOL_VERSION,
            client_name: client_name.into(),
            packed_updates: true,
            token,
        }
    }
}

/// Pinhole camera in MODEL-LOCAL coordinates (the frame of `SpNode::mu_p`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    /// Full vertical field of view, radians.
    pub fov_y_rad: f32,
    pub near: f32,
    pub far: f32,
}

/// What the server refines for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ViewMode {
    /// Refine the whole visible model by screen size (§5.2.3).
    ViewDependent,
    /// Refine only nodes projecting into a window: `[x, y, w, h]` in viewport pixels.
    OnDemand { window_px: [u32; 4] },
}

/// One camera report; the server answers with an Update whose `view_seq` is `seq`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct View {
    pub seq: u32,
    pub camera: Camera,
    /// Width, height in pixels.
    pub viewport_px: [u32; 2],
    pub mode: ViewMode,
    /// Node payload bytes the client accepts per Update; `None` = no limit.
    pub budget_bytes: Option<u32>,
}

/// Why a View cannot be refined against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum ViewError {
    #[error("camera has a non-finite value")]
    NonFinite,
    #[error("camera eye equals its target")]
    EyeAtTarget,
    #[error("camera eye and target are too far apart (their distance overflows f32)")]
    TooFar,
    #[error("camera up vector is zero or parallel to the view direction")]
    UpParallel,
    #[error("field of view must lie in (0, pi)")]
    BadFov,
    #[error("clip planes must satisfy 0 < near < far")]
    BadDepthRange,
    #[error("viewport must be 1..={MAX_VIEWPORT_PX} px per axis")]
    BadViewport,
    #[error("on-demand window must be non-empty and inside the viewport")]
    BadWindow,
}

impl View {
    /// Checks every field a refinement relies on; a View that passes cannot produce NaN
    /// screen sizes or an empty projection.
    pub fn validate(&self) -> Result<(), ViewError> {
        let c = &self.camera;
        let all = c
            .eye
            .iter()
            .chain(&c.target)
            .chain(&c.up)
            .chain([&c.fov_y_rad, &c.near, &c.far]);
        if all.into_iter().any(|v| !v.is_finite()) {
            return Err(ViewError::NonFinite);
        }
        let eye = glam::Vec3::from(c.eye);
        let dir = glam::Vec3::from(c.target) - eye;
        let up = glam::Vec3::from(c.up);
        let dir_len = dir.length();
        if !dir_len.is_finite() {
            return Err(ViewError::TooFar);
        }
        if dir_len <= 0.0 {
            return Err(ViewError::EyeAtTarget);
        }
        let up_len = up.length();
        if !up_len.is_finite() || up_len <= 0.0 {
            return Err(ViewError::UpParallel);
        }
        // sin of the angle between up and the view direction; below ~1e-4 rad the basis is
        // numerically degenerate.
        let sin_angle = dir.cross(up).length() / (dir_len * up_len);
        // NaN when the products overflow: degenerate too.
        if sin_angle.is_nan() || sin_angle <= 1e-4 {
            return Err(ViewError::UpParallel);
        }
        if !(c.fov_y_rad > 0.0 && c.fov_y_rad < std::f32::consts::PI) {
            return Err(ViewError::BadFov);
        }
        if !(c.near > 0.0 && c.near < c.far) {
            return Err(ViewError::BadDepthRange);
        }
        let [w, h] = self.viewport_px;
        if !(1..=MAX_VIEWPORT_PX).contains(&w) || !(1..=MAX_VIEWPORT_PX).contains(&h) {
            return Err(ViewError::BadViewport);
        }
        if let ViewMode::OnDemand {
            window_px: [x, y, ww, wh],
        } = self.mode
        {
            let inside_x = x.checked_add(ww).is_some_and(|end| end <= w);
            let inside_y = y.checked_add(wh).is_some_and(|end| end <= h);
            if ww == 0 || wh == 0 || !inside_x || !inside_y {
                return Err(ViewError::BadWindow);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good_view() -> View {
        View {
            seq: 1,
            camera: Camera {
                eye: [0.0, 0.0, 3.0],
                target: [0.0; 3],
                up: [0.0, 1.0, 0.0],
                fov_y_rad: 0.8,
                near: 0.01,
                far: 100.0,
            },
            viewport_px: [640, 480],
            mode: ViewMode::ViewDependent,
            budget_bytes: None,
        }
    }

    #[test]
    fn good_view_validates() {
        assert_eq!(good_view().validate(), Ok(()));
        let mut v = good_view();
        v.mode = ViewMode::OnDemand {
            window_px: [0, 0, 640, 480],
        };
        assert_eq!(v.validate(), Ok(()));
    }

    #[test]
    fn bad_views_are_rejected_with_reason() {
        type Mutation = fn(&mut View);
        let cases: Vec<(Mutation, ViewError)> = vec![
            (|v| v.camera.eye[0] = f32::NAN, ViewError::NonFinite),
            (|v| v.camera.far = f32::INFINITY, ViewError::NonFinite),
            (|v| v.camera.eye = v.camera.target, ViewError::EyeAtTarget),
            (|v| v.camera.eye = [1e30, 0.0, 0.0], ViewError::TooFar),
            (|v| v.camera.eye = [3e38, 0.0, 0.0], ViewError::TooFar),
            (|v| v.camera.up = [0.0, 0.0, 5.0], ViewError::UpParallel),
            (|v| v.camera.up = [0.0; 3], ViewError::UpParallel),
            (|v| v.camera.fov_y_rad = 0.0, ViewError::BadFov),
            (|v| v.camera.fov_y_rad = 3.2, ViewError::BadFov),
            (|v| v.camera.near = 0.0, ViewError::BadDepthRange),
            (|v| v.camera.near = 200.0, ViewError::BadDepthRange),
            (|v| v.viewport_px = [0, 480], ViewError::BadViewport),
            (|v| v.viewport_px = [640, 20_000], ViewError::BadViewport),
            (
                |v| {
                    v.mode = ViewMode::OnDemand {
                        window_px: [600, 0, 41, 10],
                    }
                },
                ViewError::BadWindow,
            ),
            (
                |v| {
                    v.mode = ViewMode::OnDemand {
                        window_px: [0, 0, 0, 10],
                    }
                },
                ViewError::BadWindow,
            ),
            (
                |v| {
                    v.mode = ViewMode::OnDemand {
                        window_px: [u32::MAX, 0, 2, 10],
                    }
                },
                ViewError::BadWindow,
            ),
        ];
        for (i, (mutate, expected)) in cases.into_iter().enumerate() {
            let mut v = good_view();
            mutate(&mut v);
            assert_eq!(v.validate(), Err(expected), "case {i}");
        }
    }
}
