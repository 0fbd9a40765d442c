//! Server-side shadows (thesis ch. 7): the light a client asks for, and the visibility the
//! server streams back, one byte per node of the client's cut.

use serde::{Deserialize, Serialize};

use crate::node_id::NodeId;

/// A light in model-local coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LightSource {
    /// A spherical light; `radius` 0 is a point (hard shadows only).
    Point { position: [f32; 3], radius: f32 },
    /// A light at infinity toward `toward`, of angular radius `angular_radius_rad`.
    Directional {
        toward: [f32; 3],
        angular_radius_rad: f32,
    },
}

impl LightSource {
    /// Unit direction from `p` toward the light (model space), for shading.
    pub fn direction_from(&self, p: [f32; 3]) -> [f32; 3] {
        let d = match *self {
            LightSource::Point { position, .. } => {
                [position[0] - p[0], position[1] - p[1], position[2] - p[2]]
            }
            LightSource::Directional { toward, .. } => toward,
        };
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if len > 0.0 && len.is_finite() {
            [d[0] / len, d[1] / len, d[2] / len]
        } else {
            [0.0, 0.0, 1.0]
        }
    }
}

/// Hard (from the light's centre) or soft (the visible share of the light's area).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ShadowKind {
    Hard,
    Soft,
}

/// What `ClientMsg::SetLight` asks for.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightRequest {
    pub source: LightSource,
    pub shadows: ShadowKind,
}

/// Visibility of nodes of the client's cut from the light of SetLight `light_seq`. Values
/// of a node already sent may come again, refined: the server answers coarse nodes first and
/// gives a node its nearest computed ancestor's value until its own is ready.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadowUpdate {
    /// The `seq` of the SetLight this answers; a client drops updates of an older light.
    pub light_seq: u32,
    /// Strictly increasing ids (they travel as gaps, `super::id_list`).
    #[serde(with = "super::id_list")]
    pub nodes: Vec<NodeId>,
    /// One per node: the visible fraction of the light, 0 (shadowed) … 255 (lit).
    pub visibility: Vec<u8>,
    /// Every node of the cut now has its own final value for this light.
    pub complete: bool,
}

/// Parses a light's command-line form, `X,Y,Z` or `X,Y,Z,SIZE` (size 0 when left out).
pub fn parse_light_values(text: &str) -> Result<[f32; 4], String> {
    let values = text
        .split(',')
        .map(|v| v.trim().parse::<f32>().map_err(|e| format!("{v:?}: {e}")))
        .collect::<Result<Vec<_>, _>>()?;
    match values.as_slice() {
        [x, y, z] => Ok([*x, *y, *z, 0.0]),
        [x, y, z, r] => Ok([*x, *y, *z, *r]),
        _ => Err(format!(
            "expected 3 or 4 comma-separated numbers, got {}",
            values.len()
        )),
    }
}

impl LightSource {
    /// From the command line's `--light X,Y,Z[,RADIUS]` (point) or `--sun DX,DY,DZ[,RADIANS]`.
    pub fn from_values(values: [f32; 4], directional: bool) -> Self {
        let [x, y, z, size] = values;
        if directional {
            LightSource::Directional {
                toward: [x, y, z],
                angular_radius_rad: size,
            }
        } else {
            LightSource::Point {
                position: [x, y, z],
                radius: size,
            }
        }
    }
}

/// Shadows asked for without a light to cast them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("shadows need a light")]
pub struct NoLightSource;

impl LightRequest {
    /// What a command line or URL asks for: a light `source` if given, and `shadows` if
    /// given (`Some(None)`: off). A light alone casts hard shadows.
    pub fn from_options(
        source: Option<LightSource>,
        shadows: Option<Option<ShadowKind>>,
    ) -> Result<Option<Self>, NoLightSource> {
        match (source, shadows) {
            (_, Some(None)) | (None, None) => Ok(None),
            (None, Some(Some(_))) => Err(NoLightSource),
            (Some(source), kind) => Ok(Some(LightRequest {
                source,
                shadows: kind.flatten().unwrap_or(ShadowKind::Hard),
            })),
        }
    }
}

/// Visibility as a byte, and back.
pub fn visibility_byte(fraction: f32) -> u8 {
    (fraction.clamp(0.0, 1.0) * 255.0).round() as u8
}

pub fn visibility_fraction(byte: u8) -> f32 {
    f32::from(byte) / 255.0
}

/// Why a [`ShadowUpdate`] cannot be applied.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ShadowUpdateError {
    #[error("{nodes} node ids for {values} visibility values")]
    LengthMismatch { nodes: usize, values: usize },
    #[error("node ids are not strictly increasing at {0:?}")]
    Unsorted(NodeId),
}

impl ShadowUpdate {
    /// The update's structural checks (ids sorted and unique, one value each).
    pub fn check(&self) -> Result<(), ShadowUpdateError> {
        if self.nodes.len() != self.visibility.len() {
            return Err(ShadowUpdateError::LengthMismatch {
                nodes: self.nodes.len(),
                values: self.visibility.len(),
            });
        }
        if let Some(w) = self.nodes.windows(2).find(|w| w[1] <= w[0]) {
            return Err(ShadowUpdateError::Unsorted(w[1]));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shadow_updates_are_checked_and_visibility_bytes_round() {
        let ok = ShadowUpdate {
            light_seq: 1,
            nodes: vec![NodeId(1), NodeId(5)],
            visibility: vec![0, 255],
            complete: false,
        };
        assert_eq!(ok.check(), Ok(()));
        let short = ShadowUpdate {
            visibility: vec![1],
            ..ok.clone()
        };
        assert!(matches!(
            short.check(),
            Err(ShadowUpdateError::LengthMismatch { .. })
        ));
        let repeated = ShadowUpdate {
            nodes: vec![NodeId(5), NodeId(5)],
            ..ok
        };
        assert_eq!(
            repeated.check(),
            Err(ShadowUpdateError::Unsorted(NodeId(5)))
        );
        assert_eq!(visibility_byte(1.0), 255);
        assert_eq!(visibility_byte(0.0), 0);
        assert_eq!(visibility_byte(f32::NAN.max(2.0)), 255);
        assert_eq!(visibility_byte(-1.0), 0);
        assert!((visibility_fraction(visibility_byte(0.5)) - 0.5).abs() < 1.0 / 255.0);
        assert_eq!(parse_light_values("1,2,3"), Ok([1.0, 2.0, 3.0, 0.0]));
        assert_eq!(
            parse_light_values(" -1, 2,3 ,0.5"),
            Ok([-1.0, 2.0, 3.0, 0.5])
        );
        assert!(parse_light_values("1,2").is_err());
        assert!(parse_light_values("1,x,3").is_err());
        let d = LightSource::Point {
            position: [0.0, 2.0, 0.0],
            radius: 0.0,
        }
        .direction_from([0.0, 0.0, 0.0]);
        assert_eq!(d, [0.0, 1.0, 0.0]);
    }
}
