//! `cas-server inspect`: what an archive holds and how compact and balanced it is
//! ([`ArchiveStats`]), as text or as JSON with stable field names.

use std::path::PathBuf;

use clap::Args;
use thiserror::Error;

use crate::archive::stats::StatsError;
use crate::archive::{Archive, ArchiveError, ArchiveStats, FORMAT_VERSION};

/// Arguments of `cas-server inspect`.
#[derive(Args, Clone, Debug)]
pub struct InspectArgs {
    /// Archive to describe.
    #[arg(value_name = "FILE.cas")]
    pub archive: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Error)]
pub enum InspectError {
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error(transparent)]
    Stats(#[from] StatsError),
    #[error("encoding JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Opens the archive and renders its description.
pub fn run(args: &InspectArgs) -> Result<String, InspectError> {
    let archive = Archive::open(&args.archive)?;
    let stats = ArchiveStats::compute(&archive)?;
    if args.json {
        Ok(serde_json::to_string_pretty(&stats)? + "\n")
    } else {
        Ok(describe(&archive, &stats))
    }
}

fn describe(archive: &Archive, s: &ArchiveStats) -> String {
    let mut out = String::new();
    let mut line = |label: &str, value: String| out.push_str(&format!("{label:<20} {value}\n"));
    line(
        "archive",
        format!(
            "{} (format {FORMAT_VERSION}, {})",
            archive.path().display(),
            archive.kind().name()
        ),
    );
    if s.dp.is_none() {
        line("input points", s.input_points.to_string());
    }
    line(
        "nodes",
        format!(
            "{} ({} leaves, max depth {})",
            s.nodes, s.leaves, s.max_depth
        ),
    );
    let record = if s.dp.is_some() {
        "14 or 15 bytes per DP".to_string()
    } else {
        format!("{} bytes", s.bytes_per_node)
    };
    line(
        "node record",
        format!(
            "{record} ({})",
            if s.has_color {
                "with colour"
            } else {
                "no colour"
            }
        ),
    );
    if s.leaf_size > 0 {
        line("leaf size", s.leaf_size.to_string());
    }
    if let Some(dp) = &s.dp {
        line(
            "DPs",
            format!(
                "{} sampled → {} after simplification (ε {}, δ {:.4e})",
                dp.sampled, dp.simplified, dp.epsilon, dp.delta
            ),
        );
        line(
            "DP records",
            format!(
                "{:.2} bytes per node with colour groups; {} explicit rectangles",
                dp.bytes_per_dp, dp.explicit_rectangles
            ),
        );
        line(
            "DP build",
            format!(
                "sampling {:.2} s, simplification {:.2} s, tree {:.2} s; {} umbilics, {} enlarged",
                dp.sampling_s, dp.simplify_s, dp.tree_s, dp.umbilics, dp.enlarged
            ),
        );
    }
    line(
        "APR",
        format!("{:.3}   (mean larger/smaller child point count)", s.apr),
    );
    line(
        "σAPR",
        format!("{:.3}   (mean larger/smaller child σ_p¹)", s.sigma_apr),
    );
    line(
        "codebooks",
        format!(
            "σ_p {}, σ_n {}, σ_c {} classes ({} bytes)",
            s.codebook_sigma_p, s.codebook_sigma_n, s.codebook_sigma_c, s.codebook_bytes
        ),
    );
    if s.unified_nodes > 0 {
        line(
            "unified nodes",
            format!(
                "{} of {} (normal and colour correlated with position; clients draw them \
                 separate for now)",
                s.unified_nodes, s.nodes
            ),
        );
    }
    line("archive bytes", s.archive_bytes.to_string());
    for section in &s.sections {
        line(
            &format!("  {}", section.name),
            format!("{} bytes", section.bytes),
        );
    }
    if s.dp.is_none() {
        line(
            "bits / input point",
            format!(
                "{:.3} (archive without point map), {:.3} (node records only)",
                s.bits_per_input_point, s.node_bits_per_input_point
            ),
        );
    }
    if !s.has_point_map && s.dp.is_none() {
        line(
            "point map",
            "absent: eval matches against the whole model".into(),
        );
    }
    out
}
