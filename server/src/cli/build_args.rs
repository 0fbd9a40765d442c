//! The arguments of `cas-server build` and their parsers.

use std::path::PathBuf;

use clap::Args;

use crate::sp::PcaMode;

/// Arguments of `cas-server build`.
#[derive(Args, Clone, Debug)]
pub struct BuildArgs {
    /// Input files (PLY, OBJ, OFF, PCD, LAS/LAZ/COPC, XYZ, Stanford .conf); several are merged.
    #[arg(required_unless_present_any = ["subtree", "assemble"], value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Archive to write (written to a temporary file first, then renamed).
    #[arg(short, long, value_name = "OUT.cas", required_unless_present_any = ["plan", "subtree"])]
    pub output: Option<PathBuf>,
    /// Statistical points: build as independent subtree jobs of at most N points each
    /// (the same archive, bit for bit). Work files go to --work-dir, or to a temporary
    /// folder beside the output that is removed when the build ends.
    #[arg(long, value_name = "N")]
    pub subtree_points: Option<usize>,
    /// Folder for a job build's work files; a rerun of the same build resumes from the
    /// subtrees already finished there [default --subtree-points: 1048576].
    #[arg(long, value_name = "DIR")]
    pub work_dir: Option<PathBuf>,
    /// Statistical points: keep the build's memory near SIZE (e.g. 8G, 300M). LAS/LAZ/COPC
    /// scans are then imported in tiles and built as subtree jobs; other inputs are read
    /// whole. Without it a scan whose in-memory build would exceed 60 % of this machine's
    /// memory is built that way with that much.
    #[arg(long, value_name = "SIZE", value_parser = parse_size)]
    pub memory_limit: Option<u64>,
    /// Only the plan step: split the top of the tree and write one partition per subtree
    /// job to --work-dir, then list the jobs.
    #[arg(long, requires = "work_dir", conflicts_with_all = ["subtree", "assemble"])]
    pub plan: bool,
    /// Only subtree job K (0-based) of the plan in --work-dir; jobs may run in any order,
    /// on any machine that sees the folder.
    #[arg(
        long,
        value_name = "K",
        requires = "work_dir",
        conflicts_with = "assemble"
    )]
    pub subtree: Option<usize>,
    /// Only the assembly step: join the finished subtrees in --work-dir into the archive.
    #[arg(long, requires = "work_dir")]
    pub assemble: bool,
    /// Nodes with fewer points than this become leaves (6..=30).
    #[arg(long, default_value_t = 16, value_name = "N")]
    pub leaf_size: usize,
    /// Largest codebook sizes for σ_p, σ_n, σ_c (at most 4096, 4096, 64); small trees get
    /// one σ_p/σ_n class per 16 nodes at most.
    #[arg(long, value_name = "P,N,C", value_parser = parse_codebook_sizes, default_value = "4096,4096,64")]
    pub codebook_sizes: [usize; 3],
    /// Ignore the input's colours (13-byte nodes instead of 17).
    #[arg(long)]
    pub no_color: bool,
    /// Skip the β curvature shrink of σ_p (to measure what it buys).
    #[arg(long)]
    pub no_beta: bool,
    /// Leave out the node → input point map (only `eval` uses it; smaller file).
    #[arg(long)]
    pub no_point_map: bool,
    /// Statistical points: split nodes by 2-means (the thesis) or by octree cell midpoints
    /// (Table 6.3's comparison; same node statistics and encoding).
    #[arg(long, value_enum, default_value_t = HierarchyArg::TwoMeans)]
    pub hierarchy: HierarchyArg,
    /// Samples to build: statistical points (scans, point clouds) or differential points
    /// (triangle meshes, or one .bpt file of bicubic Bezier patches).
    #[arg(long, value_enum, default_value_t = SampleKind::Statistical)]
    pub kind: SampleKind,
    /// Differential points: maximum principal error ε, 0 < ε ≤ 1 (§2.2).
    #[arg(long, default_value_t = 0.01, value_name = "E")]
    pub epsilon: f32,
    /// Differential points: maximum principal width δ in model units [default: 1 % of the
    /// bounding-box diagonal].
    #[arg(long, value_name = "D")]
    pub delta: Option<f32>,
    /// Differential points: keep every sample (skip the greedy simplification of §3.1.3).
    #[arg(long)]
    pub no_simplify: bool,
    /// Differential points from patches: samples per side of each patch's (u, v) grid.
    #[arg(long, default_value_t = 70, value_name = "N")]
    pub patch_samples: u32,
    /// Statistical points: `separate` Gaussians (§2.3), `unified` (every inner node also keeps
    /// the correlations of its normals and colours with position, §2.3.1) or `hybrid:L`
    /// (unified above depth L, separate from L down). Unified nodes whose correlations are
    /// all below 0.2 stay separate. Clients do not draw them yet; `eval` measures them.
    #[arg(long, value_parser = parse_pca, default_value = "separate", value_name = "MODE")]
    pub pca: PcaMode,
}

/// Parses `separate`, `unified` or `hybrid:L`.
pub fn parse_pca(text: &str) -> Result<PcaMode, String> {
    match text.trim() {
        "separate" => Ok(PcaMode::Separate),
        "unified" => Ok(PcaMode::Unified),
        t => {
            let level = t
                .strip_prefix("hybrid:")
                .ok_or_else(|| format!("{t:?}: expected separate, unified or hybrid:LEVEL"))?;
            let below_depth = level
                .parse::<u32>()
                .map_err(|e| format!("hybrid level {level:?}: {e}"))?;
            if below_depth == 0 || below_depth > cas_protocol::node_id::MAX_DEPTH {
                return Err(format!(
                    "hybrid level {below_depth} must be 1..={}",
                    cas_protocol::node_id::MAX_DEPTH
                ));
            }
            Ok(PcaMode::Hybrid { below_depth })
        }
    }
}

/// `--hierarchy`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum HierarchyArg {
    TwoMeans,
    Octree,
}

/// What `build` makes.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleKind {
    Statistical,
    Differential,
}

impl BuildArgs {
    /// The DP builder settings these arguments give.
    pub fn dp_params(&self) -> crate::dp::DpParams {
        crate::dp::DpParams {
            epsilon: self.epsilon,
            delta: self.delta,
            patch_samples: self.patch_samples,
            simplify: !self.no_simplify,
            ..crate::dp::DpParams::default()
        }
    }
}

/// Parses a byte size: a number with an optional K, M, G or T suffix (powers of 1024).
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let (number, unit) = match t.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((at, _)) => t.split_at(at),
        None => (t, ""),
    };
    let scale: u64 = match unit
        .to_ascii_uppercase()
        .trim_end_matches("IB")
        .trim_end_matches('B')
    {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        _ => return Err(format!("{text:?}: expected a size such as 300M or 8G")),
    };
    let value: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("{text:?}: expected a size such as 300M or 8G"))?;
    if !value.is_finite() || value <= 0.0 || value * scale as f64 > u64::MAX as f64 {
        return Err(format!("{text:?}: a size must be positive"));
    }
    Ok((value * scale as f64) as u64)
}

/// Parses `P,N,C`.
pub fn parse_codebook_sizes(text: &str) -> Result<[usize; 3], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [p, n, c] = parts.as_slice() else {
        return Err(format!("expected three sizes P,N,C, got {text:?}"));
    };
    let parse = |s: &str| s.parse::<usize>().map_err(|e| format!("{s:?}: {e}"));
    Ok([parse(p)?, parse(n)?, parse(c)?])
}
