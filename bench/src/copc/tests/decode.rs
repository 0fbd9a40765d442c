//! Decoding every node of lion-takanawa gives every point, inside the header's bounds.

use super::super::VoxelKey;
use super::super::{CopcError, NodeDecoder};
use super::{FILES, bytes, open};

#[test]
fn all_nodes_decode_to_the_header_count_inside_the_bounds() {
    let Some(file) = open(FILES[0]) else { return };
    let mut decoder = file.decoder().expect("decoder");
    let h = *file.header();
    // One quantum of slack: PDAL writes the bounds of the unquantized input, and rounding to
    // the scale moves a point by up to half a quantum (lion-takanawa has z = -3.45 against a
    // minimum of -3.445).
    let slack = h.scale;
    let (mut total, mut coloured) = (0u64, 0u64);
    for (key, node) in file.hierarchy().nodes() {
        if !node.has_chunk() {
            continue;
        }
        let points = decoder.read(&file, *key).expect("node decodes");
        assert_eq!(points.len() as u64, u64::from(node.point_count), "{key}");
        let cube = file.node_cube(*key);
        for p in &points {
            assert!(
                p.position.cmpge(h.min - slack).all() && p.position.cmple(h.max + slack).all(),
                "{key}: {} outside {}..{}",
                p.position,
                h.min,
                h.max
            );
            // Each point lies in its voxel, within the same quantum (PDAL sizes the cube from
            // the unquantized bounds too) and f32 rounding of the local frame.
            let local = file.to_local(p.position);
            let off = (local - cube.center).abs().max_element();
            let tolerance = h.scale.max_element() as f32 + 1e-4;
            assert!(
                off <= cube.half_side + tolerance,
                "{key}: {off} > {}",
                cube.half_side
            );
            coloured += u64::from(p.rgb.is_some_and(|c| c != [0, 0, 0]));
        }
        total += points.len() as u64;
    }
    assert_eq!(total, 341_989);
    assert!(
        coloured > total / 2,
        "lion-takanawa is RGB: {coloured} of {total} coloured"
    );
}

#[test]
fn read_node_points_and_a_reader_decoder_agree() {
    let Some(file) = open(FILES[1]) else { return };
    let Some(raw) = bytes(FILES[1]) else { return };
    let key = VoxelKey {
        level: 2,
        x: 1,
        y: 2,
        z: 0,
    };
    let from_path = file.read_node_points(key).expect("decodes");
    let mut decoder = NodeDecoder::new(std::io::Cursor::new(&raw[..])).expect("decoder");
    let from_memory = decoder.read(&file, key).expect("decodes");
    assert_eq!(from_path, from_memory);
    assert_eq!(from_path.len(), 42_862);
    // Format 6 has no colour.
    assert!(from_path.iter().all(|p| p.rgb.is_none()));
    let missing = VoxelKey {
        level: 2,
        x: 0,
        y: 0,
        z: 0,
    };
    assert!(matches!(
        file.read_node_points(missing),
        Err(CopcError::NoSuchNode(_))
    ));
    let parsed =
        super::super::CopcFile::parse_from(std::io::Cursor::new(&raw[..])).expect("parses");
    assert!(matches!(
        parsed.read_node_points(key),
        Err(CopcError::NoPath)
    ));
}
