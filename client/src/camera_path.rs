//! Scripted camera paths for headless runs (bandwidth and load measurements, renders):
//! `orbit:DIST,FRAMES[,axis=y|z]` — one full horizontal turn around the model's up axis at DIST
//! bounding-box radii from its centre; `approach:FAR,NEAR,FRAMES[,axis=y|z]` — a straight line
//! toward the centre from FAR to NEAR radii (FAR < NEAR retreats); `fly:DIST,FRAMES[,axis=y|z]`
//! — the orbit's circle flown close to the surface (DIST ≈ 1.2), looking ahead along it at a
//! point [`FLY_LOOK_AHEAD_RAD`] further round and [`FLY_TARGET_RADII`] from the centre, so the
//! view grazes the surface it is about to pass. The up axis defaults to +y
//! (meshes); LIDAR is z-up. The centre and radius come from the model's quantization box, in
//! the model-local frame the server refines in.

use std::f32::consts::TAU;
use std::fmt;

use cas_protocol::msg::{Camera, ModelInfo};
use glam::Vec3;
use thiserror::Error;

/// Vertical field of view of path cameras.
pub const PATH_FOV_Y_RAD: f32 = std::f32::consts::FRAC_PI_4;

/// How far round its circle a fly-through looks ahead.
pub const FLY_LOOK_AHEAD_RAD: f32 = std::f32::consts::FRAC_PI_3;
/// How far from the centre, in radii, the point a fly-through looks at lies.
pub const FLY_TARGET_RADII: f32 = 0.6;

/// A path spec that cannot be used.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
pub enum PathError {
    #[error(
        "camera path {0:?}: expected orbit:DIST,FRAMES, approach:FAR,NEAR,FRAMES or fly:DIST,FRAMES"
    )]
    UnknownKind(String),
    #[error("camera path {spec:?}: {kind} takes {expected}")]
    WrongArity {
        spec: String,
        kind: &'static str,
        expected: &'static str,
    },
    #[error("camera path {spec:?}: {what} {value:?} is not {must}")]
    BadNumber {
        spec: String,
        what: &'static str,
        value: String,
        must: &'static str,
    },
    #[error("camera path {spec:?}: unknown option {option:?} (expected axis=y or axis=z)")]
    BadOption { spec: String, option: String },
}

/// The model's up axis, around which orbits turn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpAxis {
    Y,
    Z,
}

impl UpAxis {
    fn vector(self) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::Y,
            UpAxis::Z => Vec3::Z,
        }
    }

    /// The horizontal direction an orbit starts from and an approach comes along
    /// (the model's front: +z for y-up meshes, −y for z-up scans).
    fn front(self) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::Z,
            UpAxis::Z => -Vec3::Y,
        }
    }
}

/// What the path does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PathKind {
    Orbit { distance_radii: f32 },
    Approach { far_radii: f32, near_radii: f32 },
    Fly { distance_radii: f32 },
}

/// A parsed camera path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPath {
    pub kind: PathKind,
    pub frames: u32,
    pub up: UpAxis,
}

/// Where the path is centred and how large the model is, in model-local units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelFrame {
    pub center: Vec3,
    pub radius: f32,
}

impl ModelFrame {
    /// Centre and half-diagonal of the model's quantization box.
    pub fn of(info: &ModelInfo) -> Self {
        let q = &info.codec.quant;
        let (lo, hi) = (Vec3::from(q.bbox_min), Vec3::from(q.bbox_max));
        let radius = 0.5 * (hi - lo).length();
        ModelFrame {
            center: 0.5 * (lo + hi),
            radius: if radius > 0.0 { radius } else { 1.0 },
        }
    }
}

