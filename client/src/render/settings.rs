//! What a frame looks like, independent of where it is drawn: render mode, where points are
//! generated, quasi- or pseudo-random sampling, point size, shading and light.

use glam::Vec3;

/// What is drawn for each node of the cut.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RenderMode {
    /// Generated points (§3.2.2–3.2.4), the thesis' renderer.
    #[default]
    Points,
    /// One point per node at μ_p (Fig 5.8a).
    NodeMeans,
    /// A screen-aligned square per node, `splat_scale`·σ_p¹ in radius.
    SquareSplats,
    /// An elliptical disc per node spanned by `splat_scale`·σ_p¹ f_p¹, `splat_scale`·σ_p² f_p²
    /// (§6.2.1's splatting comparison; opaque discs, no Gaussian blending).
    EllipticalSplats,
    /// The ellipsoid at γσ_p (Fig 2.3, 3.7).
    Ellipsoids,
}

impl RenderMode {
    pub const ALL: [RenderMode; 5] = [
        RenderMode::Points,
        RenderMode::NodeMeans,
        RenderMode::SquareSplats,
        RenderMode::EllipticalSplats,
        RenderMode::Ellipsoids,
    ];

    pub fn label(self) -> &'static str {
        match self {
            RenderMode::Points => "points",
            RenderMode::NodeMeans => "node means",
            RenderMode::SquareSplats => "square splats",
            RenderMode::EllipticalSplats => "elliptical splats",
            RenderMode::Ellipsoids => "ellipsoids",
        }
    }
}

/// Where generated points come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Generation {
    /// A compute pass expands every node on the GPU each frame.
    #[default]
    Gpu,
    /// The CPU generates every point (rayon) and uploads them each frame.
    Cpu,
    /// The vertex shader generates each point (instance = node, vertex = point corner); the
    /// alternative to compute expansion, kept for measurement.
    VertexPulling,
}

/// Which uniform numbers feed the Gaussian transforms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sampling {
    /// Sobol: the same points every frame.
    #[default]
    Quasi,
    /// New random points every frame (`RenderSettings::seed`), showing temporal aliasing.
    Pseudo,
}

/// Blinn–Phong parameters; `lit == false` shows the raw colours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shading {
    pub lit: bool,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    /// Direction towards the light in view space (x right, y up, z towards the viewer).
    pub light_dir_view: Vec3,
    /// Light a surface from whichever side faces the eye (scanned normals have no sign).
    pub two_sided: bool,
    /// A light fixed to the model instead (direction towards it, model space): the light a
    /// shadow computation is for; it replaces `light_dir_view`.
    pub light_dir_model: Option<Vec3>,
}

impl Shading {
    /// Unit direction towards the light in view space.
    pub fn light_view(&self, view_from_model: &glam::Mat4) -> Vec3 {
        let l = match self.light_dir_model {
            Some(d) => view_from_model.transform_vector3(d),
            None => self.light_dir_view,
        };
        l.try_normalize().unwrap_or(Vec3::Z)
    }
}

impl Default for Shading {
    fn default() -> Self {
        Shading {
            lit: true,
            ambient: 0.25,
            diffuse: 0.75,
            specular: 0.25,
            shininess: 32.0,
            light_dir_view: Vec3::new(0.4, 0.6, 1.0).normalize(),
            two_sided: true,
            light_dir_model: None,
        }
    }
}

/// Everything about a frame except the camera, the viewport and the nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    pub mode: RenderMode,
    pub generation: Generation,
    pub sampling: Sampling,
    /// Pseudo-random frame seed; the viewer advances it every frame.
    pub seed: u64,
    /// Point diameter in pixels (the thesis draws 1.8 px points).
    pub point_size_px: f32,
    /// Give a node larger than Table 3.1's 4 px proportionally more points
    /// (`cas_protocol::point_count::point_draw`), so close-ups of leaves stay hole-free and
    /// inside the node's footprint; `false` keeps the 4 px count at `point_size_px`, as the
    /// thesis did.
    pub grow_magnified_points: bool,
    /// Splat radius in σ for the splat views.
    pub splat_scale: f32,
    pub shading: Shading,
    /// Skip nodes whose normal cone faces away (as the server's refinement does). Off by
    /// default: a node's points are Gaussian, so they thin out at its rim, and along an
    /// occluding contour inside the silhouette (an arm against the chest) the front surface's
    /// last nodes leave gaps that only the back-facing surface behind them fills. Culled, the
    /// background shows through (measured on the armadillo at 1024²: 0.3–0.6 % of the
    /// surface, against under 0.05 % drawn). The depth test hides the back faces otherwise,
    /// at the cost of generating their points.
    pub backface_cull: bool,
    /// Clear colour, linear RGBA; alpha 0 marks background in read-back images.
    pub background: [f32; 4],
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            mode: RenderMode::Points,
            generation: Generation::Gpu,
            sampling: Sampling::Quasi,
            seed: 0,
            point_size_px: 1.8,
            grow_magnified_points: true,
            splat_scale: 2.0,
            shading: Shading::default(),
            backface_cull: false,
            background: [0.0, 0.0, 0.0, 0.0],
        }
    }
}
