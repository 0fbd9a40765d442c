//! A build run as plan, subtree jobs and assembly gives the tree of the one-shot build, bit
//! for bit, on real inputs of `../shared/data` (skipped with a note when absent); damaged or
//! missing work files give clear errors.

#[path = "import_support.rs"]
mod import_support;

use cas_server::import::{ImportOptions, PointCloud, import_paths};
use cas_server::sp::jobs::{self, JobError, WorkDir};
use cas_server::sp::{BuildParams, SpTree, build_tree};

fn import(relative: &str) -> Option<PointCloud> {
    let path = import_support::shared_data()?.join(relative);
    Some(import_paths(&[path], &ImportOptions::default()).expect("import"))
}

fn by_jobs(
    cloud: &PointCloud,
    params: &BuildParams,
    subtree_points: usize,
    dir: &WorkDir,
) -> SpTree {
    let plan =
        jobs::plan(cloud, params, subtree_points, String::new(), dir, &|_| {}).expect("plan");
    assert!(
        plan.subtrees.len() > 1,
        "the limit must force several subtrees"
    );
    // Jobs in reverse order: each depends on its partition alone.
    for k in (0..plan.subtrees.len()).rev() {
        jobs::split_subtree(dir, &plan, k, &|_| {}).expect("subtree");
    }
    jobs::assemble(
        dir,
        &jobs::read_plan(dir).expect("plan reads back"),
        &|_| {},
    )
    .expect("assemble")
}

fn assert_same(a: &SpTree, b: &SpTree, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: node count");
    assert_eq!(a.first_child, b.first_child, "{what}: topology");
    assert_eq!(a.point_count, b.point_count, "{what}: point counts");
    assert_eq!(a.point_start, b.point_start, "{what}: point starts");
    assert_eq!(a.point_order, b.point_order, "{what}: point order");
    for (i, (x, y)) in a.nodes.iter().zip(&b.nodes).enumerate() {
        assert_eq!(x, y, "{what}: node {i}");
    }
}

fn check(relative: &str, subtree_points: usize) {
    let Some(cloud) = import(relative) else {
        return;
    };
    let params = BuildParams::default();
    let one_shot = build_tree(&cloud, &params, &|_| {}).expect("one-shot build");
    let again = build_tree(&cloud, &params, &|_| {}).expect("one-shot build");
    assert_same(
        &one_shot,
        &again,
        &format!("{relative}: two one-shot builds"),
    );
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = WorkDir::create(tmp.path()).expect("work dir");
    let jobs = by_jobs(&cloud, &params, subtree_points, &dir);
    assert_same(&one_shot, &jobs, relative);
}

#[test]
fn scan_with_colour_and_sparse_leaves() {
    check("lidar/autzen-trim.laz", 4096);
}

#[test]
fn mesh_with_face_normals() {
    check("meshes/bunny.obj", 2048);
}

#[test]
fn damaged_and_missing_work_files_are_named() {
    let Some(cloud) = import("meshes/bunny.obj") else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = WorkDir::create(tmp.path()).expect("work dir");
    let plan = jobs::plan(
        &cloud,
        &BuildParams::default(),
        8192,
        String::new(),
        &dir,
        &|_| {},
    )
    .expect("plan");
    let n = plan.subtrees.len();
    for k in 1..n {
        jobs::split_subtree(&dir, &plan, k, &|_| {}).expect("subtree");
    }
    match jobs::assemble(&dir, &plan, &|_| {}) {
        Err(JobError::Unfinished(missing)) => assert_eq!(missing, vec![0]),
        other => panic!("expected Unfinished, got {:?}", other.map(|t| t.len())),
    }
    assert!(matches!(
        jobs::split_subtree(&dir, &plan, n, &|_| {}),
        Err(JobError::NoSuchSubtree { .. })
    ));

    // A flipped byte in a partition is caught by its checksum, and names the file.
    let part = dir.partition_path(0);
    let good = std::fs::read(&part).expect("partition");
    let mut bytes = good.clone();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&part, &bytes).expect("write");
    let err = jobs::split_subtree(&dir, &plan, 0, &|_| {}).expect_err("corrupt partition");
    assert!(matches!(err, JobError::Corrupt { .. }), "{err}");
    assert!(
        err.to_string().contains("part-00000.bin") && err.to_string().contains("checksum"),
        "{err}"
    );
    // The failed job reruns alone once its input is whole again.
    std::fs::write(&part, &good).expect("write");
    jobs::split_subtree(&dir, &plan, 0, &|_| {}).expect("rerun");

    // A truncated result is refused, not read short.
    let split = dir.split_path(1);
    let bytes = std::fs::read(&split).expect("split");
    std::fs::write(&split, &bytes[..bytes.len() - 9]).expect("write");
    let err = jobs::assemble(&dir, &plan, &|_| {}).expect_err("truncated split");
    assert!(err.to_string().contains("split-00001.bin"), "{err}");
    jobs::split_subtree(&dir, &plan, 1, &|_| {}).expect("rerun");
    let tree = jobs::assemble(&dir, &plan, &|_| {}).expect("assemble after the reruns");
    let one_shot = build_tree(&cloud, &BuildParams::default(), &|_| {}).expect("build");
    assert_same(&one_shot, &tree, "after reruns");
}

#[test]
fn subtree_limit_and_unsupported_modes_are_refused() {
    let Some(cloud) = import("meshes/bunny.obj") else {
        return;
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = WorkDir::create(tmp.path()).expect("work dir");
    let plan = |params: &BuildParams, points| {
        jobs::plan(&cloud, params, points, String::new(), &dir, &|_| {})
    };
    assert!(matches!(
        plan(&BuildParams::default(), 10),
        Err(JobError::SubtreePoints(10))
    ));
    let octree = BuildParams {
        hierarchy: cas_server::sp::Hierarchy::Octree,
        ..BuildParams::default()
    };
    assert!(matches!(plan(&octree, 4096), Err(JobError::Unsupported(_))));
    assert!(matches!(jobs::read_plan(&dir), Err(JobError::NoPlan(_))));
}