impl CameraPath {
    pub fn parse(spec: &str) -> Result<Self, PathError> {
        let (kind, args) = spec
            .split_once(':')
            .ok_or_else(|| PathError::UnknownKind(spec.into()))?;
        let mut numbers = Vec::new();
        let mut up = UpAxis::Y;
        for part in args.split(',').map(str::trim) {
            match part {
                "axis=y" => up = UpAxis::Y,
                "axis=z" => up = UpAxis::Z,
                p if p.contains('=') => {
                    return Err(PathError::BadOption {
                        spec: spec.into(),
                        option: p.into(),
                    });
                }
                p => numbers.push(p),
            }
        }
        let positive = |what: &'static str, value: &str| {
            value
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or_else(|| PathError::BadNumber {
                    spec: spec.into(),
                    what,
                    value: value.into(),
                    must: "a positive number",
                })
        };
        let frames = |value: &str| {
            value
                .parse::<u32>()
                .ok()
                .filter(|f| *f >= 1)
                .ok_or_else(|| PathError::BadNumber {
                    spec: spec.into(),
                    what: "FRAMES",
                    value: value.into(),
                    must: "a whole number ≥ 1",
                })
        };
        match (kind, numbers.as_slice()) {
            ("orbit", [dist, n]) => Ok(CameraPath {
                kind: PathKind::Orbit {
                    distance_radii: positive("DIST", dist)?,
                },
                frames: frames(n)?,
                up,
            }),
            ("approach", [far, near, n]) => Ok(CameraPath {
                kind: PathKind::Approach {
                    far_radii: positive("FAR", far)?,
                    near_radii: positive("NEAR", near)?,
                },
                frames: frames(n)?,
                up,
            }),
            ("fly", [dist, n]) => Ok(CameraPath {
                kind: PathKind::Fly {
                    distance_radii: positive("DIST", dist)?,
                },
                frames: frames(n)?,
                up,
            }),
            ("fly", _) => Err(PathError::WrongArity {
                spec: spec.into(),
                kind: "fly",
                expected: "DIST,FRAMES",
            }),
            ("orbit", _) => Err(PathError::WrongArity {
                spec: spec.into(),
                kind: "orbit",
                expected: "DIST,FRAMES",
            }),
            ("approach", _) => Err(PathError::WrongArity {
                spec: spec.into(),
                kind: "approach",
                expected: "FAR,NEAR,FRAMES",
            }),
            _ => Err(PathError::UnknownKind(spec.into())),
        }
    }

    /// Distance of the eye from the centre at `frame`, in radii.
    pub fn distance_radii(&self, frame: u32) -> f32 {
        match self.kind {
            PathKind::Orbit { distance_radii } | PathKind::Fly { distance_radii } => distance_radii,
            PathKind::Approach {
                far_radii,
                near_radii,
            } => {
                let t = if self.frames > 1 {
                    frame as f32 / (self.frames - 1) as f32
                } else {
                    0.0
                };
                far_radii + (near_radii - far_radii) * t.clamp(0.0, 1.0)
            }
        }
    }

    /// The camera of frame `frame` (0-based) for a model.
    pub fn camera(&self, frame: u32, model: &ModelFrame) -> Camera {
        let up = self.up.vector();
        let front = self.up.front();
        let side = up.cross(front);
        let around = |angle: f32| front * angle.cos() + side * angle.sin();
        let angle = TAU * frame as f32 / self.frames as f32;
        let direction = match self.kind {
            PathKind::Orbit { .. } | PathKind::Fly { .. } => around(angle),
            PathKind::Approach { .. } => front,
        };
        let distance = self.distance_radii(frame) * model.radius;
        let target = match self.kind {
            PathKind::Fly { .. } => {
                model.center
                    + around(angle + FLY_LOOK_AHEAD_RAD) * (FLY_TARGET_RADII * model.radius)
            }
            _ => model.center,
        };
        Camera {
            eye: (model.center + direction * distance).into(),
            target: target.into(),
            up: up.into(),
            fov_y_rad: PATH_FOV_Y_RAD,
            // The near plane follows the eye so close views keep their depth precision; the far
            // plane always takes in the whole model.
            near: (1e-3 * distance).max(1e-5 * model.radius),
            far: distance + 2.0 * model.radius,
        }
    }

    /// Every camera of the path, in order.
    pub fn cameras(&self, model: &ModelFrame) -> impl Iterator<Item = Camera> + '_ {
        let model = *model;
        (0..self.frames).map(move |f| self.camera(f, &model))
    }
}

