//! Settings widgets: statistical-point rendering (mode, generation path, sampling, sizes,
//! culling), Blinn–Phong shading with the movable light, differential-point primitives, the
//! up axis, and the streaming mode and byte budget.

use egui::Slider;

use crate::render::dp::{DpPrimitive, DpRenderSettings};
use crate::render::orbit::UpAxis;
use crate::render::{Generation, RenderMode, RenderSettings, Sampling, Shading};

/// Statistical points: render mode, the generation paths this device offers, sampling, sizes.
pub fn point_settings(ui: &mut egui::Ui, s: &mut RenderSettings, generations: &[Generation]) {
    ui.heading("view");
    egui::ComboBox::from_label("render")
        .selected_text(s.mode.label())
        .show_ui(ui, |ui| {
            for m in RenderMode::ALL {
                ui.selectable_value(&mut s.mode, m, m.label());
            }
        });
    if generations.len() > 1 {
        ui.horizontal_wrapped(|ui| {
            for &g in generations {
                ui.selectable_value(&mut s.generation, g, generation_label(g));
            }
        });
    }
    ui.horizontal(|ui| {
        ui.selectable_value(&mut s.sampling, Sampling::Quasi, "quasi");
        ui.selectable_value(&mut s.sampling, Sampling::Pseudo, "pseudo");
    });
    ui.add(Slider::new(&mut s.point_size_px, 0.5..=6.0).text("point px"));
    ui.add(Slider::new(&mut s.splat_scale, 0.5..=3.5).text("splat σ"));
    ui.checkbox(&mut s.backface_cull, "back-face culling");
}

pub fn generation_label(g: Generation) -> &'static str {
    match g {
        Generation::Gpu => "GPU generation",
        Generation::Cpu => "CPU generation",
        Generation::VertexPulling => "vertex pulling",
    }
}

/// Statistical points: the Blinn–Phong terms and the movable light.
pub fn shading_settings(ui: &mut egui::Ui, s: &mut Shading) {
    ui.heading("shading");
    ui.checkbox(&mut s.lit, "lit");
    ui.add(Slider::new(&mut s.ambient, 0.0..=1.0).text("ambient"));
    ui.add(Slider::new(&mut s.diffuse, 0.0..=1.0).text("diffuse"));
    ui.add(Slider::new(&mut s.specular, 0.0..=1.0).text("specular"));
    ui.add(Slider::new(&mut s.shininess, 1.0..=128.0).text("shininess"));
    let (mut az, mut el) = (
        s.light_dir_view.x.atan2(s.light_dir_view.z),
        s.light_dir_view.y.asin(),
    );
    let moved = ui
        .add(Slider::new(&mut az, -3.1..=3.1).text("light azimuth"))
        .changed()
        | ui.add(Slider::new(&mut el, -1.5..=1.5).text("light elevation"))
            .changed();
    if moved {
        s.light_dir_view = glam::Vec3::new(az.sin() * el.cos(), el.sin(), az.cos() * el.cos());
    }
}

/// Differential points: the primitive (§5.1, and the §6.1 splats to compare) and culling.
pub fn dp_settings(ui: &mut egui::Ui, s: &mut DpRenderSettings) {
    ui.heading("differential points");
    egui::ComboBox::from_label("primitive")
        .selected_text(s.primitive.label())
        .show_ui(ui, |ui| {
            for p in DpPrimitive::ALL {
                ui.selectable_value(&mut s.primitive, p, p.label());
            }
        });
    ui.checkbox(&mut s.backface_cull, "back-face culling");
}

/// The up axis; true when it changed (the caller refits the camera).
pub fn up_axis(ui: &mut egui::Ui, up: &mut UpAxis) -> bool {
    let before = *up;
    ui.horizontal(|ui| {
        ui.label("up axis");
        ui.selectable_value(up, UpAxis::Y, "y");
        ui.selectable_value(up, UpAxis::Z, "z");
    });
    *up != before
}

/// What the streaming section edits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StreamingSettings {
    /// On-demand refinement (inside a window dragged with ctrl) instead of view-dependent.
    pub on_demand: bool,
    pub budget_on: bool,
    pub budget_kib: u32,
}

impl Default for StreamingSettings {
    fn default() -> Self {
        StreamingSettings {
            on_demand: false,
            budget_on: false,
            budget_kib: 64,
        }
    }
}

impl StreamingSettings {
    /// The byte budget a View carries.
    pub fn budget_bytes(&self) -> Option<u32> {
        self.budget_on.then(|| self.budget_kib.saturating_mul(1024))
    }
}

/// Mode and byte budget; true when something changed (the next View must carry it).
pub fn streaming_settings(ui: &mut egui::Ui, s: &mut StreamingSettings) -> bool {
    ui.heading("streaming");
    let mut changed = ui
        .checkbox(&mut s.on_demand, "on-demand (ctrl-drag a window)")
        .changed();
    changed |= ui.checkbox(&mut s.budget_on, "byte budget").changed();
    if s.budget_on {
        changed |= ui
            .add(Slider::new(&mut s.budget_kib, 1..=4096).text("KiB / update"))
            .changed();
    }
    changed
}
