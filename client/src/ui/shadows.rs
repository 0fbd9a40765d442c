//! The light control both front ends show: server-computed shadows (thesis ch. 7) from a sun
//! set by azimuth and elevation about the model's up axis (sliders, or shift-drag in the
//! view), hard or soft, and a button that puts the camera at the sun (Fig 7.5c). A change is
//! handed to the stream, which sends at most `live::LIGHTS_PER_SECOND` of them while the sun
//! moves.

use cas_protocol::msg::{LightRequest, LightSource, ShadowKind};
use egui::Slider;

use crate::render::orbit::{OrbitCamera, UpAxis};

/// Radians of sun per pixel of shift-drag (the orbit's rate).
const DRAG_RAD_PER_PX: f32 = 0.008;
/// The azimuth and elevation sliders' ranges.
const AZIMUTH_MAX_RAD: f32 = 3.1;
const ELEVATION_MAX_RAD: f32 = 1.5;

/// What the control asked for this frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ShadowAction {
    /// The light to ask for changed.
    pub light_changed: bool,
    /// "view from the sun" was pressed.
    pub view_from_light: bool,
}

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
        let toward = self.sun_direction(up).to_array();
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
    /// Moves the sun by a shift-drag of `delta_px` (right: the sun goes round to the right,
    /// up: it rises); true when it moved (only while shadows are on).
    pub fn drag(&mut self, delta_px: egui::Vec2) -> bool {
        if !self.on || delta_px == egui::Vec2::ZERO {
            return false;
        }
        let wrap = |a: f32| {
            (a + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
        };
        self.azimuth_rad = wrap(self.azimuth_rad + delta_px.x * DRAG_RAD_PER_PX)
            .clamp(-AZIMUTH_MAX_RAD, AZIMUTH_MAX_RAD);
        self.elevation_rad = (self.elevation_rad - delta_px.y * DRAG_RAD_PER_PX)
            .clamp(-ELEVATION_MAX_RAD, ELEVATION_MAX_RAD);
        true
    }

    /// Turns `orbit` about its target to look from the sun (the view in which nothing drawn
    /// is in shadow: a check of the computed visibility).
    pub fn view_from_light(&self, orbit: &mut OrbitCamera) {
        orbit.look_from(self.sun_direction(orbit.up));
    }

    /// Unit vector toward the sun, model coordinates.
    fn sun_direction(&self, up: UpAxis) -> glam::Vec3 {
        let (sa, ca) = self.azimuth_rad.sin_cos();
        let (se, ce) = self.elevation_rad.sin_cos();
        match up {
            UpAxis::Y => glam::Vec3::new(sa * ce, se, ca * ce),
            UpAxis::Z => glam::Vec3::new(sa * ce, ca * ce, se),
        }
    }

    /// The light to ask for and the model-space direction to shade from (both `None`: off).
    pub fn light(&self, up: UpAxis) -> (Option<LightRequest>, Option<glam::Vec3>) {
        let light = self.request(up);
        let direction = light.map(|l| glam::Vec3::from(l.source.direction_from([0.0; 3])));
        (light, direction)
    }
}

/// The control.
pub fn shadow_settings(ui: &mut egui::Ui, c: &mut ShadowControls) -> ShadowAction {
    let before = *c;
    let mut view_from_light = false;
    ui.heading("shadows");
    ui.checkbox(&mut c.on, "shadows from a sun (computed by the server)");
    ui.add_enabled_ui(c.on, |ui| {
        ui.horizontal(|ui| {
            ui.selectable_value(&mut c.soft, false, "hard");
            ui.selectable_value(&mut c.soft, true, "soft");
        });
        ui.add(
            Slider::new(&mut c.azimuth_rad, -AZIMUTH_MAX_RAD..=AZIMUTH_MAX_RAD).text("sun azimuth"),
        );
        ui.add(
            Slider::new(&mut c.elevation_rad, -ELEVATION_MAX_RAD..=ELEVATION_MAX_RAD)
                .text("sun elevation"),
        );
        ui.add_enabled(
            c.soft,
            Slider::new(&mut c.radius_rad, 0.005..=0.3).text("sun radius (rad)"),
        );
        ui.label("shift-drag in the view moves the sun");
        view_from_light = ui.button("view from the sun").clicked();
    });
    ShadowAction {
        light_changed: *c != before,
        view_from_light,
    }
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

    #[test]
    fn dragging_moves_the_sun_only_while_shadows_are_on_and_within_the_sliders() {
        let mut c = ShadowControls::default();
        assert!(!c.drag(egui::vec2(50.0, 0.0)), "off: nothing moves");
        assert_eq!(c, ShadowControls::default());
        c.on = true;
        assert!(!c.drag(egui::Vec2::ZERO));
        let before = c;
        assert!(c.drag(egui::vec2(50.0, -20.0)));
        assert!((c.azimuth_rad - (before.azimuth_rad + 0.4)).abs() < 1e-5);
        assert!(
            c.elevation_rad > before.elevation_rad,
            "dragging up raises the sun"
        );
        c.drag(egui::vec2(0.0, -1e4));
        assert_eq!(c.elevation_rad, ELEVATION_MAX_RAD);
        c.azimuth_rad = 3.0;
        c.drag(egui::vec2(50.0, 0.0));
        assert!(
            c.azimuth_rad.abs() <= AZIMUTH_MAX_RAD,
            "wraps round: {}",
            c.azimuth_rad
        );
        assert!(
            c.azimuth_rad < 0.0,
            "past π it comes round from −π: {}",
            c.azimuth_rad
        );
    }

    #[test]
    fn view_from_the_sun_puts_the_eye_toward_the_light() {
        for up in [UpAxis::Y, UpAxis::Z] {
            let c = ShadowControls {
                on: true,
                azimuth_rad: -2.0,
                elevation_rad: 0.7,
                ..ShadowControls::default()
            };
            let mut orbit = OrbitCamera::fit(glam::Vec3::splat(-1.0), glam::Vec3::splat(1.0), up);
            c.view_from_light(&mut orbit);
            let LightSource::Directional { toward, .. } = c.request(up).expect("light").source
            else {
                panic!("directional");
            };
            let toward = glam::Vec3::from(toward);
            assert!(
                orbit.direction().dot(toward) > 0.9999,
                "{up:?}: {:?} {toward:?}",
                orbit.direction()
            );
        }
    }

    /// The button is there (and only while shadows are on, where it acts).
    #[test]
    fn the_control_offers_the_view_from_the_sun() {
        fn texts(c: &mut ShadowControls) -> Vec<String> {
            let mut action = ShadowAction::default();
            let texts = crate::test_fixtures::drawn_texts(|ui| action = shadow_settings(ui, c));
            assert_eq!(action, ShadowAction::default(), "nothing pressed");
            texts
        }
        let mut c = ShadowControls {
            on: true,
            ..ShadowControls::default()
        };
        assert!(texts(&mut c).iter().any(|t| t == "view from the sun"));
    }
}
