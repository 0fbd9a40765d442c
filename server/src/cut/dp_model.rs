//! Serving a differential archive: every node's culling data from its subtree (bounding sphere
//! and normal cone of the leaves' patches, [`crate::dp::tree::compute_bounds`]), and the
//! colour-grouped block each Root or Split op carries, prepared once so streaming a DP cut
//! costs what streaming statistical nodes does.

use cas_protocol::dp::GroupWriter;
use cas_protocol::view::NodeBounds;

use super::{ModelError, Payloads, ServedModel};
use crate::archive::{Archive, DpContents};
use crate::dp::tree::{DpTree, compute_bounds};

pub(super) fn from_dp_archive(
    name: &str,
    archive: &Archive,
    dp: &DpContents,
) -> Result<ServedModel, ModelError> {
    let first_child = archive.first_child_array().to_vec();
    let n = first_child.len();
    let mut tree = DpTree {
        nodes: dp.nodes.clone(),
        first_child: first_child.clone(),
        ..DpTree::default()
    };
    compute_bounds(&mut tree);
    let bounds = (0..n)
        .map(|i| {
            let node = &tree.nodes[i];
            NodeBounds::from_sphere_cone(
                node.position,
                tree.bound_radius[i],
                node.normal(),
                tree.cone_half_angle[i],
            )
        })
        .collect();

    let has_color = archive.codec().has_color;
    let color = |i: usize| dp.colors.as_ref().and_then(|c| c.get(i).copied());
    let record = |i: usize| {
        archive.get_record(i).ok_or_else(|| ModelError::DpRecords {
            model: name.to_owned(),
            message: format!("node {i} has no record"),
        })
    };
    let mut bytes = Vec::with_capacity(archive.records().len() + n);
    let mut start = Vec::with_capacity(n + 1);
    for i in 0..n {
        start.push(offset(bytes.len(), name)?);
        let members: &[usize] = if i == 0 {
            &[0]
        } else if is_first_child(&first_child, i) {
            &[i, i + 1]
        } else {
            &[]
        };
        if members.is_empty() {
            continue;
        }
        let mut writer = GroupWriter::new(has_color);
        for &m in members {
            writer.push_record(color(m), record(m)?);
        }
        bytes.extend_from_slice(&writer.finish());
    }
    start.push(offset(bytes.len(), name)?);
    ServedModel::assemble(
        name,
        archive.codec().clone(),
        first_child,
        Payloads::Blocks { bytes, start },
        bounds,
        archive.input_points(),
    )
}

/// Node `i` (> 0) is a first child: the archive's rule puts first children at odd indices.
fn is_first_child(first_child: &[u32], i: usize) -> bool {
    i % 2 == 1 && i < first_child.len()
}

fn offset(len: usize, name: &str) -> Result<u32, ModelError> {
    u32::try_from(len).map_err(|_| ModelError::DpRecords {
        model: name.to_owned(),
        message: "payloads exceed 4 GiB".into(),
    })
}
