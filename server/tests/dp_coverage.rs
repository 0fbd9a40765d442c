//! Simplification leaves no hole (§3.1.3): the original surface, sampled densely and
//! independently of the DP sampling, is covered by the kept rectangles — every sample lies in
//! the projection set O(p) of some kept DP (see `dp_common::in_projection_set`) — on the teapot
//! patches and the bunny mesh, before and after simplification and after encoding.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod dp_common;

use cas_protocol::dp::DpNode;
use cas_server::dp::{DpInput, DpParams, DpSet, build_dp_set, decode_dp_set, encode_dp_set};
use dp_common::*;

fn leaves(set: &DpSet) -> Vec<DpNode> {
    set.tree.leaves().copied().collect()
}

fn assert_covered(name: &str, dps: &[DpNode], samples: &[SurfaceSample]) {
    let missing = uncovered(dps, samples);
    println!(
        "{name}: {} DPs, {} samples, {} uncovered",
        dps.len(),
        samples.len(),
        missing.len()
    );
    for &i in missing.iter().take(5) {
        println!("  uncovered sample at {:?}", samples[i].position);
    }
    assert!(
        missing.is_empty(),
        "{name}: {} of {} samples uncovered",
        missing.len(),
        samples.len()
    );
}

fn check_model(name: &str, input: DpInput<'_>, samples: &[SurfaceSample], params: DpParams) {
    let full = build_dp_set(
        input,
        &DpParams {
            simplify: false,
            ..params.clone()
        },
    )
    .unwrap();
    assert_covered(
        &format!("{name} before simplification"),
        &leaves(&full),
        samples,
    );
    // The measure sees holes: cut every DP that could reach one sample (within 1.5 × the
    // largest half diagonal), and that sample must be reported.
    let all = leaves(&full);
    let reach = all
        .iter()
        .map(|d| d.half_extent[0].hypot(d.half_extent[1]))
        .fold(0.0, f32::max)
        * 1.5;
    let target = samples.len() / 3;
    let holed: Vec<DpNode> = all
        .into_iter()
        .filter(|d| d.position.distance(samples[target].position) > reach)
        .collect();
    assert!(
        uncovered(&holed, samples).contains(&target),
        "{name}: hole not detected"
    );
    let simplified = build_dp_set(input, &params).unwrap();
    assert!(simplified.stats.simplified <= full.stats.simplified);
    assert_covered(&format!("{name} simplified"), &leaves(&simplified), samples);
    let decoded = decode_dp_set(&encode_dp_set(&simplified).unwrap())
        .unwrap()
        .set;
    assert_covered(
        &format!("{name} simplified, encoded"),
        &leaves(&decoded),
        samples,
    );
}

#[test]
fn teapot_simplification_leaves_no_hole() {
    let Some(teapot) = load_patches("teapot.bpt") else {
        return;
    };
    // 40 × 40 per patch keeps the test quick; the benchmark runs the thesis' 70 × 70.
    let params = DpParams {
        patch_samples: 40,
        ..DpParams::default()
    };
    let samples = patch_samples(&teapot, 4000, 11);
    check_model("teapot", DpInput::Patches(&teapot), &samples, params);
}

#[test]
fn bunny_simplification_leaves_no_hole() {
    let Some(bunny) = load_mesh("bunny.obj") else {
        return;
    };
    let samples = mesh_samples(&bunny, 2, 5);
    check_model(
        "bunny",
        DpInput::Mesh(&bunny),
        &samples,
        DpParams::default(),
    );
}
