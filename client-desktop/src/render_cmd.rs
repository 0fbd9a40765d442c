//! `cas-desktop render`: an offscreen render with no window. Connects to the server, opens a
//! model, reports one camera until the cut has converged (an Update with `converged` and no
//! ops), then renders the cut with the chosen backend (GPU generation, CPU generation, or the
//! software rasteriser — also the fallback when no adapter exists) and writes a PNG and,
//! with `--json`, the stats on stdout.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use cas_client::app::stream::StreamClient;
use cas_client::render::SoftwareRenderer;
use cas_client::render::headless::{Backend, HeadlessRenderer};
use cas_client::render::orbit::{OrbitCamera, UpAxis};
use cas_client::render::shading::model_light_direction;
use cas_client::render::software::shadowed_fraction;
use cas_client::render::sync::sync_store;
use cas_client::render::{RenderMode, RenderSettings, Sampling};
use cas_client::session::ClientSession;
use cas_protocol::msg::{Camera, LightRequest, LightSource, ShadowKind};
use clap::{Args, ValueEnum};
use glam::Vec3;
use serde::Serialize;

use crate::render_dp::{self, DpPrimitiveArg};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    Gpu,
    Cpu,
    Software,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ShadowsArg {
    Hard,
    Soft,
    Off,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    Points,
    Means,
    Squares,
    Ellipses,
    Ellipsoids,
}

/// Render a model offscreen once its cut has converged, and write a PNG.
#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// Server address: tcp://HOST:PORT, HOST:PORT or ws://HOST:PORT/ws.
    #[arg(long)]
    pub server: String,
    /// Model name (as listed in Welcome).
    #[arg(long)]
    pub model: String,
    /// EYE,TARGET,UP as nine comma-separated numbers, model-local; default: fitted in view.
    #[arg(long, value_name = "EX,EY,EZ,TX,TY,TZ,UX,UY,UZ")]
    pub camera: Option<String>,
    /// Image size, WxH pixels.
    #[arg(long, default_value = "1024x1024")]
    pub size: String,
    #[arg(long)]
    pub out: PathBuf,
    /// Print the stats as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[arg(long, value_enum, default_value = "gpu")]
    pub backend: BackendArg,
    #[arg(long, value_enum, default_value = "points")]
    pub mode: ModeArg,
    /// Pseudo-random instead of quasi-random sampling.
    #[arg(long)]
    pub pseudo: bool,
    /// Unlit: raw colours.
    #[arg(long)]
    pub unlit: bool,
    /// Up axis of the fitted camera (default: guessed from the bounding box).
    #[arg(long)]
    pub up: Option<char>,
    /// Render this many more frames of the converged cut and report the mean frame time.
    #[arg(long, default_value_t = 0)]
    pub frames: u32,
    /// Give up waiting for convergence after this many seconds.
    #[arg(long, default_value_t = 120)]
    pub timeout_s: u64,
    /// Differential-point models: the primitive each DP is drawn as (§5.1, §6.1).
    #[arg(long, value_enum, default_value = "differential")]
    pub dp_primitive: DpPrimitiveArg,
    /// Shadows from a point light at X,Y,Z (model coordinates), with a radius for soft
    /// shadows; the server computes them (thesis ch. 7).
    #[arg(long, value_name = "X,Y,Z[,RADIUS]", value_parser = cas_protocol::msg::parse_light_values, allow_hyphen_values = true, conflicts_with = "sun")]
    pub light: Option<[f32; 4]>,
    /// Shadows from a directional light toward DX,DY,DZ, with an angular radius in radians
    /// for soft shadows.
    #[arg(long, value_name = "DX,DY,DZ[,RADIANS]", value_parser = cas_protocol::msg::parse_light_values, allow_hyphen_values = true)]
    pub sun: Option<[f32; 4]>,
    /// Hard or soft shadows from `--light`/`--sun` (default hard when a light is given).
    #[arg(long, value_enum)]
    pub shadows: Option<ShadowsArg>,
}

impl RenderArgs {
    /// The light asked for, if shadows are on.
    pub fn light_request(&self) -> anyhow::Result<Option<LightRequest>> {
        let source = match (self.light, self.sun) {
            (Some(v), _) => Some(LightSource::from_values(v, false)),
            (None, Some(v)) => Some(LightSource::from_values(v, true)),
            (None, None) => None,
        };
        let shadows = self.shadows.map(|s| match s {
            ShadowsArg::Hard => Some(ShadowKind::Hard),
            ShadowsArg::Soft => Some(ShadowKind::Soft),
            ShadowsArg::Off => None,
        });
        LightRequest::from_options(source, shadows).map_err(|_| {
            anyhow::anyhow!("--shadows needs --light X,Y,Z[,RADIUS] or --sun DX,DY,DZ[,RADIANS]")
        })
    }
}

