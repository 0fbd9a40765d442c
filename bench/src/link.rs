//! `cas-bench links`: time to the first image and to convergence over shaped links, from the
//! bytes and request rounds each system needs for a view from scratch. This is a model, not a
//! packet-level shaper: every round costs one round trip plus its bytes at the link rate, with
//! no TCP slow start, no loss and no per-request overhead, and one connection set-up round trip
//! for each system. The rounds:
//!
//! * **ours** (the server pushes): connect; Hello → Welcome, ModelInfo and the initial
//!   half-depth cut (the first image); the camera → the view's Update (converged).
//! * **QSplat** (range requests over the file): connect; the header and the root group (the
//!   first image: the root's children); then one round per level of newly needed groups, since
//!   a group's offset is known only once its parent's group has arrived.
//! * **COPC** (range requests, as Potree): connect; the LAS header and VLRs; the hierarchy
//!   pages in one round (both real files hold a single page; a file with child pages would
//!   need a round per page level, which this model leaves out); then every visible chunk in
//!   one pipelined round, the root chunk first (the first image).
//!
//! "First image" is what each can draw first: our initial cut (about a hundred Gaussians),
//! QSplat's root children (a handful of splats), COPC's root chunk (its coarsest points).

use cas_protocol::view::ViewGeometry;
use clap::Args;
use glam::DVec3;
use serde::Serialize;

use crate::copc::{CopcStream, POTREE_POINT_BUDGET};
use crate::ours::OursModel;
use crate::qsplat::QsStream;
use crate::sweep::{Systems, camera_at, parse_distances, parse_size, shifted};

/// The links: rates in Mbit/s and round trips in ms.
pub const RATES_MBIT_S: [f64; 3] = [2.0, 10.0, 50.0];
pub const ROUND_TRIPS_MS: [f64; 2] = [20.0, 100.0];

#[derive(Args, Debug, Clone)]
pub struct LinksArgs {
    #[command(flatten)]
    pub systems: Systems,
    /// Eye distances (bounding radii), each a view from scratch.
    #[arg(long, default_value = "1.5,4,12,48")]
    pub distances: String,
}

/// A link.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Link {
    pub rate_mbit_s: f64,
    pub round_trip_ms: f64,
}

impl Link {
    /// Seconds for `rounds` rounds carrying `bytes` in all.
    pub fn seconds(&self, rounds: usize, bytes: u64) -> f64 {
        rounds as f64 * self.round_trip_ms / 1e3 + bytes as f64 * 8.0 / (self.rate_mbit_s * 1e6)
    }
}

/// What one system needs for one view from scratch: rounds and bytes up to its first image,
/// and in all.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Fetches {
    pub first_rounds: usize,
    pub first_bytes: u64,
    pub rounds: usize,
    pub bytes: u64,
}

/// One system, one view, one link.
#[derive(Clone, Debug, Serialize)]
pub struct LinkRow {
    pub system: &'static str,
    pub distance_radii: f32,
    pub link: Link,
    pub fetches: Fetches,
    pub first_image_s: f64,
    pub converged_s: f64,
}

pub fn run_links(args: &LinksArgs) -> anyhow::Result<Vec<LinkRow>> {
    let systems = &args.systems;
    let size = parse_size(&systems.size)?;
    let ours = OursModel::open(&systems.ours)?;
    let offset = DVec3::from(ours.info().codec.quant.offset);
    let startup = ours.startup_bytes()?;
    let (qsplat, copc) = systems.open_peers()?;
    let mut rows = Vec::new();
    for d in parse_distances(&args.distances)? {
        let camera = camera_at(ours.info(), d);
        let mut fetched: Vec<(&'static str, Fetches)> = Vec::new();
        let (mut stream, first) = ours.open_stream()?;
        let view = stream.view(camera, size)?;
        fetched.push((
            "ours",
            Fetches {
                first_rounds: 2,
                first_bytes: startup + first.packed,
                rounds: 3,
                bytes: startup + first.packed + view.packed,
            },
        ));
        if let Some(model) = &qsplat {
            let view = ViewGeometry::new(&shifted(&camera, offset, DVec3::ZERO), size);
            let u = QsStream::new(model).update(&view, systems.qsplat_px);
            let first_bytes = crate::qsplat::HEADER_BYTES as u64
                + model
                    .nodes()
                    .first()
                    .map_or(0, |n| u64::from(n.group_bytes));
            fetched.push((
                "QSplat",
                Fetches {
                    first_rounds: 2,
                    first_bytes,
                    rounds: 1 + u.rounds,
                    bytes: u.new_bytes,
                },
            ));
        }
        if let Some(file) = &copc {
            let view = ViewGeometry::new(&shifted(&camera, offset, file.local_offset()), size);
            let u = CopcStream::new(file).update(&view, systems.copc_px, POTREE_POINT_BUDGET);
            let root_chunk = file
                .hierarchy()
                .node(crate::copc::VoxelKey::ROOT)
                .map_or(0, |n| n.byte_size);
            let before_chunks = u.new_header_bytes + u.new_hierarchy_bytes;
            fetched.push((
                "COPC",
                Fetches {
                    first_rounds: 4,
                    first_bytes: before_chunks + root_chunk,
                    rounds: 4,
                    bytes: u.new_bytes,
                },
            ));
        }
        for (system, fetches) in fetched {
            for rate_mbit_s in RATES_MBIT_S {
                for round_trip_ms in ROUND_TRIPS_MS {
                    let link = Link {
                        rate_mbit_s,
                        round_trip_ms,
                    };
                    rows.push(LinkRow {
                        system,
                        distance_radii: d,
                        link,
                        fetches,
                        first_image_s: link.seconds(fetches.first_rounds, fetches.first_bytes),
                        converged_s: link.seconds(fetches.rounds, fetches.bytes),
                    });
                }
            }
        }
    }
    Ok(rows)
}

pub fn write_csv(rows: &[LinkRow], out: &mut impl std::io::Write) -> std::io::Result<()> {
    writeln!(
        out,
        "system,distance_radii,rate_mbit_s,round_trip_ms,first_rounds,first_bytes,rounds,bytes,\
         first_image_s,converged_s"
    )?;
    for r in rows {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{:.3},{:.3}",
            r.system,
            r.distance_radii,
            r.link.rate_mbit_s,
            r.link.round_trip_ms,
            r.fetches.first_rounds,
            r.fetches.first_bytes,
            r.fetches.rounds,
            r.fetches.bytes,
            r.first_image_s,
            r.converged_s
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_round_costs_its_trip_and_its_bytes() {
        let link = Link {
            rate_mbit_s: 10.0,
            round_trip_ms: 100.0,
        };
        // 3 round trips and 125 000 bytes = 1 Mbit at 10 Mbit/s.
        assert!((link.seconds(3, 125_000) - 0.4).abs() < 1e-12);
        assert_eq!(link.seconds(0, 0), 0.0);
    }
}
