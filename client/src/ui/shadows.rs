//! The light control both front ends show: server-computed shadows (thesis ch. 7) from a sun
//! set by azimuth and elevation about the model's up axis, hard or soft. A change is handed
//! to the stream, which sends at most `live::LIGHTS_PER_SECOND` of them while a slider drags.

use cas_protocol::msg::{LightRequest, LightSource, ShadowKind};
use egui::Slider;

use crate::render::orbit::UpAxis;

/// What the user set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowControls {
    pub on: bool,
    pub soft: bool,
    pub azimuth_rad: f32,
    pub elevation_rad: f32,
    /// The sun's angular radius (soft shadows).
    pub radius_rad: f32,
}

impl Default for ShadowControls {
    fn default() -> Self {
        Self {
            on: false,
            soft: false,
            azimuth_rad: 0.6,
            elevation_rad: 0.9,
            radius_rad: 0.05,
        }
    }
}

impl ShadowControls {
    /// The light to ask for (`None`: off), in model coordinates.
    pub fn request(&self, up: UpAxis) -> Option<LightRequest> {
        if !self.on {
            return None;
        }
        let (sa, ca) = self.azimuth_rad.sin_cos();
        let (se, ce) = self.elevation_rad.sin_cos();
        let toward = match up {
            UpAxis::Y => [sa * ce, se, ca * ce],
            UpAxis::Z => [sa * ce, ca * ce, se],
        };
        Some(LightRequest {
            source: LightSource::Directional {
                toward,
                angular_radius_rad: if self.soft { self.radius_rad } else { 0.0 },
            },
            shadows: if self.soft {
                ShadowKind::Soft
            } else {
                ShadowKind::Hard
            },
        })
    }
}

impl ShadowControls {
    /// The light to ask for and the model-space direction to shade from (both `None`: off).
    pub fn light(&self, up: UpAxis) -> (Option<LightRequest>, Option<glam::Vec3>) {
        let light = self.request(up);
        let direction = light.map(|l| glam::Vec3::from(l.source.direction_from([0.0; 3])));
        (light, direction)
    }
}

/// The control; true when the light changed.
pub fn shadow_settings(ui: &mut egui::Ui, c: &mut ShadowControls) -> bool {
    let before = *c;
    ui.heading("shadows");
    ui.checkbox(&mut c.on, "shadows from a sun (computed by the server)");
    ui.add_enabled_ui(c.on, |ui| {
        ui.horizontal(|ui| {
            ui.selectable_value(&mut c.soft, false, "hard");
            ui.selectable_value(&mut c.soft, true, "soft");
        });
        ui.add(Slider::new(&mut c.azimuth_rad, -3.1..=3.1).text("sun azimuth"));
        ui.add(Slider::new(&mut c.elevation_rad, -1.5..=1.5).text("sun elevation"));
        ui.add_enabled(
            c.soft,
            Slider::new(&mut c.radius_rad, 0.005..=0.3).text("sun radius (rad)"),
        );
    });
    *c != before
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_controls_give_a_unit_sun_about_the_up_axis() {
        let mut c = ShadowControls::default();
        assert_eq!(c.request(UpAxis::Y), None);
        c.on = true;
        c.elevation_rad = std::f32::consts::FRAC_PI_2;
        let Some(LightRequest {
            source:
                LightSource::Directional {
                    toward,
                    angular_radius_rad,
                },
            shadows,
        }) = c.request(UpAxis::Z)
        else {
            panic!("a directional light");
        };
        assert!((toward[2] - 1.0).abs() < 1e-6, "straight up z: {toward:?}");
        assert_eq!((angular_radius_rad, shadows), (0.0, ShadowKind::Hard));
        c.soft = true;
        let r = c.request(UpAxis::Y).expect("light");
        assert_eq!(r.shadows, ShadowKind::Soft);
        let LightSource::Directional {
            toward,
            angular_radius_rad,
        } = r.source
        else {
            panic!("directional");
        };
        assert!((toward[1] - 1.0).abs() < 1e-6, "straight up y: {toward:?}");
        assert_eq!(angular_radius_rad, c.radius_rad);
    }
}