#[derive(Debug, Serialize)]
pub struct RenderReport {
    pub model: String,
    pub server: String,
    pub size: [u32; 2],
    pub camera: Camera,
    pub backend: String,
    pub device: String,
    pub views_sent: u32,
    pub updates: u64,
    pub splits: u64,
    pub merges: u64,
    pub payload_bytes: u64,
    pub bytes_received: u64,
    pub bytes_sent: u64,
    pub converge_s: f64,
    pub cut_len: usize,
    pub nodes_drawn: u64,
    pub visible_nodes: Option<u64>,
    pub generated_points: Option<u64>,
    pub uploaded_node_bytes: u64,
    pub uploaded_point_bytes: u64,
    pub render_s: f64,
    /// Mean over `--frames` repeated frames (render + read-back), when asked for.
    pub frame_ms: Option<f64>,
    pub covered_pixels: usize,
    /// With shadows: the share of covered pixels whose light visibility is below ½.
    pub shadowed_fraction: Option<f64>,
    /// With shadows: seconds from converged to every cut node's final visibility.
    pub shadows_s: Option<f64>,
    pub out: PathBuf,
}

/// Nine numbers → a camera with the fitted camera's field of view and clip planes scaled to
/// the model.
pub fn parse_camera(s: &str, scene_radius: f32) -> anyhow::Result<Camera> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()?;
    let [ex, ey, ez, tx, ty, tz, ux, uy, uz] = v[..] else {
        bail!("--camera takes nine numbers, got {}", v.len());
    };
    let (eye, target) = (Vec3::new(ex, ey, ez), Vec3::new(tx, ty, tz));
    let distance = (eye - target).length();
    Ok(Camera {
        eye: eye.into(),
        target: target.into(),
        up: [ux, uy, uz],
        fov_y_rad: std::f32::consts::FRAC_PI_4,
        near: (1e-3 * distance).max(1e-5 * scene_radius),
        far: distance + 2.0 * scene_radius,
    })
}

pub fn run(args: &RenderArgs) -> anyhow::Result<RenderReport> {
    let size = cas_client::cli::parse_size(&args.size).map_err(anyhow::Error::msg)?;
    let mut client = StreamClient::connect(&args.server, "cas-desktop render")?;
    let info = client.open(&args.model)?.clone();
    let (lo, hi) = (
        Vec3::from(info.codec.quant.bbox_min),
        Vec3::from(info.codec.quant.bbox_max),
    );
    let up = match args.up {
        Some('y' | 'Y') => UpAxis::Y,
        Some('z' | 'Z') => UpAxis::Z,
        Some(c) => bail!("--up takes y or z, not {c}"),
        None => UpAxis::for_model(&info),
    };
    let fitted = OrbitCamera::fit(lo, hi, up);
    let camera = match &args.camera {
        Some(s) => parse_camera(s, fitted.scene_radius)?,
        None => fitted.camera(),
    };
    let light = args.light_request()?;
    if light.is_some() {
        client.set_light(light);
    }
    let started = Instant::now();
    let timeout = Duration::from_secs(args.timeout_s);
    let views_sent = client.converge(&camera, size, None, timeout)?;
    let converge_s = started.elapsed().as_secs_f64();
    let shadows_s = match light {
        Some(_) => {
            let t = Instant::now();
            client.wait_shadows(timeout)?;
            Some(t.elapsed().as_secs_f64())
        }
        None => None,
    };
    let session = client.session().context("no session")?;
    let drawn = if session.is_differential() {
        draw_dp(args, session, &camera, size)?
    } else {
        draw_points(args, session, &camera, size, light.map(|l| l.source))?
    };
    Ok(RenderReport {
        model: info.name.clone(),
        server: args.server.clone(),
        size,
        camera,
        backend: drawn.backend,
        device: drawn.device,
        views_sent,
        updates: client.stats.updates,
        splits: client.stats.splits,
        merges: client.stats.merges,
        payload_bytes: client.stats.payload_bytes,
        bytes_received: client.bytes_in(),
        bytes_sent: client.bytes_out(),
        converge_s,
        cut_len: session.cut_len(),
        nodes_drawn: drawn.nodes_drawn,
        visible_nodes: drawn.visible_nodes,
        generated_points: drawn.generated_points,
        uploaded_node_bytes: drawn.uploaded_node_bytes,
        uploaded_point_bytes: drawn.uploaded_point_bytes,
        render_s: drawn.render_s,
        frame_ms: drawn.frame_ms,
        covered_pixels: drawn.covered_pixels,
        shadowed_fraction: drawn.shadowed_fraction,
        shadows_s,
        out: args.out.clone(),
    })
}

