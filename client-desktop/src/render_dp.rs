//! The differential-point half of `cas-desktop render`: the converged cut's DPs drawn by the
//! DP renderer (GPU on any adapter, lavapipe included; the software rasteriser with `--backend
//! software` or when no adapter exists) as the chosen §5.1/§6.1 primitive.

use std::time::Instant;

use anyhow::Context;
use cas_client::render::RenderedImage;
use cas_client::render::dp::{DpHeadless, DpPrimitive, DpRenderSettings, DpSoftwareRenderer};
use cas_client::session::ClientSession;
use cas_protocol::msg::Camera;
use clap::ValueEnum;

/// `--dp-primitive`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DpPrimitiveArg {
    /// The DP's rectangle with the per-pixel normal of eq. 5.3.
    Differential,
    /// The rectangle with its flat normal.
    FlatRectangle,
    /// View-parallel square splat of the bounding ball.
    Square,
    /// View-parallel rectangle around the projected bounding disc.
    Rectangle,
    /// Elliptical splat: the projected bounding disc.
    Ellipse,
}

impl From<DpPrimitiveArg> for DpPrimitive {
    fn from(a: DpPrimitiveArg) -> Self {
        match a {
            DpPrimitiveArg::Differential => DpPrimitive::Differential,
            DpPrimitiveArg::FlatRectangle => DpPrimitive::FlatRectangle,
            DpPrimitiveArg::Square => DpPrimitive::Square,
            DpPrimitiveArg::Rectangle => DpPrimitive::Rectangle,
            DpPrimitiveArg::Ellipse => DpPrimitive::Ellipse,
        }
    }
}

/// What the DP frame drew.
pub struct DpRendered {
    pub image: RenderedImage,
    pub device: String,
    pub dps: u64,
    pub drawn: u64,
    pub uploaded_bytes: u64,
    pub render_s: f64,
    /// Mean over `frames` more frames, when asked for.
    pub frame_ms: Option<f64>,
}

enum Painter {
    Gpu(Box<DpHeadless>),
    Software(DpSoftwareRenderer),
}

/// Draws `session`'s cut (a differential model) for `camera`.
pub fn render(
    session: &ClientSession,
    camera: &Camera,
    size: [u32; 2],
    software: bool,
    primitive: DpPrimitive,
    frames: u32,
) -> anyhow::Result<DpRendered> {
    let (dps, colors) = session.cut_dp_arrays();
    let settings = DpRenderSettings {
        primitive,
        ..DpRenderSettings::default()
    };
    let mut painter = if software {
        Painter::Software(DpSoftwareRenderer::new(4))
    } else {
        match DpHeadless::new(None) {
            Ok(g) => Painter::Gpu(Box::new(g)),
            Err(e) => {
                tracing::warn!("{e}; falling back to the software rasteriser");
                Painter::Software(DpSoftwareRenderer::new(4))
            }
        }
    };
    let device = match &painter {
        Painter::Gpu(g) => g.context.describe(),
        Painter::Software(_) => "software rasteriser".to_owned(),
    };
    let draw = |painter: &mut Painter| -> anyhow::Result<_> {
        Ok(match painter {
            Painter::Gpu(g) => g.render_image(camera, size, &settings)?,
            Painter::Software(s) => s.render(camera, size, &settings),
        })
    };
    match &mut painter {
        Painter::Gpu(g) => g.renderer.set_dps(&dps, colors.as_deref()),
        Painter::Software(s) => s.set_dps(&dps, colors.as_deref()),
    }
    .context("storing the cut's DPs")?;
    let t = Instant::now();
    let (image, stats) = draw(&mut painter)?;
    let render_s = t.elapsed().as_secs_f64();
    let frame_ms = if frames > 0 {
        let t = Instant::now();
        for _ in 0..frames {
            draw(&mut painter)?;
        }
        Some(t.elapsed().as_secs_f64() * 1e3 / f64::from(frames))
    } else {
        None
    };
    Ok(DpRendered {
        image,
        device,
        dps: stats.dps,
        drawn: stats.drawn,
        uploaded_bytes: stats.uploaded_bytes,
        render_s,
        frame_ms,
    })
}
