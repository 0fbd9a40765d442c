//! The stats panel: frame rate, what the last frame drew (nodes and generated points, or
//! differential points), the cut, bytes received and their rate, updates and their latency,
//! plus whatever lines a front end adds (the page's first-image and convergence times).

use crate::render::FrameStats;
use crate::render::dp::DpFrameStats;

/// What the last frame drew.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drawn {
    Points(FrameStats),
    Dps(DpFrameStats),
    /// Counts known only as a total (the page's software path).
    Count {
        label: &'static str,
        count: u64,
    },
}

/// Everything the panel shows.
#[derive(Clone, Debug, PartialEq)]
pub struct StatsView {
    pub frame_ms: f64,
    pub drawn: Drawn,
    pub cut_len: usize,
    pub bytes_per_s: f64,
    pub bytes_total: u64,
    pub updates: u64,
    pub splits: u64,
    pub merges: u64,
    pub latency_ms: Option<f64>,
    pub extra: Vec<String>,
}

pub fn stats_panel(ui: &mut egui::Ui, s: &StatsView) {
    ui.heading("stats");
    ui.label(format!(
        "{:.1} fps ({:.1} ms)",
        1e3 / s.frame_ms.max(1e-3),
        s.frame_ms
    ));
    match s.drawn {
        Drawn::Points(f) => {
            ui.label(format!(
                "nodes drawn {} (visible {})",
                f.nodes,
                f.visible_nodes.unwrap_or(0)
            ));
            ui.label(format!(
                "generated points {}",
                f.generated_points.unwrap_or(0)
            ));
            ui.label(format!(
                "upload {} B/frame",
                f.uploaded_node_bytes + f.uploaded_point_bytes
            ));
        }
        Drawn::Dps(f) => {
            ui.label(format!("DPs drawn {} of {}", f.drawn, f.dps));
            ui.label(format!("upload {} B/frame", f.uploaded_bytes));
        }
        Drawn::Count { label, count } => {
            ui.label(format!("{label} {count}"));
        }
    }
    ui.label(format!("cut {} nodes", s.cut_len));
    ui.label(format!(
        "{:.1} KiB/s, {:.1} KiB total",
        s.bytes_per_s / 1024.0,
        s.bytes_total as f64 / 1024.0
    ));
    ui.label(format!(
        "updates {} (splits {}, merges {})",
        s.updates, s.splits, s.merges
    ));
    if let Some(ms) = s.latency_ms {
        ui.label(format!("update latency {ms:.1} ms"));
    }
    for line in &s.extra {
        ui.label(line);
    }
}