/// What one renderer drew, for the report.
struct Drawn {
    backend: String,
    device: String,
    nodes_drawn: u64,
    visible_nodes: Option<u64>,
    generated_points: Option<u64>,
    uploaded_node_bytes: u64,
    uploaded_point_bytes: u64,
    render_s: f64,
    frame_ms: Option<f64>,
    covered_pixels: usize,
    shadowed_fraction: Option<f64>,
}

/// Differential points: the DP renderer (or its software rasteriser), image saved.
fn draw_dp(
    args: &RenderArgs,
    session: &ClientSession,
    camera: &Camera,
    size: [u32; 2],
) -> anyhow::Result<Drawn> {
    let software = args.backend == BackendArg::Software;
    let dp = render_dp::render(
        session,
        camera,
        size,
        software,
        args.dp_primitive.into(),
        args.frames,
    )?;
    dp.image.save_png(&args.out)?;
    Ok(Drawn {
        backend: if software { "software" } else { "gpu" }.to_owned(),
        device: dp.device,
        nodes_drawn: dp.drawn,
        visible_nodes: Some(dp.dps),
        generated_points: None,
        uploaded_node_bytes: dp.uploaded_bytes,
        uploaded_point_bytes: 0,
        render_s: dp.render_s,
        frame_ms: dp.frame_ms,
        covered_pixels: dp.image.covered_pixels(),
        shadowed_fraction: None,
    })
}

/// Statistical points: the headless point renderer, image saved.
fn draw_points(
    args: &RenderArgs,
    session: &ClientSession,
    camera: &Camera,
    size: [u32; 2],
    light: Option<LightSource>,
) -> anyhow::Result<Drawn> {
    let backend = match args.backend {
        BackendArg::Gpu => Backend::Gpu,
        BackendArg::Cpu => Backend::Cpu,
        BackendArg::Software => Backend::Software,
    };
    let mut renderer = match HeadlessRenderer::new(backend) {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!("{e}; falling back to the software rasteriser");
            HeadlessRenderer::new(Backend::Software)?
        }
    };
    let synced = sync_store(renderer.nodes(), session);
    if let Some((id, why)) = synced.failed.first() {
        tracing::warn!(
            "{} nodes not drawn (first: {id:?}: {why})",
            synced.failed.len()
        );
    }
    let settings = RenderSettings {
        mode: match args.mode {
            ModeArg::Points => RenderMode::Points,
            ModeArg::Means => RenderMode::NodeMeans,
            ModeArg::Squares => RenderMode::SquareSplats,
            ModeArg::Ellipses => RenderMode::EllipticalSplats,
            ModeArg::Ellipsoids => RenderMode::Ellipsoids,
        },
        sampling: if args.pseudo {
            Sampling::Pseudo
        } else {
            Sampling::Quasi
        },
        shading: cas_client::render::Shading {
            lit: !args.unlit,
            // Shadows are for a light fixed to the model: shade from that light.
            light_dir_model: light.map(|l| model_light_direction(&l, session.info())),
            ..Default::default()
        },
        ..RenderSettings::default()
    };
    let t = Instant::now();
    let (image, stats) = renderer.render_image(camera, size, &settings)?;
    let render_s = t.elapsed().as_secs_f64();
    image.save_png(&args.out)?;
    let frame_ms = if args.frames > 0 {
        let t = Instant::now();
        for _ in 0..args.frames {
            renderer.render_image(camera, size, &settings)?;
        }
        Some(t.elapsed().as_secs_f64() * 1e3 / f64::from(args.frames))
    } else {
        None
    };
    let shadowed_fraction = light.map(|_| {
        let mut software = SoftwareRenderer::new();
        sync_store(software.nodes(), session);
        shadowed_fraction(&software.visibility_image(camera, size, &settings))
    });
    Ok(Drawn {
        shadowed_fraction,
        backend: format!("{:?}", args.backend).to_lowercase(),
        device: renderer.describe(),
        nodes_drawn: stats.nodes,
        visible_nodes: stats.visible_nodes,
        generated_points: stats.generated_points,
        uploaded_node_bytes: stats.uploaded_node_bytes,
        uploaded_point_bytes: stats.uploaded_point_bytes,
        render_s,
        frame_ms,
        covered_pixels: image.covered_pixels(),
    })
}

/// Runs the subcommand and prints its report.
pub fn main(args: &RenderArgs) -> anyhow::Result<()> {
    let report = run(args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let drawn = match report.generated_points {
            Some(points) => format!("{points} points"),
            None => format!("{} differential points drawn", report.nodes_drawn),
        };
        eprintln!(
            "{}: {} nodes, {drawn}, {:.2} s to converge, {:.3} s to render on {} -> {}",
            report.model,
            report.cut_len,
            report.converge_s,
            report.render_s,
            report.device,
            report.out.display()
        );
    }
    Ok(())
}