impl fmt::Display for CameraPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            PathKind::Orbit { distance_radii } => {
                write!(f, "orbit:{distance_radii},{}", self.frames)?
            }
            PathKind::Fly { distance_radii } => write!(f, "fly:{distance_radii},{}", self.frames)?,
            PathKind::Approach {
                far_radii,
                near_radii,
            } => write!(f, "approach:{far_radii},{near_radii},{}", self.frames)?,
        }
        if self.up == UpAxis::Z {
            write!(f, ",axis=z")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> ModelFrame {
        ModelFrame {
            center: Vec3::new(1.0, 2.0, 3.0),
            radius: 2.0,
        }
    }

    #[test]
    fn parses_specs_and_round_trips() {
        for spec in [
            "orbit:2.5,120",
            "approach:6,1.2,60",
            "orbit:3,90,axis=z",
            "approach:1.5,4,10",
            "fly:1.2,240",
        ] {
            let path = CameraPath::parse(spec).unwrap();
            assert_eq!(path.to_string(), spec);
        }
        let p = CameraPath::parse("approach:6,1.2,60,axis=z").unwrap();
        assert_eq!(
            p.kind,
            PathKind::Approach {
                far_radii: 6.0,
                near_radii: 1.2
            }
        );
        assert_eq!((p.frames, p.up), (60, UpAxis::Z));
    }

    #[test]
    fn bad_specs_get_clear_errors() {
        let err = |s: &str| CameraPath::parse(s).unwrap_err();
        assert!(matches!(err("spiral:1,2"), PathError::UnknownKind(_)));
        assert!(matches!(err("orbit"), PathError::UnknownKind(_)));
        assert!(matches!(
            err("orbit:2"),
            PathError::WrongArity { kind: "orbit", .. }
        ));
        assert!(matches!(
            err("approach:2,1"),
            PathError::WrongArity {
                kind: "approach",
                ..
            }
        ));
        assert!(matches!(
            err("orbit:-1,10"),
            PathError::BadNumber { what: "DIST", .. }
        ));
        assert!(matches!(
            err("orbit:nan,10"),
            PathError::BadNumber { what: "DIST", .. }
        ));
        assert!(matches!(
            err("orbit:2,0"),
            PathError::BadNumber { what: "FRAMES", .. }
        ));
        assert!(matches!(
            err("orbit:2,1.5"),
            PathError::BadNumber { what: "FRAMES", .. }
        ));
        assert!(matches!(
            err("orbit:2,10,axis=x"),
            PathError::BadOption { .. }
        ));
        assert!(matches!(
            err("fly:1.2"),
            PathError::WrongArity { kind: "fly", .. }
        ));
        assert!(
            err("approach:x,1,3")
                .to_string()
                .contains("FAR \"x\" is not a positive number")
        );
    }

    #[test]
    fn orbit_keeps_distance_and_turns_horizontally() {
        let m = frame();
        let path = CameraPath::parse("orbit:2.5,8").unwrap();
        let eyes: Vec<Vec3> = path.cameras(&m).map(|c| Vec3::from(c.eye)).collect();
        assert_eq!(eyes.len(), 8);
        for (i, eye) in eyes.iter().enumerate() {
            let offset = *eye - m.center;
            assert!((offset.length() - 5.0).abs() < 1e-4, "frame {i}");
            assert!(
                offset.y.abs() < 1e-4,
                "frame {i} leaves the horizontal plane"
            );
        }
        // A quarter turn after two of eight frames; half a turn after four.
        assert!(((eyes[2] - m.center).normalize().dot(Vec3::X)).abs() > 0.999);
        assert!(((eyes[4] - m.center).normalize() + Vec3::Z).length() < 1e-4);
        let z_up = CameraPath::parse("orbit:2,4,axis=z").unwrap();
        assert!(
            z_up.cameras(&m)
                .all(|c| (c.eye[2] - m.center.z).abs() < 1e-4)
        );
        assert!(z_up.cameras(&m).all(|c| c.up == [0.0, 0.0, 1.0]));
    }

    /// A fly-through keeps the orbit's eye but looks ahead and inward: toward the model's
    /// surface ahead, not its centre, with the target inside the model's sphere.
    #[test]
    fn fly_looks_ahead_along_its_circle() {
        let m = frame();
        let fly = CameraPath::parse("fly:1.2,12").unwrap();
        let orbit = CameraPath::parse("orbit:1.2,12").unwrap();
        for (f, o) in fly.cameras(&m).zip(orbit.cameras(&m)) {
            assert_eq!(f.eye, o.eye);
            let eye = Vec3::from(f.eye);
            let target = Vec3::from(f.target);
            assert!(((target - m.center).length() - FLY_TARGET_RADII * m.radius).abs() < 1e-4);
            let to_centre = (m.center - eye).normalize();
            let look = (target - eye).normalize();
            let angle = to_centre.dot(look).clamp(-1.0, 1.0).acos();
            assert!(
                angle > 0.3 && angle < 1.2,
                "looks {angle} rad off the centre"
            );
            // Ahead: toward the next frame's side of the circle.
            let next = Vec3::from(orbit.camera(1, &m).eye) - Vec3::from(orbit.camera(0, &m).eye);
            let first = fly.camera(0, &m);
            assert!((Vec3::from(first.target) - Vec3::from(first.eye)).dot(next) > 0.0);
        }
    }

    #[test]
    fn approach_moves_straight_toward_the_centre() {
        let m = frame();
        let path = CameraPath::parse("approach:6,1,11").unwrap();
        let cams: Vec<Camera> = path.cameras(&m).collect();
        let dist = |c: &Camera| (Vec3::from(c.eye) - m.center).length() / m.radius;
        assert!((dist(&cams[0]) - 6.0).abs() < 1e-4);
        assert!((dist(&cams[10]) - 1.0).abs() < 1e-4);
        assert!(cams.windows(2).all(|w| dist(&w[1]) < dist(&w[0])));
        let dir0 = (Vec3::from(cams[0].eye) - m.center).normalize();
        assert!(
            cams.iter()
                .all(|c| (Vec3::from(c.eye) - m.center).normalize().dot(dir0) > 0.9999)
        );
        for c in &cams {
            assert!(c.near > 0.0 && c.near < c.far && c.target == m.center.to_array());
        }
    }
}
